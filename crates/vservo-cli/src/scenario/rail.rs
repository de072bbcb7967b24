//! Scenario `rail` (Crétual & Chaumette 1998 Sec. 3.3 and 3.5, SPEC section 5): a textured square translating
//! on a rail parallel to the image plane, tracked by a rotating camera from rendered images
//! only: detection by differencing, robust multiresolution motion estimation over the
//! object's support, integration of the position, Kalman-filtered compensation, and the
//! velocity law (or the acceleration law, for comparison).

use serde::{Deserialize, Serialize};
use vservo::camera::CameraIntrinsics;
use vservo::detection::DetectionParameters;
use vservo::motion::MotionConfig;
use vservo::simulation::rail::{self, RailLaw, RailRecord, RailSimulation};
use vservo::simulation::rail_metrics::{acceleration_metrics, velocity_metrics};
use vservo::tracking::{
    KalmanParameters, ObjectMotionFilter, RegionRefinement, SupportGrowth, SupportTransport, TrackerConfig,
};

use super::schema::{model_kind, texture, TextureConfig};
use crate::bench::BenchCase;
use crate::error::{CliError, CliResult};
use crate::output::{draw_cross, frame_strip, view_with_support, write_csv};
use crate::plot::{half_size_rgb, save_rgb_gif, save_rgb_png, Chart, Series};
use crate::scenario::{batch, check_range, parse_located, Figure, Metric, Outcome, RunOptions, Runner};

/// Iterations between two frames of the animated camera view.
const ANIMATION_STEP: usize = 10;

/// The runner of `kind = "rail"`.
pub struct RailRunner;

/// A rail scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RailConfig {
    /// Always `"rail"`.
    pub kind: String,
    /// Report title.
    pub title: String,
    /// The camera.
    pub camera: CameraConfig,
    /// The moving square.
    pub object: ObjectConfig,
    /// The background plane.
    pub background: BackgroundConfig,
    /// The rail motion.
    pub rail: RailMotion,
    /// Detection.
    pub detection: DetectionConfig,
    /// Motion estimation.
    pub motion: MotionSettings,
    /// The control law.
    pub control: ControlConfig,
    /// The Kalman filter of the object's own image motion.
    pub kalman: KalmanConfig,
    /// The robot's loop timing (absent: the ideal loop).
    #[serde(default)]
    pub robot: Option<RobotConfig>,
    /// A still textured rectangle in front of the rail (absent: none).
    #[serde(default)]
    pub occluder: Option<OccluderConfig>,
    /// Grow the support to the whole square from the evidence of its motion (absent: the
    /// support is the detected region, moved, as in the paper).
    #[serde(default)]
    pub support_growth: Option<SupportGrowthConfig>,
    /// Iterations kept with `--quick`.
    pub quick_iterations: usize,
}

/// Camera and images.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Image width and height (pixels).
    pub image_size: u32,
    /// Focal length (pixels).
    pub focal_px: f64,
    /// Images per second.
    pub frame_rate: f64,
    /// Sensor noise standard deviation (gray levels).
    pub noise_sigma: f64,
}

/// The textured square.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectConfig {
    /// Side of the square (m).
    pub side: f64,
    /// Distance from the camera (m).
    pub depth: f64,
    /// Initial position of its centre in the image, relative to the image centre (pixels).
    pub initial_offset_px: [f64; 2],
    /// Texture: seed, size (texels), correlation length (texels), contrast (gray levels).
    pub texture: TextureConfig,
}

/// The background.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackgroundConfig {
    /// Distance of the background plane (m).
    pub depth: f64,
    /// Size of one texture tile on the plane (m).
    pub tile: f64,
    /// Texture.
    pub texture: TextureConfig,
}

/// The rail's motion schedule.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RailMotion {
    /// Accelerations and decelerations (m/s²).
    pub acceleration: f64,
    /// `[iteration, speed]` pairs: from that iteration on, the target speed along the image
    /// x axis (m/s, positive to the right).
    pub schedule: Vec<(usize, f64)>,
    /// Total iterations.
    pub iterations: usize,
}

/// Detection parameters.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectionConfig {
    /// Threshold of the 3×3-averaged difference (gray levels).
    pub threshold: f32,
    /// Closing radius (pixels).
    pub closing_radius: usize,
    /// Smallest detected area (pixels).
    pub min_area: usize,
    /// Erosion of the detected mask before it is the estimation support (pixels).
    pub support_erosion: usize,
    /// Move the detected centre of gravity by half the displacement estimated over the
    /// detected region (from the midpoint of the two footprints to the current position).
    pub half_displacement_correction: bool,
    /// Make the detected region whole from the evidence of the object's motion (pixels the
    /// estimated motion explains better than a still background) before its centre is taken.
    #[serde(default)]
    pub refine_region: bool,
    /// How the support follows the object: `translation` (the first support shifted by the
    /// rounded displacement, the paper's) or `model` (warped by the composed motion models).
    #[serde(default = "default_support_transport")]
    pub support_transport: String,
}

fn default_support_transport() -> String {
    "translation".into()
}

/// Motion estimation parameters.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionSettings {
    /// `constant`, `affine` or `quadratic`.
    pub model: String,
    /// Pyramid levels.
    pub levels: usize,
    /// Add the camera rotation's quadratic field the affine fit misses at the centre
    /// (`vservo::tracking::rotation_curvature_correction`).
    #[serde(default)]
    pub rotation_curvature_correction: bool,
}

/// Control law.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// `velocity` (law (a), integrating the position) or `acceleration` (law (b)).
    pub law: String,
    /// Gain λ (1/s).
    pub lambda: f64,
    /// Compensate the object's motion with the Kalman estimate (law (a) only).
    pub compensation: bool,
}

/// The support's growth (`vservo::tracking::SupportGrowth`; each key absent: the library's
/// default).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportGrowthConfig {
    /// How far outside the support to look each frame (pixels): the growth per frame.
    #[serde(default = "growth_default_margin")]
    pub margin: usize,
    /// Evidence a pixel needs to belong to the support (gray levels).
    #[serde(default = "growth_default_threshold")]
    pub threshold: f32,
    /// Largest evidence one frame gives (gray levels).
    #[serde(default = "growth_default_limit")]
    pub limit: f32,
    /// Forgetting factor of the evidence, in (0, 1].
    #[serde(default = "growth_default_decay")]
    pub decay: f32,
    /// Report the grown support's centre of gravity as the square's centre.
    #[serde(default = "growth_default_recentre")]
    pub recentre: bool,
}

fn growth_default_margin() -> usize {
    SupportGrowth::default().margin
}
fn growth_default_threshold() -> f32 {
    SupportGrowth::default().threshold
}
fn growth_default_limit() -> f32 {
    SupportGrowth::default().limit
}
fn growth_default_decay() -> f32 {
    SupportGrowth::default().decay
}
fn growth_default_recentre() -> bool {
    SupportGrowth::default().recentre
}

impl SupportGrowthConfig {
    /// The library's growth.
    pub fn growth(&self) -> SupportGrowth {
        SupportGrowth {
            margin: self.margin,
            threshold: self.threshold,
            limit: self.limit,
            decay: self.decay,
            recentre: self.recentre,
        }
    }
}

/// The occluder: a still textured rectangle facing the camera, nearer than the square.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OccluderConfig {
    /// Width along x (m).
    pub width: f64,
    /// Height along y (m).
    pub height: f64,
    /// Its centre in the camera's initial frame (m); `z` its distance.
    pub centre: [f64; 3],
    /// Texture.
    pub texture: TextureConfig,
}

/// The robot's rotation loop: processing latency, velocity servo lag and limits (the image
/// rate is `camera.frame_rate`).
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// From the image to the command acting (s).
    pub latency_s: f64,
    /// Time constant of the velocity servo's first-order lag (s).
    pub time_constant_s: f64,
    /// Largest rotational acceleration per axis (deg/s²).
    pub max_acceleration_deg_s2: f64,
    /// Largest rotation rate per axis (deg/s).
    pub max_rate_deg_s: f64,
}

fn default_filter() -> String {
    "colored-noise".into()
}

fn is_default_filter(f: &str) -> bool {
    f == "colored-noise"
}

/// The constant-acceleration coloured-noise filter's parameters (per component).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct KalmanConfig {
    /// `colored-noise` (the paper's) or `adaptive` (the same with innovation-adaptive
    /// covariance).
    #[serde(default = "default_filter", skip_serializing_if = "is_default_filter")]
    pub filter: String,
    /// Threshold on the normalized squared innovation (`adaptive`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub innovation_threshold: Option<f64>,
    /// Compensate with the filter's one-step prediction (`adaptive`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub predict_ahead: bool,
    /// Correlation ρ of the coloured noise.
    pub rho: f64,
    /// Measurement variance σR² ((1/s)²).
    pub sigma_r2: f64,
    /// Coloured-noise variance σQ1² ((1/s)²).
    pub sigma_q1_2: f64,
    /// Rate variance σQ2² ((1/s²)²).
    pub sigma_q2_2: f64,
}

impl KalmanConfig {
    /// The library's parameters.
    pub fn parameters(&self) -> KalmanParameters {
        KalmanParameters {
            rho: self.rho,
            sigma_r2: self.sigma_r2,
            sigma_q1_2: self.sigma_q1_2,
            sigma_q2_2: self.sigma_q2_2,
        }
    }
}

fn velocity_law(c: &RailConfig) -> bool {
    c.control.law == "velocity"
}

impl RailConfig {
    /// Parses and checks a rail scenario file's text (`source` names it in errors).
    pub fn parse(text: &str, source: &str) -> CliResult<Self> {
        let c: RailConfig = parse_located(text, source)?;
        if c.kind != "rail" {
            return Err(CliError::input(source, format!("kind {:?} is not rail", c.kind)));
        }
        check_range(source, "camera.image_size", f64::from(c.camera.image_size), 32.0, 2048.0)?;
        check_range(source, "camera.focal_px", c.camera.focal_px, 10.0, 1e5)?;
        check_range(source, "camera.frame_rate", c.camera.frame_rate, 0.1, 1000.0)?;
        check_range(source, "camera.noise_sigma", c.camera.noise_sigma, 0.0, 50.0)?;
        check_range(source, "object.side", c.object.side, 1e-3, 10.0)?;
        check_range(source, "object.depth", c.object.depth, 0.05, 100.0)?;
        let half = f64::from(c.camera.image_size) / 2.0;
        for (i, o) in c.object.initial_offset_px.iter().enumerate() {
            check_range(source, &format!("object.initial_offset_px[{i}]"), *o, -half, half)?;
        }
        check_range(source, "background.depth", c.background.depth, c.object.depth * 1.01, 1000.0)?;
        check_range(source, "background.tile", c.background.tile, 1e-3, 100.0)?;
        check_range(source, "rail.acceleration", c.rail.acceleration, 1e-3, 100.0)?;
        check_range(source, "rail.iterations", c.rail.iterations as f64, 2.0, 1e6)?;
        check_range(source, "quick_iterations", c.quick_iterations as f64, 2.0, 1e6)?;
        let mut last = 0;
        for (i, &(k, v)) in c.rail.schedule.iter().enumerate() {
            if i > 0 && k <= last {
                return Err(CliError::input(
                    source,
                    format!("`rail.schedule[{i}]`: iterations must increase"),
                ));
            }
            last = k;
            check_range(source, &format!("rail.schedule[{i}] speed"), v, -10.0, 10.0)?;
        }
        check_range(source, "detection.threshold", f64::from(c.detection.threshold), 0.0, 255.0)?;
        check_range(source, "detection.closing_radius", c.detection.closing_radius as f64, 0.0, 32.0)?;
        check_range(source, "detection.support_erosion", c.detection.support_erosion as f64, 0.0, 32.0)?;
        model_kind(&c.motion.model, source)?;
        check_range(source, "motion.levels", c.motion.levels as f64, 1.0, 8.0)?;
        if c.detection.support_transport != "translation" && c.detection.support_transport != "model" {
            return Err(CliError::input(
                source,
                format!(
                    "`detection.support_transport` = {:?}: one of translation, model",
                    c.detection.support_transport
                ),
            ));
        }
        if c.control.law != "velocity" && c.control.law != "acceleration" {
            return Err(CliError::input(
                source,
                format!("`control.law` = {:?}: one of velocity, acceleration", c.control.law),
            ));
        }
        check_range(source, "control.lambda", c.control.lambda, 1e-6, 100.0)?;
        check_range(source, "kalman.rho", c.kalman.rho, 0.0, 0.999)?;
        check_range(source, "kalman.sigma_r2", c.kalman.sigma_r2, 0.0, 1e6)?;
        check_range(source, "kalman.sigma_q1_2", c.kalman.sigma_q1_2, 0.0, 1e6)?;
        check_range(source, "kalman.sigma_q2_2", c.kalman.sigma_q2_2, 0.0, 1e6)?;
        match c.kalman.filter.as_str() {
            "colored-noise" => {
                if c.kalman.innovation_threshold.is_some() || c.kalman.predict_ahead {
                    return Err(CliError::input(
                        source,
                        "`kalman.innovation_threshold` and `kalman.predict_ahead` are for `filter = \"adaptive\"`",
                    ));
                }
            }
            "adaptive" => {
                let Some(t) = c.kalman.innovation_threshold else {
                    return Err(CliError::input(
                        source,
                        "`kalman.filter = \"adaptive\"` needs `innovation_threshold`",
                    ));
                };
                check_range(source, "kalman.innovation_threshold", t, 1.0, 1e6)?;
                if !(velocity_law(&c) && c.control.compensation) {
                    return Err(CliError::input(
                        source,
                        "`kalman.filter = \"adaptive\"` is the velocity law's compensation filter",
                    ));
                }
            }
            other => {
                return Err(CliError::input(
                    source,
                    format!("`kalman.filter` = {other:?}: one of colored-noise, adaptive"),
                ))
            }
        }
        if let Some(o) = &c.occluder {
            check_range(source, "occluder.width", o.width, 1e-3, 10.0)?;
            check_range(source, "occluder.height", o.height, 1e-3, 10.0)?;
            check_range(source, "occluder.centre[0]", o.centre[0], -100.0, 100.0)?;
            check_range(source, "occluder.centre[1]", o.centre[1], -100.0, 100.0)?;
            check_range(source, "occluder.centre[2]", o.centre[2], 0.05, c.object.depth * 0.99)?;
        }
        if let Some(g) = &c.support_growth {
            check_range(source, "support_growth.margin", g.margin as f64, 1.0, 256.0)?;
            check_range(source, "support_growth.threshold", f64::from(g.threshold), 0.0, 255.0)?;
            check_range(source, "support_growth.limit", f64::from(g.limit), 0.0, 255.0)?;
            check_range(source, "support_growth.decay", f64::from(g.decay), 1e-3, 1.0)?;
        }
        if let Some(r) = &c.robot {
            check_range(source, "robot.latency_s", r.latency_s, 0.0, 10.0)?;
            check_range(source, "robot.time_constant_s", r.time_constant_s, 0.0, 10.0)?;
            check_range(source, "robot.max_acceleration_deg_s2", r.max_acceleration_deg_s2, 1e-3, 1e6)?;
            check_range(source, "robot.max_rate_deg_s", r.max_rate_deg_s, 1e-3, 1e5)?;
        }
        Ok(c)
    }

    /// The library's configuration: textures loaded (image files relative to the scenario
    /// file `source`), the tracker and the law from their sections.
    pub fn to_library(&self, source: &str) -> CliResult<rail::RailConfig> {
        let size = self.camera.image_size;
        let c = (f64::from(size) - 1.0) / 2.0;
        let camera = CameraIntrinsics::new(self.camera.focal_px, self.camera.focal_px, c, c, size, size)?;
        let mut motion = MotionConfig::new(model_kind(&self.motion.model, source)?);
        motion.levels = self.motion.levels;
        let velocity = self.control.law == "velocity";
        let tracker = TrackerConfig {
            motion,
            detection: DetectionParameters {
                threshold: self.detection.threshold,
                closing_radius: self.detection.closing_radius,
                fill_holes: true,
                min_area: self.detection.min_area,
            },
            // The paper's rail moves 1-2 px a frame at detection: confirm within 2 px.
            confirmation_distance: Some(2.0),
            support_erosion: self.detection.support_erosion,
            rotation_curvature_correction: self.motion.rotation_curvature_correction,
            support_growth: self.support_growth.map(|g| g.growth()),
            half_displacement_correction: self.detection.half_displacement_correction,
            refinement: self.detection.refine_region.then(RegionRefinement::default),
            support_transport: if self.detection.support_transport == "model" {
                SupportTransport::Model
            } else {
                SupportTransport::Translation
            },
            // The velocity law compensates with the tracker's filtered object motion; the
            // acceleration law filters its own measurement.
            filter: match (velocity && self.control.compensation, self.kalman.innovation_threshold) {
                (false, _) => ObjectMotionFilter::None,
                (true, Some(threshold)) if self.kalman.filter == "adaptive" => ObjectMotionFilter::Adaptive {
                    parameters: self.kalman.parameters(),
                    threshold,
                    predict_ahead: self.kalman.predict_ahead,
                },
                (true, _) => ObjectMotionFilter::ColoredNoise(self.kalman.parameters()),
            },
            ..TrackerConfig::default()
        };
        let law = if velocity {
            RailLaw::Velocity { lambda: self.control.lambda }
        } else {
            RailLaw::Acceleration { lambda: self.control.lambda, filter: self.kalman.parameters() }
        };
        Ok(rail::RailConfig {
            camera,
            frame_rate: self.camera.frame_rate,
            noise_sigma: self.camera.noise_sigma,
            object_side: self.object.side,
            object_depth: self.object.depth,
            initial_offset_px: self.object.initial_offset_px,
            object_texture: texture(&self.object.texture, source, "object.texture")?,
            background_depth: self.background.depth,
            background_tile: self.background.tile,
            background_texture: texture(&self.background.texture, source, "background.texture")?,
            rail: rail::RailMotion {
                acceleration: self.rail.acceleration,
                schedule: self.rail.schedule.clone(),
                iterations: self.rail.iterations,
            },
            tracker,
            law,
            robot: self.robot.map(|r| rail::RobotTiming {
                latency: r.latency_s,
                time_constant: r.time_constant_s,
                max_acceleration: r.max_acceleration_deg_s2.to_radians(),
                max_rate: r.max_rate_deg_s.to_radians(),
            }),
            occluder: match &self.occluder {
                Some(o) => Some(rail::Occluder {
                    width: o.width,
                    height: o.height,
                    centre: o.centre,
                    texture: texture(&o.texture, source, "occluder.texture")?,
                }),
                None => None,
            },
        })
    }
}

/// A whole run, with the camera views kept on the way.
pub struct RailRun {
    /// Per-iteration records.
    pub records: Vec<RailRecord>,
    /// Iteration of the detection.
    pub detected_at: Option<usize>,
    /// A few images with the support and the estimate drawn, RGB, `(iteration, w, h, rgb)`.
    pub frames: Vec<(usize, u32, u32, Vec<u8>)>,
}

/// The camera view with the support (green tint), the estimated centre (red cross) and the
/// image centre (blue cross).
pub fn annotated_frame(sim: &RailSimulation) -> (u32, u32, Vec<u8>) {
    let (w, h, mut rgb) = view_with_support(sim.image(), sim.tracker().support());
    let (wu, hu) = (w as usize, h as usize);
    if let Some(e) = sim.tracker().centre() {
        draw_cross(&mut rgb, wu, hu, e.u, e.v, [230, 30, 30]);
    }
    let camera = sim.camera();
    draw_cross(&mut rgb, wu, hu, camera.u0(), camera.v0(), [30, 30, 230]);
    (w, h, rgb)
}

/// Runs the simulation for `iterations`, keeping annotated frames at `frame_at`, every
/// image recorded for Foxglove into `mcap` if given.
pub fn simulate(
    config: &RailConfig,
    source: &str,
    seed: u64,
    iterations: usize,
    frame_at: &[usize],
    mcap: Option<&std::path::Path>,
) -> CliResult<RailRun> {
    let mut frames = Vec::new();
    let mut recorder = crate::foxglove::open(mcap, None)?;
    let mut failed = None;
    let run = rail::simulate(&config.to_library(source)?, seed, iterations, |sim, r| {
        if frame_at.contains(&r.iteration) {
            let (w, h, rgb) = annotated_frame(sim);
            frames.push((r.iteration, w, h, rgb));
        }
        if let (Some(recorder), None) = (&mut recorder, &failed) {
            failed = record_frame(recorder, sim, r).err();
        }
    })
    .map_err(|e| CliError::Run(format!("{source}: {e}")))?;
    if let Some(e) = failed {
        return Err(e);
    }
    crate::foxglove::finish(recorder)?;
    Ok(RailRun { records: run.records, detected_at: run.detected_at, frames })
}

/// One iteration for Foxglove: the camera's image, the support and the estimated centre,
/// `rail.csv`'s columns as the numbers (non-finite ones left out).
fn record_frame(
    recorder: &mut crate::foxglove::Recorder,
    sim: &RailSimulation,
    r: &RailRecord,
) -> CliResult<()> {
    use crate::foxglove::{Annotations, Calibration, FrameNumbers, Point};
    let tracker = sim.tracker();
    let centre = tracker.centre().filter(|_| r.tracking);
    let state = if r.tracking { "tracking" } else { "detecting" };
    let mut numbers = FrameNumbers {
        frame: r.iteration as u64,
        time: r.time,
        state: state.into(),
        state_code: i32::from(r.tracking),
        centre: centre.map(|c| Point { x: c.u, y: c.v }),
        support_area: tracker.support().map(|m| m.as_slice().iter().filter(|&&b| b).count() as u64),
        ..Default::default()
    };
    for (name, value) in HEADER.iter().zip(row(r)) {
        if value.is_finite() {
            numbers.extra.insert((*name).to_string(), value);
        }
    }
    let annotations = Annotations {
        outline: if r.tracking {
            tracker.support().map(vservo_foxglove::support_outline).unwrap_or_default()
        } else {
            Vec::new()
        },
        centre: centre.map(|c| (c.u, c.v)),
        text: state.into(),
    };
    recorder
        .frame(r.time, sim.image(), &numbers, &annotations, &Calibration::from_intrinsics(sim.camera()))
        .map_err(crate::foxglove::error)
}

/// The columns of `rail.csv`.
const HEADER: [&str; 19] = [
    "iteration",
    "time_s",
    "rail_speed_m_s",
    "tracking",
    "true_x_px",
    "true_y_px",
    "est_x_px",
    "est_y_px",
    "omega_x_deg_s",
    "omega_y_deg_s",
    "omega_dot_x_deg_s2",
    "omega_dot_y_deg_s2",
    "a1_px_s",
    "a4_px_s",
    "object_motion_x_px_s",
    "object_motion_y_px_s",
    "support_share",
    "occluded_share",
    "iteration_ms",
];

/// One row of `rail.csv`.
fn row(r: &RailRecord) -> Vec<f64> {
    vec![
        r.iteration as f64,
        r.time,
        r.rail_speed,
        f64::from(u8::from(r.tracking)),
        r.true_x_px,
        r.true_y_px,
        r.est_x_px,
        r.est_y_px,
        r.omega_x_deg,
        r.omega_y_deg,
        r.omega_dot_x_deg,
        r.omega_dot_y_deg,
        r.a1_px_s,
        r.a4_px_s,
        r.object_motion_x_px_s,
        r.object_motion_y_px_s,
        r.support_share,
        r.occluded_share,
        r.iteration_ms,
    ]
}

/// `v` as JSON, for summary.json.
fn json_value(v: impl serde::Serialize) -> CliResult<serde_json::Value> {
    serde_json::to_value(v).map_err(|e| CliError::Run(e.to_string()))
}

fn opt(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

/// The label of the count of runs that lost the track: summed over runs, not a median.
const LOST_RUNS: &str = "lost runs";

/// The rows of one run's table: the labels every rail-type run shares (so that runs compare),
/// then the law's own.
pub fn table(config: &RailConfig, run: &RailRun) -> Vec<Metric> {
    let m = velocity_metrics(&config.rail.schedule, &run.records, run.detected_at);
    let mut metrics = vec![
        Metric::new("max |estimated - true centre|", m.max_estimation_error_px, Some("< 0.5"), "px"),
        Metric::new("RMS |estimated - true centre|", m.rms_estimation_error_px, None, "px"),
        Metric::new("overrun at 8 cm/s starts/stops", opt(m.overrun_slow_px), Some("~10"), "px"),
        Metric::new("absorbed in (8 cm/s)", opt(m.absorb_slow_iterations), Some("~20"), "iterations"),
        Metric::new("overrun at 30 cm/s starts/stops", opt(m.overrun_fast_px), Some("~25"), "px"),
        Metric::new("absorbed in (30 cm/s)", opt(m.absorb_fast_iterations), Some("~50"), "iterations"),
        Metric::new("steady RMS |true centre - image centre|", opt(m.steady_rms_px), None, "px"),
        Metric::new(LOST_RUNS, f64::from(u8::from(m.lost)), None, "runs"),
        Metric::new("iteration time (median)", m.iteration_ms_median, None, "ms"),
    ];
    if config.occluder.is_some() {
        let hidden: Vec<f64> = run.records.iter().map(|r| r.occluded_share).collect();
        metrics.push(Metric::new(
            "largest share of the square hidden",
            hidden.iter().copied().fold(0.0, f64::max) * 100.0,
            None,
            "%",
        ));
        metrics.push(Metric::new(
            "iterations with over 10 % of the square hidden",
            hidden.iter().filter(|&&h| h > 0.1).count() as f64,
            None,
            "iterations",
        ));
    }
    if config.control.law == "acceleration" {
        let a = acceleration_metrics(&config.rail.schedule, &run.records, run.detected_at);
        let papers = ["1-2", "10-15"];
        for (i, d) in a.drift_during_stops_px.iter().enumerate() {
            let label = format!("drift during stop {}", i + 1);
            metrics.push(Metric::new(label, *d, papers.get(i).copied(), "px"));
        }
        for (i, d) in a.drift_at_stops_px.iter().enumerate() {
            let label = format!("displacement since detection, end of stop {}", i + 1);
            metrics.push(Metric::new(label, *d, None, "px"));
        }
        metrics.push(Metric::new(
            "(a1, a4) back under 5 px/s for good after a change",
            opt(a.settle_iterations),
            Some("~100"),
            "iterations",
        ));
        metrics.push(Metric::new(
            "changes followed by the next before (a1, a4) settle",
            a.unsettled_changes as f64,
            None,
            "changes",
        ));
        metrics.push(Metric::new(
            "final distance from the image centre",
            a.final_distance_from_centre_px,
            Some("not centred"),
            "px",
        ));
    } else {
        metrics.extend([
            Metric::new("detected centre of gravity - true centre", m.detection_offset_px, None, "px"),
            Metric::new("max error of the integrated displacement", m.max_displacement_error_px, None, "px"),
            Metric::new("initial distance from the centre", m.initial_error_px, Some("~40"), "px"),
            Metric::new(
                "iterations to bring the estimated centre within 1 px",
                m.iterations_to_centre_estimated.map_or(f64::NAN, |v| v as f64),
                Some("< 40"),
                "iterations",
            ),
            Metric::new(
                "iterations to bring the true centre within 1 px",
                m.iterations_to_centre.map_or(f64::NAN, |v| v as f64),
                None,
                "iterations",
            ),
            Metric::new("rotation to follow 8 cm/s", opt(m.rotation_slow_deg_s), Some("~4"), "deg/s"),
            Metric::new("peak rotation at 30 cm/s", opt(m.rotation_fast_peak_deg_s), Some("~15"), "deg/s"),
        ]);
    }
    metrics
}

/// The table over several runs: each row's median over the runs where it is measured (the
/// lost runs summed).
pub fn median_table(per_run: &[Vec<Metric>]) -> Vec<Metric> {
    let Some(first) = per_run.first() else { return Vec::new() };
    first
        .iter()
        .map(|row| {
            let values: Vec<f64> = per_run
                .iter()
                .filter_map(|t| t.iter().find(|m| m.label == row.label))
                .map(|m| m.ours)
                .filter(|v| v.is_finite())
                .collect();
            let ours = if row.label == LOST_RUNS {
                values.iter().sum()
            } else {
                batch::quantiles(&values).map_or(f64::NAN, |q| q.0)
            };
            Metric { ours, ..row.clone() }
        })
        .collect()
}

impl Runner for RailRunner {
    fn kind(&self) -> &'static str {
        "rail"
    }

    fn run(&self, name: &str, text: &str, source: &str, options: &RunOptions) -> CliResult<Outcome> {
        let config = RailConfig::parse(text, source)?;
        let iterations = options.iterations(config.rail.iterations, config.quick_iterations);
        let strip_at: Vec<usize> =
            [0.05, 0.3, 0.55, 0.8].iter().map(|f| (f * iterations as f64) as usize + 5).collect();
        // The animated view: one frame every ANIMATION_STEP iterations, plus the strip's.
        let mut frame_at: Vec<usize> = (1..iterations).step_by(ANIMATION_STEP).collect();
        frame_at.extend(&strip_at);
        // Run 0 keeps the frames and gives the figures; the table is the median over the runs.
        let runs = options.runs.max(1);
        let mut all = batch::run_seeds(runs, options.seed, options.progress, name, |seed| {
            let at: &[usize] = if seed == options.seed { &frame_at } else { &[] };
            let mcap = options
                .mcap
                .as_ref()
                .filter(|_| seed == options.seed)
                .map(|d| d.join(format!("{name}.mcap")));
            simulate(&config, source, seed, iterations, at, mcap.as_deref())
        })?;
        if let Some(i) = all.iter().position(|r| r.detected_at.is_none()) {
            return Err(CliError::Run(format!(
                "{name}: the moving object was never detected (seed {})",
                options.seed + i as u64
            )));
        }
        let per_run: Vec<Vec<Metric>> = all.iter().map(|r| table(&config, r)).collect();
        let mut run = all.swap_remove(0);
        let animation: Vec<(usize, u32, u32, Vec<u8>)> =
            run.frames.iter().filter(|f| (f.0 - 1) % ANIMATION_STEP == 0).cloned().collect();
        run.frames.retain(|f| strip_at.contains(&f.0));
        let dir = &options.out_dir;
        let rows: Vec<Vec<f64>> = run.records.iter().map(row).collect();
        write_csv(&dir.join("rail.csv"), &HEADER, &rows)?;
        let tracked: Vec<&RailRecord> = run.records.iter().filter(|r| r.tracking).collect();
        let pts = |f: &dyn Fn(&RailRecord) -> f64| -> Vec<(f64, f64)> {
            tracked.iter().map(|r| (r.iteration as f64, f(r))).collect()
        };
        let mut figures = Vec::new();
        let chart =
            |title, y_label| Chart { title, x_label: "iteration", y_label, equal_axes: false, y_down: false };
        figures.push(Figure::chart(
            dir,
            "centre",
            &chart(
                "Object centre in the image (true solid, estimated dashed)",
                "pixels from the image centre",
            ),
            &[
                Series::line("true x", pts(&|r| r.true_x_px)),
                Series::line("true y", pts(&|r| r.true_y_px)),
                Series::dashed("estimated x", pts(&|r| r.est_x_px)),
                Series::dashed("estimated y", pts(&|r| r.est_y_px)),
            ],
            "Object centre in the image (paper Fig. 4 / 9)",
        )?);
        figures.push(Figure::chart(
            dir,
            "estimation_error",
            &chart("Estimated minus true centre", "pixels"),
            &[
                Series::line("x", pts(&|r| r.est_x_px - r.true_x_px)),
                Series::line("y", pts(&|r| r.est_y_px - r.true_y_px)),
            ],
            "Estimated minus true centre (paper Fig. 3)",
        )?);
        figures.push(Figure::chart(
            dir,
            "rotation",
            &chart("Commanded camera rotation", "deg/s"),
            &[Series::line("ωx", pts(&|r| r.omega_x_deg)), Series::line("ωy", pts(&|r| r.omega_y_deg))],
            "Commanded rotation (paper Fig. 5)",
        )?);
        let acceleration = config.control.law == "acceleration";
        if acceleration {
            figures.push(Figure::chart(
                dir,
                "constant_terms",
                &chart("Image velocity of the object (a1, a4)", "px/s"),
                &[Series::line("a1", pts(&|r| r.a1_px_s)), Series::line("a4", pts(&|r| r.a4_px_s))],
                "(a1, a4) (paper Fig. 7)",
            )?);
            figures.push(Figure::chart(
                dir,
                "angular_acceleration",
                &chart("Commanded angular acceleration", "deg/s²"),
                &[
                    Series::line("ω̇x", pts(&|r| r.omega_dot_x_deg)),
                    Series::line("ω̇y", pts(&|r| r.omega_dot_y_deg)),
                ],
                "Angular acceleration (paper Fig. 8)",
            )?);
        }
        if let Some(&(_, w, h, _)) = animation.first() {
            // Half size keeps the page light: the texture does not compress.
            let frames: Vec<Vec<u8>> = animation.iter().map(|f| half_size_rgb(w, h, &f.3)).collect();
            let (w, h) = (w / 2, h / 2);
            // Ten iterations of the loop (0.4 s at 25 images/s) shown in 0.2 s: twice real time.
            save_rgb_gif(&dir.join("camera.gif"), w, h, &frames, 200 * ANIMATION_STEP as u32 / 10)?;
            figures.push(Figure {
                file: "camera.gif".into(),
                caption: format!(
                    "The camera's view, one image in {ANIMATION_STEP}, twice real time (support green, estimate red, image centre blue)"
                ),
            });
        }
        if let Some((w, h, rgb)) = frame_strip(&run.frames) {
            save_rgb_png(&dir.join("frames.png"), w, h, rgb)?;
            let its: Vec<String> = run.frames.iter().map(|f| f.0.to_string()).collect();
            figures.push(Figure {
                file: "frames.png".into(),
                caption: format!(
                    "Camera view at iterations {} (support green, estimate red, image centre blue)",
                    its.join(", ")
                ),
            });
        }
        let tracking = json_value(velocity_metrics(&config.rail.schedule, &run.records, run.detected_at))?;
        let summary = if acceleration {
            let mut m =
                json_value(acceleration_metrics(&config.rail.schedule, &run.records, run.detected_at))?;
            m["tracking"] = tracking;
            m
        } else {
            tracking
        };
        let metrics = median_table(&per_run);
        let summary = serde_json::json!({
            "detected_at_iteration": run.detected_at,
            "iterations": iterations,
            "law": config.control.law,
            "model": config.motion.model,
            "kalman": config.kalman,
            "metrics": summary,
        });
        let mut summary = summary;
        if let Some(robot) = config.robot {
            summary["robot"] = json_value(robot)?;
        }
        if runs > 1 {
            summary["runs"] = runs.into();
            summary["table"] = json_value(&metrics)?;
            // The worst run of each row, beside the median.
            let largest: serde_json::Map<String, serde_json::Value> = metrics
                .iter()
                .map(|m| {
                    let values = per_run.iter().filter_map(|t| t.iter().find(|r| r.label == m.label));
                    let max = values.map(|r| r.ours).filter(|v| v.is_finite()).fold(f64::NAN, f64::max);
                    (m.label.clone(), max.into())
                })
                .collect();
            summary["table_largest"] = largest.into();
        }
        // A figure this run cannot measure (too short, as with --quick) is left out.
        let metrics: Vec<Metric> = metrics.into_iter().filter(|m| m.ours.is_finite()).collect();
        Ok(Outcome {
            name: name.to_string(),
            title: config.title.clone(),
            metrics,
            figures,
            files: vec!["rail.csv".into()],
            summary,
        })
    }
}

/// `vservo bench` case `loop/rail`: one whole tracking iteration of the built-in scenario
/// (render 256×256, motion estimate over the support, integration, filter, law), from the
/// first tracked iteration on.
pub fn bench_cases() -> Vec<BenchCase> {
    let source = "built-in rail.toml";
    let config = RailConfig::parse(include_str!("../../scenarios/rail.toml"), source)
        .and_then(|c| c.to_library(source))
        .expect("built-in scenario");
    let fresh = move || -> RailSimulation {
        let mut sim = RailSimulation::new(config.clone(), 1).expect("built-in scenario");
        while !sim.tracking() {
            sim.step().expect("built-in scenario detects the object");
        }
        sim
    };
    let mut sim = fresh();
    vec![BenchCase::new("loop/rail", move || {
        // Start again before the schedule runs out, so every sample is a tracking iteration.
        if sim.iteration() + 2 >= sim.config().rail.iterations {
            sim = fresh();
        }
        sim.step().expect("tracking iteration");
    })]
}
