//! Tukey's biweight and its robust scale (Odobez & Bouthemy 1995; `RMR.md`). Each pixel's
//! weight, from its residual `e` and the cut-off `c`:
//!
//! ```text
//! w(e) = (1 - (e / c)²)²   for |e| < c,   0 otherwise
//! c = clamp(4.685 · 1.4826 · median |e|, floor, ceiling)
//! ```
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

/// The Tukey weights `valid · (1 - e² / c²)²₊` of `L` pixels, given `1 / c²`: branch-free, so
/// the lanes vectorise.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lane-indexed loops are what vectorises
pub(super) fn tukey_weights<const L: usize>(e: &[f32; L], valid: &[f32; L], inv_cutoff2: f32) -> [f32; L] {
    let mut wt = [0.0f32; L];
    for l in 0..L {
        // (1 - t)² for t < 1, else 0, without a branch (so the lanes vectorise).
        let r = (1.0 - e[l] * e[l] * inv_cutoff2).max(0.0);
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

/// Median of the values by selection (not sorting); `None` for an empty sample.
pub(super) fn median_abs(sample: &mut [f32]) -> Option<f64> {
    if sample.is_empty() {
        return None;
    }
    let mid = sample.len() / 2;
    let (_, m, _) = sample.select_nth_unstable_by(mid, f32::total_cmp);
    Some(f64::from(*m))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_by_selection() {
        assert_eq!(median_abs(&mut []), None);
        assert_eq!(median_abs(&mut [5.0, 1.0, 3.0, 9.0, 2.0]), Some(3.0));
    }

    #[test]
    fn tukey_weights_vanish_past_the_cutoff() {
        let e = [0.0, 1.0, -2.0, 3.0];
        let w = tukey_weights(&e, &[1.0, 1.0, 1.0, 0.0], 1.0 / 4.0);
        assert_eq!(w, [1.0, (0.75f32) * 0.75, 0.0, 0.0]);
    }
}
