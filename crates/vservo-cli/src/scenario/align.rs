//! Scenario `align` (Crétual & Chaumette 1998 Sec. 4, SPEC section 8): bringing the image plane parallel to a
//! textured plane from the quadratic terms of its estimated image motion, while keeping the
//! initial image centre fixed by open-loop or closed-loop fixation. Rendered images only.

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3, Vector4};
use serde::{Deserialize, Serialize};
use vservo::camera::{project, CameraIntrinsics, NormalizedPoint};
use vservo::control::image_motion::{
    alignment_error, closed_loop_fixation, open_loop_fixation, ImageMotionModel, IntegratedPosition,
};
use vservo::image::GrayImage;
use vservo::motion::{MotionConfig, MotionEstimator, MotionModel, MotionModelKind};
use vservo::pose::exponential_map;
use vservo::render::{Patch, RenderSettings, Renderer, Scene};

use super::rail::{draw_cross, frame_strip, model_kind, texture, write_csv, TextureConfig};
use crate::error::{CliError, CliResult};
use crate::plot::{save_rgb_png, Chart, Series};
use crate::scenario::{check_range, parse_located, Figure, Metric, Outcome, RunOptions, Runner};

/// The runner of `kind = "align"`.
pub struct AlignRunner;

/// An align scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignConfig {
    /// Always `"align"`.
    pub kind: String,
    /// Report title.
    pub title: String,
    /// Camera.
    pub camera: AlignCamera,
    /// The plane.
    pub plane: PlaneConfig,
    /// Motion estimation.
    pub motion: AlignMotion,
    /// Control.
    pub control: AlignControl,
    /// Control steps kept with `--quick`.
    pub quick_iterations: usize,
}

/// Camera and images.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignCamera {
    /// Image width and height (pixels).
    pub image_size: u32,
    /// Focal length (pixels).
    pub focal_px: f64,
    /// Sensor noise (gray levels).
    pub noise_sigma: f64,
}

/// The textured plane and the initial pose.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneConfig {
    /// Distance along the initial optical axis to the plane (m).
    pub distance: f64,
    /// Initial angular error about the camera x axis (deg).
    pub angle_x_deg: f64,
    /// Initial angular error about the camera y axis (deg).
    pub angle_y_deg: f64,
    /// Texture tile size on the plane (m).
    pub tile: f64,
    /// Texture.
    pub texture: TextureConfig,
}

/// Motion estimation.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignMotion {
    /// The model (`quadratic` for the alignment).
    pub model: String,
    /// Pyramid levels.
    pub levels: usize,
}

/// The control.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignControl {
    /// Gain λ (1/s).
    pub lambda: f64,
    /// Control period (s): one image, one estimate, one command.
    pub period: f64,
    /// Constant approach speed `Tz` along the optical axis (m/s).
    pub approach_speed: f64,
    /// Relative errors of the depth `Zp` given to the laws, one pair of runs (open and
    /// closed loop) each (0: exact).
    pub depth_errors: Vec<f64>,
    /// Largest number of control steps.
    pub max_iterations: usize,
    /// Steps both angular errors must stay under `tolerance_deg` to stop.
    pub settle_iterations: usize,
    /// Angular tolerance (deg).
    pub tolerance_deg: f64,
}

impl AlignConfig {
    fn parse(text: &str, source: &str) -> CliResult<Self> {
        let c: AlignConfig = parse_located(text, source)?;
        if c.kind != "align" {
            return Err(CliError::input(source, format!("kind {:?} is not align", c.kind)));
        }
        check_range(source, "camera.image_size", f64::from(c.camera.image_size), 32.0, 2048.0)?;
        check_range(source, "camera.focal_px", c.camera.focal_px, 10.0, 1e5)?;
        check_range(source, "camera.noise_sigma", c.camera.noise_sigma, 0.0, 50.0)?;
        check_range(source, "plane.distance", c.plane.distance, 0.05, 100.0)?;
        check_range(source, "plane.angle_x_deg", c.plane.angle_x_deg, -60.0, 60.0)?;
        check_range(source, "plane.angle_y_deg", c.plane.angle_y_deg, -60.0, 60.0)?;
        check_range(source, "plane.tile", c.plane.tile, 1e-3, 100.0)?;
        model_kind(&c.motion.model, source)?;
        if c.motion.model != "quadratic" {
            return Err(CliError::input(
                source,
                "`motion.model` must be quadratic (the alignment reads b1, b2)",
            ));
        }
        check_range(source, "motion.levels", c.motion.levels as f64, 1.0, 8.0)?;
        check_range(source, "control.lambda", c.control.lambda, 1e-6, 100.0)?;
        check_range(source, "control.period", c.control.period, 1e-3, 100.0)?;
        check_range(source, "control.approach_speed", c.control.approach_speed, 1e-6, 10.0)?;
        if c.control.depth_errors.is_empty() {
            return Err(CliError::input(source, "`control.depth_errors` needs at least one value"));
        }
        for (i, e) in c.control.depth_errors.iter().enumerate() {
            check_range(source, &format!("control.depth_errors[{i}]"), *e, -0.9, 10.0)?;
        }
        check_range(source, "control.max_iterations", c.control.max_iterations as f64, 1.0, 1e5)?;
        check_range(source, "control.settle_iterations", c.control.settle_iterations as f64, 1.0, 1e5)?;
        check_range(source, "control.tolerance_deg", c.control.tolerance_deg, 1e-3, 45.0)?;
        check_range(source, "quick_iterations", c.quick_iterations as f64, 1.0, 1e5)?;
        Ok(c)
    }
}

/// Which fixation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Fixation {
    /// `(vx, vy) = (-Ωy, Ωx)`.
    Open,
    /// `-(λ + vz) A⁻¹ s` with the integrated displacement.
    Closed,
}

impl Fixation {
    fn name(self) -> &'static str {
        match self {
            Fixation::Open => "open loop",
            Fixation::Closed => "closed loop",
        }
    }
    fn stem(self) -> &'static str {
        match self {
            Fixation::Open => "open",
            Fixation::Closed => "closed",
        }
    }
}

/// One control step.
#[derive(Debug, Clone, Copy, Default, Serialize)]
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
    /// Time of the step (render + estimate + control), ms.
    pub iteration_ms: f64,
}

/// The state of one alignment run.
pub struct AlignSimulation {
    config: AlignConfig,
    fixation: Fixation,
    depth_error: f64,
    camera: CameraIntrinsics,
    scene: Scene,
    renderer: Renderer,
    w_m_c: Isometry3<f64>,
    previous: GrayImage,
    estimator: MotionEstimator,
    primed: bool,
    warm: Option<MotionModel>,
    position: IntegratedPosition,
    twist: vservo::pose::Twist,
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
    /// The run at step 0: image 0 rendered, the first command (approach only) set.
    pub fn new(
        config: AlignConfig,
        fixation: Fixation,
        depth_error: f64,
        source: &str,
        seed: u64,
    ) -> CliResult<Self> {
        let size = config.camera.image_size;
        let c = (f64::from(size) - 1.0) / 2.0;
        let camera = CameraIntrinsics::new(config.camera.focal_px, config.camera.focal_px, c, c, size, size)?;
        let mut scene = Scene::new();
        let tex = texture(&config.plane.texture, source, "plane.texture")?;
        scene.push(Patch::infinite_plane(tex, config.plane.tile, config.plane.tile, Isometry3::identity())?);
        // The camera looks at the plane's origin from distance `distance`, turned by the
        // initial angular errors about its own x and y axes.
        let r = UnitQuaternion::from_euler_angles(
            config.plane.angle_x_deg.to_radians(),
            config.plane.angle_y_deg.to_radians(),
            0.0,
        );
        let centre = -(r * Vector3::z()) * config.plane.distance;
        let w_m_c = Isometry3::from_parts(Translation3::from(centre), r);
        let settings = RenderSettings {
            background: 128.0,
            noise_sigma: config.camera.noise_sigma,
            noise_seed: seed,
            ..RenderSettings::default()
        };
        let mut renderer = Renderer::new(camera, settings)?;
        renderer.render(&scene, &w_m_c, 0.0)?;
        let previous = renderer.image().clone();
        let mut mc = MotionConfig::new(MotionModelKind::Quadratic);
        mc.levels = config.motion.levels;
        let estimator = MotionEstimator::new(mc)?;
        let twist =
            vservo::pose::Twist::new(Vector3::new(0.0, 0.0, config.control.approach_speed), Vector3::zeros());
        Ok(Self {
            fixation,
            depth_error,
            camera,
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

    fn angles(&self) -> (f64, f64) {
        let (_, _, _, n) = plane_in_camera(&self.w_m_c);
        // The rotation about y that aligns the optical axis with the normal moves it in x.
        (n.y.atan2(n.z).to_degrees(), n.x.atan2(n.z).to_degrees())
    }

    /// One control step: move for one period with the current command, render, estimate,
    /// command.
    pub fn step(&mut self) -> CliResult<AlignRecord> {
        let started = Instant::now();
        let period = self.config.control.period;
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
        let estimate = estimate.map_err(|e| CliError::Run(format!("step {k}: motion estimation: {e}")))?;
        let model = *estimate.model();
        self.warm = Some(model);
        let n = model.to_normalized(&self.camera);
        let [a1, a2, a3, a4, a5, a6] = n.a.map(|v| v / period);
        let [b1, b2] = n.b.map(|v| v / period);
        let field = ImageMotionModel { a1, a2, a3, a4, a5, a6, b1, b2 };
        self.position.advance(&field, period)?;
        let rotation = Vector2::new(applied.angular.x, applied.angular.y);
        let e = alignment_error(&field, rotation);
        let (zp, g1, g2, _) = plane_in_camera(&self.w_m_c);
        if zp.is_nan() || zp <= 0.0 {
            return Err(CliError::Run(format!("step {k}: the camera reached the plane")));
        }
        let tz = self.config.control.approach_speed;
        let zp_est = zp * (1.0 + self.depth_error);
        let vz = tz / zp_est;
        let lambda = self.config.control.lambda;
        let s = self.position.as_vector();
        let command = match self.fixation {
            Fixation::Closed => closed_loop_fixation(lambda, zp_est, vz, Vector4::new(s.x, s.y, e.x, e.y))?,
            Fixation::Open => open_loop_fixation(lambda, zp_est, vz, e)?,
        };
        self.twist = command.twist(tz);
        // The true image of the scene point first seen at the image centre (the plane origin).
        let (p, _) = project(&self.w_m_c.inverse(), &Point3::origin())?;
        let px = self.camera.px();
        let (ax, ay) = self.angles();
        let vz_true = tz / zp;
        let record = AlignRecord {
            iteration: k,
            angle_x_deg: ax,
            angle_y_deg: ay,
            drift_x_px: p.x * px,
            drift_y_px: p.y * self.camera.py(),
            est_drift_x_px: s.x * px,
            est_drift_y_px: s.y * self.camera.py(),
            a1_px_s: a1 * px,
            a4_px_s: a4 * self.camera.py(),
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

    /// The current image in RGB with the true initial centre (red) and the image centre (blue).
    pub fn annotated_frame(&self) -> CliResult<(u32, u32, Vec<u8>)> {
        let (w, h) = self.previous.dimensions();
        let mut rgb: Vec<u8> = self.previous.as_slice().iter().flat_map(|&g| [g, g, g]).collect();
        let (p, _) = project(&self.w_m_c.inverse(), &Point3::origin())?;
        let q = self.camera.to_pixel(p);
        draw_cross(&mut rgb, w, h, q.u, q.v, [230, 30, 30]);
        draw_cross(&mut rgb, w, h, self.camera.u0(), self.camera.v0(), [30, 30, 230]);
        Ok((w as u32, h as u32, rgb))
    }
}

/// The outcome of one fixation.
pub struct AlignRun {
    /// Steps.
    pub records: Vec<AlignRecord>,
    /// Step from which both angular errors stayed under the tolerance, if they did.
    pub aligned_at: Option<usize>,
    /// Frames `(step, w, h, rgb)`.
    pub frames: Vec<(usize, u32, u32, Vec<u8>)>,
}

/// Runs one fixation until aligned (plus the settle steps) or `max` steps.
pub fn simulate(
    config: &AlignConfig,
    fixation: Fixation,
    depth_error: f64,
    source: &str,
    seed: u64,
    max: usize,
) -> CliResult<AlignRun> {
    let mut sim = AlignSimulation::new(config.clone(), fixation, depth_error, source, seed)?;
    let mut records = Vec::new();
    let mut frames = vec![];
    let (w, h, rgb) = sim.annotated_frame()?;
    frames.push((0, w, h, rgb));
    let tol = config.control.tolerance_deg;
    let mut since: Option<usize> = None;
    for _ in 0..max {
        let r = sim.step()?;
        if r.angle_x_deg.abs() < tol && r.angle_y_deg.abs() < tol {
            since.get_or_insert(r.iteration);
        } else {
            since = None;
        }
        records.push(r);
        if since.is_some_and(|s| r.iteration + 1 >= s + config.control.settle_iterations) {
            break;
        }
    }
    let (w, h, rgb) = sim.annotated_frame()?;
    frames.push((sim.iteration, w, h, rgb));
    Ok(AlignRun { records, aligned_at: since, frames })
}

/// Figures of one fixation.
#[derive(Debug, Clone, Serialize)]
pub struct AlignMetrics {
    /// Which fixation.
    pub fixation: Fixation,
    /// Relative error of the depth given to the law.
    pub depth_error: f64,
    /// Step from which both angular errors stayed under the tolerance.
    pub aligned_at: Option<usize>,
    /// Final true drift of the initial centre, x (px).
    pub drift_x_px: f64,
    /// Final true drift y (px).
    pub drift_y_px: f64,
    /// Final estimated drift x (px).
    pub est_drift_x_px: f64,
    /// Final estimated drift y (px).
    pub est_drift_y_px: f64,
    /// Largest |true drift| during the run (px).
    pub max_drift_px: f64,
    /// Final depth (m).
    pub final_depth: f64,
    /// Median step time (ms).
    pub iteration_ms_median: f64,
}

fn metrics(fixation: Fixation, depth_error: f64, run: &AlignRun) -> AlignMetrics {
    let last = run.records.last().copied().unwrap_or_default();
    let mut times: Vec<f64> = run.records.iter().map(|r| r.iteration_ms).collect();
    times.sort_by(f64::total_cmp);
    AlignMetrics {
        fixation,
        depth_error,
        aligned_at: run.aligned_at,
        drift_x_px: last.drift_x_px,
        drift_y_px: last.drift_y_px,
        est_drift_x_px: last.est_drift_x_px,
        est_drift_y_px: last.est_drift_y_px,
        max_drift_px: run.records.iter().map(|r| r.drift_x_px.hypot(r.drift_y_px)).fold(0.0, f64::max),
        final_depth: last.depth,
        iteration_ms_median: times.get(times.len() / 2).copied().unwrap_or(f64::NAN),
    }
}

impl AlignRecord {
    const HEADER: [&'static str; 15] = [
        "iteration",
        "angle_x_deg",
        "angle_y_deg",
        "drift_x_px",
        "drift_y_px",
        "est_drift_x_px",
        "est_drift_y_px",
        "a1_px_s",
        "a4_px_s",
        "e1_per_s",
        "e2_per_s",
        "e1_true_per_s",
        "e2_true_per_s",
        "depth_m",
        "iteration_ms",
    ];
    fn row(&self) -> Vec<f64> {
        vec![
            self.iteration as f64,
            self.angle_x_deg,
            self.angle_y_deg,
            self.drift_x_px,
            self.drift_y_px,
            self.est_drift_x_px,
            self.est_drift_y_px,
            self.a1_px_s,
            self.a4_px_s,
            self.e1,
            self.e2,
            self.e1_true,
            self.e2_true,
            self.depth,
            self.iteration_ms,
        ]
    }
}

fn chart<'a>(title: &'a str, y_label: &'a str) -> Chart<'a> {
    Chart { title, x_label: "control step (1 s)", y_label, equal_axes: false, y_down: false }
}

impl Runner for AlignRunner {
    fn kind(&self) -> &'static str {
        "align"
    }

    fn run(&self, name: &str, text: &str, source: &str, options: &RunOptions) -> CliResult<Outcome> {
        let config = AlignConfig::parse(text, source)?;
        let max = options.iterations(config.control.max_iterations, config.quick_iterations);
        let dir = &options.out_dir;
        let mut figures = Vec::new();
        let mut files = Vec::new();
        let mut metric_rows = Vec::new();
        let mut summaries = Vec::new();
        let mut all_frames = Vec::new();
        let conditions: Vec<(Fixation, f64)> = config
            .control
            .depth_errors
            .iter()
            .flat_map(|&e| [(Fixation::Open, e), (Fixation::Closed, e)])
            .collect();
        for (index, &(fixation, depth_error)) in conditions.iter().enumerate() {
            let (paper_x, paper_y) = match fixation {
                Fixation::Open => ("~35", "~48"),
                Fixation::Closed => ("~1", "~3"),
            };
            let run = simulate(&config, fixation, depth_error, source, options.seed, max)?;
            let stem = format!("{}_depth{:.0}pct", fixation.stem(), depth_error * 100.0);
            let label = format!("{}, depth error {:+.0} %", fixation.name(), depth_error * 100.0);
            let rows: Vec<Vec<f64>> = run.records.iter().map(AlignRecord::row).collect();
            write_csv(&dir.join(format!("align_{stem}.csv")), &AlignRecord::HEADER, &rows)?;
            files.push(format!("align_{stem}.csv"));
            let pts = |f: &dyn Fn(&AlignRecord) -> f64| -> Vec<(f64, f64)> {
                run.records.iter().map(|r| (r.iteration as f64, f(r))).collect()
            };
            let t_drift = format!("{label}: drift of the initial centre (true solid, estimated dashed)");
            let t_const = format!("{label}: constant motion terms");
            let t_angle = format!("{label}: angular errors");
            figures.push(Figure::chart(
                dir,
                &format!("drift_{stem}"),
                &chart(&t_drift, "pixels"),
                &[
                    Series::line("x", pts(&|r| r.drift_x_px)),
                    Series::line("y", pts(&|r| r.drift_y_px)),
                    Series::dashed("estimated x", pts(&|r| r.est_drift_x_px)),
                    Series::dashed("estimated y", pts(&|r| r.est_drift_y_px)),
                ],
                format!(
                    "{label}: drift of the initial centre (paper Fig. {})",
                    if fixation == Fixation::Open { 12 } else { 14 }
                ),
            )?);
            figures.push(Figure::chart(
                dir,
                &format!("constant_terms_{stem}"),
                &chart(&t_const, "px/s"),
                &[Series::line("a1", pts(&|r| r.a1_px_s)), Series::line("a4", pts(&|r| r.a4_px_s))],
                format!("{label}: a1, a4 (paper Fig. {})", if fixation == Fixation::Open { 13 } else { 15 }),
            )?);
            figures.push(Figure::chart(
                dir,
                &format!("angles_{stem}"),
                &chart(&t_angle, "degrees"),
                &[
                    Series::line("about x", pts(&|r| r.angle_x_deg)),
                    Series::line("about y", pts(&|r| r.angle_y_deg)),
                ],
                format!("{label}: angular errors"),
            )?);
            let m = metrics(fixation, depth_error, &run);
            metric_rows.push(Metric::new(
                format!("{label}: steps until both angles stay < {} deg", config.control.tolerance_deg),
                m.aligned_at.map_or(f64::NAN, |v| v as f64),
                None,
                "steps",
            ));
            metric_rows.push(Metric::new(
                format!("{label}: final drift x"),
                m.drift_x_px.abs(),
                Some(paper_x),
                "px",
            ));
            metric_rows.push(Metric::new(
                format!("{label}: final drift y"),
                m.drift_y_px.abs(),
                Some(paper_y),
                "px",
            ));
            metric_rows.push(Metric::new(
                format!("{label}: estimated final drift"),
                m.est_drift_x_px.hypot(m.est_drift_y_px),
                None,
                "px",
            ));
            metric_rows.push(Metric::new(
                format!("{label}: step time (median)"),
                m.iteration_ms_median,
                None,
                "ms",
            ));
            summaries.push(serde_json::to_value(&m).map_err(|e| CliError::Run(e.to_string()))?);
            if index < 2 {
                all_frames.extend(run.frames);
            }
        }
        if let Some((w, h, rgb)) = frame_strip(&all_frames) {
            save_rgb_png(&dir.join("frames.png"), w, h, rgb)?;
            figures.push(Figure {
                file: "frames.png".into(),
                caption:
                    "Camera view, first depth error: open loop first and last, closed loop first and last \
                          (initial centre red, image centre blue)"
                        .into(),
            });
        }
        // A figure this run cannot measure (too short, as with --quick) is left out.
        metric_rows.retain(|m| m.ours.is_finite());
        Ok(Outcome {
            name: name.to_string(),
            title: config.title.clone(),
            metrics: metric_rows,
            figures,
            files,
            summary: serde_json::json!({ "runs": summaries, "max_steps": max }),
        })
    }
}

/// `vservo bench` case `loop/align`: one whole control step of the built-in scenario (render
/// 256×256, quadratic motion estimate over the image, integration, closed-loop law).
pub fn bench_cases() -> Vec<crate::cmd::bench::BenchCase> {
    let source = "built-in align.toml";
    let config =
        AlignConfig::parse(include_str!("../../scenarios/align.toml"), source).expect("built-in scenario");
    let fresh = move || {
        AlignSimulation::new(config.clone(), Fixation::Closed, 0.0, source, 1).expect("built-in scenario")
    };
    let mut sim = fresh();
    vec![crate::cmd::bench::BenchCase::new("loop/align", move || {
        // Start again well before the camera reaches the plane.
        if sim.iteration >= 40 {
            sim = fresh();
        }
        sim.step().expect("control step");
    })]
}
