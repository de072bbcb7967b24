//! Control laws.

pub mod image_motion;
