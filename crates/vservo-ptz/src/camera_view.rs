//! The emulator as a camera: what a camera on the emulated head sees of a scene of textured
//! patches ([`SceneCamera`]), streamed as YUV4MPEG2 at a frame rate ([`stream_video`]).
//!
//! Geometry: the camera's optical centre is the world origin, on both head axes (the scene
//! file's camera, at the identity pose, is the head at pan 0, tilt 0). At pan `p`, tilt `t`
//! (the camera's convention: pan positive right, tilt positive up) its pose is
//!
//! ```text
//! w_m_c = (R_y(p) R_x(t), 0)       camera frame: x right, y down, z forward
//! ```
//!
//! the rotation of [`vservo::virtual_camera::view_rotation`], so that a camera turned right
//! sees what lies to the right. Patches move with their own velocities, at the frame's time.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TryRecvError, TrySendError};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use vservo::camera::CameraIntrinsics;
use vservo::image::GrayImage;
use vservo::render::{RenderSettings, Renderer, Scene};
use vservo::virtual_camera::view_rotation;
use vservo_video::{Y4mColour, Y4mWriter};

use crate::emulator::Emulator;
use crate::error::{PtzError, Result};

/// A camera on a pan-tilt head, rendering a scene (see the module's geometry).
///
/// ```
/// use std::sync::Arc;
/// use nalgebra::Isometry3;
/// use vservo::camera::CameraIntrinsics;
/// use vservo::render::{Patch, RenderSettings, Scene, Texture};
/// use vservo_ptz::camera_view::SceneCamera;
/// let texture = Arc::new(Texture::noise(3, 128, 2.0, 40.0)?);
/// let mut scene = Scene::new();
/// // A 0.5 m square 3 m ahead, 0.5 m to the right of the head's home direction.
/// scene.push(Patch::rectangle(texture, 0.5, 0.5, Isometry3::translation(0.5, 0.0, 3.0))?);
/// let camera = CameraIntrinsics::centred(277.0, 160, 120)?;
/// let settings = RenderSettings { background: 128.0, ..RenderSettings::default() };
/// let mut head_camera = SceneCamera::new(scene, camera, settings)?;
/// // Panned right by atan(0.5 / 3), the square is at the centre of the image.
/// let image = head_camera.render((0.5f64 / 3.0).atan().to_degrees(), 0.0, 0.0)?;
/// assert_ne!(image.at(80, 60), 128);
/// assert_eq!(image.at(5, 60), 128); // the background level: nothing there
/// # Ok::<(), vservo::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct SceneCamera {
    scene: Scene,
    renderer: Renderer,
}

impl SceneCamera {
    /// The camera of intrinsics `intrinsics` on the head, seeing `scene`.
    pub fn new(scene: Scene, intrinsics: CameraIntrinsics, settings: RenderSettings) -> vservo::Result<Self> {
        Ok(Self { scene, renderer: Renderer::new(intrinsics, settings)? })
    }

    /// The camera's pose in the world at pan, tilt (degrees, the camera's convention).
    pub fn camera_pose(pan_degrees: f64, tilt_degrees: f64) -> Isometry3<f64> {
        let r = view_rotation(pan_degrees.to_radians(), tilt_degrees.to_radians());
        let rotation = UnitQuaternion::from_matrix(&r);
        Isometry3::from_parts(Translation3::identity(), rotation)
    }

    /// The intrinsics.
    pub fn intrinsics(&self) -> &CameraIntrinsics {
        self.renderer.intrinsics()
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The image at pan, tilt (degrees) and scene time `time` (s). Refuses non-finite input.
    pub fn render(&mut self, pan_degrees: f64, tilt_degrees: f64, time: f64) -> vservo::Result<&GrayImage> {
        for (name, value) in [("pan (degrees)", pan_degrees), ("tilt (degrees)", tilt_degrees)] {
            if !value.is_finite() {
                return Err(vservo::Error::InvalidParameter { name, value, allowed: "a finite number" });
            }
        }
        self.renderer.render(&self.scene, &Self::camera_pose(pan_degrees, tilt_degrees), time)?;
        Ok(self.renderer.image())
    }
}

/// How [`stream_video`] runs.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamConfig {
    /// Frames a second (the stream header's rate and the rendering schedule).
    pub fps: f64,
    /// Stop after this many frames.
    pub frames: Option<usize>,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Give up when the reader has taken no frame for this long (a stalled or absent reader
    /// of a pipe: the wait is bounded).
    pub write_timeout: Duration,
}

impl StreamConfig {
    /// `fps` frames a second, unbounded, a 5 s write timeout.
    pub fn new(fps: f64) -> Self {
        Self { fps, frames: None, duration: None, write_timeout: Duration::from_secs(5) }
    }
}

/// What [`stream_video`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamReport {
    /// Frames written.
    pub frames: usize,
    /// Frames rendered more than half a period after their scheduled time (the reader was
    /// behind, and the pipe's back-pressure held the camera back).
    pub late_frames: usize,
    /// The largest delay of a frame's rendering after its scheduled time, seconds.
    pub max_lateness: f64,
}

/// What the writer thread says when it ends.
type WriterEnd = std::result::Result<(), String>;

/// Renders what the camera on `emulator`'s head sees, frame `k` at `k / fps` seconds after the
/// start (or, when the reader is behind, as soon as it can take it), from the head's angles at
/// that moment and the scene at the same time, and writes it as a mono YUV4MPEG2 stream to the
/// writer `open` makes (stdout, a file, a named pipe: opening a named pipe waits for its
/// reader, so it happens on the writer's thread, and the wait is bounded by
/// `config.write_timeout` like every write). Ends after `config.frames` or `config.duration`,
/// when `stop` is set, or with an error: a render failure, the reader gone (the write
/// failed), or no frame taken for `write_timeout`. A writer left blocked by a stalled reader
/// stays blocked on its thread; the error returns regardless.
pub fn stream_video<W, F>(
    emulator: &Emulator,
    camera: &mut SceneCamera,
    open: F,
    config: &StreamConfig,
    stop: &AtomicBool,
) -> Result<StreamReport>
where
    W: Write,
    F: FnOnce() -> std::io::Result<W> + Send + 'static,
{
    if !(config.fps.is_finite() && config.fps > 0.0 && config.fps <= 1000.0) {
        return Err(PtzError::Invalid {
            what: "frame rate",
            detail: format!("{} (expected 0 to 1000)", config.fps),
        });
    }
    let (width, height) = (camera.intrinsics().width() as usize, camera.intrinsics().height() as usize);
    let fps = config.fps;
    // One frame in flight: the reader's pace holds the camera back, as a full buffer would.
    let (frames_tx, frames_rx) = mpsc::sync_channel::<GrayImage>(1);
    let (end_tx, end_rx) = mpsc::channel::<WriterEnd>();
    std::thread::Builder::new()
        .name("emulator-video".into())
        .spawn(move || {
            let _ = end_tx.send(write_frames(open, frames_rx, width, height, fps));
        })
        .map_err(|e| PtzError::Io {
            device: "emulator video".into(),
            what: "starting the writer thread",
            source: e,
        })?;
    let started = Instant::now();
    let mut report = StreamReport { frames: 0, late_frames: 0, max_lateness: 0.0 };
    let period = 1.0 / fps;
    let result = (|| {
        loop {
            let k = report.frames;
            if config.frames.is_some_and(|n| k >= n) || stop.load(Ordering::SeqCst) {
                return Ok(());
            }
            let scheduled = k as f64 * period;
            if config.duration.is_some_and(|d| scheduled >= d.as_secs_f64()) {
                return Ok(());
            }
            // Sleep in short pieces: a stop request is seen within 10 ms.
            while started.elapsed().as_secs_f64() < scheduled {
                if stop.load(Ordering::SeqCst) {
                    return Ok(());
                }
                let left = scheduled - started.elapsed().as_secs_f64();
                std::thread::sleep(Duration::from_secs_f64(left.clamp(0.0, 0.01)));
            }
            let now = started.elapsed().as_secs_f64();
            let lateness = now - scheduled;
            report.max_lateness = report.max_lateness.max(lateness);
            if lateness > 0.5 * period {
                report.late_frames += 1;
            }
            let state = emulator.state();
            let image = camera
                .render(state.pan, state.tilt, now)
                .map_err(|e| PtzError::Invalid { what: "emulator camera frame", detail: e.to_string() })?
                .clone();
            if send_bounded(&frames_tx, image, &end_rx, config.write_timeout, stop)? {
                report.frames += 1;
            }
        }
    })();
    drop(frames_tx);
    result?;
    // The writer ends once it has written what it holds (bounded: it may be blocked).
    match end_rx.recv_timeout(config.write_timeout) {
        Ok(Ok(())) => Ok(report),
        Ok(Err(e)) => Err(video_error(e)),
        Err(_) => Err(stalled(config.write_timeout)),
    }
}

fn video_error(detail: String) -> PtzError {
    PtzError::Invalid { what: "emulator video output", detail }
}

fn stalled(timeout: Duration) -> PtzError {
    video_error(format!("the reader took no frame for {:.1} s", timeout.as_secs_f64()))
}

/// Hands a frame to the writer, waiting at most `timeout` for it to take the previous one;
/// `false` when `stop` came first.
fn send_bounded(
    tx: &SyncSender<GrayImage>,
    mut image: GrayImage,
    end: &Receiver<WriterEnd>,
    timeout: Duration,
    stop: &AtomicBool,
) -> Result<bool> {
    let since = Instant::now();
    loop {
        match tx.try_send(image) {
            Ok(()) => return Ok(true),
            Err(TrySendError::Full(back)) => image = back,
            Err(TrySendError::Disconnected(_)) => {
                return Err(match end.try_recv() {
                    Ok(Err(e)) => video_error(e),
                    _ => video_error("the writer ended".into()),
                })
            }
        }
        match end.try_recv() {
            Ok(Err(e)) => return Err(video_error(e)),
            Ok(Ok(_)) | Err(TryRecvError::Disconnected) => {
                return Err(video_error("the writer ended".into()))
            }
            Err(TryRecvError::Empty) => {}
        }
        if since.elapsed() >= timeout {
            return Err(stalled(timeout));
        }
        if stop.load(Ordering::SeqCst) {
            return Ok(false);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// The writer thread: opens the output, writes the header, then each frame as it comes.
fn write_frames<W: Write, F: FnOnce() -> std::io::Result<W>>(
    open: F,
    frames: Receiver<GrayImage>,
    width: usize,
    height: usize,
    fps: f64,
) -> WriterEnd {
    let out = open().map_err(|e| format!("opening the output: {e}"))?;
    let mut writer = Y4mWriter::new(out, width, height, fps, Y4mColour::Mono).map_err(|e| e.to_string())?;
    for image in frames {
        writer.write_gray(&image).map_err(|e| e.to_string())?;
    }
    let mut out = writer.finish().map_err(|e| e.to_string())?;
    out.flush().map_err(|e| format!("flushing the output: {e}"))?;
    Ok(())
}
