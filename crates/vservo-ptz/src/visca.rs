//! VISCA pan-tilt commands, the position inquiry and the replies, byte for byte.
//!
//! Sources (the published command lists; the bytes below are theirs):
//! - Sony EVI-D100/P User Manual, "Command List": Pan-tiltDrive (Up/Down/Left/Right/…/Stop,
//!   AbsolutePosition, RelativePosition, Home, Reset), Pan-tiltPosInq, pan/tilt speed and
//!   position tables (pp. 44–45);
//! - Sony SRG-X400 / SRG-120DU Technical Manuals, "Command List": the same Pan-tiltDrive
//!   packets (`8x 01 06 01 VV WW XX YY FF`, `8x 01 06 02 VV WW 0Y 0Y 0Y 0Y 0Z 0Z 0Z 0Z FF`);
//! - the ACK / completion / error messages (`z0 4y FF`, `z0 5y FF`, `z0 6y ee FF`, z = address
//!   + 8) as listed in the same manuals' "VISCA reply" tables.
//!
//! A VISCA message starts with a header byte (`0x80 | address` from the controller,
//! `(address + 8) << 4` from the camera) and ends with the terminator `0xFF`; every byte in
//! between is below `0x80`, so the terminator cannot occur inside a message.

use std::fmt;

use crate::error::CodecError;

/// The terminator of every VISCA message.
pub const TERMINATOR: u8 = 0xFF;

/// Direction of the pan axis in a Pan-tiltDrive command (`XX`: 01 left, 02 right, 03 stop).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PanDirection {
    /// `01`: to the left (negative VISCA pan angles).
    Left,
    /// `02`: to the right (positive VISCA pan angles).
    Right,
    /// `03`: no pan motion.
    Stop,
}

/// Direction of the tilt axis in a Pan-tiltDrive command (`YY`: 01 up, 02 down, 03 stop).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TiltDirection {
    /// `01`: upward (positive VISCA tilt angles).
    Up,
    /// `02`: downward.
    Down,
    /// `03`: no tilt motion.
    Stop,
}

/// A VISCA pan-tilt command (the `8x 01 06 …` family).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Pan-tiltDrive `8x 01 06 01 VV WW XX YY FF`: move at speed steps `VV` (pan), `WW` (tilt)
    /// in the given directions until the next command; `Stop` in both is the stop command.
    Drive {
        /// Pan speed step (model-dependent range, e.g. 01–18h on the EVI-D100).
        pan_speed: u8,
        /// Tilt speed step (e.g. 01–14h on the EVI-D100).
        tilt_speed: u8,
        /// Pan direction.
        pan: PanDirection,
        /// Tilt direction.
        tilt: TiltDirection,
    },
    /// AbsolutePosition `8x 01 06 02 VV WW 0Y 0Y 0Y 0Y 0Z 0Z 0Z 0Z FF`: go to the pan and tilt
    /// positions (signed 16-bit, one nibble a byte, most significant first).
    Absolute {
        /// Pan speed step.
        pan_speed: u8,
        /// Tilt speed step.
        tilt_speed: u8,
        /// Pan position, in the model's units.
        pan: i16,
        /// Tilt position, in the model's units.
        tilt: i16,
    },
    /// RelativePosition `8x 01 06 03 VV WW 0Y 0Y 0Y 0Y 0Z 0Z 0Z 0Z FF`: move by the offsets.
    Relative {
        /// Pan speed step.
        pan_speed: u8,
        /// Tilt speed step.
        tilt_speed: u8,
        /// Pan offset, in the model's units.
        pan: i16,
        /// Tilt offset, in the model's units.
        tilt: i16,
    },
    /// Home `8x 01 06 04 FF`: go to pan 0, tilt 0.
    Home,
    /// Reset `8x 01 06 05 FF`: re-initialise the pan-tilt mechanism.
    Reset,
}

impl Command {
    /// The stop command: Pan-tiltDrive with both directions `03` (speed bytes 01, as the
    /// manuals' examples send them).
    pub fn stop() -> Self {
        Command::Drive { pan_speed: 1, tilt_speed: 1, pan: PanDirection::Stop, tilt: TiltDirection::Stop }
    }

    /// A short name for messages.
    pub fn name(&self) -> &'static str {
        match self {
            Command::Drive { pan: PanDirection::Stop, tilt: TiltDirection::Stop, .. } => "Pan-tiltDrive Stop",
            Command::Drive { .. } => "Pan-tiltDrive",
            Command::Absolute { .. } => "Pan-tiltDrive AbsolutePosition",
            Command::Relative { .. } => "Pan-tiltDrive RelativePosition",
            Command::Home => "Pan-tiltDrive Home",
            Command::Reset => "Pan-tiltDrive Reset",
        }
    }

    /// The bytes of this command for the camera at `address` (1–7).
    pub fn encode(&self, address: u8) -> Result<Vec<u8>, CodecError> {
        let mut out = vec![header(address)?, 0x01, 0x06];
        match *self {
            Command::Drive { pan_speed, tilt_speed, pan, tilt } => {
                out.extend([0x01, speed(pan_speed)?, speed(tilt_speed)?]);
                out.push(match pan {
                    PanDirection::Left => 0x01,
                    PanDirection::Right => 0x02,
                    PanDirection::Stop => 0x03,
                });
                out.push(match tilt {
                    TiltDirection::Up => 0x01,
                    TiltDirection::Down => 0x02,
                    TiltDirection::Stop => 0x03,
                });
            }
            Command::Absolute { pan_speed, tilt_speed, pan, tilt }
            | Command::Relative { pan_speed, tilt_speed, pan, tilt } => {
                let code = if matches!(self, Command::Absolute { .. }) { 0x02 } else { 0x03 };
                out.extend([code, speed(pan_speed)?, speed(tilt_speed)?]);
                out.extend(nibbles(pan));
                out.extend(nibbles(tilt));
            }
            Command::Home => out.push(0x04),
            Command::Reset => out.push(0x05),
        }
        out.push(TERMINATOR);
        Ok(out)
    }
}

/// A VISCA inquiry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inquiry {
    /// Pan-tiltPosInq `8x 09 06 12 FF`, answered by `y0 50 0w 0w 0w 0w 0z 0z 0z 0z FF`.
    PanTiltPosition,
}

impl Inquiry {
    /// The bytes of this inquiry for the camera at `address` (1–7).
    pub fn encode(&self, address: u8) -> Result<Vec<u8>, CodecError> {
        Ok(vec![header(address)?, 0x09, 0x06, 0x12, TERMINATOR])
    }
}

/// A message from a controller to a camera, as the camera decodes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// A command.
    Command(Command),
    /// An inquiry.
    Inquiry(Inquiry),
}

/// The VISCA error codes (`z0 6y ee FF`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViscaErrorKind {
    /// `01`: message length error.
    MessageLength,
    /// `02`: syntax error (unknown command or illegal parameter).
    Syntax,
    /// `03`: command buffer full (both sockets busy).
    BufferFull,
    /// `04`: command cancelled (by a later command or Cancel).
    Cancelled,
    /// `05`: no socket (nothing to cancel in that socket).
    NoSocket,
    /// `41`: command not executable in the current state.
    NotExecutable,
}

impl ViscaErrorKind {
    /// The error code byte.
    pub fn code(self) -> u8 {
        match self {
            ViscaErrorKind::MessageLength => 0x01,
            ViscaErrorKind::Syntax => 0x02,
            ViscaErrorKind::BufferFull => 0x03,
            ViscaErrorKind::Cancelled => 0x04,
            ViscaErrorKind::NoSocket => 0x05,
            ViscaErrorKind::NotExecutable => 0x41,
        }
    }

    fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            0x01 => ViscaErrorKind::MessageLength,
            0x02 => ViscaErrorKind::Syntax,
            0x03 => ViscaErrorKind::BufferFull,
            0x04 => ViscaErrorKind::Cancelled,
            0x05 => ViscaErrorKind::NoSocket,
            0x41 => ViscaErrorKind::NotExecutable,
            _ => return None,
        })
    }
}

impl fmt::Display for ViscaErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = match self {
            ViscaErrorKind::MessageLength => "message length error",
            ViscaErrorKind::Syntax => "syntax error",
            ViscaErrorKind::BufferFull => "command buffer full",
            ViscaErrorKind::Cancelled => "command cancelled",
            ViscaErrorKind::NoSocket => "no socket",
            ViscaErrorKind::NotExecutable => "command not executable",
        };
        write!(f, "{text} ({:02X}h)", self.code())
    }
}

/// A message from the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reply {
    /// ACK `z0 4y FF`: the command was accepted into socket `y`.
    Ack {
        /// The socket (1 or 2).
        socket: u8,
    },
    /// Completion `z0 5y FF`: the command in socket `y` has been executed.
    Completion {
        /// The socket (0 for an inquiry's bare completion).
        socket: u8,
    },
    /// Completion of Pan-tiltPosInq, `y0 50 0w 0w 0w 0w 0z 0z 0z 0z FF`.
    PanTiltPosition {
        /// Pan position, in the model's units.
        pan: i16,
        /// Tilt position, in the model's units.
        tilt: i16,
    },
    /// Error `z0 6y ee FF`.
    Error {
        /// The socket (0 when the message was not accepted into one).
        socket: u8,
        /// The error code.
        kind: ViscaErrorKind,
    },
}

impl Reply {
    /// The bytes of this reply from the camera at `address` (1–7).
    pub fn encode(&self, address: u8) -> Result<Vec<u8>, CodecError> {
        if !(1..=7).contains(&address) {
            return Err(CodecError::Range { what: "VISCA address", value: address.into(), allowed: "1..=7" });
        }
        let z = (address + 8) << 4;
        let socket_ok = |s: u8| {
            if s <= 0x0F {
                Ok(s)
            } else {
                Err(CodecError::Range { what: "VISCA socket", value: s.into(), allowed: "0..=15" })
            }
        };
        Ok(match *self {
            Reply::Ack { socket } => vec![z, 0x40 | socket_ok(socket)?, TERMINATOR],
            Reply::Completion { socket } => vec![z, 0x50 | socket_ok(socket)?, TERMINATOR],
            Reply::PanTiltPosition { pan, tilt } => {
                let mut v = vec![z, 0x50];
                v.extend(nibbles(pan));
                v.extend(nibbles(tilt));
                v.push(TERMINATOR);
                v
            }
            Reply::Error { socket, kind } => vec![z, 0x60 | socket_ok(socket)?, kind.code(), TERMINATOR],
        })
    }

    /// Decodes one reply (header to terminator) into `(camera address, reply)`.
    pub fn decode(bytes: &[u8]) -> Result<(u8, Reply), CodecError> {
        const WHAT: &str = "VISCA reply";
        // z = (address + 8) << 4 with address 1..=7: 0x90..=0xF0, low nibble 0.
        check_frame(bytes, WHAT, |h| h & 0x0F == 0 && (0x90..=0xF0).contains(&h))?;
        let address = (bytes[0] >> 4) - 8;
        let kind = bytes[1] & 0xF0;
        let socket = bytes[1] & 0x0F;
        let reply = match (kind, bytes.len()) {
            (0x40, 3) => Reply::Ack { socket },
            (0x50, 3) => Reply::Completion { socket },
            (0x50, 11) if socket == 0 => Reply::PanTiltPosition {
                pan: from_nibbles(&bytes[2..6], WHAT, 2)?,
                tilt: from_nibbles(&bytes[6..10], WHAT, 6)?,
            },
            (0x60, 4) => match ViscaErrorKind::from_code(bytes[2]) {
                Some(kind) => Reply::Error { socket, kind },
                None => {
                    return Err(CodecError::Unsupported {
                        what: "VISCA error code",
                        detail: format!("{:02X}h", bytes[2]),
                    })
                }
            },
            (0x40 | 0x50 | 0x60, n) => {
                return Err(CodecError::Length { what: WHAT, expected: "3, 4 or 11".into(), got: n })
            }
            _ => return Err(CodecError::Byte { what: WHAT, offset: 1, byte: bytes[1] }),
        };
        Ok((address, reply))
    }
}

/// Checks the framing every VISCA message shares, in the order a reader meets it: at least
/// header, one byte and terminator; the terminator last; a header `header_ok` accepts; no
/// other byte with the high bit set (only the header and the terminator have it).
fn check_frame(bytes: &[u8], what: &'static str, header_ok: impl Fn(u8) -> bool) -> Result<(), CodecError> {
    if bytes.len() < 3 {
        return Err(CodecError::Length { what, expected: "at least 3".into(), got: bytes.len() });
    }
    let last = bytes.len() - 1;
    if bytes[last] != TERMINATOR {
        return Err(CodecError::Byte { what, offset: last, byte: bytes[last] });
    }
    if !header_ok(bytes[0]) {
        return Err(CodecError::Byte { what, offset: 0, byte: bytes[0] });
    }
    match bytes[1..last].iter().position(|&b| b >= 0x80) {
        Some(i) => Err(CodecError::Byte { what, offset: i + 1, byte: bytes[i + 1] }),
        None => Ok(()),
    }
}

/// Decodes a controller's message as a camera does: `(address, request)`. Unknown but
/// well-formed messages are [`CodecError::Unsupported`] (the camera answers syntax error).
pub fn decode_request(bytes: &[u8]) -> Result<(u8, Request), CodecError> {
    const WHAT: &str = "VISCA request";
    check_frame(bytes, WHAT, |h| (0x81..=0x87).contains(&h))?;
    let last = bytes.len() - 1;
    let address = bytes[0] & 0x0F;
    let body = &bytes[1..last];
    let unsupported = || CodecError::Unsupported {
        what: "VISCA request",
        detail: body.iter().map(|b| format!("{b:02X}")).collect::<Vec<_>>().join(" "),
    };
    let request = match body {
        [0x09, 0x06, 0x12] => Request::Inquiry(Inquiry::PanTiltPosition),
        [0x01, 0x06, 0x01, vv, ww, xx, yy] => {
            let pan = match xx {
                0x01 => PanDirection::Left,
                0x02 => PanDirection::Right,
                0x03 => PanDirection::Stop,
                _ => return Err(CodecError::Byte { what: WHAT, offset: 6, byte: *xx }),
            };
            let tilt = match yy {
                0x01 => TiltDirection::Up,
                0x02 => TiltDirection::Down,
                0x03 => TiltDirection::Stop,
                _ => return Err(CodecError::Byte { what: WHAT, offset: 7, byte: *yy }),
            };
            Request::Command(Command::Drive { pan_speed: *vv, tilt_speed: *ww, pan, tilt })
        }
        [0x01, 0x06, code @ (0x02 | 0x03), vv, ww, rest @ ..] if rest.len() == 8 => {
            let pan = from_nibbles(&rest[..4], WHAT, 6)?;
            let tilt = from_nibbles(&rest[4..], WHAT, 10)?;
            let (pan_speed, tilt_speed) = (*vv, *ww);
            Request::Command(if *code == 0x02 {
                Command::Absolute { pan_speed, tilt_speed, pan, tilt }
            } else {
                Command::Relative { pan_speed, tilt_speed, pan, tilt }
            })
        }
        [0x01, 0x06, 0x04] => Request::Command(Command::Home),
        [0x01, 0x06, 0x05] => Request::Command(Command::Reset),
        _ => return Err(unsupported()),
    };
    Ok((address, request))
}

fn header(address: u8) -> Result<u8, CodecError> {
    if (1..=7).contains(&address) {
        Ok(0x80 | address)
    } else {
        Err(CodecError::Range { what: "VISCA address", value: address.into(), allowed: "1..=7" })
    }
}

fn speed(step: u8) -> Result<u8, CodecError> {
    if step < 0x80 {
        Ok(step)
    } else {
        Err(CodecError::Range { what: "VISCA speed step", value: step.into(), allowed: "0x00..=0x7F" })
    }
}

/// A signed 16-bit value as four bytes `0p 0q 0r 0s`, most significant nibble first.
fn nibbles(value: i16) -> [u8; 4] {
    let v = value as u16;
    [(v >> 12) as u8 & 0x0F, (v >> 8) as u8 & 0x0F, (v >> 4) as u8 & 0x0F, v as u8 & 0x0F]
}

fn from_nibbles(bytes: &[u8], what: &'static str, offset: usize) -> Result<i16, CodecError> {
    let mut v: u16 = 0;
    for (i, &b) in bytes.iter().enumerate() {
        if b > 0x0F {
            return Err(CodecError::Byte { what, offset: offset + i, byte: b });
        }
        v = (v << 4) | u16::from(b);
    }
    Ok(v as i16)
}
