//! The image point feature and its interaction matrix.

use nalgebra::{Matrix2x6, Vector2, Vector3};

use crate::camera::NormalizedPoint;
use crate::error::{Error, Result};
use crate::pose::Twist;

/// An image point in normalized coordinates with the depth `Z` of the 3-D point it images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointFeature {
    /// The normalized image point `(x, y)`.
    pub point: NormalizedPoint,
    /// Depth `Z` of the imaged point in the camera frame (must be positive).
    pub depth: f64,
}

impl PointFeature {
    /// A point feature; refuses a depth that is not finite and positive and a non-finite point.
    pub fn new(point: NormalizedPoint, depth: f64) -> Result<Self> {
        if !(depth.is_finite()) || depth <= 0.0 {
            return Err(Error::BehindCamera { depth });
        }
        crate::error::finite("point x", point.x)?;
        crate::error::finite("point y", point.y)?;
        Ok(Self { point, depth })
    }

    /// The feature as the 2-vector `s = (x, y)`.
    pub fn as_vector(&self) -> Vector2<f64> {
        Vector2::new(self.point.x, self.point.y)
    }

    /// The interaction matrix of this point, see [`interaction_matrix`].
    pub fn interaction_matrix(&self) -> Matrix2x6<f64> {
        interaction_matrix_unchecked(self.point, self.depth)
    }

    /// The image velocity `ṗ = Lp V` caused by the camera twist `V` for a fixed point.
    pub fn velocity(&self, camera_twist: &Twist) -> Vector2<f64> {
        self.interaction_matrix() * camera_twist.to_vector()
    }

    /// The image velocity `∂p/∂t` caused by the point's own motion alone, for a 3-D
    /// velocity `dP/dt = (Ẋ, Ẏ, Ż)` expressed in the camera frame:
    /// `∂p/∂t = ((Ẋ - x Ż)/Z, (Ẏ - y Ż)/Z)`.
    pub fn own_motion_velocity(&self, point_velocity_camera: &Vector3<f64>) -> Vector2<f64> {
        let (x, y, z) = (self.point.x, self.point.y, self.depth);
        let d = point_velocity_camera;
        Vector2::new((d.x - x * d.z) / z, (d.y - y * d.z) / z)
    }
}

/// The interaction matrix `Lp` of a normalized image point `(x, y)` at depth `Z`: for a
/// point fixed in the scene and a camera twist `V = (v, ω)` in the camera frame,
/// `ṗ = Lp V` with
///
/// ```text
/// Lp = [ -1/Z   0    x/Z   x y     -(1+x²)   y ]
///      [  0   -1/Z   y/Z   1+y²    -x y     -x ]
/// ```
///
/// Returns [`Error::BehindCamera`] when `Z` is not a finite positive number.
///
/// ```
/// use vservo::camera::NormalizedPoint;
/// use vservo::feature::point::interaction_matrix;
/// let l = interaction_matrix(NormalizedPoint::new(0.0, 0.0), 2.0).unwrap();
/// assert_eq!(l[(0, 0)], -0.5);
/// assert_eq!(l[(0, 4)], -1.0); // a rotation about y moves the centre to the left
/// ```
pub fn interaction_matrix(p: NormalizedPoint, depth: f64) -> Result<Matrix2x6<f64>> {
    Ok(PointFeature::new(p, depth)?.interaction_matrix())
}

fn interaction_matrix_unchecked(p: NormalizedPoint, depth: f64) -> Matrix2x6<f64> {
    let (x, y) = (p.x, p.y);
    let iz = 1.0 / depth;
    Matrix2x6::new(-iz, 0.0, x * iz, x * y, -(1.0 + x * x), y, 0.0, -iz, y * iz, 1.0 + y * y, -x * y, -x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::project;
    use crate::pose::{exponential_map, pose_from_translation_theta_u};
    use nalgebra::{Point3, Vector6};
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 500, rng_seed: proptest::test_runner::RngSeed::Fixed(11), ..ProptestConfig::default() })]

        /// `Lp` is the derivative of the projection under a small camera twist: move the
        /// camera by `exp(V h)` and `exp(-V h)` and compare the central difference of the
        /// projected point with `Lp V`.
        #[test]
        fn interaction_matrix_matches_finite_difference(
            pose in prop::array::uniform6(-0.5..0.5f64),
            point in (-1.0..1.0f64, -1.0..1.0f64, 0.5..5.0f64),
            twist in prop::array::uniform6(-1.0..1.0f64),
        ) {
            let c_m_o = pose_from_translation_theta_u(
                Vector3::new(pose[0], pose[1], pose[2]),
                Vector3::new(pose[3], pose[4], pose[5]),
            );
            // A point in front of the camera, expressed back in the object frame.
            let pc = Point3::new(point.0 * point.2, point.1 * point.2, point.2);
            let po = c_m_o.inverse() * pc;
            let v = Twist::from_vector(&Vector6::from_row_slice(&twist));
            let h = 1e-5;
            // The camera moves: c'Mo = (cMc')^-1 cMo.
            let fwd = exponential_map(&v, h).inverse() * c_m_o;
            let bwd = exponential_map(&v, -h).inverse() * c_m_o;
            let (pf, _) = project(&fwd, &po).unwrap();
            let (pb, _) = project(&bwd, &po).unwrap();
            let numeric = Vector2::new(pf.x - pb.x, pf.y - pb.y) / (2.0 * h);
            let (p0, z) = project(&c_m_o, &po).unwrap();
            let analytic = interaction_matrix(p0, z).unwrap() * v.to_vector();
            let scale = analytic.norm().max(1.0);
            prop_assert!((numeric - analytic).norm() / scale < 1e-6,
                "numeric {numeric:?} analytic {analytic:?}");
        }

        /// The image motion of a moving point is the derivative of its projection.
        #[test]
        fn own_motion_matches_finite_difference(
            point in (-1.0..1.0f64, -1.0..1.0f64, 0.5..5.0f64),
            vel in prop::array::uniform3(-1.0..1.0f64),
        ) {
            let pc = Vector3::new(point.0 * point.2, point.1 * point.2, point.2);
            let d = Vector3::from_row_slice(&vel);
            let h = 1e-6;
            let proj = |p: Vector3<f64>| Vector2::new(p.x / p.z, p.y / p.z);
            let numeric = (proj(pc + d * h) - proj(pc - d * h)) / (2.0 * h);
            let f = PointFeature::new(NormalizedPoint::new(point.0, point.1), point.2).unwrap();
            let analytic = f.own_motion_velocity(&d);
            prop_assert!((numeric - analytic).norm() < 1e-6 * analytic.norm().max(1.0));
        }
    }

    #[test]
    fn refuses_points_at_or_behind_the_camera() {
        let p = NormalizedPoint::new(0.0, 0.0);
        assert!(matches!(interaction_matrix(p, 0.0), Err(Error::BehindCamera { .. })));
        assert!(matches!(interaction_matrix(p, -1.0), Err(Error::BehindCamera { .. })));
        assert!(interaction_matrix(p, f64::NAN).is_err());
    }
}
