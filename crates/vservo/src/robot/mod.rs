//! Robots that carry the camera, behind one small trait.
//!
//! A robot with `N` joints gives the pose of its camera in its base frame (`b_m_c`), the
//! Jacobian `c_J_q` (6×N) that maps joint rates to the camera twist expressed in the camera
//! frame (`V = c_J_q q̇`), and integrates one step of a joint-rate command, saturating it.

pub mod free_camera;
pub mod pan_tilt;
pub mod velocity_loop;

pub use free_camera::FreeCamera;
pub use pan_tilt::PanTiltHead;
pub use velocity_loop::{LoopStep, VelocityLoop, VelocityLoopParameters};

use nalgebra::{Isometry3, SMatrix, SVector};

use crate::error::Result;

/// What the robot did with one command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport<const N: usize> {
    /// The joint rates actually applied, after saturation.
    pub applied: SVector<f64, N>,
    /// The factor in `(0, 1]` by which the whole command was scaled to respect the rate
    /// limits (1 when no limit acted). Scaling the whole vector keeps its direction.
    pub rate_scale: f64,
    /// Joints stopped by a position limit during this step.
    pub at_position_limit: [bool; N],
}

impl<const N: usize> StepReport<N> {
    /// Whether any rate or position limit acted.
    pub fn saturated(&self) -> bool {
        self.rate_scale < 1.0 || self.at_position_limit.iter().any(|&b| b)
    }
}

/// A robot carrying a camera, with `N` joints.
pub trait Robot<const N: usize> {
    /// Current joint positions.
    fn joint_positions(&self) -> SVector<f64, N>;
    /// Pose of the camera in the robot's base frame, `b_m_c`.
    fn camera_pose(&self) -> Isometry3<f64>;
    /// The camera Jacobian `c_J_q` at the current joints: `V = c_J_q q̇`, with the twist in the
    /// camera frame.
    fn camera_jacobian(&self) -> SMatrix<f64, 6, N>;
    /// Applies the joint-rate command `q̇` for `dt` seconds, after saturation; returns what
    /// was applied. Refuses a non-finite command or `dt`.
    fn step(&mut self, joint_rates: &SVector<f64, N>, dt: f64) -> Result<StepReport<N>>;
    /// Reads the joints from the robot now and returns them. A simulated robot knows them
    /// already (the default); a real one asks its device (a camera's position inquiry), so
    /// that a loop in real time uses the joints of the moment the image is taken, not those
    /// read back after the last command.
    fn sense(&mut self) -> Result<SVector<f64, N>> {
        Ok(self.joint_positions())
    }
}

/// The factor that scales `rates` as a whole so that no component exceeds its limit
/// (ViSP's `vpRobot::saturateVelocities` rule): `min(1, min_i limit_i / |rate_i|)`.
pub fn rate_scale<const N: usize>(rates: &SVector<f64, N>, limits: &SVector<f64, N>) -> f64 {
    rates
        .iter()
        .zip(limits.iter())
        .filter(|(r, _)| r.abs() > 0.0)
        .map(|(r, l)| l / r.abs())
        .fold(1.0, f64::min)
}
