//! `vservo render` end to end: the example scene, depth and labels, and bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

fn vservo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vservo"))
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vservo-render-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/example.toml")
}

#[test]
fn renders_the_example_scene_with_depth_and_labels() {
    let dir = out_dir("example");
    let (img, depth, labels) = (dir.join("view.png"), dir.join("depth.png"), dir.join("labels.png"));
    let out = vservo()
        .arg("render")
        .arg(example())
        .args(["--pose", "-0.02,0.01,0,0,0.03,0", "--time", "0.5", "--noise", "1.5", "--seed", "3"])
        .arg("--out")
        .arg(&img)
        .arg("--depth")
        .arg(&depth)
        .arg("--labels")
        .arg(&labels)
        .output()
        .unwrap();
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let view = image::open(&img).unwrap().to_luma8();
    assert_eq!(view.dimensions(), (320, 240));
    let labels = image::open(&labels).unwrap().to_luma8();
    // The target (patch 2) is in the middle, the wall (patch 1) at the corner.
    assert_eq!(labels.get_pixel(160, 120).0[0], 2);
    assert_eq!(labels.get_pixel(3, 3).0[0], 1);
    let depth = image::open(&depth).unwrap().to_luma16();
    let corner = depth.get_pixel(3, 3).0[0];
    // The wall is the plane z = 2 m; the camera is turned by 0.03 rad, so the depth there is within 2.5 %.
    assert!((1950..2050).contains(&corner), "corner depth {corner} mm");
    let centre = depth.get_pixel(160, 120).0[0];
    assert!((900..1100).contains(&centre), "centre depth {centre} mm");
    // Same command, same image: seeded.
    let again = dir.join("again.png");
    let out = vservo()
        .arg("render")
        .arg(example())
        .args(["--pose", "-0.02,0.01,0,0,0.03,0", "--time", "0.5", "--noise", "1.5", "--seed", "3"])
        .arg("--out")
        .arg(&again)
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(image::open(&again).unwrap().to_luma8(), view);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_texture_file_is_an_input_error_naming_the_file() {
    let dir = out_dir("missing");
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        "[camera]\nwidth = 64\nheight = 48\npx = 100.0\n\n[[patch]]\nkind = \"rectangle\"\nwidth = 1.0\nheight = 1.0\n\
         position = [0.0, 0.0, 2.0]\ntexture = { file = \"no-such-texture.png\" }\n",
    )
    .unwrap();
    let out = vservo().arg("render").arg(&scene).arg("--out").arg(dir.join("x.png")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no-such-texture.png"), "stderr: {stderr}");
    assert!(!dir.join("x.png").exists());

    // An unknown key: exit 2 with its line.
    std::fs::write(&scene, "[camera]\nwidth = 64\nheight = 48\npx = 100.0\nfocal = 3\n").unwrap();
    let out = vservo().arg("render").arg(&scene).arg("--out").arg(dir.join("x.png")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("line 5") && stderr.contains("focal"), "stderr: {stderr}");

    // Out of range: the key is named.
    std::fs::write(&scene, "background = 300\n[camera]\nwidth = 64\nheight = 48\npx = 100.0\n").unwrap();
    let out = vservo().arg("render").arg(&scene).arg("--out").arg(dir.join("x.png")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("`background`"));

    // A bad pose on the command line.
    let out = vservo()
        .arg("render")
        .arg(example())
        .args(["--pose", "1,2,3"])
        .arg("--out")
        .arg(dir.join("x.png"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_render_benchmarks_are_registered() {
    let out =
        vservo().args(["bench", "--filter", "render/256", "--seconds", "0.05", "--json"]).output().unwrap();
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> =
        json["benchmarks"].as_array().unwrap().iter().map(|b| b["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["render/256x256"]);
}
