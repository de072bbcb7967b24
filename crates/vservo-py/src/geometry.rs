//! Geometry, estimation and control: the interaction matrix of a point, the robots (free
//! camera, pan-tilt head) with their Jacobians, the image-based servo task, the
//! coloured-noise Kalman filters and paper 000's distance-and-motion estimator.

use nalgebra::Vector2;
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use vservo::camera::NormalizedPoint;
use vservo::estimation::depth_motion::EstimatorStructure;
use vservo::estimation::{
    ColoredNoiseAccelerationFilter, ColoredNoiseVelocityFilter, DepthMotionConfig, DepthMotionEstimate,
    DepthMotionEstimator, ImageMotionMode, SignalFilter,
};
use vservo::feature::PointFeature;
use vservo::pose::Twist;
use vservo::robot::{FreeCamera, PanTiltHead, Robot};
use vservo::servo::{ControlStep, Gain, InteractionMatrixChoice, ServoTask};

use crate::arrays::{matrix, matrix_out, pose, pose_out, vector, vector_out};
use crate::errors::OrPyErr;

type Like1<'py> = PyArrayLike1<'py, f64, AllowTypeChange>;
type Like2<'py> = PyArrayLike2<'py, f64, AllowTypeChange>;

fn point(x: f64, y: f64) -> NormalizedPoint {
    NormalizedPoint { x, y }
}

/// The interaction matrix `L` (2×6) of the normalized image point `(x, y)` at depth `Z`:
/// `ṡ = L v` for the camera twist `v = (vx, vy, vz, ωx, ωy, ωz)`.
#[pyfunction]
pub fn interaction_matrix<'py>(
    py: Python<'py>,
    x: f64,
    y: f64,
    depth: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let l = vservo::feature::point::interaction_matrix(point(x, y), depth).py_err()?;
    Ok(matrix_out(py, &l))
}

/// A pan-tilt head (SPEC section 3): pan `q1` about the base's vertical axis, tilt `q2`,
/// the camera mounted at offset `(0, 0, L2)` on the tilt axis, `L1` from pan to tilt.
#[pyclass(name = "PanTiltHead", module = "vservo")]
#[derive(Clone)]
pub struct PyPanTiltHead {
    inner: PanTiltHead,
}

impl PyPanTiltHead {
    fn q_or_current(&self, q: Option<Like1<'_>>) -> PyResult<Vector2<f64>> {
        match q {
            Some(q) => vector::<2>(&q, "q"),
            None => Ok(self.inner.joint_positions()),
        }
    }
}

#[pymethods]
impl PyPanTiltHead {
    #[new]
    #[pyo3(signature = (l1, l2, joint_limits = None, rate_limits = None, q = None))]
    fn new(
        l1: f64,
        l2: f64,
        joint_limits: Option<(Like1<'_>, Like1<'_>)>,
        rate_limits: Option<Like1<'_>>,
        q: Option<Like1<'_>>,
    ) -> PyResult<Self> {
        let mut inner = PanTiltHead::new(l1, l2).py_err()?;
        if let Some((lo, hi)) = joint_limits {
            inner = inner
                .with_joint_limits(vector::<2>(&lo, "joint_limits[0]")?, vector::<2>(&hi, "joint_limits[1]")?)
                .py_err()?;
        }
        if let Some(r) = rate_limits {
            inner = inner.with_rate_limits(vector::<2>(&r, "rate_limits")?).py_err()?;
        }
        if let Some(q) = q {
            inner.set_joint_positions(vector::<2>(&q, "q")?).py_err()?;
        }
        Ok(Self { inner })
    }
    /// The joint positions `(q1, q2)`, radians.
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector_out(py, self.inner.joint_positions().iter().copied())
    }
    #[setter]
    fn set_q(&mut self, q: Like1<'_>) -> PyResult<()> {
        self.inner.set_joint_positions(vector::<2>(&q, "q")?).py_err()
    }
    /// `L1`, pan axis to tilt axis.
    #[getter]
    fn l1(&self) -> f64 {
        self.inner.l1()
    }
    /// The camera's offset on the tilt axis (`(0, 0, L2)` by default).
    #[getter]
    fn mount_offset<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector_out(py, self.inner.mount_offset().iter().copied())
    }
    /// The camera pose in the base frame, `b_M_c`, 4×4, at `q` (default: the current joints).
    #[pyo3(signature = (q = None))]
    fn camera_pose<'py>(&self, py: Python<'py>, q: Option<Like1<'_>>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(pose_out(py, &self.inner.camera_pose_at(&self.q_or_current(q)?)))
    }
    /// The camera Jacobian `c_J_q` (6×2): the camera twist (camera frame) per joint rate.
    #[pyo3(signature = (q = None))]
    fn camera_jacobian<'py>(
        &self,
        py: Python<'py>,
        q: Option<Like1<'_>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(matrix_out(py, &self.inner.camera_jacobian_at(&self.q_or_current(q)?)))
    }
    /// `Lq = L(x, y, Z) c_J_q` (2×2): the image motion of the point per joint rate.
    #[pyo3(signature = (x, y, depth, q = None))]
    fn point_jacobian<'py>(
        &self,
        py: Python<'py>,
        x: f64,
        y: f64,
        depth: f64,
        q: Option<Like1<'_>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = self.q_or_current(q)?;
        Ok(matrix_out(py, &self.inner.point_jacobian(&q, point(x, y), depth).py_err()?))
    }
    /// `Lq⁻¹`, or `SingularError` near the head's singularity.
    #[pyo3(signature = (x, y, depth, q = None))]
    fn point_jacobian_inverse<'py>(
        &self,
        py: Python<'py>,
        x: f64,
        y: f64,
        depth: f64,
        q: Option<Like1<'_>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = self.q_or_current(q)?;
        Ok(matrix_out(py, &self.inner.point_jacobian_inverse(&q, point(x, y), depth).py_err()?))
    }
    /// Applies the joint rates `(q̇1, q̇2)` for `dt` s (after the rate and joint limits);
    /// returns the rates applied.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        rates: Like1<'_>,
        dt: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let report = self.inner.step(&vector::<2>(&rates, "rates")?, dt).py_err()?;
        Ok(vector_out(py, report.applied.iter().copied()))
    }
    fn __repr__(&self) -> String {
        let q = self.inner.joint_positions();
        let o = self.inner.mount_offset();
        format!("PanTiltHead(l1={}, l2={}, q=[{}, {}])", self.inner.l1(), o.z, q[0], q[1])
    }
}

/// A camera moved freely by a twist (6 "joints"): ViSP's `vpSimulatorCamera`.
#[pyclass(name = "FreeCamera", module = "vservo")]
#[derive(Clone)]
pub struct PyFreeCamera {
    inner: FreeCamera,
}

#[pymethods]
impl PyFreeCamera {
    #[new]
    #[pyo3(signature = (pose = None, max_linear = 1.0, max_angular = std::f64::consts::FRAC_PI_2))]
    fn new(pose: Option<Like2<'_>>, max_linear: f64, max_angular: f64) -> PyResult<Self> {
        let p = match pose {
            Some(p) => crate::arrays::pose(&p, "pose")?,
            None => nalgebra::Isometry3::identity(),
        };
        Ok(Self { inner: FreeCamera::new(p).with_limits(max_linear, max_angular).py_err()? })
    }
    /// The camera pose in the world, `w_M_c`, 4×4.
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        pose_out(py, &self.inner.camera_pose())
    }
    #[setter]
    fn set_pose(&mut self, p: Like2<'_>) -> PyResult<()> {
        self.inner.set_camera_pose(pose(&p, "pose")?);
        Ok(())
    }
    /// The camera Jacobian: the 6×6 identity (the joints are the twist).
    fn camera_jacobian<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.inner.camera_jacobian())
    }
    /// Applies the twist `(vx, vy, vz, ωx, ωy, ωz)` (camera frame) for `dt` s, after the
    /// limits; returns the twist applied.
    fn apply_twist<'py>(
        &mut self,
        py: Python<'py>,
        twist: Like1<'_>,
        dt: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let t = Twist::from_vector(&vector::<6>(&twist, "twist")?);
        let report = self.inner.apply_twist(&t, dt).py_err()?;
        Ok(vector_out(py, report.applied.iter().copied()))
    }
    fn __repr__(&self) -> String {
        let t = self.inner.camera_pose().translation.vector;
        format!("FreeCamera(position=[{}, {}, {}])", t.x, t.y, t.z)
    }
}

/// The point features `(x, y)` at depths `Z` from `(n, 2)` and `(n,)` arrays.
fn features(points: &Like2<'_>, depths: &Like1<'_>, what: &str) -> PyResult<Vec<PointFeature>> {
    let p = points.as_array();
    let z = depths.as_array();
    if p.ndim() != 2 || p.shape()[1] != 2 {
        return Err(PyValueError::new_err(format!(
            "{what} points: expected shape (n, 2), got {:?}",
            p.shape()
        )));
    }
    if z.len() != p.shape()[0] {
        return Err(PyValueError::new_err(format!(
            "{what} depths: expected {} values (one a point), got {}",
            p.shape()[0],
            z.len()
        )));
    }
    (0..z.len()).map(|i| PointFeature::new(point(p[[i, 0]], p[[i, 1]]), z[i]).py_err()).collect()
}

enum Task {
    FreeCamera(ServoTask<PointFeature, 6>),
    PanTilt(ServoTask<PointFeature, 2>),
}

/// Runs `$body` with `$t` bound to the task whatever its number of joints.
macro_rules! with_task {
    ($task:expr, $t:ident => $body:expr) => {
        match $task {
            Task::FreeCamera($t) => $body,
            Task::PanTilt($t) => $body,
        }
    };
}

/// One step of the servo law: the command and why.
#[pyclass(name = "ControlStep", module = "vservo", frozen, get_all)]
pub struct PyControlStep {
    /// The joint-rate command (the twist for a free camera), after the task's own limits.
    command: Py<PyArray1<f64>>,
    /// The task error `e = s - s*` (stacked `(x, y)`).
    error: Py<PyArray1<f64>>,
    /// `‖e‖`.
    error_norm: f64,
    /// Rank of the task Jacobian `J = L c_J_q`.
    rank: usize,
    /// The gain `λ` used.
    gain: f64,
    /// Singular values of `J`, largest first.
    singular_values: Vec<f64>,
    /// The factor the task's limits scaled the command by (1: not saturated).
    command_scale: f64,
    /// Steps computed so far.
    iteration: u64,
}

#[pymethods]
impl PyControlStep {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "ControlStep(iteration={}, error_norm={:.6e}, command={}, rank={})",
            self.iteration,
            self.error_norm,
            self.command.bind(py).repr().map(|r| r.to_string()).unwrap_or_default(),
            self.rank
        )
    }
}

fn control_step<const N: usize>(py: Python<'_>, s: &ControlStep<N>) -> PyControlStep {
    let d = &s.diagnostics;
    PyControlStep {
        command: vector_out(py, s.command.iter().copied()).unbind(),
        error: vector_out(py, d.error.iter().copied()).unbind(),
        error_norm: d.error_norm,
        rank: d.rank,
        gain: d.gain,
        singular_values: d.singular_values.clone(),
        command_scale: d.command_scale,
        iteration: d.iteration,
    }
}

/// The image-based visual servo task on point features, for a free camera (`dof=6`, the
/// command a twist) or a pan-tilt head (`dof=2`, the command the joint rates).
#[pyclass(name = "ServoTask", module = "vservo")]
pub struct PyServoTask {
    // A mutex only to make the class `Sync` (the motion-compensation filters are `Send`
    // only); every method holds `&mut self` anyway.
    task: std::sync::Mutex<Task>,
}

impl PyServoTask {
    fn task(&mut self) -> &mut Task {
        // A poisoned lock only means a panic in another call; the task itself is still whole.
        match self.task.get_mut() {
            Ok(t) => t,
            Err(poisoned) => poisoned.into_inner(),
        }
    }
}

#[pymethods]
impl PyServoTask {
    #[new]
    #[pyo3(signature = (desired_points, desired_depths, interaction = "desired", gain = 0.5, adaptive_gain = None, dof = 6, command_limits = None))]
    fn new(
        desired_points: Like2<'_>,
        desired_depths: Like1<'_>,
        interaction: &str,
        gain: f64,
        adaptive_gain: Option<(f64, f64, f64)>,
        dof: usize,
        command_limits: Option<Like1<'_>>,
    ) -> PyResult<Self> {
        let desired = features(&desired_points, &desired_depths, "desired")?;
        let choice = match interaction {
            "current" => InteractionMatrixChoice::Current,
            "desired" => InteractionMatrixChoice::Desired,
            "mean" => InteractionMatrixChoice::Mean,
            other => {
                return Err(PyValueError::new_err(format!(
                    "interaction: expected \"current\", \"desired\" or \"mean\", got {other:?}"
                )))
            }
        };
        let gain = match adaptive_gain {
            Some((l0, linf, slope)) => Gain::adaptive(l0, linf, slope),
            None => Gain::constant(gain),
        }
        .py_err()?;
        let task = match dof {
            6 => {
                let mut t = ServoTask::<PointFeature, 6>::new(desired, choice, gain).py_err()?;
                if let Some(l) = command_limits {
                    t = t.with_command_limits(vector::<6>(&l, "command_limits")?).py_err()?;
                }
                Task::FreeCamera(t)
            }
            2 => {
                let mut t = ServoTask::<PointFeature, 2>::new(desired, choice, gain).py_err()?;
                if let Some(l) = command_limits {
                    t = t.with_command_limits(vector::<2>(&l, "command_limits")?).py_err()?;
                }
                Task::PanTilt(t)
            }
            other => {
                return Err(PyValueError::new_err(format!(
                    "dof: expected 6 (free camera) or 2 (pan-tilt head), got {other}"
                )))
            }
        };
        Ok(Self { task: std::sync::Mutex::new(task) })
    }

    /// The number of joints the command is for (6 or 2).
    #[getter]
    fn dof(&mut self) -> usize {
        match self.task() {
            Task::FreeCamera(_) => 6,
            Task::PanTilt(_) => 2,
        }
    }

    /// Sets the current features: `(n, 2)` normalized points and their `(n,)` depths.
    fn set_features(&mut self, points: Like2<'_>, depths: Like1<'_>) -> PyResult<()> {
        let current = features(&points, &depths, "current")?;
        with_task!(self.task(), t => t.set_features(current).py_err())
    }

    /// The error `e = s - s*`, stacked.
    fn error<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let e = with_task!(self.task(), t => t.error().py_err()?);
        Ok(vector_out(py, e.iter().copied()))
    }

    /// The interaction matrix the task inverts (`2n × 6`).
    fn interaction_matrix<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let l = with_task!(self.task(), t => t.interaction_matrix().py_err()?);
        let a = numpy::ndarray::Array2::from_shape_fn((l.nrows(), 6), |(i, j)| l[(i, j)]);
        Ok(numpy::IntoPyArray::into_pyarray(a, py))
    }

    /// One step of the law with the camera Jacobian `c_J_q` (6×dof): the command, not applied.
    fn compute_control(&mut self, py: Python<'_>, jacobian: Like2<'_>) -> PyResult<PyControlStep> {
        match self.task() {
            Task::FreeCamera(t) => {
                let j = matrix::<6, 6>(&jacobian, "jacobian")?;
                Ok(control_step(py, &t.compute_control(&j).py_err()?))
            }
            Task::PanTilt(t) => {
                let j = matrix::<6, 2>(&jacobian, "jacobian")?;
                Ok(control_step(py, &t.compute_control(&j).py_err()?))
            }
        }
    }

    /// Computes the command with `robot`'s Jacobian and applies it for `dt` s: a
    /// `FreeCamera` for a 6-dof task, a `PanTiltHead` for a 2-dof one.
    fn step(&mut self, py: Python<'_>, robot: &Bound<'_, PyAny>, dt: f64) -> PyResult<PyControlStep> {
        match self.task() {
            Task::FreeCamera(t) => {
                let mut cam = robot
                    .cast::<PyFreeCamera>()
                    .map_err(|_| PyTypeError::new_err("robot: a 6-dof task steps a vservo.FreeCamera"))?
                    .borrow_mut();
                let (step, _) = t.step(&mut cam.inner, dt).py_err()?;
                Ok(control_step(py, &step))
            }
            Task::PanTilt(t) => {
                let mut head = robot
                    .cast::<PyPanTiltHead>()
                    .map_err(|_| PyTypeError::new_err("robot: a 2-dof task steps a vservo.PanTiltHead"))?
                    .borrow_mut();
                let (step, _) = t.step(&mut head.inner, dt).py_err()?;
                Ok(control_step(py, &step))
            }
        }
    }

    fn __repr__(&mut self) -> String {
        let (n, it, choice) =
            with_task!(self.task(), t => (t.desired_features().len(), t.iteration(), t.interaction_choice()));
        format!("ServoTask(points={n}, dof={}, interaction={choice:?}, iteration={it})", self.dof())
    }
}

fn filter_many<'py>(
    py: Python<'py>,
    f: &mut dyn SignalFilter,
    z: Like1<'_>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let z = z.as_array();
    let out: Vec<f64> = z.iter().map(|&v| f.filter(v)).collect::<vservo::Result<_>>().py_err()?;
    Ok(PyArray1::from_vec(py, out))
}

/// Crétual & Chaumette's filter on a signal: constant acceleration with coloured noise
/// (ViSP's `stateConstAccWithColoredNoise_MeasureVel`), state `(v, ν, a)`.
#[pyclass(name = "ColoredNoiseAccelerationFilter", module = "vservo")]
pub struct PyColoredNoiseAccelerationFilter {
    inner: ColoredNoiseAccelerationFilter,
}

#[pymethods]
impl PyColoredNoiseAccelerationFilter {
    #[new]
    #[pyo3(signature = (rho, dt, sigma_r2, sigma_q1_2, sigma_q2_2))]
    fn new(rho: f64, dt: f64, sigma_r2: f64, sigma_q1_2: f64, sigma_q2_2: f64) -> PyResult<Self> {
        Ok(Self {
            inner: ColoredNoiseAccelerationFilter::new(rho, dt, sigma_r2, sigma_q1_2, sigma_q2_2).py_err()?,
        })
    }
    /// Feeds one measurement; returns the filtered signal.
    fn filter(&mut self, measurement: f64) -> PyResult<f64> {
        self.inner.filter(measurement).py_err()
    }
    /// Feeds every measurement of a 1-D array in turn; returns the filtered signals.
    fn filter_many<'py>(
        &mut self,
        py: Python<'py>,
        measurements: Like1<'_>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        filter_many(py, &mut self.inner, measurements)
    }
    /// The one-step prediction of the signal.
    #[getter]
    fn predicted(&self) -> f64 {
        self.inner.predicted()
    }
    /// The filtered state `(v, ν, a)`.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector_out(py, self.inner.state().iter().copied())
    }
    /// Forgets everything.
    fn reset(&mut self) {
        self.inner.reset()
    }
    fn __repr__(&self) -> String {
        let s = self.inner.state();
        format!("ColoredNoiseAccelerationFilter(state=[{}, {}, {}])", s[0], s[1], s[2])
    }
}

/// The same model without the rate: coloured noise on a constant signal, state `(v, ν)`.
#[pyclass(name = "ColoredNoiseVelocityFilter", module = "vservo")]
pub struct PyColoredNoiseVelocityFilter {
    inner: ColoredNoiseVelocityFilter,
}

#[pymethods]
impl PyColoredNoiseVelocityFilter {
    #[new]
    #[pyo3(signature = (rho, sigma_r2, sigma_q2))]
    fn new(rho: f64, sigma_r2: f64, sigma_q2: f64) -> PyResult<Self> {
        Ok(Self { inner: ColoredNoiseVelocityFilter::new(rho, sigma_r2, sigma_q2).py_err()? })
    }
    /// Feeds one measurement; returns the filtered signal.
    fn filter(&mut self, measurement: f64) -> PyResult<f64> {
        self.inner.filter(measurement).py_err()
    }
    /// Feeds every measurement of a 1-D array in turn; returns the filtered signals.
    fn filter_many<'py>(
        &mut self,
        py: Python<'py>,
        measurements: Like1<'_>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        filter_many(py, &mut self.inner, measurements)
    }
    /// The one-step prediction of the signal.
    #[getter]
    fn predicted(&self) -> f64 {
        self.inner.predicted()
    }
    /// The filtered state `(v, ν)`.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector_out(py, self.inner.state().iter().copied())
    }
    /// Forgets everything.
    fn reset(&mut self) {
        self.inner.reset()
    }
    fn __repr__(&self) -> String {
        let s = self.inner.state();
        format!("ColoredNoiseVelocityFilter(state=[{}, {}])", s[0], s[1])
    }
}

/// What the distance-and-motion estimator says after one frame.
#[pyclass(name = "DepthMotionEstimate", module = "vservo", frozen)]
pub struct PyDepthMotionEstimate {
    inner: DepthMotionEstimate,
}

#[pymethods]
impl PyDepthMotionEstimate {
    /// The object's depth `Z` in the current camera.
    #[getter]
    fn depth(&self) -> f64 {
        self.inner.depth
    }
    /// Its standard deviation.
    #[getter]
    fn depth_sigma(&self) -> f64 {
        self.inner.depth_sigma
    }
    /// `"prior"`, `"measured"` or `"held"`.
    #[getter]
    fn depth_quality(&self) -> &'static str {
        self.inner.depth_quality.name()
    }
    /// The estimated object position (base frame), or `None` before the filters start.
    #[getter]
    fn position<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.position.map(|p| vector_out(py, p.coords.iter().copied()))
    }
    /// The estimated object motion per sample (base frame), or `None`.
    #[getter]
    fn motion<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.motion.map(|m| vector_out(py, m.iter().copied()))
    }
    /// The predicted image motion caused by the object's own motion (normalized units per sample).
    #[getter]
    fn image_motion<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector_out(py, self.inner.image_motion.iter().copied())
    }
    /// Its 2×2 covariance.
    #[getter]
    fn image_motion_covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.inner.image_motion_covariance)
    }
    /// `"none"`, `"image"`, `"spatial"` or `"fused"`.
    #[getter]
    fn image_motion_source(&self) -> &'static str {
        self.inner.image_motion_source.name()
    }
    fn __repr__(&self) -> String {
        format!(
            "DepthMotionEstimate(depth={:.6}, depth_sigma={:.3e}, depth_quality={:?}, image_motion_source={:?})",
            self.inner.depth,
            self.inner.depth_sigma,
            self.inner.depth_quality.name(),
            self.inner.image_motion_source.name()
        )
    }
}

/// Paper 000's distance and object-motion estimator from one tracked image point on a
/// moving camera, with the observability handling (the defaults are the triangle's).
/// `depth_sigma` is calibrated only if `image_sigma` is the image point's real noise
/// (normalized units): 0 means exact, simulated points.
#[pyclass(name = "DepthMotionEstimator", module = "vservo")]
pub struct PyDepthMotionEstimator {
    inner: DepthMotionEstimator,
}

#[pymethods]
impl PyDepthMotionEstimator {
    #[new]
    #[pyo3(signature = (
        window = 20, image_sigma = 0.0, motion_jitter_sigma = 0.0, motion_change_sigma = 1e-3,
        depth_min = 0.5, depth_max = 100.0, prior_depth = 1.0, max_relative_range_sigma = 0.5,
        max_motion_sigma = 1.0, motion_jump_sigma = 0.1, image_motion = "fused",
        structure = "bearing_filter", hold_unobservable_depth = false, overlap_inflation = true,
        relinearize_run = true
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        window: usize,
        image_sigma: f64,
        motion_jitter_sigma: f64,
        motion_change_sigma: f64,
        depth_min: f64,
        depth_max: f64,
        prior_depth: f64,
        max_relative_range_sigma: f64,
        max_motion_sigma: f64,
        motion_jump_sigma: f64,
        image_motion: &str,
        structure: &str,
        hold_unobservable_depth: bool,
        overlap_inflation: bool,
        relinearize_run: bool,
    ) -> PyResult<Self> {
        let image_motion = match image_motion {
            "spatial" => ImageMotionMode::Spatial,
            "image" => ImageMotionMode::Image,
            "fused" => ImageMotionMode::Fused,
            other => {
                return Err(PyValueError::new_err(format!(
                    "image_motion: expected \"spatial\", \"image\" or \"fused\", got {other:?}"
                )))
            }
        };
        let structure = match structure {
            "bearing_filter" => EstimatorStructure::BearingFilter,
            "window_least_squares" => EstimatorStructure::WindowLeastSquares,
            other => {
                return Err(PyValueError::new_err(format!(
                    "structure: expected \"bearing_filter\" or \"window_least_squares\", got {other:?}"
                )))
            }
        };
        let config = DepthMotionConfig {
            window,
            image_sigma,
            motion_jitter_sigma,
            motion_change_sigma,
            depth_min,
            depth_max,
            prior_depth,
            max_relative_range_sigma,
            max_motion_sigma,
            motion_jump_sigma,
            image_motion,
            structure,
            hold_unobservable_depth,
            overlap_inflation,
            relinearize_run,
        };
        Ok(Self { inner: DepthMotionEstimator::new(config).py_err()? })
    }

    /// One frame: the camera pose in the base frame `b_M_c` (4×4) and the object's
    /// normalized image point `(x, y)`.
    fn update(
        &mut self,
        py: Python<'_>,
        camera_pose: Like2<'_>,
        x: f64,
        y: f64,
    ) -> PyResult<PyDepthMotionEstimate> {
        let b_m_c = pose(&camera_pose, "camera_pose")?;
        let inner = py.detach(|| self.inner.update(&b_m_c, point(x, y))).py_err()?;
        Ok(PyDepthMotionEstimate { inner })
    }

    /// The last estimate, or `None`.
    #[getter]
    fn last(&self) -> Option<PyDepthMotionEstimate> {
        self.inner.last().map(|e| PyDepthMotionEstimate { inner: *e })
    }

    fn __repr__(&self) -> String {
        format!("DepthMotionEstimator(window={})", self.inner.config().window)
    }
}

/// Adds the geometry and control functions and classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(interaction_matrix, m)?)?;
    m.add_class::<PyPanTiltHead>()?;
    m.add_class::<PyFreeCamera>()?;
    m.add_class::<PyServoTask>()?;
    m.add_class::<PyControlStep>()?;
    m.add_class::<PyColoredNoiseAccelerationFilter>()?;
    m.add_class::<PyColoredNoiseVelocityFilter>()?;
    m.add_class::<PyDepthMotionEstimate>()?;
    m.add_class::<PyDepthMotionEstimator>()?;
    Ok(())
}
