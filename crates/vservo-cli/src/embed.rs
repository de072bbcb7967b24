//! Scenario runs for other front ends (the Python package): one scenario, given by its
//! built-in name or its TOML text, run into a directory the caller owns, with the
//! [`Outcome`] and the CSV files it wrote handed back.
//!
//! A run is a pure function of the scenario text, the seed and `quick`: the same call
//! writes the same numbers, so sweeps can be spread over processes or machines.

use std::path::{Path, PathBuf};

use crate::error::{CliError, CliResult};
use crate::scenario::{self, Outcome, RunOptions};

/// What [`run_scenario`] produced.
#[derive(Debug, Clone)]
pub struct EmbeddedRun {
    /// The scenario's outcome (its `summary` is what `summary.json` holds).
    pub outcome: Outcome,
    /// The CSV files the scenario wrote, absolute, in the order the scenario listed them.
    pub csv_files: Vec<PathBuf>,
}

/// The text of the built-in scenario `name`, or an input error listing the built-in names.
pub fn builtin_text(name: &str) -> CliResult<&'static str> {
    scenario::builtin(name).map(|b| b.toml).ok_or_else(|| unknown_name(name))
}

fn unknown_name(name: &str) -> CliError {
    let names: Vec<&str> = scenario::BUILTINS.iter().map(|b| b.name).collect();
    CliError::Input(format!("no built-in scenario `{name}` (built-in: {})", names.join(", ")))
}

/// Runs one scenario, as `vservo run` does for one scenario with one run and no progress:
/// `name_or_text` is a built-in name (`triangle`) or a scenario file's TOML text. Files go
/// into `out_dir` (created if missing), `summary.json` included.
///
/// Errors: an unknown name or bad TOML is [`CliError::Input`] (with line and column for
/// TOML), a failure while running is [`CliError::Run`] or [`CliError::Io`].
pub fn run_scenario(name_or_text: &str, seed: u64, quick: bool, out_dir: &Path) -> CliResult<EmbeddedRun> {
    let (name, text, source) = match scenario::builtin(name_or_text) {
        Some(b) => (b.name.to_string(), b.toml, format!("built-in scenario `{}`", b.name)),
        // One word that is no built-in name is a typo, not a scenario file.
        None if !name_or_text.contains('=') && !name_or_text.contains('\n') => {
            return Err(unknown_name(name_or_text))
        }
        None => ("scenario".to_string(), name_or_text, "scenario text".to_string()),
    };
    let runner = scenario::kind_of(text, &source)?;
    std::fs::create_dir_all(out_dir).map_err(|e| CliError::io(out_dir, e))?;
    let options = RunOptions {
        out_dir: out_dir.to_path_buf(),
        seed,
        runs: 1,
        image_noise: None,
        quick,
        progress: false,
        head: None,
        mcap: None,
    };
    let outcome = runner.run(&name, text, &source, &options)?;
    let summary_path = out_dir.join("summary.json");
    let json = serde_json::to_string_pretty(&outcome.summary).map_err(|e| CliError::Run(e.to_string()))?;
    std::fs::write(&summary_path, json).map_err(|e| CliError::io(&summary_path, e))?;
    let csv_files = outcome.files.iter().filter(|f| f.ends_with(".csv")).map(|f| out_dir.join(f)).collect();
    Ok(EmbeddedRun { outcome, csv_files })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_name_is_an_input_error_listing_the_built_ins() {
        let dir = std::env::temp_dir().join(format!("vservo-embed-unknown-{}", std::process::id()));
        let err = run_scenario("triangel", 1, true, &dir).unwrap_err();
        assert!(matches!(err, CliError::Input(_)));
        assert!(err.to_string().contains("triangle"), "{err}");
        assert!(!dir.exists(), "nothing is written for bad input");
    }

    #[test]
    fn bad_toml_is_an_input_error() {
        let dir = std::env::temp_dir().join(format!("vservo-embed-bad-{}", std::process::id()));
        let err = run_scenario("kind = \"nope\"\n", 1, true, &dir).unwrap_err();
        assert!(matches!(err, CliError::Input(_)), "{err}");
    }

    #[test]
    fn triangle_quick_writes_its_csv_and_summary() {
        let dir = std::env::temp_dir().join(format!("vservo-embed-triangle-{}", std::process::id()));
        let run = run_scenario("triangle", 1, true, &dir).unwrap();
        assert_eq!(run.outcome.name, "triangle");
        assert!(!run.csv_files.is_empty());
        assert!(run.csv_files.iter().all(|p| p.exists()));
        assert!(dir.join("summary.json").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
