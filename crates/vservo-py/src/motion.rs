//! Robust multiresolution 2-D motion estimation from numpy images: the one-shot
//! `estimate_motion` and the reusable `MotionEstimator` for sequences.

use std::cell::RefCell;
use std::sync::{Arc, Mutex, MutexGuard, Weak};

use numpy::PyArray2;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use vservo::image::GrayImage;
use vservo::motion::{
    MotionConfig, MotionEstimate, MotionEstimator, MotionModel, MotionModelKind, DEFAULT_LEVELS,
};

use crate::arrays::{self, ImageArg};
use crate::errors::OrPyErr;

/// The parameter names, in the library's order `[c1, c2, a1, a2, a3, a4, q1, q2]`.
const NAMES: [&str; 8] = ["c1", "c2", "a1", "a2", "a3", "a4", "q1", "q2"];

fn config(
    model: &str,
    illumination: bool,
    levels: Option<usize>,
    origin: Option<(f64, f64)>,
    cutoff_widening: bool,
) -> PyResult<MotionConfig> {
    let kind = MotionModelKind::from_name(model).ok_or_else(|| {
        PyValueError::new_err(format!(
            "model: expected \"constant\", \"affine\" or \"quadratic\", got {model:?}"
        ))
    })?;
    Ok(MotionConfig {
        model: kind,
        illumination,
        levels: levels.unwrap_or(DEFAULT_LEVELS),
        origin: origin.map(|(x, y)| [x, y]),
        cutoff_widening,
        ..MotionConfig::default()
    })
}

/// Where an estimate's image 1 comes from.
#[derive(Clone, Copy)]
enum Image1<'a, 'py> {
    /// Given: both pyramids built.
    Given(&'a Bound<'py, PyAny>),
    /// The previous image 2, its pyramid reused (`estimate_next`).
    PreviousImage2,
    /// The previous image 1, its pyramid kept (`estimate_against`).
    Kept,
}

/// Runs `estimator` on the images with the interpreter detached, image 1 as `image1` says.
fn run(
    py: Python<'_>,
    estimator: &mut MotionEstimator,
    image1: Image1<'_, '_>,
    image2: &Bound<'_, PyAny>,
    mask: Option<&Bound<'_, PyAny>>,
    warm_start: Option<MotionModel>,
) -> PyResult<MotionEstimate> {
    let i2 = arrays::image(image2, "image2")?;
    // A plain flag into the detached closures (the `Bound` in `Image1` is not `Send`).
    let against = matches!(image1, Image1::Kept);
    let i1 = match image1 {
        Image1::Given(i) => Some(arrays::image(i, "image1")?),
        Image1::PreviousImage2 | Image1::Kept => None,
    };
    if let Some(i1) = &i1 {
        if i1.dtype_name() != i2.dtype_name() {
            return Err(PyTypeError::new_err(format!(
                "image1 and image2 must have the same dtype, got {} and {}",
                i1.dtype_name(),
                i2.dtype_name()
            )));
        }
    }
    let mask: Option<GrayImage> = mask.map(|m| arrays::mask(m, "mask")).transpose()?;
    let warm = warm_start.as_ref();
    let support = mask.as_ref();
    let result = match (&i1, &i2) {
        (Some(ImageArg::U8(a)), ImageArg::U8(b)) => {
            let (a, b) = (arrays::view_u8(a)?, arrays::view_u8(b)?);
            py.detach(|| estimator.estimate(&a, &b, support, warm))
        }
        (Some(ImageArg::F32(a)), ImageArg::F32(b)) => {
            let (a, b) = (arrays::view_f32(a)?, arrays::view_f32(b)?);
            py.detach(|| estimator.estimate(&a, &b, support, warm))
        }
        (None, ImageArg::U8(b)) => {
            let b = arrays::view_u8(b)?;
            py.detach(|| {
                if against {
                    estimator.estimate_against(&b, support, warm)
                } else {
                    estimator.estimate_next(&b, support, warm)
                }
            })
        }
        (None, ImageArg::F32(b)) => {
            let b = arrays::view_f32(b)?;
            py.detach(|| {
                if against {
                    estimator.estimate_against(&b, support, warm)
                } else {
                    estimator.estimate_next(&b, support, warm)
                }
            })
        }
        // The dtypes were compared above.
        _ => return Err(PyTypeError::new_err("image1 and image2 must have the same dtype")),
    };
    result.py_err()
}

/// The weight map of `estimator`'s last estimate, copied into a new array.
fn copy_weights<'py>(py: Python<'py>, estimator: &MotionEstimator) -> Bound<'py, PyArray2<f32>> {
    let w = estimator.weights();
    arrays::image_out(py, w.width(), w.height(), w.as_slice().to_vec())
}

/// Where a result's weight map is: still in the estimator that computed it (results of
/// `estimate_motion`, copied only when asked for or when the estimator is needed again), or
/// copied out.
enum Weights {
    InEstimator(Box<MotionEstimator>),
    Copied(Py<PyArray2<f32>>),
    /// The estimator was given back when the result was dropped.
    Released,
}

type Slot = Arc<Mutex<Weights>>;

fn lock(slot: &Slot) -> MutexGuard<'_, Weights> {
    // A poisoned lock only means a panic elsewhere; the state itself is whole.
    slot.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

thread_local! {
    /// The estimator `estimate_motion` reuses from call to call on this thread (same
    /// options: same buffers, nothing allocated), so a call costs what the library's
    /// estimate costs. A result holds it (its weight map) until it is dropped, which gives
    /// it back here, or until the next call needs it, which first copies the weights out:
    /// one estimator a thread however many results are kept.
    static CACHED: RefCell<Option<MotionEstimator>> = const { RefCell::new(None) };
    static LAST: RefCell<Weak<Mutex<Weights>>> = const { RefCell::new(Weak::new()) };
}

fn give_back(estimator: MotionEstimator) {
    // At interpreter shutdown the thread's storage may be gone: then the estimator is freed.
    let _ = CACHED.try_with(|c| *c.borrow_mut() = Some(estimator));
}

/// This thread's estimator for `config`, if there is one: the cached one, or the one the
/// last result still holds (its weights copied out first).
fn reusable(py: Python<'_>, config: &MotionConfig) -> Option<MotionEstimator> {
    if let Some(e) = CACHED.with(|c| c.borrow_mut().take()).filter(|e| e.config() == config) {
        return Some(e);
    }
    let slot = LAST.with(|l| l.borrow().upgrade())?;
    let mut state = lock(&slot);
    match &*state {
        Weights::InEstimator(e) if e.config() == config => {
            let copied = Weights::Copied(copy_weights(py, e).unbind());
            match std::mem::replace(&mut *state, copied) {
                Weights::InEstimator(e) => Some(*e),
                _ => None,
            }
        }
        _ => None,
    }
}

/// The dominant motion from `image1` to `image2`; see the stub for the full documentation.
#[pyfunction]
// The Python signature: keyword arguments with defaults, one a parameter.
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (image1, image2, model = "affine", mask = None, illumination = false, levels = None, origin = None, cutoff_widening = false))]
pub fn estimate_motion(
    py: Python<'_>,
    image1: &Bound<'_, PyAny>,
    image2: &Bound<'_, PyAny>,
    model: &str,
    mask: Option<&Bound<'_, PyAny>>,
    illumination: bool,
    levels: Option<usize>,
    origin: Option<(f64, f64)>,
    cutoff_widening: bool,
) -> PyResult<MotionResult> {
    let config = config(model, illumination, levels, origin, cutoff_widening)?;
    let mut estimator = match reusable(py, &config) {
        Some(e) => e,
        None => MotionEstimator::new(config).py_err()?,
    };
    match run(py, &mut estimator, Image1::Given(image1), image2, mask, None) {
        Ok(estimate) => {
            let slot = Arc::new(Mutex::new(Weights::InEstimator(Box::new(estimator))));
            LAST.with(|l| *l.borrow_mut() = Arc::downgrade(&slot));
            Ok(MotionResult { estimate, weights: slot })
        }
        Err(e) => {
            give_back(estimator);
            Err(e)
        }
    }
}

/// One motion estimate: the model, ζ, the robust weights, the diagnostics.
#[pyclass(name = "MotionResult", module = "vservo", frozen)]
pub struct MotionResult {
    estimate: MotionEstimate,
    weights: Slot,
}

impl MotionResult {
    /// A result whose weight map is copied now (the estimator goes on to other images).
    fn copied(py: Python<'_>, estimate: MotionEstimate, estimator: &MotionEstimator) -> Self {
        let weights = Weights::Copied(copy_weights(py, estimator).unbind());
        Self { estimate, weights: Arc::new(Mutex::new(weights)) }
    }
}

impl Drop for MotionResult {
    fn drop(&mut self) {
        let mut state = lock(&self.weights);
        if let Weights::InEstimator(estimator) = std::mem::replace(&mut *state, Weights::Released) {
            give_back(*estimator);
        }
    }
}

#[pymethods]
impl MotionResult {
    /// `"constant"`, `"affine"` or `"quadratic"`.
    #[getter]
    fn model(&self) -> &'static str {
        self.estimate.model().kind().name()
    }
    /// The origin `(xc, yc)` of the model's coordinates, pixels.
    #[getter]
    fn origin(&self) -> (f64, f64) {
        let o = self.estimate.model().origin();
        (o[0], o[1])
    }
    /// All eight parameters `[c1, c2, a1, a2, a3, a4, q1, q2]` (0 for the terms the model
    /// does not have), float64.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        arrays::vector_out(py, self.estimate.model().params())
    }
    /// The model's parameters by name (`{"c1": ..., "c2": ..., ...}`).
    #[getter]
    fn parameters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let m = self.estimate.model();
        for (n, v) in NAMES.iter().zip(m.params()).take(m.kind().parameter_count()) {
            d.set_item(n, v)?;
        }
        Ok(d)
    }
    /// The translation `(c1, c2)` at the origin, pixels.
    #[getter]
    fn translation(&self) -> (f64, f64) {
        self.estimate.model().translation()
    }
    /// The intensity offset ζ (gray levels), `I2(p + w(p)) + ζ ≈ I1(p)`; 0 when not estimated.
    #[getter]
    fn illumination(&self) -> f64 {
        self.estimate.illumination()
    }
    /// The final robust weights in `[0, 1]`, one per pixel of image 1, float32 `(h, w)`.
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let mut state = lock(&self.weights);
        let array = match &*state {
            Weights::Copied(a) => return a.bind(py).clone(),
            Weights::InEstimator(e) => copy_weights(py, e),
            // Not reachable while the result is alive.
            Weights::Released => arrays::image_out(py, 0, 0, Vec::new()),
        };
        if let Weights::InEstimator(e) =
            std::mem::replace(&mut *state, Weights::Copied(array.clone().unbind()))
        {
            give_back(*e);
        }
        array
    }
    /// Share of the support's pixels whose final weight is over 0.2.
    #[getter]
    fn support_share(&self) -> f64 {
        self.estimate.support_share()
    }
    /// Whether the finest level met the tolerance.
    #[getter]
    fn converged(&self) -> bool {
        self.estimate.converged()
    }
    /// Reciprocal condition number (0 singular … 1 ideal) of the final normal matrix.
    #[getter]
    fn conditioning(&self) -> f64 {
        self.estimate.conditioning()
    }
    /// Mean squared gradient along the weakest direction, (gray levels / px)².
    #[getter]
    fn gradient_energy(&self) -> f64 {
        self.estimate.gradient_energy()
    }
    /// Final Tukey cut-off, gray levels.
    #[getter]
    fn scale(&self) -> f64 {
        self.estimate.scale()
    }
    /// Gauss-Newton increments, all levels together.
    #[getter]
    fn passes(&self) -> usize {
        self.estimate.passes()
    }
    /// Pyramid levels used.
    #[getter]
    fn levels(&self) -> usize {
        self.estimate.levels()
    }
    /// The displacement `(dx, dy)` of pixel `(u, v)` (column, row) of image 1.
    fn displacement(&self, u: f64, v: f64) -> (f64, f64) {
        self.estimate.model().displacement(u, v)
    }
    fn __repr__(&self) -> String {
        let m = self.estimate.model();
        let p: Vec<String> = NAMES
            .iter()
            .zip(m.params())
            .take(m.kind().parameter_count())
            .map(|(n, v)| format!("{n}={v:.6}"))
            .collect();
        format!(
            "MotionResult(model={:?}, {}, illumination={:.4}, support_share={:.3}, converged={})",
            m.kind().name(),
            p.join(", "),
            self.estimate.illumination(),
            self.estimate.support_share(),
            if self.estimate.converged() { "True" } else { "False" }
        )
    }
}

/// The estimator kept from frame to frame: its buffers and pyramids are reused;
/// `estimate_next` and `estimate_against` build one pyramid instead of two, `estimate_again`
/// none.
#[pyclass(name = "MotionEstimator", module = "vservo")]
pub struct PyMotionEstimator {
    inner: MotionEstimator,
}

impl PyMotionEstimator {
    /// An estimate to `image2` from `image1`, its result's weights copied out.
    fn estimate_from(
        &mut self,
        py: Python<'_>,
        image1: Image1<'_, '_>,
        image2: &Bound<'_, PyAny>,
        mask: Option<&Bound<'_, PyAny>>,
        warm_start: Option<PyRef<'_, MotionResult>>,
    ) -> PyResult<MotionResult> {
        let warm = warm_start.map(|r| *r.estimate.model());
        let e = run(py, &mut self.inner, image1, image2, mask, warm)?;
        Ok(MotionResult::copied(py, e, &self.inner))
    }
}

#[pymethods]
impl PyMotionEstimator {
    #[new]
    #[pyo3(signature = (model = "affine", illumination = false, levels = None, origin = None, cutoff_widening = false))]
    fn new(
        model: &str,
        illumination: bool,
        levels: Option<usize>,
        origin: Option<(f64, f64)>,
        cutoff_widening: bool,
    ) -> PyResult<Self> {
        let config = config(model, illumination, levels, origin, cutoff_widening)?;
        let inner = MotionEstimator::new(config).py_err()?;
        Ok(Self { inner })
    }

    /// The motion from `image1` to `image2` (both pyramids built).
    #[pyo3(signature = (image1, image2, mask = None, warm_start = None))]
    fn estimate(
        &mut self,
        py: Python<'_>,
        image1: &Bound<'_, PyAny>,
        image2: &Bound<'_, PyAny>,
        mask: Option<&Bound<'_, PyAny>>,
        warm_start: Option<PyRef<'_, MotionResult>>,
    ) -> PyResult<MotionResult> {
        self.estimate_from(py, Image1::Given(image1), image2, mask, warm_start)
    }

    /// The motion from the previous call's `image2` to this `image2` (its pyramid reused).
    #[pyo3(signature = (image2, mask = None, warm_start = None))]
    fn estimate_next(
        &mut self,
        py: Python<'_>,
        image2: &Bound<'_, PyAny>,
        mask: Option<&Bound<'_, PyAny>>,
        warm_start: Option<PyRef<'_, MotionResult>>,
    ) -> PyResult<MotionResult> {
        self.estimate_from(py, Image1::PreviousImage2, image2, mask, warm_start)
    }

    /// The motion from the last call's `image1` to a new `image2` (image 1's pyramid reused):
    /// one reference image against several others.
    #[pyo3(signature = (image2, mask = None, warm_start = None))]
    fn estimate_against(
        &mut self,
        py: Python<'_>,
        image2: &Bound<'_, PyAny>,
        mask: Option<&Bound<'_, PyAny>>,
        warm_start: Option<PyRef<'_, MotionResult>>,
    ) -> PyResult<MotionResult> {
        self.estimate_from(py, Image1::Kept, image2, mask, warm_start)
    }

    /// The motion between the last call's two images again, over another `mask` or from
    /// another start (no pyramid built).
    #[pyo3(signature = (mask = None, warm_start = None))]
    fn estimate_again(
        &mut self,
        py: Python<'_>,
        mask: Option<&Bound<'_, PyAny>>,
        warm_start: Option<PyRef<'_, MotionResult>>,
    ) -> PyResult<MotionResult> {
        let warm = warm_start.map(|r| *r.estimate.model());
        let mask: Option<GrayImage> = mask.map(|m| arrays::mask(m, "mask")).transpose()?;
        let inner = &mut self.inner;
        let e = py.detach(|| inner.estimate_again(mask.as_ref(), warm.as_ref())).py_err()?;
        Ok(MotionResult::copied(py, e, &self.inner))
    }

    /// `"constant"`, `"affine"` or `"quadratic"`.
    #[getter]
    fn model(&self) -> &'static str {
        self.inner.config().model.name()
    }
    /// Whether the intensity offset ζ is estimated.
    #[getter]
    fn illumination(&self) -> bool {
        self.inner.config().illumination
    }
    /// Pyramid levels (at most).
    #[getter]
    fn levels(&self) -> usize {
        self.inner.config().levels
    }
    /// The fixed origin, or `None` (the support's centre of gravity).
    #[getter]
    fn origin(&self) -> Option<(f64, f64)> {
        self.inner.config().origin.map(|o| (o[0], o[1]))
    }
    /// Whether the robust cut-off widens with the gradient while the steps shrink.
    #[getter]
    fn cutoff_widening(&self) -> bool {
        self.inner.config().cutoff_widening
    }
    fn __repr__(&self) -> String {
        let c = self.inner.config();
        let origin = match c.origin {
            Some(o) => format!("({}, {})", o[0], o[1]),
            None => "None".into(),
        };
        format!(
            "MotionEstimator(model={:?}, illumination={}, levels={}, origin={origin})",
            c.model.name(),
            if c.illumination { "True" } else { "False" },
            c.levels
        )
    }
}

type U8Array<'py> = Bound<'py, PyArray2<u8>>;

/// The library's benchmark pair (`vservo::motion::synthetic::similarity_pair`): a seeded
/// band-limited texture and its exact warp by a small similarity (t = (1.5, -1) px, 0.01 rad,
/// scale 1.01 about the centre), or by the translation alone, noise σ = 2, as `uint8`
/// `(height, width)` arrays: the images `vservo bench` times.
#[pyfunction]
#[pyo3(signature = (width, height, rotate_and_scale = true))]
pub fn synthetic_pair<'py>(
    py: Python<'py>,
    width: usize,
    height: usize,
    rotate_and_scale: bool,
) -> PyResult<(U8Array<'py>, U8Array<'py>)> {
    if !(8..=8192).contains(&width) || !(8..=8192).contains(&height) {
        return Err(PyValueError::new_err(format!(
            "width and height: expected 8 to 8192 pixels, got {width}x{height}"
        )));
    }
    let (a, b) = py.detach(|| vservo::motion::synthetic::similarity_pair(width, height, rotate_and_scale));
    let out = |i: GrayImage| {
        numpy::ndarray::Array2::from_shape_vec((height, width), i.into_vec())
            .map(|a| numpy::IntoPyArray::into_pyarray(a, py))
            .map_err(|e| PyValueError::new_err(e.to_string()))
    };
    Ok((out(a)?, out(b)?))
}

/// Adds the motion functions and classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(estimate_motion, m)?)?;
    m.add_function(wrap_pyfunction!(synthetic_pair, m)?)?;
    m.add_class::<MotionResult>()?;
    m.add_class::<PyMotionEstimator>()?;
    Ok(())
}
