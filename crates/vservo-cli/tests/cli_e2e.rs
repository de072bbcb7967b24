//! End to end through the `vservo` binary: every built-in scenario in its shortened form,
//! the report, `list`/`show` agreement, bad input answered with exit code 2, and an earlier
//! output directory left untouched by a failed run.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn vservo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vservo")).args(args).output().expect("the vservo binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vservo-e2e-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn builtin_names() -> Vec<String> {
    let out = vservo(&["list"]);
    assert!(out.status.success());
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(String::from))
        .collect()
}

fn assert_finite_numbers(v: &serde_json::Value, path: &str) {
    match v {
        serde_json::Value::Number(n) => assert!(n.as_f64().is_some_and(f64::is_finite), "{path} = {n}"),
        serde_json::Value::Array(a) => {
            a.iter().enumerate().for_each(|(i, x)| assert_finite_numbers(x, &format!("{path}[{i}]")))
        }
        serde_json::Value::Object(o) => {
            o.iter().for_each(|(k, x)| assert_finite_numbers(x, &format!("{path}.{k}")))
        }
        _ => {}
    }
}

/// Every `src="…"` and `href="…"` of the page: data URIs, anchors, or files that exist.
fn assert_references_exist(report: &Path) {
    let html = std::fs::read_to_string(report).unwrap();
    let dir = report.parent().unwrap();
    let mut count = 0;
    for attr in ["src=\"", "href=\""] {
        for piece in html.split(attr).skip(1) {
            let target = &piece[..piece.find('"').unwrap()];
            count += 1;
            if target.starts_with("data:") || target.starts_with('#') {
                continue;
            }
            assert!(dir.join(target).is_file(), "report references a missing file: {target}");
        }
    }
    assert!(count > 0, "the report references nothing");
}

#[test]
fn every_builtin_scenario_runs_and_the_report_is_complete() {
    let names = builtin_names();
    assert!(names.len() >= 3, "built-in scenarios: {names:?}");
    let dir = temp_dir("all");
    let out_dir = dir.join("out");
    let out = vservo(&["run", "--quick", "--quiet", "--out", out_dir.to_str().unwrap()]);
    assert!(out.status.success(), "vservo run failed: {}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout);
    for name in &names {
        assert!(table.contains(name.as_str()), "table lacks {name}:\n{table}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap();
    let scenarios = summary["scenarios"].as_array().unwrap();
    assert_eq!(scenarios.len(), names.len());
    for s in scenarios {
        let name = s["name"].as_str().unwrap();
        let metrics = s["metrics"].as_array().unwrap();
        assert!(!metrics.is_empty(), "{name} reports no number");
        assert_finite_numbers(&s["metrics"], name);
        assert!(out_dir.join(name).join("summary.json").is_file());
    }
    assert_references_exist(&out_dir.join("report.html"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn show_prints_the_file_that_run_runs() {
    for name in builtin_names() {
        let out = vservo(&["show", &name]);
        assert!(out.status.success());
        let text = String::from_utf8(out.stdout).unwrap();
        let table: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(table.contains_key("kind"), "{name} names its kind");
        // Every parameter carries a comment (its unit or meaning): on its line, or on the
        // line just above it.
        let lines: Vec<&str> = text.lines().map(str::trim).collect();
        for (i, line) in lines.iter().enumerate() {
            let key = line.split('=').next().unwrap_or("").trim();
            // `kind` and `title` name the file; every other key is a parameter.
            if line.contains('=')
                && !line.starts_with('#')
                && !line.starts_with('[')
                && key != "kind"
                && key != "title"
            {
                let above = if i > 0 { lines[i - 1] } else { "" };
                assert!(
                    line.contains('#') || above.starts_with('#'),
                    "{name}: parameter without a comment: {line}"
                );
            }
        }
    }
    let out = vservo(&["show", "no-such-scenario"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn json_summary_goes_to_stdout() {
    let name = builtin_names().into_iter().next().unwrap();
    let dir = temp_dir("json");
    let out =
        vservo(&["run", &name, "--quick", "--quiet", "--json", "--out", dir.join("out").to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
    assert_eq!(v["scenarios"][0]["name"], name.as_str());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn completions_are_printed() {
    for shell in ["bash", "zsh", "fish"] {
        let out = vservo(&["completions", shell]);
        assert!(out.status.success());
        assert!(String::from_utf8_lossy(&out.stdout).contains("vservo"));
    }
}

/// Runs a scenario file and expects a refusal: exit code 2, a message naming the file and
/// containing every `needle`, and the earlier output directory untouched.
#[test]
fn a_closed_standard_output_ends_the_command_quietly() {
    // The reading end is gone before the command writes: every write meets a broken pipe,
    // where `println!` would panic with exit code 101.
    for args in [&["show", "rail"][..], &["list"], &["completions", "bash"]] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let out = Command::new(env!("CARGO_BIN_EXE_vservo"))
            .args(args)
            .stdout(writer)
            .stderr(std::process::Stdio::piped())
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(0), "{args:?}: {}", stderr(&out));
        assert!(out.stderr.is_empty(), "{args:?}: {}", stderr(&out));
    }
}

fn assert_refused(file_name: &str, text: &str, needles: &[&str]) {
    let dir = temp_dir(&file_name.replace('.', "-"));
    let file = dir.join(file_name);
    std::fs::write(&file, text).unwrap();
    let out_dir = dir.join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    std::fs::write(out_dir.join("earlier.txt"), "earlier run").unwrap();
    let out =
        vservo(&["run", file.to_str().unwrap(), "--quick", "--quiet", "--out", out_dir.to_str().unwrap()]);
    let msg = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "exit code for {file_name}: {msg}");
    assert!(msg.contains(file_name), "the message names the file: {msg}");
    for n in needles {
        assert!(msg.contains(n), "the message for {file_name} mentions {n:?}: {msg}");
    }
    let entries: Vec<_> = std::fs::read_dir(&out_dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(entries, vec![std::ffi::OsString::from("earlier.txt")], "earlier output untouched");
    let leftovers: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(leftovers.len(), 2, "no half-written directory beside it: {leftovers:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn builtin_text(name: &str) -> String {
    let out = vservo(&["show", name]);
    assert!(out.status.success(), "built-in {name} exists");
    String::from_utf8(out.stdout).unwrap()
}

/// Replaces the value of the first line that sets `key` (the line `key = …`).
fn with_value(text: &str, key: &str, value: &str) -> String {
    let mut done = false;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            let t = l.trim_start();
            if !done && t.starts_with(key) && t[key.len()..].trim_start().starts_with('=') {
                done = true;
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(done, "key {key} is in the file");
    out.join("\n") + "\n"
}

#[test]
fn an_unknown_key_is_refused_with_its_line() {
    let text = builtin_text("triangle");
    let bad = text.replacen("\n", "\nlamda = 0.2 # a misspelt key\n", 1);
    assert_refused("unknown-key.toml", &bad, &["lamda", "line 2"]);
}

#[test]
fn a_nan_is_refused_with_its_key() {
    let text = builtin_text("triangle");
    let bad = with_value(&text, "gain", "nan");
    assert_refused("nan.toml", &bad, &["gain", "finite"]);
}

#[test]
fn an_out_of_range_value_is_refused_with_what_is_allowed() {
    let text = builtin_text("triangle");
    let bad = with_value(&text, "gain", "-1.0");
    assert_refused("range.toml", &bad, &["gain", "allowed"]);
}

#[test]
fn an_unknown_scenario_is_refused() {
    let out = vservo(&["run", "no-such-scenario"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("no-such-scenario"));
}

/// `vservo render` on a scene file that is wrong: exit code 2, the file and key named, no
/// image written.
fn assert_render_refused(name: &str, scene: &str, needles: &[&str]) {
    let dir = temp_dir(name);
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, scene).unwrap();
    let image = dir.join("view.png");
    let out = vservo(&["render", file.to_str().unwrap(), "--out", image.to_str().unwrap()]);
    let msg = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{name}: {msg}");
    assert!(msg.contains(&format!("{name}.toml")), "{name}: the message names the file: {msg}");
    for n in needles {
        assert!(msg.contains(n), "{name}: the message mentions {n:?}: {msg}");
    }
    assert!(!image.exists(), "{name}: no image written");
    std::fs::remove_dir_all(&dir).unwrap();
}

const SCENE: &str = "background = 128 # gray level\n[camera]\nwidth = 64\nheight = 48\npx = 80.0\n\
[[patch]]\nkind = \"plane\"\nwidth = 1.0\nheight = 1.0\nposition = [0.0, 0.0, 2.0]\ntheta_u = [0.0, 0.0, 0.0]\n\
texture = { seed = 1 }\n";

#[test]
fn the_example_scene_is_valid_so_the_refusals_below_are_meaningful() {
    let dir = temp_dir("scene-ok");
    let file = dir.join("ok.toml");
    std::fs::write(&file, SCENE).unwrap();
    let image = dir.join("view.png");
    let out = vservo(&["render", file.to_str().unwrap(), "--out", image.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(image.is_file());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_zero_focal_length_is_refused() {
    assert_render_refused("zero-focal", &SCENE.replace("px = 80.0", "px = 0.0"), &["camera.px", "allowed"]);
}

#[test]
fn an_image_size_that_does_not_match_the_intrinsics_is_refused() {
    // A principal point at column 300 belongs to a wider image than 64 pixels.
    let scene = SCENE.replace("px = 80.0", "px = 80.0\nu0 = 300.0");
    assert_render_refused("size-mismatch", &scene, &["camera.u0", "allowed"]);
}

#[test]
fn a_missing_texture_file_is_refused_with_its_name() {
    let scene = SCENE.replace("texture = { seed = 1 }", "texture = { file = \"no-such-texture.png\" }");
    assert_render_refused("missing-texture", &scene, &["no-such-texture.png"]);
}

#[test]
fn a_nan_in_a_scene_is_refused() {
    let scene = SCENE.replace("position = [0.0, 0.0, 2.0]", "position = [0.0, nan, 2.0]");
    assert_render_refused("nan-scene", &scene, &["position"]);
}

#[test]
fn bench_names_are_stable_and_json_has_its_shape() {
    let out = vservo(&["bench", "--list"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let names = String::from_utf8(out.stdout).unwrap();
    let mut expected = vec!["render/256x256".to_string(), "render/640x480".into(), "loop/triangle".into()];
    for model in ["constant", "affine", "quadratic"] {
        for size in ["256x256", "640x480", "1920x1080"] {
            expected.push(format!("motion/{model}/{size}"));
        }
    }
    for name in &expected {
        assert!(names.lines().any(|l| l == name), "bench {name} is listed:\n{names}");
    }
    let out = vservo(&["bench", "--filter", "loop/visp-four-points", "--json", "--seconds", "0.05"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let b = &v["benchmarks"][0];
    assert_eq!(b["name"], "loop/visp-four-points");
    assert!(b["median_ms"].as_f64().unwrap() > 0.0 && b["min_ms"].as_f64().unwrap() > 0.0);
    assert!(b["samples"].as_u64().unwrap() >= 5);
    let out = vservo(&["bench", "--filter", "no-such-bench"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_missing_texture_file_in_a_scenario_is_refused() {
    let text = builtin_text("rail");
    let bad = text.replacen(
        "[object.texture]\n",
        "[object.texture]\nfile = \"no-such-texture.png\" # missing\n",
        1,
    );
    assert_refused("missing-texture.toml", &bad, &["no-such-texture.png", "object.texture.file"]);
}

#[test]
fn a_texture_file_in_a_scenario_is_used() {
    let dir = temp_dir("texture-file");
    // A 64x64 gray texture with structure in both directions.
    let pixels: Vec<u8> = (0..64 * 64).map(|i| (((i % 64) * 7) ^ ((i / 64) * 13)) as u8).collect();
    image::GrayImage::from_raw(64, 64, pixels).unwrap().save(dir.join("tex.png")).unwrap();
    let text = builtin_text("rail");
    let with_file =
        text.replacen("[object.texture]\n", "[object.texture]\nfile = \"tex.png\" # beside the file\n", 1);
    let file = dir.join("rail-file.toml");
    std::fs::write(&file, with_file).unwrap();
    let out = vservo(&[
        "run",
        file.to_str().unwrap(),
        "--quick",
        "--quiet",
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(dir.join("out/rail-file/summary.json").is_file());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_zero_focal_length_in_a_scenario_is_refused() {
    let text = builtin_text("rail");
    let bad = with_value(&text, "focal_px", "0.0 # no lens");
    assert_refused("zero-focal.toml", &bad, &["camera.focal_px", "allowed"]);
}
