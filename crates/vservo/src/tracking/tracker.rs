//! The tracker of Crétual & Chaumette (1998, Sec. 3; SPEC section 5) as a state machine:
//! frames in, the object's centre, support and motion out.
//!
//! ```text
//! detecting:  M = largest region of |mean3x3(I_k) - mean3x3(I_{k-1})| > threshold,
//!             accepted when two successive detections agree (areas within 20 %, centres of
//!             gravity close); optionally made whole by motion evidence (RegionRefinement);
//!             s_0 = centre of gravity of M (moved by half the displacement estimated over
//!             M: the changed region is the union of both footprints), support = M eroded.
//! tracking:   θ_k = robust motion of I_{k-1} → I_k over the support (multiresolution IRLS),
//!             the support's pixels that follow the background's motion left out of it
//!             (OcclusionRejection: a still occluder, background at the rim)
//!             ṡ_k = velocity of θ_k / δt at s_{k-1},   s_k = s_{k-1} + ṡ_k δt
//!             ∂s/∂t = ṡ_k - L(s) ŵ,                    ŵ the camera's measured rotation
//!             ∂ŝ/∂t = Kalman filter (constant acceleration, coloured noise) of ∂s/∂t
//!             support_k = support_0 moved by s_k - s_0 (rounded) or by the composed models,
//!             optionally grown to the whole object by motion evidence (SupportGrowth)
//! confirming: (MotionConfirmation) a track the tracker started itself, detected or taken
//!             back, is followed as above but reported `confirming` until
//!             |s_n - s_0| ≥ max(min_path, sigmas · √Σ σ_k²), σ_k the fits' translation
//!             uncertainty; lost as never moved if not within `frames` (a support left on
//!             the background a person uncovered), detections in its box then ignored
//! lost:       support collapsed or rejected, robust weights gone, the motion no longer
//!             explaining the support (a jump of the robust scale that a re-estimate at the
//!             usual scale does not survive), no texture, estimation failed, the centre
//!             left the image, or (with an appearance model) the support no longer looking
//!             like the object; back to detecting, which, after a loss with an appearance
//!             model, searches for the same object first (see [`super::appearance`]).
//! ```
//!
//! `L(s)` is the interaction matrix of the point for `(ωx, ωy)`
//! ([`rotation_interaction_matrix`]); coordinates are normalized (`x = (u - u0) / px`).
//! Detection by differencing assumes a still camera: a caller whose camera moves keeps it
//! still while the tracker is [`TrackState::Detecting`], or gives the initial region.
//!
//! This file holds the tracker and its state machine ([`Tracker::update`]); the states' work
//! is in a file each: finding the object and starting its track (`acquisition`), a step's
//! robust fit and its gate (`fit`), the centre and support carried by the motion
//! (`transport`), loss, appearance and re-acquisition (`recovery`).

use nalgebra::Vector2;

use crate::camera::{CameraIntrinsics, PixelPoint};
use crate::control::image_motion::{rotation_interaction_matrix, ImageMotionModel, IntegratedPosition};
use crate::detection::{
    detect_moving_object, erode_mask, mask_bounding_box, mask_to_gray, refine_region, MovingObject,
    SupportMask,
};
use crate::error::{finite, Error, Result};
use crate::estimation::{AdaptiveAccelerationFilter, ColoredNoiseAccelerationFilter, SignalFilter};
use crate::image::{GrayImage, Image};
use crate::motion::{MotionEstimate, MotionEstimator, MotionFailure, MotionModel, MotionModelKind};

use super::appearance::{LostObject, Template};
use super::config::*;
use super::confirmation::{translation_variance, Confirmation, Verdict};
use super::curvature::{rotation_curvature_correction, weighted_rotation_curvature_correction};
use super::gate::{jumped, over_noise, predicted_model, split_pixels, GatePredictor, Rivals};
use super::loss::{explained_share, judge_loss, mean_over, usual_scale, LossMeasures};
use super::occlusion::{background_pixels, support_without};
use super::state::*;
use super::support::*;

mod acquisition;
mod fit;
mod recovery;
mod transport;

/// The two filters of `∂s/∂t`, one per component.
#[derive(Debug, Clone)]
pub(super) enum Filters {
    None,
    ColoredNoise(Box<[ColoredNoiseAccelerationFilter; 2]>),
    /// The adaptive filters, and whether their prediction is the output.
    Adaptive(Box<[AdaptiveAccelerationFilter; 2]>, bool),
}

impl Filters {
    pub(super) fn filter(&mut self, measured: Vector2<f64>) -> Result<Option<Vector2<f64>>> {
        Ok(match self {
            Filters::None => None,
            Filters::ColoredNoise(f) => {
                let [fx, fy] = &mut **f;
                Some(Vector2::new(fx.filter(measured.x)?, fy.filter(measured.y)?))
            }
            Filters::Adaptive(f, ahead) => {
                let [fx, fy] = &mut **f;
                let estimate = Vector2::new(fx.filter(measured.x)?, fy.filter(measured.y)?);
                Some(if *ahead { Vector2::new(fx.predicted(), fy.predicted()) } else { estimate })
            }
        })
    }
}

/// Frames over which the usual robust scale is taken.
const SCALE_HISTORY: usize = 25;

/// The two frames of a step, their interval (s) and the camera's rotation over it.
#[derive(Clone, Copy)]
struct StepFrame<'a> {
    previous: &'a GrayImage,
    image: &'a GrayImage,
    dt: f64,
    camera_rotation: Vector2<f64>,
}

/// The support a fit was made over when pixels were left out of it: mask and gray mask.
type FitSupport = (SupportMask, GrayImage);

/// The tracker: detection, robust motion over the support, integration and filtering.
///
/// ```
/// use nalgebra::Vector2;
/// use vservo::camera::CameraIntrinsics;
/// use vservo::image::GrayImage;
/// use vservo::tracking::{Tracker, TrackerConfig, TrackState};
///
/// // A user's frames: a textured 40×40 block moving 1 px a frame to the right over a
/// // flat background, seen by a still camera.
/// let texture = |u: usize, v: usize| (60 + (u * 37 + v * 91 + (u * v) % 13 * 17) % 140) as u8;
/// let frames: Vec<GrayImage> = (0..12)
///     .map(|k| GrayImage::from_fn(160, 120, |u, v| {
///         let x0 = 50 + k;
///         if (x0..x0 + 40).contains(&u) && (40..80).contains(&v) { texture(u - x0, v) } else { 128 }
///     }))
///     .collect();
/// let camera = CameraIntrinsics::centred(200.0, 160, 120)?;
/// let mut config = TrackerConfig::default();
/// config.detection.min_area = 50;
/// let mut tracker = Tracker::new(camera, config)?;
/// let mut last = None;
/// for (k, image) in frames.iter().enumerate() {
///     let update = tracker.update(image, k as f64 / 25.0, Vector2::zeros())?;
///     if update.state == TrackState::Tracking {
///         last = update.centre;
///     }
/// }
/// // The block's centre is at u = 50 + 11 + 19.5 in the last frame.
/// let centre = last.expect("detected and tracked");
/// assert!((centre.u - 80.5).abs() < 1.0 && (centre.v - 59.5).abs() < 1.0, "{centre:?}");
/// # Ok::<(), vservo::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct Tracker {
    camera: CameraIntrinsics,
    config: TrackerConfig,
    estimator: MotionEstimator,
    /// Whether the estimator holds the previous frame's pyramid (`estimate_next` is valid).
    primed: bool,
    previous: Option<GrayImage>,
    previous_time: Option<f64>,
    /// The frame period used by the filters, fixed when a track starts.
    period: Option<f64>,
    candidate: Option<MovingObject>,
    track: Option<Track>,
    state: TrackState,
    frame: usize,
    pending_region: Option<InitialRegion>,
    /// The object of the last track, searched for after its loss (with an appearance model).
    lost_object: Option<LostObject>,
    /// The box of a track dropped as never moved, and the frame until which detections
    /// there are ignored (see [`MotionConfirmation::suppression_frames`]).
    suppressed: Option<([usize; 4], usize)>,
    /// The lost object a track in confirmation was taken back as: searched for again if
    /// that track is lost before its motion confirms it.
    retaken: Option<LostObject>,
}

impl Tracker {
    /// A tracker for images of `camera`, with `config` (checked: the motion options, the
    /// detection threshold, the filter's parameters, the nominal period).
    pub fn new(camera: CameraIntrinsics, config: TrackerConfig) -> Result<Self> {
        let estimator = MotionEstimator::new(config.motion.clone())?;
        finite("detection threshold", f64::from(config.detection.threshold))?;
        if config.filter != ObjectMotionFilter::None {
            config.filter.filters(1.0)?;
        }
        if let Some(g) = &config.motion_gate {
            GatePredictor::new(g)?;
        }
        if let Some(c) = &config.motion_confirmation {
            check_confirmation(c)?;
        }
        if let Some(t) = config.nominal_frame_period {
            crate::error::positive("nominal frame period", t)?;
        }
        if !(config.loss.max_scale_ratio.is_finite() && config.loss.max_scale_ratio >= 1.0) {
            return Err(Error::InvalidParameter {
                name: "loss.max_scale_ratio",
                value: config.loss.max_scale_ratio,
                allowed: "a finite ratio >= 1",
            });
        }
        for (name, v) in [
            ("loss.min_support_share", config.loss.min_support_share),
            ("loss.min_mean_weight", config.loss.min_mean_weight),
            ("loss.min_in_image_share", config.loss.min_in_image_share),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::InvalidParameter { name, value: v, allowed: "a share in [0, 1]" });
            }
        }
        let pending_region = config.initial_region.clone();
        Ok(Self {
            camera,
            estimator,
            primed: false,
            previous: None,
            previous_time: None,
            period: None,
            candidate: None,
            track: None,
            state: TrackState::Detecting,
            frame: 0,
            pending_region,
            lost_object: None,
            suppressed: None,
            retaken: None,
            config,
        })
    }

    /// The options.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// The camera the images come from.
    pub fn camera(&self) -> &CameraIntrinsics {
        &self.camera
    }

    /// The state after the last update.
    pub fn state(&self) -> &TrackState {
        &self.state
    }

    /// The support of the last frame (where the next motion estimate looks), while tracking.
    pub fn support(&self) -> Option<&SupportMask> {
        self.track.as_ref().map(|t| &t.support)
    }

    /// The object's centre in the last frame (pixels), while tracking.
    pub fn centre(&self) -> Option<PixelPoint> {
        self.track.as_ref().map(|t| reported_centre(&self.camera, t))
    }

    /// The robust weights of the last motion estimate, one per pixel of the frame before
    /// the last one (see [`MotionEstimator::weights`]).
    pub fn weights(&self) -> &crate::image::GrayImageF32 {
        self.estimator.weights()
    }

    /// Drops the track (if any) and waits for motion again from the next frame.
    pub fn restart(&mut self) {
        self.track = None;
        self.candidate = None;
        self.primed = false;
        self.pending_region = None;
        self.lost_object = None;
        self.suppressed = None;
        self.retaken = None;
        self.state = TrackState::Detecting;
    }

    /// Tracks `region` from the next frame on, skipping detection.
    pub fn start_at(&mut self, region: InitialRegion) {
        self.restart();
        self.pending_region = Some(region);
    }

    /// Feeds one frame: the image, its time stamp (s, increasing) and the camera's measured
    /// rotation `ŵ = (ωx, ωy)` (rad/s, camera frame) over the interval since the previous
    /// frame (zero for a still camera).
    ///
    /// Errors are for bad input only (an image of another size than the first, a time
    /// stamp that does not increase, a non-finite rotation, a bad initial region); a track
    /// that fails is a state, [`TrackState::Lost`], with its reason.
    pub fn update(
        &mut self,
        image: &GrayImage,
        time: f64,
        camera_rotation: Vector2<f64>,
    ) -> Result<TrackUpdate> {
        finite("time stamp", time)?;
        finite("camera rotation x", camera_rotation.x)?;
        finite("camera rotation y", camera_rotation.y)?;
        let (w, h) = image.dimensions();
        if (w, h) != (self.camera.width() as usize, self.camera.height() as usize) {
            return Err(Error::SizeMismatch {
                what: "frame (the camera's image size)",
                expected: format!("{}x{}", self.camera.width(), self.camera.height()),
                got: format!("{w}x{h}"),
            });
        }
        let dt = match self.previous_time {
            Some(t0) if time <= t0 => {
                return Err(Error::InvalidParameter {
                    name: "time stamp",
                    value: time,
                    allowed: "later than the previous frame's",
                })
            }
            Some(t0) => Some(self.interval(time - t0)),
            None => None,
        };
        if matches!(self.state, TrackState::Lost(_)) && self.config.redetect_after_loss {
            self.state = TrackState::Detecting;
        }
        let mut update = TrackUpdate {
            state: self.state.clone(),
            frame: self.frame,
            time,
            started: false,
            centre: None,
            centre_normalized: None,
            motion: None,
            image_velocity: None,
            object_motion: None,
            object_motion_filtered: None,
            support_area: 0,
            support_share: None,
            mean_weight: None,
            appearance_score: None,
        };
        if let Some(region) = self.pending_region.take() {
            self.start_track(region_mask(&region, w, h)?, None, dt)?;
            update.started = true;
        } else if let (Some(previous), Some(dt)) = (self.previous.take(), dt) {
            match self.state {
                TrackState::Detecting => {
                    update.started = self.detect(&previous, image, dt, camera_rotation)?;
                }
                TrackState::Tracking | TrackState::Confirming => {
                    self.track_step(&previous, image, dt, camera_rotation, &mut update)?
                }
                TrackState::Lost(_) => {}
            }
            self.previous = Some(previous);
        }
        match &mut self.previous {
            Some(p) => p.as_mut_slice().copy_from_slice(image.as_slice()),
            None => self.previous = Some(image.clone()),
        }
        self.previous_time = Some(time);
        self.frame += 1;
        if let (TrackState::Tracking | TrackState::Confirming, Some(track)) = (&self.state, &self.track) {
            let c = reported_centre(&self.camera, track);
            update.centre = Some(c);
            update.centre_normalized = Some(if track.centre_offset == (0.0, 0.0) {
                // The integrated position itself, not its round trip through pixels.
                track.position.position()
            } else {
                self.camera.to_normalized(c)
            });
            update.support_area = track.support_area;
        }
        update.state = self.state.clone();
        Ok(update)
    }

    /// The interval used for a measured one: the nominal period when they agree.
    fn interval(&self, measured: f64) -> f64 {
        match self.config.nominal_frame_period {
            Some(t) if (measured - t).abs() <= 1e-6 * t => t,
            _ => measured,
        }
    }
}

/// The centre a track reports: the integrated one, moved onto the grown support's centre of
/// gravity when the support grows with `recentre` (the offset is zero otherwise, and the
/// integrated centre is reported bit for bit).
fn reported_centre(camera: &CameraIntrinsics, track: &Track) -> PixelPoint {
    let c = camera.to_pixel(track.position.position());
    if track.centre_offset == (0.0, 0.0) {
        return c;
    }
    PixelPoint::new(c.u + track.centre_offset.0, c.v + track.centre_offset.1)
}

/// The confirmation's options checked: a window of at least one frame, a finite path and
/// number of deviations, neither negative.
fn check_confirmation(c: &MotionConfirmation) -> Result<()> {
    if c.frames == 0 {
        return Err(Error::InvalidParameter {
            name: "motion_confirmation.frames",
            value: 0.0,
            allowed: "at least 1",
        });
    }
    for (name, v) in [("motion_confirmation.min_path", c.min_path), ("motion_confirmation.sigmas", c.sigmas)]
    {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::InvalidParameter { name, value: v, allowed: "a finite number >= 0" });
        }
    }
    Ok(())
}
