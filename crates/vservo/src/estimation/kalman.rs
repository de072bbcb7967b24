//! A linear Kalman filter of any (compile-time) state and measurement size, and the state
//! models the papers use.
//!
//! The generic filter is [`LinearKalmanFilter`]. The per-signal filters
//! ([`ColoredNoiseAccelerationFilter`], [`ColoredNoiseVelocityFilter`],
//! [`ConstantVelocityPositionFilter`]) follow the state models of Chaumette & Santos (1993) as
//! ViSP's `vpLinearKalmanFilterInstantiation` implements them, including its start-up
//! sequence, so they reproduce ViSP's outputs; all three implement [`SignalFilter`].

use nalgebra::{SMatrix, SVector};

use crate::error::{finite, Error, Result};

/// The innovation of the last update: the measurement minus its prediction, and the
/// innovation covariance `S = H P⁻ Hᵀ + R`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation<const M: usize> {
    /// `z - H x⁻`.
    pub residual: SVector<f64, M>,
    /// `H P⁻ Hᵀ + R`.
    pub covariance: SMatrix<f64, M, M>,
}

impl<const M: usize> Innovation<M> {
    /// The squared Mahalanobis distance `rᵀ S⁻¹ r` of the innovation (a χ² variable with
    /// `M` degrees of freedom when the filter's model is right); `None` if `S` is singular.
    pub fn normalized_squared(&self) -> Option<f64> {
        let inv = self.covariance.try_inverse()?;
        Some((self.residual.transpose() * inv * self.residual)[(0, 0)])
    }
}

/// A linear Kalman filter with `N` states and `M` measurements:
///
/// ```text
/// x⁺ = F x + u + w,   w ~ N(0, Q)        z = H x + r,   r ~ N(0, R)
/// ```
///
/// The covariance update uses Joseph's form and is re-symmetrised, so the covariance stays
/// symmetric positive definite over long runs.
///
/// ```
/// use nalgebra::{SMatrix, SVector};
/// use vservo::estimation::LinearKalmanFilter;
/// // A scalar random walk measured directly.
/// let mut kf = LinearKalmanFilter::<1, 1>::random_walk(
///     SVector::from([0.0]), SMatrix::from([[1.0]]), SMatrix::from([[0.01]]), SMatrix::from([[1.0]]),
/// ).unwrap();
/// for _ in 0..100 {
///     kf.predict();
///     kf.update(&SVector::from([2.0])).unwrap();
/// }
/// assert!((kf.state()[0] - 2.0).abs() < 1e-3);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct LinearKalmanFilter<const N: usize, const M: usize> {
    x: SVector<f64, N>,
    p: SMatrix<f64, N, N>,
    f: SMatrix<f64, N, N>,
    q: SMatrix<f64, N, N>,
    h: SMatrix<f64, M, N>,
    r: SMatrix<f64, M, M>,
    last_innovation: Option<Innovation<M>>,
    last_gain: Option<SMatrix<f64, N, M>>,
}

fn check_finite<const R: usize, const C: usize>(name: &'static str, m: &SMatrix<f64, R, C>) -> Result<()> {
    for v in m.iter() {
        finite(name, *v)?;
    }
    Ok(())
}

impl<const N: usize, const M: usize> LinearKalmanFilter<N, M> {
    /// A filter from its initial state `x0` and covariance `p0`, transition `F`, state noise
    /// `Q`, measurement matrix `H` and measurement noise `R`. Refuses non-finite entries.
    pub fn new(
        x0: SVector<f64, N>,
        p0: SMatrix<f64, N, N>,
        f: SMatrix<f64, N, N>,
        q: SMatrix<f64, N, N>,
        h: SMatrix<f64, M, N>,
        r: SMatrix<f64, M, M>,
    ) -> Result<Self> {
        check_finite("initial state", &x0)?;
        check_finite("initial covariance", &p0)?;
        check_finite("transition matrix F", &f)?;
        check_finite("state noise Q", &q)?;
        check_finite("measurement matrix H", &h)?;
        check_finite("measurement noise R", &r)?;
        Ok(Self { x: x0, p: p0, f, q, h, r, last_innovation: None, last_gain: None })
    }

    /// The current state estimate.
    pub fn state(&self) -> &SVector<f64, N> {
        &self.x
    }
    /// The current state covariance.
    pub fn covariance(&self) -> &SMatrix<f64, N, N> {
        &self.p
    }
    /// The innovation of the last [`update`](Self::update), if any.
    pub fn innovation(&self) -> Option<&Innovation<M>> {
        self.last_innovation.as_ref()
    }
    /// The gain of the last [`update`](Self::update), if any.
    pub fn gain(&self) -> Option<&SMatrix<f64, N, M>> {
        self.last_gain.as_ref()
    }
    /// The transition matrix `F`.
    pub fn transition(&self) -> &SMatrix<f64, N, N> {
        &self.f
    }
    /// Replaces the state (and keeps the covariance), e.g. to re-initialise on a new track.
    pub fn set_state(&mut self, x: SVector<f64, N>) {
        self.x = x;
    }
    /// Replaces the covariance.
    pub fn set_covariance(&mut self, p: SMatrix<f64, N, N>) {
        self.p = p;
    }
    /// Replaces the state noise `Q` (adaptive filters retune it on line).
    pub fn set_state_noise(&mut self, q: SMatrix<f64, N, N>) {
        self.q = q;
    }
    /// Replaces the measurement noise `R`.
    pub fn set_measurement_noise(&mut self, r: SMatrix<f64, M, M>) {
        self.r = r;
    }

    /// Prediction: `x⁻ = F x`, `P⁻ = F P Fᵀ + Q`.
    pub fn predict(&mut self) {
        self.x = self.f * self.x;
        self.p = symmetrize(self.f * self.p * self.f.transpose() + self.q);
    }

    /// Prediction with a known input: `x⁻ = F x + u`, `P⁻ = F P Fᵀ + Q`.
    pub fn predict_with_input(&mut self, u: &SVector<f64, N>) {
        self.x = self.f * self.x + u;
        self.p = symmetrize(self.f * self.p * self.f.transpose() + self.q);
    }

    /// Update with the measurement `z`; returns the innovation.
    pub fn update(&mut self, z: &SVector<f64, M>) -> Result<Innovation<M>> {
        let r = self.r;
        self.update_with_noise(z, &r)
    }

    /// Update with the measurement `z` whose noise covariance is `r` for this measurement
    /// only (a measurement that comes with its own uncertainty).
    pub fn update_with_noise(
        &mut self,
        z: &SVector<f64, M>,
        r: &SMatrix<f64, M, M>,
    ) -> Result<Innovation<M>> {
        let h = self.h;
        let (innovation, k) = self.joseph_update(z, &h, r)?;
        self.last_innovation = Some(innovation);
        self.last_gain = Some(k);
        Ok(innovation)
    }
}

impl<const N: usize, const M: usize> LinearKalmanFilter<N, M> {
    /// Update with a measurement `z = h x + r`, `r ~ N(0, r)`, of any size `K` and its own
    /// measurement matrix `h` for this update only (a measurement model that changes from
    /// one sample to the next, e.g. the two directions perpendicular to a bearing ray);
    /// Joseph's form as [`update_with_noise`](Self::update_with_noise). The stored
    /// innovation and gain (of size `M`) are left untouched.
    pub fn update_with_model<const K: usize>(
        &mut self,
        z: &SVector<f64, K>,
        h: &SMatrix<f64, K, N>,
        r: &SMatrix<f64, K, K>,
    ) -> Result<Innovation<K>> {
        check_finite("measurement matrix", h)?;
        Ok(self.joseph_update(z, h, r)?.0)
    }

    /// The update itself, for any measurement size: gain `K = P Hᵀ S⁻¹`, `x += K (z - H x)`,
    /// and Joseph's form `(I - K H) P (I - K H)ᵀ + K R Kᵀ`, symmetric PD by construction.
    fn joseph_update<const K: usize>(
        &mut self,
        z: &SVector<f64, K>,
        h: &SMatrix<f64, K, N>,
        r: &SMatrix<f64, K, K>,
    ) -> Result<(Innovation<K>, SMatrix<f64, N, K>)> {
        check_finite("measurement", z)?;
        check_finite("measurement noise", r)?;
        let residual = z - h * self.x;
        let ph_t = self.p * h.transpose();
        let s = symmetrize(h * ph_t + r);
        let s_inv = s.try_inverse().ok_or_else(|| Error::Singular {
            what: "innovation covariance",
            detail: "H P Hᵀ + R is not invertible".into(),
        })?;
        let k = ph_t * s_inv;
        self.x += k * residual;
        let i_kh = SMatrix::<f64, N, N>::identity() - k * h;
        self.p = symmetrize(i_kh * self.p * i_kh.transpose() + k * r * k.transpose());
        Ok((Innovation { residual, covariance: s }, k))
    }
}

impl<const N: usize> LinearKalmanFilter<N, N> {
    /// A random walk measured directly: `F = I`, `H = I`. With
    /// [`predict_with_input`](Self::predict_with_input) it is also the constant-velocity
    /// model with a known displacement per step (Firouzi & Najjaran 2010's position filter,
    /// `P⁻ = P + ΔP̂`).
    pub fn random_walk(
        x0: SVector<f64, N>,
        p0: SMatrix<f64, N, N>,
        q: SMatrix<f64, N, N>,
        r: SMatrix<f64, N, N>,
    ) -> Result<Self> {
        Self::new(x0, p0, SMatrix::identity(), q, SMatrix::identity(), r)
    }
}

fn symmetrize<const N: usize>(m: SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (m + m.transpose()) * 0.5
}

/// A filter of one scalar signal, one sample at a time: the estimators a servo loop puts on
/// each component of a measured velocity.
pub trait SignalFilter {
    /// Feeds one measurement and returns the filtered value.
    fn filter(&mut self, measurement: f64) -> Result<f64>;
    /// The one-step prediction of the signal for the next sample (after a call to
    /// [`filter`](Self::filter)).
    fn predicted(&self) -> f64;
    /// Forgets everything: the next measurement starts the filter again.
    fn reset(&mut self);
}

fn check_rho(rho: f64) -> Result<f64> {
    if (0.0..1.0).contains(&rho) {
        Ok(rho)
    } else {
        Err(Error::InvalidParameter { name: "rho", value: rho, allowed: "a correlation in [0, 1)" })
    }
}

fn check_variance(name: &'static str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(Error::InvalidParameter { name, value: v, allowed: "a finite variance >= 0" })
    }
}

/// The filter with its start-up state: ViSP's sequence (first sample initialises and only
/// predicts, later ones update then predict).
#[derive(Debug, Clone, PartialEq)]
struct Sequenced<const N: usize> {
    filter: LinearKalmanFilter<N, 1>,
    initial: LinearKalmanFilter<N, 1>,
    samples: u64,
    estimate: SVector<f64, N>,
    predicted: SVector<f64, N>,
}

impl<const N: usize> Sequenced<N> {
    fn new(filter: LinearKalmanFilter<N, 1>) -> Self {
        Self {
            initial: filter.clone(),
            filter,
            samples: 0,
            estimate: SVector::zeros(),
            predicted: SVector::zeros(),
        }
    }

    /// Update then predict; returns the filtered (not predicted) state.
    fn step(&mut self, z: f64) -> Result<SVector<f64, N>> {
        finite("measurement", z)?;
        self.filter.update(&SVector::from([z]))?;
        let est = self.filter.x;
        self.estimate = est;
        self.filter.predict();
        self.predicted = self.filter.x;
        self.samples += 1;
        Ok(est)
    }

    /// Sets the state and only predicts (the start-up samples).
    fn start(&mut self, x: SVector<f64, N>) -> SVector<f64, N> {
        self.filter.x = x;
        self.estimate = x;
        self.filter.predict();
        self.predicted = self.filter.x;
        self.samples += 1;
        x
    }

    fn reset(&mut self) {
        self.filter = self.initial.clone();
        self.samples = 0;
        self.estimate = SVector::zeros();
        self.predicted = SVector::zeros();
    }
}

/// Constant acceleration with coloured noise, measuring the signal itself (ViSP's
/// `stateConstAccWithColoredNoise_MeasureVel`), the filter of Crétual & Chaumette 1998 on `∂s/∂t`.
///
/// State `x = (v, ν, a)`: the signal, a coloured noise term (AR(1) with correlation `ρ`)
/// and the signal's rate of change:
///
/// ```text
/// F = [1 1 δt; 0 ρ 0; 0 0 1]   Q = diag(0, σQ1², σQ2²)   H = [1 0 0]   R = σR²
/// ```
///
/// The initial covariance is the one of SPEC section 6 (ViSP's). The first measurement
/// initialises `x = (z, 0, 0)` and only predicts; each later one updates then predicts. The
/// filtered `v` is the output.
///
/// ```
/// use vservo::estimation::{ColoredNoiseAccelerationFilter, SignalFilter};
/// let mut f = ColoredNoiseAccelerationFilter::new(0.9, 0.2, 1e-4, 1e-6, 1e-6).unwrap();
/// assert_eq!(f.filter(3.0).unwrap(), 3.0);
/// let second = f.filter(3.018837156).unwrap();
/// assert!((second - 3.015703128).abs() < 1e-9); // ViSP's own output
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ColoredNoiseAccelerationFilter {
    inner: Sequenced<3>,
}

impl ColoredNoiseAccelerationFilter {
    /// The filter for correlation `rho` in `[0, 1)`, sample period `dt` (s), measurement
    /// variance `sigma_r2`, coloured-noise variance `sigma_q1_2` and rate variance
    /// `sigma_q2_2` (variances, as ViSP's "sigma" parameters are).
    pub fn new(rho: f64, dt: f64, sigma_r2: f64, sigma_q1_2: f64, sigma_q2_2: f64) -> Result<Self> {
        let rho = check_rho(rho)?;
        let dt = crate::error::positive("dt", dt)?;
        let sr = check_variance("sigma_r2", sigma_r2)?;
        let sq1 = check_variance("sigma_q1_2", sigma_q1_2)?;
        let sq2 = check_variance("sigma_q2_2", sigma_q2_2)?;
        let f = SMatrix::<f64, 3, 3>::new(1.0, 1.0, dt, 0.0, rho, 0.0, 0.0, 0.0, 1.0);
        let q = SMatrix::<f64, 3, 3>::from_diagonal(&SVector::from([0.0, sq1, sq2]));
        let h = SMatrix::<f64, 1, 3>::new(1.0, 0.0, 0.0);
        let r = SMatrix::<f64, 1, 1>::new(sr);
        let one_m_rho2 = 1.0 - rho * rho;
        let p01 = 0.0;
        let p02 = sr / dt;
        let p11 = sq1 / one_m_rho2;
        let p12 = -rho * sq1 / (one_m_rho2 * dt);
        let p22 = (2.0 * sr + sq1 / one_m_rho2) / (dt * dt);
        let p0 = SMatrix::<f64, 3, 3>::new(sr, p01, p02, p01, p11, p12, p02, p12, p22);
        let kf = LinearKalmanFilter::new(SVector::zeros(), p0, f, q, h, r)?;
        Ok(Self { inner: Sequenced::new(kf) })
    }

    /// The filtered state `(v, ν, a)` after the last sample.
    pub fn state(&self) -> SVector<f64, 3> {
        self.inner.estimate
    }

    /// The predicted state `(v, ν, a)` for the next sample.
    pub fn predicted_state(&self) -> SVector<f64, 3> {
        self.inner.predicted
    }

    /// The underlying linear filter (its covariance and last innovation).
    pub fn kalman(&self) -> &LinearKalmanFilter<3, 1> {
        &self.inner.filter
    }
}

impl SignalFilter for ColoredNoiseAccelerationFilter {
    fn filter(&mut self, measurement: f64) -> Result<f64> {
        let x = if self.inner.samples == 0 {
            finite("measurement", measurement)?;
            self.inner.start(SVector::from([measurement, 0.0, 0.0]))
        } else {
            self.inner.step(measurement)?
        };
        Ok(x[0])
    }
    fn predicted(&self) -> f64 {
        self.inner.predicted[0]
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
}

/// Constant velocity with coloured noise, measuring the signal itself (ViSP's
/// `stateConstVelWithColoredNoise_MeasureVel`): state `(v, ν)`,
/// `F = [1 1; 0 ρ]`, `Q = diag(0, σQ²)`, `H = [1 0]`, `P0 = diag(σR², σQ²/(1-ρ²))`.
#[derive(Debug, Clone, PartialEq)]
pub struct ColoredNoiseVelocityFilter {
    inner: Sequenced<2>,
}

impl ColoredNoiseVelocityFilter {
    /// The filter for correlation `rho` in `[0, 1)`, measurement variance `sigma_r2` and
    /// coloured-noise variance `sigma_q2`.
    pub fn new(rho: f64, sigma_r2: f64, sigma_q2: f64) -> Result<Self> {
        let rho = check_rho(rho)?;
        let sr = check_variance("sigma_r2", sigma_r2)?;
        let sq = check_variance("sigma_q2", sigma_q2)?;
        let f = SMatrix::<f64, 2, 2>::new(1.0, 1.0, 0.0, rho);
        let q = SMatrix::<f64, 2, 2>::new(0.0, 0.0, 0.0, sq);
        let h = SMatrix::<f64, 1, 2>::new(1.0, 0.0);
        let r = SMatrix::<f64, 1, 1>::new(sr);
        let p0 = SMatrix::<f64, 2, 2>::new(sr, 0.0, 0.0, sq / (1.0 - rho * rho));
        let kf = LinearKalmanFilter::new(SVector::zeros(), p0, f, q, h, r)?;
        Ok(Self { inner: Sequenced::new(kf) })
    }

    /// The filtered state `(v, ν)` after the last sample.
    pub fn state(&self) -> SVector<f64, 2> {
        self.inner.estimate
    }

    /// The underlying linear filter.
    pub fn kalman(&self) -> &LinearKalmanFilter<2, 1> {
        &self.inner.filter
    }
}

impl SignalFilter for ColoredNoiseVelocityFilter {
    fn filter(&mut self, measurement: f64) -> Result<f64> {
        let x = if self.inner.samples == 0 {
            finite("measurement", measurement)?;
            self.inner.start(SVector::from([measurement, 0.0]))
        } else {
            self.inner.step(measurement)?
        };
        Ok(x[0])
    }
    fn predicted(&self) -> f64 {
        self.inner.predicted[0]
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
}

/// Constant velocity measuring position (ViSP's `stateConstVel_MeasurePos`): state
/// `(x, ẋ)`, `F = [1 δt; 0 1]`, `Q = σQ² [δt³/3 δt²/2; δt²/2 δt]`, `H = [1 0]`, and
/// `P0 = [σR², σR²/(2δt); σR²/(2δt), 2σQ² δt/3 + σR²/(2δt²)]`. The first sample sets
/// `x = (z0, 0)`, the second `x = (z1, (z1 - z0)/δt)`, both only predict; later samples
/// update then predict. [`SignalFilter::filter`] returns the filtered position; the velocity
/// is [`state`](Self::state)`[1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstantVelocityPositionFilter {
    inner: Sequenced<2>,
    dt: f64,
}

impl ConstantVelocityPositionFilter {
    /// The filter for sample period `dt` (s), measurement variance `sigma_r2` and state
    /// noise intensity `sigma_q2`.
    pub fn new(dt: f64, sigma_r2: f64, sigma_q2: f64) -> Result<Self> {
        let dt = crate::error::positive("dt", dt)?;
        let sr = check_variance("sigma_r2", sigma_r2)?;
        let sq = check_variance("sigma_q2", sigma_q2)?;
        let (dt2, dt3) = (dt * dt, dt * dt * dt);
        let f = SMatrix::<f64, 2, 2>::new(1.0, dt, 0.0, 1.0);
        let q = SMatrix::<f64, 2, 2>::new(sq * dt3 / 3.0, sq * dt2 / 2.0, sq * dt2 / 2.0, sq * dt);
        let h = SMatrix::<f64, 1, 2>::new(1.0, 0.0);
        let r = SMatrix::<f64, 1, 1>::new(sr);
        let c = sr / (2.0 * dt);
        let p0 = SMatrix::<f64, 2, 2>::new(sr, c, c, sq * 2.0 * dt / 3.0 + sr / (2.0 * dt2));
        let kf = LinearKalmanFilter::new(SVector::zeros(), p0, f, q, h, r)?;
        Ok(Self { inner: Sequenced::new(kf), dt })
    }

    /// The filtered state `(x, ẋ)` after the last sample.
    pub fn state(&self) -> SVector<f64, 2> {
        self.inner.estimate
    }

    /// The underlying linear filter.
    pub fn kalman(&self) -> &LinearKalmanFilter<2, 1> {
        &self.inner.filter
    }
}

impl SignalFilter for ConstantVelocityPositionFilter {
    fn filter(&mut self, measurement: f64) -> Result<f64> {
        finite("measurement", measurement)?;
        let x = match self.inner.samples {
            0 => self.inner.start(SVector::from([measurement, 0.0])),
            1 => {
                let previous = self.inner.estimate[0];
                // The covariance stays the initial one: the start-up samples only predict.
                self.inner.filter.p = self.inner.initial.p;
                self.inner.start(SVector::from([measurement, (measurement - previous) / self.dt]))
            }
            _ => self.inner.step(measurement)?,
        };
        Ok(x[0])
    }
    fn predicted(&self) -> f64 {
        self.inner.predicted[0]
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn scalar_random_walk_reaches_the_steady_state_gain() {
        let (q, r) = (0.01, 0.5);
        let mut kf = LinearKalmanFilter::<1, 1>::random_walk(
            SVector::from([0.0]),
            SMatrix::from([[10.0]]),
            SMatrix::from([[q]]),
            SMatrix::from([[r]]),
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..200 {
            kf.predict();
            kf.update(&SVector::from([rng.gen_range(-1.0..1.0)])).unwrap();
        }
        // Riccati fixed point of the prior variance: P = (q + sqrt(q² + 4 q r)) / 2.
        let p_prior = (q + (q * q + 4.0 * q * r).sqrt()) / 2.0;
        let gain = p_prior / (p_prior + r);
        assert!((kf.gain().unwrap()[(0, 0)] - gain).abs() < 1e-12, "{:?} vs {gain}", kf.gain());
    }

    #[test]
    fn colored_noise_acceleration_tracks_a_ramp_without_bias() {
        let dt = 0.04;
        let mut f = ColoredNoiseAccelerationFilter::new(0.5, dt, 1e-4, 1e-6, 1e-4).unwrap();
        let slope = 0.7;
        let mut out = 0.0;
        let mut truth = 0.0;
        for k in 0..2000 {
            truth = 1.0 + slope * dt * k as f64;
            out = f.filter(truth).unwrap();
        }
        assert!((out - truth).abs() < 1e-6, "bias {}", out - truth);
        assert!((f.state()[2] - slope).abs() < 1e-6, "rate {}", f.state()[2]);
        // The prediction is one sample ahead.
        assert!((f.predicted() - (truth + slope * dt)).abs() < 1e-6);
    }

    fn is_symmetric_positive_definite<const N: usize>(p: &SMatrix<f64, N, N>) -> bool {
        (p - p.transpose()).abs().max() <= 1e-12 * p.abs().max() && p.cholesky().is_some()
    }

    #[test]
    fn covariances_stay_symmetric_positive_definite_over_a_long_run() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut acc = ColoredNoiseAccelerationFilter::new(0.9, 0.04, 1e-4, 1e-6, 1e-6).unwrap();
        let mut vel = ConstantVelocityPositionFilter::new(0.04, 1e-6, 1e-6).unwrap();
        let mut col = ColoredNoiseVelocityFilter::new(0.9, 1e-4, 1e-6).unwrap();
        for k in 0..100_000 {
            let z = (k as f64 * 0.01).sin() + rng.gen_range(-0.01..0.01);
            acc.filter(z).unwrap();
            vel.filter(z).unwrap();
            col.filter(z).unwrap();
            if k % 1000 == 999 {
                assert!(is_symmetric_positive_definite(acc.kalman().covariance()), "acc at {k}");
                assert!(is_symmetric_positive_definite(vel.kalman().covariance()), "vel at {k}");
                assert!(is_symmetric_positive_definite(col.kalman().covariance()), "col at {k}");
            }
        }
    }

    #[test]
    fn refuses_bad_parameters_and_measurements() {
        assert!(ColoredNoiseAccelerationFilter::new(1.0, 0.04, 1e-4, 1e-6, 1e-6).is_err());
        assert!(ColoredNoiseAccelerationFilter::new(0.5, 0.0, 1e-4, 1e-6, 1e-6).is_err());
        assert!(ColoredNoiseVelocityFilter::new(0.5, -1.0, 1e-6).is_err());
        let mut f = ConstantVelocityPositionFilter::new(0.04, 1e-6, 1e-6).unwrap();
        assert!(f.filter(f64::NAN).is_err());
    }

    #[test]
    fn reset_starts_again() {
        let mut f = ColoredNoiseAccelerationFilter::new(0.9, 0.2, 1e-4, 1e-6, 1e-6).unwrap();
        let a: Vec<f64> = (0..5).map(|k| f.filter(k as f64).unwrap()).collect();
        f.reset();
        let b: Vec<f64> = (0..5).map(|k| f.filter(k as f64).unwrap()).collect();
        assert_eq!(a, b);
    }
}
