//! The tracker as a library component, on rendered sequences with known truth: detection,
//! following (median error under 0.5 px), losses with their reasons, re-detection, a
//! caller-given region, and bad input refused.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Vector2};
use vservo::camera::{project, CameraIntrinsics, PixelPoint};
use vservo::image::GrayImage;
use vservo::render::{Patch, RenderSettings, Renderer, Scene, Texture};
use vservo::tracking::{
    FrameSource, FramesInMemory, InitialRegion, LossReason, SupportGrowth, SupportTransport, TrackState,
    Tracker, TrackerConfig,
};

const SIZE: u32 = 256;
const FOCAL: f64 = 300.0;
const RATE: f64 = 25.0;

/// A still camera sees a 20 cm textured square 1 m away move at `speed` m/s along x over a
/// textured background 3 m away; `jump_at` moves it 0.2 m (60 px) further at one frame.
/// Returns the frames and the square's true centre in each.
fn sequence(
    frames: usize,
    speed: f64,
    jump_at: Option<usize>,
    noise: f64,
) -> (Vec<GrayImage>, Vec<PixelPoint>) {
    let camera = camera();
    let mut scene = Scene::new();
    let background = Arc::new(Texture::noise(12, 256, 3.0, 30.0).unwrap());
    scene.push(Patch::infinite_plane(background, 1.0, 1.0, Isometry3::translation(0.0, 0.0, 3.0)).unwrap());
    let object = Arc::new(Texture::noise(11, 128, 3.0, 45.0).unwrap());
    let start = (-0.12, 0.05, 1.0);
    let index = scene
        .push(Patch::rectangle(object, 0.2, 0.2, Isometry3::translation(start.0, start.1, start.2)).unwrap());
    let settings =
        RenderSettings { background: 128.0, noise_sigma: noise, noise_seed: 7, ..RenderSettings::default() };
    let mut renderer = Renderer::new(camera, settings).unwrap();
    let (mut images, mut truth) = (Vec::new(), Vec::new());
    for k in 0..frames {
        let jump = if jump_at.is_some_and(|j| k >= j) { 0.2 } else { 0.0 };
        let x = start.0 + speed * k as f64 / RATE + jump;
        let pose = Isometry3::translation(x, start.1, start.2);
        scene.set_pose(index, pose).unwrap();
        renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
        images.push(renderer.image().clone());
        let (p, _) = project(&pose, &Point3::origin()).unwrap();
        truth.push(camera.to_pixel(p));
    }
    (images, truth)
}

fn camera() -> CameraIntrinsics {
    let c = (f64::from(SIZE) - 1.0) / 2.0;
    CameraIntrinsics::new(FOCAL, FOCAL, c, c, SIZE, SIZE).unwrap()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn detects_and_follows_a_moving_square_within_half_a_pixel() {
    let (images, truth) = sequence(80, 0.08, None, 1.0);
    let mut tracker = Tracker::new(camera(), TrackerConfig::default()).unwrap();
    let mut errors = Vec::new();
    let mut detected = None;
    for (k, image) in images.iter().enumerate() {
        let u = tracker.update(image, k as f64 / RATE, Vector2::zeros()).unwrap();
        if u.started {
            detected.get_or_insert(k);
        }
        if u.state == TrackState::Tracking {
            let c = u.centre.unwrap();
            errors.push((c.u - truth[k].u).hypot(c.v - truth[k].v));
            assert!(u.centre_normalized.is_some() && tracker.support().is_some());
            if !u.started {
                assert!(u.support_share.unwrap() > 0.8, "frame {k}: share {:?}", u.support_share);
                assert!(u.mean_weight.unwrap() > 0.5, "frame {k}: mean weight {:?}", u.mean_weight);
                // 0.08 m/s at 1 m seen at 300 px: 24 px/s, 0.08 in normalized units.
                let filtered = u.object_motion_filtered.unwrap();
                if k > 40 {
                    assert!((filtered.x - 0.08).abs() < 0.02, "frame {k}: ∂ŝ/∂t = {filtered:?}");
                }
            }
        } else {
            assert!(u.centre.is_none() && u.motion.is_none());
        }
    }
    let detected = detected.expect("the square is detected");
    assert!(detected <= 4, "detected at frame {detected}");
    assert_eq!(errors.len(), 80 - detected, "tracked from detection to the end");
    let m = median(errors.clone());
    let max = errors.iter().cloned().fold(0.0, f64::max);
    eprintln!("median error {m:.3} px, max {max:.3} px over {} frames", errors.len());
    assert!(m < 0.5, "median error {m} px (max {max})");
    assert!(max < 1.5, "max error {max} px");
}

#[test]
fn a_jump_of_sixty_pixels_is_a_loss_with_its_reason_then_the_square_is_found_again() {
    let (images, truth) = sequence(70, 0.08, Some(30), 1.0);
    let mut tracker = Tracker::new(camera(), TrackerConfig::default()).unwrap();
    let mut lost = None;
    let mut found_again = None;
    let mut last_error = f64::NAN;
    for (k, image) in images.iter().enumerate() {
        let u = tracker.update(image, k as f64 / RATE, Vector2::zeros()).unwrap();
        if let TrackState::Lost(reason) = &u.state {
            lost.get_or_insert((k, reason.clone()));
        }
        if lost.is_some() && u.started {
            found_again.get_or_insert(k);
        }
        if let Some(c) = u.centre {
            last_error = (c.u - truth[k].u).hypot(c.v - truth[k].v);
        }
    }
    let (k, reason) = lost.expect("the jump is reported as a loss");
    assert_eq!(k, 30, "lost at the jump, not later: {reason}");
    assert!(
        matches!(reason, LossReason::MotionUnexplained { .. } | LossReason::WeightsGone { .. }),
        "{reason:?}"
    );
    assert!(!reason.to_string().is_empty() && !reason.name().is_empty());
    let again = found_again.expect("re-detected by itself");
    assert!(again <= 36, "re-detected at frame {again}");
    assert!(last_error < 1.0, "the new track follows the square: {last_error} px");
}

#[test]
fn a_flat_frame_loses_the_track_as_texture_gone() {
    let (mut images, _) = sequence(40, 0.08, None, 0.0);
    images[20] = GrayImage::filled(SIZE as usize, SIZE as usize, 128);
    let config = TrackerConfig { redetect_after_loss: false, ..TrackerConfig::default() };
    let mut tracker = Tracker::new(camera(), config).unwrap();
    let mut states = Vec::new();
    for (k, image) in images.iter().enumerate() {
        states.push(tracker.update(image, k as f64 / RATE, Vector2::zeros()).unwrap().state);
    }
    assert_eq!(states[19], TrackState::Tracking);
    // From a textured frame to a flat one nothing explains the change; had the frame before
    // been flat too, there would be no texture to measure at all.
    assert!(
        matches!(
            states[20],
            TrackState::Lost(LossReason::MotionUnexplained { .. } | LossReason::TextureGone)
        ),
        "{:?}",
        states[20]
    );
    // Without automatic re-detection it stays lost until asked.
    assert!(states[21..].iter().all(|s| matches!(s, TrackState::Lost(_))));
    tracker.restart();
    assert_eq!(*tracker.state(), TrackState::Detecting);
}

#[test]
fn a_region_given_by_the_caller_skips_detection() {
    let (images, truth) = sequence(30, 0.08, None, 1.0);
    let t0 = truth[0];
    // The square is 60 px wide: a 50 px box on its centre.
    let region = InitialRegion::Rectangle {
        u: (t0.u - 25.0).round() as usize,
        v: (t0.v - 25.0).round() as usize,
        width: 50,
        height: 50,
    };
    let config = TrackerConfig { initial_region: Some(region), ..TrackerConfig::default() };
    let mut tracker = Tracker::new(camera(), config).unwrap();
    let mut source = FramesInMemory::new(images, RATE).unwrap();
    let first = source.next_frame().unwrap().unwrap();
    let u = tracker.update(&first.image, first.time, Vector2::zeros()).unwrap();
    assert!(u.started && u.state == TrackState::Tracking, "{u:?}");
    let mut errors = Vec::new();
    while let Some(frame) = source.next_frame().unwrap() {
        let u = tracker.update(&frame.image, frame.time, Vector2::zeros()).unwrap();
        assert_eq!(u.state, TrackState::Tracking, "frame {}", frame.index);
        let c = u.centre.unwrap();
        // The box's centre is within half a pixel of the square's: the displacement is what
        // is tracked.
        let (du, dv) = (c.u - t0.u, c.v - t0.v);
        let (tu, tv) = (truth[frame.index].u - t0.u, truth[frame.index].v - t0.v);
        errors.push((du - tu).hypot(dv - tv));
    }
    let m = median(errors);
    assert!(m < 0.5, "median displacement error {m} px");
}

#[test]
fn the_support_moved_by_the_whole_model_follows_a_square_that_comes_closer() {
    // A square approaching the camera grows in the image: the translated support keeps its
    // size, the one moved by the affine model grows with it.
    let camera = camera();
    let mut scene = Scene::new();
    let background = Arc::new(Texture::noise(12, 256, 3.0, 30.0).unwrap());
    scene.push(Patch::infinite_plane(background, 1.0, 1.0, Isometry3::translation(0.0, 0.0, 3.0)).unwrap());
    let object = Arc::new(Texture::noise(11, 128, 3.0, 45.0).unwrap());
    let index =
        scene.push(Patch::rectangle(object, 0.2, 0.2, Isometry3::translation(0.0, 0.0, 1.2)).unwrap());
    let mut renderer =
        Renderer::new(camera, RenderSettings { background: 128.0, ..RenderSettings::default() }).unwrap();
    let mut images = Vec::new();
    for k in 0..40 {
        scene.set_pose(index, Isometry3::translation(0.002 * k as f64, 0.0, 1.2 - 0.008 * k as f64)).unwrap();
        renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
        images.push(renderer.image().clone());
    }
    let area = |transport| {
        let region = InitialRegion::Rectangle { u: 108, v: 108, width: 40, height: 40 };
        let config = TrackerConfig {
            initial_region: Some(region),
            support_transport: transport,
            ..TrackerConfig::default()
        };
        let mut tracker = Tracker::new(camera, config).unwrap();
        let mut last = 0;
        for (k, image) in images.iter().enumerate() {
            let u = tracker.update(image, k as f64 / RATE, Vector2::zeros()).unwrap();
            assert_eq!(u.state, TrackState::Tracking, "{transport:?}, frame {k}");
            last = u.support_area;
        }
        last
    };
    // Depth 1.2 m → 0.888 m: the square's side grows by 1.2 / 0.888 = 1.35, its area by 1.83.
    let translated = area(SupportTransport::Translation);
    let moved = area(SupportTransport::Model);
    assert_eq!(translated, 1600);
    let growth = moved as f64 / 1600.0;
    assert!((growth - 1.83).abs() < 0.1, "support area grew by {growth}");
}

#[test]
fn bad_input_is_an_error_not_a_state() {
    let mut tracker = Tracker::new(camera(), TrackerConfig::default()).unwrap();
    let image = GrayImage::filled(SIZE as usize, SIZE as usize, 100);
    tracker.update(&image, 0.0, Vector2::zeros()).unwrap();
    assert!(tracker.update(&GrayImage::filled(10, 10, 0), 0.04, Vector2::zeros()).is_err());
    assert!(tracker.update(&image, 0.0, Vector2::zeros()).is_err(), "time must increase");
    assert!(tracker.update(&image, 0.08, Vector2::new(f64::NAN, 0.0)).is_err());
    let region = InitialRegion::Rectangle { u: 250, v: 0, width: 20, height: 20 };
    let mut t = Tracker::new(camera(), TrackerConfig::default()).unwrap();
    t.start_at(region);
    assert!(t.update(&image, 0.0, Vector2::zeros()).is_err(), "a region outside the image");
    let mut config = TrackerConfig::default();
    config.loss.min_mean_weight = 2.0;
    assert!(Tracker::new(camera(), config).is_err());
}

/// A square with large flat regions (a bright disc on a flat field, a dark bar) moving over
/// grass-like texture: differencing finds its edges only.
fn smooth_object_sequence(frames: usize) -> (Vec<GrayImage>, Vec<PixelPoint>, Vec<Vec<bool>>) {
    let camera = camera();
    let mut scene = Scene::new();
    let background = Arc::new(Texture::noise(12, 256, 2.0, 35.0).unwrap());
    scene.push(Patch::infinite_plane(background, 1.0, 1.0, Isometry3::translation(0.0, 0.0, 3.0)).unwrap());
    let picture = GrayImage::from_fn(128, 128, |u, v| {
        let (x, y) = (u as f64 - 64.0, v as f64 - 64.0);
        if x.hypot(y) < 38.0 {
            215
        } else if (20..34).contains(&v) && (30..100).contains(&u) {
            40
        } else {
            150
        }
    });
    let object = Arc::new(Texture::from_image(&picture).unwrap());
    let start = (-0.12, 0.03, 1.0);
    let index = scene
        .push(Patch::rectangle(object, 0.2, 0.2, Isometry3::translation(start.0, start.1, start.2)).unwrap());
    let settings = RenderSettings {
        background: 128.0,
        noise_sigma: 1.0,
        noise_seed: 3,
        labels: true,
        ..RenderSettings::default()
    };
    let mut renderer = Renderer::new(camera, settings).unwrap();
    let (mut images, mut truth, mut masks) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..frames {
        let pose = Isometry3::translation(start.0 + 0.08 * k as f64 / RATE, start.1, start.2);
        scene.set_pose(index, pose).unwrap();
        renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
        images.push(renderer.image().clone());
        masks.push(renderer.labels().unwrap().as_slice().iter().map(|&l| l == index as u16 + 1).collect());
        let (p, _) = project(&pose, &Point3::origin()).unwrap();
        truth.push(camera.to_pixel(p));
    }
    (images, truth, masks)
}

#[test]
fn the_support_grows_to_the_whole_object_and_the_centre_is_the_objects() {
    let (images, truth, masks) = smooth_object_sequence(40);
    let run = |growth: Option<SupportGrowth>| {
        // Differencing sees edges only here: accept smaller regions than the rail's 200 px.
        let mut config = TrackerConfig { support_growth: growth, ..TrackerConfig::default() };
        config.detection.min_area = 40;
        let mut tracker = Tracker::new(camera(), config).unwrap();
        let mut detected = None;
        let mut out = Vec::new();
        for (k, image) in images.iter().enumerate() {
            let u = tracker.update(image, k as f64 / RATE, Vector2::zeros()).unwrap();
            if u.started {
                detected.get_or_insert(k);
            }
            if let (Some(d), Some(c), Some(support)) = (detected, u.centre, tracker.support()) {
                let object = &masks[k];
                let inside = support.as_slice().iter().zip(object).filter(|(&s, &o)| s && o).count();
                let outside = support.as_slice().iter().zip(object).filter(|(&s, &o)| s && !o).count();
                let area = object.iter().filter(|&&o| o).count();
                let error = (c.u - truth[k].u).hypot(c.v - truth[k].v);
                out.push((k - d, inside as f64 / area as f64, outside as f64 / area as f64, error));
            }
        }
        out
    };
    let grown = run(Some(SupportGrowth::default()));
    let plain = run(None);
    for (label, r) in [("grown", &grown), ("plain", &plain)] {
        let last = r.last().unwrap();
        eprintln!(
            "{label}: after {} frames cover {:.3}, outside {:.3}, centre error {:.3} px",
            last.0, last.1, last.2, last.3
        );
    }
    let after =
        |r: &[(usize, f64, f64, f64)]| r.iter().find(|x| x.0 == 25).copied().expect("tracked 25 frames");
    let (_, cover, outside, error) = after(&grown);
    assert!(cover >= 0.9, "the grown support covers {cover} of the object after 25 frames");
    assert!(outside < 0.05, "and spills {outside} of its area onto the background");
    assert!(error < 1.0, "centre error {error} px");
    let (_, plain_cover, _, _) = after(&plain);
    assert!(plain_cover < cover, "growth adds to the detected region ({plain_cover} → {cover})");
}

/// The correction is what the least-squares affine fit of the rotation's field over the
/// support misses at `s`: fit the field over a square support numerically and compare.
#[test]
fn rotation_curvature_correction_is_what_the_affine_fit_misses() {
    use nalgebra::{DMatrix, DVector, Vector2};
    use vservo::camera::{CameraIntrinsics, NormalizedPoint};
    use vservo::image::Image;
    use vservo::tracking::rotation_curvature_correction;
    let camera = CameraIntrinsics::new(300.0, 300.0, 127.5, 127.5, 256, 256).unwrap();
    let support = Image::from_fn(256, 256, |u, v| (130..191).contains(&u) && (70..131).contains(&v));
    let omega = Vector2::new(0.05, -0.08);
    let field = |x: f64, y: f64| {
        Vector2::new(x * y * omega.x - (1.0 + x * x) * omega.y, (1.0 + y * y) * omega.x - x * y * omega.y)
    };
    let points: Vec<(f64, f64)> = (0..256 * 256)
        .filter(|i| support.as_slice()[*i])
        .map(|i| camera.to_normalized(vservo::camera::PixelPoint::new((i % 256) as f64, (i / 256) as f64)))
        .map(|p| (p.x, p.y))
        .collect();
    let a = DMatrix::from_fn(points.len(), 3, |r, c| [1.0, points[r].0, points[r].1][c]);
    let s = NormalizedPoint::new(0.14, -0.17);
    for axis in 0..2 {
        let b = DVector::from_iterator(points.len(), points.iter().map(|&(x, y)| field(x, y)[axis]));
        let fit = a.clone().svd(true, true).solve(&b, 1e-14).unwrap();
        let missed = field(s.x, s.y)[axis] - (fit[0] + fit[1] * s.x + fit[2] * s.y);
        let correction = rotation_curvature_correction(&camera, &support, s, omega)[axis];
        assert!((missed - correction).abs() < 1e-10, "axis {axis}: missed {missed}, corrected {correction}");
        assert!(missed.abs() > 1e-6, "the fit does miss something");
    }
}

#[test]
fn the_simulated_world_is_a_frame_source_the_tracker_follows() {
    use nalgebra::Vector3;
    use vservo::pose::Twist;
    use vservo::tracking::RenderedFrames;
    let mut scene = Scene::new();
    let background = Arc::new(Texture::noise(12, 256, 3.0, 30.0).unwrap());
    scene.push(Patch::infinite_plane(background, 1.0, 1.0, Isometry3::translation(0.0, 0.0, 3.0)).unwrap());
    let object = Arc::new(Texture::noise(11, 128, 3.0, 45.0).unwrap());
    let square = Patch::rectangle(object, 0.2, 0.2, Isometry3::translation(-0.1, 0.04, 1.0))
        .unwrap()
        .with_velocity(Twist::new(Vector3::new(0.06, -0.02, 0.0), Vector3::zeros()))
        .unwrap();
    let index = scene.push(square);
    let settings =
        RenderSettings { background: 128.0, noise_sigma: 1.0, noise_seed: 5, ..RenderSettings::default() };
    let mut source = RenderedFrames::new(scene, camera(), settings, RATE, 60).unwrap();
    let mut tracker = Tracker::new(camera(), TrackerConfig::default()).unwrap();
    let mut errors = Vec::new();
    while let Some(frame) = source.next_frame().unwrap() {
        let u = tracker.update(&frame.image, frame.time, Vector2::zeros()).unwrap();
        if let Some(c) = u.centre {
            let pose = source.scene().pose_at(index, frame.time).unwrap();
            let (p, _) = project(&pose, &Point3::origin()).unwrap();
            let t = camera().to_pixel(p);
            errors.push((c.u - t.u).hypot(c.v - t.v));
        }
    }
    assert!(errors.len() >= 55, "tracked {} of 60 frames", errors.len());
    let m = median(errors);
    assert!(m < 0.5, "median error {m} px");
}

/// The weighted correction is what the estimator's own fit (brightness constancy, each pixel
/// seen through its gradient and weighted by its robust weight) misses at `s`: fit the rotation's
/// quadratic field that way numerically, over a texture whose contrast is uneven (strong on one
/// side), and compare; the moments of the unweighted correction miss it there.
#[test]
fn weighted_rotation_curvature_correction_is_what_the_weighted_fit_misses() {
    use nalgebra::{DMatrix, DVector, Vector2};
    use vservo::camera::NormalizedPoint;
    use vservo::image::{GrayImageF32, Image};
    use vservo::render::Addressing;
    use vservo::tracking::{rotation_curvature_correction, weighted_rotation_curvature_correction};
    let camera = CameraIntrinsics::new(300.0, 300.0, 127.5, 127.5, 256, 256).unwrap();
    let (u0, v0, u1, v1) = (130usize, 70usize, 190usize, 130usize);
    let support = Image::from_fn(256, 256, |u, v| (u0..=u1).contains(&u) && (v0..=v1).contains(&v));
    // A texture four times stronger on the left of the square than on its right.
    let texture = Texture::noise(3, 256, 2.0, 40.0).unwrap();
    let image: GrayImage = Image::from_fn(256, 256, |u, v| {
        let t = f64::from(texture.sample_bilinear(0, u as f64, v as f64, Addressing::Repeat)) - 128.0;
        let gain = if u < 160 { 1.0 } else { 0.25 };
        (128.0 + gain * t).round().clamp(0.0, 255.0) as u8
    });
    // Robust weights: lower on a band, as an estimate leaves them.
    let weights = GrayImageF32::from_fn(256, 256, |u, v| if (90..100).contains(&v) { 0.4 } else { 1.0 }
        * if (u0..=u1).contains(&u) && (v0..=v1).contains(&v) { 1.0 } else { 0.0 });
    let omega = Vector2::new(0.05, -0.08);
    let quadratic =
        |x: f64, y: f64| Vector2::new(x * y * omega.x - x * x * omega.y, y * y * omega.x - x * y * omega.y);
    let s = NormalizedPoint::new(0.2, -0.1);
    let sp = camera.to_pixel(s);
    let at = |u: usize, v: usize| f64::from(image.at(u, v));
    let (mut rows, mut targets) = (Vec::new(), Vec::new());
    for v in v0..=v1 {
        for u in u0..=u1 {
            let w = f64::from(weights.at(u, v)).sqrt();
            let gx = (8.0 * (at(u + 1, v) - at(u - 1, v)) - (at(u + 2, v) - at(u - 2, v))) / 12.0;
            let gy = (8.0 * (at(u, v + 1) - at(u, v - 1)) - (at(u, v + 2) - at(u, v - 2))) / 12.0;
            let (du, dv) = (u as f64 - sp.u, v as f64 - sp.v);
            rows.extend([gx, gx * du, gx * dv, gy, gy * du, gy * dv].map(|r| w * r));
            let p = camera.to_normalized(PixelPoint::new(u as f64, v as f64));
            let q = quadratic(p.x, p.y);
            targets.push(w * (gx * q.x + gy * q.y));
        }
    }
    let a = DMatrix::from_row_slice(targets.len(), 6, &rows);
    let fit = a.svd(true, true).solve(&DVector::from_vec(targets), 1e-14).unwrap();
    let q = quadratic(s.x, s.y);
    let missed = Vector2::new(q.x - fit[0], q.y - fit[3]);
    let bbox = Some([u0, v0, u1, v1]);
    let weighted =
        weighted_rotation_curvature_correction(&camera, &image, &weights, &support, bbox, s, omega).unwrap();
    assert!((weighted - missed).norm() < 1e-9 * missed.norm(), "missed {missed}, corrected {weighted}");
    let moments = rotation_curvature_correction(&camera, &support, s, omega);
    assert!((moments - missed).norm() > 0.05 * missed.norm(), "uneven texture: {moments} against {missed}");
    // No texture: no fit, no correction.
    let flat = GrayImage::from_fn(256, 256, |_, _| 128);
    assert!(
        weighted_rotation_curvature_correction(&camera, &flat, &weights, &support, bbox, s, omega).is_none()
    );
}

/// A patch of a scene made for identity tests: a textured square of side `size` (m) at
/// `depth` (m), its centre at `start` (m, camera frame) moving at `velocity` (m/s) from the
/// frame `from` on (still before).
#[derive(Clone, Copy)]
struct Mover {
    seed: u64,
    size: f64,
    depth: f64,
    start: (f64, f64),
    velocity: (f64, f64),
    from: usize,
}

/// What the target (the scene's first mover) is at one frame: its true centre, its true
/// outline `(u0, v0, u1, v1)` and the share of it visible.
#[derive(Clone, Copy, Debug)]
struct Truth {
    centre: PixelPoint,
    outline: (f64, f64, f64, f64),
    visible: f64,
}

impl Truth {
    fn contains(&self, c: PixelPoint) -> bool {
        let (u0, v0, u1, v1) = self.outline;
        (u0..=u1).contains(&c.u) && (v0..=v1).contains(&c.v)
    }
}

/// Renders `movers` over a textured background 3 m away (the first mover is the target),
/// seen by the still camera, noise 1 gray level.
fn scene_sequence(frames: usize, movers: &[Mover]) -> (Vec<GrayImage>, Vec<Truth>) {
    let camera = camera();
    let mut scene = Scene::new();
    let background = Arc::new(Texture::noise(12, 256, 3.0, 30.0).unwrap());
    scene.push(Patch::infinite_plane(background, 1.0, 1.0, Isometry3::translation(0.0, 0.0, 3.0)).unwrap());
    let position = |m: &Mover, k: usize| {
        let t = k.saturating_sub(m.from) as f64 / RATE;
        (m.start.0 + m.velocity.0 * t, m.start.1 + m.velocity.1 * t)
    };
    let indices: Vec<usize> = movers
        .iter()
        .map(|m| {
            let texture = Arc::new(Texture::noise(m.seed, 128, 3.0, 45.0).unwrap());
            let (x, y) = position(m, 0);
            scene.push(
                Patch::rectangle(texture, m.size, m.size, Isometry3::translation(x, y, m.depth)).unwrap(),
            )
        })
        .collect();
    let settings = RenderSettings {
        background: 128.0,
        noise_sigma: 1.0,
        noise_seed: 5,
        labels: true,
        ..RenderSettings::default()
    };
    let mut renderer = Renderer::new(camera, settings).unwrap();
    let (mut images, mut truth) = (Vec::new(), Vec::new());
    for k in 0..frames {
        for (m, &i) in movers.iter().zip(&indices) {
            let (x, y) = position(m, k);
            scene.set_pose(i, Isometry3::translation(x, y, m.depth)).unwrap();
        }
        renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
        images.push(renderer.image().clone());
        let target = &movers[0];
        let (x, y) = position(target, k);
        let half = target.size / 2.0;
        let px = |x: f64, y: f64| {
            camera.to_pixel(vservo::camera::NormalizedPoint::new(x / target.depth, y / target.depth))
        };
        let (a, b) = (px(x - half, y - half), px(x + half, y + half));
        let label = indices[0] as u16 + 1;
        let seen = renderer.labels().unwrap().as_slice().iter().filter(|&&l| l == label).count();
        let area = (b.u - a.u) * (b.v - a.v);
        truth.push(Truth { centre: px(x, y), outline: (a.u, a.v, b.u, b.v), visible: seen as f64 / area });
    }
    (images, truth)
}

/// One frame of a run: the state's name, the reported centre.
type Run = Vec<(TrackState, Option<PixelPoint>)>;

fn run_tracker(config: TrackerConfig, images: &[GrayImage]) -> Run {
    let mut tracker = Tracker::new(camera(), config).unwrap();
    images
        .iter()
        .enumerate()
        .map(|(k, image)| {
            let u = tracker.update(image, k as f64 / RATE, Vector2::zeros()).unwrap();
            (u.state, u.centre)
        })
        .collect()
}

/// Frames reported `tracking` with the centre outside the target's outline.
fn false_frames(run: &Run, truth: &[Truth]) -> Vec<usize> {
    run.iter()
        .zip(truth)
        .enumerate()
        .filter(|(_, ((s, c), t))| *s == TrackState::Tracking && !c.is_some_and(|c| t.contains(c)))
        .map(|(k, _)| k)
        .collect()
}

/// The tracker for video (appearance, growth) from a box on the target at frame 0.
fn video_config_from(truth: &Truth) -> TrackerConfig {
    let (u0, v0, u1, v1) = truth.outline;
    let region = InitialRegion::Rectangle {
        u: u0.ceil() as usize + 2,
        v: v0.ceil() as usize + 2,
        width: (u1 - u0) as usize - 4,
        height: (v1 - v0) as usize - 4,
    };
    TrackerConfig { initial_region: Some(region), ..TrackerConfig::for_video() }
}

#[test]
fn a_support_left_on_a_still_occluder_is_lost_and_the_object_is_taken_back() {
    // The target (10 cm at 1 m: 30 px) moves 3 px a frame behind a still strip 12 cm wide
    // at 0.8 m (45 px), hidden for a few frames.
    let target =
        Mover { seed: 11, size: 0.1, depth: 1.0, start: (-0.3, 0.0), velocity: (0.25, 0.0), from: 0 };
    let post = Mover { seed: 21, size: 0.12, depth: 0.8, start: (0.0, 0.0), velocity: (0.0, 0.0), from: 0 };
    let (images, truth) = scene_sequence(60, &[target, post]);
    let run = run_tracker(video_config_from(&truth[0]), &images);
    let states: Vec<&str> = run.iter().map(|(s, _)| s.name()).collect();
    eprintln!("{}", states.join(" "));
    let false_frames = false_frames(&run, &truth);
    assert!(false_frames.len() <= 2, "tracking off the target at frames {false_frames:?}");
    let motion_only =
        run_tracker(TrackerConfig { appearance: None, ..video_config_from(&truth[0]) }, &images);
    let motion_false = self::false_frames(&motion_only, &truth);
    eprintln!(
        "tracking off the target: {} frames with the appearance model, {} without",
        false_frames.len(),
        motion_false.len()
    );
    // Not asserted: which check declares the loss. Before issue 22's estimator change (level 1
    // converged to the full resolution's tolerance) the motion alone stayed on the post
    // (29 frames off the target) and the appearance model's check declared the loss; since,
    // the motion's own check (motion_unexplained) comes first and the motion alone is not
    // fooled here. What is asserted: no frame tracking the post, a loss, and only the target
    // taken back.
    assert!(
        run.iter().any(|(s, _)| matches!(s, TrackState::Lost(_))),
        "the support left on the post is lost: {states:?}"
    );
    // Back on the target within 10 frames of its coming out whole, to the end.
    let out = (20..60).find(|&k| truth[k].visible > 0.99 && truth[k].centre.u > 128.0).unwrap();
    let back = (out..60).find(|&k| run[k].0 == TrackState::Tracking).expect("taken back");
    assert!(back <= out + 10, "out at {out}, back at {back}");
    assert!(run[back..].iter().all(|(s, _)| *s == TrackState::Tracking), "{states:?}");
    let (_, last) = run[59];
    let error = (last.unwrap().u - truth[59].centre.u).hypot(last.unwrap().v - truth[59].centre.v);
    assert!(error < 2.0, "final error {error} px");
}

#[test]
fn only_the_same_object_is_taken_back_after_a_loss() {
    // The target leaves by the right edge at frame ~25 and comes back at ~60; meanwhile
    // another square moves across the bottom of the image.
    let target =
        Mover { seed: 11, size: 0.12, depth: 1.0, start: (0.1, -0.1), velocity: (0.3, 0.0), from: 0 };
    let other =
        Mover { seed: 31, size: 0.12, depth: 1.0, start: (-0.35, 0.2), velocity: (0.15, 0.0), from: 0 };
    let frames = 100;
    let (mut images, mut truth) = scene_sequence(50, &[target, other]);
    // Back from the right edge, moving left, from frame 50.
    let back = Mover { start: (0.55, -0.1), velocity: (-0.3, 0.0), from: 50, ..target };
    let other_later = Mover { start: (other.start.0 + 0.15 * 50.0 / RATE, other.start.1), from: 50, ..other };
    let (later, later_truth) = scene_sequence(frames, &[back, other_later]);
    images.extend_from_slice(&later[50..]);
    truth.extend_from_slice(&later_truth[50..]);
    let run = run_tracker(video_config_from(&truth[0]), &images);
    let states: Vec<&str> = run.iter().map(|(s, _)| s.name()).collect();
    eprintln!("{}", states.join(" "));
    let false_frames = false_frames(&run, &truth);
    assert!(false_frames.len() <= 2, "tracking off the target at frames {false_frames:?}: {states:?}");
    // The motion alone takes the other square.
    let motion_only =
        run_tracker(TrackerConfig { appearance: None, ..video_config_from(&truth[0]) }, &images);
    let motion_false = self::false_frames(&motion_only, &truth);
    eprintln!(
        "tracking off the target: {} frames with the appearance model, {} without",
        false_frames.len(),
        motion_false.len()
    );
    assert!(motion_false.len() > 10, "without the appearance model: {motion_false:?}");
    let returned = (50..frames).find(|&k| truth[k].visible > 0.6).unwrap();
    let taken =
        (returned..frames).find(|&k| run[k].0 == TrackState::Tracking).expect("the target is taken back");
    assert!(taken <= returned + 10, "in sight at {returned}, taken back at {taken}");
}

#[test]
fn an_object_crossing_in_front_does_not_take_the_track() {
    // The target (30 px) moves right 1.2 px a frame; a second square at 0.8 m (37 px) moves
    // left 4.5 px a frame in front of it, over it at about frame 24.
    let target =
        Mover { seed: 11, size: 0.1, depth: 1.0, start: (-0.15, 0.0), velocity: (0.1, 0.0), from: 0 };
    let crossing =
        Mover { seed: 41, size: 0.1, depth: 0.8, start: (0.25, 0.0), velocity: (-0.3, 0.0), from: 0 };
    let frames = 60;
    let (images, truth) = scene_sequence(frames, &[target, crossing]);
    let run = run_tracker(video_config_from(&truth[0]), &images);
    let states: Vec<&str> = run.iter().map(|(s, _)| s.name()).collect();
    eprintln!("{}", states.join(" "));
    let false_frames = false_frames(&run, &truth);
    let motion_only =
        run_tracker(TrackerConfig { appearance: None, ..video_config_from(&truth[0]) }, &images);
    let motion_false = self::false_frames(&motion_only, &truth);
    eprintln!(
        "tracking off the target: {} frames with the appearance model, {} without",
        false_frames.len(),
        motion_false.len()
    );
    assert!(false_frames.len() <= 2, "tracking off the target at frames {false_frames:?}");
    // Back on the target within 10 frames of its being whole again, to the end.
    let whole = (25..frames).find(|&k| truth[k].visible > 0.99).unwrap();
    let back = (whole..frames).find(|&k| run[k].0 == TrackState::Tracking).expect("taken back");
    assert!(back <= whole + 10, "whole at {whole}, back at {back}");
    assert!(run[back..].iter().all(|(s, _)| *s == TrackState::Tracking), "{states:?}");
    let last = run[frames - 1].1.unwrap();
    let error = (last.u - truth[frames - 1].centre.u).hypot(last.v - truth[frames - 1].centre.v);
    assert!(error < 2.0, "final error {error} px");
}

#[test]
fn the_grown_support_does_not_cost_precision_on_a_textured_square() {
    // A textured square over a textured background: the detected support is most of it, and
    // growth must not move the reported centre off the integrated one's sub-pixel precision
    // (recentred on the current frame's support, rounded to whole pixels, it did: median
    // 0.29 px, max 0.66, against 0.17 without growth).
    let (images, truth) = sequence(80, 0.08, None, 1.0);
    let errors = |growth: Option<SupportGrowth>| {
        let config = TrackerConfig { support_growth: growth, ..TrackerConfig::default() };
        let mut tracker = Tracker::new(camera(), config).unwrap();
        let mut errors = Vec::new();
        for (k, image) in images.iter().enumerate() {
            let u = tracker.update(image, k as f64 / RATE, Vector2::zeros()).unwrap();
            if let Some(c) = u.centre {
                errors.push((c.u - truth[k].u).hypot(c.v - truth[k].v));
            }
        }
        let max = errors.iter().cloned().fold(0.0, f64::max);
        (median(errors), max)
    };
    let (grown, grown_max) = errors(Some(SupportGrowth::default()));
    let (plain, plain_max) = errors(None);
    eprintln!(
        "median (max) error: grown {grown:.3} ({grown_max:.3}) px, plain {plain:.3} ({plain_max:.3}) px"
    );
    assert!(grown <= plain, "growth costs precision: median {grown} px against {plain} px");
    assert!(grown_max < 0.4, "max error with growth {grown_max} px");
}

#[test]
fn a_detected_blob_that_does_not_move_is_dropped_as_never_moved() {
    // The target (30 px) moves 3 px a frame for the two frames detection needs, then stands:
    // the track started on it never moves, like one started on the background a person
    // uncovered.
    let moving =
        Mover { seed: 11, size: 0.1, depth: 1.0, start: (-0.1, 0.0), velocity: (0.25, 0.0), from: 0 };
    let (mut images, _) = scene_sequence(3, &[moving]);
    let stop = (moving.start.0 + moving.velocity.0 * 2.0 / RATE, moving.start.1);
    let (still, _) = scene_sequence(21, &[Mover { start: stop, velocity: (0.0, 0.0), ..moving }]);
    images.extend(still.into_iter().skip(3));
    let run = run_tracker(TrackerConfig::for_video(), &images);
    let states: Vec<&str> = run.iter().map(|(s, _)| s.name()).collect();
    let started = states.iter().position(|&s| s == "confirming").expect("detected");
    let dropped = run.iter().position(|(s, _)| matches!(s, TrackState::Lost(_))).expect("dropped");
    assert!(
        matches!(&run[dropped].0, TrackState::Lost(LossReason::NeverMoved { path, frames: 10 }) if *path < 2.0),
        "{:?}",
        run[dropped].0
    );
    assert_eq!(dropped, started + 10, "{states:?}");
    assert!(!states.contains(&"tracking"), "reported tracking on a still blob: {states:?}");
}

#[test]
fn a_detected_blob_that_moves_is_tracking_once_confirmed_and_a_start_box_at_once() {
    // The target moves 3 px a frame: its track is confirming for the frame it was detected
    // at, tracking from the next (3 px > 2 px), on the target to the end.
    let target =
        Mover { seed: 11, size: 0.1, depth: 1.0, start: (-0.1, 0.0), velocity: (0.25, 0.0), from: 0 };
    let (images, truth) = scene_sequence(16, &[target]);
    let run = run_tracker(TrackerConfig::for_video(), &images);
    let states: Vec<&str> = run.iter().map(|(s, _)| s.name()).collect();
    let started = states.iter().position(|&s| s == "confirming").expect("detected");
    assert_eq!(states[started + 1..], vec!["tracking"; 15 - started][..], "{states:?}");
    assert!(false_frames(&run, &truth).is_empty(), "{states:?}");
    // From a start box: the caller's object, tracking from the first frame.
    let boxed = run_tracker(video_config_from(&truth[0]), &images);
    assert!(boxed.iter().all(|(s, _)| *s == TrackState::Tracking), "{boxed:?}");
}
