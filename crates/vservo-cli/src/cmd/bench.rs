//! `vservo bench`: built-in benchmarks on generated data, single-threaded unless the name
//! says so.

use clap::Args;

use crate::bench::{measure, BenchCase};
use crate::error::{CliError, CliResult};

/// A group of benchmarks: the prefix of its names and the function that prepares them.
type Group = (&'static str, fn() -> Vec<BenchCase>);

/// Every built-in benchmark whose name contains `filter` (all with `None`). Cases are built
/// lazily per group so a filter skips the set-up of the others.
pub fn cases(filter: Option<&str>) -> Vec<BenchCase> {
    let groups: Vec<Group> = vec![
        ("loop/visp-four-points", crate::scenario::servo_points::bench_cases),
        ("loop/triangle", crate::scenario::triangle::bench_cases),
        ("render", crate::cmd::render::bench_cases),
        ("motion", crate::cmd::motion::motion_bench_cases),
        ("pyramid", crate::cmd::motion::pyramid_bench_cases),
        ("loop/rail", crate::scenario::rail::bench_cases),
        ("loop/align", crate::scenario::align::bench_cases),
        ("track", crate::cmd::track::bench_cases),
        ("eptz", crate::cmd::eptz::bench_cases),
    ];
    let mut out = Vec::new();
    for (prefix, make) in groups {
        // A group is built when the filter could match one of its names.
        if filter.is_none_or(|f| prefix.contains(f) || f.starts_with(prefix)) {
            out.extend(make().into_iter().filter(|c| filter.is_none_or(|f| c.name.contains(f))));
        }
    }
    out
}

/// Arguments of `vservo bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Only the benchmarks whose name contains this text.
    #[arg(long)]
    pub filter: Option<String>,
    /// Print `{"benchmarks": [...]}` on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// List the benchmarks' names without running them.
    #[arg(long)]
    pub list: bool,
    /// Time budget of each benchmark, in seconds.
    #[arg(long, default_value_t = 1.0)]
    pub seconds: f64,
}

/// Runs `vservo bench`.
pub fn run(args: &BenchArgs) -> CliResult<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        return Err(CliError::Input(format!(
            "--seconds: {} is not a positive number of seconds",
            args.seconds
        )));
    }
    let mut cases = cases(args.filter.as_deref());
    if cases.is_empty() {
        return Err(CliError::Input(format!(
            "no benchmark matches `{}`",
            args.filter.as_deref().unwrap_or("")
        )));
    }
    if args.list {
        for case in &cases {
            crate::outln!("{}", case.name)?;
        }
        return Ok(());
    }
    let mut results = Vec::new();
    for case in &mut cases {
        let r = measure(case, args.seconds);
        if !args.json {
            crate::outln!(
                "{:<36} median {:>10.4} ms   min {:>10.4} ms   ({} samples)",
                r.name,
                r.median_ms,
                r.min_ms,
                r.samples
            )?;
        }
        results.push(r);
    }
    if args.json {
        crate::outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "benchmarks": results }))
                .map_err(|e| CliError::Run(e.to_string()))?
        )?;
    }
    Ok(())
}
