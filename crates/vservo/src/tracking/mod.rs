//! Tracking a moving object from images: detection by differencing, robust parametric
//! motion over the object's support, the support moved with the motion, the centre
//! integrated and its motion filtered (Crétual & Chaumette 1998; SPEC section 5).
//!
//! The tracker knows nothing of where frames come from ([`FrameSource`]) or what moves the
//! camera: each update takes an image, its time and the camera's measured rotation.

pub mod source;

pub use source::{Frame, FrameSource, FramesInMemory, RenderedFrames};
pub mod tracker;

pub use tracker::{
    rotation_curvature_correction, weighted_rotation_curvature_correction, InitialRegion, KalmanParameters,
    LossCriteria, LossReason, ObjectMotionFilter, OcclusionRejection, RegionRefinement, SupportGrowth,
    SupportTransport, TrackState, TrackUpdate, Tracker, TrackerConfig,
};
