//! The gain `λ` of a servo task: constant, or adaptive as in ViSP's `vpAdaptiveGain`.

use crate::error::{Error, Result};

/// The gain `λ` of the law `q̇ = -λ J⁺ e`.
///
/// The adaptive gain is high near convergence (to finish fast) and low far from it (to
/// avoid huge commands):
///
/// ```text
/// λ(x) = (λ0 - λ∞) exp(-λ'0 x / (λ0 - λ∞)) + λ∞
/// ```
///
/// with `λ0 = λ(0)`, `λ∞ = λ(∞)` and `λ'0` the slope magnitude at `x = 0`. Like ViSP
/// (`vpAdaptiveGain::operator()(const vpColVector &)`), the task evaluates it at
/// `x = ||J⁺ e||∞`, the largest component of the undamped command, not at `||e||`.
///
/// ```
/// use vservo::servo::Gain;
/// let g = Gain::adaptive(4.0, 0.4, 30.0).unwrap();
/// assert_eq!(g.value(0.0), 4.0);
/// assert!((g.value(1e9) - 0.4).abs() < 1e-12);
/// assert_eq!(Gain::constant(0.5).unwrap().value(123.0), 0.5);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gain {
    /// `λ` whatever the error.
    Constant(f64),
    /// ViSP's adaptive gain.
    Adaptive {
        /// `λ0`, the gain at `x = 0`.
        at_zero: f64,
        /// `λ∞`, the gain for `x → ∞`.
        at_infinity: f64,
        /// `λ'0`, the magnitude of the slope at `x = 0`.
        slope_at_zero: f64,
    },
}

impl Gain {
    /// A constant gain `λ > 0`.
    pub fn constant(lambda: f64) -> Result<Self> {
        Ok(Gain::Constant(crate::error::positive("gain lambda", lambda)?))
    }

    /// The adaptive gain with `λ0 >= λ∞ > 0` and `λ'0 >= 0`; `λ0 = λ∞` is the constant gain.
    pub fn adaptive(at_zero: f64, at_infinity: f64, slope_at_zero: f64) -> Result<Self> {
        let linf = crate::error::positive("gain at infinity", at_infinity)?;
        let l0 = crate::error::positive("gain at zero", at_zero)?;
        if l0 < linf {
            return Err(Error::InvalidParameter {
                name: "gain at zero",
                value: l0,
                allowed: "at least the gain at infinity",
            });
        }
        if !(slope_at_zero.is_finite() && slope_at_zero >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "gain slope at zero",
                value: slope_at_zero,
                allowed: "a finite number >= 0",
            });
        }
        if l0 == linf {
            return Ok(Gain::Constant(l0));
        }
        Ok(Gain::Adaptive { at_zero: l0, at_infinity: linf, slope_at_zero })
    }

    /// `λ(x)`, for `x >= 0`.
    pub fn value(&self, x: f64) -> f64 {
        match *self {
            Gain::Constant(l) => l,
            Gain::Adaptive { at_zero, at_infinity, slope_at_zero } => {
                let a = at_zero - at_infinity;
                a * (-slope_at_zero / a * x).exp() + at_infinity
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adaptive_gain_has_the_stated_limits_and_slope() {
        let g = Gain::adaptive(4.0, 0.4, 30.0).unwrap();
        let h = 1e-7;
        let slope = (g.value(h) - g.value(0.0)) / h;
        assert!((slope + 30.0).abs() < 1e-4, "slope {slope}");
        assert!(g.value(0.1) < g.value(0.01));
        assert!(Gain::adaptive(0.1, 0.4, 1.0).is_err());
        assert!(Gain::constant(f64::NAN).is_err());
        assert_eq!(Gain::adaptive(1.0, 1.0, 0.0).unwrap(), Gain::Constant(1.0));
    }
}
