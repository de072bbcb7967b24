//! A tracker's output scored against a generated video's truth: frames on the target,
//! frames reported as tracking while off it, frames to get back on it after it comes back
//! into sight, the centre error, lost episodes. `vservo score` and the peer scripts
//! (`scripts/peers`) compute their figures here, so every tracker is scored alike.
//!
//! # Definitions
//!
//! Over the truth's frames `k = 0 … n-1` (one [`TargetTruth`] each; a frame without a
//! [`TrackSample`] is one with no centre, not tracking):
//!
//! - **tracking** (`T_k`): the tracker says it has the object ([`TrackSample::tracking`];
//!   from a CSV, the `state` column is `tracking`).
//! - **on target** (`O_k`): `T_k`, the target is in sight ([`TargetTruth::in_sight`]) and the
//!   reported centre lies inside the true outline polygon (even–odd rule).
//! - **false tracking**: `T_k` and not `O_k`, split into *off the outline* (in sight, centre
//!   outside the outline or missing) and *out of sight* (the target not in sight: behind the
//!   post or the other walker, or outside the image).
//! - **returns into sight**: frames `r ≥ 1` with the target in sight at `r` and not at
//!   `r - 1`. For each, **frames to target** = the least `j ≥ 0` with `O_{r+j}` within the
//!   run of in-sight frames that starts at `r`; *missed* when there is none. The maximum
//!   ([`Score::reacquire_max`]) counts a missed return as the length of its in-sight run.
//! - **centre error**: `|reported - true centre|` (pixels) over the on-target frames;
//!   median and maximum.
//! - **lost episodes**: frames `k ≥ 1` with `T_{k-1}` and not `T_k`.
//! - **on-target share**: on-target frames over the in-sight frames (1 is the best possible).

use std::collections::BTreeMap;

use crate::synthetic::{TruthRow, IN_SIGHT_SHARE};

/// What went wrong reading or matching truth and track.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScoreError {
    /// A CSV line could not be read.
    #[error("{file} line {line}: {message}")]
    Csv {
        /// Which file: `truth` or `track`.
        file: &'static str,
        /// 1-based line number.
        line: usize,
        /// What was wrong.
        message: String,
    },
    /// Track and truth do not fit together.
    #[error("track against truth: {0}")]
    Mismatch(String),
}

/// The truth of one frame, as the scorer needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetTruth {
    /// Frame index.
    pub frame: usize,
    /// The target's true centre (pixels).
    pub centre: (f64, f64),
    /// The target's true outline (pixels), a polygon.
    pub outline: Vec<(f64, f64)>,
    /// Whether the target is in sight.
    pub in_sight: bool,
}

impl From<&TruthRow> for TargetTruth {
    fn from(r: &TruthRow) -> Self {
        Self { frame: r.frame, centre: r.centre, outline: r.corners.to_vec(), in_sight: r.in_sight }
    }
}

/// One frame of a tracker's output.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackSample {
    /// Frame index.
    pub frame: usize,
    /// The tracker's state name, as written (e.g. `tracking`, `lost`, `detecting`).
    pub state: String,
    /// The reported centre (pixels), if any.
    pub centre: Option<(f64, f64)>,
    /// Whether the tracker claims the object in this frame.
    pub tracking: bool,
}

/// One return of the target into sight.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reacquisition {
    /// The first frame in sight again.
    pub frame: usize,
    /// Frames from then to the first frame on target; `None` if not back on it before the
    /// target left sight again (or the run ended).
    pub frames_to_target: Option<usize>,
    /// Length of the run of in-sight frames from `frame`.
    pub in_sight_run: usize,
}

/// The figures of [`score`]; see the module's definitions.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    /// Truth frames scored.
    pub frames: usize,
    /// Frames with the target in sight.
    pub in_sight_frames: usize,
    /// Frames reported as tracking.
    pub tracking_frames: usize,
    /// Frames on target.
    pub on_target: usize,
    /// Frames reported as tracking while not on target.
    pub false_tracking: usize,
    /// Of these, with the target in sight but the centre outside its outline (or missing).
    pub false_off_outline: usize,
    /// Of these, with the target not in sight.
    pub false_out_of_sight: usize,
    /// Each return into sight.
    pub reacquisitions: Vec<Reacquisition>,
    /// Returns not followed by a frame on target while in sight.
    pub reacquire_missed: usize,
    /// Median centre error over the on-target frames (pixels).
    pub centre_error_median: Option<f64>,
    /// Largest centre error over the on-target frames (pixels).
    pub centre_error_max: Option<f64>,
    /// Transitions from tracking to not tracking.
    pub lost_episodes: usize,
}

impl Score {
    /// On-target frames over in-sight frames (`None` when the target is never in sight).
    pub fn on_target_share(&self) -> Option<f64> {
        (self.in_sight_frames > 0).then(|| self.on_target as f64 / self.in_sight_frames as f64)
    }

    /// The most frames to get back on target over the returns, a missed return counting as
    /// its in-sight run; `None` without returns.
    pub fn reacquire_max(&self) -> Option<usize> {
        self.reacquisitions.iter().map(|r| r.frames_to_target.unwrap_or(r.in_sight_run)).max()
    }
}

/// Whether `p` is inside `polygon` (even–odd rule; points on an edge may go either way).
pub fn inside_polygon(p: (f64, f64), polygon: &[(f64, f64)]) -> bool {
    let n = polygon.len();
    let mut inside = false;
    for k in 0..n {
        let (a, b) = (polygon[k], polygon[(k + n - 1) % n]);
        if (a.1 > p.1) != (b.1 > p.1) {
            let x = a.0 + (p.1 - a.1) * (b.0 - a.0) / (b.1 - a.1);
            if p.0 < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// Scores `track` against `truth` (definitions in the module doc). Errors: a track frame
/// that appears twice or has no truth row, or truth frames out of order.
pub fn score(truth: &[TargetTruth], track: &[TrackSample]) -> Result<Score, ScoreError> {
    if truth.windows(2).any(|w| w[1].frame <= w[0].frame) {
        return Err(ScoreError::Mismatch("truth frames are not in increasing order".into()));
    }
    let index: BTreeMap<usize, usize> = truth.iter().enumerate().map(|(k, t)| (t.frame, k)).collect();
    let mut samples: Vec<Option<&TrackSample>> = vec![None; truth.len()];
    for s in track {
        let Some(&k) = index.get(&s.frame) else {
            return Err(ScoreError::Mismatch(format!("track frame {} has no truth row", s.frame)));
        };
        if samples[k].replace(s).is_some() {
            return Err(ScoreError::Mismatch(format!("track frame {} appears twice", s.frame)));
        }
    }
    let tracking: Vec<bool> = samples.iter().map(|s| s.is_some_and(|s| s.tracking)).collect();
    let on: Vec<bool> = truth
        .iter()
        .zip(&samples)
        .zip(&tracking)
        .map(|((t, s), &tr)| {
            tr && t.in_sight && s.and_then(|s| s.centre).is_some_and(|c| inside_polygon(c, &t.outline))
        })
        .collect();
    let mut errors: Vec<f64> = truth
        .iter()
        .zip(&samples)
        .zip(&on)
        .filter(|(_, &o)| o)
        .filter_map(|((t, s), _)| {
            s.and_then(|s| s.centre).map(|c| (c.0 - t.centre.0).hypot(c.1 - t.centre.1))
        })
        .collect();
    errors.sort_by(f64::total_cmp);
    let false_off_outline = (0..truth.len()).filter(|&k| tracking[k] && !on[k] && truth[k].in_sight).count();
    let false_out_of_sight = (0..truth.len()).filter(|&k| tracking[k] && !truth[k].in_sight).count();
    let reacquisitions = reacquisitions(truth, &on);
    Ok(Score {
        frames: truth.len(),
        in_sight_frames: truth.iter().filter(|t| t.in_sight).count(),
        tracking_frames: tracking.iter().filter(|&&t| t).count(),
        on_target: on.iter().filter(|&&o| o).count(),
        false_tracking: false_off_outline + false_out_of_sight,
        false_off_outline,
        false_out_of_sight,
        reacquire_missed: reacquisitions.iter().filter(|r| r.frames_to_target.is_none()).count(),
        reacquisitions,
        centre_error_median: median(&errors),
        centre_error_max: errors.last().copied(),
        lost_episodes: tracking.windows(2).filter(|w| w[0] && !w[1]).count(),
    })
}

fn reacquisitions(truth: &[TargetTruth], on: &[bool]) -> Vec<Reacquisition> {
    (1..truth.len())
        .filter(|&r| truth[r].in_sight && !truth[r - 1].in_sight)
        .map(|r| {
            let run = truth[r..].iter().take_while(|t| t.in_sight).count();
            Reacquisition {
                frame: truth[r].frame,
                frames_to_target: on[r..r + run].iter().position(|&o| o),
                in_sight_run: run,
            }
        })
        .collect()
}

/// Median of sorted values (mean of the middle two for an even count).
fn median(sorted: &[f64]) -> Option<f64> {
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some(0.5 * (sorted[n / 2 - 1] + sorted[n / 2])),
    }
}

/// The header line's column indices by name, after `#` comment and blank lines.
struct Table<'a> {
    file: &'static str,
    columns: Vec<&'a str>,
    rows: Vec<(usize, Vec<&'a str>)>,
}

impl<'a> Table<'a> {
    fn parse(file: &'static str, text: &'a str) -> Result<Self, ScoreError> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(k, l)| (k + 1, l.trim_end_matches('\r')))
            .filter(|(_, l)| !l.starts_with('#') && !l.trim().is_empty());
        let Some((_, header)) = lines.next() else {
            return Err(ScoreError::Csv { file, line: 1, message: "no header line".into() });
        };
        let columns: Vec<&str> = header.split(',').map(str::trim).collect();
        let mut rows = Vec::new();
        for (line, l) in lines {
            let fields: Vec<&str> = l.split(',').map(str::trim).collect();
            if fields.len() != columns.len() {
                return Err(ScoreError::Csv {
                    file,
                    line,
                    message: format!("{} fields, the header has {}", fields.len(), columns.len()),
                });
            }
            rows.push((line, fields));
        }
        Ok(Self { file, columns, rows })
    }

    fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| *c == name)
    }

    fn require(&self, name: &str) -> Result<usize, ScoreError> {
        self.column(name).ok_or_else(|| ScoreError::Csv {
            file: self.file,
            line: 1,
            message: format!("the header has no `{name}` column"),
        })
    }

    fn number<T: std::str::FromStr>(&self, line: usize, field: &str, name: &str) -> Result<T, ScoreError> {
        field.parse().map_err(|_| ScoreError::Csv {
            file: self.file,
            line,
            message: format!("`{name}` = `{field}` is not a number of the expected kind"),
        })
    }

    fn finite(&self, line: usize, field: &str, name: &str) -> Result<f64, ScoreError> {
        let v: f64 = self.number(line, field, name)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(ScoreError::Csv {
                file: self.file,
                line,
                message: format!("`{name}` = `{field}` is not finite"),
            })
        }
    }
}

/// Reads a `truth.csv` of `vservo synth-video`: columns `frame`, `cx`, `cy`, `x1 … y4` (the
/// outline), and `in_sight` (0/1) or, in older files without it, `visible_share` (in sight
/// when at least [`IN_SIGHT_SHARE`]). Fields are plain (no quoting); `#` lines are comments.
pub fn read_truth_csv(text: &str) -> Result<Vec<TargetTruth>, ScoreError> {
    let table = Table::parse("truth", text)?;
    let frame = table.require("frame")?;
    let (cx, cy) = (table.require("cx")?, table.require("cy")?);
    let corners: Vec<(usize, usize)> = (1..=4)
        .map(|k| Ok((table.require(&format!("x{k}"))?, table.require(&format!("y{k}"))?)))
        .collect::<Result<_, ScoreError>>()?;
    let sight = table.column("in_sight");
    let share = match sight {
        Some(_) => None,
        None => Some(table.require("visible_share")?),
    };
    table
        .rows
        .iter()
        .map(|(line, f)| {
            let line = *line;
            let in_sight = match (sight, share) {
                (Some(c), _) => match f[c] {
                    "1" => true,
                    "0" => false,
                    other => {
                        return Err(ScoreError::Csv {
                            file: "truth",
                            line,
                            message: format!("`in_sight` = `{other}`, expected 0 or 1"),
                        })
                    }
                },
                (None, Some(c)) => table.finite(line, f[c], "visible_share")? >= IN_SIGHT_SHARE,
                (None, None) => unreachable!("one of the two columns is required"),
            };
            let outline = corners
                .iter()
                .map(|&(x, y)| Ok((table.finite(line, f[x], "x")?, table.finite(line, f[y], "y")?)))
                .collect::<Result<_, ScoreError>>()?;
            Ok(TargetTruth {
                frame: table.number(line, f[frame], "frame")?,
                centre: (table.finite(line, f[cx], "cx")?, table.finite(line, f[cy], "cy")?),
                outline,
                in_sight,
            })
        })
        .collect()
}

/// Reads a tracker's CSV: columns `frame`, `x`, `y` (empty when there is no centre) and
/// `state` (`tracking` = the tracker claims the object); other columns are ignored, so
/// `vservo track`'s `track.csv` is read as it is. Fields are plain (no quoting).
pub fn read_track_csv(text: &str) -> Result<Vec<TrackSample>, ScoreError> {
    let table = Table::parse("track", text)?;
    let frame = table.require("frame")?;
    let (x, y) = (table.require("x")?, table.require("y")?);
    let state = table.require("state")?;
    table
        .rows
        .iter()
        .map(|(line, f)| {
            let line = *line;
            let centre = match (f[x], f[y]) {
                ("", "") => None,
                (a, b) => Some((table.finite(line, a, "x")?, table.finite(line, b, "y")?)),
            };
            Ok(TrackSample {
                frame: table.number(line, f[frame], "frame")?,
                state: f[state].to_string(),
                centre,
                tracking: f[state] == "tracking",
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20 × 20 px square target centred at `(x, 50)`.
    fn square(frame: usize, x: f64, in_sight: bool) -> TargetTruth {
        TargetTruth {
            frame,
            centre: (x, 50.0),
            outline: vec![(x - 10.0, 40.0), (x + 10.0, 40.0), (x + 10.0, 60.0), (x - 10.0, 60.0)],
            in_sight,
        }
    }

    fn sample(frame: usize, centre: Option<(f64, f64)>, tracking: bool) -> TrackSample {
        let state = if tracking { "tracking" } else { "lost" };
        TrackSample { frame, state: state.into(), centre, tracking }
    }

    #[test]
    fn the_polygon_test_knows_inside_from_outside() {
        let quad = [(0.0, 0.0), (10.0, 0.0), (12.0, 10.0), (-2.0, 10.0)];
        assert!(inside_polygon((5.0, 5.0), &quad));
        assert!(inside_polygon((-1.5, 9.0), &quad));
        assert!(!inside_polygon((-1.5, 1.0), &quad));
        assert!(!inside_polygon((5.0, 10.5), &quad));
        assert!(!inside_polygon((5.0, 5.0), &quad[..2]));
    }

    /// Ten frames; the target is out of sight at 3-4; the tracker: on target 0-1, off the
    /// outline at 2 (tracking), tracking out of sight at 3, lost at 4-6, back on target at 7
    /// (two frames after the return at 5), on target at 8-9 with errors 1, 2, 3.
    #[test]
    fn a_hand_made_track_gets_its_known_figures() {
        let truth: Vec<TargetTruth> =
            (0..10).map(|k| square(k, 100.0 + k as f64, !(3..5).contains(&k))).collect();
        let c = |k: usize, dx: f64| Some((100.0 + k as f64 + dx, 50.0));
        let track = vec![
            sample(0, c(0, 0.0), true),
            sample(1, c(1, 0.0), true),
            sample(2, c(2, 15.0), true),
            sample(3, c(3, 0.0), true),
            sample(4, None, false),
            sample(5, None, false),
            // frame 6 missing: not tracking
            sample(7, c(7, 1.0), true),
            sample(8, Some((108.0, 52.0)), true),
            sample(9, c(9, -3.0), true),
        ];
        let s = score(&truth, &track).unwrap();
        assert_eq!((s.frames, s.in_sight_frames, s.tracking_frames), (10, 8, 7));
        assert_eq!(s.on_target, 5);
        assert_eq!((s.false_tracking, s.false_off_outline, s.false_out_of_sight), (2, 1, 1));
        assert_eq!(
            s.reacquisitions,
            vec![Reacquisition { frame: 5, frames_to_target: Some(2), in_sight_run: 5 }]
        );
        assert_eq!((s.reacquire_max(), s.reacquire_missed), (Some(2), 0));
        // Errors 0, 0, 1, 2, 3.
        assert_eq!((s.centre_error_median, s.centre_error_max), (Some(1.0), Some(3.0)));
        assert_eq!(s.lost_episodes, 1);
        assert_eq!(s.on_target_share(), Some(5.0 / 8.0));
    }

    /// A tracker that never gets back: the return is missed and counts as its whole run;
    /// a centre given while not tracking is not on target.
    #[test]
    fn a_missed_return_counts_its_whole_run() {
        let truth: Vec<TargetTruth> = (0..6).map(|k| square(k, 100.0, k != 1)).collect();
        let track: Vec<TrackSample> = (0..6).map(|k| sample(k, Some((100.0, 50.0)), k == 0)).collect();
        let s = score(&truth, &track).unwrap();
        assert_eq!(s.on_target, 1);
        assert_eq!(s.reacquisitions[0].frames_to_target, None);
        assert_eq!((s.reacquire_max(), s.reacquire_missed), (Some(4), 1));
        assert_eq!((s.lost_episodes, s.false_tracking), (1, 0));
        assert_eq!(s.centre_error_median, Some(0.0));
    }

    #[test]
    fn mismatched_frames_are_refused() {
        let truth = vec![square(0, 0.0, true), square(1, 0.0, true)];
        let err = score(&truth, &[sample(5, None, false)]).unwrap_err();
        assert!(err.to_string().contains("frame 5"), "{err}");
        let err = score(&truth, &[sample(1, None, false), sample(1, None, true)]).unwrap_err();
        assert!(err.to_string().contains("twice"), "{err}");
    }

    #[test]
    fn csvs_are_read_by_column_name() {
        let truth = "# comment\nframe,time,cx,cy,x1,y1,x2,y2,x3,y3,x4,y4,visible_share\n\
                     0,0,5,5,0,0,10,0,10,10,0,10,0.4\n1,0.04,5,5,0,0,10,0,10,10,0,10,1\n";
        let t = read_truth_csv(truth).unwrap();
        assert_eq!(t.len(), 2);
        assert!(!t[0].in_sight && t[1].in_sight);
        assert_eq!(t[1].outline[2], (10.0, 10.0));
        let track = "frame,x,y,state,reason\n0,,,detecting,\n1,5.5,4,tracking,\n";
        let k = read_track_csv(track).unwrap();
        assert_eq!(k[0], TrackSample { frame: 0, state: "detecting".into(), centre: None, tracking: false });
        assert_eq!(k[1].centre, Some((5.5, 4.0)));
        assert!(k[1].tracking);
        let err = read_track_csv("frame,x,y\n0,1,2\n").unwrap_err();
        assert!(err.to_string().contains("`state`"), "{err}");
        let err = read_track_csv("frame,x,y,state\n0,1,,tracking\n").unwrap_err();
        assert!(err.to_string().contains("line 2"), "{err}");
        let err = read_truth_csv("frame,cx,cy,x1,y1,x2,y2,x3,y3,x4,y4,in_sight\n0,1,1,0,0,1,0,1,1,0,1,2\n")
            .unwrap_err();
        assert!(err.to_string().contains("in_sight"), "{err}");
    }

    proptest::proptest! {
        /// Arbitrary bytes never panic the readers.
        #[test]
        fn readers_do_not_panic(text in "(?s).{0,400}", header in proptest::bool::ANY) {
            let text = if header {
                format!("frame,x,y,state,cx,cy,x1,y1,x2,y2,x3,y3,x4,y4,in_sight\n{text}")
            } else {
                text
            };
            let _ = read_track_csv(&text);
            let _ = read_truth_csv(&text);
        }
    }
}
