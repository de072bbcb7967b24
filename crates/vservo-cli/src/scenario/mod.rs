//! Scenarios: experiments described by TOML files, built-in ones embedded in the binary.
//!
//! A scenario file names its `kind` (which runner executes it) and the runner's parameters.
//! Built-in scenarios are such files, embedded with `include_str!`, so `vservo show NAME`
//! prints exactly what `vservo run NAME` runs. A new scenario joins `vservo run` (and the
//! report) by adding its file to [`BUILTINS`] and its runner to [`runners`].

pub mod align;
pub mod batch;
pub mod rail;
pub mod schema;
pub mod servo_points;
pub mod triangle;
pub mod triangle_head;

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{CliError, CliResult};
use crate::plot::{line_chart, Chart, Series};

/// Options of one `vservo run`, shared by every scenario.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Directory the scenario writes its files into (already created, empty).
    pub out_dir: PathBuf,
    /// Base seed; run `i` of a batch uses `seed + i`.
    pub seed: u64,
    /// Number of seeded runs (scenarios without randomness may run once).
    pub runs: usize,
    /// Image measurement noise override (normalized units), for scenarios that have it.
    pub image_noise: Option<f64>,
    /// Shortened runs, for smoke tests: fewer samples, fewer figures.
    pub quick: bool,
    /// Show progress bars on stderr.
    pub progress: bool,
    /// A pan-tilt camera's URL that overrides a scenario's `head` (the triangle's).
    pub head: Option<String>,
    /// A directory for Foxglove recordings of the scenarios whose camera images exist (rail,
    /// align): `NAME.mcap` there (align: `NAME_<fixation>_depth<E>pct.mcap`, one a
    /// condition), of the first seed's run.
    pub mcap: Option<PathBuf>,
}

impl RunOptions {
    /// The iterations to run: `full`, or at most `quick` with [`RunOptions::quick`].
    pub fn iterations(&self, full: usize, quick: usize) -> usize {
        if self.quick {
            quick.min(full)
        } else {
            full
        }
    }
}

/// One number of the summary table, ours beside the paper's.
#[derive(Debug, Clone, Serialize)]
pub struct Metric {
    /// What is measured, in words.
    pub label: String,
    /// Our value.
    pub ours: f64,
    /// The paper's (or reference's) value, if it gives one, as it states it.
    pub paper: Option<String>,
    /// Unit, or "" for none.
    pub unit: String,
}

impl Metric {
    /// A metric with a paper value.
    pub fn new(label: impl Into<String>, ours: f64, paper: Option<&str>, unit: &str) -> Self {
        Self { label: label.into(), ours, paper: paper.map(str::to_string), unit: unit.to_string() }
    }
}

/// A figure a scenario wrote, relative to its output directory.
#[derive(Debug, Clone, Serialize)]
pub struct Figure {
    /// Path relative to the scenario's output directory (PNG, or animated GIF/APNG).
    pub file: String,
    /// One-line caption.
    pub caption: String,
}

impl Figure {
    /// Draws a line chart into `dir/stem.png` and `dir/stem.svg` (see [`line_chart`]) and
    /// returns the figure of its PNG, so the file listed is always the one drawn.
    pub fn chart(
        dir: &Path,
        stem: &str,
        chart: &Chart,
        series: &[Series],
        caption: impl Into<String>,
    ) -> CliResult<Figure> {
        line_chart(dir, stem, chart, series)?;
        Ok(Figure { file: format!("{stem}.png"), caption: caption.into() })
    }
}

/// What a scenario run produced.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// The scenario's name (`triangle`).
    pub name: String,
    /// A title for the report.
    pub title: String,
    /// Rows of the summary table.
    pub metrics: Vec<Metric>,
    /// Figures, in the order the report shows them.
    pub figures: Vec<Figure>,
    /// Other files written (CSV, JSON), relative to the output directory.
    pub files: Vec<String>,
    /// The scenario's own summary (written as `summary.json`).
    pub summary: serde_json::Value,
}

/// A scenario runner: executes scenario files of one `kind`.
pub trait Runner: Sync {
    /// The `kind` value this runner executes.
    fn kind(&self) -> &'static str;
    /// Runs the scenario described by `text` (the TOML file's content; `source` names it
    /// in error messages). Bad input is a [`CliError::Input`].
    fn run(&self, name: &str, text: &str, source: &str, options: &RunOptions) -> CliResult<Outcome>;
}

/// A built-in scenario: a name, a one-line description and its embedded file.
#[derive(Debug, Clone, Copy)]
pub struct Builtin {
    /// The name `vservo run NAME` takes.
    pub name: &'static str,
    /// One line for `vservo list`.
    pub description: &'static str,
    /// The scenario file.
    pub toml: &'static str,
}

/// Every built-in scenario, in the order `vservo run` runs them.
pub const BUILTINS: &[Builtin] = &[
    Builtin {
        name: "triangle",
        description:
            "pan-tilt tracking with distance and motion estimation (Firouzi & Najjaran 2010, Table 1)",
        toml: include_str!("../../scenarios/triangle.toml"),
    },
    Builtin {
        name: "visp-point",
        description: "one point, desired interaction matrix: ViSP's run, iteration by iteration",
        toml: include_str!("../../scenarios/visp-point.toml"),
    },
    Builtin {
        name: "visp-four-points",
        description: "four points, mean interaction matrix, twist clamping: ViSP's run",
        toml: include_str!("../../scenarios/visp-four-points.toml"),
    },
    Builtin {
        name: "rail",
        description: "Crétual & Chaumette 1998: tracking a textured square on a rail from rendered images (velocity law)",
        toml: include_str!("../../scenarios/rail.toml"),
    },
    Builtin {
        name: "rail-acceleration",
        description: "Crétual & Chaumette 1998: the same square kept still by regulating (a1, a4) (acceleration law)",
        toml: include_str!("../../scenarios/rail-acceleration.toml"),
    },
    Builtin {
        name: "rail-robot",
        description: "the rail with the robot's loop timing: 20 images/s, latency, velocity-servo lag and limits",
        toml: include_str!("../../scenarios/rail-robot.toml"),
    },
    Builtin {
        name: "rail-robot-acceleration",
        description: "rail-acceleration with the robot's loop timing (acceleration law, 20 images/s)",
        toml: include_str!("../../scenarios/rail-robot-acceleration.toml"),
    },
    Builtin {
        name: "rail-robot-adaptive",
        description: "rail-robot with an innovation-adaptive filter of the object's motion (and its one-step prediction)",
        toml: include_str!("../../scenarios/rail-robot-adaptive.toml"),
    },
    Builtin {
        name: "rail-occluded",
        description: "rail-robot with a still textured bar in front of the rail hiding up to 30 % of the square",
        toml: include_str!("../../scenarios/rail-occluded.toml"),
    },
    Builtin {
        name: "align",
        description: "Crétual & Chaumette 1998: aligning the image plane with a plane, open- and closed-loop fixation",
        toml: include_str!("../../scenarios/align.toml"),
    },
];

/// Every runner.
pub fn runners() -> Vec<&'static dyn Runner> {
    vec![&triangle::TriangleRunner, &servo_points::PointServoRunner, &rail::RailRunner, &align::AlignRunner]
}

/// The built-in scenario called `name`.
pub fn builtin(name: &str) -> Option<&'static Builtin> {
    BUILTINS.iter().find(|b| b.name == name)
}

/// The `kind` of a scenario file, checked against the known runners.
pub fn kind_of(text: &str, source: &str) -> CliResult<&'static dyn Runner> {
    let table: toml::Table = parse_located(text, source)?;
    reject_non_finite(&table, "", text, source)?;
    let kind = match table.get("kind") {
        Some(toml::Value::String(k)) => k.clone(),
        Some(_) => return Err(CliError::input(source, "key `kind` must be a string")),
        None => {
            return Err(CliError::input(
                source,
                format!("missing key `kind` (one of: {})", kinds().join(", ")),
            ))
        }
    };
    runners().into_iter().find(|r| r.kind() == kind).ok_or_else(|| {
        CliError::input(source, format!("unknown kind `{kind}` (one of: {})", kinds().join(", ")))
    })
}

fn kinds() -> Vec<&'static str> {
    runners().iter().map(|r| r.kind()).collect()
}

/// Refuses any NaN or infinite number anywhere in a scenario file, naming its key and line:
/// no scenario parameter is meaningful as NaN, so this one check covers every runner.
fn reject_non_finite(table: &toml::Table, prefix: &str, text: &str, source: &str) -> CliResult<()> {
    fn check(value: &toml::Value, key: &str, text: &str, source: &str) -> CliResult<()> {
        match value {
            toml::Value::Float(f) if !f.is_finite() => {
                // The key as written on its line: the last dotted segment, without indices.
                let bare = key.split('[').next().unwrap_or(key);
                let leaf = bare.rsplit('.').next().unwrap_or(bare);
                let line = text
                    .lines()
                    .position(|l| {
                        let l = l.trim_start();
                        l.starts_with(leaf) && l[leaf.len()..].trim_start().starts_with('=')
                    })
                    .map(|i| format!("line {}: ", i + 1))
                    .unwrap_or_default();
                Err(CliError::input(source, format!("{line}`{key}` = {f} is not a finite number")))
            }
            toml::Value::Table(t) => reject_non_finite(t, key, text, source),
            toml::Value::Array(a) => {
                a.iter().enumerate().try_for_each(|(i, v)| check(v, &format!("{key}[{i}]"), text, source))
            }
            _ => Ok(()),
        }
    }
    for (k, v) in table {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        check(v, &key, text, source)?;
    }
    Ok(())
}

/// Line and column (1-based) of a byte offset in `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Parses a scenario file, with line and column in the message.
pub fn parse_located<T: serde::de::DeserializeOwned>(text: &str, source: &str) -> CliResult<T> {
    toml::from_str(text).map_err(|e| {
        let msg = e.message().trim().to_string();
        match e.span() {
            Some(span) => {
                let (l, c) = line_column(text, span.start);
                CliError::input(source, format!("line {l}, column {c}: {msg}"))
            }
            None => CliError::input(source, msg),
        }
    })
}

/// A check for a finite value in a range, with the key named in the error.
pub fn check_range(source: &str, key: &str, value: f64, min: f64, max: f64) -> CliResult<f64> {
    if value.is_finite() && value >= min && value <= max {
        Ok(value)
    } else {
        Err(CliError::input(source, format!("`{key}` = {value} is out of range (allowed: {min} to {max})")))
    }
}

/// Where a scenario's output goes: written in a temporary sibling directory and renamed
/// into place when complete, so a failed run leaves no half-written directory and an
/// earlier one untouched.
pub struct StagedDir {
    staging: PathBuf,
    target: PathBuf,
}

impl StagedDir {
    /// Creates the staging directory beside `target`.
    pub fn new(target: &Path) -> CliResult<Self> {
        let parent = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(|e| CliError::io(parent, e))?;
        let name =
            target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        let staging = parent.join(format!(".{name}.partial-{}", std::process::id()));
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(|e| CliError::io(&staging, e))?;
        }
        std::fs::create_dir_all(&staging).map_err(|e| CliError::io(&staging, e))?;
        Ok(Self { staging, target: target.to_path_buf() })
    }

    /// The directory to write into.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Replaces the target by the staged directory.
    pub fn commit(self) -> CliResult<PathBuf> {
        if self.target.exists() {
            let old = self.staging.with_extension("old");
            std::fs::rename(&self.target, &old).map_err(|e| CliError::io(&self.target, e))?;
            std::fs::rename(&self.staging, &self.target).map_err(|e| CliError::io(&self.target, e))?;
            std::fs::remove_dir_all(&old).map_err(|e| CliError::io(&old, e))?;
        } else {
            std::fs::rename(&self.staging, &self.target).map_err(|e| CliError::io(&self.target, e))?;
        }
        let target = self.target.clone();
        std::mem::forget(self);
        Ok(target)
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.staging);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_numbers_are_refused_with_their_key_and_line() {
        let text = "kind = \"x\"\n[camera]\nfocal = 500.0\nnoise = nan\n";
        let table: toml::Table = toml::from_str(text).unwrap();
        let err = reject_non_finite(&table, "", text, "s.toml").unwrap_err().to_string();
        assert!(err.contains("s.toml") && err.contains("line 4") && err.contains("`camera.noise`"), "{err}");
        let text = "gains = [1.0, inf]\n";
        let table: toml::Table = toml::from_str(text).unwrap();
        let err = reject_non_finite(&table, "", text, "s.toml").unwrap_err().to_string();
        assert!(err.contains("line 1") && err.contains("`gains[1]`"), "{err}");
    }

    #[test]
    fn parse_errors_carry_line_and_column() {
        #[derive(Debug, serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        #[allow(dead_code)]
        struct Config {
            gain: f64,
        }
        let err = parse_located::<Config>("gain = 1.0\ngian = 2.0\n", "s.toml").unwrap_err().to_string();
        assert!(err.starts_with("s.toml: line 2, column 1:") && err.contains("gian"), "{err}");
    }

    #[test]
    fn staged_directory_replaces_the_target_only_on_commit() {
        let root = std::env::temp_dir().join(format!("vservo-staged-{}", std::process::id()));
        let target = root.join("out");
        std::fs::create_dir_all(&target).unwrap();
        std::fs::write(target.join("old.txt"), "old").unwrap();
        {
            let staged = StagedDir::new(&target).unwrap();
            std::fs::write(staged.path().join("new.txt"), "new").unwrap();
            // Dropped without commit: the earlier output stays as it was.
        }
        assert!(target.join("old.txt").exists() && !target.join("new.txt").exists());
        let staged = StagedDir::new(&target).unwrap();
        std::fs::write(staged.path().join("new.txt"), "new").unwrap();
        staged.commit().unwrap();
        assert!(!target.join("old.txt").exists() && target.join("new.txt").exists());
        assert_eq!(std::fs::read_dir(&root).unwrap().count(), 1, "no staging directory left behind");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
