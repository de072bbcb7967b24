//! Scenarios: experiments described by TOML files, built-in ones embedded in the binary.
//!
//! A scenario file names its `kind` (which runner executes it) and the runner's parameters.
//! Built-in scenarios are such files, embedded with `include_str!`, so `vservo show NAME`
//! prints exactly what `vservo run NAME` runs. A new scenario joins `vservo run` (and the
//! report) by adding its file to [`BUILTINS`] and its runner to [`runners`].

pub mod batch;
pub mod triangle;

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{CliError, CliResult};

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
pub const BUILTINS: &[Builtin] = &[Builtin {
    name: "triangle",
    description: "pan-tilt tracking with distance and motion estimation (Firouzi & Najjaran 2010, Table 1)",
    toml: include_str!("../../scenarios/triangle.toml"),
}];

/// Every runner.
pub fn runners() -> Vec<&'static dyn Runner> {
    vec![&triangle::TriangleRunner]
}

/// The built-in scenario called `name`.
pub fn builtin(name: &str) -> Option<&'static Builtin> {
    BUILTINS.iter().find(|b| b.name == name)
}

/// The `kind` of a scenario file, checked against the known runners.
pub fn kind_of(text: &str, source: &str) -> CliResult<&'static dyn Runner> {
    let table: toml::Table = toml::from_str(text).map_err(|e| CliError::input(source, toml_message(&e)))?;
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

/// Parses a scenario file into its typed configuration; errors name the file, the key, and
/// the line and column.
pub fn parse<T: serde::de::DeserializeOwned>(text: &str, source: &str) -> CliResult<T> {
    toml::from_str(text).map_err(|e| CliError::input(source, toml_message(&e)))
}

/// A TOML error as one readable message with its line and column.
pub fn toml_message(e: &toml::de::Error) -> String {
    let msg = e.message().trim().to_string();
    match e.span() {
        Some(span) => format!("{msg} (at byte {}..{})", span.start, span.end),
        None => msg,
    }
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
