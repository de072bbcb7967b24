//! One module a subcommand.

pub mod bench;
pub mod render;
pub mod run;
