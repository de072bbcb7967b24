//! Video in and out for vservo, without system libraries: YUV4MPEG2 streams ([`y4m`]),
//! directories and globs of still images ([`sequence`]), any other container through the
//! `ffmpeg` program when it is installed ([`ffmpeg`]), and generated test videos whose
//! truth is known ([`synthetic`]), and the scoring of a tracker against that truth
//! ([`score`]); a bounded wait on live inputs ([`timed`]); robotics recordings — MCAP files
//! and ROS 2 bags of image messages ([`mcap_source`], [`ros_bag`], [`cdr`], [`image_msg`]) —
//! and camera calibration files ([`calibration`]).
//!
//! Every source implements the library's [`vservo::tracking::FrameSource`]; [`open_video`]
//! picks one from the form of the input's name.

pub mod background;
pub mod calibration;
pub mod cdr;
pub mod error;
pub mod ffmpeg;
pub mod image_msg;
mod mcap_records;
pub mod mcap_source;
pub mod ros_bag;
pub mod score;
pub mod sequence;
pub mod synthetic;
pub mod timed;
pub mod y4m;

use std::path::Path;

use vservo::tracking::FrameSource;

pub use error::{VideoError, Y4mErrorKind};
pub use ffmpeg::{FfmpegSource, FfmpegWriter};
pub use mcap_source::{McapSource, RecordingOptions, RecordingStats, SharedStats};
pub use sequence::ImageSequence;
pub use timed::TimedSource;
pub use y4m::{Y4mColour, Y4mHeader, Y4mReader, Y4mWriter};

/// Shorthand.
pub type Result<T> = std::result::Result<T, VideoError>;

/// A frame source of any kind, as [`open_video`] returns it: `Send`, so that a reader
/// thread can own it (as [`TimedSource`] does).
pub type BoxedSource = Box<dyn FrameSource<Error = VideoError> + Send>;

/// Frame rate of an image sequence when none is given (frames per second).
pub const DEFAULT_SEQUENCE_FPS: f64 = 25.0;

/// Opens a video by the form of its name:
///
/// - `-` (standard input) or a name ending in `.y4m`: a YUV4MPEG2 stream ([`Y4mReader`]);
/// - a name ending in `.mcap`, or a ROS 2 bag directory (with `metadata.yaml`): the
///   recording's only image topic ([`McapSource`]; [`open_recording`] chooses a topic);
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
        // `Stdin` rather than its lock, which may not leave its thread.
        let reader = Y4mReader::new(std::io::stdin())?.with_frame_rate(fps)?;
        return Ok(Box::new(reader));
    }
    if lower.ends_with(".y4m") {
        let reader = Y4mReader::open(Path::new(input))?.with_frame_rate(fps)?;
        return Ok(Box::new(reader));
    }
    if is_recording(input) {
        let options = RecordingOptions { topic: None, fps };
        return Ok(Box::new(open_recording(input, &options)?));
    }
    if Path::new(input).is_dir() || sequence::has_wildcard(input) {
        let sequence = ImageSequence::open(input, fps.unwrap_or(DEFAULT_SEQUENCE_FPS))?;
        return Ok(Box::new(sequence));
    }
    let source = FfmpegSource::open(Path::new(input))?.with_frame_rate(fps)?;
    Ok(Box::new(source))
}

/// Whether `input` names a recording: a `.mcap` file or a ROS 2 bag directory.
pub fn is_recording(input: &str) -> bool {
    input.to_ascii_lowercase().ends_with(".mcap") || ros_bag::is_bag(Path::new(input))
}

/// Opens a recording ([`is_recording`]): the image topic `options.topic`, or the only one.
/// The source's [`McapSource::stats`] say what was read (gaps, reordering, the
/// `camera_info` found).
pub fn open_recording(input: &str, options: &RecordingOptions) -> Result<McapSource> {
    let path = Path::new(input);
    if ros_bag::is_bag(path) {
        ros_bag::open_bag(path, options)
    } else {
        McapSource::open(path, options)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_opened_video_can_move_to_another_thread() {
        let path = std::env::temp_dir().join(format!("vservo-video-send-{}.y4m", std::process::id()));
        std::fs::write(&path, b"YUV4MPEG2 W4 H2 F25:1 Cmono\nFRAME\nabcdefghFRAME\nABCDEFGH").unwrap();
        let source: BoxedSource = open_video(path.to_str().unwrap(), None).unwrap();
        let frames = std::thread::spawn(move || {
            let mut source = source;
            let mut n = 0;
            while source.next_frame().unwrap().is_some() {
                n += 1;
            }
            n
        })
        .join()
        .unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(frames, 2);
    }
}
