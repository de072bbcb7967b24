//! The records of MCAP files read for frames ([`crate::mcap_source`]): the framing of the
//! MCAP specification (magic; records of an opcode, a little-endian u64 length and a body;
//! chunks of records, compressed or not), read by hand because the frames' pixels are the
//! bulk of a recording and should be copied once, from the file (or the decompressed chunk)
//! into the frame. The records that carry names (schemas, channels) are parsed by the `mcap`
//! crate; chunks are decompressed by the `zstd` and `lz4` crates the `mcap` crate uses.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::PathBuf;

use mcap::records::{op, Record};

use crate::mcap_source::{ChannelInfo, MAX_RECORD_BYTES};

/// A streaming reader of the records of a sequence of MCAP files, written for frames: the
/// records of uncompressed chunks are read from the file as they come, a message's bytes
/// left in the file until its reader asks for them (so that pixels go from the file
/// straight into the frame, [`crate::mcap_source::McapSource`]); a compressed chunk is decompressed whole into
/// one reused buffer and its messages are borrowed from it. Messages of channels not kept
/// are skipped by seeking, unread. The framing (opcode, length, body; a chunk's header) is
/// the MCAP specification's; the records that carry names are parsed by the `mcap` crate.
pub(crate) struct Records {
    pub(crate) label: String,
    files: Vec<PathBuf>,
    next_file: usize,
    file: Option<BufReader<File>>,
    /// The current file's length (bytes).
    file_len: u64,
    /// Offset in the current file of the next byte read.
    offset: u64,
    /// Where the reader is in the current file.
    place: Place,
    /// Bytes of a message body returned as [`Body::File`] and not yet read: skipped before
    /// the next record.
    unread_body: u64,
    schemas: HashMap<u16, (String, String)>,
    /// A record's body (schema, channel, a message read whole), reused.
    pub(crate) record: Vec<u8>,
    /// A compressed chunk's bytes, reused.
    compressed: Vec<u8>,
    /// The decompressed records of the current chunk, reused.
    decompressed: Vec<u8>,
    zstd: Option<zstd::bulk::Decompressor<'static>>,
}

/// Where a [`Records`] is in its file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Place {
    /// Before the opening magic.
    Start,
    /// Between records of the data or summary section.
    TopLevel,
    /// In the records of an uncompressed chunk, which end at `records_end`, the chunk
    /// record at `chunk_end`.
    PlainChunk { records_end: u64, chunk_end: u64 },
    /// In the records of a decompressed chunk, at `at` in [`Records::decompressed`].
    Decompressed { at: usize },
    /// After the footer: the file is done.
    Done,
}

/// Where a message's data is.
pub(crate) enum Body<'a> {
    /// In memory (a decompressed chunk).
    Memory(&'a [u8]),
    /// The next `len` bytes of the file, read with [`Records::read_body`] and the like.
    File {
        /// Its length (bytes).
        len: usize,
    },
}

/// A record the source cares about.
pub(crate) enum Item<'a> {
    /// A channel (id, info).
    Channel(u16, ChannelInfo),
    /// A message of a channel: channel id, log time, data.
    Message(u16, u64, Body<'a>),
}

/// An error reading records: what, and the byte offset in the file.
pub(crate) type RecordError = (String, u64);

/// Bytes of a message record's header: channel id (u16), sequence (u32), log time (u64),
/// publish time (u64).
const MESSAGE_HEADER_BYTES: usize = 2 + 4 + 8 + 8;
/// Bytes of a chunk record's fixed fields before the compression name: message start and
/// end times, uncompressed size (u64 each), uncompressed CRC (u32), the name's length (u32).
const CHUNK_FIXED_BYTES: usize = 8 + 8 + 8 + 4 + 4;
/// The longest chunk compression name accepted (the known ones are `zstd` and `lz4`).
const MAX_COMPRESSION_NAME: usize = 64;

impl Records {
    pub(crate) fn new(label: String, files: Vec<PathBuf>) -> Self {
        Self {
            label,
            files,
            next_file: 0,
            file: None,
            file_len: 0,
            offset: 0,
            place: Place::Start,
            unread_body: 0,
            schemas: HashMap::new(),
            record: Vec::new(),
            compressed: Vec::new(),
            decompressed: Vec::new(),
            zstd: None,
        }
    }

    pub(crate) fn file_name(&self) -> String {
        let i = self.next_file.saturating_sub(1);
        self.files.get(i).map_or(self.label.clone(), |p| p.display().to_string())
    }

    fn fail<T>(&self, what: impl Into<String>) -> Result<T, RecordError> {
        Err((what.into(), self.offset))
    }

    fn file(&mut self) -> &mut BufReader<File> {
        self.file.as_mut().expect("a file is open while records are read")
    }

    /// Reads exactly `buf.len()` bytes of the file.
    fn read_exact(&mut self, buf: &mut [u8]) -> Result<(), RecordError> {
        let (offset, file_len) = (self.offset, self.file_len);
        match self.file().read_exact(buf) {
            Ok(()) => {
                self.offset += buf.len() as u64;
                Ok(())
            }
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => Err((
                format!("the file ends ({file_len} bytes) inside a record that needs {} more", buf.len()),
                offset,
            )),
            Err(e) => Err((format!("reading: {e}"), offset)),
        }
    }

    fn read_array<const N: usize>(&mut self) -> Result<[u8; N], RecordError> {
        let mut out = [0u8; N];
        self.read_exact(&mut out)?;
        Ok(out)
    }

    /// Passes over `n` bytes of the file, unread.
    fn skip(&mut self, n: u64) -> Result<(), RecordError> {
        if n > self.file_len.saturating_sub(self.offset) {
            return self.fail(format!(
                "the file ends ({} bytes) inside a record that needs {n} more",
                self.file_len
            ));
        }
        let offset = self.offset;
        let by = i64::try_from(n).map_err(|_| ("a record longer than 2^63 bytes".to_string(), offset))?;
        self.file().seek_relative(by).map_err(|e| (format!("seeking: {e}"), offset))?;
        self.offset += n;
        Ok(())
    }

    /// The `len` bytes of a message body left in the file, read into a reused buffer.
    pub(crate) fn read_body(&mut self, len: usize) -> Result<&[u8], RecordError> {
        let mut buffer = std::mem::take(&mut self.record);
        buffer.resize(len, 0);
        let read = self.read_exact(&mut buffer);
        self.record = buffer;
        self.unread_body = 0;
        read.map(|()| &self.record[..])
    }

    /// Reads `buf.len()` bytes of a message body left in the file ([`Body::File`]), in
    /// pieces: the caller reads its body to the end with this and [`Self::skip_body`].
    pub(crate) fn read_body_part(&mut self, buf: &mut [u8]) -> Result<(), RecordError> {
        if buf.len() as u64 > self.unread_body {
            return self.fail("reading past the message's end");
        }
        self.read_exact(buf)?;
        self.unread_body -= buf.len() as u64;
        Ok(())
    }

    /// Passes over the rest of a message body left in the file.
    pub(crate) fn skip_body(&mut self) -> Result<(), RecordError> {
        let rest = std::mem::take(&mut self.unread_body);
        self.skip(rest)
    }

    /// Opens the next file and reads its magic; `false` when there is none.
    fn open_next(&mut self) -> Result<bool, RecordError> {
        let Some(path) = self.files.get(self.next_file) else { return Ok(false) };
        let name = path.display().to_string();
        let file = File::open(path).map_err(|e| (format!("{name}: {e}"), 0))?;
        self.file_len = file.metadata().map_err(|e| (format!("{name}: {e}"), 0))?.len();
        self.next_file += 1;
        // A small buffer: record headers come through it, pixels bypass it.
        self.file = Some(BufReader::with_capacity(8 * 1024, file));
        self.offset = 0;
        self.unread_body = 0;
        self.place = Place::Start;
        self.schemas.clear();
        Ok(true)
    }

    /// Reads a record's opcode and length, the length checked against what holds it (the
    /// file, or the chunk ending at `end`).
    fn record_header(&mut self, end: u64) -> Result<(u8, u64), RecordError> {
        let header: [u8; 9] = self.read_array()?;
        let length = u64::from_le_bytes(header[1..].try_into().expect("8 bytes"));
        if length > end.saturating_sub(self.offset) {
            return Err((
                format!(
                    "record (opcode 0x{:02x}) of {length} bytes, more than the {} left in its {}",
                    header[0],
                    end.saturating_sub(self.offset),
                    if end == self.file_len { "file" } else { "chunk" }
                ),
                self.offset - 9,
            ));
        }
        Ok((header[0], length))
    }

    /// The next channel or message, with `keep(channel)` deciding which messages are
    /// returned (the others are passed over). A message in the file ([`Body::File`]) is
    /// read by the caller before the next call, or skipped by it.
    pub(crate) fn next(&mut self, keep: &dyn Fn(u16) -> bool) -> Result<Option<Item<'_>>, RecordError> {
        if self.unread_body > 0 {
            self.skip_body()?;
        }
        loop {
            if self.file.is_none() || self.place == Place::Done {
                self.file = None;
                if !self.open_next()? {
                    return Ok(None);
                }
            }
            match self.place {
                Place::Done => unreachable!("a new file was opened above"),
                Place::Start => {
                    let magic: [u8; 8] = self.read_array()?;
                    if magic != *mcap::MAGIC {
                        return Err(("the file does not start with the MCAP magic".into(), 0));
                    }
                    self.place = Place::TopLevel;
                }
                Place::TopLevel => {
                    if self.offset == self.file_len {
                        return self.fail("the file ends before its footer (a recording cut short?)");
                    }
                    let (opcode, length) = self.record_header(self.file_len)?;
                    match opcode {
                        op::CHUNK => self.enter_chunk(length)?,
                        op::FOOTER => {
                            self.skip(length)?;
                            let magic: [u8; 8] = self.read_array()?;
                            if magic != *mcap::MAGIC {
                                return self.fail("the footer is not followed by the MCAP magic");
                            }
                            self.place = Place::Done;
                        }
                        _ => {
                            if let Some(item) = self.file_record(opcode, length, keep)? {
                                return Ok(Some(item));
                            }
                        }
                    }
                }
                Place::PlainChunk { records_end, chunk_end } => {
                    if self.offset >= records_end {
                        self.skip(chunk_end - self.offset)?;
                        self.place = Place::TopLevel;
                        continue;
                    }
                    let (opcode, length) = self.record_header(records_end)?;
                    if let Some(item) = self.file_record(opcode, length, keep)? {
                        return Ok(Some(item));
                    }
                }
                Place::Decompressed { at } => {
                    let records = &self.decompressed[at..];
                    if records.is_empty() {
                        self.place = Place::TopLevel;
                        continue;
                    }
                    let Some((head, rest)) = records.split_first_chunk::<9>() else {
                        return self
                            .fail(format!("the chunk's records end in a record header ({at} bytes in)"));
                    };
                    let length = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
                    let Some(body) = usize::try_from(length).ok().and_then(|n| rest.get(..n)) else {
                        return self.fail(format!(
                            "a record of {length} bytes, {at} bytes into the chunk's records, passes their end"
                        ));
                    };
                    self.place = Place::Decompressed { at: at + 9 + body.len() };
                    match head[0] {
                        op::MESSAGE => {
                            let Some((header, _)) = body.split_first_chunk::<MESSAGE_HEADER_BYTES>() else {
                                return self.fail(format!(
                                    "message record of {} bytes, shorter than its header",
                                    body.len()
                                ));
                            };
                            let channel = u16::from_le_bytes([header[0], header[1]]);
                            if keep(channel) {
                                let log_time = u64::from_le_bytes(header[6..14].try_into().expect("8 bytes"));
                                // Borrowed anew from the buffer (not from `body`): the
                                // borrow returned must not cover the loop's other arms.
                                let data =
                                    &self.decompressed[at + 9 + MESSAGE_HEADER_BYTES..at + 9 + body.len()];
                                return Ok(Some(Item::Message(channel, log_time, Body::Memory(data))));
                            }
                        }
                        op::SCHEMA | op::CHANNEL => {
                            let opcode = head[0];
                            let record = mcap::parse_record(opcode, body)
                                .map_err(|e| (e.to_string(), self.offset))?
                                .into_owned();
                            if let Some(item) = self.named_record(record) {
                                return Ok(Some(item));
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
    }

    /// A record read from the file (top level or in an uncompressed chunk), its header read:
    /// a message's body is left in the file for the caller.
    fn file_record(
        &mut self,
        opcode: u8,
        length: u64,
        keep: &dyn Fn(u16) -> bool,
    ) -> Result<Option<Item<'static>>, RecordError> {
        match opcode {
            op::MESSAGE => {
                if length < MESSAGE_HEADER_BYTES as u64 {
                    return self.fail(format!("message record of {length} bytes, shorter than its header"));
                }
                let header: [u8; MESSAGE_HEADER_BYTES] = self.read_array()?;
                let channel = u16::from_le_bytes([header[0], header[1]]);
                let len = length - MESSAGE_HEADER_BYTES as u64;
                if !keep(channel) {
                    self.skip(len)?;
                    return Ok(None);
                }
                let Some(len) = usize::try_from(len).ok().filter(|&n| n <= MAX_RECORD_BYTES) else {
                    return self.fail(format!(
                        "a message of {len} bytes, more than the {MAX_RECORD_BYTES} accepted"
                    ));
                };
                let log_time = u64::from_le_bytes(header[6..14].try_into().expect("8 bytes"));
                self.unread_body = len as u64;
                Ok(Some(Item::Message(channel, log_time, Body::File { len })))
            }
            op::SCHEMA | op::CHANNEL => {
                let Some(len) = usize::try_from(length).ok().filter(|&n| n <= MAX_RECORD_BYTES) else {
                    return self.fail(format!(
                        "a record of {length} bytes, more than the {MAX_RECORD_BYTES} accepted"
                    ));
                };
                let at = self.offset;
                let body = self.read_body(len)?;
                let record = mcap::parse_record(opcode, body).map_err(|e| (e.to_string(), at))?.into_owned();
                Ok(self.named_record(record))
            }
            _ => {
                self.skip(length)?;
                Ok(None)
            }
        }
    }

    /// Keeps a schema's name and encoding; a channel becomes an [`Item::Channel`].
    fn named_record(&mut self, record: Record<'static>) -> Option<Item<'static>> {
        match record {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, (header.name, header.encoding));
                None
            }
            Record::Channel(c) => {
                let schema = self.schemas.get(&c.schema_id).map(|s| s.0.clone()).unwrap_or_default();
                let info = ChannelInfo { topic: c.topic, schema, message_encoding: c.message_encoding };
                Some(Item::Channel(c.id, info))
            }
            _ => None,
        }
    }

    /// Reads a chunk record's header (its opcode and length read): an uncompressed chunk's
    /// records are then read from the file, a compressed one is decompressed whole.
    fn enter_chunk(&mut self, length: u64) -> Result<(), RecordError> {
        let chunk_end = self.offset + length;
        if length < (CHUNK_FIXED_BYTES + 8) as u64 {
            return self.fail(format!("chunk record of {length} bytes, shorter than its header"));
        }
        let fixed: [u8; CHUNK_FIXED_BYTES] = self.read_array()?;
        let uncompressed_size = u64::from_le_bytes(fixed[16..24].try_into().expect("8 bytes"));
        let name_len = u32::from_le_bytes(fixed[28..32].try_into().expect("4 bytes")) as usize;
        if name_len > MAX_COMPRESSION_NAME || (CHUNK_FIXED_BYTES + name_len + 8) as u64 > length {
            return self.fail(format!("chunk compression name of {name_len} bytes"));
        }
        let mut name = [0u8; MAX_COMPRESSION_NAME];
        self.read_exact(&mut name[..name_len])?;
        let compressed_size = u64::from_le_bytes(self.read_array()?);
        if compressed_size > chunk_end - self.offset {
            return self.fail(format!(
                "chunk records of {compressed_size} bytes, more than the {} left in the chunk",
                chunk_end - self.offset
            ));
        }
        let records_end = self.offset + compressed_size;
        let compression = &name[..name_len];
        if compression.is_empty() {
            self.place = Place::PlainChunk { records_end, chunk_end };
            return Ok(());
        }
        let Some(size) = usize::try_from(uncompressed_size).ok().filter(|&n| n <= MAX_RECORD_BYTES) else {
            return self.fail(format!(
                "a chunk of {uncompressed_size} bytes decompressed, more than the {MAX_RECORD_BYTES} accepted"
            ));
        };
        let at = self.offset;
        let mut compressed = std::mem::take(&mut self.compressed);
        compressed.resize(compressed_size as usize, 0);
        let read = self.read_exact(&mut compressed);
        self.compressed = compressed;
        read?;
        let wrote = match compression {
            b"zstd" => {
                if self.zstd.is_none() {
                    self.zstd =
                        Some(zstd::bulk::Decompressor::new().map_err(|e| (format!("zstd: {e}"), at))?);
                }
                let decoder = self.zstd.as_mut().expect("made above");
                // Into the reused buffer's capacity, never zero-filled; more than `size`
                // bytes do not fit and are an error.
                self.decompressed.clear();
                self.decompressed.reserve_exact(size);
                decoder.decompress_to_buffer(&self.compressed[..], &mut self.decompressed)
            }
            b"lz4" => {
                // Resized, not cleared: zero-filled only where it grows.
                self.decompressed.resize(size, 0);
                lz4::Decoder::new(&self.compressed[..])
                    .and_then(|mut d| d.read_exact(&mut self.decompressed[..]).map(|()| size))
            }
            other => {
                return Err((
                    format!(
                        "chunk compression {:?} is not supported (zstd, lz4)",
                        String::from_utf8_lossy(other)
                    ),
                    at,
                ))
            }
        };
        let name = String::from_utf8_lossy(compression).into_owned();
        match wrote {
            Ok(n) if n == size => {}
            Ok(n) => {
                return Err((format!("{name} chunk: {n} bytes decompressed, its header says {size}"), at))
            }
            Err(e) => return Err((format!("{name} chunk: {e}"), at)),
        }
        self.skip(chunk_end - self.offset)?;
        self.place = Place::Decompressed { at: 0 };
        Ok(())
    }
}
