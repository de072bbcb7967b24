//! Rigid poses, velocity twists and the exponential map of SE(3).
//!
//! A pose `a_m_b` (ViSP's `aMb`) is an [`Isometry3`] that maps coordinates in frame `b` to
//! coordinates in frame `a`. A twist `V = (v, ω)` is the velocity of a frame expressed in
//! that same frame: `v` the linear velocity of its origin, `ω` its angular velocity.

use nalgebra::{Isometry3, Matrix3, Matrix6, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};

/// A velocity twist `(v, ω)`: linear velocity (units/s) and angular velocity (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity of the frame's origin, in the frame.
    pub linear: Vector3<f64>,
    /// Angular velocity of the frame, in the frame.
    pub angular: Vector3<f64>,
}

impl Twist {
    /// A twist from its linear and angular parts.
    pub const fn new(linear: Vector3<f64>, angular: Vector3<f64>) -> Self {
        Self { linear, angular }
    }

    /// The zero twist.
    pub fn zero() -> Self {
        Self::default()
    }

    /// The twist from the 6-vector `(vx, vy, vz, ωx, ωy, ωz)`.
    pub fn from_vector(v: &Vector6<f64>) -> Self {
        Self::new(v.fixed_rows::<3>(0).into(), v.fixed_rows::<3>(3).into())
    }

    /// The 6-vector `(vx, vy, vz, ωx, ωy, ωz)`.
    pub fn to_vector(&self) -> Vector6<f64> {
        let mut out = Vector6::zeros();
        out.fixed_rows_mut::<3>(0).copy_from(&self.linear);
        out.fixed_rows_mut::<3>(3).copy_from(&self.angular);
        out
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.linear.iter().chain(self.angular.iter()).all(|x| x.is_finite())
    }
}

/// The skew-symmetric matrix `[u]x`, such that `[u]x w = u × w`.
pub fn skew(u: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -u.z, u.y, u.z, 0.0, -u.x, -u.y, u.x, 0.0)
}

/// The exponential map of SE(3): the displacement `c_m_c'` of a frame that moves with the
/// constant twist `twist` (expressed in the moving frame) during `dt`.
///
/// With `θu = ω dt` and `θ = |θu|`, the rotation is Rodrigues' `exp([θu]x)` and the
/// translation `V (v dt)` with `V = I + (1 - cos θ)/θ² [θu]x + (θ - sin θ)/θ³ [θu]x²`,
/// evaluated by series near `θ = 0`. This is the map ViSP's simulated cameras use, so the
/// new pose of a camera is `w_m_c' = w_m_c * exponential_map(V, dt)`.
///
/// ```
/// use nalgebra::Vector3;
/// use vservo::pose::{exponential_map, Twist};
/// let twist = Twist::new(Vector3::new(1.0, 0.0, 0.0), Vector3::zeros());
/// let m = exponential_map(&twist, 0.5);
/// assert!((m.translation.vector - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-15);
/// ```
pub fn exponential_map(twist: &Twist, dt: f64) -> Isometry3<f64> {
    let theta_u = twist.angular * dt;
    let v_dt = twist.linear * dt;
    let theta2 = theta_u.norm_squared();
    let theta = theta2.sqrt();
    // (1 - cos θ)/θ² and (θ - sin θ)/θ³, by their Taylor series where the closed forms
    // lose all precision.
    let (a, b) = if theta < 1e-4 {
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        ((1.0 - theta.cos()) / theta2, (theta - theta.sin()) / (theta2 * theta))
    };
    let k = skew(&theta_u);
    let v = Matrix3::identity() + k * a + k * k * b;
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::new(theta_u));
    Isometry3::from_parts(Translation3::from(v * v_dt), rotation)
}

/// The twist transform `a_V_b` that maps a twist expressed in frame `b` to frame `a`:
///
/// ```text
/// a_V_b = [ a_R_b   [a_t_b]x a_R_b ]
///         [   0         a_R_b      ]
/// ```
pub fn twist_transform(a_m_b: &Isometry3<f64>) -> Matrix6<f64> {
    let r = a_m_b.rotation.to_rotation_matrix().into_inner();
    let t = a_m_b.translation.vector;
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(skew(&t) * r));
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    out
}

/// A pose from a translation and a rotation vector `θu` (axis times angle, radians), the
/// parametrisation ViSP's `vpHomogeneousMatrix(tx, ty, tz, tux, tuy, tuz)` uses.
pub fn pose_from_translation_theta_u(t: Vector3<f64>, theta_u: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&Rotation3::new(theta_u)),
    )
}

/// A pose from a translation and roll-pitch-yaw angles (radians, rotations about the fixed
/// x, y, z axes in that order, i.e. `R = Rz(yaw) Ry(pitch) Rx(roll)`).
pub fn pose_from_translation_rpy(t: Vector3<f64>, roll: f64, pitch: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_euler_angles(roll, pitch, yaw))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn twist_strategy() -> impl Strategy<Value = Twist> {
        (prop::array::uniform6(-1.0..1.0f64))
            .prop_map(|a| Twist::new(Vector3::new(a[0], a[1], a[2]), Vector3::new(a[3], a[4], a[5])))
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]

        /// A constant twist integrated in many small steps gives the one big step: the flow
        /// of a constant twist is a one-parameter subgroup.
        #[test]
        fn many_small_steps_equal_one_big_step(twist in twist_strategy(), dt in 0.01..2.0f64) {
            let big = exponential_map(&twist, dt);
            let n = 1000;
            let small = exponential_map(&twist, dt / n as f64);
            let mut acc = Isometry3::identity();
            for _ in 0..n {
                acc *= small;
            }
            prop_assert!((acc.translation.vector - big.translation.vector).norm() < 1e-9);
            prop_assert!(acc.rotation.angle_to(&big.rotation) < 1e-9);
        }

        /// The derivative of the exponential map at 0 is the twist itself.
        #[test]
        fn exponential_map_derivative_is_the_twist(twist in twist_strategy()) {
            let h = 1e-6;
            let m = exponential_map(&twist, h);
            let v = m.translation.vector / h;
            let w = m.rotation.scaled_axis() / h;
            prop_assert!((v - twist.linear).norm() < 1e-6 * (1.0 + twist.linear.norm()));
            prop_assert!((w - twist.angular).norm() < 1e-6 * (1.0 + twist.angular.norm()));
        }

        /// Twist transforms compose like the poses they come from.
        #[test]
        fn twist_transform_composes(a in prop::array::uniform6(-1.0..1.0f64), b in prop::array::uniform6(-1.0..1.0f64)) {
            let p = pose_from_translation_theta_u(Vector3::new(a[0], a[1], a[2]), Vector3::new(a[3], a[4], a[5]));
            let q = pose_from_translation_theta_u(Vector3::new(b[0], b[1], b[2]), Vector3::new(b[3], b[4], b[5]));
            let lhs = twist_transform(&(p * q));
            let rhs = twist_transform(&p) * twist_transform(&q);
            prop_assert!((lhs - rhs).norm() < 1e-12);
        }
    }
}
