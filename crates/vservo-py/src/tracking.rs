//! The image-motion tracker of a moving object (Crétual & Chaumette 1998, the library's
//! `vservo::tracking::Tracker`): frames in, states out.

use nalgebra::Vector2;
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use vservo::camera::CameraIntrinsics;
use vservo::image::GrayImage;
use vservo::motion::MotionModelKind;
use vservo::tracking::{InitialRegion, ObjectMotionFilter, TrackState, TrackUpdate, Tracker};
use vservo::video_tracking::{video_tracker_config, VIDEO_MIN_AREA};

use crate::arrays::{self, vector_out, ImageArg};
use crate::errors::OrPyErr;

/// An 8-bit frame from a numpy array (copied: the tracker keeps the previous frame).
fn frame(obj: &Bound<'_, PyAny>) -> PyResult<GrayImage> {
    match arrays::image(obj, "image")? {
        ImageArg::U8(a) => {
            let v = arrays::view_u8(&a)?;
            let (w, h) = vservo::motion::PyramidSource::dimensions(&v);
            GrayImage::from_vec(w, h, v.data().to_vec()).py_err()
        }
        ImageArg::F32(_) => Err(pyo3::exceptions::PyTypeError::new_err(
            "image: the tracker takes uint8 frames (its detection works on 8-bit differences)",
        )),
    }
}

/// What one `Tracker.update` found.
#[pyclass(name = "TrackUpdate", module = "vservo", frozen)]
pub struct PyTrackUpdate {
    inner: TrackUpdate,
}

fn pair<'py>(py: Python<'py>, v: Option<Vector2<f64>>) -> Option<Bound<'py, PyArray1<f64>>> {
    v.map(|v| vector_out(py, [v.x, v.y]))
}

#[pymethods]
impl PyTrackUpdate {
    /// `"detecting"`, `"confirming"` (a detected track not yet confirmed by its motion),
    /// `"tracking"` or `"lost"`.
    #[getter]
    fn state(&self) -> &'static str {
        self.inner.state.name()
    }
    /// Why the track was lost (`"weights_gone"`, ...), or `None`.
    #[getter]
    fn loss_reason(&self) -> Option<&'static str> {
        match &self.inner.state {
            TrackState::Lost(r) => Some(r.name()),
            _ => None,
        }
    }
    /// The loss in words (the library's message), or `None`.
    #[getter]
    fn loss_message(&self) -> Option<String> {
        match &self.inner.state {
            TrackState::Lost(r) => Some(r.to_string()),
            _ => None,
        }
    }
    /// Index of the frame (from 0).
    #[getter]
    fn frame(&self) -> usize {
        self.inner.frame
    }
    /// The frame's time stamp (s).
    #[getter]
    fn time(&self) -> f64 {
        self.inner.time
    }
    /// Whether the object was detected (or the initial region taken) at this frame.
    #[getter]
    fn started(&self) -> bool {
        self.inner.started
    }
    /// The object's centre `(u, v)` (pixels), while tracking.
    #[getter]
    fn centre(&self) -> Option<(f64, f64)> {
        self.inner.centre.map(|c| (c.u, c.v))
    }
    /// The object's centre `(x, y)` (normalized), while tracking.
    #[getter]
    fn centre_normalized(&self) -> Option<(f64, f64)> {
        self.inner.centre_normalized.map(|c| (c.x, c.y))
    }
    /// The estimated motion from the previous frame (all eight parameters, pixels), or `None`.
    #[getter]
    fn motion_params<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.motion.map(|m| vector_out(py, m.params()))
    }
    /// The object's image velocity `ṡ` (normalized, 1/s).
    #[getter]
    fn image_velocity<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        pair(py, self.inner.image_velocity)
    }
    /// The object's own image motion `∂s/∂t` (normalized, 1/s), unfiltered.
    #[getter]
    fn object_motion<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        pair(py, self.inner.object_motion)
    }
    /// The same, Kalman-filtered.
    #[getter]
    fn object_motion_filtered<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        pair(py, self.inner.object_motion_filtered)
    }
    /// Pixels of the support the motion was estimated on.
    #[getter]
    fn support_area(&self) -> usize {
        self.inner.support_area
    }
    /// Share of the support whose robust weight is over 0.2.
    #[getter]
    fn support_share(&self) -> Option<f64> {
        self.inner.support_share
    }
    /// Mean robust weight over the support.
    #[getter]
    fn mean_weight(&self) -> Option<f64> {
        self.inner.mean_weight
    }
    fn __repr__(&self) -> String {
        let centre = match self.inner.centre {
            Some(c) => format!("({:.2}, {:.2})", c.u, c.v),
            None => "None".into(),
        };
        format!(
            "TrackUpdate(frame={}, time={}, state={:?}, centre={centre})",
            self.inner.frame,
            self.inner.time,
            self.inner.state.name()
        )
    }
}

/// The tracker: detection by differencing, robust motion over the object's support, the
/// centre integrated and its motion filtered. Defaults: those of `vservo track`
/// (`vservo::video_tracking::video_tracker_config`: regions from 50 px, the region refined,
/// the support grown to the whole object, the object's appearance kept).
#[pyclass(name = "Tracker", module = "vservo")]
pub struct PyTracker {
    inner: Tracker,
}

#[pymethods]
impl PyTracker {
    #[new]
    #[pyo3(signature = (focal_px, width, height, model = "affine", levels = 4, detection_threshold = 10.0, min_area = VIDEO_MIN_AREA, filter = true, initial_region = None, growth = true, region_refinement = true))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        focal_px: f64,
        width: u32,
        height: u32,
        model: &str,
        levels: usize,
        detection_threshold: f32,
        min_area: usize,
        filter: bool,
        initial_region: Option<(usize, usize, usize, usize)>,
        growth: bool,
        region_refinement: bool,
    ) -> PyResult<Self> {
        let camera = CameraIntrinsics::centred(focal_px, width, height).py_err()?;
        let model = MotionModelKind::from_name(model).ok_or_else(|| {
            PyValueError::new_err(format!(
                "model: expected \"constant\", \"affine\" or \"quadratic\", got {model:?}"
            ))
        })?;
        // The command's tracker on the frames themselves.
        let mut config = video_tracker_config(model, growth, 0);
        if !region_refinement {
            config.refinement = None;
        }
        config.motion.levels = levels;
        config.detection.threshold = detection_threshold;
        config.detection.min_area = min_area;
        if !filter {
            config.filter = ObjectMotionFilter::None;
        }
        config.initial_region =
            initial_region.map(|(u, v, width, height)| InitialRegion::Rectangle { u, v, width, height });
        Ok(Self { inner: Tracker::new(camera, config).py_err()? })
    }

    /// Feeds one frame: a uint8 `(height, width)` image, its time stamp (s, increasing) and
    /// the camera's measured rotation `(ωx, ωy)` (rad/s) since the previous frame.
    #[pyo3(signature = (image, time, camera_rotation = (0.0, 0.0)))]
    fn update(
        &mut self,
        py: Python<'_>,
        image: &Bound<'_, PyAny>,
        time: f64,
        camera_rotation: (f64, f64),
    ) -> PyResult<PyTrackUpdate> {
        let image = frame(image)?;
        let rotation = Vector2::new(camera_rotation.0, camera_rotation.1);
        let inner = py.detach(|| self.inner.update(&image, time, rotation)).py_err()?;
        Ok(PyTrackUpdate { inner })
    }

    /// Feeds a sequence: `frames` a uint8 `(n, height, width)` array or a list of frames,
    /// `times` their `n` time stamps (default: 25 frames a second from 0).
    #[pyo3(signature = (frames, times = None))]
    fn track(
        &mut self,
        py: Python<'_>,
        frames: &Bound<'_, PyAny>,
        times: Option<Vec<f64>>,
    ) -> PyResult<Vec<PyTrackUpdate>> {
        let frames: Vec<Bound<'_, PyAny>> = frames.try_iter()?.collect::<PyResult<_>>()?;
        if let Some(t) = &times {
            if t.len() != frames.len() {
                return Err(PyValueError::new_err(format!(
                    "times: expected {} time stamps (one a frame), got {}",
                    frames.len(),
                    t.len()
                )));
            }
        }
        let mut out = Vec::with_capacity(frames.len());
        for (k, f) in frames.iter().enumerate() {
            let t = times.as_ref().map_or(k as f64 / 25.0, |t| t[k]);
            out.push(self.update(py, f, t, (0.0, 0.0))?);
        }
        Ok(out)
    }

    /// `"detecting"`, `"confirming"` (a detected track not yet confirmed by its motion),
    /// `"tracking"` or `"lost"`.
    #[getter]
    fn state(&self) -> &'static str {
        self.inner.state().name()
    }
    /// The object's centre in the last frame (pixels), while tracking.
    #[getter]
    fn centre(&self) -> Option<(f64, f64)> {
        self.inner.centre().map(|c| (c.u, c.v))
    }
    /// The support (bool `(height, width)`) where the next estimate looks, while tracking.
    #[getter]
    fn support<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<bool>>> {
        self.inner.support().and_then(|s| {
            numpy::ndarray::Array2::from_shape_vec((s.height(), s.width()), s.as_slice().to_vec())
                .ok()
                .map(|a| numpy::IntoPyArray::into_pyarray(a, py))
        })
    }
    /// The robust weights of the last motion estimate (float32).
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let w = self.inner.weights();
        arrays::image_out(py, w.width(), w.height(), w.as_slice().to_vec())
    }
    /// Drops the track and waits for motion again.
    fn restart(&mut self) {
        self.inner.restart()
    }
    /// Tracks the rectangle `(u, v, width, height)` from the next frame on, skipping detection.
    fn start_at(&mut self, u: usize, v: usize, width: usize, height: usize) {
        self.inner.start_at(InitialRegion::Rectangle { u, v, width, height })
    }
    fn __repr__(&self) -> String {
        let c = self.inner.camera();
        format!("Tracker({}x{}, state={:?})", c.width(), c.height(), self.inner.state().name())
    }
}

/// Adds the tracker classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTracker>()?;
    m.add_class::<PyTrackUpdate>()?;
    Ok(())
}
