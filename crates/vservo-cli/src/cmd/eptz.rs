//! `vservo eptz`: a virtual pan-tilt camera steered onto a moving object in a real video
//! (the camera that took it is still): the view as a video, its pan, tilt and homography
//! per frame as CSV, and a summary.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use vservo::image::GrayImage;
use vservo::tracking::{FrameSource, InitialRegion, TrackState, TrackerConfig};
use vservo::video_tracking::video_tracker_config;
use vservo::virtual_camera::{ElectronicPanTilt, ElectronicPanTiltConfig, ViewState, VirtualPanTiltConfig};
use vservo_video::background::VideoFileWriter;
use vservo_video::{Y4mColour, Y4mWriter};

use crate::args::{
    calibrated_camera, open_input_timed, parse_size, InputArgs, TrackerArgs, DEFAULT_FRAME_TIMEOUT,
};
use crate::bench::BenchCase;
use crate::error::{CliError, CliResult};

/// Arguments of `vservo eptz`.
#[derive(Debug, Args)]
#[command(after_help = "\
Writes DIR/eptz.mp4 (through ffmpeg when it is installed) or DIR/eptz.y4m (the view, with \
the support's outline in green, the tracked centre as a red cross, the view's centre as a \
blue square and the state at the top left), DIR/eptz.csv \
(frame, pan and tilt in degrees, the object's centre in the view, the state, and \
H row-major: input pixels to view pixels) and DIR/summary.json. Pan turns the view right, \
tilt up; both are limited to keep the view inside the input. The state is the tracker's \
(detecting, confirming, tracking, lost), or at_limit while the view waits at a limit with the object's \
centre beyond it (out of the view's reach). With --camera (or a recording's camera_info), \
the view is resampled through the lens (a fisheye input becomes a dewarped pan-tilt view, \
whose reach grows with the lens's field of view), the law works in undistorted coordinates, \
H maps the input's undistorted pixels (K undistort(K^-1 p)) to the view, and the video does \
not draw the support's outline.")]
pub struct EptzArgs {
    /// The video: a .y4m file, `-` (Y4M on stdin), a directory or glob of images, or any
    /// file ffmpeg reads.
    pub input: String,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// The view's size, WIDTHxHEIGHT pixels.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub view: (usize, usize),
    /// The view's horizontal field of view (degrees).
    #[arg(long, default_value_t = 30.0)]
    pub view_hfov: f64,
    /// Write no video (CSV and summary only).
    #[arg(long)]
    pub no_video: bool,
    /// Gain λ of the velocity law (1/s).
    #[arg(long, default_value_t = 2.0)]
    pub lambda: f64,
    /// The pyramid level the tracker works on: 0 the input, 1 half its size (a quarter of
    /// the tracking cost), ...
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(0..=8))]
    pub track_level: u8,
    /// Frames, window, camera.
    #[command(flatten)]
    pub source: InputArgs,
    /// The tracker.
    #[command(flatten)]
    pub tracker: TrackerArgs,
    /// Also write the run for Foxglove: an MCAP of the view, the object's support and centre
    /// in it, the numbers with the view's pan and tilt, and the view's camera (channels in
    /// the README).
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
}

/// Where the view video goes: `eptz.mp4` through ffmpeg when it is installed, else
/// `eptz.y4m`, opened and written on a thread of its own (the loop goes on with the next frame
/// meanwhile).
fn create_view_writer(dir: &Path, (w, h): (usize, usize), fps: f64) -> CliResult<VideoFileWriter> {
    let stem = dir.join("eptz");
    VideoFileWriter::create(&stem, w, h, fps).map_err(|e| CliError::input(&stem, e))
}

/// The CSV header of `eptz.csv`.
pub const CSV_HEADER: &str = "frame,pan_deg,tilt_deg,view_x,view_y,state,h11,h12,h13,h21,h22,h23,h31,h32,h33";

/// What `summary.json` holds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EptzSummary {
    /// Frames read.
    pub frames: usize,
    /// Frames in the tracking state with the object within the view's reach (`tracking` in
    /// the CSV).
    pub tracked: usize,
    /// Frames in the tracking state with the view clamped at its limit and the object beyond
    /// it (`at_limit` in the CSV).
    pub at_limit: usize,
    /// Times the track was lost.
    pub lost_episodes: usize,
    /// Frames processed per second (decoding, tracking, resampling, writing).
    pub fps: f64,
    /// Time after the first tracked frame before the offsets count (s): `3 / λ`, 95 % of
    /// the law's exponential decay.
    pub settle_s: f64,
    /// Median of |object − view centre| over the tracked frames after settling, as a share
    /// of the view's width (`null` if there are none).
    pub median_offset_share: Option<f64>,
    /// Largest |pan| and |tilt| reached (degrees).
    pub max_abs_pan_deg: f64,
    /// Largest |tilt| reached (degrees).
    pub max_abs_tilt_deg: f64,
    /// The video written, if any.
    pub video: Option<String>,
    /// The calibration used (--camera or the recording's CameraInfo), if any: where it came
    /// from, the lens model, K.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera: Option<serde_json::Value>,
}

fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 { values[n / 2] } else { 0.5 * (values[n / 2 - 1] + values[n / 2]) })
}

fn check_angle(flag: &str, value: f64) -> CliResult<()> {
    if value.is_finite() && value > 0.0 && value < 179.0 {
        Ok(())
    } else {
        Err(CliError::Input(format!("{flag}: {value} is not a field of view between 0 and 179 degrees")))
    }
}

/// Records the view of one frame: the support (tracked on a pyramid level of the input) and
/// the centre carried into the view by its homography, the view's pan and tilt and rates.
fn record_view(
    recorder: &mut crate::foxglove::Recorder,
    index: usize,
    eptz: &ElectronicPanTilt,
    update: &vservo::virtual_camera::ElectronicPanTiltUpdate,
    input_width: usize,
) -> CliResult<()> {
    use crate::foxglove::{Annotations, Calibration, FrameNumbers};
    let tracker = eptz.tracker();
    // Level pixels to input pixels (centres at integers): x_in = (x + ½) s - ½.
    let s = input_width as f64 / tracker.camera().width() as f64;
    let level = Annotations::from_track(&update.track, tracker.support());
    let h = &update.homography;
    let to_view = [0, 1, 2].map(|r| [0, 1, 2].map(|c| h[(r, c)]));
    let outline: Vec<(f64, f64)> =
        level.outline.iter().map(|&(x, y)| ((x + 0.5) * s - 0.5, (y + 0.5) * s - 0.5)).collect();
    let mut drawn = match eptz.view().input_lens() {
        // Through a lens, each outline point by the lens and the view (not a homography).
        Some(_) => {
            let outline = outline
                .iter()
                .filter_map(|&(x, y)| eptz.view().input_to_view(vservo::camera::PixelPoint::new(x, y)))
                .map(|p| (p.u, p.v))
                .collect();
            Annotations { outline, ..level }
        }
        None => Annotations { outline, ..level }.mapped(&to_view),
    };
    drawn.centre = update.view_centre.map(|c| (c.u, c.v));
    let mut numbers = FrameNumbers::from_track(index as u64, &update.track);
    numbers.pan_deg = Some(update.pan.to_degrees());
    numbers.tilt_deg = Some(update.tilt.to_degrees());
    // ω = (ωx, ωy): tilt follows ωx, pan ωy / cos tilt.
    numbers.pan_rate_deg = Some((update.rotation.y / update.tilt.cos()).to_degrees());
    numbers.tilt_rate_deg = Some(update.rotation.x.to_degrees());
    if let Some(c) = update.view_centre {
        numbers.extra.insert("view_x".into(), c.u);
        numbers.extra.insert("view_y".into(), c.v);
    }
    let calibration = Calibration::from_intrinsics(eptz.view().view_camera());
    recorder
        .frame(update.track.time, eptz.view_image(), &numbers, &drawn, &calibration)
        .map_err(crate::foxglove::error)
}

/// The loop's options from the arguments and the input's size: the videos' tracker
/// ([`TrackerArgs::config`]) on level `--track-level` of the input.
fn loop_config(
    args: &EptzArgs,
    input_size: (usize, usize),
    period: f64,
) -> CliResult<ElectronicPanTiltConfig> {
    args.source.check_boxes(input_size)?;
    let level = usize::from(args.track_level);
    Ok(ElectronicPanTiltConfig {
        camera: VirtualPanTiltConfig {
            input_size,
            input_hfov_deg: args.source.hfov,
            view_size: args.view,
            view_hfov_deg: args.view_hfov,
            outside_gray: 128,
        },
        tracker: args.tracker.config(&args.source, level, period),
        lambda: args.lambda,
        tracking_level: level,
    })
}

/// A frame counter on stderr when it is a terminal (hidden otherwise): a video's length is
/// not known before its end.
fn progress_spinner(quiet: bool) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stderr());
    if quiet || !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{prefix:>12} {spinner} frame {pos} {elapsed} ({per_sec})")
    {
        bar.set_style(style);
    }
    bar.set_prefix("eptz");
    bar
}

/// Runs `vservo eptz`.
pub fn run(args: &EptzArgs) -> CliResult<()> {
    let input = &args.source;
    input.check()?;
    check_angle("--hfov", input.hfov)?;
    check_angle("--view-hfov", args.view_hfov)?;
    if !(args.lambda.is_finite() && args.lambda > 0.0) {
        return Err(CliError::Input(format!("--lambda: {} is not a positive gain (1/s)", args.lambda)));
    }
    let started = Instant::now();
    let (mut source, recording) = open_input_timed(
        &args.input,
        input.fps,
        input.topic.as_deref(),
        input.frame_timeout_or(DEFAULT_FRAME_TIMEOUT),
    )?;
    // The frames before --start are read and skipped.
    let first = loop {
        let frame = source
            .next_frame()
            .map_err(|e| CliError::input(&args.input, e))?
            .ok_or_else(|| CliError::input(&args.input, format!("the video has no frame {}", input.start)))?;
        if frame.index >= input.start {
            break frame;
        }
    };
    let fps = input.fps.or(source.frame_rate()).unwrap_or(vservo_video::DEFAULT_SEQUENCE_FPS);
    let config = loop_config(args, first.image.dimensions(), 1.0 / fps)?;
    // --camera (or the recording's CameraInfo) replaces --hfov: the view is resampled
    // through the calibration's lens and the law works in undistorted coordinates.
    let (iw, ih) = first.image.dimensions();
    let calibrated = calibrated_camera(iw, ih, input.camera.as_deref(), recording.as_ref())?;
    let mut eptz = match &calibrated {
        Some((camera, _)) => ElectronicPanTilt::with_input_camera(config, *camera),
        None => ElectronicPanTilt::new(config),
    }
    .map_err(|e| CliError::Input(format!("{}: {e}", args.input)))?;
    let lens = eptz.view().input_lens().is_some();
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::io(&args.out, e))?;
    let mut writer = if args.no_video { None } else { Some(create_view_writer(&args.out, args.view, fps)?) };
    let csv_path = args.out.join("eptz.csv");
    let mut csv = BufWriter::new(std::fs::File::create(&csv_path).map_err(|e| CliError::io(&csv_path, e))?);
    writeln!(csv, "{CSV_HEADER}").map_err(|e| CliError::io(&csv_path, e))?;
    let mut recorder = crate::foxglove::open(args.mcap.as_deref(), None)?;
    let bar = progress_spinner(input.quiet);
    let (view_w, view_h) = args.view;
    let view_centre = ((view_w as f64 - 1.0) / 2.0, (view_h as f64 - 1.0) / 2.0);
    let settle_s = 3.0 / args.lambda;
    let (mut frames, mut tracked, mut at_limit, mut lost_episodes) = (0usize, 0usize, 0usize, 0usize);
    let (mut first_tracked, mut offsets) = (None::<f64>, Vec::new());
    let (mut max_pan, mut max_tilt) = (0.0f64, 0.0f64);
    let mut overlay = crate::overlay::ViewOverlay::default();
    let mut next = Some(first);
    while let Some(frame) = next {
        let update = eptz
            .update(&frame.image, frame.time)
            .map_err(|e| CliError::input(&args.input, format!("frame {}: {e}", frame.index)))?;
        frames += 1;
        match (&update.track.state, update.view_state) {
            // Beyond the view's reach: the offset says where the limit is, not how well the
            // view follows.
            (TrackState::Tracking, ViewState::AtLimit) => at_limit += 1,
            (TrackState::Tracking, _) => {
                tracked += 1;
                let t0 = *first_tracked.get_or_insert(frame.time);
                if let Some(c) = update.view_centre {
                    if frame.time >= t0 + settle_s {
                        offsets.push((c.u - view_centre.0).hypot(c.v - view_centre.1) / view_w as f64);
                    }
                }
            }
            (TrackState::Lost(_), _) => lost_episodes += 1,
            (TrackState::Detecting | TrackState::Confirming, _) => {}
        }
        max_pan = max_pan.max(update.pan.to_degrees().abs());
        max_tilt = max_tilt.max(update.tilt.to_degrees().abs());
        let (vx, vy) = match update.view_centre {
            Some(c) => (format!("{:.3}", c.u), format!("{:.3}", c.v)),
            None => (String::new(), String::new()),
        };
        let h = &update.homography;
        let mut line = format!(
            "{},{:.6},{:.6},{vx},{vy},{}",
            frame.index,
            update.pan.to_degrees(),
            update.tilt.to_degrees(),
            update.view_state.column(&update.track.state)
        );
        for r in 0..3 {
            for c in 0..3 {
                line.push_str(&format!(",{:.9e}", h[(r, c)]));
            }
        }
        writeln!(csv, "{line}").map_err(|e| CliError::io(&csv_path, e))?;
        if let Some(r) = &mut recorder {
            record_view(r, frame.index, &eptz, &update, frame.image.width())?;
        }
        if let Some(w) = &mut writer {
            // What the view follows: the support and centre through this frame's H, the
            // view's centre, and the state the CSV names.
            // (Through a lens the support's outline is not H's image of it: not drawn.)
            let support =
                eptz.tracker().support().filter(|_| !lens).map(|m| (m, usize::from(args.track_level)));
            let centre = update.track.centre.map(|c| (c.u, c.v));
            let state = update.view_state.column(&update.track.state);
            let marks = overlay.marks(args.view, h, support, centre, state);
            w.write(eptz.view_image(), &marks)
                .map_err(|e| CliError::Run(format!("writing the view: {e}")))?;
        }
        bar.inc(1);
        next = source.next_frame().map_err(|e| CliError::input(&args.input, e))?;
    }
    bar.finish_and_clear();
    crate::foxglove::finish(recorder)?;
    let video_path = match writer {
        Some(w) => {
            let written = w.finish().map_err(|e| CliError::Run(format!("writing the view: {e}")))?;
            crate::args::warn_encoder_fallback(&written);
            Some(written.path)
        }
        None => None,
    };
    csv.flush().map_err(|e| CliError::io(&csv_path, e))?;
    let elapsed = started.elapsed().as_secs_f64();
    let summary = EptzSummary {
        frames,
        tracked,
        at_limit,
        lost_episodes,
        fps: frames as f64 / elapsed.max(1e-9),
        settle_s,
        median_offset_share: median(&mut offsets),
        max_abs_pan_deg: max_pan,
        max_abs_tilt_deg: max_tilt,
        video: video_path.as_ref().map(|p| p.display().to_string()),
        camera: calibrated.map(|(_, description)| description),
    };
    let summary_path = args.out.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).map_err(|e| CliError::Run(e.to_string()))?;
    std::fs::write(&summary_path, text + "\n").map_err(|e| CliError::io(&summary_path, e))?;
    if !input.quiet {
        eprintln!(
            "eptz: {frames} frames ({tracked} tracked, {at_limit} at the view's limit, {lost_episodes} lost) at {:.1} frames/s",
            summary.fps
        );
    }
    crate::outln!("{}", csv_path.display())?;
    crate::outln!("{}", summary_path.display())?;
    Ok(())
}

/// The object's first-frame bounding box from the truth's corners, 10 px inside.
fn first_region(corners: [(f64, f64); 4]) -> InitialRegion {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for (x, y) in corners {
        (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
    }
    let (u, v) = ((x0 + 10.0).ceil() as usize, (y0 + 10.0).ceil() as usize);
    let (u1, v1) = ((x1 - 10.0).floor() as usize, (y1 - 10.0).floor() as usize);
    InitialRegion::Rectangle { u, v, width: u1.saturating_sub(u).max(1), height: v1.saturating_sub(v).max(1) }
}

/// `vservo bench` cases: the whole loop (the command's tracker on pyramid level 1, resampling) on a
/// generated 1080p sequence held in memory, the object's first region given, one frame a sample (a fresh loop each time the sequence starts
/// again); the resampling alone; and the Y4M decoding of one 1080p frame from memory.
pub fn bench_cases() -> Vec<BenchCase> {
    let video = vservo_video::synthetic::SyntheticVideo::preset("translate", 1920, 1080, 24, 1, None, None)
        .expect("the translate preset is valid");
    let (frames, truth) = video.render().expect("the benchmark video renders");
    let fps = video.fps;
    let config = ElectronicPanTiltConfig {
        camera: VirtualPanTiltConfig { input_size: (1920, 1080), ..VirtualPanTiltConfig::default() },
        // The command's tracker, on level 1.
        tracker: TrackerConfig {
            nominal_frame_period: Some(1.0 / fps),
            initial_region: Some(first_region(truth[0].corners)),
            ..video_tracker_config(vservo::motion::MotionModelKind::Affine, true, 1)
        },
        lambda: 2.0,
        tracking_level: 1,
    };
    let mut y4m = Vec::new();
    {
        let mut w = Y4mWriter::new(&mut y4m, 1920, 1080, fps, Y4mColour::Mono).expect("valid header");
        for f in &frames[..4] {
            w.write_gray(f).expect("writes to memory");
        }
        w.finish().expect("writes to memory");
    }
    let mut cases = Vec::new();
    {
        let frames = frames.clone();
        let config = config.clone();
        let mut k = 0usize;
        let mut eptz: Option<ElectronicPanTilt> = None;
        cases.push(BenchCase::new("eptz/1920x1080-to-640x480", move || {
            let i = k % frames.len();
            if i == 0 {
                eptz = Some(ElectronicPanTilt::new(config.clone()).expect("valid loop"));
            }
            if let Some(e) = &mut eptz {
                e.update(&frames[i], i as f64 / fps).expect("a valid frame");
            }
            k += 1;
        }));
    }
    {
        let mut view = vservo::virtual_camera::VirtualPanTilt::new(config.camera).expect("valid view");
        view.set_orientation(0.1, -0.05).expect("valid angles");
        let input = frames[0].clone();
        let mut out = GrayImage::new(640, 480);
        cases.push(BenchCase::new("eptz/resample-1920x1080-to-640x480", move || {
            view.resample(&input, &mut out).expect("sizes match");
        }));
    }
    {
        let mut reader: Option<vservo_video::Y4mReader<std::io::Cursor<Vec<u8>>>> = None;
        cases.push(BenchCase::new("eptz/decode-y4m-1920x1080", move || loop {
            let r = reader.get_or_insert_with(|| {
                vservo_video::Y4mReader::new(std::io::Cursor::new(y4m.clone())).expect("a valid stream")
            });
            match r.next_frame().expect("a valid frame") {
                Some(_) => break,
                None => reader = None,
            }
        }));
    }
    cases
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_even_and_odd_counts() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(&mut []), None);
    }
}
