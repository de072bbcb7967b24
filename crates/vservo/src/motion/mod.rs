//! Robust multiresolution estimation of a 2-D parametric motion model (Odobez & Bouthemy
//! 1995; SPEC section 7, `RMR.md`).
//!
//! - [`pyramid`]: Gaussian pyramids, built rows-first, reusable from one frame to the next;
//! - [`model`]: the constant, affine and quadratic models in pixel coordinates about an
//!   origin, and their conversion to SPEC section 5's normalized-coordinate parameters;
//! - [`estimator`]: the coarse-to-fine incremental IRLS with Tukey's biweight: the public
//!   API and the pass loop; its parts, a file each with its equation: `levels.rs` (the
//!   coarse-to-fine schedule and warm start), `support.rs` (the support at every level),
//!   `fused_pass.rs` (one sweep: warp, residual, weight, moments) with `gather.rs` (bilinear
//!   warp and residual) and `gradient.rs`, `robust_weights.rs` (Tukey's biweight and its
//!   scale), `normal_equations.rs`, `stopping_rule.rs` (when a level's passes end), `diagnostics.rs` (energy, conditioning, the increment's
//!   size), `interpolation_bias.rs` (the correction), `isa.rs` (instruction sets);
//! - [`synthetic`]: procedural band-limited textures, sampled exactly under a known warp, for
//!   tests and benchmarks.
//!
//! ```
//! use vservo::image::GrayImage;
//! use vservo::motion::{MotionConfig, MotionEstimator, MotionModel, MotionModelKind};
//! use vservo::motion::synthetic::SineTexture;
//!
//! let texture = SineTexture::new(7, 40, 0.15, 30.0);
//! let truth = MotionModel::new(MotionModelKind::Constant, [63.5, 63.5], [1.25, -0.5, 0., 0., 0., 0., 0., 0.]);
//! let i1: GrayImage = texture.render(128, 128, None).to_u8();
//! let i2: GrayImage = texture.render(128, 128, Some(&truth)).to_u8();
//! let mut estimator = MotionEstimator::new(MotionConfig::default()).unwrap();
//! let estimate = estimator.estimate(&i1, &i2, None, None).unwrap();
//! let (dx, dy) = estimate.model().displacement(30.0, 90.0);
//! assert!((dx - 1.25).abs() < 0.02 && (dy + 0.5).abs() < 0.02);
//! ```

mod diagnostics;
pub mod estimator;
mod extrapolation;
mod fused_pass;
mod gather;
mod gradient;
mod interpolation_bias;
mod isa;
mod levels;
pub mod model;
mod normal_equations;
pub mod pyramid;
mod robust_weights;
mod stopping_rule;
mod support;
pub mod synthetic;

pub use estimator::{MotionConfig, MotionEstimate, MotionEstimator, DEFAULT_LEVELS};
pub use model::{MotionModel, MotionModelKind, NormalizedMotion};
pub use pyramid::{Pyramid, PyramidSource};

/// Why a motion estimate failed: the typed failures of the estimator, carried by
/// [`Error::Motion`](crate::Error::Motion).
#[derive(Debug, Clone, PartialEq)]
pub enum MotionFailure {
    /// The support (mask pixels whose displaced position stays inside image 2) is too small
    /// for the model: fewer than 5 pixels per parameter at the finest level.
    TooLittleSupport {
        /// Support pixels found.
        pixels: usize,
        /// Support pixels needed.
        needed: usize,
    },
    /// The images have too little texture to constrain the motion: along the weakest
    /// direction the mean squared gradient (gray levels² per pixel²) is below the threshold.
    TooLittleTexture {
        /// Mean squared gradient along the weakest direction.
        gradient_energy: f64,
        /// The threshold it had to reach.
        threshold: f64,
    },
    /// The parameters exploded or the support left the image during the iterations.
    Divergence {
        /// Pyramid level where it happened (0 = full resolution).
        level: usize,
        /// What was seen.
        detail: String,
    },
}

impl std::fmt::Display for MotionFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MotionFailure::TooLittleSupport { pixels, needed } => {
                write!(f, "too little support: {pixels} pixels, {needed} needed")
            }
            MotionFailure::TooLittleTexture { gradient_energy, threshold } => write!(
                f,
                "too little texture: gradient energy {gradient_energy:.3} < {threshold} (gray levels/px)²"
            ),
            MotionFailure::Divergence { level, detail } => {
                write!(f, "divergence at level {level}: {detail}")
            }
        }
    }
}
