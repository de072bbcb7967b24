//! Protocol clients behind one trait: drive at speed steps, stop, go to a position, read the
//! position. Angles here are the camera's own (degrees; pan positive to the right, tilt
//! positive up, as the VISCA manuals state); [`crate::head::PtzHead`] maps them to the
//! kinematics of [`vservo::robot::PanTiltHead`].
//!
//! Every exchange is bounded: each attempt waits at most the URL's `timeout_ms`, and a command
//! is sent at most `attempts` times. Over UDP each attempt carries a new sequence number, and
//! replies carrying an older one (late answers to an earlier attempt) are dropped, so a late
//! reply is never taken for the answer to a later message.

use std::time::{Duration, Instant};

use crate::error::{PtzError, Result};
use crate::pelco::{Message, Pan, StreamDecoder, Tilt};
use crate::speed::{AxisSpeed, SpeedTable, TableProtocol};
use crate::transport::{SerialTransport, TcpTransport, Transport, UdpTransport};
use crate::url::{CameraUrl, Link};
use crate::visca::{self, Command, Inquiry, PanDirection, Reply, TiltDirection, ViscaErrorKind};
use crate::visca_ip::{self, Packet, PayloadType};

/// What a client has seen on its link, for logs and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Messages sent (every attempt counts).
    pub sent: u64,
    /// Attempts that were repeated after a timeout or a transient error.
    pub retries: u64,
    /// Replies dropped because they answered an earlier attempt (old sequence number).
    pub stale_replies: u64,
    /// Error replies (VISCA error messages, bad Pelco-D frames).
    pub error_replies: u64,
    /// Sequence-number resets sent (VISCA over IP).
    pub sequence_resets: u64,
}

/// A pan-tilt camera that a client can drive.
pub trait PanTiltDevice: Send {
    /// The device's URL.
    fn device(&self) -> &str;
    /// The camera's speed table.
    fn table(&self) -> &SpeedTable;
    /// Moves each axis at the given speed step until the next command.
    fn drive(&mut self, pan: AxisSpeed, tilt: AxisSpeed) -> Result<()>;
    /// Stops both axes.
    fn stop(&mut self) -> Result<()>;
    /// Goes to `(pan, tilt)` degrees and waits, at most `wait`, until the camera is there.
    fn goto(&mut self, pan: f64, tilt: f64, wait: Duration) -> Result<()>;
    /// Goes to pan 0, tilt 0 and waits, at most `wait`.
    fn home(&mut self, wait: Duration) -> Result<()>;
    /// The current `(pan, tilt)`, degrees, from a position inquiry.
    fn position(&mut self) -> Result<(f64, f64)>;
    /// What the link has seen.
    fn stats(&self) -> LinkStats;
}

/// Opens the device a URL names, with the URL's speed table (or the protocol's default).
pub fn connect(url: &CameraUrl) -> Result<Box<dyn PanTiltDevice>> {
    let protocol = if url.is_visca() { TableProtocol::Visca } else { TableProtocol::PelcoD };
    let table = match &url.table {
        Some(t) => SpeedTable::load(t)?,
        None => SpeedTable::default_for(protocol),
    };
    if table.protocol != protocol {
        return Err(PtzError::SpeedTable {
            name: table.name.clone(),
            detail: format!("a {:?} table cannot drive a {:?} camera", table.protocol, protocol),
        });
    }
    let name = url.text.as_str();
    Ok(match &url.link {
        Link::ViscaUdp { host_port } => {
            let t = UdpTransport::connect(name, host_port)?;
            let mut d = ViscaDevice::new(Box::new(t), true, url, table);
            d.reset_sequence()?;
            Box::new(d)
        }
        Link::ViscaTcp { host_port } => {
            let t = TcpTransport::connect(name, host_port, url.timeout * url.attempts)?;
            Box::new(ViscaDevice::new(Box::new(t), false, url, table))
        }
        Link::ViscaSerial { path, baud } => {
            let t = SerialTransport::open(name, path, *baud)?;
            Box::new(ViscaDevice::new(Box::new(t), false, url, table))
        }
        Link::PelcoTcp { host_port } => {
            let t = TcpTransport::connect(name, host_port, url.timeout * url.attempts)?;
            Box::new(PelcoDevice::new(Box::new(t), url, table))
        }
        Link::PelcoSerial { path, baud } => {
            let t = SerialTransport::open(name, path, *baud)?;
            Box::new(PelcoDevice::new(Box::new(t), url, table))
        }
    })
}

/// A VISCA camera over IP (UDP, with headers and sequence numbers) or over a byte stream.
pub struct ViscaDevice {
    link: Box<dyn Transport>,
    over_ip: bool,
    address: u8,
    table: SpeedTable,
    timeout: Duration,
    attempts: u32,
    sequence: u32,
    stream: Vec<u8>,
    stats: LinkStats,
}

/// What a VISCA exchange waits for.
#[derive(Clone, Copy, PartialEq)]
enum Expect {
    Completion,
    Position,
}

impl ViscaDevice {
    /// A client on `link`; `over_ip` selects the UDP header and sequence numbers.
    pub fn new(link: Box<dyn Transport>, over_ip: bool, url: &CameraUrl, table: SpeedTable) -> Self {
        ViscaDevice {
            link,
            over_ip,
            address: url.address,
            table,
            timeout: url.timeout,
            attempts: url.attempts.max(1),
            sequence: 0,
            stream: Vec::new(),
            stats: LinkStats::default(),
        }
    }

    /// The sequence number the next message will carry.
    pub fn next_sequence(&self) -> u32 {
        self.sequence
    }

    fn take_sequence(&mut self) -> u32 {
        let s = self.sequence;
        self.sequence = self.sequence.wrapping_add(1);
        s
    }

    /// Sends the control command RESET and waits for its reply: the camera's sequence number
    /// and ours start again at 0. Retried like any message.
    pub fn reset_sequence(&mut self) -> Result<()> {
        if !self.over_ip {
            return Ok(());
        }
        for attempt in 0..self.attempts {
            if attempt > 0 {
                self.stats.retries += 1;
            }
            let seq = self.take_sequence();
            let bytes = encode_ip(PayloadType::ControlCommand, seq, &visca_ip::CONTROL_RESET, self.device())?;
            self.link.send(&bytes)?;
            self.stats.sent += 1;
            self.stats.sequence_resets += 1;
            let deadline = Instant::now() + self.timeout;
            let mut buf = [0u8; 64];
            while let Some(left) = deadline.checked_duration_since(Instant::now()) {
                let n = self.link.recv(&mut buf, left)?;
                if n == 0 {
                    break;
                }
                match Packet::decode(&buf[..n]) {
                    Ok(p)
                        if p.payload_type == PayloadType::ControlReply
                            && p.payload == visca_ip::CONTROL_RESET_ACK =>
                    {
                        self.sequence = 0;
                        return Ok(());
                    }
                    _ => self.stats.stale_replies += 1,
                }
            }
        }
        Err(PtzError::Timeout {
            device: self.device().to_string(),
            what: "VISCA-over-IP RESET".into(),
            attempts: self.attempts,
            timeout: self.timeout,
        })
    }

    /// Sends a command and waits for its completion (the ACK alone is not enough), at most
    /// `completion` after the ACK. Timeouts and the transient errors (buffer full, not
    /// executable) are retried with a new message; syntax errors and cancellations are not.
    pub fn command(&mut self, command: Command, completion: Duration) -> Result<()> {
        let bytes = command
            .encode(self.address)
            .map_err(|e| PtzError::Invalid { what: "VISCA command", detail: e.to_string() })?;
        self.exchange(&bytes, command.name(), PayloadType::ViscaCommand, Expect::Completion, completion)
            .map(|_| ())
    }

    /// Pan-tiltPosInq: the position in the camera's units.
    pub fn position_units(&mut self) -> Result<(i16, i16)> {
        let bytes = Inquiry::PanTiltPosition
            .encode(self.address)
            .map_err(|e| PtzError::Invalid { what: "VISCA inquiry", detail: e.to_string() })?;
        self.exchange(&bytes, "Pan-tiltPosInq", PayloadType::ViscaInquiry, Expect::Position, self.timeout)
            .map(|r| r.unwrap_or((0, 0)))
    }

    fn exchange(
        &mut self,
        message: &[u8],
        what: &str,
        payload_type: PayloadType,
        expect: Expect,
        completion: Duration,
    ) -> Result<Option<(i16, i16)>> {
        let mut last_error = None;
        for attempt in 0..self.attempts {
            if attempt > 0 {
                self.stats.retries += 1;
            }
            let seq = self.take_sequence();
            if self.over_ip {
                let bytes = encode_ip(payload_type, seq, message, self.device())?;
                self.link.send(&bytes)?;
            } else {
                // A late answer to an earlier attempt must not be read as this one's.
                self.drain()?;
                self.link.send(message)?;
            }
            self.stats.sent += 1;
            let mut deadline = Instant::now() + self.timeout;
            loop {
                let reply = match self.receive(seq, deadline)? {
                    Received::Reply(r) => r,
                    Received::SequenceError => {
                        // The camera lost our numbering: start it again and resend.
                        self.reset_sequence()?;
                        break;
                    }
                    Received::Nothing => break,
                };
                match reply {
                    Reply::Ack { .. } if expect == Expect::Completion => {
                        // Accepted: the completion may take as long as the motion.
                        deadline = Instant::now() + completion.max(self.timeout);
                    }
                    Reply::Completion { .. } if expect == Expect::Completion => return Ok(None),
                    Reply::PanTiltPosition { pan, tilt } if expect == Expect::Position => {
                        return Ok(Some((pan, tilt)))
                    }
                    Reply::Error { kind, .. } => {
                        self.stats.error_replies += 1;
                        let err = PtzError::Refused {
                            device: self.device().to_string(),
                            what: what.to_string(),
                            kind,
                        };
                        match kind {
                            ViscaErrorKind::BufferFull | ViscaErrorKind::NotExecutable => {
                                last_error = Some(err);
                                break;
                            }
                            _ => return Err(err),
                        }
                    }
                    other => {
                        return Err(PtzError::Protocol {
                            device: self.device().to_string(),
                            what: what.to_string(),
                            detail: format!("unexpected reply {other:?}"),
                        })
                    }
                }
            }
        }
        Err(last_error.unwrap_or_else(|| PtzError::Timeout {
            device: self.device().to_string(),
            what: what.to_string(),
            attempts: self.attempts,
            timeout: self.timeout,
        }))
    }

    fn drain(&mut self) -> Result<()> {
        self.stream.clear();
        let mut buf = [0u8; 256];
        while self.link.recv_pending(&mut buf)? > 0 {
            self.stats.stale_replies += 1;
        }
        Ok(())
    }

    /// The next reply to the message numbered `seq`, waiting until `deadline`.
    fn receive(&mut self, seq: u32, deadline: Instant) -> Result<Received> {
        let mut buf = [0u8; 256];
        loop {
            if !self.over_ip {
                if let Some(end) = self.stream.iter().position(|&b| b == visca::TERMINATOR) {
                    let message: Vec<u8> = self.stream.drain(..=end).collect();
                    match Reply::decode(&message) {
                        Ok((_, r)) => return Ok(Received::Reply(r)),
                        Err(_) => {
                            self.stats.error_replies += 1;
                            continue;
                        }
                    }
                }
            }
            let Some(left) = deadline.checked_duration_since(Instant::now()) else {
                return Ok(Received::Nothing);
            };
            let n = self.link.recv(&mut buf, left)?;
            if n == 0 {
                continue;
            }
            if !self.over_ip {
                self.stream.extend_from_slice(&buf[..n]);
                continue;
            }
            let Ok(packet) = Packet::decode(&buf[..n]) else {
                self.stats.error_replies += 1;
                continue;
            };
            match packet.payload_type {
                PayloadType::ControlCommand | PayloadType::ControlReply
                    if packet.payload == visca_ip::CONTROL_ERROR_SEQUENCE =>
                {
                    self.stats.error_replies += 1;
                    return Ok(Received::SequenceError);
                }
                PayloadType::ViscaReply if packet.sequence == seq => match Reply::decode(&packet.payload) {
                    Ok((_, r)) => return Ok(Received::Reply(r)),
                    Err(_) => self.stats.error_replies += 1,
                },
                _ => self.stats.stale_replies += 1,
            }
        }
    }

    fn drive_command(&self, pan: AxisSpeed, tilt: AxisSpeed) -> Command {
        let pan_dir = match pan.direction {
            1 => PanDirection::Right,
            -1 => PanDirection::Left,
            _ => PanDirection::Stop,
        };
        let tilt_dir = match tilt.direction {
            1 => TiltDirection::Up,
            -1 => TiltDirection::Down,
            _ => TiltDirection::Stop,
        };
        // A stopped axis still needs a valid speed byte: the slowest step.
        let pan_speed = if pan.direction == 0 { self.table.pan.first_step.max(1) } else { pan.step };
        let tilt_speed = if tilt.direction == 0 { self.table.tilt.first_step.max(1) } else { tilt.step };
        Command::Drive { pan_speed, tilt_speed, pan: pan_dir, tilt: tilt_dir }
    }
}

enum Received {
    Reply(Reply),
    SequenceError,
    Nothing,
}

fn encode_ip(payload_type: PayloadType, seq: u32, payload: &[u8], device: &str) -> Result<Vec<u8>> {
    Packet::new(payload_type, seq, payload)
        .encode()
        .map_err(|e| PtzError::Invalid { what: "VISCA-over-IP packet", detail: format!("{device}: {e}") })
}

fn check_target(table: &SpeedTable, pan: f64, tilt: f64) -> Result<()> {
    let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
    if !ok(pan, table.pan.min_degrees, table.pan.max_degrees)
        || !ok(tilt, table.tilt.min_degrees, table.tilt.max_degrees)
    {
        return Err(PtzError::Invalid {
            what: "target position",
            detail: format!(
                "pan {pan}°, tilt {tilt}° outside the limits of {} (pan [{}, {}]°, tilt [{}, {}]°)",
                table.name,
                table.pan.min_degrees,
                table.pan.max_degrees,
                table.tilt.min_degrees,
                table.tilt.max_degrees
            ),
        });
    }
    Ok(())
}

impl PanTiltDevice for ViscaDevice {
    fn device(&self) -> &str {
        self.link.device()
    }
    fn table(&self) -> &SpeedTable {
        &self.table
    }
    fn drive(&mut self, pan: AxisSpeed, tilt: AxisSpeed) -> Result<()> {
        let c = self.drive_command(pan, tilt);
        self.command(c, self.timeout)
    }
    fn stop(&mut self) -> Result<()> {
        let c = self.drive_command(self.table.pan.quantize(0.0), self.table.tilt.quantize(0.0));
        self.command(c, self.timeout)
    }
    fn goto(&mut self, pan: f64, tilt: f64, wait: Duration) -> Result<()> {
        check_target(&self.table, pan, tilt)?;
        let pan_units = self.table.pan.to_units(pan).clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
        let tilt_units =
            self.table.tilt.to_units(tilt).clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
        let last = |a: &crate::speed::AxisTable| a.first_step + (a.degrees_per_second.len() - 1) as u8;
        let c = Command::Absolute {
            pan_speed: last(&self.table.pan),
            tilt_speed: last(&self.table.tilt),
            pan: pan_units,
            tilt: tilt_units,
        };
        self.command(c, wait)
    }
    fn home(&mut self, wait: Duration) -> Result<()> {
        self.command(Command::Home, wait)
    }
    fn position(&mut self) -> Result<(f64, f64)> {
        let (p, t) = self.position_units()?;
        Ok((self.table.pan.to_degrees(f64::from(p)), self.table.tilt.to_degrees(f64::from(t))))
    }
    fn stats(&self) -> LinkStats {
        self.stats
    }
}

/// A Pelco-D camera on a byte stream. Pelco-D has no acknowledgement of motion commands, so
/// they are sent once; the position queries are answered and are retried on timeout.
pub struct PelcoDevice {
    link: Box<dyn Transport>,
    address: u8,
    table: SpeedTable,
    timeout: Duration,
    attempts: u32,
    decoder: StreamDecoder,
    stats: LinkStats,
}

impl PelcoDevice {
    /// A client on `link`.
    pub fn new(link: Box<dyn Transport>, url: &CameraUrl, table: SpeedTable) -> Self {
        PelcoDevice {
            link,
            address: url.address,
            table,
            timeout: url.timeout,
            attempts: url.attempts.max(1),
            decoder: StreamDecoder::new(),
            stats: LinkStats::default(),
        }
    }

    fn send(&mut self, message: Message) -> Result<()> {
        let frame = message
            .to_frame(self.address)
            .map_err(|e| PtzError::Invalid { what: "Pelco-D frame", detail: e.to_string() })?;
        self.link.send(&frame.encode())?;
        self.stats.sent += 1;
        Ok(())
    }

    /// Sends a query and waits for its response: the value, hundredths of a degree.
    fn query(&mut self, query: Message) -> Result<u16> {
        let what = if query == Message::QueryPan {
            "Pelco-D query pan position"
        } else {
            "Pelco-D query tilt position"
        };
        let mut buf = [0u8; 256];
        for attempt in 0..self.attempts {
            if attempt > 0 {
                self.stats.retries += 1;
            }
            // Answers to an earlier attempt must not be read as this one's.
            while self.link.recv_pending(&mut buf)? > 0 {
                self.stats.stale_replies += 1;
            }
            self.decoder = StreamDecoder::new();
            self.send(query)?;
            let deadline = Instant::now() + self.timeout;
            while let Some(left) = deadline.checked_duration_since(Instant::now()) {
                let before = self.decoder.skipped();
                let n = self.link.recv(&mut buf, left)?;
                self.decoder.push(&buf[..n]);
                // Decode now to count corrupt frames (skipped bytes) as error replies.
                let mut ready = Vec::new();
                while let Some(f) = self.decoder.next_frame() {
                    ready.push(f);
                }
                if self.decoder.skipped() > before {
                    self.stats.error_replies += 1;
                }
                for f in ready {
                    if f.address != self.address {
                        self.stats.stale_replies += 1;
                        continue;
                    }
                    match (query, Message::from_frame(&f)) {
                        (Message::QueryPan, Ok(Message::PanPosition(v)))
                        | (Message::QueryTilt, Ok(Message::TiltPosition(v))) => return Ok(v),
                        _ => self.stats.stale_replies += 1,
                    }
                }
            }
        }
        Err(PtzError::Timeout {
            device: self.device().to_string(),
            what: what.into(),
            attempts: self.attempts,
            timeout: self.timeout,
        })
    }

    fn signed(value: u16) -> f64 {
        let v = f64::from(value);
        if v >= 18000.0 {
            v - 36000.0
        } else {
            v
        }
    }

    fn wrapped(units: f64) -> u16 {
        units.rem_euclid(36000.0).round() as u16 % 36000
    }
}

impl PanTiltDevice for PelcoDevice {
    fn device(&self) -> &str {
        self.link.device()
    }
    fn table(&self) -> &SpeedTable {
        &self.table
    }
    fn drive(&mut self, pan: AxisSpeed, tilt: AxisSpeed) -> Result<()> {
        let pan = match pan.direction {
            1 => Pan::Right(pan.step),
            -1 => Pan::Left(pan.step),
            _ => Pan::Stop,
        };
        let tilt = match tilt.direction {
            1 => Tilt::Up(tilt.step),
            -1 => Tilt::Down(tilt.step),
            _ => Tilt::Stop,
        };
        self.send(Message::Drive { pan, tilt })
    }
    fn stop(&mut self) -> Result<()> {
        self.send(Message::STOP)
    }
    fn goto(&mut self, pan: f64, tilt: f64, wait: Duration) -> Result<()> {
        check_target(&self.table, pan, tilt)?;
        self.send(Message::SetPanPosition(Self::wrapped(self.table.pan.to_units(pan))))?;
        self.send(Message::SetTiltPosition(Self::wrapped(self.table.tilt.to_units(tilt))))?;
        // No completion message in Pelco-D: poll the position until it is there.
        let deadline = Instant::now() + wait;
        let tolerance = (pan, tilt);
        let close = |p: f64, t: f64, d: &Self| {
            (p - tolerance.0).abs() <= 1.5 / d.table.pan.units_per_degree.abs()
                && (t - tolerance.1).abs() <= 1.5 / d.table.tilt.units_per_degree.abs()
        };
        let mut previous = None;
        loop {
            let (p, t) = self.position()?;
            // There and at rest: two polls in a row at the same place.
            if close(p, t, self) && previous == Some((p, t)) {
                return Ok(());
            }
            previous = Some((p, t));
            if Instant::now() >= deadline {
                return Err(PtzError::Timeout {
                    device: self.device().to_string(),
                    what: format!("reaching pan {pan}°, tilt {tilt}° (at {p:.2}°, {t:.2}°)"),
                    attempts: 1,
                    timeout: wait,
                });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    fn home(&mut self, wait: Duration) -> Result<()> {
        self.goto(0.0, 0.0, wait)
    }
    fn position(&mut self) -> Result<(f64, f64)> {
        let p = self.query(Message::QueryPan)?;
        let t = self.query(Message::QueryTilt)?;
        Ok((self.table.pan.to_degrees(Self::signed(p)), self.table.tilt.to_degrees(Self::signed(t))))
    }
    fn stats(&self) -> LinkStats {
        self.stats
    }
}
