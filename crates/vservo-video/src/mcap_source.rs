//! Frames from robotics recordings: the image messages of one topic of an MCAP file (or of
//! the MCAP files of a ROS 2 bag, [`crate::ros_bag`]), as a [`FrameSource`] of gray images.
//!
//! The file is read from start to end, one record at a time ([`crate::mcap_records`]): a
//! frame's pixels are copied once, from the file (uncompressed chunks, as `rosbags` writes
//! them) or from its chunk decompressed (zstd or lz4, rosbag2's default) into the frame;
//! the messages of other topics are passed over unread. Memory is one chunk and a few
//! frames, whatever the file's size. The messages read are:
//!
//! | schema | message encoding | decoded by |
//! | --- | --- | --- |
//! | `sensor_msgs/msg/Image` | `cdr` | [`crate::cdr::Image`], pixels by [`raw_to_gray`] |
//! | `sensor_msgs/msg/CompressedImage` | `cdr` | [`crate::cdr::CompressedImage`], JPEG / PNG |
//! | `foxglove.RawImage` | `protobuf` or `json` | [`crate::image_msg`] |
//! | `foxglove.CompressedImage` | `protobuf` or `json` | [`crate::image_msg`] |
//! | `sensor_msgs/msg/CameraInfo` | `cdr` | [`crate::cdr::CameraInfo`] (the calibration) |
//!
//! The topic is the one asked for, or the recording's only image topic; with several and
//! none asked for, the error lists them. A frame's time is its `header.stamp` (Foxglove's
//! `timestamp`), or the message's log time when the stamp is zero, counted from the first
//! frame's. Frames are delivered in the file's order; stamps that go back or leave gaps are
//! counted in [`RecordingStats`], not hidden or re-sorted.

use std::collections::{HashMap, VecDeque};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use mcap::records::{op, Record};
use vservo::image::GrayImage;
use vservo::tracking::{Frame, FrameSource};

use crate::cdr::{self, CameraInfo};
use crate::error::{check_fps, VideoError};
use crate::image_msg::{
    compressed_to_gray, decode_foxglove_json, decode_foxglove_protobuf, raw_to_gray, RawEncoding, MAX_SIDE,
};
use crate::mcap_records::{Body, Item, RecordError, Records};

/// How the messages of a channel are decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageKind {
    /// `sensor_msgs/msg/Image`, CDR.
    RosImage,
    /// `sensor_msgs/msg/CompressedImage`, CDR.
    RosCompressedImage,
    /// `foxglove.RawImage`, protobuf (`json` false) or JSON.
    FoxgloveRawImage {
        /// JSON rather than protobuf.
        json: bool,
    },
    /// `foxglove.CompressedImage`, protobuf or JSON.
    FoxgloveCompressedImage {
        /// JSON rather than protobuf.
        json: bool,
    },
    /// `sensor_msgs/msg/CameraInfo`, CDR.
    RosCameraInfo,
}

impl MessageKind {
    /// The kind of a channel by its schema name and message encoding, `None` for a message
    /// this module does not read.
    pub fn of(schema_name: &str, message_encoding: &str) -> Option<Self> {
        let json = match message_encoding {
            "json" => true,
            "protobuf" => false,
            "cdr" => {
                return match schema_name {
                    "sensor_msgs/msg/Image" => Some(MessageKind::RosImage),
                    "sensor_msgs/msg/CompressedImage" => Some(MessageKind::RosCompressedImage),
                    "sensor_msgs/msg/CameraInfo" => Some(MessageKind::RosCameraInfo),
                    _ => None,
                }
            }
            _ => return None,
        };
        match schema_name {
            "foxglove.RawImage" => Some(MessageKind::FoxgloveRawImage { json }),
            "foxglove.CompressedImage" => Some(MessageKind::FoxgloveCompressedImage { json }),
            _ => None,
        }
    }

    /// Whether the messages are images (not the calibration).
    pub fn is_image(self) -> bool {
        self != MessageKind::RosCameraInfo
    }
}

/// A channel of a recording: its topic, schema and encoding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// The topic.
    pub topic: String,
    /// The schema's name (`sensor_msgs/msg/Image`).
    pub schema: String,
    /// The message encoding (`cdr`, `protobuf`, `json`).
    pub message_encoding: String,
}

impl ChannelInfo {
    /// How its messages are decoded, `None` if not read here.
    pub fn kind(&self) -> Option<MessageKind> {
        MessageKind::of(&self.schema, &self.message_encoding)
    }
}

/// Which topic to read, and the frame rate to use.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordingOptions {
    /// The image topic; `None`: the recording's only one.
    pub topic: Option<String>,
    /// Frames per second: when given, frame `i` is at `i / fps` seconds and the stamps only
    /// go into [`RecordingStats`].
    pub fps: Option<f64>,
}

/// What reading a recording found: the topic, how the frames were timed, the stamps that
/// went back (reordering) or skipped (gaps), and the calibration it carried. Updated as
/// frames are read; shared ([`McapSource::stats`]) so that a caller reading the source
/// on another thread can see it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordingStats {
    /// The image topic read.
    pub topic: String,
    /// Its schema.
    pub schema: String,
    /// Frames delivered.
    pub frames: usize,
    /// Frames timed by their header stamp.
    pub stamped_by_header: usize,
    /// Frames timed by their log time (a zero header stamp).
    pub stamped_by_log_time: usize,
    /// The camera_info topic whose first message is [`Self::camera_info`], if any.
    pub camera_info_topic: Option<String>,
    /// The first `sensor_msgs/msg/CameraInfo` of that topic (read ahead with the first
    /// frames when it comes within them).
    pub camera_info: Option<CameraInfo>,
    /// Why that message could not be decoded, if it could not.
    pub camera_info_error: Option<String>,
    /// The first frame's stamp (ns, on the recording's clock).
    pub first_stamp_ns: Option<i64>,
    stamps_ns: Vec<i64>,
}

/// An interval more than this times the median interval is a gap.
pub const GAP_FACTOR: f64 = 1.5;

impl RecordingStats {
    /// The frames' stamps (ns), in the order delivered.
    pub fn stamps_ns(&self) -> &[i64] {
        &self.stamps_ns
    }

    fn intervals(&self) -> impl Iterator<Item = i64> + '_ {
        self.stamps_ns.windows(2).map(|w| w[1] - w[0])
    }

    /// Frames whose stamp is earlier than the frame before them.
    pub fn reordered(&self) -> usize {
        self.intervals().filter(|&d| d < 0).count()
    }

    /// Frames whose stamp equals the frame before them.
    pub fn repeated_stamps(&self) -> usize {
        self.intervals().filter(|&d| d == 0).count()
    }

    /// The median of the positive intervals between consecutive stamps (s).
    pub fn median_interval(&self) -> Option<f64> {
        let mut positive: Vec<i64> = self.intervals().filter(|&d| d > 0).collect();
        if positive.is_empty() {
            return None;
        }
        positive.sort_unstable();
        Some(positive[positive.len() / 2] as f64 / 1e9)
    }

    /// Intervals longer than [`GAP_FACTOR`] times the median: `(frame index after the gap,
    /// interval in s)`.
    pub fn gaps(&self) -> Vec<(usize, f64)> {
        let Some(median) = self.median_interval() else { return Vec::new() };
        self.intervals()
            .enumerate()
            .filter(|&(_, d)| d as f64 / 1e9 > GAP_FACTOR * median)
            .map(|(i, d)| (i + 1, d as f64 / 1e9))
            .collect()
    }

    /// One line for a user: frames, timing, gaps and reordering.
    pub fn describe(&self) -> String {
        let gaps = self.gaps();
        let longest = gaps.iter().map(|g| g.1).fold(0.0, f64::max);
        format!(
            "topic {} ({}): {} frames ({} stamped by header, {} by log time); median interval {}; \
             {} gap(s) over {GAP_FACTOR}x the median{}; {} frame(s) stamped before the previous one; \
             {} repeated stamp(s)",
            self.topic,
            self.schema,
            self.frames,
            self.stamped_by_header,
            self.stamped_by_log_time,
            self.median_interval().map_or("-".into(), |m| format!("{:.6} s", m)),
            gaps.len(),
            if gaps.is_empty() { String::new() } else { format!(" (longest {longest:.6} s)") },
            self.reordered(),
            self.repeated_stamps(),
        )
    }
}

/// The stats of a source, shared with whoever holds a clone.
pub type SharedStats = Arc<Mutex<RecordingStats>>;

/// The frames read ahead when opening: the frame rate is the median rate over them.
pub const READ_AHEAD_FRAMES: usize = 16;
/// Largest MCAP record accepted (bytes): a bigger length in a damaged file is refused
/// before allocating.
pub const MAX_RECORD_BYTES: usize = 1 << 30;

/// Bytes of an image message read before its pixels: enough for the fields before them
/// with any usual frame id and encoding; a longer start is read the slow way, whole.
const IMAGE_PREFIX_BYTES: usize = 512;

/// Reads the channels of an MCAP file from its summary section, without reading the data;
/// `None` when the file has no summary (a file whose writer was interrupted).
pub fn summary_channels(path: &Path) -> crate::Result<Option<Vec<ChannelInfo>>> {
    let io = |e| VideoError::io(path.display().to_string(), e);
    let mut file = File::open(path).map_err(io)?;
    let len = file.seek(SeekFrom::End(0)).map_err(io)?;
    // The footer record (opcode, length 20, summary start, summary offset start, crc) and
    // the closing magic.
    const TAIL: u64 = 1 + 8 + 20 + 8;
    if len < TAIL + 8 {
        return Ok(None);
    }
    let mut tail = [0u8; TAIL as usize];
    file.seek(SeekFrom::Start(len - TAIL)).map_err(io)?;
    file.read_exact(&mut tail).map_err(io)?;
    if tail[0] != op::FOOTER || &tail[29..] != mcap::MAGIC {
        return Ok(None);
    }
    let summary_start = u64::from_le_bytes(tail[9..17].try_into().expect("8 bytes"));
    if summary_start == 0
        || summary_start >= len - TAIL
        || len - TAIL - summary_start > MAX_RECORD_BYTES as u64
    {
        return Ok(None);
    }
    let mut summary = vec![0u8; (len - TAIL - summary_start) as usize];
    file.seek(SeekFrom::Start(summary_start)).map_err(io)?;
    file.read_exact(&mut summary).map_err(io)?;
    let mut schemas = HashMap::new();
    let mut channels = Vec::new();
    let mut at = 0usize;
    while at + 9 <= summary.len() {
        let opcode = summary[at];
        let length = u64::from_le_bytes(summary[at + 1..at + 9].try_into().expect("8 bytes"));
        let Some(body) = usize::try_from(length).ok().and_then(|n| summary.get(at + 9..at + 9 + n)) else {
            return Ok(None);
        };
        at += 9 + body.len();
        match mcap::parse_record(opcode, body) {
            Ok(Record::Schema { header, .. }) => {
                schemas.insert(header.id, header.name);
            }
            Ok(Record::Channel(c)) => channels.push(c),
            Ok(_) => {}
            Err(_) => return Ok(None),
        }
    }
    Ok(Some(
        channels
            .into_iter()
            .map(|c| ChannelInfo {
                schema: schemas.get(&c.schema_id).cloned().unwrap_or_default(),
                topic: c.topic,
                message_encoding: c.message_encoding,
            })
            .collect(),
    ))
}

/// Every channel of the files, by a full read when a file has no summary.
fn list_channels(label: &str, files: &[PathBuf]) -> crate::Result<Vec<ChannelInfo>> {
    let mut all = Vec::new();
    for path in files {
        if let Some(channels) = summary_channels(path)? {
            all.extend(channels);
            continue;
        }
        let mut records = Records::new(label.to_string(), vec![path.clone()]);
        loop {
            match records.next(&|_| false) {
                Ok(Some(Item::Channel(_, info))) => all.push(info),
                Ok(Some(Item::Message(..))) => {}
                Ok(None) => break,
                Err((what, offset)) => {
                    return Err(VideoError::Recording {
                        input: label.to_string(),
                        topic: None,
                        message: None,
                        offset: Some(offset),
                        what,
                    })
                }
            }
        }
    }
    let mut seen = std::collections::HashSet::new();
    all.retain(|c| seen.insert((c.topic.clone(), c.schema.clone())));
    Ok(all)
}

/// The image topic to read: the one asked for, or the only one.
fn choose_topic(label: &str, channels: &[ChannelInfo], topic: Option<&str>) -> crate::Result<ChannelInfo> {
    let images: Vec<&ChannelInfo> =
        channels.iter().filter(|c| c.kind().is_some_and(MessageKind::is_image)).collect();
    let listing = || {
        if images.is_empty() {
            let all: Vec<String> = channels
                .iter()
                .map(|c| format!("{} ({}, {})", c.topic, c.schema, c.message_encoding))
                .collect();
            format!(
                "no image topic (sensor_msgs/msg/Image or CompressedImage in cdr, foxglove.RawImage or \
                 CompressedImage in protobuf or json); the topics are: {}",
                if all.is_empty() { "none".into() } else { all.join(", ") }
            )
        } else {
            let list: Vec<String> = images.iter().map(|c| format!("{} ({})", c.topic, c.schema)).collect();
            format!("the image topics are: {}", list.join(", "))
        }
    };
    let fail = |what: String| VideoError::Recording {
        input: label.into(),
        topic: topic.map(str::to_string),
        message: None,
        offset: None,
        what,
    };
    match topic {
        Some(name) => match channels.iter().find(|c| c.topic == name) {
            Some(c) if c.kind().is_some_and(MessageKind::is_image) => Ok(c.clone()),
            Some(c) => Err(fail(format!(
                "topic {name} carries {} in {}, not an image vservo reads; {}",
                c.schema,
                c.message_encoding,
                listing()
            ))),
            None => Err(fail(format!("no topic {name}; {}", listing()))),
        },
        None => match images[..] {
            [one] => Ok(one.clone()),
            [] => Err(fail(listing())),
            _ => Err(fail(format!("several image topics, choose one with --topic: {}", listing()))),
        },
    }
}

/// The camera_info topic that goes with an image topic: the only one, or the one in the
/// image topic's namespace (`/cam/image_raw` → `/cam/camera_info`).
fn camera_info_topic(channels: &[ChannelInfo], image_topic: &str) -> Option<String> {
    let infos: Vec<&ChannelInfo> =
        channels.iter().filter(|c| c.kind() == Some(MessageKind::RosCameraInfo)).collect();
    let namespace = image_topic.rsplit_once('/').map_or("", |(ns, _)| ns);
    match infos[..] {
        [one] => Some(one.topic.clone()),
        _ => infos
            .iter()
            .find(|c| c.topic.rsplit_once('/').map_or("", |(ns, _)| ns) == namespace)
            .map(|c| c.topic.clone()),
    }
}

enum Pending {
    Frame { stamp_ns: i64, by_header: bool, image: GrayImage },
    Error(VideoError),
}

/// The frames of one image topic of one or more MCAP files (see the module).
///
/// An error (a damaged chunk, a message that does not decode) names the input, the topic,
/// the message's index among the topic's messages and the byte offset; it ends the
/// source, after the frames before it were delivered.
pub struct McapSource {
    records: Records,
    topic: ChannelInfo,
    kind: MessageKind,
    info_topic: Option<String>,
    channel_ids: HashMap<u16, MessageKind>,
    message_index: usize,
    frame_index: usize,
    pending: VecDeque<Pending>,
    done: bool,
    fps_override: Option<f64>,
    frame_rate: Option<f64>,
    dimensions: Option<(usize, usize)>,
    stats: SharedStats,
}

impl std::fmt::Debug for McapSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapSource").field("input", &self.records.label).field("topic", &self.topic).finish()
    }
}

impl McapSource {
    /// Opens an MCAP file.
    ///
    /// ```no_run
    /// use vservo::tracking::FrameSource;
    /// use vservo_video::mcap_source::{McapSource, RecordingOptions};
    /// let options = RecordingOptions { topic: Some("/camera/image_raw".into()), fps: None };
    /// let mut source = McapSource::open("run.mcap".as_ref(), &options)?;
    /// while let Some(frame) = source.next_frame()? {
    ///     println!("frame {} at {:.3} s", frame.index, frame.time);
    /// }
    /// println!("{}", source.stats().lock().unwrap().describe());
    /// # Ok::<(), vservo_video::VideoError>(())
    /// ```
    pub fn open(path: &Path, options: &RecordingOptions) -> crate::Result<Self> {
        Self::open_files(&path.display().to_string(), vec![path.to_path_buf()], options)
    }

    /// Opens the MCAP files of one recording, read in turn (a bag split into several).
    pub fn open_files(label: &str, files: Vec<PathBuf>, options: &RecordingOptions) -> crate::Result<Self> {
        if let Some(rate) = options.fps {
            check_fps(rate)?;
        }
        let channels = list_channels(label, &files)?;
        let topic = choose_topic(label, &channels, options.topic.as_deref())?;
        let kind = topic.kind().expect("an image topic");
        let info_topic = camera_info_topic(&channels, &topic.topic);
        let stats = RecordingStats {
            topic: topic.topic.clone(),
            schema: topic.schema.clone(),
            camera_info_topic: info_topic.clone(),
            ..RecordingStats::default()
        };
        let mut source = Self {
            records: Records::new(label.to_string(), files),
            topic,
            kind,
            info_topic,
            channel_ids: HashMap::new(),
            message_index: 0,
            frame_index: 0,
            pending: VecDeque::new(),
            done: false,
            fps_override: options.fps,
            frame_rate: options.fps,
            dimensions: None,
            stats: Arc::new(Mutex::new(stats)),
        };
        source.read_ahead()?;
        Ok(source)
    }

    /// The image topic read.
    pub fn topic(&self) -> &ChannelInfo {
        &self.topic
    }

    /// The stats, shared: they grow as frames are read.
    pub fn stats(&self) -> SharedStats {
        Arc::clone(&self.stats)
    }

    /// Reads the first frames (and the calibration when it comes among them), for the rate
    /// and size; an error among them is kept for its turn.
    fn read_ahead(&mut self) -> crate::Result<()> {
        let mut frames = 0;
        let mut stamps = Vec::new();
        while frames < READ_AHEAD_FRAMES && !self.done {
            match self.read_one() {
                Some(Pending::Frame { stamp_ns, by_header, image }) => {
                    frames += 1;
                    stamps.push(stamp_ns);
                    self.dimensions.get_or_insert(image.dimensions());
                    self.pending.push_back(Pending::Frame { stamp_ns, by_header, image });
                }
                Some(error) => {
                    self.pending.push_back(error);
                    self.done = true;
                }
                None => self.done = true,
            }
        }
        if self.fps_override.is_none() {
            let mut intervals: Vec<i64> = stamps.windows(2).map(|w| w[1] - w[0]).filter(|&d| d > 0).collect();
            intervals.sort_unstable();
            self.frame_rate = intervals.get(intervals.len() / 2).map(|&d| 1e9 / d as f64);
        }
        if frames == 0 {
            if let Some(Pending::Error(_)) = self.pending.front() {
                if let Some(Pending::Error(e)) = self.pending.pop_front() {
                    return Err(e);
                }
            }
        }
        Ok(())
    }

    fn error(&self, message: Option<usize>, offset: u64, what: String) -> VideoError {
        VideoError::Recording {
            input: self.records.file_name(),
            topic: Some(self.topic.topic.clone()),
            message,
            offset: Some(offset),
            what,
        }
    }

    /// The next frame or error of the topic from the file, `None` at its end.
    fn read_one(&mut self) -> Option<Pending> {
        loop {
            let ids = &self.channel_ids;
            let item = match self.records.next(&|id| ids.contains_key(&id)) {
                Ok(Some(item)) => item,
                Ok(None) => return None,
                Err((what, offset)) => {
                    return Some(Pending::Error(self.error(Some(self.message_index), offset, what)))
                }
            };
            match item {
                Item::Channel(id, info) => {
                    if info.topic == self.topic.topic && info.kind() == Some(self.kind) {
                        self.channel_ids.insert(id, self.kind);
                    } else if Some(&info.topic) == self.info_topic.as_ref()
                        && info.kind() == Some(MessageKind::RosCameraInfo)
                    {
                        self.channel_ids.insert(id, MessageKind::RosCameraInfo);
                    }
                }
                Item::Message(id, log_time, body) => {
                    if self.channel_ids.get(&id) == Some(&MessageKind::RosCameraInfo) {
                        let data = match body {
                            Body::Memory(data) => data,
                            Body::File { len } => match self.records.read_body(len) {
                                Ok(data) => data,
                                Err((what, offset)) => {
                                    return Some(Pending::Error(self.error(
                                        Some(self.message_index),
                                        offset,
                                        what,
                                    )))
                                }
                            },
                        };
                        let mut stats = self.stats.lock().unwrap_or_else(|p| p.into_inner());
                        if stats.camera_info.is_none() && stats.camera_info_error.is_none() {
                            match CameraInfo::decode(data) {
                                Ok(info) => stats.camera_info = Some(info),
                                Err(e) => stats.camera_info_error = Some(e.to_string()),
                            }
                        }
                        continue;
                    }
                    let index = self.message_index;
                    self.message_index += 1;
                    let decoded = match body {
                        Body::Memory(data) => decode(self.kind, data),
                        Body::File { len } => match decode_from_file(&mut self.records, self.kind, len) {
                            Ok(decoded) => decoded,
                            Err((what, offset)) => {
                                return Some(Pending::Error(self.error(Some(index), offset, what)))
                            }
                        },
                    };
                    return Some(match decoded {
                        Ok((stamp, image)) => {
                            let by_header = stamp.is_some();
                            let stamp_ns = stamp.unwrap_or(log_time.min(i64::MAX as u64) as i64);
                            Pending::Frame { stamp_ns, by_header, image }
                        }
                        Err((offset, what)) => Pending::Error(self.error(Some(index), offset as u64, what)),
                    });
                }
            }
        }
    }
}

/// The result of decoding a message: its stamp and image, or the byte offset in the
/// message and what was wrong.
type Decoded = Result<(Option<i64>, GrayImage), (usize, String)>;

/// Decodes an image message whose `len` bytes are next in the file. A mono8
/// `sensor_msgs/msg/Image` with rows end to end (the common camera frame) has its pixels
/// read from the file straight into the frame; any other message is read whole into a
/// reused buffer and decoded by [`decode`], which gives the same image and the same errors.
fn decode_from_file(records: &mut Records, kind: MessageKind, len: usize) -> Result<Decoded, RecordError> {
    if kind != MessageKind::RosImage {
        return Ok(decode(kind, records.read_body(len)?));
    }
    let mut start = [0u8; IMAGE_PREFIX_BYTES];
    let start = &mut start[..len.min(IMAGE_PREFIX_BYTES)];
    records.read_body_part(start)?;
    if let Ok(f) = cdr::ImageFields::decode(start) {
        let (w, h) = (f.width as usize, f.height as usize);
        let plain = RawEncoding::parse(f.encoding) == Some(RawEncoding::Mono8)
            && (1..=MAX_SIDE).contains(&f.width)
            && (1..=MAX_SIDE).contains(&f.height)
            && f.step == f.width
            && f.data_len >= w * h
            && f.data_offset + f.data_len <= len;
        if plain {
            let stamp = f.header.stamp_ns();
            let mut pixels = vec![0u8; w * h];
            let in_start = (start.len() - f.data_offset).min(w * h);
            pixels[..in_start].copy_from_slice(&start[f.data_offset..f.data_offset + in_start]);
            records.read_body_part(&mut pixels[in_start..])?;
            records.skip_body()?;
            return Ok(GrayImage::from_vec(w, h, pixels)
                .map(|image| (stamp, image))
                .map_err(|e| (0, e.to_string())));
        }
    }
    let mut data = std::mem::take(&mut records.record);
    data.clear();
    data.extend_from_slice(start);
    data.resize(len, 0);
    let read = records.read_body_part(&mut data[start.len()..]);
    let decoded = read.map(|()| decode(kind, &data));
    records.record = data;
    decoded
}

/// Decodes one image message: its stamp (ns) when set, and the gray image; an error is the
/// byte offset in the message and what was wrong.
fn decode(kind: MessageKind, data: &[u8]) -> Result<(Option<i64>, GrayImage), (usize, String)> {
    let cdr_error = |e: cdr::CdrError| (e.offset, format!("{}: {}", e.field, e.what));
    match kind {
        MessageKind::RosImage => {
            let m = cdr::Image::decode(data).map_err(cdr_error)?;
            let data_at = data.len() - m.data.len();
            let image = raw_to_gray(m.width, m.height, m.step, m.encoding, m.is_bigendian, m.data)
                .map_err(|e| (data_at, e))?;
            Ok((m.header.stamp_ns(), image))
        }
        MessageKind::RosCompressedImage => {
            let m = cdr::CompressedImage::decode(data).map_err(cdr_error)?;
            let data_at = data.len() - m.data.len();
            let image = compressed_to_gray(m.format, m.data).map_err(|e| (data_at, e))?;
            Ok((m.header.stamp_ns(), image))
        }
        MessageKind::FoxgloveRawImage { json } | MessageKind::FoxgloveCompressedImage { json } => {
            let compressed = matches!(kind, MessageKind::FoxgloveCompressedImage { .. });
            let m = if json {
                decode_foxglove_json(data).map_err(|e| (0, e))?
            } else {
                decode_foxglove_protobuf(data, compressed)
                    .map_err(|e| (e.offset, format!("protobuf: {}", e.what)))?
            };
            let image = m.to_gray(compressed).map_err(|e| (0, e))?;
            Ok((m.stamp_ns, image))
        }
        MessageKind::RosCameraInfo => Err((0, "a CameraInfo message is not an image".into())),
    }
}

impl FrameSource for McapSource {
    type Error = VideoError;

    fn next_frame(&mut self) -> crate::Result<Option<Frame>> {
        let next = match self.pending.pop_front() {
            Some(p) => Some(p),
            None if self.done => None,
            None => self.read_one(),
        };
        let (stamp_ns, by_header, image) = match next {
            None => {
                self.done = true;
                return Ok(None);
            }
            Some(Pending::Error(e)) => {
                self.done = true;
                self.pending.clear();
                return Err(e);
            }
            Some(Pending::Frame { stamp_ns, by_header, image }) => (stamp_ns, by_header, image),
        };
        let index = self.frame_index;
        self.frame_index += 1;
        let mut stats = self.stats.lock().unwrap_or_else(|p| p.into_inner());
        let first = *stats.first_stamp_ns.get_or_insert(stamp_ns);
        stats.frames += 1;
        stats.stamps_ns.push(stamp_ns);
        if by_header {
            stats.stamped_by_header += 1;
        } else {
            stats.stamped_by_log_time += 1;
        }
        // Nanosecond integers below 2^53 are exact in f64, so the division is the correctly
        // rounded time: a stamp i × 40 ms gives exactly the `i / 25.0` of a 25 Hz Y4M.
        let time = match self.fps_override {
            Some(fps) => index as f64 / fps,
            None => (i128::from(stamp_ns) - i128::from(first)) as f64 / 1e9,
        };
        Ok(Some(Frame { index, time, image }))
    }

    fn frame_rate(&self) -> Option<f64> {
        self.frame_rate
    }

    fn dimensions(&self) -> Option<(usize, usize)> {
        self.dimensions
    }
}
