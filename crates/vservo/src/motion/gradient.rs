//! The image gradient of the linearised residual, computed a row at a time inside the fused
//! pass (no gradient image is stored):
//!
//! ```text
//! ∂I/∂u (u, v) ≈ (8 (I(u+1, v) - I(u-1, v)) - (I(u+2, v) - I(u-2, v))) / 12
//! ```
//!
//! the 4th-order central difference (and the same down the columns), 3-tap and then one-sided
//! within two pixels of the border.

/// Row `v` of the gradient of `img` (`w × h`, both at least 8): the 5-tap central
/// difference `(8 (I[+1] - I[-1]) - (I[+2] - I[-2])) / 12` (4th-order exact, so Gauss-Newton
/// steps do not overshoot on fine texture as with the 3-tap one, whose response falls to
/// 76% at 0.2 cycle/px), 3-tap and then one-sided nearer the borders.
#[inline(always)]
pub(super) fn gradient_row(
    img: &[f32],
    w: usize,
    h: usize,
    v: usize,
    span: std::ops::Range<usize>,
    gx: &mut [f32],
    gy: &mut [f32],
) {
    // Only the columns of `span`; each is computed as in the whole row.
    let (a, b) = (span.start, span.end.min(w));
    if a >= b {
        return;
    }
    let row = |k: usize| &img[k * w..(k + 1) * w];
    let r = row(v);
    let (ia, ib) = (a.max(2), b.min(w - 2));
    if ia < ib {
        let inner = r[ia - 2..].iter().zip(&r[ia - 1..]).zip(&r[ia + 1..]).zip(&r[ia + 2..]);
        for (o, (((&a, &b), &c), &d)) in gx[ia..ib].iter_mut().zip(inner) {
            *o = (8.0 * (c - b) - (d - a)) * (1.0 / 12.0);
        }
    }
    for (j, value) in [
        (0, r[1] - r[0]),
        (1, 0.5 * (r[2] - r[0])),
        (w - 2, 0.5 * (r[w - 1] - r[w - 3])),
        (w - 1, r[w - 1] - r[w - 2]),
    ] {
        if (a..b).contains(&j) {
            gx[j] = value;
        }
    }
    if v >= 2 && v + 2 < h {
        let (m2, m1, p1, p2) = (&row(v - 2)[a..b], &row(v - 1)[a..b], &row(v + 1)[a..b], &row(v + 2)[a..b]);
        for (o, (((&a, &b), &c), &d)) in gy[a..b].iter_mut().zip(m2.iter().zip(m1).zip(p1).zip(p2)) {
            *o = (8.0 * (c - b) - (d - a)) * (1.0 / 12.0);
        }
    } else {
        let (lo, hi, k) = match v {
            0 => (0, 1, 1.0),
            _ if v == h - 1 => (h - 2, h - 1, 1.0),
            _ => (v - 1, v + 1, 0.5),
        };
        for (o, (&p, &q)) in gy[a..b].iter_mut().zip(row(lo)[a..b].iter().zip(&row(hi)[a..b])) {
            *o = k * (q - p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_of_a_ramp_is_exact() {
        let (w, h) = (12, 9);
        let img: Vec<f32> = (0..w * h).map(|i| 3.0 * (i % w) as f32 - 2.0 * (i / w) as f32).collect();
        let (mut gx, mut gy) = (vec![0.0; w], vec![0.0; w]);
        for v in 0..h {
            gradient_row(&img, w, h, v, 0..w, &mut gx, &mut gy);
            assert!(gx.iter().all(|&g| (g - 3.0).abs() < 1e-5), "{gx:?}");
            assert!(gy.iter().all(|&g| (g + 2.0).abs() < 1e-5), "{gy:?}");
        }
    }

    /// A span of a row's gradient is bit for bit that part of the whole row's.
    #[test]
    fn gradient_spans_equal_the_whole_row() {
        use rand::{Rng, SeedableRng};
        let (w, h) = (21, 9);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let img: Vec<f32> = (0..w * h).map(|_| rng.gen_range(0.0..255.0)).collect();
        for v in 0..h {
            let (mut gx, mut gy) = (vec![0.0; w], vec![0.0; w]);
            gradient_row(&img, w, h, v, 0..w, &mut gx, &mut gy);
            for (a, b) in [(0, 1), (0, 3), (1, 2), (2, 19), (5, 9), (17, 21), (20, 21), (3, 3)] {
                let (mut sx, mut sy) = (vec![f32::NAN; w], vec![f32::NAN; w]);
                gradient_row(&img, w, h, v, a..b, &mut sx, &mut sy);
                for j in 0..w {
                    if (a..b).contains(&j) {
                        assert_eq!((sx[j].to_bits(), sy[j].to_bits()), (gx[j].to_bits(), gy[j].to_bits()));
                    } else {
                        assert!(sx[j].is_nan() && sy[j].is_nan(), "{a}..{b} wrote column {j}");
                    }
                }
            }
        }
    }
}
