//! Image messages of recordings turned into gray frames: the raw pixel encodings of
//! `sensor_msgs/msg/Image` and `foxglove.RawImage`, the JPEG and PNG of
//! `sensor_msgs/msg/CompressedImage` and `foxglove.CompressedImage`, and the two encodings of
//! the Foxglove messages in MCAP (protobuf, decoded by hand for the few fields used, and JSON).
//!
//! Colour becomes gray by the BT.601 luma `Y = 0.299 R + 0.587 G + 0.114 B`, rounded — the
//! formula [`crate::Y4mWriter::write_rgb`] uses, so that a colour recording and the Y4M
//! vservo writes of it give the same gray frames (and a gray `R = G = B` pixel stays itself).

use vservo::image::GrayImage;

use crate::y4m::rgb_luma;

/// The raw pixel encodings read, by their ROS / Foxglove names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RawEncoding {
    /// `mono8` (also `8UC1`): one byte a pixel, the gray level.
    Mono8,
    /// `mono16` (also `16UC1`): two bytes a pixel in the message's byte order, scaled to
    /// 8 bits as `round(v · 255 / 65535)`.
    Mono16,
    /// `rgb8`: R, G, B bytes.
    Rgb8,
    /// `bgr8`: B, G, R bytes.
    Bgr8,
    /// `rgba8`: R, G, B, A bytes (alpha ignored).
    Rgba8,
    /// `bgra8`: B, G, R, A bytes (alpha ignored).
    Bgra8,
    /// `yuv422` (ROS's name) or `uyvy` (Foxglove's): 4:2:2 with the bytes of two pixels in
    /// the order U, Y0, V, Y1; the gray level is the Y byte.
    Uyvy,
    /// `yuv422_yuy2` (ROS) or `yuyv` (Foxglove): the order Y0, U, Y1, V.
    Yuyv,
}

/// The encodings [`RawEncoding::parse`] knows, for error messages.
pub const SUPPORTED_ENCODINGS: &str =
    "mono8 (8UC1), mono16 (16UC1), rgb8, bgr8, rgba8, bgra8, yuv422 / uyvy, yuv422_yuy2 / yuyv";

impl RawEncoding {
    /// The encoding of its name, `None` for any other.
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "mono8" | "8UC1" => RawEncoding::Mono8,
            "mono16" | "16UC1" => RawEncoding::Mono16,
            "rgb8" => RawEncoding::Rgb8,
            "bgr8" => RawEncoding::Bgr8,
            "rgba8" => RawEncoding::Rgba8,
            "bgra8" => RawEncoding::Bgra8,
            "yuv422" | "uyvy" => RawEncoding::Uyvy,
            "yuv422_yuy2" | "yuyv" => RawEncoding::Yuyv,
            _ => return None,
        })
    }

    /// Bytes a pixel (a pair of pixels is 4 bytes in the 4:2:2 forms).
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            RawEncoding::Mono8 => 1,
            RawEncoding::Mono16 | RawEncoding::Uyvy | RawEncoding::Yuyv => 2,
            RawEncoding::Rgb8 | RawEncoding::Bgr8 => 3,
            RawEncoding::Rgba8 | RawEncoding::Bgra8 => 4,
        }
    }
}

/// Largest side of an image message accepted (pixels), as for Y4M.
pub const MAX_SIDE: u32 = 16384;

/// The gray image of raw pixels: `width × height` pixels, rows `step` bytes apart in `data`.
/// Errors say what was wrong (encoding, sizes), for the caller to place.
///
/// ```
/// use vservo_video::image_msg::raw_to_gray;
/// // A 2x1 bgr8 image: pure blue, pure red.
/// let gray = raw_to_gray(2, 1, 6, "bgr8", false, &[255, 0, 0, 0, 0, 255]).unwrap();
/// assert_eq!(gray.as_slice(), &[29, 76]);
/// assert!(raw_to_gray(2, 1, 2, "bayer_rggb8", false, &[0, 0]).unwrap_err().contains("bayer_rggb8"));
/// ```
pub fn raw_to_gray(
    width: u32,
    height: u32,
    step: u32,
    encoding: &str,
    big_endian: bool,
    data: &[u8],
) -> Result<GrayImage, String> {
    let kind = RawEncoding::parse(encoding).ok_or_else(|| {
        format!("image encoding {encoding:?} is not supported (supported: {SUPPORTED_ENCODINGS})")
    })?;
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(format!("image size {width}x{height}: each side must be 1 to {MAX_SIDE} pixels"));
    }
    if matches!(kind, RawEncoding::Uyvy | RawEncoding::Yuyv) && !width.is_multiple_of(2) {
        return Err(format!("{encoding} image of odd width {width} (4:2:2 pairs pixels)"));
    }
    let (w, h, step) = (width as usize, height as usize, step as usize);
    let row_bytes = w * kind.bytes_per_pixel();
    if step < row_bytes {
        return Err(format!("step {step} is less than the {row_bytes} bytes of a {w}-pixel {encoding} row"));
    }
    let needed = step * (h - 1) + row_bytes;
    if data.len() < needed {
        return Err(format!(
            "data has {} bytes, a {w}x{h} {encoding} image with step {step} needs {needed}",
            data.len()
        ));
    }
    let rows = (0..h).map(|v| &data[v * step..v * step + row_bytes]);
    let mut out = Vec::with_capacity(w * h);
    match kind {
        RawEncoding::Mono8 if step == w => out.extend_from_slice(&data[..w * h]),
        RawEncoding::Mono8 => rows.for_each(|r| out.extend_from_slice(r)),
        RawEncoding::Mono16 => {
            for r in rows {
                out.extend(r.chunks_exact(2).map(|p| {
                    let v = if big_endian {
                        u16::from_be_bytes([p[0], p[1]])
                    } else {
                        u16::from_le_bytes([p[0], p[1]])
                    };
                    ((u32::from(v) * 255 + 32767) / 65535) as u8
                }));
            }
        }
        RawEncoding::Rgb8 => {
            rows.for_each(|r| out.extend(r.chunks_exact(3).map(|p| rgb_luma(p[0], p[1], p[2]))))
        }
        RawEncoding::Bgr8 => {
            rows.for_each(|r| out.extend(r.chunks_exact(3).map(|p| rgb_luma(p[2], p[1], p[0]))))
        }
        RawEncoding::Rgba8 => {
            rows.for_each(|r| out.extend(r.chunks_exact(4).map(|p| rgb_luma(p[0], p[1], p[2]))))
        }
        RawEncoding::Bgra8 => {
            rows.for_each(|r| out.extend(r.chunks_exact(4).map(|p| rgb_luma(p[2], p[1], p[0]))))
        }
        RawEncoding::Uyvy => rows.for_each(|r| out.extend(r.iter().skip(1).step_by(2))),
        RawEncoding::Yuyv => rows.for_each(|r| out.extend(r.iter().step_by(2))),
    }
    GrayImage::from_vec(w, h, out).map_err(|e| e.to_string())
}

/// The gray image of a compressed image: `format` as ROS (`jpeg`, `png`, or
/// image_transport's `rgb8; jpeg compressed bgr8`) or Foxglove (`jpeg`, `png`) name it;
/// the bytes are decoded by the `image` crate, whatever the format says, and a colour image
/// is turned to gray by the BT.601 luma.
pub fn compressed_to_gray(format: &str, data: &[u8]) -> Result<GrayImage, String> {
    let lower = format.to_ascii_lowercase();
    let kind = if lower.contains("png") {
        image::ImageFormat::Png
    } else if lower.contains("jpeg") || lower.contains("jpg") {
        image::ImageFormat::Jpeg
    } else {
        return Err(format!("compressed image format {format:?} is not supported (jpeg, png)"));
    };
    let mut reader = image::ImageReader::with_format(std::io::Cursor::new(data), kind);
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_SIDE);
    limits.max_image_height = Some(MAX_SIDE);
    limits.max_alloc = Some(1 << 30);
    reader.limits(limits);
    let decoded = reader.decode().map_err(|e| format!("{format} data: {e}"))?;
    let (w, h) = (decoded.width() as usize, decoded.height() as usize);
    let gray = match decoded {
        image::DynamicImage::ImageLuma8(g) => g.into_raw(),
        other => other.to_rgb8().pixels().map(|p| rgb_luma(p[0], p[1], p[2])).collect(),
    };
    GrayImage::from_vec(w, h, gray).map_err(|e| e.to_string())
}

/// A Foxglove image message, raw or compressed, with its time stamp when set.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct FoxgloveImage {
    /// `timestamp` in nanoseconds, `None` when absent or zero.
    pub stamp_ns: Option<i64>,
    /// Raw: width.
    pub width: u32,
    /// Raw: height.
    pub height: u32,
    /// Raw: the pixel encoding.
    pub encoding: String,
    /// Raw: bytes a row.
    pub step: u32,
    /// Compressed: `jpeg`, `png`, ...
    pub format: String,
    /// The pixels or the compressed bytes.
    pub data: Vec<u8>,
}

impl FoxgloveImage {
    /// The gray image, raw (when `encoding` is set) or compressed. Raw Foxglove images are
    /// little-endian (its schema says so for 16-bit samples).
    pub fn to_gray(&self, compressed: bool) -> Result<GrayImage, String> {
        if compressed {
            compressed_to_gray(&self.format, &self.data)
        } else {
            raw_to_gray(self.width, self.height, self.step, &self.encoding, false, &self.data)
        }
    }
}

fn stamp(seconds: i64, nanos: i64) -> Option<i64> {
    if (seconds == 0 && nanos == 0) || !(0..1_000_000_000).contains(&nanos) {
        return None;
    }
    seconds.checked_mul(1_000_000_000)?.checked_add(nanos)
}

/// A protobuf wire-format error: what, at which byte offset of the message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WireError {
    /// Byte offset in the message.
    pub offset: usize,
    /// What was wrong.
    pub what: String,
}

/// Reads the fields of a protobuf message: `(field number, value)` where the value is a
/// varint (wire type 0), fixed64 (1), bytes (2) or fixed32 (5); groups (3, 4) are refused.
struct Wire<'a> {
    bytes: &'a [u8],
    at: usize,
}

enum WireValue<'a> {
    Varint(u64),
    Fixed(u64),
    Bytes(&'a [u8]),
}

impl<'a> Wire<'a> {
    fn err(&self, what: impl Into<String>) -> WireError {
        WireError { offset: self.at, what: what.into() }
    }

    fn varint(&mut self) -> Result<u64, WireError> {
        let mut value = 0u64;
        for i in 0..10 {
            let byte =
                *self.bytes.get(self.at).ok_or_else(|| self.err("the message ends inside a varint"))?;
            self.at += 1;
            value |= u64::from(byte & 0x7f) << (7 * i);
            if byte & 0x80 == 0 {
                return Ok(value);
            }
        }
        Err(self.err("varint longer than 10 bytes"))
    }

    fn take(&mut self, n: u64) -> Result<&'a [u8], WireError> {
        let left = (self.bytes.len() - self.at) as u64;
        if n > left {
            return Err(self.err(format!("field needs {n} bytes, {left} are left")));
        }
        let slice = &self.bytes[self.at..self.at + n as usize];
        self.at += n as usize;
        Ok(slice)
    }

    fn next(&mut self) -> Option<Result<(u64, WireValue<'a>, usize), WireError>> {
        if self.at >= self.bytes.len() {
            return None;
        }
        let start = self.at;
        Some((|| {
            let key = self.varint()?;
            let (field, wire) = (key >> 3, key & 7);
            let value = match wire {
                0 => WireValue::Varint(self.varint()?),
                1 => WireValue::Fixed(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes"))),
                2 => {
                    let n = self.varint()?;
                    WireValue::Bytes(self.take(n)?)
                }
                5 => WireValue::Fixed(u64::from(u32::from_le_bytes(
                    self.take(4)?.try_into().expect("4 bytes"),
                ))),
                other => {
                    return Err(WireError {
                        offset: start,
                        what: format!("wire type {other} (field {field}) is not supported"),
                    })
                }
            };
            Ok((field, value, start))
        })())
    }
}

fn wire_u32(value: &WireValue, field: u64, at: usize) -> Result<u32, WireError> {
    match value {
        WireValue::Fixed(v) | WireValue::Varint(v) => u32::try_from(*v)
            .map_err(|_| WireError { offset: at, what: format!("field {field}: {v} exceeds 32 bits") }),
        WireValue::Bytes(_) => {
            Err(WireError { offset: at, what: format!("field {field}: bytes where a number belongs") })
        }
    }
}

fn wire_bytes<'a>(value: &WireValue<'a>, field: u64, at: usize) -> Result<&'a [u8], WireError> {
    match value {
        WireValue::Bytes(b) => Ok(b),
        _ => Err(WireError { offset: at, what: format!("field {field}: a number where bytes belong") }),
    }
}

fn wire_string(value: &WireValue, field: u64, at: usize) -> Result<String, WireError> {
    let bytes = wire_bytes(value, field, at)?;
    String::from_utf8(bytes.to_vec())
        .map_err(|_| WireError { offset: at, what: format!("field {field}: not UTF-8") })
}

/// `google.protobuf.Timestamp`: `int64 seconds = 1`, `int32 nanos = 2`.
fn wire_timestamp(bytes: &[u8], base: usize) -> Result<Option<i64>, WireError> {
    let mut wire = Wire { bytes, at: 0 };
    let (mut seconds, mut nanos) = (0i64, 0i64);
    while let Some(field) = wire.next() {
        let (field, value, _) = field.map_err(|e| WireError { offset: base + e.offset, ..e })?;
        match (field, value) {
            (1, WireValue::Varint(v)) => seconds = v as i64,
            (2, WireValue::Varint(v)) => nanos = i64::from(v as i32),
            _ => {}
        }
    }
    Ok(stamp(seconds, nanos))
}

/// Decodes a protobuf `foxglove.RawImage` (`timestamp = 1`, `fixed32 width = 2`,
/// `fixed32 height = 3`, `string encoding = 4`, `fixed32 step = 5`, `bytes data = 6`,
/// `string frame_id = 7`) or `foxglove.CompressedImage` (`timestamp = 1`, `bytes data = 2`,
/// `string format = 3`, `string frame_id = 4`). Unknown fields are skipped, as protobuf
/// readers do.
pub fn decode_foxglove_protobuf(bytes: &[u8], compressed: bool) -> Result<FoxgloveImage, WireError> {
    let mut out = FoxgloveImage::default();
    let mut wire = Wire { bytes, at: 0 };
    while let Some(field) = wire.next() {
        let (field, value, at) = field?;
        match (compressed, field) {
            (_, 1) => {
                let timestamp = wire_bytes(&value, 1, at)?;
                out.stamp_ns = wire_timestamp(timestamp, wire.at - timestamp.len())?;
            }
            (false, 2) => out.width = wire_u32(&value, 2, at)?,
            (false, 3) => out.height = wire_u32(&value, 3, at)?,
            (false, 4) => out.encoding = wire_string(&value, 4, at)?,
            (false, 5) => out.step = wire_u32(&value, 5, at)?,
            (false, 6) | (true, 2) => out.data = wire_bytes(&value, field, at)?.to_vec(),
            (true, 3) => out.format = wire_string(&value, 3, at)?,
            _ => {}
        }
    }
    Ok(out)
}

/// Decodes a JSON `foxglove.RawImage` or `foxglove.CompressedImage` (Foxglove's JSON
/// encoding: `timestamp {sec, nsec}`, `data` in base64).
pub fn decode_foxglove_json(bytes: &[u8]) -> Result<FoxgloveImage, String> {
    use base64::Engine as _;
    let value: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| format!("JSON: {e}"))?;
    let number = |key: &str| -> Result<u32, String> {
        match value.get(key) {
            None => Ok(0),
            Some(v) => v
                .as_u64()
                .and_then(|n| u32::try_from(n).ok())
                .ok_or_else(|| format!("JSON field {key}: {v} is not a 32-bit count")),
        }
    };
    let text = |key: &str| value.get(key).and_then(|v| v.as_str()).unwrap_or_default().to_string();
    let stamp_ns = value.get("timestamp").and_then(|t| {
        let (s, n) = (t.get("sec")?.as_i64()?, t.get("nsec")?.as_i64()?);
        stamp(s, n)
    });
    let data = match value.get("data") {
        Some(serde_json::Value::String(s)) => base64::engine::general_purpose::STANDARD
            .decode(s)
            .map_err(|e| format!("JSON field data: base64: {e}"))?,
        Some(other) => {
            return Err(format!(
                "JSON field data: {} is not a base64 string",
                other.to_string().chars().take(32).collect::<String>()
            ))
        }
        None => Vec::new(),
    };
    Ok(FoxgloveImage {
        stamp_ns,
        width: number("width")?,
        height: number("height")?,
        encoding: text("encoding"),
        step: number("step")?,
        format: text("format"),
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn every_encoding_gives_the_expected_gray() {
        // Two pixels: (R, G, B) = (10, 100, 200) and gray 50.
        let (a, b) = (rgb_luma(10, 100, 200), 50u8);
        let cases: [(&str, Vec<u8>); 6] = [
            ("rgb8", vec![10, 100, 200, 50, 50, 50]),
            ("bgr8", vec![200, 100, 10, 50, 50, 50]),
            ("rgba8", vec![10, 100, 200, 9, 50, 50, 50, 9]),
            ("bgra8", vec![200, 100, 10, 9, 50, 50, 50, 9]),
            ("mono8", vec![a, b]),
            ("8UC1", vec![a, b]),
        ];
        for (encoding, data) in cases {
            let step = data.len() as u32;
            assert_eq!(
                raw_to_gray(2, 1, step, encoding, false, &data).unwrap().as_slice(),
                &[a, b],
                "{encoding}"
            );
        }
        // 4:2:2: U Y0 V Y1 against Y0 U Y1 V.
        assert_eq!(raw_to_gray(2, 1, 4, "yuv422", false, &[1, 2, 3, 4]).unwrap().as_slice(), &[2, 4]);
        assert_eq!(raw_to_gray(2, 1, 4, "uyvy", false, &[1, 2, 3, 4]).unwrap().as_slice(), &[2, 4]);
        assert_eq!(raw_to_gray(2, 1, 4, "yuv422_yuy2", false, &[1, 2, 3, 4]).unwrap().as_slice(), &[1, 3]);
        assert_eq!(raw_to_gray(2, 1, 4, "yuyv", false, &[1, 2, 3, 4]).unwrap().as_slice(), &[1, 3]);
        // mono16 in both byte orders: 0xffff -> 255, 0x8000 -> 128, 0x0080 -> 0.
        let le = [0xff, 0xff, 0x00, 0x80, 0x80, 0x00];
        assert_eq!(raw_to_gray(3, 1, 6, "mono16", false, &le).unwrap().as_slice(), &[255, 128, 0]);
        let be = [0xff, 0xff, 0x80, 0x00, 0x00, 0x80];
        assert_eq!(raw_to_gray(3, 1, 6, "mono16", true, &be).unwrap().as_slice(), &[255, 128, 0]);
        // Padded rows: step 4 for 2 mono8 pixels.
        let padded = raw_to_gray(2, 2, 4, "mono8", false, &[1, 2, 0, 0, 3, 4]).unwrap();
        assert_eq!(padded.as_slice(), &[1, 2, 3, 4]);
    }

    #[test]
    fn wrong_sizes_and_encodings_say_why() {
        let e = raw_to_gray(2, 2, 2, "32FC1", false, &[0; 16]).unwrap_err();
        assert!(e.contains("32FC1") && e.contains("mono8"), "{e}");
        assert!(raw_to_gray(2, 2, 2, "mono8", false, &[0; 3]).unwrap_err().contains("needs 4"));
        assert!(raw_to_gray(2, 2, 1, "mono8", false, &[0; 4]).unwrap_err().contains("step 1"));
        assert!(raw_to_gray(3, 1, 6, "yuyv", false, &[0; 6]).unwrap_err().contains("odd width"));
        assert!(raw_to_gray(0, 1, 0, "mono8", false, &[]).is_err());
        assert!(compressed_to_gray("tiff", &[]).unwrap_err().contains("tiff"));
        assert!(compressed_to_gray("jpeg", &[0xff, 0xd8, 0]).is_err());
    }

    #[test]
    fn compressed_png_decodes_to_its_gray() {
        let gray = image::GrayImage::from_fn(5, 3, |x, y| image::Luma([(x * 40 + y) as u8]));
        let mut png = Vec::new();
        gray.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
        let out = compressed_to_gray("png", &png).unwrap();
        assert_eq!(out.as_slice(), gray.as_raw().as_slice());
        let rgb = image::RgbImage::from_fn(2, 1, |x, _| image::Rgb([10 * x as u8, 100, 200]));
        let mut png = Vec::new();
        rgb.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
        let out = compressed_to_gray("rgb8; png compressed rgb8", &png).unwrap();
        assert_eq!(out.as_slice(), &[rgb_luma(0, 100, 200), rgb_luma(10, 100, 200)]);
    }

    /// A protobuf writer for the tests, from the wire format's definition.
    fn varint(mut v: u64, out: &mut Vec<u8>) {
        loop {
            let byte = (v & 0x7f) as u8;
            v >>= 7;
            if v == 0 {
                out.push(byte);
                return;
            }
            out.push(byte | 0x80);
        }
    }

    fn raw_image_protobuf(sec: u64, nanos: u64, w: u32, h: u32, encoding: &str, data: &[u8]) -> Vec<u8> {
        let mut ts = Vec::new();
        ts.push(0x08);
        varint(sec, &mut ts);
        ts.push(0x10);
        varint(nanos, &mut ts);
        let mut out = vec![0x0a];
        varint(ts.len() as u64, &mut out);
        out.extend(&ts);
        out.push(0x15); // field 2, fixed32
        out.extend(w.to_le_bytes());
        out.push(0x1d); // field 3, fixed32
        out.extend(h.to_le_bytes());
        out.push(0x22); // field 4, bytes
        varint(encoding.len() as u64, &mut out);
        out.extend(encoding.as_bytes());
        out.push(0x2d); // field 5, fixed32
        out.extend(w.to_le_bytes());
        out.push(0x32); // field 6, bytes
        varint(data.len() as u64, &mut out);
        out.extend(data);
        out.push(0x3a); // field 7, frame_id
        out.extend([3, b'c', b'a', b'm']);
        out.push(0x40); // field 8, unknown varint: skipped
        out.push(1);
        out
    }

    #[test]
    fn foxglove_raw_image_protobuf_known_answer() {
        let bytes = raw_image_protobuf(5, 250, 2, 1, "mono8", &[7, 8]);
        let msg = decode_foxglove_protobuf(&bytes, false).unwrap();
        assert_eq!(msg.stamp_ns, Some(5_000_000_250));
        assert_eq!((msg.width, msg.height, msg.step, msg.encoding.as_str()), (2, 1, 2, "mono8"));
        assert_eq!(msg.to_gray(false).unwrap().as_slice(), &[7, 8]);
        // A truncated message: an error at an offset inside it.
        let e = decode_foxglove_protobuf(&bytes[..bytes.len() - 6], false).unwrap_err();
        assert!(e.offset < bytes.len(), "{e:?}");
    }

    #[test]
    fn foxglove_json_known_answer() {
        let json = br#"{"timestamp":{"sec":2,"nsec":5},"frame_id":"c","width":2,"height":1,"encoding":"mono8","step":2,"data":"BwE="}"#;
        let msg = decode_foxglove_json(json).unwrap();
        assert_eq!((msg.stamp_ns, msg.width, msg.data.clone()), (Some(2_000_000_005), 2, vec![7, 1]));
        assert!(decode_foxglove_json(b"{\"data\": 3}").unwrap_err().contains("data"));
    }

    proptest! {
        #[test]
        fn arbitrary_protobuf_and_json_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200), compressed: bool) {
            if let Ok(msg) = decode_foxglove_protobuf(&bytes, compressed) {
                let _ = msg.to_gray(compressed);
            } else if let Err(e) = decode_foxglove_protobuf(&bytes, compressed) {
                prop_assert!(e.offset <= bytes.len());
            }
            let _ = decode_foxglove_json(&bytes);
        }

        #[test]
        fn arbitrary_raw_images_never_panic(w in 0u32..20, h in 0u32..20, step in 0u32..100, enc in 0usize..9,
                                            big: bool, data in proptest::collection::vec(any::<u8>(), 0..400)) {
            let names = ["mono8", "mono16", "rgb8", "bgr8", "rgba8", "bgra8", "yuv422", "yuyv", "bayer"];
            if let Ok(g) = raw_to_gray(w, h, step, names[enc], big, &data) {
                prop_assert_eq!(g.dimensions(), (w as usize, h as usize));
            }
            let _ = compressed_to_gray("jpeg", &data);
            let _ = compressed_to_gray("png", &data);
        }
    }
}
