//! Criterion benches of the motion estimator: pyramids, and constant/affine/quadratic
//! estimates (both pyramids included) on a procedural texture moved by a small similarity
//! (t = (1.5, -1) px, 0.01 rad, scale 1.01; the constant model on the translation alone).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use vservo::motion::synthetic::similarity_pair;
use vservo::motion::{MotionConfig, MotionEstimator, MotionModelKind, Pyramid, DEFAULT_LEVELS};

const SIZES: [(usize, usize); 3] = [(256, 256), (640, 480), (1920, 1080)];

fn benches(c: &mut Criterion) {
    let filter: Option<String> = std::env::var("MOTION_BENCH_SIZE").ok();
    for &(w, h) in &SIZES {
        if filter.as_deref().is_some_and(|f| f != format!("{w}x{h}")) {
            continue;
        }
        let (i1, i2) = similarity_pair(w, h, true);
        let (t1, t2) = similarity_pair(w, h, false);
        let mut p = Pyramid::new();
        c.bench_function(&format!("pyramid/{w}x{h}"), |b| {
            b.iter(|| p.build(black_box(&i1), DEFAULT_LEVELS).unwrap())
        });
        for kind in [MotionModelKind::Constant, MotionModelKind::Affine, MotionModelKind::Quadratic] {
            let mut est = MotionEstimator::new(MotionConfig::new(kind)).unwrap();
            // The constant model on a pure translation, the others on the similarity.
            let (a, b) = if kind == MotionModelKind::Constant { (&t1, &t2) } else { (&i1, &i2) };
            c.bench_function(&format!("motion/{}/{w}x{h}", kind.name()), |bench| {
                bench.iter(|| est.estimate(black_box(a), black_box(b), None, None).unwrap())
            });
        }
    }
}

criterion_group!(motion, benches);
criterion_main!(motion);
