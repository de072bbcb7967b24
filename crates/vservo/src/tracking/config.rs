//! The tracker's options: the motion estimator, detection, the support's transport and
//! growth, occlusion rejection, the filter of the object's motion, and when a track is lost.

use crate::detection::{DetectionParameters, SupportMask};
use crate::error::Result;
use crate::estimation::{AdaptiveAccelerationFilter, ColoredNoiseAccelerationFilter};
use crate::motion::MotionConfig;

use super::appearance::AppearanceModel;
use super::tracker::Filters;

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
    /// Smallest share of the support (moved by the object's motion) inside the image: under
    /// it, the object's dominant part has left the view and the track is lost
    /// ([`LossReason::ObjectLeftImage`](super::LossReason::ObjectLeftImage)) rather than kept
    /// on the rim that is left. 0: only the centre leaving the image counts.
    pub min_in_image_share: f64,
    /// Smallest share of the support not taken by another motion: its pixels that follow the
    /// background's ([`OcclusionRejection`]) or another object's ([`MotionGate`]) better than
    /// the object's leave the fit, and under this share the object's dominant part is hidden
    /// and the track is lost ([`LossReason::Occluded`](super::LossReason::Occluded)) rather than
    /// kept on what hides it. 0: off. Off in the video configuration: on the pedestrians clip
    /// `vtest.avi` it fired on people who are not hidden (BENCHMARKS.md, "Tracker, round 3").
    pub min_visible_share: f64,
}

impl Default for LossCriteria {
    /// Share 0.25, mean weight 0.25, 20 pixels, scale ratio 4, no in-image share (the paper's
    /// rail: lost when the centre leaves the image), no visible share.
    fn default() -> Self {
        Self {
            min_support_share: 0.25,
            min_mean_weight: 0.25,
            min_support_area: 20,
            max_scale_ratio: 4.0,
            min_in_image_share: 0.0,
            min_visible_share: 0.0,
        }
    }
}

/// The detected region made whole by the evidence of the object's motion
/// ([`refine_region`](crate::detection::refine_region)): the pixels near it that the estimated motion explains better than a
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
/// filled). With `recentre`, a track started from a detection reports the grown support's
/// centre of gravity (the object's centre) rather than the integrated detected centre.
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
    /// Report the grown support's centre of gravity as the object's centre, for a track
    /// started from a detection.
    ///
    /// A detected centre is the changed region's, which is off the object's (3.65 px median
    /// on the `translate` preset, 0.22 px recentred). A region the caller gives
    /// ([`TrackerConfig::initial_region`], [`Tracker::start_at`](super::Tracker::start_at))
    /// says where the object is, and a re-acquired track starts at the centre its template
    /// was kept around: they keep their own centre. Recentred, a torso box took the legs'
    /// and a passing walker's pixels of the grown support into its centre (median errors
    /// 7.6–12.7 px on the `walker`, `crossing`, `post` and `enter` presets, against 0.8–1.1 px).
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

/// The predicted motion as a gate on the support's pixels: an abrupt change of the fitted
/// motion away from a Kalman filter's prediction, while part of the support still follows the
/// prediction, is another object's (a walker crossing in front, a still occluder) and is
/// refused; the pixels that motion explains better leave the fit.
///
/// ```text
/// m_k = d_k(s) - d_bg(s)                                 the object's own displacement (pixels/frame)
/// m̂ = constant-velocity Kalman filter of m (per component: F = [1 1; 0 0], Q = diag(0, σQ²),
///     H = [1 0], R = σR²; see ColoredNoiseVelocityFilter), d̂ = m̂_{k|k-1} + d_bg(s)
/// jump:   |d(s) - d̂| > max(min_jump, relative_jump · |d̂|, innovation_sigmas · rms(m - m̂))
/// e(p) = (Σ3x3 |I_{k-1} - I_k∘(p + d)| - Σ3x3 |I_{k-1} - I_k∘(p + d̂)|) / 9
/// refused when #{e > threshold} ≥ min_share · support: the pixels with e < -threshold leave
/// the fit, which is made again from d̂
/// ```
///
/// unless the dominant part stopped (the fit at the background's motion, see
/// `tracking/gate.rs`).
///
/// On the pedestrians clip `vtest.avi` (slow, non-rigid, low-contrast objects) the fits
/// jump by a few pixels from the prediction every few frames while a few percent of the
/// support still follows it: without [`innovation_sigmas`](Self::innovation_sigmas) those
/// refusals, which are not occlusions, lost the track 72 times in 795 frames (BENCHMARKS.md,
/// "Tracker, round 3").
///
/// The filter is the tracker's filter of the object's motion in kind, but slower (its
/// measurement variance is large against its rate variance): a fit pulled away over a few
/// frames by an object coming over the support does not take the prediction with it. Only
/// accepted fits (or the fits made again) are filtered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionGate {
    /// Smallest jump of the displacement at the centre that is gated (pixels per frame).
    pub min_jump: f64,
    /// Jump relative to the predicted displacement's length that is gated.
    pub relative_jump: f64,
    /// Margin (gray levels, 3×3 mean) by which a pixel must fit one motion better.
    pub threshold: f32,
    /// Smallest share of the support that must still follow the prediction for the change to
    /// be refused (below it the whole object changed its motion: a stop, a turn).
    pub min_share: f64,
    /// Measurement variance `σR²` of the filter (pixels² per frame²).
    pub measurement_variance: f64,
    /// Rate variance `σQ²` of the filter (pixels² per frame²).
    pub rate_variance: f64,
    /// A jump is gated only over this many times the root mean square of the filter's
    /// innovations `|m_k - m̂_{k|k-1}|` over the fits kept so far, and not before three of
    /// them: the two motions are told apart only beyond the fit's own frame-to-frame noise.
    /// On the pedestrians clip `vtest.avi` (slow, non-rigid, low-contrast people) that noise
    /// is about 3 px per frame about a 5 px prediction; without this condition the gate
    /// refused fits that were the people's own (BENCHMARKS.md, "Tracker, round 3").
    pub innovation_sigmas: f64,
}

impl Default for MotionGate {
    /// 0.3 px, 30 % of the predicted displacement, 3 gray levels, 5 % of the support; the
    /// filter's `σR² = 0.25` (0.5 px), `σQ² = 0.01` (0.1 px per frame per frame): after three
    /// frames of a steady 1.5 px, two frames of a fit pulled to zero move its prediction to
    /// 0.81 px, less than half the way.
    fn default() -> Self {
        Self {
            min_jump: 0.3,
            relative_jump: 0.3,
            threshold: 3.0,
            min_share: 0.05,
            measurement_variance: 0.25,
            rate_variance: 0.01,
            innovation_sigmas: 3.0,
        }
    }
}

/// A track the tracker starts itself (from a detection, or taken back after a loss by its
/// appearance) must show its own motion before it is reported
/// [`TrackState::Tracking`](super::TrackState::Tracking): until then it is
/// [`TrackState::Confirming`](super::TrackState::Confirming), and one that does not move is
/// dropped as [`LossReason::NeverMoved`](super::LossReason::NeverMoved). A caller's region
/// ([`TrackerConfig::initial_region`], [`Tracker::start_at`](super::Tracker::start_at)) needs
/// no confirmation.
///
/// ```text
/// n frames after the start, with s_n the integrated centre and s_0 the start's:
/// σ_k² = (c_k / 4.685)² / (W_k · E_k)     the fit's translation variance at frame k: Tukey's
///                                          cut-off c_k over its 4.685 (the residuals' σ), W_k the
///                                          support's summed robust weights, E_k the mean squared
///                                          gradient along the weakest direction (pixels²)
/// confirmed   when |s_n - s_0| ≥ max(min_path, sigmas · √(Σ_{k≤n} σ_k²))
/// never moved when n = frames and it is not confirmed
/// ```
///
/// Differencing finds the union of the object's footprints in two frames, and the part it
/// uncovered is still background; an appearance search may find a look-alike in the
/// background. A support left on either follows no motion, and its appearance template,
/// learnt from it, agrees with it. On the pedestrians clip `vtest.avi` such a track (taken
/// back after a loss) sat at the lamp post's foot, `tracking`, for 697 frames, having moved
/// 0.17 px in its first 10 frames (BENCHMARKS.md, "Tracker, round 4"). The noise term keeps
/// a fit of little texture from confirming on its noise; `min_path` keeps a still support's
/// slow drift, a bias the noise term does not hold, from confirming. After a drop, detections
/// and re-acquisitions whose centre falls in a box holding the dropped support and its centre
/// are ignored for `suppression_frames`: the spot is not taken again at once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionConfirmation {
    /// Frames (after the start) within which the track must show its motion.
    pub frames: usize,
    /// Smallest displacement of the integrated centre from the detected one (pixels).
    pub min_path: f64,
    /// The displacement must also exceed this many standard deviations of its uncertainty.
    pub sigmas: f64,
    /// Frames after a drop during which detections inside the dropped support's box are
    /// ignored.
    pub suppression_frames: usize,
}

impl Default for MotionConfirmation {
    /// 10 frames, 2 px, 3 σ, 10 frames of suppression.
    fn default() -> Self {
        Self { frames: 10, min_path: 2.0, sigmas: 3.0, suppression_frames: 10 }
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
    pub(super) fn filters(&self, period: f64) -> Result<Filters> {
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
    /// Refuse an abrupt change of the fitted motion to another object's (`None`: every fit is
    /// taken; see [`MotionGate`]).
    pub motion_gate: Option<MotionGate>,
    /// A track the tracker starts itself (detected or taken back) is
    /// [`TrackState::Confirming`](super::TrackState::Confirming) until it has moved (`None`:
    /// tracking at once; see [`MotionConfirmation`]).
    pub motion_confirmation: Option<MotionConfirmation>,
    /// With the affine model, add to the velocity at `s` the part of the camera rotation's
    /// field the affine fit over the support cannot hold (see [`rotation_curvature_correction`](super::rotation_curvature_correction));
    /// `false`: the affine model's velocity at `s` as it is (the paper's).
    pub rotation_curvature_correction: bool,
    /// When a track is lost.
    pub loss: LossCriteria,
    /// The object's appearance, checked at every frame and searched for after a loss
    /// (`None`: the motion alone, the paper's; see [`AppearanceModel`]).
    pub appearance: Option<AppearanceModel>,
    /// After a loss, go back to detection at the next frame (otherwise stay lost until
    /// [`Tracker::restart`](super::Tracker::restart) or [`Tracker::start_at`](super::Tracker::start_at)).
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
    /// turns it on); the pixels following the background left out of the fit; no motion gate, no
    /// motion confirmation.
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
            motion_gate: None,
            motion_confirmation: None,
            loss: LossCriteria::default(),
            appearance: None,
            redetect_after_loss: true,
            nominal_frame_period: None,
            initial_region: None,
            detection_window: None,
        }
    }
}

impl TrackerConfig {
    /// The tracker for real video, the one `vservo track`, `eptz`, `follow` and Python's
    /// `Tracker` use: [`crate::video_tracking::video_tracker_config`] with the affine model,
    /// support growth, on the frames themselves (level 0). That is the defaults, regions from
    /// 50 pixels, the support grown to the whole object ([`SupportGrowth::default`]; a detected
    /// track recentred on it, a given region not) and the appearance model
    /// ([`AppearanceModel::default`]): a support that stops looking like the object is lost,
    /// and after a loss only the same object is taken back.
    pub fn for_video() -> Self {
        crate::video_tracking::video_tracker_config(crate::motion::MotionModelKind::Affine, true, 0)
    }
}
