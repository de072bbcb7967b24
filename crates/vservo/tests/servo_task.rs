//! The servo task's physics: convergence, monotone error decrease, a pan-tilt head, motion
//! compensation of a moving target, and refusals.

use nalgebra::{Isometry3, Matrix6, Point3, Vector3, Vector6};
use proptest::prelude::*;
use vservo::camera::NormalizedPoint;
use vservo::feature::PointFeature;
use vservo::pose::pose_from_translation_theta_u;
use vservo::robot::{FreeCamera, PanTiltHead, Robot};
use vservo::servo::{
    project_points, ColoredNoiseParameters, Gain, InteractionMatrixChoice, MotionCompensation, ServoTask,
};
use vservo::Error;

fn square(half: f64) -> Vec<Point3<f64>> {
    vec![
        Point3::new(-half, -half, 0.0),
        Point3::new(half, -half, 0.0),
        Point3::new(half, half, 0.0),
        Point3::new(-half, half, 0.0),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::default() })]

    /// Near the desired pose, the `current` law (true depths) makes `||e||` decrease at every
    /// step with a small gain: `d||e||²/dt = -2λ eᵀ L L⁺ e`, and `e` lies almost in the range
    /// of `L` there.
    #[test]
    fn current_law_decreases_the_error_monotonically(
        dt in prop::array::uniform3(-0.05..0.05f64),
        dr in prop::array::uniform3(-0.05..0.05f64),
        lambda in 0.05..0.5f64,
    ) {
        let object = square(0.1);
        let c_star_m_o = Isometry3::translation(0.0, 0.0, 0.6);
        let desired = project_points(&c_star_m_o, &object).unwrap();
        let mut task = ServoTask::<_, 6>::new(desired, InteractionMatrixChoice::Current, Gain::constant(lambda).unwrap()).unwrap();
        // Start at c_m_c* c*_m_o with a small displacement c_m_c*.
        let c_m_o = pose_from_translation_theta_u(Vector3::from(dt), Vector3::from(dr)) * c_star_m_o;
        let mut camera = FreeCamera::new(Isometry3::identity());
        let w_m_o = c_m_o;
        let mut last = f64::INFINITY;
        let first_norm;
        {
            let f = project_points(&w_m_o, &object).unwrap();
            task.set_features(f).unwrap();
            first_norm = task.error().unwrap().norm();
        }
        for i in 0..100 {
            let c_m_o = camera.camera_pose().inverse() * w_m_o;
            task.set_features(project_points(&c_m_o, &object).unwrap()).unwrap();
            let (step, _) = task.step(&mut camera, 0.04).unwrap();
            let n = step.diagnostics.error_norm;
            prop_assert!(n < last || n == 0.0, "iteration {i}: ||e|| {n:e} after {last:e}");
            prop_assert!(step.diagnostics.rank == 6 && !step.diagnostics.rank_deficient);
            last = n;
        }
        // 100 steps of λ dt: the error shrank roughly as exp(-λ t).
        let expected = first_norm * (-lambda * 4.0).exp();
        prop_assert!(last < 1.5 * expected + 1e-12, "final {last:e}, expected about {expected:e}");
    }
}

/// A pan-tilt head centres a point fixed in the scene with its two joints (`J = L c_J_q`,
/// 2×2), and near convergence the error decays as `(1 - λ dt)^k`.
#[test]
fn pan_tilt_head_centres_a_fixed_point() {
    let mut head = PanTiltHead::new(10.0, 2.0).unwrap();
    // A point 20 units ahead, off to the side and above the optical axis.
    let target = Point3::new(22.0, -3.0, 12.5);
    let desired = vec![PointFeature::new(NormalizedPoint::new(0.0, 0.0), 20.0).unwrap()];
    let lambda = 2.0;
    let dt = 0.04;
    let mut task =
        ServoTask::<_, 2>::new(desired, InteractionMatrixChoice::Current, Gain::constant(lambda).unwrap())
            .unwrap();
    let mut norms = Vec::new();
    for _ in 0..250 {
        let c_m_b = head.camera_pose().inverse();
        let features = project_points(&c_m_b, &[target]).unwrap();
        task.set_features(features).unwrap();
        let (step, _) = task.step(&mut head, dt).unwrap();
        assert_eq!(step.diagnostics.rank, 2);
        norms.push(step.diagnostics.error_norm);
    }
    assert!(norms[0] > 0.1, "starts off-centre: {}", norms[0]);
    assert!(norms[249] < 1e-6 * norms[0], "final {:e}", norms[249]);
    for k in 100..200 {
        let ratio = norms[k + 1] / norms[k];
        assert!((ratio - (1.0 - lambda * dt)).abs() < 1e-3, "ratio {ratio} at {k}");
    }
    // The head looks at the target: its optical axis passes through it.
    let q = head.joint_positions();
    let c = head.optical_centre_at(&q);
    let axis = head.camera_rotation_at(&q).column(2).into_owned();
    let to_target = (target - c).normalize();
    assert!((axis - to_target).norm() < 1e-6);
}

/// A target moving at constant velocity: without compensation the law lags by `ė/λ`; the
/// term `-J⁺ ∂ê/∂t` (Kalman-filtered) removes the lag.
#[test]
fn motion_compensation_removes_the_tracking_lag() {
    let run = |compensation: Option<MotionCompensation>| {
        let dt = 0.04;
        let mut camera = FreeCamera::new(Isometry3::identity());
        let desired = vec![PointFeature::new(NormalizedPoint::new(0.0, 0.0), 1.0).unwrap()];
        let mut task =
            ServoTask::<_, 6>::new(desired, InteractionMatrixChoice::Current, Gain::constant(0.5).unwrap())
                .unwrap();
        if let Some(c) = compensation {
            task = task.with_motion_compensation(c);
        }
        let mut last = 0.0;
        for k in 0..400 {
            // The target slides along x at 5 cm/s, 1 m in front of the start.
            let target = Point3::new(0.05 * k as f64 * dt, 0.0, 1.0);
            let c_m_w = camera.camera_pose().inverse();
            task.set_features(project_points(&c_m_w, &[target]).unwrap()).unwrap();
            let (step, _) = task.step(&mut camera, dt).unwrap();
            last = step.diagnostics.error_norm;
        }
        last
    };
    let lag = run(None);
    let kalman =
        run(Some(MotionCompensation::colored_noise(0.04, ColoredNoiseParameters::default()).unwrap()));
    let raw = run(Some(MotionCompensation::unfiltered(0.04).unwrap()));
    println!("final ||e||: no compensation {lag:.3e}, Kalman {kalman:.3e}, unfiltered {raw:.3e}");
    // The lag of the plain law: a steady error whose rate cancels λ e, about v/(λ Z) split
    // between translation and rotation, well above zero.
    assert!(lag > 1e-3, "{lag:e}");
    assert!(kalman < 1e-2 * lag, "{kalman:e} vs {lag:e}");
    assert!(raw < 1e-2 * lag, "{raw:e} vs {lag:e}");
}

#[test]
fn refuses_points_behind_and_flags_rank_loss() {
    let desired = vec![PointFeature::new(NormalizedPoint::new(0.0, 0.0), 1.0).unwrap()];
    let mut task =
        ServoTask::<_, 6>::new(desired, InteractionMatrixChoice::Current, Gain::constant(1.0).unwrap())
            .unwrap();
    // Nothing set yet: an error, not a zero command.
    assert!(task.compute_control(&Matrix6::identity()).is_err());
    let behind = PointFeature { point: NormalizedPoint::new(0.1, 0.0), depth: -2.0 };
    assert!(matches!(task.set_features(vec![behind]), Err(Error::BehindCamera { .. })));
    assert!(task.set_features(vec![]).is_err());
    // A desired depth behind the camera is refused when L* is built.
    let bad = vec![PointFeature { point: NormalizedPoint::new(0.0, 0.0), depth: 0.0 }];
    assert!(
        ServoTask::<_, 6>::new(bad, InteractionMatrixChoice::Desired, Gain::constant(1.0).unwrap()).is_err()
    );

    // Two copies of one point: k = 4 but rank 2, flagged; the command is the least-squares one.
    let p = PointFeature::new(NormalizedPoint::new(0.0, 0.0), 1.0).unwrap();
    let q = PointFeature::new(NormalizedPoint::new(0.1, 0.0), 1.0).unwrap();
    let mut twice =
        ServoTask::<_, 6>::new(vec![p, p], InteractionMatrixChoice::Current, Gain::constant(1.0).unwrap())
            .unwrap();
    twice.set_features(vec![q, q]).unwrap();
    let step = twice.compute_control(&Matrix6::identity()).unwrap();
    assert_eq!(step.diagnostics.rank, 2);
    assert!(step.diagnostics.rank_deficient);
    assert!(step.command.iter().all(|v| v.is_finite()));
    let mut once =
        ServoTask::<_, 6>::new(vec![p], InteractionMatrixChoice::Current, Gain::constant(1.0).unwrap())
            .unwrap();
    once.set_features(vec![q]).unwrap();
    let single = once.compute_control(&Matrix6::identity()).unwrap();
    assert!(!single.diagnostics.rank_deficient);
    assert!((step.command - single.command).norm() < 1e-12);

    // The task's rate limits scale the whole twist and say which axes were over.
    let far = PointFeature::new(NormalizedPoint::new(3.0, 0.0), 1.0).unwrap();
    let mut limited =
        ServoTask::<_, 6>::new(vec![p], InteractionMatrixChoice::Desired, Gain::constant(1.0).unwrap())
            .unwrap()
            .with_command_limits(Vector6::repeat(1.0))
            .unwrap();
    limited.set_features(vec![far]).unwrap();
    let s = limited.compute_control(&Matrix6::identity()).unwrap();
    assert!(s.diagnostics.saturated());
    assert_eq!(s.diagnostics.saturated_axes, [true, false, false, false, true, false]);
    let u = s.diagnostics.unsaturated_command;
    assert!((s.command - u * s.diagnostics.command_scale).norm() < 1e-15);
    assert!((s.command.amax() - 1.0).abs() < 1e-15);
}

/// The adaptive gain is evaluated at `||J⁺ e||∞`, as ViSP does.
#[test]
fn adaptive_gain_is_evaluated_at_the_command_infinity_norm() {
    let p = PointFeature::new(NormalizedPoint::new(0.0, 0.0), 1.0).unwrap();
    let q = PointFeature::new(NormalizedPoint::new(0.2, -0.1), 1.0).unwrap();
    let gain = Gain::adaptive(4.0, 0.4, 30.0).unwrap();
    let mut task = ServoTask::<_, 6>::new(vec![p], InteractionMatrixChoice::Desired, gain).unwrap();
    task.set_features(vec![q]).unwrap();
    let s = task.compute_control(&Matrix6::identity()).unwrap();
    // L* at the centre with Z* = 1: J⁺ e = Lᵀ e / 2 = (-0.1, 0.05, 0, -0.05, -0.1, 0).
    let x: f64 = 0.1;
    assert!((s.diagnostics.gain - gain.value(x)).abs() < 1e-15);
    assert!((s.command[0] - gain.value(x) * 0.1).abs() < 1e-15);
}

/// The number of points may change at run time: the task re-forms `L*` and keeps going.
#[test]
fn the_number_of_points_can_change_at_run_time() {
    let object = square(0.2);
    let c_star_m_o = Isometry3::translation(0.0, 0.0, 1.0);
    let start = Isometry3::translation(0.05, -0.03, 1.2);
    let mut task = ServoTask::<_, 6>::new(
        project_points(&c_star_m_o, &object).unwrap(),
        InteractionMatrixChoice::Mean,
        Gain::constant(1.0).unwrap(),
    )
    .unwrap();
    let mut camera = FreeCamera::new(Isometry3::identity());
    let mut visible = object.clone();
    let mut last_k = 0;
    for k in 0..200 {
        if k == 50 {
            // One point is lost: three remain (k = 6, still rank 6).
            visible.truncate(3);
            task.set_desired_features(project_points(&c_star_m_o, &visible).unwrap()).unwrap();
        }
        let c_m_o = camera.camera_pose().inverse() * start;
        // Four features against three desired ones is refused, not truncated.
        if k == 50 {
            assert!(task.set_features(project_points(&c_m_o, &object).unwrap()).is_err());
        }
        task.set_features(project_points(&c_m_o, &visible).unwrap()).unwrap();
        let (step, _) = task.step(&mut camera, 0.04).unwrap();
        last_k = step.diagnostics.error.len();
        assert_eq!(step.diagnostics.rank, 6);
    }
    assert_eq!(last_k, 6);
    let c_m_o = camera.camera_pose().inverse() * start;
    assert!((c_m_o.translation.vector - c_star_m_o.translation.vector).norm() < 1e-3);
}
