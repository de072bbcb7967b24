//! `vservo eptz` and the electronic pan-tilt loop on generated videos whose truth is known:
//! after settling, the object stays near the view's centre.

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{Matrix3, Vector3};
use vservo::tracking::{InitialRegion, TrackState, TrackerConfig};
use vservo::virtual_camera::{ElectronicPanTilt, ElectronicPanTiltConfig, VirtualPanTiltConfig};
use vservo_video::synthetic::SyntheticVideo;

fn vservo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vservo"))
}

/// A fresh `DIR = $TMP/vservo-NAME-PID` holding `vservo synth-video ARGS --out DIR/video`;
/// returns `(DIR, DIR/video)`.
fn synth_video(name: &str, args: &[&str]) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("vservo-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let video_dir = dir.join("video");
    let status = vservo().arg("synth-video").args(args).arg("--out").arg(&video_dir).output().unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    (dir, video_dir)
}

/// The object's first-frame bounding box from the truth's corners, shrunk by 10 px so it
/// holds the object only.
fn first_region(corners: [(f64, f64); 4]) -> (usize, usize, usize, usize) {
    let xs = corners.map(|c| c.0);
    let ys = corners.map(|c| c.1);
    let (x0, x1) = (xs.iter().cloned().fold(f64::MAX, f64::min), xs.iter().cloned().fold(f64::MIN, f64::max));
    let (y0, y1) = (ys.iter().cloned().fold(f64::MAX, f64::min), ys.iter().cloned().fold(f64::MIN, f64::max));
    let (x0, y0) = ((x0 + 10.0).ceil() as usize, (y0 + 10.0).ceil() as usize);
    let (x1, y1) = ((x1 - 10.0).floor() as usize, (y1 - 10.0).floor() as usize);
    (x0, y0, x1 - x0, y1 - y0)
}

/// |H c_truth − view centre| / view width.
fn offset_share(h: &Matrix3<f64>, centre: (f64, f64), view: (usize, usize)) -> f64 {
    let q = h * Vector3::new(centre.0, centre.1, 1.0);
    let (u, v) = (q.x / q.z, q.y / q.z);
    let (cu, cv) = ((view.0 as f64 - 1.0) / 2.0, (view.1 as f64 - 1.0) / 2.0);
    (u - cu).hypot(v - cv) / view.0 as f64
}

#[test]
fn the_loop_keeps_a_translating_object_centred_in_a_720p_video() {
    let video = SyntheticVideo::preset("translate", 1280, 720, 100, 3, None, None).unwrap();
    let (frames, truth) = video.render().unwrap();
    let (u, v, width, height) = first_region(truth[0].corners);
    let lambda = 2.0;
    let config = ElectronicPanTiltConfig {
        camera: VirtualPanTiltConfig {
            input_size: (1280, 720),
            input_hfov_deg: video.hfov_deg,
            ..VirtualPanTiltConfig::default()
        },
        tracker: TrackerConfig {
            initial_region: Some(InitialRegion::Rectangle { u, v, width, height }),
            nominal_frame_period: Some(1.0 / video.fps),
            ..TrackerConfig::default()
        },
        lambda,
        tracking_level: 0,
    };
    let mut eptz = ElectronicPanTilt::new(config).unwrap();
    let (mut worst, mut first_offset, mut max_pan) = (0.0f64, None, 0.0f64);
    for (i, (frame, row)) in frames.iter().zip(&truth).enumerate() {
        let update = eptz.update(frame, row.time).unwrap();
        assert_eq!(update.track.state, TrackState::Tracking, "frame {i}");
        let share = offset_share(&update.homography, row.centre, (640, 480));
        first_offset.get_or_insert(share);
        max_pan = max_pan.max(update.pan.abs());
        // Settled: 3 / λ after the start (95 % of the exponential decay).
        if row.time >= 3.0 / lambda {
            worst = worst.max(share);
        }
    }
    // The object swings ±282 px (±14° of pan) in the input: the view followed it.
    assert!(max_pan.to_degrees() > 10.0, "max pan {:.1}°", max_pan.to_degrees());
    assert!(
        worst < 0.05,
        "after settling the object is {:.1} % of the view's width off centre",
        100.0 * worst
    );
}

fn read_csv(path: &Path) -> (String, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    (header, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
}

#[test]
fn eptz_writes_the_view_its_homographies_and_a_summary() {
    let (dir, video_dir) =
        synth_video("eptz-cli", &["translate", "--size", "1280x720", "--frames", "75", "--seed", "5"]);
    // frame,time,cx,cy,x1,y1,..,y4,...
    let fields: Vec<Vec<f64>> = std::fs::read_to_string(video_dir.join("truth.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("frame"))
        .map(|l| l.split(',').take(12).map(|x| x.parse().unwrap()).collect())
        .collect();
    let truth: Vec<(f64, (f64, f64))> = fields.iter().map(|f| (f[1], (f[2], f[3]))).collect();
    let f0 = &fields[0];
    let (x, y, w, h) = first_region([(f0[4], f0[5]), (f0[6], f0[7]), (f0[8], f0[9]), (f0[10], f0[11])]);
    let out = dir.join("out");
    let run = vservo()
        .arg("eptz")
        .arg(video_dir.join("video.y4m"))
        .args(["--view", "320x240", "--view-hfov", "30", "--lambda", "2"])
        .args(["--start-box", &format!("{x},{y},{w},{h}")])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let (header, rows) = read_csv(&out.join("eptz.csv"));
    assert_eq!(header, "frame,pan_deg,tilt_deg,view_x,view_y,state,h11,h12,h13,h21,h22,h23,h31,h32,h33");
    assert_eq!(rows.len(), 75);
    for (row, (time, centre)) in rows.iter().zip(&truth) {
        assert_eq!(row.len(), 15);
        assert_eq!(row[5], "tracking");
        let hv: Vec<f64> = row[6..15].iter().map(|x| x.parse().unwrap()).collect();
        let hm = Matrix3::from_row_slice(&hv);
        // view_x, view_y is the tracker's centre through H: near the truth's.
        let (vx, vy): (f64, f64) = (row[3].parse().unwrap(), row[4].parse().unwrap());
        let q = hm * Vector3::new(centre.0, centre.1, 1.0);
        assert!((q.x / q.z - vx).hypot(q.y / q.z - vy) < 3.0, "frame {}: tracker far from truth", row[0]);
        if *time >= 1.5 {
            let share = offset_share(&hm, *centre, (320, 240));
            assert!(share < 0.05, "frame {}: {:.1} % off centre", row[0], 100.0 * share);
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["frames"], 75);
    assert_eq!(summary["tracked"], 75);
    assert_eq!(summary["lost_episodes"], 0);
    assert!(summary["median_offset_share"].as_f64().unwrap() < 0.05);
    assert!(summary["fps"].as_f64().unwrap() > 0.0);
    let video_path = summary["video"].as_str().unwrap();
    let len = std::fs::metadata(video_path).unwrap().len();
    if video_path.ends_with(".y4m") {
        // Header, then 75 frames of "FRAME\n", 320x240 luma and its 4:2:0 chroma.
        assert!(len > 75 * (6 + 320 * 240 * 3 / 2), "{len} bytes");
    } else {
        assert!(video_path.ends_with(".mp4") && len > 1000, "{video_path}: {len} bytes");
    }
    // The overlay: the red cross on the centre eptz.csv reports, every frame.
    let (y4m, exact) = if video_path.ends_with(".y4m") {
        (std::fs::read(video_path).unwrap(), true)
    } else {
        // Through ffmpeg (it wrote the MP4): compressed, so the colours are near, not exact.
        let y4m = out.join("decoded.y4m");
        let status = Command::new("ffmpeg")
            .args(["-loglevel", "error", "-y", "-i", video_path, "-pix_fmt", "yuv420p"])
            .arg(&y4m)
            .status()
            .unwrap();
        assert!(status.success());
        (std::fs::read(&y4m).unwrap(), false)
    };
    let frames = y4m_420_frames(&y4m, 320, 240);
    assert_eq!(frames.len(), 75);
    // The red cross (230, 30, 30): luma 90, and red chroma (Cr > 128) in its 2x2 blocks.
    let red_luma = 90i32;
    for (row, (luma, cr)) in rows.iter().zip(&frames) {
        let (vx, vy): (f64, f64) = (row[3].parse().unwrap(), row[4].parse().unwrap());
        let (cx, cy) = (vx.round() as usize, vy.round() as usize);
        let arm = [(cx, cy), (cx - 3, cy), (cx + 3, cy), (cx, cy - 3), (cx, cy + 3)];
        for (x, y) in arm {
            let l = i32::from(luma[y * 320 + x]);
            let tolerance = if exact { 0 } else { 40 };
            assert!((l - red_luma).abs() <= tolerance, "frame {}: luma {l} at ({x}, {y})", row[0]);
        }
        let red = i32::from(cr[(cy / 2) * 160 + cx / 2]);
        assert!(red > if exact { 150 } else { 140 }, "frame {}: Cr {red} at the centre ({cx}, {cy})", row[0]);
        // 8 pixels off the cross's arms, no red.
        let off = i32::from(cr[((cy + 8) / 2) * 160 + (cx + 8) / 2]);
        assert!(off < 150, "frame {}: Cr {off} beside the cross", row[0]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The frames of a 4:2:0 Y4M stream of `w × h`: each frame's luma and Cr planes.
fn y4m_420_frames(bytes: &[u8], w: usize, h: usize) -> Vec<(Vec<u8>, Vec<u8>)> {
    let header_end = bytes.iter().position(|&b| b == b'\n').unwrap() + 1;
    assert!(std::str::from_utf8(&bytes[..header_end]).unwrap().contains(&format!("W{w} H{h}")));
    let (luma, chroma) = (w * h, w.div_ceil(2) * h.div_ceil(2));
    let mut frames = Vec::new();
    let mut at = header_end;
    while at < bytes.len() {
        // "FRAME" and its parameters, to the line's end.
        at += bytes[at..].iter().position(|&b| b == b'\n').unwrap() + 1;
        let y = bytes[at..at + luma].to_vec();
        let cr = bytes[at + luma + chroma..at + luma + 2 * chroma].to_vec();
        frames.push((y, cr));
        at += luma + 2 * chroma;
    }
    frames
}

#[test]
fn bad_input_exits_with_code_2() {
    let dir = std::env::temp_dir().join(format!("vservo-eptz-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let y4m = dir.join("tiny.y4m");
    std::fs::write(
        &y4m,
        b"YUV4MPEG2 W64 H48 F25:1 Cmono\nFRAME\n"
            .iter()
            .chain(&[100u8; 64 * 48])
            .copied()
            .collect::<Vec<u8>>(),
    )
    .unwrap();
    let cases: Vec<Vec<String>> = vec![
        vec![dir.join("missing.y4m").display().to_string()],
        vec![y4m.display().to_string(), "--start-box".into(), "60,40,10,10".into()],
        vec![y4m.display().to_string(), "--view-hfov".into(), "0".into()],
        vec![y4m.display().to_string(), "--view-hfov".into(), "90".into()],
        vec![y4m.display().to_string(), "--lambda".into(), "-1".into()],
        vec![y4m.display().to_string(), "--start-box".into(), "1,2,3".into()],
    ];
    for args in cases {
        let out = vservo().arg("eptz").args(&args).arg("--out").arg(dir.join("out")).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    }
    // A valid tiny video runs (one frame, nothing to track).
    let out = vservo()
        .arg("eptz")
        .arg(&y4m)
        .args(["--view", "32x24", "--no-video", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A view of 50° in a 60° input reaches ±5° of pan: the `translate` object swings ±14°. While
/// it is beyond the view's reach the CSV says `at_limit` with the view at its limit, and no
/// row says `tracking` with the object's true centre outside the view.
#[test]
fn the_csv_says_at_limit_while_the_object_is_beyond_the_views_reach() {
    let (dir, video_dir) =
        synth_video("eptz-limit", &["translate", "--size", "640x360", "--frames", "100", "--seed", "2"]);
    let fields: Vec<Vec<f64>> = std::fs::read_to_string(video_dir.join("truth.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("frame"))
        .map(|l| l.split(',').take(12).map(|x| x.parse().unwrap()).collect())
        .collect();
    let f0 = &fields[0];
    let (x, y, w, h) = first_region([(f0[4], f0[5]), (f0[6], f0[7]), (f0[8], f0[9]), (f0[10], f0[11])]);
    let out = dir.join("out");
    let run = vservo()
        .arg("eptz")
        .arg(video_dir.join("video.y4m"))
        .args(["--view", "320x160", "--view-hfov", "50", "--no-video", "--quiet"])
        .args(["--start-box", &format!("{x},{y},{w},{h}")])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(run.stderr.is_empty(), "--quiet: {}", String::from_utf8_lossy(&run.stderr));
    let (_, rows) = read_csv(&out.join("eptz.csv"));
    let input_focal = 320.0 / 30f64.to_radians().tan();
    let view_focal = 160.0 / 25f64.to_radians().tan();
    let pan_limit = (320.0 / input_focal).atan() - (160.0 / view_focal).atan();
    let tilt_limit = (180.0 / input_focal).atan() - (80.0 / view_focal).atan();
    let mut at_limit = 0;
    for (row, f) in rows.iter().zip(&fields) {
        let hv: Vec<f64> = row[6..15].iter().map(|x| x.parse().unwrap()).collect();
        let q = Matrix3::from_row_slice(&hv) * Vector3::new(f[2], f[3], 1.0);
        let (u, v) = (q.x / q.z, q.y / q.z);
        let pan: f64 = row[1].parse().unwrap();
        match row[5].as_str() {
            "tracking" => assert!(
                (0.0..320.0).contains(&u) && (0.0..160.0).contains(&v),
                "frame {}: tracking with the object at ({u:.1}, {v:.1}), outside the view",
                row[0]
            ),
            "at_limit" => {
                at_limit += 1;
                let tilt: f64 = row[2].parse().unwrap();
                // At the pan limit, or at the tilt limit (the figure of eight goes ±5.6° up and
                // down, the tilt reaches ±4.9°); the CSV has 6 decimals of degrees.
                let at = |angle: f64, limit: f64| (angle.abs().to_radians() - limit).abs() < 1e-6;
                assert!(
                    at(pan, pan_limit) || at(tilt, tilt_limit),
                    "frame {}: at_limit with pan {pan}°, tilt {tilt}°",
                    row[0]
                );
            }
            other => panic!("frame {}: state {other}", row[0]),
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(at_limit > 10, "{at_limit} rows at the limit");
    assert_eq!(summary["at_limit"], at_limit);
    assert_eq!(summary["tracked"].as_u64().unwrap() as usize + at_limit, 100);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `vservo eptz` on `post` (issue 21) with the settings the preset was made for (a 30° view in a
/// 60° input, the post inside the view at its pan limit), shortened for CI to 320×240 with a
/// 160×120 view, from the true torso box, scored by `vservo score` against the truth: the true
/// centre carried into each frame's view by its `H`.
///
/// On the tracker's input (`--track-level 0`) the torso is kept behind the post: every issue
/// figure holds. On level 1 (eptz's default), as at full size (BENCHMARKS.md, "eptz on post,
/// and track's speed, round 3"), the tracker's support is taken by the post while the walker
/// passes behind it, and the view, following that, waits at its limit while the walker walks
/// away (`at_limit` with the walker within reach): what the view does with what it is given
/// still holds (no `tracking` with the walker outside the view, every `at_limit` at the pan
/// limit, the walker centred whenever the track is on it).
#[test]
fn eptz_on_post_never_says_tracking_with_the_object_outside_the_view() {
    let (dir, video_dir) = synth_video("eptz-post", &["post", "--size", "320x240"]);
    let truth = video_dir.join("truth.csv");
    let fields: Vec<Vec<f64>> = std::fs::read_to_string(&truth)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("frame"))
        .map(|l| l.split(',').take(12).map(|x| x.parse().unwrap()).collect())
        .collect();
    let f0 = &fields[0];
    let xs = [f0[4], f0[6], f0[8], f0[10]];
    let ys = [f0[5], f0[7], f0[9], f0[11]];
    let (x0, y0) = (xs.iter().cloned().fold(f64::MAX, f64::min), ys.iter().cloned().fold(f64::MAX, f64::min));
    let (x1, y1) = (xs.iter().cloned().fold(f64::MIN, f64::max), ys.iter().cloned().fold(f64::MIN, f64::max));
    let (bx, by) = (x0.round(), y0.round());
    let start_box = format!("{bx},{by},{},{}", x1.round() - bx, y1.round() - by);
    // The pan limit: half the input's field less half the view's.
    let pan_limit = 15.0;
    for level in ["0", "1"] {
        let out = dir.join(format!("level{level}"));
        let run = vservo()
            .arg("eptz")
            .arg(video_dir.join("video.y4m"))
            .args(["--hfov", "60", "--view", "160x120", "--view-hfov", "30", "--no-video", "--quiet"])
            .args(["--track-level", level, "--start-box", &start_box, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let (_, rows) = read_csv(&out.join("eptz.csv"));
        for row in rows.iter().filter(|r| r[5] == "at_limit") {
            let pan: f64 = row[1].parse().unwrap();
            assert!(
                (pan.abs() - pan_limit).abs() < 1e-6,
                "level {level}, frame {}: at_limit at pan {pan}°",
                row[0]
            );
        }
        let scored = vservo()
            .arg("score")
            .arg(&truth)
            .arg(out.join("eptz.csv"))
            .args(["--input-size", "320x240", "--hfov", "60", "--view", "160x120", "--view-hfov", "30"])
            .output()
            .unwrap();
        assert!(scored.status.success(), "{}", String::from_utf8_lossy(&scored.stderr));
        let score: serde_json::Value = serde_json::from_slice(&scored.stdout).unwrap();
        let view = &score["view"];
        println!("level {level}: {view}");
        let count = |k: &str| view[k].as_u64().unwrap();
        // The walker goes 0.7 of the width right and back: out of the view's reach for 210 of
        // the 360 frames, out of the view itself (past the image's right edge) for about 90.
        assert_eq!(view["frames"], 360);
        assert!((200..=220).contains(&count("beyond_reach")), "{view}");
        assert!(count("outside_view") >= 80, "{view}");
        assert_eq!(count("tracking_outside_view"), 0, "level {level}: {view}");
        // Beyond reach and in the view, the view waits at its limit and says so; the rest of
        // those frames the walker is behind the post or not yet found again.
        assert!(
            count("beyond_reach_in_view_at_limit") * 2 >= count("beyond_reach_in_view"),
            "level {level}: {view}"
        );
        let on_target = &view["settled_offset_share_on_target"];
        assert!(on_target["count"].as_u64().unwrap() >= 25, "level {level}: {view}");
        assert_eq!(on_target["above_5_percent"], 0, "level {level}: {view}");
        if level == "0" {
            // Within reach and settled, every frame: the walker within 5 % of the view's width
            // of its centre.
            let settled = &view["settled_offset_share"];
            assert!(settled["count"].as_u64().unwrap() >= 100, "{view}");
            assert_eq!(settled["above_5_percent"], 0, "{view}");
            assert_eq!(count("at_limit_within_reach"), 0, "{view}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
