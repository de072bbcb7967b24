//! `vservo run`: run built-in scenarios or a user's scenario file, print the summary table,
//! write the output directory.

use std::path::{Path, PathBuf};

use clap::Args;

use crate::error::{CliError, CliResult};
use crate::report::format_number;
use crate::scenario::{self, Outcome, RunOptions, StagedDir};

/// Arguments of `vservo run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// A built-in scenario name (see `vservo list`) or a scenario file (`.toml`). Without it,
    /// every built-in scenario runs.
    pub scenario: Option<String>,
    /// Output directory.
    #[arg(long, default_value = "vservo-out")]
    pub out: PathBuf,
    /// Base seed of the random number generators (run i uses seed + i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of seeded runs of each scenario, run in parallel.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub runs: u64,
    /// Bound the number of worker threads (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Image measurement noise (normalized units, std. dev.), for scenarios that have it.
    #[arg(long)]
    pub image_noise: Option<f64>,
    /// Run the triangle on this pan-tilt camera (a URL, e.g.
    /// `visca-udp://127.0.0.1:52381?table=emulated-triangle-visca`) in real time, one sample
    /// every the file's `sample_period` seconds; overrides the file's `head`.
    #[arg(long, value_name = "URL")]
    pub head: Option<String>,
    /// Shortened runs (fewer samples), for smoke tests.
    #[arg(long)]
    pub quick: bool,
    /// No progress on stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the summary as JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write, into this directory, a Foxglove MCAP of each scenario whose camera images
    /// exist (rail: NAME.mcap; align: NAME_<condition>.mcap), the first seed's run.
    #[arg(long, value_name = "DIR")]
    pub mcap: Option<PathBuf>,
}

/// Runs `vservo run`.
pub fn run(args: &RunArgs) -> CliResult<()> {
    if let Some(n) = args.image_noise {
        scenario::check_range("--image-noise", "--image-noise", n, 0.0, 1.0)?;
    }
    if let Some(j) = args.jobs {
        if j == 0 {
            return Err(CliError::Input("--jobs: must be at least 1".into()));
        }
        // A global pool: the scenarios' batches use rayon's default pool.
        let _ = rayon::ThreadPoolBuilder::new().num_threads(j).build_global();
    }
    let selected: Vec<(String, String, String)> = match &args.scenario {
        None => scenario::BUILTINS
            .iter()
            .map(|b| (b.name.to_string(), b.toml.to_string(), format!("built-in scenario `{}`", b.name)))
            .collect(),
        Some(s) => {
            if let Some(b) = scenario::builtin(s) {
                vec![(b.name.to_string(), b.toml.to_string(), format!("built-in scenario `{}`", b.name))]
            } else if s.ends_with(".toml") || Path::new(s).exists() {
                let text = std::fs::read_to_string(s).map_err(|e| CliError::Input(format!("{s}: {e}")))?;
                let name = Path::new(s)
                    .file_stem()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "scenario".into());
                vec![(name, text, s.clone())]
            } else {
                let names: Vec<&str> = scenario::BUILTINS.iter().map(|b| b.name).collect();
                return Err(CliError::Input(format!(
                    "no built-in scenario or file `{s}` (built-in: {})",
                    names.join(", ")
                )));
            }
        }
    };
    if selected.is_empty() {
        eprintln!("no built-in scenarios yet");
        return Ok(());
    }
    // Check every file before running anything, so bad input costs nothing.
    let mut jobs = Vec::new();
    for (name, text, source) in &selected {
        let runner = scenario::kind_of(text, source)?;
        if args.head.is_some() && runner.kind() != "triangle" {
            return Err(CliError::Input(format!(
                "--head: only the triangle scenario runs on a head, not `{name}` (kind `{}`)",
                runner.kind()
            )));
        }
        jobs.push((name, text, source, runner));
    }
    let staged = StagedDir::new(&args.out)?;
    // A --mcap directory inside --out goes into the staged output, which replaces --out whole.
    let mcap = args.mcap.as_ref().map(|d| match d.strip_prefix(&args.out) {
        Ok(inside) => staged.path().join(inside),
        Err(_) => d.clone(),
    });
    let mut outcomes = Vec::new();
    let bar = scenario::batch::progress_bar(!args.quiet && jobs.len() > 1, jobs.len() as u64, "scenarios");
    for (name, text, source, runner) in jobs {
        bar.set_message(name.clone());
        let dir = staged.path().join(name);
        std::fs::create_dir_all(&dir).map_err(|e| CliError::io(&dir, e))?;
        let options = RunOptions {
            out_dir: dir.clone(),
            seed: args.seed,
            runs: args.runs as usize,
            image_noise: args.image_noise,
            quick: args.quick,
            progress: !args.quiet,
            head: args.head.clone(),
            mcap: mcap.clone(),
        };
        let outcome = runner.run(name, text, source, &options)?;
        let summary_path = dir.join("summary.json");
        let json =
            serde_json::to_string_pretty(&outcome.summary).map_err(|e| CliError::Run(e.to_string()))?;
        std::fs::write(&summary_path, json).map_err(|e| CliError::io(&summary_path, e))?;
        outcomes.push(outcome);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let command: Vec<String> = std::env::args().collect();
    crate::report::write_report(staged.path(), &outcomes, &command.join(" "))?;
    let all = serde_json::json!({ "scenarios": outcomes.iter().map(|o| serde_json::json!({
        "name": o.name, "title": o.title, "metrics": o.metrics, "summary": o.summary,
    })).collect::<Vec<_>>() });
    let all_path = staged.path().join("summary.json");
    let text = serde_json::to_string_pretty(&all).map_err(|e| CliError::Run(e.to_string()))?;
    std::fs::write(&all_path, text).map_err(|e| CliError::io(&all_path, e))?;
    let out = staged.commit()?;
    if args.json {
        let all: Vec<&Outcome> = outcomes.iter().collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "scenarios": all }))
                .map_err(|e| CliError::Run(e.to_string()))?
        );
    } else {
        print!("{}", summary_table(&outcomes));
        println!("\nwrote {} (open {}/report.html)", out.display(), out.display());
    }
    Ok(())
}

/// The summary table: one block a scenario, ours beside the paper's.
pub fn summary_table(outcomes: &[Outcome]) -> String {
    let mut s = String::new();
    for o in outcomes {
        s.push_str(&format!("\n{} — {}\n", o.name, o.title));
        let w = o.metrics.iter().map(|m| m.label.chars().count()).max().unwrap_or(10).max(10);
        s.push_str(&format!("  {:<w$}  {:>14}  {:>14}  {}\n", "quantity", "vservo", "paper", "unit"));
        for m in &o.metrics {
            s.push_str(&format!(
                "  {:<w$}  {:>14}  {:>14}  {}\n",
                m.label,
                format_number(m.ours),
                m.paper.as_deref().unwrap_or("—"),
                m.unit
            ));
        }
    }
    s
}
