//! The recorder's cost per 640×480 frame, by image format (a measurement, not a check: run
//! with `cargo test -p vservo-foxglove --test cost -- --ignored --nocapture`, the test
//! profile's opt-level 2).

use std::time::Instant;

use vservo::image::GrayImage;
use vservo::tracking::{TrackState, TrackUpdate};
use vservo_foxglove::{
    Annotations, Calibration, FrameNumbers, ImageFormat, Point, Recorder, RecorderOptions,
};

#[test]
#[ignore = "a measurement: prints the median cost per frame"]
fn cost_per_640x480_frame() {
    let dir = std::env::temp_dir().join(format!("vservo-foxglove-cost-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A textured frame (a noise-free ramp pattern and a square), as the synthetic videos.
    let frames: Vec<GrayImage> = (0..8)
        .map(|k| {
            GrayImage::from_fn(640, 480, |u, v| {
                let inside = (200 + 4 * k..320 + 4 * k).contains(&u) && (180..300).contains(&v);
                if inside {
                    (60 + (u * 37 + v * 91 + (u * v) % 13 * 17) % 140) as u8
                } else {
                    (100 + (u / 8 + v / 8) % 40) as u8
                }
            })
        })
        .collect();
    let calibration = Calibration::pinhole(554.3, 554.3, 319.5, 239.5, 640, 480);
    // A 120×120 support: 476 outline points, as a tracked square of that size.
    let mask = vservo::detection::SupportMask::from_fn(640, 480, |u, v| {
        (200..320).contains(&u) && (180..300).contains(&v)
    });
    let update = TrackUpdate {
        state: TrackState::Tracking,
        frame: 0,
        time: 0.0,
        started: false,
        centre: None,
        centre_normalized: None,
        motion: None,
        image_velocity: None,
        object_motion: None,
        object_motion_filtered: None,
        support_area: 14400,
        support_share: Some(0.98),
        mean_weight: Some(0.9),
        appearance_score: None,
    };
    let annotations =
        Annotations { centre: Some((259.5, 239.5)), ..Annotations::from_track(&update, Some(&mask)) };
    let n = 200;
    for (name, format) in [
        ("none (numbers, annotations, calibration)", ImageFormat::None),
        ("raw mono8", ImageFormat::Raw),
        ("png", ImageFormat::Png),
        ("jpeg q90", ImageFormat::Jpeg(90)),
    ] {
        let path = dir.join("cost.mcap");
        let mut recorder =
            Recorder::create(&path, RecorderOptions { image: format, time_origin_ns: 0 }).unwrap();
        let mut times = Vec::with_capacity(n);
        for k in 0..n {
            let mut numbers = FrameNumbers::from_track(k as u64, &update);
            numbers.centre = Some(Point { x: 259.5, y: 239.5 });
            let t = Instant::now();
            recorder
                .frame(k as f64 * 0.04, &frames[k % frames.len()], &numbers, &annotations, &calibration)
                .unwrap();
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let t = Instant::now();
        recorder.finish().unwrap();
        let finish_ms = t.elapsed().as_secs_f64() * 1e3;
        times.sort_by(f64::total_cmp);
        let size = std::fs::metadata(&path).unwrap().len() as f64 / n as f64 / 1024.0;
        println!(
            "{name:<42} median {:.3} ms/frame (p10 {:.3}, p90 {:.3}), finish {finish_ms:.1} ms, {size:.1} KiB/frame",
            times[n / 2],
            times[n / 10],
            times[9 * n / 10]
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
