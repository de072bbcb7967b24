//! Image-based visual servoing: a task that stacks visual features and computes the
//! robot's command, with the field's standard options.
//!
//! - [`ServoTask`]: features `s`, `s*`, the error `e = s - s*`, the interaction matrix
//!   (current, desired or mean), the task Jacobian `J = L c_J_q` of any [`Robot<N>`]
//!   (free camera: `c_J_q = I6`; pan-tilt head: its 6×2 Jacobian), the law
//!   `q̇ = -λ J⁺ e - J⁺ ∂ê/∂t` and its [`Diagnostics`];
//! - [`Gain`]: constant or adaptive (ViSP's `vpAdaptiveGain`);
//! - [`MotionCompensation`]: the estimator of `∂ê/∂t` (coloured-noise Kalman filter by
//!   default);
//! - [`project_points`]: point features of an object seen from a camera pose.
//!
//! # Matching ViSP
//!
//! With the same inputs the task gives ViSP's `vpServo` numbers (tests `visp_servo.rs`:
//! `||e||²` at every iteration of ViSP's two example runs to the digits ViSP printed, the
//! final error vector of the four-point run to 3e-10). One convention matters: ViSP's
//! simulated camera (`vpSimulatorCamera`) is said to step every 40 ms, but its period is
//! initialised from the float literal `0.040f` (`vpRobotSimulator.cpp`), i.e. `(double)0.040f =
//! 0.039999999105930328` s; simulate with that `dt` to reproduce ViSP, with exactly 0.040 a
//! run drifts by ~7e-10 (relative) an iteration.
//!
//! [`Robot<N>`]: crate::robot::Robot

pub mod compensation;
pub mod gain;
pub mod task;

pub use compensation::{ColoredNoiseParameters, FilterFactory, MotionCompensation, Passthrough};
pub use gain::Gain;
pub use task::{ControlStep, Diagnostics, InteractionMatrixChoice, ServoTask, TaskJacobian};

use nalgebra::{Isometry3, Point3};

use crate::error::Result;
use crate::feature::PointFeature;

/// The point features (normalized point and depth) of object points `o_p` seen by a camera
/// at pose `c_m_o`; [`Error::BehindCamera`](crate::Error::BehindCamera) if one is at or
/// behind the camera.
pub fn project_points(c_m_o: &Isometry3<f64>, object_points: &[Point3<f64>]) -> Result<Vec<PointFeature>> {
    object_points
        .iter()
        .map(|p| {
            let (point, depth) = crate::camera::project(c_m_o, p)?;
            PointFeature::new(point, depth)
        })
        .collect()
}
