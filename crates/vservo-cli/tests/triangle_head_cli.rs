//! `vservo run triangle --head URL` against the library emulator on 127.0.0.1: the triangle
//! (shortened to 30 samples, 1.5 s a condition) over VISCA over IP and over Pelco-D on TCP;
//! the summary and CSV carry the head; a bad or unreachable head is a clear error, no hang.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use vservo_ptz::{EmulatedProtocol, Emulator, EmulatorConfig, SpeedTable};

fn vservo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vservo"))
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vservo-triangle-head-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The built-in triangle, 30 samples, without the active-depth run.
fn short_scenario(dir: &Path) -> PathBuf {
    let text = include_str!("../scenarios/triangle.toml")
        .replace("samples = 600", "samples = 30")
        .replace("enabled = true", "enabled = false");
    let path = dir.join("triangle.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn run(scenario: &Path, out: &Path, head: &str) -> Output {
    vservo()
        .args(["run", "-q", "--json"])
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .args(["--head", head])
        .output()
        .unwrap()
}

fn over(protocol: EmulatedProtocol, scheme: &str, table: &str) {
    let dir = temp(scheme);
    let camera = Emulator::start(EmulatorConfig::new(protocol, SpeedTable::load(table).unwrap())).unwrap();
    let url = format!("{scheme}://{}?table={table}", camera.local_addr());
    let started = Instant::now();
    let o = run(&short_scenario(&dir), &dir.join("out"), &url);
    assert!(o.status.success(), "{url}: {}", String::from_utf8_lossy(&o.stderr));
    // Four conditions of 1.5 s, the turns to the initial joints, the start: bounded.
    assert!(started.elapsed() < Duration::from_secs(60), "{:?}", started.elapsed());
    let text = std::fs::read_to_string(dir.join("out/triangle/summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    let head = &summary["head"];
    assert_eq!(head["url"], url.as_str());
    assert_eq!(head["sample_period"], 0.05);
    for (c, h) in summary["conditions"].as_array().unwrap().iter().zip(head["conditions"].as_array().unwrap())
    {
        assert_eq!(c["lost"], 0, "{url}: {c}");
        assert_eq!(c["name"], h["name"]);
        // Paced: the median period is the sample period (to the sleep's 5 ms), the steps
        // took less than a period, and the speed steps did act.
        let period = h["period_median_ms"].as_f64().unwrap();
        assert!((period - 50.0).abs() < 5.0, "{url}: {h}");
        assert!(h["latency_median_ms"].as_f64().unwrap() < 50.0, "{url}: {h}");
        assert!(h["quantization_rms"].as_f64().unwrap() > 0.0, "{url}: {h}");
        assert_eq!(h["watchdog_stops"], 0, "{url}: {h}");
    }
    let csv = std::fs::read_to_string(dir.join("out/triangle/distance_motion_head.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(lines.next().unwrap().starts_with("k,head,started_s,latency_ms,q1_rate_commanded"));
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 30);
    assert!(rows.iter().all(|r| r.split(',').nth(1) == Some(url.as_str())), "{}", rows[0]);
    // The camera was left at rest (within its deceleration from the last rate).
    let deadline = Instant::now() + Duration::from_secs(2);
    while camera.state().pan_velocity != 0.0 || camera.state().tilt_velocity != 0.0 {
        assert!(Instant::now() < deadline, "{url}: still moving: {:?}", camera.state());
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_triangle_runs_over_visca_ip() {
    over(EmulatedProtocol::ViscaUdp, "visca-udp", "emulated-triangle-visca");
}

#[test]
fn the_triangle_runs_over_pelco_d_tcp() {
    over(EmulatedProtocol::PelcoTcp, "pelco-d-tcp", "emulated-triangle-pelco-d");
}

#[test]
fn a_bad_or_unreachable_head_is_a_clear_error() {
    let dir = temp("bad");
    let scenario = short_scenario(&dir);
    let o = run(&scenario, &dir.join("out"), "visca-udp://127.0.0.1:1?table=nonsense");
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nonsense"));
    let o = run(&scenario, &dir.join("out"), "ftp://127.0.0.1:1");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("ftp://127.0.0.1:1"));
    // A port nobody answers on: the retries run out (4 x 300 ms), then an error naming it.
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let url = format!("visca-udp://127.0.0.1:{port}");
    let started = Instant::now();
    let o = run(&scenario, &dir.join("out"), &url);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains(&url), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(started.elapsed() < Duration::from_secs(20), "{:?}", started.elapsed());
    // --head is for the triangle only.
    let o = vservo()
        .args(["run", "visp-point", "--head", &url])
        .arg("--out")
        .arg(dir.join("o2"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

#[cfg(unix)]
#[test]
fn ctrl_c_stops_the_head_and_ends_the_run() {
    let dir = temp("interrupt");
    // The emulator's own watchdog off: only the client's stop can bring the head to rest.
    let mut config =
        EmulatorConfig::new(EmulatedProtocol::ViscaUdp, SpeedTable::load("emulated-triangle-visca").unwrap());
    config.watchdog = None;
    let camera = Emulator::start(config).unwrap();
    let url = format!("visca-udp://{}?table=emulated-triangle-visca", camera.local_addr());
    // The whole triangle (600 samples, 30 s a condition): interrupted long before its end.
    let scenario = dir.join("triangle.toml");
    std::fs::write(&scenario, include_str!("../scenarios/triangle.toml")).unwrap();
    let mut child = vservo()
        .args(["run", "-q"])
        .arg(&scenario)
        .arg("--out")
        .arg(dir.join("out"))
        .args(["--head", &url])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the head moves, and 2 s more (its turn to the initial joints takes under
    // 1 s: the run drives it by then), then Ctrl-C.
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut moving_since = None;
    while moving_since.is_none_or(|t: Instant| t.elapsed() < Duration::from_secs(2)) {
        assert!(Instant::now() < deadline, "the run never drove the head");
        let s = camera.state();
        if moving_since.is_none() && (s.pan_velocity != 0.0 || s.tilt_velocity != 0.0) {
            moving_since = Some(Instant::now());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let status = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let started = Instant::now();
    let exit = loop {
        if let Some(exit) = child.try_wait().unwrap() {
            break exit;
        }
        assert!(started.elapsed() < Duration::from_secs(5), "the run did not end after Ctrl-C");
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    assert_eq!(exit.code(), Some(1), "{stderr}");
    assert!(stderr.contains("interrupted (Ctrl-C); the head was stopped"), "{stderr}");
    let deadline = Instant::now() + Duration::from_secs(2);
    while camera.state().pan_velocity != 0.0 || camera.state().tilt_velocity != 0.0 {
        assert!(Instant::now() < deadline, "still moving: {:?}", camera.state());
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = std::fs::remove_dir_all(&dir);
}
