//! The normal equations of one Gauss-Newton increment of the robust (IRLS) estimate. With
//! the residual linearised about the current `θ`,
//!
//! ```text
//! r(p) = ∇I · w_Δθ(p) + Δζ + e(p) = φ(p)ᵀ Δ + e(p)
//! H = Σ w φ φᵀ        g = Σ w φ e        H Δ = -g
//! ```
//!
//! where `φ` stacks the basis of each parameter (in coordinates normalised by the support's
//! half-size, so `H` is well scaled) and `w` is the Tukey weight of the pixel
//! (`robust_weights.rs`). `H` and `g` are sums of the moments `Σ w g_i g_j x^a y^b` that
//! the fused pass accumulates (`fused_pass.rs`).

use nalgebra::{SMatrix, SVector};

use crate::motion::fused_pass::PassSums;
use crate::motion::model::MotionModelKind;

/// Basis of each parameter in normalised coordinates: terms `(channel, x power, y power)`
/// with channel 0 = `∂I/∂u`, 1 = `∂I/∂v`, 2 = 1 (the offset `ζ`). Parameter order
/// `c1, c2, a1, a2, a3, a4, q1, q2, ζ`.
const BASIS: [&[(usize, usize, usize)]; 9] = [
    &[(0, 0, 0)],
    &[(1, 0, 0)],
    &[(0, 1, 0)],
    &[(0, 0, 1)],
    &[(1, 1, 0)],
    &[(1, 0, 1)],
    &[(0, 2, 0), (1, 1, 1)],
    &[(0, 1, 1), (1, 0, 2)],
    &[(2, 0, 0)],
];

/// Moment channel of the product of two basis channels.
fn pair_channel(a: usize, b: usize) -> usize {
    match (a.min(b), a.max(b)) {
        (0, 0) => 0,
        (0, 1) => 1,
        (1, 1) => 2,
        (0, 2) => 3,
        (1, 2) => 4,
        _ => 5,
    }
}

pub(super) type Normal = (SMatrix<f64, 9, 9>, SVector<f64, 9>);

/// The normal equations `H Δ = -g` of the linearised weighted residual
/// `r = ∇I2 · w_Δθ(p) + Δζ + e(p)` from the moments: `H_jk = Σ w φ_j φ_k`,
/// `g_j = Σ w φ_j e`. Parameters the stage does not estimate get identity rows.
pub(super) fn normal_equations(sums: &PassSums, stage: MotionModelKind, illumination: bool) -> Normal {
    let n = stage.parameter_count();
    let active = |j: usize| j < n || (j == 8 && illumination);
    let mut h = SMatrix::<f64, 9, 9>::identity();
    let mut g = SVector::<f64, 9>::zeros();
    let m = &sums.moments;
    for j in (0..9).filter(|&j| active(j)) {
        for k in (j..9).filter(|&k| active(k)) {
            let mut s = 0.0;
            for &(cj, aj, bj) in BASIS[j] {
                for &(ck, ak, bk) in BASIS[k] {
                    s += m[pair_channel(cj, ck)][aj + ak][bj + bk];
                }
            }
            h[(j, k)] = s;
            h[(k, j)] = s;
        }
        g[j] = BASIS[j].iter().map(|&(c, a, b)| m[6 + c][a][b]).sum();
    }
    (h, g)
}

/// Solves `H Δ = -g` by Cholesky with a tiny ridge (relative to the diagonal) that keeps
/// `H` regular.
pub(super) fn solve(h: &SMatrix<f64, 9, 9>, g: &SVector<f64, 9>) -> Option<SVector<f64, 9>> {
    let mut hr = *h;
    let trace = (0..9).map(|i| h[(i, i)]).sum::<f64>();
    for i in 0..9 {
        hr[(i, i)] += 1e-9 * h[(i, i)] + 1e-12 * trace;
    }
    let delta = hr.cholesky()?.solve(&(-g));
    delta.iter().all(|d| d.is_finite()).then_some(delta)
}
