//! Seeded simulated experiments: the same seed gives the same run, bit for bit.

pub mod triangle;

pub use triangle::{ActiveDepth, Condition, LostReason, RunRecord, Sample, TriangleConfig, CONDITIONS};
