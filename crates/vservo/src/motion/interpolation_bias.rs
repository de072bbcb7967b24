//! The bias that bilinear interpolation puts into the estimated motion, and its correction.
//!
//! The estimator warps image 2 by bilinear interpolation. Along one axis, at a point a
//! fraction `f` of a pixel past a sample, the interpolant differs from the image by
//! (Taylor expansion of both samples about the point)
//!
//! ```text
//! ε(f) = f (1 - f) / 2 · I''  +  f (1 - f) (1 - 2 f) / 6 · I'''
//! ```
//!
//! and in 2-D, separably, `ε = ε_x(f_x) + ε_y(f_y)` (cross terms are of higher order). At
//! the estimator's fixed point `Σ w Jᵀ r = 0`, with `r = I₂(p + w_θ(p)) + ε + ζ - I₁(p)`, the
//! estimate absorbs `ε` as motion:
//!
//! ```text
//! θ̂ - θ = -H⁻¹ Σ w J ε        H = Σ w J Jᵀ        J = ∂r/∂θ = (∇I₂)ᵀ ∂w/∂θ
//! ```
//!
//! (the estimator's `J` takes `∇I₁` at the pixel for `∇I₂` at the warped point, equal at the
//! solution, and so does this correction).
//! The even term barely matters (`Σ I' I''` is a boundary term), but the odd one does:
//! `Σ I' I''' = -Σ I''²`, so a translation of fractional part `f` is overestimated by
//! `f (1 - f) (1 - 2 f) / 6 · Σ I''² / Σ I'²`, away from whole pixels and towards half
//! pixels. Measured on a sines texture with energy up to 0.45 cycles/px: +0.0115 px at
//! `f = 0.25`, -0.0115 px at `f = 0.75` (±0.010 px up to 0.2 cycles/px), in the shape of
//! `f (1 - f) (1 - 2 f)` within 10 %. A
//! tracker that integrates frame-to-frame motion adds these up: on the rail, objects held
//! near the image centre move by fractions of a pixel per image for tens of images.
//!
//! [`interpolation_error_moments`] gives `Σ w J ε` at the estimate, with the final robust
//! weights and, for the derivatives of image 2 at the warped point, those of (smoothed,
//! level-0) image 1 at the pixel, equal by brightness constancy, by 4th-order central
//! differences; the estimator solves it with its last normal matrix and subtracts the bias.
//! With it the bias on a sines texture falls from ±0.011 px to at most 0.0034 px (test
//! `the_interpolation_bias_is_removed`); what is left comes from the terms of higher order.

use nalgebra::SVector;

use crate::motion::model::{MotionModel, MotionModelKind};
use crate::motion::pyramid::Level;

/// `Σ w J ε`, the right-hand side whose solution with the estimator's final normal matrix
/// `H` is the bias `θ̂ - θ = -H⁻¹ Σ w J ε`, in the estimator's basis (coordinates about the
/// model's origin divided by the support's half size, the basis functions of
/// [`jacobian`]), for the estimate `model` against image 1 `level1` (level 0) on the
/// support whose robust weights are `weights` (level 0, row-major, 0 off the support; only
/// the box `span = [u0, v0, u1, v1]` is read). The `ζ` row (index 8) only with
/// `illumination`.
pub(crate) fn interpolation_error_moments(
    level1: &Level,
    weights: &[f32],
    span: [usize; 4],
    model: &MotionModel,
    illumination: bool,
) -> SVector<f64, 9> {
    let (w, h) = (level1.width, level1.height);
    let mut rhs = SVector::<f64, 9>::zeros();
    if w < 7 || h < 7 {
        return rhs;
    }
    let image1 = &level1.image;
    let kind = model.kind();
    let origin = model.origin();
    let [u0, v0, u1, v1] = span;
    // The estimator's scaling of the coordinates (its `Frame::half_size`).
    let s = (0.5 * (u1 - u0).max(v1 - v0) as f64).max(1.0);
    // Three pixels from the borders, where the 7-tap stencils fit.
    let (ua, va) = (u0.max(3), v0.max(3));
    for v in va..=v1.min(h - 4) {
        let row = &image1[v * w..(v + 1) * w];
        for u in ua..=u1.min(w - 4) {
            let weight = f64::from(weights[v * w + u]);
            if weight <= 0.0 {
                continue;
            }
            let (dx, dy) = model.displacement(u as f64, v as f64);
            let (qu, qv) = (u as f64 + dx, v as f64 + dy);
            if !(qu >= 0.0 && qv >= 0.0 && qu <= (w - 1) as f64 && qv <= (h - 1) as f64) {
                continue;
            }
            let (fu, fv) = (qu - qu.floor(), qv - qv.floor());
            // Image 2's derivatives at the warped point are image 1's at the pixel (brightness
            // constancy), taken on the grid with 4th-order stencils.
            let x: [f64; 7] = std::array::from_fn(|k| f64::from(row[u + k - 3]));
            let y: [f64; 7] = std::array::from_fn(|k| f64::from(image1[(v + k - 3) * w + u]));
            let (gx, gxx, gxxx) = derivatives(&x);
            let (gy, gyy, gyyy) = derivatives(&y);
            let epsilon = interpolation_error(fu, gxx, gxxx) + interpolation_error(fv, gyy, gyyy);
            let (xs, ys) = ((u as f64 - origin[0]) / s, (v as f64 - origin[1]) / s);
            rhs += (weight * epsilon) * jacobian(kind, gx, gy, xs, ys, illumination);
        }
    }
    rhs
}

/// First, second and third derivatives at the middle of 7 samples: the estimator's 5-tap
/// gradient, and the 4th-order central stencils of the others.
fn derivatives(p: &[f64; 7]) -> (f64, f64, f64) {
    let first = (8.0 * (p[4] - p[2]) - (p[5] - p[1])) / 12.0;
    let second = (-p[5] + 16.0 * p[4] - 30.0 * p[3] + 16.0 * p[2] - p[1]) / 12.0;
    let third = (-p[6] + 8.0 * p[5] - 13.0 * p[4] + 13.0 * p[2] - 8.0 * p[1] + p[0]) / 8.0;
    (first, second, third)
}

/// `ε(f)` of one axis: see the module's documentation.
fn interpolation_error(f: f64, second: f64, third: f64) -> f64 {
    let g = f * (1.0 - f);
    0.5 * g * second + g * (1.0 - 2.0 * f) / 6.0 * third
}

/// `∂r/∂θ` at a pixel of scaled coordinates `(x, y)`, in the order of
/// [`MotionModel::params`] (then `ζ`): `dx = c1 + a1 x + a2 y + q1 x² + q2 x y`,
/// `dy = c2 + a3 x + a4 y + q1 x y + q2 y²`.
fn jacobian(kind: MotionModelKind, gx: f64, gy: f64, x: f64, y: f64, illumination: bool) -> SVector<f64, 9> {
    let mut j = SVector::<f64, 9>::zeros();
    j[0] = gx;
    j[1] = gy;
    if kind != MotionModelKind::Constant {
        j[2] = gx * x;
        j[3] = gx * y;
        j[4] = gy * x;
        j[5] = gy * y;
    }
    if kind == MotionModelKind::Quadratic {
        j[6] = gx * x * x + gy * x * y;
        j[7] = gx * x * y + gy * y * y;
    }
    if illumination {
        j[8] = 1.0;
    }
    j
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The error formula against bilinear interpolation of a cubic, which it must give
    /// exactly (a cubic's fourth derivative is zero).
    #[test]
    fn the_error_of_linear_interpolation_of_a_cubic_is_exact() {
        let p = |x: f64| 3.0 + 0.7 * x - 0.4 * x * x + 0.15 * x * x * x;
        for &n in &[-2.0, 0.0, 5.0] {
            for k in 0..=10 {
                let f = k as f64 / 10.0;
                let interpolated = (1.0 - f) * p(n) + f * p(n + 1.0);
                let x = n + f;
                let (second, third) = (-0.8 + 0.9 * x, 0.9);
                let predicted = interpolation_error(f, second, third);
                assert!((interpolated - p(x) - predicted).abs() < 1e-12, "n {n} f {f}");
            }
        }
    }
}
