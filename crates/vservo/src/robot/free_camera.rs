//! The free-flying camera: six degrees of freedom commanded by its own twist.

use nalgebra::{Isometry3, Matrix6, SMatrix, SVector, Vector6};

use super::{rate_scale, Robot, StepReport};
use crate::error::{finite, positive, Error, Result};
use crate::pose::{exponential_map, Twist};

/// A camera that moves with the twist it is given (`c_J_q = I6`); its pose in the world
/// frame is advanced by the exponential map, `w_m_c ← w_m_c exp(V dt)`, as ViSP's simulated
/// camera does. Each component of the twist is limited (default 1 m/s and 90°/s, ViSP's),
/// and a command over a limit is scaled as a whole, direction kept.
///
/// ```
/// use nalgebra::{Isometry3, Vector6};
/// use vservo::robot::{FreeCamera, Robot};
/// let mut cam = FreeCamera::new(Isometry3::identity());
/// cam.step(&Vector6::new(2.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1.0).unwrap();
/// assert!((cam.camera_pose().translation.x - 1.0).abs() < 1e-12); // clamped to 1 m/s
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FreeCamera {
    w_m_c: Isometry3<f64>,
    limits: Vector6<f64>,
}

impl FreeCamera {
    /// A free camera at pose `w_m_c`, with ViSP's default limits (1 m/s, 90°/s per axis).
    pub fn new(w_m_c: Isometry3<f64>) -> Self {
        let w = 90f64.to_radians();
        Self { w_m_c, limits: Vector6::new(1.0, 1.0, 1.0, w, w, w) }
    }

    /// Sets the per-axis limits of the linear (units/s) and angular (rad/s) velocity.
    pub fn with_limits(mut self, max_linear: f64, max_angular: f64) -> Result<Self> {
        let l = positive("max linear velocity", max_linear)?;
        let a = positive("max angular velocity", max_angular)?;
        self.limits = Vector6::new(l, l, l, a, a, a);
        Ok(self)
    }

    /// Moves the camera to a new pose.
    pub fn set_camera_pose(&mut self, w_m_c: Isometry3<f64>) {
        self.w_m_c = w_m_c;
    }

    /// Saturates and applies a twist for `dt`; the twist version of [`Robot::step`].
    pub fn apply_twist(&mut self, twist: &Twist, dt: f64) -> Result<StepReport<6>> {
        self.step(&twist.to_vector(), dt)
    }
}

impl Robot<6> for FreeCamera {
    /// The free camera's "joints" are its pose: this returns its translation and `θu`.
    fn joint_positions(&self) -> SVector<f64, 6> {
        let t = self.w_m_c.translation.vector;
        let r = self.w_m_c.rotation.scaled_axis();
        Vector6::new(t.x, t.y, t.z, r.x, r.y, r.z)
    }
    fn camera_pose(&self) -> Isometry3<f64> {
        self.w_m_c
    }
    fn camera_jacobian(&self) -> SMatrix<f64, 6, 6> {
        Matrix6::identity()
    }
    fn step(&mut self, joint_rates: &SVector<f64, 6>, dt: f64) -> Result<StepReport<6>> {
        finite("dt", dt)?;
        if dt < 0.0 {
            return Err(Error::InvalidParameter { name: "dt", value: dt, allowed: "dt >= 0" });
        }
        for v in joint_rates.iter() {
            finite("camera twist", *v)?;
        }
        let scale = rate_scale(joint_rates, &self.limits);
        let applied = joint_rates * scale;
        self.w_m_c *= exponential_map(&Twist::from_vector(&applied), dt);
        Ok(StepReport { applied, rate_scale: scale, at_position_limit: [false; 6] })
    }
}
