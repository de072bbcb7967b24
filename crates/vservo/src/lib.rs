//! # vservo
//!
//! Visual servoing in Rust: a camera on a pan-tilt head or a 6-DOF arm that finds a moving
//! object, keeps it centred, and estimates its distance and motion on the way.
//!
//! One concept a module:
//! - [`camera`]: intrinsics, pixel and normalized coordinates, projection;
//! - [`lens`]: lens distortion (plumb_bob, rational_polynomial, equidistant fisheye) and the
//!   calibrated camera;
//! - [`pose`]: poses, twists, the exponential map, twist transforms;
//! - [`feature`]: visual features and their interaction matrices;
//! - [`robot`]: the robots carrying the camera (pan-tilt head, free camera);
//! - [`estimation`]: Kalman filters and the papers' estimators;
//! - [`image`]: gray-level images in memory;
//! - [`servo`]: the image-based servo task (stacked features, interaction matrix choices, gains);
//! - [`control`]: control laws (pan-tilt point tracking; tracking and alignment from image motion);
//! - [`detection`]: moving-object detection by image differencing;
//! - [`simulation`]: seeded simulated experiments (the paper's `triangle`);
//! - [`render`]: images of textured planes seen by the camera;
//! - [`motion`]: robust multiresolution estimation of 2-D parametric motion;
//! - [`tracking`]: the image-motion tracker of a moving object, and frame sources;
//! - [`follow`]: the tracker and the velocity law turning a pan-tilt head ([`follow::HeadFollower`]);
//! - [`video_tracking`]: the tracker's configuration for a user's video (one for every front end);
//! - [`virtual_camera`]: a virtual pan-tilt camera cut out of a still camera's frames, steered
//!   onto a tracked object.
//!
//! Errors are values ([`Error`]): bad input returns an error, never a panic.

#![warn(missing_docs)]

pub mod camera;
pub mod control;
pub mod detection;
pub mod error;
pub mod estimation;
pub mod feature;
pub mod follow;
pub mod image;
pub mod lens;
pub mod motion;
pub mod pose;
pub mod render;
pub mod robot;
pub mod servo;
pub mod simulation;
pub mod tracking;
pub mod video_tracking;
pub mod virtual_camera;

pub use error::{Error, Result};

/// The README's Rust examples, compiled and run as doc tests so the README stays true.
#[doc = include_str!("../../../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
