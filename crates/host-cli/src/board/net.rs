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

/// How late the host's own loop may send a batch (us), on top of the link's measured round
/// trip: a general-purpose OS on a busy machine deschedules a process for tens of ms.
const REMOTE_SCHEDULING_MARGIN_US: u64 = 100_000;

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
            tracker: tracker
                .map(|t| {
                    TrackerLink::open(t)
                        .map_err(|e| io::Error::new(e.kind(), format!("the tracker at {t}: {e}")))
                })
                .transpose()?,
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
    /// The last bytes received, for the board's one-line refusal before it closes.
    tail: Vec<u8>,
}

/// The pre-shared token of a board reached over the network: the environment variable
/// `ZEROSLACK_TOKEN`, or the first line of the file `ZEROSLACK_TOKEN_FILE` names.
fn token() -> io::Result<Option<String>> {
    if let Ok(t) = std::env::var("ZEROSLACK_TOKEN") {
        return Ok(Some(t.trim().to_owned()).filter(|t| !t.is_empty()));
    }
    match std::env::var("ZEROSLACK_TOKEN_FILE") {
        Ok(path) => {
            let text = std::fs::read_to_string(&path).map_err(|e| {
                io::Error::new(e.kind(), format!("ZEROSLACK_TOKEN_FILE {path}: {e}"))
            })?;
            Ok(Some(text.lines().next().unwrap_or("").trim().to_owned()).filter(|t| !t.is_empty()))
        }
        Err(_) => Ok(None),
    }
}

impl Tcp {
    /// Connects to the board at `addr` and, if given, its tracker at `tracker_addr` (see
    /// [`Serial::open`] for the forms it takes). With a token (the environment variable
    /// `ZEROSLACK_TOKEN`, or the first line of the file `ZEROSLACK_TOKEN_FILE` names) the
    /// session opens with the board's authentication line, `ZSAUTH <token>`.
    pub fn connect(addr: &str, tracker_addr: Option<&str>) -> io::Result<Self> {
        let mut stream = TcpStream::connect(addr)
            .map_err(|e| io::Error::new(e.kind(), format!("cannot reach the board: {e}")))?;
        stream.set_nodelay(true)?;
        stream.set_read_timeout(Some(Duration::from_millis(1)))?;
        if let Some(t) = token()? {
            stream.write_all(format!("ZSAUTH {t}\n").as_bytes())?;
        }
        Ok(Self {
            stream,
            remote: Remote::open(tracker_addr)?,
            addr: addr.to_owned(),
            tail: Vec::new(),
        })
    }
}

/// The board's refusal line (`firmware-sim: refused: ...`) in `tail`, if any.
fn refusal(tail: &[u8]) -> Option<String> {
    let text = String::from_utf8_lossy(tail);
    let at = text.find("refused: ")?;
    let line = text.get(at..)?.lines().next()?.trim().to_owned();
    Some(format!("the board {line}"))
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
        let start = out.len();
        let r = read_available(&mut self.stream, out);
        let new = out.get(start..).unwrap_or(&[]);
        self.tail.extend_from_slice(new);
        let excess = self.tail.len().saturating_sub(512);
        self.tail.drain(..excess);
        match r {
            Err(e) if e.kind() == ErrorKind::UnexpectedEof => match refusal(&self.tail) {
                Some(why) => Err(io::Error::new(ErrorKind::ConnectionRefused, why)),
                None => Err(e),
            },
            other => other,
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
    fn scheduling_margin_us(&self) -> u64 {
        REMOTE_SCHEDULING_MARGIN_US
    }
    fn may_lose_frames(&self) -> bool {
        true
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
    fn scheduling_margin_us(&self) -> u64 {
        REMOTE_SCHEDULING_MARGIN_US
    }
    fn may_lose_frames(&self) -> bool {
        true
    }
    fn describe(&self) -> String {
        format!("serial {}", self.path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    /// A port on loopback that nothing listens on (bound, then closed).
    fn closed_port() -> String {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap().to_string();
        drop(l);
        addr
    }

    #[test]
    fn an_unreachable_tracker_is_named_as_the_tracker_and_an_unreachable_board_as_the_board() {
        let board = TcpListener::bind("127.0.0.1:0").unwrap();
        let board_addr = board.local_addr().unwrap().to_string();
        let tracker = closed_port();
        let e = Tcp::connect(&board_addr, Some(&tracker)).unwrap_err();
        assert!(
            e.to_string()
                .starts_with(&format!("the tracker at {tracker}: ")),
            "{e}"
        );
        let e = Tcp::connect(&closed_port(), None).unwrap_err();
        assert!(e.to_string().starts_with("cannot reach the board: "), "{e}");
        assert!(Tcp::connect(&board_addr, None).is_ok());
    }
}
