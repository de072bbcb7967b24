//! YUV4MPEG2 (`.y4m`): what `ffmpeg -f yuv4mpegpipe` writes and mjpegtools' `yuv4mpeg(5)`
//! describes.
//!
//! A stream is a header line `YUV4MPEG2` followed by space-separated parameters — `W`idth,
//! `H`eight and `F`rame rate `num:den` (required), `I`nterlacing (`p`, `t`, `b`, `m`),
//! pixel `A`spect `num:den`, `C`hroma format, `X` extensions (ignored) — then frames, each a
//! line `FRAME` with optional parameters (skipped) and the planes: luma `W × H` bytes, then
//! the chroma planes of the chroma format. The reader keeps the luma and skips the chroma
//! without storing it.
//!
//! The reader refuses, before allocating anything, a frame wider or taller than
//! [`MAX_DIMENSION`] or larger than [`MAX_FRAME_BYTES`], and reads header lines of at most
//! [`MAX_LINE`] bytes: its memory is one luma frame plus a few kilobytes whatever the input.

use std::fs::File;
use std::io::{self, BufRead, BufReader, Read, Write};
use std::path::Path;

use image::RgbImage;
use vservo::image::GrayImage;
use vservo::tracking::{Frame, FrameSource};

use crate::error::{check_fps, VideoError, Y4mErrorKind};

/// Largest width or height the reader accepts (pixels).
pub const MAX_DIMENSION: u64 = 16384;
/// Largest frame the reader accepts, all planes (bytes): 256 MiB.
pub const MAX_FRAME_BYTES: u64 = 256 << 20;
/// Longest stream or frame header line the reader reads (bytes, newline included).
pub const MAX_LINE: usize = 4096;

const MAGIC: &[u8] = b"YUV4MPEG2 ";

/// The sample layout of a stream (the `C` parameter), 8 bits a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Chroma {
    /// 4:2:0, chroma centred between luma samples (JPEG/MPEG-1 siting; the default).
    C420Jpeg,
    /// 4:2:0, PAL-DV siting.
    C420Paldv,
    /// 4:2:0, MPEG-2 siting (`C420mpeg2`).
    C420Mpeg2,
    /// 4:2:0, siting unspecified (`C420`).
    C420,
    /// 4:1:1.
    C411,
    /// 4:2:2.
    C422,
    /// 4:4:4.
    C444,
    /// 4:4:4 with an alpha plane.
    C444Alpha,
    /// Luma only.
    Mono,
}

impl Chroma {
    fn parse(text: &str) -> Result<Self, Y4mErrorKind> {
        Ok(match text {
            "420jpeg" => Chroma::C420Jpeg,
            "420paldv" => Chroma::C420Paldv,
            "420mpeg2" => Chroma::C420Mpeg2,
            "420" => Chroma::C420,
            "411" => Chroma::C411,
            "422" => Chroma::C422,
            "444" => Chroma::C444,
            "444alpha" => Chroma::C444Alpha,
            "mono" => Chroma::Mono,
            other => {
                // ffmpeg's high-bit-depth forms: 420p10, 422p12, 444p16, mono16, ...
                let deep = ["420p", "422p", "444p", "411p", "mono"].iter().any(|base| {
                    other
                        .strip_prefix(base)
                        .is_some_and(|bits| !bits.is_empty() && bits.bytes().all(|b| b.is_ascii_digit()))
                });
                return Err(if deep {
                    Y4mErrorKind::UnsupportedBitDepth(other.to_string())
                } else {
                    Y4mErrorKind::UnsupportedChroma(other.to_string())
                });
            }
        })
    }

    /// The `C` parameter's text.
    pub fn tag(self) -> &'static str {
        match self {
            Chroma::C420Jpeg => "420jpeg",
            Chroma::C420Paldv => "420paldv",
            Chroma::C420Mpeg2 => "420mpeg2",
            Chroma::C420 => "420",
            Chroma::C411 => "411",
            Chroma::C422 => "422",
            Chroma::C444 => "444",
            Chroma::C444Alpha => "444alpha",
            Chroma::Mono => "mono",
        }
    }

    /// Bytes of the planes after the luma, for a `width × height` frame.
    pub fn extra_plane_bytes(self, width: u64, height: u64) -> u64 {
        let (hw, hh) = (width.div_ceil(2), height.div_ceil(2));
        match self {
            Chroma::C420Jpeg | Chroma::C420Paldv | Chroma::C420Mpeg2 | Chroma::C420 => 2 * hw * hh,
            Chroma::C411 => 2 * width.div_ceil(4) * height,
            Chroma::C422 => 2 * hw * height,
            Chroma::C444 => 2 * width * height,
            Chroma::C444Alpha => 3 * width * height,
            Chroma::Mono => 0,
        }
    }
}

/// Field order of the frames (the `I` parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interlacing {
    /// `Ip`, progressive (also when the parameter is absent).
    Progressive,
    /// `It`, top field first.
    TopFieldFirst,
    /// `Ib`, bottom field first.
    BottomFieldFirst,
    /// `Im`, mixed, said in each frame header.
    Mixed,
}

/// A parsed stream header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Y4mHeader {
    /// Frame width (pixels).
    pub width: usize,
    /// Frame height (pixels).
    pub height: usize,
    /// Frame rate `(numerator, denominator)` frames per second, both positive (`F0:0`, an
    /// unknown rate, is refused: the frames' times would be guessed).
    pub frame_rate: (u32, u32),
    /// Field order.
    pub interlacing: Interlacing,
    /// Pixel aspect ratio `(numerator, denominator)`; `None` when absent or `A0:0`.
    pub aspect: Option<(u32, u32)>,
    /// Sample layout (`C420jpeg` when absent, as the format says).
    pub chroma: Chroma,
}

impl Y4mHeader {
    /// Parses the parameters of a stream header: the line after `YUV4MPEG2 `, without its
    /// newline. Checks the size limits.
    pub fn parse(params: &[u8]) -> Result<Self, Y4mErrorKind> {
        let (mut width, mut height, mut rate) = (None, None, None);
        let mut interlacing = Interlacing::Progressive;
        let mut aspect = None;
        let mut chroma = Chroma::C420Jpeg;
        for token in params.split(|&b| b == b' ').filter(|t| !t.is_empty()) {
            let field = char::from(token[0]);
            let value = String::from_utf8_lossy(&token[1..]);
            match field {
                'W' => width = Some(parse_dimension('W', &value)?),
                'H' => height = Some(parse_dimension('H', &value)?),
                'F' => {
                    rate = Some(parse_ratio('F', &value)?.ok_or_else(|| {
                        bad('F', &value, "a known frame rate num:den (0:0, unknown, would leave the frames' times to a guess: write the rate into the header, e.g. F25:1)")
                    })?)
                }
                'A' => aspect = parse_ratio('A', &value)?,
                'I' => {
                    interlacing = match &*value {
                        "p" | "?" => Interlacing::Progressive,
                        "t" => Interlacing::TopFieldFirst,
                        "b" => Interlacing::BottomFieldFirst,
                        "m" => Interlacing::Mixed,
                        _ => return Err(bad('I', &value, "one of p, t, b, m")),
                    }
                }
                'C' => chroma = Chroma::parse(&value)?,
                // X: application extensions; other letters: parameters a later version of
                // the format may add. Both are skipped, as the format asks of readers.
                _ => {}
            }
        }
        let width = width.ok_or(Y4mErrorKind::MissingField { field: 'W', name: "frame width" })?;
        let height = height.ok_or(Y4mErrorKind::MissingField { field: 'H', name: "frame height" })?;
        let frame_rate = rate.ok_or(Y4mErrorKind::MissingField { field: 'F', name: "frame rate" })?;
        // Sides first: within them the byte count cannot overflow.
        let bytes = if width > MAX_DIMENSION || height > MAX_DIMENSION {
            width.saturating_mul(height)
        } else {
            width * height + chroma.extra_plane_bytes(width, height)
        };
        if width > MAX_DIMENSION || height > MAX_DIMENSION || bytes > MAX_FRAME_BYTES {
            return Err(Y4mErrorKind::TooLarge {
                width,
                height,
                bytes,
                max_dimension: MAX_DIMENSION,
                max_bytes: MAX_FRAME_BYTES,
            });
        }
        Ok(Self { width: width as usize, height: height as usize, frame_rate, interlacing, aspect, chroma })
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        f64::from(self.frame_rate.0) / f64::from(self.frame_rate.1)
    }

    /// Bytes of the luma plane.
    pub fn luma_bytes(&self) -> u64 {
        self.width as u64 * self.height as u64
    }

    /// Bytes of a frame's planes (frame header line excluded).
    pub fn frame_bytes(&self) -> u64 {
        self.luma_bytes() + self.chroma.extra_plane_bytes(self.width as u64, self.height as u64)
    }
}

fn bad(field: char, value: &str, expected: &'static str) -> Y4mErrorKind {
    Y4mErrorKind::BadField { field, value: value.chars().take(32).collect(), expected }
}

fn parse_dimension(field: char, value: &str) -> Result<u64, Y4mErrorKind> {
    match value.parse::<u64>() {
        Ok(n) if n > 0 && value.bytes().all(|b| b.is_ascii_digit()) => Ok(n),
        // Digits that overflow u64 are a size, only an absurd one.
        Err(_) if !value.is_empty() && value.bytes().all(|b| b.is_ascii_digit()) => Ok(u64::MAX),
        _ => Err(bad(field, value, "a positive integer")),
    }
}

/// `num:den`; `0:0` (unknown) is `None`; refuses a zero denominator with a nonzero
/// numerator and a zero rate.
fn parse_ratio(field: char, value: &str) -> Result<Option<(u32, u32)>, Y4mErrorKind> {
    let expected = "a ratio num:den of integers";
    let (n, d) = value.split_once(':').ok_or_else(|| bad(field, value, expected))?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !digits(n) || !digits(d) {
        return Err(bad(field, value, expected));
    }
    let (n, d) = match (n.parse::<u32>(), d.parse::<u32>()) {
        (Ok(n), Ok(d)) => (n, d),
        _ => return Err(bad(field, value, "a ratio of integers below 2^32")),
    };
    match (n, d) {
        (0, 0) => Ok(None),
        (0, _) | (_, 0) => Err(bad(field, value, "a positive ratio (or 0:0 for unknown)")),
        _ => Ok(Some((n, d))),
    }
}

/// Reads a YUV4MPEG2 stream frame by frame, as a [`FrameSource`] of luma images.
///
/// Errors name the frame and the byte offset. An error ends the stream: a truncated last
/// frame is reported after every complete frame before it was delivered, and the calls
/// after an error return `Ok(None)`.
///
/// ```
/// use vservo::image::GrayImage;
/// use vservo::tracking::FrameSource;
/// use vservo_video::{Y4mColour, Y4mReader, Y4mWriter};
///
/// let mut bytes = Vec::new();
/// let mut writer = Y4mWriter::new(&mut bytes, 8, 6, 25.0, Y4mColour::Yuv420)?;
/// writer.write_gray(&GrayImage::filled(8, 6, 77))?;
/// writer.finish()?;
/// let mut reader = Y4mReader::new(&bytes[..])?;
/// assert_eq!(reader.dimensions(), Some((8, 6)));
/// let frame = reader.next_frame()?.unwrap();
/// assert_eq!(frame.image.at(3, 2), 77);
/// assert!(reader.next_frame()?.is_none());
/// # Ok::<(), vservo_video::VideoError>(())
/// ```
#[derive(Debug)]
pub struct Y4mReader<R: Read> {
    inner: BufReader<R>,
    header: Y4mHeader,
    fps_override: Option<f64>,
    offset: u64,
    index: usize,
    done: bool,
    line: Vec<u8>,
}

impl Y4mReader<BufReader<File>> {
    /// Opens a `.y4m` file and reads its header.
    pub fn open(path: &Path) -> crate::Result<Self> {
        let file = File::open(path).map_err(|e| VideoError::io(path.display().to_string(), e))?;
        Self::new(BufReader::new(file))
    }
}

impl<R: Read> Y4mReader<R> {
    /// Reads the stream header from `reader`.
    pub fn new(reader: R) -> crate::Result<Self> {
        let mut this = Self {
            inner: BufReader::new(reader),
            header: Y4mHeader {
                width: 0,
                height: 0,
                frame_rate: (25, 1),
                interlacing: Interlacing::Progressive,
                aspect: None,
                chroma: Chroma::Mono,
            },
            fps_override: None,
            offset: 0,
            index: 0,
            done: false,
            line: Vec::with_capacity(64),
        };
        let header_error = |offset, kind| VideoError::Y4m { frame: None, offset, kind };
        let mut magic = [0u8; MAGIC.len()];
        let got = read_full(&mut this.inner, &mut magic).map_err(|e| VideoError::io("Y4M header", e))?;
        if magic[..got] != *MAGIC {
            let found = String::from_utf8_lossy(&magic[..got]).into_owned();
            return Err(header_error(0, Y4mErrorKind::BadMagic { found }));
        }
        this.offset = got as u64;
        let ended = this.read_line().map_err(|e| VideoError::io("Y4M header", e))?;
        if !ended {
            return Err(header_error(
                this.offset,
                Y4mErrorKind::LineTooLong { what: "stream header", limit: MAX_LINE },
            ));
        }
        let params = &this.line[..this.line.len() - 1];
        this.header = Y4mHeader::parse(params).map_err(|kind| header_error(this.offset, kind))?;
        this.offset += this.line.len() as u64;
        Ok(this)
    }

    /// The same reader with its frame rate replaced by `fps` (when `Some`), for time stamps
    /// and [`FrameSource::frame_rate`].
    pub fn with_frame_rate(mut self, fps: Option<f64>) -> crate::Result<Self> {
        if let Some(rate) = fps {
            self.fps_override = Some(check_fps(rate)?);
        }
        Ok(self)
    }

    /// The stream header.
    pub fn header(&self) -> &Y4mHeader {
        &self.header
    }

    /// Bytes read so far.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// One line into `self.line`, at most [`MAX_LINE`] bytes: `true` if it ended with a
    /// newline, `false` at the end of the stream or when the line is too long.
    fn read_line(&mut self) -> io::Result<bool> {
        self.line.clear();
        (&mut self.inner).take(MAX_LINE as u64).read_until(b'\n', &mut self.line)?;
        Ok(self.line.last() == Some(&b'\n'))
    }

    fn fail(&mut self, offset: u64, kind: Y4mErrorKind) -> VideoError {
        self.done = true;
        VideoError::Y4m { frame: Some(self.index), offset, kind }
    }

    fn fail_io(&mut self, e: io::Error) -> VideoError {
        self.done = true;
        VideoError::io(format!("Y4M frame {} at byte offset {}", self.index, self.offset), e)
    }

    fn read_frame(&mut self) -> crate::Result<Option<GrayImage>> {
        let start = self.offset;
        let ended = self.read_line().map_err(|e| self.fail_io(e))?;
        let line_len = self.line.len();
        if line_len == 0 {
            self.done = true;
            return Ok(None);
        }
        let marker_ok = self.line.starts_with(b"FRAME") && matches!(self.line.get(5), Some(b' ' | b'\n'));
        if !ended {
            let kind = if line_len >= MAX_LINE && marker_ok {
                Y4mErrorKind::LineTooLong { what: "frame header", limit: MAX_LINE }
            } else if b"FRAME".starts_with(&self.line) || marker_ok {
                Y4mErrorKind::Truncated { expected: self.header.frame_bytes(), got: 0 }
            } else {
                Y4mErrorKind::BadFrameMarker { found: lossy_prefix(&self.line) }
            };
            return Err(self.fail(start, kind));
        }
        if !marker_ok {
            let found = lossy_prefix(&self.line);
            return Err(self.fail(start, Y4mErrorKind::BadFrameMarker { found }));
        }
        self.offset += line_len as u64;
        let data_start = self.offset;
        let (width, height) = (self.header.width, self.header.height);
        let mut luma = vec![0u8; width * height];
        let got = read_full(&mut self.inner, &mut luma).map_err(|e| self.fail_io(e))?;
        self.offset += got as u64;
        let extra = self.header.chroma.extra_plane_bytes(width as u64, height as u64);
        let skipped = if got == luma.len() {
            io::copy(&mut (&mut self.inner).take(extra), &mut io::sink()).map_err(|e| self.fail_io(e))?
        } else {
            0
        };
        self.offset += skipped;
        if got < luma.len() || skipped < extra {
            let kind =
                Y4mErrorKind::Truncated { expected: self.header.frame_bytes(), got: got as u64 + skipped };
            return Err(self.fail(data_start, kind));
        }
        let image = GrayImage::from_vec(width, height, luma).map_err(VideoError::Library)?;
        Ok(Some(image))
    }
}

fn lossy_prefix(bytes: &[u8]) -> String {
    String::from_utf8_lossy(&bytes[..bytes.len().min(16)]).into_owned()
}

/// Reads until `buf` is full or the stream ends; the number of bytes read.
fn read_full(reader: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match reader.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

impl<R: Read> FrameSource for Y4mReader<R> {
    type Error = VideoError;

    fn next_frame(&mut self) -> crate::Result<Option<Frame>> {
        if self.done {
            return Ok(None);
        }
        let Some(image) = self.read_frame()? else { return Ok(None) };
        let index = self.index;
        self.index += 1;
        let fps = self.fps_override.unwrap_or_else(|| self.header.fps());
        Ok(Some(Frame { index, time: index as f64 / fps, image }))
    }

    /// The override given to [`Y4mReader::with_frame_rate`], else the header's.
    fn frame_rate(&self) -> Option<f64> {
        Some(self.fps_override.unwrap_or_else(|| self.header.fps()))
    }

    fn dimensions(&self) -> Option<(usize, usize)> {
        Some((self.header.width, self.header.height))
    }
}

/// What a [`Y4mWriter`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Y4mColour {
    /// `Cmono`: luma only.
    Mono,
    /// `C420jpeg`: luma and 2×2-subsampled chroma (neutral for gray frames, from the colour
    /// of RGB frames); what players and encoders take everywhere.
    Yuv420,
}

/// Writes a YUV4MPEG2 stream: gray frames, and RGB frames (converted to YCbCr, BT.601 full
/// range, the JFIF convention) for annotated output.
#[derive(Debug)]
pub struct Y4mWriter<W: Write> {
    out: W,
    width: usize,
    height: usize,
    colour: Y4mColour,
    frames: usize,
    /// Scratch of the frame's planes, its rows with colour, the marks' pixels and chroma
    /// blocks, kept from frame to frame.
    luma: Vec<u8>,
    chroma: Vec<u8>,
    coloured_rows: Vec<usize>,
    mark_of: Vec<u32>,
    blocks: Vec<usize>,
}

/// A pixel drawn in colour over a gray frame: column, row, RGB.
pub type Mark = (usize, usize, [u8; 3]);

/// `fps` as the smallest exact-enough `num:den`: integers as `n:1`, the NTSC family as
/// `n:1001`, otherwise millihertz.
fn rate_ratio(fps: f64) -> (u64, u64) {
    let close = |x: f64| (x - x.round()).abs() < 1e-6 * x.max(1.0);
    if close(fps) {
        (fps.round() as u64, 1)
    } else if close(fps * 1001.0 / 1000.0) {
        ((fps * 1001.0).round() as u64, 1001)
    } else {
        ((fps * 1000.0).round() as u64, 1000)
    }
}

/// A value rounded to the nearest byte, saturating.
fn to_byte(x: f64) -> u8 {
    x.round().clamp(0.0, 255.0) as u8
}

/// BT.601 luma of an RGB pixel, rounded.
pub(crate) fn rgb_luma(r: u8, g: u8, b: u8) -> u8 {
    to_byte(0.299 * f64::from(r) + 0.587 * f64::from(g) + 0.114 * f64::from(b))
}

impl<W: Write> Y4mWriter<W> {
    /// Writes the stream header of `width × height` frames at `fps` frames per second.
    pub fn new(mut out: W, width: usize, height: usize, fps: f64, colour: Y4mColour) -> crate::Result<Self> {
        check_fps(fps)?;
        if width == 0 || height == 0 || width as u64 > MAX_DIMENSION || height as u64 > MAX_DIMENSION {
            return Err(VideoError::InvalidParameter {
                name: "Y4M frame size",
                value: format!("{width}x{height}"),
                allowed: "1 to 16384 pixels a side",
            });
        }
        let (num, den) = rate_ratio(fps);
        let tag = match colour {
            Y4mColour::Mono => "mono",
            Y4mColour::Yuv420 => "420jpeg",
        };
        writeln!(out, "YUV4MPEG2 W{width} H{height} F{num}:{den} Ip A1:1 C{tag}")
            .map_err(|e| VideoError::io("Y4M header", e))?;
        Ok(Self {
            out,
            width,
            height,
            colour,
            frames: 0,
            luma: Vec::new(),
            chroma: Vec::new(),
            coloured_rows: Vec::new(),
            mark_of: Vec::new(),
            blocks: Vec::new(),
        })
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    fn check(&self, got: (usize, usize)) -> crate::Result<()> {
        if got != (self.width, self.height) {
            return Err(VideoError::InvalidParameter {
                name: "frame size",
                value: format!("{}x{}", got.0, got.1),
                allowed: "the stream's size, as given to Y4mWriter::new",
            });
        }
        Ok(())
    }

    fn io(&self, e: io::Error) -> VideoError {
        VideoError::io(format!("writing Y4M frame {}", self.frames), e)
    }

    /// Writes the frame held in `luma` (and `chroma`, in a 4:2:0 stream).
    fn write_planes(&mut self) -> crate::Result<()> {
        let colour = self.colour;
        let mut write = || -> io::Result<()> {
            self.out.write_all(b"FRAME\n")?;
            self.out.write_all(&self.luma)?;
            if colour == Y4mColour::Yuv420 {
                self.out.write_all(&self.chroma)?;
            }
            Ok(())
        };
        write().map_err(|e| self.io(e))?;
        self.frames += 1;
        Ok(())
    }

    /// Writes a gray frame (neutral chroma in a 4:2:0 stream).
    pub fn write_gray(&mut self, image: &GrayImage) -> crate::Result<()> {
        self.check(image.dimensions())?;
        let mut write = || -> io::Result<()> {
            self.out.write_all(b"FRAME\n")?;
            self.out.write_all(image.as_slice())?;
            if self.colour == Y4mColour::Yuv420 {
                let n = self.width.div_ceil(2) * self.height.div_ceil(2);
                self.chroma.clear();
                self.chroma.resize(2 * n, 128);
                self.out.write_all(&self.chroma)?;
            }
            Ok(())
        };
        write().map_err(|e| self.io(e))?;
        self.frames += 1;
        Ok(())
    }

    /// Writes an RGB frame: luma `Y = 0.299 R + 0.587 G + 0.114 B`, and in a 4:2:0 stream
    /// `Cb`, `Cr` (BT.601 full range) averaged over each 2×2 block.
    pub fn write_rgb(&mut self, image: &RgbImage) -> crate::Result<()> {
        let (w, h) = (image.width() as usize, image.height() as usize);
        self.check((w, h))?;
        let raw: &[u8] = image.as_raw();
        // An annotated frame is gray but for a few drawn pixels, and a gray pixel's
        // conversion is exact: `Y = g`, `Cb = Cr = 128` (test `gray_pixels_convert_exactly`).
        // So a row is copied as gray and converted only where it has a coloured pixel.
        self.luma.resize(w * h, 0);
        self.coloured_rows.clear();
        for (v, (row, luma)) in raw.chunks_exact(3 * w).zip(self.luma.chunks_exact_mut(w)).enumerate() {
            let mut colour = 0u8;
            for (y, p) in luma.iter_mut().zip(row.chunks_exact(3)) {
                *y = p[1];
                colour |= (p[0] ^ p[1]) | (p[1] ^ p[2]);
            }
            if colour != 0 {
                for (y, p) in luma.iter_mut().zip(row.chunks_exact(3)) {
                    if p[0] != p[1] || p[1] != p[2] {
                        *y = rgb_luma(p[0], p[1], p[2]);
                    }
                }
                self.coloured_rows.push(v);
            }
        }
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        self.chroma.clear();
        self.chroma.resize(2 * cw * ch, 128);
        if self.colour == Y4mColour::Yuv420 {
            // Chroma rows without a coloured pixel stay neutral.
            let mut chroma_rows: Vec<usize> = self.coloured_rows.iter().map(|v| v / 2).collect();
            chroma_rows.dedup();
            let px = |u: usize, v: usize| {
                let p = &raw[(v * w + u) * 3..][..3];
                (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
            };
            for cv in chroma_rows {
                for cu in 0..cw {
                    let (mut cb, mut cr, mut n) = (0.0, 0.0, 0.0);
                    let mut colour = false;
                    for v in 2 * cv..(2 * cv + 2).min(h) {
                        for u in 2 * cu..(2 * cu + 2).min(w) {
                            let (r, g, b) = px(u, v);
                            colour |= r != g || g != b;
                            cb += -0.168_736 * r - 0.331_264 * g + 0.5 * b;
                            cr += 0.5 * r - 0.418_688 * g - 0.081_312 * b;
                            n += 1.0;
                        }
                    }
                    if colour {
                        self.chroma[cv * cw + cu] = to_byte(128.0 + cb / n);
                        self.chroma[cw * ch + cv * cw + cu] = to_byte(128.0 + cr / n);
                    }
                }
            }
        }
        self.write_planes()
    }

    /// Writes a gray frame with some pixels drawn over it in colour (`marks`, in order: a
    /// later mark of a pixel replaces an earlier one): the bytes [`write_rgb`](Self::write_rgb)
    /// writes for the RGB image of the gray frame with the marks drawn, without making that
    /// image (only the marked pixels and their chroma blocks are converted). A mark outside
    /// the frame is refused.
    pub fn write_gray_marked(&mut self, image: &GrayImage, marks: &[Mark]) -> crate::Result<()> {
        let (w, h) = image.dimensions();
        self.check((w, h))?;
        if let Some(&(u, v, _)) = marks.iter().find(|&&(u, v, _)| u >= w || v >= h) {
            return Err(VideoError::InvalidParameter {
                name: "marked pixel",
                value: format!("({u}, {v})"),
                allowed: "a pixel inside the frame",
            });
        }
        let gray = image.as_slice();
        self.luma.clear();
        self.luma.extend_from_slice(gray);
        // Which mark a pixel finally shows (index + 1, 0: none), set and reset at the marks only.
        self.mark_of.resize(w * h, 0);
        for (k, &(u, v, [r, g, b])) in marks.iter().enumerate() {
            self.luma[v * w + u] = rgb_luma(r, g, b);
            self.mark_of[v * w + u] = k as u32 + 1;
        }
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        self.chroma.clear();
        self.chroma.resize(2 * cw * ch, 128);
        if self.colour == Y4mColour::Yuv420 {
            // Blocks without a mark are gray: neutral (test `gray_pixels_convert_exactly`).
            self.blocks.clear();
            self.blocks.extend(marks.iter().map(|&(u, v, _)| (v / 2) * cw + u / 2));
            self.blocks.sort_unstable();
            self.blocks.dedup();
            for &block in &self.blocks {
                let (cu, cv) = (block % cw, block / cw);
                let (mut cb, mut cr, mut n) = (0.0, 0.0, 0.0);
                for v in 2 * cv..(2 * cv + 2).min(h) {
                    for u in 2 * cu..(2 * cu + 2).min(w) {
                        let i = v * w + u;
                        let [r, g, b] = match self.mark_of[i] {
                            0 => [gray[i]; 3],
                            k => marks[k as usize - 1].2,
                        }
                        .map(f64::from);
                        cb += -0.168_736 * r - 0.331_264 * g + 0.5 * b;
                        cr += 0.5 * r - 0.418_688 * g - 0.081_312 * b;
                        n += 1.0;
                    }
                }
                self.chroma[block] = to_byte(128.0 + cb / n);
                self.chroma[cw * ch + block] = to_byte(128.0 + cr / n);
            }
        }
        for &(u, v, _) in marks {
            self.mark_of[v * w + u] = 0;
        }
        self.write_planes()
    }

    /// Flushes and returns the output.
    pub fn finish(mut self) -> crate::Result<W> {
        self.out.flush().map_err(|e| VideoError::io("flushing Y4M output", e))?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(text: &str) -> Result<Y4mHeader, Y4mErrorKind> {
        Y4mHeader::parse(text.as_bytes())
    }

    #[test]
    fn ffmpeg_headers_parse() {
        let h = header("W640 H480 F30000:1001 Ip A1:1 C420jpeg XYSCSS=420JPEG").unwrap();
        assert_eq!((h.width, h.height, h.frame_rate, h.chroma), (640, 480, (30000, 1001), Chroma::C420Jpeg));
        assert_eq!(h.frame_bytes(), 640 * 480 * 3 / 2);
        let h = header("W7 H5 F25:1 It A0:0 Cmono").unwrap();
        assert_eq!((h.interlacing, h.aspect, h.frame_bytes()), (Interlacing::TopFieldFirst, None, 35));
        assert_eq!(header("W7 H5 F25:1 C422").unwrap().frame_bytes(), 35 + 2 * 4 * 5);
        assert_eq!(header("W7 H5 F25:1 C444").unwrap().frame_bytes(), 3 * 35);
        assert_eq!(header("W7 H5 F25:1 C420paldv").unwrap().frame_bytes(), 35 + 2 * 4 * 3);
        assert_eq!(header("W7 H5 F25:1 C420mpeg2 Ib").unwrap().frame_bytes(), 35 + 2 * 4 * 3);
        assert_eq!(header("W7 H5 F25:1").unwrap().chroma, Chroma::C420Jpeg);
    }

    #[test]
    fn bad_headers_are_named() {
        assert_eq!(header("H5 F25:1"), Err(Y4mErrorKind::MissingField { field: 'W', name: "frame width" }));
        assert_eq!(header("W5 H5"), Err(Y4mErrorKind::MissingField { field: 'F', name: "frame rate" }));
        assert!(matches!(header("W-5 H5 F25:1"), Err(Y4mErrorKind::BadField { field: 'W', .. })));
        assert!(matches!(header("W5 H5 F25"), Err(Y4mErrorKind::BadField { field: 'F', .. })));
        assert!(matches!(header("W5 H5 F25:0"), Err(Y4mErrorKind::BadField { field: 'F', .. })));
        // An unknown rate: refused, and the message says what to do.
        let unknown = header("W7 H5 F0:0").unwrap_err();
        assert!(matches!(&unknown, Y4mErrorKind::BadField { field: 'F', value, .. } if value == "0:0"));
        assert!(unknown.to_string().contains("known frame rate"), "{unknown}");
        assert!(matches!(header("W5 H5 F25:1 Ix"), Err(Y4mErrorKind::BadField { field: 'I', .. })));
        assert_eq!(header("W5 H5 F25:1 C420p10"), Err(Y4mErrorKind::UnsupportedBitDepth("420p10".into())));
        assert_eq!(header("W5 H5 F25:1 Cmono16"), Err(Y4mErrorKind::UnsupportedBitDepth("mono16".into())));
        assert_eq!(header("W5 H5 F25:1 Cyuyv"), Err(Y4mErrorKind::UnsupportedChroma("yuyv".into())));
        assert!(matches!(header("W16385 H5 F25:1"), Err(Y4mErrorKind::TooLarge { .. })));
        assert!(matches!(header("W16384 H16384 F25:1 C444"), Err(Y4mErrorKind::TooLarge { .. })));
        assert!(matches!(header("W99999999999999999999999 H5 F25:1"), Err(Y4mErrorKind::TooLarge { .. })));
    }

    #[test]
    fn a_stream_of_unknown_rate_is_refused_at_its_header() {
        let bytes = b"YUV4MPEG2 W4 H2 F0:0 Cmono\nFRAME\nabcdefgh";
        let err = Y4mReader::new(&bytes[..]).unwrap_err();
        let text = err.to_string();
        assert!(matches!(err, VideoError::Y4m { frame: None, .. }), "{text}");
        assert!(text.contains("0:0") && text.contains("F25:1"), "{text}");
        assert!(Y4mReader::new(&b"YUV4MPEG2 W4 H2 F25:1 Cmono\nFRAME\nabcdefgh"[..]).is_ok());
    }

    #[test]
    fn rates_are_written_exactly() {
        assert_eq!(rate_ratio(25.0), (25, 1));
        assert_eq!(rate_ratio(30000.0 / 1001.0), (30000, 1001));
        assert_eq!(rate_ratio(12.5), (12500, 1000));
    }

    #[test]
    fn rgb_frames_convert_to_bt601_full_range() {
        let mut image = RgbImage::new(2, 2);
        for p in image.pixels_mut() {
            p.0 = [255, 0, 0];
        }
        let mut writer = Y4mWriter::new(Vec::new(), 2, 2, 25.0, Y4mColour::Yuv420).unwrap();
        writer.write_rgb(&image).unwrap();
        let bytes = writer.finish().unwrap();
        let data = &bytes[bytes.len() - 6..];
        // Red: Y = 76.2, Cb = 128 - 43.0 = 85.0, Cr = 128 + 127.5 = 255.5 → 255.
        assert_eq!(data, &[76, 76, 76, 76, 85, 255]);
    }

    /// The conversion as first written, pixel by pixel in f64: what `write_rgb` must equal.
    fn reference_planes(image: &RgbImage) -> Vec<u8> {
        let (w, h) = (image.width() as usize, image.height() as usize);
        let px = |u: usize, v: usize| {
            let p = image.get_pixel(u as u32, v as u32).0;
            (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
        };
        let byte = |x: f64| x.round().clamp(0.0, 255.0) as u8;
        let mut out = Vec::new();
        for v in 0..h {
            for u in 0..w {
                let (r, g, b) = px(u, v);
                out.push(byte(0.299 * r + 0.587 * g + 0.114 * b));
            }
        }
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let mut chroma = vec![128u8; 2 * cw * ch];
        for cv in 0..ch {
            for cu in 0..cw {
                let (mut cb, mut cr, mut n) = (0.0, 0.0, 0.0);
                for v in 2 * cv..(2 * cv + 2).min(h) {
                    for u in 2 * cu..(2 * cu + 2).min(w) {
                        let (r, g, b) = px(u, v);
                        cb += -0.168_736 * r - 0.331_264 * g + 0.5 * b;
                        cr += 0.5 * r - 0.418_688 * g - 0.081_312 * b;
                        n += 1.0;
                    }
                }
                chroma[cv * cw + cu] = byte(128.0 + cb / n);
                chroma[cw * ch + cv * cw + cu] = byte(128.0 + cr / n);
            }
        }
        out.extend(chroma);
        out
    }

    /// A seeded xorshift64 stream: test data without a dependency.
    fn xorshift(mut state: u64) -> impl FnMut() -> u64 {
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        }
    }

    #[test]
    fn marked_gray_frames_equal_the_drawn_rgb_frames() {
        let mut next = xorshift(0x9e37_79b9_7f4a_7c15);
        for (w, h) in [(1, 1), (3, 2), (5, 3), (16, 9), (33, 17)] {
            for count in [0, 1, 5, 40, 400] {
                let gray = GrayImage::from_fn(w, h, |_, _| next() as u8);
                let marks: Vec<Mark> = (0..count)
                    .map(|k| {
                        let [r, g, b, ..] = next().to_le_bytes();
                        // Some gray marks, and repeated pixels (the later mark wins).
                        let colour = if k % 7 == 0 { [r; 3] } else { [r, g, b] };
                        ((next() % w as u64) as usize, (next() % h as u64) as usize, colour)
                    })
                    .collect();
                let mut rgb = RgbImage::from_fn(w as u32, h as u32, |u, v| {
                    image::Rgb([gray.at(u as usize, v as usize); 3])
                });
                for &(u, v, c) in &marks {
                    rgb.put_pixel(u as u32, v as u32, image::Rgb(c));
                }
                for colour in [Y4mColour::Yuv420, Y4mColour::Mono] {
                    let mut a = Y4mWriter::new(Vec::new(), w, h, 25.0, colour).unwrap();
                    let mut b = Y4mWriter::new(Vec::new(), w, h, 25.0, colour).unwrap();
                    // Twice: the scratch kept from the first frame must not leak into the second.
                    for _ in 0..2 {
                        a.write_gray_marked(&gray, &marks).unwrap();
                        b.write_rgb(&rgb).unwrap();
                    }
                    assert_eq!(
                        a.finish().unwrap(),
                        b.finish().unwrap(),
                        "{w}x{h}, {count} marks, {colour:?}"
                    );
                }
            }
        }
        let mut writer = Y4mWriter::new(Vec::new(), 4, 4, 25.0, Y4mColour::Yuv420).unwrap();
        let outside = writer.write_gray_marked(&GrayImage::new(4, 4), &[(4, 0, [1, 2, 3])]);
        assert!(matches!(outside, Err(VideoError::InvalidParameter { .. })), "{outside:?}");
        assert_eq!(writer.frames(), 0);
    }

    #[test]
    fn gray_pixels_convert_exactly() {
        // What lets `write_rgb` copy gray rows: Y = g exactly, and the chroma terms of a
        // gray pixel so small that any mean of them rounds to 128.
        for g in 0..=255u8 {
            assert_eq!(rgb_luma(g, g, g), g);
            let x = f64::from(g);
            let cb = -0.168_736 * x - 0.331_264 * x + 0.5 * x;
            let cr = 0.5 * x - 0.418_688 * x - 0.081_312 * x;
            assert!(cb.abs() < 1e-9 && cr.abs() < 1e-9, "{g}: {cb:e} {cr:e}");
        }
    }

    #[test]
    fn rgb_frames_equal_the_per_pixel_conversion() {
        // Bytes, and a coloured pixel one time in `1 / share`.
        let mut next = xorshift(0x2545_f491_4f6c_dd1d);
        for (w, h) in [(1, 1), (2, 2), (5, 3), (16, 9), (33, 17)] {
            for coloured_share in [0.0, 0.02, 0.3, 1.0] {
                let image = RgbImage::from_fn(w, h, |_, _| {
                    let [r, g, b, ..] = next().to_le_bytes();
                    if ((next() % 1000) as f64) < coloured_share * 1000.0 {
                        image::Rgb([r, g, b])
                    } else {
                        image::Rgb([g, g, g])
                    }
                });
                for colour in [Y4mColour::Yuv420, Y4mColour::Mono] {
                    let mut writer =
                        Y4mWriter::new(Vec::new(), w as usize, h as usize, 25.0, colour).unwrap();
                    // Twice: the scratch kept from the first frame must not leak into the second.
                    writer.write_rgb(&image).unwrap();
                    writer.write_rgb(&image).unwrap();
                    let bytes = writer.finish().unwrap();
                    let mut expected = reference_planes(&image);
                    if colour == Y4mColour::Mono {
                        expected.truncate((w * h) as usize);
                    }
                    let frame = expected.len();
                    assert_eq!(
                        &bytes[bytes.len() - frame..],
                        &expected[..],
                        "{w}x{h} {coloured_share} {colour:?}"
                    );
                    let first = bytes.len() - 2 * frame - b"FRAME\n".len();
                    assert_eq!(&bytes[first..first + frame], &expected[..]);
                }
            }
        }
    }
}
