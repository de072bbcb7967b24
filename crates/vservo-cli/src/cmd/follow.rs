//! `vservo follow`: the papers' loop on a pan-tilt camera. The library tracker runs on the
//! camera's live video and paper 001's velocity law turns the head, with the head's measured
//! motion (from its position replies) as the camera rotation ([`HeadFollower`]).

use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Args;
use vservo::follow::{HeadFollower, HeadFollowerConfig, ViewState};
use vservo::lens::LensDistortion;
use vservo::robot::PanTiltHead;
use vservo::tracking::{FrameSource, TrackState};
use vservo_ptz::PtzHead;
use vservo_video::{open_video, TimedSource, VideoError};

use crate::args::{calibrated_camera, InputArgs, TrackerArgs};
use crate::cmd::track::{
    camera_from_hfov, track_row_as, write_summary, Episode, TrackSummary, TRACK_CSV_HEADER,
};
use crate::error::{CliError, CliResult};
use crate::interrupt::{watch_ctrl_c, INTERRUPTED};

/// Arguments of `vservo follow`.
#[derive(Debug, Args)]
#[command(after_help = "\
INPUT is the head camera's video: a YUV4MPEG2 file or pipe (`-` for stdin), or any stream or \
device the `ffmpeg` program reads (rtsp://..., /dev/video0 with its -f options in a pipe). \
--head is the camera's control URL (see `vservo ptz --help`). Writes DIR/track.csv (the columns \
of `vservo track`, then time_s (the frame's arrival), the head's pan_deg,tilt_deg at the frame, the commanded rates \
pan_rate_deg,tilt_rate_deg, the rates of the speed steps sent sent_pan_rate_deg,sent_tilt_rate_deg, \
and head_ms, the position inquiry's round trip) and DIR/summary.json. Frames are time-stamped \
when they arrive (when the head's angles are read), not by the stream's nominal rate, and a \
backlog is skipped (the newest frame is taken; summary.json counts frames_skipped). The head is stopped at \
the end, on Ctrl-C and on every error; its watchdog stops it if the loop stalls. The state \
column says at_limit while the law pushes a joint into its limit (the object beyond the head's \
reach; summary.json counts frames_at_limit). With --camera (K and lens, replacing --hfov), x,y are the centre undistorted, in the pixels of the pinhole camera of the same K, and the law works in undistorted normalized coordinates.")]
pub struct FollowArgs {
    /// The camera's video.
    pub input: String,
    /// The camera's control URL (`visca-udp://HOST:PORT`, `pelco-d-tcp://...`).
    #[arg(long)]
    pub head: String,
    /// Output directory (created).
    #[arg(long, default_value = "follow-out")]
    pub out: PathBuf,
    /// Stop after this many seconds of video.
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Gain λ of the velocity law (1/s).
    #[arg(long, default_value_t = 2.0)]
    pub lambda: f64,
    /// The head's watchdog: stop it when no command has come for this many milliseconds.
    #[arg(long, default_value_t = 500)]
    pub watchdog_ms: u64,
    /// Seconds after the object's detection before the centre error counts (the summary's
    /// figures after settling).
    #[arg(long, default_value_t = 2.0)]
    pub settle: f64,
    /// Frames, window, camera.
    #[command(flatten)]
    pub source: InputArgs,
    /// The tracker.
    #[command(flatten)]
    pub tracker: TrackerArgs,
    /// Also write the run for Foxglove: an MCAP of the frames, the support and centre, the
    /// numbers with the head's pan, tilt and rates, and the camera (channels in the README).
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// Serve the same channels live to the Foxglove app over its WebSocket protocol, on
    /// HOST:PORT or PORT (host 127.0.0.1).
    #[arg(long, value_name = "HOST:PORT", value_parser = crate::foxglove::parse_address)]
    pub foxglove: Option<(String, u16)>,
}

/// `--frame-timeout` of `vservo follow` (seconds): a live camera that stalls must not leave
/// its head running on its last command for long.
pub const FOLLOW_FRAME_TIMEOUT: f64 = 5.0;

/// The extra columns of `track.csv`.
const HEAD_COLUMNS: &str =
    "time_s,pan_deg,tilt_deg,pan_rate_deg,tilt_rate_deg,sent_pan_rate_deg,sent_tilt_rate_deg,head_ms";

/// Statistics of a list of numbers.
fn stats(values: &mut [f64]) -> serde_json::Value {
    if values.is_empty() {
        return serde_json::Value::Null;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let median = if n % 2 == 1 { values[n / 2] } else { 0.5 * (values[n / 2 - 1] + values[n / 2]) };
    let mean = values.iter().sum::<f64>() / n as f64;
    serde_json::json!({ "count": n, "median": median, "mean": mean, "max": values[n - 1] })
}

/// Runs `vservo follow`.
pub fn run(args: &FollowArgs) -> CliResult<()> {
    args.source.check()?;
    if let Some(topic) = &args.source.topic {
        // A head follows live video; a recording's frames were not taken by this head.
        return Err(CliError::Input(format!(
            "--topic {topic}: `vservo follow` reads live video, not a recording's topic"
        )));
    }
    for (name, value, max) in [
        ("--frame-timeout", args.source.frame_timeout_or(FOLLOW_FRAME_TIMEOUT), 3600.0),
        ("--settle", args.settle, 3600.0),
        ("--lambda", args.lambda, 100.0),
    ] {
        if !(value.is_finite() && value > 0.0 && value <= max) {
            return Err(CliError::Input(format!("{name} {value}: expected a number in (0, {max}]")));
        }
    }
    if let Some(s) = args.seconds {
        if !(s.is_finite() && s > 0.0) {
            return Err(CliError::Input(format!("--seconds {s}: expected a positive number")));
        }
    }
    if !(10..=60_000).contains(&args.watchdog_ms) {
        return Err(CliError::Input(format!("--watchdog-ms {}: expected 10 to 60000", args.watchdog_ms)));
    }
    watch_ctrl_c();
    let kinematics = PanTiltHead::new(0.0, 0.0)?;
    let mut head = PtzHead::open(&args.head, kinematics, Duration::from_millis(args.watchdog_ms)).map_err(
        |e| match e {
            vservo_ptz::PtzError::SpeedTable { .. } | vservo_ptz::PtzError::Url { .. } => {
                CliError::Input(e.to_string())
            }
            other => CliError::Run(other.to_string()),
        },
    )?;
    let result = follow(args, &mut head);
    // Fail safe: whatever happened, the head stops (dropping it would too).
    let stopped = head.stop();
    match (result, stopped) {
        (Err(e), Ok(())) => Err(with_note(e, "the head was stopped".into())),
        (Err(e), Err(s)) => Err(with_note(e, format!("stopping the head failed: {s}"))),
        (Ok(_), Err(s)) => Err(CliError::Run(format!("{}: stopping the head failed: {s}", args.head))),
        (Ok(summary), Ok(())) => {
            let mut summary = summary;
            summary["head"]["stopped"] = serde_json::json!(true);
            write_summary(&args.out, &summary)?;
            Ok(())
        }
    }
}

/// The error with a note on the head, its kind (and exit code) kept.
fn with_note(e: CliError, note: String) -> CliError {
    match e {
        CliError::Input(m) => CliError::Input(format!("{m}; {note}")),
        other => CliError::Run(format!("{other}; {note}")),
    }
}

/// The loop; returns the summary (the head's stop is the caller's).
fn follow(args: &FollowArgs, head: &mut PtzHead) -> CliResult<serde_json::Value> {
    let options = &args.source;
    let input = args.input.clone();
    let fps_override = options.fps;
    let timeout = Duration::from_secs_f64(options.frame_timeout_or(FOLLOW_FRAME_TIMEOUT));
    let mut source = TimedSource::spawn(&args.input, timeout, move || open_video(&input, fps_override))
        .map_err(|e| match e {
            // A stalled live input is a run failure, not a bad argument.
            e @ VideoError::Stalled { .. } => CliError::Run(e.to_string()),
            e => CliError::Input(format!("{}: {e}", args.input)),
        })?;
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::io(&args.out, e))?;
    let fps = source.frame_rate().unwrap_or(25.0);
    let config = args.tracker.config(options, 0, 1.0 / fps);
    let csv_path = args.out.join("track.csv");
    let mut csv = BufWriter::new(std::fs::File::create(&csv_path).map_err(|e| CliError::io(&csv_path, e))?);
    writeln!(csv, "{TRACK_CSV_HEADER},{HEAD_COLUMNS}").map_err(|e| CliError::io(&csv_path, e))?;
    let mut recorder = crate::foxglove::open(args.mcap.as_deref(), args.foxglove.as_ref())?;
    if let (Some(r), false) = (&recorder, args.source.quiet) {
        if let (Some(port), Some((host, _))) = (r.live_port(), &args.foxglove) {
            eprintln!("vservo follow: Foxglove: open ws://{host}:{port} in the app");
        }
    }
    let started = Instant::now();
    let mut follower: Option<HeadFollower> = None;
    let (mut read, mut tracked, mut skipped, mut at_limit) = (0usize, 0usize, 0usize, 0usize);
    let mut episodes = Vec::new();
    let mut size = None;
    let mut lens_description = None;
    // The camera the recording's frames were taken with (the lens too, when calibrated).
    let mut recorded_camera = None;
    let mut first_time = None;
    let mut detected_at: Option<f64> = None;
    let (mut centre_errors, mut head_ms, mut loop_ms) = (Vec::new(), Vec::new(), Vec::new());
    let mut input_error = None;
    loop {
        if INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(CliError::Run("interrupted".into()));
        }
        // The newest frame: a backlog (frames queued while the loop was busy, or before it
        // started) is skipped, so the loop acts on what the camera sees now.
        let frame = match source.next_latest() {
            Ok(Some((f, n))) => {
                skipped += n;
                f
            }
            Ok(None) => break,
            // A truncated last frame ends a file; a stalled live input is an error.
            Err(e @ VideoError::Y4m { .. }) if read > 0 => {
                input_error = Some(e.to_string());
                break;
            }
            Err(e @ VideoError::Stalled { .. }) => return Err(CliError::Run(e.to_string())),
            Err(e) => return Err(CliError::Run(format!("{}: {e}", args.input))),
        };
        // Live frames are stamped when they arrive, when the head's angles are read: the
        // tracker's intervals and the head's measured rotation then share one clock, even
        // when the stream's nominal rate and the frames' real pace differ.
        if frame.index < options.start {
            skipped += 1;
            continue;
        }
        let time = started.elapsed().as_secs_f64();
        let t0 = *first_time.get_or_insert(time);
        if args.seconds.is_some_and(|s| time - t0 >= s) {
            break;
        }
        read += 1;
        let (w, h) = frame.image.dimensions();
        let follower = match &mut follower {
            Some(f) => f,
            None => {
                size = Some((w, h));
                options.check_boxes((w, h))?;
                // --camera's K and lens replace --hfov's pinhole camera.
                let (camera, distortion) = match calibrated_camera(w, h, options.camera.as_deref(), None)? {
                    Some((calibrated, description)) => {
                        lens_description = Some(description);
                        recorded_camera = Some(crate::foxglove::RecordedCamera::calibrated(&calibrated));
                        (*calibrated.intrinsics(), *calibrated.distortion())
                    }
                    None => {
                        let camera = camera_from_hfov(w, h, options.hfov)?;
                        recorded_camera = Some(crate::foxglove::RecordedCamera::pinhole(&camera));
                        (camera, LensDistortion::None)
                    }
                };
                let config = HeadFollowerConfig {
                    camera,
                    tracker: config.clone(),
                    lambda: args.lambda,
                    period: 1.0 / fps,
                };
                follower.insert(HeadFollower::with_lens(config, distortion)?)
            }
        };
        // The head's angles at the frame: read now, as the frame has just come.
        let asked = Instant::now();
        head.refresh().map_err(|e| CliError::Run(e.to_string()))?;
        let round_trip = asked.elapsed().as_secs_f64() * 1e3;
        head_ms.push(round_trip);
        let update = follower
            .update(head, &frame.image, time)
            .map_err(|e| CliError::Run(format!("{}: frame {}: {e}", args.input, frame.index)))?;
        loop_ms.push(asked.elapsed().as_secs_f64() * 1e3);
        let track = &update.track;
        if update.view_state == ViewState::AtLimit {
            at_limit += 1;
        }
        if track.state == TrackState::Tracking {
            tracked += 1;
            let at = *detected_at.get_or_insert(time);
            if let (Some(c), true) = (track.centre, time - at >= args.settle) {
                let (u0, v0) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
                centre_errors.push((c.u - u0).hypot(c.v - v0));
            }
        }
        episodes.extend(Episode::of(frame.index, track));
        let q = update.joint_positions;
        // q1 = −pan, q2 = tilt.
        let deg = f64::to_degrees;
        writeln!(
            csv,
            "{},{:.4},{},{},{},{},{},{},{round_trip:.3}",
            track_row_as(frame.index, track, update.view_state.column(&track.state)),
            time - t0,
            deg(-q.x),
            deg(q.y),
            deg(-update.joint_rates.x),
            deg(update.joint_rates.y),
            deg(-update.applied.x),
            deg(update.applied.y),
        )
        .map_err(|e| CliError::io(&csv_path, e))?;
        if let (Some(r), Some(camera)) = (&mut recorder, &recorded_camera) {
            let tracker = follower.tracker();
            crate::foxglove::track_frame(
                r,
                frame.index,
                &frame.image,
                track,
                tracker.support(),
                camera,
                |n| {
                    n.pan_deg = Some(deg(-q.x));
                    n.tilt_deg = Some(deg(q.y));
                    n.pan_rate_deg = Some(deg(-update.joint_rates.x));
                    n.tilt_rate_deg = Some(deg(update.joint_rates.y));
                    n.extra.insert("sent_pan_rate_deg".into(), deg(-update.applied.x));
                    n.extra.insert("sent_tilt_rate_deg".into(), deg(update.applied.y));
                    n.extra.insert("head_ms".into(), round_trip);
                },
            )?;
        }
        if !options.quiet && read % 25 == 0 {
            eprint!("\rvservo follow: frame {read}, {} ", track.state.name());
        }
    }
    csv.flush().map_err(|e| CliError::io(&csv_path, e))?;
    crate::foxglove::finish(recorder)?;
    let elapsed = started.elapsed().as_secs_f64();
    let (w, h) = size.unwrap_or((0, 0));
    let summary = TrackSummary {
        input: &args.input,
        size: (w, h),
        frame_rate: fps,
        read: read + skipped,
        processed: read,
        tracked,
        episodes: &episodes,
        input_error: input_error.as_deref(),
        elapsed,
        model: args.tracker.model.name(),
        support_growth: !args.tracker.no_growth,
    };
    let mut json = summary.to_json();
    let max_error = centre_errors.iter().copied().fold(0.0, f64::max);
    let q = head.refresh().map_err(|e| CliError::Run(e.to_string()))?;
    let link = head.link_stats();
    json["frames_skipped"] = serde_json::json!(skipped);
    if let Some(description) = lens_description {
        json["camera"] = description;
    }
    // Frames tracked with a joint pushed into its limit: the object beyond the head's reach.
    json["frames_at_limit"] = serde_json::json!(at_limit);
    json["centre_error_px"] = stats(&mut centre_errors);
    json["centre_error_max_share_of_width"] =
        serde_json::json!(if w > 0 { max_error / w as f64 } else { 0.0 });
    // From a frame's arrival to the head's command sent and its position read back.
    json["frame_to_command_ms"] = stats(&mut loop_ms);
    json["settle_s"] = serde_json::json!(args.settle);
    json["detected_at_s"] = serde_json::json!(detected_at.map(|t| t - first_time.unwrap_or(0.0)));
    json["head"] = serde_json::json!({
        "url": head.device_name(),
        "final_pan_deg": (-q.x).to_degrees(),
        "final_tilt_deg": q.y.to_degrees(),
        "position_round_trip_ms": stats(&mut head_ms),
        "watchdog_stops": head.watchdog_stops(),
        "messages_sent": link.sent,
        "retries": link.retries,
        "error_replies": link.error_replies,
        "stopped": false,
    });
    if !options.quiet {
        eprintln!(
            "\rvservo follow: {read} frames, {tracked} tracked, {} lost episode(s), {:.0} frames/s; wrote {}",
            episodes.len(),
            summary.frames_per_second(),
            args.out.display()
        );
    }
    Ok(json)
}
