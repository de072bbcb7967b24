//! The figures of a rail run (Crétual & Chaumette 1998, Sec. 3.3 and 3.5; issue 13's metric
//! labels): the estimate's error, the overrun and absorption at each change of the rail's
//! speed, the steady centring, the drift of the acceleration law. Computed from a run's
//! [`RailRecord`]s and the rail's schedule, so the command, the Python package and tests read
//! the same numbers.

#[cfg(doc)]
use crate::simulation::rail::RailMotion;
use crate::simulation::rail::RailRecord;

/// The changes of target speed after `from`: `(iteration, speed before, speed after)`.
fn speed_changes(schedule: &[(usize, f64)], from: usize, until: usize) -> Vec<(usize, f64, f64)> {
    let mut out = Vec::new();
    let mut before = 0.0;
    for &(k, v) in schedule {
        if k > from && k < until && v != before {
            out.push((k, before, v));
        }
        before = v;
    }
    out
}

/// The figures of the velocity run.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct VelocityMetrics {
    /// Largest |estimated − true| centre after detection (px).
    pub max_estimation_error_px: f64,
    /// RMS of the same (px).
    pub rms_estimation_error_px: f64,
    /// Largest error of the integrated displacement since detection, `(est - est0) - (true -
    /// true0)` (px): the integration's own drift, without the detection's offset.
    pub max_displacement_error_px: f64,
    /// Offset of the detected centre of gravity from the true centre at detection (px).
    pub detection_offset_px: f64,
    /// Initial distance of the detected object from the image centre (px).
    pub initial_error_px: f64,
    /// Iterations from detection until the true centre is within 1 px of the image centre.
    pub iterations_to_centre: Option<usize>,
    /// Iterations from detection until the estimated centre (what the law regulates, the
    /// paper's Fig. 4) is within 1 px of the image centre.
    pub iterations_to_centre_estimated: Option<usize>,
    /// Mean peak distance of the true centre from where it was at the change, for the changes
    /// involving 8 cm/s-like speeds (< 0.2 m/s) (px).
    pub overrun_slow_px: Option<f64>,
    /// Mean iterations from those changes until the true centre is back within 1 px of the
    /// image centre (changes where that does not happen before the next one are left out:
    /// the 30 cm/s starts, whose moves last 35 iterations).
    pub absorb_slow_iterations: Option<f64>,
    /// Same for the faster changes (px).
    pub overrun_fast_px: Option<f64>,
    /// Mean iterations for the faster changes.
    pub absorb_fast_iterations: Option<f64>,
    /// Mean |ω| over the second halves of the slow segments (deg/s).
    pub rotation_slow_deg_s: Option<f64>,
    /// Largest |ω| in the fast segments (deg/s).
    pub rotation_fast_peak_deg_s: Option<f64>,
    /// RMS distance of the true centre from the image centre over the constant-speed and
    /// still phases, from `STEADY_AFTER` iterations after each change (and after the
    /// detection) to the next change (px).
    pub steady_rms_px: Option<f64>,
    /// Whether the track was lost after the detection.
    pub lost: bool,
    /// Median time of a tracking iteration (ms).
    pub iteration_ms_median: f64,
}

/// Iterations after a change of speed (or the detection) before a phase counts as steady:
/// the paper's longest absorption (50 iterations at 30 cm/s).
const STEADY_AFTER: usize = 50;

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The velocity run's figures, from its records, the iteration of its detection and the
/// rail's schedule ([`RailMotion::schedule`]).
pub fn velocity_metrics(
    schedule: &[(usize, f64)],
    records: &[RailRecord],
    detected_at: Option<usize>,
) -> VelocityMetrics {
    let tracked: Vec<&RailRecord> = records.iter().filter(|r| r.tracking).collect();
    let errors: Vec<f64> =
        tracked.iter().map(|r| (r.est_x_px - r.true_x_px).hypot(r.est_y_px - r.true_y_px)).collect();
    let max_err = errors.iter().cloned().fold(0.0, f64::max);
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt();
    let first = tracked.first();
    let initial = first.map_or(f64::NAN, |r| r.true_x_px.hypot(r.true_y_px));
    let (max_disp, offset) = match first {
        Some(f) => (
            tracked
                .iter()
                .map(|r| {
                    ((r.est_x_px - f.est_x_px) - (r.true_x_px - f.true_x_px))
                        .hypot((r.est_y_px - f.est_y_px) - (r.true_y_px - f.true_y_px))
                })
                .fold(0.0, f64::max),
            (f.est_x_px - f.true_x_px).hypot(f.est_y_px - f.true_y_px),
        ),
        None => (f64::NAN, f64::NAN),
    };
    let det = detected_at.unwrap_or(0);
    let to_centre = tracked.iter().find(|r| r.true_x_px.hypot(r.true_y_px) < 1.0).map(|r| r.iteration - det);
    let to_centre_estimated =
        tracked.iter().find(|r| r.est_x_px.hypot(r.est_y_px) < 1.0).map(|r| r.iteration - det);
    let last = records.last().map_or(0, |r| r.iteration);
    let at = |k: usize| records.iter().find(|r| r.iteration == k);
    let (mut slow_o, mut slow_t, mut fast_o, mut fast_t) = (vec![], vec![], vec![], vec![]);
    let changes = speed_changes(schedule, det + 40, last);
    for (i, &(k, before, after)) in changes.iter().enumerate() {
        let end = changes.get(i + 1).map_or(last, |c| c.0);
        let window: Vec<&RailRecord> =
            records.iter().filter(|r| r.iteration >= k && r.iteration < end).collect();
        // The overrun is measured from where the object was held when the change came.
        let Some(base) = window.first().map(|r| (r.true_x_px, r.true_y_px)) else { continue };
        let away = |r: &RailRecord| (r.true_x_px - base.0).hypot(r.true_y_px - base.1);
        let Some(peak) = window.iter().map(|r| away(r)).reduce(f64::max) else { continue };
        let peak_at = window.iter().position(|r| away(r) == peak).expect("the peak is in the window");
        // Absorbed once the task's error is gone again: the true centre back within 1 px of
        // the image centre (where the object was held, when it was; the stop after a short
        // 30 cm/s move comes before the object is centred, and the base is then 5-12 px off).
        let absorbed = window[peak_at..]
            .iter()
            .find(|r| r.true_x_px.hypot(r.true_y_px) < 1.0)
            .map(|r| (r.iteration - k) as f64);
        let fast = before.abs().max(after.abs()) >= 0.2;
        if fast {
            fast_o.push(peak);
            fast_t.extend(absorbed);
        } else {
            slow_o.push(peak);
            slow_t.extend(absorbed);
        }
    }
    // Rotation rates in steady motion.
    let mut slow_rot = vec![];
    let mut fast_peak: Option<f64> = None;
    let sched = schedule;
    for (i, &(k, v)) in sched.iter().enumerate() {
        let end = sched.get(i + 1).map_or(last, |s| s.0);
        if v == 0.0 || k <= det {
            continue;
        }
        if v.abs() < 0.2 {
            for j in (k + end) / 2..end {
                if let Some(r) = at(j) {
                    slow_rot.push(r.omega_x_deg.hypot(r.omega_y_deg));
                }
            }
        } else {
            for j in k..end {
                if let Some(r) = at(j) {
                    let w = r.omega_x_deg.hypot(r.omega_y_deg);
                    fast_peak = Some(fast_peak.map_or(w, |p| p.max(w)));
                }
            }
        }
    }
    let mut starts: Vec<usize> = sched.iter().map(|s| s.0).filter(|&k| k > det).collect();
    starts.insert(0, det);
    let mut steady = vec![];
    for (i, &k) in starts.iter().enumerate() {
        let end = starts.get(i + 1).copied().unwrap_or(last + 1);
        for r in records.iter().filter(|r| r.iteration >= k + STEADY_AFTER && r.iteration < end) {
            steady.push(r.true_x_px * r.true_x_px + r.true_y_px * r.true_y_px);
        }
    }
    let steady_rms = mean(&steady).map(f64::sqrt);
    let lost = records.iter().any(|r| r.iteration > det && !r.tracking);
    let mut times: Vec<f64> = tracked.iter().map(|r| r.iteration_ms).collect();
    times.sort_by(f64::total_cmp);
    VelocityMetrics {
        steady_rms_px: steady_rms,
        lost,
        max_estimation_error_px: max_err,
        rms_estimation_error_px: rms,
        max_displacement_error_px: max_disp,
        detection_offset_px: offset,
        initial_error_px: initial,
        iterations_to_centre: to_centre,
        iterations_to_centre_estimated: to_centre_estimated,
        overrun_slow_px: mean(&slow_o),
        absorb_slow_iterations: mean(&slow_t),
        overrun_fast_px: mean(&fast_o),
        absorb_fast_iterations: mean(&fast_t),
        rotation_slow_deg_s: mean(&slow_rot),
        rotation_fast_peak_deg_s: fast_peak,
        iteration_ms_median: times.get(times.len() / 2).copied().unwrap_or(f64::NAN),
    }
}

/// The figures of the acceleration run.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct AccelerationMetrics {
    /// Drift of the object's true image position at the end of each stop, from its
    /// position at detection (px).
    pub drift_at_stops_px: Vec<f64>,
    /// Drift of the object's true image position over each stop, from the iteration the
    /// rail starts to brake to the end of the stop (px).
    pub drift_during_stops_px: Vec<f64>,
    /// Distance of the object from the image centre at the end (px): the law does not centre.
    pub final_distance_from_centre_px: f64,
    /// Mean iterations from a speed change until |(a1, a4)| is under
    /// [`SETTLED_PX_S`] for good (until the next change), over the changes that settle.
    pub settle_iterations: Option<f64>,
    /// Speed changes whose |(a1, a4)| is not under [`SETTLED_PX_S`] for the last
    /// [`SETTLED_FOR`] iterations before the next change (a short move ends first).
    pub unsettled_changes: usize,
    /// Largest |estimated − true| centre (px), the position being integrated on the side.
    pub max_estimation_error_px: f64,
    /// Median time of a tracking iteration (ms).
    pub iteration_ms_median: f64,
}

/// |(a1, a4)| under which the acceleration law has brought the object's image velocity
/// back to zero (px/s; 5.5 % of the 90 px/s of a 30 cm/s move at 1 m and 300 px).
pub const SETTLED_PX_S: f64 = 5.0;

/// Iterations |(a1, a4)| must stay under [`SETTLED_PX_S`] before the next change for a change
/// to count as settled (0.5 s at 20 images/s: not a zero crossing).
pub const SETTLED_FOR: usize = 10;

/// The acceleration run's figures, from the same inputs as [`velocity_metrics`].
pub fn acceleration_metrics(
    schedule: &[(usize, f64)],
    records: &[RailRecord],
    detected_at: Option<usize>,
) -> AccelerationMetrics {
    let det = detected_at.unwrap_or(0);
    let last = records.last().map_or(0, |r| r.iteration);
    let at = |k: usize| records.iter().find(|r| r.iteration == k);
    let origin = at(det).map_or((0.0, 0.0), |r| (r.true_x_px, r.true_y_px));
    let sched = schedule;
    let (mut drifts, mut during) = (vec![], vec![]);
    for (i, &(k, v)) in sched.iter().enumerate() {
        let end = sched.get(i + 1).map_or(last, |s| s.0);
        if v == 0.0 && k > det {
            if let (Some(r), Some(b)) = (at(end.min(last)), at(k)) {
                drifts.push((r.true_x_px - origin.0).hypot(r.true_y_px - origin.1));
                during.push((r.true_x_px - b.true_x_px).hypot(r.true_y_px - b.true_y_px));
            }
        }
    }
    let (mut settle, mut unsettled) = (vec![], 0);
    let changes = speed_changes(schedule, det, last);
    for (i, &(k, _, _)) in changes.iter().enumerate() {
        let end = changes.get(i + 1).map_or(last + 1, |c| c.0);
        // Settled for good, not at the first crossing: (a1, a4) swing through zero on the
        // way back (an undershoot of 2-20 px/s follows each peak), and the paper's "back to
        // zero" is where they stay.
        let window: Vec<&RailRecord> =
            records.iter().filter(|r| r.iteration >= k && r.iteration < end).collect();
        let speed = |r: &RailRecord| r.a1_px_s.hypot(r.a4_px_s);
        let since = window.iter().rposition(|r| speed(r) >= SETTLED_PX_S).map_or(0, |p| p + 1);
        if window.len() >= since + SETTLED_FOR {
            settle.push((window[since].iteration - k) as f64);
        } else {
            unsettled += 1;
        }
    }
    let tracked: Vec<&RailRecord> = records.iter().filter(|r| r.tracking).collect();
    let max_err = tracked
        .iter()
        .map(|r| (r.est_x_px - r.true_x_px).hypot(r.est_y_px - r.true_y_px))
        .fold(0.0, f64::max);
    let fin = records.last().map_or(f64::NAN, |r| r.true_x_px.hypot(r.true_y_px));
    let mut times: Vec<f64> = tracked.iter().map(|r| r.iteration_ms).collect();
    times.sort_by(f64::total_cmp);
    AccelerationMetrics {
        drift_at_stops_px: drifts,
        drift_during_stops_px: during,
        final_distance_from_centre_px: fin,
        settle_iterations: mean(&settle),
        unsettled_changes: unsettled,
        max_estimation_error_px: max_err,
        iteration_ms_median: times.get(times.len() / 2).copied().unwrap_or(f64::NAN),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(iteration: usize, a1_px_s: f64) -> RailRecord {
        RailRecord { iteration, a1_px_s, tracking: true, ..Default::default() }
    }

    #[test]
    fn settling_is_counted_where_the_image_velocity_stays_at_zero() {
        // Stop at 10: a peak, a swing through zero at 20, an undershoot of -8 px/s until 29,
        // then quiet. Move at 60 that never settles before the stop at 70. The run ends at 99.
        let schedule = [(1, 0.3), (10, 0.0), (60, 0.3), (70, 0.0)];
        let a1 = |k: usize| match k {
            10..=19 => 30.0 - 3.0 * (k - 10) as f64,
            20..=29 => -8.0,
            60..=69 => 40.0,
            70..=74 => 20.0,
            _ => 1.0,
        };
        let records: Vec<RailRecord> = (1..100).map(|k| record(k, a1(k))).collect();
        let m = acceleration_metrics(&schedule, &records, Some(1));
        // Stop 10: back for good at 30 (the first crossing, at 19, would say 9); stop 70: at 75.
        assert_eq!(m.settle_iterations, Some((20.0 + 5.0) / 2.0));
        assert_eq!(m.unsettled_changes, 1, "the move at 60 ends above 5 px/s");
        // A change followed by fewer than SETTLED_FOR quiet iterations is not settled.
        let short: Vec<RailRecord> = (1..80).map(|k| record(k, a1(k))).collect();
        let m = acceleration_metrics(&schedule, &short, Some(1));
        assert_eq!(m.settle_iterations, Some(20.0));
        assert_eq!(m.unsettled_changes, 2, "5 quiet iterations after 75 are too few");
    }
}
