//! `vservo follow` closing the loop on loopback: `vservo ptz emulate visca --scene ... --video -`
//! renders what its head sees (an object circling the camera at 0.1 rad/s over a textured
//! wall) and `vservo follow -` tracks it on that stream and turns the head over VISCA over
//! IP. Bounded: the emulator's video has 200 frames (8 s at 25 frames/s), every wait has a
//! deadline, and the processes are killed if they overrun.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

mod support;
use support::{wait, Killed};

fn vservo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vservo"))
}

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/follow/scene.toml")
}

/// The object's angular speed about the camera in the scene file (rad/s).
const OBJECT_RATE: f64 = 0.1;

#[test]
fn follow_keeps_the_emulated_cameras_object_centred_and_stops_the_head() {
    let out = std::env::temp_dir().join(format!("vservo-follow-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let scene = scene();
    let mut emulator = Killed(
        vservo()
            .args([
                "ptz", "emulate", "visca", "--port", "0", "--video", "-", "--frames", "200", "--fps", "25",
            ])
            .arg("--scene")
            .arg(&scene)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    // Its stderr, line by line, on a thread: every read of it below is bounded.
    let (lines_tx, lines) = mpsc::channel::<String>();
    let stderr = emulator.0.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = lines_tx.send(line);
        }
    });
    let first = lines.recv_timeout(Duration::from_secs(20)).expect("the emulator's first line");
    // "listening on 127.0.0.1:PORT (...)"
    let addr = first.split_whitespace().nth(2).unwrap_or_default().to_string();
    assert!(addr.starts_with("127.0.0.1:"), "first line: {first:?}");
    let video = emulator.0.stdout.take().unwrap();
    let mut follow = Killed(
        vservo()
            .args(["follow", "-", "--head", &format!("visca-udp://{addr}"), "--hfov", "60", "--quiet"])
            .args(["--frame-timeout", "10", "--settle", "2"])
            .arg("--out")
            .arg(&out)
            .stdin(Stdio::from(video))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let status = wait(&mut follow, Duration::from_secs(60));
    let mut follow_err = String::new();
    std::io::Read::read_to_string(follow.0.stderr.as_mut().unwrap(), &mut follow_err).unwrap();
    assert!(status.success(), "vservo follow failed: {follow_err}");
    let status = wait(&mut emulator, Duration::from_secs(20));
    let said: Vec<String> = lines.try_iter().collect();
    assert!(status.success(), "the emulator failed: {said:?}");

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let width = summary["width"].as_f64().unwrap();
    assert_eq!(width, 320.0);
    assert!(summary["frames_read"].as_u64().unwrap() >= 190, "{summary}");
    // Detected within the first second and a half, tracked from then on without a loss.
    let detected = summary["detected_at_s"].as_f64().expect("the object was detected");
    assert!(detected < 1.5, "detected at {detected} s");
    assert_eq!(summary["lost_episodes"].as_array().unwrap().len(), 0, "{summary}");
    // After settling (2 s after the detection), within 5 % of the width of the centre.
    let errors = &summary["centre_error_px"];
    assert!(errors["count"].as_u64().unwrap() >= 100, "{summary}");
    let max = errors["max"].as_f64().unwrap();
    assert!(max < 0.05 * width, "centre error up to {max} px ({summary})");
    // The head stopped: by the client at the end, and at rest in the emulator.
    assert_eq!(summary["head"]["stopped"], true, "{summary}");
    let last = said.iter().rev().find(|l| l.contains("moving")).expect("the emulator's last state");
    // "pan P° tilt T°, moving VP°/s VT°/s; ..."
    let words: Vec<&str> = last.split_whitespace().collect();
    let num =
        |w: &str| w.trim_end_matches([',', ';', '°', '/', 's']).trim_end_matches('°').parse::<f64>().unwrap();
    assert_eq!((num(words[5]), num(words[6])), (0.0, 0.0), "{last}");

    // Physics: once settled, the head turns at the object's angular speed about the camera.
    let csv = std::fs::read_to_string(out.join("track.csv")).unwrap();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (t, pan, state) = (col("time_s"), col("pan_deg"), col("state"));
    let settled: Vec<(f64, f64)> = rows
        .map(|r| r.split(',').collect::<Vec<_>>())
        .filter(|r| r[state] == "tracking")
        .map(|r| (r[t].parse::<f64>().unwrap(), r[pan].parse::<f64>().unwrap()))
        .filter(|(time, _)| *time >= detected + 2.0)
        .collect();
    let (first, last) = (settled[0], settled[settled.len() - 1]);
    let rate = (last.1 - first.1).to_radians() / (last.0 - first.0);
    assert!((rate - OBJECT_RATE).abs() < 0.1 * OBJECT_RATE, "head pan rate {rate} rad/s");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_stalled_input_ends_the_run_with_a_clear_error_and_the_head_stopped() {
    // A head, and an input that never sends anything (its pipe held open).
    let mut emulator = Killed(
        vservo()
            .args(["ptz", "emulate", "visca", "--port", "0", "--for", "20"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut line = String::new();
    BufReader::new(emulator.0.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr = line.split_whitespace().nth(2).unwrap_or_default().to_string();
    let out = std::env::temp_dir().join(format!("vservo-follow-stall-{}", std::process::id()));
    let started = Instant::now();
    let mut follow = Killed(
        vservo()
            .args([
                "follow",
                "-",
                "--head",
                &format!("visca-udp://{addr}"),
                "--frame-timeout",
                "1",
                "--quiet",
            ])
            .arg("--out")
            .arg(&out)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let _held_open = follow.0.stdin.take();
    let status = wait(&mut follow, Duration::from_secs(20));
    let mut err = String::new();
    std::io::Read::read_to_string(follow.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(!status.success());
    assert!(err.contains("no frame for 1.0 s from -") && err.contains("the head was stopped"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(10), "took {:?}", started.elapsed());
    let _ = std::fs::remove_dir_all(&out);
}
