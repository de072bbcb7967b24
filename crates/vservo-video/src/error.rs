//! The crate's errors: what was wrong, and where (file, frame, byte offset).

use std::path::PathBuf;

use thiserror::Error;

/// What was wrong in a YUV4MPEG2 stream.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum Y4mErrorKind {
    /// The stream does not begin with `YUV4MPEG2 `.
    #[error("not a YUV4MPEG2 stream (the first bytes are {found:?}, not \"YUV4MPEG2 \")")]
    BadMagic {
        /// The first bytes, lossily decoded.
        found: String,
    },
    /// A header line longer than the format's use could need, or never ended by `\n`.
    #[error("{what} line is longer than {limit} bytes or has no newline")]
    LineTooLong {
        /// `stream header` or `frame header`.
        what: &'static str,
        /// The limit (bytes).
        limit: usize,
    },
    /// A header parameter that cannot be read.
    #[error("header parameter {field}: {value:?} is not {expected}")]
    BadField {
        /// The parameter's letter (`W`, `H`, `F`, `I`, `A`, `C`).
        field: char,
        /// The text after the letter.
        value: String,
        /// What it should be.
        expected: &'static str,
    },
    /// A required header parameter is absent.
    #[error("header parameter {field} ({name}) is missing")]
    MissingField {
        /// The parameter's letter.
        field: char,
        /// What it is.
        name: &'static str,
    },
    /// A chroma format this reader does not know.
    #[error("chroma format C{0} is not supported (420jpeg, 420paldv, 420mpeg2, 420, 411, 422, 444, 444alpha, mono)")]
    UnsupportedChroma(String),
    /// A known chroma format of more than 8 bits a sample.
    #[error("chroma format C{0}: only 8-bit samples are supported")]
    UnsupportedBitDepth(String),
    /// A frame larger than the reader's limits, refused before allocating.
    #[error(
        "frame size {width}x{height} ({bytes} bytes a frame) exceeds the limits \
         ({max_dimension} pixels a side, {max_bytes} bytes a frame)"
    )]
    TooLarge {
        /// Declared width.
        width: u64,
        /// Declared height.
        height: u64,
        /// Bytes a frame (all planes).
        bytes: u64,
        /// Limit on a side ([`crate::y4m::MAX_DIMENSION`]).
        max_dimension: u64,
        /// Limit on a frame ([`crate::y4m::MAX_FRAME_BYTES`]).
        max_bytes: u64,
    },
    /// The stream ended inside a frame.
    #[error("truncated frame: the stream ended after {got} of its {expected} bytes")]
    Truncated {
        /// Bytes the frame should have (header line excluded).
        expected: u64,
        /// Bytes there were.
        got: u64,
    },
    /// Something other than `FRAME` where a frame should begin.
    #[error("expected \"FRAME\", found {found:?}")]
    BadFrameMarker {
        /// The bytes found, lossily decoded (at most 16).
        found: String,
    },
}

/// An error of this crate.
#[derive(Debug, Error)]
pub enum VideoError {
    /// A malformed or unsupported YUV4MPEG2 stream.
    #[error("Y4M{}: {kind} (at byte offset {offset})", frame.map(|f| format!(" frame {f}")).unwrap_or_else(|| " header".into()))]
    Y4m {
        /// The frame (from 0), `None` in the stream header.
        frame: Option<usize>,
        /// Byte offset in the stream where the problem was found.
        offset: u64,
        /// What was wrong.
        kind: Y4mErrorKind,
    },
    /// Reading or writing failed.
    #[error("{context}: {source}")]
    Io {
        /// What was being read or written (a file, a frame and offset).
        context: String,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// No image file matched an image-sequence pattern or was in its directory.
    #[error("{pattern}: no PNG, JPEG, PGM or PPM file matches")]
    NoFrames {
        /// The directory or pattern.
        pattern: String,
    },
    /// An image of a sequence could not be read or decoded.
    #[error("{path}: frame {frame}: {message}")]
    BadImage {
        /// The file.
        path: PathBuf,
        /// Its index in the sequence.
        frame: usize,
        /// What failed.
        message: String,
    },
    /// An image of a sequence is not the first image's size.
    #[error("{path}: frame {frame} is {got:?} pixels, the sequence's first frame {expected:?}")]
    SizeChange {
        /// The file.
        path: PathBuf,
        /// Its index in the sequence.
        frame: usize,
        /// (width, height) of the first frame.
        expected: (usize, usize),
        /// (width, height) of this one.
        got: (usize, usize),
    },
    /// A program this crate runs (`ffmpeg`) is not installed or not on `PATH`.
    #[error("the program `{program}` is not installed or not on PATH (needed to {purpose})")]
    ProgramNotFound {
        /// The program.
        program: String,
        /// What it was needed for.
        purpose: &'static str,
    },
    /// A program this crate runs failed.
    #[error("`{program}` failed ({status}){}", if stderr.is_empty() { String::new() } else { format!(": {stderr}") })]
    ProgramFailed {
        /// The program.
        program: String,
        /// Its exit status, or what went wrong with it.
        status: String,
        /// What it wrote on its standard error (the end of it).
        stderr: String,
    },
    /// A parameter out of its range.
    #[error("{name}: {value} is not {allowed}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: String,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A live input gave no frame for the timeout (a stalled pipe or camera).
    #[error("no frame for {seconds:.1} s from {input}")]
    Stalled {
        /// The input.
        input: String,
        /// The timeout, seconds.
        seconds: f64,
    },
    /// A recording (MCAP file, ROS 2 bag) that cannot be read: a damaged record or chunk,
    /// a message that does not decode, no image topic.
    #[error(
        "{input}{}{}: {what}{}",
        topic.as_ref().map(|t| format!(": topic {t}")).unwrap_or_default(),
        message.map(|m| format!(", message {m}")).unwrap_or_default(),
        offset.map(|o| format!(" (at byte offset {o})")).unwrap_or_default()
    )]
    Recording {
        /// The file or bag.
        input: String,
        /// The image topic, when chosen.
        topic: Option<String>,
        /// The index of the message among the topic's messages (from 0), when one was
        /// being read.
        message: Option<usize>,
        /// Byte offset: in the message when it did not decode, in the file when a record
        /// or chunk did not read.
        offset: Option<u64>,
        /// What was wrong.
        what: String,
    },
    /// A camera calibration file that cannot be read.
    #[error("{path}: {what}")]
    Calibration {
        /// The file.
        path: String,
        /// What was wrong, and where in the file.
        what: String,
    },
    /// The core library refused something (rendering a generated video).
    #[error(transparent)]
    Library(#[from] vservo::Error),
}

impl VideoError {
    /// An I/O error with its context.
    pub fn io(context: impl Into<String>, source: std::io::Error) -> Self {
        VideoError::Io { context: context.into(), source }
    }
}

/// Refuses a frame rate that is not positive and finite.
pub(crate) fn check_fps(fps: f64) -> Result<f64, VideoError> {
    if fps.is_finite() && fps > 0.0 {
        Ok(fps)
    } else {
        Err(VideoError::InvalidParameter {
            name: "frame rate",
            value: fps.to_string(),
            allowed: "a positive finite number of frames per second",
        })
    }
}
