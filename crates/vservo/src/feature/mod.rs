//! Visual features: what the camera measures and how it moves with the camera.

pub mod point;

pub use point::PointFeature;
