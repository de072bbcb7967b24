//! Rendering speed: a textured background plane and a tilted target rectangle, one frame.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Vector3};
use vservo::camera::CameraIntrinsics;
use vservo::render::{RenderSettings, Renderer};

fn bench(c: &mut Criterion) {
    let scene = vservo::render::benchmark_scene().unwrap();
    for (w, h, focal) in [(256u32, 256u32, 300.0), (640, 480, 600.0)] {
        let cam = CameraIntrinsics::centred(focal, w, h).unwrap();
        let mut renderer =
            Renderer::new(cam, RenderSettings { background: 128.0, ..RenderSettings::default() }).unwrap();
        let w_m_c = Isometry3::new(Vector3::new(0.01, 0.0, 0.0), Vector3::new(0.0, 0.02, 0.0));
        c.bench_function(&format!("render/{w}x{h}"), |b| {
            b.iter(|| renderer.render(&scene, &w_m_c, 0.0).unwrap())
        });
        let mut noisy = Renderer::new(
            cam,
            RenderSettings { background: 128.0, noise_sigma: 2.0, ..RenderSettings::default() },
        )
        .unwrap();
        c.bench_function(&format!("render/{w}x{h}/noise"), |b| {
            b.iter(|| noisy.render(&scene, &w_m_c, 0.0).unwrap())
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
