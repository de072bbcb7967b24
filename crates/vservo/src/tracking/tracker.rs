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
//! lost:       support collapsed or rejected, robust weights gone, the motion no longer
//!             explaining the support (a jump of the robust scale that a re-estimate at the
//!             usual scale does not survive), no texture, estimation failed, or the centre
//!             left the image; back to detecting.
//! ```
//!
//! `L(s)` is the interaction matrix of the point for `(ωx, ωy)`
//! ([`rotation_interaction_matrix`]); coordinates are normalized (`x = (u - u0) / px`).
//! Detection by differencing assumes a still camera: a caller whose camera moves keeps it
//! still while the tracker is [`TrackState::Detecting`], or gives the initial region.

use nalgebra::{Matrix2, Vector2};

use crate::camera::{CameraIntrinsics, NormalizedPoint, PixelPoint};
use crate::control::image_motion::{rotation_interaction_matrix, ImageMotionModel, IntegratedPosition};
use crate::detection::{
    detect_moving_object, erode_mask, mask_bounding_box, mask_to_gray, refine_region, DetectionParameters,
    MovingObject, SupportMask,
};
use crate::error::{finite, Error, Result};
use crate::estimation::{AdaptiveAccelerationFilter, ColoredNoiseAccelerationFilter, SignalFilter};
use crate::image::{GrayImage, Image};
use crate::motion::{MotionConfig, MotionEstimator, MotionFailure, MotionModel, MotionModelKind};

/// Parameters of the constant-acceleration coloured-noise Kalman filter of the object's own
/// image motion, per component (SPEC section 6); the period is the tracker's frame period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanParameters {
    /// Correlation `ρ` of the coloured noise, in `[0, 1)`.
    pub rho: f64,
    /// Measurement variance `σR²` ((1/s)², normalized units).
    pub sigma_r2: f64,
    /// Coloured-noise variance `σQ1²` ((1/s)²).
    pub sigma_q1_2: f64,
    /// Rate variance `σQ2²` ((1/s²)²).
    pub sigma_q2_2: f64,
}

impl KalmanParameters {
    /// The filter for the period `dt`.
    pub fn filter(&self, dt: f64) -> Result<ColoredNoiseAccelerationFilter> {
        ColoredNoiseAccelerationFilter::new(self.rho, dt, self.sigma_r2, self.sigma_q1_2, self.sigma_q2_2)
    }
}

/// How the support follows the object from frame to frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SupportTransport {
    /// The first support shifted by the integrated displacement of the centre, rounded to
    /// whole pixels (the paper's, and what the built-in rail scenarios use).
    #[default]
    Translation,
    /// The first support warped by the composition of every estimated model since then
    /// (its affine part at the centre for the quadratic model): follows turns and changes
    /// of size.
    Model,
}

/// When a track counts as lost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossCriteria {
    /// Smallest share of the support whose robust weight is over 0.2.
    pub min_support_share: f64,
    /// Smallest mean robust weight over the support.
    pub min_mean_weight: f64,
    /// Smallest support area (pixels inside the image).
    pub min_support_area: usize,
    /// Largest ratio of the estimate's robust scale (Tukey's cut-off) to its median over the
    /// track's last 25 frames before the residuals are checked. The scale adapts to the
    /// residuals, so when the motion stops explaining the support (the object jumped, the
    /// frame changed) the weights stay high but the scale jumps; the track is then lost if
    /// less than `min_support_share` of the support is explained at the usual scale (an
    /// occluder over part of it leaves the rest explained).
    pub max_scale_ratio: f64,
}

impl Default for LossCriteria {
    /// Share 0.25, mean weight 0.25, 20 pixels, scale ratio 4.
    fn default() -> Self {
        Self { min_support_share: 0.25, min_mean_weight: 0.25, min_support_area: 20, max_scale_ratio: 4.0 }
    }
}

/// The detected region made whole by the evidence of the object's motion
/// ([`refine_region`]): the pixels near it that the estimated motion explains better than a
/// still background.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegionRefinement {
    /// How far around the changed region to look (pixels).
    pub margin: usize,
    /// The margin a pixel's residual must clear, per pixel (gray levels, above the noise).
    pub tau: f32,
}

impl Default for RegionRefinement {
    /// 3 pixels, 3 gray levels.
    fn default() -> Self {
        Self { margin: 3, tau: 3.0 }
    }
}

/// Growing the support to the whole moving object, and shrinking it off the background.
///
/// Differencing finds an object's textured, moving parts only. While tracking, every pixel
/// near the support gathers evidence of whose motion it follows:
///
/// ```text
/// δ(p) = (Σ3x3 |I_k - I_{k-1}∘(p - d_bg)| - Σ3x3 |I_k - I_{k-1}∘(p - d_obj)|) / 9,  clamped to ±limit
/// E(q) ← decay · E(q) + δ(p),          q the pixel p in the object's first frame
/// support = largest region of { E > threshold } ∪ (support ∩ { E ≥ -threshold }), holes filled
/// ```
///
/// with `d_obj` the estimated motion and `d_bg` the background's (the image motion of the
/// camera's measured rotation, which does not depend on depth; zero for a still camera).
/// Pixels of the object join the support, pixels that follow the background leave it, and
/// texture-less pixels gather no evidence and stay as they are (holes inside the object are
/// filled). With `recentre`, the reported centre is the grown support's centre of gravity
/// (the object's centre) rather than the integrated detected centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupportGrowth {
    /// How far outside the support to look each frame (pixels): the growth per frame.
    pub margin: usize,
    /// Evidence a pixel needs to belong to the support (gray levels).
    pub threshold: f32,
    /// Largest evidence one frame gives (gray levels).
    pub limit: f32,
    /// Forgetting factor of the evidence, in `(0, 1]`.
    pub decay: f32,
    /// Report the grown support's centre of gravity as the object's centre.
    pub recentre: bool,
}

impl Default for SupportGrowth {
    /// 16 px, threshold 6, limit 12, decay 0.95, recentred.
    fn default() -> Self {
        Self { margin: 16, threshold: 6.0, limit: 12.0, decay: 0.95, recentre: true }
    }
}

/// Leaving out of the fit the support's pixels that follow the background's motion rather than
/// the object's: a still occluder passing in front of the object, or background at the
/// support's rim. Its pixels would pull the robust fit towards their own motion (its scale
/// adapts to the residuals, so once enough of them are in they are inliers).
///
/// After the estimate `d_obj` over the support, each support pixel `p` of the previous frame
/// gets the evidence (as in [`SupportGrowth`])
///
/// ```text
/// δ(p) = (Σ3x3 |I_{k-1} - I_k∘(p + d_bg)| - Σ3x3 |I_{k-1} - I_k∘(p + d_obj)|) / 9
/// ```
///
/// with `d_bg` the image motion of the camera's measured rotation (zero for a still camera).
/// Pixels with `δ < -threshold` fit the background's motion better than the object's by that
/// margin leave the fit: at the next frame, where they were and moved on with the background
/// (one pixel wider), they are left out of its first estimate; and when the pixels newly found
/// are at least `min_share` of the support (an occluder coming in), the motion of this frame is
/// estimated again without them. The object's motion, its loss criteria and its centre are
/// those of the remaining support. The test is made again at every frame, so the pixels come
/// back when the occluder has passed. Where the object moves as the
/// background does, `δ` is noise around zero and nothing is left out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OcclusionRejection {
    /// Margin (gray levels, 3×3 mean) by which a pixel must fit the background's motion better.
    pub threshold: f32,
    /// Smallest share of the support following the background before the motion is
    /// estimated again without it (below it, the robust fit's own weights suffice).
    pub min_share: f64,
}

impl Default for OcclusionRejection {
    /// 3 gray levels (the sensor noise's 3×3 mean difference stays well under 1), 2 % of the
    /// support.
    fn default() -> Self {
        Self { threshold: 3.0, min_share: 0.02 }
    }
}

/// A region given by the caller instead of a detection.
#[derive(Debug, Clone, PartialEq)]
pub enum InitialRegion {
    /// A rectangle `(u, v, width, height)` in pixels; its centre is the initial centre.
    Rectangle {
        /// Left column.
        u: usize,
        /// Top row.
        v: usize,
        /// Width (pixels).
        width: usize,
        /// Height (pixels).
        height: usize,
    },
    /// A mask of the image's size; its centre of gravity is the initial centre.
    Mask(SupportMask),
}

/// What the tracker filters the object's own image motion with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectMotionFilter {
    /// No filter: `∂ŝ/∂t` is not estimated (the classical law, or a law with its own filter).
    None,
    /// The constant-acceleration coloured-noise Kalman filter (Crétual & Chaumette).
    ColoredNoise(KalmanParameters),
    /// The same filter with innovation-adaptive covariance
    /// ([`AdaptiveAccelerationFilter`]): a start or a stop is taken at once instead of
    /// through the rate state.
    Adaptive {
        /// The underlying filter's parameters.
        parameters: KalmanParameters,
        /// Threshold on the normalized squared innovation (≥ 1).
        threshold: f64,
        /// Give the filter's one-step prediction `x̂_{k+1|k}` rather than its estimate
        /// `x̂_{k|k}`: for a loop whose command acts about one period after the image.
        predict_ahead: bool,
    },
}

impl ObjectMotionFilter {
    /// The two per-component filters for the period `period`.
    fn filters(&self, period: f64) -> Result<Filters> {
        Ok(match *self {
            ObjectMotionFilter::None => Filters::None,
            ObjectMotionFilter::ColoredNoise(k) => {
                let f = k.filter(period)?;
                Filters::ColoredNoise(Box::new([f.clone(), f]))
            }
            ObjectMotionFilter::Adaptive { parameters: k, threshold, predict_ahead } => {
                let f = AdaptiveAccelerationFilter::new(
                    k.rho,
                    period,
                    k.sigma_r2,
                    k.sigma_q1_2,
                    k.sigma_q2_2,
                    threshold,
                )?;
                Filters::Adaptive(Box::new([f.clone(), f]), predict_ahead)
            }
        })
    }
}

/// The tracker's options.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerConfig {
    /// The motion estimator's options (model, pyramid levels, illumination, ...).
    pub motion: MotionConfig,
    /// Detection by differencing.
    pub detection: DetectionParameters,
    /// Two successive detections agree when their areas are within 20 % and their centres
    /// of gravity within this distance (pixels); `None`: half the side of a square of the
    /// region's area (an object moves less than half its size between frames).
    pub confirmation_distance: Option<f64>,
    /// Erosion (pixels) of the detected region before it is the support: the detected region
    /// is the union of two footprints, and its rim overlaps the background.
    pub support_erosion: usize,
    /// Move the detected centre of gravity by half the displacement estimated over the
    /// detected region (from the midpoint of the two footprints to the current position).
    pub half_displacement_correction: bool,
    /// Make the detected region whole from the evidence of the object's motion before its
    /// centre and support are taken (`None`: the changed region as it is, the paper's).
    pub refinement: Option<RegionRefinement>,
    /// How the support follows the object.
    pub support_transport: SupportTransport,
    /// Grow the support to the whole object from the evidence of its motion (`None`: the
    /// support is the detected region, moved).
    pub support_growth: Option<SupportGrowth>,
    /// The filter of the object's own image motion.
    pub filter: ObjectMotionFilter,
    /// Leave the support's pixels that follow the background's motion out of the fit
    /// (`None`: every support pixel is fitted, the robust weights alone reject outliers).
    pub occlusion_rejection: Option<OcclusionRejection>,
    /// With the affine model, add to the velocity at `s` the part of the camera rotation's
    /// field the affine fit over the support cannot hold (see [`rotation_curvature_correction`]);
    /// `false`: the affine model's velocity at `s` as it is (the paper's).
    pub rotation_curvature_correction: bool,
    /// When a track is lost.
    pub loss: LossCriteria,
    /// After a loss, go back to detection at the next frame (otherwise stay lost until
    /// [`Tracker::restart`] or [`Tracker::start_at`]).
    pub redetect_after_loss: bool,
    /// The sensor's nominal frame period (s). Time stamps jitter: an interval within 10⁻⁶
    /// (relative) of it is taken as exactly it, a longer one (a dropped frame) as measured.
    /// `None`: every interval as measured.
    pub nominal_frame_period: Option<f64>,
    /// A region to track from the first frame on, skipping detection.
    pub initial_region: Option<InitialRegion>,
    /// Look for moving objects only in this window `(u, v, width, height)` (pixels): the one
    /// object inside it, where several move.
    pub detection_window: Option<(usize, usize, usize, usize)>,
}

impl Default for TrackerConfig {
    /// Affine model on 4 levels, threshold 10 gray levels, closing 2 px, regions of at least
    /// 200 pixels, detections confirmed within half the region's size, erosion 2 px, the half
    /// displacement correction, the region refined by the motion's evidence (3 px, 3 gray
    /// levels), the support shifted by the integrated displacement, and the
    /// coloured-noise filter with `ρ = 0.3, σR² = 1e-5, σQ1² = 1e-6, σQ2² = 1e-2`; the
    /// rotation curvature correction off (the paper's affine velocity; the built-in rail
    /// turns it on); the pixels following the background left out of the fit.
    fn default() -> Self {
        let mut motion = MotionConfig::new(crate::motion::MotionModelKind::Affine);
        motion.levels = 4;
        Self {
            motion,
            detection: DetectionParameters {
                threshold: 10.0,
                closing_radius: 2,
                fill_holes: true,
                min_area: 200,
            },
            confirmation_distance: None,
            support_erosion: 2,
            half_displacement_correction: true,
            refinement: Some(RegionRefinement::default()),
            support_transport: SupportTransport::Translation,
            support_growth: None,
            filter: ObjectMotionFilter::ColoredNoise(KalmanParameters {
                rho: 0.3,
                sigma_r2: 1e-5,
                sigma_q1_2: 1e-6,
                sigma_q2_2: 1e-2,
            }),
            rotation_curvature_correction: false,
            occlusion_rejection: Some(OcclusionRejection::default()),
            loss: LossCriteria::default(),
            redetect_after_loss: true,
            nominal_frame_period: None,
            initial_region: None,
            detection_window: None,
        }
    }
}

/// Why a track was lost.
#[derive(Debug, Clone, PartialEq)]
pub enum LossReason {
    /// The support left the image or shrank below the smallest area.
    SupportCollapsed {
        /// Support pixels left inside the image.
        area: usize,
    },
    /// Too small a share of the support follows the estimated motion.
    SupportRejected {
        /// Share of the support with a weight over 0.2.
        share: f64,
    },
    /// The robust weights over the support are low: the support no longer moves as one.
    WeightsGone {
        /// Mean robust weight over the support.
        mean_weight: f64,
    },
    /// The motion no longer explains the support: the robust scale jumped.
    MotionUnexplained {
        /// The estimate's robust scale (gray levels).
        scale: f64,
        /// Its median over the track's recent frames.
        typical: f64,
    },
    /// The support has no texture left to measure motion on (a flat frame, say).
    TextureGone,
    /// The motion estimate failed otherwise.
    EstimationFailed(MotionFailure),
    /// The centre left the image.
    LeftImage {
        /// The centre (pixels) when it left.
        centre: PixelPoint,
    },
}

impl std::fmt::Display for LossReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LossReason::SupportCollapsed { area } => write!(f, "support collapsed ({area} pixels left)"),
            LossReason::SupportRejected { share } => {
                write!(f, "support rejected (only {:.0} % follows the motion)", share * 100.0)
            }
            LossReason::WeightsGone { mean_weight } => {
                write!(f, "robust weights gone (mean weight {mean_weight:.2})")
            }
            LossReason::MotionUnexplained { scale, typical } => write!(
                f,
                "the motion no longer explains the support (robust scale {scale:.1} gray levels, usually {typical:.1})"
            ),
            LossReason::TextureGone => write!(f, "no texture left on the support"),
            LossReason::EstimationFailed(e) => write!(f, "motion estimation failed: {e}"),
            LossReason::LeftImage { centre } => {
                write!(f, "centre left the image at ({:.1}, {:.1})", centre.u, centre.v)
            }
        }
    }
}

impl LossReason {
    /// A short machine-readable name (`support_collapsed`, `weights_gone`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            LossReason::SupportCollapsed { .. } => "support_collapsed",
            LossReason::SupportRejected { .. } => "support_rejected",
            LossReason::WeightsGone { .. } => "weights_gone",
            LossReason::MotionUnexplained { .. } => "motion_unexplained",
            LossReason::TextureGone => "texture_gone",
            LossReason::EstimationFailed(_) => "estimation_failed",
            LossReason::LeftImage { .. } => "left_image",
        }
    }
}

/// Where the tracker is.
#[derive(Debug, Clone, PartialEq)]
pub enum TrackState {
    /// Waiting for motion: detection by differencing.
    Detecting,
    /// Following the object (including the frame of its detection).
    Tracking,
    /// The track was lost at this frame, for this reason.
    Lost(LossReason),
}

impl TrackState {
    /// `detecting`, `tracking` or `lost`.
    pub fn name(&self) -> &'static str {
        match self {
            TrackState::Detecting => "detecting",
            TrackState::Tracking => "tracking",
            TrackState::Lost(_) => "lost",
        }
    }
}

/// What one [`Tracker::update`] found. Position and motion fields are `None` unless the
/// state is [`TrackState::Tracking`]; the support of this frame is [`Tracker::support`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrackUpdate {
    /// The state after this frame.
    pub state: TrackState,
    /// Index of the frame (updates since the tracker was made, from 0).
    pub frame: usize,
    /// The frame's time stamp (s).
    pub time: f64,
    /// Whether the object was detected (or the initial region taken) at this frame: no
    /// motion was measured yet.
    pub started: bool,
    /// The object's centre `s_k` (pixels).
    pub centre: Option<PixelPoint>,
    /// The object's centre `s_k` (normalized).
    pub centre_normalized: Option<NormalizedPoint>,
    /// The estimated motion from the previous frame to this one (pixel displacements).
    pub motion: Option<MotionModel>,
    /// The object's image velocity `ṡ_k` (normalized, 1/s).
    pub image_velocity: Option<Vector2<f64>>,
    /// The object's own image motion `∂s/∂t = ṡ - L ŵ` (normalized, 1/s), unfiltered.
    pub object_motion: Option<Vector2<f64>>,
    /// The same, Kalman-filtered (with [`ObjectMotionFilter::None`], not estimated).
    pub object_motion_filtered: Option<Vector2<f64>>,
    /// Pixels of the support the motion was estimated on.
    pub support_area: usize,
    /// Share of the support whose robust weight is over 0.2.
    pub support_share: Option<f64>,
    /// Mean robust weight over the support.
    pub mean_weight: Option<f64>,
}

/// The two filters of `∂s/∂t`, one per component.
#[derive(Debug, Clone)]
enum Filters {
    None,
    ColoredNoise(Box<[ColoredNoiseAccelerationFilter; 2]>),
    /// The adaptive filters, and whether their prediction is the output.
    Adaptive(Box<[AdaptiveAccelerationFilter; 2]>, bool),
}

impl Filters {
    fn filter(&mut self, measured: Vector2<f64>) -> Result<Option<Vector2<f64>>> {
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

/// The state of a track in progress.
#[derive(Debug, Clone)]
struct Track {
    /// The support when the track started.
    initial_support: SupportMask,
    /// Its centre then (pixels).
    s0_px: PixelPoint,
    position: IntegratedPosition,
    /// Affine map `[a b c; d e f]` from the first frame to the current one (pixels), for
    /// [`SupportTransport::Model`].
    transport: [f64; 6],
    /// Bounding box of `initial_support`.
    initial_bbox: Option<[usize; 4]>,
    /// The support in the current frame (image 1 of the next estimate).
    support: SupportMask,
    /// A box holding every set pixel of `support`.
    support_bbox: Option<[usize; 4]>,
    support_gray: GrayImage,
    support_area: usize,
    filters: Filters,
    warm: Option<MotionModel>,
    /// Robust scales of the last frames, oldest first.
    scales: std::collections::VecDeque<f64>,
    /// Evidence of each pixel of the first frame belonging to the object (support growth).
    evidence: Vec<f32>,
    /// Reported centre minus integrated centre (pixels): the grown support's centre of
    /// gravity against the detected one.
    centre_offset: (f64, f64),
    /// The support's pixels that followed the background at the last frame.
    left_out: Option<LeftOut>,
}

/// Pixels of the support left out of the fit (see [`OcclusionRejection`]).
#[derive(Debug, Clone)]
struct LeftOut {
    /// Their indices in the image of the frame they were found in.
    pixels: Vec<usize>,
    /// The background's displacement (whole pixels) from that frame to the next.
    shift: (i64, i64),
}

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
        };
        if let Some(region) = self.pending_region.take() {
            self.start_track(region_mask(&region, w, h)?, None, dt)?;
            update.started = true;
        } else if let (Some(previous), Some(dt)) = (self.previous.take(), dt) {
            match self.state {
                TrackState::Detecting => {
                    update.started = self.detect(&previous, image, dt)?;
                }
                TrackState::Tracking => {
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
        if let (TrackState::Tracking, Some(track)) = (&self.state, &self.track) {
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
    fn detect(&mut self, previous: &GrayImage, image: &GrayImage, dt: f64) -> Result<bool> {
        let found = match self.config.detection_window {
            None => detect_moving_object(previous, image, &self.config.detection)?,
            Some(window) => {
                let crop = |im: &GrayImage| crop_image(im, window);
                let (a, b) = (crop(previous)?, crop(image)?);
                detect_moving_object(&a, &b, &self.config.detection)?
                    .map(|o| {
                        let (w, h) = image.dimensions();
                        let (u0, v0, cw, ch) = window;
                        let small = o.mask();
                        let mask = Image::from_fn(w, h, |u, v| {
                            (u0..u0 + cw).contains(&u)
                                && (v0..v0 + ch).contains(&v)
                                && small.at(u - u0, v - v0)
                        });
                        MovingObject::from_mask(mask, o.changed_pixels())
                    })
                    .transpose()?
                    .flatten()
            }
        };
        // While the object starts moving, the changed region is only part of it: accept a
        // detection once two successive ones agree (areas within 20 %, centres of gravity
        // close).
        let confirmed = match (&self.candidate, &found) {
            (Some(a), Some(b)) => {
                let (ga, gb) = (a.centre_of_gravity(), b.centre_of_gravity());
                let ratio = a.area() as f64 / b.area() as f64;
                let distance = self.config.confirmation_distance.unwrap_or(0.5 * (b.area() as f64).sqrt());
                (0.8..1.25).contains(&ratio) && (ga.u - gb.u).hypot(ga.v - gb.v) < distance
            }
            _ => false,
        };
        self.candidate = found.clone();
        let (true, Some(found)) = (confirmed, found) else { return Ok(false) };
        let mut g = found.centre_of_gravity();
        let mut region = found.into_mask();
        let mut warm = None;
        if self.config.half_displacement_correction || self.config.refinement.is_some() {
            let support = mask_to_gray(&erode_mask(&region, self.config.support_erosion));
            // Kept as is if the estimate fails.
            if let Ok(e) = self.estimator.estimate(previous, image, Some(&support), None) {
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
                    // The changed region is the union of the object's footprints in both
                    // images: its centre of gravity lies midway between the two positions.
                    // Half the displacement estimated over it moves it onto the current one.
                    let (du, dv) = model.displacement(g.u, g.v);
                    g = PixelPoint::new(g.u + 0.5 * du, g.v + 0.5 * dv);
                }
                warm = Some(model);
                self.primed = true;
            }
        }
        // Erosion keeps the support off the region's rim, but not at the cost of the region: a
        // thin one (the edges of a smooth object) is eroded less.
        let area = region.as_slice().iter().filter(|&&b| b).count();
        let keep = self.config.loss.min_support_area.max(area / 4);
        let mut radius = self.config.support_erosion;
        let mut mask = erode_mask(&region, radius);
        while radius > 0 && mask.as_slice().iter().filter(|&&b| b).count() < keep {
            radius -= 1;
            mask = erode_mask(&region, radius);
        }
        self.start_track(mask, Some(g), Some(dt))?;
        if let Some(t) = &mut self.track {
            t.warm = warm;
        }
        Ok(true)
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

    /// One tracking step from `previous` to `image`.
    fn track_step(
        &mut self,
        previous: &GrayImage,
        image: &GrayImage,
        dt: f64,
        camera_rotation: Vector2<f64>,
        update: &mut TrackUpdate,
    ) -> Result<()> {
        let track = self.track.as_mut().expect("tracking has a track");
        update.support_area = track.support_area;
        // The pixels that followed the background at the previous frame, where they were and
        // moved on with it: the first fit is made without them (see `OcclusionRejection`).
        let rejection = self.config.occlusion_rejection;
        let enough =
            |r: &OcclusionRejection, n: usize| n > 0 && n as f64 >= r.min_share * track.support_area as f64;
        let mut fit: Option<(SupportMask, GrayImage)> = match (rejection, track.left_out.take()) {
            (Some(_), Some(l)) if !l.pixels.is_empty() => Some(support_without(track, &l.pixels, l.shift)),
            _ => None,
        };
        let gray = fit.as_ref().map_or(&track.support_gray, |f| &f.1);
        let mut estimate = if self.primed {
            self.estimator.estimate_next(image, Some(gray), track.warm.as_ref())
        } else {
            self.estimator.estimate(previous, image, Some(gray), track.warm.as_ref())
        };
        if fit.is_some() && matches!(estimate, Err(Error::Motion(_))) {
            // Too little left without them: the whole support, and the loss criteria judge it.
            fit = None;
            estimate =
                self.estimator.estimate(previous, image, Some(&track.support_gray), track.warm.as_ref());
        }
        self.primed = true;
        let mut estimate = match estimate {
            Ok(e) => e,
            Err(Error::Motion(failure)) => {
                let reason = match failure {
                    MotionFailure::TooLittleTexture { .. } => LossReason::TextureGone,
                    MotionFailure::TooLittleSupport { .. } => {
                        LossReason::SupportCollapsed { area: track.support_area }
                    }
                    other => LossReason::EstimationFailed(other),
                };
                self.lose(reason);
                return Ok(());
            }
            Err(e) => return Err(e),
        };
        if let Some(r) = rejection {
            let background = rotation_flow(&self.camera, camera_rotation, dt);
            let left_out = background_pixels(track, previous, image, estimate.model(), &background, &r);
            // Pixels newly found following the background (an occluder coming in): the
            // motion is estimated again without them.
            let current = fit.as_ref().map_or(&track.support, |f| &f.0);
            let fresh = left_out.iter().filter(|&&i| current.as_slice()[i]).count();
            if enough(&r, fresh) {
                let (mut mask, mut gray) =
                    fit.clone().unwrap_or_else(|| (track.support.clone(), track.support_gray.clone()));
                for &i in &left_out {
                    mask.as_mut_slice()[i] = false;
                    gray.as_mut_slice()[i] = 0;
                }
                match self.estimator.estimate(previous, image, Some(&gray), track.warm.as_ref()) {
                    Ok(e) => {
                        estimate = e;
                        fit = Some((mask, gray));
                    }
                    // Too little left without them: the estimate so far stands.
                    Err(Error::Motion(_)) => {}
                    Err(e) => return Err(e),
                }
            }
            let c = self.camera.to_pixel(track.position.position());
            let (bu, bv) = background(c.u, c.v);
            track.left_out =
                Some(LeftOut { pixels: left_out, shift: (bu.round() as i64, bv.round() as i64) });
        }
        let (fit_support, fit_gray) = match &fit {
            Some((mask, gray)) => (mask, gray),
            None => (&track.support, &track.support_gray),
        };
        let loss = self.config.loss;
        let typical = if track.scales.is_empty() {
            self.config.motion.scale_floor
        } else {
            let mut sorted: Vec<f64> = track.scales.iter().copied().collect();
            sorted.sort_by(f64::total_cmp);
            sorted[sorted.len() / 2]
        };
        // The robust scale adapts to the residuals: when the motion stops explaining the
        // support (the object jumped, the frame changed) the weights stay high but the scale
        // jumps. So does it when an occluder appears over part of the support, and then the
        // estimate itself is pulled. Either way the estimate is made again with the scale
        // capped at twice the track's usual one: the occluder's pixels are then rejected, and the
        // track is lost only if too little of the support follows the motion at that scale.
        let scale = estimate.scale();
        let mut explained = 1.0;
        if scale > loss.max_scale_ratio * typical {
            let ceiling = (2.0 * typical).max(self.config.motion.scale_floor);
            self.estimator.set_scale_ceiling(ceiling)?;
            let again = self.estimator.estimate(previous, image, Some(fit_gray), track.warm.as_ref());
            self.estimator.set_scale_ceiling(f64::INFINITY)?;
            // Kept only if it goes on with the object's motion: a support left on a still
            // background (the object jumped away) is explained too, by no motion at all.
            let c0 = self.camera.to_pixel(track.position.position());
            let before = track.warm.map(|m| m.displacement(c0.u, c0.v));
            explained = match again {
                Ok(e) => {
                    let (du, dv) = e.model().displacement(c0.u, c0.v);
                    let continues = before
                        .is_none_or(|(bu, bv)| (du - bu).hypot(dv - bv) <= 2.0_f64.max(0.5 * bu.hypot(bv)));
                    let c = e.scale();
                    estimate = e;
                    if continues {
                        explained_share(self.estimator.weights(), fit_support, track.support_bbox, c, ceiling)
                    } else {
                        0.0
                    }
                }
                Err(_) => 0.0,
            };
        }
        if track.scales.len() == SCALE_HISTORY {
            track.scales.pop_front();
        }
        track.scales.push_back(estimate.scale());
        let model = *estimate.model();
        track.warm = Some(model);
        let share = estimate.support_share();
        let mean_weight = mean_over(self.estimator.weights(), fit_support, track.support_bbox);
        update.motion = Some(model);
        update.support_share = Some(share);
        update.mean_weight = Some(mean_weight);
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
        let previous_transport = track.transport;
        let previous_centre = self.camera.to_pixel(before);
        if self.config.support_transport == SupportTransport::Model {
            track.transport =
                compose(&affine_at(&model, previous_centre.u, previous_centre.v), &track.transport);
        }
        let centre = self.camera.to_pixel(track.position.position());
        let (w, h) = image.dimensions();
        if let Some(g) = self.config.support_growth {
            let background = rotation_flow(&self.camera, camera_rotation, dt);
            grow_support(
                track,
                previous,
                image,
                &model,
                &background,
                &g,
                self.config.support_transport,
                previous_centre,
                previous_transport,
                centre,
            );
        }
        move_support(track, self.config.support_transport, centre);
        track.support_area = count_in(&track.support, track.support_bbox);
        if self.config.support_growth.is_some_and(|g| g.recentre) {
            if let Some(c) = centre_of_gravity(&track.support) {
                track.centre_offset = (c.u - centre.u, c.v - centre.v);
            }
        }
        let reason = if explained < loss.min_support_share {
            Some(LossReason::MotionUnexplained { scale, typical })
        } else if !(centre.u >= -0.5
            && centre.v >= -0.5
            && centre.u < w as f64 - 0.5
            && centre.v < h as f64 - 0.5)
        {
            Some(LossReason::LeftImage { centre })
        } else if track.support_area < loss.min_support_area {
            Some(LossReason::SupportCollapsed { area: track.support_area })
        } else if share < loss.min_support_share {
            Some(LossReason::SupportRejected { share })
        } else if mean_weight < loss.min_mean_weight {
            Some(LossReason::WeightsGone { mean_weight })
        } else {
            None
        };
        if let Some(reason) = reason {
            self.lose(reason);
        }
        Ok(())
    }

    /// Ends the track with `reason`.
    fn lose(&mut self, reason: LossReason) {
        self.track = None;
        self.candidate = None;
        self.primed = false;
        self.state = TrackState::Lost(reason);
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

/// The image motion (pixels over `dt`) of a camera rotation `(ωx, ωy)`, whatever the depth:
/// `ṗ = L(x, y) ω` with the point's rotation interaction matrix.
fn rotation_flow(
    camera: &CameraIntrinsics,
    rotation: Vector2<f64>,
    dt: f64,
) -> impl Fn(f64, f64) -> (f64, f64) {
    let (px, py, u0, v0) = (camera.px(), camera.py(), camera.u0(), camera.v0());
    move |u, v| {
        if rotation == Vector2::zeros() {
            return (0.0, 0.0);
        }
        let (x, y) = ((u - u0) / px, (v - v0) / py);
        let l = rotation_interaction_matrix(NormalizedPoint::new(x, y));
        let m = l * rotation * dt;
        (m.x * px, m.y * py)
    }
}

/// The support's pixels (indices in the image) that follow the background's motion
/// `background` better than the object's `model` by the rejection's margin (see
/// [`OcclusionRejection`]).
fn background_pixels(
    track: &Track,
    previous: &GrayImage,
    image: &GrayImage,
    model: &MotionModel,
    background: &impl Fn(f64, f64) -> (f64, f64),
    rejection: &OcclusionRejection,
) -> Vec<usize> {
    // The support is in the previous frame (image 1 of the estimate): compare it with the
    // current frame displaced by either motion.
    let mut out = Vec::new();
    let Some(field) =
        EvidenceField::new(&track.support, track.support_bbox, 0, previous, image, model, background, false)
    else {
        return out;
    };
    let w = track.support.width();
    field.for_each(|u, v, e| {
        if e < -rejection.threshold && track.support.at(u, v) {
            out.push(v * w + u);
        }
    });
    out
}

/// The support (mask and gray mask) without `pixels` (indices in the image of the previous
/// frame), where they were and moved by `shift` (the background's, rounded), widened by one
/// pixel around: an occluder moves on with the background, background at the support's rim
/// stays where it was relative to the support.
fn support_without(track: &Track, pixels: &[usize], shift: (i64, i64)) -> (SupportMask, GrayImage) {
    let (mut mask, mut gray) = (track.support.clone(), track.support_gray.clone());
    let (w, h) = (mask.width() as i64, mask.height() as i64);
    let shifts: &[(i64, i64)] = if shift == (0, 0) { &[(0, 0)] } else { &[(0, 0), shift] };
    for &i in pixels {
        for &(su, sv) in shifts {
            let (u, v) = ((i as i64 % w) + su, (i as i64 / w) + sv);
            for b in (v - 1).max(0)..=(v + 1).min(h - 1) {
                for a in (u - 1).max(0)..=(u + 1).min(w - 1) {
                    let j = (b * w + a) as usize;
                    mask.as_mut_slice()[j] = false;
                    gray.as_mut_slice()[j] = 0;
                }
            }
        }
    }
    (mask, gray)
}

/// The evidence `e_bg - e_obj` (per pixel, before the 3×3 sums) of the pixels of one frame
/// near its support, over the support's dilated bounding box: `forward` compares the current
/// frame with the previous one displaced (`p - d`), otherwise the previous frame with the
/// current one displaced (`p + d`).
struct EvidenceField {
    near: SupportMask,
    bbox: [usize; 4],
    diff: Vec<f32>,
}

impl EvidenceField {
    #[allow(clippy::too_many_arguments)]
    fn new(
        support: &SupportMask,
        support_bbox: Option<[usize; 4]>,
        margin: usize,
        this: &GrayImage,
        other: &GrayImage,
        model: &MotionModel,
        background: &impl Fn(f64, f64) -> (f64, f64),
        forward: bool,
    ) -> Option<Self> {
        // The neighbourhood of the support, in its box grown by the margin.
        let [s0, t0, s1, t1] = support_bbox?;
        let (w, h) = support.dimensions();
        let reach = margin + 1;
        let (u0, v0) = (s0.saturating_sub(reach), t0.saturating_sub(reach));
        let (u1, v1) = ((s1 + reach).min(w - 1), (t1 + reach).min(h - 1));
        let bw = u1 - u0 + 1;
        let crop = Image::from_fn(bw, v1 - v0 + 1, |u, v| support.at(u0 + u, v0 + v));
        let near = crate::detection::dilate_mask(&crop, reach);
        let sign = if forward { -1.0 } else { 1.0 };
        let mut diff = vec![0f32; bw * (v1 - v0 + 1)];
        for v in v0..=v1 {
            for u in u0..=u1 {
                // Outside the neighbourhood no evidence is read (its rim's sums take 0 there).
                if !near.at(u - u0, v - v0) {
                    continue;
                }
                let c = f32::from(this.at(u, v));
                // Through i64: one instruction each (see `Image::bilinear`).
                let (x, y) = (u as i64 as f64, v as i64 as f64);
                let (ou, ov) = model.displacement(x, y);
                let (bu, bv) = background(x, y);
                let object = other.bilinear(x + sign * ou, y + sign * ov);
                // A still background (a still camera): the pixel itself, no interpolation.
                let still = if bu == 0.0 && bv == 0.0 {
                    Some(f32::from(other.at(u, v)))
                } else {
                    other.bilinear(x + sign * bu, y + sign * bv)
                };
                if let (Some(a), Some(b)) = (object, still) {
                    diff[(v - v0) * bw + (u - u0)] = (c - b).abs() - (c - a).abs();
                }
            }
        }
        Some(Self { near, bbox: [u0, v0, u1, v1], diff })
    }

    /// `(u, v, Σ3x3 diff / 9)` for every pixel near the support, away from the box's rim.
    fn for_each(&self, mut f: impl FnMut(usize, usize, f32)) {
        let [u0, v0, u1, v1] = self.bbox;
        let bw = u1 - u0 + 1;
        for v in (v0 + 1)..v1 {
            for u in (u0 + 1)..u1 {
                if !self.near.at(u - u0, v - v0) {
                    continue;
                }
                let mut sum = 0.0;
                for b in v - 1..=v + 1 {
                    let row = &self.diff[(b - v0) * bw..][..bw];
                    sum += row[u - 1 - u0] + row[u - u0] + row[u + 1 - u0];
                }
                f(u, v, sum / 9.0);
            }
        }
    }
}

/// One frame of support growth (see [`SupportGrowth`]). Each direction alone is fooled by
/// one strip along the object's edge: comparing the current frame with the previous one, the
/// strip the object uncovered looks like the object (the background behind it, displaced,
/// looks like itself); comparing the previous frame with the current one, the strip it is
/// about to cover does. The two strips fall on opposite sides of the object, so a pixel of the
/// first frame takes the smaller of its two evidences.
#[allow(clippy::too_many_arguments)]
fn grow_support(
    track: &mut Track,
    previous: &GrayImage,
    image: &GrayImage,
    model: &MotionModel,
    background: &impl Fn(f64, f64) -> (f64, f64),
    growth: &SupportGrowth,
    transport: SupportTransport,
    previous_centre: PixelPoint,
    previous_transport: [f64; 6],
    centre: PixelPoint,
) {
    let (w, h) = image.dimensions();
    // The evidence of this frame lies near the first frame's support: everything is done in
    // that box of the first frame, `window`, so the cost follows the object's size.
    let Some([a0, b0, a1, b1]) = track.initial_bbox else { return };
    let reach = 2 * (growth.margin + 2);
    let (u0, v0) = (a0.saturating_sub(reach), b0.saturating_sub(reach));
    let (u1, v1) = ((a1 + reach).min(w - 1), (b1 + reach).min(h - 1));
    let (ww, wh) = (u1 - u0 + 1, v1 - v0 + 1);
    let in_window = |(qu, qv): (usize, usize)| {
        ((u0..=u1).contains(&qu) && (v0..=v1).contains(&qv)).then(|| (qv - v0) * ww + (qu - u0))
    };
    let mut backward_evidence = vec![f32::NAN; ww * wh];
    // The support of the previous frame is the one the estimate used.
    if let Some(field) = EvidenceField::new(
        &track.support,
        track.support_bbox,
        growth.margin,
        previous,
        image,
        model,
        background,
        false,
    ) {
        let to_first = first_frame_map(track, transport, previous_centre, &previous_transport);
        field.for_each(|u, v, e| {
            if let Some(i) = to_first(u as f64, v as f64).and_then(in_window) {
                backward_evidence[i] = e;
            }
        });
    }
    move_support(track, transport, centre);
    if let Some(field) = EvidenceField::new(
        &track.support,
        track.support_bbox,
        growth.margin,
        image,
        previous,
        model,
        background,
        true,
    ) {
        let to_first = first_frame_map(track, transport, centre, &track.transport);
        let evidence = &mut track.evidence;
        field.for_each(|u, v, forward| {
            if let Some((qu, qv)) = to_first(u as f64, v as f64) {
                let Some(i) = in_window((qu, qv)) else { return };
                let backward = backward_evidence[i];
                if !backward.is_nan() {
                    let e = &mut evidence[qv * w + qu];
                    *e = growth.decay * *e + forward.min(backward).clamp(-growth.limit, growth.limit);
                }
            }
        });
    }
    // A pixel joins on evidence of the object's motion and leaves only on evidence of the
    // background's: noise on a texture-less pixel moves it neither way.
    let evidence = &track.evidence;
    let mut first: SupportMask = Image::from_fn(ww, wh, |a, b| {
        let i = (v0 + b) * w + u0 + a;
        let e = evidence[i];
        e > growth.threshold || (track.initial_support.as_slice()[i] && e >= -growth.threshold)
    });
    // Motion reveals only the edges across it: a pixel with no evidence either way, between
    // two object pixels along the motion, lies on a run of the object's surface that does not
    // change along the motion (an edge with the background there would have shown).
    let (du, dv) = model.displacement(previous_centre.u, previous_centre.v);
    if du.hypot(dv) > 0.2 {
        let unknown = |a: usize, b: usize| evidence[(v0 + b) * w + u0 + a].abs() <= growth.threshold;
        let mask = first.as_mut_slice();
        let along_rows = du.abs() >= dv.abs();
        let (lines, length) = if along_rows { (0..wh, ww) } else { (0..ww, wh) };
        for line in lines {
            // (window column, window row) of the k-th pixel of the line.
            let at = |k: usize| if along_rows { (k, line) } else { (line, k) };
            let index = |k: usize| {
                let (a, b) = at(k);
                b * ww + a
            };
            let mut last_object: Option<usize> = None;
            for k in 0..length {
                let i = index(k);
                if mask[i] {
                    if let Some(j) = last_object {
                        if j + 1 < k && (j + 1..k).all(|m| unknown(at(m).0, at(m).1)) {
                            (j + 1..k).for_each(|m| mask[index(m)] = true);
                        }
                    }
                    last_object = Some(k);
                } else if !unknown(at(k).0, at(k).1) {
                    last_object = None;
                }
            }
        }
    }
    crate::detection::keep_largest_region(&mut first);
    let Some([c0, d0, c1, d1]) = mask_bounding_box(&first) else { return };
    // The window holds the old support's box: writing it back replaces the support.
    let support = track.initial_support.as_mut_slice();
    for b in 0..wh {
        support[(v0 + b) * w + u0..(v0 + b) * w + u0 + ww].copy_from_slice(first.row(b));
    }
    track.initial_bbox = Some([u0 + c0, v0 + d0, u0 + c1, v0 + d1]);
}

/// The pixel of the first frame (nearest) that pixel `(u, v)` of the current frame shows.
fn first_frame_map(
    track: &Track,
    transport: SupportTransport,
    centre: PixelPoint,
    model_transport: &[f64; 6],
) -> impl Fn(f64, f64) -> Option<(usize, usize)> {
    let (w, h) = track.initial_support.dimensions();
    let inverse = match transport {
        SupportTransport::Translation => {
            let (du, dv) = ((centre.u - track.s0_px.u).round(), (centre.v - track.s0_px.v).round());
            Some([1.0, 0.0, -du, 0.0, 1.0, -dv])
        }
        SupportTransport::Model => invert_affine(model_transport),
    };
    // A translation by whole pixels maps without rounding.
    let shift = match (transport, inverse) {
        (SupportTransport::Translation, Some(m)) => Some((m[2] as i64, m[5] as i64)),
        _ => None,
    };
    move |u, v| {
        let (x, y) = match shift {
            Some((du, dv)) => ((u as i64 + du) as f64, (v as i64 + dv) as f64),
            None => {
                let m = inverse?;
                ((m[0] * u + m[1] * v + m[2]).round(), (m[3] * u + m[4] * v + m[5]).round())
            }
        };
        (x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h).then_some((x as usize, y as usize))
    }
}

/// The support of the current frame from the first one.
fn move_support(track: &mut Track, transport: SupportTransport, centre: PixelPoint) {
    let mask = &track.initial_support;
    let (w, h) = mask.dimensions();
    // Only the box the support leaves and the box it comes to are written: the cost follows
    // the object's size, not the image's.
    let old = track.support_bbox.take();
    let Some([a0, b0, a1, b1]) = track.initial_bbox else {
        clear_box(track, old);
        return;
    };
    let corners =
        [(a0 as f64, b0 as f64), (a1 as f64, b0 as f64), (a0 as f64, b1 as f64), (a1 as f64, b1 as f64)];
    let (forward, inverse): ([f64; 6], [f64; 6]) = match transport {
        SupportTransport::Translation => {
            // The mask moves with the integrated motion of the object (its shift from s0).
            let (du, dv) = ((centre.u - track.s0_px.u).round(), (centre.v - track.s0_px.v).round());
            ([1.0, 0.0, du, 0.0, 1.0, dv], [1.0, 0.0, -du, 0.0, 1.0, -dv])
        }
        SupportTransport::Model => match invert_affine(&track.transport) {
            Some(inv) => (track.transport, inv),
            None => {
                clear_box(track, old);
                return;
            }
        },
    };
    let mapped = corners.map(|(x, y)| {
        (forward[0] * x + forward[1] * y + forward[2], forward[3] * x + forward[4] * y + forward[5])
    });
    let lo = |f: fn(&(f64, f64)) -> f64| mapped.iter().map(f).fold(f64::INFINITY, f64::min).floor() - 1.0;
    let hi = |f: fn(&(f64, f64)) -> f64| mapped.iter().map(f).fold(f64::NEG_INFINITY, f64::max).ceil() + 1.0;
    let clip = |x: f64, n: usize| x.clamp(0.0, (n - 1) as f64) as usize;
    let (u0, v0, u1, v1) =
        (clip(lo(|p| p.0), w), clip(lo(|p| p.1), h), clip(hi(|p| p.0), w), clip(hi(|p| p.1), h));
    clear_box(track, old);
    let mask = &track.initial_support;
    let support = track.support.as_mut_slice();
    let gray = track.support_gray.as_mut_slice();
    let mut found = false;
    if transport == SupportTransport::Translation && inverse[2].is_finite() && inverse[5].is_finite() {
        // A shift by whole pixels (`inverse` is `[1 0 -du; 0 1 -dv]`): the same pixels as the
        // general map below, in integers, without rounding.
        let (du, dv) = (-inverse[2] as i64, -inverse[5] as i64);
        for v in v0..=v1 {
            let sv = v as i64 - dv;
            for u in u0..=u1 {
                let su = u as i64 - du;
                let inside = su >= 0 && sv >= 0 && mask.get(su as usize, sv as usize).unwrap_or(false);
                support[v * w + u] = inside;
                gray[v * w + u] = if inside { 255 } else { 0 };
                found |= inside;
            }
        }
        if found {
            track.support_bbox = Some([u0, v0, u1, v1]);
        }
        return;
    }
    for v in v0..=v1 {
        for u in u0..=u1 {
            let (x, y) = (u as f64, v as f64);
            let su = (inverse[0] * x + inverse[1] * y + inverse[2]).round();
            let sv = (inverse[3] * x + inverse[4] * y + inverse[5]).round();
            let inside = su >= 0.0 && sv >= 0.0 && mask.get(su as usize, sv as usize).unwrap_or(false);
            support[v * w + u] = inside;
            gray[v * w + u] = if inside { 255 } else { 0 };
            found |= inside;
        }
    }
    if found {
        track.support_bbox = Some([u0, v0, u1, v1]);
    }
}

/// Clears the support (and its gray image) in `bbox`.
fn clear_box(track: &mut Track, bbox: Option<[usize; 4]>) {
    let Some([u0, v0, u1, v1]) = bbox else { return };
    let w = track.support.width();
    for v in v0..=v1 {
        track.support.as_mut_slice()[v * w + u0..=v * w + u1].fill(false);
        track.support_gray.as_mut_slice()[v * w + u0..=v * w + u1].fill(0);
    }
}

/// The affine map `p ↦ p + d(p)` of `model`, exact for the constant and affine models and
/// its tangent at `(u, v)` for the quadratic one: `[a b c; d e f]`.
fn affine_at(model: &MotionModel, u: f64, v: f64) -> [f64; 6] {
    let (d0u, d0v) = model.displacement(u, v);
    let (dxu, dxv) = model.displacement(u + 1.0, v);
    let (dyu, dyv) = model.displacement(u, v + 1.0);
    let j = Matrix2::new(1.0 + dxu - d0u, dyu - d0u, dxv - d0v, 1.0 + dyv - d0v);
    // p' = (u, v) + d0 + J (p - (u, v))
    let c = u + d0u - j[(0, 0)] * u - j[(0, 1)] * v;
    let f = v + d0v - j[(1, 0)] * u - j[(1, 1)] * v;
    [j[(0, 0)], j[(0, 1)], c, j[(1, 0)], j[(1, 1)], f]
}

/// `a ∘ b` for affine maps `[a b c; d e f]`.
fn compose(a: &[f64; 6], b: &[f64; 6]) -> [f64; 6] {
    [
        a[0] * b[0] + a[1] * b[3],
        a[0] * b[1] + a[1] * b[4],
        a[0] * b[2] + a[1] * b[5] + a[2],
        a[3] * b[0] + a[4] * b[3],
        a[3] * b[1] + a[4] * b[4],
        a[3] * b[2] + a[4] * b[5] + a[5],
    ]
}

fn invert_affine(a: &[f64; 6]) -> Option<[f64; 6]> {
    let det = a[0] * a[4] - a[1] * a[3];
    if !det.is_finite() || det.abs() < 1e-9 {
        return None;
    }
    let (i0, i1, i3, i4) = (a[4] / det, -a[1] / det, -a[3] / det, a[0] / det);
    Some([i0, i1, -(i0 * a[2] + i1 * a[5]), i3, i4, -(i3 * a[2] + i4 * a[5])])
}

/// Mean of `weights` over the set pixels of `mask` (0 for an empty mask or a weight map of
/// another size).
fn mean_over(weights: &crate::image::GrayImageF32, mask: &SupportMask, bbox: Option<[usize; 4]>) -> f64 {
    let Some([u0, v0, u1, v1]) = bbox else { return 0.0 };
    if weights.dimensions() != mask.dimensions() {
        return 0.0;
    }
    let (mut sum, mut n) = (0.0f64, 0usize);
    for v in v0..=v1 {
        for (&w, &m) in weights.row(v)[u0..=u1].iter().zip(&mask.row(v)[u0..=u1]) {
            if m {
                sum += f64::from(w);
                n += 1;
            }
        }
    }
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// Share of the set pixels of `mask` whose residual, recovered from Tukey's weight at the
/// cut-off `scale`, is within the cut-off `typical`.
fn explained_share(
    weights: &crate::image::GrayImageF32,
    mask: &SupportMask,
    bbox: Option<[usize; 4]>,
    scale: f64,
    typical: f64,
) -> f64 {
    let Some([u0, v0, u1, v1]) = bbox else { return 0.0 };
    if weights.dimensions() != mask.dimensions() {
        return 0.0;
    }
    let (mut inside, mut n) = (0usize, 0usize);
    for v in v0..=v1 {
        for (&w, &m) in weights.row(v)[u0..=u1].iter().zip(&mask.row(v)[u0..=u1]) {
            if m {
                n += 1;
                let w = f64::from(w);
                if w > 0.0 && scale * (1.0 - w.sqrt()).max(0.0).sqrt() < typical {
                    inside += 1;
                }
            }
        }
    }
    if n == 0 {
        0.0
    } else {
        inside as f64 / n as f64
    }
}

/// Set pixels of `mask` in `bbox` (which holds all of them).
fn count_in(mask: &SupportMask, bbox: Option<[usize; 4]>) -> usize {
    let Some([u0, v0, u1, v1]) = bbox else { return 0 };
    (v0..=v1).map(|v| mask.row(v)[u0..=u1].iter().filter(|&&b| b).count()).sum()
}

/// The velocity the affine model's fit misses at `s`, for a camera rotating at `ω` seen over
/// `support` (normalized, 1/s).
///
/// The rotation's field has quadratic terms, `ẋ = x y ωx - (1 + x²) ωy`,
/// `ẏ = (1 + y²) ωx - x y ωy`. The least-squares affine fit of a quadratic `q` over a region
/// with centre `c` and second central moments `σxx, σxy, σyy` (third moments negligible, as for
/// a square) is `q(c) + σ·(the quadratic's second derivative)/2 + ∇q(c)·(p - c)`, so at `s` it
/// misses `q(s) - fit(s)`:
///
/// ```text
/// Δx² = (sx - cx)² - σxx,   Δxy = (sx - cx)(sy - cy) - σxy,   Δy² = (sy - cy)² - σyy
/// Δẋ = Δxy ωx - Δx² ωy,     Δẏ = Δy² ωx - Δxy ωy
/// ```
///
/// Integrated, the fit's `-σxx ωy` is a bias of the position proportional to the angle the
/// camera turned (a 20 × 20 cm square at 1 m: about 0.6 px per radian).
pub fn rotation_curvature_correction(
    camera: &CameraIntrinsics,
    support: &SupportMask,
    s: NormalizedPoint,
    rotation: Vector2<f64>,
) -> Vector2<f64> {
    let (mut n, mut su, mut sv, mut suu, mut suv, mut svv) = (0usize, 0.0, 0.0, 0.0, 0.0, 0.0);
    for_each_set_pixel(support, |u, v| {
        let (u, v) = (u as f64, v as f64);
        n += 1;
        su += u;
        sv += v;
        suu += u * u;
        suv += u * v;
        svv += v * v;
    });
    if n == 0 {
        return Vector2::zeros();
    }
    let k = n as f64;
    let (cu, cv) = (su / k, sv / k);
    let (px, py) = (camera.px(), camera.py());
    let sxx = (suu / k - cu * cu) / (px * px);
    let sxy = (suv / k - cu * cv) / (px * py);
    let syy = (svv / k - cv * cv) / (py * py);
    let c = camera.to_normalized(PixelPoint::new(cu, cv));
    let (dx, dy) = (s.x - c.x, s.y - c.y);
    let (xx, xy, yy) = (dx * dx - sxx, dx * dy - sxy, dy * dy - syy);
    let (wx, wy) = (rotation.x, rotation.y);
    Vector2::new(xy * wx - xx * wy, yy * wx - xy * wy)
}

/// The velocity the affine fit misses at `s`, for a camera rotating at `ω`, as the motion
/// estimator's own fit misses it: its weights and the image's gradients included (normalized,
/// 1/s). `None` if the weighted fit is singular (no texture) or the weights are not of this
/// image.
///
/// The estimator fits the affine model to the brightness constancy constraint, pixel `p`
/// weighted by its robust weight `w(p)` and seen through its gradient `g(p) = ∇I(p)`. Fed the
/// rotation's quadratic field `q(p) = (xy ωx - x² ωy, y² ωx - xy ωy)` (its affine part is fitted
/// exactly), that fit is
///
/// ```text
/// θ = argmin Σ_support w(p) (g(p)ᵀ (A(p) θ - q(p)))²,     Δ = q(s) - A(s) θ
/// ```
///
/// with `A(p)` the affine basis. The moments of [`rotation_curvature_correction`] are this
/// fit's for a texture whose gradient energy is spread evenly over the support; a real texture
/// weighs its own pixels, and the difference is a bias of the position proportional to the
/// angle turned, the same at every seed of the noise.
#[allow(clippy::too_many_arguments)]
pub fn weighted_rotation_curvature_correction(
    camera: &CameraIntrinsics,
    image: &GrayImage,
    weights: &crate::image::GrayImageF32,
    support: &SupportMask,
    bbox: Option<[usize; 4]>,
    s: NormalizedPoint,
    rotation: Vector2<f64>,
) -> Option<Vector2<f64>> {
    use nalgebra::{Matrix6, Vector6};
    let (w, h) = image.dimensions();
    if weights.dimensions() != (w, h) || support.dimensions() != (w, h) || w < 5 || h < 5 {
        return None;
    }
    let [u0, v0, u1, v1] = bbox?;
    let (px, py, cu, cv) = (camera.px(), camera.py(), camera.u0(), camera.v0());
    let sp = camera.to_pixel(s);
    let at = |u: usize, v: usize| f64::from(image.at(u, v));
    let quadratic =
        |x: f64, y: f64| (x * y * rotation.x - x * x * rotation.y, y * y * rotation.x - x * y * rotation.y);
    // The lower triangle of the normal matrix only, which is all the Cholesky factorisation
    // reads; each entry summed as `(wt row_i) row_j`, the terms and order of `wt row rowᵀ`.
    let (mut normal, mut rhs) = ([[0f64; 6]; 6], [0f64; 6]);
    // The estimator's gradient: the 5-tap central difference, away from the image's rim.
    for v in v0.max(2)..=v1.min(h - 3) {
        for u in u0.max(2)..=u1.min(w - 3) {
            let wt = f64::from(weights.at(u, v));
            if !support.at(u, v) || wt <= 0.0 {
                continue;
            }
            let gx = (8.0 * (at(u + 1, v) - at(u - 1, v)) - (at(u + 2, v) - at(u - 2, v))) / 12.0;
            let gy = (8.0 * (at(u, v + 1) - at(u, v - 1)) - (at(u, v + 2) - at(u, v - 2))) / 12.0;
            // Offsets from s in pixels keep the system well scaled; the field in normalized units.
            let (du, dv) = (u as f64 - sp.u, v as f64 - sp.v);
            let row = [gx, gx * du, gx * dv, gy, gy * du, gy * dv];
            let (qx, qy) = quadratic((u as f64 - cu) / px, (v as f64 - cv) / py);
            for (i, normal) in normal.iter_mut().enumerate() {
                let a = wt * row[i];
                for (n, &r) in normal.iter_mut().zip(&row).take(i + 1) {
                    *n += a * r;
                }
            }
            let b = wt * (gx * qx + gy * qy);
            for (r, &x) in rhs.iter_mut().zip(&row) {
                *r += b * x;
            }
        }
    }
    let normal = Matrix6::from_fn(|i, j| if j <= i { normal[i][j] } else { 0.0 });
    let theta = normal.cholesky()?.solve(&Vector6::from(rhs));
    if !theta.iter().all(|t| t.is_finite()) {
        return None;
    }
    // The affine fit at s is its constant terms (the offsets are from s).
    let (qx, qy) = quadratic(s.x, s.y);
    Some(Vector2::new(qx - theta[0], qy - theta[3]))
}

fn centre_of_gravity(mask: &SupportMask) -> Option<PixelPoint> {
    let (mut su, mut sv, mut n) = (0.0, 0.0, 0usize);
    for_each_set_pixel(mask, |u, v| {
        su += u as f64;
        sv += v as f64;
        n += 1;
    });
    (n > 0).then(|| PixelPoint::new(su / n as f64, sv / n as f64))
}

/// Calls `f(u, v)` for every set pixel of `mask`, in row-major order. A support covers a
/// small part of the image: a row without one is passed over in one vectorised pass.
fn for_each_set_pixel(mask: &SupportMask, mut f: impl FnMut(usize, usize)) {
    let w = mask.width();
    for (v, row) in mask.as_slice().chunks_exact(w.max(1)).enumerate() {
        if !row.iter().fold(false, |a, &b| a | b) {
            continue;
        }
        for (u, _) in row.iter().enumerate().filter(|(_, &b)| b) {
            f(u, v);
        }
    }
}

/// The window `(u, v, width, height)` of `image`, refused if it does not fit.
fn crop_image(image: &GrayImage, (u0, v0, w, h): (usize, usize, usize, usize)) -> Result<GrayImage> {
    let (iw, ih) = image.dimensions();
    if w < 3 || h < 3 || u0 + w > iw || v0 + h > ih {
        return Err(Error::SizeMismatch {
            what: "detection window (at least 3x3, inside the image)",
            expected: format!("inside {iw}x{ih}"),
            got: format!("{w}x{h} at ({u0}, {v0})"),
        });
    }
    Ok(Image::from_fn(w, h, |u, v| image.at(u0 + u, v0 + v)))
}

/// The mask of a caller's region, checked against the image size.
fn region_mask(region: &InitialRegion, w: usize, h: usize) -> Result<SupportMask> {
    match region {
        InitialRegion::Rectangle { u, v, width, height } => {
            if *width == 0 || *height == 0 || u + width > w || v + height > h {
                return Err(Error::SizeMismatch {
                    what: "initial region (a rectangle inside the image)",
                    expected: format!("inside {w}x{h}"),
                    got: format!("{width}x{height} at ({u}, {v})"),
                });
            }
            Ok(Image::from_fn(w, h, |a, b| (*u..u + width).contains(&a) && (*v..v + height).contains(&b)))
        }
        InitialRegion::Mask(mask) => {
            if mask.dimensions() != (w, h) {
                return Err(Error::SizeMismatch {
                    what: "initial region mask",
                    expected: format!("{w}x{h}"),
                    got: format!("{}x{}", mask.width(), mask.height()),
                });
            }
            Ok(mask.clone())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_maps_compose_and_invert() {
        let a = [1.1, 0.1, 3.0, -0.05, 0.95, -2.0];
        let b = [0.9, -0.2, 1.0, 0.3, 1.2, 4.0];
        let ab = compose(&a, &b);
        let (x, y) = (7.0, -3.0);
        let apply = |m: &[f64; 6], x: f64, y: f64| (m[0] * x + m[1] * y + m[2], m[3] * x + m[4] * y + m[5]);
        let (bx, by) = apply(&b, x, y);
        let direct = apply(&a, bx, by);
        let composed = apply(&ab, x, y);
        assert!((direct.0 - composed.0).abs() < 1e-12 && (direct.1 - composed.1).abs() < 1e-12);
        let inv = invert_affine(&ab).unwrap();
        let back = apply(&inv, composed.0, composed.1);
        assert!((back.0 - x).abs() < 1e-12 && (back.1 - y).abs() < 1e-12);
    }

    #[test]
    fn the_affine_map_of_an_affine_model_is_exact() {
        use crate::motion::MotionModelKind;
        // Affine parameters about an origin: d = (c1 + a1 x + a2 y, c2 + a3 x + a4 y).
        let model = MotionModel::new(
            MotionModelKind::Affine,
            [40.0, 30.0],
            [1.5, -0.5, 0.02, -0.01, 0.015, 0.03, 0.0, 0.0],
        );
        let m = affine_at(&model, 12.0, 50.0);
        for (u, v) in [(0.0, 0.0), (100.0, 3.0), (-20.0, 70.0)] {
            let (du, dv) = model.displacement(u, v);
            let (mu, mv) = (m[0] * u + m[1] * v + m[2], m[3] * u + m[4] * v + m[5]);
            assert!((mu - (u + du)).abs() < 1e-9 && (mv - (v + dv)).abs() < 1e-9);
        }
    }
}
