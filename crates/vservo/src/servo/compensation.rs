//! Motion compensation: the estimate `∂ê/∂t` of the error's own motion (the target's), fed
//! to the law as `-J⁺ ∂ê/∂t`.

use nalgebra::DVector;

use crate::error::{positive, Error, Result};
use crate::estimation::{ColoredNoiseAccelerationFilter, SignalFilter};

/// Builds one filter per error component (called again when the number of components
/// changes).
pub type FilterFactory = Box<dyn Fn() -> Box<dyn SignalFilter + Send> + Send>;

/// The parameters of the default estimator, the coloured-noise constant-acceleration
/// Kalman filter of SPEC section 6, one per error component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColoredNoiseParameters {
    /// Correlation `ρ` of the coloured noise, in `[0, 1)`.
    pub rho: f64,
    /// Measurement variance `σR²` (normalized units² / s²).
    pub sigma_r2: f64,
    /// Coloured-noise variance `σQ1²`.
    pub sigma_q1_2: f64,
    /// Rate variance `σQ2²`.
    pub sigma_q2_2: f64,
}

impl Default for ColoredNoiseParameters {
    /// `ρ = 0.3`, `σR² = 1e-6`, `σQ1² = 1e-8`, `σQ2² = 1e-8`, set for noise-free simulated
    /// features (the tests' moving target); with measured features set `σR²` to the variance
    /// of the measured error rate.
    fn default() -> Self {
        Self { rho: 0.3, sigma_r2: 1e-6, sigma_q1_2: 1e-8, sigma_q2_2: 1e-8 }
    }
}

/// The estimator of `∂e/∂t`, the part of the error's rate not caused by the robot.
///
/// At step `k` (after the first), with the error `e_k`, the previous error `e_{k-1}`, the
/// previous task Jacobian `J_{k-1}` and the joint rates `q̇_{k-1}` actually applied between
/// the two samples, the measurement is
///
/// ```text
/// m_k = (e_k - e_{k-1}) / δt - J_{k-1} q̇_{k-1}
/// ```
///
/// and each component goes through its own [`SignalFilter`] to give `∂ê/∂t`. Without a
/// previous sample (the first step, or after the number of features changed), `∂ê/∂t = 0`.
pub struct MotionCompensation {
    dt: f64,
    factory: FilterFactory,
    filters: Vec<Box<dyn SignalFilter + Send>>,
}

impl std::fmt::Debug for MotionCompensation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MotionCompensation")
            .field("dt", &self.dt)
            .field("filters", &self.filters.len())
            .finish()
    }
}

impl MotionCompensation {
    /// The default estimator: one coloured-noise acceleration filter per component, with
    /// sample period `dt` (s).
    pub fn colored_noise(dt: f64, parameters: ColoredNoiseParameters) -> Result<Self> {
        positive("dt", dt)?;
        let p = parameters;
        // Validate once here so the factory below cannot fail.
        ColoredNoiseAccelerationFilter::new(p.rho, dt, p.sigma_r2, p.sigma_q1_2, p.sigma_q2_2)?;
        let factory: FilterFactory = Box::new(move || {
            match ColoredNoiseAccelerationFilter::new(p.rho, dt, p.sigma_r2, p.sigma_q1_2, p.sigma_q2_2) {
                Ok(f) => Box::new(f),
                // Unreachable: the same parameters were accepted above.
                Err(_) => Box::new(Passthrough::default()),
            }
        });
        Ok(Self { dt, factory, filters: Vec::new() })
    }

    /// An estimator of the caller's choice: `factory` builds the filter of one component.
    pub fn with_filters(dt: f64, factory: FilterFactory) -> Result<Self> {
        positive("dt", dt)?;
        Ok(Self { dt, factory, filters: Vec::new() })
    }

    /// The raw finite-difference measurement, no filtering (one [`Passthrough`] a component).
    pub fn unfiltered(dt: f64) -> Result<Self> {
        Self::with_filters(dt, Box::new(|| Box::new(Passthrough::default())))
    }

    /// The sample period `δt` (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Forgets the filters' state.
    pub fn reset(&mut self) {
        self.filters.clear();
    }

    /// Filters the measurement `m_k` (one value a component) into `∂ê/∂t`.
    pub(crate) fn filter(&mut self, measurement: &DVector<f64>) -> Result<DVector<f64>> {
        if self.filters.len() != measurement.len() {
            self.filters = (0..measurement.len()).map(|_| (self.factory)()).collect();
        }
        let mut out = DVector::zeros(measurement.len());
        for (i, f) in self.filters.iter_mut().enumerate() {
            let v = f.filter(measurement[i])?;
            if !v.is_finite() {
                return Err(Error::Estimation(format!("motion compensation component {i} is {v}")));
            }
            out[i] = v;
        }
        Ok(out)
    }
}

/// A filter that returns its input: the unfiltered estimate.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Passthrough {
    last: f64,
}

impl SignalFilter for Passthrough {
    fn filter(&mut self, measurement: f64) -> Result<f64> {
        self.last = crate::error::finite("measurement", measurement)?;
        Ok(measurement)
    }
    fn predicted(&self) -> f64 {
        self.last
    }
    fn reset(&mut self) {
        self.last = 0.0;
    }
}
