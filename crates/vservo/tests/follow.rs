//! The follow loop on a simulated head: [`HeadFollower`] on rendered frames of an object
//! that circles the camera at 0.1 rad/s, turning an ideal [`PanTiltHead`] (the optical
//! centre on both axes). After settling the object stays near the image centre and the head
//! pans at the object's angular speed; a head with a joint limit waits there, `AtLimit`, while
//! the object is beyond it. Seeded and deterministic: 200 and 150 frames at 25 Hz.

use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, Vector2, Vector3};
use vservo::camera::CameraIntrinsics;
use vservo::follow::{HeadFollower, HeadFollowerConfig, ViewState};
use vservo::motion::{MotionConfig, MotionModelKind};
use vservo::pose::Twist;
use vservo::render::{Patch, RenderSettings, Renderer, Scene, Texture};
use vservo::robot::{PanTiltHead, Robot};
use vservo::tracking::{RegionRefinement, SupportGrowth, TrackState, TrackerConfig};
use vservo::video_tracking::video_tracker_config;

const RATE: f64 = 0.1; // rad/s, the object's angular speed about the camera
const DISTANCE: f64 = 3.0;
const PERIOD: f64 = 0.04;

/// The scene: a textured wall 8 m ahead of the head's home direction, and a 0.6 m square 3 m
/// ahead circling the camera at [`RATE`] to its right.
fn circling_scene() -> Scene {
    let head_at_rest = PanTiltHead::new(0.0, 0.0).unwrap();
    let r_bc = head_at_rest.camera_pose_at(&Vector2::zeros()).rotation;
    let mut scene = Scene::new();
    let wall = Arc::new(Texture::noise(11, 256, 2.0, 40.0).unwrap());
    let wall_pose = Isometry3::from_parts(Translation3::new(8.0, 0.0, 0.0), r_bc);
    scene.push(Patch::infinite_plane(wall, 2.0, 2.0, wall_pose).unwrap());
    let object = Arc::new(Texture::noise(7, 128, 3.0, 50.0).unwrap());
    let object_pose = Isometry3::from_parts(Translation3::new(DISTANCE, 0.0, 0.0), r_bc);
    let velocity = Twist::new(Vector3::new(RATE * DISTANCE, 0.0, 0.0), Vector3::new(0.0, RATE, 0.0));
    scene.push(Patch::rectangle(object, 0.6, 0.6, object_pose).unwrap().with_velocity(velocity).unwrap());
    scene
}

/// The head may pan right by 0.3 rad only (q1 ≥ -0.3): the circling object goes on to 0.6 rad
/// in 6 s. Once the head is pushed into its limit the state is `AtLimit`, the head there, and
/// the state stays so while the object is beyond the limit.
#[test]
fn the_head_waits_at_its_joint_limit_while_the_object_is_beyond_it() {
    let scene = circling_scene();
    let camera = CameraIntrinsics::centred(277.128, 320, 240).unwrap();
    let mut renderer =
        Renderer::new(camera, RenderSettings { background: 128.0, ..RenderSettings::default() }).unwrap();
    let mut tracker = video_tracker_config(MotionModelKind::Affine, true, 0);
    tracker.nominal_frame_period = Some(PERIOD);
    let config = HeadFollowerConfig { camera, tracker, lambda: 2.0, period: PERIOD };
    let mut follower = HeadFollower::new(config).unwrap();
    let limit = 0.3;
    let mut head = PanTiltHead::new(0.0, 0.0)
        .unwrap()
        .with_joint_limits(Vector2::new(-limit, -1.0), Vector2::new(limit, 1.0))
        .unwrap();
    let (mut first_at_limit, mut at_limit) = (None, 0);
    for k in 0..150 {
        let t = k as f64 * PERIOD;
        renderer.render(&scene, &head.camera_pose(), t).unwrap();
        let u = follower.update(&mut head, renderer.image(), t).unwrap();
        match u.view_state {
            ViewState::AtLimit => {
                first_at_limit.get_or_insert(k);
                at_limit += 1;
                assert_eq!(u.track.state, TrackState::Tracking, "frame {k}");
                assert!((u.joint_positions.x + limit).abs() < 0.02, "frame {k}: q1 {}", u.joint_positions.x);
            }
            state => {
                // The object's angle, 0.1 rad/s from 0, passes the limit at 3 s: before
                // that the head follows (or holds still while the tracker detects).
                assert!(first_at_limit.is_none(), "frame {k}: {state:?} after the limit was reached");
                assert_eq!(state == ViewState::Following, u.track.state == TrackState::Tracking, "frame {k}");
            }
        }
    }
    let first = first_at_limit.expect("the head reached its limit");
    // The object passes 0.3 rad at 3 s (frame 75); the head, lagging by its law, reaches the
    // limit a little later, and waits there to the end.
    assert!((60..=110).contains(&first), "first at the limit at frame {first}");
    assert_eq!(at_limit, 150 - first);
}

#[test]
fn the_head_follows_an_object_circling_the_camera() {
    let scene = circling_scene();
    let camera = CameraIntrinsics::centred(277.128, 320, 240).unwrap();
    let mut renderer =
        Renderer::new(camera, RenderSettings { background: 128.0, ..RenderSettings::default() }).unwrap();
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
    let config = HeadFollowerConfig { camera, tracker, lambda: 2.0, period: PERIOD };
    let mut follower = HeadFollower::new(config).unwrap();
    let mut head = PanTiltHead::new(0.0, 0.0).unwrap();
    let (mut detected, mut errors, mut pans) = (None, Vec::new(), Vec::new());
    for k in 0..200 {
        let t = k as f64 * PERIOD;
        renderer.render(&scene, &head.camera_pose(), t).unwrap();
        let u = follower.update(&mut head, renderer.image(), t).unwrap();
        assert!(!matches!(u.track.state, TrackState::Lost(_)), "lost at frame {k}: {:?}", u.track.state);
        if u.track.state == TrackState::Tracking {
            let at = *detected.get_or_insert(t);
            if t >= at + 2.0 {
                let c = u.track.centre.unwrap();
                errors.push((c.u - 159.5).hypot(c.v - 119.5));
                pans.push((t, u.joint_positions.x));
            }
        }
    }
    let detected = detected.expect("the object was detected");
    assert!(detected < 1.0, "detected at {detected} s");
    let max = errors.iter().copied().fold(0.0, f64::max);
    // An ideal head: what is left is the tracker's and the law's (measured 0.99 px); held to 2 px.
    assert!(max < 2.0, "centre error up to {max} px over {} frames", errors.len());
    // q1 = −pan: the head turns right (q1 decreasing) at the object's rate.
    let ((t0, q0), (t1, q1)) = (pans[0], pans[pans.len() - 1]);
    let rate = -(q1 - q0) / (t1 - t0);
    assert!((rate - RATE).abs() < 0.02 * RATE, "pan rate {rate} rad/s");
    println!("detected at {detected} s; centre error up to {max:.2} px; pan rate {rate:.4} rad/s");
}
