//! The tracker's configuration for a user's video, one for every front end that tracks one:
//! `vservo track`, `vservo eptz`, `vservo follow` and the Python `Tracker`
//! ([`video_tracker_config`]).
//!
//! The library's [`TrackerConfig::default`] is the paper's rail (a 60 px square on a 256 px
//! image, detected only when its region is over 200 px). A video holds smaller objects, seen
//! whole only as they come in, that turn and scale: the video configuration detects regions
//! from 50 px, makes the detected region whole from the motion's evidence
//! ([`RegionRefinement`]) and grows the support to the whole object ([`SupportGrowth`]).
//!
//! A tracker may work on a level of the input's pyramid (the electronic pan-tilt camera tracks
//! on level 1, a quarter of the pixels). Its settings are then those of the same object seen
//! at the level's size: with `s = 2^level`,
//!
//! ```text
//! lengths (pixels):  erosion, closing radius, refinement margin, growth per frame   ⌈L / s⌉ (at least 1)
//! areas (pixels²):   smallest detected region                                      ⌈A / s²⌉ (at least 9, a 3×3 block)
//! gray levels:       thresholds, evidence                                          unchanged
//! ```
//!
//! Gray-level thresholds are kept: a level pixel is a local mean of input pixels, so the
//! differences of a textured object's motion stay of the same order while the sensor noise
//! falls. The motion estimator keeps its 4 levels: the coarse levels of a small image cost
//! little, and its reach in input pixels only grows.

use crate::motion::{MotionConfig, MotionModelKind};
use crate::tracking::{RegionRefinement, SupportGrowth, TrackerConfig};

/// Smallest detected region on a video's full-size frames (pixels).
pub const VIDEO_MIN_AREA: usize = 50;

/// The tracker of a user's video: `model` for the object's motion, the support grown to the
/// whole object when `support_growth` is true, for a tracker working on level
/// `pyramid_level` of the frames' pyramid (0: the frames themselves; see the module's
/// scaling). The region is refined ([`RegionRefinement::default`], scaled); the rest is
/// [`TrackerConfig::default`] (its frame period, initial region and detection window are the
/// caller's).
///
/// ```
/// use vservo::motion::MotionModelKind;
/// use vservo::video_tracking::video_tracker_config;
/// let full = video_tracker_config(MotionModelKind::Affine, true, 0);
/// assert_eq!(full.detection.min_area, 50);
/// assert_eq!(full.support_growth.map(|g| g.margin), Some(16));
/// // On level 1 (half the size): the same object, at half its size.
/// let half = video_tracker_config(MotionModelKind::Affine, true, 1);
/// assert_eq!(half.detection.min_area, 13);
/// assert_eq!(half.support_growth.map(|g| g.margin), Some(8));
/// assert!(video_tracker_config(MotionModelKind::Constant, false, 0).support_growth.is_none());
/// ```
pub fn video_tracker_config(
    model: MotionModelKind,
    support_growth: bool,
    pyramid_level: usize,
) -> TrackerConfig {
    // Level 16 is already a 65536th of the frame's side: no deeper scaling means anything.
    let s = 1usize << pyramid_level.min(16);
    let length = |px: usize| px.div_ceil(s).max(1);
    let area = |px: usize| px.div_ceil(s * s).max(9);
    let mut motion = MotionConfig::new(model);
    motion.levels = 4;
    let base = TrackerConfig::default();
    let refinement = RegionRefinement::default();
    let growth = SupportGrowth::default();
    let mut config = TrackerConfig {
        motion,
        support_erosion: length(base.support_erosion),
        refinement: Some(RegionRefinement { margin: length(refinement.margin), ..refinement }),
        support_growth: support_growth.then_some(SupportGrowth { margin: length(growth.margin), ..growth }),
        ..base
    };
    config.detection.min_area = area(VIDEO_MIN_AREA);
    config.detection.closing_radius = length(config.detection.closing_radius);
    config
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_zero_is_the_track_command_of_before() {
        // `vservo track`'s own configuration before it moved here.
        let mut before = TrackerConfig {
            motion: {
                let mut m = MotionConfig::new(MotionModelKind::Affine);
                m.levels = 4;
                m
            },
            refinement: Some(RegionRefinement::default()),
            support_growth: Some(SupportGrowth::default()),
            ..TrackerConfig::default()
        };
        before.detection.min_area = 50;
        assert_eq!(video_tracker_config(MotionModelKind::Affine, true, 0), before);
    }

    #[test]
    fn lengths_and_areas_scale_with_the_level() {
        let c = video_tracker_config(MotionModelKind::Affine, true, 1);
        assert_eq!((c.support_erosion, c.detection.closing_radius), (1, 1));
        assert_eq!(c.refinement.map(|r| r.margin), Some(2));
        let deep = video_tracker_config(MotionModelKind::Affine, true, 40);
        assert_eq!((deep.detection.min_area, deep.support_erosion), (9, 1));
        assert_eq!(c.detection.threshold, TrackerConfig::default().detection.threshold);
    }
}
