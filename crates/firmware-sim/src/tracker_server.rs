//! The EM tracker as a device of its own, beside the standalone board: a TCP port or a pty
//! that streams every sample as one frame of the tracker's wire format
//! ([`zeroslack_core::protocol::tracker`]: the board protocol's COBS framing with a sequence
//! number and a CRC-32, one [`TrackerSample`] per frame), never through the board's link.
//!
//! A sample's `seq` counts samples from 0 (a gap means samples were lost), `time_s` is its
//! time on the board's clock (board tick = `time_s * tick_hz`), `position_m` the measured tip
//! position (m) in the frame at the base of the bending section, `quaternion` the measured
//! orientation `[w, x, y, z]`. Every TCP client gets every frame; a client that does not read
//! fast enough loses whole frames, never parts of one. On a pty, frames nobody reads are
//! discarded once the pty's buffer is full.

use std::io::{self, ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::Path;

use zeroslack_core::protocol::{TRACKER_FRAME_MAX, TrackerSample, encode_tracker_frame};

use crate::server::Pty;

/// Most tracker clients connected at once over TCP; more are refused (closed at once).
pub const MAX_CLIENTS: usize = 8;

/// Most bytes read (and ignored) from one client per poll.
const DRAIN_PER_POLL: usize = 4096;

/// Bytes kept per TCP client that does not read fast enough.
const CLIENT_BACKLOG: usize = 64 * 1024;

/// Frames `s` into `buf`; `None` only for a sample the wire format cannot carry (none).
pub fn sample_frame<'b>(
    s: &TrackerSample,
    buf: &'b mut [u8; TRACKER_FRAME_MAX],
) -> Option<&'b [u8]> {
    encode_tracker_frame(s, buf).ok()
}

#[derive(Debug)]
struct Client {
    stream: TcpStream,
    backlog: Vec<u8>,
}

impl Client {
    /// Queues `frame` (whole or not at all) and writes what the socket takes; false when the
    /// client is gone.
    fn send(&mut self, frame: &[u8]) -> bool {
        if self.backlog.len() + frame.len() <= CLIENT_BACKLOG {
            self.backlog.extend_from_slice(frame);
        }
        let mut written = 0;
        let mut alive = true;
        while written < self.backlog.len() {
            match self
                .stream
                .write(self.backlog.get(written..).unwrap_or(&[]))
            {
                Ok(0) => break,
                Ok(n) => written += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    break;
                }
                Err(_) => {
                    alive = false;
                    break;
                }
            }
        }
        self.backlog.drain(..written.min(self.backlog.len()));
        alive
    }

    /// Drains (and ignores) up to [`DRAIN_PER_POLL`] bytes of what the client sent; false
    /// when it closed the connection. The bound keeps a client that sends without pause from
    /// holding the board's loop: the rest waits for the next poll, and TCP's flow control
    /// slows the sender.
    fn drain_input(&mut self) -> bool {
        let mut buf = [0u8; 1024];
        let mut drained = 0;
        while drained < DRAIN_PER_POLL {
            match self.stream.read(&mut buf) {
                Ok(0) => return false,
                Ok(n) => drained += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    return true;
                }
                Err(_) => return false,
            }
        }
        true
    }
}

/// Where the tracker streams its samples.
#[derive(Debug)]
pub enum TrackerPort {
    /// Nowhere (samples are discarded).
    None,
    /// A TCP listener with its connected clients.
    Tcp {
        /// The listener (non-blocking).
        listener: TcpListener,
        /// Connected clients.
        clients: Vec<TcpStreamClient>,
    },
    /// A pseudo-terminal.
    Pty(Pty),
}

/// A connected tracker client (opaque).
#[derive(Debug)]
pub struct TcpStreamClient(Client);

impl TrackerPort {
    /// Binds a TCP listener at `addr` (non-blocking).
    pub fn bind(addr: &str) -> io::Result<Self> {
        let listener = TcpListener::bind(addr)?;
        listener.set_nonblocking(true)?;
        Ok(Self::Tcp {
            listener,
            clients: Vec::new(),
        })
    }

    /// Opens a pty for the tracker.
    pub fn pty() -> io::Result<Self> {
        Ok(Self::Pty(Pty::open()?))
    }

    /// The TCP address, if it is a listener.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match self {
            Self::Tcp { listener, .. } => listener.local_addr().ok(),
            _ => None,
        }
    }

    /// The pty's path, if it is one.
    pub fn pty_path(&self) -> Option<&Path> {
        match self {
            Self::Pty(p) => Some(p.path()),
            _ => None,
        }
    }

    /// Accepts waiting clients (up to [`MAX_CLIENTS`]) and forgets those that left.
    pub fn accept(&mut self) {
        let Self::Tcp { listener, clients } = self else {
            return;
        };
        // Those that left make room before the newcomers are counted.
        clients.retain_mut(|c| c.0.drain_input());
        loop {
            match listener.accept() {
                Ok((stream, _)) => {
                    if clients.len() >= MAX_CLIENTS || stream.set_nonblocking(true).is_err() {
                        continue;
                    }
                    let _ = stream.set_nodelay(true);
                    clients.push(TcpStreamClient(Client {
                        stream,
                        backlog: Vec::new(),
                    }));
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
    }

    /// Streams `samples` to whoever listens.
    pub fn send(&mut self, samples: &[TrackerSample]) {
        if samples.is_empty() {
            return;
        }
        let mut buf = [0u8; TRACKER_FRAME_MAX];
        for s in samples {
            let Some(frame) = sample_frame(s, &mut buf) else {
                continue;
            };
            match self {
                Self::None => {}
                Self::Tcp { clients, .. } => clients.retain_mut(|c| c.0.send(frame)),
                Self::Pty(p) => p.write_line(frame),
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::net::TcpListener;

    /// One poll reads a bounded share of what a client sent and leaves the rest unread; the
    /// client's close is seen once it is all read.
    #[test]
    fn a_client_that_floods_the_port_is_drained_a_bounded_share_per_poll() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let mut sender = TcpStream::connect(listener.local_addr().unwrap()).unwrap();
        let (stream, _) = listener.accept().unwrap();
        let sent = 8 * DRAIN_PER_POLL;
        sender.write_all(&vec![0u8; sent]).unwrap();
        drop(sender);
        stream.set_nonblocking(true).unwrap();
        let mut client = Client {
            stream,
            backlog: Vec::new(),
        };
        // Wait until every byte has arrived, then one poll must leave most of them.
        let mut peek = vec![0u8; sent + 1];
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        while client.stream.peek(&mut peek).unwrap_or(0) < sent {
            assert!(
                std::time::Instant::now() < deadline,
                "the bytes never arrived"
            );
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert!(client.drain_input());
        let left = client.stream.peek(&mut peek).unwrap();
        assert!(
            left >= sent - DRAIN_PER_POLL - 1024,
            "{left} of {sent} left"
        );
        let mut polls = 1;
        while client.drain_input() {
            polls += 1;
            assert!(polls < 100, "the closed client was never seen");
        }
        assert!(polls >= sent / (DRAIN_PER_POLL + 1024), "{polls} polls");
    }
}
