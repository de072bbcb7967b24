//! Command-line values shared by several commands: image sizes, pixel boxes, and the input
//! video opened with a bounded wait for each frame.

use std::time::Duration;

use vservo_video::{open_recording, open_video, RecordingOptions, SharedStats, TimedSource, VideoError};

use crate::error::{CliError, CliResult};

/// Opens `input` (as [`open_video`] does, with `fps` for image sequences) on a reader thread
/// that waits at most `frame_timeout` seconds (in (0, 3600]) for the stream's header and then
/// for each frame: a pipe or stream that stops sending ends the command instead of holding
/// it. Frames are not skipped.
pub fn open_video_timed(input: &str, fps: Option<f64>, frame_timeout: f64) -> CliResult<TimedSource> {
    if !(frame_timeout.is_finite() && frame_timeout > 0.0 && frame_timeout <= 3600.0) {
        return Err(CliError::Input(format!(
            "--frame-timeout {frame_timeout}: expected a number in (0, 3600]"
        )));
    }
    let name = input.to_string();
    TimedSource::spawn(input, Duration::from_secs_f64(frame_timeout), move || open_video(&name, fps))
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
