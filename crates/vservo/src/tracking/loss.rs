//! When a track is lost: the measures of the robust fit over the support that the loss
//! criteria ([`LossCriteria`](super::LossCriteria)) judge.

use crate::camera::PixelPoint;
use crate::detection::SupportMask;
use crate::image::GrayImageF32;

use super::config::LossCriteria;
use super::state::LossReason;

/// Mean of `weights` over the set pixels of `mask` (0 for an empty mask or a weight map of
/// another size).
pub(super) fn mean_over(weights: &GrayImageF32, mask: &SupportMask, bbox: Option<[usize; 4]>) -> f64 {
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
pub(super) fn explained_share(
    weights: &GrayImageF32,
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

/// The median of the track's recent robust scales (`floor` before the first).
pub(super) fn usual_scale(scales: &std::collections::VecDeque<f64>, floor: f64) -> f64 {
    if scales.is_empty() {
        return floor;
    }
    let mut sorted: Vec<f64> = scales.iter().copied().collect();
    sorted.sort_by(f64::total_cmp);
    sorted[sorted.len() / 2]
}

/// What one frame's fit measured, for the loss criteria.
#[derive(Debug, Clone, Copy)]
pub(super) struct LossMeasures {
    /// Share of the support explained at the usual scale (1 when the scale did not jump).
    pub explained: f64,
    /// The estimate's robust scale, and its usual value.
    pub scale: f64,
    pub typical: f64,
    /// The integrated centre (pixels).
    pub centre: PixelPoint,
    /// Support pixels inside the image.
    pub area: usize,
    /// Share of the support with a robust weight over 0.2, and the mean weight.
    pub share: f64,
    pub mean_weight: f64,
    /// Share of the moved support inside the image.
    pub in_image_share: f64,
    /// Share of the support following the object's motion (not another's).
    pub visible: f64,
}

/// The first loss criterion the measures fail, in order: the motion unexplained, the centre
/// out of the `(w, h)` image, the object's dominant part out of it or hidden, the support collapsed,
/// rejected, its weights gone.
pub(super) fn judge_loss(
    loss: &LossCriteria,
    m: &LossMeasures,
    (w, h): (usize, usize),
) -> Option<LossReason> {
    let c = m.centre;
    let inside = c.u >= -0.5 && c.v >= -0.5 && c.u < w as f64 - 0.5 && c.v < h as f64 - 0.5;
    if m.explained < loss.min_support_share {
        Some(LossReason::MotionUnexplained { scale: m.scale, typical: m.typical })
    } else if !inside {
        Some(LossReason::LeftImage { centre: c })
    } else if m.in_image_share < loss.min_in_image_share {
        Some(LossReason::ObjectLeftImage { share: m.in_image_share })
    } else if m.visible < loss.min_visible_share {
        Some(LossReason::Occluded { share: m.visible })
    } else if m.area < loss.min_support_area {
        Some(LossReason::SupportCollapsed { area: m.area })
    } else if m.share < loss.min_support_share {
        Some(LossReason::SupportRejected { share: m.share })
    } else if m.mean_weight < loss.min_mean_weight {
        Some(LossReason::WeightsGone { mean_weight: m.mean_weight })
    } else {
        None
    }
}
