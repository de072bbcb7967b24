//! Video in and out for vservo, without system libraries: YUV4MPEG2 streams ([`y4m`]),
//! directories and globs of still images ([`sequence`]), any other container through the
//! `ffmpeg` program when it is installed ([`ffmpeg`]), and generated test videos whose
//! truth is known ([`synthetic`]), and the scoring of a tracker against that truth
//! ([`score`]); a bounded wait on live inputs ([`timed`]).
//!
//! Every source implements the library's [`vservo::tracking::FrameSource`]; [`open_video`]
//! picks one from the form of the input's name.

pub mod error;
pub mod ffmpeg;
pub mod score;
pub mod sequence;
pub mod synthetic;
pub mod timed;
pub mod y4m;

use std::path::Path;

use vservo::tracking::FrameSource;

pub use error::{VideoError, Y4mErrorKind};
pub use ffmpeg::{FfmpegSource, FfmpegWriter};
pub use sequence::ImageSequence;
pub use timed::TimedSource;
pub use y4m::{Y4mColour, Y4mHeader, Y4mReader, Y4mWriter};

/// Shorthand.
pub type Result<T> = std::result::Result<T, VideoError>;

/// A frame source of any kind, as [`open_video`] returns it.
pub type BoxedSource = Box<dyn FrameSource<Error = VideoError>>;

/// Frame rate of an image sequence when none is given (frames per second).
pub const DEFAULT_SEQUENCE_FPS: f64 = 25.0;

/// Opens a video by the form of its name:
///
/// - `-` (standard input) or a name ending in `.y4m`: a YUV4MPEG2 stream ([`Y4mReader`]);
/// - an existing directory, or a name whose file part holds `*` or `?`: an image sequence
///   ([`ImageSequence`]), at `fps` frames per second ([`DEFAULT_SEQUENCE_FPS`] if `None`);
/// - anything else: decoded by the `ffmpeg` program ([`FfmpegSource`]).
///
/// `fps`, when given, overrides the rate a Y4M header or ffmpeg declares; it must be
/// positive and finite.
///
/// ```no_run
/// use vservo::tracking::FrameSource;
/// let mut video = vservo_video::open_video("clip.y4m", None)?;
/// while let Some(frame) = video.next_frame()? {
///     println!("frame {} at {:.3} s: {:?}", frame.index, frame.time, frame.image.dimensions());
/// }
/// # Ok::<(), vservo_video::VideoError>(())
/// ```
pub fn open_video(input: &str, fps: Option<f64>) -> Result<BoxedSource> {
    if let Some(rate) = fps {
        error::check_fps(rate)?;
    }
    let lower = input.to_ascii_lowercase();
    if input == "-" {
        let reader = Y4mReader::new(std::io::stdin().lock())?.with_frame_rate(fps)?;
        return Ok(Box::new(reader));
    }
    if lower.ends_with(".y4m") {
        let reader = Y4mReader::open(Path::new(input))?.with_frame_rate(fps)?;
        return Ok(Box::new(reader));
    }
    if Path::new(input).is_dir() || sequence::has_wildcard(input) {
        let sequence = ImageSequence::open(input, fps.unwrap_or(DEFAULT_SEQUENCE_FPS))?;
        return Ok(Box::new(sequence));
    }
    let source = FfmpegSource::open(Path::new(input))?.with_frame_rate(fps)?;
    Ok(Box::new(source))
}
