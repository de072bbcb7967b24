//! `vservo track` on generated videos whose truth is known (`vservo synth-video`): the track
//! against the true centre for a translating, a turning and scaling, a partly occluded and a
//! brightening object, a forced loss and its re-detection, bad input, and an input that
//! stalls.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{wait, Killed};

fn vservo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vservo")).args(args).output().expect("the vservo binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vservo-track-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Generates the preset (640×480, 100 frames) and tracks it; returns the output directory.
fn track(preset: &str, extra: &[&str]) -> (PathBuf, PathBuf) {
    let video = temp_dir(&format!("{preset}-video"));
    let out = temp_dir(&format!("{preset}-out"));
    let o = vservo(&["synth-video", preset, "--out", video.to_str().unwrap(), "--frames", "100"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let input = video.join("video.y4m");
    let mut args = vec!["track", input.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"];
    args.extend_from_slice(extra);
    let o = vservo(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (video, out)
}

/// A 160×120 `translate` video of `frames` frames: its directory and the Y4M's bytes.
fn small_video(name: &str, frames: usize) -> (PathBuf, Vec<u8>) {
    let video = temp_dir(name);
    let frames = frames.to_string();
    let dir = video.to_str().unwrap();
    let o = vservo(&["synth-video", "translate", "--out", dir, "--frames", &frames, "--size", "160x120"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(video.join("video.y4m")).unwrap();
    (video, bytes)
}

/// `(frame, x, y)` of the truth.
fn truth(dir: &Path) -> Vec<(usize, f64, f64)> {
    let text = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[2].parse().unwrap(), f[3].parse().unwrap())
        })
        .collect()
}

/// `(frame, state, Some((x, y)) while tracking, reason)` of the track.
type TrackRow = (usize, String, Option<(f64, f64)>, String);

fn track_rows(dir: &Path) -> Vec<TrackRow> {
    let text = std::fs::read_to_string(dir.join("track.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("frame,x,y,state,support_area,support_share,mean_weight,"), "{header}");
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let xy = (!f[1].is_empty()).then(|| (f[1].parse().unwrap(), f[2].parse().unwrap()));
            (f[0].parse().unwrap(), f[3].to_string(), xy, f.last().unwrap().to_string())
        })
        .collect()
}

/// Errors |track - truth| (px) over the tracked frames, sorted.
fn errors(video: &Path, out: &Path) -> Vec<f64> {
    let truth = truth(video);
    let mut e: Vec<f64> = track_rows(out)
        .iter()
        .filter_map(|(k, state, xy, _)| {
            // A detected track confirming its motion reports its centre too, not as tracked.
            let (x, y) = (*xy)?;
            assert!(state == "tracking" || state == "confirming", "{state} with a centre");
            if state != "tracking" {
                return None;
            }
            let (_, tx, ty) = truth[*k];
            Some((x - tx).hypot(y - ty))
        })
        .collect();
    e.sort_by(f64::total_cmp);
    e
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_translating_object_is_followed_within_a_pixel_and_the_run_is_reported() {
    let (video, out) = track("translate", &[]);
    let e = errors(&video, &out);
    assert!(e.len() >= 95, "tracked {} of 100 frames", e.len());
    let median = e[e.len() / 2];
    assert!(median < 1.0, "median error {median} px");
    let s = summary(&out);
    assert_eq!(s["frames_read"], 100);
    assert_eq!(s["lost_episodes"].as_array().unwrap().len(), 0);
    assert!(s["frames_per_second"].as_f64().unwrap() > 0.0);
    let file = s["video"].as_str().expect("an annotated video");
    assert!(out.join(file).metadata().unwrap().len() > 1000, "{file}");
}

#[test]
fn a_turning_and_scaling_object_is_followed_within_two_pixels() {
    let (video, out) = track("turn-scale", &["--no-video"]);
    let e = errors(&video, &out);
    assert!(e.len() >= 95, "tracked {} of 100 frames", e.len());
    assert!(e[e.len() / 2] < 2.0, "median error {} px", e[e.len() / 2]);
}

#[test]
fn the_track_survives_an_occluder_and_a_brightness_ramp() {
    for preset in ["occluded", "ramp"] {
        let (video, out) = track(preset, &["--no-video"]);
        let rows = track_rows(&out);
        assert!(rows.iter().all(|r| r.1 != "lost"), "{preset}: a loss");
        let e = errors(&video, &out);
        assert!(e.len() >= 95, "{preset}: tracked {} of 100 frames", e.len());
        assert!(e[e.len() / 2] < 1.0, "{preset}: median error {} px", e[e.len() / 2]);
    }
}

#[test]
fn a_jump_is_a_loss_with_its_reason_and_the_object_is_found_again() {
    let (video, out) = track("jump", &["--no-video"]);
    let rows = track_rows(&out);
    let lost: Vec<&TrackRow> = rows.iter().filter(|r| r.1 == "lost").collect();
    assert_eq!(lost.len(), 1, "one loss: {lost:?}");
    assert_eq!(lost[0].0, 50, "at the jump");
    assert!(!lost[0].3.is_empty(), "with its reason");
    let again = rows.iter().find(|r| r.0 > 50 && r.1 == "tracking").expect("found again").0;
    assert!(again <= 56, "re-detected at frame {again}");
    let s = summary(&out);
    assert_eq!(s["lost_episodes"][0]["frame"], 50);
    let e = errors(&video, &out);
    assert!(e[e.len() / 2] < 1.0, "median error {} px", e[e.len() / 2]);
}

#[test]
fn a_truncated_video_keeps_its_complete_frames_and_garbage_is_an_input_error() {
    let (video, bytes) = small_video("truncated-video", 12);
    let cut = video.join("cut.y4m");
    std::fs::write(&cut, &bytes[..bytes.len() - 5000]).unwrap();
    let out = temp_dir("truncated-out");
    let o = vservo(&["track", cut.to_str().unwrap(), "--out", out.to_str().unwrap(), "--no-video"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("warning") && stderr.contains("frame"), "{stderr}");
    let s = summary(&out);
    assert!(s["input_error"].is_string());
    assert_eq!(s["frames_read"], 11, "the complete frames before the cut");
    let junk = video.join("junk.y4m");
    std::fs::write(&junk, b"YUV4MPEG2 W160 H120 F25:1 Cunknown\nFRAME\n").unwrap();
    let o = vservo(&["track", junk.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    let o = vservo(&["track", cut.to_str().unwrap(), "--out", out.to_str().unwrap(), "--roi", "150,0,40,40"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "a window outside the frames: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Runs `vservo ARGS --frame-timeout 1` on a pipe that sends `bytes` and then nothing while
/// it is held open; returns the exit status, stderr and how long the command took.
fn on_a_stalled_pipe(args: &[&str], bytes: &[u8]) -> (std::process::ExitStatus, String, Duration) {
    let started = Instant::now();
    let mut child = Killed(
        Command::new(env!("CARGO_BIN_EXE_vservo"))
            .args(args)
            .args(["--frame-timeout", "1"])
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the vservo binary runs"),
    );
    let mut stdin = child.0.stdin.take().unwrap();
    stdin.write_all(bytes).unwrap();
    stdin.flush().unwrap();
    // The pipe stays open (`stdin` lives to the end): only the timeout can end the wait.
    let status = wait(&mut child, Duration::from_secs(20));
    let mut err = String::new();
    std::io::Read::read_to_string(child.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    drop(stdin);
    (status, err, started.elapsed())
}

#[test]
fn a_stalled_input_ends_the_run_within_the_frame_timeout() {
    let (video, bytes) = small_video("stalled-video", 8);
    // The header and the first 5 frames, then silence.
    let header = bytes.iter().position(|&b| b == b'\n').unwrap() + 1;
    let sent = &bytes[..header + 5 * (6 + 160 * 120)];
    let out = temp_dir("stalled-out");
    let (status, err, took) =
        on_a_stalled_pipe(&["track", "-", "--quiet", "--no-video", "--out", out.to_str().unwrap()], sent);
    // track keeps what came: the run ends, reported, with the frames before the stall.
    assert!(status.success(), "{err}");
    assert!(err.contains("no frame for 1.0 s from -"), "{err}");
    assert!(took < Duration::from_secs(10), "took {took:?}");
    let s = summary(&out);
    assert_eq!(s["frames_read"], 5);
    assert_eq!(s["input_error"], "no frame for 1.0 s from -");
    // eptz: a stall is an input error; so is a pipe that never sends its header.
    let (status, err, took) =
        on_a_stalled_pipe(&["eptz", "-", "--no-video", "--out", out.to_str().unwrap()], sent);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("no frame for 1.0 s from -") && took < Duration::from_secs(10), "{err} ({took:?})");
    let (status, err, _) =
        on_a_stalled_pipe(&["track", "-", "--quiet", "--no-video", "--out", out.to_str().unwrap()], b"");
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("-: no frame for 1.0 s from -"), "{err}");
    let _ = std::fs::remove_dir_all(&video);
    let _ = std::fs::remove_dir_all(&out);
}

/// The flags `track`, `eptz` and `follow` share, each with a value that is not its default.
const SHARED: [&str; 19] = [
    "-q",
    "--roi",
    "1,2,30,40",
    "--start",
    "3",
    "--no-growth",
    "--model",
    "constant",
    "--fps",
    "12.5",
    "--frame-timeout",
    "4",
    "--hfov",
    "70",
    "--camera",
    "cam.yaml",
    "--topic",
    "/camera/image",
    "--quiet",
];

#[test]
fn track_eptz_and_follow_take_the_same_input_and_tracker_flags() {
    use clap::{Args, Command, FromArgMatches};
    use vservo_cli::args::{InputArgs, ModelChoice, TrackerArgs};
    use vservo_cli::cmd::{eptz::EptzArgs, follow::FollowArgs, track::TrackArgs};
    let commands = [
        ("track", TrackArgs::augment_args(Command::new("track")), vec!["in.y4m", "--out", "o"]),
        ("eptz", EptzArgs::augment_args(Command::new("eptz")), vec!["in.y4m", "--out", "o"]),
        (
            "follow",
            FollowArgs::augment_args(Command::new("follow")),
            vec!["in.y4m", "--head", "visca-udp://h:1"],
        ),
    ];
    let mut helps = Vec::new();
    for (name, command, own) in commands {
        // `-q` and `--quiet` both given: a flag, not a count.
        let words = std::iter::once(name)
            .chain(own.iter().copied())
            .chain(SHARED.iter().copied().filter(|w| *w != "-q"));
        let m = command.clone().try_get_matches_from(words).unwrap_or_else(|e| panic!("{name}: {e}"));
        let input = InputArgs::from_arg_matches(&m).unwrap();
        let tracker = TrackerArgs::from_arg_matches(&m).unwrap();
        assert!(input.quiet && tracker.no_growth, "{name}");
        assert_eq!(
            (input.roi, input.start, input.fps, input.frame_timeout),
            (Some((1, 2, 30, 40)), 3, Some(12.5), Some(4.0))
        );
        assert_eq!(input.hfov, 70.0, "{name}");
        assert_eq!(input.camera.as_deref(), Some(Path::new("cam.yaml")), "{name}");
        assert_eq!(input.topic.as_deref(), Some("/camera/image"), "{name}");
        assert_eq!(tracker.model, ModelChoice::Constant, "{name}");
        let short = command.clone().try_get_matches_from([name].iter().chain(&own).chain(&[
            "-q",
            "--start-box",
            "5,6,7,8",
        ]));
        let m = short.unwrap_or_else(|e| panic!("{name}: {e}"));
        let input = InputArgs::from_arg_matches(&m).unwrap();
        assert!(input.quiet && input.start_box == Some((5, 6, 7, 8)), "{name}");
        // --roi and --start-box say two different things of the first frame.
        let both = [name]
            .iter()
            .chain(&own)
            .chain(&["--roi", "1,2,3,4", "--start-box", "5,6,7,8"])
            .copied()
            .collect::<Vec<_>>();
        assert!(command.clone().try_get_matches_from(both).is_err(), "{name}");
        // The same help line for each shared flag.
        let mut command = command;
        let help = command.render_long_help().to_string();
        let lines: Vec<String> = [
            "--roi",
            "--start-box",
            "--start <",
            "--fps",
            "--frame-timeout",
            "--hfov",
            "--camera",
            "--topic",
            "--quiet",
            "--model",
            "--no-growth",
        ]
        .iter()
        .map(|flag| {
            let at = help.find(flag).unwrap_or_else(|| panic!("{name}: no {flag} in {help}"));
            // The flag's paragraph: up to the next blank line.
            let rest = &help[at..];
            rest[..rest.find("\n\n").unwrap_or(rest.len())].to_string()
        })
        .collect();
        helps.push((name, lines));
    }
    for (name, lines) in &helps[1..] {
        assert_eq!(lines, &helps[0].1, "{name}'s help of the shared flags differs from track's");
    }
}

#[test]
fn calibration_and_topic_flags_say_what_is_wrong() {
    let (video, _) = small_video("reserved-flags", 3);
    let input = video.join("video.y4m");
    let cases = [
        // track and eptz read calibration files: a missing one is named.
        ("track", "--camera", "no-such-cam.yaml", "--camera"),
        // A topic only means something in a recording.
        ("track", "--topic", "/image", "is not a recording"),
        ("eptz", "--topic", "/image", "is not a recording"),
        // eptz reads calibration files too.
        ("eptz", "--camera", "no-such-cam.yaml", "--camera"),
    ];
    for (command, flag, value, expected) in cases {
        let out = temp_dir(&format!("reserved-{command}"));
        let o = vservo(&[command, input.to_str().unwrap(), "--out", out.to_str().unwrap(), flag, value]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{command} {flag}: {stderr}");
        assert!(stderr.contains(expected), "{command} {flag}: {stderr}");
    }
    std::fs::remove_dir_all(&video).unwrap();
}

/// `eptz` takes `--camera` (a ROS camera_info YAML, plumb_bob and equidistant): it runs
/// through the lens and says which calibration it used.
#[test]
fn eptz_takes_a_calibration_file() {
    let (video, _) = small_video("eptz-camera", 12);
    let input = video.join("video.y4m");
    for (model, cols, d) in
        [("plumb_bob", 5, "[-0.2, 0.05, 0.0, 0.0, 0.0]"), ("equidistant", 4, "[-0.01, 0.002, 0.0, 0.0]")]
    {
        let yaml = video.join(format!("{model}.yaml"));
        std::fs::write(
            &yaml,
            format!(
                "image_width: 160\nimage_height: 120\ncamera_name: test\ncamera_matrix:\n  rows: 3\n  cols: 3\n  \
                 data: [140.0, 0.0, 79.5, 0.0, 140.0, 59.5, 0.0, 0.0, 1.0]\ndistortion_model: {model}\n\
                 distortion_coefficients:\n  rows: 1\n  cols: {cols}\n  data: {d}\n"
            ),
        )
        .unwrap();
        let out = temp_dir(&format!("eptz-camera-{model}"));
        let o = vservo(&[
            "eptz",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--view",
            "64x48",
            "--view-hfov",
            "20",
            "--no-video",
            "-q",
            "--camera",
            yaml.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{model}: {}", String::from_utf8_lossy(&o.stderr));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["frames"], 12, "{summary}");
        assert_eq!(summary["camera"]["distortion_model"], model, "{summary}");
        assert_eq!(summary["camera"]["fx"], 140.0, "{summary}");
        let _ = std::fs::remove_dir_all(&out);
    }
    std::fs::remove_dir_all(&video).unwrap();
}

/// The first frame where the torso is wholly in the image and seen, and its torso box there
/// (the bounding box of its corners, whole pixels), as scripts/peers/tracker_presets.py takes them.
fn start_and_box(video: &Path) -> (usize, [usize; 4]) {
    let text = std::fs::read_to_string(video.join("truth.csv")).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name}"));
    let (x1, y1, seen, in_image) = (col("x1"), col("y1"), col("visible_share"), col("in_image_share"));
    for (k, line) in lines.enumerate() {
        let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect();
        if f[seen] >= 0.999 && f[in_image] >= 0.999 {
            let xs: Vec<f64> = (0..4).map(|i| f[x1 + 2 * i]).collect();
            let ys: Vec<f64> = (0..4).map(|i| f[y1 + 2 * i]).collect();
            let lo = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            // As scripts/peers/opencv_trackers.py's int_box: the corner rounded, the far edge kept.
            let (u, v) = (lo(&xs).round(), lo(&ys).round());
            let b = [u as usize, v as usize, (hi(&xs).round() - u) as usize, (hi(&ys).round() - v) as usize];
            return (k, b);
        }
    }
    panic!("the torso is never wholly in view");
}

/// `vservo score`'s figures of a hard preset (its frames at `size`) tracked from frame S, from
/// the true torso box (`box_start`) or from detection.
fn hard_preset_score(preset: &str, size: &str, box_start: bool) -> serde_json::Value {
    let tag = if box_start { "box" } else { "detect" };
    let video = temp_dir(&format!("hard-{preset}-{tag}-video"));
    let out = temp_dir(&format!("hard-{preset}-{tag}-out"));
    let dir = video.to_str().unwrap();
    let o = vservo(&["synth-video", preset, "--out", dir, "--size", size]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (start, [u, v, w, h]) = start_and_box(&video);
    let start_arg = start.to_string();
    let input = video.join("video.y4m");
    let boxed = format!("{u},{v},{w},{h}");
    let mut args = vec!["track", input.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"];
    args.extend(["--no-video", "--start", &start_arg]);
    if box_start {
        args.extend(["--start-box", &boxed]);
    }
    let o = vservo(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let truth = video.join("truth.csv");
    let track = out.join("track.csv");
    let o = vservo(&["score", truth.to_str().unwrap(), track.to_str().unwrap(), "--from", &start_arg]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let _ = std::fs::remove_dir_all(&video);
    let _ = std::fs::remove_dir_all(&out);
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Prints and returns `(on target, in sight, false, median error)` of a score.
fn hard_figures(label: &str, s: &serde_json::Value) -> (u64, u64, u64, f64) {
    let figures = (
        s["on_target"].as_u64().unwrap(),
        s["in_sight_frames"].as_u64().unwrap(),
        s["false_tracking"].as_u64().unwrap(),
        s["centre_error_median"].as_f64().unwrap_or(f64::NAN),
    );
    eprintln!(
        "{label}: on target {} of {} in sight, false {}, median error {:.2} px",
        figures.0, figures.1, figures.2, figures.3
    );
    figures
}

/// Issue 21's hard presets at a quarter of their pixels (320×240, for CI time; their full
/// frame counts), tracked by the commands' one configuration from the true torso box and from
/// detection. The full-size figures against OpenCV's CSRT are in BENCHMARKS.md ("Tracker",
/// `scripts/peers/tracker_presets.py`).
///
/// Per preset: on-target frames at least, false frames at most and median error at most (px)
/// from the true box; on-target frames at least and false frames at most from detection. Where
/// the target of at most 1 % false frames is met (`walker` from the box and from
/// detection: 0 false frames) it is asserted (3 frames: 1 % of 360, rounded down); elsewhere
/// the bounds are the figures measured with this configuration (2026-12-22, round 4: as round
/// 3b — the motion gate judged over the fit's innovation noise, no occluded loss, the template
/// learnt from every frame, the motion's extrapolation on — with a track the tracker starts
/// itself confirmed by its own motion, and a track taken back starting from the lost track's
/// robust scales; the test's own build) with a few frames' margin, so that a regression fails.
/// Measured at this size: walker 360 / 0 / 1.10 px and 355 / 0, crossing 153 / 118 / 0.59 px
/// and 264 / 10, post 218 / 9 / 2.47 px and 124 / 125, enter 259 / 0 / 1.34 px and 256 / 0 (on
/// target / false / median error from the box, on target / false from detection). Against
/// round 3b (walker 358 / 0, crossing 174 / 105 and 276 / 10, post 220 / 15 and 129 / 131,
/// enter 260 / 5 and 259 / 4) the on-target frames fell by 1–21: the first frames of a
/// detected or taken-back track are `confirming`, not claimed, so the on-target bounds are
/// looser by as much. The false frames fell, but for `crossing` from the box (105 → 118; 97
/// with the confirmation alone): a track taken back with the lost track's usual scale is not
/// lost at once by a jump of its scale, which on `vtest.avi` took the lost episodes from 35 to
/// 20 (BENCHMARKS.md, "Tracker, round 4"); its bound is looser by as much. The occluded loss
/// of round 3 (crossing 277 / 1 from the box, post 232 / 12 from detection) is off in the video
/// configuration: on the real clip `vtest.avi` it lost people who were not hidden
/// (BENCHMARKS.md "Tracker, round 3"). Not met: ≤ 1 % false frames on `crossing` (the second
/// walker takes the track from the box) and `post` (the support stays on the post).
const HARD_BOUNDS: &[(&str, u64, u64, f64, u64, u64)] = &[
    ("walker", 358, 3, 1.5, 353, 3),
    ("crossing", 150, 121, 1.0, 261, 13),
    ("post", 215, 12, 2.6, 121, 128),
    ("enter", 256, 3, 1.5, 253, 3),
];

#[test]
fn the_hard_presets_keep_their_object_from_the_box_and_from_detection() {
    for &(preset, min_on_box, max_false_box, max_error_box, min_on_detect, max_false_detect) in HARD_BOUNDS {
        let s = hard_preset_score(preset, "320x240", true);
        let (on, _, false_frames, error) = hard_figures(&format!("{preset}, true box"), &s);
        assert!(on >= min_on_box, "{preset}, true box: on target {on} < {min_on_box}");
        assert!(false_frames <= max_false_box, "{preset}, true box: {false_frames} false frames");
        assert!(error <= max_error_box, "{preset}, true box: median error {error} px");
        let s = hard_preset_score(preset, "320x240", false);
        let (on, _, false_frames, _) = hard_figures(&format!("{preset}, detection"), &s);
        assert!(on >= min_on_detect, "{preset}, detection: on target {on} < {min_on_detect}");
        assert!(false_frames <= max_false_detect, "{preset}, detection: {false_frames} false frames");
    }
}
