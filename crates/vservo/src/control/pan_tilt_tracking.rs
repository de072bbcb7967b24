//! Point tracking with a pan-tilt head (Firouzi & Najjaran 2010, Sec. III).

use nalgebra::Vector2;

use crate::camera::NormalizedPoint;
use crate::error::{finite, positive, Error, Result};
use crate::robot::{rate_scale, PanTiltHead};

/// The pan-tilt point-tracking law with an estimated depth and image motion:
///
/// ```text
/// e  = p - p*
/// q̇  = -Lq(ẑ)⁻¹ (λ e + dp̂/dt)
/// ```
///
/// which imposes `ė = -λ e` when `ẑ` and `dp̂/dt` (the image motion caused by the object's own
/// motion) are right. In discrete time (one image a control step) `λ` is per step and
/// `q̇` is the joint increment of the step. The command is then saturated: scaled as a whole
/// (direction kept) so that no joint exceeds its rate limit.
///
/// ```
/// use nalgebra::Vector2;
/// use vservo::camera::NormalizedPoint;
/// use vservo::control::PanTiltTracking;
/// use vservo::robot::PanTiltHead;
/// let head = PanTiltHead::new(10.0, 2.0).unwrap();
/// let law = PanTiltTracking::new(0.15).unwrap();
/// let q = Vector2::new(0.0, 0.2);
/// let cmd = law.command(&head, &q, NormalizedPoint::new(0.1, 0.0), 10.0, Vector2::zeros()).unwrap();
/// // A point right of centre: pan towards it (q1 decreases since x_c = (s1, -c1, 0)).
/// assert!(cmd.joint_rates[0] < 0.0);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PanTiltTracking {
    gain: f64,
    desired: NormalizedPoint,
    rate_limits: Vector2<f64>,
}

/// One command of [`PanTiltTracking`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingCommand {
    /// The joint rates to apply (after saturation).
    pub joint_rates: Vector2<f64>,
    /// The joint rates the law asked for, before saturation.
    pub unsaturated: Vector2<f64>,
    /// The visual error `e = p - p*`.
    pub error: Vector2<f64>,
    /// The factor in `(0, 1]` the command was scaled by (1: no saturation).
    pub rate_scale: f64,
}

impl PanTiltTracking {
    /// The law with gain `λ` (per control step, in `(0, 2)` for a stable discrete loop),
    /// set point at the image centre, no rate limit.
    pub fn new(gain: f64) -> Result<Self> {
        let gain = positive("tracking gain", gain)?;
        if gain >= 2.0 {
            return Err(Error::InvalidParameter {
                name: "tracking gain",
                value: gain,
                allowed: "0 < λ < 2 (per step; 1 - λ must stay inside the unit circle)",
            });
        }
        Ok(Self {
            gain,
            desired: NormalizedPoint::new(0.0, 0.0),
            rate_limits: Vector2::repeat(f64::INFINITY),
        })
    }

    /// Joint-rate limits (per step) for pan and tilt.
    pub fn with_rate_limits(mut self, limits: Vector2<f64>) -> Result<Self> {
        positive("pan rate limit", limits[0])?;
        positive("tilt rate limit", limits[1])?;
        self.rate_limits = limits;
        Ok(self)
    }

    /// The set point `p*` (normalized image coordinates).
    pub fn with_desired(mut self, desired: NormalizedPoint) -> Result<Self> {
        self.set_desired(desired)?;
        Ok(self)
    }

    /// Moves the set point (active depth perception holds the object off centre).
    pub fn set_desired(&mut self, desired: NormalizedPoint) -> Result<()> {
        finite("desired x", desired.x)?;
        finite("desired y", desired.y)?;
        self.desired = desired;
        Ok(())
    }

    /// The gain `λ`.
    pub fn gain(&self) -> f64 {
        self.gain
    }
    /// The set point `p*`.
    pub fn desired(&self) -> NormalizedPoint {
        self.desired
    }

    /// The command at joints `q` for the observed point `p`, the depth estimate `ẑ` and the
    /// estimated image motion `dp̂/dt` (per step). Errors: a non-finite input
    /// ([`Error::InvalidParameter`]), `ẑ <= 0` ([`Error::BehindCamera`]), a singular head
    /// ([`Error::Singular`], `cos q2 ≈ 0`).
    pub fn command(
        &self,
        head: &PanTiltHead,
        q: &Vector2<f64>,
        p: NormalizedPoint,
        depth_estimate: f64,
        image_motion: Vector2<f64>,
    ) -> Result<TrackingCommand> {
        finite("pan joint", q[0])?;
        finite("tilt joint", q[1])?;
        finite("image point x", p.x)?;
        finite("image point y", p.y)?;
        finite("image motion x", image_motion[0])?;
        finite("image motion y", image_motion[1])?;
        if depth_estimate.is_nan() || depth_estimate <= 0.0 {
            return Err(Error::BehindCamera { depth: depth_estimate });
        }
        let error = Vector2::new(p.x - self.desired.x, p.y - self.desired.y);
        let lq_inv = head.point_jacobian_inverse(q, p, depth_estimate)?;
        let unsaturated = -(lq_inv * (self.gain * error + image_motion));
        let scale = rate_scale(&unsaturated, &self.rate_limits);
        Ok(TrackingCommand { joint_rates: unsaturated * scale, unsaturated, error, rate_scale: scale })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::project;
    use crate::robot::Robot;
    use nalgebra::{Point3, Vector3};

    /// A fixed point, true depth, no image motion: the error decreases as `(1 - λ)^k` to
    /// first order, so after 40 steps at λ = 0.15 it is ~ (0.85)^40 ≈ 1.5e-3 of the start.
    #[test]
    fn converges_exponentially_on_a_fixed_point() {
        let mut head = PanTiltHead::new(10.0, 2.0).unwrap();
        head.set_joint_positions(Vector2::new(0.2, 0.1)).unwrap();
        let law = PanTiltTracking::new(0.15).unwrap();
        let target = Point3::new(12.0, 0.5, 11.0);
        let (p0, _) = project(&head.camera_pose().inverse(), &target).unwrap();
        let e0 = (p0.x.powi(2) + p0.y.powi(2)).sqrt();
        for _ in 0..40 {
            let (p, z) = project(&head.camera_pose().inverse(), &target).unwrap();
            let cmd = law.command(&head, &head.joint_positions(), p, z, Vector2::zeros()).unwrap();
            head.step(&cmd.joint_rates, 1.0).unwrap();
        }
        let (p, _) = project(&head.camera_pose().inverse(), &target).unwrap();
        let e = (p.x.powi(2) + p.y.powi(2)).sqrt();
        assert!(e < 5e-3 * e0, "e {e} from {e0}");
        assert!(e > 1e-4 * e0, "too fast for λ = 0.15: {e} from {e0}");
    }

    /// With the true depth and the true image motion as feedforward, a moving point is
    /// tracked with no lag: `e_k+1 ≈ (1 - λ) e_k` even though the object moves.
    #[test]
    fn feedforward_cancels_the_object_motion() {
        let mut head = PanTiltHead::new(10.0, 2.0).unwrap();
        let law = PanTiltTracking::new(0.15).unwrap();
        let mut target = Point3::new(15.0, 0.0, 10.0);
        let v = Vector3::new(0.0, 0.1, 0.02);
        for _ in 0..200 {
            let c_m_b = head.camera_pose().inverse();
            let (p, z) = project(&c_m_b, &target).unwrap();
            let (p_next, _) = project(&c_m_b, &(target + v)).unwrap();
            let dp = Vector2::new(p_next.x - p.x, p_next.y - p.y);
            let cmd = law.command(&head, &head.joint_positions(), p, z, dp).unwrap();
            head.step(&cmd.joint_rates, 1.0).unwrap();
            target += v;
        }
        let (p, _) = project(&head.camera_pose().inverse(), &target).unwrap();
        // Without feedforward the lag would be |dp|/λ ≈ 0.05; with it, second order only.
        assert!((p.x.powi(2) + p.y.powi(2)).sqrt() < 2e-3, "{p:?}");
    }

    #[test]
    fn typed_errors_and_saturation() {
        let head = PanTiltHead::new(10.0, 2.0).unwrap();
        let law = PanTiltTracking::new(0.15).unwrap().with_rate_limits(Vector2::new(0.01, 0.01)).unwrap();
        let q = Vector2::new(0.0, 0.0);
        let p = NormalizedPoint::new(0.5, 0.2);
        let cmd = law.command(&head, &q, p, 5.0, Vector2::zeros()).unwrap();
        assert!(cmd.rate_scale < 1.0);
        assert!(cmd.joint_rates.amax() <= 0.01 + 1e-15);
        assert!((cmd.joint_rates.normalize() - cmd.unsaturated.normalize()).norm() < 1e-12);
        assert!(matches!(law.command(&head, &q, p, -1.0, Vector2::zeros()), Err(Error::BehindCamera { .. })));
        assert!(matches!(
            law.command(&head, &q, NormalizedPoint::new(f64::NAN, 0.0), 5.0, Vector2::zeros()),
            Err(Error::InvalidParameter { .. })
        ));
        let up = Vector2::new(0.0, std::f64::consts::FRAC_PI_2);
        assert!(matches!(law.command(&head, &up, p, 5.0, Vector2::zeros()), Err(Error::Singular { .. })));
        assert!(PanTiltTracking::new(2.5).is_err());
    }
}
