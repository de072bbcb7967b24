//! A recording read back with Foxglove's `mcap` crate (not the SDK's writer): the channels,
//! their schemas and encodings, one message a frame on each, the frames' times, and every
//! message decoded (protobuf against the well-known types, JSON against its fields).

use std::collections::BTreeMap;

use prost::Message as _;
use vservo::image::GrayImage;
use vservo_foxglove::{
    Annotations, Calibration, FrameNumbers, ImageFormat, Point, Recorder, RecorderOptions, ANNOTATIONS_TOPIC,
    CAMERA_INFO_TOPIC, IMAGE_TOPIC, TRACK_TOPIC,
};

const FRAMES: usize = 7;
const PERIOD: f64 = 0.04;

/// A 64×48 frame with a bright square at column `10 + k`.
fn frame(k: usize) -> GrayImage {
    GrayImage::from_fn(
        64,
        48,
        |u, v| if (10 + k..20 + k).contains(&u) && (10..20).contains(&v) { 220 } else { 30 },
    )
}

fn record(path: &std::path::Path, image: ImageFormat) -> Vec<GrayImage> {
    let mut recorder = Recorder::create(path, RecorderOptions { image, time_origin_ns: 0 }).expect("create");
    let calibration = Calibration::pinhole(55.4, 55.4, 31.5, 23.5, 64, 48);
    let mut frames = Vec::new();
    for k in 0..FRAMES {
        let image = frame(k);
        let numbers = FrameNumbers {
            frame: k as u64,
            time: k as f64 * PERIOD,
            state: "tracking".into(),
            state_code: 1,
            centre: Some(Point { x: 14.5 + k as f64, y: 14.5 }),
            pan_deg: Some(0.5 * k as f64),
            ..Default::default()
        };
        let annotations = Annotations {
            outline: vec![(10.0 + k as f64, 10.0), (19.0 + k as f64, 19.0)],
            centre: Some((14.5 + k as f64, 14.5)),
            text: "tracking".into(),
        };
        recorder.frame(k as f64 * PERIOD, &image, &numbers, &annotations, &calibration).expect("frame");
        frames.push(image);
    }
    assert_eq!(recorder.finish().expect("finish"), FRAMES as u64);
    frames
}

fn temp_path(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("vservo-foxglove-readback-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(name)
}

/// Reads every message: (topic → [(log_time, schema name, schema encoding, message encoding, data)]).
type Messages = BTreeMap<String, Vec<(u64, String, String, String, Vec<u8>)>>;

fn read(path: &std::path::Path) -> Messages {
    let bytes = std::fs::read(path).expect("read the file");
    let mut out = Messages::new();
    for message in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = message.expect("a valid message");
        let schema = m.channel.schema.as_ref().expect("every channel has a schema");
        out.entry(m.channel.topic.clone()).or_default().push((
            m.log_time,
            schema.name.clone(),
            schema.encoding.clone(),
            m.channel.message_encoding.clone(),
            m.data.to_vec(),
        ));
    }
    // The summary section (written at finish) counts the same messages.
    let summary = mcap::Summary::read(&bytes).expect("summary").expect("a summary section");
    let stats = summary.stats.expect("statistics");
    assert_eq!(stats.message_count, 4 * FRAMES as u64);
    assert_eq!(stats.message_start_time, 0);
    assert_eq!(stats.message_end_time, ((FRAMES - 1) as f64 * PERIOD * 1e9).round() as u64);
    out
}

fn check_common(messages: &Messages, image_schema: &str) {
    let expected = [
        (IMAGE_TOPIC, image_schema, "protobuf", "protobuf"),
        (ANNOTATIONS_TOPIC, "foxglove.ImageAnnotations", "protobuf", "protobuf"),
        (TRACK_TOPIC, "vservo.FrameNumbers", "jsonschema", "json"),
        (CAMERA_INFO_TOPIC, "foxglove.CameraCalibration", "protobuf", "protobuf"),
    ];
    assert_eq!(messages.len(), 4, "channels: {:?}", messages.keys().collect::<Vec<_>>());
    for (topic, schema, schema_encoding, encoding) in expected {
        let list = &messages[topic];
        assert_eq!(list.len(), FRAMES, "{topic}");
        for (k, (time, s, se, e, _)) in list.iter().enumerate() {
            assert_eq!(*time, (k as f64 * PERIOD * 1e9).round() as u64, "{topic} message {k}");
            assert_eq!((s.as_str(), se.as_str(), e.as_str()), (schema, schema_encoding, encoding), "{topic}");
        }
    }
    for (k, (time, .., data)) in messages[ANNOTATIONS_TOPIC].iter().enumerate() {
        let a = foxglove::messages::ImageAnnotations::decode(&data[..]).expect("annotations decode");
        let stamp = a.timestamp.expect("stamped");
        assert_eq!(stamp.sec() as u64 * 1_000_000_000 + stamp.nsec() as u64, *time);
        // Foxglove's origin is the pixel's corner: vservo's pixel centres move by ½.
        let circle = a.circles[0].position.expect("centre");
        assert_eq!((circle.x, circle.y), (15.0 + k as f64, 15.0));
        assert_eq!(a.points[0].points.len(), 2);
        assert_eq!(a.points[0].points[0].x, 10.5 + k as f64);
        assert_eq!(a.texts[0].text, "tracking");
    }
    for (k, (.., data)) in messages[TRACK_TOPIC].iter().enumerate() {
        let v: serde_json::Value = serde_json::from_slice(data).expect("JSON");
        assert_eq!(v["frame"], k as u64);
        assert_eq!(v["state"], "tracking");
        assert_eq!(v["centre"]["x"], 14.5 + k as f64);
        assert_eq!(v["pan_deg"], 0.5 * k as f64);
        assert!(v.get("tilt_deg").is_none(), "absent values are left out");
    }
    for (.., data) in &messages[CAMERA_INFO_TOPIC] {
        let c = foxglove::messages::CameraCalibration::decode(&data[..]).expect("calibration decode");
        assert_eq!((c.width, c.height), (64, 48));
        assert_eq!(c.k, vec![55.4, 0.0, 31.5, 0.0, 55.4, 23.5, 0.0, 0.0, 1.0]);
        assert_eq!(c.p.len(), 12);
        assert_eq!(c.distortion_model, "plumb_bob");
    }
}

#[test]
fn raw_frames_read_back_byte_for_byte() {
    let path = temp_path("raw.mcap");
    let frames = record(&path, ImageFormat::Raw);
    let messages = read(&path);
    check_common(&messages, "foxglove.RawImage");
    for (k, (.., data)) in messages[IMAGE_TOPIC].iter().enumerate() {
        let image = foxglove::messages::RawImage::decode(&data[..]).expect("raw image decode");
        assert_eq!((image.width, image.height, image.step), (64, 48, 64));
        assert_eq!(image.encoding, "mono8");
        assert_eq!(&image.data[..], frames[k].as_slice());
    }
    std::fs::remove_file(&path).ok();
}

#[test]
fn png_frames_decode_to_the_same_pixels() {
    let path = temp_path("png.mcap");
    let frames = record(&path, ImageFormat::Png);
    let messages = read(&path);
    check_common(&messages, "foxglove.CompressedImage");
    for (k, (.., data)) in messages[IMAGE_TOPIC].iter().enumerate() {
        let image = foxglove::messages::CompressedImage::decode(&data[..]).expect("compressed image decode");
        assert_eq!(image.format, "png");
        let decoded = image::load_from_memory(&image.data).expect("a PNG").into_luma8();
        assert_eq!(decoded.as_raw().as_slice(), frames[k].as_slice());
    }
    std::fs::remove_file(&path).ok();
}

#[test]
fn schemas_are_foxgloves_descriptors() {
    let path = temp_path("schemas.mcap");
    record(&path, ImageFormat::Jpeg(80));
    let bytes = std::fs::read(&path).expect("read");
    let summary = mcap::Summary::read(&bytes).expect("summary").expect("summary section");
    let mut names = Vec::new();
    for schema in summary.schemas.values() {
        names.push(schema.name.clone());
        match schema.encoding.as_str() {
            "protobuf" => {
                let set = prost_types::FileDescriptorSet::decode(&schema.data[..]).expect("descriptors");
                let short = schema.name.strip_prefix("foxglove.").expect("foxglove package");
                assert!(
                    set.file.iter().any(
                        |f| f.package() == "foxglove" && f.message_type.iter().any(|m| m.name() == short)
                    ),
                    "{} is described",
                    schema.name
                );
            }
            "jsonschema" => {
                let v: serde_json::Value = serde_json::from_slice(&schema.data).expect("JSON schema");
                assert_eq!(v["type"], "object");
                assert!(v["properties"]["centre"].is_object());
            }
            other => panic!("schema encoding {other}"),
        }
    }
    names.sort();
    assert_eq!(
        names,
        [
            "foxglove.CameraCalibration",
            "foxglove.CompressedImage",
            "foxglove.ImageAnnotations",
            "vservo.FrameNumbers"
        ]
    );
    std::fs::remove_file(&path).ok();
}
