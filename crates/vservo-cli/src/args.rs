//! Command-line values shared by several commands: image sizes, pixel boxes, the input
//! video opened with a bounded wait for each frame, and the input and tracker options that
//! `vservo track`, `eptz` and `follow` share ([`InputArgs`], [`TrackerArgs`], flattened into
//! each, so the three take the same flags with the same meaning).

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, ValueEnum};
use vservo::motion::MotionModelKind;
use vservo_video::{open_recording, open_video, RecordingOptions, SharedStats, TimedSource, VideoError};

use crate::error::{CliError, CliResult};

/// `--frame-timeout` when a command has not said otherwise (seconds).
pub const DEFAULT_FRAME_TIMEOUT: f64 = 30.0;

/// The input options of `vservo track`, `eptz` and `follow`: which frames, which part of
/// them, and the camera that took them.
#[derive(Debug, Clone, Args)]
pub struct InputArgs {
    /// Look for the moving object only in this window, X,Y,W,H pixels of the input (where
    /// several move).
    #[arg(long, value_parser = parse_box, conflicts_with = "start_box")]
    pub roi: Option<(usize, usize, usize, usize)>,
    /// Track this box, X,Y,W,H pixels of the input, from the start frame on, without
    /// detection.
    #[arg(long, value_parser = parse_box)]
    pub start_box: Option<(usize, usize, usize, usize)>,
    /// The first frame to process (the frames before it are read and skipped).
    #[arg(long, default_value_t = 0)]
    pub start: usize,
    /// Frames per second, for image sequences and to override a video's header.
    #[arg(long)]
    pub fps: Option<f64>,
    /// The longest wait for a frame (seconds): an input that stops sending for longer (a
    /// stalled pipe or stream) ends the run [default: 30; `follow`: 5, a live camera whose
    /// head must not run on].
    #[arg(long)]
    pub frame_timeout: Option<f64>,
    /// Horizontal field of view of the input camera (degrees): the focal length in
    /// normalized units (square pixels, principal point at the image centre).
    #[arg(long, default_value_t = 60.0)]
    pub hfov: f64,
    /// Camera calibration: a ROS camera_info YAML or an OpenCV calibration YAML (K, lens
    /// distortion plumb_bob / rational_polynomial / equidistant, size). Replaces --hfov;
    /// without it a recording's CameraInfo is used (`track`, `eptz`). The tracker's centre
    /// and the control law then work in undistorted coordinates; `eptz` resamples its view
    /// through the lens (a fisheye becomes a dewarped pan-tilt view).
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// The image topic of a recording (.mcap, ROS 2 bag); without it, its only one.
    #[arg(long)]
    pub topic: Option<String>,
    /// Do not show progress on stderr.
    #[arg(short, long)]
    pub quiet: bool,
}

impl InputArgs {
    /// Checks what does not depend on the frames: `--fps` positive and `--frame-timeout` in
    /// (0, 3600].
    pub fn check(&self) -> CliResult<()> {
        if let Some(f) = self.fps {
            if !(f.is_finite() && f > 0.0) {
                return Err(CliError::Input(format!("--fps: {f} is not a positive frame rate")));
            }
        }
        check_frame_timeout(self.frame_timeout_or(DEFAULT_FRAME_TIMEOUT)).map(|_| ())
    }

    /// `--frame-timeout`, or the command's `default` (seconds).
    pub fn frame_timeout_or(&self, default: f64) -> f64 {
        self.frame_timeout.unwrap_or(default)
    }

    /// Refuses a `--roi` or `--start-box` that leaves the `width × height` frames.
    pub fn check_boxes(&self, (width, height): (usize, usize)) -> CliResult<()> {
        for (flag, b) in [("--roi", self.roi), ("--start-box", self.start_box)] {
            if let Some((u, v, w, h)) = b {
                if u.checked_add(w).is_none_or(|r| r > width) || v.checked_add(h).is_none_or(|b| b > height) {
                    return Err(CliError::Input(format!(
                        "{flag} {u},{v},{w},{h} is not inside the {width}x{height} frames"
                    )));
                }
            }
        }
        Ok(())
    }
}

/// The tracker's motion model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModelChoice {
    /// A translation.
    Constant,
    /// An affine motion (translation, rotation, scaling, shear).
    Affine,
}

impl ModelChoice {
    /// The library's model.
    pub fn kind(self) -> MotionModelKind {
        match self {
            ModelChoice::Constant => MotionModelKind::Constant,
            ModelChoice::Affine => MotionModelKind::Affine,
        }
    }

    /// `constant` or `affine`.
    pub fn name(self) -> &'static str {
        match self {
            ModelChoice::Constant => "constant",
            ModelChoice::Affine => "affine",
        }
    }
}

/// The tracker options of `vservo track`, `eptz` and `follow`: all three build their tracker
/// with [`vservo::video_tracking::video_tracker_config`] from these.
#[derive(Debug, Clone, Args)]
pub struct TrackerArgs {
    /// The motion model of the object.
    #[arg(long, value_enum, default_value_t = ModelChoice::Affine)]
    pub model: ModelChoice,
    /// Keep the detected region as it is (do not grow it to the whole object).
    #[arg(long)]
    pub no_growth: bool,
}

impl TrackerArgs {
    /// The tracker of a video for these options, on level `pyramid_level` of the frames
    /// (0: the frames themselves), with the detection window `roi` and the start region
    /// `start_box` (input pixels) and the frame period `period` (s).
    pub fn config(
        &self,
        input: &InputArgs,
        pyramid_level: usize,
        period: f64,
    ) -> vservo::tracking::TrackerConfig {
        let mut config =
            vservo::video_tracking::video_tracker_config(self.model.kind(), !self.no_growth, pyramid_level);
        config.nominal_frame_period = Some(period);
        config.detection_window = input.roi;
        config.initial_region = input
            .start_box
            .map(|(u, v, width, height)| vservo::tracking::InitialRegion::Rectangle { u, v, width, height });
        config
    }
}

fn check_frame_timeout(frame_timeout: f64) -> CliResult<Duration> {
    if !(frame_timeout.is_finite() && frame_timeout > 0.0 && frame_timeout <= 3600.0) {
        return Err(CliError::Input(format!(
            "--frame-timeout {frame_timeout}: expected a number in (0, 3600]"
        )));
    }
    Ok(Duration::from_secs_f64(frame_timeout))
}

/// Opens `input` (as [`open_video`] does, with `fps` for image sequences) on a reader thread
/// that waits at most `frame_timeout` seconds (in (0, 3600]) for the stream's header and then
/// for each frame: a pipe or stream that stops sending ends the command instead of holding
/// it. Frames are not skipped.
pub fn open_video_timed(input: &str, fps: Option<f64>, frame_timeout: f64) -> CliResult<TimedSource> {
    let timeout = check_frame_timeout(frame_timeout)?;
    let name = input.to_string();
    TimedSource::spawn(input, timeout, move || open_video(&name, fps))
        .map_err(|e: VideoError| CliError::Input(format!("{input}: {e}")))
}

/// Opens `input` as [`open_video_timed`] does, a recording (`.mcap`, ROS 2 bag directory)
/// on its image topic `topic` (or its only one): with the recording's [`SharedStats`]
/// (topic, gaps, reordering, the `camera_info` it carries), `None` for other inputs.
/// `topic` given for an input that is not a recording is an error.
pub fn open_input_timed(
    input: &str,
    fps: Option<f64>,
    topic: Option<&str>,
    frame_timeout: f64,
) -> CliResult<(TimedSource, Option<SharedStats>)> {
    if !vservo_video::is_recording(input) {
        if let Some(t) = topic {
            return Err(CliError::Input(format!(
                "--topic {t}: {input} is not a recording (a .mcap file or a ROS 2 bag directory)"
            )));
        }
        return Ok((open_video_timed(input, fps, frame_timeout)?, None));
    }
    if !(frame_timeout.is_finite() && frame_timeout > 0.0 && frame_timeout <= 3600.0) {
        return Err(CliError::Input(format!(
            "--frame-timeout {frame_timeout}: expected a number in (0, 3600]"
        )));
    }
    let options = RecordingOptions { topic: topic.map(str::to_string), fps };
    // The source is opened on the reader thread; its stats come back through this slot.
    let slot: std::sync::Arc<std::sync::Mutex<Option<SharedStats>>> = Default::default();
    let (name, to_fill) = (input.to_string(), std::sync::Arc::clone(&slot));
    let source = TimedSource::spawn(input, Duration::from_secs_f64(frame_timeout), move || {
        let source = open_recording(&name, &options)?;
        *to_fill.lock().unwrap_or_else(|p| p.into_inner()) = Some(source.stats());
        Ok(Box::new(source) as vservo_video::BoxedSource)
    })
    .map_err(|e: VideoError| CliError::Input(format!("{input}: {e}")))?;
    let stats = slot.lock().unwrap_or_else(|p| p.into_inner()).take();
    Ok((source, stats))
}

/// The calibrated camera of `width × height` frames: from `camera_file` (a ROS
/// `camera_info` YAML or an OpenCV calibration YAML) when given, else from the
/// `sensor_msgs/CameraInfo` a recording carries (`stats`), else `None` (the caller falls
/// back to `--hfov`). With it, a description for summaries (where it came from, the model).
pub fn calibrated_camera(
    width: usize,
    height: usize,
    camera_file: Option<&std::path::Path>,
    stats: Option<&SharedStats>,
) -> CliResult<Option<(vservo::lens::CalibratedCamera, serde_json::Value)>> {
    use vservo_video::calibration::Calibration;
    let calibration = match camera_file {
        Some(path) => Calibration::read(path).map_err(|e| CliError::Input(format!("--camera: {e}")))?,
        None => {
            let Some(stats) = stats else { return Ok(None) };
            let stats = stats.lock().unwrap_or_else(|p| p.into_inner());
            let (Some(info), Some(topic)) = (&stats.camera_info, &stats.camera_info_topic) else {
                return Ok(None);
            };
            Calibration::from_camera_info(info, topic).map_err(CliError::Input)?
        }
    };
    let camera = calibration.camera(width, height).map_err(CliError::Input)?;
    let k = camera.intrinsics();
    let description = serde_json::json!({
        "source": calibration.source,
        "distortion_model": camera.distortion().model_name(),
        "fx": k.px(), "fy": k.py(), "cx": k.u0(), "cy": k.v0(),
    });
    Ok(Some((camera, description)))
}

/// What a recording's reading found, for summaries: topic, frames, timing, gaps,
/// reordering.
pub fn recording_summary(stats: &SharedStats) -> serde_json::Value {
    let s = stats.lock().unwrap_or_else(|p| p.into_inner());
    let gaps = s.gaps();
    serde_json::json!({
        "topic": s.topic,
        "schema": s.schema,
        "frames": s.frames,
        "stamped_by_header": s.stamped_by_header,
        "stamped_by_log_time": s.stamped_by_log_time,
        "median_interval_s": s.median_interval(),
        "gaps": gaps.len(),
        "gap_frames": gaps.iter().map(|g| g.0).collect::<Vec<_>>(),
        "longest_gap_s": gaps.iter().map(|g| g.1).fold(None, |m: Option<f64>, g| Some(m.map_or(g, |m| m.max(g)))),
        "reordered": s.reordered(),
        "repeated_stamps": s.repeated_stamps(),
        "camera_info_topic": s.camera_info_topic,
        "camera_info_error": s.camera_info_error,
        "describe": s.describe(),
    })
}

/// Says on stderr that an annotated video is Y4M because ffmpeg's encoder, installed, did
/// not start (an MP4 was expected), and why.
pub fn warn_encoder_fallback(written: &vservo_video::background::WrittenVideo) {
    if let Some(e) = &written.encoder_error {
        eprintln!(
            "vservo: warning: ffmpeg's encoder did not start ({e}); the video is {}",
            written.path.display()
        );
    }
}

/// `WIDTHxHEIGHT` in pixels, each side 16 to 8192.
pub fn parse_size(text: &str) -> Result<(usize, usize), String> {
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(|| format!("`{text}`: expected WIDTHxHEIGHT"))?;
    let parse = |s: &str| s.trim().parse::<usize>().map_err(|e| format!("`{s}`: {e}"));
    let (w, h) = (parse(w)?, parse(h)?);
    if !(16..=8192).contains(&w) || !(16..=8192).contains(&h) {
        return Err(format!("{w}x{h}: each side must be 16 to 8192 pixels"));
    }
    Ok((w, h))
}

/// `X,Y,W,H` in pixels, at least 3×3.
pub fn parse_box(text: &str) -> Result<(usize, usize, usize, usize), String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [x, y, w, h] = parts[..] else {
        return Err(format!("`{text}`: expected X,Y,W,H (four whole numbers of pixels)"));
    };
    let n = |s: &str| s.parse::<usize>().map_err(|e| format!("`{s}` in `{text}`: {e}"));
    let (x, y, w, h) = (n(x)?, n(y)?, n(w)?, n(h)?);
    if w < 3 || h < 3 {
        return Err(format!("`{text}`: the box must be at least 3x3 pixels"));
    }
    Ok((x, y, w, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_boxes_parse_or_say_why_not() {
        assert_eq!(parse_size("640x480"), Ok((640, 480)));
        assert!(parse_size("640").is_err() && parse_size("8x8").is_err());
        assert_eq!(parse_box("1,2,30,40"), Ok((1, 2, 30, 40)));
        assert!(
            parse_box("1,2,30").is_err() && parse_box("1,2,0,4").is_err() && parse_box("a,2,3,4").is_err()
        );
    }
}
