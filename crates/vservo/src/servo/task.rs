//! The image-based servo task: stacked features, their interaction matrix, the robot's
//! Jacobian, and the law `q̇ = -λ J⁺ e - J⁺ ∂ê/∂t`.

use nalgebra::{Const, DMatrix, DVector, Dyn, OMatrix, SMatrix, SVector};

use super::compensation::MotionCompensation;
use super::gain::Gain;
use crate::error::{finite, Error, Result};
use crate::feature::{InteractionMatrix, VisualFeature};
use crate::robot::{rate_scale, Robot, StepReport};

/// A task Jacobian `J = L c_J_q`: `k` rows (features), `N` columns (joints).
pub type TaskJacobian<const N: usize> = OMatrix<f64, Dyn, Const<N>>;

/// How the task forms the interaction matrix it inverts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InteractionMatrixChoice {
    /// `L(s, Z)`: at the current features with their current depths, every step.
    Current,
    /// `L* = L(s*, Z*)`: at the desired features with their depths, computed once.
    Desired,
    /// `(L + L*) / 2`, as ViSP's `MEAN` with `PSEUDO_INVERSE`.
    Mean,
}

/// Why a step did what it did, returned with every command.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostics<const N: usize> {
    /// Steps computed so far, this one included (1 for the first).
    pub iteration: u64,
    /// The stacked error `e = s - s*`.
    pub error: DVector<f64>,
    /// `||e||²`, ViSP's `getError().sumSquare()`.
    pub error_squared_norm: f64,
    /// `||e||`.
    pub error_norm: f64,
    /// The singular values of `J`, largest first.
    pub singular_values: Vec<f64>,
    /// The rank of `J`: singular values above the threshold times the largest.
    pub rank: usize,
    /// `rank < min(k, N)`: `J` lost rank, so the pseudo-inverse dropped directions and the
    /// task cannot be fully regulated (the command is still the least-squares one).
    pub rank_deficient: bool,
    /// The gain `λ` used, `λ(||J⁺ e||∞)` for an adaptive gain.
    pub gain: f64,
    /// `∂ê/∂t` used by the motion compensation (`None` without one, or at its first step).
    pub error_rate_estimate: Option<DVector<f64>>,
    /// The command before the task's rate limits.
    pub unsaturated_command: SVector<f64, N>,
    /// The factor in `(0, 1]` that scaled the whole command (1 when no limit acted).
    pub command_scale: f64,
    /// The components over their limit (ViSP's "Excess velocity ... axis nr. i").
    pub saturated_axes: [bool; N],
}

impl<const N: usize> Diagnostics<N> {
    /// Whether the task's rate limits acted.
    pub fn saturated(&self) -> bool {
        self.command_scale < 1.0
    }
}

/// A command and its diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlStep<const N: usize> {
    /// The joint rates `q̇` (for a free camera, its twist `(v, ω)` in the camera frame).
    pub command: SVector<f64, N>,
    /// Why.
    pub diagnostics: Diagnostics<N>,
}

#[derive(Debug, Clone)]
struct Previous<const N: usize> {
    error: DVector<f64>,
    jacobian: TaskJacobian<N>,
    applied: SVector<f64, N>,
}

/// An image-based visual servo task for a robot with `N` joints.
///
/// The task owns the desired features `s*` and the current ones `s` (set each step by the
/// caller from its measurements). Each [`compute_control`](Self::compute_control):
///
/// ```text
/// e  = s - s*                                   (stacked, k components)
/// L  = L(s, Z) | L(s*, Z*) | (L(s, Z) + L(s*, Z*)) / 2          (k × 6)
/// J  = L c_J_q                                  (k × N; c_J_q = I6 for a free camera)
/// q̇  = -λ(||J⁺ e||∞) J⁺ e  -  J⁺ ∂ê/∂t
/// ```
///
/// `J⁺` is the SVD pseudo-inverse, singular values under `threshold · σmax` taken as zero
/// (ViSP's rule, threshold `1e-6` by default). ViSP's `vpServo` computes the same command
/// (for `EYEINHAND_L_cVe_eJe` with `PSEUDO_INVERSE`); `∂ê/∂t` comes from an optional
/// [`MotionCompensation`]. Optional rate limits scale the whole command (direction kept);
/// give the robot's own limits (for [`FreeCamera`](crate::robot::FreeCamera), 1 m/s and
/// 90°/s) so that the diagnostics show what the robot will do.
///
/// ```
/// use nalgebra::{Isometry3, Matrix6, Point3};
/// use vservo::servo::{project_points, Gain, InteractionMatrixChoice, ServoTask};
/// let object = [Point3::new(0.0, 0.0, 0.0)];
/// let desired = project_points(&Isometry3::translation(0.0, 0.0, 1.0), &object).unwrap();
/// let mut task = ServoTask::<_, 6>::new(desired, InteractionMatrixChoice::Desired, Gain::constant(1.0).unwrap()).unwrap();
/// task.set_features(project_points(&Isometry3::translation(0.1, 0.2, 2.0), &object).unwrap()).unwrap();
/// let step = task.compute_control(&Matrix6::identity()).unwrap();
/// assert!((step.diagnostics.error_squared_norm - 0.0125).abs() < 1e-15);
/// assert!((step.command[0] - 0.025).abs() < 1e-15); // ViSP's first command
/// ```
pub struct ServoTask<F: VisualFeature, const N: usize> {
    desired: Vec<F>,
    current: Vec<F>,
    choice: InteractionMatrixChoice,
    gain: Gain,
    threshold: f64,
    limits: Option<SVector<f64, N>>,
    desired_interaction: Option<InteractionMatrix>,
    compensation: Option<MotionCompensation>,
    previous: Option<Previous<N>>,
    iteration: u64,
}

impl<F: VisualFeature + std::fmt::Debug, const N: usize> std::fmt::Debug for ServoTask<F, N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServoTask")
            .field("desired", &self.desired)
            .field("current", &self.current)
            .field("choice", &self.choice)
            .field("gain", &self.gain)
            .field("threshold", &self.threshold)
            .field("limits", &self.limits)
            .field("compensation", &self.compensation)
            .field("iteration", &self.iteration)
            .finish()
    }
}

fn stack<'a, F: VisualFeature + 'a>(
    features: impl IntoIterator<Item = &'a F>,
    k: usize,
) -> Result<InteractionMatrix> {
    let mut l = InteractionMatrix::zeros(k);
    let mut row = 0;
    for f in features {
        let lf = f.interaction_matrix()?;
        if row + lf.nrows() > k || lf.iter().any(|x| !x.is_finite()) {
            return Err(Error::Estimation(
                "feature interaction matrix of the wrong size or not finite".into(),
            ));
        }
        l.rows_mut(row, lf.nrows()).copy_from(&lf);
        row += lf.nrows();
    }
    Ok(l)
}

impl<F: VisualFeature, const N: usize> ServoTask<F, N> {
    /// A task regulating features to `desired` (at least one feature), with the given
    /// interaction matrix choice and gain. With [`InteractionMatrixChoice::Desired`] or
    /// [`Mean`](InteractionMatrixChoice::Mean), `L*` is computed here, once, so a desired
    /// depth at or behind the camera is refused now.
    pub fn new(desired: Vec<F>, choice: InteractionMatrixChoice, gain: Gain) -> Result<Self> {
        let mut task = Self {
            desired: Vec::new(),
            current: Vec::new(),
            choice,
            gain,
            threshold: 1e-6,
            limits: None,
            desired_interaction: None,
            compensation: None,
            previous: None,
            iteration: 0,
        };
        task.set_desired_features(desired)?;
        Ok(task)
    }

    /// Sets the pseudo-inverse threshold (relative to the largest singular value, in
    /// `[0, 1)`; default `1e-6`, ViSP's).
    pub fn with_pseudo_inverse_threshold(mut self, threshold: f64) -> Result<Self> {
        if !(threshold.is_finite() && (0.0..1.0).contains(&threshold)) {
            return Err(Error::InvalidParameter {
                name: "pseudo-inverse threshold",
                value: threshold,
                allowed: "in [0, 1)",
            });
        }
        self.threshold = threshold;
        Ok(self)
    }

    /// Limits each command component to `|q̇_i| <= limits_i` by scaling the whole command.
    pub fn with_command_limits(mut self, limits: SVector<f64, N>) -> Result<Self> {
        for l in limits.iter() {
            crate::error::positive("command limit", *l)?;
        }
        self.limits = Some(limits);
        Ok(self)
    }

    /// Adds the motion-compensation term `-J⁺ ∂ê/∂t`, `∂ê/∂t` from `compensation`.
    pub fn with_motion_compensation(mut self, compensation: MotionCompensation) -> Self {
        self.compensation = Some(compensation);
        self
    }

    /// Replaces the desired features (their number may change: a task on `N` points
    /// whose `N` varies). Forgets the current features and the compensation's history.
    pub fn set_desired_features(&mut self, desired: Vec<F>) -> Result<()> {
        if desired.is_empty() {
            return Err(Error::SizeMismatch {
                what: "desired features",
                expected: "at least one".into(),
                got: "0".into(),
            });
        }
        for f in &desired {
            f.validate()?;
        }
        let k = desired.iter().map(|f| f.dimension()).sum();
        self.desired_interaction = match self.choice {
            InteractionMatrixChoice::Current => None,
            _ => Some(stack(&desired, k)?),
        };
        self.desired = desired;
        self.current.clear();
        self.previous = None;
        if let Some(c) = self.compensation.as_mut() {
            c.reset();
        }
        Ok(())
    }

    /// Sets the current features, one for each desired feature, in the same order and of
    /// the same dimensions; refuses invalid ones (a point at or behind the camera).
    pub fn set_features(&mut self, current: Vec<F>) -> Result<()> {
        if current.len() != self.desired.len() {
            return Err(Error::SizeMismatch {
                what: "current features",
                expected: self.desired.len().to_string(),
                got: current.len().to_string(),
            });
        }
        for (c, d) in current.iter().zip(&self.desired) {
            if c.dimension() != d.dimension() {
                return Err(Error::SizeMismatch {
                    what: "feature dimension",
                    expected: d.dimension().to_string(),
                    got: c.dimension().to_string(),
                });
            }
            c.validate()?;
        }
        self.current = current;
        Ok(())
    }

    /// The desired features `s*`.
    pub fn desired_features(&self) -> &[F] {
        &self.desired
    }
    /// The current features `s` (empty before the first [`set_features`](Self::set_features)).
    pub fn features(&self) -> &[F] {
        &self.current
    }
    /// The interaction matrix choice.
    pub fn interaction_choice(&self) -> InteractionMatrixChoice {
        self.choice
    }
    /// The gain.
    pub fn gain(&self) -> Gain {
        self.gain
    }
    /// The task's dimension `k`.
    pub fn dimension(&self) -> usize {
        self.desired.iter().map(|f| f.dimension()).sum()
    }
    /// Steps computed so far.
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// The stacked error `e = s - s*` of the current features.
    pub fn error(&self) -> Result<DVector<f64>> {
        if self.current.is_empty() {
            return Err(Error::SizeMismatch {
                what: "current features",
                expected: self.desired.len().to_string(),
                got: "none set".into(),
            });
        }
        let k = self.dimension();
        let mut e = DVector::zeros(k);
        let mut row = 0;
        for (c, d) in self.current.iter().zip(&self.desired) {
            let ef = c.error(d)?;
            e.rows_mut(row, ef.len()).copy_from(&ef);
            row += ef.len();
        }
        for x in e.iter() {
            finite("feature error", *x)?;
        }
        Ok(e)
    }

    /// The interaction matrix the law inverts, by the task's choice.
    pub fn interaction_matrix(&self) -> Result<InteractionMatrix> {
        let k = self.dimension();
        let desired = || {
            self.desired_interaction
                .clone()
                .ok_or_else(|| Error::Estimation("desired interaction matrix missing".into()))
        };
        match self.choice {
            InteractionMatrixChoice::Desired => desired(),
            InteractionMatrixChoice::Current => {
                self.error()?; // current features set
                stack(&self.current, k)
            }
            InteractionMatrixChoice::Mean => {
                self.error()?;
                Ok((stack(&self.current, k)? + desired()?) * 0.5)
            }
        }
    }

    /// Tells the task the joint rates the robot actually applied after the last command
    /// (when the robot saturated it further); the motion compensation needs them.
    pub fn record_applied(&mut self, applied: &SVector<f64, N>) {
        if let Some(p) = self.previous.as_mut() {
            p.applied = *applied;
        }
    }

    /// One step of the law for a robot with camera Jacobian `c_J_q` (6×N, twist in the
    /// camera frame): see the type's documentation. Errors: features not set, a depth at or
    /// behind the camera, non-finite input, `J = 0`. Rank loss is flagged in the
    /// diagnostics, not refused.
    pub fn compute_control(&mut self, c_j_q: &SMatrix<f64, 6, N>) -> Result<ControlStep<N>> {
        for x in c_j_q.iter() {
            finite("camera Jacobian", *x)?;
        }
        let e = self.error()?;
        let k = e.len();
        let l = self.interaction_matrix()?;
        let j: TaskJacobian<N> = &l * c_j_q;

        // SVD pseudo-inverse J⁺ = V Σ⁺ Uᵀ, dropping singular values under threshold σmax.
        let svd = DMatrix::from_column_slice(k, N, j.as_slice()).svd(true, true);
        let (u, v_t) = match (&svd.u, &svd.v_t) {
            (Some(u), Some(v_t)) => (u, v_t),
            _ => return Err(Error::Singular { what: "task Jacobian J", detail: "SVD failed".into() }),
        };
        let sigma = &svd.singular_values;
        let smax = sigma.max();
        if !(smax.is_finite() && smax > 0.0) {
            return Err(Error::Singular {
                what: "task Jacobian J",
                detail: format!("largest singular value {smax}"),
            });
        }
        let cut = self.threshold * smax;
        let mut pinv = DMatrix::<f64>::zeros(N, k);
        let mut rank = 0;
        for (i, &s) in sigma.iter().enumerate() {
            if s > cut {
                rank += 1;
                pinv += v_t.row(i).transpose() * (u.column(i).transpose() / s);
            }
        }
        let mut singular_values: Vec<f64> = sigma.iter().copied().collect();
        singular_values.sort_by(|a, b| b.total_cmp(a));

        let e1 = &pinv * &e;
        let x = e1.amax();
        let lambda = self.gain.value(x);
        let mut command: SVector<f64, N> = SVector::from_iterator(e1.iter().map(|v| -lambda * v));

        let mut error_rate_estimate = None;
        if let (Some(comp), Some(prev)) = (self.compensation.as_mut(), self.previous.as_ref()) {
            if prev.error.len() == k {
                let measured = (&e - &prev.error) / comp.dt() - &prev.jacobian * prev.applied;
                let rate = comp.filter(&measured)?;
                let term = &pinv * &rate;
                command -= SVector::<f64, N>::from_iterator(term.iter().copied());
                error_rate_estimate = Some(rate);
            }
        }
        for v in command.iter() {
            finite("command", *v)?;
        }

        let unsaturated_command = command;
        let mut saturated_axes = [false; N];
        let mut command_scale = 1.0;
        if let Some(limits) = self.limits.as_ref() {
            for i in 0..N {
                saturated_axes[i] = command[i].abs() > limits[i];
            }
            command_scale = rate_scale(&command, limits);
            command *= command_scale;
        }

        self.iteration += 1;
        let error_squared_norm = e.norm_squared();
        self.previous = Some(Previous { error: e.clone(), jacobian: j, applied: command });
        Ok(ControlStep {
            command,
            diagnostics: Diagnostics {
                iteration: self.iteration,
                error_norm: error_squared_norm.sqrt(),
                error_squared_norm,
                error: e,
                rank_deficient: rank < k.min(N),
                rank,
                singular_values,
                gain: lambda,
                error_rate_estimate,
                unsaturated_command,
                command_scale,
                saturated_axes,
            },
        })
    }

    /// Computes the command with the robot's Jacobian and applies it for `dt` seconds;
    /// returns the step and what the robot did (its own saturation), which the task also
    /// records for its motion compensation.
    pub fn step<R: Robot<N>>(&mut self, robot: &mut R, dt: f64) -> Result<(ControlStep<N>, StepReport<N>)> {
        let control = self.compute_control(&robot.camera_jacobian())?;
        let report = robot.step(&control.command, dt)?;
        self.record_applied(&report.applied);
        Ok((control, report))
    }
}
