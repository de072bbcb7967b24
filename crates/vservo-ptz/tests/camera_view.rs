//! The emulator as a camera: `stream_video` renders the scene from the emulated head's angles
//! and writes a Y4M stream that reads back frame for frame.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use nalgebra::Isometry3;
use vservo::camera::CameraIntrinsics;
use vservo::render::{Patch, RenderSettings, Scene, Texture};
use vservo::tracking::FrameSource;
use vservo_ptz::{
    stream_video, EmulatedProtocol, Emulator, EmulatorConfig, SceneCamera, SpeedTable, StreamConfig,
};
use vservo_video::Y4mReader;

/// Column centre of the pixels that are not the background.
fn object_column(image: &vservo::image::GrayImage) -> f64 {
    let (w, h) = image.dimensions();
    let (mut sum, mut n) = (0.0, 0.0);
    for v in 0..h {
        for u in 0..w {
            if image.at(u, v) != 128 {
                sum += u as f64;
                n += 1.0;
            }
        }
    }
    assert!(n > 0.0, "no object in the frame");
    sum / n
}

#[test]
fn the_stream_shows_the_scene_from_the_heads_angles() {
    let emulator = Emulator::start(EmulatorConfig::new(
        EmulatedProtocol::ViscaUdp,
        SpeedTable::load("sony-evi-d100").unwrap(),
    ))
    .unwrap();
    // A 0.4 m square 3 m ahead and 0.5 m to the right; nothing else (background 128).
    let mut scene = Scene::new();
    let texture = Arc::new(Texture::noise(3, 64, 2.0, 40.0).unwrap());
    scene.push(Patch::rectangle(texture, 0.4, 0.4, Isometry3::translation(0.5, 0.0, 3.0)).unwrap());
    let intrinsics = CameraIntrinsics::centred(200.0, 160, 120).unwrap();
    let settings = RenderSettings { background: 128.0, ..RenderSettings::default() };
    let mut camera = SceneCamera::new(scene, intrinsics, settings).unwrap();
    // The head turned right by the square's bearing: the square is at the centre.
    emulator.set_position((0.5f64 / 3.0).atan().to_degrees(), 0.0);
    let (reader, writer) = std::io::pipe().unwrap();
    let read = std::thread::spawn(move || {
        let mut video = Y4mReader::new(std::io::BufReader::new(reader)).unwrap();
        let mut columns = Vec::new();
        while let Some(frame) = video.next_frame().unwrap() {
            assert_eq!(frame.image.dimensions(), (160, 120));
            columns.push(object_column(&frame.image));
        }
        (video.frame_rate(), columns)
    });
    let mut config = StreamConfig::new(50.0);
    config.frames = Some(5);
    let report =
        stream_video(&emulator, &mut camera, move || Ok(writer), &config, &AtomicBool::new(false)).unwrap();
    assert_eq!(report.frames, 5);
    let (fps, columns) = read.join().unwrap();
    assert_eq!(fps, Some(50.0));
    assert_eq!(columns.len(), 5);
    for c in columns {
        // The centre column is 79.5; the texture's own gray levels make the mean uneven by
        // well under a pixel.
        assert!((c - 79.5).abs() < 1.0, "object at column {c}");
    }
}

#[test]
fn a_reader_that_takes_nothing_ends_the_stream_with_an_error() {
    let emulator = Emulator::start(EmulatorConfig::new(
        EmulatedProtocol::ViscaUdp,
        SpeedTable::load("sony-evi-d100").unwrap(),
    ))
    .unwrap();
    let intrinsics = CameraIntrinsics::centred(200.0, 160, 120).unwrap();
    let mut camera = SceneCamera::new(Scene::new(), intrinsics, RenderSettings::default()).unwrap();
    // A pipe nobody reads: it fills, then the writer blocks.
    let (reader, writer) = std::io::pipe().unwrap();
    let mut config = StreamConfig::new(200.0);
    config.write_timeout = std::time::Duration::from_millis(300);
    let started = std::time::Instant::now();
    let e = stream_video(&emulator, &mut camera, move || Ok(writer), &config, &AtomicBool::new(false))
        .unwrap_err();
    assert!(e.to_string().contains("took no frame for 0.3 s"), "{e}");
    assert!(started.elapsed() < std::time::Duration::from_secs(5));
    drop(reader);
}
