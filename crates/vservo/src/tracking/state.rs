//! What the tracker reports (its state, the reason of a loss, one frame's update) and the
//! state of a track in progress.

use nalgebra::Vector2;

use crate::camera::{NormalizedPoint, PixelPoint};
use crate::control::image_motion::IntegratedPosition;
use crate::detection::SupportMask;
use crate::image::GrayImage;
use crate::motion::{MotionFailure, MotionModel};

use super::appearance::Template;
use super::tracker::Filters;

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
    /// The support no longer looks like the object (its appearance score stayed under the
    /// model's smallest): it follows something else, a still occluder or another object.
    AppearanceLost {
        /// The last appearance score.
        score: f64,
    },
    /// Less than [`LossCriteria::min_visible_share`](super::LossCriteria::min_visible_share) of
    /// the support follows the object's motion, the rest following the background's or another
    /// object's: the object's dominant part is hidden.
    Occluded {
        /// The share of the support still following the object's motion.
        share: f64,
    },
    /// Less than [`LossCriteria::min_in_image_share`](super::LossCriteria::min_in_image_share)
    /// of the support is inside the image: the object's dominant part has left the view.
    ObjectLeftImage {
        /// The share of the support inside the image.
        share: f64,
    },
    /// A track started from a detection did not move in its first frames (see
    /// [`MotionConfirmation`](super::MotionConfirmation)): its support was still background,
    /// the part of the changed region that the object uncovered (a differencing "ghost").
    NeverMoved {
        /// The integrated centre's displacement from the detected one (pixels).
        path: f64,
        /// Frames it was followed for.
        frames: usize,
    },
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
            LossReason::AppearanceLost { score } => {
                write!(f, "the support no longer looks like the object (appearance score {score:.2})")
            }
            LossReason::Occluded { share } => {
                write!(f, "the object is hidden (only {:.0} % of its support follows its motion)", share * 100.0)
            }
            LossReason::ObjectLeftImage { share } => {
                write!(f, "the object left the image (only {:.0} % of its support inside)", share * 100.0)
            }
            LossReason::NeverMoved { path, frames } => {
                write!(f, "never moved (the detected support moved {path:.2} px in {frames} frames)")
            }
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
            LossReason::AppearanceLost { .. } => "appearance_lost",
            LossReason::Occluded { .. } => "occluded",
            LossReason::ObjectLeftImage { .. } => "object_left_image",
            LossReason::NeverMoved { .. } => "never_moved",
            LossReason::LeftImage { .. } => "left_image",
        }
    }
}

/// Where the tracker is.
#[derive(Debug, Clone, PartialEq)]
pub enum TrackState {
    /// Waiting for motion: detection by differencing.
    Detecting,
    /// A track started from a detection, not yet confirmed by its own motion (see
    /// [`MotionConfirmation`](super::MotionConfirmation)): followed, its centre reported, but
    /// not claimed as the object (a view does not move on it).
    Confirming,
    /// Following the object (including the frame of its detection, when its motion is not
    /// to be confirmed).
    Tracking,
    /// The track was lost at this frame, for this reason.
    Lost(LossReason),
}

impl TrackState {
    /// `detecting`, `confirming`, `tracking` or `lost`.
    pub fn name(&self) -> &'static str {
        match self {
            TrackState::Detecting => "detecting",
            TrackState::Confirming => "confirming",
            TrackState::Tracking => "tracking",
            TrackState::Lost(_) => "lost",
        }
    }
}

/// What one [`Tracker::update`](super::Tracker::update) found. Position and motion fields are `None` unless the
/// state is [`TrackState::Tracking`] or [`TrackState::Confirming`]; the support of this frame is [`Tracker::support`](super::Tracker::support).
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
    /// The same, Kalman-filtered (with [`ObjectMotionFilter::None`](super::ObjectMotionFilter::None), not estimated).
    pub object_motion_filtered: Option<Vector2<f64>>,
    /// Pixels of the support the motion was estimated on.
    pub support_area: usize,
    /// Share of the support whose robust weight is over 0.2.
    pub support_share: Option<f64>,
    /// Mean robust weight over the support.
    pub mean_weight: Option<f64>,
    /// The support's appearance score against the object's template (with an appearance
    /// model, when judged).
    pub appearance_score: Option<f64>,
}

/// The state of a track in progress.
#[derive(Debug, Clone)]
pub(super) struct Track {
    /// The support when the track started.
    pub(super) initial_support: SupportMask,
    /// Its centre then (pixels).
    pub(super) s0_px: PixelPoint,
    pub(super) position: IntegratedPosition,
    /// Affine map `[a b c; d e f]` from the first frame to the current one (pixels): the
    /// composed models, for [`SupportTransport::Model`] and the appearance template.
    pub(super) transport: [f64; 6],
    /// Bounding box of `initial_support`.
    pub(super) initial_bbox: Option<[usize; 4]>,
    /// The support in the current frame (image 1 of the next estimate).
    pub(super) support: SupportMask,
    /// A box holding every set pixel of `support`.
    pub(super) support_bbox: Option<[usize; 4]>,
    pub(super) support_gray: GrayImage,
    pub(super) support_area: usize,
    pub(super) filters: Filters,
    pub(super) warm: Option<MotionModel>,
    /// Robust scales of the last frames, oldest first.
    pub(super) scales: std::collections::VecDeque<f64>,
    /// Evidence of each pixel of the first frame belonging to the object (support growth).
    pub(super) evidence: Vec<f32>,
    /// Reported centre minus integrated centre (pixels): the grown support's centre of
    /// gravity against the detected one.
    pub(super) centre_offset: (f64, f64),
    /// The support's pixels that followed the background at the last frame.
    pub(super) left_out: Option<LeftOut>,
    /// The support's pixels that followed another object's motion at the last frame, and that
    /// motion (see [`super::MotionGate`]), while it is over the support.
    pub(super) gated: Option<(LeftOut, MotionModel)>,
    /// The support's pixels that followed another motion than the object's at this frame
    /// (the background's or another object's).
    pub(super) hidden: usize,
    /// The support's pixels that followed the object's motion better than another one at
    /// this frame.
    pub(super) own: usize,
    /// The motion gate's filter of the object's own displacement.
    pub(super) gate_filter: Option<super::gate::GatePredictor>,
    /// The object's template (with an appearance model).
    pub(super) template: Option<Template>,
    /// The last frame whose appearance confirmed the object.
    pub(super) confirmed: Option<Confirmed>,
    /// While a detected track is to show its own motion (see [`super::MotionConfirmation`]).
    pub(super) confirmation: Option<super::confirmation::Confirmation>,
    /// Whether the track started from a detection (not a caller's region or a
    /// re-acquisition): only such a track is recentred ([`super::SupportGrowth::recentre`]).
    pub(super) from_detection: bool,
}

/// A frame whose appearance confirmed the object: where it was and how it moved.
#[derive(Debug, Clone, Copy)]
pub(super) struct Confirmed {
    /// The reported centre (pixels).
    pub(super) centre: PixelPoint,
    /// The object's own image velocity (pixels/s).
    pub(super) velocity: (f64, f64),
    /// The frame's index.
    pub(super) frame: usize,
}

/// Pixels of the support left out of the fit (see [`OcclusionRejection`]).
#[derive(Debug, Clone)]
pub(super) struct LeftOut {
    /// Their indices in the image of the frame they were found in.
    pub(super) pixels: Vec<usize>,
    /// The background's displacement (whole pixels) from that frame to the next.
    pub(super) shift: (i64, i64),
}
