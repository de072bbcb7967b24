//! One module a subcommand.

pub mod run;
