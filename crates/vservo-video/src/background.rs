//! A video written on a thread of its own: [`BackgroundWriter`] takes each annotated frame (a
//! gray image and the [`Mark`]s drawn over it), hands a copy to its thread and returns, so the
//! caller's next frame is tracked while this one is converted and written (or piped to an
//! encoder, which then works on the other core instead of holding the caller at every write).
//!
//! The frame buffers go back and forth between the two threads: after the first few frames
//! nothing is allocated. At most `depth` frames wait for the thread; a caller faster than the
//! writer waits for it, as it would without the thread. Dropped without
//! [`BackgroundWriter::finish`], the thread is left to write what it holds and end the video.
//!
//! [`VideoFileWriter`] is the annotated video of `vservo track` and `eptz`: MP4 or Y4M, chosen
//! and opened on the thread, so that the encoder's start (two `ffmpeg` processes, a fifth of
//! a second at 640×480) is not waited for: the first frames queue meanwhile.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;

use vservo::image::GrayImage;

use crate::error::{check_fps, VideoError};
use crate::ffmpeg::FfmpegWriter;
use crate::y4m::{Mark, Y4mColour, Y4mWriter};

/// Where a [`BackgroundWriter`] writes: a sink of gray frames with coloured marks.
pub trait MarkedFrameSink: Send + 'static {
    /// Writes one frame with `marks` drawn over it.
    fn write_marked(&mut self, image: &GrayImage, marks: &[Mark]) -> crate::Result<()>;
    /// Ends the video (flushes the file, or waits for the encoder).
    fn close(self) -> crate::Result<()>;
}

impl MarkedFrameSink for FfmpegWriter {
    fn write_marked(&mut self, image: &GrayImage, marks: &[Mark]) -> crate::Result<()> {
        self.write_gray_marked(image, marks)
    }
    fn close(self) -> crate::Result<()> {
        self.finish()
    }
}

impl<W: std::io::Write + Send + 'static> MarkedFrameSink for Y4mWriter<W> {
    fn write_marked(&mut self, image: &GrayImage, marks: &[Mark]) -> crate::Result<()> {
        self.write_gray_marked(image, marks)
    }
    fn close(self) -> crate::Result<()> {
        self.finish().map(drop)
    }
}

/// A frame on its way to the writing thread, or back for reuse.
type Job = (GrayImage, Vec<Mark>);

/// A [`MarkedFrameSink`] run on a thread of its own (see the module).
///
/// ```
/// use vservo::image::GrayImage;
/// use vservo_video::background::BackgroundWriter;
/// use vservo_video::{Y4mColour, Y4mWriter};
/// let path = std::env::temp_dir().join(format!("vservo-background-doc-{}.y4m", std::process::id()));
/// let file = std::io::BufWriter::new(std::fs::File::create(&path)?);
/// let mut writer = BackgroundWriter::spawn(Y4mWriter::new(file, 4, 2, 25.0, Y4mColour::Yuv420)?, 2)?;
/// for k in 0..3 {
///     writer.write(&GrayImage::filled(4, 2, k), &[(1, 1, [255, 0, 0])])?;
/// }
/// writer.finish()?;
/// let mut reader = vservo_video::Y4mReader::open(&path)?;
/// for k in 0..3 {
///     let frame = vservo::tracking::FrameSource::next_frame(&mut reader)?.expect("three frames");
///     assert_eq!(frame.image.at(0, 0), k);
/// }
/// # std::fs::remove_file(&path)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct BackgroundWriter {
    jobs: Option<SyncSender<Job>>,
    spare: Receiver<Job>,
    thread: Option<JoinHandle<crate::Result<()>>>,
}

impl BackgroundWriter {
    /// Starts the thread writing into `sink`, with at most `depth` (at least 1) frames
    /// waiting for it.
    pub fn spawn<S: MarkedFrameSink>(sink: S, depth: usize) -> crate::Result<Self> {
        Self::spawn_with(move || Ok(sink), depth)
    }

    /// Starts the thread, which first opens its sink with `open` (the caller's frames queue
    /// meanwhile), then writes into it, with at most `depth` (at least 1) frames waiting for
    /// it. An error of `open` is returned at a later write, or by [`BackgroundWriter::finish`].
    pub fn spawn_with<S, F>(open: F, depth: usize) -> crate::Result<Self>
    where
        S: MarkedFrameSink,
        F: FnOnce() -> crate::Result<S> + Send + 'static,
    {
        let (jobs, queue) = mpsc::sync_channel::<Job>(depth.max(1));
        // Room for every buffer in flight: the thread never waits to give one back.
        let (give_back, spare) = mpsc::sync_channel::<Job>(depth.max(1) + 2);
        let thread = std::thread::Builder::new()
            .name("video-writer".into())
            .spawn(move || write_all(open()?, &queue, &give_back))
            .map_err(|e| VideoError::io("starting the video writer thread", e))?;
        Ok(Self { jobs: Some(jobs), spare, thread: Some(thread) })
    }

    /// Hands a copy of `image` and `marks` to the thread. An error the thread met (a full
    /// disk, an encoder that quit) is returned here, at the next write after it.
    pub fn write(&mut self, image: &GrayImage, marks: &[Mark]) -> crate::Result<()> {
        let (mut copy, mut copied_marks) = match self.spare.try_recv() {
            Ok(job) => job,
            Err(_) => (GrayImage::new(0, 0), Vec::new()),
        };
        if copy.dimensions() == image.dimensions() {
            copy.as_mut_slice().copy_from_slice(image.as_slice());
        } else {
            copy = image.clone();
        }
        copied_marks.clear();
        copied_marks.extend_from_slice(marks);
        let sent = self.jobs.as_ref().map(|jobs| jobs.send((copy, copied_marks)));
        match sent {
            Some(Ok(())) => Ok(()),
            // The thread ended: its error says why.
            _ => Err(self.join().err().unwrap_or_else(|| stopped("the video writer thread stopped"))),
        }
    }

    /// Writes the frames still waiting, ends the video ([`MarkedFrameSink::close`]) and
    /// returns the first error met.
    pub fn finish(mut self) -> crate::Result<()> {
        self.join()
    }

    fn join(&mut self) -> crate::Result<()> {
        self.jobs = None;
        match self.thread.take() {
            Some(thread) => {
                thread.join().unwrap_or_else(|_| Err(stopped("the video writer thread panicked")))
            }
            None => Err(stopped("the video writer has already finished")),
        }
    }
}

fn stopped(what: &str) -> VideoError {
    VideoError::io(what.to_string(), std::io::Error::other("no frame can be written"))
}

/// The thread: every frame of `queue` into `sink`, each buffer given back, then the close.
fn write_all<S: MarkedFrameSink>(
    mut sink: S,
    queue: &Receiver<Job>,
    give_back: &SyncSender<Job>,
) -> crate::Result<()> {
    for (image, marks) in queue {
        sink.write_marked(&image, &marks)?;
        // A full return queue only means the caller has buffers enough.
        let _ = give_back.try_send((image, marks));
    }
    sink.close()
}

/// Bytes of frames that may wait for a [`VideoFileWriter`]'s thread: the frames tracked while
/// the encoder starts (about a fifth of a second), 109 frames at 640×480.
pub const VIDEO_QUEUE_BYTES: usize = 32 << 20;

/// The queue of a [`VideoFileWriter`] of `width × height` frames: [`VIDEO_QUEUE_BYTES`] of
/// them, at least 3 and at most 256.
pub fn video_queue_depth(width: usize, height: usize) -> usize {
    (VIDEO_QUEUE_BYTES / (width * height).max(1)).clamp(3, 256)
}

/// An annotated video file, written on a thread of its own (see the module): `STEM.mp4`
/// through `ffmpeg` when it has an encoder and both sides are even, else `STEM.y4m`
/// (4:2:0).
///
/// ```
/// use vservo::image::GrayImage;
/// use vservo_video::background::VideoFileWriter;
/// let dir = std::env::temp_dir().join(format!("vservo-video-file-doc-{}", std::process::id()));
/// std::fs::create_dir_all(&dir)?;
/// // An odd width: Y4M whether or not ffmpeg is installed.
/// let mut writer = VideoFileWriter::create(&dir.join("annotated"), 5, 2, 25.0)?;
/// writer.write(&GrayImage::filled(5, 2, 9), &[(0, 0, [0, 255, 0])])?;
/// let written = writer.finish()?;
/// assert_eq!(written.path, dir.join("annotated.y4m"));
/// assert_eq!(written.encoder_error, None);
/// # std::fs::remove_dir_all(&dir)?;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct VideoFileWriter {
    writer: BackgroundWriter,
    opened: Arc<OnceLock<WrittenVideo>>,
}

/// The file a [`VideoFileWriter`] wrote, and why it is Y4M where an MP4 was possible.
#[derive(Debug, Clone, PartialEq)]
pub struct WrittenVideo {
    /// `STEM.mp4` or `STEM.y4m`.
    pub path: PathBuf,
    /// The error of `ffmpeg`'s encoder when it was installed but did not start (the video is
    /// then Y4M): for the caller to tell its user. `None` when the choice was the plain one
    /// (MP4 through ffmpeg, or Y4M without it or for an odd size).
    pub encoder_error: Option<String>,
}

impl VideoFileWriter {
    /// Starts the thread that opens and writes the video of `width × height` frames at `fps`
    /// (checked here), with [`video_queue_depth`] frames of queue.
    pub fn create(stem: &Path, width: usize, height: usize, fps: f64) -> crate::Result<Self> {
        check_fps(fps)?;
        let opened = Arc::new(OnceLock::new());
        let (stem, chosen) = (stem.to_path_buf(), Arc::clone(&opened));
        let open = move || {
            let (file, written) = VideoFile::create(&stem, width, height, fps)?;
            let _ = chosen.set(written);
            Ok(file)
        };
        let writer = BackgroundWriter::spawn_with(open, video_queue_depth(width, height))?;
        Ok(Self { writer, opened })
    }

    /// Hands the frame to the thread (see [`BackgroundWriter::write`]).
    pub fn write(&mut self, image: &GrayImage, marks: &[Mark]) -> crate::Result<()> {
        self.writer.write(image, marks)
    }

    /// Ends the video (see [`BackgroundWriter::finish`]); the file written.
    pub fn finish(self) -> crate::Result<WrittenVideo> {
        self.writer.finish()?;
        self.opened.get().cloned().ok_or_else(|| stopped("the video file was not opened"))
    }
}

/// The sink of a [`VideoFileWriter`].
enum VideoFile {
    Mp4(FfmpegWriter),
    Y4m(Y4mWriter<BufWriter<File>>),
}

impl VideoFile {
    /// `STEM.mp4` when `ffmpeg` can encode it, else `STEM.y4m`; and what was written.
    fn create(stem: &Path, width: usize, height: usize, fps: f64) -> crate::Result<(Self, WrittenVideo)> {
        let mut encoder_error = None;
        // ffmpeg's encoders want even sizes.
        if width.is_multiple_of(2) && height.is_multiple_of(2) && crate::ffmpeg::mp4_encoder().is_ok() {
            let path = stem.with_extension("mp4");
            match FfmpegWriter::create(&path, width, height, fps) {
                Ok(writer) => return Ok((VideoFile::Mp4(writer), WrittenVideo { path, encoder_error })),
                Err(e) => encoder_error = Some(e.to_string()),
            }
        }
        let path = stem.with_extension("y4m");
        let file = File::create(&path).map_err(|e| VideoError::io(path.display().to_string(), e))?;
        let writer = Y4mWriter::new(BufWriter::new(file), width, height, fps, Y4mColour::Yuv420)?;
        Ok((VideoFile::Y4m(writer), WrittenVideo { path, encoder_error }))
    }
}

impl MarkedFrameSink for VideoFile {
    fn write_marked(&mut self, image: &GrayImage, marks: &[Mark]) -> crate::Result<()> {
        match self {
            VideoFile::Mp4(w) => w.write_marked(image, marks),
            VideoFile::Y4m(w) => w.write_marked(image, marks),
        }
    }
    fn close(self) -> crate::Result<()> {
        match self {
            VideoFile::Mp4(w) => w.close(),
            VideoFile::Y4m(w) => w.close(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sink that records what it gets, or fails at a given frame.
    struct Recording {
        frames: std::sync::Arc<std::sync::Mutex<Vec<(u8, usize)>>>,
        fail_at: Option<usize>,
    }

    impl MarkedFrameSink for Recording {
        fn write_marked(&mut self, image: &GrayImage, marks: &[Mark]) -> crate::Result<()> {
            let mut frames = self.frames.lock().unwrap();
            if Some(frames.len()) == self.fail_at {
                return Err(VideoError::io("test sink", std::io::Error::other("disk full")));
            }
            frames.push((image.at(0, 0), marks.len()));
            Ok(())
        }
        fn close(self) -> crate::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn frames_arrive_in_order_with_their_marks() {
        let frames = std::sync::Arc::default();
        let sink = Recording { frames: std::sync::Arc::clone(&frames), fail_at: None };
        let mut writer = BackgroundWriter::spawn(sink, 2).unwrap();
        for k in 0..20u8 {
            let marks = vec![(0, 0, [1, 2, 3]); usize::from(k % 3)];
            writer.write(&GrayImage::filled(3, 2, k), &marks).unwrap();
        }
        writer.finish().unwrap();
        let got = frames.lock().unwrap().clone();
        assert_eq!(got, (0..20u8).map(|k| (k, usize::from(k % 3))).collect::<Vec<_>>());
    }

    #[test]
    fn the_sinks_error_comes_back_to_the_caller() {
        let frames = std::sync::Arc::default();
        let sink = Recording { frames: std::sync::Arc::clone(&frames), fail_at: Some(3) };
        let mut writer = BackgroundWriter::spawn(sink, 1).unwrap();
        let mut error = None;
        for k in 0..50u8 {
            if let Err(e) = writer.write(&GrayImage::filled(3, 2, k), &[]) {
                error = Some(e);
                break;
            }
        }
        let error = error.expect("a write after the failure fails");
        assert!(error.to_string().contains("disk full"), "{error}");
        assert_eq!(frames.lock().unwrap().len(), 3);
    }

    #[test]
    fn a_sink_that_cannot_be_opened_fails_the_writer() {
        let open = || -> crate::Result<Recording> {
            Err(VideoError::io("test sink", std::io::Error::other("no such folder")))
        };
        let mut writer = BackgroundWriter::spawn_with(open, 2).unwrap();
        let mut error = None;
        for k in 0..50u8 {
            if let Err(e) = writer.write(&GrayImage::filled(3, 2, k), &[]) {
                error = Some(e);
                break;
            }
        }
        let error = error.expect("a write after the failed open fails");
        assert!(error.to_string().contains("no such folder"), "{error}");
    }

    #[test]
    fn the_queue_holds_a_fixed_budget_of_frames() {
        assert_eq!(video_queue_depth(640, 480), 109);
        assert_eq!(video_queue_depth(3840, 2160), 4);
        assert_eq!(video_queue_depth(16384, 16384), 3);
        assert_eq!(video_queue_depth(8, 8), 256);
    }
}
