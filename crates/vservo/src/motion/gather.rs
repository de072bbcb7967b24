//! The warp of image 2 by bilinear interpolation, and the residual of the brightness
//! constancy at the displaced point:
//!
//! ```text
//! e(p) = I2(p + w_θ(p)) + ζ - I1(p)
//! I2(u + fx, v + fy) = (1 - fy) [(1 - fx) I2(u, v) + fx I2(u+1, v)]
//!                          + fy [(1 - fx) I2(u, v+1) + fx I2(u+1, v+1)]
//! ```
//!
//! with `(u, v)` the integer corner `floor(p + w_θ(p))` and `(fx, fy)` the fractions.

/// Added before truncating a displacement to an integer, so truncation is a floor (for
/// displacements above -4096 px).
const FLOOR_OFFSET: f32 = 4096.0;

/// `floor(d)` for a displacement `d` in pixels, branch-free and vectorisable; values under
/// -4095 (or NaN) give -4095 and values over 10⁷ give 10⁷, far outside any image, where
/// the pixel drops out.
#[inline(always)]
#[allow(clippy::manual_clamp)] // `clamp` keeps NaN, which the conversion must not see
pub(super) fn floor_to_int(d: f32) -> i32 {
    // `max`/`min` return the other operand for NaN, so the sum lies in [1, 10⁷ + 4096]: a
    // positive finite number whose truncation is its floor.
    let t = d.max(1.0 - FLOOR_OFFSET).min(1.0e7) + FLOOR_OFFSET;
    // SAFETY: `t` is finite and in [1, 10⁷ + 4096], inside i32's range.
    (unsafe { t.to_int_unchecked::<i32>() }) - FLOOR_OFFSET as i32
}

/// One row's inputs to the gather: image 2 (`width` wide), per pixel the index of the
/// top-left sample and the bilinear fractions, validity (1 or 0; invalid pixels have index
/// 0), the row of image 1 and `ζ`. Every index satisfies `index + width + 1 < image2.len()`.
pub(super) struct GatherRow<'a> {
    pub(super) image2: &'a [f32],
    pub(super) width: usize,
    pub(super) index: &'a [u32],
    pub(super) fx: &'a [f32],
    pub(super) fy: &'a [f32],
    pub(super) valid: &'a [f32],
    pub(super) image1: &'a [f32],
    pub(super) zeta: f32,
}

/// Residuals `e = valid · (I2(p + w(p)) + ζ - I1(p))` of a row, bilinear samples of `I2`.
#[inline(always)]
pub(super) fn gather_residuals(g: &GatherRow<'_>, residual: &mut [f32]) {
    let w = g.width;
    // Clamping the index (a no-op for valid input) lets the compiler drop the bounds checks.
    let last = g.image2.len().saturating_sub(w + 2);
    let samples = residual.iter_mut().zip(g.index).zip(g.fx).zip(g.fy);
    for ((((res, &k), &fx), &fy), (&m, &i1)) in samples.zip(g.valid.iter().zip(g.image1)) {
        let k = (k as usize).min(last);
        let top = &g.image2[k..k + 2];
        let bottom = &g.image2[k + w..k + w + 2];
        let t = top[0] + fx * (top[1] - top[0]);
        let b = bottom[0] + fx * (bottom[1] - bottom[0]);
        *res = m * (t + fy * (b - t) + g.zeta - i1);
    }
}

/// [`gather_residuals`] with AVX2's gather instructions, 8 pixels at a time (the tail by
/// the scalar code). Agrees with it to rounding (FMA).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn gather_residuals_avx2(g: &GatherRow<'_>, residual: &mut [f32]) {
    use std::arch::x86_64::*;
    let w = g.width;
    let n = residual.len().min(g.index.len());
    assert!(g.fx.len() >= n && g.fy.len() >= n && g.valid.len() >= n && g.image1.len() >= n);
    // The gathers read image2[k], [k + 1], [k + w], [k + w + 1]: in bounds by the
    // invariant of `GatherRow`, checked here for the largest index of the row.
    let max_index = g.index[..n].iter().copied().max().unwrap_or(0) as usize;
    assert!(max_index + w + 1 < g.image2.len() && g.image2.len() < i32::MAX as usize);
    let chunks = n / 8;
    let base = g.image2.as_ptr();
    let (one, stride) = (_mm256_set1_epi32(1), _mm256_set1_epi32(w as i32));
    let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let zeta = _mm256_set1_ps(g.zeta);
    for c in 0..chunks {
        let o = c * 8;
        // SAFETY: o + 8 <= n, within every row slice (asserted above); the gathered
        // indices are in bounds (asserted above).
        let k = _mm256_loadu_si256(g.index.as_ptr().add(o) as *const __m256i);
        // Under a smooth motion the 8 samples are usually 8 neighbouring pixels (same
        // integer displacement): then 4 plain loads replace the 4 gathers.
        let k0 = *g.index.get_unchecked(o) as usize;
        let run = _mm256_add_epi32(_mm256_set1_epi32(k0 as i32), lanes);
        let (p00, p01, p10, p11) = if _mm256_movemask_epi8(_mm256_cmpeq_epi32(k, run)) == -1 {
            // The 8 indices are k0 … k0 + 7, all in bounds (asserted above).
            let p = base.add(k0);
            (
                _mm256_loadu_ps(p),
                _mm256_loadu_ps(p.add(1)),
                _mm256_loadu_ps(p.add(w)),
                _mm256_loadu_ps(p.add(w + 1)),
            )
        } else {
            let k1 = _mm256_add_epi32(k, one);
            let kw = _mm256_add_epi32(k, stride);
            let kw1 = _mm256_add_epi32(kw, one);
            (
                _mm256_i32gather_ps::<4>(base, k),
                _mm256_i32gather_ps::<4>(base, k1),
                _mm256_i32gather_ps::<4>(base, kw),
                _mm256_i32gather_ps::<4>(base, kw1),
            )
        };
        let fx = _mm256_loadu_ps(g.fx.as_ptr().add(o));
        let fy = _mm256_loadu_ps(g.fy.as_ptr().add(o));
        let t = _mm256_fmadd_ps(fx, _mm256_sub_ps(p01, p00), p00);
        let b = _mm256_fmadd_ps(fx, _mm256_sub_ps(p11, p10), p10);
        let s = _mm256_fmadd_ps(fy, _mm256_sub_ps(b, t), t);
        let i1 = _mm256_loadu_ps(g.image1.as_ptr().add(o));
        let m = _mm256_loadu_ps(g.valid.as_ptr().add(o));
        let e = _mm256_mul_ps(m, _mm256_sub_ps(_mm256_add_ps(s, zeta), i1));
        _mm256_storeu_ps(residual.as_mut_ptr().add(o), e);
    }
    let tail = chunks * 8;
    let rest = GatherRow {
        index: &g.index[tail..n],
        fx: &g.fx[tail..n],
        fy: &g.fy[tail..n],
        valid: &g.valid[tail..n],
        image1: &g.image1[tail..n],
        ..*g
    };
    gather_residuals(&rest, &mut residual[tail..n]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::isa::Isa;

    /// Both gathers give the same residuals (to FMA rounding) on random positions.
    #[test]
    fn gathers_agree() {
        use rand::{Rng, SeedableRng};
        let (w, h, n) = (37, 11, 29);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let image2: Vec<f32> = (0..w * h).map(|_| rng.gen_range(0.0..255.0)).collect();
        let image1: Vec<f32> = (0..n).map(|_| rng.gen_range(0.0..255.0)).collect();
        // Pixels 0..16 sample neighbouring pixels (the gathers' fast path), the others random
        // ones, some invalid.
        let valid: Vec<f32> = (0..n).map(|i| if i % 7 == 3 && i >= 16 { 0.0 } else { 1.0 }).collect();
        let index: Vec<u32> = (0..n)
            .map(|i| match i {
                0..16 => (40 + i) as u32,
                _ if valid[i] > 0.0 => rng.gen_range(0..((h - 1) * w - 1)) as u32,
                _ => 0,
            })
            .collect();
        let fx: Vec<f32> = (0..n).map(|_| rng.gen_range(0.0..1.0)).collect();
        let fy: Vec<f32> = (0..n).map(|_| rng.gen_range(0.0..1.0)).collect();
        let g = GatherRow {
            image2: &image2,
            width: w,
            index: &index,
            fx: &fx,
            fy: &fy,
            valid: &valid,
            image1: &image1,
            zeta: 3.5,
        };
        let mut plain = vec![0.0; n];
        gather_residuals(&g, &mut plain);
        // Known answer for one valid pixel.
        let (k, a, b) = (index[0] as usize, fx[0], fy[0]);
        let t = image2[k] * (1.0 - a) + image2[k + 1] * a;
        let d = image2[k + w] * (1.0 - a) + image2[k + w + 1] * a;
        assert!((plain[0] - (t * (1.0 - b) + d * b + 3.5 - image1[0])).abs() < 1e-3);
        assert_eq!(plain[24], 0.0);
        #[cfg(target_arch = "x86_64")]
        if Isa::detect() != Isa::Baseline {
            let mut fast = vec![0.0; n];
            // SAFETY: AVX2 and FMA were detected.
            unsafe { gather_residuals_avx2(&g, &mut fast) };
            for (p, q) in plain.iter().zip(&fast) {
                assert!((p - q).abs() < 1e-3, "{p} vs {q}");
            }
        }
    }

    #[test]
    fn floor_of_displacements() {
        for (d, f) in [(0.0, 0), (0.5, 0), (-0.5, -1), (-1.0, -1), (2.999, 2), (-4000.2, -4001)] {
            assert_eq!(floor_to_int(d), f, "{d}");
        }
        assert_eq!(floor_to_int(f32::NAN), -4095);
        assert_eq!(floor_to_int(-1e9), -4095);
        assert_eq!(floor_to_int(1e9), 10_000_000);
    }
}
