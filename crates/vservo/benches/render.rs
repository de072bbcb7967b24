//! Rendering speed: a textured background plane and a tilted target rectangle, one frame.

use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Vector3};
use vservo::camera::CameraIntrinsics;
use vservo::render::{Patch, RenderSettings, Renderer, Scene, Texture};

/// Background plane at 2 m, a 0.3 m target at 1 m tilted by 0.5 rad: the image-based
/// scenarios' typical scene.
fn two_patches() -> Scene {
    let background = Arc::new(Texture::noise(1, 256, 2.0, 40.0).unwrap());
    let target = Arc::new(Texture::noise(2, 128, 1.5, 50.0).unwrap());
    let mut scene = Scene::new();
    scene.push(Patch::infinite_plane(background, 1.0, 1.0, Isometry3::translation(0.0, 0.0, 2.0)).unwrap());
    let w_m_t = Isometry3::new(Vector3::new(0.05, -0.02, 1.0), Vector3::new(0.5, 0.2, 0.1));
    scene.push(Patch::rectangle(target, 0.3, 0.3, w_m_t).unwrap());
    scene
}

fn bench(c: &mut Criterion) {
    let scene = two_patches();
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
