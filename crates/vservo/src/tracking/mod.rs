//! Tracking a moving object from images: detection by differencing, robust parametric
//! motion over the object's support, the support moved with the motion, the centre
//! integrated and its motion filtered (Crétual & Chaumette 1998; SPEC section 5).
//!
//! The tracker knows nothing of where frames come from ([`FrameSource`]) or what moves the
//! camera: each update takes an image, its time and the camera's measured rotation.
//!
//! By concern: the options ([`config`]), what the tracker reports ([`state`]), the state
//! machine ([`tracker`]), the object's appearance ([`appearance`]), the support's transport and growth (`support`), the pixels left out
//! of the fit (`occlusion`), the predicted motion as a gate on them (`gate`), a detected track's confirmation by its own motion (`confirmation`), the measures a loss is judged on (`loss`), the rotation's
//! curvature correction (`curvature`).

pub mod appearance;
pub mod source;

pub use source::{Frame, FrameSource, FramesInMemory, RenderedFrames};
pub mod config;
mod confirmation;
mod curvature;
mod evidence;
mod gate;
mod loss;
mod occlusion;
pub mod state;
mod support;
pub mod tracker;

pub use appearance::AppearanceModel;
pub use config::{
    InitialRegion, KalmanParameters, LossCriteria, MotionConfirmation, MotionGate, ObjectMotionFilter,
    OcclusionRejection, RegionRefinement, SupportGrowth, SupportTransport, TrackerConfig,
};
pub use curvature::{rotation_curvature_correction, weighted_rotation_curvature_correction};
pub use state::{LossReason, TrackState, TrackUpdate};
pub use tracker::Tracker;
