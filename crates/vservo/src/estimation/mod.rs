//! Estimators: linear Kalman filters and the state models of the two papers.

pub mod kalman;

pub use kalman::{
    ColoredNoiseAccelerationFilter, ColoredNoiseVelocityFilter, ConstantVelocityPositionFilter, Innovation,
    LinearKalmanFilter, SignalFilter,
};
