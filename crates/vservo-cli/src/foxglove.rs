//! `--mcap FILE` and `--foxglove HOST:PORT`: the commands' runs recorded for Foxglove through
//! the `vservo-foxglove` crate (the channels are listed there and in the README).

use std::path::Path;

use vservo::detection::SupportMask;
use vservo::image::GrayImage;
use vservo::lens::CalibratedCamera;
use vservo::tracking::TrackUpdate;
pub use vservo_foxglove::{Annotations, Calibration, FrameNumbers, Point, Recorder};
use vservo_foxglove::{FoxgloveError, ImageFormat, RecorderOptions, Sinks};

use crate::error::{CliError, CliResult};

/// The frames' format in the commands' recordings: PNG, lossless and the cheapest of the
/// compressed formats per byte written (see the report of issue 23 for the costs).
pub const IMAGE_FORMAT: ImageFormat = ImageFormat::Png;

/// A recording error: a bad file or address is the user's input, anything else a run failure.
pub fn error(e: FoxgloveError) -> CliError {
    match e {
        FoxgloveError::Server { .. } => CliError::Input(e.to_string()),
        other => CliError::Run(other.to_string()),
    }
}

/// The recorder of `--mcap FILE` and `--foxglove HOST:PORT` (either, both or none).
pub fn open(mcap: Option<&Path>, live: Option<&(String, u16)>) -> CliResult<Option<Recorder>> {
    if mcap.is_none() && live.is_none() {
        return Ok(None);
    }
    if let Some(dir) = mcap.and_then(Path::parent).filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| CliError::io(dir, e))?;
    }
    let sinks = Sinks { mcap: mcap.map(Path::to_path_buf), live: live.cloned() };
    let recorder = Recorder::new(&sinks, RecorderOptions { image: IMAGE_FORMAT, time_origin_ns: 0 })
        .map_err(|e| match (&e, mcap) {
            (FoxgloveError::File { .. }, Some(p)) => CliError::Input(format!("--mcap {}: {e}", p.display())),
            _ => error(e),
        })?;
    Ok(Some(recorder))
}

/// `HOST:PORT` or `PORT` (host 127.0.0.1) of `--foxglove`.
pub fn parse_address(text: &str) -> Result<(String, u16), String> {
    let (host, port) = match text.rsplit_once(':') {
        Some((h, p)) => (if h.is_empty() { "127.0.0.1" } else { h }, p),
        None => ("127.0.0.1", text),
    };
    let port: u16 =
        port.parse().map_err(|_| format!("`{text}`: expected HOST:PORT or PORT (a port 0 to 65535)"))?;
    Ok((host.trim_start_matches('[').trim_end_matches(']').to_string(), port))
}

/// The camera that took a recording's frames: its calibration as Foxglove reads it, and its
/// lens when calibrated (to draw over the distorted frames).
#[derive(Debug, Clone)]
pub struct RecordedCamera {
    /// `foxglove.CameraCalibration`'s fields.
    pub calibration: Calibration,
    /// The lens, when it distorts.
    pub lens: Option<CalibratedCamera>,
}

impl RecordedCamera {
    /// A pinhole camera (from `--hfov`).
    pub fn pinhole(camera: &vservo::camera::CameraIntrinsics) -> Self {
        RecordedCamera { calibration: Calibration::from_intrinsics(camera), lens: None }
    }

    /// A calibrated camera (`--camera`, a recording's CameraInfo).
    pub fn calibrated(camera: &CalibratedCamera) -> Self {
        RecordedCamera { calibration: Calibration::from_lens(camera), lens: Some(*camera) }
    }
}

/// Records one tracked frame: the image, the support's outline and centre, the tracker's
/// numbers with `extra` (pan, tilt, rates, ...) filled in by `more`, and the camera that took
/// the image (its lens too, when calibrated: [`Calibration::from_lens`]). With a lens, the
/// update's centre is the undistorted one (as in track.csv, and so in the numbers), and the
/// drawn centre is put back through the lens, onto the distorted frame it is drawn over.
pub fn track_frame(
    recorder: &mut Recorder,
    frame: usize,
    image: &GrayImage,
    update: &TrackUpdate,
    support: Option<&SupportMask>,
    camera: &RecordedCamera,
    more: impl FnOnce(&mut FrameNumbers),
) -> CliResult<()> {
    let mut numbers = FrameNumbers::from_track(frame as u64, update);
    more(&mut numbers);
    let mut annotations = Annotations::from_track(update, support);
    if let (Some(lens), Some(centre)) = (&camera.lens, update.centre_normalized) {
        annotations.centre = lens.to_pixel(centre).ok().map(|p| (p.u, p.v));
    }
    recorder.frame(update.time, image, &numbers, &annotations, &camera.calibration).map_err(error)
}

/// Closes a recorder, if any.
pub fn finish(recorder: Option<Recorder>) -> CliResult<()> {
    match recorder {
        Some(r) => r.finish().map(|_| ()).map_err(error),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::parse_address;

    #[test]
    fn addresses() {
        assert_eq!(parse_address("8765"), Ok(("127.0.0.1".into(), 8765)));
        assert_eq!(parse_address(":8765"), Ok(("127.0.0.1".into(), 8765)));
        assert_eq!(parse_address("0.0.0.0:9000"), Ok(("0.0.0.0".into(), 9000)));
        assert_eq!(parse_address("[::1]:9000"), Ok(("::1".into(), 9000)));
        assert!(parse_address("host:99999").is_err());
        assert!(parse_address("host").is_err());
    }
}
