//! Criterion benches of the motion estimator: pyramids, and constant/affine/quadratic
//! estimates (both pyramids included) on a procedural texture moved by a small similarity
//! (t = (1.5, -1) px, 0.01 rad, scale 1.01; the constant model on the translation alone);
//! and affine estimates on the photos of the shared data folder under a known affine motion
//! (`motion/photo-affine/{photo}/{256x256,640x480}`, `synthetic::photo_pair`: the pairs of
//! `vservo bench` and `scripts/peers/ecc.py`), skipped with a note when the folder
//! (`$VSERVO_DATA`, else `../shared/data` beside the repository) is absent.
//!
//! ```sh
//! cargo bench -p vservo --bench motion -- photo-affine
//! MOTION_BENCH_SIZE=640x480 cargo bench -p vservo --bench motion
//! ```

use std::path::PathBuf;

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use vservo::image::GrayImage;
use vservo::motion::synthetic::{photo_pair, similarity_pair};
use vservo::motion::{MotionConfig, MotionEstimator, MotionModelKind, Pyramid, DEFAULT_LEVELS};

const SIZES: [(usize, usize); 3] = [(256, 256), (640, 480), (1920, 1080)];
const PHOTOS: [&str; 5] = ["astronaut.png", "brick.png", "coffee.png", "grass.png", "hubble_deep_field.jpg"];
const PHOTO_SIZES: [(usize, usize); 2] = [(256, 256), (640, 480)];

fn size_filter() -> Option<String> {
    std::env::var("MOTION_BENCH_SIZE").ok()
}

fn generated(c: &mut Criterion) {
    let filter = size_filter();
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

/// The shared data folder, or `None`.
fn data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("VSERVO_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")));
    dir.is_dir().then_some(dir)
}

fn photos(c: &mut Criterion) {
    let Some(dir) = data_dir() else {
        eprintln!("note: shared data folder ($VSERVO_DATA or ../shared/data) not found, motion/photo-affine benches skipped");
        return;
    };
    let filter = size_filter();
    for name in PHOTOS {
        let photo = match image::open(dir.join(name)) {
            Ok(img) => {
                let luma = img.to_luma8();
                let (w, h) = (luma.width() as usize, luma.height() as usize);
                GrayImage::from_vec(w, h, luma.into_raw()).expect("the luma buffer of a decoded photo")
            }
            Err(e) => {
                eprintln!("note: {}: {e}, its motion/photo-affine benches skipped", dir.join(name).display());
                continue;
            }
        };
        let stem = name.split('.').next().unwrap_or(name);
        for &(w, h) in &PHOTO_SIZES {
            if filter.as_deref().is_some_and(|f| f != format!("{w}x{h}")) {
                continue;
            }
            let (i1, i2) = photo_pair(&photo, w, h);
            for correction in [true, false] {
                let config = MotionConfig {
                    interpolation_bias_correction: correction,
                    ..MotionConfig::new(MotionModelKind::Affine)
                };
                let mut est = MotionEstimator::new(config).unwrap();
                let group = if correction { "motion" } else { "motion-uncorrected" };
                c.bench_function(&format!("{group}/photo-affine/{stem}/{w}x{h}"), |bench| {
                    bench.iter(|| est.estimate(black_box(&i1), black_box(&i2), None, None).unwrap())
                });
            }
        }
    }
}

criterion_group!(motion, generated, photos);
criterion_main!(motion);
