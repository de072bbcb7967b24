//! `vservo run visp-point` end to end: the binary runs the built-in scenario, writes its
//! files, and its summary says it agrees with ViSP's golden trajectory.

use std::path::PathBuf;
use std::process::Command;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vservo-servo-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn run_visp_point_writes_a_summary_that_agrees_with_visp() {
    let out = temp_dir("point");
    let status = Command::new(env!("CARGO_BIN_EXE_vservo"))
        .args(["run", "visp-point", "--quiet", "--out"])
        .arg(&out)
        .output()
        .expect("vservo runs");
    assert!(status.status.success(), "stderr: {}", String::from_utf8_lossy(&status.stderr));
    let dir = out.join("visp-point");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["kind"], "point_servo");
    assert_eq!(summary["iterations"], 100);
    assert!((summary["first_err_sumsq"].as_f64().unwrap() - 0.0125).abs() < 1e-15);
    let last = summary["last_err_sumsq"].as_f64().unwrap();
    assert!((last - 3.000036443e-05).abs() < 1e-6 * 3e-5, "{last}");
    let a = &summary["agreement"];
    assert_eq!(a["agrees"], true);
    assert_eq!(a["compared"], 100);
    assert!(a["max_relative_deviation"].as_f64().unwrap() < 1e-6);
    assert_eq!(summary["clamped_iterations"], 0);
    for f in ["iterations.csv", "error.png", "twist.png", "image.png"] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(dir.join("iterations.csv")).unwrap();
    assert_eq!(csv.lines().count(), 101);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_bad_scenario_file_is_an_input_error_with_its_line() {
    let out = temp_dir("bad");
    std::fs::create_dir_all(&out).unwrap();
    let file = out.join("bad.toml");
    let text = include_str!("../scenarios/visp-point.toml")
        .replace("iterations = 100", "iterations = 100\nlambda = 2");
    std::fs::write(&file, text).unwrap();
    let result = Command::new(env!("CARGO_BIN_EXE_vservo"))
        .args(["run", "--quiet", "--out"])
        .arg(out.join("o"))
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(result.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("lambda") && stderr.contains("line"), "{stderr}");
    let _ = std::fs::remove_dir_all(&out);
}
