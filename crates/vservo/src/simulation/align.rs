//! The alignment experiment of Crétual & Chaumette (1998, Sec. 4; SPEC section 8): bring the
//! image plane parallel to a textured plane from the quadratic terms of its estimated image
//! motion, approaching it at a constant speed, while keeping the initial image centre fixed
//! by open-loop or closed-loop fixation. Rendered images only.
//!
//! ```text
//! e = (b1 + Ωy, b2 - Ωx) = -(γ1, γ2) vz                   (alignment error, vz = Tz / Zp)
//! open loop:    (vx, vy) = (-Ωy, Ωx)
//! closed loop:  V = -(λ + vz) A⁻¹ (s, e),  s the integrated drift of the initial centre
//! ```

use std::sync::Arc;
use std::time::Instant;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3, Vector4};

use crate::camera::{project, CameraIntrinsics, NormalizedPoint};
use crate::control::image_motion::{
    alignment_error, open_loop_fixation, DisturbanceRejectingFixation, ImageMotionModel, IntegratedPosition,
};
use crate::error::{finite, non_negative, positive, Error, Result};
use crate::image::GrayImage;
use crate::motion::{MotionConfig, MotionEstimator, MotionModel, MotionModelKind};
use crate::pose::{exponential_map, Twist};
use crate::render::{Patch, RenderSettings, Renderer, Scene, Texture};

/// The experiment's world and settings.
#[derive(Debug, Clone)]
pub struct AlignConfig {
    /// The camera.
    pub camera: CameraIntrinsics,
    /// Sensor noise (gray levels).
    pub noise_sigma: f64,
    /// Distance along the initial optical axis to the plane (m).
    pub plane_distance: f64,
    /// Initial angular error about the camera x axis (deg).
    pub angle_x_deg: f64,
    /// Initial angular error about the camera y axis (deg).
    pub angle_y_deg: f64,
    /// Texture tile size on the plane (m).
    pub tile: f64,
    /// The plane's texture.
    pub texture: Arc<Texture>,
    /// Pyramid levels of the (quadratic) motion estimate.
    pub levels: usize,
    /// Gain λ (1/s).
    pub lambda: f64,
    /// Control period (s): one image, one estimate, one command.
    pub period: f64,
    /// Constant approach speed `Tz` along the optical axis (m/s).
    pub approach_speed: f64,
    /// Steps both angular errors must stay under `tolerance_deg` to stop.
    pub settle_iterations: usize,
    /// Angular tolerance (deg).
    pub tolerance_deg: f64,
}

impl AlignConfig {
    fn validate(&self) -> Result<()> {
        non_negative("noise sigma", self.noise_sigma)?;
        positive("plane distance", self.plane_distance)?;
        finite("angle x", self.angle_x_deg)?;
        finite("angle y", self.angle_y_deg)?;
        positive("tile", self.tile)?;
        positive("lambda", self.lambda)?;
        positive("period", self.period)?;
        positive("approach speed", self.approach_speed)?;
        positive("tolerance", self.tolerance_deg)?;
        Ok(())
    }
}

/// Which fixation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fixation {
    /// `(vx, vy) = (-Ωy, Ωx)`.
    Open,
    /// `-(λ + vz) A⁻¹ s` with the integrated displacement.
    Closed,
}

impl Fixation {
    /// `open loop` or `closed loop`.
    pub fn name(self) -> &'static str {
        match self {
            Fixation::Open => "open loop",
            Fixation::Closed => "closed loop",
        }
    }
    /// `open` or `closed`.
    pub fn stem(self) -> &'static str {
        match self {
            Fixation::Open => "open",
            Fixation::Closed => "closed",
        }
    }
}

/// One control step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AlignRecord {
    /// Step.
    pub iteration: usize,
    /// Angular error about x (deg).
    pub angle_x_deg: f64,
    /// Angular error about y (deg).
    pub angle_y_deg: f64,
    /// True image position of the initial centre, x (px from the image centre).
    pub drift_x_px: f64,
    /// True drift y (px).
    pub drift_y_px: f64,
    /// Integrated (estimated) drift x (px).
    pub est_drift_x_px: f64,
    /// Estimated drift y (px).
    pub est_drift_y_px: f64,
    /// `a1` (px/s).
    pub a1_px_s: f64,
    /// `a4` (px/s).
    pub a4_px_s: f64,
    /// Alignment error `b1 + Ωy` (1/s), measured.
    pub e1: f64,
    /// Alignment error `b2 - Ωx` (1/s), measured.
    pub e2: f64,
    /// True `-γ1 vz` (1/s).
    pub e1_true: f64,
    /// True `-γ2 vz` (1/s).
    pub e2_true: f64,
    /// Depth `Zp` (m).
    pub depth: f64,
    /// Wall-clock time of the step (render + estimate + control), ms.
    pub iteration_ms: f64,
}

/// One alignment run in progress.
#[derive(Debug, Clone)]
pub struct AlignSimulation {
    config: AlignConfig,
    fixation: Fixation,
    depth_error: f64,
    scene: Scene,
    renderer: Renderer,
    w_m_c: Isometry3<f64>,
    previous: GrayImage,
    estimator: MotionEstimator,
    primed: bool,
    warm: Option<MotionModel>,
    position: IntegratedPosition,
    twist: Twist,
    /// The closed-loop law: fixation with an estimate of the constant disturbance a wrong
    /// depth leaves (`-(λ + vz) A⁻¹ s` alone stops where the depth error balances the gain).
    fixation_law: DisturbanceRejectingFixation,
    iteration: usize,
}

/// `(Zp, γ1, γ2)` of the plane `z_w = 0` seen from `w_m_c`, and the plane normal in the
/// camera frame.
fn plane_in_camera(w_m_c: &Isometry3<f64>) -> (f64, f64, f64, Vector3<f64>) {
    let c_m_w = w_m_c.inverse();
    let n = c_m_w.rotation * Vector3::z();
    let p = c_m_w * Point3::origin();
    let d = n.dot(&p.coords);
    (d / n.z, -n.x / n.z, -n.y / n.z, n)
}

impl AlignSimulation {
    /// The run at step 0: image 0 rendered, the first command (approach only) set. The law
    /// is given the depth `Zp (1 + depth_error)`.
    pub fn new(config: AlignConfig, fixation: Fixation, depth_error: f64, seed: u64) -> Result<Self> {
        config.validate()?;
        let depth_error = finite("depth error", depth_error)?;
        if depth_error <= -1.0 {
            return Err(Error::InvalidParameter {
                name: "depth error",
                value: depth_error,
                allowed: "greater than -1 (a positive depth)",
            });
        }
        let camera = config.camera;
        let mut scene = Scene::new();
        scene.push(Patch::infinite_plane(
            config.texture.clone(),
            config.tile,
            config.tile,
            Isometry3::identity(),
        )?);
        // The camera looks at the plane's origin from distance `distance`, turned by the
        // initial angular errors about its own x and y axes.
        let r = UnitQuaternion::from_euler_angles(
            config.angle_x_deg.to_radians(),
            config.angle_y_deg.to_radians(),
            0.0,
        );
        let centre = -(r * Vector3::z()) * config.plane_distance;
        let w_m_c = Isometry3::from_parts(Translation3::from(centre), r);
        let settings = RenderSettings {
            background: 128.0,
            noise_sigma: config.noise_sigma,
            noise_seed: seed,
            ..RenderSettings::default()
        };
        let mut renderer = Renderer::new(camera, settings)?;
        renderer.render(&scene, &w_m_c, 0.0)?;
        let previous = renderer.image().clone();
        let mut mc = MotionConfig::new(MotionModelKind::Quadratic);
        mc.levels = config.levels;
        let estimator = MotionEstimator::new(mc)?;
        let twist = Twist::new(Vector3::new(0.0, 0.0, config.approach_speed), Vector3::zeros());
        let fixation_law = DisturbanceRejectingFixation::new(config.lambda, config.period, 1.0)?;
        Ok(Self {
            fixation_law,
            fixation,
            depth_error,
            scene,
            renderer,
            w_m_c,
            previous,
            estimator,
            primed: false,
            warm: None,
            position: IntegratedPosition::new(NormalizedPoint::new(0.0, 0.0))?,
            twist,
            iteration: 0,
            config,
        })
    }

    /// The last step done (0 before the first).
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// The last image.
    pub fn image(&self) -> &GrayImage {
        &self.previous
    }

    /// The camera.
    pub fn camera(&self) -> &CameraIntrinsics {
        &self.config.camera
    }

    /// The true image position (pixels) of the scene point first seen at the image centre.
    pub fn initial_centre(&self) -> Result<crate::camera::PixelPoint> {
        let (p, _) = project(&self.w_m_c.inverse(), &Point3::origin())?;
        Ok(self.config.camera.to_pixel(p))
    }

    fn angles(&self) -> (f64, f64) {
        let (_, _, _, n) = plane_in_camera(&self.w_m_c);
        // The rotation about y that aligns the optical axis with the normal moves it in x.
        (n.y.atan2(n.z).to_degrees(), n.x.atan2(n.z).to_degrees())
    }

    /// One control step: move for one period with the current command, render, estimate,
    /// command.
    pub fn step(&mut self) -> Result<AlignRecord> {
        let started = Instant::now();
        let period = self.config.period;
        let camera = self.config.camera;
        let applied = self.twist;
        self.w_m_c *= exponential_map(&applied, period);
        self.renderer.render(&self.scene, &self.w_m_c, 0.0)?;
        let image = self.renderer.image().clone();
        let k = self.iteration + 1;
        let estimate = if self.primed {
            self.estimator.estimate_next(&image, None, self.warm.as_ref())
        } else {
            self.estimator.estimate(&self.previous, &image, None, self.warm.as_ref())
        };
        self.primed = true;
        let estimate =
            estimate.map_err(|e| Error::Estimation(format!("step {k}: motion estimation: {e}")))?;
        let model = *estimate.model();
        self.warm = Some(model);
        let n = model.to_normalized(&camera);
        let [a1, a2, a3, a4, a5, a6] = n.a.map(|v| v / period);
        let [b1, b2] = n.b.map(|v| v / period);
        let field = ImageMotionModel { a1, a2, a3, a4, a5, a6, b1, b2 };
        self.position.advance(&field, period)?;
        let rotation = Vector2::new(applied.angular.x, applied.angular.y);
        let e = alignment_error(&field, rotation);
        let (zp, g1, g2, _) = plane_in_camera(&self.w_m_c);
        if zp.is_nan() || zp <= 0.0 {
            return Err(Error::OutOfView { detail: format!("step {k}: the camera reached the plane") });
        }
        let tz = self.config.approach_speed;
        let zp_est = zp * (1.0 + self.depth_error);
        let vz = tz / zp_est;
        let lambda = self.config.lambda;
        let s = self.position.as_vector();
        let command = match self.fixation {
            Fixation::Closed => self.fixation_law.command(zp_est, vz, Vector4::new(s.x, s.y, e.x, e.y))?,
            Fixation::Open => open_loop_fixation(lambda, zp_est, vz, e)?,
        };
        self.twist = command.twist(tz);
        // The true image of the scene point first seen at the image centre (the plane origin).
        let (p, _) = project(&self.w_m_c.inverse(), &Point3::origin())?;
        let (ax, ay) = self.angles();
        let vz_true = tz / zp;
        let record = AlignRecord {
            iteration: k,
            angle_x_deg: ax,
            angle_y_deg: ay,
            drift_x_px: p.x * camera.px(),
            drift_y_px: p.y * camera.py(),
            est_drift_x_px: s.x * camera.px(),
            est_drift_y_px: s.y * camera.py(),
            a1_px_s: a1 * camera.px(),
            a4_px_s: a4 * camera.py(),
            e1: e.x,
            e2: e.y,
            e1_true: -g1 * vz_true,
            e2_true: -g2 * vz_true,
            depth: zp,
            iteration_ms: started.elapsed().as_secs_f64() * 1e3,
        };
        self.previous = image;
        self.iteration = k;
        Ok(record)
    }

    /// Steps until both angular errors have stayed under the tolerance for the settle steps,
    /// or `max` steps.
    pub fn run(&mut self, max: usize) -> Result<AlignRun> {
        self.run_observed(max, |_, _| {})
    }

    /// [`AlignSimulation::run`], calling `observe` after every step with the simulation
    /// (its image is the step's) and the step's record.
    pub fn run_observed(
        &mut self,
        max: usize,
        mut observe: impl FnMut(&AlignSimulation, &AlignRecord),
    ) -> Result<AlignRun> {
        let tol = self.config.tolerance_deg;
        let mut records = Vec::new();
        let mut since: Option<usize> = None;
        for _ in 0..max {
            let r = self.step()?;
            observe(self, &r);
            if r.angle_x_deg.abs() < tol && r.angle_y_deg.abs() < tol {
                since.get_or_insert(r.iteration);
            } else {
                since = None;
            }
            records.push(r);
            if since.is_some_and(|s| r.iteration + 1 >= s + self.config.settle_iterations) {
                break;
            }
        }
        Ok(AlignRun { records, aligned_at: since })
    }
}

/// The outcome of one fixation.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignRun {
    /// Steps.
    pub records: Vec<AlignRecord>,
    /// Step from which both angular errors stayed under the tolerance, if they did.
    pub aligned_at: Option<usize>,
}
