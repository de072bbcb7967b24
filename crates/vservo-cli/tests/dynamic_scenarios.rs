//! The image-based scenarios of Crétual & Chaumette 1998 run end to end with `--quick`.

use std::path::PathBuf;
use std::process::Command;

fn run(name: &str) -> (PathBuf, serde_json::Value) {
    let out = std::env::temp_dir().join(format!("vservo-dynamic-{name}-{}", std::process::id()));
    let status = Command::new(env!("CARGO_BIN_EXE_vservo"))
        .args(["run", name, "--quick", "--quiet", "--out"])
        .arg(&out)
        .status()
        .expect("vservo runs");
    assert!(status.success(), "vservo run {name} --quick failed");
    let dir = out.join(name);
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    (out, serde_json::from_str(&text).expect("summary is JSON"))
}

#[test]
fn rail_quick_tracks_the_square_from_images() {
    let (out, summary) = run("rail");
    let m = &summary["metrics"];
    // Detected within the first iterations, and the integrated centre stays on the true one.
    assert!(summary["detected_at_iteration"].as_u64().is_some_and(|k| k < 20), "{summary}");
    let err = m["max_estimation_error_px"].as_f64().unwrap();
    assert!(err < 2.0, "estimated centre {err} px from the true one");
    assert!(out.join("rail/rail.csv").exists() && out.join("rail/centre.png").exists());
    std::fs::remove_dir_all(out).unwrap();
}

#[test]
fn rail_acceleration_quick_runs() {
    let (out, summary) = run("rail-acceleration");
    assert_eq!(summary["law"], "acceleration");
    assert!(out.join("rail-acceleration/constant_terms.png").exists());
    std::fs::remove_dir_all(out).unwrap();
}

#[test]
fn align_quick_measures_the_alignment_error() {
    let (out, summary) = run("align");
    let runs = summary["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4, "open and closed loop for each depth error");
    for r in runs {
        // A few steps: the initial centre has barely moved and its estimate agrees.
        let (x, ex) = (r["drift_x_px"].as_f64().unwrap(), r["est_drift_x_px"].as_f64().unwrap());
        assert!((x - ex).abs() < 0.5, "{r}");
    }
    std::fs::remove_dir_all(out).unwrap();
}
