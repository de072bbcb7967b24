//! The follow loop on a simulated head: [`HeadFollower`] on rendered frames of an object
//! that circles the camera at 0.1 rad/s, turning an ideal [`PanTiltHead`] (the optical
//! centre on both axes). After settling the object stays near the image centre and the head
//! pans at the object's angular speed. Seeded and deterministic: 200 frames at 25 Hz.

use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, Vector2, Vector3};
use vservo::camera::CameraIntrinsics;
use vservo::follow::{HeadFollower, HeadFollowerConfig};
use vservo::motion::{MotionConfig, MotionModelKind};
use vservo::pose::Twist;
use vservo::render::{Patch, RenderSettings, Renderer, Scene, Texture};
use vservo::robot::{PanTiltHead, Robot};
use vservo::tracking::{RegionRefinement, SupportGrowth, TrackState, TrackerConfig};

const RATE: f64 = 0.1; // rad/s, the object's angular speed about the camera
const DISTANCE: f64 = 3.0;
const PERIOD: f64 = 0.04;

#[test]
fn the_head_follows_an_object_circling_the_camera() {
    let head_at_rest = PanTiltHead::new(0.0, 0.0).unwrap();
    let r_bc = head_at_rest.camera_pose_at(&Vector2::zeros()).rotation;
    let mut scene = Scene::new();
    // A wall 8 m ahead of the head's home direction (+x_b), facing it.
    let wall = Arc::new(Texture::noise(11, 256, 2.0, 40.0).unwrap());
    let wall_pose = Isometry3::from_parts(Translation3::new(8.0, 0.0, 0.0), r_bc);
    scene.push(Patch::infinite_plane(wall, 2.0, 2.0, wall_pose).unwrap());
    // The object: a 0.6 m square 3 m ahead, facing the camera, moving to the camera's right
    // (its +x) while turning about its +y (the camera's down): a screw whose axis passes
    // through the camera, so it circles it at RATE.
    let object = Arc::new(Texture::noise(7, 128, 3.0, 50.0).unwrap());
    let object_pose = Isometry3::from_parts(Translation3::new(DISTANCE, 0.0, 0.0), r_bc);
    let velocity = Twist::new(Vector3::new(RATE * DISTANCE, 0.0, 0.0), Vector3::new(0.0, RATE, 0.0));
    scene.push(Patch::rectangle(object, 0.6, 0.6, object_pose).unwrap().with_velocity(velocity).unwrap());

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
