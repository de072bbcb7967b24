//! The `vservo` command's library: scenario schemas and runners, image and video I/O,
//! figures and reports. The binary (`src/main.rs`) is only argument parsing over it; other
//! front ends (the Python package) run scenarios through [`scenario`] and [`cmd::run`].

/// `println!` that returns [`CliError::StdoutClosed`](error::CliError::StdoutClosed) instead of
/// panicking when the reader of standard output has gone (`vservo list | head -1`).
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::error::CliError::write_stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` as [`outln!`]: an error, not a panic, on a closed standard output.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::error::CliError::write_stdout(format_args!($($arg)*))
    };
}

pub mod args;
pub mod bench;
pub mod cmd;
pub mod embed;
pub mod error;
pub mod foxglove;
pub mod imageio;
pub mod interrupt;
pub mod output;
pub mod overlay;
pub mod plot;
pub mod report;
pub mod scenario;
pub mod scene_file;
