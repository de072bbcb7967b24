//! The CLI's errors: bad input (exit code 2) and failures while running (exit code 1).

use std::path::{Path, PathBuf};

use thiserror::Error;

/// An error the `vservo` command reports to its user.
#[derive(Debug, Error)]
pub enum CliError {
    /// The user's input is wrong: a scenario file, a flag, an image. Exit code 2.
    #[error("{0}")]
    Input(String),
    /// Something failed while running. Exit code 1.
    #[error("{0}")]
    Run(String),
    /// Standard output was closed by its reader (`vservo list | head -1`): the command stops
    /// what it prints, quietly, with exit code 0, its clean-up (a head stopped) done.
    #[error("standard output closed")]
    StdoutClosed,
    /// An I/O error on a named file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

impl CliError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Input(_) => 2,
            CliError::Run(_) | CliError::Io { .. } => 1,
            CliError::StdoutClosed => 0,
        }
    }

    /// An input error about `file`.
    pub fn input(file: impl AsRef<Path>, message: impl std::fmt::Display) -> Self {
        CliError::Input(format!("{}: {message}", file.as_ref().display()))
    }

    /// Writes `text` to standard output and flushes it: a closed pipe is
    /// [`CliError::StdoutClosed`], not a panic as with `println!`. Used by [`outln!`](crate::outln).
    pub fn write_stdout(text: std::fmt::Arguments<'_>) -> CliResult<()> {
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        out.write_fmt(text).and_then(|()| out.flush()).map_err(|e| match e.kind() {
            std::io::ErrorKind::BrokenPipe => CliError::StdoutClosed,
            _ => CliError::io("standard output", e),
        })
    }

    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        CliError::Io { path: path.as_ref().to_path_buf(), source }
    }
}

impl From<vservo::Error> for CliError {
    fn from(e: vservo::Error) -> Self {
        CliError::Run(e.to_string())
    }
}

/// Shorthand.
pub type CliResult<T> = Result<T, CliError>;
