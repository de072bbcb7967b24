//! A detected track confirmed by its own motion before it is reported `tracking`
//! ([`MotionConfirmation`]): the path of its integrated centre against the fits' uncertainty.
//!
//! ```text
//! σ_k² = (c_k / 4.685)² / (W_k · E_k)          one fit's translation variance (pixels²)
//! confirmed   |s_n - s_0| ≥ max(min_path, sigmas · √(Σ σ_k²))
//! never moved n = frames, not confirmed
//! ```

use super::config::MotionConfirmation;
use super::state::LossReason;

/// Tukey's cut-off over the residuals' standard deviation (the estimator's `c = 4.685 σ`).
const TUKEY_K: f64 = 4.685;

/// The confirmation of a track in progress: frames followed and the summed variance of their
/// fits' translations.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Confirmation {
    frames: usize,
    variance: f64,
}

/// What a frame decided of a track to be confirmed.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Verdict {
    /// It moved: tracking from this frame.
    Confirmed,
    /// Not yet.
    Pending,
    /// It did not move in its window.
    Dropped(LossReason),
}

/// One fit's translation variance `σ² = (c / 4.685)² / (W · E)` (pixels²): the residuals'
/// variance over the information along the weakest direction, `W` the summed robust weights
/// and `E` their mean squared gradient there (gray levels² / pixel²). Infinite without
/// texture or weight.
pub(super) fn translation_variance(cutoff: f64, weight_sum: f64, gradient_energy: f64) -> f64 {
    let information = weight_sum * gradient_energy;
    if information > 0.0 && information.is_finite() {
        (cutoff / TUKEY_K).powi(2) / information
    } else {
        f64::INFINITY
    }
}

impl Confirmation {
    /// Counts a frame whose fit had translation variance `variance`.
    pub(super) fn observe(&mut self, variance: f64) {
        self.frames += 1;
        self.variance += variance;
    }

    /// The verdict on a centre `path` pixels from where it was detected:
    /// `|s_n - s_0| ≥ max(min_path, sigmas · √Σσ²)` confirms, the window's end drops.
    pub(super) fn judge(&self, rule: &MotionConfirmation, path: f64) -> Verdict {
        let needed = rule.min_path.max(rule.sigmas * self.variance.sqrt());
        if path >= needed {
            Verdict::Confirmed
        } else if self.frames >= rule.frames {
            Verdict::Dropped(LossReason::NeverMoved { path, frames: self.frames })
        } else {
            Verdict::Pending
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_variance_is_the_residuals_over_the_information() {
        // σ = 4.685 / 4.685 = 1 gray level, W·E = 100 · 4: σ_d = 1 / 20 px.
        assert!((translation_variance(4.685, 100.0, 4.0) - 1.0 / 400.0).abs() < 1e-15);
        assert_eq!(translation_variance(4.685, 0.0, 4.0), f64::INFINITY);
    }

    #[test]
    fn a_path_over_both_bounds_confirms_and_a_still_one_is_dropped_at_the_window_end() {
        let rule = MotionConfirmation { frames: 3, min_path: 2.0, sigmas: 3.0, suppression_frames: 0 };
        let mut c = Confirmation::default();
        c.observe(1.0); // σ = 1 px: 3 px needed.
        assert_eq!(c.judge(&rule, 2.5), Verdict::Pending);
        assert_eq!(c.judge(&rule, 3.0), Verdict::Confirmed);
        c.observe(0.0);
        c.observe(0.0);
        assert!(matches!(c.judge(&rule, 0.3), Verdict::Dropped(LossReason::NeverMoved { frames: 3, .. })));
    }
}
