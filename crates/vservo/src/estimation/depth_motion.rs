//! Distance and object motion from one tracked image point on a moving camera
//! (Firouzi & Najjaran 2010, Sec. IV; SPEC section 4), with the observability handling the
//! paper leaves out.
//!
//! Pipeline, one call of [`DepthMotionEstimator::update`] a frame:
//!
//! 1. the frame's bearing ray (optical centre `C_k`, unit direction `u_k = R_bc,k (x, y, 1)/‖·‖`)
//!    joins a window of the last `W` frames;
//! 2. the **bearing-window least squares** ([`bearing_window_least_squares`]) solves
//!    `[u_k]x (P - a ΔP - C_k) = 0` for the position now `P` and the motion per sample `ΔP`
//!    (`W = 3` is the paper's minimal solution), with a covariance;
//! 3. the **motion filter** (random walk, `ΔP⁻ = ΔP`, `Σ⁻ = Σ + Q_Δ`) is updated by the
//!    least-squares `ΔP`, direction by direction, skipping the directions the window cannot
//!    see;
//! 4. the **position filter** (`P⁻ = P + ΔP̂`, `Σ⁻ = Σ + Σ_ΔP + Q_P`) is updated by the bearing
//!    (the two directions across the ray, always well measured) and, only when the window
//!    makes it observable, by the distance along the ray `C + z̃ u`;
//!    With the bearing filter (the default structure), the filter instead measures each image
//!    point directly, and every frame its estimate is re-linearized over all the frames since
//!    the last manoeuvre (a batch maximum a posteriori by Gauss-Newton, each image point
//!    weighted by what image noise does to its bearing there), which removes the drift of the
//!    extended filter along the weakly observable scale; a manoeuvre (the χ² gate on the
//!    innovation) is back-dated to the first of the preceding frames whose innovation was
//!    already large, and the new run starts there, from the filter's prediction at that
//!    frame, with three hypotheses on when within a frame the motion jumped, weighed by the
//!    data; the covariance is the batch's (their mixture's), with nothing added or floored;
//! 5. outputs: the depth `Z = z_cᵀ (P̂ - C)` with its standard deviation and a
//!    [`DepthQuality`], and the image motion `dp̂/dt` with its covariance, fusing the 3-D
//!    prediction with the image-space measurement `Δp - Lq Δq` (which needs no 3-D estimate).
//!
//! Why the care: with the optical centre on the optical axis, `L2` in front of the tilt axis
//! point `H`, an object held on the optical axis has every bearing ray through `H`, and the
//! window has the one-parameter family of solutions `P = H + μ (P_true - H)`, `ΔP = μ ΔP_true`.
//! Depth is observable only while the object is off the axis, so it fades as tracking gets
//! better. The estimator then reports a growing uncertainty and propagates its last good
//! estimate instead of feeding the collapsed least-squares depth to the controller.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Matrix2, Matrix3, Matrix6, Point3, SMatrix, Vector2, Vector3, Vector6};

use crate::camera::{project, NormalizedPoint};
use crate::error::{finite, non_negative, positive, Error, Result};
use crate::estimation::kalman::LinearKalmanFilter;
use crate::estimation::symmetric_eigen::SymmetricEigen;

/// One frame's bearing ray: the optical centre and the unit direction towards the object,
/// both in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BearingObservation {
    /// Optical centre `C_k`.
    pub centre: Point3<f64>,
    /// Unit direction `u_k = R_bc,k (x, y, 1) / ‖(x, y, 1)‖`.
    pub bearing: Vector3<f64>,
}

impl BearingObservation {
    /// The bearing of the normalized image point `p` seen by a camera at pose `b_m_c`.
    pub fn from_image(b_m_c: &Isometry3<f64>, p: NormalizedPoint) -> Result<Self> {
        finite("image point x", p.x)?;
        finite("image point y", p.y)?;
        let bearing = (b_m_c.rotation * Vector3::new(p.x, p.y, 1.0)).normalize();
        Ok(Self { centre: Point3::from(b_m_c.translation.vector), bearing })
    }
}

/// A frame as the estimator keeps it: its bearing ray and what image noise leaves known of
/// the bearing's direction.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    centre: Point3<f64>,
    bearing: Vector3<f64>,
    /// The information of the bearing's direction is `weight ((I - u uᵀ) + radial radialᵀ)`
    /// (see [`Frame::new`]).
    weight: f64,
    /// See `weight`.
    radial: Vector3<f64>,
}

impl Frame {
    /// The frame of `obs`, seen by a camera of optical axis `z_c` (base frame), with
    /// isotropic image noise `σ` on the normalized image point `(x, y)`, and the information
    /// (3×3, of rank 2, across the bearing) of the bearing's direction `u`.
    ///
    /// `u = R (x, y, 1) / ρ`, `ρ = ‖(x, y, 1)‖ = 1 / (u·z_c)`, so
    /// `du = (I - u uᵀ) R (dx, dy, 0) / ρ`: across the ray the angle moves by `σ / ρ`
    /// tangentially and by `σ / ρ²` radially (the image plane is tilted by the angle θ off the
    /// axis, `cos θ = 1/ρ`). With `s = (I - u uᵀ) z_c` (`|s| = sin θ`), the covariance is
    /// `σ²/ρ² ((I - u uᵀ) - s sᵀ)` and its inverse across the ray
    ///
    /// ```text
    /// Ω = ρ² / σ² ((I - u uᵀ) + ρ² s sᵀ).
    /// ```
    ///
    /// At the image centre, `Ω = (I - u uᵀ) / σ²`. Taking that everywhere undercounts a
    /// point seen off the centre: at the triangle's start, `(-1.90, -0.75)`, `ρ² = 5.2`, and
    /// the radial angle is 5.2 times more precise than `σ` says (noisy triangle, 100 seeds:
    /// σ was 1.5 times the error on the first side).
    fn new(obs: &BearingObservation, z_c: &Vector3<f64>, sigma: f64) -> Self {
        let u = obs.bearing;
        let cos = u.dot(z_c).clamp(1e-3, 1.0);
        let rho = 1.0 / cos;
        let s = z_c - u * cos;
        Self { centre: obs.centre, bearing: u, weight: rho * rho / (sigma * sigma), radial: s * rho }
    }

    fn observation(&self) -> BearingObservation {
        BearingObservation { centre: self.centre, bearing: self.bearing }
    }
}

/// The solution of the bearing-window least squares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowSolution {
    /// Object position at the newest frame, `P`.
    pub position: Point3<f64>,
    /// Object motion per sample, `ΔP`.
    pub motion: Vector3<f64>,
    /// Covariance of `(P, ΔP)` (6×6), already scaled by the residual when the residual says
    /// the per-frame sigmas were optimistic.
    pub covariance: Matrix6<f64>,
    /// Distance along the newest bearing, `z̃ = u_nowᵀ (P - C_now)`.
    pub range: f64,
    /// Variance of `z̃`.
    pub range_variance: f64,
    /// Weighted residual sum of squares over its degrees of freedom (`2W - 6`); `None` for
    /// the minimal 3-frame case (no redundancy).
    pub residual_per_dof: Option<f64>,
    /// Reciprocal condition number of the (centred) normal matrix, `λ_min / λ_max`.
    pub reciprocal_condition: f64,
    /// The direction of `(P, ΔP)` the window sees worst (unit eigenvector of the smallest
    /// eigenvalue of the normal matrix). With every ray through one point `H` it is the
    /// scaling `(P - H, ΔP)` of SPEC section 4.
    pub weakest_direction: Vector6<f64>,
}

/// The bearing-window least squares of SPEC section 4: for each frame `k` of the window,
/// oldest first, of age `a = now - k`,
///
/// ```text
/// [u_k]x (P - a ΔP - C_k) = 0          (2 independent rows a frame)
/// ```
///
/// solved for the 6 unknowns `(P, ΔP)`, each frame weighted by the standard deviation
/// `sigmas[k]` (a length: how far the object may lie off the ray) so that the residual is
/// the perpendicular distance of the object from each ray. Three frames are the paper's
/// minimal solution (6 equations, 6 unknowns). Directions of `(P, ΔP)` that the rays do not
/// fix (all rays through one point) get a huge, not infinite, variance: eigenvalues of the
/// normal matrix are floored at `1e-14` of the largest.
///
/// When there is redundancy (`W ≥ 4`) and the residual per degree of freedom exceeds 1, the
/// covariance is multiplied by it: the motion model (constant `ΔP`) was broken, e.g. at a
/// corner of the object's path, and the solution is worth less than the sigmas say.
///
/// ```
/// use nalgebra::{Point3, Vector3};
/// use vservo::estimation::depth_motion::{bearing_window_least_squares, BearingObservation};
/// // A camera turning on a circle (a moving observer must manoeuvre: at constant
/// // velocity the scale would be unobservable) watches an object moving at (0, 0.1, 0).
/// let obs: Vec<_> = (0..5)
///     .map(|k| {
///         let a = 0.3 * k as f64;
///         let centre = Point3::new(0.0, 2.0 * a.cos(), 10.0 + 2.0 * a.sin());
///         let object = Point3::new(10.0, 0.1 * k as f64, 1.0);
///         BearingObservation { centre, bearing: (object - centre).normalize() }
///     })
///     .collect();
/// let s = bearing_window_least_squares(&obs, &[1e-3; 5]).unwrap();
/// assert!((s.motion - Vector3::new(0.0, 0.1, 0.0)).norm() < 1e-6, "{:?}", s.motion);
/// assert!((s.position - Point3::new(10.0, 0.4, 1.0)).norm() < 1e-6, "{:?}", s.position);
/// ```
pub fn bearing_window_least_squares(
    observations: &[BearingObservation],
    sigmas: &[f64],
) -> Result<WindowSolution> {
    let w = observations.len();
    if w < 3 {
        return Err(Error::SizeMismatch {
            what: "bearing window",
            expected: "at least 3 frames".into(),
            got: w.to_string(),
        });
    }
    if sigmas.len() != w {
        return Err(Error::SizeMismatch {
            what: "bearing window sigmas",
            expected: w.to_string(),
            got: sigmas.len().to_string(),
        });
    }
    // Centre the coordinates on the mean optical centre: the centres move by ~L2, the
    // object is ~10 L2 away; centring keeps the normal matrix well scaled.
    let origin = observations.iter().fold(Vector3::zeros(), |s, o| s + o.centre.coords) / w as f64;
    let mut n_pp = Matrix3::zeros();
    let mut n_pd = Matrix3::zeros();
    let mut n_dd = Matrix3::zeros();
    let mut b_p = Vector3::zeros();
    let mut b_d = Vector3::zeros();
    for (k, (o, &sigma)) in observations.iter().zip(sigmas).enumerate() {
        positive("bearing window sigma", sigma)?;
        for v in o.bearing.iter().chain(o.centre.coords.iter()) {
            finite("bearing observation", *v)?;
        }
        let a = (w - 1 - k) as f64;
        let u = o.bearing.normalize();
        // [u]xᵀ[u]x = I - u uᵀ: the projector across the ray.
        let proj = (Matrix3::identity() - u * u.transpose()) / (sigma * sigma);
        let c = o.centre.coords - origin;
        n_pp += proj;
        n_pd -= a * proj;
        n_dd += a * a * proj;
        b_p += proj * c;
        b_d -= a * (proj * c);
    }
    let normal = symmetric_from_blocks(&n_pp, &n_pd, &n_dd);
    let rhs = stack(&b_p, &b_d);

    let eig = SymmetricEigen::new(&normal);
    let lmax = eig.eigenvalues.max();
    if !(lmax.is_finite() && lmax > 0.0) {
        return Err(Error::Singular {
            what: "bearing window normal matrix",
            detail: format!("λ_max = {lmax}"),
        });
    }
    let lmin = eig.eigenvalues.min().max(0.0);
    let imin = eig.eigenvalues.imin();
    let weakest_direction = eig.eigenvectors.column(imin).normalize();
    let (solution, mut covariance) = floored_inverse(&eig, &rhs);
    let p_rel = solution.fixed_rows::<3>(0).into_owned();
    let motion = solution.fixed_rows::<3>(3).into_owned();

    let mut rss = 0.0;
    for (k, (o, &sigma)) in observations.iter().zip(sigmas).enumerate() {
        let a = (w - 1 - k) as f64;
        let u = o.bearing.normalize();
        let d = p_rel - a * motion - (o.centre.coords - origin);
        let perp = d - u * u.dot(&d);
        rss += perp.norm_squared() / (sigma * sigma);
    }
    let dof = 2 * w as i64 - 6;
    let residual_per_dof = (dof > 0).then(|| rss / dof as f64);
    if let Some(r) = residual_per_dof {
        if r > 1.0 {
            covariance *= r;
        }
    }
    let newest = observations[w - 1];
    let position = Point3::from(p_rel + origin);
    let u_now = newest.bearing.normalize();
    let range = u_now.dot(&(position - newest.centre));
    let mut g = Vector6::zeros();
    g.fixed_rows_mut::<3>(0).copy_from(&u_now);
    let range_variance = (g.transpose() * covariance * g)[(0, 0)];
    Ok(WindowSolution {
        position,
        motion,
        covariance: symmetrize(covariance),
        range,
        range_variance,
        residual_per_dof,
        reciprocal_condition: lmin / lmax,
        weakest_direction,
    })
}

/// The paper's minimal solution: three frames, two vector equations
/// `P_t+1 - P_t = ΔP`, `P_t+2 - P_t = 2 ΔP`, six unknowns; equal weights `sigma`.
pub fn three_frame_solution(observations: &[BearingObservation; 3], sigma: f64) -> Result<WindowSolution> {
    bearing_window_least_squares(observations, &[sigma; 3])
}

/// How far the reported depth can be trusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DepthQuality {
    /// No estimate yet: the prior depth with the prior's standard deviation.
    Prior,
    /// This frame's window measured the distance along the ray.
    Measured,
    /// The distance was not observable this frame: the last good estimate propagated by the
    /// motion model, its standard deviation growing.
    Held,
}

impl DepthQuality {
    /// A short name (`prior`, `measured`, `held`).
    pub fn name(self) -> &'static str {
        match self {
            DepthQuality::Prior => "prior",
            DepthQuality::Measured => "measured",
            DepthQuality::Held => "held",
        }
    }
}

/// Where the image-motion output came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ImageMotionSource {
    /// No estimate yet (zero, with a large covariance).
    None,
    /// The image-space measurement `Δp - Lq Δq` only (the 3-D motion not available).
    Image,
    /// The 3-D estimate only.
    Spatial,
    /// Both, fused by their covariances.
    Fused,
}

impl ImageMotionSource {
    /// A short name.
    pub fn name(self) -> &'static str {
        match self {
            ImageMotionSource::None => "none",
            ImageMotionSource::Image => "image",
            ImageMotionSource::Spatial => "spatial",
            ImageMotionSource::Fused => "fused",
        }
    }
}

/// How the image-motion output is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ImageMotionMode {
    /// The 3-D prediction `π(P̂ + ΔP̂) - π(P̂)` only (the paper's way).
    Spatial,
    /// The filtered image-space measurement `Δp - Lq Δq` only.
    Image,
    /// Both fused by their covariances; either alone when the other is not available.
    Fused,
}

/// How the window least squares and the filters are put together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EstimatorStructure {
    /// The paper's structure: each frame, the window least squares measures `(P, ΔP)`, which
    /// feed the motion filter and the position filter separately (no cross-covariance).
    /// Overconfident when the depth fades: the object's velocity jitter makes the deviations
    /// from the constant-velocity line a random walk, correlated from frame to frame, and the
    /// window treats them as independent.
    WindowLeastSquares,
    /// The same two filters as one, `x = (P, ΔP)`, `P⁻ = P + ΔP`, `ΔP⁻ = ΔP`, keeping their
    /// cross-covariance, measured by each frame's bearing directly (the two directions across
    /// the ray: a linear measurement, `e_iᵀ P = e_iᵀ C`). The position jitter is the process
    /// noise of `P`, so the random walk is modelled exactly; the window least squares only
    /// starts the filter.
    BearingFilter,
}

/// Parameters of the [`DepthMotionEstimator`]; every one has a physical meaning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthMotionConfig {
    /// Frames in the least-squares window, `W ≥ 3` (3: the paper's minimal case).
    pub window: usize,
    /// Standard deviation of the image measurement (normalized units ≈ radians near the
    /// centre). Zero means noise-free images; a numerical floor of `1e-6` is used then.
    pub image_sigma: f64,
    /// Standard deviation of the object's velocity jitter, per component, per sample
    /// (length/sample): the object's motion is `ΔP + n_k` with white `n_k`.
    pub motion_jitter_sigma: f64,
    /// Standard deviation of the change of `ΔP` per sample (the motion filter's random walk,
    /// length/sample²): the object's manoeuvres.
    pub motion_change_sigma: f64,
    /// Plausible depth range `[min, max]` (length): outputs are clamped into it and the
    /// prior's standard deviation is its width over √12.
    pub depth_min: f64,
    /// See `depth_min`.
    pub depth_max: f64,
    /// Depth reported before any estimate (the paper's `ẑ = 1` when not estimated).
    pub prior_depth: f64,
    /// A window distance `z̃` whose relative standard deviation exceeds this is not fed to
    /// the position filter (it carries next to nothing; feeding it only adds bias).
    pub max_relative_range_sigma: f64,
    /// A window motion direction with a standard deviation above this (length/sample) is not
    /// fed to the motion filter: it says less than the fact that objects are not that fast.
    pub max_motion_sigma: f64,
    /// Standard deviation of a sudden change of `ΔP` (length/sample) assumed when the
    /// bearing innovation says the motion model broke (manoeuvre detection).
    pub motion_jump_sigma: f64,
    /// How the image-motion output is formed.
    pub image_motion: ImageMotionMode,
    /// How the least squares and the filters are put together.
    pub structure: EstimatorStructure,
    /// When the window's geometry (the rays to where the filter puts the object in each
    /// frame) does not fix the distance, update the bearing filter with its gain projected
    /// off the direction of `(P, ΔP)` the window cannot see (a Schmidt, or consider,
    /// update): the state does not move along it and its variance there is kept, so the
    /// last good depth is held with its uncertainty. Without it, the extended filter's
    /// linearization at a noisy estimate creates information the data do not hold, and the
    /// reported sigma becomes far too small. (Structure `BearingFilter` only.)
    pub hold_unobservable_depth: bool,
    /// Multiply the window covariance by `W` before feeding it to the filters: consecutive
    /// windows share `W - 1` frames, so each frame's information would otherwise be counted
    /// `W` times and the filters would be `W` times too confident.
    pub overlap_inflation: bool,
    /// Each frame, re-linearize every frame since the last manoeuvre at the current estimate
    /// (Gauss-Newton on the batch maximum a posteriori over the run, the object's velocity
    /// jitter as a random walk, the filter's knowledge from before the manoeuvre as the prior,
    /// one batch per open hypothesis on the manoeuvre's onset) and replace the bearing
    /// filter's state and covariance by the result: the reported sigma is then the batch's.
    /// The extended filter alone drifts along the weakly observable scaling about the
    /// tilt-axis point under image noise, and its covariance does not know it (see
    /// `DepthMotionEstimator::run_map_estimate`). (Structure `BearingFilter` only.)
    pub relinearize_run: bool,
}

impl DepthMotionConfig {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<()> {
        if self.window < 3 {
            return Err(Error::InvalidParameter {
                name: "window",
                value: self.window as f64,
                allowed: "at least 3 frames",
            });
        }
        for (name, v) in [
            ("image sigma", self.image_sigma),
            ("motion jitter sigma", self.motion_jitter_sigma),
            ("motion change sigma", self.motion_change_sigma),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::InvalidParameter { name, value: v, allowed: "a finite number >= 0" });
            }
        }
        positive("depth min", self.depth_min)?;
        positive("depth max", self.depth_max)?;
        if self.depth_min >= self.depth_max {
            return Err(Error::InvalidParameter {
                name: "depth max",
                value: self.depth_max,
                allowed: "greater than depth min",
            });
        }
        positive("prior depth", self.prior_depth)?;
        positive("max relative range sigma", self.max_relative_range_sigma)?;
        positive("max motion sigma", self.max_motion_sigma)?;
        non_negative("motion jump sigma", self.motion_jump_sigma)?;
        Ok(())
    }
}

/// What the estimator says after one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthMotionEstimate {
    /// Depth of the object in the current camera, `Z` (clamped to the depth bounds).
    pub depth: f64,
    /// Its standard deviation. With the bearing filter and `relinearize_run`, that of the
    /// batch estimate over the frames since the last manoeuvre and what the filter carried
    /// across it, with the manoeuvre's uncertain onset counted (see
    /// `DepthMotionEstimator::run_map_estimate`): large where the data do not fix the depth.
    pub depth_sigma: f64,
    /// How the depth was obtained this frame.
    pub depth_quality: DepthQuality,
    /// Estimated object position (base frame), if the filters are running.
    pub position: Option<Point3<f64>>,
    /// Estimated object motion per sample (base frame), if the filters are running.
    pub motion: Option<Vector3<f64>>,
    /// Covariance of `motion`.
    pub motion_covariance: Option<Matrix3<f64>>,
    /// Predicted image motion of the next step caused by the object's own motion,
    /// `dp̂/dt` (normalized units per sample).
    pub image_motion: Vector2<f64>,
    /// Its covariance.
    pub image_motion_covariance: Matrix2<f64>,
    /// Where `image_motion` came from.
    pub image_motion_source: ImageMotionSource,
}

/// The distance and object-motion estimator (see the module documentation).
#[derive(Debug, Clone)]
pub struct DepthMotionEstimator {
    config: DepthMotionConfig,
    window: VecDeque<Frame>,
    motion_filter: Option<LinearKalmanFilter<3, 3>>,
    position_filter: Option<LinearKalmanFilter<3, 3>>,
    image_filter: Option<LinearKalmanFilter<2, 2>>,
    joint_filter: Option<LinearKalmanFilter<6, 6>>,
    /// Optical centres of the frames since the bearing filter started or its manoeuvre gate
    /// last fired (oldest first): the frames over which the motion is one constant `ΔP`.
    since_manoeuvre: VecDeque<Frame>,
    /// The bearing filter's predictions `(x⁻, Σ⁻)` of the last frames (at most
    /// [`BACK_DATING_FRAMES`], none from before the current run's start) with each frame's
    /// normalized innovation squared: where the manoeuvre gate back-dates a corner to.
    recent: VecDeque<(Vector6<f64>, Matrix6<f64>, f64)>,
    /// Frames since the run began (not capped: the age of `run_prior`'s frame is this - 1).
    run_frames: usize,
    /// What the filter knew at the first frame of the run, from the frames before the
    /// manoeuvre. `None` for the first run (the window that started the filter holds its
    /// frames).
    run_prior: Option<RunPrior>,
    previous: Option<(Isometry3<f64>, NormalizedPoint, f64)>,
    last: Option<DepthMotionEstimate>,
}

/// What [`DepthMotionEstimator::run_normal_equations`] gives at one estimate.
struct RunNormalEquations {
    /// The reduced cost `J(x)`.
    cost: f64,
    /// The normal matrix `N`.
    normal: Matrix6<f64>,
    /// `-∇J/2`: the Gauss-Newton step is `N⁻¹` of it.
    rhs: Vector6<f64>,
}

/// The prior of a run that began at a manoeuvre: the filter's prediction `(x, Σ)` of
/// `(P, ΔP)` at the run's first frame, made with the old motion, and the hypotheses still
/// open on how many steps `m` of the new motion that frame already holds.
///
/// The jump `δ ~ N(0, σ_j² I)` of the motion happened `m` steps before the first frame, so it
/// moved the position by `m δ`: the prior is `N(x, Σ + σ_j² [m² I, m I; m I, I])`, the position
/// and motion jumps fully correlated. The onset is known only to a frame either way (the gate
/// fires once the innovations are beyond doubt, and the back-dating reads a noisy threshold;
/// 20 noisy seeds: 10 of 20 first corners back-dated one frame late or early), so
/// `m ∈ {0, 1, 2}`, equally likely a priori. Each is a batch of its own; the data weigh them by
/// their evidence, and the estimate is their mixture until one wins.
#[derive(Debug, Clone)]
struct RunPrior {
    state: Vector6<f64>,
    /// `Σ`, before the jump.
    covariance: Matrix6<f64>,
    /// The values of `m` not yet ruled out.
    onsets: Vec<f64>,
}

/// Onset hypotheses whose posterior weight falls below this are dropped for good: at 1e-6
/// they change no reported moment, and each costs a batch solve a frame.
const ONSET_WEIGHT_FLOOR: f64 = 1e-6;

/// Gauss-Newton iterations of one onset hypothesis's batch a frame at most. The step starts
/// from the filter's estimate, which is last frame's mixture updated by one frame, so one
/// reaches the minimum: measured on the triangle (100 seeds, noisy and noise-free), 1, 2 and
/// 3 iterations give the same coverages to ±0.002 and MSEs to ±0.1 %, and 3 cost 20 % more
/// time (`vservo bench --filter loop/triangle`: 22.8-23.3 against 19.2 ms).
const ONSET_GAUSS_NEWTON_ITERATIONS: usize = 1;

/// Step halvings tried when a Gauss-Newton step raises the cost (far from the minimum, just
/// after a corner, a full step can overshoot along the weak scaling).
const BACKTRACKING_HALVINGS: usize = 4;

/// Numerical floor of the image sigma (normalized units), for `image_sigma = 0` (noise-free
/// simulated images, exact to ~1e-15): it keeps the weights finite and is not a noise model.
/// A real camera's sigma must be given in `image_sigma`. Measured on the noise-free triangle
/// (100 seeds): floors of 1e-5, 1e-6 and 1e-7 give the same calibration (1σ coverage
/// 0.70-0.71 in distance_motion), while 1e-4 (0.05 px at a 500 px focal length, the floor
/// before) made σ 1.5 times too large (0.75, with a 2σ coverage of 0.987): the object's
/// jitter, not the image, limits the depth there.
const IMAGE_SIGMA_FLOOR: f64 = 1e-6;

/// Longest run of frames kept for [`DepthMotionEstimator::run_map_estimate`]: it bounds its
/// cost (a pass over the run each frame); a frame that old carries the object's random-walk
/// drift `√a σ_v` and adds little.
const MAX_SINCE_MANOEUVRE: usize = 400;

/// Frames of the bearing filter's recent predictions kept to back-date a manoeuvre (see
/// `DepthMotionEstimator::recent`): a corner's innovations stand out within a few frames.
const BACK_DATING_FRAMES: usize = 10;

/// Normalized innovation squared of the bearing filter above which the manoeuvre gate fires:
/// the 0.999 quantile of χ²(2), `-2 ln 0.001`. A false alarm restarts the run, so the frames
/// since the last manoeuvre stop constraining the scale and only the filter's Gaussian
/// summary of them is carried on: each costs depth information. The false-alarm rate per
/// frame must therefore be small against one over the run it protects
/// ([`MAX_SINCE_MANOEUVRE`] frames): 0.001 gives 0.4 false alarms per 400 frames, where the
/// 0.99 quantile (9.21) gave 4. A true corner's innovations still pass it within a few
/// frames, and the back-dating moves the restart back to where they began.
const MANOEUVRE_GATE_NIS: f64 = 13.8155;

/// Normalized innovation squared above which a frame counts as already inside a manoeuvre
/// when the gate back-dates one: the 0.90 quantile of χ²(2). Lower than the gate's
/// [`MANOEUVRE_GATE_NIS`]: the gate must rarely fire on noise, but once it has fired the
/// question is only where the manoeuvre began.
const MANOEUVRE_ONSET_NIS: f64 = 4.61;

impl DepthMotionEstimator {
    /// An estimator; refuses an invalid configuration.
    pub fn new(config: DepthMotionConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            window: VecDeque::with_capacity(config.window + 1),
            motion_filter: None,
            position_filter: None,
            image_filter: None,
            joint_filter: None,
            since_manoeuvre: VecDeque::new(),
            recent: VecDeque::new(),
            run_frames: 0,
            run_prior: None,
            previous: None,
            last: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DepthMotionConfig {
        &self.config
    }

    /// The last estimate, if any.
    pub fn last(&self) -> Option<&DepthMotionEstimate> {
        self.last.as_ref()
    }

    fn prior_sigma(&self) -> f64 {
        (self.config.depth_max - self.config.depth_min) / 12f64.sqrt()
    }

    fn image_sigma(&self) -> f64 {
        self.config.image_sigma.max(IMAGE_SIGMA_FLOOR)
    }

    /// Per-frame standard deviation across the ray (a length) at range `range` for a frame
    /// of age `a`: the image noise seen at that range, and the random-walk drift of an
    /// object with velocity jitter away from the constant-velocity line, `√a σ_v`.
    fn ray_sigma(&self, range: f64, age: usize) -> f64 {
        let s_img = self.image_sigma() * range;
        let s_mot = self.config.motion_jitter_sigma * (age as f64).sqrt();
        (s_img * s_img + s_mot * s_mot).sqrt()
    }

    fn clamp_depth(&self, z: f64) -> f64 {
        z.clamp(self.config.depth_min, self.config.depth_max)
    }

    /// The maximum a posteriori `(P, ΔP)` over the frames since the last manoeuvre, by
    /// Gauss-Newton from `x`, with its covariance, and the onset hypotheses that survive;
    /// `None` when the solve fails (too few frames, an estimate behind a camera).
    ///
    /// For the frame of age `a` with measured unit bearing `u_a` from the optical centre
    /// `C_a`, the object is at `P - a ΔP` (plus its random-walk drift off the
    /// constant-velocity line, eliminated in [`Self::run_normal_equations`]), seen in the
    /// direction `w_a = d_a / ‖d_a‖`, `d_a = P - a ΔP - C_a`; the residual is the part of
    /// `w_a` across `u_a`, `r_a = (I - u_a u_aᵀ) w_a` (to first order the angle between them),
    /// with the information `Ω_a` of the measured bearing (`Frame::new`: image noise seen
    /// through the lens at that point). With the prior `N(x₀, Σ₀)` on the run's first frame
    /// (age `a₀`), i.e. on `A x`, `A = [I  -a₀ I; 0  I]`, the cost is
    ///
    /// ```text
    /// J(x) = Σ_a r_aᵀ Ω_a r_a  +  (A x - x₀)ᵀ Σ₀⁻¹ (A x - x₀)
    /// ```
    ///
    /// and each Gauss-Newton step solves `N δ = g`, with `N = Σ_a J_aᵀ Ω_a J_a + Aᵀ Σ₀⁻¹ A`,
    /// `J_a = (I - u_a u_aᵀ)(I - w_a w_aᵀ) / ‖d_a‖ [I  -a I]`; a step that raises `J` is
    /// halved. The covariance is `N⁻¹` at the minimum (the Laplace approximation of the
    /// posterior).
    ///
    /// Why: the extended filter linearizes each frame once, at the estimate of that time;
    /// along the scaling about the tilt-axis point (SPEC section 4) the information per
    /// frame is tiny, of the order of the linearization errors, which then accumulate into
    /// a bias its covariance does not know (the well-known drift of Cartesian bearing-only
    /// filters). Re-linearizing every frame of the run at the current estimate removes that
    /// accumulation: the estimate becomes the batch one, with the batch's covariance.
    /// The direction residual, not the pseudo-linear `(I - u_a u_aᵀ) d_a` (a length), keeps
    /// the noisy bearing out of the weights (no errors-in-variables bias).
    ///
    /// After a manoeuvre, `Σ₀` depends on the onset `m` (see [`RunPrior`]): each open
    /// hypothesis gets its own batch, weighted by its evidence, the Laplace approximation of
    /// `p(frames | m)`,
    ///
    /// ```text
    /// log p(frames | m) ≈ -J_m(x̂_m)/2 - log det Σ₀,m / 2 - log det N_m / 2 + const,
    /// ```
    ///
    /// and the estimate is the mixture: `x̄ = Σ w_m x̂_m`,
    /// `Σ = Σ w_m (N_m⁻¹ + (x̂_m - x̄)(x̂_m - x̄)ᵀ)`. Where the data cannot tell when the corner
    /// was passed, the spread of the hypotheses is in the covariance; where they can, one
    /// hypothesis takes all the weight and the position carried across the corner keeps its
    /// full information.
    #[allow(clippy::type_complexity)]
    fn run_map_estimate(&self, x: &Vector6<f64>) -> Option<(Vector6<f64>, Matrix6<f64>, Vec<f64>)> {
        let n = self.since_manoeuvre.len();
        // Without a prior the run's own frames must fix the six unknowns.
        if n < if self.run_prior.is_some() { 1 } else { 3 } {
            return None;
        }
        let Some(run_prior) = &self.run_prior else {
            let (x_hat, cov, _) = self.run_batch(x, None)?;
            return Some((x_hat, cov, Vec::new()));
        };
        let a0 = (self.run_frames - 1) as f64;
        let mut a = Matrix6::identity();
        a.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-a0 * Matrix3::identity()));
        // The prior is on the object's actual position then, `P - a₀ ΔP - w_a₀`: its walk
        // since is added to the position block (marginally).
        let mut base = run_prior.covariance;
        let walk = Matrix3::identity() * (a0 * self.config.motion_jitter_sigma.powi(2));
        let block = base.fixed_view::<3, 3>(0, 0) + walk;
        base.fixed_view_mut::<3, 3>(0, 0).copy_from(&block);
        let mut hypotheses = Vec::with_capacity(run_prior.onsets.len());
        for &m in &run_prior.onsets {
            let c0 = symmetrize(base + jump_covariance(m, m * m, self.config.motion_jump_sigma));
            let Some(log_det_prior) = log_det(&c0) else { continue };
            let Some(info) = c0.try_inverse() else { continue };
            let prior = (a, symmetrize(info), run_prior.state);
            if let Some((x_hat, cov, eq)) = self.run_batch(x, Some(&prior)) {
                let Some(log_det_normal) = log_det(&eq.normal) else { continue };
                let log_evidence = -0.5 * (eq.cost + log_det_prior + log_det_normal);
                hypotheses.push((m, x_hat, cov, log_evidence));
            }
        }
        let best = hypotheses.iter().map(|h| h.3).fold(f64::NEG_INFINITY, f64::max);
        if !best.is_finite() {
            return None;
        }
        let total: f64 = hypotheses.iter().map(|h| (h.3 - best).exp()).sum();
        let weighted: Vec<(f64, Vector6<f64>, Matrix6<f64>, f64)> =
            hypotheses.into_iter().map(|(m, x, c, l)| (m, x, c, (l - best).exp() / total)).collect();
        let mean: Vector6<f64> = weighted.iter().map(|(_, x, _, w)| x * *w).sum();
        let cov: Matrix6<f64> = weighted
            .iter()
            .map(|(_, x, c, w)| {
                let d = x - mean;
                (c + d * d.transpose()) * *w
            })
            .sum();
        let onsets = weighted.iter().filter(|h| h.3 >= ONSET_WEIGHT_FLOOR).map(|h| h.0).collect();
        Some((mean, symmetrize(cov), onsets))
    }

    /// One batch of [`Self::run_map_estimate`]: Gauss-Newton from `x` with step halving, and
    /// the estimate, its covariance `N⁻¹` and the normal equations at it.
    fn run_batch(
        &self,
        x: &Vector6<f64>,
        prior: Option<&(Matrix6<f64>, Matrix6<f64>, Vector6<f64>)>,
    ) -> Option<(Vector6<f64>, Matrix6<f64>, RunNormalEquations)> {
        let mut x = *x;
        let mut eq = self.run_normal_equations(&x, prior)?;
        'iterations: for _ in 0..ONSET_GAUSS_NEWTON_ITERATIONS {
            let (step, _) = floored_solve(&eq.normal, &eq.rhs)?;
            // Converged: the step would lower J by less than a thousandth of a χ² unit.
            if step.dot(&eq.rhs) < 1e-3 {
                break;
            }
            let mut t = 1.0;
            for _ in 0..=BACKTRACKING_HALVINGS {
                let x_new = x + step * t;
                if x_new.iter().all(|v| v.is_finite()) {
                    if let Some(next) = self.run_normal_equations(&x_new, prior) {
                        if next.cost < eq.cost {
                            (x, eq) = (x_new, next);
                            continue 'iterations;
                        }
                    }
                }
                t *= 0.5;
            }
            // No step along the Gauss-Newton direction lowers J: x is the minimum to rounding.
            break;
        }
        let (_, cov) = floored_solve(&eq.normal, &eq.rhs)?;
        Some((x, symmetrize(cov), eq))
    }

    /// The cost `J(x)`, normal matrix `N` and the right-hand side `-∇J/2` of
    /// [`Self::run_map_estimate`] at `x`, the object's random walk marginalized out.
    ///
    /// The object of age `a` is at `P - a ΔP - w_a`: `w_a = Σ_{j ≤ a} n_j` is the walk of its
    /// velocity jitter back from now (`w_0 = 0`, increments `n_j ~ N(0, σ_v² I)`), common
    /// to all the older frames, not an independent error a frame (treating it so would
    /// count the same drift once per frame and make the batch overconfident). The
    /// linearized problem over `(δx, w_1 … w_m)` has a block-tridiagonal information in
    /// `w`; eliminating `w_m` (oldest) to `w_1` in turn, each a 3×3 Schur complement,
    /// leaves the exact normal equations for `δx`, and the reduced cost, in `O(n)`.
    fn run_normal_equations(
        &self,
        x: &Vector6<f64>,
        prior: Option<&(Matrix6<f64>, Matrix6<f64>, Vector6<f64>)>,
    ) -> Option<RunNormalEquations> {
        let n = self.since_manoeuvre.len();
        let sv2 = self.config.motion_jitter_sigma.powi(2);
        // A walk too small to matter (or none) is left out: its information 1/σ_v² would
        // only be round-off.
        let walk = sv2 > 1e-30;
        // The normal matrix and b (cost = c + 2 bᵀ z + zᵀ Λ z) in 3×3 blocks: a frame of age
        // `a` enters through `J_a = J_P [I  -a I]`, so its blocks are `M`, `-a M`, `a² M`.
        let (mut n_pp, mut n_pd, mut n_dd) = (Matrix3::zeros(), Matrix3::zeros(), Matrix3::zeros());
        let (mut b_p, mut b_d) = (Vector3::zeros(), Vector3::zeros());
        let mut cost = 0.0;
        // The running eliminated block of the next (younger) w: diagonal, coupling to (P, ΔP),
        // rhs.
        let mut d_next = Matrix3::zeros();
        let (mut c_next_p, mut c_next_d) = (Matrix3::zeros(), Matrix3::zeros());
        let mut b_next = Vector3::zeros();
        let (pos, dp) = (x.fixed_rows::<3>(0).into_owned(), x.fixed_rows::<3>(3).into_owned());
        for (k, o) in self.since_manoeuvre.iter().enumerate() {
            let age = n - 1 - k;
            let a = age as f64;
            let d = pos - a * dp - o.centre.coords;
            let dist = d.norm();
            if dist.is_nan() || dist <= 0.0 {
                return None;
            }
            let w = d / dist;
            let u = o.bearing;
            let cos = u.dot(&w);
            // Behind the centre: the angle residual would be small for the wrong side.
            if cos <= 0.0 {
                return None;
            }
            // The residual across the measured bearing, `r = (I - u uᵀ) w`, with the
            // information `Ω = c ((I - u uᵀ) + e eᵀ)` of the bearing (`Frame::new`, `c` its
            // weight, `e` its radial vector): `J_P = (I - u uᵀ) P_w / ‖d‖`, `P_w = I - w wᵀ`, so
            // with `q = P_w u` and `t = P_w e`: `J_Pᵀ Ω J_P = c (P_w - q qᵀ + t tᵀ) / ‖d‖²`,
            // `J_Pᵀ Ω r = c (-(u·w) q + (e·r) t) / ‖d‖` and `rᵀ Ω r = c (1 - (u·w)² + (e·r)²)`.
            let p_w = Matrix3::identity() - w * w.transpose();
            let r = w - u * cos;
            let q = u - w * cos;
            let t = o.radial - w * w.dot(&o.radial);
            let er = o.radial.dot(&r);
            let c = o.weight;
            let m = (p_w - q * q.transpose() + t * t.transpose()) * (c / (dist * dist));
            let v = (t * er - q * cos) * (c / dist);
            n_pp += m;
            n_pd -= a * m;
            n_dd += a * a * m;
            b_p += v;
            b_d -= a * v;
            cost += c * ((1.0 - cos * cos).max(0.0) + er * er);
            if walk && age >= 1 {
                // This frame's w_a: ∂r/∂w_a = -J_P. Its walk prior: the increments to the
                // neighbours (one only for the oldest, whose older side is not in the run).
                let links = if k == 0 { 1.0 } else { 2.0 };
                let d_a = d_next + m + Matrix3::identity() * (links / sv2);
                let (c_p, c_d) = (c_next_p - m, c_next_d + a * m);
                let b_a = b_next - v;
                let d_inv = symmetrize(d_a).try_inverse()?;
                let (dc_p, dc_d, db) = (d_inv * c_p, d_inv * c_d, d_inv * b_a);
                n_pp -= c_p.transpose() * dc_p;
                n_pd -= c_p.transpose() * dc_d;
                n_dd -= c_d.transpose() * dc_d;
                b_p -= c_p.transpose() * db;
                b_d -= c_d.transpose() * db;
                cost -= b_a.dot(&db);
                // The link -I/σ_v² to the younger w_{a-1} passes the rest on.
                d_next = -d_inv / (sv2 * sv2);
                c_next_p = dc_p / sv2;
                c_next_d = dc_d / sv2;
                b_next = db / sv2;
            }
        }
        let mut normal = symmetric_from_blocks(&n_pp, &n_pd, &n_dd);
        let mut b_x = stack(&b_p, &b_d);
        if let Some((a, info, x0)) = prior {
            let dx = a * x - x0;
            normal += a.transpose() * info * a;
            b_x += a.transpose() * info * dx;
            cost += (dx.transpose() * info * dx)[(0, 0)];
        }
        Some(RunNormalEquations { cost, normal: symmetrize(normal), rhs: -b_x })
    }

    /// The direction of `(P, ΔP)` the window cannot see, if the window's frames do not fix
    /// the distance along the newest ray; `None` when they do (or the window is too short).
    ///
    /// The information is that of the window's geometry, not of its noisy bearings: the
    /// window least squares is evaluated on the rays from each frame's optical centre to
    /// where the state `x = (P, ΔP)` puts the object then, `P - a ΔP`, weighted by the
    /// per-frame sigmas at range `range`. On the measured bearings, image noise makes rays
    /// that all pass through the tilt-axis point look as if they did not, and the least
    /// squares reads that scatter as depth information (an errors-in-variables effect:
    /// with `σ = 0.002` it claimed ±17% on rays that carry none, and pulled the distance
    /// to the head). The Fisher information at the estimate has no such term: it is the
    /// one the filter's own update uses.
    fn window_blind_direction(&self, x: &Vector6<f64>, range: f64) -> Option<Vector6<f64>> {
        let w = self.window.len();
        if w < 3 {
            return None;
        }
        let (pos, dp) = (x.fixed_rows::<3>(0).into_owned(), x.fixed_rows::<3>(3).into_owned());
        let obs: Vec<BearingObservation> = self
            .window
            .iter()
            .enumerate()
            .map(|(k, o)| {
                let a = (w - 1 - k) as f64;
                let d = pos - a * dp - o.centre.coords;
                let bearing = if d.norm() > 0.0 { d.normalize() } else { o.bearing };
                BearingObservation { centre: o.centre, bearing }
            })
            .collect();
        let sigmas: Vec<f64> = (0..w).map(|k| self.ray_sigma(range, w - 1 - k)).collect();
        let s = bearing_window_least_squares(&obs, &sigmas).ok()?;
        (s.range_variance.sqrt() > self.config.max_relative_range_sigma * range)
            .then_some(s.weakest_direction)
    }

    /// The paper's structure (see [`EstimatorStructure::WindowLeastSquares`]); returns
    /// whether the depth was measured and the state `(P, ΔP)` with a block-diagonal
    /// covariance.
    #[allow(clippy::type_complexity)]
    fn window_pipeline(
        &mut self,
        obs: &BearingObservation,
    ) -> Result<(bool, Option<(Vector6<f64>, Matrix6<f64>)>)> {
        let obs = *obs;
        let s_img = self.image_sigma();
        // Range hint for the weights: the filtered estimate, else the prior, inside bounds.
        let range_hint = match (&self.position_filter, self.last) {
            (Some(pf), _) => self.clamp_depth((Point3::from(*pf.state()) - obs.centre).norm()),
            (None, Some(l)) => l.depth,
            (None, None) => self.clamp_depth(self.config.prior_depth),
        };

        // --- 1. Predict the filters one sample ahead.
        if let (Some(mf), Some(pf)) = (self.motion_filter.as_mut(), self.position_filter.as_mut()) {
            let dp = *mf.state();
            // Position prediction: P⁻ = P + ΔP̂, Σ⁻ = Σ + Σ_ΔP + Q_P (the jitter of one sample).
            let q_p = Matrix3::identity() * self.config.motion_jitter_sigma.powi(2) + mf.covariance();
            pf.set_state_noise(q_p);
            pf.predict_with_input(&dp);
            mf.predict();
        }

        // --- 2. The window least squares, when the window is full.
        let mut depth_measured = false;
        if self.window.len() >= 3 {
            let w = self.window.len();
            let sigmas: Vec<f64> = (0..w).map(|k| self.ray_sigma(range_hint, w - 1 - k)).collect();
            let obs_vec: Vec<BearingObservation> = self.window.iter().map(Frame::observation).collect();
            if let Ok(sol) = bearing_window_least_squares(&obs_vec, &sigmas) {
                let inflate = if self.config.overlap_inflation { w as f64 } else { 1.0 };
                let cov = sol.covariance * inflate;
                let range_var = sol.range_variance * inflate;
                let range_ok = sol.range.is_finite()
                    && sol.range > 0.0
                    && range_var.sqrt() <= self.config.max_relative_range_sigma * sol.range;
                let motion_cov: Matrix3<f64> = cov.fixed_view::<3, 3>(3, 3).into_owned();
                match (self.motion_filter.as_mut(), self.position_filter.as_mut()) {
                    (Some(mf), Some(pf)) => {
                        update_observable_directions(
                            mf,
                            &sol.motion,
                            &motion_cov,
                            self.config.max_motion_sigma,
                        )?;
                        if range_ok {
                            let z_meas = obs.centre + obs.bearing * sol.range;
                            update_along_ray(pf, &z_meas.coords, &obs.bearing, range_var)?;
                            depth_measured = true;
                        }
                    }
                    _ => {
                        // Start the filters only from an observable window.
                        let motion_ok =
                            symmetric_max_eigenvalue(&motion_cov).sqrt() <= self.config.max_motion_sigma;
                        if range_ok && motion_ok {
                            let z = self.clamp_depth(sol.range);
                            let position = obs.centre + obs.bearing * z;
                            let across = Matrix3::identity() - obs.bearing * obs.bearing.transpose();
                            let p0 = obs.bearing * obs.bearing.transpose() * range_var
                                + across * (s_img * z).powi(2);
                            let q_d = Matrix3::identity() * self.config.motion_change_sigma.powi(2);
                            self.motion_filter = Some(LinearKalmanFilter::random_walk(
                                sol.motion, motion_cov, q_d, motion_cov,
                            )?);
                            self.position_filter =
                                Some(LinearKalmanFilter::random_walk(position.coords, p0, q_d, p0)?);
                            depth_measured = true;
                        }
                    }
                }
            }
        }

        // --- 3. The bearing itself: the two directions across the ray, always measured.
        if let Some(pf) = self.position_filter.as_mut() {
            let range = (Point3::from(*pf.state()) - obs.centre).norm().max(self.config.depth_min);
            update_across_ray(pf, &obs, (s_img * range).powi(2))?;
        }

        let state = match (&self.position_filter, &self.motion_filter) {
            (Some(pf), Some(mf)) => {
                let mut x = Vector6::zeros();
                x.fixed_rows_mut::<3>(0).copy_from(pf.state());
                x.fixed_rows_mut::<3>(3).copy_from(mf.state());
                let mut c = Matrix6::zeros();
                c.fixed_view_mut::<3, 3>(0, 0).copy_from(pf.covariance());
                c.fixed_view_mut::<3, 3>(3, 3).copy_from(mf.covariance());
                Some((x, c))
            }
            _ => None,
        };
        Ok((depth_measured, state))
    }

    /// The joint filter (see [`EstimatorStructure::BearingFilter`]).
    #[allow(clippy::type_complexity)]
    fn bearing_filter(
        &mut self,
        frame: &Frame,
        b_m_c: &Isometry3<f64>,
        p: NormalizedPoint,
    ) -> Result<(bool, Option<(Vector6<f64>, Matrix6<f64>)>)> {
        let s_img = self.image_sigma();
        let mut measured = false;
        // The direction of (P, ΔP) the recent frames cannot see (SPEC section 4: with the
        // object tracked on the axis, the scaling about the tilt-axis point), if any.
        let blind = match &self.joint_filter {
            Some(f) if self.config.hold_unobservable_depth => {
                // At the prediction for this frame (the window already holds it).
                let mut x = *f.state();
                let moved = x.fixed_rows::<3>(0) + x.fixed_rows::<3>(3);
                x.fixed_rows_mut::<3>(0).copy_from(&moved);
                let pos = Point3::from(moved);
                self.window_blind_direction(&x, self.clamp_depth((pos - frame.centre).norm()))
            }
            _ => None,
        };
        let window_observable = blind.is_none();
        if let Some(f) = self.joint_filter.as_mut() {
            f.predict();
            let pos = Point3::from(f.state().fixed_rows::<3>(0).into_owned());
            // The image point itself is the measurement (an extended Kalman update,
            // linearized at the prediction), not the ray: the pseudo-linear form
            // `e_iᵀ (P - C) = 0` puts the noisy bearing into the measurement matrix, and
            // that errors-in-variables bias pulls the depth toward the camera on noisy
            // images.
            let var = s_img * s_img;
            let c_m_b = b_m_c.inverse();
            let (h, predicted) = match projection_jacobian(&c_m_b, &pos) {
                Ok(r) => r,
                Err(_) => {
                    // The estimate went behind the camera: drop it and start again from the
                    // window, reporting the prior meanwhile.
                    self.joint_filter = None;
                    self.since_manoeuvre.clear();
                    self.recent.clear();
                    self.run_frames = 0;
                    self.run_prior = None;
                    return Ok((false, None));
                }
            };
            let residual = Vector2::new(p.x, p.y) - predicted;
            // Manoeuvre detection: an innovation beyond the 0.999 quantile of χ²(2)
            // (`MANOEUVRE_GATE_NIS`) says the constant-velocity model broke (a corner); the
            // motion may then have
            // jumped by ~`motion_jump_sigma`, and the filter is told so before it updates,
            // instead of explaining the jump by a wrong (collapsed) depth.
            let s_mat = h * f.covariance() * h.transpose() + Matrix2::identity() * var;
            let nis = s_mat
                .try_inverse()
                .map_or(f64::INFINITY, |si| (residual.transpose() * si * residual)[(0, 0)]);
            let prediction = (*f.state(), *f.covariance(), nis);
            if nis > MANOEUVRE_GATE_NIS {
                // Where the manoeuvre began: the gate fires once the innovation is beyond
                // doubt, but the corner may have been passed a few frames earlier, while the
                // innovations were already large but not yet conclusive. Those `b` frames
                // were explained by the old motion; the new run starts at the first of them,
                // from the filter's prediction there.
                let b = self
                    .recent
                    .iter()
                    .rev()
                    .take_while(|r| r.2 > MANOEUVRE_ONSET_NIS)
                    .count()
                    .min(self.since_manoeuvre.len());
                // The jump δ happened during the step into the run's first frame, so it moved
                // the position as well, by δ once a step since: P⁻ = P + ΔP + m δ,
                // ΔP⁻ = ΔP + δ, with m = b + 1 steps if that frame is the true onset. But the
                // onset is known only to a frame either way: a jump mostly along the ray
                // (corner 1 of the triangle) moves the first image by less than the onset
                // threshold, and noise can put the frame before the corner above it (20
                // noisy seeds: 10 of 20 first corners back-dated one frame late or early).
                // With m exact, the prior ties the position's jump to the motion's, and a
                // one-frame error puts δ itself into the depth with the confidence of the
                // old run. The filter (which only gives the batch its starting point) takes m
                // uniform over {lag - 1, lag, lag + 1}: E[m] = lag, E[m²] = lag² + 2/3, i.e.
                // Σ⁻ += σ_j² [E[m²] I, E[m] I; E[m] I, I]; the run's batch keeps the three
                // apart and lets the data weigh them (see `RunPrior`).
                let lag = (b + 1) as f64;
                let before_jump = (*f.state(), *f.covariance());
                let jump = jump_covariance(lag, lag * lag + 2.0 / 3.0, self.config.motion_jump_sigma);
                f.set_covariance(f.covariance() + jump);
                // The old frames no longer constrain the new motion, nor the scale; what
                // they said is carried by the filter's prediction at the run's first frame,
                // the new run's prior, with the jump one step before it, give or take one.
                let (state, covariance) = if b > 0 {
                    let (x_s, p_s, _) = self.recent[self.recent.len() - b];
                    let keep = self.since_manoeuvre.len() - b;
                    self.since_manoeuvre.drain(..keep);
                    self.run_frames = b;
                    (x_s, p_s)
                } else {
                    self.since_manoeuvre.clear();
                    self.run_frames = 0;
                    before_jump
                };
                self.run_prior = Some(RunPrior { state, covariance, onsets: vec![0.0, 1.0, 2.0] });
                self.recent.clear();
            }
            self.recent.push_back(prediction);
            while self.recent.len() > BACK_DATING_FRAMES {
                self.recent.pop_front();
            }
            // The frame `update` put into the window, with its bearing information.
            self.since_manoeuvre.push_back(*frame);
            self.run_frames += 1;
            while self.since_manoeuvre.len() > MAX_SINCE_MANOEUVRE {
                self.since_manoeuvre.pop_front();
            }
            let before = ray_variance(f, &frame.bearing);
            // The extended Kalman update, in Joseph form so that the covariance stays the
            // true one for the gain actually used. When the window is blind along a direction
            // `v`, the gain is projected off it (a Schmidt, or consider, update): this frame
            // carries no information along `v`, and the linearization at the current estimate
            // would otherwise invent some, moving the depth along the unobservable family and
            // shrinking its variance (the known inconsistency of bearing-only EKFs). The
            // state then does not move along `v`, and `vᵀ Σ v` is kept exactly.
            let p_prior = *f.covariance();
            let r = Matrix2::identity() * var;
            let s_inv = (h * p_prior * h.transpose() + r).try_inverse().ok_or_else(|| Error::Singular {
                what: "bearing filter innovation covariance",
                detail: "not invertible".into(),
            })?;
            let mut gain = p_prior * h.transpose() * s_inv;
            if let Some(v) = blind {
                gain = (Matrix6::identity() - v * v.transpose()) * gain;
            }
            let ikh = Matrix6::identity() - gain * h;
            f.set_state(f.state() + gain * residual);
            f.set_covariance(symmetrize(ikh * p_prior * ikh.transpose() + gain * r * gain.transpose()));
            // Depth bounds: a state that left them along the ray is put back on the bound
            // (a constrained filter); the collapse toward the optical centre that a
            // bearing-only filter drifts into on noisy data stops there.
            let pos = Point3::from(f.state().fixed_rows::<3>(0).into_owned());
            let along = frame.bearing.dot(&(pos - frame.centre));
            let bounded = along.clamp(self.config.depth_min, self.config.depth_max);
            if bounded != along {
                let mut x = *f.state();
                let moved = pos.coords + frame.bearing * (bounded - along);
                x.fixed_rows_mut::<3>(0).copy_from(&moved);
                f.set_state(x);
            }
            let after = ray_variance(f, &frame.bearing);
            let z =
                frame.bearing.dot(&(Point3::from(f.state().fixed_rows::<3>(0).into_owned()) - frame.centre));
            // The frame measured the distance when it shrank the variance along the ray and
            // what is left is informative.
            measured = window_observable
                && after < 0.99 * before
                && after.sqrt() <= self.config.max_relative_range_sigma * z.abs();
        } else if self.window.len() >= 5.min(self.config.window) {
            // Start from the window least squares once it sees the distance (5 frames: the
            // paper's minimal 3 are too fragile with a jittering object).
            let w = self.window.len();
            let obs_vec: Vec<BearingObservation> = self.window.iter().map(Frame::observation).collect();
            // Two passes: the weights need the range, which the first pass gives.
            let mut range_hint = self.clamp_depth(self.config.prior_depth);
            let mut solution = None;
            for _ in 0..2 {
                let sigmas: Vec<f64> = (0..w).map(|k| self.ray_sigma(range_hint, w - 1 - k)).collect();
                solution = bearing_window_least_squares(&obs_vec, &sigmas).ok();
                match &solution {
                    Some(sol) if sol.range.is_finite() => range_hint = self.clamp_depth(sol.range),
                    _ => break,
                }
            }
            if let Some(sol) = solution {
                let range_ok = sol.range.is_finite()
                    && sol.range > self.config.depth_min
                    && sol.range_variance.sqrt() <= self.config.max_relative_range_sigma * sol.range;
                if range_ok {
                    let mut x = Vector6::zeros();
                    x.fixed_rows_mut::<3>(0).copy_from(&sol.position.coords);
                    x.fixed_rows_mut::<3>(3).copy_from(&sol.motion);
                    // The window's covariance, inflated by W for its correlated errors.
                    let mut p0 = sol.covariance * w as f64;
                    // Not tighter than the image noise across the ray at that range.
                    let u = frame.bearing;
                    let floor = (Matrix3::identity() - u * u.transpose()) * (s_img * sol.range).powi(2);
                    let block = p0.fixed_view::<3, 3>(0, 0) + floor;
                    p0.fixed_view_mut::<3, 3>(0, 0).copy_from(&block);
                    let mut f_mat = Matrix6::identity();
                    f_mat.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
                    let mut q = Matrix6::zeros();
                    // Position: the object's velocity jitter, white, enters the position once
                    // a step. Motion: its slow drift, a random walk.
                    q.fixed_view_mut::<3, 3>(0, 0)
                        .copy_from(&(Matrix3::identity() * self.config.motion_jitter_sigma.powi(2)));
                    q.fixed_view_mut::<3, 3>(3, 3)
                        .copy_from(&(Matrix3::identity() * self.config.motion_change_sigma.powi(2)));
                    self.joint_filter = Some(LinearKalmanFilter::new(
                        x,
                        p0,
                        f_mat,
                        q,
                        Matrix6::identity(),
                        Matrix6::identity(),
                    )?);
                    self.since_manoeuvre = self.window.clone();
                    self.recent.clear();
                    self.run_frames = self.since_manoeuvre.len();
                    self.run_prior = None;
                    measured = true;
                }
            }
        }
        if self.config.relinearize_run {
            if let Some(x) = self.joint_filter.as_ref().map(|f| *f.state()) {
                if let Some((x_map, c_map, onsets)) = self.run_map_estimate(&x) {
                    if let Some(f) = self.joint_filter.as_mut() {
                        f.set_state(x_map);
                        f.set_covariance(c_map);
                    }
                    if let Some(prior) = self.run_prior.as_mut() {
                        prior.onsets = onsets;
                    }
                }
            }
        }
        Ok((measured, self.joint_filter.as_ref().map(|f| (*f.state(), *f.covariance()))))
    }

    /// Feeds the frame seen by the camera at pose `b_m_c` with the object at the normalized
    /// image point `p`; returns the estimate after it. The camera pose is the robot's (known
    /// from the joints); only `p` is measured.
    pub fn update(&mut self, b_m_c: &Isometry3<f64>, p: NormalizedPoint) -> Result<DepthMotionEstimate> {
        for v in b_m_c.translation.vector.iter().chain(b_m_c.rotation.coords.iter()) {
            finite("camera pose", *v)?;
        }
        let obs = BearingObservation::from_image(b_m_c, p)?;
        let frame = Frame::new(&obs, &(b_m_c.rotation * Vector3::z()), self.image_sigma());
        self.window.push_back(frame);
        while self.window.len() > self.config.window {
            self.window.pop_front();
        }
        let s_img = self.image_sigma();

        let (depth_measured, state) = match self.config.structure {
            EstimatorStructure::WindowLeastSquares => self.window_pipeline(&obs)?,
            EstimatorStructure::BearingFilter => self.bearing_filter(&frame, b_m_c, p)?,
        };

        // --- Depth output: Z = z_cᵀ (P̂ - C), σ² = z_cᵀ Σ_P z_c.
        let z_c = b_m_c.rotation * Vector3::z();
        let (depth, depth_sigma, quality, position) = match &state {
            Some((x, cov)) => {
                let pos = Point3::from(x.fixed_rows::<3>(0).into_owned());
                let z = z_c.dot(&(pos - obs.centre));
                let cpp: Matrix3<f64> = cov.fixed_view::<3, 3>(0, 0).into_owned();
                let var = (z_c.transpose() * cpp * z_c)[(0, 0)];
                let quality = if depth_measured { DepthQuality::Measured } else { DepthQuality::Held };
                // The clamp is a bound on the truth: the standard deviation never needs to
                // exceed the width of the bounds.
                let sigma = var.max(0.0).sqrt().min(self.config.depth_max - self.config.depth_min);
                (self.clamp_depth(z), sigma, quality, Some(pos))
            }
            None => {
                (self.clamp_depth(self.config.prior_depth), self.prior_sigma(), DepthQuality::Prior, None)
            }
        };

        // --- 5. Image motion: image-space measurement Δp - (camera-induced motion).
        let mut image_est: Option<(Vector2<f64>, Matrix2<f64>)> = None;
        if let Some((prev_pose, prev_p, prev_depth)) = self.previous {
            let induced = camera_induced_image_point(&prev_pose, prev_p, prev_depth, b_m_c);
            if let Ok(moved) = induced {
                let meas = Vector2::new(p.x - moved.x, p.y - moved.y);
                let z_ref = depth.max(self.config.depth_min);
                // Measurement noise: two image noises, the object's jitter seen at the
                // depth, and the error of the camera-induced part from the depth error
                // (the parallax of the camera's translation, ~|t| σ_Z / Z²).
                let t = (b_m_c.translation.vector - prev_pose.translation.vector).norm();
                let parallax = t * depth_sigma / (z_ref * z_ref);
                let r = Matrix2::identity()
                    * (2.0 * s_img * s_img
                        + (self.config.motion_jitter_sigma / z_ref).powi(2)
                        + parallax.powi(2));
                // Random walk of the image motion: the object's manoeuvres seen at the depth.
                let q = Matrix2::identity() * (self.config.motion_change_sigma / z_ref).powi(2);
                match self.image_filter.as_mut() {
                    Some(f) => {
                        f.set_state_noise(q);
                        f.predict();
                        f.update_with_noise(&meas, &r)?;
                    }
                    None => {
                        self.image_filter = Some(LinearKalmanFilter::random_walk(meas, r, q, r)?);
                    }
                }
                let f = self.image_filter.as_ref().map(|f| (*f.state(), *f.covariance()));
                image_est = f;
            }
        }
        let spatial_est = state.as_ref().and_then(|(x, cov)| spatial_image_motion(b_m_c, x, cov).ok());
        let (image_motion, image_motion_covariance, source) =
            match (self.config.image_motion, spatial_est, image_est) {
                (ImageMotionMode::Spatial, Some((m, c)), _) => (m, c, ImageMotionSource::Spatial),
                (ImageMotionMode::Image, _, Some((m, c))) => (m, c, ImageMotionSource::Image),
                (ImageMotionMode::Fused, Some((ms, cs)), Some((mi, ci))) => match fuse(&ms, &cs, &mi, &ci) {
                    Some((m, c)) => (m, c, ImageMotionSource::Fused),
                    None => (ms, cs, ImageMotionSource::Spatial),
                },
                (ImageMotionMode::Fused, Some((m, c)), None) => (m, c, ImageMotionSource::Spatial),
                (ImageMotionMode::Fused, None, Some((m, c))) => (m, c, ImageMotionSource::Image),
                _ => (Vector2::zeros(), Matrix2::identity(), ImageMotionSource::None),
            };

        self.previous = Some((*b_m_c, p, depth));
        let estimate = DepthMotionEstimate {
            depth,
            depth_sigma,
            depth_quality: quality,
            position,
            motion: state.as_ref().map(|(x, _)| x.fixed_rows::<3>(3).into_owned()),
            motion_covariance: state.as_ref().map(|(_, c)| c.fixed_view::<3, 3>(3, 3).into_owned()),
            image_motion,
            image_motion_covariance,
            image_motion_source: source,
        };
        self.last = Some(estimate);
        Ok(estimate)
    }
}

/// Where the image point `p` seen at depth `depth` by a camera at `b_m_c_prev` would be seen
/// by the camera at `b_m_c_now` if the object had not moved: the camera-induced part of the
/// image motion. `p_now` minus it is the image motion of the object's own motion, the exact
/// (rigid) form of `Δp - Lq Δq`, to which it reduces to first order in `Δq`.
pub fn camera_induced_image_point(
    b_m_c_prev: &Isometry3<f64>,
    p: NormalizedPoint,
    depth: f64,
    b_m_c_now: &Isometry3<f64>,
) -> Result<NormalizedPoint> {
    positive("depth", depth)?;
    let point_b = b_m_c_prev * Point3::new(p.x * depth, p.y * depth, depth);
    Ok(project(&b_m_c_now.inverse(), &point_b)?.0)
}

/// The 3-D prediction of the next step's image motion, `π(P̂ + ΔP̂) - π(P̂)` in the current
/// camera, with its covariance by a numerical Jacobian over `(P, ΔP)`.
fn spatial_image_motion(
    b_m_c: &Isometry3<f64>,
    x: &Vector6<f64>,
    cov: &Matrix6<f64>,
) -> Result<(Vector2<f64>, Matrix2<f64>)> {
    let c_m_b = b_m_c.inverse();
    let f = |p: &Vector3<f64>, d: &Vector3<f64>| -> Result<Vector2<f64>> {
        let (a, _) = project(&c_m_b, &Point3::from(*p))?;
        let (b, _) = project(&c_m_b, &Point3::from(p + d))?;
        Ok(Vector2::new(b.x - a.x, b.y - a.y))
    };
    let (pos, dp) = (x.fixed_rows::<3>(0).into_owned(), x.fixed_rows::<3>(3).into_owned());
    let m = f(&pos, &dp)?;
    let mut jac = SMatrix::<f64, 2, 6>::zeros();
    for i in 0..6 {
        let h = if i < 3 { 1e-4 * pos.norm().max(1.0) } else { 1e-4 * dp.norm().max(1e-2) };
        let (mut p1, mut d1) = (pos, dp);
        if i < 3 {
            p1[i] += h;
        } else {
            d1[i - 3] += h;
        }
        let col = (f(&p1, &d1)? - m) / h;
        jac.set_column(i, &col);
    }
    Ok((m, jac * cov * jac.transpose()))
}

/// Inverse-covariance fusion of two estimates of the same 2-vector.
fn fuse(
    a: &Vector2<f64>,
    ca: &Matrix2<f64>,
    b: &Vector2<f64>,
    cb: &Matrix2<f64>,
) -> Option<(Vector2<f64>, Matrix2<f64>)> {
    let ia = ca.try_inverse()?;
    let ib = cb.try_inverse()?;
    let c = (ia + ib).try_inverse()?;
    Some((c * (ia * a + ib * b), c))
}

/// The symmetric 6×6 matrix `[pp  pd; pdᵀ  dd]` of the `(P, ΔP)` blocks.
fn symmetric_from_blocks(pp: &Matrix3<f64>, pd: &Matrix3<f64>, dd: &Matrix3<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(pp);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(pd);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&pd.transpose());
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(dd);
    m
}

/// The 6-vector `(p, d)` of the `(P, ΔP)` blocks.
fn stack(p: &Vector3<f64>, d: &Vector3<f64>) -> Vector6<f64> {
    let mut v = Vector6::zeros();
    v.fixed_rows_mut::<3>(0).copy_from(p);
    v.fixed_rows_mut::<3>(3).copy_from(d);
    v
}

fn symmetrize<const N: usize>(m: SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (m + m.transpose()) * 0.5
}

/// `N⁻¹ g` and `N⁻¹` for a symmetric `N`, its eigenvalues floored at `1e-14 λ_max` (see
/// [`floored_inverse`]); `None` for a zero or non-finite `N`.
fn floored_solve(normal: &Matrix6<f64>, g: &Vector6<f64>) -> Option<(Vector6<f64>, Matrix6<f64>)> {
    let eig = SymmetricEigen::new(normal);
    let lmax = eig.eigenvalues.max();
    if !(lmax.is_finite() && lmax > 0.0) {
        return None;
    }
    Some(floored_inverse(&eig, g))
}

/// Covariance that a motion jump `δ ~ N(0, σ_j² I)`, `m` steps before a frame, adds to
/// `(P, ΔP)` at that frame: the position moved by `m δ`, so
/// `σ_j² [E[m²] I, E[m] I; E[m] I, I]` (for an exact onset, `E[m²] = m²`).
fn jump_covariance(mean: f64, mean_square: f64, sigma_jump: f64) -> Matrix6<f64> {
    let mut j = Matrix6::zeros();
    for i in 0..3 {
        j[(i, i)] = mean_square;
        j[(i, i + 3)] = mean;
        j[(i + 3, i)] = mean;
        j[(i + 3, i + 3)] = 1.0;
    }
    j * sigma_jump.powi(2)
}

/// `log det A` of a symmetric positive definite `A` (by Cholesky); `None` if it is not.
fn log_det(a: &Matrix6<f64>) -> Option<f64> {
    let l = symmetrize(*a).cholesky()?;
    let d: f64 = l.l_dirty().diagonal().iter().map(|v| v.ln()).sum();
    d.is_finite().then_some(2.0 * d)
}

/// `N⁻¹ g` and `N⁻¹` from the eigen-decomposition of `N` (whose largest eigenvalue is
/// positive and finite), every eigenvalue floored at `1e-14 λ_max`. The same floored inverse
/// for the solution and its covariance, so that the two stay consistent: a poorly seen
/// direction gets a noisy value and a variance to match (cutting it out of the solution
/// instead collapses the depth toward the head while the variance still looks moderate).
fn floored_inverse(eig: &SymmetricEigen<6>, g: &Vector6<f64>) -> (Vector6<f64>, Matrix6<f64>) {
    let floor = 1e-14 * eig.eigenvalues.max();
    let mut x = Vector6::zeros();
    let mut inv = Matrix6::zeros();
    for i in 0..6 {
        let v = eig.eigenvectors.column(i);
        let l = eig.eigenvalues[i].max(floor);
        x += v * (v.dot(g) / l);
        inv += v * v.transpose() / l;
    }
    (x, inv)
}

fn symmetric_max_eigenvalue(m: &Matrix3<f64>) -> f64 {
    SymmetricEigen::new(m).eigenvalues.max()
}

/// Updates `filter` (which measures its state directly) with `z ~ N(x, r)` one eigen-direction
/// of `r` at a time (they are independent), skipping the directions whose standard deviation
/// exceeds `max_sigma`: what the window could not see is not fed in as if measured.
fn update_observable_directions(
    filter: &mut LinearKalmanFilter<3, 3>,
    z: &Vector3<f64>,
    r: &Matrix3<f64>,
    max_sigma: f64,
) -> Result<()> {
    let eig = SymmetricEigen::new(r);
    for i in 0..3 {
        let var = eig.eigenvalues[i];
        if !(var.is_finite() && var > 0.0) || var.sqrt() > max_sigma {
            continue;
        }
        let e = eig.eigenvectors.column(i).into_owned();
        let h = SMatrix::<f64, 1, 3>::from_row_slice(e.as_slice());
        filter.update_with_model(
            &SMatrix::<f64, 1, 1>::new(e.dot(z)),
            &h,
            &SMatrix::<f64, 1, 1>::new(var),
        )?;
    }
    Ok(())
}

/// Updates the position filter with the distance along the ray: the component along `u` of
/// the measured point `z = C + z̃ u`, with variance `var`.
fn update_along_ray(
    filter: &mut LinearKalmanFilter<3, 3>,
    z: &Vector3<f64>,
    u: &Vector3<f64>,
    var: f64,
) -> Result<()> {
    let h = SMatrix::<f64, 1, 3>::from_row_slice(u.as_slice());
    filter.update_with_model(&SMatrix::<f64, 1, 1>::new(u.dot(z)), &h, &SMatrix::<f64, 1, 1>::new(var))?;
    Ok(())
}

/// Updates the position filter with the bearing: the object lies on the ray, i.e. its
/// components along two unit vectors across the ray equal the optical centre's, each with
/// variance `var` (the image noise seen at the object's range).
fn update_across_ray(
    filter: &mut LinearKalmanFilter<3, 3>,
    obs: &BearingObservation,
    var: f64,
) -> Result<()> {
    let u = obs.bearing.normalize();
    let helper = if u.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let e1 = u.cross(&helper).normalize();
    let e2 = u.cross(&e1);
    let h = SMatrix::<f64, 2, 3>::from_rows(&[e1.transpose(), e2.transpose()]);
    let z = Vector2::new(e1.dot(&obs.centre.coords), e2.dot(&obs.centre.coords));
    filter.update_with_model(&z, &h, &(Matrix2::identity() * var))?;
    Ok(())
}

/// The image point of `point_b` in the camera `c_m_b` and its Jacobian with respect to the
/// joint state `(P, ΔP)` (zero in `ΔP`).
fn projection_jacobian(
    c_m_b: &Isometry3<f64>,
    point_b: &Point3<f64>,
) -> Result<(SMatrix<f64, 2, 6>, Vector2<f64>)> {
    let pc = c_m_b * point_b;
    if pc.z.is_nan() || pc.z <= 0.0 {
        return Err(Error::BehindCamera { depth: pc.z });
    }
    let (x, y, iz) = (pc.x / pc.z, pc.y / pc.z, 1.0 / pc.z);
    let d_pc = SMatrix::<f64, 2, 3>::new(iz, 0.0, -x * iz, 0.0, iz, -y * iz);
    let d_p = d_pc * c_m_b.rotation.to_rotation_matrix().matrix();
    let mut h = SMatrix::<f64, 2, 6>::zeros();
    h.fixed_view_mut::<2, 3>(0, 0).copy_from(&d_p);
    Ok((h, Vector2::new(x, y)))
}

/// Variance of the joint filter's position along the unit direction `u`.
fn ray_variance(filter: &LinearKalmanFilter<6, 6>, u: &Vector3<f64>) -> f64 {
    let cpp: Matrix3<f64> = filter.covariance().fixed_view::<3, 3>(0, 0).into_owned();
    (u.transpose() * cpp * u)[(0, 0)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(centre: Point3<f64>, object: Point3<f64>) -> BearingObservation {
        BearingObservation { centre, bearing: (object - centre).normalize() }
    }

    /// The paper's minimal case: three frames, six equations, exact on noise-free data.
    #[test]
    fn three_frames_recover_position_and_motion_exactly() {
        let dp = Vector3::new(0.02, 0.15, -0.01);
        let obs: [BearingObservation; 3] = std::array::from_fn(|k| {
            let c = Point3::new(0.3 * k as f64, -0.2 * (k * k) as f64, 10.0 + 0.1 * k as f64);
            ray(c, Point3::new(5.0, -15.0, 4.0) + dp * k as f64)
        });
        let s = three_frame_solution(&obs, 1e-3).unwrap();
        assert!((s.motion - dp).norm() < 1e-9, "{:?}", s.motion);
        assert!((s.position - (Point3::new(5.0, -15.0, 4.0) + dp * 2.0)).norm() < 1e-8);
        assert!(s.residual_per_dof.is_none());
    }

    /// SPEC section 4's degeneracy: every ray through one point `H` leaves the scaling
    /// `P = H + μ (P_true - H)` free; the range variance must then be huge, not small.
    #[test]
    fn rays_through_one_point_make_the_range_unobservable() {
        let h = Point3::new(0.0, 0.0, 10.0);
        let dp = Vector3::new(0.0, 0.15, 0.0);
        let obs: Vec<_> = (0..10)
            .map(|k| {
                let object = Point3::new(12.0, -5.0 + 0.15 * k as f64, 8.0);
                let u = (object - h).normalize();
                ray(h + u * 2.0, object)
            })
            .collect();
        let s = bearing_window_least_squares(&obs, &[1e-3; 10]).unwrap();
        let range_true = (obs[9].centre - (Point3::new(12.0, -5.0, 8.0) + dp * 9.0)).norm();
        assert!(s.range_variance.sqrt() > 10.0 * range_true, "σ {}", s.range_variance.sqrt());
        assert!(s.reciprocal_condition < 1e-10);
        // The direction the window cannot see is the scaling about H: (P - H, ΔP).
        let mut family = Vector6::zeros();
        family.fixed_rows_mut::<3>(0).copy_from(&(Point3::new(12.0, -5.0, 8.0) + dp * 9.0 - h));
        family.fixed_rows_mut::<3>(3).copy_from(&dp);
        let cos = s.weakest_direction.dot(&family.normalize()).abs();
        assert!(cos > 0.999, "weakest direction {:?}, |cos| {cos}", s.weakest_direction);
        // The same object seen from centres off the line through H: well determined.
        let obs2: Vec<_> = (0..10)
            .map(|k| {
                let object = Point3::new(12.0, -5.0 + 0.15 * k as f64, 8.0);
                let c = Point3::new(2.0 * (0.3 * k as f64).cos(), 2.0 * (0.3 * k as f64).sin(), 10.0);
                ray(c, object)
            })
            .collect();
        let s2 = bearing_window_least_squares(&obs2, &[1e-3; 10]).unwrap();
        assert!(s2.range_variance.sqrt() < 0.01 * s2.range, "σ {}", s2.range_variance.sqrt());
    }

    /// The covariance of the window solution is the right one: over many noisy windows the
    /// normalized squared range error averages ~1 (χ² with one degree of freedom).
    #[test]
    fn window_covariance_is_consistent_with_its_errors() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 1.0).unwrap();
        let sigma = 0.01;
        let mut nees = 0.0;
        let n = 400;
        for _ in 0..n {
            let obs: Vec<_> = (0..12)
                .map(|k| {
                    let c = Point3::new(2.0 * (0.2 * k as f64).cos(), 2.0 * (0.2 * k as f64).sin(), 10.0);
                    let object = Point3::new(12.0, -5.0 + 0.1 * k as f64, 8.0);
                    let u = (object - c).normalize();
                    let helper = if u.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
                    let e1 = u.cross(&helper).normalize();
                    let e2 = u.cross(&e1);
                    let range = (object - c).norm();
                    let off = (e1 * noise.sample(&mut rng) + e2 * noise.sample(&mut rng)) * sigma * range;
                    ray(c, object + off)
                })
                .collect();
            let sigmas: Vec<f64> =
                obs.iter().map(|o| sigma * (Point3::new(12.0, -4.0, 8.0) - o.centre).norm()).collect();
            let s = bearing_window_least_squares(&obs, &sigmas).unwrap();
            let truth = (Point3::new(12.0, -5.0 + 1.1, 8.0) - obs[11].centre).norm();
            nees += (s.range - truth).powi(2) / s.range_variance;
        }
        let mean = nees / n as f64;
        assert!((0.6..1.6).contains(&mean), "mean normalized squared error {mean}");
    }

    /// The O(n) elimination of the object's random walk gives the normal equations and cost
    /// of the dense generalized least squares: residual covariance `s² I + G K Gᵀ`, with
    /// `K_ab = min(a, b) σ_v² I` and `G = ∂r/∂w` (here by finite differences, as is `J`).
    #[test]
    fn random_walk_elimination_matches_the_dense_generalized_least_squares() {
        use nalgebra::{DMatrix, DVector};
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let noise = Normal::new(0.0, 1.0).unwrap();
        let config = DepthMotionConfig { image_sigma: 2e-3, motion_jitter_sigma: 3e-3, ..test_config() };
        let mut est = DepthMotionEstimator::new(config).unwrap();
        let n = 7;
        let frames: Vec<BearingObservation> = (0..n)
            .map(|k| {
                let t = 0.2 * k as f64;
                let c = Point3::new(2.0 * t.cos(), 2.0 * t.sin(), 10.0);
                let object = Point3::new(12.0 + 0.05 * noise.sample(&mut rng), -5.0 + 0.1 * k as f64, 8.0);
                ray(c, object + Vector3::new(0.0, 0.03 * noise.sample(&mut rng), 0.0))
            })
            .collect();
        // Each seen on its camera's axis, where the bearing's information is isotropic.
        est.since_manoeuvre = frames.iter().map(|o| Frame::new(o, &o.bearing, config.image_sigma)).collect();
        let mut x = Vector6::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&Vector3::new(12.3, -4.2, 8.1));
        x.fixed_rows_mut::<3>(3).copy_from(&Vector3::new(0.01, 0.12, -0.01));
        let eq = est.run_normal_equations(&x, None).unwrap();
        let (cost, normal, rhs) = (eq.cost, eq.normal, eq.rhs);

        // The residual of frame k (age a) in any orthonormal basis across its bearing.
        let residual = |k: usize, x: &Vector6<f64>, w: &Vector3<f64>| -> Vector2<f64> {
            let a = (n - 1 - k) as f64;
            let d = x.fixed_rows::<3>(0) - a * x.fixed_rows::<3>(3) - w - frames[k].centre.coords;
            let u = frames[k].bearing;
            let e1 = u.cross(&Vector3::new(0.3, -0.5, 0.8)).normalize();
            let e2 = u.cross(&e1);
            let wv = d.normalize();
            Vector2::new(e1.dot(&wv), e2.dot(&wv))
        };
        let m = n - 1; // w_1 … w_m (ages), w_0 = 0
        let (mut r, mut j, mut g) =
            (DVector::zeros(2 * n), DMatrix::zeros(2 * n, 6), DMatrix::zeros(2 * n, 3 * m));
        let h = 1e-7;
        for k in 0..n {
            let age = n - 1 - k;
            let r0 = residual(k, &x, &Vector3::zeros());
            r.rows_mut(2 * k, 2).copy_from(&r0);
            for i in 0..6 {
                let mut xp = x;
                xp[i] += h;
                j.view_mut((2 * k, i), (2, 1)).copy_from(&((residual(k, &xp, &Vector3::zeros()) - r0) / h));
            }
            if age >= 1 {
                for i in 0..3 {
                    let mut w = Vector3::zeros();
                    w[i] = h;
                    g.view_mut((2 * k, 3 * (age - 1) + i), (2, 1))
                        .copy_from(&((residual(k, &x, &w) - r0) / h));
                }
            }
        }
        let sv2 = config.motion_jitter_sigma.powi(2);
        let k_walk = DMatrix::from_fn(3 * m, 3 * m, |p, q| {
            if p % 3 == q % 3 {
                (p / 3 + 1).min(q / 3 + 1) as f64 * sv2
            } else {
                0.0
            }
        });
        let s2 = config.image_sigma.powi(2);
        let cov = DMatrix::identity(2 * n, 2 * n) * s2 + &g * k_walk * g.transpose();
        let info = cov.try_inverse().unwrap();
        let dense_normal = j.transpose() * &info * &j;
        let dense_rhs = -(j.transpose() * &info * &r);
        let dense_cost = (r.transpose() * &info * &r)[(0, 0)];
        assert!((cost - dense_cost).abs() <= 1e-5 * dense_cost, "cost {cost} vs {dense_cost}");
        for p in 0..6 {
            assert!((rhs[p] - dense_rhs[p]).abs() <= 1e-4 * dense_rhs.amax(), "rhs {rhs} vs {dense_rhs}");
            for q in 0..6 {
                let scale = dense_normal.amax();
                assert!(
                    (normal[(p, q)] - dense_normal[(p, q)]).abs() <= 1e-5 * scale,
                    "normal ({p},{q}) {} vs {}",
                    normal[(p, q)],
                    dense_normal[(p, q)]
                );
            }
        }
        // And the walk matters here: the same frames counted as independent give more
        // information than the truth.
        let independent = j.transpose() * &j / s2;
        assert!((independent - dense_normal).amax() > 0.01 * normal.amax());
    }

    /// The bearing's information is the inverse, across the ray, of the covariance that
    /// image noise gives the bearing's direction, `σ² G Gᵀ` with `G = ∂u/∂(x, y)` (by finite
    /// differences), for points on and far off the axis of a rotated camera.
    #[test]
    fn bearing_information_inverts_the_bearing_covariance() {
        let sigma = 2e-3;
        let rotation = nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1);
        let camera = Isometry3::from_parts(Vector3::new(1.0, 2.0, 3.0).into(), rotation.into());
        let z_c = rotation * Vector3::z();
        for (x, y) in [(0.0, 0.0), (-1.9, -0.75), (0.4, 1.3), (2.5, 0.1)] {
            let bearing = |x: f64, y: f64| {
                BearingObservation::from_image(&camera, NormalizedPoint::new(x, y)).unwrap().bearing
            };
            let h = 1e-6;
            let gx = (bearing(x + h, y) - bearing(x - h, y)) / (2.0 * h);
            let gy = (bearing(x, y + h) - bearing(x, y - h)) / (2.0 * h);
            let cov = (gx * gx.transpose() + gy * gy.transpose()) * (sigma * sigma);
            let obs = BearingObservation::from_image(&camera, NormalizedPoint::new(x, y)).unwrap();
            let f = Frame::new(&obs, &z_c, sigma);
            let u = obs.bearing;
            let p_u = Matrix3::identity() - u * u.transpose();
            let omega = (p_u + f.radial * f.radial.transpose()) * f.weight;
            // A pseudo-inverse pair: Ω Σ is the projector across the ray.
            let product = omega * cov;
            assert!((product - p_u).amax() < 1e-6, "({x}, {y}): Ω Σ = {product}");
            assert!((omega * u).norm() < 1e-9 * f.weight, "({x}, {y}): Ω u = {}", omega * u);
        }
    }

    /// With bearings seen off the camera's axis (an anisotropic `Ω`), the normal equations'
    /// right-hand side is `-∇J/2` and the normal matrix `Jᵀ Ω J`, both against finite
    /// differences of the cost and of the residuals, without the walk and with a prior.
    #[test]
    fn off_axis_normal_equations_match_finite_differences() {
        let config = DepthMotionConfig { image_sigma: 2e-3, motion_jitter_sigma: 0.0, ..test_config() };
        let mut est = DepthMotionEstimator::new(config).unwrap();
        let n = 6;
        let frames: Vec<Frame> = (0..n)
            .map(|k| {
                let t = 0.25 * k as f64;
                let c = Point3::new(2.0 * t.cos(), 2.0 * t.sin(), 10.0);
                let object = Point3::new(12.0, -5.0 + 0.1 * k as f64 + 0.01 * (k % 2) as f64, 8.0);
                // The camera looks 0.3-0.8 rad away from the object.
                let off = Vector3::new(0.1 * k as f64, 0.5, -0.2);
                let axis = ((object - c).normalize() + off).normalize();
                Frame::new(&ray(c, object), &axis, config.image_sigma)
            })
            .collect();
        est.since_manoeuvre = frames.iter().copied().collect();
        let mut x = Vector6::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&Vector3::new(12.3, -4.2, 8.1));
        x.fixed_rows_mut::<3>(3).copy_from(&Vector3::new(0.01, 0.12, -0.01));
        let mut a = Matrix6::identity();
        a.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-3.0 * Matrix3::identity()));
        let prior = (a, Matrix6::identity() * 50.0, x * 1.001);
        let eq = est.run_normal_equations(&x, Some(&prior)).unwrap();
        let cost = |x: &Vector6<f64>| est.run_normal_equations(x, Some(&prior)).unwrap().cost;
        let residuals = |x: &Vector6<f64>| -> Vec<Vector3<f64>> {
            frames
                .iter()
                .enumerate()
                .map(|(k, f)| {
                    let age = (n - 1 - k) as f64;
                    let d = x.fixed_rows::<3>(0) - age * x.fixed_rows::<3>(3) - f.centre.coords;
                    let w = d.normalize();
                    w - f.bearing * f.bearing.dot(&w)
                })
                .collect()
        };
        let h = 1e-6;
        let mut normal = a.transpose() * prior.1 * a;
        let mut jac: Vec<SMatrix<f64, 3, 6>> = vec![SMatrix::zeros(); n];
        for i in 0..6 {
            let mut e = Vector6::zeros();
            e[i] = h;
            let g = (cost(&(x + e)) - cost(&(x - e))) / (2.0 * h);
            assert!(
                (-g / 2.0 - eq.rhs[i]).abs() <= 1e-5 * eq.rhs.amax(),
                "rhs {i}: {} vs {}",
                -g / 2.0,
                eq.rhs[i]
            );
            let (rp, rm) = (residuals(&(x + e)), residuals(&(x - e)));
            for k in 0..n {
                jac[k].set_column(i, &((rp[k] - rm[k]) / (2.0 * h)));
            }
        }
        for (k, f) in frames.iter().enumerate() {
            let p_u = Matrix3::identity() - f.bearing * f.bearing.transpose();
            let omega = (p_u + f.radial * f.radial.transpose()) * f.weight;
            normal += jac[k].transpose() * omega * jac[k];
        }
        assert!((normal - eq.normal).amax() <= 1e-5 * eq.normal.amax(), "{normal} vs {}", eq.normal);
    }

    #[test]
    fn refuses_bad_windows() {
        let o = ray(Point3::origin(), Point3::new(1.0, 0.0, 0.0));
        assert!(bearing_window_least_squares(&[o, o], &[1.0, 1.0]).is_err());
        assert!(bearing_window_least_squares(&[o, o, o], &[1.0, 1.0]).is_err());
        assert!(bearing_window_least_squares(&[o, o, o], &[1.0, 0.0, 1.0]).is_err());
        let bad = BearingObservation { centre: Point3::new(f64::NAN, 0.0, 0.0), bearing: Vector3::x() };
        assert!(bearing_window_least_squares(&[o, o, bad], &[1.0; 3]).is_err());
        let cfg = DepthMotionConfig { window: 2, ..test_config() };
        assert!(DepthMotionEstimator::new(cfg).is_err());
        let cfg = DepthMotionConfig { depth_min: 5.0, depth_max: 1.0, ..test_config() };
        assert!(DepthMotionEstimator::new(cfg).is_err());
    }

    pub(crate) fn test_config() -> DepthMotionConfig {
        DepthMotionConfig {
            window: 10,
            image_sigma: 0.0,
            motion_jitter_sigma: 5.8e-4,
            motion_change_sigma: 7e-3,
            depth_min: 0.5,
            depth_max: 100.0,
            prior_depth: 1.0,
            max_relative_range_sigma: 0.5,
            max_motion_sigma: 1.0,
            motion_jump_sigma: 0.1,
            image_motion: ImageMotionMode::Fused,
            overlap_inflation: true,
            structure: EstimatorStructure::BearingFilter,
            hold_unobservable_depth: true,
            relinearize_run: true,
        }
    }
}
