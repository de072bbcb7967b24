//! Aitken extrapolation of the Gauss-Newton increments of a level. On real photographs the
//! passes of a level converge linearly: each increment is a near-constant fraction `ρ` of
//! the one before and in the same direction (measured on the photo pairs at level 2, brick
//! 640x480: ρ ≈ 0.75 for ten passes; the gradient of image 1 overstates the response of the
//! bilinear warp to fine texture, so each step is too short). The errors then form a
//! geometric series, and the fixed point lies at
//!
//! ```text
//! ρ = Δ_k · Δ_{k-1} / |Δ_{k-1}|²          θ* ≈ θ_{k-1} + Δ_k / (1 - ρ)
//! ```
//!
//! so the increment `Δ_k` is applied lengthened by `1 / (1 - ρ)` when the last two plain
//! increments point the same way (cosine over 0.9) and `ρ` is in `(0, 0.8]` (at most five
//! times longer); the increment after an extrapolated one is applied plainly, and the next
//! ratio is taken from plain increments only. Each pass recomputes the residuals at the
//! extrapolated estimate, so an extrapolation that overshoots is corrected by the next one.
//!
//! Off by default (`MotionConfig::extrapolation`): on a tracker's support shared by two
//! objects the lengthened steps carried the track to the other one (the `crossing` preset
//! from detection, 277 frames on target to 139). Applied from level 2 up only, `crossing`
//! kept 277 on target, but the photo pairs gained less (coffee 640x480 then needed two
//! full-resolution passes); so it stays an all-levels option for whole images.

use nalgebra::SVector;

/// Largest ratio extrapolated from (the increment lengthened at most 5 times).
const MOST_RATIO: f64 = 0.8;
/// Smallest cosine between two successive increments for the series to be taken as geometric.
const LEAST_COSINE: f64 = 0.9;

/// The plain increment before, when the one before was not extrapolated.
#[derive(Debug, Clone, Default)]
pub(super) struct Extrapolation {
    previous: Option<SVector<f64, 9>>,
}

impl Extrapolation {
    /// The factor to apply the increment `delta` with (1: plainly), and the state for the
    /// next increment.
    pub(super) fn factor(&mut self, delta: &SVector<f64, 9>) -> f64 {
        let Some(previous) = self.previous.take() else {
            self.previous = Some(*delta);
            return 1.0;
        };
        let (dot, norm2) = (delta.dot(&previous), previous.norm_squared());
        let cosine = dot / (norm2 * delta.norm_squared()).sqrt();
        let ratio = dot / norm2;
        if cosine.is_finite() && cosine > LEAST_COSINE && ratio > 0.0 && ratio <= MOST_RATIO {
            // The next increment is applied plainly and starts a new pair.
            1.0 / (1.0 - ratio)
        } else {
            self.previous = Some(*delta);
            1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A geometric series of increments is summed in one step: after Δ, ρΔ the estimate
    /// jumps to the limit Δ / (1 - ρ) in all.
    #[test]
    fn a_geometric_series_is_summed() {
        let d = SVector::<f64, 9>::from_fn(|i, _| (i as f64 + 1.0) * 0.01);
        let mut e = Extrapolation::default();
        assert_eq!(e.factor(&d), 1.0);
        let f = e.factor(&(0.75 * d));
        assert!((f - 4.0).abs() < 1e-12, "{f}");
        // 1 Δ + 4 × 0.75 Δ = 4 Δ = Δ / (1 - 0.75): the series' sum.
        assert!((1.0 + f * 0.75 - 1.0 / 0.25).abs() < 1e-12);
        // Then a plain increment, which starts a new pair.
        assert_eq!(e.factor(&(0.1 * d)), 1.0);
    }

    /// Increments that turn, grow or oscillate are applied plainly.
    #[test]
    fn other_sequences_are_not_extrapolated() {
        let d = SVector::<f64, 9>::from_fn(|i, _| if i == 0 { 1.0 } else { 0.0 });
        let turned = SVector::<f64, 9>::from_fn(|i, _| if i == 1 { 0.5 } else { 0.0 });
        for next in [turned, 1.2 * d, -0.5 * d, 0.9 * d] {
            let mut e = Extrapolation::default();
            e.factor(&d);
            assert_eq!(e.factor(&next), 1.0, "{next:?}");
        }
    }
}
