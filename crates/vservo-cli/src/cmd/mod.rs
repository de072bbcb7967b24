//! One module a subcommand.

pub mod bench;
pub mod eptz;
pub mod follow;
pub mod motion;
pub mod ptz;
pub mod render;
pub mod run;
pub mod score;
pub mod synth_video;
pub mod track;
