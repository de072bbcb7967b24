//! Scenario `align` (Crétual & Chaumette 1998 Sec. 4, SPEC section 8): bringing the image plane parallel to a
//! textured plane from the quadratic terms of its estimated image motion, while keeping the
//! initial image centre fixed by open-loop or closed-loop fixation. Rendered images only.

use serde::{Deserialize, Serialize};
use vservo::camera::CameraIntrinsics;
use vservo::simulation::align::{self, AlignRecord, AlignSimulation, Fixation};

use super::schema::{model_kind, texture, TextureConfig};
use crate::bench::BenchCase;
use crate::error::{CliError, CliResult};
use crate::output::{draw_cross, frame_strip, write_csv};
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

    /// The library's configuration, the texture loaded (an image file relative to the
    /// scenario file `source`).
    pub fn to_library(&self, source: &str) -> CliResult<align::AlignConfig> {
        let size = self.camera.image_size;
        let c = (f64::from(size) - 1.0) / 2.0;
        Ok(align::AlignConfig {
            camera: CameraIntrinsics::new(self.camera.focal_px, self.camera.focal_px, c, c, size, size)?,
            noise_sigma: self.camera.noise_sigma,
            plane_distance: self.plane.distance,
            angle_x_deg: self.plane.angle_x_deg,
            angle_y_deg: self.plane.angle_y_deg,
            tile: self.plane.tile,
            texture: texture(&self.plane.texture, source, "plane.texture")?,
            levels: self.motion.levels,
            lambda: self.control.lambda,
            period: self.control.period,
            approach_speed: self.control.approach_speed,
            settle_iterations: self.control.settle_iterations,
            tolerance_deg: self.control.tolerance_deg,
        })
    }
}

/// The outcome of one fixation, with the first and last camera views.
pub struct AlignRun {
    /// Steps.
    pub records: Vec<AlignRecord>,
    /// Step from which both angular errors stayed under the tolerance, if they did.
    pub aligned_at: Option<usize>,
    /// Frames `(step, w, h, rgb)`.
    pub frames: Vec<(usize, u32, u32, Vec<u8>)>,
}

/// The camera view with the true initial centre (red) and the image centre (blue).
fn annotated_frame(sim: &AlignSimulation) -> CliResult<(usize, u32, u32, Vec<u8>)> {
    let image = sim.image();
    let (w, h) = image.dimensions();
    let mut rgb: Vec<u8> = image.as_slice().iter().flat_map(|&g| [g, g, g]).collect();
    let q = sim.initial_centre()?;
    draw_cross(&mut rgb, w, h, q.u, q.v, [230, 30, 30]);
    let camera = sim.camera();
    draw_cross(&mut rgb, w, h, camera.u0(), camera.v0(), [30, 30, 230]);
    Ok((sim.iteration(), w as u32, h as u32, rgb))
}

/// One step for Foxglove: the camera's image, the true initial centre drawn, `align_*.csv`'s
/// columns as the numbers (non-finite ones left out), at the step's time.
fn record_frame(
    recorder: &mut crate::foxglove::Recorder,
    sim: &AlignSimulation,
    r: &AlignRecord,
    period: f64,
) -> CliResult<()> {
    use crate::foxglove::{Annotations, Calibration, FrameNumbers, Point};
    let q = sim.initial_centre()?;
    let time = r.iteration as f64 * period;
    let mut numbers = FrameNumbers {
        frame: r.iteration as u64,
        time,
        state: "tracking".into(),
        state_code: 1,
        centre: Some(Point { x: q.u, y: q.v }),
        ..Default::default()
    };
    for (name, value) in HEADER.iter().zip(row(r)) {
        if value.is_finite() {
            numbers.extra.insert((*name).to_string(), value);
        }
    }
    let text =
        format!("step {}: angular error ({:.2}, {:.2}) deg", r.iteration, r.angle_x_deg, r.angle_y_deg);
    let annotations = Annotations { outline: Vec::new(), centre: Some((q.u, q.v)), text };
    recorder
        .frame(time, sim.image(), &numbers, &annotations, &Calibration::from_intrinsics(sim.camera()))
        .map_err(crate::foxglove::error)
}

/// Runs one fixation until aligned (plus the settle steps) or `max` steps.
pub fn simulate(
    config: &align::AlignConfig,
    fixation: Fixation,
    depth_error: f64,
    seed: u64,
    max: usize,
    mcap: Option<&std::path::Path>,
) -> CliResult<AlignRun> {
    let mut sim = AlignSimulation::new(config.clone(), fixation, depth_error, seed)?;
    let first = annotated_frame(&sim)?;
    let mut recorder = crate::foxglove::open(mcap, None)?;
    let mut failed = None;
    let run = sim
        .run_observed(max, |sim, r| {
            if let (Some(recorder), None) = (&mut recorder, &failed) {
                failed = record_frame(recorder, sim, r, config.period).err();
            }
        })
        .map_err(|e| CliError::Run(e.to_string()))?;
    if let Some(e) = failed {
        return Err(e);
    }
    crate::foxglove::finish(recorder)?;
    let last = annotated_frame(&sim)?;
    Ok(AlignRun { records: run.records, aligned_at: run.aligned_at, frames: vec![first, last] })
}

/// Figures of one fixation.
#[derive(Debug, Clone, Serialize)]
pub struct AlignMetrics {
    /// Which fixation (`"Open"` or `"Closed"` in summary.json).
    #[serde(serialize_with = "fixation_variant")]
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

fn fixation_variant<S: serde::Serializer>(f: &Fixation, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(match f {
        Fixation::Open => "Open",
        Fixation::Closed => "Closed",
    })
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

/// The columns of `align_*.csv`.
const HEADER: [&str; 15] = [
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

/// One row of `align_*.csv`.
fn row(r: &AlignRecord) -> Vec<f64> {
    vec![
        r.iteration as f64,
        r.angle_x_deg,
        r.angle_y_deg,
        r.drift_x_px,
        r.drift_y_px,
        r.est_drift_x_px,
        r.est_drift_y_px,
        r.a1_px_s,
        r.a4_px_s,
        r.e1,
        r.e2,
        r.e1_true,
        r.e2_true,
        r.depth,
        r.iteration_ms,
    ]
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
        let library = config.to_library(source)?;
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
            let stem = format!("{}_depth{:.0}pct", fixation.stem(), depth_error * 100.0);
            let mcap = options.mcap.as_ref().map(|d| d.join(format!("{name}_{stem}.mcap")));
            let run = simulate(&library, fixation, depth_error, options.seed, max, mcap.as_deref())?;
            let label = format!("{}, depth error {:+.0} %", fixation.name(), depth_error * 100.0);
            let rows: Vec<Vec<f64>> = run.records.iter().map(row).collect();
            write_csv(&dir.join(format!("align_{stem}.csv")), &HEADER, &rows)?;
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
pub fn bench_cases() -> Vec<BenchCase> {
    let source = "built-in align.toml";
    let config = AlignConfig::parse(include_str!("../../scenarios/align.toml"), source)
        .and_then(|c| c.to_library(source))
        .expect("built-in scenario");
    let fresh =
        move || AlignSimulation::new(config.clone(), Fixation::Closed, 0.0, 1).expect("built-in scenario");
    let mut sim = fresh();
    vec![BenchCase::new("loop/align", move || {
        // Start again well before the camera reaches the plane.
        if sim.iteration() >= 40 {
            sim = fresh();
        }
        sim.step().expect("control step");
    })]
}
