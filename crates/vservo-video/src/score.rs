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
//!
//! # A virtual view (`vservo eptz`)
//!
//! [`score_view`] scores the view of an `eptz.csv` ([`read_view_csv`]): per frame the true
//! centre carried into the view by the frame's `H`, **inside the view** or not; **beyond reach**
//! when centring it would need a pan or tilt past the view's limits; its **offset** from the
//! view's centre over the view's width, counted once **settled** (the object within reach, a
//! settling time after the run first claims the object). The issue's figures: frames `tracking`
//! with the object outside the view (none), frames `at_limit`, the settled offsets (≤ 5 %).

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Vector3};
use vservo::camera::PixelPoint;
use vservo::virtual_camera::{VirtualPanTilt, VirtualPanTiltConfig};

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
    /// The frame's time (s), when the truth gives it.
    pub time: Option<f64>,
    /// The target's true centre (pixels).
    pub centre: (f64, f64),
    /// The target's true outline (pixels), a polygon.
    pub outline: Vec<(f64, f64)>,
    /// Whether the target is in sight.
    pub in_sight: bool,
}

impl From<&TruthRow> for TargetTruth {
    fn from(r: &TruthRow) -> Self {
        Self {
            frame: r.frame,
            time: Some(r.time),
            centre: r.centre,
            outline: r.corners.to_vec(),
            in_sight: r.in_sight,
        }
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
///
/// ```
/// use vservo_video::score::{score, TargetTruth, TrackSample};
/// let square = vec![(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)];
/// let truth: Vec<TargetTruth> = (0..3)
///     .map(|frame| TargetTruth {
///         frame,
///         time: None,
///         centre: (5.0, 5.0),
///         outline: square.clone(),
///         in_sight: frame != 1,
///     })
///     .collect();
/// // On target at 0, `tracking` while the target is out of sight at 1, lost at 2.
/// let track = vec![
///     TrackSample { frame: 0, state: "tracking".into(), centre: Some((6.0, 5.0)), tracking: true },
///     TrackSample { frame: 1, state: "tracking".into(), centre: Some((6.0, 5.0)), tracking: true },
///     TrackSample { frame: 2, state: "lost".into(), centre: None, tracking: false },
/// ];
/// let s = score(&truth, &track).unwrap();
/// assert_eq!((s.on_target, s.false_out_of_sight, s.lost_episodes), (1, 1, 1));
/// assert_eq!(s.centre_error_median, Some(1.0));
/// assert_eq!(s.reacquisitions[0].frames_to_target, None); // back in sight at 2, not on target
/// ```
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

    /// A point whose two fields (columns `names`) are both empty (none) or both finite.
    fn optional_point(
        &self,
        line: usize,
        fields: (&str, &str),
        names: (&str, &str),
    ) -> Result<Option<(f64, f64)>, ScoreError> {
        Ok(match fields {
            ("", "") => None,
            (a, b) => Some((self.finite(line, a, names.0)?, self.finite(line, b, names.1)?)),
        })
    }
}

/// Reads a `truth.csv` of `vservo synth-video`: columns `frame`, `cx`, `cy`, `x1 … y4` (the
/// outline), and `in_sight` (0/1) or, in older files without it, `visible_share` (in sight
/// when at least [`IN_SIGHT_SHARE`]); `time` (s) when it has it. Fields are plain (no quoting); `#` lines are comments.
pub fn read_truth_csv(text: &str) -> Result<Vec<TargetTruth>, ScoreError> {
    let table = Table::parse("truth", text)?;
    let frame = table.require("frame")?;
    let time = table.column("time");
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
                time: time.map(|c| table.finite(line, f[c], "time")).transpose()?,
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
            let centre = table.optional_point(line, (f[x], f[y]), ("x", "y"))?;
            Ok(TrackSample {
                frame: table.number(line, f[frame], "frame")?,
                state: f[state].to_string(),
                centre,
                tracking: f[state] == "tracking",
            })
        })
        .collect()
}

/// One frame of a `vservo eptz` run, as its `eptz.csv` gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSample {
    /// Frame index.
    pub frame: usize,
    /// The state column: `tracking`, `at_limit`, `lost`, `detecting`.
    pub state: String,
    /// The view's homography of the frame, input pixels → view pixels.
    pub homography: Matrix3<f64>,
    /// The tracked centre in the view (pixels), if any.
    pub view_centre: Option<(f64, f64)>,
}

impl ViewSample {
    /// Whether the run claims the object at this frame: `tracking`, or `at_limit` (tracking with
    /// the view waiting at its limit).
    pub fn claims(&self) -> bool {
        self.state == "tracking" || self.state == "at_limit"
    }
}

/// What a frame of a view's run was, against the truth (see [`score_view`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ViewFrame {
    /// Frame index.
    pub frame: usize,
    /// The state column.
    pub state: String,
    /// The object's true centre in the view (pixels; `None` behind it).
    pub true_in_view: Option<(f64, f64)>,
    /// Whether that centre is inside the view's image.
    pub inside_view: bool,
    /// Whether centring the object would need a pan or tilt past the view's limits.
    pub beyond_reach: bool,
    /// The true centre's distance from the view's centre, over the view's width.
    pub offset_share: Option<f64>,
    /// Whether the frame counts for the offset: the object within reach, `settle_s` or more
    /// after the run's first claimed frame.
    pub settled: bool,
    /// Whether the tracked centre (the view's, carried back to the input) is on the object: the
    /// run claims it, it is in sight, and the centre lies inside its true outline.
    pub on_target: bool,
}

/// The figures of [`score_view`]: the frames, and counts and offsets over them.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewScore {
    /// Each scored frame.
    pub frames: Vec<ViewFrame>,
}

impl ViewScore {
    fn count(&self, f: impl Fn(&ViewFrame) -> bool) -> usize {
        self.frames.iter().filter(|k| f(k)).count()
    }
    /// Frames with the object's true centre outside the view.
    pub fn outside_view(&self) -> usize {
        self.count(|k| !k.inside_view)
    }
    /// Frames in the state `tracking` with the true centre outside the view (the issue: none).
    pub fn tracking_outside_view(&self) -> usize {
        self.count(|k| k.state == "tracking" && !k.inside_view)
    }
    /// Frames `at_limit` with the true centre outside the view.
    pub fn at_limit_outside_view(&self) -> usize {
        self.count(|k| k.state == "at_limit" && !k.inside_view)
    }
    /// Frames with the object beyond the view's reach.
    pub fn beyond_reach(&self) -> usize {
        self.count(|k| k.beyond_reach)
    }
    /// Frames `at_limit`.
    pub fn at_limit(&self) -> usize {
        self.count(|k| k.state == "at_limit")
    }
    /// Frames `at_limit` with the object in fact within reach (the tracked centre is not on it).
    pub fn at_limit_within_reach(&self) -> usize {
        self.count(|k| k.state == "at_limit" && !k.beyond_reach)
    }
    /// Frames with the object beyond reach and in the view, and the state `at_limit`.
    pub fn beyond_reach_in_view_at_limit(&self) -> usize {
        self.count(|k| k.beyond_reach && k.inside_view && k.state == "at_limit")
    }
    /// Frames with the object beyond reach and in the view.
    pub fn beyond_reach_in_view(&self) -> usize {
        self.count(|k| k.beyond_reach && k.inside_view)
    }
    /// The settled offsets (share of the view's width), of every settled frame or only of those
    /// on target.
    pub fn settled_offsets(&self, on_target_only: bool) -> Vec<f64> {
        let mut offsets: Vec<f64> = self
            .frames
            .iter()
            .filter(|k| k.settled && (k.on_target || !on_target_only))
            .filter_map(|k| k.offset_share)
            .collect();
        offsets.sort_by(f64::total_cmp);
        offsets
    }
    /// Settled frames whose offset is above `share` of the view's width.
    pub fn settled_above(&self, share: f64, on_target_only: bool) -> usize {
        self.settled_offsets(on_target_only).iter().filter(|&&o| o > share).count()
    }
}

/// Scores a `vservo eptz` run of the view `geometry` against the truth: per frame the true
/// centre carried into the view by the frame's homography (inside the view or not), whether it
/// is beyond the view's reach ([`VirtualPanTilt::beyond_reach`] of the input camera's
/// normalized point), its offset from the view's centre, and whether the run's tracked centre,
/// carried back to the input by `H⁻¹`, is on the object. Offsets count once settled: the object
/// within reach, `settle_s` (s, the truth's times) or more after the first frame the run claims
/// the object. Truth frames without a sample are left out. Errors: a bad geometry, a sample
/// without a truth row, a truth without times.
pub fn score_view(
    truth: &[TargetTruth],
    samples: &[ViewSample],
    geometry: VirtualPanTiltConfig,
    settle_s: f64,
) -> Result<ViewScore, ScoreError> {
    let view = VirtualPanTilt::new(geometry).map_err(|e| ScoreError::Mismatch(format!("the view: {e}")))?;
    let by_frame: BTreeMap<usize, &TargetTruth> = truth.iter().map(|t| (t.frame, t)).collect();
    let (w, h) = geometry.view_size;
    let centre = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let mut first_claim = None;
    let mut frames = Vec::with_capacity(samples.len());
    for s in samples {
        let Some(t) = by_frame.get(&s.frame) else {
            return Err(ScoreError::Mismatch(format!("view frame {} has no truth row", s.frame)));
        };
        let Some(time) = t.time else {
            return Err(ScoreError::Mismatch(format!("truth frame {} has no time", t.frame)));
        };
        if s.claims() {
            first_claim.get_or_insert(time);
        }
        let true_in_view = map_point(&s.homography, t.centre);
        let inside = true_in_view.is_some_and(|(u, v)| {
            (-0.5..=w as f64 - 0.5).contains(&u) && (-0.5..=h as f64 - 0.5).contains(&v)
        });
        let normalized = view.input_camera().to_normalized(PixelPoint::new(t.centre.0, t.centre.1));
        let beyond_reach = view.beyond_reach(normalized) != (0, 0);
        let tracked = s.view_centre.and_then(|c| s.homography.try_inverse().and_then(|m| map_point(&m, c)));
        frames.push(ViewFrame {
            frame: s.frame,
            state: s.state.clone(),
            true_in_view,
            inside_view: inside,
            beyond_reach,
            offset_share: true_in_view.map(|(u, v)| (u - centre.0).hypot(v - centre.1) / w as f64),
            settled: !beyond_reach && first_claim.is_some_and(|t0| time >= t0 + settle_s),
            on_target: s.claims() && t.in_sight && tracked.is_some_and(|c| inside_polygon(c, &t.outline)),
        });
    }
    Ok(ViewScore { frames })
}

/// `M p` for a pixel `p`, `None` at or behind infinity.
fn map_point(m: &Matrix3<f64>, (u, v): (f64, f64)) -> Option<(f64, f64)> {
    let q = m * Vector3::new(u, v, 1.0);
    (q.z > 1e-12).then(|| (q.x / q.z, q.y / q.z))
}

/// Reads a `vservo eptz` CSV: columns `frame`, `state`, `view_x`, `view_y` (empty without a
/// centre) and `h11 … h33` (the homography, row-major); other columns are ignored.
pub fn read_view_csv(text: &str) -> Result<Vec<ViewSample>, ScoreError> {
    let table = Table::parse("track", text)?;
    let frame = table.require("frame")?;
    let state = table.require("state")?;
    let (x, y) = (table.require("view_x")?, table.require("view_y")?);
    let names = ["h11", "h12", "h13", "h21", "h22", "h23", "h31", "h32", "h33"];
    let h: Vec<usize> = names.iter().map(|n| table.require(n)).collect::<Result<_, _>>()?;
    table
        .rows
        .iter()
        .map(|(line, f)| {
            let line = *line;
            let view_centre = table.optional_point(line, (f[x], f[y]), ("view_x", "view_y"))?;
            let values: Vec<f64> =
                h.iter().zip(names).map(|(&c, n)| table.finite(line, f[c], n)).collect::<Result<_, _>>()?;
            Ok(ViewSample {
                frame: table.number(line, f[frame], "frame")?,
                state: f[state].to_string(),
                homography: Matrix3::from_row_slice(&values),
                view_centre,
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
            time: None,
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

    /// A 30° view at its 15° pan limit in a 60° input (view centre at input x = 468 px): a
    /// centre on the view's centre is within reach with offset 0; one at x = 560 px is beyond
    /// reach but in the view; one at x = 700 px is outside the view (counted as `tracking`
    /// outside it); the settling time leaves frame 0 out.
    #[test]
    fn a_view_at_its_limit_is_scored_by_its_homography() {
        let geometry = VirtualPanTiltConfig {
            input_size: (640, 480),
            input_hfov_deg: 60.0,
            view_size: (320, 240),
            view_hfov_deg: 30.0,
            outside_gray: 128,
        };
        let mut view = VirtualPanTilt::new(geometry).unwrap();
        view.set_orientation(view.pan_limit(), 0.0).unwrap();
        let h = *view.homography();
        let x_centre = 319.5 + 320.0 / 30f64.to_radians().tan() * view.pan_limit().tan();
        assert!((x_centre - 468.0).abs() < 0.05, "{x_centre}");
        let xs = [x_centre, x_centre, 560.0, 700.0];
        let truth: Vec<TargetTruth> = xs
            .iter()
            .enumerate()
            .map(|(k, &x)| TargetTruth {
                frame: k,
                time: Some(k as f64),
                centre: (x, 239.5),
                outline: vec![(x - 10.0, 230.0), (x + 10.0, 230.0), (x + 10.0, 250.0), (x - 10.0, 250.0)],
                in_sight: true,
            })
            .collect();
        let states = ["tracking", "tracking", "at_limit", "tracking"];
        let samples: Vec<ViewSample> = states
            .iter()
            .enumerate()
            .map(|(k, s)| ViewSample {
                frame: k,
                state: s.to_string(),
                homography: h,
                view_centre: Some((159.5, 119.5)),
            })
            .collect();
        let v = score_view(&truth, &samples, geometry, 0.5).unwrap();
        let inside: Vec<bool> = v.frames.iter().map(|f| f.inside_view).collect();
        let beyond: Vec<bool> = v.frames.iter().map(|f| f.beyond_reach).collect();
        assert_eq!(inside, [true, true, true, false]);
        assert_eq!(beyond, [false, false, true, true]);
        assert_eq!((v.tracking_outside_view(), v.at_limit(), v.at_limit_within_reach()), (1, 1, 0));
        assert_eq!(v.beyond_reach_in_view_at_limit(), 1);
        // Only frame 1 is settled (frame 0 is the first claim, 2 and 3 are beyond reach).
        let settled = v.settled_offsets(false);
        assert_eq!(settled.len(), 1);
        assert!(settled[0] < 1e-3, "{settled:?}");
        // The view's centre carried back is x = 468: on the square at frame 1, not at 2.
        assert!(v.frames[1].on_target && !v.frames[2].on_target);
        let text = "frame,pan_deg,tilt_deg,view_x,view_y,state,h11,h12,h13,h21,h22,h23,h31,h32,h33\n\
                    0,15,0,,,lost,1,0,0,0,1,0,0,0,1\n1,15,0,3.5,4,at_limit,2,0,0,0,2,0,0,0,1\n";
        let read = read_view_csv(text).unwrap();
        assert_eq!((read[0].view_centre, read[1].view_centre), (None, Some((3.5, 4.0))));
        assert!(!read[0].claims() && read[1].claims());
        assert_eq!(read[1].homography[(1, 1)], 2.0);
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
