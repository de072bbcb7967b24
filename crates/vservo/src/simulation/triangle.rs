//! The `triangle` scenario of Firouzi & Najjaran (2010), Sec. V (SPEC section 4): a
//! pan-tilt head tracks an object that goes round a triangle in 600 samples.

use nalgebra::{Point3, Vector2, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::camera::{project, NormalizedPoint};
use crate::control::PanTiltTracking;
use crate::error::{finite, non_negative, positive, Error, Result};
use crate::estimation::depth_motion::{DepthMotionConfig, DepthMotionEstimator, DepthQuality};
use crate::robot::{PanTiltHead, Robot};
use crate::simulation::pacing::{SampleClock, SimulatedClock};

/// What the controller knows (the paper's Table 1, plus the oracle).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Condition {
    /// No estimation: the constant depth guess `ẑ` and `dp̂/dt = 0`.
    None,
    /// Estimated depth, `dp̂/dt = 0`.
    Distance,
    /// Estimated depth and estimated image motion.
    DistanceMotion,
    /// The true depth and the true image motion of the next step: the lower bound.
    Oracle,
}

/// The four conditions, in the table's order.
pub const CONDITIONS: [Condition; 4] =
    [Condition::None, Condition::Distance, Condition::DistanceMotion, Condition::Oracle];

impl Condition {
    /// The name used in files (`none`, `distance`, `distance_motion`, `oracle`).
    pub fn name(self) -> &'static str {
        match self {
            Condition::None => "none",
            Condition::Distance => "distance",
            Condition::DistanceMotion => "distance_motion",
            Condition::Oracle => "oracle",
        }
    }
    /// The paper's Table 1 value (MSE), if it has one.
    pub fn paper_mse(self) -> Option<f64> {
        match self {
            Condition::None => Some(0.0877),
            Condition::Distance => Some(0.0508),
            Condition::DistanceMotion => Some(0.0298),
            Condition::Oracle => None,
        }
    }
    fn uses_estimated_depth(self) -> bool {
        matches!(self, Condition::Distance | Condition::DistanceMotion)
    }
}

/// Active depth perception: when the depth is poorly known and the object is tracked (within
/// twice the offset of the centre), move the set point off the image centre so that the
/// bearing rays stop passing through the tilt-axis point and the distance becomes observable
/// again.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveDepth {
    /// Offset of the set point from the centre (normalized units), along `x`.
    pub offset: f64,
    /// The offset is applied while the relative depth standard deviation `σ_Z / Z` exceeds
    /// this.
    pub trigger_relative_sigma: f64,
    /// `Some(n)`: dither, the offset's sign flips every `n` samples (the object's mean
    /// position stays at the centre); `None`: hold the object off centre.
    pub dither_period: Option<usize>,
}

/// The scenario's parameters (units: the paper's length unit, samples, radians).
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleConfig {
    /// Height of the tilt axis, `L1`.
    pub l1: f64,
    /// Optical centre in front of the tilt axis, `L2`.
    pub l2: f64,
    /// Corners of the path, visited in order and back to the first.
    pub corners: [Point3<f64>; 3],
    /// Samples per side.
    pub samples_per_side: usize,
    /// Samples of the run (the paper: 600).
    pub samples: usize,
    /// Half-width of the uniform white noise on each velocity component (length/sample).
    pub velocity_noise: f64,
    /// Control gain `λ` per sample.
    pub gain: f64,
    /// Depth used when it is not estimated (and before the first estimate), `ẑ`.
    pub depth_guess: f64,
    /// Initial joints `q0` (rad).
    pub initial_joints: Vector2<f64>,
    /// Joint-rate limit (rad/sample), both joints.
    pub rate_limit: f64,
    /// Standard deviation of the image measurement noise (normalized units); 0 for none.
    pub image_noise: f64,
    /// Half-width of the field of view in normalized units (`|x|, |y| <= fov`); an object
    /// outside it is lost.
    pub field_of_view: f64,
    /// The estimator's parameters (`image_sigma` and `motion_jitter_sigma` are set from
    /// `image_noise` and `velocity_noise` by [`estimator_config`](Self::estimator_config)).
    pub estimator: DepthMotionConfig,
    /// Active depth perception, if any (conditions with estimated depth only).
    pub active_depth: Option<ActiveDepth>,
}

impl TriangleConfig {
    /// The paper's scenario (SPEC section 4), no image noise, and the estimator chosen from
    /// the scenario's physics (see the comments).
    pub fn paper() -> Self {
        let corners =
            [Point3::new(5.0, -15.0, 4.0), Point3::new(7.0, 16.0, 3.0), Point3::new(6.0, 2.0, 22.0)];
        let velocity_noise = 0.001;
        Self {
            l1: 10.0,
            l2: 2.0,
            corners,
            samples_per_side: 200,
            samples: 600,
            velocity_noise,
            gain: 0.15,
            depth_guess: 1.0,
            initial_joints: Vector2::new(-2.25008, -1.14127),
            // Well above the ~0.2 rad/sample the paper's Fig. 8 shows: a guard, not a limit
            // that shapes the response.
            rate_limit: 1.0,
            image_noise: 0.0,
            // The start, p ≈ (-1.90, -0.75), is seen: a very wide lens (±68°).
            field_of_view: 2.5,
            estimator: DepthMotionConfig {
                // 20 frames: 10% of a side, so a corner biases the window for at most 20
                // samples, while the baseline (the optical centre turns ~0.01 rad/sample
                // on a radius L2) grows 7x over the 3-frame minimum.
                window: 20,
                image_sigma: 0.0,
                motion_jitter_sigma: velocity_noise / 3f64.sqrt(),
                // Between corners the mean velocity is constant: the random walk of ΔP only
                // lets it drift by a tenth of the speed (0.15) over a side (200 samples),
                // 0.1 · 0.15 / √200 ≈ 1e-3 length/sample². The corners are left to the
                // manoeuvre detection (`motion_jump_sigma`).
                motion_change_sigma: 1e-3,
                // The scene: nothing closer than the head's own size, nothing beyond 100.
                depth_min: 0.5,
                depth_max: 100.0,
                prior_depth: 1.0,
                // A distance known to ±50% says little the filter does not already hold.
                max_relative_range_sigma: 0.5,
                // Objects here move < 0.2/sample; a direction measured worse than 1/sample
                // says nothing.
                max_motion_sigma: 1.0,
                // The root mean square, per component, of the velocity changes at the three
                // corners (|Δv| = 0.247, 0.186, 0.255/sample): √(Σ|Δv|² / 9) = 0.1335. Not the
                // largest component (0.22): a calibrated prior needs the spread, and 0.1
                // put corner 1's jump, 0.23 along the ray, at 2.3σ of the depth carried
                // across it (100 noisy seeds: 2σ coverage 0.90-0.91 instead of 0.94-0.95).
                motion_jump_sigma: 0.1335,
                image_motion: crate::estimation::ImageMotionMode::Fused,
                overlap_inflation: true,
                structure: crate::estimation::depth_motion::EstimatorStructure::BearingFilter,
                // Measured, not assumed: the consider update along the direction the
                // window's geometry cannot see raises the 2σ coverage with image noise
                // 0.002 (100 seeds) from 0.21-0.29 to 0.45-0.56, MSEs unchanged, but the
                // depth error after the corners grows (median 0.31 -> 0.57) and without
                // noise seed 3's `none` falls to 0.86 coverage: not on by default yet.
                hold_unobservable_depth: false,
                // Measured when it came in (100 seeds, image noise 0.002, with the parallax
                // bound then on σ): the 2σ coverage after sample 100 in `none` went from 0.82
                // to 0.99 (0.94-1.00 to 0.99-1.00 in the others) and the median relative depth
                // error from 0.30-0.38 to 0.045-0.057, MSEs within 0.5%; the cost was ~3.3x
                // the instructions of a whole run. The reported σ is now the batch's own.
                relinearize_run: true,
            },
            active_depth: None,
        }
    }

    /// Checks every parameter.
    pub fn validate(&self) -> Result<()> {
        positive("L1", self.l1)?;
        positive("L2", self.l2)?;
        for c in &self.corners {
            for v in c.iter() {
                finite("corner", *v)?;
            }
        }
        if self.samples_per_side == 0 || self.samples == 0 {
            return Err(Error::InvalidParameter {
                name: "samples",
                value: 0.0,
                allowed: "at least one sample (and one a side)",
            });
        }
        non_negative("velocity noise", self.velocity_noise)?;
        if !(self.gain > 0.0 && self.gain < 2.0) {
            return Err(Error::InvalidParameter { name: "gain", value: self.gain, allowed: "0 < λ < 2" });
        }
        positive("depth guess", self.depth_guess)?;
        finite("q0 pan", self.initial_joints[0])?;
        finite("q0 tilt", self.initial_joints[1])?;
        positive("rate limit", self.rate_limit)?;
        non_negative("image noise", self.image_noise)?;
        positive("field of view", self.field_of_view)?;
        if let Some(a) = &self.active_depth {
            finite("active depth offset", a.offset)?;
            if a.offset.abs() >= self.field_of_view {
                return Err(Error::InvalidParameter {
                    name: "active depth offset",
                    value: a.offset,
                    allowed: "inside the field of view",
                });
            }
            positive("active depth trigger", a.trigger_relative_sigma)?;
            if a.dither_period == Some(0) {
                return Err(Error::InvalidParameter {
                    name: "dither period",
                    value: 0.0,
                    allowed: "at least 1 sample",
                });
            }
        }
        self.estimator_config().validate()
    }

    /// The estimator's configuration, with the sensor and object noise it is told about
    /// taken from the scenario: image sigma = the image noise, velocity jitter = the
    /// standard deviation of the uniform velocity noise (half-width / √3).
    pub fn estimator_config(&self) -> DepthMotionConfig {
        DepthMotionConfig {
            image_sigma: self.image_noise,
            motion_jitter_sigma: self.velocity_noise / 3f64.sqrt(),
            ..self.estimator
        }
    }

    /// The object's positions `P_k` (k = 0..samples) and motions `ΔP_k = P_k+1 - P_k`
    /// (k = 0..samples-1) for `seed`: per side constant velocity plus uniform white noise.
    pub fn object_path(&self, seed: u64) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut p = self.corners[0];
        let mut positions = Vec::with_capacity(self.samples + 1);
        let mut motions = Vec::with_capacity(self.samples);
        positions.push(p);
        for k in 0..self.samples {
            let side = (k / self.samples_per_side) % 3;
            let nominal = (self.corners[(side + 1) % 3] - self.corners[side]) / self.samples_per_side as f64;
            let h = self.velocity_noise;
            let noise = if h > 0.0 {
                Vector3::new(rng.gen_range(-h..=h), rng.gen_range(-h..=h), rng.gen_range(-h..=h))
            } else {
                Vector3::zeros()
            };
            let d = nominal + noise;
            motions.push(d);
            p += d;
            positions.push(p);
        }
        (positions, motions)
    }
}

/// Why a run was lost.
#[derive(Debug, Clone, PartialEq)]
pub enum LostReason {
    /// The object left the field of view (its true image point).
    OutOfView {
        /// Where it was.
        point: NormalizedPoint,
    },
    /// The object got behind the camera.
    BehindCamera {
        /// Its depth.
        depth: f64,
    },
    /// The controller refused (singular head, invalid estimate).
    Controller(String),
}

impl std::fmt::Display for LostReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LostReason::OutOfView { point } => write!(f, "left the view at ({:.3}, {:.3})", point.x, point.y),
            LostReason::BehindCamera { depth } => write!(f, "behind the camera (Z = {depth:.3})"),
            LostReason::Controller(e) => write!(f, "controller: {e}"),
        }
    }
}

/// One sample of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Sample index (time, in samples).
    pub k: usize,
    /// Joints `q` at the sample (rad).
    pub joints: Vector2<f64>,
    /// Joint rates applied after the sample (rad/sample).
    pub joint_rates: Vector2<f64>,
    /// Camera twist `(v, ω)` in the camera frame (per sample).
    pub camera_twist: Vector6<f64>,
    /// The true image point.
    pub point: NormalizedPoint,
    /// The measured image point (with image noise).
    pub measured: NormalizedPoint,
    /// The set point used.
    pub desired: NormalizedPoint,
    /// True depth `Z`.
    pub depth_true: f64,
    /// Estimated depth (the estimator's, also in the conditions that do not use it).
    pub depth_estimate: f64,
    /// Its standard deviation.
    pub depth_sigma: f64,
    /// Its quality.
    pub depth_quality: DepthQuality,
    /// The depth the controller used.
    pub depth_used: f64,
    /// True object motion of the last step, `P_k - P_k-1` (base frame, per sample).
    pub motion_true: Vector3<f64>,
    /// Estimated object motion (zero before the filters start).
    pub motion_estimate: Vector3<f64>,
    /// True image motion of the next step caused by the object's motion alone.
    pub image_motion_true: Vector2<f64>,
    /// The image motion the controller used.
    pub image_motion_used: Vector2<f64>,
    /// The object's true position (base frame).
    pub object: Point3<f64>,
}

/// One run of one condition.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// The condition.
    pub condition: Condition,
    /// The seed.
    pub seed: u64,
    /// Every sample, up to the loss if lost.
    pub samples: Vec<Sample>,
    /// Where and why the run was lost, if it was.
    pub lost: Option<(usize, LostReason)>,
}

impl RunRecord {
    /// The figure of merit: mean over the samples of `|e|²`, `e` the true image point minus
    /// the image centre (the paper's measure; with active depth the set point moves but the
    /// goal stays the centre). `NaN` for a lost run.
    pub fn mse(&self) -> f64 {
        if self.lost.is_some() || self.samples.is_empty() {
            return f64::NAN;
        }
        self.samples.iter().map(|s| s.point.x.powi(2) + s.point.y.powi(2)).sum::<f64>()
            / self.samples.len() as f64
    }

    /// Relative depth errors `|Ẑ - Z| / Z` from sample `from` on.
    pub fn depth_relative_errors(&self, from: usize) -> Vec<f64> {
        self.samples
            .iter()
            .skip(from)
            .map(|s| (s.depth_estimate - s.depth_true).abs() / s.depth_true)
            .collect()
    }

    /// Share of the samples from `from` on whose true depth lies within two reported
    /// standard deviations of the estimate.
    pub fn depth_within_two_sigma(&self, from: usize) -> f64 {
        DepthCalibration::of(self.samples.iter().skip(from)).within[1]
    }
}

/// How well the reported depth σ matches the actual errors: with `z = (Ẑ - Z) / σ`, a
/// calibrated Gaussian estimate has the truth within 1σ, 2σ, 3σ in 68.3 / 95.4 / 99.7 % of
/// the samples and an RMS of `z` of 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthCalibration {
    /// Share of the samples with `|z| <= 1`, `<= 2`, `<= 3`.
    pub within: [f64; 3],
    /// `sqrt(mean z²)`.
    pub z_rms: f64,
    /// Median of `σ / Z` (the truth's `Z`): how much the estimate claims to know.
    pub sigma_over_depth_median: f64,
}

/// The Gaussian's coverage at 1σ, 2σ, 3σ.
pub const GAUSSIAN_COVERAGE: [f64; 3] = [0.6827, 0.9545, 0.9973];

impl DepthCalibration {
    /// The figures over `samples` (all `NaN` for none).
    pub fn of<'a>(samples: impl Iterator<Item = &'a Sample>) -> Self {
        let (mut inside, mut z2, mut n) = ([0usize; 3], 0.0, 0usize);
        let mut relative = Vec::new();
        for s in samples {
            n += 1;
            let error = (s.depth_estimate - s.depth_true).abs();
            for (k, count) in inside.iter_mut().enumerate() {
                *count += usize::from(error <= (k + 1) as f64 * s.depth_sigma);
            }
            // A zero σ with an error is an infinite z: it must show, not vanish.
            z2 += if error == 0.0 { 0.0 } else { (error / s.depth_sigma).powi(2) };
            relative.push(s.depth_sigma / s.depth_true);
        }
        if n == 0 {
            return Self { within: [f64::NAN; 3], z_rms: f64::NAN, sigma_over_depth_median: f64::NAN };
        }
        Self {
            within: inside.map(|c| c as f64 / n as f64),
            z_rms: (z2 / n as f64).sqrt(),
            sigma_over_depth_median: median(&relative),
        }
    }
}

/// Median of a sample (`NaN` for none or a NaN).
pub fn median(values: &[f64]) -> f64 {
    if values.is_empty() || values.iter().any(|v| v.is_nan()) {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The timing of one step of a run on a head (see [`TriangleConfig::run_with_head`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepTiming {
    /// When the sample started, seconds from the run's start (the clock's).
    pub started: f64,
    /// Seconds from the sample's start until the head had taken the command (reading the
    /// joints, the estimator and the law, the command's exchange): the time the previous
    /// command still drives the head.
    pub latency: f64,
    /// The joint rates the law commanded (rad/sample), before the head quantized them; the
    /// rates applied are the sample's [`Sample::joint_rates`].
    pub commanded: Vector2<f64>,
}

/// A run on a head: the record and the timing of each of its steps.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadRun {
    /// The run, as [`TriangleConfig::run`] gives it.
    pub record: RunRecord,
    /// One entry a sample of the record.
    pub steps: Vec<StepTiming>,
}

impl TriangleConfig {
    /// Runs `condition` for `seed`: the object path comes from `seed`, the image noise from
    /// an independent stream of the same seed, so the four conditions of one seed see the
    /// same object. The estimator runs in every condition (as an observer in `none` and
    /// `oracle`). A lost object ends the run and is reported in [`RunRecord::lost`]; only an
    /// invalid configuration is an error. This is [`run_with_head`](Self::run_with_head) on
    /// the ideal head: a simulated [`PanTiltHead`] at `initial_joints`, in simulated time.
    pub fn run(&self, condition: Condition, seed: u64) -> Result<RunRecord> {
        self.validate()?;
        let mut head = PanTiltHead::new(self.l1, self.l2)?;
        head.set_joint_positions(self.initial_joints)?;
        Ok(self.run_with_head(condition, seed, &mut head, &mut SimulatedClock::default())?.record)
    }

    /// Runs `condition` for `seed` on `head`: the simulated world supplies the object, the
    /// head its joints. At each sample the loop waits for the clock, reads the joints
    /// ([`Robot::sense`]: a real camera's position reply), projects the object through the
    /// camera there, and sends the law's rates converted to the head's unit (rad/s = rad/sample
    /// / [`SampleClock::sample_period`]). The caller puts the head at (or near)
    /// `initial_joints` first; the run starts from wherever the head says it is. The
    /// kinematics of the law are the scenario's `L1`, `L2`.
    ///
    /// Errors: an invalid configuration, or a device failure ([`Error::Device`]) of the head,
    /// after which a stop has been attempted by the head. At the end (or a loss) the head is
    /// sent zero rates.
    pub fn run_with_head<H: Robot<2>>(
        &self,
        condition: Condition,
        seed: u64,
        head: &mut H,
        clock: &mut dyn SampleClock,
    ) -> Result<HeadRun> {
        self.validate()?;
        let period = clock.sample_period();
        positive("sample period", period)?;
        let (positions, motions) = self.object_path(seed);
        let mut image_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
        let image_noise = Normal::new(0.0, self.image_noise.max(f64::MIN_POSITIVE))
            .map_err(|e| Error::Estimation(format!("image noise: {e}")))?;
        let kinematics = PanTiltHead::new(self.l1, self.l2)?;
        let limits = Vector2::repeat(self.rate_limit);
        let mut law = PanTiltTracking::new(self.gain)?.with_rate_limits(limits)?;
        let mut estimator = DepthMotionEstimator::new(self.estimator_config())?;
        let mut samples = Vec::with_capacity(self.samples);
        let mut steps = Vec::with_capacity(self.samples);
        let mut lost = None;
        for k in 0..self.samples {
            let object = positions[k];
            let started = clock.wait_for_sample(k);
            let q = head.sense()?;
            let b_m_c = head.camera_pose();
            let c_m_b = b_m_c.inverse();
            let (point, depth_true) = match project(&c_m_b, &object) {
                Ok(r) => r,
                Err(_) => {
                    let depth = (c_m_b * object).z;
                    lost = Some((k, LostReason::BehindCamera { depth }));
                    break;
                }
            };
            if point.x.abs() > self.field_of_view || point.y.abs() > self.field_of_view {
                lost = Some((k, LostReason::OutOfView { point }));
                break;
            }
            let measured = if self.image_noise > 0.0 {
                NormalizedPoint::new(
                    point.x + image_noise.sample(&mut image_rng),
                    point.y + image_noise.sample(&mut image_rng),
                )
            } else {
                point
            };
            let estimate = match estimator.update(&b_m_c, measured) {
                Ok(e) => e,
                Err(e) => {
                    lost = Some((k, LostReason::Controller(format!("estimator: {e}"))));
                    break;
                }
            };
            // The oracle's image motion: where the object's own next step moves its image
            // with the camera still.
            let image_motion_true = match project(&c_m_b, &(object + motions[k])) {
                Ok((next, _)) => Vector2::new(next.x - point.x, next.y - point.y),
                Err(_) => Vector2::zeros(),
            };
            let (depth_used, image_motion_used) = match condition {
                Condition::None => (self.depth_guess, Vector2::zeros()),
                Condition::Distance => (estimate.depth, Vector2::zeros()),
                Condition::DistanceMotion => (estimate.depth, estimate.image_motion),
                Condition::Oracle => (depth_true, image_motion_true),
            };
            let desired = match (&self.active_depth, condition.uses_estimated_depth()) {
                // Only once tracking is good (the object within twice the offset of the
                // centre): the depth fades because tracking is good, and an offset during
                // the initial transient would only change how hard the head is driven.
                (Some(a), true)
                    if estimate.depth_sigma > a.trigger_relative_sigma * estimate.depth
                        && measured.x.hypot(measured.y) < 2.0 * a.offset.abs() =>
                {
                    let sign = match a.dither_period {
                        Some(n) if (k / n) % 2 == 1 => -1.0,
                        _ => 1.0,
                    };
                    NormalizedPoint::new(sign * a.offset, 0.0)
                }
                _ => NormalizedPoint::new(0.0, 0.0),
            };
            law.set_desired(desired)?;
            let command = match law.command(&kinematics, &q, measured, depth_used, image_motion_used) {
                Ok(c) => c,
                Err(e) => {
                    lost = Some((k, LostReason::Controller(e.to_string())));
                    break;
                }
            };
            let jacobian = head.camera_jacobian();
            let report = match head.step(&(command.joint_rates / period), period) {
                Ok(r) => r,
                Err(e @ Error::Device { .. }) => return Err(e),
                Err(e) => {
                    lost = Some((k, LostReason::Controller(e.to_string())));
                    break;
                }
            };
            steps.push(StepTiming {
                started,
                latency: clock.now() - started,
                commanded: command.joint_rates,
            });
            let applied = report.applied * period;
            let camera_twist = jacobian * applied;
            samples.push(Sample {
                k,
                joints: q,
                joint_rates: applied,
                camera_twist,
                point,
                measured,
                desired,
                depth_true,
                depth_estimate: estimate.depth,
                depth_sigma: estimate.depth_sigma,
                depth_quality: estimate.depth_quality,
                depth_used,
                motion_true: if k == 0 { motions[0] } else { motions[k - 1] },
                motion_estimate: estimate.motion.unwrap_or_else(Vector3::zeros),
                image_motion_true,
                image_motion_used,
                object,
            });
        }
        // Fail safe: the head does not go on turning at the last rate after the run.
        head.step(&Vector2::zeros(), 0.0)?;
        Ok(HeadRun { record: RunRecord { condition, seed, samples, lost }, steps })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn initial_joints_put_the_object_where_the_paper_shows_it() {
        let c = TriangleConfig::paper();
        let mut head = PanTiltHead::new(c.l1, c.l2).unwrap();
        head.set_joint_positions(c.initial_joints).unwrap();
        let (p, z) = project(&head.camera_pose().inverse(), &c.corners[0]).unwrap();
        assert!((p.x + 1.90).abs() < 0.01 && (p.y + 0.75).abs() < 0.01, "{p:?}");
        assert!(z > 0.0);
    }

    #[test]
    fn the_path_closes_and_is_seeded() {
        let c = TriangleConfig::paper();
        let (p, m) = c.object_path(3);
        assert_eq!(p.len(), 601);
        assert_eq!(m.len(), 600);
        // Back at the start up to the accumulated noise: 600 uniform(±0.001) steps, σ ≈ 0.014.
        assert!((p[600] - c.corners[0]).norm() < 0.1);
        assert!((p[200] - c.corners[1]).norm() < 0.1);
        assert_eq!(c.object_path(3).0, p);
        assert_ne!(c.object_path(4).0, p);
    }

    #[test]
    fn invalid_configurations_are_refused() {
        let mut c = TriangleConfig::paper();
        c.gain = 2.5;
        assert!(c.validate().is_err());
        let mut c = TriangleConfig::paper();
        c.estimator.window = 2;
        assert!(c.run(Condition::None, 1).is_err());
        let mut c = TriangleConfig::paper();
        c.image_noise = f64::NAN;
        assert!(c.validate().is_err());
    }

    /// For an ideal head the sample period is only a change of unit: the same run at 0.05 s a
    /// sample (rates sent as rad/s) gives the same joints, rates and MSE up to rounding, and
    /// every step has zero latency in simulated time. In `none`, where the estimator only
    /// observes; with the estimate in the loop the estimator amplifies the rounding of
    /// `r / T · T` (distance_motion, seed 2: joints up to 3e-4 rad apart, the MSE 4e-7
    /// relative, measured), which says nothing about the unit.
    #[test]
    fn the_sample_period_is_a_change_of_unit_on_the_ideal_head() {
        let mut c = TriangleConfig::paper();
        c.samples = 200;
        let reference = c.run(Condition::None, 2).unwrap();
        let mut head = PanTiltHead::new(c.l1, c.l2).unwrap();
        head.set_joint_positions(c.initial_joints).unwrap();
        let mut clock = SimulatedClock::with_period(0.05).unwrap();
        let run = c.run_with_head(Condition::None, 2, &mut head, &mut clock).unwrap();
        assert_eq!(run.record.samples.len(), 200);
        assert_eq!(run.steps.len(), 200);
        let (mut dq, mut dr) = (0f64, 0f64);
        for (a, b) in reference.samples.iter().zip(&run.record.samples) {
            dq = dq.max((a.joints - b.joints).amax());
            dr = dr.max((a.joint_rates - b.joint_rates).amax());
        }
        assert!(dq < 1e-9 && dr < 1e-9, "{dq:e} {dr:e}");
        assert!((run.record.mse() / reference.mse() - 1.0).abs() < 1e-9);
        for (k, s) in run.steps.iter().enumerate() {
            assert_eq!((s.started, s.latency), (k as f64 * 0.05, 0.0));
            // The ideal head applies what it is asked (the law's limit, 1 rad/sample, holds).
            assert!((s.commanded - run.record.samples[k].joint_rates).amax() < 1e-12);
        }
    }

    /// The calibration figures on samples whose `z` is known: 0.5, -1.5, 2.5, -3.5.
    #[test]
    fn calibration_counts_the_samples_within_k_sigma() {
        let sample = |z: f64, sigma: f64| Sample {
            k: 0,
            joints: Vector2::zeros(),
            joint_rates: Vector2::zeros(),
            camera_twist: Vector6::zeros(),
            point: NormalizedPoint::new(0.0, 0.0),
            measured: NormalizedPoint::new(0.0, 0.0),
            desired: NormalizedPoint::new(0.0, 0.0),
            depth_true: 10.0,
            depth_estimate: 10.0 + z * sigma,
            depth_sigma: sigma,
            depth_quality: DepthQuality::Measured,
            depth_used: 10.0,
            motion_true: Vector3::zeros(),
            motion_estimate: Vector3::zeros(),
            image_motion_true: Vector2::zeros(),
            image_motion_used: Vector2::zeros(),
            object: Point3::origin(),
        };
        let samples = [sample(0.5, 1.0), sample(-1.5, 2.0), sample(2.5, 0.5), sample(-3.5, 4.0)];
        let c = DepthCalibration::of(samples.iter());
        assert_eq!(c.within, [0.25, 0.5, 0.75]);
        assert!((c.z_rms - (21.0f64 / 4.0).sqrt()).abs() < 1e-12, "{}", c.z_rms);
        // σ/Z: 0.05, 0.1, 0.2, 0.4.
        assert!((c.sigma_over_depth_median - 0.15).abs() < 1e-12);
        assert!(DepthCalibration::of(std::iter::empty()).z_rms.is_nan());
        // A zero σ with an error cannot pass for calibrated.
        assert!(DepthCalibration::of([sample(1.0, 1.0), sample(0.0, 0.0)].iter()).z_rms.is_finite());
        let mut wrong = sample(0.0, 0.0);
        wrong.depth_estimate = 11.0;
        assert!(DepthCalibration::of([wrong].iter()).z_rms.is_infinite());
    }

    /// A lost object is a reported outcome, not a panic or an error.
    #[test]
    fn a_lost_object_is_reported() {
        let mut c = TriangleConfig::paper();
        c.field_of_view = 1.0; // the start (x ≈ -1.9) is already outside
        let r = c.run(Condition::Oracle, 1).unwrap();
        assert!(matches!(r.lost, Some((0, LostReason::OutOfView { .. }))), "{:?}", r.lost);
        assert!(r.mse().is_nan());
    }

    fn batch(noise: f64, seeds: std::ops::Range<u64>) -> Vec<[RunRecord; 4]> {
        let mut c = TriangleConfig::paper();
        c.image_noise = noise;
        seeds.map(|s| CONDITIONS.map(|cond| c.run(cond, s).unwrap())).collect()
    }

    /// The paper's Table 1 shape, no image noise (seed 1).
    #[test]
    fn table_one_shape_without_image_noise() {
        let runs = &batch(0.0, 1..2)[0];
        let mse: Vec<f64> = runs.iter().map(|r| r.mse()).collect();
        assert!(runs.iter().all(|r| r.lost.is_none()));
        assert!(mse[0] > mse[1] && mse[1] > mse[2] && mse[2] >= mse[3], "{mse:?}");
        for (m, paper) in mse.iter().zip([0.0877, 0.0508, 0.0298]) {
            assert!((m / paper - 1.0).abs() <= 0.35, "{m} vs the paper's {paper}");
        }
        assert!(mse[2] <= 1.15 * mse[3], "distance_motion {} vs oracle {}", mse[2], mse[3]);
    }

    /// The depth's calibration over 100 seeds, pooled after sample 100, in every condition:
    /// the truth within 1σ in 60-80% of the samples and within 2σ in 93-98.5% (a Gaussian:
    /// 68.3% and 95.4%), the RMS of `z = (Ẑ - Z)/σ` in 0.7-1.4; nothing lost; the median MSE
    /// within 2% of the one measured before the onset hypotheses and the bearing information
    /// (`mse_before`, same seeds). Returns each condition's median σ/Z.
    fn assert_calibrated(runs: &[[RunRecord; 4]], mse_before: [f64; 4]) -> [f64; 4] {
        for r in runs.iter().flatten() {
            assert!(r.lost.is_none(), "{} seed {} lost: {:?}", r.condition.name(), r.seed, r.lost);
        }
        let mut sigma_over_depth = [0.0; 4];
        for i in 0..4 {
            let name = runs[0][i].condition.name();
            let cal = DepthCalibration::of(runs.iter().flat_map(|r| r[i].samples.iter().skip(100)));
            let [one, two, _] = cal.within;
            assert!((0.60..=0.80).contains(&one), "{name}: within 1σ {one}");
            assert!((0.93..=0.985).contains(&two), "{name}: within 2σ {two}");
            assert!((0.7..=1.4).contains(&cal.z_rms), "{name}: z RMS {}", cal.z_rms);
            let mse = median(&runs.iter().map(|r| r[i].mse()).collect::<Vec<_>>());
            assert!(mse <= 1.02 * mse_before[i], "{name}: median MSE {mse} against {}", mse_before[i]);
            sigma_over_depth[i] = cal.sigma_over_depth_median;
        }
        sigma_over_depth
    }

    /// 100 seeds with image noise 0.002: calibrated (see `assert_calibrated`; measured 1σ
    /// 0.688 / 0.692 / 0.699 / 0.698, 2σ 0.957 / 0.954 / 0.950 / 0.952, z RMS 0.99 / 1.01 /
    /// 1.02 / 1.01 for none / distance / distance_motion / oracle), distance_motion's median
    /// MSE within 1.5x of the oracle's, and the median relative depth error under 0.045,
    /// `none` included (its constant `ẑ = 1` leaves the object 0.1-0.2 off the axis: there
    /// the depth is observable, and the estimate must follow it, not just widen its sigma).
    /// The median σ/Z of the passive conditions must stay under half of the 0.084 / 0.29 /
    /// 0.31 of the parallax bound the estimator used before (measured 0.0076 / 0.0064 /
    /// 0.0061).
    #[test]
    fn noisy_images_over_100_seeds() {
        let runs = batch(0.002, 1..101);
        let sigma_over_depth = assert_calibrated(&runs, [0.08006, 0.04187, 0.02949, 0.02659]);
        let med = |i: usize| median(&runs.iter().map(|r| r[i].mse()).collect::<Vec<_>>());
        assert!(med(2) <= 1.5 * med(3), "distance_motion {} vs oracle {}", med(2), med(3));
        for i in 0..4 {
            let name = runs[0][i].condition.name();
            let errors: Vec<f64> = runs.iter().flat_map(|r| r[i].depth_relative_errors(100)).collect();
            let error = median(&errors);
            assert!(error < 0.045, "{name}: median relative depth error {error}");
            if let Some(before) = [0.084, 0.29, 0.31].get(i) {
                assert!(sigma_over_depth[i] <= 0.5 * before, "{name}: median σ/Z {}", sigma_over_depth[i]);
            }
        }
    }

    /// 100 seeds without image noise: calibrated as well (measured 1σ 0.672 / 0.697 / 0.703 /
    /// 0.726, 2σ 0.973 / 0.973 / 0.979 / 0.973, z RMS 0.96 / 0.94 / 0.92 / 0.91). The only
    /// randomness is the object's velocity jitter: the sigma must follow it, not the floor of
    /// the image noise.
    #[test]
    fn noise_free_images_over_100_seeds() {
        let runs = batch(0.0, 1..101);
        assert_calibrated(&runs, [0.08006, 0.03853, 0.02880, 0.02659]);
    }

    /// Active depth (a dithered set point, ±0.1 every 10 samples while σ_Z/Z > 2%) makes
    /// the depth observable again under image noise: over 100 noisy seeds the true depth
    /// lies within 1σ in 60-80% and within 2σ in 93-98.5% of the samples after 100, the RMS
    /// of z in 0.7-1.4 (measured 0.681, 0.943, 1.03), and the price in MSE stays within 1.5x
    /// of the oracle.
    #[test]
    fn dithered_active_depth_is_honest_under_image_noise() {
        let mut c = TriangleConfig::paper();
        c.image_noise = 0.002;
        c.active_depth =
            Some(ActiveDepth { offset: 0.1, trigger_relative_sigma: 0.02, dither_period: Some(10) });
        let (mut runs, mut mse) = (Vec::new(), Vec::new());
        for seed in 1..101 {
            let r = c.run(Condition::DistanceMotion, seed).unwrap();
            assert!(r.lost.is_none());
            mse.push(r.mse());
            runs.push(r);
        }
        let cal = DepthCalibration::of(runs.iter().flat_map(|r| r.samples.iter().skip(100)));
        let [one, two, _] = cal.within;
        assert!((0.60..=0.80).contains(&one), "within 1σ: {one}");
        assert!((0.93..=0.985).contains(&two), "within 2σ: {two}");
        assert!((0.7..=1.4).contains(&cal.z_rms), "z RMS: {}", cal.z_rms);
        let oracle: Vec<f64> = (1..101).map(|s| c.run(Condition::Oracle, s).unwrap().mse()).collect();
        assert!(median(&mse) <= 1.5 * median(&oracle), "{} vs {}", median(&mse), median(&oracle));
    }
}
