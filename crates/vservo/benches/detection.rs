//! Moving-object detection on a 256×256 pair: a 60×60 textured square moved by (3, 2) px over
//! a textured background.

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vservo::detection::{detect_moving_object, DetectionParameters};
use vservo::image::GrayImage;

fn frames() -> (GrayImage, GrayImage) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let background: Vec<u8> = (0..256 * 256).map(|_| rng.gen_range(30..225)).collect();
    let object: Vec<u8> = (0..60 * 60).map(|_| rng.gen_range(30..225)).collect();
    let frame = |x0: usize, y0: usize| {
        GrayImage::from_fn(256, 256, |u, v| {
            if (x0..x0 + 60).contains(&u) && (y0..y0 + 60).contains(&v) {
                object[(v - y0) * 60 + u - x0]
            } else {
                background[v * 256 + u]
            }
        })
    };
    (frame(90, 100), frame(93, 102))
}

fn bench(c: &mut Criterion) {
    let (a, b) = frames();
    let p = DetectionParameters::default();
    c.bench_function("detection/256x256", |bench| {
        bench.iter(|| detect_moving_object(&a, &b, &p).unwrap().unwrap().area())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
