//! The predicted motion as a gate on the support (see [`MotionGate`]): a Kalman filter's
//! prediction of the object's own displacement, with the background's, gives the displacement
//! expected at the centre,
//!
//! ```text
//! d̂ = m̂_{k|k-1} + d_bg(s)        (pixels per frame)
//! ```
//!
//! A fit whose displacement at the centre jumps from it while part of the support still
//! follows `d̂` has been taken by another motion:
//!
//! ```text
//! |d(s) - d̂| > max(min_jump, innovation_sigmas · rms(d - d̂), relative_jump · |d̂|)
//! ```
//!
//! the rms over the fits kept so far (a fit's own frame-to-frame noise: on slow, low-contrast
//! people it is a few pixels, and a fixed threshold took it for another motion). Each support
//! pixel `p` then gets the evidence
//!
//! ```text
//! e(p) = (Σ3x3 |I_{k-1} - I_k∘(p + d)| - Σ3x3 |I_{k-1} - I_k∘(p + d̂)|) / 9
//! ```
//!
//! `e > threshold`: the prediction explains it (the object's own); `e < -threshold`: the other
//! motion does. When the object's own are at least `min_share` of the support the change is
//! refused: the other motion's pixels leave the fit, which is made again from `d̂` (a fit made
//! again that jumps too is a loss: the object is hidden). Otherwise the whole support changed
//! its motion (the object stopped, turned) and the fit stands; so does it when the dominant
//! part stopped: the fit at the background's motion (within `min_jump`), explaining half the
//! support (robust weights over 0.2), its pixels more than the prediction's and at least half
//! the support (the walker's torso stands, its legs still swing). The
//! other motion is kept while its pixels are over the support (they leave the next frames'
//! fits, where they were and moved on with it) and forgotten when none is left.

use crate::camera::PixelPoint;
use crate::detection::SupportMask;
use crate::error::Result;
use crate::estimation::{ColoredNoiseVelocityFilter, SignalFilter};
use crate::image::GrayImage;
use crate::motion::MotionModel;

use super::config::MotionGate;
use super::support::EvidenceField;

/// Frames filtered before the prediction gates.
const WARM_UP: usize = 3;

/// The gate's filter of the object's own displacement (pixels per frame), one per component.
#[derive(Debug, Clone)]
pub(super) struct GatePredictor {
    filters: [ColoredNoiseVelocityFilter; 2],
    samples: usize,
    /// Sum of the squared innovations `|m - m̂|²` of the frames filtered once predicting, and
    /// their count.
    innovations: (f64, usize),
}

impl GatePredictor {
    /// The filters of `gate` (checked).
    pub(super) fn new(gate: &MotionGate) -> Result<Self> {
        let f = ColoredNoiseVelocityFilter::new(0.0, gate.measurement_variance, gate.rate_variance)?;
        Ok(Self { filters: [f.clone(), f], samples: 0, innovations: (0.0, 0) })
    }

    /// The filters of `gate` started on the displacement `own` (the motion of an object taken
    /// back after a loss): they predict it from the first frame.
    pub(super) fn starting_at(gate: &MotionGate, own: (f64, f64)) -> Result<Self> {
        let mut p = Self::new(gate)?;
        for _ in 0..WARM_UP {
            p.observe(own)?;
        }
        Ok(p)
    }

    /// The predicted own displacement, once the filter has seen a few frames.
    pub(super) fn predicted(&self) -> Option<(f64, f64)> {
        (self.samples >= WARM_UP).then(|| (self.filters[0].predicted(), self.filters[1].predicted()))
    }

    /// Filters one frame's own displacement.
    pub(super) fn observe(&mut self, own: (f64, f64)) -> Result<()> {
        if let Some((u, v)) = self.predicted() {
            self.innovations.0 += (own.0 - u).powi(2) + (own.1 - v).powi(2);
            self.innovations.1 += 1;
        }
        self.filters[0].filter(own.0)?;
        self.filters[1].filter(own.1)?;
        self.samples += 1;
        Ok(())
    }

    /// The root mean square of the innovations of the fits kept (pixels per frame; infinite
    /// before [`WARM_UP`] of them: the noise is not known yet, nothing is judged).
    pub(super) fn innovation_rms(&self) -> f64 {
        let (sum, n) = self.innovations;
        if n < WARM_UP {
            f64::INFINITY
        } else {
            (sum / n as f64).sqrt()
        }
    }
}

/// The gate judging jumps over [`MotionGate::innovation_sigmas`] times the fit's innovation
/// noise `rms` too: a jump within the fit's own frame-to-frame noise about the prediction
/// does not tell two motions apart (infinite `rms`, the noise not yet known: no jump).
pub(super) fn over_noise(gate: &MotionGate, rms: f64) -> MotionGate {
    MotionGate { min_jump: gate.min_jump.max(gate.innovation_sigmas * rms), ..*gate }
}

/// Whether the displacement `d` jumped from the predicted `expected` (see [`MotionGate`]).
pub(super) fn jumped(gate: &MotionGate, d: (f64, f64), expected: (f64, f64)) -> bool {
    let jump = (d.0 - expected.0).hypot(d.1 - expected.1);
    jump > gate.min_jump.max(gate.relative_jump * expected.0.hypot(expected.1))
}

/// The predicted motion as a model: `like` (the last frame's, or the fit's) about `c` with
/// its displacement there replaced by `expected`.
pub(super) fn predicted_model(like: &MotionModel, c: PixelPoint, expected: (f64, f64)) -> MotionModel {
    let m = like.with_origin([c.u, c.v]);
    let mut p = m.params();
    p[0] = expected.0;
    p[1] = expected.1;
    MotionModel::new(m.kind(), [c.u, c.v], p)
}

/// The two motions a frame's pixels are compared under, and the margin (gray levels).
pub(super) struct Rivals<'a> {
    /// The object's (predicted or fitted) motion.
    pub own: &'a MotionModel,
    /// The other object's.
    pub other: &'a MotionModel,
    /// The margin one must fit better by.
    pub threshold: f32,
}

/// The pixels of `mask` (in `previous`; indices in the image, `excluded` sorted and left
/// aside) that `own` explains better than `other` by the margin, and those `other` explains
/// better.
pub(super) fn split_pixels(
    mask: &SupportMask,
    bbox: Option<[usize; 4]>,
    (previous, image): (&GrayImage, &GrayImage),
    rivals: &Rivals,
    excluded: &[usize],
) -> (Vec<usize>, Vec<usize>) {
    let (mut own, mut other) = (Vec::new(), Vec::new());
    let displaced = |u: f64, v: f64| rivals.other.displacement(u, v);
    let Some(field) = EvidenceField::new(mask, bbox, 0, previous, image, rivals.own, &displaced, false)
    else {
        return (own, other);
    };
    let w = mask.width();
    field.for_each(|u, v, e| {
        let i = v * w + u;
        if !mask.at(u, v) || excluded.binary_search(&i).is_ok() {
            return;
        }
        if e > rivals.threshold {
            own.push(i);
        } else if e < -rivals.threshold {
            other.push(i);
        }
    });
    (own, other)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::MotionModelKind;

    #[test]
    fn a_jump_is_gated_relative_to_the_prediction_and_never_under_the_smallest() {
        let gate = MotionGate::default();
        // 0.3 px or 30 % of the predicted displacement, whichever is larger.
        assert!(!jumped(&gate, (1.25, 0.0), (1.5, 0.0)));
        assert!(jumped(&gate, (1.0, 0.0), (1.5, 0.0)));
        assert!(!jumped(&gate, (0.25, 0.0), (0.0, 0.0)));
        assert!(jumped(&gate, (-2.6, 0.0), (1.5, 0.0)));
    }

    #[test]
    fn the_filter_predicts_a_steady_motion_after_its_warm_up_and_follows_a_change_slowly() {
        let gate = MotionGate::default();
        let mut p = GatePredictor::new(&gate).unwrap();
        for _ in 0..WARM_UP - 1 {
            p.observe((1.5, -0.2)).unwrap();
            assert!(p.predicted().is_none());
        }
        p.observe((1.5, -0.2)).unwrap();
        let (u, v) = p.predicted().unwrap();
        assert!((u - 1.5).abs() < 1e-9 && (v + 0.2).abs() < 1e-9, "{u} {v}");
        // A fit pulled to zero for two frames moves the prediction less than half the way
        // (1.5 to 0.81 px).
        p.observe((0.0, -0.2)).unwrap();
        p.observe((0.0, -0.2)).unwrap();
        let (u, _) = p.predicted().unwrap();
        assert!(u > 0.75 && u < 1.0, "{u}");
        let started = GatePredictor::starting_at(&gate, (-2.0, 0.5)).unwrap();
        assert_eq!(started.predicted(), Some((-2.0, 0.5)));
    }

    #[test]
    fn a_jump_within_the_fits_own_noise_is_not_gated_and_none_before_the_noise_is_known() {
        let gate = MotionGate::default();
        let mut p = GatePredictor::new(&gate).unwrap();
        for _ in 0..WARM_UP {
            p.observe((5.0, 0.0)).unwrap();
        }
        // Predicting, but no innovation seen yet: nothing is judged.
        assert_eq!(p.innovation_rms(), f64::INFINITY);
        assert!(!jumped(&over_noise(&gate, p.innovation_rms()), (-20.0, 0.0), (5.0, 0.0)));
        // Fits alternating 2 px about the prediction: innovations of about 2 px.
        for k in 0..20 {
            p.observe((if k % 2 == 0 { 7.0 } else { 3.0 }, 0.0)).unwrap();
        }
        let rms = p.innovation_rms();
        assert!(rms > 1.5 && rms < 2.5, "{rms}");
        let (u, v) = p.predicted().unwrap();
        let judged = over_noise(&gate, rms);
        // A 3 px jump (gated on its own, 30 % of 5 px is 1.5 px) is within 3 rms; 10 px is not.
        assert!(jumped(&gate, (u - 3.0, v), (u, v)));
        assert!(!jumped(&judged, (u - 3.0, v), (u, v)));
        assert!(jumped(&judged, (u - 10.0, v), (u, v)));
    }

    #[test]
    fn the_predicted_model_keeps_the_linear_part_and_moves_the_centre_as_predicted() {
        let like =
            MotionModel::new(MotionModelKind::Affine, [0.0, 0.0], [1.0, 2.0, 0.01, 0.0, 0.0, 0.01, 0.0, 0.0]);
        let m = predicted_model(&like, PixelPoint::new(50.0, 40.0), (-1.0, 0.25));
        let (du, dv) = m.displacement(50.0, 40.0);
        assert!((du + 1.0).abs() < 1e-12 && (dv - 0.25).abs() < 1e-12);
        let (du, _) = m.displacement(60.0, 40.0);
        assert!((du - (-1.0 + 0.1)).abs() < 1e-12, "{du}");
    }
}
