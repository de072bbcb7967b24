//! Command-line values shared by several commands: image sizes, pixel boxes, and the input
//! video opened with a bounded wait for each frame.

use std::time::Duration;

use vservo_video::{open_video, TimedSource, VideoError};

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
