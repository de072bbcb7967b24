//! CPU time (not wall time: the machine may be shared) of motion estimates on a procedural
//! pair: `cargo run --release -p vservo --example motion_cpu -- [WxH] [model] [iterations]`
//! (the constant model on a translation of (1.5, -1) px, the others on a small similarity).

use vservo::motion::synthetic::similarity_pair;
use vservo::motion::{MotionConfig, MotionEstimator, MotionModelKind, Pyramid, DEFAULT_LEVELS};

/// User + system CPU time of this process in seconds (from /proc; 10 ms ticks).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = f.get(11).and_then(|s| s.parse().ok()).unwrap_or(0.0)
        + f.get(12).and_then(|s| s.parse().ok()).unwrap_or(0.0);
    ticks / 100.0
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let size = args.get(1).map(String::as_str).unwrap_or("256x256");
    let (w, h) =
        size.split_once('x').map(|(a, b)| (a.parse().unwrap(), b.parse().unwrap())).unwrap_or((256, 256));
    let kind = args.get(2).and_then(|s| MotionModelKind::from_name(s)).unwrap_or(MotionModelKind::Affine);
    let n: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(200);
    // The constant model runs on the translation alone, the others on the similarity.
    let (i1, i2) = similarity_pair(w, h, kind != MotionModelKind::Constant);
    let mut p = Pyramid::new();
    let c0 = cpu_seconds();
    let mut fastest_pyramid = f64::INFINITY;
    for _ in 0..n {
        let t = std::time::Instant::now();
        p.build(&i1, DEFAULT_LEVELS).unwrap();
        fastest_pyramid = fastest_pyramid.min(t.elapsed().as_secs_f64());
    }
    let c1 = cpu_seconds();
    let mut est = MotionEstimator::new(MotionConfig::new(kind)).unwrap();
    let mut passes = 0;
    // The fastest run's wall time too: on a shared machine some runs go untouched by other
    // processes, and the minimum is what the code costs.
    let mut fastest = f64::INFINITY;
    for _ in 0..n {
        let t = std::time::Instant::now();
        passes = est.estimate(&i1, &i2, None, None).unwrap().passes();
        fastest = fastest.min(t.elapsed().as_secs_f64());
    }
    let c2 = cpu_seconds();
    println!(
        "{w}x{h} {}: pyramid {:.3} ms CPU ({:.3} ms fastest wall), estimate {:.3} ms CPU, fastest {:.3} ms wall ({} passes, {n} runs)",
        kind.name(),
        (c1 - c0) * 1e3 / n as f64,
        fastest_pyramid * 1e3,
        (c2 - c1) * 1e3 / n as f64,
        fastest * 1e3,
        passes
    );
}
