//! Runs of vservo as [Foxglove](https://docs.foxglove.dev/) shows them: an MCAP recording
//! (and, with the `live` feature, a Foxglove WebSocket server) of the frames, the tracker's
//! support and centre drawn over them, the per-frame numbers and the camera's calibration, on
//! Foxglove's well-known schemas.
//!
//! # Channels
//!
//! | topic | schema (encoding) | what Foxglove shows |
//! |---|---|---|
//! | `/vservo/image` | `foxglove.CompressedImage` (png / jpeg) or `foxglove.RawImage` (`mono8`) (protobuf) | the frame, in an Image panel |
//! | `/vservo/annotations` | `foxglove.ImageAnnotations` (protobuf) | over the frame: the support's outline (green points), the centre (red circle), the state (text) |
//! | `/vservo/track` | `vservo.FrameNumbers` (jsonschema, messages json) | the numbers, for a Plot panel: `/vservo/track.centre.x`, `.pan_deg`, ... |
//! | `/vservo/camera_info` | `foxglove.CameraCalibration` (protobuf) | the intrinsics K, P, size, distortion model and D |
//!
//! Every message is stamped with its frame's time (the log time and the messages' own
//! `timestamp`), so Foxglove's timeline is the video's. Annotation coordinates are in
//! Foxglove's convention (the top-left corner of the top-left pixel is (0, 0)), i.e. vservo's
//! pixel coordinates (pixel centres at integers) plus ½; K and P keep the ROS / OpenCV
//! convention of vservo (pixel centres at integers), which is what Foxglove expects of them.
//!
//! # Why Foxglove's SDK rather than `mcap` and hand-encoded schemas
//!
//! The `foxglove` crate (0.30, Foxglove's own) carries the well-known schemas as generated
//! prost types, with their descriptors, so the schema records written are Foxglove's own and
//! cannot drift from what the app decodes; and one [`foxglove::Context`] feeds both an MCAP
//! file and the WebSocket server, so `vservo follow --foxglove` serves exactly the channels
//! the file holds, through the same code. With `default-features = false` it adds the `mcap`
//! writer, prost and their small dependencies (37 crates beyond those `vservo-cli` already
//! had, `cargo tree -e normal`), no C library and no async runtime; the WebSocket server
//! (tokio, tungstenite: 47 crates more) comes only with this crate's `live` feature. Hand-
//! encoding the protobuf of four schemas with the `mcap` crate would be small too, but it
//! would duplicate the schema descriptors, and need a WebSocket server of its own on top.
//! The per-frame cost is in BENCHMARKS.md.
//!
//! The MCAP is written uncompressed ([`foxglove::McapWriteOptions::compression`] `None`): the
//! images are PNG / JPEG already, and zstd / lz4 are C libraries this crate keeps out.
//!
//! ```no_run
//! use vservo::image::GrayImage;
//! use vservo_foxglove::{Annotations, Calibration, FrameNumbers, Recorder, RecorderOptions};
//!
//! let mut recorder = Recorder::create("run.mcap", RecorderOptions::default())?;
//! let calibration = Calibration::pinhole(554.3, 554.3, 319.5, 239.5, 640, 480);
//! let image = GrayImage::new(640, 480);
//! let numbers = FrameNumbers { frame: 0, time: 0.0, state: "detecting".into(), ..Default::default() };
//! recorder.frame(0.0, &image, &numbers, &Annotations::default(), &calibration)?;
//! recorder.finish()?;
//! # Ok::<(), vservo_foxglove::FoxgloveError>(())
//! ```

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use foxglove::messages::{
    points_annotation, CameraCalibration, CircleAnnotation, Color, CompressedImage, ImageAnnotations, Point2,
    PointsAnnotation, RawImage, TextAnnotation, Timestamp,
};
use foxglove::{Channel, Context, McapWriteOptions, McapWriter, McapWriterHandle, RawChannel, Schema};
use serde::Serialize;
use vservo::detection::SupportMask;
use vservo::image::GrayImage;
use vservo::tracking::{TrackState, TrackUpdate};

#[cfg(feature = "live")]
mod live;

/// The frames' topic.
pub const IMAGE_TOPIC: &str = "/vservo/image";
/// The annotations' topic.
pub const ANNOTATIONS_TOPIC: &str = "/vservo/annotations";
/// The per-frame numbers' topic (JSON).
pub const TRACK_TOPIC: &str = "/vservo/track";
/// The camera calibration's topic.
pub const CAMERA_INFO_TOPIC: &str = "/vservo/camera_info";
/// The name of the JSON schema of [`FrameNumbers`].
pub const FRAME_NUMBERS_SCHEMA: &str = "vservo.FrameNumbers";
/// The camera frame's name, the images' and calibration's `frame_id`.
pub const CAMERA_FRAME_ID: &str = "camera";

/// What went wrong in a recording.
#[derive(Debug, thiserror::Error)]
pub enum FoxgloveError {
    /// The MCAP file could not be created or written.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// The live server could not start.
    #[error("Foxglove WebSocket server on {address}: {message}")]
    Server {
        /// HOST:PORT asked for.
        address: String,
        /// What failed.
        message: String,
    },
    /// A frame could not be recorded (its image could not be encoded, a bad time, ...).
    #[error("frame {frame}: {message}")]
    Frame {
        /// The frame's number.
        frame: u64,
        /// What was wrong.
        message: String,
    },
}

/// How the frames are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// `foxglove.RawImage`, `mono8`: no encoding cost, 1 byte a pixel.
    Raw,
    /// `foxglove.CompressedImage`, PNG (lossless, fast compression).
    Png,
    /// `foxglove.CompressedImage`, JPEG at this quality (1 to 100).
    Jpeg(u8),
    /// No frames (the annotations, numbers and calibration only).
    None,
}

impl ImageFormat {
    /// `raw`, `png`, `jpeg` (quality 90), `jpeg:Q` or `none`.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "raw" => Some(ImageFormat::Raw),
            "png" => Some(ImageFormat::Png),
            "jpeg" => Some(ImageFormat::Jpeg(90)),
            "none" => Some(ImageFormat::None),
            _ => {
                let q: u8 = text.strip_prefix("jpeg:")?.parse().ok()?;
                (1..=100).contains(&q).then_some(ImageFormat::Jpeg(q))
            }
        }
    }
}

/// Options of a [`Recorder`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecorderOptions {
    /// How the frames are written.
    pub image: ImageFormat,
    /// Added to every frame time (nanoseconds): an epoch for frame times that count from 0.
    pub time_origin_ns: u64,
}

impl Default for RecorderOptions {
    /// PNG frames, frame times as they are.
    fn default() -> Self {
        RecorderOptions { image: ImageFormat::Png, time_origin_ns: 0 }
    }
}

/// A camera's calibration as `foxglove.CameraCalibration` carries it.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// K, row-major: `[fx, 0, cx, 0, fy, cy, 0, 0, 1]` (pixel centres at integers).
    pub k: [f64; 9],
    /// P, row-major 3×4: the rectified image's intrinsics (K for a pinhole camera).
    pub p: [f64; 12],
    /// `plumb_bob`, `rational_polynomial`, `kannala_brandt` (equidistant), or empty for none.
    pub distortion_model: String,
    /// The distortion coefficients of the model (empty for none).
    pub d: Vec<f64>,
}

impl Calibration {
    /// A pinhole camera without distortion (from `--hfov`, or a rendered scene).
    pub fn pinhole(fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32) -> Self {
        Calibration {
            width,
            height,
            k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            // Foxglove reads an empty model with no coefficients as no distortion.
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
        }
    }

    /// The library's pinhole intrinsics.
    pub fn from_intrinsics(camera: &vservo::camera::CameraIntrinsics) -> Self {
        Self::pinhole(camera.px(), camera.py(), camera.u0(), camera.v0(), camera.width(), camera.height())
    }

    /// A calibrated camera (`--camera`, a recording's CameraInfo): K, and its lens model with
    /// the coefficients in ROS's order (`D = [k1, k2, p1, p2, k3, ...]`; the fisheye as
    /// `kannala_brandt`, Foxglove's name for ROS's `equidistant`, `[k1, k2, k3, k4]`). The
    /// recorded frames are the distorted input, so Foxglove must see the lens.
    ///
    /// ```
    /// use vservo::camera::CameraIntrinsics;
    /// use vservo::lens::{CalibratedCamera, LensDistortion};
    /// use vservo_foxglove::Calibration;
    /// let k = CameraIntrinsics::new(500.0, 500.0, 319.5, 239.5, 640, 480)?;
    /// let lens = LensDistortion::from_model("plumb_bob", &[-0.2, 0.05, 0.001, -0.002, 0.01])?;
    /// let c = Calibration::from_lens(&CalibratedCamera::new(k, lens));
    /// assert_eq!(c.distortion_model, "plumb_bob");
    /// assert_eq!(c.d, vec![-0.2, 0.05, 0.001, -0.002, 0.01]);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn from_lens(camera: &vservo::lens::CalibratedCamera) -> Self {
        use vservo::lens::LensDistortion;
        let c = camera.intrinsics();
        let (model, d) = match *camera.distortion() {
            LensDistortion::None => return Self::from_intrinsics(c),
            LensDistortion::PlumbBob { k, p } => ("plumb_bob", vec![k[0], k[1], p[0], p[1], k[2]]),
            LensDistortion::RationalPolynomial { k, p } => {
                ("rational_polynomial", vec![k[0], k[1], p[0], p[1], k[2], k[3], k[4], k[5]])
            }
            LensDistortion::Equidistant { k } => ("kannala_brandt", k.to_vec()),
        };
        let k = [c.px(), 0.0, c.u0(), 0.0, c.py(), c.v0(), 0.0, 0.0, 1.0];
        Self::distorted(k, c.width(), c.height(), model, d)
    }

    /// A distorted camera: K, and the model with its coefficients; P = K (the rectified view
    /// keeps the intrinsics).
    pub fn distorted(
        k: [f64; 9],
        width: u32,
        height: u32,
        distortion_model: impl Into<String>,
        d: Vec<f64>,
    ) -> Self {
        let p = [k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0];
        Calibration { width, height, k, p, distortion_model: distortion_model.into(), d }
    }
}

/// The numbers of one frame, written as JSON on [`TRACK_TOPIC`] (absent values left out).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FrameNumbers {
    /// The frame's index in the input.
    pub frame: u64,
    /// The frame's time (s).
    pub time: f64,
    /// `detecting`, `confirming`, `tracking` or `lost`.
    pub state: String,
    /// The state as a number to plot: 0 detecting, 1 tracking, -1 lost, 2 confirming (a detected
    /// track not yet confirmed by its motion).
    pub state_code: i32,
    /// Why the track was lost, at the frame it was.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// The object's centre (pixels, vservo's convention: pixel centres at integers).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub centre: Option<Point>,
    /// The motion from the previous frame: `c1, c2, a1..a4, q1, q2` (pixels).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionParameters>,
    /// Pixels of the support (absent where no tracker's support exists).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub support_area: Option<u64>,
    /// Share of the support whose robust weight is over 0.2.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub support_share: Option<f64>,
    /// Mean robust weight over the support.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_weight: Option<f64>,
    /// Pan (degrees) of the head or the view.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pan_deg: Option<f64>,
    /// Tilt (degrees) of the head or the view.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tilt_deg: Option<f64>,
    /// Commanded pan rate (degrees/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pan_rate_deg: Option<f64>,
    /// Commanded tilt rate (degrees/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tilt_rate_deg: Option<f64>,
    /// Further numbers of a command or scenario, by name.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub extra: BTreeMap<String, f64>,
}

/// A point in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point {
    /// Column.
    pub x: f64,
    /// Row.
    pub y: f64,
}

/// The eight parameters of vservo's motion model (`track.csv`'s columns).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MotionParameters {
    /// Translation, column.
    pub c1: f64,
    /// Translation, row.
    pub c2: f64,
    /// Affine part, a1.
    pub a1: f64,
    /// Affine part, a2.
    pub a2: f64,
    /// Affine part, a3.
    pub a3: f64,
    /// Affine part, a4.
    pub a4: f64,
    /// Quadratic part, q1.
    pub q1: f64,
    /// Quadratic part, q2.
    pub q2: f64,
}

impl MotionParameters {
    /// The parameters in the model's order (`c1, c2, a1, a2, a3, a4, q1, q2`), as
    /// `track.csv` writes them.
    pub fn params(&self) -> [f64; 8] {
        [self.c1, self.c2, self.a1, self.a2, self.a3, self.a4, self.q1, self.q2]
    }
}

impl FrameNumbers {
    /// The tracker's numbers of a frame (pan, tilt and rates left for the caller): the
    /// per-frame fields of the `/vservo/track` messages and of `track.csv`'s rows alike.
    pub fn from_track(frame: u64, update: &TrackUpdate) -> Self {
        let (state_code, reason) = match &update.state {
            TrackState::Detecting => (0, None),
            TrackState::Tracking => (1, None),
            TrackState::Confirming => (2, None),
            TrackState::Lost(r) => (-1, Some(r.name().to_string())),
        };
        FrameNumbers {
            frame,
            time: update.time,
            state: update.state.name().into(),
            state_code,
            reason,
            centre: update.centre.map(|c| Point { x: c.u, y: c.v }),
            motion: update.motion.map(|m| {
                let [c1, c2, a1, a2, a3, a4, q1, q2] = m.params();
                MotionParameters { c1, c2, a1, a2, a3, a4, q1, q2 }
            }),
            support_area: Some(update.support_area as u64),
            support_share: update.support_share,
            mean_weight: update.mean_weight,
            ..Default::default()
        }
    }
}

/// The JSON schema of [`FrameNumbers`] (draft 2020-12), the schema record of [`TRACK_TOPIC`].
pub const FRAME_NUMBERS_JSON_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "vservo.FrameNumbers",
  "description": "The numbers of one frame of a vservo run",
  "type": "object",
  "properties": {
    "frame": {"type": "integer", "description": "the frame's index in the input"},
    "time": {"type": "number", "description": "the frame's time (s)"},
    "state": {"type": "string", "enum": ["detecting", "confirming", "tracking", "lost"]},
    "state_code": {"type": "integer", "description": "0 detecting, 1 tracking, -1 lost, 2 confirming"},
    "reason": {"type": "string", "description": "why the track was lost"},
    "centre": {"type": "object", "description": "the object's centre (pixels, centres at integers)",
      "properties": {"x": {"type": "number"}, "y": {"type": "number"}}, "required": ["x", "y"]},
    "motion": {"type": "object", "description": "the motion from the previous frame (pixels)",
      "properties": {"c1": {"type": "number"}, "c2": {"type": "number"}, "a1": {"type": "number"},
        "a2": {"type": "number"}, "a3": {"type": "number"}, "a4": {"type": "number"},
        "q1": {"type": "number"}, "q2": {"type": "number"}},
      "required": ["c1", "c2", "a1", "a2", "a3", "a4", "q1", "q2"]},
    "support_area": {"type": "integer", "description": "pixels of the support"},
    "support_share": {"type": "number", "description": "share of the support weighted over 0.2"},
    "mean_weight": {"type": "number", "description": "mean robust weight over the support"},
    "pan_deg": {"type": "number", "description": "pan of the head or view (degrees)"},
    "tilt_deg": {"type": "number", "description": "tilt of the head or view (degrees)"},
    "pan_rate_deg": {"type": "number", "description": "commanded pan rate (degrees/s)"},
    "tilt_rate_deg": {"type": "number", "description": "commanded tilt rate (degrees/s)"},
    "extra": {"type": "object", "additionalProperties": {"type": "number"}}
  },
  "required": ["frame", "time", "state", "state_code"]
}"#;

/// What is drawn over a frame (pixels, vservo's convention: pixel centres at integers).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Annotations {
    /// The support's outline: its boundary pixels.
    pub outline: Vec<(f64, f64)>,
    /// The object's centre.
    pub centre: Option<(f64, f64)>,
    /// The state, written in the top-left corner.
    pub text: String,
}

impl Annotations {
    /// The support's outline (while tracking), the centre and the state of an update.
    pub fn from_track(update: &TrackUpdate, support: Option<&SupportMask>) -> Self {
        let outline = match (support, &update.state) {
            (Some(mask), TrackState::Tracking) => support_outline(mask),
            _ => Vec::new(),
        };
        let text = match &update.state {
            TrackState::Lost(reason) => format!("lost: {reason}"),
            state => state.name().to_string(),
        };
        Annotations { outline, centre: update.centre.map(|c| (c.u, c.v)), text }
    }

    /// The same drawing seen through a homography `h` (row-major, from these pixels to
    /// another image's, e.g. `vservo eptz`'s input to its view): points mapped behind the
    /// image plane are dropped.
    pub fn mapped(&self, h: &[[f64; 3]; 3]) -> Self {
        let map = |(x, y): (f64, f64)| {
            let w = h[2][0] * x + h[2][1] * y + h[2][2];
            (w > 1e-12).then(|| {
                ((h[0][0] * x + h[0][1] * y + h[0][2]) / w, (h[1][0] * x + h[1][1] * y + h[1][2]) / w)
            })
        };
        Annotations {
            outline: self.outline.iter().filter_map(|&p| map(p)).collect(),
            centre: self.centre.and_then(map),
            text: self.text.clone(),
        }
    }
}

/// The boundary pixels of a support mask: support pixels with a 4-neighbour outside it (or
/// on the image's border), row by row.
pub fn support_outline(mask: &SupportMask) -> Vec<(f64, f64)> {
    let (w, h) = mask.dimensions();
    let mut points = Vec::new();
    for v in 0..h {
        let row = mask.row(v);
        // Most rows hold no support: skipped in one pass.
        if !row.iter().any(|&m| m) {
            continue;
        }
        for u in 0..w {
            if row[u]
                && (u == 0
                    || v == 0
                    || u + 1 == w
                    || v + 1 == h
                    || !row[u - 1]
                    || !row[u + 1]
                    || !mask.at(u, v - 1)
                    || !mask.at(u, v + 1))
            {
                points.push((u as f64, v as f64));
            }
        }
    }
    points
}

/// The sinks of a [`Recorder`]: an MCAP file, a live server, or both.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Sinks {
    /// The MCAP file to write (replaced if it exists).
    pub mcap: Option<PathBuf>,
    /// `(host, port)` of the Foxglove WebSocket server to serve (feature `live`; port 0 picks
    /// a free one, see [`Recorder::live_port`]).
    pub live: Option<(String, u16)>,
}

/// The image channel, of the chosen schema.
enum ImageChannel {
    Raw(Channel<RawImage>),
    Compressed(Channel<CompressedImage>),
    None,
}

/// Writes a run's frames, annotations, numbers and calibration to an MCAP file and/or a live
/// Foxglove server (see the [crate] documentation for the channels).
pub struct Recorder {
    // Dropped last: the channels and sinks belong to it.
    context: Arc<Context>,
    mcap: Option<(McapWriterHandle<BufWriter<File>>, PathBuf)>,
    #[cfg(feature = "live")]
    server: Option<live::Server>,
    image: ImageChannel,
    annotations: Channel<ImageAnnotations>,
    track: Arc<RawChannel>,
    calibration: Channel<CameraCalibration>,
    options: RecorderOptions,
    frames: u64,
    last_time_ns: Option<u64>,
    // Reused encoder output.
    encoded: Vec<u8>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("mcap", &self.mcap.as_ref().map(|(_, p)| p))
            .field("options", &self.options)
            .field("frames", &self.frames)
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// A recorder writing the MCAP file `path` (replaced if it exists).
    pub fn create(path: impl AsRef<Path>, options: RecorderOptions) -> Result<Self, FoxgloveError> {
        Self::new(&Sinks { mcap: Some(path.as_ref().to_path_buf()), live: None }, options)
    }

    /// A recorder on these sinks. A live server without the `live` feature is an error.
    pub fn new(sinks: &Sinks, options: RecorderOptions) -> Result<Self, FoxgloveError> {
        let context = Context::new();
        let mcap = match &sinks.mcap {
            Some(path) => {
                let file_error = |e: &dyn std::fmt::Display| FoxgloveError::File {
                    path: path.clone(),
                    message: e.to_string(),
                };
                let file = File::create(path).map_err(|e| file_error(&e))?;
                let handle = McapWriter::with_options(McapWriteOptions::new().compression(None))
                    .context(&context)
                    .create(BufWriter::new(file))
                    .map_err(|e| file_error(&e))?;
                Some((handle, path.clone()))
            }
            None => None,
        };
        #[cfg(feature = "live")]
        let server = match &sinks.live {
            Some((host, port)) => Some(live::Server::start(&context, host, *port)?),
            None => None,
        };
        #[cfg(not(feature = "live"))]
        if let Some((host, port)) = &sinks.live {
            return Err(FoxgloveError::Server {
                address: format!("{host}:{port}"),
                message: "this build has no live server (vservo-foxglove's feature `live`)".into(),
            });
        }
        let image = match options.image {
            ImageFormat::Raw => ImageChannel::Raw(context.channel_builder(IMAGE_TOPIC).build()),
            ImageFormat::Png | ImageFormat::Jpeg(_) => {
                ImageChannel::Compressed(context.channel_builder(IMAGE_TOPIC).build())
            }
            ImageFormat::None => ImageChannel::None,
        };
        let annotations = context.channel_builder(ANNOTATIONS_TOPIC).build();
        let track = context
            .channel_builder(TRACK_TOPIC)
            .message_encoding("json")
            .schema(Schema::new(FRAME_NUMBERS_SCHEMA, "jsonschema", FRAME_NUMBERS_JSON_SCHEMA.as_bytes()))
            .build_raw()
            .map_err(|e| FoxgloveError::File {
                path: sinks.mcap.clone().unwrap_or_default(),
                message: format!("channel {TRACK_TOPIC}: {e}"),
            })?;
        let calibration = context.channel_builder(CAMERA_INFO_TOPIC).build();
        Ok(Recorder {
            context,
            mcap,
            #[cfg(feature = "live")]
            server,
            image,
            annotations,
            track,
            calibration,
            options,
            frames: 0,
            last_time_ns: None,
            encoded: Vec::new(),
        })
    }

    /// The live server's port (the one picked when port 0 was asked), if serving.
    pub fn live_port(&self) -> Option<u16> {
        #[cfg(feature = "live")]
        {
            self.server.as_ref().map(live::Server::port)
        }
        #[cfg(not(feature = "live"))]
        None
    }

    /// Frames recorded so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Records one frame at `time` (seconds, ≥ 0, not before the previous frame): its image,
    /// its numbers, the drawing over it and the camera's calibration, one message on each
    /// channel, all stamped `time`.
    pub fn frame(
        &mut self,
        time: f64,
        image: &GrayImage,
        numbers: &FrameNumbers,
        annotations: &Annotations,
        calibration: &Calibration,
    ) -> Result<(), FoxgloveError> {
        let fail = |message: String| FoxgloveError::Frame { frame: numbers.frame, message };
        if !(0.0..4.0e9).contains(&time) {
            return Err(fail(format!("time {time} s is not in [0, 4e9)")));
        }
        let nanos = self.options.time_origin_ns.saturating_add((time * 1e9).round() as u64);
        if let Some(last) = self.last_time_ns {
            if nanos < last {
                return Err(fail(format!(
                    "time {time} s is before the previous frame's {} s",
                    last.saturating_sub(self.options.time_origin_ns) as f64 * 1e-9
                )));
            }
        }
        let stamp = Some(Timestamp::new((nanos / 1_000_000_000) as u32, (nanos % 1_000_000_000) as u32));
        let (w, h) = image.dimensions();
        let (Ok(width), Ok(height)) = (u32::try_from(w), u32::try_from(h)) else {
            return Err(fail(format!("{w}x{h}: too large")));
        };
        match &self.image {
            ImageChannel::Raw(channel) => channel.log_with_time(
                &RawImage {
                    timestamp: stamp,
                    frame_id: CAMERA_FRAME_ID.into(),
                    width,
                    height,
                    encoding: "mono8".into(),
                    step: width,
                    data: foxglove::bytes::Bytes::copy_from_slice(image.as_slice()),
                },
                nanos,
            ),
            ImageChannel::Compressed(channel) => {
                self.encoded.clear();
                let format = encode(image, self.options.image, &mut self.encoded).map_err(fail)?;
                channel.log_with_time(
                    &CompressedImage {
                        timestamp: stamp,
                        frame_id: CAMERA_FRAME_ID.into(),
                        data: foxglove::bytes::Bytes::copy_from_slice(&self.encoded),
                        format: format.into(),
                    },
                    nanos,
                );
            }
            ImageChannel::None => {}
        }
        self.annotations.log_with_time(&image_annotations(annotations, stamp), nanos);
        let json = serde_json::to_vec(numbers).map_err(|e| fail(format!("numbers: {e}")))?;
        self.track.log_with_meta(&json, foxglove::PartialMetadata::with_log_time(nanos));
        self.calibration.log_with_time(
            &CameraCalibration {
                timestamp: stamp,
                frame_id: CAMERA_FRAME_ID.into(),
                width: calibration.width,
                height: calibration.height,
                distortion_model: calibration.distortion_model.clone(),
                d: calibration.d.clone(),
                k: calibration.k.to_vec(),
                r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                p: calibration.p.to_vec(),
            },
            nanos,
        );
        self.last_time_ns = Some(nanos);
        self.frames += 1;
        Ok(())
    }

    /// Closes the file (its summary and index written) and stops the server; returns the
    /// number of frames recorded. Write errors of the frames surface here.
    pub fn finish(mut self) -> Result<u64, FoxgloveError> {
        #[cfg(feature = "live")]
        if let Some(server) = self.server.take() {
            server.stop();
        }
        if let Some((handle, path)) = self.mcap.take() {
            let writer = handle
                .close()
                .map_err(|e| FoxgloveError::File { path: path.clone(), message: e.to_string() })?;
            let file = writer
                .into_inner()
                .map_err(|e| FoxgloveError::File { path: path.clone(), message: e.error().to_string() })?;
            file.sync_all().map_err(|e| FoxgloveError::File { path, message: e.to_string() })?;
        }
        let _ = &self.context;
        Ok(self.frames)
    }
}

/// Encodes `image` as PNG or JPEG into `out`; returns Foxglove's format name.
fn encode(image: &GrayImage, format: ImageFormat, out: &mut Vec<u8>) -> Result<&'static str, String> {
    use image::ImageEncoder;
    let (w, h) = image.dimensions();
    let (w, h) = (w as u32, h as u32);
    match format {
        ImageFormat::Png => {
            image::codecs::png::PngEncoder::new_with_quality(
                &mut *out,
                image::codecs::png::CompressionType::Fast,
                image::codecs::png::FilterType::Sub,
            )
            .write_image(image.as_slice(), w, h, image::ExtendedColorType::L8)
            .map_err(|e| format!("PNG: {e}"))?;
            Ok("png")
        }
        ImageFormat::Jpeg(quality) => {
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut *out, quality)
                .write_image(image.as_slice(), w, h, image::ExtendedColorType::L8)
                .map_err(|e| format!("JPEG: {e}"))?;
            Ok("jpeg")
        }
        ImageFormat::Raw | ImageFormat::None => Err("not a compressed format".into()),
    }
}

/// The drawing as `foxglove.ImageAnnotations`: the outline as green points, the centre as a
/// red circle, the state as text; coordinates moved to Foxglove's pixel-corner origin.
fn image_annotations(a: &Annotations, stamp: Option<Timestamp>) -> ImageAnnotations {
    let colour = |r, g, b| Some(Color { r, g, b, a: 1.0 });
    let corner = |(x, y): (f64, f64)| Point2 { x: x + 0.5, y: y + 0.5 };
    let mut out = ImageAnnotations { timestamp: stamp, ..Default::default() };
    if !a.outline.is_empty() {
        out.points.push(PointsAnnotation {
            timestamp: stamp,
            r#type: points_annotation::Type::Points as i32,
            points: a.outline.iter().copied().map(corner).collect(),
            outline_color: colour(0.16, 0.9, 0.16),
            thickness: 2.0,
            ..Default::default()
        });
    }
    if let Some(c) = a.centre {
        out.circles.push(CircleAnnotation {
            timestamp: stamp,
            position: Some(corner(c)),
            diameter: 12.0,
            thickness: 2.0,
            outline_color: colour(0.9, 0.12, 0.12),
            fill_color: Some(Color { r: 0.9, g: 0.12, b: 0.12, a: 0.3 }),
            ..Default::default()
        });
    }
    if !a.text.is_empty() {
        out.texts.push(TextAnnotation {
            timestamp: stamp,
            position: Some(Point2 { x: 8.0, y: 24.0 }),
            text: a.text.clone(),
            font_size: 18.0,
            text_color: colour(1.0, 1.0, 0.2),
            background_color: Some(Color { r: 0.0, g: 0.0, b: 0.0, a: 0.6 }),
            ..Default::default()
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_formats_parse() {
        assert_eq!(ImageFormat::parse("png"), Some(ImageFormat::Png));
        assert_eq!(ImageFormat::parse("jpeg:75"), Some(ImageFormat::Jpeg(75)));
        assert_eq!(ImageFormat::parse("jpeg:0"), None);
        assert_eq!(ImageFormat::parse("jpeg:101"), None);
        assert_eq!(ImageFormat::parse("gif"), None);
    }

    #[test]
    fn outline_of_a_square_is_its_border() {
        let mask = SupportMask::from_fn(10, 8, |u, v| (2..6).contains(&u) && (3..7).contains(&v));
        let outline = support_outline(&mask);
        // A 4×4 square: 12 border pixels, the 2×2 inside left out.
        assert_eq!(outline.len(), 12);
        assert!(!outline.contains(&(3.0, 4.0)));
        assert!(outline.contains(&(2.0, 3.0)) && outline.contains(&(5.0, 6.0)));
    }

    #[test]
    fn mapping_through_a_translation_moves_every_point() {
        let a = Annotations { outline: vec![(1.0, 2.0)], centre: Some((3.0, 4.0)), text: "x".into() };
        let m = a.mapped(&[[1.0, 0.0, 10.0], [0.0, 1.0, -1.0], [0.0, 0.0, 1.0]]);
        assert_eq!(m.outline, vec![(11.0, 1.0)]);
        assert_eq!(m.centre, Some((13.0, 3.0)));
    }

    #[test]
    fn times_must_not_go_back() {
        let dir = std::env::temp_dir().join(format!("vservo-foxglove-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("back.mcap");
        let mut r =
            Recorder::create(&path, RecorderOptions { image: ImageFormat::None, time_origin_ns: 0 }).unwrap();
        let image = GrayImage::new(4, 4);
        let cal = Calibration::pinhole(4.0, 4.0, 1.5, 1.5, 4, 4);
        let n = FrameNumbers::default();
        r.frame(1.0, &image, &n, &Annotations::default(), &cal).unwrap();
        let e = r.frame(0.5, &image, &n, &Annotations::default(), &cal).unwrap_err();
        assert!(e.to_string().contains("before the previous frame"), "{e}");
        let e = r.frame(f64::NAN, &image, &n, &Annotations::default(), &cal).unwrap_err();
        assert!(e.to_string().contains("NaN"), "{e}");
        assert_eq!(r.finish().unwrap(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
