//! Transports to a standalone board: TCP (`--connect HOST:PORT`) or a serial port / pty
//! (`--serial PATH`). The bench's EM tracker is read from its own link, a TCP port or a
//! serial device ([`super::tracker`]).

use std::fs::{File, OpenOptions};
use std::io::{self, ErrorKind, Read, Write};
use std::net::TcpStream;
use std::os::fd::AsFd;
use std::time::{Duration, Instant};

use zeroslack_core::protocol::{TrackerSample, TrackerStats};

use super::tracker::TrackerLink;
use super::transport::Transport;

/// Ticks queued ahead of a standalone board: 250 ms at 1 kHz in real time, enough for
/// scheduling jitter of the host and the link (and for boards run faster than real time).
const REMOTE_LEAD_TICKS: u32 = 250;

/// What a remote board's transports share: the host's clock since connecting and the
/// tracker, a separate device.
#[derive(Debug)]
struct Remote {
    tracker: Option<TrackerLink>,
    start: Instant,
}

impl Remote {
    fn open(tracker: Option<&str>) -> io::Result<Self> {
        Ok(Self {
            tracker: tracker.map(TrackerLink::open).transpose()?,
            start: Instant::now(),
        })
    }

    fn now_us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    fn tracker(&mut self) -> io::Result<Vec<TrackerSample>> {
        self.tracker
            .as_mut()
            .map_or(Ok(Vec::new()), TrackerLink::samples)
    }

    fn tracker_stats(&self) -> Option<TrackerStats> {
        self.tracker.as_ref().map(TrackerLink::stats)
    }
}

/// A board over TCP.
#[derive(Debug)]
pub struct Tcp {
    stream: TcpStream,
    remote: Remote,
    addr: String,
}

impl Tcp {
    /// Connects to the board at `addr` and, if given, its tracker at `tracker_addr` (see
    /// [`Serial::open`] for the forms it takes).
    pub fn connect(addr: &str, tracker_addr: Option<&str>) -> io::Result<Self> {
        let stream = TcpStream::connect(addr)?;
        stream.set_nodelay(true)?;
        stream.set_read_timeout(Some(Duration::from_millis(1)))?;
        Ok(Self {
            stream,
            remote: Remote::open(tracker_addr)?,
            addr: addr.to_owned(),
        })
    }
}

fn read_available(source: &mut impl Read, out: &mut Vec<u8>) -> io::Result<()> {
    let mut buf = [0u8; 8192];
    loop {
        match source.read(&mut buf) {
            Ok(0) => {
                return Err(io::Error::new(
                    ErrorKind::UnexpectedEof,
                    "the board closed the connection",
                ));
            }
            Ok(n) => {
                out.extend_from_slice(buf.get(..n).unwrap_or(&[]));
                if n < buf.len() {
                    return Ok(());
                }
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                return Ok(());
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
}

impl Transport for Tcp {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.stream.write_all(bytes)
    }
    fn poll(&mut self, out: &mut Vec<u8>) -> io::Result<()> {
        read_available(&mut self.stream, out)
    }
    fn now_us(&self) -> u64 {
        self.remote.now_us()
    }
    fn tracker(&mut self) -> io::Result<Vec<TrackerSample>> {
        self.remote.tracker()
    }
    fn tracker_stats(&self) -> Option<TrackerStats> {
        self.remote.tracker_stats()
    }
    fn min_lead_ticks(&self) -> u32 {
        REMOTE_LEAD_TICKS
    }
    fn describe(&self) -> String {
        format!("tcp {}", self.addr)
    }
}

/// A board on a serial port or pseudo-terminal, in raw mode.
#[derive(Debug)]
pub struct Serial {
    port: File,
    remote: Remote,
    path: String,
}

pub(super) fn open_raw(path: &str) -> io::Result<File> {
    use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
    let file = OpenOptions::new().read(true).write(true).open(path)?;
    let mut attrs = tcgetattr(file.as_fd()).map_err(io::Error::from)?;
    cfmakeraw(&mut attrs);
    tcsetattr(file.as_fd(), SetArg::TCSANOW, &attrs).map_err(io::Error::from)?;
    Ok(file)
}

pub(super) fn set_nonblocking(file: &File) -> io::Result<()> {
    use nix::fcntl::{FcntlArg, OFlag, fcntl};
    let flags = fcntl(file.as_fd(), FcntlArg::F_GETFL).map_err(io::Error::from)?;
    let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
    fcntl(file.as_fd(), FcntlArg::F_SETFL(flags)).map_err(io::Error::from)?;
    Ok(())
}

impl Serial {
    /// Opens the board's device at `path` (raw mode) and, if given, the tracker's device or
    /// TCP address (`HOST:PORT` when it contains a colon and is not a path).
    pub fn open(path: &str, tracker: Option<&str>) -> io::Result<Self> {
        let port = open_raw(path)?;
        set_nonblocking(&port)?;
        Ok(Self {
            port,
            remote: Remote::open(tracker)?,
            path: path.to_owned(),
        })
    }
}

impl Transport for Serial {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        let mut rest = bytes;
        while !rest.is_empty() {
            match self.port.write(rest) {
                Ok(n) => rest = rest.get(n..).unwrap_or(&[]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_micros(200));
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }
    fn poll(&mut self, out: &mut Vec<u8>) -> io::Result<()> {
        use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
        let mut fds = [PollFd::new(self.port.as_fd(), PollFlags::POLLIN)];
        // Wait up to one millisecond for bytes, like one board tick.
        let _ = poll(&mut fds, PollTimeout::from(1u8));
        let mut buf = [0u8; 8192];
        loop {
            match self.port.read(&mut buf) {
                Ok(0) => return Ok(()),
                Ok(n) => out.extend_from_slice(buf.get(..n).unwrap_or(&[])),
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
    }
    fn now_us(&self) -> u64 {
        self.remote.now_us()
    }
    fn tracker(&mut self) -> io::Result<Vec<TrackerSample>> {
        self.remote.tracker()
    }
    fn tracker_stats(&self) -> Option<TrackerStats> {
        self.remote.tracker_stats()
    }
    fn min_lead_ticks(&self) -> u32 {
        REMOTE_LEAD_TICKS
    }
    fn describe(&self) -> String {
        format!("serial {}", self.path)
    }
}
