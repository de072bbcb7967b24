//! `vservo run triangle` end to end: the binary, its files and summary.json's shape (`--quick`),
//! and the default run's calibration rows within the Gaussian's bands.

use std::process::Command;

#[test]
fn quick_triangle_run_writes_its_summary() {
    let dir = std::env::temp_dir().join(format!("vservo-triangle-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_vservo"))
        .args(["run", "triangle", "--quick", "--quiet", "--runs", "2", "--seed", "3", "--out"])
        .arg(&dir)
        .output()
        .expect("the binary runs");
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("MSE none"), "{stdout}");
    let text = std::fs::read_to_string(dir.join("triangle/summary.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["scenario"], "triangle");
    assert_eq!(v["runs"], 2);
    let conditions = v["conditions"].as_array().unwrap();
    let names: Vec<&str> = conditions.iter().map(|c| c["name"].as_str().unwrap()).collect();
    for n in ["none", "distance", "distance_motion", "oracle"] {
        assert!(names.contains(&n), "{names:?}");
    }
    for c in conditions {
        assert_eq!(c["mse"].as_array().unwrap().len(), 2);
        assert_eq!(c["lost"], 0);
        assert!(c["depth_rel_error_median"].is_number());
        // The calibration figures: coverage shares ordered 1σ ≤ 2σ ≤ 3σ, z RMS and σ/Z.
        let share = |k: &str| c[k].as_f64().unwrap();
        let (w1, w2, w3) =
            (share("depth_within_1sigma"), share("depth_within_2sigma"), share("depth_within_3sigma"));
        assert!((0.0..=1.0).contains(&w1) && w1 <= w2 && w2 <= w3 && w3 <= 1.0, "{c}");
        assert!(share("depth_z_rms") >= 0.0 && share("depth_sigma_over_z_median") > 0.0, "{c}");
    }
    // Table 1's order, the paper's shape.
    let mse = |i: usize| conditions[i]["mse_median"].as_f64().unwrap();
    assert!(mse(0) > mse(1) && mse(1) > mse(2) && mse(2) >= mse(3));
    assert!(dir.join("triangle/distance_motion.csv").exists());
    assert!(dir.join("triangle/image_path.png").exists() && dir.join("triangle/image_path.svg").exists());
    let reliability = dir.join("triangle/depth_reliability");
    assert!(reliability.with_extension("png").exists() && reliability.with_extension("svg").exists());
    let stdout_has = |label: &str| stdout.contains(label);
    // No Gaussian beside them.
    assert!(!stdout.contains("0.6827"), "{stdout}");
    // Quick: the calibration of Table 1's two seeds alone, which says it is no test.
    assert_eq!(v["calibration_seeds"], 2);
    let few = "pooled over 2 seeds from 3, k >= 100: too few seeds for a calibration test";
    for label in [
        "MSE none (median of 2 seeds from 3)".to_string(),
        format!("depth within 1σ distance ({few})"),
        format!("depth z RMS none ({few})"),
        format!("depth σ/Z median oracle ({few})"),
    ] {
        assert!(stdout_has(&label), "{label} missing from {stdout}");
    }
    // A bad flag is an input error (exit code 2).
    let bad = Command::new(env!("CARGO_BIN_EXE_vservo"))
        .args(["run", "triangle", "--quiet", "--image-noise", "-1", "--out"])
        .arg(dir.join("bad"))
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The default `vservo run triangle` (what `vservo run` runs first, and the README's main
/// command): each condition's depth calibration, as its own summary.json reports it, within
/// the Gaussian's target bands: 1σ in 0.60-0.80, 2σ in 0.93-0.985, z RMS in 0.7-1.4. Table 1's
/// MSE is the paper's seed's (seed 1) and says so. 100 seeds × 5 conditions and the figures:
/// 18 s of CPU in the test profile (measured), spread over the cores.
#[test]
fn default_triangle_run_reports_calibrated_depth() {
    let dir = std::env::temp_dir().join(format!("vservo-triangle-default-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_vservo"))
        .args(["run", "triangle", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .expect("the binary runs");
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let all: serde_json::Value = serde_json::from_str(&text).unwrap();
    let triangle = &all["scenarios"][0];
    assert_eq!(triangle["name"], "triangle");
    let v = &triangle["summary"];
    assert_eq!(
        (v["runs"].as_u64(), v["seed"].as_u64(), v["calibration_seeds"].as_u64()),
        (Some(1), Some(1), Some(100))
    );
    let conditions = v["conditions"].as_array().unwrap();
    assert_eq!(conditions.len(), 5, "the four of Table 1 and distance_motion_active");
    for c in conditions {
        let f = |k: &str| c[k].as_f64().unwrap_or(f64::NAN);
        let (one, two, z) = (f("depth_within_1sigma"), f("depth_within_2sigma"), f("depth_z_rms"));
        assert!((0.60..=0.80).contains(&one), "{}: within 1σ {one}", c["name"]);
        assert!((0.93..=0.985).contains(&two), "{}: within 2σ {two}", c["name"]);
        assert!((0.7..=1.4).contains(&z), "{}: z RMS {z}", c["name"]);
        assert_eq!(c["mse"].as_array().unwrap().len(), 1, "Table 1: seed 1 alone");
    }
    // The table's rows say what they are computed over, and the reference column is the
    // Gaussian's where the row is pooled.
    let metrics = triangle["metrics"].as_array().unwrap();
    let label = |m: &serde_json::Value| m["label"].as_str().unwrap().to_string();
    for m in metrics {
        let l = label(m);
        if l.starts_with("depth within") || l.starts_with("depth z RMS") {
            assert!(l.ends_with("(pooled over 100 seeds from 1, k >= 100)"), "{l}");
        }
        if l.starts_with("MSE ") || l.starts_with("ratio ") {
            assert!(l.ends_with("(seed 1)"), "{l}");
        }
    }
    assert!(metrics.iter().any(|m| label(m) == "MSE none (seed 1)" && m["paper"] == "0.0877"), "{metrics:?}");
    let within_1 = "depth within 1σ none (pooled over 100 seeds from 1, k >= 100)";
    assert!(metrics.iter().any(|m| label(m) == within_1 && m["paper"] == "0.6827"), "{metrics:?}");
    let report = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(report.contains("Depth reliability (pooled over 100 seeds from 1, k &gt;= 100)"));
    let _ = std::fs::remove_dir_all(&dir);
}
