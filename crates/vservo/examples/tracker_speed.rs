//! Wall time per frame of the tracker on rendered 640×480 frames, with and without the
//! appearance model: `cargo run --release -p vservo --example tracker_speed -- [rounds]`.
//!
//! A 20 cm textured square 1 m away crosses the view at 0.25 m/s (about 4 px a frame) over a
//! textured background 3 m away, and passes behind a still strip at 0.8 m: the run holds
//! tracking, an appearance loss and the search that takes the square back. The frames are
//! rendered once; each round times one pass of each configuration, alternating, and the
//! median round is reported.

use std::sync::Arc;

use nalgebra::{Isometry3, Vector2};
use vservo::camera::CameraIntrinsics;
use vservo::image::GrayImage;
use vservo::render::{Patch, RenderSettings, Renderer, Scene, Texture};
use vservo::tracking::{InitialRegion, TrackState, Tracker, TrackerConfig};

fn frames(camera: CameraIntrinsics, n: usize) -> Vec<GrayImage> {
    let mut scene = Scene::new();
    let background = Arc::new(Texture::noise(12, 256, 3.0, 30.0).unwrap());
    scene.push(Patch::infinite_plane(background, 1.0, 1.0, Isometry3::translation(0.0, 0.0, 3.0)).unwrap());
    let object = Arc::new(Texture::noise(11, 128, 3.0, 45.0).unwrap());
    let index =
        scene.push(Patch::rectangle(object, 0.2, 0.2, Isometry3::translation(-0.5, 0.0, 1.0)).unwrap());
    let post = Arc::new(Texture::noise(21, 128, 3.0, 45.0).unwrap());
    scene.push(Patch::rectangle(post, 0.25, 0.6, Isometry3::translation(0.1, 0.0, 0.8)).unwrap());
    let settings =
        RenderSettings { background: 128.0, noise_sigma: 1.0, noise_seed: 5, ..RenderSettings::default() };
    let mut renderer = Renderer::new(camera, settings).unwrap();
    (0..n)
        .map(|k| {
            let x = -0.5 + 0.25 * k as f64 / 25.0;
            scene.set_pose(index, Isometry3::translation(x, 0.0, 1.0)).unwrap();
            renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
            renderer.image().clone()
        })
        .collect()
}

/// Seconds for one pass, and the frames tracked.
fn pass(camera: CameraIntrinsics, config: &TrackerConfig, images: &[GrayImage]) -> (f64, usize) {
    let mut tracker = Tracker::new(camera, config.clone()).unwrap();
    let mut tracked = 0;
    let t = std::time::Instant::now();
    for (k, image) in images.iter().enumerate() {
        let u = tracker.update(image, k as f64 / 25.0, Vector2::zeros()).unwrap();
        tracked += usize::from(u.state == TrackState::Tracking);
    }
    (t.elapsed().as_secs_f64(), tracked)
}

fn main() {
    let rounds: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(7);
    let camera = CameraIntrinsics::new(560.0, 560.0, 319.5, 239.5, 640, 480).unwrap();
    let n = 150;
    let images = frames(camera, n);
    // The square's box at frame 0: centre (-0.5 * 560 + 319.5, 239.5), 112 px wide.
    let region = InitialRegion::Rectangle { u: 45, v: 190, width: 100, height: 100 };
    let video = TrackerConfig { initial_region: Some(region), ..TrackerConfig::for_video() };
    let configs = [
        ("for_video without appearance", TrackerConfig { appearance: None, ..video.clone() }),
        ("for_video", video),
    ];
    let mut times = vec![Vec::new(); configs.len()];
    let mut tracked = vec![0; configs.len()];
    for _ in 0..rounds {
        for (i, (_, config)) in configs.iter().enumerate() {
            let (t, k) = pass(camera, config, &images);
            times[i].push(t);
            tracked[i] = k;
        }
    }
    for (i, (name, _)) in configs.iter().enumerate() {
        times[i].sort_by(f64::total_cmp);
        let median = times[i][rounds / 2];
        println!(
            "{name}: {:.2} ms/frame median of {rounds} rounds ({:.0} frames/s), {} of {n} frames tracking",
            1e3 * median / n as f64,
            n as f64 / median,
            tracked[i]
        );
    }
}
