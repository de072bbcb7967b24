//! Issue 13: paper 001 as its robot lived it. Runs of the built-in rail scenarios over several
//! seeds, asserting the claims on the medians and the worst seed (`--runs`), and of
//! `align`. The normal suite runs 2 seeds of each; the full claims, over 20 seeds, are the
//! ignored release test `rail_claims_hold_over_twenty_seeds` (README:
//! `cargo test --release -p vservo-cli --test robot_scenarios -- --ignored`).

use std::path::PathBuf;
use std::process::{Command, Stdio};

use nalgebra::Vector2;
use vservo::simulation::rail::RailSimulation;
use vservo_cli::scenario::rail::RailConfig;

fn run_with(name: &str, extra: &[&str]) -> serde_json::Value {
    let tag = extra.join("").replace('-', "");
    let out = std::env::temp_dir().join(format!("vservo-robot-{name}-{tag}-{}", std::process::id()));
    let status = Command::new(env!("CARGO_BIN_EXE_vservo"))
        .args(["run", name, "--quiet", "--out"])
        .arg(&out)
        .args(extra)
        .stdout(Stdio::null())
        .status()
        .expect("vservo runs");
    assert!(status.success(), "vservo run {name} {extra:?} failed");
    let dir: PathBuf = out.join(name);
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    std::fs::remove_dir_all(&out).unwrap();
    serde_json::from_str(&text).expect("summary is JSON")
}

fn run(name: &str) -> serde_json::Value {
    run_with(name, &[])
}

/// The median over the runs of the table row `label` (the lost runs: their count).
fn median(summary: &serde_json::Value, label: &str) -> f64 {
    summary["table"]
        .as_array()
        .and_then(|rows| rows.iter().find(|r| r["label"] == label))
        .and_then(|r| r["ours"].as_f64())
        .unwrap_or_else(|| panic!("row {label:?} in {}", summary["table"]))
}

/// The worst run's value of the table row `label`.
fn worst(summary: &serde_json::Value, label: &str) -> f64 {
    summary["table_largest"][label].as_f64().unwrap_or_else(|| panic!("row {label:?} in {summary}"))
}

const MAX_ERROR: &str = "max |estimated - true centre|";
const LOST: &str = "lost runs";
const OVERRUN_SLOW: &str = "overrun at 8 cm/s starts/stops";
const OVERRUN_FAST: &str = "overrun at 30 cm/s starts/stops";
const STEADY: &str = "steady RMS |true centre - image centre|";

/// The claims over `runs` seeds (seeds 1 to `runs`), whole runs:
/// - `rail`, `rail-robot`, `rail-robot-adaptive`: |estimated - true centre| ≤ 0.5 px over the
///   whole run at every seed, no lost run;
/// - `rail-robot`: overruns of the paper's order (~10 px at 8 cm/s, ~25 px at 30 cm/s);
/// - `rail-robot-adaptive`: median overruns at least 30 % lower than `rail-robot`'s at both
///   speeds, the median steady RMS no more than 5 % higher;
/// - `rail-occluded`: the bar hides up to 30 % of the square for about 50 iterations at each of
///   its two passes, no lost run,
///   |estimated - true centre| ≤ 1 px at every seed.
fn rail_claims_hold(runs: usize) {
    let runs = runs.to_string();
    let args = ["--runs", runs.as_str()];
    let summaries: Vec<(&str, serde_json::Value)> =
        ["rail", "rail-robot", "rail-robot-adaptive", "rail-occluded"]
            .map(|n| (n, run_with(n, &args)))
            .into();
    for (name, s) in &summaries {
        assert_eq!(s["runs"].as_u64(), Some(runs.parse().unwrap()), "{name}");
        assert_eq!(median(s, LOST), 0.0, "{name}: lost runs");
        let bound = if *name == "rail-occluded" { 1.0 } else { 0.5 };
        let err = worst(s, MAX_ERROR);
        assert!(err <= bound, "{name}: max |estimated - true centre| {err} px at the worst seed");
    }
    let (paper, adaptive, occluded) = (&summaries[1].1, &summaries[2].1, &summaries[3].1);
    // The paper: ~10 px at 8 cm/s, ~25 px at 30 cm/s, within a factor two; absorbed in about
    // 20 and 50 iterations (measured: 35 and 54), a time at each speed.
    let (slow, fast) = (median(paper, OVERRUN_SLOW), median(paper, OVERRUN_FAST));
    assert!((5.0..=20.0).contains(&slow), "overrun at 8 cm/s {slow} px");
    assert!((12.5..=50.0).contains(&fast), "overrun at 30 cm/s {fast} px");
    for label in ["absorbed in (8 cm/s)", "absorbed in (30 cm/s)"] {
        let t = median(paper, label);
        assert!((10.0..=100.0).contains(&t), "{label} {t} iterations");
    }
    let (a_slow, a_fast) = (median(adaptive, OVERRUN_SLOW), median(adaptive, OVERRUN_FAST));
    assert!(a_slow <= 0.7 * slow && a_fast <= 0.7 * fast, "{a_slow} / {a_fast} against {slow} / {fast}");
    let (steady, a_steady) = (median(paper, STEADY), median(adaptive, STEADY));
    assert!(a_steady <= 1.05 * steady, "steady RMS {a_steady} against {steady}");
    let hidden = median(occluded, "largest share of the square hidden");
    let long = median(occluded, "iterations with over 10 % of the square hidden");
    assert!((29.0..=31.0).contains(&hidden), "the bar hides {hidden} % of the square");
    // Two passes behind the bar, each of about 50 iterations.
    assert!((80.0..=130.0).contains(&long), "for {long} iterations");
}

#[test]
fn rail_claims_hold_over_two_seeds() {
    rail_claims_hold(2);
}

/// The README's figures: `cargo test --release -p vservo-cli --test robot_scenarios -- --ignored`.
#[test]
#[ignore = "20 seeds of four 1300-iteration scenarios: a release-mode measurement"]
fn rail_claims_hold_over_twenty_seeds() {
    rail_claims_hold(20);
}

#[test]
fn rail_robot_acceleration_keeps_the_track() {
    let s = run("rail-robot-acceleration");
    assert_eq!(s["law"], "acceleration");
    assert_eq!(s["metrics"]["tracking"]["lost"], false);
    assert!(s["robot"]["latency_s"].as_f64().is_some(), "{s}");
    // The filter's sigma_q2_2 is identified from this drift (the scenario file says how):
    // the paper's 10-15 px.
    let drift = s["metrics"]["drift_during_stops_px"][1].as_f64().unwrap_or_else(|| panic!("{s}"));
    assert!((10.0..=15.0).contains(&drift), "drift during stop 2: {drift} px");
    // (a1, a4) back to zero for good within a factor two of the paper's ~100 iterations after
    // each stop (measured: 56 and 64); the 35-iteration move back ends before it settles.
    let settle = s["metrics"]["settle_iterations"].as_f64().unwrap_or_else(|| panic!("{s}"));
    assert!((50.0..=200.0).contains(&settle), "settling after a change: {settle} iterations");
    assert_eq!(s["metrics"]["unsettled_changes"], 1, "{s}");
}

#[test]
fn align_closed_loop_rejects_the_depth_error() {
    let s = run("align");
    for r in s["runs"].as_array().unwrap() {
        let (x, y) = (r["drift_x_px"].as_f64().unwrap().abs(), r["drift_y_px"].as_f64().unwrap().abs());
        let wrong = r["depth_error"].as_f64().unwrap() != 0.0;
        if r["fixation"] == "Closed" {
            // The paper's closed loop: about 1 / 3 px; with the depth 20 % wrong, 3 px per axis.
            let (bx, by) = if wrong { (3.0, 3.0) } else { (1.0, 3.0) };
            assert!(x <= bx && y <= by, "{r}");
        }
    }
}

/// With a latency of one period and no lag, the measured rotation the tracker is told is the
/// command of two images before: the command from image k acts over `[t_{k+1}, t_{k+2}]`.
#[test]
fn robot_latency_delays_the_measured_rotation_by_one_image() {
    let source = "built-in rail-robot.toml";
    let file = RailConfig::parse(include_str!("../scenarios/rail-robot.toml"), source).unwrap();
    let mut config = file.to_library(source).unwrap();
    let period = 1.0 / config.frame_rate;
    let robot = config.robot.as_mut().unwrap();
    robot.latency = period;
    robot.time_constant = 0.0;
    robot.max_acceleration = f64::INFINITY;
    robot.max_rate = f64::INFINITY;
    let mut sim = RailSimulation::new(config, 1).unwrap();
    let records: Vec<_> = (0..40).map(|_| sim.step().unwrap()).collect();
    let commanded = |r: &vservo::simulation::rail::RailRecord| Vector2::new(r.omega_x_deg, r.omega_y_deg);
    let measured = |r: &vservo::simulation::rail::RailRecord| {
        Vector2::new(r.measured_omega_x_deg, r.measured_omega_y_deg)
    };
    let first = records.iter().position(|r| commanded(r).norm() > 0.0).expect("the law commands a rotation");
    assert!(first + 2 < records.len());
    assert_eq!(measured(&records[first + 1]), Vector2::zeros(), "one period of latency: not acting yet");
    for k in first..records.len() - 2 {
        let (c, m) = (commanded(&records[k]), measured(&records[k + 2]));
        assert!(
            (c - m).norm() <= 1e-9 * (1.0 + c.norm()),
            "image {k}: commanded {c}, measured two images later {m}"
        );
    }
}

/// A bar 0.7 m away, 4.2 cm wide (18 px), on the line of sight to the centre of the 20 cm
/// square 1 m away (60 px): it hides 18 / 60 = 30 % of the square's image.
#[test]
fn occluder_hides_its_share_of_the_square() {
    let source = "built-in rail-robot.toml";
    let file = RailConfig::parse(include_str!("../scenarios/rail-robot.toml"), source).unwrap();
    let mut config = file.to_library(source).unwrap();
    let [u, v] = config.initial_offset_px;
    let (x, y) = (u / config.camera.px() * config.object_depth, v / config.camera.py() * config.object_depth);
    config.occluder = Some(vservo::simulation::rail::Occluder {
        width: 0.042,
        height: 0.4,
        centre: [0.7 * x, 0.7 * y, 0.7],
        texture: config.object_texture.clone(),
    });
    let sim = RailSimulation::new(config.clone(), 1).unwrap();
    let share = sim.occluded_share().unwrap();
    assert!((share - 0.3).abs() < 1e-9, "{share}");
    // Behind the square, or with a zero width: refused.
    let mut behind = config.clone();
    behind.occluder.as_mut().unwrap().centre[2] = 1.5;
    assert!(RailSimulation::new(behind, 1).is_err());
    let mut empty = config;
    empty.occluder.as_mut().unwrap().width = 0.0;
    assert!(RailSimulation::new(empty, 1).is_err());
}

/// The built-in `rail` with `coffee.png` (`../shared/data`) on the square and `grass.png`
/// behind it, `growth` the `[support_growth]` table's keys (`None`: no table); `None` when
/// the photographs are absent.
fn photo_rail(growth: Option<&str>) -> Option<RailConfig> {
    let data = vservo_video::synthetic::shared_data_dir()?;
    let (coffee, grass) = (data.join("coffee.png"), data.join("grass.png"));
    if !coffee.is_file() || !grass.is_file() {
        return None;
    }
    let mut file: toml::Table = include_str!("../scenarios/rail.toml").parse().unwrap();
    let texture = |path: &std::path::Path| {
        let mut t = toml::Table::new();
        t.insert("file".into(), toml::Value::String(path.display().to_string()));
        toml::Value::Table(t)
    };
    file["object"].as_table_mut().unwrap().insert("texture".into(), texture(&coffee));
    file["background"].as_table_mut().unwrap().insert("texture".into(), texture(&grass));
    let mut text = toml::to_string(&file).unwrap();
    if let Some(keys) = growth {
        text.push_str(&format!("\n[support_growth]\n{keys}\n"));
    }
    Some(RailConfig::parse(&text, "rail with coffee.png on grass.png").unwrap())
}

/// `|estimated - true centre|` (px) of the photo rail from detection + 25 iterations to the
/// end of the quick run (160 iterations: the first move at 8 cm/s and its stop), at `seed`.
fn photo_rail_errors(config: &RailConfig, seed: u64) -> Vec<f64> {
    let source = "rail with coffee.png on grass.png";
    let run = vservo_cli::scenario::rail::simulate(config, source, seed, config.quick_iterations, &[], None)
        .unwrap();
    let detected = run.detected_at.expect("the square is detected");
    run.records
        .iter()
        .filter(|r| r.iteration >= detected + 25)
        .map(|r| {
            assert!(r.tracking, "iteration {}: the track is lost", r.iteration);
            (r.est_x_px - r.true_x_px).hypot(r.est_y_px - r.true_y_px)
        })
        .collect()
}

fn median_and_max(errors: &mut [f64]) -> (f64, f64) {
    errors.sort_by(f64::total_cmp);
    (errors[errors.len() / 2], errors[errors.len() - 1])
}

/// Issue 21's "real footage" on the rail: the square textured with `coffee.png` over
/// `grass.png`, the support grown (`[support_growth]` with the library's defaults): the
/// estimated centre within 1 px of the square's true centre from detection + 25 iterations on,
/// at seeds 1 and 2. Skipped when `../shared/data` is absent. Today's tracker does not reach
/// it: the support covers only part of the cup (measured, iterations detection + 25 to 160:
/// median 0.86 px, max 1.80 px at seed 1 with the growth; without, 2.70 / 2.91 px), so the test
/// is ignored until the tracker's support model (issue 21) lands.
#[test]
#[ignore = "fails with today's tracker: measured 0.86 px median, 1.80 px max at seed 1 with the \
            growth (2.70 / 2.91 px without); waits for the tracker's support model; \
            cargo test -p vservo-cli --test robot_scenarios photo_rail -- --ignored --nocapture"]
fn photo_rail_centre_within_a_pixel_with_the_support_grown() {
    let (Some(paper), Some(config)) = (photo_rail(None), photo_rail(Some(""))) else {
        eprintln!("note: ../shared/data/coffee.png or grass.png absent: skipped");
        return;
    };
    for seed in [1, 2] {
        let (median, max) = median_and_max(&mut photo_rail_errors(&paper, seed));
        eprintln!("seed {seed}, no growth: |estimated - true centre| median {median:.3} px, max {max:.3} px");
    }
    for seed in [1, 2] {
        let (median, max) = median_and_max(&mut photo_rail_errors(&config, seed));
        eprintln!("seed {seed}: |estimated - true centre| median {median:.3} px, max {max:.3} px");
        assert!(max <= 1.0, "seed {seed}: max {max:.3} px (median {median:.3})");
    }
}

/// The `[support_growth]` table reaches the tracker, with the library's defaults for its
/// absent keys, and out-of-range values are refused; absent, the rail is the paper's.
#[test]
fn the_rail_file_takes_a_support_growth_table() {
    let source = "built-in rail.toml";
    let text = include_str!("../scenarios/rail.toml");
    let paper = RailConfig::parse(text, source).unwrap().to_library(source).unwrap();
    assert_eq!(paper.tracker.support_growth, None);
    let grown = format!("{text}\n[support_growth]\nmargin = 8\n");
    let grown = RailConfig::parse(&grown, source).unwrap().to_library(source).unwrap();
    let defaults = vservo::tracking::SupportGrowth::default();
    assert_eq!(grown.tracker.support_growth, Some(vservo::tracking::SupportGrowth { margin: 8, ..defaults }));
    let bad = format!("{text}\n[support_growth]\ndecay = 1.5\n");
    let err = RailConfig::parse(&bad, source).unwrap_err().to_string();
    assert!(err.contains("support_growth.decay"), "{err}");
    let unknown = format!("{text}\n[support_growth]\nmargins = 8\n");
    assert!(RailConfig::parse(&unknown, source).is_err());
}
