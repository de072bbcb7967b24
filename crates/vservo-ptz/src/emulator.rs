//! A pan-tilt camera emulator on loopback: VISCA over IP (UDP), plain VISCA over TCP, or
//! Pelco-D over TCP.
//!
//! It answers as the protocols specify: to a VISCA command an ACK, then the completion (at
//! once for a drive, when the head arrives for a position command; a later motion command
//! cancels a pending one with the error "command cancelled"), inquiry replies, a syntax
//! error for a message it cannot decode, the VISCA-over-IP control replies (RESET, and
//! ERROR `0F 01` for a sequence number older than the last one seen); Pelco-D query responses
//! (Pelco-D has no error replies: corrupt frames are skipped). Its head moves at the speed of
//! each commanded step (from the speed table) with an acceleration limit, and stops at the
//! table's limits. Faults are injected with a seeded RNG: dropped messages (both ways), late
//! replies, error replies every N commands, silence after S seconds. A watchdog (off unless
//! set) stops the head when no message has come for its timeout, as a camera with a
//! communication-loss stop would.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::CodecError;
use crate::pelco::{self, Message, Pan, StreamDecoder, Tilt};
use crate::speed::{AxisTable, SpeedTable};
use crate::visca::{self, Command, PanDirection, Reply, Request, TiltDirection, ViscaErrorKind};
use crate::visca_ip::{self, Packet, PayloadType};

/// The protocol and link the emulator serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EmulatedProtocol {
    /// VISCA over IP on UDP.
    ViscaUdp,
    /// Plain VISCA on a TCP stream.
    ViscaTcp,
    /// Pelco-D on a TCP stream.
    PelcoTcp,
}

/// Injected faults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Faults {
    /// Probability that a message (received or sent) is dropped.
    pub drop: f64,
    /// Every reply leaves this late.
    pub delay: Duration,
    /// Every N-th command is answered by an error (VISCA "not executable"; a Pelco-D query
    /// response with a wrong checksum).
    pub error_every: Option<u32>,
    /// After this time from the start, the emulator ignores everything and answers nothing.
    pub silent_after: Option<Duration>,
    /// Seed of the fault RNG.
    pub seed: u64,
}

impl Default for Faults {
    fn default() -> Self {
        Faults { drop: 0.0, delay: Duration::ZERO, error_every: None, silent_after: None, seed: 1 }
    }
}

/// The emulator's configuration.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    /// The protocol.
    pub protocol: EmulatedProtocol,
    /// Where to listen (loopback by default: `127.0.0.1:0`, port 0 = any free port).
    pub bind: SocketAddr,
    /// The camera model's speed table.
    pub table: SpeedTable,
    /// The camera's address (VISCA 1–7, Pelco-D 1–255).
    pub address: u8,
    /// Faults.
    pub faults: Faults,
    /// Stop the head when no message has come for this long while it moves.
    pub watchdog: Option<Duration>,
    /// Acceleration limit of both axes, degrees/s² (an assumption of the emulator; the
    /// manuals give none).
    pub acceleration: f64,
}

impl EmulatorConfig {
    /// Loopback, any port, the table's protocol's defaults, no faults, no watchdog,
    /// acceleration 500°/s².
    pub fn new(protocol: EmulatedProtocol, table: SpeedTable) -> Self {
        EmulatorConfig {
            protocol,
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            table,
            address: 1,
            faults: Faults::default(),
            watchdog: None,
            acceleration: 500.0,
        }
    }
}

/// A snapshot of the emulated head.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmulatorState {
    /// Pan, degrees (positive right).
    pub pan: f64,
    /// Tilt, degrees (positive up).
    pub tilt: f64,
    /// Pan velocity, degrees a second.
    pub pan_velocity: f64,
    /// Tilt velocity, degrees a second.
    pub tilt_velocity: f64,
    /// Valid messages received (after drops).
    pub messages: u64,
    /// Messages dropped by the fault injector (both ways).
    pub dropped: u64,
    /// Error replies sent (VISCA errors, corrupt Pelco-D responses).
    pub errors_sent: u64,
    /// Times the watchdog stopped the head.
    pub watchdog_stops: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Drive(f64),
    Goto { target: f64, speed: f64 },
}

#[derive(Debug, Clone, Copy)]
struct Axis {
    pos: f64,
    vel: f64,
    mode: Mode,
    min: f64,
    max: f64,
    tolerance: f64,
}

impl Axis {
    fn new(table: &AxisTable) -> Self {
        Axis {
            pos: 0.0_f64.clamp(table.min_degrees, table.max_degrees),
            vel: 0.0,
            mode: Mode::Drive(0.0),
            min: table.min_degrees,
            max: table.max_degrees,
            tolerance: 0.5 / table.units_per_degree.abs(),
        }
    }

    fn advance(&mut self, dt: f64, accel: f64) {
        let desired = match self.mode {
            Mode::Drive(v) => v,
            Mode::Goto { target, speed } => {
                let err = target - self.pos;
                if err.abs() <= self.tolerance && self.vel.abs() <= accel * dt.max(1e-3) * 2.0 {
                    self.pos = target;
                    self.vel = 0.0;
                    self.mode = Mode::Drive(0.0);
                    return;
                }
                // Brake so as to arrive at rest: v ≤ √(2 a |err|).
                err.signum() * speed.min((2.0 * accel * err.abs()).sqrt())
            }
        };
        let dv = (desired - self.vel).clamp(-accel * dt, accel * dt);
        self.vel += dv;
        if let Mode::Goto { target, .. } = self.mode {
            // Arrival: this tick's motion reaches or crosses the target.
            let err = target - self.pos;
            if self.vel * err > 0.0 && (self.vel * dt).abs() >= err.abs() {
                self.pos = target;
                self.vel = 0.0;
                self.mode = Mode::Drive(0.0);
                return;
            }
        }
        self.pos += self.vel * dt;
        if self.pos < self.min || self.pos > self.max {
            self.pos = self.pos.clamp(self.min, self.max);
            self.vel = 0.0;
        }
    }

    fn arrived(&self) -> bool {
        !matches!(self.mode, Mode::Goto { .. })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dest {
    Udp(SocketAddr),
    Tcp,
}

struct Pending {
    sequence: u32,
    dest: Dest,
}

struct Sim {
    pan: Axis,
    tilt: Axis,
    accel: f64,
    last_message: Instant,
    pending: Option<Pending>,
    last_sequence: Option<u32>,
    commands: u64,
    state: EmulatorState,
}

impl Sim {
    fn advance(&mut self, dt: f64, watchdog: Option<Duration>) {
        if let Some(w) = watchdog {
            let moving = self.pan.mode != Mode::Drive(0.0) || self.tilt.mode != Mode::Drive(0.0);
            if moving && self.last_message.elapsed() > w {
                self.pan.mode = Mode::Drive(0.0);
                self.tilt.mode = Mode::Drive(0.0);
                self.state.watchdog_stops += 1;
            }
        }
        self.pan.advance(dt, self.accel);
        self.tilt.advance(dt, self.accel);
        self.state.pan = self.pan.pos;
        self.state.tilt = self.tilt.pos;
        self.state.pan_velocity = self.pan.vel;
        self.state.tilt_velocity = self.tilt.vel;
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// A running emulator. Dropping it (or [`Emulator::shutdown`]) stops it and closes its socket,
/// as a killed camera process would.
pub struct Emulator {
    local_addr: SocketAddr,
    sim: Arc<Mutex<Sim>>,
    shutdown: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Emulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Emulator").field("local_addr", &self.local_addr).finish()
    }
}

enum Socket {
    Udp(UdpSocket),
    Tcp { listener: TcpListener, conn: Option<TcpStream>, stream: Vec<u8>, pelco: StreamDecoder },
}

impl Emulator {
    /// Binds and starts the emulator thread.
    pub fn start(config: EmulatorConfig) -> std::io::Result<Emulator> {
        let socket = match config.protocol {
            EmulatedProtocol::ViscaUdp => {
                let s = UdpSocket::bind(config.bind)?;
                s.set_read_timeout(Some(Duration::from_millis(2)))?;
                Socket::Udp(s)
            }
            EmulatedProtocol::ViscaTcp | EmulatedProtocol::PelcoTcp => {
                let l = TcpListener::bind(config.bind)?;
                l.set_nonblocking(true)?;
                Socket::Tcp { listener: l, conn: None, stream: Vec::new(), pelco: StreamDecoder::new() }
            }
        };
        let local_addr = match &socket {
            Socket::Udp(s) => s.local_addr()?,
            Socket::Tcp { listener, .. } => listener.local_addr()?,
        };
        let sim = Arc::new(Mutex::new(Sim {
            pan: Axis::new(&config.table.pan),
            tilt: Axis::new(&config.table.tilt),
            accel: config.acceleration,
            last_message: Instant::now(),
            pending: None,
            last_sequence: None,
            commands: 0,
            state: EmulatorState {
                pan: 0.0,
                tilt: 0.0,
                pan_velocity: 0.0,
                tilt_velocity: 0.0,
                messages: 0,
                dropped: 0,
                errors_sent: 0,
                watchdog_stops: 0,
            },
        }));
        let shutdown = Arc::new(AtomicBool::new(false));
        let mut worker = Worker {
            config,
            socket,
            sim: Arc::clone(&sim),
            shutdown: Arc::clone(&shutdown),
            rng: ChaCha8Rng::seed_from_u64(0),
            outbox: Vec::new(),
            started: Instant::now(),
        };
        worker.rng = ChaCha8Rng::seed_from_u64(worker.config.faults.seed);
        let thread = std::thread::Builder::new().name("ptz-emulator".into()).spawn(move || worker.run())?;
        Ok(Emulator { local_addr, sim, shutdown, thread: Some(thread) })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// The head's state now.
    pub fn state(&self) -> EmulatorState {
        lock(&self.sim).state
    }

    /// Puts the head at a position (degrees), at rest: a test's starting point.
    pub fn set_position(&self, pan: f64, tilt: f64) {
        let mut s = lock(&self.sim);
        s.pan.pos = pan.clamp(s.pan.min, s.pan.max);
        s.tilt.pos = tilt.clamp(s.tilt.min, s.tilt.max);
        s.pan.vel = 0.0;
        s.tilt.vel = 0.0;
        s.state.pan = s.pan.pos;
        s.state.tilt = s.tilt.pos;
    }

    /// How long since the last valid message came (a client done with the head).
    pub fn since_last_message(&self) -> Duration {
        lock(&self.sim).last_message.elapsed()
    }

    /// Stops the emulator and closes its socket.
    pub fn shutdown(mut self) {
        self.stop_thread();
    }

    /// Whether the emulator thread has ended (it ends only on shutdown or a socket failure).
    pub fn is_finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    fn stop_thread(&mut self) {
        self.shutdown.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop_thread();
    }
}

struct Worker {
    config: EmulatorConfig,
    socket: Socket,
    sim: Arc<Mutex<Sim>>,
    shutdown: Arc<AtomicBool>,
    rng: ChaCha8Rng,
    outbox: Vec<(Instant, Dest, Vec<u8>)>,
    started: Instant,
}

impl Worker {
    fn run(&mut self) {
        let mut last = Instant::now();
        while !self.shutdown.load(Ordering::SeqCst) {
            let now = Instant::now();
            let dt = (now - last).as_secs_f64();
            last = now;
            {
                let shared = Arc::clone(&self.sim);
                let mut sim = lock(&shared);
                sim.advance(dt, self.config.watchdog);
                self.complete_arrivals(&mut sim);
            }
            if self.receive().is_err() {
                // The socket failed: nothing more can be served.
                break;
            }
            self.flush();
        }
    }

    fn silent(&self) -> bool {
        self.config.faults.silent_after.is_some_and(|s| self.started.elapsed() >= s)
    }

    fn dropped(&mut self) -> bool {
        if self.config.faults.drop > 0.0 && self.rng.gen::<f64>() < self.config.faults.drop {
            lock(&self.sim).state.dropped += 1;
            true
        } else {
            false
        }
    }

    fn queue(&mut self, dest: Dest, bytes: Vec<u8>) {
        if self.dropped() {
            return;
        }
        self.outbox.push((Instant::now() + self.config.faults.delay, dest, bytes));
    }

    fn flush(&mut self) {
        let now = Instant::now();
        let (due, later): (Vec<_>, Vec<_>) =
            std::mem::take(&mut self.outbox).into_iter().partition(|(t, _, _)| *t <= now);
        self.outbox = later;
        for (_, dest, bytes) in due {
            let failed = match (&mut self.socket, dest) {
                // A lost UDP reply is what the client's retries are for.
                (Socket::Udp(s), Dest::Udp(peer)) => {
                    let _ = s.send_to(&bytes, peer);
                    false
                }
                (Socket::Tcp { conn: Some(c), .. }, Dest::Tcp) => c.write_all(&bytes).is_err(),
                _ => false,
            };
            if failed {
                self.drop_connection();
            }
        }
    }

    fn drop_connection(&mut self) {
        if let Socket::Tcp { conn, stream, pelco, .. } = &mut self.socket {
            *conn = None;
            stream.clear();
            *pelco = StreamDecoder::new();
        }
    }

    fn receive(&mut self) -> std::io::Result<()> {
        let mut buf = [0u8; 512];
        match &mut self.socket {
            Socket::Udp(s) => match s.recv_from(&mut buf) {
                Ok((n, peer)) => {
                    let datagram = buf[..n].to_vec();
                    if !self.silent() && !self.dropped() {
                        self.on_datagram(&datagram, peer);
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                    ) => {}
                // ICMP errors from an earlier peer show up here on some systems.
                Err(e)
                    if e.kind() == ErrorKind::ConnectionRefused || e.kind() == ErrorKind::ConnectionReset => {
                }
                Err(e) => return Err(e),
            },
            Socket::Tcp { listener, conn, .. } => {
                if conn.is_none() {
                    match listener.accept() {
                        Ok((c, _)) => {
                            c.set_read_timeout(Some(Duration::from_millis(2)))?;
                            c.set_nodelay(true)?;
                            *conn = Some(c);
                        }
                        Err(e) if e.kind() == ErrorKind::WouldBlock => {
                            std::thread::sleep(Duration::from_millis(2));
                            return Ok(());
                        }
                        Err(e) => return Err(e),
                    }
                }
                let Some(c) = conn.as_mut() else { return Ok(()) };
                match c.read(&mut buf) {
                    Ok(0) => self.drop_connection(),
                    Ok(n) => {
                        let bytes = buf[..n].to_vec();
                        self.on_stream(&bytes);
                    }
                    Err(e)
                        if matches!(
                            e.kind(),
                            ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                        ) => {}
                    Err(_) => self.drop_connection(),
                }
            }
        }
        Ok(())
    }

    fn on_stream(&mut self, bytes: &[u8]) {
        if self.silent() {
            return;
        }
        match self.config.protocol {
            EmulatedProtocol::ViscaTcp => {
                let Socket::Tcp { stream, .. } = &mut self.socket else { return };
                stream.extend_from_slice(bytes);
                let mut messages = Vec::new();
                while let Some(end) = stream.iter().position(|&b| b == visca::TERMINATOR) {
                    messages.push(stream.drain(..=end).collect::<Vec<u8>>());
                }
                if stream.len() > 64 {
                    stream.clear();
                }
                for m in messages {
                    if !self.dropped() {
                        self.on_visca(&m, Dest::Tcp, 0);
                    }
                }
            }
            EmulatedProtocol::PelcoTcp => {
                let mut frames = Vec::new();
                if let Socket::Tcp { pelco, .. } = &mut self.socket {
                    pelco.push(bytes);
                    while let Some(f) = pelco.next_frame() {
                        frames.push(f);
                    }
                }
                for f in frames {
                    if !self.dropped() {
                        self.on_pelco(f);
                    }
                }
            }
            EmulatedProtocol::ViscaUdp => {}
        }
    }

    fn reply_ip(&mut self, dest: Dest, payload_type: PayloadType, sequence: u32, payload: &[u8]) {
        let bytes = match dest {
            Dest::Udp(_) => match Packet::new(payload_type, sequence, payload).encode() {
                Ok(b) => b,
                Err(_) => return,
            },
            Dest::Tcp => payload.to_vec(),
        };
        self.queue(dest, bytes);
    }

    fn reply(&mut self, dest: Dest, sequence: u32, reply: Reply) {
        if matches!(reply, Reply::Error { .. }) {
            lock(&self.sim).state.errors_sent += 1;
        }
        if let Ok(bytes) = reply.encode(self.config.address) {
            self.reply_ip(dest, PayloadType::ViscaReply, sequence, &bytes);
        }
    }

    fn on_datagram(&mut self, datagram: &[u8], peer: SocketAddr) {
        let dest = Dest::Udp(peer);
        let packet = match Packet::decode(datagram) {
            Ok(p) => p,
            Err(_) => {
                let seq = datagram.get(4..8).map_or(0, |b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]));
                self.reply_ip(dest, PayloadType::ControlReply, seq, &visca_ip::CONTROL_ERROR_MESSAGE);
                return;
            }
        };
        lock(&self.sim).last_message = Instant::now();
        match packet.payload_type {
            PayloadType::ControlCommand if packet.payload == visca_ip::CONTROL_RESET => {
                lock(&self.sim).last_sequence = None;
                self.reply_ip(dest, PayloadType::ControlReply, packet.sequence, &visca_ip::CONTROL_RESET_ACK);
            }
            PayloadType::ViscaCommand | PayloadType::ViscaInquiry => {
                let older = {
                    let mut sim = lock(&self.sim);
                    let older = sim.last_sequence.is_some_and(|last| packet.sequence < last);
                    if !older {
                        sim.last_sequence = Some(packet.sequence);
                    }
                    older
                };
                if older {
                    self.reply_ip(
                        dest,
                        PayloadType::ControlReply,
                        packet.sequence,
                        &visca_ip::CONTROL_ERROR_SEQUENCE,
                    );
                    return;
                }
                self.on_visca(&packet.payload, dest, packet.sequence);
            }
            _ => self.reply_ip(
                dest,
                PayloadType::ControlReply,
                packet.sequence,
                &visca_ip::CONTROL_ERROR_MESSAGE,
            ),
        }
    }

    fn on_visca(&mut self, message: &[u8], dest: Dest, sequence: u32) {
        lock(&self.sim).last_message = Instant::now();
        let request = match visca::decode_request(message) {
            Ok((_, r)) => r,
            Err(e) => {
                let kind = match e {
                    CodecError::Length { .. } => ViscaErrorKind::MessageLength,
                    _ => ViscaErrorKind::Syntax,
                };
                self.reply(dest, sequence, Reply::Error { socket: 0, kind });
                return;
            }
        };
        lock(&self.sim).state.messages += 1;
        let command = match request {
            Request::Inquiry(_) => {
                let (pan, tilt) = {
                    let sim = lock(&self.sim);
                    (
                        self.config.table.pan.to_units(sim.pan.pos),
                        self.config.table.tilt.to_units(sim.tilt.pos),
                    )
                };
                let clamp = |v: f64| v.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
                self.reply(dest, sequence, Reply::PanTiltPosition { pan: clamp(pan), tilt: clamp(tilt) });
                return;
            }
            Request::Command(c) => c,
        };
        let every = self.config.faults.error_every;
        let n = {
            let mut sim = lock(&self.sim);
            sim.commands += 1;
            sim.commands
        };
        if every.is_some_and(|e| e > 0 && n % u64::from(e) == 0) {
            self.reply(dest, sequence, Reply::Error { socket: 1, kind: ViscaErrorKind::NotExecutable });
            return;
        }
        let table = self.config.table.clone();
        let speeds = |pv: u8, tv: u8| Some((table.pan.speed_of(pv)?, table.tilt.speed_of(tv)?));
        let (pan_mode, tilt_mode) = match command {
            Command::Drive { pan_speed, tilt_speed, pan, tilt } => {
                // A stopped axis's speed byte is not used: only check those that move.
                let pv = match pan {
                    PanDirection::Stop => Some(0.0),
                    _ => table.pan.speed_of(pan_speed),
                };
                let tv = match tilt {
                    TiltDirection::Stop => Some(0.0),
                    _ => table.tilt.speed_of(tilt_speed),
                };
                let (Some(pv), Some(tv)) = (pv, tv) else {
                    self.reply(dest, sequence, Reply::Error { socket: 0, kind: ViscaErrorKind::Syntax });
                    return;
                };
                let pv = match pan {
                    PanDirection::Left => -pv,
                    _ => pv,
                };
                let tv = match tilt {
                    TiltDirection::Down => -tv,
                    _ => tv,
                };
                (Mode::Drive(pv), Mode::Drive(tv))
            }
            Command::Absolute { pan_speed, tilt_speed, pan, tilt }
            | Command::Relative { pan_speed, tilt_speed, pan, tilt } => {
                let Some((ps, ts)) = speeds(pan_speed, tilt_speed) else {
                    self.reply(dest, sequence, Reply::Error { socket: 0, kind: ViscaErrorKind::Syntax });
                    return;
                };
                let (mut p, mut t) =
                    (table.pan.to_degrees(f64::from(pan)), table.tilt.to_degrees(f64::from(tilt)));
                if matches!(command, Command::Relative { .. }) {
                    let sim = lock(&self.sim);
                    p += sim.pan.pos;
                    t += sim.tilt.pos;
                }
                (
                    Mode::Goto { target: p.clamp(table.pan.min_degrees, table.pan.max_degrees), speed: ps },
                    Mode::Goto { target: t.clamp(table.tilt.min_degrees, table.tilt.max_degrees), speed: ts },
                )
            }
            Command::Home | Command::Reset => (
                Mode::Goto {
                    target: 0.0_f64.clamp(table.pan.min_degrees, table.pan.max_degrees),
                    speed: table.pan.max_speed(),
                },
                Mode::Goto {
                    target: 0.0_f64.clamp(table.tilt.min_degrees, table.tilt.max_degrees),
                    speed: table.tilt.max_speed(),
                },
            ),
        };
        self.reply(dest, sequence, Reply::Ack { socket: 1 });
        let cancelled = {
            let mut sim = lock(&self.sim);
            sim.pan.mode = pan_mode;
            sim.tilt.mode = tilt_mode;
            let old = sim.pending.take();
            if matches!(pan_mode, Mode::Goto { .. }) {
                sim.pending = Some(Pending { sequence, dest });
            }
            old
        };
        if let Some(old) = cancelled {
            self.reply(old.dest, old.sequence, Reply::Error { socket: 1, kind: ViscaErrorKind::Cancelled });
        }
        if matches!(pan_mode, Mode::Drive(_)) {
            self.reply(dest, sequence, Reply::Completion { socket: 1 });
        }
    }

    fn complete_arrivals(&mut self, sim: &mut Sim) {
        if sim.pan.arrived() && sim.tilt.arrived() {
            if let Some(p) = sim.pending.take() {
                if let Ok(bytes) = (Reply::Completion { socket: 1 }).encode(self.config.address) {
                    let bytes = match p.dest {
                        Dest::Udp(_) => {
                            match Packet::new(PayloadType::ViscaReply, p.sequence, &bytes).encode() {
                                Ok(b) => b,
                                Err(_) => return,
                            }
                        }
                        Dest::Tcp => bytes,
                    };
                    // The drop fault applies here too (the RNG is ours, the sim is locked by the caller).
                    if self.config.faults.drop > 0.0 && self.rng.gen::<f64>() < self.config.faults.drop {
                        sim.state.dropped += 1;
                        return;
                    }
                    self.outbox.push((Instant::now() + self.config.faults.delay, p.dest, bytes));
                }
            }
        }
    }

    fn on_pelco(&mut self, frame: pelco::Frame) {
        if frame.address != self.config.address {
            return;
        }
        let Ok(message) = Message::from_frame(&frame) else { return };
        let table = self.config.table.clone();
        {
            let mut sim = lock(&self.sim);
            sim.last_message = Instant::now();
            sim.state.messages += 1;
        }
        let signed = |v: u16| if v >= 18000 { f64::from(v) - 36000.0 } else { f64::from(v) };
        let position = |deg: f64, axis: &AxisTable| axis.to_units(deg).rem_euclid(36000.0) as u16 % 36000;
        let respond = |w: &mut Worker, m: Message| {
            let Ok(f) = m.to_frame(w.config.address) else { return };
            let mut bytes = f.encode().to_vec();
            let n = {
                let mut sim = lock(&w.sim);
                sim.commands += 1;
                sim.commands
            };
            if w.config.faults.error_every.is_some_and(|e| e > 0 && n % u64::from(e) == 0) {
                bytes[6] = bytes[6].wrapping_add(1);
                lock(&w.sim).state.errors_sent += 1;
            }
            w.queue(Dest::Tcp, bytes);
        };
        match message {
            Message::Drive { pan, tilt } => {
                let speed = |s: u8, axis: &AxisTable| {
                    if s == pelco::TURBO {
                        axis.turbo_degrees_per_second
                            .or(axis.degrees_per_second.last().copied())
                            .unwrap_or(0.0)
                    } else {
                        axis.speed_of(s).unwrap_or(axis.max_speed())
                    }
                };
                let pv = match pan {
                    Pan::Stop => 0.0,
                    Pan::Right(s) => speed(s, &table.pan),
                    Pan::Left(s) => -speed(s, &table.pan),
                };
                let tv = match tilt {
                    Tilt::Stop => 0.0,
                    Tilt::Up(s) => speed(s, &table.tilt),
                    Tilt::Down(s) => -speed(s, &table.tilt),
                };
                let mut sim = lock(&self.sim);
                sim.pan.mode = Mode::Drive(pv);
                sim.tilt.mode = Mode::Drive(tv);
            }
            Message::SetPanPosition(v) => {
                let target =
                    table.pan.to_degrees(signed(v)).clamp(table.pan.min_degrees, table.pan.max_degrees);
                lock(&self.sim).pan.mode = Mode::Goto { target, speed: table.pan.max_speed() };
            }
            Message::SetTiltPosition(v) => {
                let target =
                    table.tilt.to_degrees(signed(v)).clamp(table.tilt.min_degrees, table.tilt.max_degrees);
                lock(&self.sim).tilt.mode = Mode::Goto { target, speed: table.tilt.max_speed() };
            }
            Message::QueryPan => {
                let p = lock(&self.sim).pan.pos;
                respond(self, Message::PanPosition(position(p, &table.pan)));
            }
            Message::QueryTilt => {
                let t = lock(&self.sim).tilt.pos;
                respond(self, Message::TiltPosition(position(t, &table.tilt)));
            }
            Message::PanPosition(_) | Message::TiltPosition(_) => {}
        }
    }
}
