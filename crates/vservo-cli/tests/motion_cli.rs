//! `vservo motion` end to end: two PNGs of a procedural texture, the second moved by a
//! known translation; the JSON answer must carry it.

use std::path::PathBuf;
use std::process::Command;

use image::GrayImage;

/// A smooth seeded-free texture (sum of a few sinusoids), sampled at `(u - tx, v - ty)`.
fn texture(w: u32, h: u32, tx: f64, ty: f64) -> GrayImage {
    GrayImage::from_fn(w, h, |u, v| {
        let (x, y) = (u as f64 - tx, v as f64 - ty);
        let s = 40.0 * (0.21 * x + 0.07 * y).sin()
            + 30.0 * (0.05 * x - 0.17 * y + 1.0).cos()
            + 20.0 * (0.13 * x + 0.11 * y + 2.0).sin()
            + 15.0 * (0.031 * x + 0.043 * y).sin();
        image::Luma([(128.0 + s).round().clamp(0.0, 255.0) as u8])
    })
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vservo-motion-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn vservo(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_vservo")).args(args).output().expect("run vservo")
}

#[test]
fn motion_json_reports_the_translation() {
    let dir = temp_dir("json");
    let (a, b, wpath) = (dir.join("a.png"), dir.join("b.png"), dir.join("weights.png"));
    texture(160, 120, 0.0, 0.0).save(&a).unwrap();
    texture(160, 120, 2.5, -1.25).save(&b).unwrap();
    let out = vservo(&[
        "motion".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
        "--model".as_ref(),
        "constant".as_ref(),
        "--weights".as_ref(),
        wpath.as_os_str(),
        "--repeat".as_ref(),
        "3".as_ref(),
        "--json".as_ref(),
    ]);
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["model"], "constant");
    let c1 = v["params"]["c1"].as_f64().unwrap();
    let c2 = v["params"]["c2"].as_f64().unwrap();
    assert!((c1 - 2.5).abs() < 0.02 && (c2 + 1.25).abs() < 0.02, "c = ({c1}, {c2})");
    for k in ["a1", "a2", "a3", "a4", "q1", "q2"] {
        assert_eq!(v["params"][k].as_f64(), Some(0.0), "{k}");
    }
    let o = v["origin"].as_array().unwrap();
    assert_eq!((o[0].as_f64(), o[1].as_f64()), (Some(79.5), Some(59.5)));
    assert_eq!(v["converged"], true);
    assert!(v["support_share"].as_f64().unwrap() > 0.8);
    assert!(v["illumination"].as_f64() == Some(0.0));
    let t = &v["time_ms"];
    assert!(t["min"].as_f64().unwrap() <= t["median"].as_f64().unwrap());
    let weights = image::open(&wpath).unwrap().to_luma8();
    assert_eq!(weights.dimensions(), (160, 120));
    // With --origin and the affine model, the parameters are about that origin.
    let out = vservo(&[
        "motion".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
        "--origin".as_ref(),
        "10,20".as_ref(),
        "--illumination".as_ref(),
        "--json".as_ref(),
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["model"], "affine");
    assert_eq!(v["origin"][0].as_f64(), Some(10.0));
    assert!((v["params"]["c1"].as_f64().unwrap() - 2.5).abs() < 0.03);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn motion_refuses_bad_input_with_exit_code_2() {
    let dir = temp_dir("bad");
    let (a, b, c) = (dir.join("a.png"), dir.join("b.png"), dir.join("missing.png"));
    texture(64, 48, 0.0, 0.0).save(&a).unwrap();
    texture(48, 64, 0.0, 0.0).save(&b).unwrap();
    let wrong_size = vservo(&["motion".as_ref(), a.as_os_str(), b.as_os_str()]);
    assert_eq!(wrong_size.status.code(), Some(2), "{}", String::from_utf8_lossy(&wrong_size.stderr));
    let missing = vservo(&["motion".as_ref(), a.as_os_str(), c.as_os_str()]);
    assert_eq!(missing.status.code(), Some(2));
    let bad_origin =
        vservo(&["motion".as_ref(), a.as_os_str(), a.as_os_str(), "--origin".as_ref(), "x".as_ref()]);
    assert_eq!(bad_origin.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).ok();
}
