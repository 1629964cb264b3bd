//! The standalone board: the firmware and the plant served to one host at a time over TCP or a
//! pseudo-terminal, paced by the wall clock, with the EM tracker on its own port.
//!
//! **Pacing.** Tick `n` runs when `n / (tick_hz * speed)` seconds of wall time have passed
//! since the server started (`speed` simulated seconds per wall second, 1 = real time). The
//! schedule is absolute, so a slow iteration is caught up by running the ticks that are due
//! (at most [`MAX_BURST`] between two polls of the links) and the simulated clock never
//! drifts from the wall clock; a machine too slow for `speed` runs flat out and falls behind.
//! How far behind is measured ([`crate::pacing`]): the ticks more than
//! [`crate::pacing::LATE_BOUND`] late and the worst lag are in the board's status
//! ([`zeroslack_core::protocol::Pacing`]) and the [`Snapshot`], and the board's log (stderr)
//! says when it falls behind.
//!
//! **Hosts.** The board keeps running and keeps its state whether a host is connected or
//! not, like a real board when its cable is pulled: the next host finds it as the last one
//! left it (holding after the watchdog fired, say). Over TCP one host is served at a time; a
//! second host that connects while one is connected is **refused**: it is sent one line,
//! `firmware-sim: refused: another host is connected ...`, and its connection closed. A host
//! whose connection has closed is not connected, even before the board has read its end: one
//! that goes away and comes straight back is served.
//!
//! **Access.** With a pre-shared token ([`ServerConfig::token`]; the binary requires one when
//! it listens on anything but loopback) a TCP host must open with the line
//! `ZSAUTH <token>\n` ([`AUTH_PREFIX`]) within [`AUTH_TIMEOUT`]; one that does not, or gives
//! another token, is sent `firmware-sim: refused: ...` and closed, counted in
//! [`Snapshot::hosts_unauthorised`] and logged on stderr. Without a token the line is
//! optional (skipped when sent). The token is compared in constant time.
//!
//! **Input limits.** A frame longer than the protocol's largest is dropped by the board's
//! decoder (counted as oversize); the server reads a host's bytes only while fewer than
//! [`RX_BACKLOG`] wait for the board, so a host that sends faster than the board reads is
//! slowed by TCP's flow control instead of growing the board's buffer. A pty is a device,
//! not a connection: whoever opens it talks to the board, and output nobody reads is
//! discarded once the pty's buffer is full (a host should open a session with `Hello`, which
//! is answered with its own session id, and ignore what arrives before).
//!
//! **Output.** What the board sends while no host is connected is discarded (a UART with
//! nobody listening). A host that does not read fast enough loses whole chunks of output
//! beyond [`TX_BACKLOG`] bytes; telemetry is lossy by design and the reliable sender recovers
//! lost answers.
//!
//! **Catheters.** Between patients the catheter is released and another attached. With
//! [`ServerConfig::catheters`] the bench does it: every time the board reaches released
//! (after `Release`, its rods retracted into the fan lock), the catheter attached is detached
//! and the next in the list attached (`None`: none), cycling through the plant file's own
//! catheter and the list. The swap happens at the only moment the fan lock allows it and
//! needs no second channel: the host's `Release` is the request.
//!
//! The tracker is a separate device ([`crate::tracker_server`]), never reached through the
//! board's protocol.
//!
//! In-process use (the host CLI's tests): [`spawn`] runs a [`Server`] on its own thread and
//! returns a [`ServerHandle`] that stops it.

use std::fs::File;
use std::io::{self, ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardState, FaultKind, Pacing};

use crate::pacing::{self, LagMeter};
use crate::plant::{FrontConfig, PlantConfig, TENDONS};
use crate::sim::{SimError, Simulator};
use crate::tracker_server::TrackerPort;
use zeroslack_firmware::FirmwareConfig;

/// Most ticks run between two polls of the links when catching up.
pub const MAX_BURST: u32 = 50;
/// Bytes of board output kept for a host that does not read fast enough.
pub const TX_BACKLOG: usize = 256 * 1024;
/// Bytes from the host waiting for the board beyond which the server stops reading the host.
pub const RX_BACKLOG: usize = 64 * 1024;
/// How a TCP host's authentication line starts; the token and a newline follow.
pub const AUTH_PREFIX: &[u8] = b"ZSAUTH ";
/// Longest authentication line (bytes).
pub const AUTH_LINE_MAX: usize = 256;
/// How long a TCP host has to authenticate when a token is required.
pub const AUTH_TIMEOUT: Duration = Duration::from_secs(2);

/// What the server simulates and how fast.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// The plant (the world).
    pub plant: PlantConfig,
    /// The controller's calibration at boot.
    pub calibration: CatheterParams<TENDONS>,
    /// The firmware's constants.
    pub firmware: FirmwareConfig,
    /// Simulated seconds per wall-clock second: 1 = real time, 10 = ten times faster.
    pub speed: f64,
    /// The pre-shared token a TCP host must present, if any (see the module docs).
    pub token: Option<String>,
    /// The catheters the bench attaches in turn after the plant's own, one at each release
    /// (`None`: leave none attached); empty: the plant's own stays (see the module docs).
    pub catheters: Vec<Option<FrontConfig>>,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            plant: PlantConfig::default(),
            calibration: CatheterParams::default(),
            firmware: FirmwareConfig::default(),
            speed: 1.0,
            token: None,
            catheters: Vec::new(),
        }
    }
}

/// Why the server stopped or could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The simulator refused its configuration or a step.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A socket or the pty failed.
    #[error("{0}")]
    Io(#[from] io::Error),
    /// `speed` is not a finite number > 0.
    #[error("speed {0} must be a finite number > 0")]
    Speed(f64),
    /// The server thread panicked (a bug).
    #[error("the server thread panicked")]
    Panicked,
}

/// A pseudo-terminal in raw mode: the board holds the master, a host opens [`Pty::path`] as
/// it would a USB or UART board.
#[derive(Debug)]
pub struct Pty {
    master: File,
    // Kept open so the pty stays configured (raw) and never hangs up between hosts.
    slave: OwnedFd,
    path: PathBuf,
}

impl Pty {
    /// Opens a new pty (raw mode, non-blocking master).
    pub fn open() -> io::Result<Self> {
        use nix::fcntl::{FcntlArg, OFlag, fcntl};
        use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
        let pty = nix::pty::openpty(None, None).map_err(io::Error::from)?;
        let mut t = tcgetattr(&pty.slave).map_err(io::Error::from)?;
        cfmakeraw(&mut t);
        tcsetattr(&pty.slave, SetArg::TCSANOW, &t).map_err(io::Error::from)?;
        let path = nix::unistd::ttyname(&pty.slave).map_err(io::Error::from)?;
        fcntl(&pty.master, FcntlArg::F_SETFL(OFlag::O_NONBLOCK)).map_err(io::Error::from)?;
        Ok(Self {
            master: File::from(pty.master),
            slave: pty.slave,
            path,
        })
    }

    /// The device a host opens (`/dev/pts/N`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Discards what was written to the host but not read (nobody is reading).
    fn discard_unread(&self) {
        let _ = nix::sys::termios::tcflush(&self.slave, nix::sys::termios::FlushArg::TCIFLUSH);
    }

    /// Writes one line whole; when the pty's buffer is full (nobody reads), discards what
    /// is unread, this line included, so a reader never sees part of a line.
    pub(crate) fn write_line(&self, line: &[u8]) {
        let mut written = 0;
        while written < line.len() {
            match (&self.master).write(line.get(written..).unwrap_or(&[])) {
                Ok(0) => break,
                Ok(n) => written += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => {
                    self.discard_unread();
                    break;
                }
            }
        }
    }
}

/// Where the board meets its host.
#[derive(Debug)]
pub enum BoardPort {
    /// A TCP listener: one host at a time.
    Tcp(TcpListener),
    /// A pseudo-terminal.
    Pty(Pty),
}

impl BoardPort {
    /// Binds a TCP listener at `addr` (non-blocking).
    pub fn bind(addr: &str) -> io::Result<Self> {
        let l = TcpListener::bind(addr)?;
        l.set_nonblocking(true)?;
        Ok(Self::Tcp(l))
    }

    /// The TCP address, if it is a listener.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match self {
            Self::Tcp(l) => l.local_addr().ok(),
            Self::Pty(_) => None,
        }
    }

    /// The pty's path, if it is one.
    pub fn pty_path(&self) -> Option<&Path> {
        match self {
            Self::Tcp(_) => None,
            Self::Pty(p) => Some(p.path()),
        }
    }
}

/// Where a TCP host is in its authentication.
#[derive(Debug)]
enum Auth {
    /// Bytes received so far, before the board sees any.
    Pending(Vec<u8>),
    /// Authenticated (or no token required): bytes go to the board.
    Done,
}

/// A connected TCP host.
#[derive(Debug)]
struct Host {
    stream: TcpStream,
    auth: Auth,
    since: Instant,
}

/// `a == b` in time independent of where they differ.
fn same_token(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// What the authentication of `pending` (the host's first bytes) decides.
#[derive(Debug, PartialEq, Eq)]
enum Verdict {
    /// Not enough bytes yet.
    Wait,
    /// Accepted: these bytes (after the line, if any) go to the board.
    Accept(Vec<u8>),
    /// Refused, with why.
    Refuse(&'static str),
}

fn authenticate(pending: &[u8], token: Option<&str>) -> Verdict {
    let n = pending.len().min(AUTH_PREFIX.len());
    let prefixed = pending.get(..n) == AUTH_PREFIX.get(..n);
    if !prefixed {
        return match token {
            Some(_) => Verdict::Refuse("this board requires a pre-shared token (ZEROSLACK_TOKEN)"),
            None => Verdict::Accept(pending.to_vec()),
        };
    }
    let Some(end) = pending.iter().position(|b| *b == b'\n') else {
        return if pending.len() > AUTH_LINE_MAX {
            Verdict::Refuse("authentication line too long")
        } else {
            Verdict::Wait
        };
    };
    let line = pending.get(AUTH_PREFIX.len()..end).unwrap_or(&[]);
    let rest = pending.get(end + 1..).unwrap_or(&[]).to_vec();
    match token {
        None => Verdict::Accept(rest),
        Some(t) if same_token(t.as_bytes(), line.trim_ascii()) => Verdict::Accept(rest),
        Some(_) => Verdict::Refuse("wrong token"),
    }
}

/// Sends `why` to a refused host as one line and closes its connection.
fn refuse(mut stream: TcpStream, why: &str) {
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_write_timeout(Some(Duration::from_millis(100)));
    let _ = stream.write_all(format!("firmware-sim: refused: {why}\n").as_bytes());
    let _ = stream.shutdown(std::net::Shutdown::Both);
}

/// The board's link to its host: the port and the connected host, if any.
#[derive(Debug)]
struct HostLink {
    port: BoardPort,
    host: Option<Host>,
    token: Option<String>,
    backlog: Vec<u8>,
    hosts_served: u64,
    hosts_refused: u64,
    hosts_unauthorised: u64,
    dropped_bytes: u64,
}

fn would_block(e: &io::Error) -> bool {
    matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut)
}

impl HostLink {
    fn new(port: BoardPort, token: Option<String>) -> io::Result<Self> {
        if let BoardPort::Tcp(l) = &port {
            l.set_nonblocking(true)?;
        }
        Ok(Self {
            port,
            host: None,
            token,
            backlog: Vec::new(),
            hosts_served: 0,
            hosts_refused: 0,
            hosts_unauthorised: 0,
            dropped_bytes: 0,
        })
    }

    /// Whether a host is connected and authenticated (a pty always is).
    fn connected(&self) -> bool {
        match self.port {
            BoardPort::Tcp(_) => matches!(
                self.host,
                Some(Host {
                    auth: Auth::Done,
                    ..
                })
            ),
            BoardPort::Pty(_) => true,
        }
    }

    /// Whether the connected host has gone with nothing left unread: its side closed, or the
    /// connection broke. What it sent before closing is still to be read while `peek` sees it.
    fn host_gone(&self) -> bool {
        let Some(h) = &self.host else {
            return false;
        };
        match h.stream.peek(&mut [0u8; 1]) {
            Ok(0) => true,
            Ok(_) => false,
            Err(e) => !(would_block(&e) || e.kind() == ErrorKind::Interrupted),
        }
    }

    /// Accepts a waiting host (or refuses it when one is connected). A host that left is
    /// forgotten first, so one that reconnects at once after closing is not refused for
    /// its own old connection.
    fn accept(&mut self) {
        let BoardPort::Tcp(listener) = &self.port else {
            return;
        };
        loop {
            match listener.accept() {
                Ok((stream, peer)) => {
                    if self.host_gone() {
                        self.host = None;
                        self.backlog.clear();
                    }
                    if self.host.is_some() {
                        self.hosts_refused += 1;
                        eprintln!("firmware-sim: refused {peer}: another host is connected");
                        refuse(
                            stream,
                            "another host is connected to this board; try again when it disconnects",
                        );
                        continue;
                    }
                    if stream.set_nonblocking(true).is_err() {
                        continue;
                    }
                    let _ = stream.set_nodelay(true);
                    self.host = Some(Host {
                        stream,
                        auth: Auth::Pending(Vec::new()),
                        since: Instant::now(),
                    });
                    self.backlog.clear();
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
    }

    /// Feeds a host's first bytes to the authentication; moves what follows it to the board.
    fn authenticate(&mut self, bytes: &[u8], sim: &mut Simulator) {
        let Some(host) = self.host.as_mut() else {
            return;
        };
        let Auth::Pending(pending) = &mut host.auth else {
            sim.host_write(bytes);
            return;
        };
        pending.extend_from_slice(bytes);
        let verdict = authenticate(pending, self.token.as_deref());
        let verdict = match verdict {
            Verdict::Wait if self.token.is_some() && host.since.elapsed() > AUTH_TIMEOUT => {
                Verdict::Refuse("no token within the time allowed")
            }
            v => v,
        };
        match verdict {
            Verdict::Wait => {}
            Verdict::Accept(rest) => {
                host.auth = Auth::Done;
                self.hosts_served += 1;
                sim.host_write(&rest);
            }
            Verdict::Refuse(why) => {
                self.hosts_unauthorised += 1;
                if let Some(h) = self.host.take() {
                    let peer = h
                        .stream
                        .peer_addr()
                        .map_or_else(|_| "a host".to_owned(), |a| a.to_string());
                    eprintln!("firmware-sim: refused {peer}: {why}");
                    refuse(h.stream, why);
                }
            }
        }
    }

    /// Moves what the host sent into the board, while the board keeps up.
    fn receive(&mut self, sim: &mut Simulator) {
        let mut buf = [0u8; 4096];
        let mut gone = false;
        if self.host.is_some() {
            // A host that waits to authenticate but sends nothing is timed out here.
            self.authenticate(&[], sim);
        }
        for _ in 0..16 {
            if sim.host_pending() >= RX_BACKLOG {
                break;
            }
            let r = match (&self.port, self.host.as_mut()) {
                (BoardPort::Pty(p), _) => (&p.master).read(&mut buf),
                (BoardPort::Tcp(_), Some(h)) => h.stream.read(&mut buf),
                (BoardPort::Tcp(_), None) => return,
            };
            match r {
                Ok(0) => {
                    gone = matches!(self.port, BoardPort::Tcp(_));
                    break;
                }
                Ok(n) => {
                    let bytes = buf.get(..n).unwrap_or(&[]);
                    match self.port {
                        BoardPort::Pty(_) => sim.host_write(bytes),
                        BoardPort::Tcp(_) => self.authenticate(bytes, sim),
                    }
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if would_block(&e) => break,
                Err(_) => {
                    gone = matches!(self.port, BoardPort::Tcp(_));
                    break;
                }
            }
        }
        if gone {
            self.disconnect();
        }
    }

    fn disconnect(&mut self) {
        self.host = None;
        self.backlog.clear();
    }

    /// Sends what the board wrote, keeping up to [`TX_BACKLOG`] bytes for a slow host.
    fn send(&mut self, out: &[u8]) {
        if !self.connected() {
            return;
        }
        if self.backlog.len() + out.len() <= TX_BACKLOG {
            self.backlog.extend_from_slice(out);
        } else {
            self.dropped_bytes += out.len() as u64;
        }
        let mut written = 0;
        let mut gone = false;
        while written < self.backlog.len() {
            let rest = self.backlog.get(written..).unwrap_or(&[]);
            let r = match (&self.port, self.host.as_mut()) {
                (BoardPort::Pty(p), _) => (&p.master).write(rest),
                (BoardPort::Tcp(_), Some(h)) => h.stream.write(rest),
                (BoardPort::Tcp(_), None) => break,
            };
            match r {
                Ok(0) => break,
                Ok(n) => written += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if would_block(&e) => {
                    if let BoardPort::Pty(p) = &self.port {
                        // The pty's buffer is full: nobody reads it. Start afresh.
                        p.discard_unread();
                        self.dropped_bytes += self.backlog.len() as u64;
                        written = self.backlog.len();
                    }
                    break;
                }
                Err(_) => {
                    gone = true;
                    break;
                }
            }
        }
        self.backlog.drain(..written.min(self.backlog.len()));
        if gone {
            self.disconnect();
        }
    }
}

/// What the server shares with its handle while it runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// The board's state.
    pub state: BoardState,
    /// The latched fault, if any.
    pub fault: Option<FaultKind>,
    /// The next board tick.
    pub tick: u32,
    /// Whether a host is connected (TCP; always false for a pty).
    pub host_connected: bool,
    /// Hosts served since the start.
    pub hosts_served: u64,
    /// Hosts refused because another was connected.
    pub hosts_refused: u64,
    /// Hosts refused for a missing or wrong token.
    pub hosts_unauthorised: u64,
    /// The tick at which the board entered its present state.
    pub state_since: u32,
    /// The board's tension estimates (N), spool side.
    pub tension_n: [f64; TENDONS],
    /// The board tick at which bytes from the host last reached the board.
    pub last_rx_tick: u32,
    /// How far the ticks ran behind the wall clock.
    pub pacing: Pacing,
    /// The watchdog time the host configured (ms of board time; 0: off).
    pub watchdog_ms: u16,
}

/// The board, its links and its clock.
#[derive(Debug)]
pub struct Server {
    sim: Simulator,
    link: HostLink,
    tracker: TrackerPort,
    speed: f64,
    stop: Arc<AtomicBool>,
    snapshot: Arc<Mutex<Snapshot>>,
    state: BoardState,
    state_since: u32,
    last_rx_tick: u32,
    /// The bench's catheters, the plant's own first, and the index of the attached one.
    bench: Vec<Option<FrontConfig>>,
    attached: usize,
    lag: LagMeter,
}

impl Server {
    /// A server of `config` on `board`, with the tracker on `tracker`.
    pub fn new(
        config: ServerConfig,
        board: BoardPort,
        tracker: TrackerPort,
    ) -> Result<Self, ServerError> {
        if !(config.speed.is_finite() && config.speed > 0.0) {
            return Err(ServerError::Speed(config.speed));
        }
        let mut bench = Vec::new();
        if !config.catheters.is_empty() {
            bench.push(Some(FrontConfig::of(&config.plant)));
            bench.extend(config.catheters);
        }
        let sim = Simulator::new(config.plant, config.calibration, config.firmware)?;
        let snapshot = Snapshot {
            state: sim.firmware().state(),
            fault: None,
            tick: 0,
            host_connected: false,
            hosts_served: 0,
            hosts_refused: 0,
            hosts_unauthorised: 0,
            state_since: 0,
            tension_n: [0.0; TENDONS],
            last_rx_tick: 0,
            pacing: Pacing::default(),
            watchdog_ms: sim.firmware().board_config().watchdog_ms,
        };
        Ok(Self {
            sim,
            link: HostLink::new(board, config.token)?,
            tracker,
            speed: config.speed,
            stop: Arc::new(AtomicBool::new(false)),
            snapshot: Arc::new(Mutex::new(snapshot)),
            state: snapshot.state,
            state_since: 0,
            last_rx_tick: 0,
            bench,
            attached: 0,
            lag: LagMeter::default(),
        })
    }

    /// Swaps the catheter for the bench's next one, the board being released. A swap the
    /// plant refuses (a rod forward) leaves the catheter in place, and says so on stderr.
    fn swap_catheter(&mut self) {
        if self.bench.is_empty() {
            return;
        }
        let next = (self.attached + 1) % self.bench.len();
        let result = match self.sim.plant().attached() {
            true => self.sim.detach_catheter().map(|_| ()),
            false => Ok(()),
        }
        .and_then(|()| match self.bench.get(next) {
            Some(Some(front)) => self.sim.attach_catheter(front),
            _ => Ok(()),
        });
        match result {
            Ok(()) => {
                self.attached = next;
                let id = match self.bench.get(next) {
                    Some(Some(f)) => f.id().map_or("no id".to_owned(), |i| format!("id {i}")),
                    _ => "none".to_owned(),
                };
                eprintln!("firmware-sim: bench: catheter {next} attached ({id})");
            }
            Err(e) => eprintln!("firmware-sim: bench: catheter not swapped: {e}"),
        }
    }

    /// The board's TCP address, if it listens on one.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.link.port.local_addr()
    }

    /// The board's pty, if it is on one.
    pub fn pty_path(&self) -> Option<&Path> {
        self.link.port.pty_path()
    }

    /// The tracker's port.
    pub fn tracker(&self) -> &TrackerPort {
        &self.tracker
    }

    /// Set to true to make [`Self::run`] return.
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.stop)
    }

    /// The state shared with a [`ServerHandle`].
    pub fn snapshot(&self) -> Arc<Mutex<Snapshot>> {
        Arc::clone(&self.snapshot)
    }

    fn publish(&self) {
        let s = Snapshot {
            state: self.sim.firmware().state(),
            fault: self.sim.firmware().fault(),
            tick: self.sim.board_tick(),
            host_connected: self.link.connected() && self.link.host.is_some(),
            hosts_served: self.link.hosts_served,
            hosts_refused: self.link.hosts_refused,
            hosts_unauthorised: self.link.hosts_unauthorised,
            state_since: self.state_since,
            tension_n: self.tensions(),
            last_rx_tick: self.last_rx_tick,
            pacing: self.lag.pacing(),
            watchdog_ms: self.sim.firmware().board_config().watchdog_ms,
        };
        *self.snapshot.lock().unwrap_or_else(PoisonError::into_inner) = s;
    }

    fn tensions(&self) -> [f64; TENDONS] {
        let mut out = [0.0; TENDONS];
        for (o, t) in out
            .iter_mut()
            .zip(self.sim.firmware().status().tension_n.iter())
        {
            *o = f64::from(*t);
        }
        out
    }

    /// Runs until the stop flag is set; returns the simulator as it was left.
    pub fn run(mut self) -> Result<Simulator, ServerError> {
        let start = Instant::now();
        let hz = f64::from(self.sim.tick_hz());
        let ticks_per_s = hz * self.speed;
        let mut done: u64 = 0;
        let mut out = Vec::new();
        while !self.stop.load(Ordering::Relaxed) {
            let pending = self.sim.host_pending();
            self.link.receive(&mut self.sim);
            self.link.accept();
            self.tracker.accept();
            if self.sim.host_pending() > pending {
                self.last_rx_tick = self.sim.board_tick();
            }
            let due = (start.elapsed().as_secs_f64() * ticks_per_s) as u64;
            let mut burst = 0;
            while done < due && burst < MAX_BURST {
                let due_at = Duration::from_secs_f64((done + 1) as f64 / ticks_per_s);
                self.lag.record(start.elapsed().saturating_sub(due_at));
                self.sim.set_pacing(self.lag.pacing());
                self.sim.tick()?;
                done += 1;
                burst += 1;
                let state = self.sim.firmware().state();
                if state != self.state {
                    self.state = state;
                    self.state_since = self.sim.board_tick().wrapping_sub(1);
                    if state == BoardState::Released {
                        self.swap_catheter();
                    }
                }
            }
            out.clear();
            self.sim.host_read(&mut out);
            self.link.send(&out);
            self.tracker.send(&self.sim.tracker_samples());
            if burst > 0 {
                self.publish();
                if let Some(line) = self.lag.log_line(Instant::now()) {
                    eprintln!("firmware-sim: {line}");
                }
            }
            if done >= due {
                // Sleep until the next tick is due, but poll the links at least every ms.
                let next = Duration::from_secs_f64((done + 1) as f64 / ticks_per_s);
                let wait = next.saturating_sub(start.elapsed());
                std::thread::sleep(wait.min(Duration::from_millis(1)));
            }
        }
        self.publish();
        if self.lag.pacing().late_ticks > 0 {
            eprintln!("firmware-sim: {}", pacing::describe(&self.lag.pacing()));
        }
        Ok(self.sim)
    }
}

/// A server running on its own thread.
#[derive(Debug)]
pub struct ServerHandle {
    stop: Arc<AtomicBool>,
    snapshot: Arc<Mutex<Snapshot>>,
    addr: Option<SocketAddr>,
    pty: Option<PathBuf>,
    tracker_addr: Option<SocketAddr>,
    tracker_pty: Option<PathBuf>,
    thread: Option<JoinHandle<Result<Simulator, ServerError>>>,
}

impl ServerHandle {
    /// The board's TCP address, if any.
    pub fn addr(&self) -> Option<SocketAddr> {
        self.addr
    }

    /// The board's pty, if any.
    pub fn pty_path(&self) -> Option<&Path> {
        self.pty.as_deref()
    }

    /// The tracker's TCP address, if any.
    pub fn tracker_addr(&self) -> Option<SocketAddr> {
        self.tracker_addr
    }

    /// The tracker's pty, if any.
    pub fn tracker_pty_path(&self) -> Option<&Path> {
        self.tracker_pty.as_deref()
    }

    /// The board's state as of its last tick.
    pub fn snapshot(&self) -> Snapshot {
        *self.snapshot.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Stops the server and returns the simulator as it was left.
    pub fn stop(mut self) -> Result<Simulator, ServerError> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| ServerError::Panicked)?,
            None => Err(ServerError::Panicked),
        }
    }
}

impl Drop for ServerHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Runs `server` on a new thread.
pub fn spawn(server: Server) -> io::Result<ServerHandle> {
    let stop = server.stop_flag();
    let snapshot = server.snapshot();
    let addr = server.local_addr();
    let pty = server.pty_path().map(Path::to_path_buf);
    let tracker_addr = server.tracker().local_addr();
    let tracker_pty = server.tracker().pty_path().map(Path::to_path_buf);
    let thread = std::thread::Builder::new()
        .name("firmware-sim board".to_owned())
        .spawn(move || server.run())?;
    Ok(ServerHandle {
        stop,
        snapshot,
        addr,
        pty,
        tracker_addr,
        tracker_pty,
        thread: Some(thread),
    })
}

/// Serves `config` on the TCP `listener` with the tracker on `tracker` until the process
/// ends (the blocking form of [`spawn`], for the binary).
pub fn serve(
    config: ServerConfig,
    listener: TcpListener,
    tracker: TrackerPort,
) -> Result<Simulator, ServerError> {
    Server::new(config, BoardPort::Tcp(listener), tracker)?.run()
}

/// Binds the board at `board_addr` and the tracker at `tracker_addr` (both TCP; port 0 picks
/// a free port) and runs the server on a thread: the in-process form the host CLI's tests
/// use.
pub fn spawn_tcp(
    config: ServerConfig,
    board_addr: &str,
    tracker_addr: &str,
) -> Result<ServerHandle, ServerError> {
    let board = BoardPort::bind(board_addr)?;
    let tracker = TrackerPort::bind(tracker_addr)?;
    Ok(spawn(Server::new(config, board, tracker)?)?)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;

    /// Calls `accept` until `done` holds, for at most 2 s.
    fn accept_until(link: &mut HostLink, done: impl Fn(&HostLink) -> bool) {
        let deadline = Instant::now() + Duration::from_secs(2);
        while !done(link) {
            assert!(Instant::now() < deadline, "timed out");
            link.accept();
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn peer(link: &HostLink) -> Option<SocketAddr> {
        link.host.as_ref().and_then(|h| h.stream.peer_addr().ok())
    }

    /// A host that reconnects at once after closing is served, even when the board has not
    /// read the old connection's end yet (no `receive` runs here); one that connects while
    /// another is open is refused.
    #[test]
    fn a_closed_host_is_forgotten_when_the_next_connects() {
        let port = BoardPort::bind("127.0.0.1:0").unwrap();
        let addr = port.local_addr().unwrap();
        let mut link = HostLink::new(port, None).unwrap();
        let a = TcpStream::connect(addr).unwrap();
        let a_addr = a.local_addr().unwrap();
        accept_until(&mut link, |l| peer(l) == Some(a_addr));
        assert!(!link.host_gone());
        drop(a);
        let deadline = Instant::now() + Duration::from_secs(2);
        while !link.host_gone() {
            assert!(
                Instant::now() < deadline,
                "the closed host never looked gone"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
        let b = TcpStream::connect(addr).unwrap();
        let b_addr = b.local_addr().unwrap();
        accept_until(&mut link, |l| peer(l) == Some(b_addr));
        assert_eq!(link.hosts_refused, 0);
        let _c = TcpStream::connect(addr).unwrap();
        accept_until(&mut link, |l| l.hosts_refused == 1);
        assert_eq!(peer(&link), Some(b_addr));
    }
}
