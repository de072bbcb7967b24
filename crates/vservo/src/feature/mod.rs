//! Visual features: what the camera measures and how it moves with the camera.
//!
//! Every feature a servo task can stack implements [`VisualFeature`]: its dimension, its
//! value `s`, the error `s - s*` to a desired feature of the same kind, and its interaction
//! matrix `L` (`ṡ = L V` for a camera twist `V`), evaluated with the depth information the
//! feature carries.

pub mod point;

pub use point::PointFeature;

use nalgebra::{DVector, Dyn, OMatrix, U6};

use crate::error::{Error, Result};

/// An interaction matrix with `k` rows (the feature's dimension) and the six columns of a
/// camera twist `(vx, vy, vz, ωx, ωy, ωz)`.
pub type InteractionMatrix = OMatrix<f64, Dyn, U6>;

/// A visual feature a servo task can regulate.
///
/// The trait is open: a line, a segment or an image moment joins a task by implementing it.
/// `dimension` must not change during a feature's life; `value`, `error` and
/// `interaction_matrix` return vectors and matrices with `dimension` rows.
pub trait VisualFeature {
    /// The number of scalar components `k` of the feature.
    fn dimension(&self) -> usize;

    /// The feature's value `s` (`k` components).
    fn value(&self) -> DVector<f64>;

    /// The error `s - s*` to the desired feature `desired` (of the same kind). Features
    /// living on a manifold (angles) override it; the default is the plain difference.
    fn error(&self, desired: &Self) -> Result<DVector<f64>>
    where
        Self: Sized,
    {
        let (s, s_star) = (self.value(), desired.value());
        if s.len() != s_star.len() {
            return Err(Error::SizeMismatch {
                what: "feature and desired feature",
                expected: s_star.len().to_string(),
                got: s.len().to_string(),
            });
        }
        Ok(s - s_star)
    }

    /// The interaction matrix `L` (`k × 6`) with the depth information the feature
    /// carries; an error when that information is unusable (a point at or behind the
    /// camera).
    fn interaction_matrix(&self) -> Result<InteractionMatrix>;

    /// Checks that the feature describes something the camera can see (a point in front
    /// of it); a task refuses a feature that fails. The default accepts everything.
    fn validate(&self) -> Result<()> {
        Ok(())
    }
}

impl VisualFeature for PointFeature {
    fn dimension(&self) -> usize {
        2
    }

    fn value(&self) -> DVector<f64> {
        DVector::from_column_slice(&[self.point.x, self.point.y])
    }

    /// [`point::interaction_matrix`] at the point's depth; [`Error::BehindCamera`] for a
    /// depth that is not finite and positive.
    fn interaction_matrix(&self) -> Result<InteractionMatrix> {
        let l = point::interaction_matrix(self.point, self.depth)?;
        Ok(InteractionMatrix::from_row_slice(l.transpose().as_slice()))
    }

    /// A finite point with a finite positive depth.
    fn validate(&self) -> Result<()> {
        PointFeature::new(self.point, self.depth).map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::NormalizedPoint;

    #[test]
    fn point_feature_rows_match_the_fixed_size_matrix() {
        let f = PointFeature::new(NormalizedPoint::new(0.3, -0.2), 1.7).unwrap();
        let dynamic = VisualFeature::interaction_matrix(&f).unwrap();
        let fixed = f.interaction_matrix();
        assert_eq!(dynamic.nrows(), 2);
        for r in 0..2 {
            for c in 0..6 {
                assert_eq!(dynamic[(r, c)], fixed[(r, c)]);
            }
        }
        let d = PointFeature::new(NormalizedPoint::new(0.1, 0.1), 1.0).unwrap();
        let e = f.error(&d).unwrap();
        assert!((e[0] - 0.2).abs() < 1e-15 && (e[1] + 0.3).abs() < 1e-15);
        // A depth made invalid after construction is refused, not used.
        let bad = PointFeature { depth: -1.0, ..f };
        assert!(matches!(VisualFeature::interaction_matrix(&bad), Err(Error::BehindCamera { .. })));
    }
}
