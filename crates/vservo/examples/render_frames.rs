//! Renders the bench scene (`benches/render.rs`) a number of times, for instruction counts:
//!
//! ```text
//! cargo build --release -p vservo --example render_frames
//! valgrind --tool=callgrind --toggle-collect='*Renderer*render*' \
//!     target/release/examples/render_frames 256 256 10
//! ```
//!
//! Instructions per pixel = the collected `Ir` / (frames × width × height). Also prints the
//! smallest and median wall-clock time of a frame (without valgrind: the minimum is the
//! figure least disturbed by other load).

use nalgebra::{Isometry3, Vector3};
use vservo::camera::CameraIntrinsics;
use vservo::render::{RenderSettings, Renderer};

fn main() {
    let args: Vec<u32> = std::env::args().skip(1).map(|a| a.parse().expect("integer argument")).collect();
    let (w, h, frames) = match args[..] {
        [w, h, n] => (w, h, n),
        _ => (256, 256, 10),
    };
    let scene = vservo::render::benchmark_scene().unwrap();
    let focal = if w == 256 { 300.0 } else { 600.0 };
    let cam = CameraIntrinsics::centred(focal, w, h).unwrap();
    let mut renderer =
        Renderer::new(cam, RenderSettings { background: 128.0, ..RenderSettings::default() }).unwrap();
    let w_m_c = Isometry3::new(Vector3::new(0.01, 0.0, 0.0), Vector3::new(0.0, 0.02, 0.0));
    let mut sum = 0u64;
    let mut times = Vec::with_capacity(frames as usize);
    for _ in 0..frames {
        let start = std::time::Instant::now();
        renderer.render(&scene, &w_m_c, 0.0).unwrap();
        times.push(start.elapsed().as_secs_f64() * 1e3);
        sum += renderer.image().as_slice().iter().map(|&p| u64::from(p)).sum::<u64>();
    }
    times.sort_by(f64::total_cmp);
    let (min, median) =
        (times.first().copied().unwrap_or(0.0), times.get(times.len() / 2).copied().unwrap_or(0.0));
    println!("{w}x{h}, {frames} frames, checksum {sum}, frame time min {min:.3} ms, median {median:.3} ms");
}
