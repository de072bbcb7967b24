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

    /// Detection by differencing, confirmed by two successive detections that agree.
    /// After a loss with an appearance model, the lost object is searched for instead, until
    /// it is found again or forgotten.
    fn detect(
        &mut self,
        previous: &GrayImage,
        image: &GrayImage,
        dt: f64,
        rotation: Vector2<f64>,
    ) -> Result<bool> {
        if self.lost_object.is_some() {
            if let Some(started) = self.reacquire(previous, image, dt, rotation)? {
                return Ok(started);
            }
        }
        let found =
            self.moving_region(previous, image)?.filter(|o| !self.is_suppressed(o.centre_of_gravity()));
        let confirmed = self.confirms(found.as_ref());
        self.candidate = found.clone();
        let (true, Some(found)) = (confirmed, found) else { return Ok(false) };
        let (g, region, warm) = self.refine_detection(previous, image, found)?;
        let mask = self.eroded_support(&region);
        self.start_track(mask, Some(g), Some(dt))?;
        self.retaken = None;
        if let Some(t) = &mut self.track {
            t.warm = warm;
            t.from_detection = true;
        }
        self.await_confirmation();
        Ok(true)
    }

    /// A track the tracker started itself (detected or taken back) is to be confirmed by
    /// its own motion, when asked (see [`MotionConfirmation`]).
    fn await_confirmation(&mut self) {
        if let (Some(_), Some(t)) = (self.config.motion_confirmation, &mut self.track) {
            t.confirmation = Some(Confirmation::default());
            self.state = TrackState::Confirming;
        }
    }

    /// Whether a found centre `g` lies where a track was just dropped as never moved: inside
    /// that support's box, within the suppression's frames.
    fn is_suppressed(&self, g: PixelPoint) -> bool {
        let Some(([u0, v0, u1, v1], until)) = self.suppressed else { return false };
        self.frame < until && (u0 as f64..=u1 as f64).contains(&g.u) && (v0 as f64..=v1 as f64).contains(&g.v)
    }

    /// The largest region that changed from `previous` to `image` (inside the detection
    /// window, if any).
    fn moving_region(&self, previous: &GrayImage, image: &GrayImage) -> Result<Option<MovingObject>> {
        let Some(window) = self.config.detection_window else {
            return detect_moving_object(previous, image, &self.config.detection);
        };
        let crop = |im: &GrayImage| crop_image(im, window);
        let (a, b) = (crop(previous)?, crop(image)?);
        detect_moving_object(&a, &b, &self.config.detection)?
            .map(|o| {
                let (w, h) = image.dimensions();
                let (u0, v0, cw, ch) = window;
                let small = o.mask();
                let mask = Image::from_fn(w, h, |u, v| {
                    (u0..u0 + cw).contains(&u) && (v0..v0 + ch).contains(&v) && small.at(u - u0, v - v0)
                });
                MovingObject::from_mask(mask, o.changed_pixels())
            })
            .transpose()
            .map(Option::flatten)
    }

    /// Whether `found` confirms the last frame's candidate. While the object starts moving,
    /// the changed region is only part of it: a detection is accepted once two successive
    /// ones agree (areas within 20 %, centres of gravity close).
    fn confirms(&self, found: Option<&MovingObject>) -> bool {
        let (Some(a), Some(b)) = (&self.candidate, found) else { return false };
        let (ga, gb) = (a.centre_of_gravity(), b.centre_of_gravity());
        let ratio = a.area() as f64 / b.area() as f64;
        let distance = self.config.confirmation_distance.unwrap_or(0.5 * (b.area() as f64).sqrt());
        (0.8..1.25).contains(&ratio) && (ga.u - gb.u).hypot(ga.v - gb.v) < distance
    }

    /// The detected region's centre, the region made whole by the motion's evidence, and the
    /// motion estimated over it (see [`RegionRefinement`] and
    /// [`TrackerConfig::half_displacement_correction`]).
    fn refine_detection(
        &mut self,
        previous: &GrayImage,
        image: &GrayImage,
        found: MovingObject,
    ) -> Result<(PixelPoint, SupportMask, Option<MotionModel>)> {
        let mut g = found.centre_of_gravity();
        let mut region = found.into_mask();
        if !self.config.half_displacement_correction && self.config.refinement.is_none() {
            return Ok((g, region, None));
        }
        let support = mask_to_gray(&erode_mask(&region, self.config.support_erosion));
        // Kept as is if the estimate fails.
        let Ok(e) = self.estimator.estimate(previous, image, Some(&support), None) else {
            return Ok((g, region, None));
        };
        let model = *e.model();
        if let Some(r) = self.config.refinement {
            let d = |u, v| model.displacement(u, v);
            if let Some(refined) = refine_region(previous, image, &region, d, r.margin, r.tau)? {
                if let Some(c) = centre_of_gravity(&refined) {
                    g = c;
                    region = refined;
                }
            }
        }
        if self.config.half_displacement_correction {
            // The changed region is the union of the object's footprints in both images: its
            // centre of gravity lies midway between the two positions. Half the displacement
            // estimated over it moves it onto the current one.
            let (du, dv) = model.displacement(g.u, g.v);
            g = PixelPoint::new(g.u + 0.5 * du, g.v + 0.5 * dv);
        }
        self.primed = true;
        Ok((g, region, Some(model)))
    }

    /// The support of a detected region: eroded off its rim, but not at the cost of the
    /// region (a thin one, the edges of a smooth object, is eroded less).
    fn eroded_support(&self, region: &SupportMask) -> SupportMask {
        let area = region.as_slice().iter().filter(|&&b| b).count();
        let keep = self.config.loss.min_support_area.max(area / 4);
        let mut radius = self.config.support_erosion;
        let mut mask = erode_mask(region, radius);
        while radius > 0 && mask.as_slice().iter().filter(|&&b| b).count() < keep {
            radius -= 1;
            mask = erode_mask(region, radius);
        }
        mask
    }

    /// Starts a track on `mask`, centred at `centre` (its centre of gravity if `None`).
    fn start_track(&mut self, mask: SupportMask, centre: Option<PixelPoint>, dt: Option<f64>) -> Result<()> {
        let area = mask.as_slice().iter().filter(|&&b| b).count();
        let g = match centre {
            Some(g) => g,
            None => centre_of_gravity(&mask).ok_or(Error::InvalidParameter {
                name: "initial region",
                value: 0.0,
                allowed: "a region with at least one pixel inside the image",
            })?,
        };
        let period = self.config.nominal_frame_period.or(dt).or(self.period);
        self.period = period;
        let filters = match period {
            Some(p) => self.config.filter.filters(p)?,
            // The period is not known before the second frame: the filter starts then.
            None => Filters::None,
        };
        let support_gray = mask_to_gray(&mask);
        let (mask_w, mask_h) = mask.dimensions();
        self.track = Some(Track {
            s0_px: g,
            position: IntegratedPosition::new(self.camera.to_normalized(g))?,
            transport: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            initial_bbox: mask_bounding_box(&mask),
            support_bbox: mask_bounding_box(&mask),
            support: mask.clone(),
            support_gray,
            support_area: area,
            initial_support: mask,
            filters,
            warm: None,
            scales: std::collections::VecDeque::with_capacity(SCALE_HISTORY),
            evidence: Vec::new(),
            centre_offset: (0.0, 0.0),
            left_out: None,
            gated: None,
            hidden: 0,
            own: 0,
            gate_filter: self.config.motion_gate.as_ref().map(GatePredictor::new).transpose()?,
            template: self.config.appearance.map(|_| Template::new(mask_w, mask_h)),
            confirmed: None,
            confirmation: None,
            from_detection: false,
        });
        if let (Some(g), Some(t)) = (self.config.support_growth, &mut self.track) {
            // The detected pixels start inside, by as much as one frame's evidence can take away.
            t.evidence = t
                .initial_support
                .as_slice()
                .iter()
                .map(|&b| if b { g.threshold + g.limit } else { 0.0 })
                .collect();
        }
        self.candidate = None;
        self.state = TrackState::Tracking;
        Ok(())
    }

    /// One tracking step from `previous` to `image`: the track is taken out while the step
    /// runs, and put back unless the step lost it.
    fn track_step(
        &mut self,
        previous: &GrayImage,
        image: &GrayImage,
        dt: f64,
        camera_rotation: Vector2<f64>,
        update: &mut TrackUpdate,
    ) -> Result<()> {
        let mut track = self.track.take().expect("tracking has a track");
        let frame = StepFrame { previous, image, dt, camera_rotation };
        match self.step(&mut track, &frame, update).map(|r| r.or_else(|| self.settle(&mut track))) {
            Ok(None) => {
                self.track = Some(track);
                Ok(())
            }
            Ok(Some(reason)) => {
                self.track = Some(track);
                self.lose(reason);
                Ok(())
            }
            Err(e) => {
                self.track = Some(track);
                Err(e)
            }
        }
    }

    /// The steps of one frame: the fit, the occluders left out of it, the check of its
    /// scale, the centre advanced and filtered, the support moved (and grown), the loss
    /// criteria. `Some(reason)` if the track is lost.
    fn step(
        &mut self,
        track: &mut Track,
        frame: &StepFrame,
        update: &mut TrackUpdate,
    ) -> Result<Option<LossReason>> {
        update.support_area = track.support_area;
        track.hidden = 0;
        track.own = 0;
        let expected = self.expected_displacement(track, frame);
        let (mut estimate, mut fit) = match self.first_estimate(track, frame)? {
            Ok(first) => first,
            Err(reason) => return Ok(Some(reason)),
        };
        if let Some(r) = self.config.occlusion_rejection {
            self.reject_background(track, frame, &r, &mut estimate, &mut fit)?;
        }
        if let Some(g) = self.config.motion_gate {
            if let Some(reason) = self.gate_motion(track, frame, &g, expected, &mut estimate, &mut fit)? {
                return Ok(Some(reason));
            }
            self.observe_gate(track, frame, estimate.model())?;
        }
        let visible = visible_share(track);
        let typical = usual_scale(&track.scales, self.config.motion.scale_floor);
        let scale = estimate.scale();
        let explained = self.check_scale(track, fit.as_ref(), typical, &mut estimate)?;
        if track.scales.len() == SCALE_HISTORY {
            track.scales.pop_front();
        }
        track.scales.push_back(estimate.scale());
        let model = *estimate.model();
        track.warm = Some(model);
        let fit_support = fit.as_ref().map_or(&track.support, |f| &f.0);
        let share = estimate.support_share();
        let mean_weight = mean_over(self.estimator.weights(), fit_support, track.support_bbox);
        if let Some(c) = &mut track.confirmation {
            let weights = track.support_area as f64 * mean_weight;
            c.observe(translation_variance(estimate.scale(), weights, estimate.gradient_energy()));
        }
        update.motion = Some(model);
        update.support_share = Some(share);
        update.mean_weight = Some(mean_weight);
        let previous_centre =
            self.advance_centre(track, frame, &model, fit.as_ref().map(|f| &f.0), update)?;
        let centre = self.transport_support(track, frame, &model, previous_centre);
        let (w, h) = frame.image.dimensions();
        let measures = LossMeasures {
            explained,
            scale,
            typical,
            centre,
            area: track.support_area,
            share,
            mean_weight,
            in_image_share: self.in_image_share(track),
            visible,
        };
        if let Some(reason) = judge_loss(&self.config.loss, &measures, (w, h)) {
            return Ok(Some(reason));
        }
        Ok(self.check_appearance(track, frame, update))
    }

    /// The first estimate of the frame's motion over the support, without the pixels that
    /// followed the background at the previous frame (where they were and moved on with it,
    /// see [`OcclusionRejection`]); with them if too little is left. A failure of the
    /// estimate is the loss it means.
    #[allow(clippy::type_complexity)]
    fn first_estimate(
        &mut self,
        track: &mut Track,
        frame: &StepFrame,
    ) -> Result<std::result::Result<(MotionEstimate, Option<FitSupport>), LossReason>> {
        let StepFrame { previous, image, .. } = *frame;
        let background = self.config.occlusion_rejection.and(track.left_out.take());
        let other = track.gated.as_ref().map(|g| &g.0);
        let groups: Vec<&LeftOut> = background.iter().chain(other).filter(|l| !l.pixels.is_empty()).collect();
        let mut fit: Option<FitSupport> = (!groups.is_empty()).then(|| support_without(track, &groups));
        let gray = fit.as_ref().map_or(&track.support_gray, |f| &f.1);
        let mut estimate = if self.primed {
            self.estimator.estimate_next(image, Some(gray), track.warm.as_ref())
        } else {
            self.estimator.estimate(previous, image, Some(gray), track.warm.as_ref())
        };
        if fit.is_some() && matches!(estimate, Err(Error::Motion(_))) {
            // Too little left without them: the whole support, and the loss criteria judge it.
            fit = None;
            estimate = self.estimator.estimate_again(Some(&track.support_gray), track.warm.as_ref());
        }
        self.primed = true;
        match estimate {
            Ok(e) => Ok(Ok((e, fit))),
            Err(Error::Motion(failure)) => Ok(Err(match failure {
                MotionFailure::TooLittleTexture { .. } => LossReason::TextureGone,
                MotionFailure::TooLittleSupport { .. } => {
                    LossReason::SupportCollapsed { area: track.support_area }
                }
                other => LossReason::EstimationFailed(other),
            })),
            Err(e) => Err(e),
        }
    }

    /// The support's pixels that follow the background's motion better than the object's:
    /// when they are new (an occluder coming in) and enough, the motion is estimated again
    /// without them; all of them are left out of the next frame's first fit.
    fn reject_background(
        &mut self,
        track: &mut Track,
        frame: &StepFrame,
        rejection: &OcclusionRejection,
        estimate: &mut MotionEstimate,
        fit: &mut Option<FitSupport>,
    ) -> Result<()> {
        let StepFrame { previous, image, dt, camera_rotation } = *frame;
        let background = rotation_flow(&self.camera, camera_rotation, dt);
        let (left_out, own) =
            background_pixels(track, previous, image, estimate.model(), &background, rejection);
        track.own = own;
        let current = fit.as_ref().map_or(&track.support, |f| &f.0);
        let fresh = left_out.iter().filter(|&&i| current.as_slice()[i]).count();
        if fresh > 0 && fresh as f64 >= rejection.min_share * track.support_area as f64 {
            let (mut mask, mut gray) =
                fit.clone().unwrap_or_else(|| (track.support.clone(), track.support_gray.clone()));
            for &i in &left_out {
                mask.as_mut_slice()[i] = false;
                gray.as_mut_slice()[i] = 0;
            }
            // The same pair as the first estimate's: its pyramids are kept.
            match self.estimator.estimate_again(Some(&gray), track.warm.as_ref()) {
                Ok(e) => {
                    *estimate = e;
                    *fit = Some((mask, gray));
                }
                // Too little left without them: the estimate so far stands.
                Err(Error::Motion(_)) => {}
                Err(e) => return Err(e),
            }
        }
        let c = self.camera.to_pixel(track.position.position());
        let (bu, bv) = background(c.u, c.v);
        track.hidden += left_out.len();
        track.left_out = Some(LeftOut { pixels: left_out, shift: (bu.round() as i64, bv.round() as i64) });
        Ok(())
    }

    /// The displacement the gate's filter predicts at the centre for this frame (see
    /// [`MotionGate`]), and the background's there.
    fn expected_displacement(&self, track: &Track, frame: &StepFrame) -> Option<(f64, f64)> {
        let m = track.gate_filter.as_ref()?.predicted()?;
        let c = self.camera.to_pixel(track.position.position());
        let (bu, bv) = rotation_flow(&self.camera, frame.camera_rotation, frame.dt)(c.u, c.v);
        Some((m.0 + bu, m.1 + bv))
    }

    /// Feeds the gate's filter with the object's own displacement of the fit kept.
    fn observe_gate(&self, track: &mut Track, frame: &StepFrame, model: &MotionModel) -> Result<()> {
        let Some(f) = track.gate_filter.as_mut() else { return Ok(()) };
        let c = self.camera.to_pixel(track.position.position());
        let (du, dv) = model.displacement(c.u, c.v);
        let (bu, bv) = rotation_flow(&self.camera, frame.camera_rotation, frame.dt)(c.u, c.v);
        f.observe((du - bu, dv - bv))
    }

    /// The predicted motion as a gate (see [`MotionGate`]): a fit that jumped from the
    /// prediction while enough of the support still follows it is refused, the pixels of the
    /// other motion leave it and it is made again from the prediction; the other motion's
    /// pixels are found again at the next frames while it is over the support. `Some` loss
    /// when the fit made again does not follow the prediction either.
    fn gate_motion(
        &mut self,
        track: &mut Track,
        frame: &StepFrame,
        gate: &MotionGate,
        expected: Option<(f64, f64)>,
        estimate: &mut MotionEstimate,
        fit: &mut Option<FitSupport>,
    ) -> Result<Option<LossReason>> {
        let c = self.camera.to_pixel(track.position.position());
        let d = estimate.model().displacement(c.u, c.v);
        let previous_other = track.gated.take().map(|g| g.1);
        let rms = track.gate_filter.as_ref().map_or(0.0, GatePredictor::innovation_rms);
        // Jumps are judged over the fit's own noise about the prediction too.
        let judged = over_noise(gate, rms);
        let refused = expected.filter(|&e| jumped(&judged, d, e)).map(|e| {
            let like = track.warm.unwrap_or(*estimate.model());
            (e, predicted_model(&like, c, e))
        });
        // Over the whole support: the pixels left out of this frame's first fit are found again.
        let mask = &track.support;
        let background: &[usize] = track.left_out.as_ref().map_or(&[], |l| &l.pixels);
        let frames = (frame.previous, frame.image);
        let (other, others) = if let Some((_, predicted)) = &refused {
            let rivals = Rivals { own: predicted, other: estimate.model(), threshold: gate.threshold };
            let (own, others) = split_pixels(mask, track.support_bbox, frames, &rivals, background);
            let (bu, bv) = rotation_flow(&self.camera, frame.camera_rotation, frame.dt)(c.u, c.v);
            // A stop: the background's motion, fitting most of the support.
            let still = (d.0 - bu).hypot(d.1 - bv) <= gate.min_jump && estimate.support_share() >= 0.5;
            let stopped = still && own.len() < others.len() && 2 * others.len() >= track.support_area;
            if stopped || (own.len() as f64) < gate.min_share * track.support_area as f64 {
                // The whole object changed its motion, or its dominant part stopped.
                return Ok(None);
            }
            track.own = own.len();
            (*estimate.model(), others)
        } else if let Some(other) = previous_other {
            let rivals = Rivals { own: estimate.model(), other: &other, threshold: gate.threshold };
            (other, split_pixels(mask, track.support_bbox, frames, &rivals, background).1)
        } else {
            return Ok(None);
        };
        if others.is_empty() && refused.is_none() {
            // The other object has passed.
            return Ok(None);
        }
        track.hidden += others.len();
        if let Some((e, predicted)) = refused {
            if !self.refit_without(track, frame, &others, (e, &predicted), &judged, estimate, fit)? {
                return Ok(Some(LossReason::Occluded { share: visible_share(track) }));
            }
        }
        let (su, sv) = other.displacement(c.u, c.v);
        track.gated =
            Some((LeftOut { pixels: others, shift: (su.round() as i64, sv.round() as i64) }, other));
        Ok(None)
    }

    /// The fit made again without `others`, from the predicted motion: kept (true) if it
    /// follows the prediction.
    #[allow(clippy::too_many_arguments)]
    fn refit_without(
        &mut self,
        track: &Track,
        frame: &StepFrame,
        others: &[usize],
        (expected, predicted): ((f64, f64), &MotionModel),
        gate: &MotionGate,
        estimate: &mut MotionEstimate,
        fit: &mut Option<FitSupport>,
    ) -> Result<bool> {
        let (mut mask, mut gray) =
            fit.clone().unwrap_or_else(|| (track.support.clone(), track.support_gray.clone()));
        for &i in others {
            mask.as_mut_slice()[i] = false;
            gray.as_mut_slice()[i] = 0;
        }
        let c = self.camera.to_pixel(track.position.position());
        match self.estimator.estimate(frame.previous, frame.image, Some(&gray), Some(predicted)) {
            Ok(e) if !jumped(gate, e.model().displacement(c.u, c.v), expected) => {
                *estimate = e;
                *fit = Some((mask, gray));
                Ok(true)
            }
            Ok(_) | Err(Error::Motion(_)) => Ok(false),
            Err(e) => Err(e),
        }
    }

    /// The share of the support the motion explains at the track's usual scale (1 when the
    /// robust scale did not jump).
    ///
    /// The robust scale adapts to the residuals: when the motion stops explaining the
    /// support (the object jumped, the frame changed) the weights stay high but the scale
    /// jumps. So does it when an occluder appears over part of the support, and then the
    /// estimate itself is pulled. Either way the estimate is made again with the scale capped
    /// at twice the track's usual one: the occluder's pixels are then rejected, and the track
    /// is lost only if too little of the support follows the motion at that scale.
    fn check_scale(
        &mut self,
        track: &Track,
        fit: Option<&FitSupport>,
        typical: f64,
        estimate: &mut MotionEstimate,
    ) -> Result<f64> {
        if estimate.scale() <= self.config.loss.max_scale_ratio * typical {
            return Ok(1.0);
        }
        let (fit_support, fit_gray) = fit.map_or((&track.support, &track.support_gray), |f| (&f.0, &f.1));
        let ceiling = (2.0 * typical).max(self.config.motion.scale_floor);
        self.estimator.set_scale_ceiling(ceiling)?;
        let again = self.estimator.estimate_again(Some(fit_gray), track.warm.as_ref());
        self.estimator.set_scale_ceiling(f64::INFINITY)?;
        // Kept only if it goes on with the object's motion: a support left on a still
        // background (the object jumped away) is explained too, by no motion at all.
        let c0 = self.camera.to_pixel(track.position.position());
        let before = track.warm.map(|m| m.displacement(c0.u, c0.v));
        Ok(match again {
            Ok(e) => {
                let (du, dv) = e.model().displacement(c0.u, c0.v);
                let continues =
                    before.is_none_or(|(bu, bv)| (du - bu).hypot(dv - bv) <= 2.0_f64.max(0.5 * bu.hypot(bv)));
                let c = e.scale();
                *estimate = e;
                if continues {
                    explained_share(self.estimator.weights(), fit_support, track.support_bbox, c, ceiling)
                } else {
                    0.0
                }
            }
            Err(_) => 0.0,
        })
    }

    /// Advances the integrated centre by the velocity of `model` (with the rotation's
    /// curvature correction when asked), and filters the object's own motion. Returns the
    /// centre before (pixels).
    fn advance_centre(
        &mut self,
        track: &mut Track,
        frame: &StepFrame,
        model: &MotionModel,
        fit_support: Option<&SupportMask>,
        update: &mut TrackUpdate,
    ) -> Result<PixelPoint> {
        let StepFrame { previous, dt, camera_rotation, .. } = *frame;
        let fit_support = fit_support.unwrap_or(&track.support);
        // Normalized velocity field: the displacement over dt.
        let n = model.to_normalized(&self.camera);
        let [a1, a2, a3, a4, a5, a6] = n.a.map(|v| v / dt);
        let [b1, b2] = n.b.map(|v| v / dt);
        let mut field = ImageMotionModel { a1, a2, a3, a4, a5, a6, b1, b2 };
        if self.config.rotation_curvature_correction && self.config.motion.model == MotionModelKind::Affine {
            let s = track.position.position();
            let d = weighted_rotation_curvature_correction(
                &self.camera,
                previous,
                self.estimator.weights(),
                fit_support,
                track.support_bbox,
                s,
                camera_rotation,
            )
            .unwrap_or_else(|| rotation_curvature_correction(&self.camera, fit_support, s, camera_rotation));
            field.a1 += d.x;
            field.a4 += d.y;
        }
        let before = track.position.position();
        let s_dot = track.position.advance(&field, dt)?;
        let l = rotation_interaction_matrix(track.position.position());
        let measured = s_dot - l * camera_rotation;
        if matches!(track.filters, Filters::None) && self.config.filter != ObjectMotionFilter::None {
            // A track started on the first frame: the period is known from the second.
            let period = *self.period.get_or_insert(dt);
            track.filters = self.config.filter.filters(period)?;
        }
        let filtered = track.filters.filter(measured)?;
        update.image_velocity = Some(s_dot);
        update.object_motion = Some(measured);
        update.object_motion_filtered = filtered;
        Ok(self.camera.to_pixel(before))
    }

    /// Moves the support to the new centre (composing the model into the transport, growing
    /// the support when asked) and recentres on it. Returns the integrated centre (pixels).
    fn transport_support(
        &self,
        track: &mut Track,
        frame: &StepFrame,
        model: &MotionModel,
        previous_centre: PixelPoint,
    ) -> PixelPoint {
        let transport = self.config.support_transport;
        let previous_transport = track.transport;
        // Composed for every transport: the appearance template is warped by it.
        track.transport = compose(&affine_at(model, previous_centre.u, previous_centre.v), &track.transport);
        let centre = self.camera.to_pixel(track.position.position());
        if let Some(g) = self.config.support_growth {
            let background = rotation_flow(&self.camera, frame.camera_rotation, frame.dt);
            let motion = GrowthMotion { model, background: &background, previous_centre, previous_transport };
            grow_support(track, frame.previous, frame.image, &motion, &g, transport, centre);
        }
        move_support(track, transport, centre);
        track.support_area = count_in(&track.support, track.support_bbox);
        if track.from_detection && self.config.support_growth.is_some_and(|g| g.recentre) {
            track.centre_offset = recentring_offset(track, transport);
        }
        centre
    }

    /// The share of the support, moved from the first frame, that falls inside the image:
    /// its pixels inside (the support is clipped to the image) over the first frame's support
    /// scaled by the transport's change of area. 1 when the criterion is off.
    fn in_image_share(&self, track: &Track) -> f64 {
        if self.config.loss.min_in_image_share <= 0.0 {
            return 1.0;
        }
        let first = count_in(&track.initial_support, track.initial_bbox) as f64;
        let scale = match self.config.support_transport {
            SupportTransport::Translation => 1.0,
            SupportTransport::Model => {
                let t = &track.transport;
                (t[0] * t[4] - t[1] * t[3]).abs()
            }
        };
        if first * scale <= 0.0 {
            return 1.0;
        }
        (track.support_area as f64 / (first * scale)).min(1.0)
    }

    /// Scores the support against the object's template (learning from a frame that
    /// confirms it): `Some` loss when it has not looked like the object for the model's
    /// patience.
    fn check_appearance(
        &self,
        track: &mut Track,
        frame: &StepFrame,
        update: &mut TrackUpdate,
    ) -> Option<LossReason> {
        let model = self.config.appearance?;
        let mut template = track.template.take()?;
        let centre = reported_centre(&self.camera, track);
        let integrated = self.camera.to_pixel(track.position.position());
        // The template turns and scales with the composed models whatever the support's
        // transport: a translated template decorrelates from an object that turns or scales
        // (the `turn-scale` preset was lost at its 8th frame), though the motion follows it.
        let to_first = template_map(track, integrated);
        let score = template.observe(
            frame.image,
            &track.support,
            track.support_bbox,
            to_first,
            centre,
            &model,
            visible_share(track),
        );
        update.appearance_score = score;
        if score.is_some_and(|s| s >= model.learn_score) {
            let m = update.object_motion_filtered.or(update.object_motion).unwrap_or_default();
            let velocity = (m.x * self.camera.px(), m.y * self.camera.py());
            track.confirmed = Some(Confirmed { centre, velocity, frame: self.frame });
        }
        let lost = template.below >= model.patience;
        track.template = Some(template);
        lost.then(|| LossReason::AppearanceLost { score: score.unwrap_or(0.0) })
    }

    /// Searches for the lost object: near its predicted centre first, in a window widening
    /// with the frames since it was last confirmed, then around the moving region
    /// differencing finds; takes the track back where the appearance score reaches the
    /// model's. `None` once the object is forgotten (ordinary detection again).
    fn reacquire(
        &mut self,
        previous: &GrayImage,
        image: &GrayImage,
        dt: f64,
        rotation: Vector2<f64>,
    ) -> Result<Option<bool>> {
        let (Some(model), Some(mut lost)) = (self.config.appearance, self.lost_object.take()) else {
            return Ok(None);
        };
        let background = rotation_flow(&self.camera, rotation, dt);
        let shift = background(lost.predicted.u, lost.predicted.v);
        lost.advance(dt, shift, image.dimensions());
        if lost.frames > model.memory_frames {
            return Ok(None);
        }
        let good = |found: Option<(PixelPoint, f64)>| {
            found.filter(|&(c, s)| s >= model.reacquire_score && !self.is_suppressed(c))
        };
        let raw = lost.search(image, lost.predicted, lost.radius(&model));
        let mut found = good(raw);
        if found.is_none() {
            if let Some(region) = self.moving_region(previous, image)? {
                let radius = (region.area() as f64).sqrt() as usize / 2 + 4;
                found = good(lost.search(image, region.centre_of_gravity(), radius));
            }
        }
        let Some((centre, _)) = found else {
            self.lost_object = Some(lost);
            return Ok(Some(false));
        };
        let (w, h) = image.dimensions();
        self.start_track(lost.mask_at(centre, (w, h)), Some(centre), Some(dt))?;
        if self.config.motion_confirmation.is_some() {
            self.retaken = Some(lost.clone());
        }
        if let Some(t) = &mut self.track {
            t.template = Some(Template::from_patch(w, h, &lost.patch, centre, &model));
            t.scales = lost.scales.clone();
            t.confirmed = Some(Confirmed { centre, velocity: lost.velocity, frame: self.frame });
            // The predicted motion is the start: the gate expects the lost object's.
            if let Some(g) = &self.config.motion_gate {
                let (vu, vv) = lost.velocity;
                t.gate_filter = Some(GatePredictor::starting_at(g, (vu * dt, vv * dt))?);
            }
        }
        self.await_confirmation();
        Ok(Some(true))
    }

    /// Keeps the object of a track that ends, to be searched for (with an appearance model,
    /// once its appearance was confirmed); an earlier object is kept if this track never
    /// confirmed its own.
    fn remember(&mut self, track: Track) {
        let (Some(_), Some(template), Some(c)) = (self.config.appearance, track.template, track.confirmed)
        else {
            return;
        };
        if template.patch.is_empty() {
            return;
        }
        let frames = self.frame.saturating_sub(c.frame);
        let t = self.period.unwrap_or(0.0) * frames as f64;
        let (w, h) = (self.camera.width() as f64, self.camera.height() as f64);
        let predicted = PixelPoint::new(
            (c.centre.u + c.velocity.0 * t).clamp(0.0, w - 1.0),
            (c.centre.v + c.velocity.1 * t).clamp(0.0, h - 1.0),
        );
        self.lost_object = Some(LostObject {
            patch: template.patch,
            predicted,
            velocity: c.velocity,
            frames,
            scales: track.scales,
        });
    }

    /// A track to be confirmed, after a frame followed: tracking once its centre has moved
    /// far enough from where it was detected, `Some` loss at the window's end if it has not
    /// (see [`MotionConfirmation`]).
    fn settle(&mut self, track: &mut Track) -> Option<LossReason> {
        let (Some(rule), Some(c)) = (self.config.motion_confirmation, track.confirmation) else {
            return None;
        };
        let s = self.camera.to_pixel(track.position.position());
        match c.judge(&rule, (s.u - track.s0_px.u).hypot(s.v - track.s0_px.v)) {
            Verdict::Confirmed => {
                track.confirmation = None;
                self.retaken = None;
                self.state = TrackState::Tracking;
                None
            }
            Verdict::Pending => None,
            Verdict::Dropped(reason) => {
                let c = reported_centre(&self.camera, track);
                let b = track.support_bbox.map(|b| enclosing(b, c));
                self.suppressed = b.map(|b| (b, self.frame + 1 + rule.suppression_frames));
                // A look-alike that stands still: the object it was taken back as is forgotten.
                self.retaken = None;
                Some(reason)
            }
        }
    }

    /// Ends the track with `reason`. A track never confirmed by its motion is not
    /// remembered (its appearance may be the background's): the object it was taken back
    /// as, if any, is searched for again.
    fn lose(&mut self, reason: LossReason) {
        match self.track.take() {
            Some(track) if track.confirmation.is_none() => self.remember(track),
            Some(_) => self.lost_object = self.retaken.take().or(self.lost_object.take()),
            None => {}
        }
        self.candidate = None;
        self.primed = false;
        self.state = TrackState::Lost(reason);
    }
}

/// The share of the support's pixels that tell the motions apart (by the margins of
/// [`OcclusionRejection`] and [`MotionGate`]) that followed the object's motion at this frame
/// rather than the background's or another object's; 1 when less than [`MIN_EVIDENCE`] of the
/// support tells them apart (the object moves as the background does).
fn visible_share(track: &Track) -> f64 {
    let told = track.own + track.hidden;
    if (told as f64) < MIN_EVIDENCE * track.support_area as f64 {
        return 1.0;
    }
    track.own as f64 / told as f64
}

/// Smallest share of the support telling the motions apart for its visible share to count.
const MIN_EVIDENCE: f64 = 0.05;

/// The grown support's centre of gravity less the detected centre, measured in the track's
/// first frame and carried to the current one by the transport's linear part.
///
/// In the first frame's grid the support does not move: the offset changes only as the
/// support grows. Measured on the current frame's support instead, it would carry that
/// support's placement, rounded to whole pixels (a translation by `round(s - s0)`), and the
/// reported centre would saw-tooth by up to half a pixel around the integrated one.
fn recentring_offset(track: &Track, transport: SupportTransport) -> (f64, f64) {
    let Some(c) = centre_of_gravity(&track.initial_support) else { return track.centre_offset };
    let (du, dv) = (c.u - track.s0_px.u, c.v - track.s0_px.v);
    match transport {
        SupportTransport::Translation => (du, dv),
        SupportTransport::Model => {
            let t = &track.transport;
            (t[0] * du + t[1] * dv, t[3] * du + t[4] * dv)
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

/// The box `[u0, v0, u1, v1]` grown to hold the point `c` too (a track's reported centre
/// may lie off its support).
fn enclosing([u0, v0, u1, v1]: [usize; 4], c: PixelPoint) -> [usize; 4] {
    let (u, v) = (c.u.round().max(0.0) as usize, c.v.round().max(0.0) as usize);
    [u0.min(u), v0.min(v), u1.max(u), v1.max(v)]
}
