//! One whole 600-sample run of the `triangle` scenario, condition distance_motion
//! (estimator, control law and head, single-threaded).

use criterion::{criterion_group, criterion_main, Criterion};
use vservo::simulation::{Condition, TriangleConfig};

fn triangle(c: &mut Criterion) {
    let config = TriangleConfig::paper();
    c.bench_function("triangle/distance_motion/600", |b| {
        b.iter(|| config.run(Condition::DistanceMotion, 1).unwrap().samples.len())
    });
    let mut noisy = TriangleConfig::paper();
    noisy.image_noise = 0.002;
    c.bench_function("triangle/distance_motion/600/noise0.002", |b| {
        b.iter(|| noisy.run(Condition::DistanceMotion, 1).unwrap().samples.len())
    });
}

criterion_group!(benches, triangle);
criterion_main!(benches);
