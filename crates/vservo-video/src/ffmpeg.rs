//! Any other container through the `ffmpeg` program, when it is installed: decoded to a
//! YUV4MPEG2 pipe and read with [`Y4mReader`], or encoded from one (MP4).
//!
//! The child's standard error is collected on a thread of its own (so that a talkative
//! child cannot block on a full pipe) and its end is quoted in the error when the program
//! fails. A child is killed and reaped when its source or writer is dropped.

use std::io::{self, Read};
use std::path::Path;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use image::RgbImage;
use vservo::image::GrayImage;
use vservo::tracking::{Frame, FrameSource};

use crate::error::VideoError;
use crate::y4m::{Y4mColour, Y4mReader, Y4mWriter};

/// Bytes of a child's standard error kept for the error message (the last ones).
const STDERR_KEEP: usize = 4096;
/// How long a decoder may run on after its output ended.
const DECODER_EXIT: Duration = Duration::from_secs(5);
/// How long an encoder may take to finish after its input closed. Bounded by what it still
/// holds, not by the video's length: writes block while it is busy, so at the close it has read
/// all but a pipe buffer (64 KiB) and holds at most its look-ahead (x264: 40 frames by default),
/// seconds of work even at 4K; a minute says it is stuck.
const ENCODER_FINISH: Duration = Duration::from_secs(60);

/// A running child with its standard error being collected.
#[derive(Debug)]
struct Supervised {
    program: String,
    child: Child,
    stderr: Arc<Mutex<Vec<u8>>>,
    collector: Option<JoinHandle<()>>,
    reaped: bool,
}

impl Supervised {
    fn spawn(mut command: Command, purpose: &'static str) -> crate::Result<Self> {
        let program = command.get_program().to_string_lossy().into_owned();
        command.stderr(Stdio::piped());
        let mut child = command.spawn().map_err(|e| {
            if e.kind() == io::ErrorKind::NotFound {
                VideoError::ProgramNotFound { program: program.clone(), purpose }
            } else {
                VideoError::io(format!("starting `{program}`"), e)
            }
        })?;
        let stderr = Arc::new(Mutex::new(Vec::new()));
        let collector = child.stderr.take().map(|mut pipe| {
            let sink = Arc::clone(&stderr);
            std::thread::spawn(move || {
                let mut buf = [0u8; 1024];
                while let Ok(n) = pipe.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    let mut kept = sink.lock().unwrap_or_else(|p| p.into_inner());
                    kept.extend_from_slice(&buf[..n]);
                    let excess = kept.len().saturating_sub(STDERR_KEEP);
                    kept.drain(..excess);
                }
            })
        });
        Ok(Self { program, child, stderr, collector, reaped: false })
    }

    /// Waits for the child and its standard error; an error unless it exited with 0. A child
    /// still running after `limit` is killed (a decoder that closed its output, or an encoder
    /// whose input closed, has no reason to linger).
    fn wait(&mut self, limit: Duration) -> crate::Result<()> {
        let program = self.program.clone();
        let context = move |e| VideoError::io(format!("waiting for `{program}`"), e);
        let started = Instant::now();
        let status = loop {
            if let Some(status) = self.child.try_wait().map_err(&context)? {
                break status;
            }
            if started.elapsed() > limit {
                self.stop();
                let why =
                    format!("still running {:.1} s after the stream ended; killed", limit.as_secs_f64());
                return Err(self.failed(why));
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        self.reaped = true;
        self.join_collector();
        if status.success() {
            Ok(())
        } else {
            Err(self.failed(status.to_string()))
        }
    }

    fn failed(&self, status: String) -> VideoError {
        let kept = self.stderr.lock().unwrap_or_else(|p| p.into_inner());
        VideoError::ProgramFailed {
            program: self.program.clone(),
            status,
            stderr: String::from_utf8_lossy(&kept).trim().to_string(),
        }
    }

    /// Kills the child if it still runs, and reaps it.
    fn stop(&mut self) {
        if !self.reaped {
            let _ = self.child.kill();
            let _ = self.child.wait();
            self.reaped = true;
        }
        self.join_collector();
    }

    /// Waits a moment for the standard-error thread to read the child's last words. A
    /// grandchild may hold the pipe open after the child is gone: then the thread is left
    /// to end with the pipe.
    fn join_collector(&mut self) {
        if let Some(collector) = self.collector.take() {
            let started = Instant::now();
            while !collector.is_finished() && started.elapsed() < Duration::from_millis(500) {
                std::thread::sleep(Duration::from_millis(2));
            }
            if collector.is_finished() {
                let _ = collector.join();
            }
        }
    }
}

impl Drop for Supervised {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Frames decoded by `ffmpeg -loglevel error -i INPUT -f yuv4mpegpipe -pix_fmt gray -`.
///
/// Errors: [`VideoError::ProgramNotFound`] when `ffmpeg` is not on `PATH`;
/// [`VideoError::ProgramFailed`] with ffmpeg's own message when it cannot read the input or
/// fails midway; the [`Y4mReader`]'s errors otherwise. An error ends the stream.
#[derive(Debug)]
pub struct FfmpegSource {
    // Declared before `process` so the pipe closes before the child is killed and reaped.
    reader: Option<Y4mReader<ChildStdout>>,
    process: Supervised,
    finished: bool,
}

impl FfmpegSource {
    /// Starts `ffmpeg` on `input` and reads the stream header.
    pub fn open(input: &Path) -> crate::Result<Self> {
        let mut command = Command::new("ffmpeg");
        command.args(["-nostdin", "-loglevel", "error", "-i"]).arg(input).args([
            "-f",
            "yuv4mpegpipe",
            "-pix_fmt",
            "gray",
            "-",
        ]);
        Self::from_command(command)
    }

    /// Runs `command`, which must write a YUV4MPEG2 stream on its standard output (the
    /// `ffmpeg` command of [`FfmpegSource::open`], or another decoder).
    pub fn from_command(mut command: Command) -> crate::Result<Self> {
        command.stdin(Stdio::null()).stdout(Stdio::piped());
        let mut process = Supervised::spawn(command, "decode this video")?;
        let Some(stdout) = process.child.stdout.take() else {
            return Err(process.failed("no standard output".into()));
        };
        match Y4mReader::new(stdout) {
            Ok(reader) => Ok(Self { reader: Some(reader), process, finished: false }),
            Err(e) => {
                // The decoder's own complaint says more than the empty stream it left.
                process.wait(DECODER_EXIT)?;
                Err(e)
            }
        }
    }

    /// The same source with its frame rate replaced by `fps` (when `Some`).
    pub fn with_frame_rate(mut self, fps: Option<f64>) -> crate::Result<Self> {
        if let Some(reader) = self.reader.take() {
            self.reader = Some(reader.with_frame_rate(fps)?);
        }
        Ok(self)
    }
}

impl FrameSource for FfmpegSource {
    type Error = VideoError;

    fn next_frame(&mut self) -> crate::Result<Option<Frame>> {
        if self.finished {
            return Ok(None);
        }
        let Some(reader) = self.reader.as_mut() else { return Ok(None) };
        match reader.next_frame() {
            Ok(Some(frame)) => Ok(Some(frame)),
            Ok(None) => {
                self.finished = true;
                self.reader = None;
                self.process.wait(DECODER_EXIT)?;
                Ok(None)
            }
            Err(e) => {
                self.finished = true;
                self.reader = None;
                // A decoder that died midway explains the truncated stream better.
                self.process.wait(DECODER_EXIT)?;
                Err(e)
            }
        }
    }

    fn frame_rate(&self) -> Option<f64> {
        self.reader.as_ref().and_then(|r| r.frame_rate())
    }

    fn dimensions(&self) -> Option<(usize, usize)> {
        self.reader.as_ref().and_then(|r| r.dimensions())
    }
}

/// x264's preset for [`FfmpegWriter`]: its fastest. An annotated video is for looking at, and
/// its encoder shares the machine with the tracker that feeds it: on a 640×480 `vservo track`
/// run `medium` (x264's default) took 5.7 ms of CPU a frame and held the command to a third of
/// its speed without the video, `ultrafast` 1.5 ms, for a file 3.7 times larger (BENCHMARKS.md,
/// "eptz on post, and track's speed, round 3").
pub const X264_PRESET: &str = "ultrafast";

/// The video encoder `ffmpeg` offers: `libx264` (H.264) when it has it, else `mpeg4`. Asked of
/// `ffmpeg -encoders` once a process (its start costs a tenth of a second of loading); a
/// missing `ffmpeg` is asked again each time.
pub fn mp4_encoder() -> crate::Result<&'static str> {
    static ENCODER: std::sync::OnceLock<&'static str> = std::sync::OnceLock::new();
    if let Some(encoder) = ENCODER.get() {
        return Ok(encoder);
    }
    let encoder = ask_mp4_encoder()?;
    Ok(ENCODER.get_or_init(|| encoder))
}

fn ask_mp4_encoder() -> crate::Result<&'static str> {
    let output = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-encoders"])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .map_err(|e| {
            if e.kind() == io::ErrorKind::NotFound {
                VideoError::ProgramNotFound { program: "ffmpeg".into(), purpose: "write MP4" }
            } else {
                VideoError::io("running `ffmpeg -encoders`", e)
            }
        })?;
    let list = String::from_utf8_lossy(&output.stdout);
    Ok(if list.split_whitespace().any(|w| w == "libx264") { "libx264" } else { "mpeg4" })
}

/// Writes an MP4 through `ffmpeg`, fed a YUV4MPEG2 4:2:0 stream on its standard input.
/// [`FfmpegWriter::finish`] closes the pipe and waits for the encoder; dropping the writer
/// without it kills the encoder.
#[derive(Debug)]
pub struct FfmpegWriter {
    writer: Option<Y4mWriter<ChildStdin>>,
    process: Supervised,
}

impl FfmpegWriter {
    /// Starts `ffmpeg` writing `width × height` frames at `fps` to `output` (overwritten),
    /// H.264 when available ([`mp4_encoder`]).
    pub fn create(output: &Path, width: usize, height: usize, fps: f64) -> crate::Result<Self> {
        let encoder = mp4_encoder()?;
        let mut command = Command::new("ffmpeg");
        command
            .args(["-nostdin", "-loglevel", "error", "-y", "-f", "yuv4mpegpipe", "-i", "-", "-c:v", encoder])
            .args(["-pix_fmt", "yuv420p"]);
        if encoder == "libx264" {
            command.args(["-preset", X264_PRESET]);
        }
        command.arg(output);
        Self::from_command(command, width, height, fps)
    }

    /// Runs `command`, which must read a YUV4MPEG2 stream on its standard input.
    pub fn from_command(mut command: Command, width: usize, height: usize, fps: f64) -> crate::Result<Self> {
        command.stdin(Stdio::piped()).stdout(Stdio::null());
        let mut process = Supervised::spawn(command, "encode video")?;
        let Some(stdin) = process.child.stdin.take() else {
            return Err(process.failed("no standard input".into()));
        };
        let writer = Y4mWriter::new(stdin, width, height, fps, Y4mColour::Yuv420)?;
        Ok(Self { writer: Some(writer), process })
    }

    fn pipe_error(&mut self, e: VideoError) -> VideoError {
        // A broken pipe means the encoder quit: its message is the useful one.
        self.writer = None;
        match self.process.wait(DECODER_EXIT) {
            Err(failed) => failed,
            Ok(()) => e,
        }
    }

    /// Writes a gray frame.
    pub fn write_gray(&mut self, image: &GrayImage) -> crate::Result<()> {
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.process.failed("already finished".into()));
        };
        let result = writer.write_gray(image);
        result.map_err(|e| self.pipe_error(e))
    }

    /// Writes an RGB frame.
    pub fn write_rgb(&mut self, image: &RgbImage) -> crate::Result<()> {
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.process.failed("already finished".into()));
        };
        let result = writer.write_rgb(image);
        result.map_err(|e| self.pipe_error(e))
    }

    /// Writes a gray frame with pixels drawn over it in colour (see
    /// [`Y4mWriter::write_gray_marked`]).
    pub fn write_gray_marked(&mut self, image: &GrayImage, marks: &[crate::y4m::Mark]) -> crate::Result<()> {
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.process.failed("already finished".into()));
        };
        let result = writer.write_gray_marked(image, marks);
        result.map_err(|e| self.pipe_error(e))
    }

    /// Closes the pipe and waits for the encoder to finish the file, at most a minute (see
    /// `ENCODER_FINISH`); an encoder still running then is killed and reported.
    pub fn finish(self) -> crate::Result<()> {
        self.finish_within(ENCODER_FINISH)
    }

    /// [`finish`](Self::finish), waiting at most `limit` for the encoder after the pipe is
    /// closed.
    pub fn finish_within(mut self, limit: Duration) -> crate::Result<()> {
        if let Some(writer) = self.writer.take() {
            drop(writer.finish()?);
        }
        self.process.wait(limit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_program_is_named() {
        let err = FfmpegSource::from_command(Command::new("vservo-no-such-decoder")).unwrap_err();
        assert!(
            matches!(&err, VideoError::ProgramNotFound { program, .. } if program == "vservo-no-such-decoder")
        );
        assert!(err.to_string().contains("`vservo-no-such-decoder` is not installed"), "{err}");
    }

    #[test]
    fn a_failing_decoder_reports_its_stderr() {
        let mut command = Command::new("sh");
        command.args(["-c", "echo 'input.mp4: Invalid data found' >&2; exit 3"]);
        let err = FfmpegSource::from_command(command).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("Invalid data found") && text.contains('3'), "{text}");
    }

    #[test]
    fn frames_come_through_the_pipe_and_the_child_is_reaped() {
        let mut command = Command::new("sh");
        command.args(["-c", "printf 'YUV4MPEG2 W4 H2 F10:1 Cmono\\nFRAME\\nabcdefghFRAME\\nABCDEFGH'"]);
        let mut source = FfmpegSource::from_command(command).unwrap();
        assert_eq!(source.frame_rate(), Some(10.0));
        let a = source.next_frame().unwrap().unwrap();
        let b = source.next_frame().unwrap().unwrap();
        assert_eq!((a.image.at(0, 0), b.image.at(3, 1), b.time), (b'a', b'H', 0.1));
        assert!(source.next_frame().unwrap().is_none());
        assert!(source.process.reaped);
    }

    #[test]
    fn dropping_a_source_kills_an_endless_decoder() {
        let mut command = Command::new("sh");
        command
            .args(["-c", "printf 'YUV4MPEG2 W2 H1 F10:1 Cmono\\n'; while :; do printf 'FRAME\\nab'; done"]);
        let mut source = FfmpegSource::from_command(command).unwrap();
        assert!(source.next_frame().unwrap().is_some());
        let started = std::time::Instant::now();
        drop(source);
        assert!(started.elapsed() < std::time::Duration::from_secs(5));
    }

    #[test]
    fn a_decoder_that_lingers_after_a_bad_header_is_killed() {
        let mut command = Command::new("sh");
        command.args(["-c", "printf 'garbage\\n'; exec 1>&-; sleep 60"]);
        let started = std::time::Instant::now();
        let err = FfmpegSource::from_command(command).unwrap_err();
        assert!(err.to_string().contains("killed"), "{err}");
        assert!(started.elapsed() < std::time::Duration::from_secs(20));
    }

    #[test]
    fn an_encoder_that_lingers_after_its_input_closed_is_killed() {
        // Reads its whole input, then never exits.
        let mut command = Command::new("sh");
        command.args(["-c", "cat > /dev/null; exec sleep 60"]);
        let mut writer = FfmpegWriter::from_command(command, 4, 2, 25.0).unwrap();
        writer.write_gray(&GrayImage::filled(4, 2, 9)).unwrap();
        let started = std::time::Instant::now();
        let err = writer.finish_within(Duration::from_millis(300)).unwrap_err();
        assert!(err.to_string().contains("killed"), "{err}");
        assert!(started.elapsed() < Duration::from_secs(10), "{:?}", started.elapsed());
    }

    #[test]
    fn the_writer_pipes_y4m_to_its_encoder() {
        let dir = std::env::temp_dir().join(format!("vservo-video-writer-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("copy.y4m");
        let mut command = Command::new("sh");
        command.arg("-c").arg(format!("cat > '{}'", out.display()));
        let mut writer = FfmpegWriter::from_command(command, 4, 2, 25.0).unwrap();
        writer.write_gray(&GrayImage::filled(4, 2, 9)).unwrap();
        writer.finish().unwrap();
        let mut reader = Y4mReader::open(&out).unwrap();
        assert_eq!(reader.next_frame().unwrap().unwrap().image, GrayImage::filled(4, 2, 9));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
