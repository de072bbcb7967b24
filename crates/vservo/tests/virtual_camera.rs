//! The virtual pan-tilt camera against the renderer (the view rendered directly), aliasing,
//! speed, and the electronic pan-tilt loop on a rendered object that goes beyond its reach.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vservo::camera::PixelPoint;
use vservo::image::GrayImage;
use vservo::motion::MotionModelKind;
use vservo::render::{benchmark_scene, Patch, RenderSettings, Renderer, Scene, Texture};
use vservo::tracking::{InitialRegion, TrackState};
use vservo::video_tracking::video_tracker_config;
use vservo::virtual_camera::{
    view_rotation, ElectronicPanTilt, ElectronicPanTiltConfig, ViewState, VirtualPanTilt,
    VirtualPanTiltConfig,
};

/// Mean absolute difference over the central half of two images.
fn central_mad(a: &GrayImage, b: &GrayImage) -> f64 {
    let (w, h) = a.dimensions();
    let (mut sum, mut n) = (0.0, 0usize);
    for v in h / 4..3 * h / 4 {
        for u in w / 4..3 * w / 4 {
            sum += (f64::from(a.at(u, v)) - f64::from(b.at(u, v))).abs();
            n += 1;
        }
    }
    sum / n as f64
}

#[test]
fn the_view_matches_a_camera_rendered_at_the_turned_pose() {
    let config = VirtualPanTiltConfig {
        input_size: (960, 540),
        input_hfov_deg: 60.0,
        view_size: (320, 240),
        view_hfov_deg: 30.0,
        outside_gray: 0,
    };
    let mut view = VirtualPanTilt::new(config).unwrap();
    let scene = benchmark_scene().unwrap();
    let settings = RenderSettings { background: 128.0, ..RenderSettings::default() };
    let mut input_renderer = Renderer::new(*view.input_camera(), settings).unwrap();
    let mut view_renderer = Renderer::new(*view.view_camera(), settings).unwrap();
    let w_m_in = Isometry3::identity();
    input_renderer.render(&scene, &w_m_in, 0.0).unwrap();
    let input = input_renderer.image().clone();
    let (pan, tilt) = (8f64.to_radians(), -4f64.to_radians());
    view.set_orientation(pan, tilt).unwrap();
    let mut out = GrayImage::new(320, 240);
    view.resample(&input, &mut out).unwrap();
    let direct = |pan: f64, tilt: f64, renderer: &mut Renderer| {
        let r = UnitQuaternion::from_matrix(&view_rotation(pan, tilt));
        let w_m_view = w_m_in * Isometry3::from_parts(Translation3::identity(), r);
        renderer.render(&scene, &w_m_view, 0.0).unwrap();
        renderer.image().clone()
    };
    let truth = direct(pan, tilt, &mut view_renderer);
    let off = direct(pan + 0.3f64.to_radians(), tilt, &mut view_renderer);
    let err = central_mad(&out, &truth);
    let err_off = central_mad(&out, &off);
    // The direct render is sharper (the input has 1.4 input pixels per view pixel): the
    // residual is blur, far below what a 0.3° (≈ 2 view pixels) error in pan gives.
    assert!(err < 0.35 * err_off, "resampled vs direct {err:.2}, vs 0.3° off {err_off:.2}");
}

/// Variance of the central part of an image, gray levels².
fn central_variance(img: &GrayImage) -> f64 {
    let (w, h) = img.dimensions();
    let values: Vec<f64> = (h / 4..3 * h / 4)
        .flat_map(|v| (w / 4..3 * w / 4).map(move |u| (u, v)))
        .map(|(u, v)| f64::from(img.at(u, v)))
        .collect();
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    values.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / values.len() as f64
}

#[test]
fn downscaling_three_times_leaves_no_more_than_a_box_filter() {
    // Input 960x720 at 60°, view 320x240 at 60°: 3 input pixels per view pixel.
    let config = VirtualPanTiltConfig {
        input_size: (960, 720),
        input_hfov_deg: 60.0,
        view_size: (320, 240),
        view_hfov_deg: 60.0,
        outside_gray: 0,
    };
    let mut view = VirtualPanTilt::new(config).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let patterns = [
        // White noise: all frequencies.
        GrayImage::from_fn(960, 720, |_, _| rng.gen_range(28u8..=228)),
        // A grating at 0.4 cycles/pixel, above the view's Nyquist frequency (1/6).
        GrayImage::from_fn(960, 720, |u, v| {
            (128.0 + 100.0 * (2.0 * std::f64::consts::PI * 0.4 * (u as f64 + 0.7 * v as f64)).sin()) as u8
        }),
    ];
    for (name, input) in ["noise", "grating"].iter().zip(&patterns) {
        let mut out = GrayImage::new(320, 240);
        view.resample(&input.clone(), &mut out).unwrap();
        // The reference: the 3x3 box average of each view pixel's footprint, and the
        // aliased answer, point sampling.
        let boxed = GrayImage::from_fn(320, 240, |u, v| {
            let s: u32 = (0..3)
                .flat_map(|dy| (0..3).map(move |dx| (dx, dy)))
                .map(|(dx, dy)| u32::from(input.at(3 * u + dx, 3 * v + dy)))
                .sum();
            ((s + 4) / 9) as u8
        });
        let point = GrayImage::from_fn(320, 240, |u, v| input.at(3 * u + 1, 3 * v + 1));
        let (e, e_box, e_point) =
            (central_variance(&out), central_variance(&boxed), central_variance(&point));
        eprintln!("{name}: trilinear {e:.1}, box {e_box:.1}, point {e_point:.1}");
        assert!(e <= e_box, "{name}: energy {e:.1} above the box filter's {e_box:.1}");
        assert!(e < 0.2 * e_point, "{name}: energy {e:.1} vs point sampling {e_point:.1}");
    }
}

/// Timing means something only in an optimised build without debug assertions:
/// `cargo test --release -p vservo --test virtual_camera`.
#[test]
#[cfg_attr(debug_assertions, ignore = "timing: run with --release")]
fn full_hd_to_vga_resamples_in_a_few_milliseconds() {
    let mut view = VirtualPanTilt::new(VirtualPanTiltConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let input = GrayImage::from_fn(1920, 1080, |_, _| rng.gen());
    view.set_orientation(0.1, -0.05).unwrap();
    let mut out = GrayImage::new(640, 480);
    let mut times = Vec::new();
    for _ in 0..15 {
        let t = Instant::now();
        view.resample(&input, &mut out).unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    eprintln!("resample 1920x1080 -> 640x480: median {median:.2} ms");
    // Measured 6.0 ms (median, `vservo bench --filter eptz/resample`, release, 2-core
    // machine shared with other builds); the bound leaves room for a loaded CI runner.
    assert!(median < 25.0, "median {median:.2} ms");
}

/// A textured square 2 m away swings left and right, `x(t) = A sin(2π t / T)`, over a still
/// textured wall, in a 640×360 input at 60°; the 320×240 view at 30° can pan ±15°, and the
/// square swings to ±22°: beyond the view's reach on both sides for about a quarter of each
/// swing. The loop is the command's: the videos' tracker on pyramid level 1, λ = 2.
///
/// - No frame is `Following` (reported `tracking`) with the square's true centre outside the
///   view, nor beyond the view's reach by more than the tracker's error (0.5°, 5 px): there
///   the state is `AtLimit`, and such frames occur on both sides.
/// - Within reach, 3 / λ after the start, the square's true centre is within 5 % of the view's
///   width of the view's centre.
#[test]
fn the_view_waits_at_its_limit_while_the_object_is_beyond_its_reach() {
    let (width, height, hfov) = (640usize, 360usize, 60.0f64);
    let camera = VirtualPanTiltConfig {
        input_size: (width, height),
        input_hfov_deg: hfov,
        view_size: (320, 240),
        view_hfov_deg: 30.0,
        outside_gray: 128,
    };
    let (depth, side, amplitude, period, fps) = (2.0, 0.24, 0.81, 6.0, 25.0);
    let mut scene = Scene::new();
    let wall = Arc::new(Texture::noise(21, 256, 2.5, 30.0).unwrap());
    scene.push(Patch::infinite_plane(wall, 1.5, 1.5, Isometry3::translation(0.0, 0.0, 5.0)).unwrap());
    let square = Arc::new(Texture::noise(22, 128, 1.5, 45.0).unwrap());
    let index =
        scene.push(Patch::rectangle(square, side, side, Isometry3::translation(0.0, 0.0, depth)).unwrap());
    let view = VirtualPanTilt::new(camera).unwrap();
    let input = *view.input_camera();
    let pan_limit = view.pan_limit();
    let settings = RenderSettings { noise_sigma: 1.0, noise_seed: 5, ..RenderSettings::default() };
    let mut renderer = Renderer::new(input, settings).unwrap();
    let x_at = |t: f64| amplitude * (2.0 * std::f64::consts::PI * t / period).sin();
    let truth = |t: f64| PixelPoint::new(input.u0() + input.px() * x_at(t) / depth, input.v0());
    let half = input.px() * side / depth / 2.0;
    let c0 = truth(0.0);
    let (u, v) = ((c0.u - half + 4.0).ceil() as usize, (c0.v - half + 4.0).ceil() as usize);
    let box_side = (2.0 * half - 8.0).floor() as usize;
    let lambda = 2.0;
    let mut tracker = video_tracker_config(MotionModelKind::Affine, true, 1);
    tracker.nominal_frame_period = Some(1.0 / fps);
    tracker.initial_region = Some(InitialRegion::Rectangle { u, v, width: box_side, height: box_side });
    let mut eptz =
        ElectronicPanTilt::new(ElectronicPanTiltConfig { camera, tracker, lambda, tracking_level: 1 })
            .unwrap();
    let frames = (1.6 * period * fps) as usize;
    let (mut at_limit_right, mut at_limit_left, mut worst_in_reach, mut in_reach) = (0, 0, 0.0f64, 0);
    for k in 0..frames {
        let t = k as f64 / fps;
        scene.set_pose(index, Isometry3::translation(x_at(t), 0.0, depth)).unwrap();
        renderer.render(&scene, &Isometry3::identity(), t).unwrap();
        let update = eptz.update(renderer.image(), t).unwrap();
        assert_eq!(update.track.state, TrackState::Tracking, "frame {k}");
        let c = truth(t);
        let q = update.homography * Vector3::new(c.u, c.v, 1.0);
        let (vu, vv) = (q.x / q.z, q.y / q.z);
        let inside = q.z > 0.0 && (0.0..320.0).contains(&vu) && (0.0..240.0).contains(&vv);
        // The pan that centres the square's true centre.
        let wanted = (x_at(t) / depth).atan();
        match update.view_state {
            ViewState::Following => {
                assert!(
                    inside,
                    "frame {k}: following, the square's centre ({vu:.1}, {vv:.1}) outside the view"
                );
                assert!(
                    wanted.abs() < pan_limit + 0.5f64.to_radians(),
                    "frame {k}: following the square {:.2}° beyond the limit",
                    (wanted.abs() - pan_limit).to_degrees()
                );
                if t >= 3.0 / lambda {
                    in_reach += 1;
                    worst_in_reach = worst_in_reach.max((vu - 159.5).hypot(vv - 119.5) / 320.0);
                }
            }
            ViewState::AtLimit => {
                assert!((update.pan.abs() - pan_limit).abs() < 1e-9, "frame {k}: at its limit");
                if update.pan > 0.0 {
                    at_limit_right += 1;
                } else {
                    at_limit_left += 1;
                }
            }
            ViewState::Holding => panic!("frame {k}: holding while tracking"),
        }
    }
    eprintln!(
        "at the limit {at_limit_right} (right) / {at_limit_left} (left) frames; within reach, {in_reach} frames, \
         worst offset {:.2} % of the view's width",
        100.0 * worst_in_reach
    );
    // A quarter of each swing beyond reach: about 1.5 s, 37 frames, a side.
    assert!(
        at_limit_right > 20 && at_limit_left > 20,
        "at the limit {at_limit_right} / {at_limit_left} frames"
    );
    assert!(in_reach > 60, "{in_reach} frames within reach after settling");
    assert!(
        worst_in_reach < 0.05,
        "within reach, {:.1} % of the view's width off centre",
        100.0 * worst_in_reach
    );
}
