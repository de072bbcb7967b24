//! MCAP recordings written by the `mcap` crate's writer (Foxglove's, not vservo's reader):
//! topics chosen or refused, frame times from the stamps, gaps and reordering counted, the
//! calibration found, chunks compressed or not, damaged files as errors naming where.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use proptest::prelude::*;
use vservo::tracking::FrameSource;
use vservo_video::mcap_source::{McapSource, RecordingOptions};
use vservo_video::{open_recording, open_video, VideoError};

/// CDR writer (little-endian), the alignment rules of XCDR1.
struct Cdr(Vec<u8>);
impl Cdr {
    fn new() -> Self {
        Cdr(vec![0, 1, 0, 0])
    }
    fn pad(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.pad(4);
        self.0.extend(v.to_le_bytes());
        self
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.pad(8);
        self.0.extend(v.to_le_bytes());
        self
    }
    fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.0.extend(s.as_bytes());
        self.0.push(0);
        self
    }
    fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.0.extend(b);
        self
    }
}

fn mono8(stamp_ns: i64, w: u32, h: u32, value: u8) -> Vec<u8> {
    let mut c = Cdr::new();
    c.u32((stamp_ns / 1_000_000_000) as u32).u32((stamp_ns % 1_000_000_000) as u32).string("cam");
    c.u32(h).u32(w).string("mono8");
    c.0.push(0);
    let data: Vec<u8> = (0..w * h).map(|i| value.wrapping_add(i as u8)).collect();
    c.u32(w).bytes(&data);
    c.0
}

fn camera_info() -> Vec<u8> {
    let mut c = Cdr::new();
    c.u32(1).u32(0).string("cam").u32(6).u32(8).string("plumb_bob").u32(5);
    for v in [-0.2, 0.05, 0.0, 0.0, 0.0] {
        c.f64(v);
    }
    for v in [100.0, 0.0, 3.5, 0.0, 100.0, 2.5, 0.0, 0.0, 1.0] {
        c.f64(v);
    }
    for _ in 0..21 {
        c.f64(0.0);
    }
    c.u32(0).u32(0).u32(0).u32(0).u32(0).u32(0);
    c.0.push(0);
    c.0
}

struct Topic<'a> {
    name: &'a str,
    schema: &'a str,
    encoding: &'a str,
    /// (log time ns, data)
    messages: Vec<(u64, Vec<u8>)>,
}

fn write_mcap(path: &Path, topics: &[Topic], compression: Option<mcap::Compression>) {
    let file = std::fs::File::create(path).unwrap();
    let mut writer = mcap::WriteOptions::new()
        .compression(compression)
        .chunk_size(Some(4096))
        .create(BufWriter::new(file))
        .unwrap();
    let mut channels = Vec::new();
    for t in topics {
        let schema_encoding = if t.encoding == "cdr" { "ros2msg" } else { "protobuf" };
        let schema = writer.add_schema(t.schema, schema_encoding, b"").unwrap();
        channels.push(writer.add_channel(schema, t.name, t.encoding, &BTreeMap::new()).unwrap());
    }
    // Interleave the topics by message index, as a recorder would.
    let longest = topics.iter().map(|t| t.messages.len()).max().unwrap_or(0);
    for i in 0..longest {
        for (t, &channel_id) in topics.iter().zip(&channels) {
            if let Some((log_time, data)) = t.messages.get(i) {
                let header = MessageHeader {
                    channel_id,
                    sequence: i as u32,
                    log_time: *log_time,
                    publish_time: *log_time,
                };
                writer.write_to_known_channel(&header, data).unwrap();
            }
        }
    }
    writer.finish().unwrap();
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vservo-recordings-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

const T0: i64 = 1_766_000_000_000_000_000;

fn frames_at(stamps: &[i64]) -> Vec<(u64, Vec<u8>)> {
    stamps.iter().enumerate().map(|(i, &s)| (s as u64 + 1_000, mono8(s, 8, 6, i as u8))).collect()
}

#[test]
fn frames_times_stats_and_calibration_of_a_bag_like_file() {
    for compression in [None, Some(mcap::Compression::Zstd), Some(mcap::Compression::Lz4)] {
        // 25 Hz with one dropped frame (index 5 missing) and one pair swapped.
        let mut stamps: Vec<i64> = (0..12).filter(|&i| i != 5).map(|i| T0 + i * 40_000_000).collect();
        stamps.swap(7, 8);
        let path = temp(&format!("bag-{compression:?}.mcap"));
        write_mcap(
            &path,
            &[
                Topic {
                    name: "/cam/image_raw",
                    schema: "sensor_msgs/msg/Image",
                    encoding: "cdr",
                    messages: frames_at(&stamps),
                },
                Topic {
                    name: "/cam/camera_info",
                    schema: "sensor_msgs/msg/CameraInfo",
                    encoding: "cdr",
                    messages: vec![(T0 as u64, camera_info())],
                },
                Topic {
                    name: "/imu",
                    schema: "sensor_msgs/msg/Imu",
                    encoding: "cdr",
                    messages: vec![(T0 as u64, vec![0, 1, 0, 0])],
                },
            ],
            compression,
        );
        let mut source = open_video(path.to_str().unwrap(), None).unwrap();
        assert_eq!(source.frame_rate(), Some(25.0));
        assert_eq!(source.dimensions(), Some((8, 6)));
        let mut times = Vec::new();
        while let Some(frame) = source.next_frame().unwrap() {
            assert_eq!(frame.image.at(0, 0), frame.index as u8);
            times.push(frame.time);
        }
        assert_eq!(times.len(), 11);
        // Times are the stamps from the first, exactly: frame 4 at 0.16 s = 4 / 25.
        assert_eq!(times[4], 4.0 / 25.0);
        assert_eq!(times[5], 6.0 / 25.0);
        let recording = open_recording(path.to_str().unwrap(), &RecordingOptions::default()).unwrap();
        let stats = recording.stats();
        let mut recording = recording;
        while recording.next_frame().unwrap().is_some() {}
        let stats = stats.lock().unwrap();
        assert_eq!((stats.frames, stats.stamped_by_header, stats.reordered()), (11, 11, 1));
        // Intervals (40 ms units) 1 1 1 1 2 1 2 -1 2 1: the dropped frame's gap and the two
        // 80 ms jumps around the swapped pair.
        assert_eq!(stats.gaps().len(), 3, "{}", stats.describe());
        assert_eq!(stats.median_interval(), Some(0.04));
        assert_eq!(stats.camera_info_topic.as_deref(), Some("/cam/camera_info"));
        let info = stats.camera_info.as_ref().expect("the camera_info read ahead");
        assert_eq!((info.width, info.height, info.d[0], info.k[2]), (8, 6, -0.2, 3.5));
        assert_eq!(stats.first_stamp_ns, Some(T0));
    }
}

#[test]
fn topics_are_chosen_or_listed() {
    let path = temp("two-topics.mcap");
    let stamps: Vec<i64> = (0..3).map(|i| T0 + i * 100_000_000).collect();
    write_mcap(
        &path,
        &[
            Topic {
                name: "/left",
                schema: "sensor_msgs/msg/Image",
                encoding: "cdr",
                messages: frames_at(&stamps),
            },
            Topic {
                name: "/right",
                schema: "sensor_msgs/msg/Image",
                encoding: "cdr",
                messages: frames_at(&stamps),
            },
            Topic {
                name: "/tf",
                schema: "tf2_msgs/msg/TFMessage",
                encoding: "cdr",
                messages: vec![(T0 as u64, vec![0, 1, 0, 0])],
            },
        ],
        None,
    );
    let input = path.to_str().unwrap();
    let e = open_video(input, None).err().expect("an error").to_string();
    assert!(e.contains("/left") && e.contains("/right") && e.contains("--topic"), "{e}");
    let options = RecordingOptions { topic: Some("/right".into()), fps: None };
    let mut right = open_recording(input, &options).unwrap();
    assert_eq!(right.frame_rate(), Some(10.0));
    assert_eq!(std::iter::from_fn(|| right.next_frame().unwrap()).count(), 3);
    let e = open_recording(input, &RecordingOptions { topic: Some("/tf".into()), fps: None })
        .unwrap_err()
        .to_string();
    assert!(e.contains("tf2_msgs/msg/TFMessage") && e.contains("/left"), "{e}");
    let e = open_recording(input, &RecordingOptions { topic: Some("/gone".into()), fps: None })
        .unwrap_err()
        .to_string();
    assert!(e.contains("no topic /gone"), "{e}");
    // --fps replaces the stamps' times.
    let mut fixed =
        open_recording(input, &RecordingOptions { topic: Some("/left".into()), fps: Some(50.0) }).unwrap();
    fixed.next_frame().unwrap();
    assert_eq!(fixed.next_frame().unwrap().unwrap().time, 1.0 / 50.0);
}

#[test]
fn log_time_when_the_stamp_is_zero_and_foxglove_protobuf() {
    // A zero-stamped Image: the log time times it.
    let path = temp("zero-stamp.mcap");
    let messages = (0..3u64).map(|i| (T0 as u64 + i * 50_000_000, mono8(0, 4, 2, 0))).collect();
    write_mcap(
        &path,
        &[Topic { name: "/c", schema: "sensor_msgs/msg/Image", encoding: "cdr", messages }],
        None,
    );
    let source = McapSource::open(&path, &RecordingOptions::default()).unwrap();
    assert_eq!(source.frame_rate(), Some(20.0));
    let stats = source.stats();
    let mut source = source;
    while source.next_frame().unwrap().is_some() {}
    assert_eq!(stats.lock().unwrap().stamped_by_log_time, 3);

    // foxglove.RawImage in protobuf: timestamp {seconds = 7}, width 2, height 1, "mono8", step 2, data.
    let raw = |sec: u8| {
        let mut m = vec![0x0a, 2, 0x08, sec, 0x15, 2, 0, 0, 0, 0x1d, 1, 0, 0, 0, 0x22, 5];
        m.extend(b"mono8");
        m.extend([0x2d, 2, 0, 0, 0, 0x32, 2, 9, sec]);
        m
    };
    let path = temp("foxglove.mcap");
    let messages = (1..=3u8).map(|s| (0u64, raw(s))).collect();
    write_mcap(
        &path,
        &[Topic { name: "/fox", schema: "foxglove.RawImage", encoding: "protobuf", messages }],
        None,
    );
    let mut source = McapSource::open(&path, &RecordingOptions::default()).unwrap();
    assert_eq!(source.frame_rate(), Some(1.0));
    let frame = source.next_frame().unwrap().unwrap();
    assert_eq!((frame.image.as_slice(), frame.time), (&[9u8, 1][..], 0.0));
    assert_eq!(source.next_frame().unwrap().unwrap().time, 1.0);
}

#[test]
fn a_bad_message_is_an_error_naming_topic_index_and_offset() {
    let path = temp("bad-message.mcap");
    let mut messages = frames_at(&[T0, T0 + 40_000_000, T0 + 80_000_000]);
    let bad = &mut messages[2].1;
    bad.truncate(bad.len() - 3);
    write_mcap(
        &path,
        &[Topic { name: "/cam", schema: "sensor_msgs/msg/Image", encoding: "cdr", messages }],
        None,
    );
    let mut source = open_video(path.to_str().unwrap(), None).unwrap();
    assert!(source.next_frame().unwrap().is_some() && source.next_frame().unwrap().is_some());
    let e = source.next_frame().unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, VideoError::Recording { message: Some(2), offset: Some(_), .. }), "{text}");
    assert!(
        text.contains("topic /cam")
            && text.contains("message 2")
            && text.contains("data")
            && text.contains("byte offset"),
        "{text}"
    );
    assert!(source.next_frame().unwrap().is_none());
}

#[test]
fn a_truncated_file_is_an_error_after_the_frames_before_it() {
    let path = temp("whole.mcap");
    let stamps: Vec<i64> = (0..40).map(|i| T0 + i * 40_000_000).collect();
    write_mcap(
        &path,
        &[Topic {
            name: "/cam",
            schema: "sensor_msgs/msg/Image",
            encoding: "cdr",
            messages: frames_at(&stamps),
        }],
        Some(mcap::Compression::Zstd),
    );
    let bytes = std::fs::read(&path).unwrap();
    // Cut inside the data section: no summary, so the channels come from a full read,
    // which meets the cut.
    let cut = temp("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let e = open_video(cut.to_str().unwrap(), None).err().expect("an error").to_string();
    assert!(e.contains("byte offset"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Damaged files: bytes changed anywhere, or cut anywhere, give frames and then an
    /// error or the end — never a panic or a hang.
    #[test]
    fn damaged_files_never_panic(at in 0usize..1_000_000, value: u8, cut in 0usize..1_000_000, compress: bool) {
        let path = temp(&format!("fuzz-src-{compress}.mcap"));
        if !path.exists() {
            let stamps: Vec<i64> = (0..6).map(|i| T0 + i * 40_000_000).collect();
            let compression = compress.then_some(mcap::Compression::Zstd);
            write_mcap(&path, &[Topic { name: "/cam", schema: "sensor_msgs/msg/Image", encoding: "cdr", messages: frames_at(&stamps) }], compression);
        }
        let mut bytes = std::fs::read(&path).unwrap();
        let at = at % bytes.len();
        bytes[at] = value;
        bytes.truncate(bytes.len() - cut % (bytes.len() / 4));
        let damaged = temp(&format!("fuzz-{}.mcap", std::thread::current().name().unwrap_or("t").replace(':', "_")));
        std::fs::write(&damaged, &bytes).unwrap();
        if let Ok(mut source) = McapSource::open(&damaged, &RecordingOptions::default()) {
            for _ in 0..100 {
                match source.next_frame() {
                    Ok(Some(_)) => {}
                    Ok(None) | Err(_) => break,
                }
            }
        }
    }
}
