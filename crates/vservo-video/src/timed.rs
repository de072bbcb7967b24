//! A bounded wait on a live input: [`TimedSource`] reads another source on a thread of its
//! own and hands its frames over a channel, so that a caller waits at most a set time for
//! each frame (a pipe whose writer stalls, a camera that stops sending) and gets
//! [`VideoError::Stalled`] instead of blocking forever.

use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::Duration;

use vservo::tracking::{Frame, FrameSource};

use crate::{BoxedSource, Result, VideoError};

/// What the reading thread sends: the source's rate and size once, then frames.
enum Message {
    Opened { frame_rate: Option<f64>, dimensions: Option<(usize, usize)> },
    Frame(Frame),
    End,
    Failed(VideoError),
}

/// A frame source read on its own thread, each wait for a frame bounded (see the module).
///
/// The source is opened on that thread too (`open`), since opening a stream reads its
/// header (and opening a named pipe waits for its writer): that wait is bounded as well. A
/// thread left blocked on a stalled input stays blocked until the input ends or the
/// process exits; the caller is not held.
///
/// ```
/// use std::time::Duration;
/// use vservo::tracking::FrameSource;
/// use vservo_video::{TimedSource, VideoError};
/// // A pipe nobody writes to: the reader's wait ends after the timeout.
/// let (reader, _writer) = std::io::pipe()?;
/// let opened = TimedSource::spawn("the pipe", Duration::from_millis(100), move || {
///     Ok(Box::new(vservo_video::Y4mReader::new(std::io::BufReader::new(reader))?) as vservo_video::BoxedSource)
/// });
/// assert!(matches!(opened, Err(VideoError::Stalled { .. })));
/// # Ok::<(), std::io::Error>(())
/// ```
pub struct TimedSource {
    input: String,
    timeout: Duration,
    frames: Receiver<Message>,
    frame_rate: Option<f64>,
    dimensions: Option<(usize, usize)>,
    ended: bool,
    /// What the last [`next_latest`](TimedSource::next_latest) drained after its frame.
    pending: Option<Message>,
}

impl std::fmt::Debug for TimedSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TimedSource").field("input", &self.input).field("timeout", &self.timeout).finish()
    }
}

impl TimedSource {
    /// Opens the source `open` makes on a new thread and waits at most `timeout` for it to
    /// open, then at most `timeout` for each frame; `input` names it in errors.
    pub fn spawn<F>(input: &str, timeout: Duration, open: F) -> Result<Self>
    where
        F: FnOnce() -> Result<BoxedSource> + Send + 'static,
    {
        // Two frames in flight: the reader keeps up with a live input while the caller works,
        // without buffering a stale backlog.
        let (tx, rx) = mpsc::sync_channel(2);
        std::thread::Builder::new()
            .name("video-reader".into())
            .spawn(move || {
                let mut source = match open() {
                    Ok(s) => s,
                    Err(e) => {
                        let _ = tx.send(Message::Failed(e));
                        return;
                    }
                };
                let opened =
                    Message::Opened { frame_rate: source.frame_rate(), dimensions: source.dimensions() };
                if tx.send(opened).is_err() {
                    return;
                }
                loop {
                    let message = match source.next_frame() {
                        Ok(Some(frame)) => Message::Frame(frame),
                        Ok(None) => Message::End,
                        Err(e) => Message::Failed(e),
                    };
                    let last = !matches!(message, Message::Frame(_));
                    // The receiver gone (the caller finished): nothing more to read for.
                    if tx.send(message).is_err() || last {
                        return;
                    }
                }
            })
            .map_err(|e| VideoError::io(format!("{input}: starting the reader thread"), e))?;
        let mut source = TimedSource {
            input: input.to_string(),
            timeout,
            frames: rx,
            frame_rate: None,
            dimensions: None,
            ended: false,
            pending: None,
        };
        match source.receive()? {
            Message::Opened { frame_rate, dimensions } => {
                source.frame_rate = frame_rate;
                source.dimensions = dimensions;
                Ok(source)
            }
            Message::Failed(e) => Err(e),
            // The thread sends `Opened` first.
            Message::Frame(_) | Message::End => Err(VideoError::io(
                format!("{input}: reader thread"),
                std::io::Error::other("no stream header before the frames"),
            )),
        }
    }

    /// The longest wait for a frame.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// The newest frame there is, and how many older ones were skipped to get it: for a live
    /// loop that must act on what the camera sees now, not on a backlog (frames that queued
    /// while it was busy). Waits as [`next_frame`](FrameSource::next_frame) does.
    pub fn next_latest(&mut self) -> Result<Option<(Frame, usize)>> {
        let Some(mut frame) = self.next_frame()? else { return Ok(None) };
        let mut skipped = 0;
        while let Ok(message) = self.frames.try_recv() {
            match message {
                Message::Frame(newer) => {
                    frame = newer;
                    skipped += 1;
                }
                other => {
                    self.pending = Some(other);
                    break;
                }
            }
        }
        Ok(Some((frame, skipped)))
    }

    fn receive(&mut self) -> Result<Message> {
        if let Some(m) = self.pending.take() {
            return Ok(m);
        }
        match self.frames.recv_timeout(self.timeout) {
            Ok(m) => Ok(m),
            Err(RecvTimeoutError::Timeout) => {
                Err(VideoError::Stalled { input: self.input.clone(), seconds: self.timeout.as_secs_f64() })
            }
            Err(RecvTimeoutError::Disconnected) => Err(VideoError::io(
                format!("{}: reader thread", self.input),
                std::io::Error::other("the reader thread ended without a word (it panicked)"),
            )),
        }
    }
}

impl FrameSource for TimedSource {
    type Error = VideoError;

    /// The next frame, waiting at most the timeout; after the end or an error of the
    /// source, `Ok(None)`. A timeout can be retried (the frame may still come).
    fn next_frame(&mut self) -> Result<Option<Frame>> {
        if self.ended {
            return Ok(None);
        }
        match self.receive()? {
            Message::Frame(f) => Ok(Some(f)),
            Message::End => {
                self.ended = true;
                Ok(None)
            }
            Message::Failed(e) => {
                self.ended = true;
                Err(e)
            }
            Message::Opened { .. } => Ok(None),
        }
    }

    fn frame_rate(&self) -> Option<f64> {
        self.frame_rate
    }

    fn dimensions(&self) -> Option<(usize, usize)> {
        self.dimensions
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Y4mColour, Y4mReader, Y4mWriter};
    use vservo::image::GrayImage;

    fn video(frames: u8) -> Vec<u8> {
        let mut bytes = Vec::new();
        let mut w = Y4mWriter::new(&mut bytes, 8, 6, 25.0, Y4mColour::Mono).unwrap();
        for k in 0..frames {
            w.write_gray(&GrayImage::filled(8, 6, k)).unwrap();
        }
        w.finish().unwrap();
        bytes
    }

    #[test]
    fn frames_pass_in_order_and_the_end_is_kept() {
        let bytes = video(4);
        let mut s = TimedSource::spawn("memory", Duration::from_secs(5), move || {
            Ok(Box::new(Y4mReader::new(std::io::Cursor::new(bytes))?) as BoxedSource)
        })
        .unwrap();
        assert_eq!(s.dimensions(), Some((8, 6)));
        assert_eq!(s.frame_rate(), Some(25.0));
        for k in 0..4 {
            let f = s.next_frame().unwrap().unwrap();
            assert_eq!((f.index, f.image.at(0, 0)), (k, k as u8));
        }
        assert!(s.next_frame().unwrap().is_none());
        assert!(s.next_frame().unwrap().is_none());
    }

    #[test]
    fn the_newest_frame_is_taken_and_every_frame_is_counted() {
        let bytes = video(6);
        let mut s = TimedSource::spawn("memory", Duration::from_secs(5), move || {
            Ok(Box::new(Y4mReader::new(std::io::Cursor::new(bytes))?) as BoxedSource)
        })
        .unwrap();
        // Let a backlog build (the channel holds two frames).
        std::thread::sleep(Duration::from_millis(100));
        let (mut seen, mut last) = (0, None);
        while let Some((f, skipped)) = s.next_latest().unwrap() {
            seen += 1 + skipped;
            last = Some(f.index);
        }
        assert_eq!((seen, last), (6, Some(5)));
    }

    #[test]
    fn an_open_failure_is_returned() {
        let e = TimedSource::spawn("nothing", Duration::from_secs(5), || {
            Err(VideoError::NoFrames { pattern: "nothing".into() })
        })
        .unwrap_err();
        assert!(matches!(e, VideoError::NoFrames { .. }), "{e}");
    }
}
