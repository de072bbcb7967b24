//! Seeded simulated experiments: the same seed gives the same run, bit for bit (apart from
//! the wall-clock times they record). `triangle` is Firouzi & Najjaran's; `rail` and `align`
//! are Crétual & Chaumette's, from rendered images.

pub mod align;
pub mod pacing;
pub mod rail;
pub mod rail_metrics;
pub mod triangle;

pub use pacing::{RealTimeClock, SampleClock, SimulatedClock};
pub use triangle::{
    ActiveDepth, Condition, HeadRun, LostReason, RunRecord, Sample, StepTiming, TriangleConfig, CONDITIONS,
};
