//! Control laws: from a visual error (and estimates of what moves) to robot commands.

pub mod image_motion;
pub mod pan_tilt_tracking;

pub use pan_tilt_tracking::{PanTiltTracking, TrackingCommand};
