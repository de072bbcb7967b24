//! The CDR encoding of the few ROS 2 messages vservo reads from recordings, decoded by hand:
//! `sensor_msgs/msg/Image`, `sensor_msgs/msg/CompressedImage` and
//! `sensor_msgs/msg/CameraInfo`.
//!
//! A serialized message (as rosbag2 stores it) is a 4-byte encapsulation header — a 2-byte
//! representation identifier, big-endian (`0x0000` CDR big-endian, `0x0001` CDR
//! little-endian, the XCDR1 plain forms ROS 2 writes; `0x0006` / `0x0007` the XCDR2 plain
//! forms), then 2 bytes of options — then the message's fields in declaration order:
//!
//! - a primitive of `n` bytes is aligned to a multiple of `n` (XCDR1) counted from the
//!   first byte after the encapsulation header, `n` at most 4 in XCDR2;
//! - a `string` is a `uint32` length including the terminating NUL, the bytes, the NUL;
//! - a sequence `T[]` is a `uint32` count then the elements (each aligned); a fixed array
//!   `T[N]` the `N` elements without a count;
//! - a nested message is its fields inline (no header of its own for the final types here).
//!
//! Every read is checked against the end of the buffer; an error carries the byte offset
//! (from the start of the serialized message, header included) and the field being read.

use thiserror::Error;

/// What was wrong in a CDR message, and where.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{what} (field {field}, at byte offset {offset})")]
pub struct CdrError {
    /// Byte offset from the start of the serialized message (the encapsulation header
    /// included).
    pub offset: usize,
    /// The field being read (`header.frame_id`, `data`, ...).
    pub field: &'static str,
    /// What was wrong.
    pub what: String,
}

/// A cursor over one CDR-serialized message.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    bytes: &'a [u8],
    position: usize,
    little_endian: bool,
    /// The largest alignment: 8 in XCDR1, 4 in XCDR2.
    max_align: usize,
}

/// Bytes of the encapsulation header; alignment counts from its end.
pub const ENCAPSULATION_BYTES: usize = 4;

impl<'a> CdrReader<'a> {
    /// Reads the encapsulation header. Refuses parameter-list and delimited
    /// representations (mutable or appendable types), which none of the messages read
    /// here use.
    pub fn new(bytes: &'a [u8]) -> Result<Self, CdrError> {
        let header = bytes.get(..ENCAPSULATION_BYTES).ok_or_else(|| CdrError {
            offset: 0,
            field: "encapsulation header",
            what: format!("the message has {} bytes, fewer than the 4 of the header", bytes.len()),
        })?;
        let (little_endian, max_align) = match (header[0], header[1]) {
            (0, 0) => (false, 8),
            (0, 1) => (true, 8),
            (0, 6) => (false, 4),
            (0, 7) => (true, 4),
            (a, b) => {
                return Err(CdrError {
                    offset: 0,
                    field: "encapsulation header",
                    what: format!(
                        "representation 0x{a:02x}{b:02x} is not plain CDR (0x0000, 0x0001) nor plain \
                         XCDR2 (0x0006, 0x0007)"
                    ),
                })
            }
        };
        Ok(Self { bytes, position: ENCAPSULATION_BYTES, little_endian, max_align })
    }

    /// Byte offset of the next read, from the start of the message.
    pub fn offset(&self) -> usize {
        self.position
    }

    /// Whether the message is little-endian.
    pub fn little_endian(&self) -> bool {
        self.little_endian
    }

    fn error(&self, field: &'static str, what: String) -> CdrError {
        CdrError { offset: self.position, field, what }
    }

    fn align(&mut self, size: usize, field: &'static str) -> Result<(), CdrError> {
        let align = size.min(self.max_align);
        let body = self.position - ENCAPSULATION_BYTES;
        let padded = body.div_ceil(align) * align + ENCAPSULATION_BYTES;
        if padded > self.bytes.len() {
            return Err(self.error(field, "the message ends in the padding before it".into()));
        }
        self.position = padded;
        Ok(())
    }

    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], CdrError> {
        let end = self.position.checked_add(n).filter(|&e| e <= self.bytes.len()).ok_or_else(|| {
            self.error(
                field,
                format!("needs {n} bytes, the message has {} left", self.bytes.len() - self.position),
            )
        })?;
        let slice = &self.bytes[self.position..end];
        self.position = end;
        Ok(slice)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], CdrError> {
        self.align(N, field)?;
        let bytes = self.take(N, field)?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        if self.little_endian == cfg!(target_endian = "big") {
            out.reverse();
        }
        Ok(out)
    }

    /// An `uint8` (or `bool`, `char`).
    pub fn u8(&mut self, field: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(1, field)?[0])
    }

    /// An aligned `uint32`.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        Ok(u32::from_ne_bytes(self.array::<4>(field)?))
    }

    /// An aligned `int32`.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, CdrError> {
        Ok(i32::from_ne_bytes(self.array::<4>(field)?))
    }

    /// An aligned `float64`.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        Ok(f64::from_ne_bytes(self.array::<8>(field)?))
    }

    /// A `string`: its length (NUL included), its bytes, the NUL. Refuses a length of 0
    /// (there must be the NUL), a missing NUL and bytes that are not UTF-8.
    pub fn string(&mut self, field: &'static str) -> Result<&'a str, CdrError> {
        let length_at = {
            self.align(4, field)?;
            self.position
        };
        let length = self.u32(field)? as usize;
        if length == 0 {
            return Err(CdrError {
                offset: length_at,
                field,
                what: "string length 0 (no terminating NUL)".into(),
            });
        }
        let start = self.position;
        let bytes = self.take(length, field)?;
        let (text, nul) = bytes.split_at(length - 1);
        if nul != [0] {
            return Err(CdrError {
                offset: start + length - 1,
                field,
                what: "string not ended by NUL".into(),
            });
        }
        std::str::from_utf8(text).map_err(|e| CdrError {
            offset: start + e.valid_up_to(),
            field,
            what: "string is not UTF-8".into(),
        })
    }

    /// A `uint8[]` sequence: its count, then the bytes (borrowed).
    pub fn bytes(&mut self, field: &'static str) -> Result<&'a [u8], CdrError> {
        let count = self.u32(field)? as usize;
        self.take(count, field)
    }

    /// A `float64[]` sequence of at most `limit` elements.
    pub fn f64_sequence(&mut self, field: &'static str, limit: usize) -> Result<Vec<f64>, CdrError> {
        let count = self.u32(field)? as usize;
        if count > limit {
            return Err(self.error(field, format!("{count} elements, more than the {limit} expected")));
        }
        (0..count).map(|_| self.f64(field)).collect()
    }

    /// A `float64[N]` fixed array.
    pub fn f64_array<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }
}

/// `std_msgs/msg/Header`: `builtin_interfaces/Time stamp` (`int32 sec`, `uint32 nanosec`),
/// `string frame_id`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header<'a> {
    /// Seconds of the stamp.
    pub sec: i32,
    /// Nanoseconds of the stamp, in `[0, 10⁹)` for a valid stamp.
    pub nanosec: u32,
    /// The frame of the data.
    pub frame_id: &'a str,
}

impl Header<'_> {
    /// The stamp in nanoseconds, `None` when it is zero (unset) or its nanoseconds are not
    /// below 10⁹.
    pub fn stamp_ns(&self) -> Option<i64> {
        if (self.sec == 0 && self.nanosec == 0) || self.nanosec >= 1_000_000_000 {
            return None;
        }
        Some(i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec))
    }
}

fn header<'a>(r: &mut CdrReader<'a>) -> Result<Header<'a>, CdrError> {
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    Ok(Header { sec, nanosec, frame_id })
}

/// `sensor_msgs/msg/Image`: `Header header`, `uint32 height`, `uint32 width`,
/// `string encoding`, `uint8 is_bigendian`, `uint32 step`, `uint8[] data`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image<'a> {
    /// The header.
    pub header: Header<'a>,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// The pixel encoding (`mono8`, `rgb8`, ...).
    pub encoding: &'a str,
    /// Whether multi-byte samples are big-endian.
    pub is_bigendian: bool,
    /// Bytes a row.
    pub step: u32,
    /// The pixels, borrowed from the message.
    pub data: &'a [u8],
}

impl<'a> Image<'a> {
    /// Decodes a serialized `sensor_msgs/msg/Image`.
    ///
    /// ```
    /// // A 2x1 mono8 image, little-endian, stamp 3 s 4 ns, frame "c".
    /// let bytes = [
    ///     0, 1, 0, 0, /* header */ 3, 0, 0, 0, 4, 0, 0, 0, 2, 0, 0, 0, b'c', 0, 0, 0,
    ///     1, 0, 0, 0, /* height */ 2, 0, 0, 0, /* width */
    ///     6, 0, 0, 0, b'm', b'o', b'n', b'o', b'8', 0, /* is_bigendian */ 0, 0,
    ///     2, 0, 0, 0, /* step */ 2, 0, 0, 0, 10, 20, /* data */
    /// ];
    /// let image = vservo_video::cdr::Image::decode(&bytes)?;
    /// assert_eq!((image.width, image.height, image.encoding), (2, 1, "mono8"));
    /// assert_eq!(image.header.stamp_ns(), Some(3_000_000_004));
    /// assert_eq!(image.data, &[10, 20]);
    /// # Ok::<(), vservo_video::cdr::CdrError>(())
    /// ```
    pub fn decode(bytes: &'a [u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let f = image_fields(&mut r)?;
        let data = r.take(f.data_len, "data")?;
        Ok(Self {
            header: f.header,
            height: f.height,
            width: f.width,
            encoding: f.encoding,
            is_bigendian: f.is_bigendian,
            step: f.step,
            data,
        })
    }
}

/// The fields of a `sensor_msgs/msg/Image` before its pixels, and where the pixels are: what
/// a reader needs to read the pixels straight from a file into the frame, without holding
/// the whole message first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageFields<'a> {
    /// The header.
    pub header: Header<'a>,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// The pixel encoding.
    pub encoding: &'a str,
    /// Whether multi-byte samples are big-endian.
    pub is_bigendian: bool,
    /// Bytes a row.
    pub step: u32,
    /// Byte offset of the first pixel, from the start of the message.
    pub data_offset: usize,
    /// The pixel count the message declares (`data`'s length).
    pub data_len: usize,
}

impl<'a> ImageFields<'a> {
    /// Decodes the start of a serialized `sensor_msgs/msg/Image`, up to and including the
    /// length of `data`; `prefix` may end anywhere after that (the pixels are not read).
    ///
    /// ```
    /// let bytes = [
    ///     0, 1, 0, 0, /* header */ 3, 0, 0, 0, 4, 0, 0, 0, 2, 0, 0, 0, b'c', 0, 0, 0,
    ///     1, 0, 0, 0, /* height */ 2, 0, 0, 0, /* width */
    ///     6, 0, 0, 0, b'm', b'o', b'n', b'o', b'8', 0, /* is_bigendian */ 0, 0,
    ///     2, 0, 0, 0, /* step */ 2, 0, 0, 0, /* data: cut before the pixels */
    /// ];
    /// let f = vservo_video::cdr::ImageFields::decode(&bytes)?;
    /// assert_eq!((f.width, f.encoding, f.data_offset, f.data_len), (2, "mono8", 48, 2));
    /// # Ok::<(), vservo_video::cdr::CdrError>(())
    /// ```
    pub fn decode(prefix: &'a [u8]) -> Result<Self, CdrError> {
        image_fields(&mut CdrReader::new(prefix)?)
    }
}

fn image_fields<'a>(r: &mut CdrReader<'a>) -> Result<ImageFields<'a>, CdrError> {
    let header = header(r)?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    let encoding = r.string("encoding")?;
    let is_bigendian = r.u8("is_bigendian")? != 0;
    let step = r.u32("step")?;
    let data_len = r.u32("data")? as usize;
    Ok(ImageFields { header, height, width, encoding, is_bigendian, step, data_offset: r.offset(), data_len })
}

/// `sensor_msgs/msg/CompressedImage`: `Header header`, `string format`, `uint8[] data`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CompressedImage<'a> {
    /// The header.
    pub header: Header<'a>,
    /// `jpeg`, `png`, or image_transport's longer forms (`rgb8; jpeg compressed bgr8`).
    pub format: &'a str,
    /// The compressed bytes.
    pub data: &'a [u8],
}

impl<'a> CompressedImage<'a> {
    /// Decodes a serialized `sensor_msgs/msg/CompressedImage`.
    pub fn decode(bytes: &'a [u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let header = header(&mut r)?;
        let format = r.string("format")?;
        let data = r.bytes("data")?;
        Ok(Self { header, format, data })
    }
}

/// `sensor_msgs/msg/CameraInfo`: `Header header`, `uint32 height`, `uint32 width`,
/// `string distortion_model`, `float64[] d`, `float64[9] k`, `float64[9] r`,
/// `float64[12] p`, `uint32 binning_x`, `uint32 binning_y`, `RegionOfInterest roi`
/// (`uint32 x_offset, y_offset, height, width`, `bool do_rectify`).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    /// Stamp in nanoseconds, `None` when unset.
    pub stamp_ns: Option<i64>,
    /// Rows of the calibrated image.
    pub height: u32,
    /// Columns of the calibrated image.
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial`, `equidistant`, ...
    pub distortion_model: String,
    /// The distortion coefficients, in the model's order.
    pub d: Vec<f64>,
    /// The camera matrix `K`, row-major.
    pub k: [f64; 9],
    /// The rectification rotation, row-major.
    pub r: [f64; 9],
    /// The projection matrix `P`, 3×4 row-major.
    pub p: [f64; 12],
    /// Binning along x (0 or 1: none).
    pub binning_x: u32,
    /// Binning along y.
    pub binning_y: u32,
}

/// The most distortion coefficients accepted (rational_polynomial has 8, some drivers 14).
pub const MAX_DISTORTION_COEFFICIENTS: usize = 64;

impl CameraInfo {
    /// Decodes a serialized `sensor_msgs/msg/CameraInfo` (the region of interest is read
    /// and checked but not kept).
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let stamp_ns = header(&mut r)?.stamp_ns();
        let height = r.u32("height")?;
        let width = r.u32("width")?;
        let distortion_model = r.string("distortion_model")?.to_string();
        let d = r.f64_sequence("d", MAX_DISTORTION_COEFFICIENTS)?;
        let k = r.f64_array::<9>("k")?;
        let rr = r.f64_array::<9>("r")?;
        let p = r.f64_array::<12>("p")?;
        let binning_x = r.u32("binning_x")?;
        let binning_y = r.u32("binning_y")?;
        for field in ["roi.x_offset", "roi.y_offset", "roi.height", "roi.width"] {
            r.u32(field)?;
        }
        r.u8("roi.do_rectify")?;
        Ok(Self { stamp_ns, height, width, distortion_model, d, k, r: rr, p, binning_x, binning_y })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A CDR writer for the tests: the same alignment rules, written independently of the
    /// reader (offsets counted by hand in the known-answer tests below).
    pub(crate) struct Writer {
        pub bytes: Vec<u8>,
        little: bool,
    }

    impl Writer {
        pub fn new(little: bool) -> Self {
            Self { bytes: vec![0, u8::from(little), 0, 0], little }
        }
        fn pad(&mut self, n: usize) {
            while !(self.bytes.len() - 4).is_multiple_of(n) {
                self.bytes.push(0);
            }
        }
        pub fn u8(&mut self, v: u8) -> &mut Self {
            self.bytes.push(v);
            self
        }
        pub fn u32(&mut self, v: u32) -> &mut Self {
            self.pad(4);
            self.bytes.extend(if self.little { v.to_le_bytes() } else { v.to_be_bytes() });
            self
        }
        pub fn f64(&mut self, v: f64) -> &mut Self {
            self.pad(8);
            self.bytes.extend(if self.little { v.to_le_bytes() } else { v.to_be_bytes() });
            self
        }
        pub fn string(&mut self, s: &str) -> &mut Self {
            self.u32(s.len() as u32 + 1);
            self.bytes.extend(s.as_bytes());
            self.bytes.push(0);
            self
        }
        pub fn seq(&mut self, data: &[u8]) -> &mut Self {
            self.u32(data.len() as u32);
            self.bytes.extend(data);
            self
        }
        pub fn header(&mut self, sec: i32, nanosec: u32, frame: &str) -> &mut Self {
            self.u32(sec as u32).u32(nanosec).string(frame)
        }
    }

    /// A serialized `sensor_msgs/msg/Image`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn image_message(
        little: bool,
        stamp: (i32, u32),
        width: u32,
        height: u32,
        encoding: &str,
        bigendian: bool,
        step: u32,
        data: &[u8],
    ) -> Vec<u8> {
        let mut w = Writer::new(little);
        w.header(stamp.0, stamp.1, "camera").u32(height).u32(width).string(encoding);
        w.u8(u8::from(bigendian)).u32(step).seq(data);
        w.bytes
    }

    #[test]
    fn image_known_answer_little_and_big_endian() {
        // Little-endian, frame_id "ab" (length 3 with NUL: 3 bytes, then 1 padding byte
        // before height at offset 4+8+4+3+1 = 20).
        let le: Vec<u8> = [
            &[0u8, 1, 0, 0][..],
            &[0x10, 0, 0, 0, 0x20, 0, 0, 0],          // sec 16, nanosec 32
            &[3, 0, 0, 0, b'a', b'b', 0, 0],          // frame_id + 1 padding
            &[2, 0, 0, 0],                            // height, offset 20
            &[3, 0, 0, 0],                            // width
            &[5, 0, 0, 0, b'r', b'g', b'b', b'8', 0], // encoding "rgb8"
            &[1],                                     // is_bigendian at 37
            &[0, 0],                                  // pad to 40 (body offset 36)
            &[9, 0, 0, 0],                            // step
            &[4, 0, 0, 0, 1, 2, 3, 4],                // data
        ]
        .concat();
        let image = Image::decode(&le).unwrap();
        assert_eq!(image.header, Header { sec: 16, nanosec: 32, frame_id: "ab" });
        assert_eq!((image.height, image.width, image.encoding, image.is_bigendian), (2, 3, "rgb8", true));
        assert_eq!((image.step, image.data), (9, &[1u8, 2, 3, 4][..]));
        // The same message big-endian.
        let written = |little| {
            let mut w = Writer::new(little);
            w.header(16, 32, "ab").u32(2).u32(3).string("rgb8");
            w.u8(1).u32(9).seq(&[1, 2, 3, 4]);
            w.bytes
        };
        let be = written(false);
        let mut expected_be = le.clone();
        expected_be[1] = 0;
        for at in [4, 8, 12, 20, 24, 28, 40, 44] {
            expected_be[at..at + 4].reverse();
        }
        assert_eq!(be, expected_be);
        assert_eq!(Image::decode(&be).unwrap(), image);
        // Our test writer agrees with the hand-counted bytes.
        assert_eq!(written(true), le);
    }

    #[test]
    fn camera_info_aligns_float64_to_8() {
        let mut w = Writer::new(true);
        // frame "c": 4+8+4+2 = 18 bytes, then height at 20, width 24, model len at 28,
        // "plumb_bob\0" 10 bytes to 42, d count at 44, d[0] at 52 (body offset 48).
        w.header(1, 2, "c").u32(480).u32(640).string("plumb_bob").u32(5);
        for v in [0.1, -0.2, 0.001, 0.002, 0.05] {
            w.f64(v);
        }
        let k = [500.0, 0.0, 320.0, 0.0, 510.0, 240.0, 0.0, 0.0, 1.0];
        for v in k {
            w.f64(v);
        }
        for i in 0..9 {
            w.f64(if i % 4 == 0 { 1.0 } else { 0.0 });
        }
        for i in 0..12 {
            w.f64(i as f64);
        }
        w.u32(0).u32(0).u32(0).u32(0).u32(0).u32(0).u8(0);
        let bytes = w.bytes.clone();
        assert_eq!(f64::from_le_bytes(bytes[52..60].try_into().unwrap()), 0.1);
        let info = CameraInfo::decode(&bytes).unwrap();
        assert_eq!((info.width, info.height, info.distortion_model.as_str()), (640, 480, "plumb_bob"));
        assert_eq!(info.d, vec![0.1, -0.2, 0.001, 0.002, 0.05]);
        assert_eq!(info.k, k);
        assert_eq!(info.p[11], 11.0);
        assert_eq!(info.stamp_ns, Some(1_000_000_002));
        // Cut anywhere: an error naming a field and an offset within the message.
        for cut in 0..bytes.len() {
            let e = CameraInfo::decode(&bytes[..cut]).unwrap_err();
            assert!(e.offset <= cut, "{e}");
        }
    }

    #[test]
    fn errors_say_which_field_and_where() {
        let mut bytes = image_message(true, (1, 2), 2, 2, "mono8", false, 2, &[0; 4]);
        // The data count says 5 bytes, 4 follow.
        let n = bytes.len();
        bytes[n - 8] = 5;
        let e = Image::decode(&bytes).unwrap_err();
        assert_eq!((e.field, e.offset), ("data", n - 4));
        let e = Image::decode(&[0, 2, 0, 0, 1, 2]).unwrap_err();
        assert!(e.to_string().contains("representation 0x0002"), "{e}");
        let mut bytes = image_message(true, (1, 2), 2, 2, "mono8", false, 2, &[0; 4]);
        bytes[4 + 8 + 4 + 6] = b'x'; // the NUL of "camera"
        let e = Image::decode(&bytes).unwrap_err();
        assert_eq!((e.field, e.offset), ("header.frame_id", 22));
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
            for b in [&bytes[..], &[&[0u8, 1, 0, 0][..], &bytes].concat()] {
                if let Err(e) = Image::decode(b) { prop_assert!(e.offset <= b.len()); }
                if let Err(e) = CompressedImage::decode(b) { prop_assert!(e.offset <= b.len()); }
                if let Err(e) = CameraInfo::decode(b) { prop_assert!(e.offset <= b.len()); }
            }
        }

        #[test]
        fn images_round_trip(little: bool, sec: i32, nanosec: u32, w in 0u32..8, h in 0u32..8,
                             encoding in "[a-z0-9_]{0,12}", data in proptest::collection::vec(any::<u8>(), 0..64)) {
            let bytes = image_message(little, (sec, nanosec), w, h, &encoding, !little, w, &data);
            let image = Image::decode(&bytes).unwrap();
            prop_assert_eq!((image.width, image.height, image.encoding, image.data), (w, h, &encoding[..], &data[..]));
            prop_assert_eq!((image.header.sec, image.header.nanosec), (sec, nanosec));
            // Every strict prefix is an error, not a panic.
            for cut in 0..bytes.len() {
                prop_assert!(Image::decode(&bytes[..cut]).is_err());
            }
        }
    }
}
