//! The live server seen by a WebSocket client vservo did not write (`tungstenite`, sync), on
//! 127.0.0.1: the handshake on the Foxglove v1 subprotocol, the `advertise` of the four
//! channels, a `subscribe` by channel id, then frames and numbers as binary `MessageData`
//! (opcode 1, subscription id, log time, payload). Every read has a timeout and the loop is
//! bounded in frames and in time.
#![cfg(feature = "live")]

use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use prost::Message as _;
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;
use vservo::image::GrayImage;
use vservo_foxglove::{
    Annotations, Calibration, FrameNumbers, ImageFormat, Recorder, RecorderOptions, Sinks, ANNOTATIONS_TOPIC,
    CAMERA_INFO_TOPIC, IMAGE_TOPIC, TRACK_TOPIC,
};

/// The Foxglove WebSocket protocol v1 as the SDK names it (the messages of
/// `foxglove.websocket.v1`; the SDK's server negotiates only its `foxglove.sdk.*` names).
const SUBPROTOCOL: &str = "foxglove.sdk.v1";

fn is_timeout(e: &tungstenite::Error) -> bool {
    matches!(e, tungstenite::Error::Io(io) if matches!(io.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut))
}

#[test]
fn a_client_subscribes_and_receives_frames_and_numbers() {
    let sinks = Sinks { mcap: None, live: Some(("127.0.0.1".into(), 0)) };
    let mut recorder = Recorder::new(&sinks, RecorderOptions { image: ImageFormat::Raw, time_origin_ns: 0 })
        .expect("server starts");
    let port = recorder.live_port().expect("serving");
    let stream = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    stream.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    stream.set_write_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut request = format!("ws://127.0.0.1:{port}/").into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().unwrap());
    let (mut ws, response) = tungstenite::client(request, stream).expect("WebSocket handshake");
    assert_eq!(
        response.headers().get("Sec-WebSocket-Protocol").and_then(|v| v.to_str().ok()),
        Some(SUBPROTOCOL)
    );
    ws.get_ref().set_read_timeout(Some(Duration::from_millis(20))).unwrap();

    let calibration = Calibration::pinhole(55.4, 55.4, 31.5, 23.5, 64, 48);
    let mut channels: BTreeMap<u64, String> = BTreeMap::new();
    let mut subscriptions: BTreeMap<u32, String> = BTreeMap::new();
    let mut received: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut frame = 0u64;
    let done = |r: &BTreeMap<String, Vec<(u64, Vec<u8>)>>| {
        [IMAGE_TOPIC, TRACK_TOPIC, ANNOTATIONS_TOPIC, CAMERA_INFO_TOPIC]
            .iter()
            .all(|t| r.get(*t).is_some_and(|m| m.len() >= 3))
    };
    while !done(&received) && frame < 2000 && Instant::now() < deadline {
        // One frame a round once subscribed: the server sends only what is logged after.
        if subscriptions.len() == 4 {
            let image = GrayImage::from_fn(64, 48, |u, v| ((u + v + frame as usize) % 256) as u8);
            let time = frame as f64 * 0.04;
            let numbers = FrameNumbers {
                frame,
                time,
                state: "tracking".into(),
                state_code: 1,
                pan_deg: Some(frame as f64),
                ..Default::default()
            };
            let annotations =
                Annotations { outline: vec![], centre: Some((3.0, 4.0)), text: "tracking".into() };
            recorder.frame(time, &image, &numbers, &annotations, &calibration).expect("frame");
            frame += 1;
        }
        match ws.read() {
            Ok(Message::Text(text)) => {
                let v: serde_json::Value = serde_json::from_str(&text).expect("JSON from the server");
                if v["op"] == "advertise" {
                    for c in v["channels"].as_array().expect("channels") {
                        channels.insert(
                            c["id"].as_u64().expect("id"),
                            c["topic"].as_str().expect("topic").into(),
                        );
                        let expected = match c["topic"].as_str().unwrap() {
                            TRACK_TOPIC => ("json", "jsonschema", "vservo.FrameNumbers"),
                            IMAGE_TOPIC => ("protobuf", "protobuf", "foxglove.RawImage"),
                            ANNOTATIONS_TOPIC => ("protobuf", "protobuf", "foxglove.ImageAnnotations"),
                            CAMERA_INFO_TOPIC => ("protobuf", "protobuf", "foxglove.CameraCalibration"),
                            other => panic!("unexpected channel {other}"),
                        };
                        assert_eq!(
                            (
                                c["encoding"].as_str().unwrap(),
                                c["schemaEncoding"].as_str().unwrap(),
                                c["schemaName"].as_str().unwrap()
                            ),
                            expected
                        );
                    }
                    if channels.len() == 4 && subscriptions.is_empty() {
                        let list: Vec<_> = channels
                            .iter()
                            .enumerate()
                            .map(|(i, (id, topic))| {
                                subscriptions.insert(i as u32 + 1, topic.clone());
                                serde_json::json!({ "id": i + 1, "channelId": id })
                            })
                            .collect();
                        let subscribe = serde_json::json!({ "op": "subscribe", "subscriptions": list });
                        ws.send(Message::text(subscribe.to_string())).expect("subscribe");
                    }
                }
            }
            Ok(Message::Binary(data)) => {
                assert_eq!(data[0], 1, "MessageData opcode");
                let id = u32::from_le_bytes(data[1..5].try_into().unwrap());
                let log_time = u64::from_le_bytes(data[5..13].try_into().unwrap());
                let topic = subscriptions.get(&id).expect("a subscription of ours").clone();
                received.entry(topic).or_default().push((log_time, data[13..].to_vec()));
            }
            Ok(_) => {}
            Err(e) if is_timeout(&e) => {}
            Err(e) => panic!("WebSocket read: {e}"),
        }
    }
    assert!(
        done(&received),
        "after {frame} frames: {:?}",
        received.iter().map(|(t, m)| (t, m.len())).collect::<Vec<_>>()
    );
    for (log_time, data) in &received[IMAGE_TOPIC] {
        let image = foxglove::messages::RawImage::decode(&data[..]).expect("RawImage");
        assert_eq!((image.width, image.height, image.encoding.as_str()), (64, 48, "mono8"));
        let stamp = image.timestamp.expect("stamped");
        assert_eq!(stamp.sec() as u64 * 1_000_000_000 + stamp.nsec() as u64, *log_time);
        // The pattern of the frame its time names.
        let k = (*log_time as f64 / 0.04e9).round() as usize;
        assert_eq!(image.data[1], ((1 + k) % 256) as u8);
    }
    let mut last = None;
    for (log_time, data) in &received[TRACK_TOPIC] {
        let v: serde_json::Value = serde_json::from_slice(data).expect("JSON numbers");
        let k = v["frame"].as_u64().unwrap();
        assert_eq!(*log_time, (k as f64 * 0.04 * 1e9).round() as u64);
        assert_eq!(v["pan_deg"], k as f64);
        assert!(last.is_none_or(|l| k > l), "frames in order");
        last = Some(k);
    }
    recorder.finish().expect("finish");
}
