//! `vservo score TRUTH.csv TRACK.csv`: a tracker's output scored against a generated video's
//! truth, with the definitions of [`vservo_video::score`]. A command of its own rather than an
//! option of `vservo track`, so that any tracker's CSV (OpenCV's in `scripts/peers`, `eptz`'s,
//! another program's) is scored by the same code as ours.

use std::path::PathBuf;

use clap::Args;
use vservo_video::score::{read_track_csv, read_truth_csv, score, Score};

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
frames), lost_episodes (tracking -> not tracking), and `from` (the first frame scored).")]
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
    let mut track = read_track_csv(&read(&args.track)?).map_err(|e| CliError::input(&args.track, e))?;
    truth.retain(|t| t.frame >= args.from);
    track.retain(|t| t.frame >= args.from);
    if truth.is_empty() {
        return Err(CliError::input(&args.truth, format!("no truth row from frame {} on", args.from)));
    }
    let s = score(&truth, &track).map_err(|e| CliError::Input(format!("{}: {e}", args.track.display())))?;
    let mut json = score_json(&s);
    json["from"] = serde_json::json!(args.from);
    let text = serde_json::to_string_pretty(&json).map_err(|e| CliError::Run(e.to_string()))?;
    if let Some(path) = &args.json {
        std::fs::write(path, format!("{text}\n")).map_err(|e| CliError::io(path, e))?;
    }
    crate::outln!("{text}")
}
