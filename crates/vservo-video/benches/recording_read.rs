//! Reading the same 640×480 mono8 frames from a Y4M file and from an MCAP file of
//! `sensor_msgs/msg/Image` messages (as rosbag2 stores them), both from files in the page
//! cache, on one core: frames per second of the whole read (parse, decode, the gray image).
//! The MCAP file with uncompressed chunks (what `rosbags` writes) and with zstd chunks
//! (rosbag2's default); then the floors of two stages, the file read alone and the zstd
//! decompression alone.
//!
//! `cargo bench -p vservo-video --bench recording_read`

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use mcap::records::MessageHeader;
use vservo::image::GrayImage;
use vservo::tracking::FrameSource;
use vservo_video::mcap_source::{McapSource, RecordingOptions};
use vservo_video::{Y4mColour, Y4mReader, Y4mWriter};

const W: usize = 640;
const H: usize = 480;
const FRAMES: usize = 100;

fn frame(k: usize) -> GrayImage {
    GrayImage::from_fn(W, H, |u, v| ((u * 7 + v * 3 + k * 5) % 251) as u8)
}

/// `sensor_msgs/msg/Image` in CDR (little-endian): header (stamp, frame_id "camera"),
/// height, width, "mono8", is_bigendian 0, step, data.
fn image_message(k: usize, image: &GrayImage) -> Vec<u8> {
    let mut m = vec![0u8, 1, 0, 0];
    let stamp = k as u64 * 40_000_000;
    m.extend(((stamp / 1_000_000_000) as u32).to_le_bytes());
    m.extend(((stamp % 1_000_000_000) as u32).to_le_bytes());
    m.extend(7u32.to_le_bytes());
    m.extend(b"camera\0");
    m.push(0); // to offset 24
    m.extend((H as u32).to_le_bytes());
    m.extend((W as u32).to_le_bytes());
    m.extend(6u32.to_le_bytes());
    m.extend(b"mono8\0");
    m.push(0); // is_bigendian, at 42
    m.push(0); // to 44
    m.extend((W as u32).to_le_bytes());
    m.extend(((W * H) as u32).to_le_bytes());
    m.extend(image.as_slice());
    m
}

fn files() -> (PathBuf, PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("vservo-bench-recording-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (y4m, plain, zstd) = (dir.join("v.y4m"), dir.join("plain.mcap"), dir.join("zstd.mcap"));
    let mut writer =
        Y4mWriter::new(BufWriter::new(std::fs::File::create(&y4m).unwrap()), W, H, 25.0, Y4mColour::Mono)
            .unwrap();
    for k in 0..FRAMES {
        writer.write_gray(&frame(k)).unwrap();
    }
    writer.finish().unwrap();
    for (path, compression) in [(&plain, None), (&zstd, Some(mcap::Compression::Zstd))] {
        write_mcap(path, compression);
    }
    (y4m, plain, zstd)
}

fn write_mcap(path: &Path, compression: Option<mcap::Compression>) {
    let file = BufWriter::new(std::fs::File::create(path).unwrap());
    let mut writer = mcap::WriteOptions::new().compression(compression).create(file).unwrap();
    let schema = writer.add_schema("sensor_msgs/msg/Image", "ros2msg", b"").unwrap();
    let channel = writer.add_channel(schema, "/camera/image_raw", "cdr", &BTreeMap::new()).unwrap();
    for k in 0..FRAMES {
        let t = k as u64 * 40_000_000;
        let header = MessageHeader { channel_id: channel, sequence: k as u32, log_time: t, publish_time: t };
        writer.write_to_known_channel(&header, &image_message(k, &frame(k))).unwrap();
    }
    writer.finish().unwrap();
}

fn read_all(mut source: impl FrameSource) -> usize {
    let mut n = 0;
    while let Some(frame) = source.next_frame().unwrap() {
        n += usize::from(frame.image.at(1, 1) != 0);
    }
    n
}

fn read(c: &mut Criterion) {
    let (y4m, plain, zstd) = files();
    let mut group = c.benchmark_group("recording_read_640x480_mono8");
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.sample_size(20);
    // Alternated in one run: y4m, mcap, y4m, mcap-zstd.
    group.bench_function("y4m", |b| b.iter(|| read_all(Y4mReader::open(&y4m).unwrap())));
    group.bench_function("mcap", |b| {
        b.iter(|| read_all(McapSource::open(&plain, &RecordingOptions::default()).unwrap()))
    });
    group.bench_function("y4m_again", |b| b.iter(|| read_all(Y4mReader::open(&y4m).unwrap())));
    group.bench_function("mcap_zstd", |b| {
        b.iter(|| read_all(McapSource::open(&zstd, &RecordingOptions::default()).unwrap()))
    });
    // The stages' floors, for the costs above: the plain file read whole into a reused
    // buffer (the copy out of the page cache that every reader makes), and the zstd
    // decompression alone of the same messages in chunks of the mcap writer's default size
    // (1 MiB) and level.
    let mut buffer = vec![0u8; std::fs::metadata(&plain).unwrap().len() as usize];
    group.bench_function("file_read_only", |b| {
        b.iter(|| {
            use std::io::Read;
            std::fs::File::open(&plain).unwrap().read_exact(&mut buffer).unwrap();
            buffer[1]
        })
    });
    let messages: Vec<u8> = (0..FRAMES).flat_map(|k| image_message(k, &frame(k))).collect();
    let chunks: Vec<(usize, Vec<u8>)> =
        messages.chunks(1 << 20).map(|c| (c.len(), zstd::bulk::compress(c, 0).unwrap())).collect();
    let mut decoder = zstd::bulk::Decompressor::new().unwrap();
    let mut out = vec![0u8; 1 << 20];
    group.bench_function("zstd_decompress_only", |b| {
        b.iter(|| {
            chunks
                .iter()
                .map(|(n, c)| decoder.decompress_to_buffer(&c[..], &mut out[..*n]).unwrap())
                .sum::<usize>()
        })
    });
    group.finish();
    let _ = std::fs::remove_dir_all(y4m.parent().unwrap());
}

criterion_group!(benches, read);
criterion_main!(benches);
