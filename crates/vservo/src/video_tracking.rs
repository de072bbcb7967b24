//! The tracker's configuration for a user's video, one for every front end that tracks one:
//! `vservo track`, `vservo eptz`, `vservo follow` and the Python `Tracker`
//! ([`video_tracker_config`]).
//!
//! The library's [`TrackerConfig::default`] is the paper's rail (a 60 px square on a 256 px
//! image, detected only when its region is over 200 px). A video holds smaller objects, seen
//! whole only as they come in, that turn and scale, and other things that move or stand in
//! front: the video configuration detects regions from 50 px, makes the detected region whole
//! from the motion's evidence ([`RegionRefinement`]), grows the support to the whole object
//! ([`SupportGrowth`], a detected track recentred on it), and keeps the object's appearance
//! ([`AppearanceModel`]: a support that stops looking like the object is lost, and only the
//! same object is taken back).
//!
//! The three commands and Python use it as it is; they differ only where their input does,
//! not in the tracker: `eptz` tracks on level 1 of its input (the view it renders is cut from
//! the full frames, and a quarter of the pixels keeps it at the frame rate), scaled below;
//! `track` and `follow` on level 0. A start box (`--start-box`, Python's `initial_region`)
//! is the caller's statement of where the object is: it is not recentred on the grown
//! support (see [`SupportGrowth::recentre`]).
//!
//! Why one configuration serves the generated videos of before (`translate`, `turn-scale`,
//! `occluded`, `jump`) and the hard scenes (`walker`, `crossing`, `post`, `enter`), measured
//! one change at a time (BENCHMARKS.md, "Tracker"): the appearance template was translated
//! only, so an object that turns and scales decorrelated from it and was lost at its 8th frame
//! (`turn-scale`: 6 of 100 frames tracked); it is now warped by the composed models (98 of
//! 100, as without it). Not recentring the grown support moved the detected centre off the
//! object (`translate` median 3.65 px against 0.22 px); recentring from a start box pulled a
//! torso's centre to its legs. So a detected track is recentred and a given one is not.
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
use crate::tracking::{
    AppearanceModel, MotionConfirmation, MotionGate, RegionRefinement, SupportGrowth, TrackerConfig,
};

/// Smallest detected region on a video's full-size frames (pixels).
pub const VIDEO_MIN_AREA: usize = 50;

/// The tracker of a user's video: `model` for the object's motion, the support grown to the
/// whole object when `support_growth` is true, for a tracker working on level
/// `pyramid_level` of the frames' pyramid (0: the frames themselves; see the module's
/// scaling). The region is refined ([`RegionRefinement::default`], scaled), the appearance
/// kept ([`AppearanceModel::default`], its search radii scaled); the rest is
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
/// assert_eq!(half.appearance.map(|a| a.max_search_radius), Some(32));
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
    // Lost once the object's dominant part has left the view (the scorer's "in sight" is half
    // the torso seen), not kept on the rim that is left.
    config.loss.min_in_image_share = 0.5;
    // An abrupt change of the fitted motion to another object's is refused (`MotionGate`,
    // judged over the fit's own innovation noise). Off on a video, though they gain on the
    // synthetic hard presets: the loss once the dominant part is hidden
    // (`LossCriteria::min_visible_share`) and learning the template only from frames whose
    // support is mostly visible (`AppearanceModel::min_learn_visible_share`): on the real
    // pedestrians clip `vtest.avi` they fire on people who are not hidden (BENCHMARKS.md,
    // "Tracker, round 3": with them and the gate without its noise condition, 40 lost
    // episodes and 121 of 795 frames tracked; without them, with the gate, 6 and 780). The
    // motion's Aitken extrapolation stays on here, as on main: without it `vtest.avi` had 28
    // episodes and 634 frames tracked (gate, occluded loss and learning share off).
    config.loss.min_visible_share = 0.0;
    config.motion_gate = Some(MotionGate::default());
    config.motion.extrapolation = true;
    // A detected or taken-back track is confirmed by its own motion before it is reported
    // `tracking`: on `vtest.avi` a track taken back on a look-alike at the lamp post's foot
    // sat still there, `tracking`, for 697 frames (BENCHMARKS.md, "Tracker, round 4").
    let confirmation = MotionConfirmation::default();
    config.motion_confirmation =
        Some(MotionConfirmation { min_path: confirmation.min_path / s as f64, ..confirmation });
    config.detection.min_area = area(VIDEO_MIN_AREA);
    config.detection.closing_radius = length(config.detection.closing_radius);
    let appearance = AppearanceModel::default();
    config.appearance = Some(AppearanceModel {
        min_learn_visible_share: 0.0,
        search_radius: length(appearance.search_radius),
        search_growth: appearance.search_growth / s as f64,
        max_search_radius: length(appearance.max_search_radius),
        ..appearance
    });
    config
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_zero_is_the_track_command_of_before_with_the_appearance_model() {
        // `vservo track`'s own configuration before it moved here, and the appearance model.
        let mut before = TrackerConfig {
            motion: {
                let mut m = MotionConfig::new(MotionModelKind::Affine);
                m.levels = 4;
                m
            },
            refinement: Some(RegionRefinement::default()),
            support_growth: Some(SupportGrowth::default()),
            appearance: Some(AppearanceModel::default()),
            ..TrackerConfig::default()
        };
        before.detection.min_area = 50;
        before.loss.min_in_image_share = 0.5;
        before.motion.extrapolation = true;
        before.motion_gate = Some(MotionGate::default());
        before.motion_confirmation = Some(MotionConfirmation::default());
        before.appearance =
            Some(AppearanceModel { min_learn_visible_share: 0.0, ..AppearanceModel::default() });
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
