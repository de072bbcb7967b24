//! Calibrated cameras with lens distortion, end to end on rendered frames
//! ([`LensRenderer`]): the tracker's centre on a distorted lens's frames, undistorted with
//! the calibration, against the pinhole truth; and the electronic pan-tilt loop on a
//! fisheye's frames, following an object beyond the reach a pinhole input would have.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use vservo::camera::{project, CameraIntrinsics, NormalizedPoint, PixelPoint};
use vservo::lens::{CalibratedCamera, LensDistortion};
use vservo::motion::MotionModelKind;
use vservo::render::{LensRenderer, Patch, RenderSettings, Scene, Texture};
use vservo::tracking::{InitialRegion, TrackState, Tracker, TrackerConfig};
use vservo::video_tracking::video_tracker_config;
use vservo::virtual_camera::{
    ElectronicPanTilt, ElectronicPanTiltConfig, VirtualPanTilt, VirtualPanTiltConfig,
};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A still camera with barrel distortion (plumb_bob) sees a 20 cm textured square 1 m away
/// move along x at 8 cm/s, 20 cm below the axis, over a textured wall 3 m away (the
/// tracker test's scene, off the axis where the lens bends it). The tracker, given the
/// camera's `K`, detects and follows it on the distorted frames; the calibration
/// undistorts its centre. Undistorted, the centre is within 0.5 px (median) of the square's
/// pinhole projection; left distorted it is more than 1 px off (the test can fail).
/// Per tracked frame of the scene below through `lens`: the undistorted centre's error and
/// the distorted centre's error against the pinhole truth (pixels).
fn barrel_run(lens: LensDistortion) -> (Vec<f64>, Vec<f64>) {
    const RATE: f64 = 25.0;
    let k = CameraIntrinsics::centred(300.0, 256, 256).unwrap();
    let camera = CalibratedCamera::new(k, lens);
    let mut scene = Scene::new();
    let wall = Arc::new(Texture::noise(12, 256, 3.0, 30.0).unwrap());
    scene.push(Patch::infinite_plane(wall, 1.0, 1.0, Isometry3::translation(0.0, 0.0, 3.0)).unwrap());
    let object = Arc::new(Texture::noise(11, 128, 3.0, 45.0).unwrap());
    let start = (-0.15, 0.2, 1.0);
    let index = scene
        .push(Patch::rectangle(object, 0.2, 0.2, Isometry3::translation(start.0, start.1, start.2)).unwrap());
    let settings =
        RenderSettings { background: 128.0, noise_sigma: 1.0, noise_seed: 7, ..RenderSettings::default() };
    let mut renderer = LensRenderer::new(camera, settings).unwrap();
    assert_eq!(renderer.face_count(), 1, "a moderate lens renders one pinhole face");
    let mut tracker = Tracker::new(k, TrackerConfig::default()).unwrap();
    let (mut undistorted, mut distorted) = (Vec::new(), Vec::new());
    for frame in 0..80 {
        let x = start.0 + 0.08 * frame as f64 / RATE;
        let pose = Isometry3::translation(x, start.1, start.2);
        scene.set_pose(index, pose).unwrap();
        renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
        let mut update = tracker.update(renderer.image(), frame as f64 / RATE, Vector2::zeros()).unwrap();
        if update.state != TrackState::Tracking {
            continue;
        }
        let (p, _) = project(&pose, &Point3::origin()).unwrap();
        let truth = k.to_pixel(p);
        let raw = update.centre.unwrap();
        distorted.push((raw.u - truth.u).hypot(raw.v - truth.v));
        camera.undistort_track_update_over(&mut update, tracker.support().map(|m| (m, 1.0))).unwrap();
        let c = update.centre.unwrap();
        undistorted.push((c.u - truth.u).hypot(c.v - truth.v));
        let s = update.centre_normalized.unwrap();
        assert!((k.to_pixel(s).u - c.u).abs() < 1e-9, "the normalized centre is the pixel one's");
        if frame > 40 {
            // 8 cm/s at 1 m: 0.08 normalized units a second, undistorted.
            let v = update.object_motion_filtered.unwrap();
            assert!((v.x - 0.08).abs() < 0.02 && v.y.abs() < 0.02, "frame {frame}: ∂ŝ/∂t = {v:?}");
        }
    }
    (undistorted, distorted)
}

#[test]
fn the_undistorted_centre_on_distorted_frames_is_the_pinhole_truth() {
    let lens = LensDistortion::from_model("plumb_bob", &[-0.35, 0.12, 0.0015, -0.001, 0.0]).unwrap();
    let (undistorted, distorted) = barrel_run(lens);
    assert!(undistorted.len() >= 70, "tracked {} of 80 frames", undistorted.len());
    let (m, raw) = (median(undistorted.clone()), median(distorted));
    let max = undistorted.iter().cloned().fold(0.0, f64::max);
    eprintln!("undistorted centre: median error {m:.3} px, max {max:.3}; distorted: median {raw:.3} px");
    assert!(m < 0.5, "undistorted centre median error {m} px (max {max})");
    assert!(max < 1.5, "undistorted centre max error {max} px");
    assert!(
        raw > 1.0,
        "the lens moves the centre by {raw} px only: the test would not see a wrong undistortion"
    );
}

/// A pose facing the camera (at the origin) along `ray`, `distance` away.
fn facing(ray: Vector3<f64>, distance: f64) -> Isometry3<f64> {
    let ray = ray.normalize();
    let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &ray).expect("not straight behind");
    Isometry3::from_parts(Translation3::from(distance * ray), rotation)
}

/// The direction of azimuth `pan` (right) and elevation `tilt` (up), radians.
fn direction(pan: f64, tilt: f64) -> Vector3<f64> {
    Vector3::new(tilt.cos() * pan.sin(), -tilt.sin(), tilt.cos() * pan.cos())
}

/// An equidistant fisheye of 180° across its 480-pixel width (a little barrel in `θ_d`)
/// sees a 40 cm square 1.5 m away swing in azimuth from -10° to 62° and back in elevation,
/// over walls around it. A pinhole input of the same focal length and size would see ±57°
/// and let a 40° view reach ±37°; through the fisheye the view reaches ±70°. The
/// electronic pan-tilt loop, given the calibration, resamples the view through the lens
/// and steers it: once settled (3 / λ after the start), the square's true centre is within
/// 5 % of the view's width of the view's centre on every frame, with the view turned beyond
/// the pinhole limit.
#[test]
fn a_fisheye_eptz_keeps_the_object_centred_beyond_the_pinhole_reach() {
    let (size, fps, lambda) = (480usize, 25.0, 2.0);
    let coefficients = [-0.01, 0.002, 0.0, 0.0];
    let lens = LensDistortion::from_model("equidistant", &coefficients).unwrap();
    // θ_d(90°) at the image's edge.
    let half = std::f64::consts::FRAC_PI_2;
    let t2 = half * half;
    let theta_d = half * (1.0 + coefficients[0] * t2 + coefficients[1] * t2 * t2);
    let k = CameraIntrinsics::centred(0.5 * size as f64 / theta_d, size as u32, size as u32).unwrap();
    let camera = CalibratedCamera::new(k, lens);
    let config = VirtualPanTiltConfig {
        input_size: (size, size),
        input_hfov_deg: 60.0, // not used with a calibration
        view_size: (160, 120),
        view_hfov_deg: 40.0,
        outside_gray: 128,
    };
    let view = VirtualPanTilt::with_input_camera(config, camera).unwrap();
    let pinhole_limit = (0.5 * size as f64 / k.px()).atan() - 20f64.to_radians();
    assert!(
        (view.pan_limit().to_degrees() - 70.0).abs() < 0.5,
        "pan limit {}",
        view.pan_limit().to_degrees()
    );
    assert!(pinhole_limit.to_degrees() < 38.0, "pinhole limit {}", pinhole_limit.to_degrees());

    let mut scene = Scene::new();
    let wall = Arc::new(Texture::noise(21, 256, 2.5, 30.0).unwrap());
    // Walls ahead and to both sides (the fisheye sees them all).
    scene.push(Patch::infinite_plane(wall.clone(), 1.5, 1.5, Isometry3::translation(0.0, 0.0, 5.0)).unwrap());
    for side in [-1.0, 1.0] {
        let turn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), side * std::f64::consts::FRAC_PI_2);
        let pose = Isometry3::from_parts(Translation3::new(side * 5.0, 0.0, 0.0), turn);
        scene.push(Patch::infinite_plane(wall.clone(), 1.5, 1.5, pose).unwrap());
    }
    let square = Arc::new(Texture::noise(22, 128, 1.5, 45.0).unwrap());
    let (distance, side) = (1.5, 0.4);
    let pan_at = |t: f64| (-10.0 + 24.0 * t).min(62.0).to_radians();
    let tilt_at = |t: f64| (8.0 - 3.0 * t).to_radians();
    let index = scene.push(
        Patch::rectangle(square, side, side, facing(direction(pan_at(0.0), tilt_at(0.0)), distance)).unwrap(),
    );
    let settings =
        RenderSettings { background: 128.0, noise_sigma: 1.0, noise_seed: 5, ..RenderSettings::default() };
    let mut renderer = LensRenderer::new(camera, settings).unwrap();

    // The square's first region: its centre's pixel, a box inside its image.
    let c0 = camera.ray_to_pixel(&direction(pan_at(0.0), tilt_at(0.0))).unwrap();
    let box_half = 0.35 * k.px() * side / distance;
    let (u, v) = ((c0.u - box_half).round() as usize, (c0.v - box_half).round() as usize);
    let box_side = (2.0 * box_half) as usize;
    let mut tracker = video_tracker_config(MotionModelKind::Affine, true, 0);
    tracker.nominal_frame_period = Some(1.0 / fps);
    tracker.initial_region = Some(InitialRegion::Rectangle { u, v, width: box_side, height: box_side });
    let mut eptz = ElectronicPanTilt::with_input_camera(
        ElectronicPanTiltConfig { camera: config, tracker, lambda, tracking_level: 0 },
        camera,
    )
    .unwrap();
    let view_width = config.view_size.0 as f64;
    let view_centre = PixelPoint::new(0.5 * (view_width - 1.0), 0.5 * (config.view_size.1 as f64 - 1.0));
    let (mut worst, mut settled, mut max_pan) = (0.0f64, 0usize, 0.0f64);
    let frames = (4.0 * fps) as usize;
    for frame in 0..frames {
        let t = frame as f64 / fps;
        let ray = direction(pan_at(t), tilt_at(t));
        scene.set_pose(index, facing(ray, distance)).unwrap();
        renderer.render(&scene, &Isometry3::identity(), t).unwrap();
        let update = eptz.update(renderer.image(), t).unwrap();
        assert_eq!(update.track.state, TrackState::Tracking, "frame {frame}");
        max_pan = max_pan.max(update.pan);
        // Where the square's true centre is in this frame's view.
        let s = NormalizedPoint::new(ray.x / ray.z, ray.y / ray.z);
        let (q, _) = eptz.view().normalized_to_view(s).unwrap();
        let p = eptz.view().view_camera().to_pixel(q);
        let offset = (p.u - view_centre.u).hypot(p.v - view_centre.v) / view_width;
        if t >= 3.0 / lambda {
            settled += 1;
            worst = worst.max(offset);
        }
    }
    eprintln!(
        "fisheye eptz: worst settled offset {:.2} % of the view's width over {settled} frames, pan up to {:.1}° \
         (pinhole limit {:.1}°)",
        100.0 * worst,
        max_pan.to_degrees(),
        pinhole_limit.to_degrees()
    );
    assert!(settled > 50);
    assert!(worst < 0.05, "the square is {:.1} % of the view's width off centre", 100.0 * worst);
    assert!(max_pan > pinhole_limit + 10f64.to_radians(), "pan reached {}°", max_pan.to_degrees());
}

/// Through a lens, a view pixel's input pixel and back are the identity, and the view's
/// image of a bright dot is where the lens and the view say.
#[test]
fn the_fisheye_view_maps_and_resamples_where_the_lens_says() {
    let k = CameraIntrinsics::centred(120.0, 400, 300).unwrap();
    let camera = CalibratedCamera::new(
        k,
        LensDistortion::from_model("equidistant", &[0.02, -0.004, 0.0, 0.0]).unwrap(),
    );
    let config = VirtualPanTiltConfig {
        input_size: (400, 300),
        input_hfov_deg: 60.0,
        view_size: (160, 120),
        view_hfov_deg: 40.0,
        outside_gray: 0,
    };
    let mut view = VirtualPanTilt::with_input_camera(config, camera).unwrap();
    let (pan, tilt) = (50f64.to_radians(), -12f64.to_radians());
    view.set_orientation(pan, tilt).unwrap();
    for &(u, v) in &[(10.0, 7.0), (79.5, 59.5), (150.0, 110.0)] {
        let p = view.view_to_input(PixelPoint::new(u, v)).unwrap();
        let back = view.input_to_view(p).unwrap();
        assert!((back.u - u).abs() < 1e-6 && (back.v - v).abs() < 1e-6, "({u}, {v}) -> {p:?} -> {back:?}");
    }
    // A Gaussian dot in the input at the pixel the view's centre sees, 20 px to the right.
    let spot = view.view_to_input(PixelPoint::new(99.5, 59.5)).unwrap();
    let input = vservo::image::GrayImage::from_fn(400, 300, |u, v| {
        let d2 = (u as f64 - spot.u).powi(2) + (v as f64 - spot.v).powi(2);
        (200.0 * (-d2 / 8.0).exp()) as u8
    });
    let mut out = vservo::image::GrayImage::new(160, 120);
    view.resample(&input, &mut out).unwrap();
    let ((cu, cv), _) = out.intensity_centroid().expect("the dot is in the view");
    assert!(
        (cu - 99.5).abs() < 0.5 && (cv - 59.5).abs() < 0.5,
        "dot at ({cu:.2}, {cv:.2}), expected (99.5, 59.5)"
    );
    assert!(VirtualPanTilt::with_input_camera(
        VirtualPanTiltConfig { input_size: (401, 300), ..config },
        camera
    )
    .is_err());
}

/// The follow loop with a lens: a simulated ideal head whose camera has barrel distortion
/// (rendered through it) follows a square circling the camera at 0.1 rad/s 3 m away, with
/// [`HeadFollower::with_lens`]. Once settled (2 s after detection) the square's true
/// centre, projected by the pinhole camera of the same `K`, is within 2 px of the principal
/// point, and the head pans at the square's rate within 2 %.
#[test]
fn the_head_follows_through_a_distorted_lens() {
    use vservo::follow::{HeadFollower, HeadFollowerConfig};
    use vservo::motion::MotionConfig;
    use vservo::pose::Twist;
    use vservo::robot::{PanTiltHead, Robot};
    use vservo::tracking::{RegionRefinement, SupportGrowth};
    const RATE: f64 = 0.1;
    const DISTANCE: f64 = 3.0;
    const PERIOD: f64 = 0.04;
    let head_at_rest = PanTiltHead::new(0.0, 0.0).unwrap();
    let r_bc = head_at_rest.camera_pose_at(&Vector2::zeros()).rotation;
    let mut scene = Scene::new();
    let wall = Arc::new(Texture::noise(11, 256, 2.0, 40.0).unwrap());
    scene.push(
        Patch::infinite_plane(wall, 2.0, 2.0, Isometry3::from_parts(Translation3::new(8.0, 0.0, 0.0), r_bc))
            .unwrap(),
    );
    let object = Arc::new(Texture::noise(7, 128, 3.0, 50.0).unwrap());
    let object_pose = Isometry3::from_parts(Translation3::new(DISTANCE, 0.0, 0.0), r_bc);
    let velocity = Twist::new(Vector3::new(RATE * DISTANCE, 0.0, 0.0), Vector3::new(0.0, RATE, 0.0));
    let index =
        scene.push(Patch::rectangle(object, 0.6, 0.6, object_pose).unwrap().with_velocity(velocity).unwrap());
    let k = CameraIntrinsics::centred(277.128, 320, 240).unwrap();
    let lens = LensDistortion::from_model("plumb_bob", &[-0.3, 0.09, 0.0, 0.0, 0.0]).unwrap();
    let camera = CalibratedCamera::new(k, lens);
    let mut renderer =
        LensRenderer::new(camera, RenderSettings { background: 128.0, ..RenderSettings::default() }).unwrap();
    let mut motion = MotionConfig::new(MotionModelKind::Affine);
    motion.levels = 4;
    let mut tracker = TrackerConfig {
        motion,
        refinement: Some(RegionRefinement::default()),
        support_growth: Some(SupportGrowth::default()),
        nominal_frame_period: Some(PERIOD),
        ..TrackerConfig::default()
    };
    tracker.detection.min_area = 50;
    let config = HeadFollowerConfig { camera: k, tracker, lambda: 2.0, period: PERIOD };
    let mut follower = HeadFollower::with_lens(config, lens).unwrap();
    let mut head = PanTiltHead::new(0.0, 0.0).unwrap();
    let (mut detected, mut errors, mut pans) = (None, Vec::new(), Vec::new());
    for step in 0..200 {
        let t = step as f64 * PERIOD;
        let w_m_c = head.camera_pose();
        renderer.render(&scene, &w_m_c, t).unwrap();
        let u = follower.update(&mut head, renderer.image(), t).unwrap();
        assert!(!matches!(u.track.state, TrackState::Lost(_)), "lost at frame {step}: {:?}", u.track.state);
        if u.track.state == TrackState::Tracking {
            let at = *detected.get_or_insert(t);
            if t >= at + 2.0 {
                let centre = w_m_c.inverse() * scene.patches()[index].pose_at(t) * Point3::origin();
                let (p, _) = project(&Isometry3::identity(), &centre).unwrap();
                let truth = k.to_pixel(p);
                errors.push((truth.u - k.u0()).hypot(truth.v - k.v0()));
                pans.push((t, u.joint_positions.x));
            }
        }
    }
    assert!(detected.expect("the square was detected") < 1.0);
    let max = errors.iter().copied().fold(0.0, f64::max);
    let ((t0, q0), (t1, q1)) = (pans[0], pans[pans.len() - 1]);
    let rate = -(q1 - q0) / (t1 - t0);
    eprintln!("follow through a lens: true centre up to {max:.2} px off the principal point; pan rate {rate:.4} rad/s");
    assert!(max < 2.0, "true centre up to {max} px off over {} frames", errors.len());
    assert!((rate - RATE).abs() < 0.02 * RATE, "pan rate {rate} rad/s");
}
