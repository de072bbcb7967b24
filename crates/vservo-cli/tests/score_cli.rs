//! `vservo synth-video` writes the scene presets' truth columns, and `vservo score` gives the
//! known figures for hand-made tracks on it: a perfect one, one off by a known offset, one
//! that claims the object while it is out of sight.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn vservo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vservo")).args(args).output().expect("the vservo binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vservo-score-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// (frame, cx, cy, in_sight) of each truth row, by column name.
fn truth(dir: &Path) -> Vec<(usize, f64, f64, bool)> {
    let text = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap_or_else(|| panic!("no {name}"));
    let (cx, cy, sight) = (col("cx"), col("cy"), col("in_sight"));
    col("d_x4");
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), header.len(), "{l}");
            (f[0].parse().unwrap(), f[cx].parse().unwrap(), f[cy].parse().unwrap(), f[sight] == "1")
        })
        .collect()
}

fn score(dir: &Path, track: &str) -> serde_json::Value {
    let path = dir.join("track.csv");
    std::fs::write(&path, track).unwrap();
    let out = vservo(&["score", dir.join("truth.csv").to_str().unwrap(), path.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn hand_made_tracks_on_the_enter_preset_score_as_expected() {
    let dir = temp_dir("enter");
    let d = dir.to_str().unwrap();
    let out = vservo(&["synth-video", "enter", "--out", d, "--frames", "40", "--size", "160x120"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows = truth(&dir);
    assert_eq!(rows.len(), 40);
    let in_sight = rows.iter().filter(|r| r.3).count();
    let returns = rows.windows(2).filter(|w| w[1].3 && !w[0].3).count();
    assert_eq!(returns, 2, "enters, and comes back after leaving");
    // A perfect tracker: tracking exactly when in sight, at the true centre.
    let mut perfect = String::from("frame,x,y,state\n");
    // Off by 3 px in x and always claiming the object.
    let mut offset = String::from("frame,x,y,state,extra\n");
    for &(k, x, y, sight) in &rows {
        if sight {
            perfect += &format!("{k},{x},{y},tracking\n");
        } else {
            perfect += &format!("{k},,,lost\n");
        }
        offset += &format!("{k},{},{y},tracking,z\n", x + 3.0);
    }
    let s = score(&dir, &perfect);
    assert_eq!(s["on_target"], in_sight);
    assert_eq!(s["false_tracking"], 0);
    assert_eq!(s["reacquire_max"], 0);
    assert_eq!(s["centre_error_median"], 0.0);
    assert_eq!(s["lost_episodes"], 1);
    let s = score(&dir, &offset);
    assert_eq!(s["on_target"], in_sight);
    assert_eq!(s["false_out_of_sight"], 40 - in_sight);
    assert!((s["centre_error_median"].as_f64().unwrap() - 3.0).abs() < 1e-3);
    assert_eq!(s["lost_episodes"], 0);
    // Bad input is the user's error.
    std::fs::write(dir.join("bad.csv"), "frame,x,y\n0,1,2\n").unwrap();
    let out =
        vservo(&["score", dir.join("truth.csv").to_str().unwrap(), dir.join("bad.csv").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("state"));
    std::fs::remove_dir_all(&dir).unwrap();
}
