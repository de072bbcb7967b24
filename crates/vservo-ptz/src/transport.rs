//! Links to a camera: UDP (VISCA over IP), TCP (a serial-to-network bridge or a camera's own
//! port) and serial lines. Every wait is bounded by the timeout passed to `recv`.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};

use crate::error::{PtzError, Result};

/// A byte link to a camera.
pub trait Transport: Send {
    /// Sends bytes (one datagram on UDP).
    fn send(&mut self, bytes: &[u8]) -> Result<()>;
    /// Waits at most `timeout` for bytes (one datagram on UDP); `Ok(0)` when none came.
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize>;
    /// Bytes already received (one datagram on UDP), without waiting; `Ok(0)` when none.
    ///
    /// For discarding late answers before a request. A `recv` with a short timeout would
    /// not do: the kernel counts socket timeouts in scheduler ticks, so a 1 ms wait
    /// lasts 4–10 ms (measured: 6–8 ms a drain), paid on every exchange.
    fn recv_pending(&mut self, buf: &mut [u8]) -> Result<usize>;
    /// The URL of the device, for messages.
    fn device(&self) -> &str;
}

fn resolve(device: &str, host_port: &str) -> Result<SocketAddr> {
    host_port
        .to_socket_addrs()
        .map_err(|e| PtzError::Io { device: device.to_string(), what: "resolving the address", source: e })?
        .next()
        .ok_or_else(|| PtzError::Url {
            url: device.to_string(),
            detail: format!("{host_port} resolves to nothing"),
        })
}

fn timed_out(e: &std::io::Error) -> bool {
    matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut)
}

/// Runs one bounded read, `read(wait)`, until it returns bytes, times out, or fails, at most
/// `timeout` in all. A signal (Ctrl-C's SIGINT) interrupts a read that has a timeout with
/// `EINTR` even under `SA_RESTART` (signal(7)): that is no failure of the link, so the read
/// is retried with what is left of the wait. `Ok(0)` means nothing came in time.
fn read_within(
    timeout: Duration,
    mut read: impl FnMut(Duration) -> std::io::Result<usize>,
) -> std::io::Result<usize> {
    // A zero timeout would mean "block forever" to the socket.
    let deadline = Instant::now() + timeout.max(Duration::from_millis(1));
    loop {
        let left = deadline.saturating_duration_since(Instant::now()).max(Duration::from_millis(1));
        match read(left) {
            Err(e) if e.kind() == ErrorKind::Interrupted => {
                if Instant::now() >= deadline {
                    return Ok(0);
                }
            }
            Err(e) if timed_out(&e) => return Ok(0),
            other => return other,
        }
    }
}

/// One read that does not wait: the socket is made non-blocking around `read` (and back,
/// whatever the read returned). `Ok(0)` when nothing is there, or a signal came.
fn without_waiting(
    mut set_blocking: impl FnMut(bool) -> std::io::Result<()>,
    read: impl FnOnce() -> std::io::Result<usize>,
) -> std::io::Result<usize> {
    set_blocking(false)?;
    let result = read();
    set_blocking(true)?;
    match result {
        Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => Ok(0),
        other => other,
    }
}

/// A connected UDP socket.
#[derive(Debug)]
pub struct UdpTransport {
    socket: UdpSocket,
    device: String,
}

impl UdpTransport {
    /// Binds an ephemeral local port (on the same family as `host_port`) and connects it.
    pub fn connect(device: &str, host_port: &str) -> Result<Self> {
        let peer = resolve(device, host_port)?;
        let local: SocketAddr =
            if peer.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" }.parse().map_err(|_| PtzError::Invalid {
                what: "local address",
                detail: "cannot parse the wildcard address".into(),
            })?;
        let io = |what| move |e| PtzError::Io { device: device.to_string(), what, source: e };
        let socket = UdpSocket::bind(local).map_err(io("binding a UDP socket"))?;
        socket.connect(peer).map_err(io("connecting the UDP socket"))?;
        Ok(UdpTransport { socket, device: device.to_string() })
    }
}

impl Transport for UdpTransport {
    fn send(&mut self, bytes: &[u8]) -> Result<()> {
        // A datagram goes out whole or not at all; only a signal can interrupt it: send again.
        let sent = loop {
            match self.socket.send(bytes) {
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                other => break other,
            }
        };
        sent.map(|_| ()).map_err(|e| PtzError::Io {
            device: self.device.clone(),
            what: "sending a datagram",
            source: e,
        })
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize> {
        let socket = &self.socket;
        read_within(timeout, |wait| {
            socket.set_read_timeout(Some(wait))?;
            socket.recv(buf)
        })
        .map_err(|e| PtzError::Io {
            device: self.device.clone(),
            what: "receiving a datagram",
            source: e,
        })
    }
    fn recv_pending(&mut self, buf: &mut [u8]) -> Result<usize> {
        let socket = &self.socket;
        without_waiting(|blocking| socket.set_nonblocking(!blocking), || socket.recv(buf)).map_err(|e| {
            PtzError::Io { device: self.device.clone(), what: "receiving a datagram", source: e }
        })
    }
    fn device(&self) -> &str {
        &self.device
    }
}

/// A TCP stream.
#[derive(Debug)]
pub struct TcpTransport {
    stream: TcpStream,
    device: String,
}

impl TcpTransport {
    /// Connects, waiting at most `timeout`.
    pub fn connect(device: &str, host_port: &str, timeout: Duration) -> Result<Self> {
        let peer = resolve(device, host_port)?;
        let io = |what| move |e| PtzError::Io { device: device.to_string(), what, source: e };
        let stream = TcpStream::connect_timeout(&peer, timeout).map_err(io("connecting over TCP"))?;
        stream.set_write_timeout(Some(timeout)).map_err(io("setting the write timeout"))?;
        stream.set_nodelay(true).map_err(io("setting TCP_NODELAY"))?;
        Ok(TcpTransport { stream, device: device.to_string() })
    }
}

impl Transport for TcpTransport {
    fn send(&mut self, bytes: &[u8]) -> Result<()> {
        self.stream.write_all(bytes).map_err(|e| PtzError::Io {
            device: self.device.clone(),
            what: "writing to the TCP stream",
            source: e,
        })
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize> {
        let stream = &mut self.stream;
        let io =
            |source| PtzError::Io { device: self.device.clone(), what: "reading the TCP stream", source };
        let mut closed = false;
        let n = read_within(timeout, |wait| {
            stream.set_read_timeout(Some(wait))?;
            let n = stream.read(buf)?;
            closed = n == 0;
            Ok(n)
        })
        .map_err(io)?;
        if closed {
            return Err(io(std::io::Error::new(
                ErrorKind::UnexpectedEof,
                "the camera closed the connection",
            )));
        }
        Ok(n)
    }
    fn recv_pending(&mut self, buf: &mut [u8]) -> Result<usize> {
        let stream = &self.stream;
        let mut closed = false;
        let n = without_waiting(
            |blocking| stream.set_nonblocking(!blocking),
            || {
                let n = (&*stream).read(buf)?;
                closed = n == 0;
                Ok(n)
            },
        )
        .map_err(|source| PtzError::Io {
            device: self.device.clone(),
            what: "reading the TCP stream",
            source,
        })?;
        if closed {
            return Err(PtzError::Io {
                device: self.device.clone(),
                what: "reading the TCP stream",
                source: std::io::Error::new(ErrorKind::UnexpectedEof, "the camera closed the connection"),
            });
        }
        Ok(n)
    }
    fn device(&self) -> &str {
        &self.device
    }
}

/// A serial line (RS-232, RS-422/485 through an adapter), 8N1.
pub struct SerialTransport {
    port: Box<dyn serialport::SerialPort>,
    device: String,
}

impl std::fmt::Debug for SerialTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialTransport").field("device", &self.device).finish()
    }
}

impl SerialTransport {
    /// Opens `path` at `baud`, 8 data bits, no parity, 1 stop bit.
    pub fn open(device: &str, path: &str, baud: u32) -> Result<Self> {
        let port = serialport::new(path, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(100))
            .open()
            .map_err(|e| PtzError::Serial { device: device.to_string(), detail: e.to_string() })?;
        Ok(SerialTransport { port, device: device.to_string() })
    }
}

impl Transport for SerialTransport {
    fn send(&mut self, bytes: &[u8]) -> Result<()> {
        self.port.write_all(bytes).map_err(|e| PtzError::Io {
            device: self.device.clone(),
            what: "writing to the serial port",
            source: e,
        })
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize> {
        let port = &mut self.port;
        let mut setting = None;
        let n = read_within(timeout, |wait| {
            if let Err(e) = port.set_timeout(wait) {
                setting = Some(e.to_string());
                return Ok(0);
            }
            port.read(buf)
        })
        .map_err(|e| PtzError::Io {
            device: self.device.clone(),
            what: "reading the serial port",
            source: e,
        })?;
        match setting {
            Some(detail) => Err(PtzError::Serial { device: self.device.clone(), detail }),
            None => Ok(n),
        }
    }
    fn recv_pending(&mut self, buf: &mut [u8]) -> Result<usize> {
        let waiting = self
            .port
            .bytes_to_read()
            .map_err(|e| PtzError::Serial { device: self.device.clone(), detail: e.to_string() })?;
        let n = (waiting as usize).min(buf.len());
        if n == 0 {
            return Ok(0);
        }
        // The bytes are there: the read returns at once.
        self.recv(&mut buf[..n], Duration::from_millis(100))
    }
    fn device(&self) -> &str {
        &self.device
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Asking for what is pending returns it, and returns at once when nothing is: 50 empty
    /// asks take less than the 50 ms that even a 1 ms wait each would.
    #[test]
    fn pending_bytes_are_read_without_waiting() {
        let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
        let peer_addr = peer.local_addr().unwrap().to_string();
        let mut udp = UdpTransport::connect("udp-test", &peer_addr).unwrap();
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let tcp_addr = listener.local_addr().unwrap().to_string();
        let mut tcp = TcpTransport::connect("tcp-test", &tcp_addr, Duration::from_secs(2)).unwrap();
        let (mut server, _) = listener.accept().unwrap();
        let mut buf = [0u8; 64];
        let started = Instant::now();
        for _ in 0..50 {
            assert_eq!(udp.recv_pending(&mut buf).unwrap(), 0);
            assert_eq!(tcp.recv_pending(&mut buf).unwrap(), 0);
        }
        assert!(started.elapsed() < Duration::from_millis(50), "{:?}", started.elapsed());
        // Something sent is there once it arrived (bounded wait for loopback delivery).
        udp.send(b"hello").unwrap();
        let (n, from) = peer.recv_from(&mut buf).unwrap();
        peer.send_to(&buf[..n], from).unwrap();
        server.write_all(b"abc").unwrap();
        let deadline = Instant::now() + Duration::from_secs(2);
        let (mut got_udp, mut got_tcp) = (Vec::new(), Vec::new());
        while (got_udp.is_empty() || got_tcp.len() < 3) && Instant::now() < deadline {
            let n = udp.recv_pending(&mut buf).unwrap();
            got_udp.extend_from_slice(&buf[..n]);
            let n = tcp.recv_pending(&mut buf).unwrap();
            got_tcp.extend_from_slice(&buf[..n]);
        }
        assert_eq!((got_udp.as_slice(), got_tcp.as_slice()), (&b"hello"[..], &b"abc"[..]));
        // The socket blocks again afterwards: a timed receive still waits for its bytes.
        server.write_all(b"z").unwrap();
        assert_eq!(tcp.recv(&mut buf, Duration::from_secs(2)).unwrap(), 1);
        // A closed connection is an error, not "nothing pending".
        drop(server);
        let deadline = Instant::now() + Duration::from_secs(2);
        let closed = loop {
            match tcp.recv_pending(&mut buf) {
                Err(e) => break e,
                Ok(_) => assert!(Instant::now() < deadline, "the close never showed"),
            }
        };
        assert!(closed.to_string().contains("closed the connection"), "{closed}");
    }

    #[test]
    fn an_interrupted_read_is_retried_within_its_wait() {
        // Two signals, then the bytes: the read returns them.
        let mut calls = 0;
        let n = read_within(Duration::from_millis(200), |_| {
            calls += 1;
            if calls <= 2 {
                Err(std::io::Error::from(ErrorKind::Interrupted))
            } else {
                Ok(7)
            }
        })
        .unwrap();
        assert_eq!((n, calls), (7, 3));
        // Signals without end: nothing came, once the wait is over, and no longer.
        let started = Instant::now();
        let n = read_within(Duration::from_millis(30), |_| Err(std::io::Error::from(ErrorKind::Interrupted)))
            .unwrap();
        assert_eq!(n, 0);
        assert!(started.elapsed() >= Duration::from_millis(30));
        assert!(started.elapsed() < Duration::from_secs(2), "{:?}", started.elapsed());
        // A timeout is "nothing came"; another failure is the link's.
        assert_eq!(read_within(Duration::ZERO, |_| Err(ErrorKind::WouldBlock.into())).unwrap(), 0);
        let e = read_within(Duration::ZERO, |_| Err(ErrorKind::ConnectionReset.into())).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::ConnectionReset);
        // Each try waits for what is left, never zero (a zero socket timeout blocks forever).
        let mut waits = Vec::new();
        let _ = read_within(Duration::from_millis(20), |wait| {
            waits.push(wait);
            if waits.len() < 3 {
                std::thread::sleep(Duration::from_millis(5));
                Err(ErrorKind::Interrupted.into())
            } else {
                Ok(1)
            }
        });
        assert!(waits.windows(2).all(|w| w[1] < w[0]) && waits.iter().all(|w| !w.is_zero()), "{waits:?}");
    }
}
