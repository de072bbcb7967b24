//! The triangle on a pan-tilt camera: the scenario keys `head = "URL"` and `sample_period`
//! (and `vservo run triangle --head URL`). The simulated world supplies the object, the
//! camera (real, or the emulator on loopback) its joints: each condition's run opens the head,
//! turns it to the initial joints, and runs in real time, one sample every `sample_period`
//! seconds, with the joints read from the camera's position replies.

use std::fmt::Write as _;
use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::Duration;

use nalgebra::{Isometry3, SMatrix, SVector};
use serde_json::json;
use vservo::robot::{PanTiltHead, Robot, StepReport};
use vservo::simulation::triangle::median;
use vservo::simulation::{Condition, RealTimeClock, RunRecord, StepTiming, TriangleConfig};
use vservo_ptz::{CameraUrl, PtzHead, SpeedTable};

use crate::error::{CliError, CliResult};
use crate::interrupt::{watch_ctrl_c, INTERRUPTED};
use crate::output::finite_or_null;
use crate::scenario::Metric;

/// The head of a run and its time base.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadSetup {
    /// The camera's URL (see `vservo ptz --help`).
    pub url: String,
    /// Seconds a sample.
    pub sample_period: f64,
}

impl HeadSetup {
    /// The watchdog of the head: four sample periods, so that one late sample does not stop
    /// the head, and at least 250 ms, above a loopback exchange's retries of a lost datagram
    /// being counted as a stall (the crate's tests stop the head in under 310 ms at 250).
    fn watchdog(&self) -> Duration {
        Duration::from_secs_f64((4.0 * self.sample_period).max(0.25))
    }
}

/// The head setup of a scenario file (top-level keys `head` and `sample_period`), the
/// command line's `--head` taking precedence; `None` for the simulated head. Errors name the
/// file and the key.
pub fn setup(text: &str, source: &str, head_override: Option<&str>) -> CliResult<Option<HeadSetup>> {
    let table: toml::Table = toml::from_str(text).map_err(|e| CliError::input(source, e))?;
    let period = match table.get("sample_period") {
        None => None,
        Some(v) => {
            let p = v.as_float().or_else(|| v.as_integer().map(|i| i as f64)).ok_or_else(|| {
                CliError::input(source, format!("`sample_period` = {v} is not a number (seconds)"))
            })?;
            crate::scenario::check_range(source, "sample_period", p, 0.001, 10.0)?;
            Some(p)
        }
    };
    let from_file = match table.get("head") {
        None => None,
        Some(toml::Value::String(s)) => Some(s.clone()),
        Some(v) => {
            return Err(CliError::input(source, format!("`head` = {v} is not a camera URL string")));
        }
    };
    let (url, key) = match (head_override, from_file) {
        (Some(u), _) => (u.to_string(), "--head"),
        (None, Some(u)) => (u, "head"),
        (None, None) => return Ok(None),
    };
    let bad = |e: &dyn std::fmt::Display| CliError::input(source, format!("`{key}` = `{url}`: {e}"));
    let parsed = CameraUrl::parse(&url).map_err(|e| bad(&e))?;
    if let Some(table) = &parsed.table {
        SpeedTable::load(table).map_err(|e| bad(&e))?;
    }
    let sample_period = period.ok_or_else(|| {
        CliError::input(source, format!("`{key}` needs `sample_period` (seconds a sample) in the file"))
    })?;
    Ok(Some(HeadSetup { url, sample_period }))
}

/// What the head did in one run.
#[derive(Debug, Clone)]
pub struct HeadRecord {
    /// The device, as the head names it.
    pub device: String,
    /// One entry a sample.
    pub steps: Vec<StepTiming>,
    /// Times the head's watchdog stopped it.
    pub watchdog_stops: u32,
    /// Attempts repeated on the link.
    pub retries: u64,
}

impl HeadRecord {
    /// Median seconds from a sample's start until the head had taken the command.
    pub fn latency_median(&self) -> f64 {
        median(&self.steps.iter().map(|s| s.latency).collect::<Vec<_>>())
    }
    /// The actual periods between sample starts, seconds.
    fn periods(&self) -> Vec<f64> {
        self.steps.windows(2).map(|w| w[1].started - w[0].started).collect()
    }
}

/// RMS over the samples of `|commanded − applied|` (rad/sample): what the speed steps (and
/// the head's saturation and limits) took from the law's rates.
pub fn quantization_rms(run: &RunRecord, head: &HeadRecord) -> f64 {
    let n = run.samples.len().min(head.steps.len());
    if n == 0 {
        return f64::NAN;
    }
    let sum: f64 =
        run.samples.iter().zip(&head.steps).map(|(s, t)| (t.commanded - s.joint_rates).norm_squared()).sum();
    (sum / n as f64).sqrt()
}

/// Runs `condition` for `seed` on the head: open it, turn it to the initial joints, run in
/// real time. The head (its watchdog, its stop on drop) lives for this run only. An
/// unreachable head or a device failure is an error naming the URL.
pub fn run_on_head(
    setup: &HeadSetup,
    config: &TriangleConfig,
    condition: Condition,
    seed: u64,
) -> CliResult<(RunRecord, HeadRecord)> {
    let failed = |e: &dyn std::fmt::Display| CliError::Run(format!("head `{}`: {e}", setup.url));
    watch_ctrl_c();
    if INTERRUPTED.load(Ordering::SeqCst) {
        return Err(failed(&"interrupted (Ctrl-C) before the run"));
    }
    let kinematics = PanTiltHead::new(config.l1, config.l2).map_err(|e| failed(&e))?;
    let mut head = PtzHead::open(&setup.url, kinematics, setup.watchdog()).map_err(|e| failed(&e))?;
    // Long enough for any of the shipped tables' slowest top speed (60°/s) over 340°.
    head.goto_joints(config.initial_joints, Duration::from_secs(10)).map_err(|e| failed(&e))?;
    let mut clock = RealTimeClock::new(setup.sample_period).map_err(|e| failed(&e))?;
    let run = config
        .run_with_head(condition, seed, &mut Interruptible(&mut head), &mut clock)
        .map_err(|e| failed(&e))?;
    let record = HeadRecord {
        device: head.device_name().to_string(),
        steps: run.steps,
        watchdog_stops: head.watchdog_stops(),
        retries: head.link_stats().retries,
    };
    head.stop().map_err(|e| failed(&e))?;
    Ok((run.record, record))
}

/// The head as the run drives it, with Ctrl-C caught: at the next sample the head is stopped
/// and the run ends with an error. Killing the process instead would leave the camera moving
/// at its last command (a camera has no watchdog of ours once we are gone).
struct Interruptible<'a>(&'a mut PtzHead);

impl Interruptible<'_> {
    fn check(&mut self) -> vservo::Result<()> {
        if !INTERRUPTED.load(Ordering::SeqCst) {
            return Ok(());
        }
        let stop = match self.0.stop() {
            Ok(()) => "the head was stopped".to_string(),
            Err(e) => format!("stop attempted, failed: {e}"),
        };
        Err(vservo::Error::Device {
            device: self.0.device_name().to_string(),
            detail: format!("interrupted (Ctrl-C); {stop}"),
        })
    }
}

impl Robot<2> for Interruptible<'_> {
    fn joint_positions(&self) -> SVector<f64, 2> {
        self.0.joint_positions()
    }
    fn camera_pose(&self) -> Isometry3<f64> {
        self.0.camera_pose()
    }
    fn camera_jacobian(&self) -> SMatrix<f64, 6, 2> {
        self.0.camera_jacobian()
    }
    fn step(&mut self, joint_rates: &SVector<f64, 2>, dt: f64) -> vservo::Result<StepReport<2>> {
        self.check()?;
        self.0.step(joint_rates, dt)
    }
    fn sense(&mut self) -> vservo::Result<SVector<f64, 2>> {
        self.check()?;
        self.0.sense()
    }
}

/// The head's metrics, summary and per-sample CSV (`NAME_head.csv`) of each condition (its
/// first seed's run in the CSV). `conditions[i]` are the names, `runs[i]` and `heads[i]` the
/// condition's runs and head records, seed by seed.
pub fn report(
    setup: &HeadSetup,
    dir: &Path,
    conditions: &[(&str, &[RunRecord], &[HeadRecord])],
    metrics: &mut Vec<Metric>,
    files: &mut Vec<String>,
) -> CliResult<serde_json::Value> {
    let mut rows = Vec::new();
    let device = conditions.first().and_then(|c| c.2.first()).map(|h| h.device.clone()).unwrap_or_default();
    for (name, runs, heads) in conditions {
        let latency = median(&heads.iter().map(HeadRecord::latency_median).collect::<Vec<_>>());
        let periods: Vec<f64> = heads.iter().flat_map(HeadRecord::periods).collect();
        let period_median = median(&periods);
        let period_max = periods.iter().copied().fold(f64::NAN, f64::max);
        let quantization =
            median(&runs.iter().zip(heads.iter()).map(|(r, h)| quantization_rms(r, h)).collect::<Vec<_>>());
        let stops: u32 = heads.iter().map(|h| h.watchdog_stops).sum();
        let retries: u64 = heads.iter().map(|h| h.retries).sum();
        metrics.push(Metric::new(format!("head step latency median {name}"), 1e3 * latency, None, "ms"));
        metrics.push(Metric::new(
            format!("head sample period median {name}"),
            1e3 * period_median,
            None,
            "ms",
        ));
        metrics.push(Metric::new(format!("head sample period max {name}"), 1e3 * period_max, None, "ms"));
        metrics.push(Metric::new(
            format!("head quantization RMS {name} (commanded - applied)"),
            quantization,
            None,
            "rad/sample",
        ));
        metrics.push(Metric::new(format!("head watchdog stops {name}"), f64::from(stops), None, ""));
        metrics.push(Metric::new(format!("head link retries {name}"), retries as f64, None, ""));
        if let (Some(run), Some(head)) = (runs.first(), heads.first()) {
            let file = format!("{name}_head.csv");
            write_csv(&dir.join(&file), run, head)?;
            files.push(file);
        }
        rows.push(json!({
            "name": name,
            "latency_median_ms": finite_or_null(1e3 * latency),
            "period_median_ms": finite_or_null(1e3 * period_median),
            "period_max_ms": finite_or_null(1e3 * period_max),
            "quantization_rms": finite_or_null(quantization),
            "watchdog_stops": stops,
            "retries": retries,
        }));
    }
    Ok(json!({
        "url": setup.url,
        "device": device,
        "sample_period": setup.sample_period,
        "conditions": rows,
    }))
}

fn write_csv(path: &Path, run: &RunRecord, head: &HeadRecord) -> CliResult<()> {
    let mut s = String::from(
        "k,head,started_s,latency_ms,q1_rate_commanded,q2_rate_commanded,q1_rate_applied,q2_rate_applied\n",
    );
    for (p, t) in run.samples.iter().zip(&head.steps) {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{}",
            p.k,
            head.device,
            t.started,
            1e3 * t.latency,
            t.commanded[0],
            t.commanded[1],
            p.joint_rates[0],
            p.joint_rates[1]
        );
    }
    std::fs::write(path, s).map_err(|e| CliError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = "kind = \"triangle\"\nsample_period = 0.05\n";

    #[test]
    fn the_head_key_is_validated_and_the_override_wins() {
        assert_eq!(setup(FILE, "t.toml", None).unwrap(), None);
        let with = format!("{FILE}head = \"visca-udp://127.0.0.1:52381\"\n");
        let s = setup(&with, "t.toml", None).unwrap().unwrap();
        assert_eq!((s.url.as_str(), s.sample_period), ("visca-udp://127.0.0.1:52381", 0.05));
        let s = setup(&with, "t.toml", Some("pelco-d-tcp://127.0.0.1:4001")).unwrap().unwrap();
        assert_eq!(s.url, "pelco-d-tcp://127.0.0.1:4001");
        let e = setup(FILE, "t.toml", Some("ftp://x")).unwrap_err().to_string();
        assert!(e.contains("--head") && e.contains("ftp://x"), "{e}");
        let e =
            setup(FILE, "t.toml", Some("visca-udp://127.0.0.1:1?table=nonsense")).unwrap_err().to_string();
        assert!(e.contains("nonsense"), "{e}");
        let e = setup("head = 3\n", "t.toml", None).unwrap_err().to_string();
        assert!(e.contains("head"), "{e}");
        let e = setup("head = \"visca-udp://127.0.0.1:1\"\n", "t.toml", None).unwrap_err().to_string();
        assert!(e.contains("sample_period"), "{e}");
        let e = setup("sample_period = 0\n", "t.toml", None).unwrap_err().to_string();
        assert!(e.contains("sample_period"), "{e}");
    }
}
