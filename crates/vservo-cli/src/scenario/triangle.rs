//! The `triangle` scenario (Firouzi & Najjaran 2010, Sec. V): Table 1 and the paper's
//! figures, over seeded batches, with and without image noise.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Point3, Vector2};
use serde::Deserialize;
use serde_json::json;
use vservo::estimation::depth_motion::EstimatorStructure;
use vservo::estimation::ImageMotionMode;
use vservo::simulation::triangle::{median, DepthCalibration, GAUSSIAN_COVERAGE};
use vservo::simulation::{ActiveDepth, Condition, RunRecord, TriangleConfig, CONDITIONS};

use crate::bench::BenchCase;
use crate::error::{CliError, CliResult};
use crate::output::finite_or_null;
use crate::plot::{Chart, Series};
use crate::scenario::{
    batch, check_range, parse_located, triangle_head, Figure, Metric, Outcome, RunOptions, Runner,
};

/// The runner of `kind = "triangle"`.
pub struct TriangleRunner;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EstimatorFile {
    window: usize,
    structure: String,
    image_motion: String,
    motion_change_sigma: f64,
    motion_jump_sigma: f64,
    depth_min: f64,
    depth_max: f64,
    max_relative_range_sigma: f64,
    max_motion_sigma: f64,
    hold_unobservable_depth: bool,
    relinearize_run: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActiveDepthFile {
    enabled: bool,
    offset: f64,
    trigger_relative_sigma: f64,
    dither_period: usize,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TriangleFile {
    #[allow(dead_code)]
    kind: String,
    samples: usize,
    samples_per_side: usize,
    corners: [[f64; 3]; 3],
    velocity_noise: f64,
    l1: f64,
    l2: f64,
    initial_joints: [f64; 2],
    gain: f64,
    depth_guess: f64,
    rate_limit: f64,
    field_of_view: f64,
    image_noise: f64,
    estimator: EstimatorFile,
    active_depth: ActiveDepthFile,
    // Read, with their checks, by `triangle_head::setup`.
    #[allow(dead_code)]
    #[serde(default)]
    head: Option<String>,
    #[allow(dead_code)]
    #[serde(default)]
    sample_period: Option<f64>,
}

/// The typed configuration of a scenario file, ranges checked; `Some` active depth when
/// enabled.
fn config_from(
    text: &str,
    source: &str,
    image_noise: Option<f64>,
) -> CliResult<(TriangleConfig, Option<ActiveDepth>)> {
    let f: TriangleFile = parse_located(text, source)?;
    let r = |key: &str, v: f64, lo: f64, hi: f64| check_range(source, key, v, lo, hi);
    if !(1..=100_000).contains(&f.samples) {
        return Err(CliError::input(
            source,
            format!("`samples` = {} is out of range (1 to 100000)", f.samples),
        ));
    }
    if !(1..=100_000).contains(&f.samples_per_side) {
        return Err(CliError::input(source, "`samples_per_side` is out of range (1 to 100000)"));
    }
    if !(3..=200).contains(&f.estimator.window) {
        return Err(CliError::input(source, "`estimator.window` is out of range (3 to 200)"));
    }
    for c in f.corners.iter().flatten() {
        r("corners", *c, -1e6, 1e6)?;
    }
    r("velocity_noise", f.velocity_noise, 0.0, 1.0)?;
    r("l1", f.l1, 1e-6, 1e6)?;
    r("l2", f.l2, 1e-6, 1e6)?;
    r("initial_joints", f.initial_joints[0], -10.0, 10.0)?;
    r("initial_joints", f.initial_joints[1], -10.0, 10.0)?;
    r("gain", f.gain, 1e-6, 1.999)?;
    r("depth_guess", f.depth_guess, 1e-6, 1e6)?;
    r("rate_limit", f.rate_limit, 1e-6, 10.0)?;
    r("field_of_view", f.field_of_view, 1e-3, 100.0)?;
    let noise = image_noise.unwrap_or(f.image_noise);
    r("image_noise", noise, 0.0, 1.0)?;
    let e = &f.estimator;
    r("estimator.motion_change_sigma", e.motion_change_sigma, 0.0, 10.0)?;
    r("estimator.motion_jump_sigma", e.motion_jump_sigma, 0.0, 10.0)?;
    r("estimator.depth_min", e.depth_min, 1e-6, 1e6)?;
    r("estimator.depth_max", e.depth_max, e.depth_min, 1e6)?;
    r("estimator.max_relative_range_sigma", e.max_relative_range_sigma, 1e-6, 100.0)?;
    r("estimator.max_motion_sigma", e.max_motion_sigma, 1e-9, 1e3)?;
    let structure = match e.structure.as_str() {
        "bearing_filter" => EstimatorStructure::BearingFilter,
        "window_least_squares" => EstimatorStructure::WindowLeastSquares,
        other => {
            return Err(CliError::input(
                source,
                format!("`estimator.structure` = `{other}` (one of: bearing_filter, window_least_squares)"),
            ))
        }
    };
    let image_motion = match e.image_motion.as_str() {
        "fused" => ImageMotionMode::Fused,
        "spatial" => ImageMotionMode::Spatial,
        "image" => ImageMotionMode::Image,
        other => {
            return Err(CliError::input(
                source,
                format!("`estimator.image_motion` = `{other}` (one of: fused, spatial, image)"),
            ))
        }
    };
    let a = &f.active_depth;
    r("active_depth.offset", a.offset, -f.field_of_view, f.field_of_view)?;
    r("active_depth.trigger_relative_sigma", a.trigger_relative_sigma, 1e-6, 100.0)?;
    let active = a.enabled.then_some(ActiveDepth {
        offset: a.offset,
        trigger_relative_sigma: a.trigger_relative_sigma,
        dither_period: (a.dither_period > 0).then_some(a.dither_period),
    });
    let mut c = TriangleConfig::paper();
    c.samples = f.samples;
    c.samples_per_side = f.samples_per_side;
    c.corners = f.corners.map(|p| Point3::new(p[0], p[1], p[2]));
    c.velocity_noise = f.velocity_noise;
    c.l1 = f.l1;
    c.l2 = f.l2;
    c.initial_joints = Vector2::new(f.initial_joints[0], f.initial_joints[1]);
    c.gain = f.gain;
    c.depth_guess = f.depth_guess;
    c.rate_limit = f.rate_limit;
    c.field_of_view = f.field_of_view;
    c.image_noise = noise;
    c.estimator.window = e.window;
    c.estimator.structure = structure;
    c.estimator.image_motion = image_motion;
    c.estimator.motion_change_sigma = e.motion_change_sigma;
    c.estimator.motion_jump_sigma = e.motion_jump_sigma;
    c.estimator.depth_min = e.depth_min;
    c.estimator.depth_max = e.depth_max;
    c.estimator.max_relative_range_sigma = e.max_relative_range_sigma;
    c.estimator.max_motion_sigma = e.max_motion_sigma;
    c.estimator.hold_unobservable_depth = e.hold_unobservable_depth;
    c.estimator.relinearize_run = e.relinearize_run;
    c.validate().map_err(|err| CliError::input(source, err))?;
    Ok((c, active))
}

/// Seeds the depth's calibration rows and reliability figure are pooled over, at least (in
/// simulation): one run's depth errors are correlated along its path, so one run alone is no
/// test of the reported σ against the Gaussian's coverage; 100 seeds are (the library's
/// `assert_calibrated` tests). Their cost in `vservo run`: 13 s of CPU in release (measured, see
/// BENCHMARKS.md), spread over the cores.
pub const CALIBRATION_SEEDS: usize = 100;

/// The sample the calibration figures start at (the estimator's start-up excluded).
const CALIBRATION_FROM: usize = 100;

/// One row of the results: a condition's runs.
struct ConditionRuns {
    name: String,
    paper: Option<f64>,
    /// Every seed's run: the first `table` are Table 1's, all of them the calibration's.
    runs: Vec<RunRecord>,
    /// How many of `runs` Table 1's rows (MSE, ratios, lost runs) are computed over.
    table: usize,
}

impl ConditionRuns {
    fn mse(&self) -> Vec<f64> {
        self.runs[..self.table].iter().map(RunRecord::mse).collect()
    }
    fn kept(&self) -> Vec<f64> {
        self.mse().into_iter().filter(|m| m.is_finite()).collect()
    }
    fn lost(&self) -> usize {
        self.runs[..self.table].iter().filter(|r| r.lost.is_some()).count()
    }
    /// Lost runs among all the calibration's seeds.
    fn lost_pooled(&self) -> usize {
        self.runs.iter().filter(|r| r.lost.is_some()).count()
    }
    fn depth_rel_error_median(&self) -> f64 {
        let all: Vec<f64> =
            self.runs.iter().flat_map(|r| r.depth_relative_errors(CALIBRATION_FROM)).collect();
        median(&all)
    }
    /// The depth's calibration, pooled over all the seeds, samples from 100 on.
    fn calibration(&self) -> DepthCalibration {
        DepthCalibration::of(self.runs.iter().flat_map(|r| r.samples.iter().skip(CALIBRATION_FROM)))
    }
}

/// "seed 1" or "median of 4 seeds from 1": what Table 1's rows are computed over.
fn table_scope(runs: usize, seed: u64) -> String {
    if runs == 1 {
        format!("seed {seed}")
    } else {
        format!("median of {runs} seeds from {seed}")
    }
}

/// "pooled over 100 seeds from 1, k >= 100": what the calibration rows are computed over;
/// fewer than [`CALIBRATION_SEEDS`] say that they are no calibration test.
fn calibration_scope(seeds: usize, seed: u64) -> String {
    let few = if seeds < CALIBRATION_SEEDS { ": too few seeds for a calibration test" } else { "" };
    let seeds = if seeds == 1 {
        format!("seed {seed} alone")
    } else {
        format!("pooled over {seeds} seeds from {seed}")
    };
    format!("{seeds}, k >= {CALIBRATION_FROM}{few}")
}

impl Runner for TriangleRunner {
    fn kind(&self) -> &'static str {
        "triangle"
    }

    fn run(&self, name: &str, text: &str, source: &str, options: &RunOptions) -> CliResult<Outcome> {
        let (config, active) = config_from(text, source, options.image_noise)?;
        let head = triangle_head::setup(text, source, options.head.as_deref())?;
        // Quick: the same runs (the numbers do not change), fewer seeds and two figures.
        let runs = if options.quick { options.runs.min(4) } else { options.runs };
        // The calibration's seeds: Table 1's and more, up to CALIBRATION_SEEDS (in simulation;
        // on a head, in real time, and quick, only Table 1's: then the rows say so and have no
        // Gaussian beside them).
        let seeds = if head.is_some() || options.quick { runs } else { runs.max(CALIBRATION_SEEDS) };
        let gaussian = |g: f64| (seeds >= CALIBRATION_SEEDS).then(|| format!("{g}"));
        let mut active_config = config.clone();
        active_config.active_depth = active;
        // On a head: one run at a time (one camera), in real time; `head_records[i][seed]`.
        let mut head_records: Vec<Vec<triangle_head::HeadRecord>> = Vec::new();
        let per_seed = match &head {
            None => batch::run_seeds(seeds, options.seed, options.progress, name, |seed| {
                let mut out: Vec<RunRecord> = Vec::with_capacity(5);
                for c in CONDITIONS {
                    out.push(config.run(c, seed)?);
                }
                if active.is_some() {
                    out.push(active_config.run(Condition::DistanceMotion, seed)?);
                }
                Ok(out)
            })?,
            Some(h) => {
                let mut jobs: Vec<(&TriangleConfig, Condition)> =
                    CONDITIONS.iter().map(|&c| (&config, c)).collect();
                if active.is_some() {
                    jobs.push((&active_config, Condition::DistanceMotion));
                }
                head_records = jobs.iter().map(|_| Vec::new()).collect();
                let mut per_seed = Vec::with_capacity(runs);
                for seed in (0..runs as u64).map(|i| options.seed + i) {
                    let mut out = Vec::with_capacity(jobs.len());
                    for (i, (c, condition)) in jobs.iter().enumerate() {
                        let (run, record) = triangle_head::run_on_head(h, c, *condition, seed)?;
                        out.push(run);
                        head_records[i].push(record);
                    }
                    per_seed.push(out);
                }
                per_seed
            }
        };
        let mut conditions: Vec<ConditionRuns> = CONDITIONS
            .iter()
            .map(|c| ConditionRuns {
                name: c.name().to_string(),
                paper: c.paper_mse(),
                runs: Vec::new(),
                table: runs,
            })
            .collect();
        if active.is_some() {
            conditions.push(ConditionRuns {
                name: "distance_motion_active".into(),
                paper: None,
                runs: Vec::new(),
                table: runs,
            });
        }
        for seed_runs in per_seed {
            for (i, r) in seed_runs.into_iter().enumerate() {
                conditions[i].runs.push(r);
            }
        }

        let dir = &options.out_dir;
        let mut files = Vec::new();
        for c in &conditions {
            let file = format!("{}.csv", c.name);
            write_csv(&dir.join(&file), &c.runs[0])?;
            files.push(file);
        }
        let (table, pooled) = (table_scope(runs, options.seed), calibration_scope(seeds, options.seed));
        let figures = write_figures(dir, &conditions, options.quick, options.seed, &pooled)?;
        files.push("summary.json".into());

        let none_median = median(&conditions[0].kept());
        let oracle_median = median(&conditions[3].kept());
        let mut metrics = Vec::new();
        for c in &conditions {
            let m = median(&c.kept());
            let paper = c.paper.map(|p| format!("{p}"));
            let label = format!("MSE {} ({table})", c.name);
            metrics.push(Metric::new(label, m, paper.as_deref(), "normalized²"));
        }
        // Spread over seeds: only meaningful for a batch.
        for c in conditions.iter().filter(|_| runs > 1) {
            if let Some((_, p90, max)) = batch::quantiles(&c.kept()) {
                metrics.push(Metric::new(
                    format!("MSE {} 90th percentile ({runs} seeds from {})", c.name, options.seed),
                    p90,
                    None,
                    "normalized²",
                ));
                metrics.push(Metric::new(
                    format!("MSE {} max ({runs} seeds from {})", c.name, options.seed),
                    max,
                    None,
                    "normalized²",
                ));
            }
        }
        let paper_ratio = [1.0, 0.58, 0.34];
        for (i, c) in conditions.iter().enumerate().skip(1) {
            let ratio = median(&c.kept()) / none_median;
            let paper = paper_ratio.get(i).map(|p| format!("{p}"));
            metrics.push(Metric::new(
                format!("ratio {} / none ({table})", c.name),
                ratio,
                paper.as_deref(),
                "",
            ));
        }
        metrics.push(Metric::new(
            format!("ratio distance_motion / oracle ({table})"),
            median(&conditions[2].kept()) / oracle_median,
            None,
            "",
        ));
        for c in &conditions {
            metrics.push(Metric::new(
                format!("lost runs {} (of {seeds} seeds from {})", c.name, options.seed),
                c.lost_pooled() as f64,
                None,
                "runs",
            ));
        }
        for c in &conditions {
            metrics.push(Metric::new(
                format!("depth rel. error median {} ({pooled})", c.name),
                c.depth_rel_error_median(),
                None,
                "",
            ));
            let cal = c.calibration();
            for (k, share) in cal.within.iter().enumerate() {
                metrics.push(Metric::new(
                    format!("depth within {}σ {} ({pooled})", k + 1, c.name),
                    *share,
                    gaussian(GAUSSIAN_COVERAGE[k]).as_deref(),
                    "share",
                ));
            }
            metrics.push(Metric::new(
                format!("depth z RMS {} ({pooled})", c.name),
                cal.z_rms,
                gaussian(1.0).as_deref(),
                "",
            ));
            metrics.push(Metric::new(
                format!("depth σ/Z median {} ({pooled})", c.name),
                cal.sigma_over_depth_median,
                None,
                "",
            ));
        }

        let head_summary = match &head {
            Some(h) => {
                let rows: Vec<(&str, &[RunRecord], &[triangle_head::HeadRecord])> = conditions
                    .iter()
                    .zip(&head_records)
                    .map(|(c, r)| (c.name.as_str(), c.runs.as_slice(), r.as_slice()))
                    .collect();
                Some(triangle_head::report(h, dir, &rows, &mut metrics, &mut files)?)
            }
            None => None,
        };
        let mut summary = json!({
            "scenario": "triangle",
            "runs": runs,
            "seed": options.seed,
            // The depth_* figures of each condition are pooled over these seeds (seed, seed +
            // 1, ...), samples from `calibration_from` on; mse, mse_median and lost are over
            // the first `runs`.
            "calibration_seeds": seeds,
            "calibration_from": CALIBRATION_FROM,
            "image_noise": config.image_noise,
            "conditions": conditions.iter().map(|c| (c, c.calibration())).map(|(c, cal)| json!({
                "name": c.name,
                "mse": c.mse().into_iter().map(finite_or_null).collect::<Vec<_>>(),
                "mse_median": finite_or_null(median(&c.kept())),
                "paper_mse": c.paper,
                "lost": c.lost(),
                "lost_of_calibration_seeds": c.lost_pooled(),
                "depth_rel_error_median": finite_or_null(c.depth_rel_error_median()),
                "depth_within_1sigma": finite_or_null(cal.within[0]),
                "depth_within_2sigma": finite_or_null(cal.within[1]),
                "depth_within_3sigma": finite_or_null(cal.within[2]),
                "depth_z_rms": finite_or_null(cal.z_rms),
                "depth_sigma_over_z_median": finite_or_null(cal.sigma_over_depth_median),
            })).collect::<Vec<_>>(),
        });
        if let (Some(h), Some(map)) = (head_summary, summary.as_object_mut()) {
            map.insert("head".into(), h);
        }
        Ok(Outcome {
            name: name.to_string(),
            title: "pan-tilt tracking with distance and motion estimation (Firouzi & Najjaran 2010, Table 1)"
                .into(),
            metrics,
            figures,
            files,
            summary,
        })
    }
}

fn write_csv(path: &Path, run: &RunRecord) -> CliResult<()> {
    let mut s = String::from(
        "k,q1,q2,q1_rate,q2_rate,vx,vy,vz,wx,wy,wz,x,y,x_measured,y_measured,x_desired,y_desired,\
         depth_true,depth_estimate,depth_sigma,depth_quality,depth_used,\
         motion_true_x,motion_true_y,motion_true_z,motion_est_x,motion_est_y,motion_est_z,\
         image_motion_true_x,image_motion_true_y,image_motion_used_x,image_motion_used_y,\
         object_x,object_y,object_z\n",
    );
    for p in &run.samples {
        let v = p.camera_twist;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            p.k,
            p.joints[0],
            p.joints[1],
            p.joint_rates[0],
            p.joint_rates[1],
            v[0],
            v[1],
            v[2],
            v[3],
            v[4],
            v[5],
            p.point.x,
            p.point.y,
            p.measured.x,
            p.measured.y,
            p.desired.x,
            p.desired.y,
            p.depth_true,
            p.depth_estimate,
            p.depth_sigma,
            p.depth_quality.name(),
            p.depth_used,
            p.motion_true[0],
            p.motion_true[1],
            p.motion_true[2],
            p.motion_estimate[0],
            p.motion_estimate[1],
            p.motion_estimate[2],
            p.image_motion_true[0],
            p.image_motion_true[1],
            p.image_motion_used[0],
            p.image_motion_used[1],
            p.object.x,
            p.object.y,
            p.object.z
        );
    }
    std::fs::write(path, s).map_err(|e| CliError::io(path, e))
}

fn series_k(run: &RunRecord, label: &str, f: impl Fn(&vservo::simulation::Sample) -> f64) -> Series {
    Series::line(label, run.samples.iter().map(|s| (s.k as f64, f(s))).collect())
}

fn chart<'a>(title: &'a str, y: &'a str) -> Chart<'a> {
    Chart { title, x_label: "sample", y_label: y, equal_axes: false, y_down: false }
}

/// The figures: the paper's of one run, the first seed's (`seed`), and the reliability of
/// the calibration's pool (`pooled` says which).
fn write_figures(
    dir: &Path,
    conditions: &[ConditionRuns],
    quick: bool,
    seed: u64,
    pooled: &str,
) -> CliResult<Vec<Figure>> {
    let first = format!("seed {seed}");
    let mut figures = Vec::new();
    let mut add = |stem: &str, caption: &str, c: &Chart, series: Vec<Series>| -> CliResult<()> {
        figures.push(Figure::chart(dir, stem, c, &series, caption)?);
        Ok(())
    };
    // Fig. 10: the image-plane path of the three conditions (and the oracle).
    let paths: Vec<Series> = conditions
        .iter()
        .take(4)
        .map(|c| {
            Series::line(c.name.clone(), c.runs[0].samples.iter().map(|s| (s.point.x, s.point.y)).collect())
        })
        .collect();
    add(
        "image_path",
        &format!("Image-plane path of the object, each condition, {first} (paper Fig. 10)"),
        &Chart { title: "image-plane path", x_label: "x", y_label: "y", equal_axes: true, y_down: true },
        paths,
    )?;
    // The depth's reliability: observed coverage against the Gaussian's at 1, 2, 3σ.
    let mut reliability: Vec<Series> = conditions
        .iter()
        .map(|c| {
            let cal = c.calibration();
            Series::line(c.name.clone(), GAUSSIAN_COVERAGE.iter().copied().zip(cal.within).collect())
        })
        .collect();
    reliability.push(Series::dashed(
        "Gaussian (68.3 / 95.4 / 99.7 %)",
        GAUSSIAN_COVERAGE.iter().map(|&g| (g, g)).collect(),
    ));
    add(
        "depth_reliability",
        &format!(
            "Depth reliability ({pooled}): share of the samples with the truth within 1σ, 2σ, 3σ \
             against the Gaussian's 68.3 / 95.4 / 99.7 % (dashed)"
        ),
        &Chart {
            title: "depth reliability (1σ, 2σ, 3σ)",
            x_label: "nominal coverage (Gaussian)",
            y_label: "observed coverage",
            equal_axes: false,
            y_down: false,
        },
        reliability,
    )?;
    if quick {
        return Ok(figures);
    }
    let dm = &conditions[2].runs[0];
    add(
        "object_trajectory",
        &format!("Object trajectory in the base frame, side (y, z) and top (y, x) projections, {first} (paper Fig. 3)"),
        &Chart {
            title: "object trajectory (projections)",
            x_label: "y",
            y_label: "z / x",
            equal_axes: true,
            y_down: false,
        },
        vec![
            Series::line("z against y", dm.samples.iter().map(|s| (s.object.y, s.object.z)).collect()),
            Series::line("x against y", dm.samples.iter().map(|s| (s.object.y, s.object.x)).collect()),
        ],
    )?;
    add(
        "object_velocity",
        &format!(
            "True (solid) and estimated (dashed) object velocity, distance_motion, {first} (paper Figs. 4-5)"
        ),
        &chart("object velocity", "length/sample"),
        vec![
            series_k(dm, "true vx", |s| s.motion_true[0]),
            series_k(dm, "true vy", |s| s.motion_true[1]),
            series_k(dm, "true vz", |s| s.motion_true[2]),
            Series::dashed(
                "est. vx",
                dm.samples.iter().map(|s| (s.k as f64, s.motion_estimate[0])).collect(),
            ),
            Series::dashed(
                "est. vy",
                dm.samples.iter().map(|s| (s.k as f64, s.motion_estimate[1])).collect(),
            ),
            Series::dashed(
                "est. vz",
                dm.samples.iter().map(|s| (s.k as f64, s.motion_estimate[2])).collect(),
            ),
        ],
    )?;
    add(
        "distance",
        &format!("True and estimated distance with ±2σ, distance_motion, {first} (paper Fig. 6)"),
        &chart("object distance", "length"),
        vec![
            series_k(dm, "true Z", |s| s.depth_true),
            series_k(dm, "estimated Z", |s| s.depth_estimate),
            Series::dashed(
                "estimate + 2σ",
                dm.samples.iter().map(|s| (s.k as f64, s.depth_estimate + 2.0 * s.depth_sigma)).collect(),
            ),
            Series::dashed(
                "estimate - 2σ",
                dm.samples.iter().map(|s| (s.k as f64, s.depth_estimate - 2.0 * s.depth_sigma)).collect(),
            ),
        ],
    )?;
    add(
        "camera_velocity",
        &format!("Camera linear and angular velocity, distance_motion, {first} (paper Fig. 7)"),
        &chart("camera velocity", "per sample"),
        ["vx", "vy", "vz", "wx", "wy", "wz"]
            .iter()
            .enumerate()
            .map(|(i, l)| series_k(dm, l, |s| s.camera_twist[i]))
            .collect(),
    )?;
    add(
        "joint_rates",
        &format!("Joint rates, distance_motion, {first} (paper Fig. 8)"),
        &chart("joint rates", "rad/sample"),
        vec![series_k(dm, "q1'", |s| s.joint_rates[0]), series_k(dm, "q2'", |s| s.joint_rates[1])],
    )?;
    add(
        "joint_angles",
        &format!("Joint angles, distance_motion, {first} (paper Fig. 9)"),
        &chart("joint angles", "degree"),
        vec![
            series_k(dm, "q1", |s| s.joints[0].to_degrees()),
            series_k(dm, "q2", |s| s.joints[1].to_degrees()),
        ],
    )?;
    Ok(figures)
}

/// `vservo bench` cases: `loop/triangle` times one whole 600-sample run of
/// distance_motion (estimator + control law + head), single-threaded.
pub fn bench_cases() -> Vec<BenchCase> {
    let config = TriangleConfig::paper();
    vec![BenchCase::new("loop/triangle", move || {
        let r = config.run(Condition::DistanceMotion, 1).expect("the paper's configuration is valid");
        std::hint::black_box(r.samples.len());
    })]
}

#[cfg(test)]
mod tests {
    use super::*;

    const BUILTIN: &str = include_str!("../../scenarios/triangle.toml");

    #[test]
    fn the_builtin_file_is_the_papers_scenario() {
        let (c, active) = config_from(BUILTIN, "triangle.toml", None).unwrap();
        let paper = TriangleConfig::paper();
        assert_eq!(c.samples, paper.samples);
        assert_eq!(c.corners, paper.corners);
        assert_eq!(c.initial_joints, paper.initial_joints);
        assert_eq!(c.estimator, paper.estimator);
        assert_eq!(
            (c.gain, c.l1, c.l2, c.velocity_noise),
            (paper.gain, paper.l1, paper.l2, paper.velocity_noise)
        );
        assert!(active.is_some());
    }

    #[test]
    fn bad_files_name_the_key() {
        let bad = BUILTIN.replace("gain = 0.15", "gain = 3.0");
        let e = config_from(&bad, "t.toml", None).unwrap_err().to_string();
        assert!(e.contains("gain"), "{e}");
        let bad = BUILTIN.replace("gain = 0.15", "gain = 0.15\ngian = 1.0");
        let e = config_from(&bad, "t.toml", None).unwrap_err().to_string();
        assert!(e.contains("line") && e.contains("gian"), "{e}");
        let bad = BUILTIN.replace("structure = \"bearing_filter\"", "structure = \"magic\"");
        assert!(config_from(&bad, "t.toml", None).is_err());
    }
}
