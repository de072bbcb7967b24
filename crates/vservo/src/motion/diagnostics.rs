//! What the estimate reports about itself, and the measures that end or stop the passes:
//!
//! - gradient energy: the smallest eigenvalue of the translation block of `H` per unit weight,
//!   `λ_min([[Σ w gx², Σ w gx gy], [Σ w gx gy, Σ w gy²]]) / Σ w`, (gray levels / px)²;
//! - conditioning: `λ_min / λ_max` of the Jacobi-scaled `H`, `D H D` with `D = diag(H)^(-1/2)`;
//! - the increment's size: `max over the support box's corners q of |w_Δθ(q)|`, level pixels
//!   (convergence), and the displacement `|w_θ(q)|` itself (divergence).

use nalgebra::{SMatrix, SVector, SymmetricEigen};

use crate::motion::levels::Frame;
use crate::motion::model::{MotionModel, MotionModelKind};

/// Smallest eigenvalue of the translation block of `H`, per unit weight.
pub(super) fn translation_energy(h: &SMatrix<f64, 9, 9>, weight_sum: f64) -> f64 {
    if weight_sum <= 0.0 {
        return 0.0;
    }
    let (a, b, c) = (h[(0, 0)], h[(0, 1)], h[(1, 1)]);
    let tr = a + c;
    let det = a * c - b * b;
    let disc = (tr * tr - 4.0 * det).max(0.0).sqrt();
    (0.5 * (tr - disc)).max(0.0) / weight_sum
}

/// `λ_min / λ_max` of the Jacobi-scaled `H` (identity rows of unused parameters do not
/// change it: a unit-diagonal matrix has `λ_min ≤ 1 ≤ λ_max`).
pub(super) fn reciprocal_condition(h: &SMatrix<f64, 9, 9>) -> f64 {
    let d = SVector::<f64, 9>::from_fn(|i, _| 1.0 / h[(i, i)].max(1e-300).sqrt());
    let scaled = SMatrix::<f64, 9, 9>::from_fn(|i, j| h[(i, j)] * d[i] * d[j]);
    let eig = SymmetricEigen::new(scaled).eigenvalues;
    let max = eig.max();
    if max > 0.0 {
        (eig.min() / max).max(0.0)
    } else {
        0.0
    }
}

/// Largest displacement, in level pixels, of the bounding box corners under the increment
/// `delta` (normalised parameters).
pub(super) fn corner_displacement(delta: &SVector<f64, 9>, frame: &Frame) -> f64 {
    let s = frame.half_size;
    let p = [
        delta[0],
        delta[1],
        delta[2] / s,
        delta[3] / s,
        delta[4] / s,
        delta[5] / s,
        delta[6] / (s * s),
        delta[7] / (s * s),
    ];
    corner_displacement_params(&p, frame)
}

/// Largest displacement, in level pixels, of the bounding box corners under `params`.
pub(super) fn corner_displacement_params(p: &[f64; 8], frame: &Frame) -> f64 {
    let m = MotionModel::new(MotionModelKind::Quadratic, [0.0, 0.0], *p);
    let [x0, x1, y0, y1] = frame.bbox;
    [(x0, y0), (x0, y1), (x1, y0), (x1, y1)]
        .iter()
        .map(|&(x, y)| {
            let (dx, dy) = m.displacement(x, y);
            dx.hypot(dy)
        })
        .fold(0.0, f64::max)
}
