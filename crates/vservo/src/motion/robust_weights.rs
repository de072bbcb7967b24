//! Tukey's biweight and its robust scale (Odobez & Bouthemy 1995; `RMR.md`). Each pixel's
//! weight, from its residual `e`, the cut-off `c` and its gradient `∇I1(p)`:
//!
//! ```text
//! w(e) = (1 - e² / c_p²)²   for |e| < c_p,   0 otherwise
//! c_p² = c² + (2 s)² |∇I1(p)|²
//! c = clamp(4.685 · 1.4826 · median |e|, floor, ceiling)
//! ```
//!
//! `s` is the spread of the motion still unknown: the last increment's largest displacement
//! of a corner of the support's box, level pixels (0 before the first). A pixel's residual
//! holds, besides the noise, the motion's error times its gradient, up to `|∇I1(p)| · s`:
//! the many flat pixels set the median, and with `c` alone Tukey's weights drop the textured
//! pixels, those that measure the motion, while the estimate is still off. The step, taken
//! on pixels selected for small residuals, then falls short: on the photo pairs about 0.75
//! to 0.85 of the error was left after each pass at level 2 (brick 640x480: 10 passes, the
//! error 0.70 → 0.08 level pixels), where plain least squares takes 0.70 → 0.16 → 0.01
//! (issue 22, round 4). The widening shrinks with the increments, so the last passes weigh
//! nearly as Tukey's biweight with `c` does; and it ends for the rest of the estimate when
//! two increments in a row grow (outliers let in and drawing the estimate away,
//! `estimator.rs`). It is an option, `MotionConfig::cutoff_widening`, off by default.
//!
//! `1.4826 · median |e|` is the median absolute deviation scaled to the standard deviation of
//! Gaussian noise (the residuals' median is taken to be 0 at the solution) and 4.685 gives
//! 95 % efficiency under that noise. The median is that of a sample of about
//! [`SCALE_SAMPLE`] residuals taken by each pass on a regular grid, and sets the next pass's
//! cut-off.

/// Tukey's constant for 95% efficiency under Gaussian noise, in units of the robust scale.
pub(super) const TUKEY_K: f64 = 4.685;
/// The median absolute deviation of Gaussian noise, in units of its standard deviation, is
/// `1 / MAD_TO_SIGMA`.
pub(super) const MAD_TO_SIGMA: f64 = 1.4826;
/// Target size of the residual sample whose median gives the robust scale.
pub(super) const SCALE_SAMPLE: usize = 4096;
/// The cut-off before any residual is seen, gray levels: plain least squares.
const UNBOUNDED_CUTOFF: f64 = 1.0e6;
/// The cut-off is widened by this factor from a level to the next finer one, whose noise
/// (less averaged) is larger.
const FINER_LEVEL_WIDENING: f64 = 1.25;

/// How many times the last increment the motion may still be off by, in the widening of
/// each pixel's cut-off (`c_p² = c² + (SPREAD_FACTOR · s)² |∇I1(p)|²`). 2: measured on the
/// photo pairs of `scripts/peers/ecc.py` (issue 22 round 4, without the end at growing
/// increments), 1 left level 2 at 5 and 6 passes on brick and hubble 640x480, 2 at 4 and 5;
/// 3 gave the same counts as 2 on all ten pairs, 4 too but for coffee 256x256 (2 passes
/// fewer).
pub(super) const SPREAD_FACTOR: f64 = 2.0;

/// One lane group's inputs to the weights: residuals, validity (1 or 0) and the gradient.
pub(super) struct WeightLanes<'a, const L: usize> {
    pub(super) e: &'a [f32; L],
    pub(super) valid: &'a [f32; L],
    pub(super) gx: &'a [f32; L],
    pub(super) gy: &'a [f32; L],
}

/// A pass's cut-off: `c²` and `1 / c²` (both from `f64`), and `spread2 = (SPREAD_FACTOR ·
/// s)²`, level pixels² (0: no widening).
#[derive(Debug, Clone, Copy)]
pub(super) struct Cutoff {
    pub(super) square: f32,
    pub(super) inverse_square: f32,
    pub(super) spread2: f32,
}

impl Cutoff {
    /// The cut-off `c` widened by the spread `s` (level pixels).
    pub(super) fn new(c: f64, s: f64) -> Cutoff {
        Cutoff {
            square: (c * c) as f32,
            inverse_square: (1.0 / (c * c)) as f32,
            spread2: (SPREAD_FACTOR * s).powi(2) as f32,
        }
    }
}

/// The Tukey weights `valid · (1 - e² / c_p²)²₊` of `L` pixels, `c_p² = c² + spread2 ·
/// |∇I1|²` when `WIDEN`, else `c_p = c` (`e² · (1 / c²)`, no division: the code the
/// estimator ran before the widening): branch-free, so the lanes vectorise.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lane-indexed loops are what vectorises
pub(super) fn tukey_weights<const L: usize, const WIDEN: bool>(
    lanes: &WeightLanes<'_, L>,
    cutoff: &Cutoff,
) -> [f32; L] {
    let WeightLanes { e, valid, gx, gy } = lanes;
    let mut wt = [0.0f32; L];
    for l in 0..L {
        let t = if WIDEN {
            e[l] * e[l] / (cutoff.square + cutoff.spread2 * (gx[l] * gx[l] + gy[l] * gy[l]))
        } else {
            e[l] * e[l] * cutoff.inverse_square
        };
        // (1 - t)² for t < 1, else 0, without a branch (so the lanes vectorise).
        let r = (1.0 - t).max(0.0);
        wt[l] = r * r * valid[l];
    }
    wt
}

/// The cut-off `c` from the median absolute residual, within `[floor, ceiling]`.
pub(super) fn tukey_cutoff(median_abs_residual: f64, floor: f64, ceiling: f64) -> f64 {
    (TUKEY_K * MAD_TO_SIGMA * median_abs_residual).max(floor).min(ceiling)
}

/// The first pass's cut-off: none (plain least squares) but the ceiling.
pub(super) fn initial_cutoff(ceiling: f64) -> f64 {
    UNBOUNDED_CUTOFF.min(ceiling)
}

/// The cut-off carried to the next finer level.
pub(super) fn finer_level_cutoff(cutoff: f64, ceiling: f64) -> f64 {
    (FINER_LEVEL_WIDENING * cutoff).min(UNBOUNDED_CUTOFF).min(ceiling)
}

/// Buckets of the median's first step: the values' top bits past the sign (exponent and
/// three mantissa bits), so a bucket spans an eighth of an octave.
const MEDIAN_BUCKETS: usize = 1 << 11;
/// Bits below the bucket index.
const MEDIAN_SHIFT: u32 = 20;

/// Median (the element of rank `len / 2`) of absolute values, by radix selection then
/// selection: a non-negative `f32` orders as its bit pattern, so one counting pass over the
/// top bits finds the bucket holding the median, one partition pass gathers that bucket's
/// values (a few percent of the sample) at the front, and selection ranks only those. Exact,
/// the same element as a selection over the whole sample, at about half its cost on the
/// estimator's samples of [`SCALE_SAMPLE`] residuals (callgrind, brick 640x480). A sample with a negative value (not
/// an absolute one) is ranked by plain selection. `None` for an empty sample.
pub(super) fn median_abs(sample: &mut [f32]) -> Option<f64> {
    if sample.is_empty() {
        return None;
    }
    let mid = sample.len() / 2;
    let mut counts = [0u32; MEDIAN_BUCKETS];
    let mut signs = 0u32;
    for &x in sample.iter() {
        let bits = x.to_bits();
        signs |= bits;
        counts[((bits >> MEDIAN_SHIFT) as usize) & (MEDIAN_BUCKETS - 1)] += 1;
    }
    if signs & 0x8000_0000 != 0 {
        let (_, m, _) = sample.select_nth_unstable_by(mid, f32::total_cmp);
        return Some(f64::from(*m));
    }
    // The bucket holding rank `mid`, and the count of values in the buckets below it.
    let (mut below, mut bucket) = (0usize, 0usize);
    for (b, &c) in counts.iter().enumerate() {
        if below + c as usize > mid {
            bucket = b;
            break;
        }
        below += c as usize;
    }
    let mut front = 0;
    for i in 0..sample.len() {
        if (sample[i].to_bits() >> MEDIAN_SHIFT) as usize == bucket {
            sample.swap(front, i);
            front += 1;
        }
    }
    let (_, m, _) = sample[..front].select_nth_unstable_by(mid - below, f32::total_cmp);
    Some(f64::from(*m))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_by_selection() {
        assert_eq!(median_abs(&mut []), None);
        assert_eq!(median_abs(&mut [5.0, 1.0, 3.0, 9.0, 2.0]), Some(3.0));
        assert_eq!(median_abs(&mut [5.0, -1.0, 3.0, 9.0, 2.0]), Some(3.0));
    }

    /// The radix selection gives the element a full selection ranks `len / 2`, on samples
    /// spread over many octaves, with ties, zeros and values in one bucket.
    #[test]
    fn radix_median_equals_selection() {
        let mut state = 12345u64;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) as f32 / (1u64 << 31) as f32
        };
        for n in [1, 2, 3, 10, 101, 4096, 5000] {
            for spread in [0.0f32, 1e-3, 1.0, 30.0] {
                let values: Vec<f32> = (0..n)
                    .map(|i| if i % 7 == 0 { 0.0 } else { (next() * spread).exp2() * next() * 10.0 })
                    .map(|x| if n > 100 && x > 5.0 { (x * 4.0).round() / 4.0 } else { x })
                    .collect();
                let mut sorted = values.clone();
                sorted.sort_by(f32::total_cmp);
                let mut sample = values.clone();
                assert_eq!(median_abs(&mut sample), Some(f64::from(sorted[n / 2])), "n {n} spread {spread}");
            }
        }
    }

    #[test]
    fn tukey_weights_vanish_past_the_cutoff() {
        let e = [0.0, 1.0, -2.0, 3.0];
        let zero = [0.0; 4];
        let lanes = WeightLanes { e: &e, valid: &[1.0, 1.0, 1.0, 0.0], gx: &zero, gy: &zero };
        let w = tukey_weights::<4, false>(&lanes, &Cutoff::new(2.0, 0.0));
        assert_eq!(w, tukey_weights::<4, true>(&lanes, &Cutoff::new(2.0, 0.0)));
        assert_eq!(w, [1.0, (0.75f32) * 0.75, 0.0, 0.0]);
    }

    /// The cut-off widens with the gradient times the spread: `c_p² = 4 + 0.25 · (3² + 4²)
    /// = 10.25` for `e = 2` gives `(1 - 4 / 10.25)²`, where the gradient-free pixel beside
    /// it is cut off at `e = 2 = c`; no spread, no widening.
    #[test]
    fn tukey_cutoff_widens_with_gradient_and_spread() {
        let e = [2.0, 2.0];
        let lanes = WeightLanes { e: &e, valid: &[1.0, 1.0], gx: &[3.0, 0.0], gy: &[4.0, 0.0] };
        // s = 0.25: (2 s)² = 0.25.
        let w = tukey_weights::<2, true>(&lanes, &Cutoff::new(2.0, 0.25));
        let expected = (1.0f32 - 4.0 / 10.25).powi(2);
        assert!((w[0] - expected).abs() < 1e-6 && w[1] == 0.0, "{w:?}");
        assert_eq!(tukey_weights::<2, true>(&lanes, &Cutoff::new(2.0, 0.0)), [0.0, 0.0]);
    }
}
