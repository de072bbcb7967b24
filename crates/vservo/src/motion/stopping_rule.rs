//! When a level's passes end: when the increment moves no corner of the support's box by
//! more than the level's tolerance, or by more than the noise in the images lets the
//! estimate resolve. With residuals of standard deviation `σ` (from the pass's robust scale,
//! `σ = 1.4826 · median |e|`), the estimate of the normalised parameters has the covariance
//!
//! ```text
//! Cov(θ̂) ≈ σ² H⁻¹                      H = Σ w φ φᵀ (the last pass's normal matrix)
//! σ_q = σ · sqrt(φ_x(q)ᵀ H⁻¹ φ_x(q) + φ_y(q)ᵀ H⁻¹ φ_y(q))
//! stop when  max_q |w_Δθ(q)| < max(tolerance, max_q σ_q)
//! ```
//!
//! where `φ_x(q)`, `φ_y(q)` are the derivatives of the displacement at the corner `q` of the
//! support's box with respect to the parameters (`1, x̃, ỹ, x̃², x̃ỹ` terms, `x̃ = x / s`
//! normalised by the half-size `s`). An increment smaller than the estimate's own standard
//! deviation at the corners moves it by less than the noise can tell apart: further passes
//! at that level cost a pass each and do not make the estimate more accurate. The rule
//! matters at the coarser levels, whose few pixels resolve least and where the fixed
//! tolerance made the passes chase noise (issue 22: 4 to 10 passes at level 2 on photos).

use nalgebra::{SMatrix, SVector};

use crate::motion::levels::Frame;

/// The ridge `solve` (`normal_equations.rs`) adds, so the covariance is that of the
/// system actually solved.
fn regularised(h: &SMatrix<f64, 9, 9>) -> SMatrix<f64, 9, 9> {
    let mut hr = *h;
    let trace = (0..9).map(|i| h[(i, i)]).sum::<f64>();
    for i in 0..9 {
        hr[(i, i)] += 1e-9 * h[(i, i)] + 1e-12 * trace;
    }
    hr
}

/// `max_q σ_q`: the largest standard deviation, level pixels, of the displacement of a
/// corner of `frame`'s box that residuals of standard deviation `sigma` (gray levels) leave
/// in the estimate of the first `parameters` parameters (the others held, `ζ` with them
/// when `H` has it). `None` when `H` is singular.
pub(super) fn resolvable_displacement(
    h: &SMatrix<f64, 9, 9>,
    sigma: f64,
    parameters: usize,
    frame: &Frame,
) -> Option<f64> {
    let cholesky = regularised(h).cholesky()?;
    let s = frame.half_size;
    let [x0, x1, y0, y1] = frame.bbox;
    let mut largest = 0.0f64;
    for (x, y) in [(x0, y0), (x0, y1), (x1, y0), (x1, y1)] {
        let (x, y) = (x / s, y / s);
        // ∂(dx, dy)/∂θ at the corner, parameters c1, c2, a1…a4, q1, q2 (ζ moves nothing).
        let along_x = [1.0, 0.0, x, y, 0.0, 0.0, x * x, x * y, 0.0];
        let along_y = [0.0, 1.0, 0.0, 0.0, x, y, x * y, y * y, 0.0];
        let mut variance = 0.0;
        for phi in [along_x, along_y] {
            let phi = SVector::<f64, 9>::from_fn(|k, _| if k < parameters { phi[k] } else { 0.0 });
            variance += phi.dot(&cholesky.solve(&phi));
        }
        largest = largest.max(variance.max(0.0).sqrt());
    }
    let resolvable = sigma * largest;
    resolvable.is_finite().then_some(resolvable)
}

/// Whether a level's passes end after an increment of `change` level pixels (at a corner).
pub(super) fn converged(change: f64, tolerance: f64, resolvable: Option<f64>) -> bool {
    change < tolerance.max(resolvable.unwrap_or(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The translation's standard deviation is `σ / sqrt(Σ w g²)` per axis: with `H = n g² I`
    /// for the two translation parameters, `σ_q = σ sqrt(2 / (n g²))` at every corner.
    #[test]
    fn translation_resolution_is_sigma_over_root_energy() {
        let mut h = SMatrix::<f64, 9, 9>::identity();
        let energy = 1000.0 * 25.0;
        h[(0, 0)] = energy;
        h[(1, 1)] = energy;
        let frame = Frame::new([10.0, 10.0], [0, 0, 20, 20]);
        let r = resolvable_displacement(&h, 3.0, 2, &frame).unwrap();
        let expected = 3.0 * (2.0 / energy).sqrt();
        assert!((r / expected - 1.0).abs() < 1e-6, "{r} vs {expected}");
        assert!(converged(0.5 * expected, 0.0, Some(r)) && !converged(1.5 * expected, 0.0, Some(r)));
        assert!(converged(0.01, 0.02, None) && !converged(0.03, 0.02, None));
    }

    /// An affine estimate resolves its corners less well than its centre: the affine terms'
    /// variance adds at the corners, so `σ_q` grows when they are estimated.
    #[test]
    fn affine_terms_widen_the_corners() {
        let mut h = SMatrix::<f64, 9, 9>::identity();
        for k in 0..6 {
            h[(k, k)] = 400.0;
        }
        let frame = Frame::new([50.0, 50.0], [0, 0, 100, 100]);
        let constant = resolvable_displacement(&h, 2.0, 2, &frame).unwrap();
        let affine = resolvable_displacement(&h, 2.0, 6, &frame).unwrap();
        // Corners at x̃ = ỹ = ±1: 1 + 1 + 1 (x and y terms) per axis, against 1.
        assert!((affine / constant - 3.0f64.sqrt()).abs() < 1e-6, "{affine} vs {constant}");
    }
}
