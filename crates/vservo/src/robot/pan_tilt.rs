//! The pan-tilt head of Firouzi & Najjaran (2010), Fig. 1, with a general camera mount.

use nalgebra::{
    Isometry3, Matrix2, Matrix3, Matrix6x2, Point3, SMatrix, SVector, Translation3, UnitQuaternion, Vector2,
    Vector3,
};

use super::{rate_scale, Robot, StepReport};
use crate::camera::NormalizedPoint;
use crate::error::{finite, positive, Error, Result};
use crate::feature::point::interaction_matrix;
use crate::pose::skew;

/// A pan-tilt head: joint `q1` (pan) turns about the base `z` axis (up), joint `q2` (tilt,
/// elevation) about a horizontal axis at height `L1`; the optical centre sits at the mount
/// offset `o` from the tilt axis, expressed in the camera frame (the paper's head: `o = (0,
/// 0, L2)`, on the optical axis). At `q = 0` the camera looks along `+x_b`.
///
/// ```text
/// z_c = (c2 c1, c2 s1, s2)   x_c = (s1, -c1, 0)   y_c = z_c × x_c
/// R_bc = [x_c y_c z_c]       C(q) = (0, 0, L1) + R_bc o
/// ω = q̇1 z_b + q̇2 x_c        v = ω × (R_bc o)
/// ```
///
/// In the camera frame, `ω = (q̇2, -c2 q̇1, s2 q̇1)` and `v = ω × o`, which for the paper's
/// head is `v = L2 (-c2 q̇1, -q̇2, 0)`.
///
/// ```
/// use vservo::robot::{PanTiltHead, Robot};
/// let head = PanTiltHead::new(10.0, 2.0).unwrap();
/// let b_m_c = head.camera_pose_at(&nalgebra::Vector2::new(0.0, 0.0));
/// // At rest the optical centre is L2 in front of the tilt axis, looking along +x_b.
/// assert!((b_m_c.translation.vector - nalgebra::Vector3::new(2.0, 0.0, 10.0)).norm() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PanTiltHead {
    l1: f64,
    mount_offset: Vector3<f64>,
    joint_min: Vector2<f64>,
    joint_max: Vector2<f64>,
    rate_max: Vector2<f64>,
    min_cos_tilt: f64,
    q: Vector2<f64>,
}

impl PanTiltHead {
    /// The paper's head: tilt axis at height `l1`, optical centre `l2` in front of it on the
    /// optical axis. No joint or rate limits until set; joints at zero.
    pub fn new(l1: f64, l2: f64) -> Result<Self> {
        finite("L1", l1)?;
        finite("L2", l2)?;
        Ok(Self {
            l1,
            mount_offset: Vector3::new(0.0, 0.0, l2),
            joint_min: Vector2::repeat(f64::NEG_INFINITY),
            joint_max: Vector2::repeat(f64::INFINITY),
            rate_max: Vector2::repeat(f64::INFINITY),
            min_cos_tilt: 1e-3,
            q: Vector2::zeros(),
        })
    }

    /// A general mount: the optical centre at `offset` from the tilt axis point, in the
    /// camera frame (real heads such as ViSP's PTU-46 model have offsets off both axes).
    pub fn with_mount_offset(mut self, offset: Vector3<f64>) -> Result<Self> {
        for v in offset.iter() {
            finite("mount offset", *v)?;
        }
        self.mount_offset = offset;
        Ok(self)
    }

    /// Joint position limits `[min, max]` (radians) for pan and tilt.
    pub fn with_joint_limits(mut self, min: Vector2<f64>, max: Vector2<f64>) -> Result<Self> {
        for i in 0..2 {
            if min[i].is_nan() || max[i].is_nan() || min[i] >= max[i] {
                return Err(Error::InvalidParameter {
                    name: "joint limits",
                    value: min[i],
                    allowed: "min < max for each joint",
                });
            }
        }
        self.joint_min = min;
        self.joint_max = max;
        self.q = self.q.zip_zip_map(&min, &max, |q, lo, hi| q.clamp(lo, hi));
        Ok(self)
    }

    /// Joint rate limits (rad/s) for pan and tilt; a command over a limit is scaled as a
    /// whole, direction kept.
    pub fn with_rate_limits(mut self, max: Vector2<f64>) -> Result<Self> {
        positive("pan rate limit", max[0])?;
        positive("tilt rate limit", max[1])?;
        self.rate_max = max;
        Ok(self)
    }

    /// Below this `|cos q2|` the head is taken as singular (looking straight up or down)
    /// and [`point_jacobian_inverse`](Self::point_jacobian_inverse) refuses. Default `1e-3`.
    pub fn with_min_cos_tilt(mut self, min_cos_tilt: f64) -> Result<Self> {
        self.min_cos_tilt = positive("min cos tilt", min_cos_tilt)?;
        Ok(self)
    }

    /// Sets the joints, refusing non-finite values or values outside the limits.
    pub fn set_joint_positions(&mut self, q: Vector2<f64>) -> Result<()> {
        for i in 0..2 {
            finite("joint position", q[i])?;
            if q[i] < self.joint_min[i] || q[i] > self.joint_max[i] {
                return Err(Error::InvalidParameter {
                    name: "joint position",
                    value: q[i],
                    allowed: "within the joint limits",
                });
            }
        }
        self.q = q;
        Ok(())
    }

    /// Height of the tilt axis, `L1`.
    pub fn l1(&self) -> f64 {
        self.l1
    }
    /// The camera mount offset `o` (camera frame).
    pub fn mount_offset(&self) -> Vector3<f64> {
        self.mount_offset
    }
    /// Joint position limits `(min, max)`.
    pub fn joint_limits(&self) -> (Vector2<f64>, Vector2<f64>) {
        (self.joint_min, self.joint_max)
    }
    /// Joint rate limits.
    pub fn rate_limits(&self) -> Vector2<f64> {
        self.rate_max
    }

    /// Orientation of the camera in the base frame, `R_bc = [x_c y_c z_c]`.
    pub fn camera_rotation_at(&self, q: &Vector2<f64>) -> Matrix3<f64> {
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        let z = Vector3::new(c2 * c1, c2 * s1, s2);
        let x = Vector3::new(s1, -c1, 0.0);
        let y = z.cross(&x);
        Matrix3::from_columns(&[x, y, z])
    }

    /// The pose of the camera in the base frame, `b_m_c`, at joints `q`.
    pub fn camera_pose_at(&self, q: &Vector2<f64>) -> Isometry3<f64> {
        let r = self.camera_rotation_at(q);
        let centre = Vector3::new(0.0, 0.0, self.l1) + r * self.mount_offset;
        let rotation = UnitQuaternion::from_matrix(&r);
        Isometry3::from_parts(Translation3::from(centre), rotation)
    }

    /// The optical centre `C(q)` in the base frame.
    pub fn optical_centre_at(&self, q: &Vector2<f64>) -> Point3<f64> {
        let c = Vector3::new(0.0, 0.0, self.l1) + self.camera_rotation_at(q) * self.mount_offset;
        Point3::from(c)
    }

    /// The camera Jacobian `c_J_q(q)` (6×2): `V = c_J_q q̇`, twist in the camera frame.
    pub fn camera_jacobian_at(&self, q: &Vector2<f64>) -> Matrix6x2<f64> {
        let (s2, c2) = q[1].sin_cos();
        // ω in the camera frame: z_b = (0, -c2, s2), x_c = (1, 0, 0).
        let jw = SMatrix::<f64, 3, 2>::new(0.0, 1.0, -c2, 0.0, s2, 0.0);
        // v = ω × o = -[o]x ω.
        let jv = -skew(&self.mount_offset) * jw;
        let mut j = Matrix6x2::zeros();
        j.fixed_view_mut::<3, 2>(0, 0).copy_from(&jv);
        j.fixed_view_mut::<3, 2>(3, 0).copy_from(&jw);
        j
    }

    /// The 2×2 matrix `Lq = Lp Jc` linking joint rates to the motion of the image point `p`
    /// at depth `Z`: `ṗ = Lq q̇ + ∂p/∂t`. For the paper's head,
    ///
    /// ```text
    /// Lq = [ c2 (1 + x² + L2/Z) + y s2     x y          ]
    ///      [ x (y c2 - s2)                 1 + y² + L2/Z ]
    /// ```
    pub fn point_jacobian(&self, q: &Vector2<f64>, p: NormalizedPoint, depth: f64) -> Result<Matrix2<f64>> {
        Ok(interaction_matrix(p, depth)? * self.camera_jacobian_at(q))
    }

    /// `Lq⁻¹`, or [`Error::Singular`] near the head's singularity (`|cos q2|` under the
    /// configured bound) or when `Lq` is too badly conditioned (reciprocal condition number
    /// under `1e-9`): never a huge number.
    pub fn point_jacobian_inverse(
        &self,
        q: &Vector2<f64>,
        p: NormalizedPoint,
        depth: f64,
    ) -> Result<Matrix2<f64>> {
        let c2 = q[1].cos();
        if c2.abs() < self.min_cos_tilt {
            return Err(Error::Singular {
                what: "pan-tilt point Jacobian Lq",
                detail: format!(
                    "|cos q2| = {:.3e} under {:.1e} (looking straight up or down)",
                    c2.abs(),
                    self.min_cos_tilt
                ),
            });
        }
        let lq = self.point_jacobian(q, p, depth)?;
        let sv = lq.singular_values();
        let (smax, smin) = (sv.max(), sv.min());
        if smin.is_nan() || smin <= 1e-9 * smax {
            return Err(Error::Singular {
                what: "pan-tilt point Jacobian Lq",
                detail: format!("singular values {smax:.3e}, {smin:.3e}"),
            });
        }
        lq.try_inverse().ok_or_else(|| Error::Singular {
            what: "pan-tilt point Jacobian Lq",
            detail: "not invertible".into(),
        })
    }
}

impl Robot<2> for PanTiltHead {
    fn joint_positions(&self) -> SVector<f64, 2> {
        self.q
    }
    fn camera_pose(&self) -> Isometry3<f64> {
        self.camera_pose_at(&self.q)
    }
    fn camera_jacobian(&self) -> SMatrix<f64, 6, 2> {
        self.camera_jacobian_at(&self.q)
    }
    fn step(&mut self, joint_rates: &SVector<f64, 2>, dt: f64) -> Result<StepReport<2>> {
        finite("dt", dt)?;
        if dt < 0.0 {
            return Err(Error::InvalidParameter { name: "dt", value: dt, allowed: "dt >= 0" });
        }
        finite("pan rate", joint_rates[0])?;
        finite("tilt rate", joint_rates[1])?;
        let scale = rate_scale(joint_rates, &self.rate_max);
        let mut applied = joint_rates * scale;
        let mut at_limit = [false; 2];
        for i in 0..2 {
            let target = self.q[i] + applied[i] * dt;
            let clamped = target.clamp(self.joint_min[i], self.joint_max[i]);
            if clamped != target {
                at_limit[i] = true;
                applied[i] = if dt > 0.0 { (clamped - self.q[i]) / dt } else { 0.0 };
            }
            self.q[i] = clamped;
        }
        Ok(StepReport { applied, rate_scale: scale, at_position_limit: at_limit })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::project;
    use crate::pose::Twist;
    use proptest::prelude::*;

    fn head(offset: [f64; 3]) -> PanTiltHead {
        PanTiltHead::new(10.0, 2.0).unwrap().with_mount_offset(Vector3::from(offset)).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 300, rng_seed: proptest::test_runner::RngSeed::Fixed(5), ..ProptestConfig::default() })]

        /// `Jc(q)` against the differentiated camera pose: the velocity of the optical centre
        /// and the angular velocity, both in the camera frame.
        #[test]
        fn camera_jacobian_matches_differentiated_pose(
            q in (-3.0..3.0f64, -1.4..1.4f64),
            qd in (-1.0..1.0f64, -1.0..1.0f64),
            offset in prop::array::uniform3(-3.0..3.0f64),
        ) {
            let h = head(offset);
            let q = Vector2::new(q.0, q.1);
            let qd = Vector2::new(qd.0, qd.1);
            let eps = 1e-6;
            let fwd = h.camera_pose_at(&(q + qd * eps));
            let bwd = h.camera_pose_at(&(q - qd * eps));
            let now = h.camera_pose_at(&q);
            // Relative displacement c_m_c' expressed in the current camera frame.
            let d = now.inverse() * fwd;
            let d_back = now.inverse() * bwd;
            let v = (d.translation.vector - d_back.translation.vector) / (2.0 * eps);
            let w = (d.rotation.scaled_axis() - d_back.rotation.scaled_axis()) / (2.0 * eps);
            let twist = h.camera_jacobian_at(&q) * qd;
            let scale = twist.norm().max(1.0);
            prop_assert!((v - twist.fixed_rows::<3>(0)).norm() / scale < 1e-6, "v {v:?} vs {twist:?}");
            prop_assert!((w - twist.fixed_rows::<3>(3)).norm() / scale < 1e-6, "w {w:?} vs {twist:?}");
        }

        /// `Lq` against the numerical derivative of the projected point with respect to `q`.
        #[test]
        fn point_jacobian_matches_finite_difference(
            q in (-3.0..3.0f64, -1.3..1.3f64),
            bearing in (-0.5..0.5f64, -0.5..0.5f64, 2.0..30.0f64),
            offset in prop::array::uniform3(-3.0..3.0f64),
        ) {
            let h = head(offset);
            let q = Vector2::new(q.0, q.1);
            let b_m_c = h.camera_pose_at(&q);
            let point_b = b_m_c * Point3::new(bearing.0 * bearing.2, bearing.1 * bearing.2, bearing.2);
            let eps = 1e-6;
            let proj = |q: Vector2<f64>| {
                let (p, _) = project(&h.camera_pose_at(&q).inverse(), &point_b).unwrap();
                Vector2::new(p.x, p.y)
            };
            let (p, z) = project(&b_m_c.inverse(), &point_b).unwrap();
            let lq = h.point_jacobian(&q, p, z).unwrap();
            for j in 0..2 {
                let mut dq = Vector2::zeros();
                dq[j] = eps;
                let numeric = (proj(q + dq) - proj(q - dq)) / (2.0 * eps);
                let analytic = lq.column(j).into_owned();
                prop_assert!((numeric - analytic).norm() / analytic.norm().max(1.0) < 1e-6,
                    "column {j}: {numeric:?} vs {analytic:?}");
            }
        }
    }

    #[test]
    fn paper_head_matches_the_closed_form_lq() {
        let h = PanTiltHead::new(10.0, 2.0).unwrap();
        let q: Vector2<f64> = Vector2::new(0.4, -0.7);
        let (x, y, z) = (0.1, -0.2, 7.0);
        let (s2, c2) = q[1].sin_cos();
        let l2 = 2.0;
        let expected = Matrix2::new(
            c2 * (1.0 + x * x + l2 / z) + y * s2,
            x * y,
            x * (y * c2 - s2),
            1.0 + y * y + l2 / z,
        );
        let lq = h.point_jacobian(&q, NormalizedPoint::new(x, y), z).unwrap();
        assert!((lq - expected).norm() < 1e-14);
        // The paper's translational part: v = L2 (-c2 q1', -q2', 0).
        let j = h.camera_jacobian_at(&q);
        let twist = Twist::from_vector(&(j * Vector2::new(1.0, 0.5)));
        assert!((twist.linear - Vector3::new(-l2 * c2, -l2 * 0.5, 0.0)).norm() < 1e-14);
    }

    #[test]
    fn inverse_refuses_the_singularity() {
        let h = PanTiltHead::new(10.0, 2.0).unwrap();
        let up = Vector2::new(0.3, std::f64::consts::FRAC_PI_2);
        let err = h.point_jacobian_inverse(&up, NormalizedPoint::new(0.0, 0.0), 5.0).unwrap_err();
        assert!(matches!(err, Error::Singular { .. }), "{err}");
        let fine = Vector2::new(0.3, 0.2);
        let inv = h.point_jacobian_inverse(&fine, NormalizedPoint::new(0.05, 0.0), 5.0).unwrap();
        let lq = h.point_jacobian(&fine, NormalizedPoint::new(0.05, 0.0), 5.0).unwrap();
        assert!((inv * lq - Matrix2::identity()).norm() < 1e-12);
    }

    #[test]
    fn step_respects_rate_and_position_limits() {
        let mut h = PanTiltHead::new(10.0, 2.0)
            .unwrap()
            .with_rate_limits(Vector2::new(1.0, 1.0))
            .unwrap()
            .with_joint_limits(Vector2::new(-1.0, -0.5), Vector2::new(1.0, 0.5))
            .unwrap();
        let r = h.step(&Vector2::new(4.0, 2.0), 0.1).unwrap();
        assert_eq!(r.rate_scale, 0.25);
        assert!((r.applied - Vector2::new(1.0, 0.5)).norm() < 1e-15);
        let r = h.step(&Vector2::new(0.0, 1.0), 1.0).unwrap();
        assert!(r.at_position_limit[1] && h.joint_positions()[1] == 0.5);
        assert!(h.step(&Vector2::new(f64::NAN, 0.0), 0.1).is_err());
    }
}
