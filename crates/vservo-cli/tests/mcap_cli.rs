//! `--mcap` and `--foxglove` of the commands, read by software vservo did not write:
//! Foxglove's `mcap` crate reads each file back (the four channels, their schemas and
//! encodings, one message a frame on each, log times increasing) and every message is
//! decoded, the protobuf ones against Foxglove's well-known types, the JSON numbers against
//! the fields the command writes and the CSV it writes beside them. `follow --foxglove
//! 127.0.0.1:0` is watched by a `tungstenite` WebSocket client. Short runs, every wait
//! bounded, 127.0.0.1 only.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use prost::Message as _;
use vservo_foxglove::{ANNOTATIONS_TOPIC, CAMERA_INFO_TOPIC, FRAME_NUMBERS_SCHEMA, IMAGE_TOPIC, TRACK_TOPIC};

mod support;
use support::{wait, Killed};

fn vservo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vservo"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vservo-mcap-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run_ok(command: &mut Command) {
    let out = command.output().unwrap();
    assert!(out.status.success(), "{command:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// A generated `translate` video of `frames` frames of `size`; returns the Y4M and the
/// first frame's box of the object (`x,y,w,h`).
fn video(dir: &Path, frames: usize, size: &str) -> (PathBuf, String) {
    let out = dir.join("video");
    run_ok(
        vservo()
            .args(["synth-video", "translate", "--size", size, "--seed", "3"])
            .args(["--frames", &frames.to_string()])
            .arg("--out")
            .arg(&out),
    );
    // frame,time,cx,cy,x1,y1,..,x4,y4,...: the box of the four corners.
    let truth = std::fs::read_to_string(out.join("truth.csv")).unwrap();
    let f: Vec<f64> = truth
        .lines()
        .find(|l| !l.starts_with('#') && !l.starts_with("frame"))
        .unwrap()
        .split(',')
        .take(12)
        .map(|x| x.parse().unwrap())
        .collect();
    let xs = [f[4], f[6], f[8], f[10]];
    let ys = [f[5], f[7], f[9], f[11]];
    let (x0, x1) = (xs.iter().cloned().fold(f64::MAX, f64::min), xs.iter().cloned().fold(f64::MIN, f64::max));
    let (y0, y1) = (ys.iter().cloned().fold(f64::MAX, f64::min), ys.iter().cloned().fold(f64::MIN, f64::max));
    let inset = 0.15 * (x1 - x0).min(y1 - y0);
    let b = format!(
        "{},{},{},{}",
        (x0 + inset).ceil(),
        (y0 + inset).ceil(),
        (x1 - x0 - 2.0 * inset).floor(),
        (y1 - y0 - 2.0 * inset).floor()
    );
    (out.join("video.y4m"), b)
}

/// A CSV: its header's columns and its rows (comment lines `#` left out).
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header = lines.next().unwrap().split(',').map(str::to_string).collect();
    (header, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
}

fn column(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

/// One channel of a recording read back: schema name and encoding, message encoding, and
/// its messages (log time, data) in the file's order.
#[derive(Debug, Default)]
struct ChannelRead {
    schema: String,
    schema_encoding: String,
    message_encoding: String,
    messages: Vec<(u64, Vec<u8>)>,
}

/// Reads every message of an MCAP file with the `mcap` crate, by topic.
fn read_mcap(path: &Path) -> BTreeMap<String, ChannelRead> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out: BTreeMap<String, ChannelRead> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = message.expect("a message the mcap crate reads");
        let schema = m.channel.schema.as_ref().expect("every channel has a schema");
        let entry = out.entry(m.channel.topic.clone()).or_default();
        entry.schema = schema.name.clone();
        entry.schema_encoding = schema.encoding.clone();
        entry.message_encoding = m.channel.message_encoding.clone();
        entry.messages.push((m.log_time, m.data.into_owned()));
    }
    out
}

/// The checks every recording passes: the four channels with Foxglove's schemas, `frames`
/// messages on each at the same increasing log times, every message decoded. Returns the
/// JSON numbers, and the size of the frames (which the calibration's size matches).
fn check_recording(path: &Path, frames: usize) -> (Vec<serde_json::Value>, (u32, u32)) {
    let channels = read_mcap(path);
    let topics: Vec<&str> = channels.keys().map(String::as_str).collect();
    let mut expected = vec![ANNOTATIONS_TOPIC, CAMERA_INFO_TOPIC, IMAGE_TOPIC, TRACK_TOPIC];
    expected.sort_unstable();
    assert_eq!(topics, expected, "{}", path.display());
    let kinds = |t: &str| {
        let c = &channels[t];
        (c.schema.as_str(), c.schema_encoding.as_str(), c.message_encoding.as_str())
    };
    assert_eq!(kinds(IMAGE_TOPIC), ("foxglove.CompressedImage", "protobuf", "protobuf"));
    assert_eq!(kinds(ANNOTATIONS_TOPIC), ("foxglove.ImageAnnotations", "protobuf", "protobuf"));
    assert_eq!(kinds(CAMERA_INFO_TOPIC), ("foxglove.CameraCalibration", "protobuf", "protobuf"));
    assert_eq!(kinds(TRACK_TOPIC), (FRAME_NUMBERS_SCHEMA, "jsonschema", "json"));
    let times: Vec<u64> = channels[IMAGE_TOPIC].messages.iter().map(|m| m.0).collect();
    assert_eq!(times.len(), frames, "{}: image messages", path.display());
    assert!(times.windows(2).all(|w| w[1] > w[0]), "log times increase: {times:?}");
    for (topic, c) in &channels {
        let t: Vec<u64> = c.messages.iter().map(|m| m.0).collect();
        assert_eq!(t, times, "{topic}: one message a frame, at the frame's time");
    }
    let mut size = None;
    for (_, data) in &channels[IMAGE_TOPIC].messages {
        let image = foxglove::messages::CompressedImage::decode(&data[..]).expect("CompressedImage");
        assert_eq!(image.format, "png");
        let png = image::load_from_memory_with_format(&image.data, image::ImageFormat::Png).expect("a PNG");
        let dims = (png.width(), png.height());
        assert_eq!(*size.get_or_insert(dims), dims, "every frame has one size");
    }
    let size = size.expect("frames");
    for (_, data) in &channels[CAMERA_INFO_TOPIC].messages {
        let c = foxglove::messages::CameraCalibration::decode(&data[..]).expect("CameraCalibration");
        assert_eq!((c.width, c.height), size, "the calibration is of the frames");
        assert_eq!(c.k.len(), 9);
        assert!(c.k[0] > 0.0 && c.k[4] > 0.0 && c.k[8] == 1.0, "K {:?}", c.k);
    }
    for (_, data) in &channels[ANNOTATIONS_TOPIC].messages {
        let a = foxglove::messages::ImageAnnotations::decode(&data[..]).expect("ImageAnnotations");
        for circle in &a.circles {
            let p = circle.position.as_ref().expect("the centre's position");
            assert!(p.x.is_finite() && p.y.is_finite());
        }
        assert!(a.texts.len() <= 1);
    }
    let numbers: Vec<serde_json::Value> = channels[TRACK_TOPIC]
        .messages
        .iter()
        .map(|(_, data)| serde_json::from_slice(data).expect("JSON numbers"))
        .collect();
    for (k, (n, (log_time, _))) in numbers.iter().zip(&channels[TRACK_TOPIC].messages).enumerate() {
        let time = n["time"].as_f64().expect("time");
        assert!(n["frame"].as_u64().is_some() && n["state"].as_str().is_some(), "message {k}: {n}");
        assert!(
            (time * 1e9 - *log_time as f64).abs() < 2.0,
            "message {k}: time {time} s, logged at {log_time} ns"
        );
    }
    (numbers, size)
}

/// `vservo track` of `y4m` from `start_box` with `extra` flags, into `dir/track/`, recording
/// `dir/track.mcap` (returned).
fn track_with_mcap(dir: &Path, y4m: &Path, start_box: &str, extra: &[&std::ffi::OsStr]) -> PathBuf {
    let mcap = dir.join("track.mcap");
    run_ok(
        vservo()
            .arg("track")
            .arg(y4m)
            .args(["--start-box", start_box, "--quiet", "--no-video", "--out"])
            .arg(dir.join("track"))
            .args(extra)
            .arg("--mcap")
            .arg(&mcap),
    );
    mcap
}

fn close(a: f64, b: &str, tolerance: f64) -> bool {
    (a - b.parse::<f64>().unwrap()).abs() <= tolerance
}

#[test]
fn track_and_eptz_write_an_mcap_of_their_frames() {
    let dir = temp_dir("eptz");
    let (y4m, start_box) = video(&dir, 12, "320x240");
    let track_mcap = track_with_mcap(&dir, &y4m, &start_box, &[]);
    let (numbers, size) = check_recording(&track_mcap, 12);
    assert_eq!(size, (320, 240));
    let (header, rows) = csv(&dir.join("track/track.csv"));
    let (cx, state) = (column(&header, "x"), column(&header, "state"));
    assert_eq!(rows.len(), 12);
    for (n, row) in numbers.iter().zip(&rows) {
        assert_eq!(n["state"], row[state].as_str(), "{n}");
        if row[state] == "tracking" {
            assert!(close(n["centre"]["x"].as_f64().unwrap(), &row[cx], 1e-3), "{n} against {row:?}");
        }
    }

    let eptz_mcap = dir.join("eptz.mcap");
    run_ok(
        vservo()
            .arg("eptz")
            .arg(&y4m)
            .args(["--view", "160x120", "--view-hfov", "30", "--start-box", &start_box, "--out"])
            .arg(dir.join("eptz"))
            .arg("--mcap")
            .arg(&eptz_mcap),
    );
    let (numbers, size) = check_recording(&eptz_mcap, 12);
    assert_eq!(size, (160, 120), "the frames are the view's");
    let (header, rows) = csv(&dir.join("eptz/eptz.csv"));
    let (pan, tilt) = (column(&header, "pan_deg"), column(&header, "tilt_deg"));
    assert_eq!(rows.len(), 12);
    for (n, row) in numbers.iter().zip(&rows) {
        assert!(close(n["pan_deg"].as_f64().expect("pan_deg"), &row[pan], 1e-4), "{n} against {row:?}");
        assert!(close(n["tilt_deg"].as_f64().expect("tilt_deg"), &row[tilt], 1e-4), "{n} against {row:?}");
        assert!(n["pan_rate_deg"].as_f64().is_some() && n["tilt_rate_deg"].as_f64().is_some(), "{n}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `track --camera` (a barrel plumb_bob lens) records the lens with the frames it distorts:
/// the calibration carries the model and D, the numbers are track.csv's undistorted centre,
/// and the drawn centre is that centre put back through the lens onto the frame.
#[test]
fn track_with_a_calibration_records_the_lens() {
    let dir = temp_dir("lens");
    let (y4m, start_box) = video(&dir, 8, "320x240");
    let d = [-0.2, 0.05, 0.001, -0.002, 0.0];
    let yaml = dir.join("camera.yaml");
    std::fs::write(
        &yaml,
        "image_width: 320\nimage_height: 240\ncamera_name: test\ncamera_matrix:\n  rows: 3\n  cols: 3\n  \
         data: [280.0, 0.0, 100.0, 0.0, 280.0, 80.0, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\n\
         distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.2, 0.05, 0.001, -0.002, 0.0]\n",
    )
    .unwrap();
    let mcap = track_with_mcap(&dir, &y4m, &start_box, &["--camera".as_ref(), yaml.as_os_str()]);
    let (numbers, _) = check_recording(&mcap, 8);
    let channels = read_mcap(&mcap);
    for (_, data) in &channels[CAMERA_INFO_TOPIC].messages {
        let c = foxglove::messages::CameraCalibration::decode(&data[..]).unwrap();
        assert_eq!(c.distortion_model, "plumb_bob");
        assert_eq!(c.d, d.to_vec());
        assert_eq!(c.k, vec![280.0, 0.0, 100.0, 0.0, 280.0, 80.0, 0.0, 0.0, 1.0]);
    }
    let (header, rows) = csv(&dir.join("track/track.csv"));
    let (cx, cy, state) = (column(&header, "x"), column(&header, "y"), column(&header, "state"));
    let mut tracked = 0;
    for ((n, row), (_, data)) in numbers.iter().zip(&rows).zip(&channels[ANNOTATIONS_TOPIC].messages) {
        // The centre is drawn while a detected track confirms its motion, too.
        if row[state] != "tracking" && row[state] != "confirming" {
            continue;
        }
        tracked += 1;
        let (x, y) = (n["centre"]["x"].as_f64().unwrap(), n["centre"]["y"].as_f64().unwrap());
        assert!(close(x, &row[cx], 1e-3) && close(y, &row[cy], 1e-3), "{n} against {row:?}");
        // The drawn centre: the undistorted one distorted again (plumb_bob, by hand), in
        // Foxglove's pixels (the top-left corner at 0: vservo's pixel centres + 0.5).
        let (xn, yn) = ((x - 100.0) / 280.0, (y - 80.0) / 280.0);
        let r2 = xn * xn + yn * yn;
        let radial = 1.0 + d[0] * r2 + d[1] * r2 * r2;
        let xd = xn * radial + 2.0 * d[2] * xn * yn + d[3] * (r2 + 2.0 * xn * xn);
        let yd = yn * radial + d[2] * (r2 + 2.0 * yn * yn) + 2.0 * d[3] * xn * yn;
        let a = foxglove::messages::ImageAnnotations::decode(&data[..]).unwrap();
        let p = a.circles[0].position.as_ref().unwrap();
        let (u, v) = (280.0 * xd + 100.5, 280.0 * yd + 80.5);
        assert!(
            (p.x - u).abs() < 1e-6 && (p.y - v).abs() < 1e-6,
            "drawn at {p:?}, the lens puts it at ({u}, {v})"
        );
        assert!(
            (p.x - x).hypot(p.y - y) > 0.05,
            "the lens moves the centre off the axis: {p:?} against ({x}, {y})"
        );
    }
    assert!(tracked >= 2, "{tracked} of 8 frames with a centre");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn run_writes_an_mcap_for_rail_and_for_each_align_condition() {
    let dir = temp_dir("run");
    let records = dir.join("mcap");
    for scenario in ["rail", "align"] {
        run_ok(
            vservo()
                .args(["run", scenario, "--quick", "--quiet", "--runs", "1", "--out"])
                .arg(dir.join(scenario))
                .arg("--mcap")
                .arg(&records),
        );
    }
    let (header, rows) = csv(&dir.join("rail/rail/rail.csv"));
    let (numbers, _) = check_recording(&records.join("rail.mcap"), rows.len());
    let speed = column(&header, "rail_speed_m_s");
    for (n, row) in numbers.iter().zip(&rows) {
        assert!(close(n["extra"]["rail_speed_m_s"].as_f64().expect("rail speed"), &row[speed], 1e-9), "{n}");
    }
    let align: Vec<PathBuf> = std::fs::read_dir(&records)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("align_"))
        .collect();
    assert!(!align.is_empty(), "no align recordings in {}", records.display());
    for path in &align {
        let frames = read_mcap(path)[IMAGE_TOPIC].messages.len();
        assert!(frames > 0);
        let (numbers, _) = check_recording(path, frames);
        assert!(numbers.iter().all(|n| n["centre"]["x"].as_f64().is_some()), "{}", path.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A `vservo ptz emulate visca` head whose camera's video (`frames` frames at 25 frames/s)
/// comes on its stdout; returns it, its stderr lines and its address.
fn emulator(frames: usize) -> (Killed, mpsc::Receiver<String>, String) {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/follow/scene.toml");
    let mut emulator = Killed(
        vservo()
            .args(["ptz", "emulate", "visca", "--port", "0", "--video", "-", "--fps", "25"])
            .args(["--frames", &frames.to_string()])
            .arg("--scene")
            .arg(&scene)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let lines = lines_of(emulator.0.stderr.take().unwrap());
    let first = lines.recv_timeout(Duration::from_secs(20)).expect("the emulator's first line");
    // "listening on 127.0.0.1:PORT (...)"
    let addr = first.split_whitespace().nth(2).unwrap_or_default().to_string();
    assert!(addr.starts_with("127.0.0.1:"), "first line: {first:?}");
    (emulator, lines, addr)
}

/// A child's output, line by line, on a thread: every read of it is then bounded.
fn lines_of(stream: impl std::io::Read + Send + 'static) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    rx
}

fn follow(addr: &str, out: &Path, extra: &[&str]) -> Command {
    let mut c = vservo();
    c.args(["follow", "-", "--head", &format!("visca-udp://{addr}"), "--hfov", "60"])
        .args(["--frame-timeout", "10", "--settle", "1"])
        .args(extra)
        .arg("--out")
        .arg(out);
    c
}

#[test]
fn follow_writes_an_mcap_with_the_heads_numbers() {
    let dir = temp_dir("follow");
    let (mut head, _said, addr) = emulator(40);
    let mcap = dir.join("follow.mcap");
    let mut follow = Killed(
        follow(&addr, &dir.join("out"), &["--quiet", "--mcap", mcap.to_str().unwrap()])
            .stdin(Stdio::from(head.0.stdout.take().unwrap()))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let status = wait(&mut follow, Duration::from_secs(60));
    let mut err = String::new();
    std::io::Read::read_to_string(follow.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "vservo follow failed: {err}");
    assert!(wait(&mut head, Duration::from_secs(20)).success());
    let (header, rows) = csv(&dir.join("out/track.csv"));
    assert!(rows.len() >= 2, "{} frames followed", rows.len());
    let (numbers, size) = check_recording(&mcap, rows.len());
    assert_eq!(size, (320, 240));
    let (pan, frame) = (column(&header, "pan_deg"), column(&header, "frame"));
    for (n, row) in numbers.iter().zip(&rows) {
        assert_eq!(n["frame"].as_u64().unwrap().to_string(), row[frame], "{n}");
        assert!(close(n["pan_deg"].as_f64().expect("pan_deg"), &row[pan], 1e-3), "{n} against {row:?}");
        for field in ["tilt_deg", "pan_rate_deg", "tilt_rate_deg"] {
            assert!(n[field].as_f64().is_some(), "{field} in {n}");
        }
        for field in ["sent_pan_rate_deg", "sent_tilt_rate_deg", "head_ms"] {
            assert!(n["extra"][field].as_f64().is_some(), "{field} in {n}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The Foxglove WebSocket protocol v1 under the SDK's name (see vservo-foxglove's live test).
const SUBPROTOCOL: &str = "foxglove.sdk.v1";

fn is_timeout(e: &tungstenite::Error) -> bool {
    matches!(e, tungstenite::Error::Io(io) if matches!(io.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut))
}

#[test]
fn follow_serves_its_frames_and_numbers_to_a_foxglove_client() {
    let dir = temp_dir("live");
    // 6 s of video: the time for the client to connect and subscribe while it runs.
    let (mut head, _said, addr) = emulator(150);
    let mut follow = Killed(
        follow(&addr, &dir.join("out"), &["--foxglove", "127.0.0.1:0"])
            .stdin(Stdio::from(head.0.stdout.take().unwrap()))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let said = lines_of(follow.0.stderr.take().unwrap());
    // "vservo follow: Foxglove: open ws://127.0.0.1:PORT in the app"
    let deadline = Instant::now() + Duration::from_secs(30);
    let port: u16 = loop {
        let line = said
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            .expect("follow announces its Foxglove server");
        if let Some(rest) = line.split("ws://127.0.0.1:").nth(1) {
            break rest.split_whitespace().next().unwrap().parse().unwrap();
        }
    };
    let stream = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    stream.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    stream.set_write_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut request =
        tungstenite::client::IntoClientRequest::into_client_request(format!("ws://127.0.0.1:{port}/"))
            .unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().unwrap());
    let (mut ws, _) = tungstenite::client(request, stream).expect("WebSocket handshake");
    ws.get_ref().set_read_timeout(Some(Duration::from_millis(50))).unwrap();

    let mut channels: BTreeMap<u64, String> = BTreeMap::new();
    let mut subscriptions: BTreeMap<u32, String> = BTreeMap::new();
    let mut received: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    let got_both =
        |r: &BTreeMap<String, Vec<Vec<u8>>>| r.contains_key(IMAGE_TOPIC) && r.contains_key(TRACK_TOPIC);
    let deadline = Instant::now() + Duration::from_secs(30);
    while !got_both(&received) && Instant::now() < deadline {
        match ws.read() {
            Ok(tungstenite::Message::Text(text)) => {
                let v: serde_json::Value = serde_json::from_str(&text).expect("JSON from the server");
                if v["op"] == "advertise" {
                    for c in v["channels"].as_array().expect("channels") {
                        channels.insert(c["id"].as_u64().unwrap(), c["topic"].as_str().unwrap().into());
                    }
                    let wanted: Vec<_> = channels
                        .iter()
                        .filter(|(_, t)| [IMAGE_TOPIC, TRACK_TOPIC].contains(&t.as_str()))
                        .filter(|(_, t)| !subscriptions.values().any(|s| s == *t))
                        .map(|(id, t)| (*id, t.clone()))
                        .collect();
                    let list: Vec<_> = wanted
                        .into_iter()
                        .map(|(id, topic)| {
                            let sub = subscriptions.len() as u32 + 1;
                            subscriptions.insert(sub, topic);
                            serde_json::json!({ "id": sub, "channelId": id })
                        })
                        .collect();
                    if !list.is_empty() {
                        let subscribe = serde_json::json!({ "op": "subscribe", "subscriptions": list });
                        ws.send(tungstenite::Message::text(subscribe.to_string())).expect("subscribe");
                    }
                }
            }
            Ok(tungstenite::Message::Binary(data)) => {
                assert_eq!(data[0], 1, "MessageData opcode");
                let id = u32::from_le_bytes(data[1..5].try_into().unwrap());
                let topic = subscriptions.get(&id).expect("a subscription of ours").clone();
                received.entry(topic).or_default().push(data[13..].to_vec());
            }
            Ok(tungstenite::Message::Close(_)) => break,
            Ok(_) => {}
            Err(e) if is_timeout(&e) => {}
            Err(_) => break,
        }
    }
    drop(ws);
    assert!(
        got_both(&received),
        "received {:?}",
        received.iter().map(|(t, m)| (t, m.len())).collect::<Vec<_>>()
    );
    let image =
        foxglove::messages::CompressedImage::decode(&received[IMAGE_TOPIC][0][..]).expect("CompressedImage");
    let png = image::load_from_memory_with_format(&image.data, image::ImageFormat::Png).expect("a PNG frame");
    assert_eq!((png.width(), png.height()), (320, 240));
    let numbers: serde_json::Value = serde_json::from_slice(&received[TRACK_TOPIC][0]).expect("JSON numbers");
    assert!(numbers["frame"].as_u64().is_some() && numbers["pan_deg"].as_f64().is_some(), "{numbers}");
    // The process ends by itself at the end of the video.
    let status = wait(&mut follow, Duration::from_secs(60));
    assert!(status.success(), "vservo follow failed: {:?}", said.try_iter().collect::<Vec<_>>());
    assert!(wait(&mut head, Duration::from_secs(20)).success());
    let _ = std::fs::remove_dir_all(&dir);
}
