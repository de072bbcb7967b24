//! Batches of seeded runs in parallel, with progress on stderr.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;

use crate::error::CliResult;

/// A progress bar on stderr when `show` is set and stderr is a terminal; hidden otherwise.
pub fn progress_bar(show: bool, len: u64, label: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    if !show || !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    if let Ok(style) = ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {elapsed}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(label.to_string());
    bar
}

/// Runs `run(seed)` for `runs` seeds `seed0, seed0 + 1, …` on rayon's pool, in parallel,
/// with a progress bar; results come back in seed order. The first error wins.
pub fn run_seeds<T: Send>(
    runs: usize,
    seed0: u64,
    show_progress: bool,
    label: &str,
    run: impl Fn(u64) -> CliResult<T> + Sync,
) -> CliResult<Vec<T>> {
    let bar = progress_bar(show_progress, runs as u64, label);
    let out: CliResult<Vec<T>> = (0..runs as u64)
        .into_par_iter()
        .map(|i| {
            let r = run(seed0 + i);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    out
}

/// Median, 90th percentile and maximum of a sample (nearest-rank percentiles); `None` for an
/// empty sample or one with a NaN.
pub fn quantiles(values: &[f64]) -> Option<(f64, f64, f64)> {
    if values.is_empty() || values.iter().any(|v| v.is_nan()) {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    let median = if v.len() % 2 == 1 { v[v.len() / 2] } else { 0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2]) };
    Some((median, rank(0.9), v[v.len() - 1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_small_sample() {
        let (m, p90, max) = quantiles(&[5.0, 1.0, 3.0, 2.0, 4.0]).unwrap();
        assert_eq!((m, p90, max), (3.0, 5.0, 5.0));
        let (m, p90, _) = quantiles(&(1..=10).map(f64::from).collect::<Vec<_>>()).unwrap();
        assert_eq!((m, p90), (5.5, 9.0));
        assert!(quantiles(&[]).is_none());
    }

    #[test]
    fn seeds_come_back_in_order() {
        let out = run_seeds(16, 100, false, "test", |s| Ok(s * 2)).unwrap();
        assert_eq!(out, (100..116).map(|s| s * 2).collect::<Vec<_>>());
    }
}
