//! `vservo bench`: built-in benchmarks on generated data, single-threaded unless the name
//! says so.

use std::time::Instant;

use clap::Args;

use crate::error::{CliError, CliResult};

/// One benchmark: a stable name and the work of one sample. The closure owns its data,
/// prepared before timing starts.
pub struct BenchCase {
    /// Stable name, e.g. `motion/affine/256x256`.
    pub name: String,
    /// One sample of the work.
    pub run: Box<dyn FnMut()>,
}

impl BenchCase {
    /// A case from a name and its work.
    pub fn new(name: impl Into<String>, run: impl FnMut() + 'static) -> Self {
        Self { name: name.into(), run: Box::new(run) }
    }
}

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

/// Timing of one benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchResult {
    /// The case's name.
    pub name: String,
    /// Median time of one sample, in milliseconds.
    pub median_ms: f64,
    /// Fastest sample, in milliseconds.
    pub min_ms: f64,
    /// Number of timed samples.
    pub samples: usize,
}

/// Runs a case: warm-up (at least 3 samples and 0.2 s), then samples until `budget_s`
/// seconds or 1000 samples, at least 5.
pub fn measure(case: &mut BenchCase, budget_s: f64) -> BenchResult {
    let warm = Instant::now();
    let mut n = 0;
    while n < 3 || warm.elapsed().as_secs_f64() < 0.2 {
        (case.run)();
        n += 1;
    }
    let mut times = Vec::new();
    let start = Instant::now();
    while times.len() < 5 || (start.elapsed().as_secs_f64() < budget_s && times.len() < 1000) {
        let t = Instant::now();
        (case.run)();
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let median = if times.len() % 2 == 1 {
        times[times.len() / 2]
    } else {
        0.5 * (times[times.len() / 2 - 1] + times[times.len() / 2])
    };
    BenchResult { name: case.name.clone(), median_ms: median, min_ms: times[0], samples: times.len() }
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
            println!("{}", case.name);
        }
        return Ok(());
    }
    let mut results = Vec::new();
    for case in &mut cases {
        let r = measure(case, args.seconds);
        if !args.json {
            println!(
                "{:<36} median {:>10.4} ms   min {:>10.4} ms   ({} samples)",
                r.name, r.median_ms, r.min_ms, r.samples
            );
        }
        results.push(r);
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "benchmarks": results }))
                .map_err(|e| CliError::Run(e.to_string()))?
        );
    }
    Ok(())
}
