//! `vservo track`: follow a moving object in a user's video, with a still camera: detection by
//! differencing, then the robust parametric motion of the object integrated frame to frame,
//! the support grown to the whole object (the library's [`Tracker`]).

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use nalgebra::Vector2;
use vservo::camera::CameraIntrinsics;
use vservo::detection::SupportMask;
use vservo::image::GrayImage;
use vservo::motion::MotionModelKind;
use vservo::tracking::{FrameSource, TrackState, TrackUpdate, Tracker};
use vservo::video_tracking::video_tracker_config;
use vservo_video::background::VideoFileWriter;
use vservo_video::y4m::Mark;
use vservo_video::{VideoError, Y4mColour, Y4mWriter};

use crate::args::{
    calibrated_camera, open_input_timed, recording_summary, InputArgs, TrackerArgs, DEFAULT_FRAME_TIMEOUT,
};
use crate::bench::BenchCase;
use crate::error::{CliError, CliResult};
use crate::foxglove::FrameNumbers;
use crate::overlay::annotation_marks_into;
use crate::scenario::batch::progress_bar;

/// Arguments of `vservo track`.
#[derive(Debug, Args)]
#[command(after_help = "\
INPUT is a YUV4MPEG2 file (`-` for stdin), a directory or a pattern (`frames/img_*.png`) of \
numbered PNG / JPEG / PGM images, an MCAP file or ROS 2 bag directory (image topic: --topic), \
or any video the `ffmpeg` program reads. With --camera (or a recording's camera_info), x,y are \
the centre undistorted, in the pixels of the pinhole camera of the same K. Writes DIR/track.csv \
(frame,x,y,state,... : the object's centre in input pixels, empty while neither tracking nor \
confirming a detected track's motion), \
DIR/summary.json and the annotated video DIR/track.mp4 (through ffmpeg when installed) or \
DIR/track.y4m.")]
pub struct TrackArgs {
    /// The video.
    pub input: String,
    /// Output directory (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Do not write the annotated video.
    #[arg(long)]
    pub no_video: bool,
    /// Frames, window, camera.
    #[command(flatten)]
    pub source: InputArgs,
    /// The tracker.
    #[command(flatten)]
    pub tracker: TrackerArgs,
    /// Also write the run for Foxglove: an MCAP of the frames, the support and centre drawn
    /// over them, the per-frame numbers and the camera (channels in the README).
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
}

/// The camera of a `width × height` video with horizontal field of view `hfov` (degrees):
/// square pixels, principal point at the image centre.
pub fn camera_from_hfov(width: usize, height: usize, hfov: f64) -> CliResult<CameraIntrinsics> {
    if !(hfov.is_finite() && hfov > 1.0 && hfov < 179.0) {
        return Err(CliError::Input(format!("--hfov: {hfov} is not a field of view in (1, 179) degrees")));
    }
    let focal = (width as f64 / 2.0) / (hfov.to_radians() / 2.0).tan();
    let (w, h) = (u32::try_from(width), u32::try_from(height));
    let (Ok(w), Ok(h)) = (w, h) else { return Err(CliError::Input(format!("{width}x{height}: too large"))) };
    Ok(CameraIntrinsics::new(focal, focal, (width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0, w, h)?)
}

/// The columns of `track.csv` (`vservo follow` appends its head's).
pub const TRACK_CSV_HEADER: &str =
    "frame,x,y,state,support_area,support_share,mean_weight,c1,c2,a1,a2,a3,a4,q1,q2,reason";

/// One lost episode.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Episode {
    frame: usize,
    reason: String,
    detail: String,
}

impl Episode {
    /// The episode of an update, when it lost the track.
    pub fn of(frame: usize, u: &TrackUpdate) -> Option<Self> {
        match &u.state {
            TrackState::Lost(reason) => {
                Some(Episode { frame, reason: reason.name().into(), detail: reason.to_string() })
            }
            _ => None,
        }
    }
}

/// What `summary.json` says of a track (`vservo follow` adds its head's figures).
#[derive(Debug, Clone)]
pub struct TrackSummary<'a> {
    /// The input's name.
    pub input: &'a str,
    /// Frame size.
    pub size: (usize, usize),
    /// The input's frame rate.
    pub frame_rate: f64,
    /// Frames read.
    pub read: usize,
    /// Frames processed (from the start frame on).
    pub processed: usize,
    /// Frames tracked.
    pub tracked: usize,
    /// The lost episodes.
    pub episodes: &'a [Episode],
    /// The error that ended the input early, if any.
    pub input_error: Option<&'a str>,
    /// Wall-clock seconds of the processing, from the first read to the annotated video
    /// finished (its encoder's end included).
    pub elapsed: f64,
    /// The motion model's name.
    pub model: &'a str,
    /// Whether the support was grown.
    pub support_growth: bool,
}

impl TrackSummary<'_> {
    /// Processed frames a second.
    pub fn frames_per_second(&self) -> f64 {
        self.processed as f64 / self.elapsed.max(1e-9)
    }

    /// The JSON object.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "input": self.input,
            "width": self.size.0,
            "height": self.size.1,
            "frame_rate": self.frame_rate,
            "frames_read": self.read,
            "frames_processed": self.processed,
            "frames_tracked": self.tracked,
            "lost_episodes": self.episodes,
            "input_error": self.input_error,
            "frames_per_second": self.frames_per_second(),
            "model": self.model,
            "support_growth": self.support_growth,
        })
    }
}

/// Writes `summary.json` into `dir`.
pub fn write_summary(dir: &Path, summary: &serde_json::Value) -> CliResult<()> {
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(summary).map_err(|e| CliError::Run(e.to_string()))?;
    std::fs::write(&path, text + "\n").map_err(|e| CliError::io(&path, e))
}

/// Runs `vservo track`.
pub fn run(args: &TrackArgs) -> CliResult<()> {
    let input = &args.source;
    input.check()?;
    let (mut source, recording) = open_input_timed(
        &args.input,
        input.fps,
        input.topic.as_deref(),
        input.frame_timeout_or(DEFAULT_FRAME_TIMEOUT),
    )?;
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::io(&args.out, e))?;
    let fps = source.frame_rate().unwrap_or(25.0);
    let config = args.tracker.config(input, 0, 1.0 / fps);
    let csv_path = args.out.join("track.csv");
    let mut csv = BufWriter::new(std::fs::File::create(&csv_path).map_err(|e| CliError::io(&csv_path, e))?);
    writeln!(csv, "{TRACK_CSV_HEADER}").map_err(|e| CliError::io(&csv_path, e))?;
    let mut recorder = crate::foxglove::open(args.mcap.as_deref(), None)?;
    let bar = progress_bar(!input.quiet, 0, "track");
    let started = Instant::now();
    let mut tracker: Option<Tracker> = None;
    let mut video: Option<AnnotatedVideo> = None;
    let (mut read, mut tracked, mut processed) = (0usize, 0usize, 0usize);
    let mut episodes = Vec::new();
    let mut input_error = None;
    let mut size = None;
    let mut lens = None;
    // The camera the recording's frames were taken with (the lens too, when calibrated).
    let mut recorded_camera = None;
    loop {
        let frame = match source.next_frame() {
            Ok(Some(f)) => f,
            Ok(None) => break,
            // A truncated or corrupt frame ends the input: the frames before it are kept.
            Err(e) if read > 0 => {
                input_error = Some(e.to_string());
                break;
            }
            Err(e) => return Err(video_input_error(&args.input, e)),
        };
        read += 1;
        bar.inc(1);
        if frame.index < input.start {
            continue;
        }
        let (w, h) = frame.image.dimensions();
        let tracker = match &mut tracker {
            Some(t) => t,
            None => {
                size = Some((w, h));
                input.check_boxes((w, h))?;
                let camera = match calibrated_camera(w, h, input.camera.as_deref(), recording.as_ref())? {
                    Some((calibrated, description)) => {
                        lens = Some((calibrated, description));
                        *calibrated.intrinsics()
                    }
                    None => camera_from_hfov(w, h, input.hfov)?,
                };
                recorded_camera = Some(match &lens {
                    Some((calibrated, _)) => crate::foxglove::RecordedCamera::calibrated(calibrated),
                    None => crate::foxglove::RecordedCamera::pinhole(&camera),
                });
                if !args.no_video {
                    video = Some(AnnotatedVideo::create(&args.out, w, h, fps)?);
                }
                tracker.insert(Tracker::new(camera, config.clone())?)
            }
        };
        let mut update = tracker
            .update(&frame.image, frame.time, Vector2::zeros())
            .map_err(|e| CliError::Run(format!("{}: frame {}: {e}", args.input, frame.index)))?;
        // The annotated video marks the centre where it is in the (distorted) frame.
        if let Some(v) = &mut video {
            v.write(&frame.image, tracker.support(), &update)?;
        }
        if let Some((camera, _)) = &lens {
            // The centre of gravity in the lens's undistorted domain, over the support.
            camera
                .undistort_track_update_over(&mut update, tracker.support().map(|m| (m, 1.0)))
                .map_err(|e| CliError::Run(format!("{}: frame {}: centre: {e}", args.input, frame.index)))?;
        }
        // The recording: the numbers of track.csv, drawn over the (distorted) frame.
        if let (Some(r), Some(camera)) = (&mut recorder, &recorded_camera) {
            let support = tracker.support();
            crate::foxglove::track_frame(r, frame.index, &frame.image, &update, support, camera, |_| {})?;
        }
        processed += 1;
        if update.state == TrackState::Tracking {
            tracked += 1;
        }
        episodes.extend(Episode::of(frame.index, &update));
        write_row(&mut csv, frame.index, &update).map_err(|e| CliError::io(&csv_path, e))?;
    }
    bar.finish_and_clear();
    crate::foxglove::finish(recorder)?;
    csv.flush().map_err(|e| CliError::io(&csv_path, e))?;
    // The video's last frames and the encoder's end count in the command's time.
    let video_file = match video {
        Some(v) => Some(v.finish()?),
        None => None,
    };
    let elapsed = started.elapsed().as_secs_f64();
    if let Some(e) = &input_error {
        eprintln!("vservo: warning: {}: {e} (the {read} frames before it were processed)", args.input);
    }
    let summary = TrackSummary {
        input: &args.input,
        size: size.unwrap_or((0, 0)),
        frame_rate: fps,
        read,
        processed,
        tracked,
        episodes: &episodes,
        input_error: input_error.as_deref(),
        elapsed,
        model: args.tracker.model.name(),
        support_growth: !args.tracker.no_growth,
    };
    let mut json = summary.to_json();
    json["video"] = serde_json::json!(video_file);
    if let Some((_, description)) = &lens {
        json["camera"] = description.clone();
    }
    if let Some(stats) = &recording {
        json["recording"] = recording_summary(stats);
        let s = stats.lock().unwrap_or_else(|p| p.into_inner());
        if !input.quiet && (s.reordered() > 0 || !s.gaps().is_empty()) {
            eprintln!("vservo: warning: {}: {}", args.input, s.describe());
        }
    }
    write_summary(&args.out, &json)?;
    if !input.quiet {
        eprintln!(
            "vservo track: {read} frames read, {tracked} tracked, {} lost episode(s), {:.0} frames/s; wrote {}",
            episodes.len(),
            processed as f64 / elapsed.max(1e-9),
            args.out.display()
        );
    }
    Ok(())
}

/// A video that cannot be opened or read is the user's input error.
fn video_input_error(input: &str, e: VideoError) -> CliError {
    CliError::Input(format!("{input}: {e}"))
}

/// One row of `track.csv`.
fn write_row(out: &mut impl Write, frame: usize, u: &TrackUpdate) -> std::io::Result<()> {
    writeln!(out, "{}", track_row(frame, u))
}

/// The columns of [`TRACK_CSV_HEADER`] for one update, without the line end.
pub fn track_row(frame: usize, u: &TrackUpdate) -> String {
    track_row_as(frame, u, u.state.name())
}

/// [`track_row`] with `state` in the state column (`vservo follow`'s `at_limit`). The fields
/// are [`FrameNumbers::from_track`]'s, the ones `--mcap` writes, so the two cannot differ.
pub fn track_row_as(frame: usize, u: &TrackUpdate, state: &str) -> String {
    let n = FrameNumbers::from_track(frame as u64, u);
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    let params =
        n.motion.map_or(vec![String::new(); 8], |m| m.params().iter().map(|p| format!("{p}")).collect());
    format!(
        "{frame},{},{},{state},{},{},{},{},{}",
        opt(n.centre.map(|c| c.x)),
        opt(n.centre.map(|c| c.y)),
        n.support_area.unwrap_or(0),
        opt(n.support_share),
        opt(n.mean_weight),
        params.join(","),
        n.reason.unwrap_or_default()
    )
}

/// The annotated output: through ffmpeg as MP4 when it is installed, else Y4M, opened and
/// written on a thread of its own (the tracker goes on with the next frame meanwhile).
struct AnnotatedVideo {
    writer: VideoFileWriter,
    /// The marks of the frame, kept from frame to frame.
    marks: Vec<Mark>,
}

impl AnnotatedVideo {
    fn create(dir: &Path, width: usize, height: usize, fps: f64) -> CliResult<Self> {
        let writer = VideoFileWriter::create(&dir.join("track"), width, height, fps)
            .map_err(|e| CliError::Run(format!("{}: annotated video: {e}", dir.display())))?;
        Ok(Self { writer, marks: Vec::new() })
    }

    /// Writes the frame as [`annotate`](crate::overlay::annotate) draws it (without making the
    /// RGB image).
    fn write(&mut self, image: &GrayImage, support: Option<&SupportMask>, u: &TrackUpdate) -> CliResult<()> {
        let (w, h) = image.dimensions();
        annotation_marks_into(&mut self.marks, w, h, support, u);
        self.writer.write(image, &self.marks).map_err(|e| CliError::Run(format!("annotated video: {e}")))
    }

    /// Ends the video; its file name. A Y4M written because ffmpeg's encoder did not start
    /// is said on stderr.
    fn finish(self) -> CliResult<String> {
        let written = self.writer.finish().map_err(|e| CliError::Run(format!("annotated video: {e}")))?;
        crate::args::warn_encoder_fallback(&written);
        Ok(written.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default())
    }
}

/// `vservo bench` case `track/640x480`: the whole tracking of a generated 640×480 video held
/// in memory as Y4M bytes (decoding, detection, motion, support growth; no video written),
/// one frame a sample.
pub fn bench_cases() -> Vec<BenchCase> {
    use vservo_video::synthetic::SyntheticVideo;
    let frames = 120;
    let video =
        SyntheticVideo::preset("translate", 640, 480, frames, 1, None, None).expect("built-in preset");
    let mut bytes = Vec::new();
    {
        let mut writer =
            Y4mWriter::new(&mut bytes, 640, 480, 25.0, Y4mColour::Mono).expect("in-memory Y4M writer");
        video.write_y4m(&mut writer).expect("generated video");
        writer.finish().expect("in-memory Y4M writer");
    }
    let camera = camera_from_hfov(640, 480, 60.0).expect("60 degrees");
    let mut config = video_tracker_config(MotionModelKind::Affine, true, 0);
    config.nominal_frame_period = Some(0.04);
    let fresh = move || {
        let reader =
            vservo_video::Y4mReader::new(std::io::Cursor::new(bytes.clone())).expect("generated Y4M");
        (reader, Tracker::new(camera, config.clone()).expect("tracker"))
    };
    let (mut reader, mut tracker) = fresh();
    vec![BenchCase::new("track/640x480", move || {
        let frame = match reader.next_frame() {
            Ok(Some(f)) => f,
            _ => {
                (reader, tracker) = fresh();
                reader.next_frame().expect("generated Y4M").expect("a first frame")
            }
        };
        tracker.update(&frame.image, frame.time, Vector2::zeros()).expect("tracking update");
    })]
}
