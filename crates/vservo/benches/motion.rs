//! Criterion benches of the motion estimator: pyramids, and constant/affine/quadratic
//! estimates (both pyramids included) on a procedural texture moved by a small similarity
//! (t = (1.5, -1) px, 0.01 rad, scale 1.01; the constant model on the translation alone).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use vservo::image::GrayImage;
use vservo::motion::synthetic::{add_noise, SineTexture};
use vservo::motion::{MotionConfig, MotionEstimator, MotionModel, MotionModelKind, Pyramid, DEFAULT_LEVELS};

const SIZES: [(usize, usize); 3] = [(256, 256), (640, 480), (1920, 1080)];

fn pair(w: usize, h: usize, rotate_and_scale: bool) -> (GrayImage, GrayImage) {
    let (s, th) = if rotate_and_scale { (1.01f64, 0.01f64) } else { (1.0, 0.0) };
    let o = [(w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0];
    let truth = MotionModel::new(
        MotionModelKind::Affine,
        o,
        [1.5, -1.0, s * th.cos() - 1.0, -s * th.sin(), s * th.sin(), s * th.cos() - 1.0, 0.0, 0.0],
    );
    let t = SineTexture::new(11, 24, 0.2, 35.0);
    let mut a = t.render(w, h, None);
    add_noise(&mut a, 2.0, 1);
    let mut b = t.render(w, h, Some(&truth));
    add_noise(&mut b, 2.0, 2);
    (a.to_u8(), b.to_u8())
}

fn benches(c: &mut Criterion) {
    let filter: Option<String> = std::env::var("MOTION_BENCH_SIZE").ok();
    for &(w, h) in &SIZES {
        if filter.as_deref().is_some_and(|f| f != format!("{w}x{h}")) {
            continue;
        }
        let (i1, i2) = pair(w, h, true);
        let (t1, t2) = pair(w, h, false);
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
