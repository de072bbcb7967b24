//! Estimators: linear Kalman filters and the state models of the two papers.

pub mod adaptive;
pub mod depth_motion;
pub mod kalman;
pub mod symmetric_eigen;

pub use adaptive::{AdaptiveAccelerationFilter, PredictedAhead};
pub use depth_motion::{
    DepthMotionConfig, DepthMotionEstimate, DepthMotionEstimator, DepthQuality, ImageMotionMode,
    ImageMotionSource,
};
pub use kalman::{
    ColoredNoiseAccelerationFilter, ColoredNoiseVelocityFilter, ConstantVelocityPositionFilter, Innovation,
    LinearKalmanFilter, SignalFilter,
};
