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

use crate::motion::estimator::Isa;
use crate::motion::model::{MotionModel, MotionModelKind};
use crate::motion::pyramid::Level;

/// Row buffers of [`interpolation_error_moments`], kept by the estimator so that repeated
/// estimates allocate nothing.
#[derive(Debug, Clone, Default)]
pub(crate) struct BiasScratch {
    /// Column `u` of each pixel of the box's rows.
    column: Vec<f32>,
    /// `u - x₀`, pixels.
    x_pixels: Vec<f32>,
    /// Scaled column coordinate `(u - x₀) / s`.
    xn: Vec<f32>,
}

/// Lanes of the row sums (one AVX2 register of `f32`).
const LANES: usize = 8;
/// Pixels of the support's box from which the correction's sums take every other row.
const LARGE_SUPPORT: usize = 1 << 15;

/// `Σ w J ε`, the right-hand side whose solution with the estimator's final normal matrix
/// `H` is the bias `θ̂ - θ = -H⁻¹ Σ w J ε`, in the estimator's basis (coordinates about the
/// model's origin divided by the support's half size, the basis functions of
/// [`jacobian`]), for the estimate `model` against image 1 `level1` (level 0) on the
/// support whose robust weights are `weights` (level 0, row-major, 0 off the support and
/// where the displaced point left image 2; only the box `span = [u0, v0, u1, v1]` is
/// read). The `ζ` row (index 8) only with `illumination`.
///
/// One pass over the support, after convergence, row by row in `f32` (the per-pixel loop
/// vectorises: 7-tap stencils along the row and down the column, the fractions of the
/// displaced positions, `ε`), each row's lane sums carried to `f64` moments
/// `Σ w ε ∂I x^a y^b` with the row's powers of `y`, as the estimator's pass does; on a box
/// of [`LARGE_SUPPORT`] pixels or more, every other row (each counted twice). Compiled for
/// AVX2 with FMA when `isa` has them.
pub(crate) fn interpolation_error_moments(
    level1: &Level,
    weights: &[f32],
    span: [usize; 4],
    model: &MotionModel,
    illumination: bool,
    isa: Isa,
    scratch: &mut BiasScratch,
) -> SVector<f64, 9> {
    #[cfg(target_arch = "x86_64")]
    if isa >= Isa::Avx2Fma {
        // SAFETY: `isa` comes from `Isa::detect`, which gives `Avx2Fma` or wider only on a
        // processor with AVX2 and FMA.
        return unsafe { moments_avx2(level1, weights, span, model, illumination, scratch) };
    }
    let _ = isa;
    moments_rows(level1, weights, span, model, illumination, scratch)
}

/// [`moments_rows`] compiled with AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn moments_avx2(
    level1: &Level,
    weights: &[f32],
    span: [usize; 4],
    model: &MotionModel,
    illumination: bool,
    scratch: &mut BiasScratch,
) -> SVector<f64, 9> {
    moments_rows(level1, weights, span, model, illumination, scratch)
}

#[inline(always)]
#[allow(clippy::needless_range_loop)] // index loops over equal-length slices vectorise
fn moments_rows(
    level1: &Level,
    weights: &[f32],
    span: [usize; 4],
    model: &MotionModel,
    illumination: bool,
    scratch: &mut BiasScratch,
) -> SVector<f64, 9> {
    let (w, h) = (level1.width, level1.height);
    let mut rhs = SVector::<f64, 9>::zeros();
    if w < 7 || h < 7 || weights.len() < w * h || level1.image.len() < w * h {
        return rhs;
    }
    let image1 = &level1.image;
    let kind = model.kind();
    let origin = model.origin();
    let [u0, v0, u1, v1] = span;
    // The estimator's scaling of the coordinates (its `Frame::half_size`).
    let s = (0.5 * (u1 - u0).max(v1 - v0) as f64).max(1.0);
    // Three pixels from the borders, where the 7-tap stencils fit.
    let (ua, ub) = (u0.max(3), u1.min(w - 4));
    let (va, vb) = (v0.max(3), v1.min(h - 4));
    if ua > ub || va > vb {
        return rhs;
    }
    let n = ub - ua + 1;
    let quadratic = kind == MotionModelKind::Quadratic;
    let affine = kind != MotionModelKind::Constant;
    // x powers the moments need: 0..=2 for the quadratic model, 0..=1 for the affine one.
    let xmax = if quadratic { 2 } else { usize::from(affine) };
    let chunks = n / LANES;
    for buf in [&mut scratch.column, &mut scratch.x_pixels, &mut scratch.xn] {
        buf.resize(n, 0.0);
    }
    let inv_s = 1.0 / s;
    for i in 0..n {
        let u = (ua + i) as f64;
        scratch.column[i] = u as f32;
        scratch.x_pixels[i] = (u - origin[0]) as f32;
        scratch.xn[i] = ((u - origin[0]) * inv_s) as f32;
    }
    // On a large support every other row, for half the cost: the sums are means over
    // tens of thousands of pixels, whose sampling error is small beside the bias (test
    // `every_other_row_of_a_large_support_is_close_to_every_row`). Small supports (tracker
    // patches) take every row.
    let row_step = if n * (vb - va + 1) >= LARGE_SUPPORT { 2 } else { 1 };
    let [c1, c2, a1, a2, a3, a4, q1, q2] = model.params();
    let q1f = q1 as f32;
    // moments[channel][x power][y power], channel 0 = w ε ∂I/∂u, 1 = w ε ∂I/∂v.
    let mut moments = [[[0.0f64; 3]; 3]; 2];
    let mut ones = 0.0f64;
    for v in (va..=vb).step_by(row_step) {
        // The displacement along the row, in pixels about the origin: as the estimator's
        // pass, dx = ax + x (bx + q1 x), dy = cy + x dyx.
        let y = v as f64 - origin[1];
        let row = RowTerms {
            ax: (c1 + a2 * y) as f32,
            bx: (a1 + q2 * y) as f32,
            q1: q1f,
            cy: (c2 + a4 * y + q2 * y * y) as f32 + v as f32,
            dyx: (a3 + q1 * y) as f32,
        };
        // Seven rows of image 1 from column ua - 3 (row 3 the current one): every pixel's
        // 7-tap stencils, across and down, read from them.
        let rows: [&[f32]; 7] =
            std::array::from_fn(|k| &image1[(v + k - 3) * w + ua - 3..(v + k - 3) * w + ub + 4]);
        let wrow = &weights[v * w + ua..v * w + ua + n];
        let mut acc = [[0.0f32; LANES]; 7];
        for c in 0..chunks {
            let o = c * LANES;
            let lanes = |a: &[f32], shift: usize| -> [f32; LANES] {
                let mut l = [0.0; LANES];
                l.copy_from_slice(&a[o + shift..o + shift + LANES]);
                l
            };
            // The centre row at the 7 offsets, and the column's 7 rows (centre: offset 3).
            let across: [[f32; LANES]; 7] = std::array::from_fn(|k| lanes(rows[3], k));
            let down: [[f32; LANES]; 7] = std::array::from_fn(|k| lanes(rows[k], 3));
            let (col, xp, xn) =
                (lanes(&scratch.column, 0), lanes(&scratch.x_pixels, 0), lanes(&scratch.xn, 0));
            let wt = lanes(wrow, 0);
            for l in 0..LANES {
                let (ex, ey, we) = row.terms(
                    std::array::from_fn(|k| across[k][l]),
                    std::array::from_fn(|k| down[k][l]),
                    col[l],
                    xp[l],
                    wt[l],
                );
                let x2 = xn[l] * xn[l];
                acc[0][l] += ex;
                acc[1][l] += ex * xn[l];
                acc[2][l] += ex * x2;
                acc[3][l] += ey;
                acc[4][l] += ey * xn[l];
                acc[5][l] += ey * x2;
                acc[6][l] += we;
            }
        }
        // Row sums to f64, the last pixels (fewer than a chunk) one by one.
        let mut total: [f64; 7] = std::array::from_fn(|k| acc[k].iter().map(|&t| f64::from(t)).sum::<f64>());
        for i in chunks * LANES..n {
            let (ex, ey, we) = row.terms(
                std::array::from_fn(|k| rows[3][i + k]),
                std::array::from_fn(|k| rows[k][i + 3]),
                scratch.column[i],
                scratch.x_pixels[i],
                wrow[i],
            );
            let (ex, ey, xn) = (f64::from(ex), f64::from(ey), f64::from(scratch.xn[i]));
            total[0] += ex;
            total[1] += ex * xn;
            total[2] += ex * xn * xn;
            total[3] += ey;
            total[4] += ey * xn;
            total[5] += ey * xn * xn;
            total[6] += f64::from(we);
        }
        // With the row's powers of y; a skipped row counts as the one sampled.
        let yn = y * inv_s;
        let yp = [1.0, yn, yn * yn].map(|p| p * row_step as f64);
        for k in 0..2 {
            for a in 0..=xmax {
                for b in 0..=xmax - a {
                    moments[k][a][b] += total[3 * k + a] * yp[b];
                }
            }
        }
        ones += total[6] * row_step as f64;
    }
    let (mx, my) = (&moments[0], &moments[1]);
    rhs[0] = mx[0][0];
    rhs[1] = my[0][0];
    if affine {
        rhs[2] = mx[1][0];
        rhs[3] = mx[0][1];
        rhs[4] = my[1][0];
        rhs[5] = my[0][1];
    }
    if quadratic {
        rhs[6] = mx[2][0] + my[1][1];
        rhs[7] = mx[1][1] + my[0][2];
    }
    if illumination {
        rhs[8] = ones;
    }
    rhs
}

/// The displacement along one row (`dx = ax + x (bx + q1 x)`, `v + dy = cy + x dyx`, `x`
/// the column about the origin, pixels), for the terms of its pixels.
struct RowTerms {
    ax: f32,
    bx: f32,
    q1: f32,
    cy: f32,
    dyx: f32,
}

impl RowTerms {
    /// `(w ε ∂I/∂u, w ε ∂I/∂v, w ε)` of the pixel of column `column` (`x` about the origin)
    /// with weight `weight`, from image 1's 7 samples across and down about it.
    #[inline(always)]
    fn terms(&self, across: [f32; 7], down: [f32; 7], column: f32, x: f32, weight: f32) -> (f32, f32, f32) {
        // Image 2's derivatives at the warped point are image 1's at the pixel (brightness
        // constancy), taken on the grid with 4th-order stencils.
        let [p0, p1, p2, p3, p4, p5, p6] = across;
        let (gx, gxx, gxxx) = derivatives(p0, p1, p2, p3, p4, p5, p6);
        let [y0, y1, y2, _, y4, y5, y6] = down;
        let (gy, gyy, gyyy) = derivatives(y0, y1, y2, p3, y4, y5, y6);
        let qu = column + self.ax + x * (self.bx + self.q1 * x);
        let qv = self.cy + x * self.dyx;
        let (fu, fv) = (qu - qu.floor(), qv - qv.floor());
        let epsilon = interpolation_error(fu, gxx, gxxx) + interpolation_error(fv, gyy, gyyy);
        let we = weight * epsilon;
        (we * gx, we * gy, we)
    }
}

/// First, second and third derivatives at the middle of 7 samples: the estimator's 5-tap
/// gradient, and the 4th-order central stencils of the others.
#[inline(always)]
fn derivatives(p0: f32, p1: f32, p2: f32, p3: f32, p4: f32, p5: f32, p6: f32) -> (f32, f32, f32) {
    let first = (8.0 * (p4 - p2) - (p5 - p1)) * (1.0 / 12.0);
    let second = (16.0 * (p4 + p2) - (p5 + p1) - 30.0 * p3) * (1.0 / 12.0);
    let third = (13.0 * (p2 - p4) + 8.0 * (p5 - p1) + (p0 - p6)) * (1.0 / 8.0);
    (first, second, third)
}

/// `ε(f)` of one axis: see the module's documentation.
#[inline(always)]
fn interpolation_error(f: f32, second: f32, third: f32) -> f32 {
    let g = f * (1.0 - f);
    g * (0.5 * second + (1.0 - 2.0 * f) * (1.0 / 6.0) * third)
}

/// `∂r/∂θ` at a pixel of scaled coordinates `(x, y)`, in the order of
/// [`MotionModel::params`] (then `ζ`): `dx = c1 + a1 x + a2 y + q1 x² + q2 x y`,
/// `dy = c2 + a3 x + a4 y + q1 x y + q2 y²`.
#[cfg(test)]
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

    /// `Σ w J ε` computed as before the row kernel, the reference it is checked against: a
    /// pixel at a time in `f64`, skipping pixels whose displaced point leaves the image.
    fn reference_moments(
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
                let (gx, gxx, gxxx) = derivatives_f64(&x);
                let (gy, gyy, gyyy) = derivatives_f64(&y);
                let epsilon = interpolation_error_f64(fu, gxx, gxxx) + interpolation_error_f64(fv, gyy, gyyy);
                let (xs, ys) = ((u as f64 - origin[0]) / s, (v as f64 - origin[1]) / s);
                rhs += (weight * epsilon) * jacobian(kind, gx, gy, xs, ys, illumination);
            }
        }
        rhs
    }

    /// First, second and third derivatives at the middle of 7 samples: the estimator's 5-tap
    /// gradient, and the 4th-order central stencils of the others.
    fn derivatives_f64(p: &[f64; 7]) -> (f64, f64, f64) {
        let first = (8.0 * (p[4] - p[2]) - (p[5] - p[1])) / 12.0;
        let second = (-p[5] + 16.0 * p[4] - 30.0 * p[3] + 16.0 * p[2] - p[1]) / 12.0;
        let third = (-p[6] + 8.0 * p[5] - 13.0 * p[4] + 13.0 * p[2] - 8.0 * p[1] + p[0]) / 8.0;
        (first, second, third)
    }

    /// `ε(f)` of one axis: see the module's documentation.
    fn interpolation_error_f64(f: f64, second: f64, third: f64) -> f64 {
        let g = f * (1.0 - f);
        0.5 * g * second + g * (1.0 - 2.0 * f) / 6.0 * third
    }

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
                let predicted = interpolation_error_f64(f, second, third);
                assert!((interpolated - p(x) - predicted).abs() < 1e-12, "n {n} f {f}");
                // The f32 form of the kernel agrees to f32 rounding.
                let single = f64::from(interpolation_error(f as f32, second as f32, third as f32));
                assert!((single - predicted).abs() < 1e-6, "n {n} f {f}: {single} vs {predicted}");
            }
        }
    }

    /// The row kernel (the instruction set this processor has, and the baseline) against
    /// the per-pixel `f64` reference, every model, with and without `ζ`: on a textured
    /// image under an affine motion with a quadratic term, with uneven robust weights and
    /// a box short of the borders, every moment agrees to 2·10⁻⁴ of the largest one.
    #[test]
    fn the_row_kernel_agrees_with_the_per_pixel_reference() {
        let (w, h) = (83, 61);
        let texture = crate::motion::synthetic::SineTexture::new(5, 30, 0.4, 35.0);
        let image = texture.render(w, h, None);
        let level = Level { width: w, height: h, image: image.as_slice().to_vec() };
        let weights: Vec<f32> = (0..w * h)
            .map(|i| if i % 7 == 3 { 0.0 } else { 0.2 + 0.8 * (((i * 37) % 101) as f32 / 100.0) })
            .collect();
        let span = [2, 4, w - 2, h - 6];
        let params = [0.37, -1.62, 0.011, -0.007, 0.006, 0.013, 2e-5, -3e-5];
        let mut scratch = BiasScratch::default();
        for kind in [MotionModelKind::Constant, MotionModelKind::Affine, MotionModelKind::Quadratic] {
            let model = MotionModel::new(kind, [40.2, 29.7], params);
            for illumination in [false, true] {
                let expected = reference_moments(&level, &weights, span, &model, illumination);
                let scale = expected.amax();
                assert!(scale > 1.0, "{kind:?}: moments too small to compare ({scale})");
                for isa in [Isa::Baseline, Isa::detect()] {
                    let got = interpolation_error_moments(
                        &level,
                        &weights,
                        span,
                        &model,
                        illumination,
                        isa,
                        &mut scratch,
                    );
                    let error = (got - expected).amax();
                    assert!(
                        error < 2e-4 * scale,
                        "{kind:?} ζ {illumination} {isa:?}: {got:?} vs {expected:?}"
                    );
                }
            }
        }
    }

    /// Every other row (a box of at least `LARGE_SUPPORT` pixels) against every row (the
    /// reference), on a 256x160 sines texture under an affine motion: the translation
    /// moments, which carry the bias, agree to 3 % of the largest.
    #[test]
    fn every_other_row_of_a_large_support_is_close_to_every_row() {
        let (w, h) = (256, 160);
        let texture = crate::motion::synthetic::SineTexture::new(9, 40, 0.4, 35.0);
        let image = texture.render(w, h, None);
        let level = Level { width: w, height: h, image: image.as_slice().to_vec() };
        let weights = vec![1.0f32; w * h];
        let span = [0, 0, w - 1, h - 1];
        let model = MotionModel::new(
            MotionModelKind::Affine,
            [127.5, 79.5],
            [0.3, -0.2, 0.01, -0.01, 0.008, 0.006, 0.0, 0.0],
        );
        let expected = reference_moments(&level, &weights, span, &model, false);
        let got = interpolation_error_moments(
            &level,
            &weights,
            span,
            &model,
            false,
            Isa::detect(),
            &mut BiasScratch::default(),
        );
        let scale = expected.amax();
        for k in 0..2 {
            let relative = (got[k] - expected[k]).abs() / scale;
            println!(
                "moment {k}: every row {:.4e}, every other {:.4e}, {relative:.2e} of the largest",
                expected[k], got[k]
            );
            assert!(relative < 0.03, "moment {k}: {} vs {}", got[k], expected[k]);
        }
    }
}
