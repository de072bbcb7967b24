//! `vservo score TRUTH.csv TRACK.csv`: a tracker's output scored against a generated video's
//! truth, with the definitions of [`vservo_video::score`]. A command of its own rather than an
//! option of `vservo track`, so that any tracker's CSV (OpenCV's in `scripts/peers`, `eptz`'s,
//! another program's) is scored by the same code as ours.

use std::path::PathBuf;

use clap::Args;
use vservo::virtual_camera::VirtualPanTiltConfig;
use vservo_video::score::{
    read_track_csv, read_truth_csv, read_view_csv, score, score_view, Score, TrackSample, ViewSample,
    ViewScore,
};

use crate::args::parse_size;
use crate::error::{CliError, CliResult};

/// Arguments of `vservo score`.
#[derive(Debug, Args)]
#[command(after_help = "\
TRUTH is the truth.csv of `vservo synth-video`; TRACK a CSV with the columns frame,x,y,state (x,y \
empty without a centre; state `tracking` = the tracker claims the object; other columns ignored), \
such as the track.csv of `vservo track`. A frame missing from TRACK counts as not tracking. \
Prints a JSON object: frames, in_sight_frames, tracking_frames, on_target (tracking, target in \
sight, centre inside its true outline), on_target_share (over in-sight frames), false_tracking \
(tracking and not on target) = false_off_outline + false_out_of_sight, reacquisitions (each \
return into sight: frame, frames_to_target or null, in_sight_run), reacquire_max (a missed return \
counts as its in-sight run), reacquire_missed, centre_error_median and _max (px, over on-target \
frames), lost_episodes (tracking -> not tracking), and `from` (the first frame scored).
TRACK may be the eptz.csv of `vservo eptz` (it has view_x,view_y and h11..h33): the tracked centre is carried back to the input by H^-1, `tracking` and `at_limit` both count as tracking, and a `view` object is added, for the view of --input-size, --hfov, --view, --view-hfov (eptz's flags): frames, outside_view (the true centre through H outside the view), tracking_outside_view, at_limit_outside_view, beyond_reach (centring it needs a pan or tilt past the limits), at_limit, at_limit_within_reach, beyond_reach_in_view and of these at_limit, and the settled offsets (|H c - view centre| / view width over the frames within reach --settle seconds after the first claimed frame): count, median, max, above_5_percent, and the same over the settled frames on target.")]
pub struct ScoreArgs {
    /// The truth file (`truth.csv` of `vservo synth-video`).
    pub truth: PathBuf,
    /// The tracker's CSV.
    pub track: PathBuf,
    /// Score from this frame on (truth and track rows before it are dropped): e.g. the
    /// frame a tracker was started on when the target is not in view at frame 0.
    #[arg(long, default_value_t = 0)]
    pub from: usize,
    /// Also write the JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// An eptz.csv's input size, WIDTHxHEIGHT pixels.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub input_size: (usize, usize),
    /// An eptz.csv's input horizontal field of view (degrees).
    #[arg(long, default_value_t = 60.0)]
    pub hfov: f64,
    /// An eptz.csv's view size, WIDTHxHEIGHT pixels.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub view: (usize, usize),
    /// An eptz.csv's view horizontal field of view (degrees).
    #[arg(long, default_value_t = 30.0)]
    pub view_hfov: f64,
    /// Seconds after the first claimed frame before an eptz view's offsets count (eptz's
    /// settling time 3 / λ, λ = 2).
    #[arg(long, default_value_t = 1.5)]
    pub settle: f64,
}

/// Whether a CSV is `vservo eptz`'s (its header has `view_x`).
fn is_view_csv(text: &str) -> bool {
    let header = text.lines().find(|l| !l.starts_with('#') && !l.trim().is_empty());
    header.is_some_and(|h| h.split(',').any(|c| c.trim() == "view_x"))
}

/// A view's samples as a tracker's: the centre carried back to the input by `H⁻¹`, `tracking`
/// and `at_limit` both claiming the object.
fn view_as_track(samples: &[ViewSample]) -> Vec<TrackSample> {
    samples
        .iter()
        .map(|s| {
            let centre = s.view_centre.and_then(|(u, v)| {
                let q = s.homography.try_inverse()? * nalgebra::Vector3::new(u, v, 1.0);
                (q.z > 1e-12).then(|| (q.x / q.z, q.y / q.z))
            });
            TrackSample { frame: s.frame, state: s.state.clone(), centre, tracking: s.claims() }
        })
        .collect()
}

/// The `view` object of a view's score.
pub fn view_json(v: &ViewScore) -> serde_json::Value {
    let offsets = |on_target: bool| {
        let o = v.settled_offsets(on_target);
        let median = match o.len() {
            0 => None,
            n if n % 2 == 1 => Some(o[n / 2]),
            n => Some(0.5 * (o[n / 2 - 1] + o[n / 2])),
        };
        serde_json::json!({
            "count": o.len(),
            "median": median,
            "max": o.last(),
            "above_5_percent": v.settled_above(0.05, on_target),
        })
    };
    serde_json::json!({
        "frames": v.frames.len(),
        "outside_view": v.outside_view(),
        "tracking_outside_view": v.tracking_outside_view(),
        "at_limit_outside_view": v.at_limit_outside_view(),
        "beyond_reach": v.beyond_reach(),
        "at_limit": v.at_limit(),
        "at_limit_within_reach": v.at_limit_within_reach(),
        "beyond_reach_in_view": v.beyond_reach_in_view(),
        "beyond_reach_in_view_at_limit": v.beyond_reach_in_view_at_limit(),
        "settled_offset_share": offsets(false),
        "settled_offset_share_on_target": offsets(true),
    })
}

/// The JSON object of a score (the field names of `vservo score --help`).
pub fn score_json(s: &Score) -> serde_json::Value {
    let returns: Vec<serde_json::Value> = s
        .reacquisitions
        .iter()
        .map(|r| {
            serde_json::json!({
                "frame": r.frame,
                "frames_to_target": r.frames_to_target,
                "in_sight_run": r.in_sight_run,
            })
        })
        .collect();
    serde_json::json!({
        "frames": s.frames,
        "in_sight_frames": s.in_sight_frames,
        "tracking_frames": s.tracking_frames,
        "on_target": s.on_target,
        "on_target_share": s.on_target_share(),
        "false_tracking": s.false_tracking,
        "false_off_outline": s.false_off_outline,
        "false_out_of_sight": s.false_out_of_sight,
        "reacquisitions": returns,
        "reacquire_max": s.reacquire_max(),
        "reacquire_missed": s.reacquire_missed,
        "centre_error_median": s.centre_error_median,
        "centre_error_max": s.centre_error_max,
        "lost_episodes": s.lost_episodes,
    })
}

/// Runs `vservo score`.
pub fn run(args: &ScoreArgs) -> CliResult<()> {
    let read = |p: &PathBuf| std::fs::read_to_string(p).map_err(|e| CliError::io(p, e));
    let mut truth = read_truth_csv(&read(&args.truth)?).map_err(|e| CliError::input(&args.truth, e))?;
    let text = read(&args.track)?;
    let mut view = if is_view_csv(&text) {
        Some(read_view_csv(&text).map_err(|e| CliError::input(&args.track, e))?)
    } else {
        None
    };
    let mut track = match &view {
        Some(samples) => view_as_track(samples),
        None => read_track_csv(&text).map_err(|e| CliError::input(&args.track, e))?,
    };
    truth.retain(|t| t.frame >= args.from);
    track.retain(|t| t.frame >= args.from);
    if let Some(samples) = &mut view {
        samples.retain(|t| t.frame >= args.from);
    }
    if truth.is_empty() {
        return Err(CliError::input(&args.truth, format!("no truth row from frame {} on", args.from)));
    }
    let in_track = |e| CliError::Input(format!("{}: {e}", args.track.display()));
    let s = score(&truth, &track).map_err(in_track)?;
    let mut json = score_json(&s);
    json["from"] = serde_json::json!(args.from);
    if let Some(samples) = &view {
        if !(args.settle.is_finite() && args.settle >= 0.0) {
            return Err(CliError::Input(format!("--settle {}: expected seconds, 0 or more", args.settle)));
        }
        let geometry = VirtualPanTiltConfig {
            input_size: args.input_size,
            input_hfov_deg: args.hfov,
            view_size: args.view,
            view_hfov_deg: args.view_hfov,
            outside_gray: 128,
        };
        let v = score_view(&truth, samples, geometry, args.settle).map_err(in_track)?;
        json["view"] = view_json(&v);
    }
    let text = serde_json::to_string_pretty(&json).map_err(|e| CliError::Run(e.to_string()))?;
    if let Some(path) = &args.json {
        std::fs::write(path, format!("{text}\n")).map_err(|e| CliError::io(path, e))?;
    }
    crate::outln!("{text}")
}
