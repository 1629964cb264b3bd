//! A seeded TCP proxy that impairs a link both ways: bit errors per byte, dropped and
//! duplicated chunks, latency with jitter (order kept, as TCP keeps it), and on command a cut
//! (both connections closed) or a stall (nothing forwarded until resumed). Every impairment is
//! counted per direction.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::{HashSet, VecDeque};
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the proxy does to every chunk it forwards.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Impairment {
    /// Probability that a byte gets one bit flipped.
    pub bit_error_per_byte: f64,
    /// Probability that a chunk (one read) is dropped.
    pub drop_chunk: f64,
    /// Probability that a chunk is delivered twice.
    pub dup_chunk: f64,
    /// Delay of every chunk.
    pub latency: Duration,
    /// Extra delay, uniform in `[0, jitter]`, order kept.
    pub jitter: Duration,
    /// Most bytes per second forwarded (a UART of `10 * rate` baud, 8N1); 0 is unlimited.
    pub rate_bytes_per_s: f64,
}

/// Counts of one direction (wrapping never happens in a test).
#[derive(Debug, Default)]
pub struct Counts {
    /// Chunks forwarded.
    pub chunks: AtomicU64,
    /// Bytes with a flipped bit.
    pub flipped: AtomicU64,
    /// Chunks dropped.
    pub dropped: AtomicU64,
    /// Chunks duplicated.
    pub duplicated: AtomicU64,
    /// Bytes forwarded.
    pub bytes: AtomicU64,
    /// Non-empty frames delivered (bytes between two frame delimiters, 0x00), as the far
    /// end's decoder splits what arrives.
    pub frames: AtomicU64,
    /// Of those, the ones byte for byte equal to a frame the near end sent: what a decoder
    /// must accept, every other frame delivered being one it must refuse.
    pub clean_frames: AtomicU64,
    /// Each frame delivered, in order: whether it was clean.
    pub history: Mutex<Vec<bool>>,
}

impl Counts {
    /// Impairment events: flips, drops and duplications.
    pub fn events(&self) -> u64 {
        self.flipped.load(Ordering::Relaxed)
            + self.dropped.load(Ordering::Relaxed)
            + self.duplicated.load(Ordering::Relaxed)
    }

    /// Of the first `n` frames delivered: (clean, damaged); `None` when fewer were delivered.
    pub fn first_frames(&self, n: usize) -> Option<(u64, u64)> {
        let history = self.history.lock().unwrap();
        let first = history.get(..n)?;
        let clean = first.iter().filter(|&&c| c).count() as u64;
        Some((clean, n as u64 - clean))
    }
}

/// Splits a byte stream into frames at the delimiter 0x00, across chunks.
#[derive(Debug, Default)]
struct Framer {
    partial: Vec<u8>,
}

impl Framer {
    /// The non-empty frames `bytes` completes.
    fn frames(&mut self, bytes: &[u8]) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        for &b in bytes {
            if b == 0 {
                if !self.partial.is_empty() {
                    out.push(std::mem::take(&mut self.partial));
                }
            } else {
                self.partial.push(b);
            }
        }
        out
    }
}

/// splitmix64: a small, seeded, reproducible generator for the harness.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// Seeded.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.unit() < p
    }
}

/// The proxy's shared controls.
#[derive(Debug, Default)]
struct Control {
    stop: AtomicBool,
    stalled: AtomicBool,
    /// Incremented to cut every open connection.
    cut: AtomicU64,
}

/// A running proxy in front of `upstream`.
#[derive(Debug)]
pub struct Proxy {
    addr: SocketAddr,
    control: Arc<Control>,
    /// Host to board.
    pub to_board: Arc<Counts>,
    /// Board to host.
    pub to_host: Arc<Counts>,
    thread: Option<JoinHandle<()>>,
}

impl Proxy {
    /// Listens on loopback and forwards each connection to `upstream`, impaired by
    /// `impairment`, seeded with `seed`.
    pub fn start(upstream: SocketAddr, impairment: Impairment, seed: u64) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        listener.set_nonblocking(true).unwrap();
        let addr = listener.local_addr().unwrap();
        let control = Arc::new(Control::default());
        let to_board = Arc::new(Counts::default());
        let to_host = Arc::new(Counts::default());
        let (c, tb, th) = (control.clone(), to_board.clone(), to_host.clone());
        let thread = std::thread::spawn(move || {
            let mut rng = Rng::new(seed);
            let mut pumps: Vec<JoinHandle<()>> = Vec::new();
            while !c.stop.load(Ordering::Relaxed) {
                match listener.accept() {
                    Ok((client, _)) => {
                        let Ok(board) = TcpStream::connect(upstream) else {
                            continue;
                        };
                        let cut_at = c.cut.load(Ordering::Relaxed);
                        for (from, to, counts, seed) in [
                            (
                                client.try_clone().unwrap(),
                                board.try_clone().unwrap(),
                                tb.clone(),
                                rng.next_u64(),
                            ),
                            (board, client, th.clone(), rng.next_u64()),
                        ] {
                            let c = c.clone();
                            pumps.push(std::thread::spawn(move || {
                                pump(from, to, impairment, &counts, &c, cut_at, Rng::new(seed));
                            }));
                        }
                    }
                    Err(e) if e.kind() == ErrorKind::WouldBlock => {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    Err(_) => break,
                }
                pumps.retain(|p| !p.is_finished());
            }
            for p in pumps {
                let _ = p.join();
            }
        });
        Self {
            addr,
            control,
            to_board,
            to_host,
            thread: Some(thread),
        }
    }

    /// Where hosts connect.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Closes every open connection (both ends).
    pub fn cut(&self) {
        self.control.cut.fetch_add(1, Ordering::Relaxed);
    }

    /// Stops (true) or resumes (false) forwarding, both ways.
    pub fn stall(&self, on: bool) {
        self.control.stalled.store(on, Ordering::Relaxed);
    }
}

impl Drop for Proxy {
    fn drop(&mut self) {
        self.control.stop.store(true, Ordering::Relaxed);
        self.cut();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Forwards `from` to `to` until either closes or the proxy cuts.
fn pump(
    mut from: TcpStream,
    mut to: TcpStream,
    imp: Impairment,
    counts: &Counts,
    c: &Control,
    cut_at: u64,
    mut rng: Rng,
) {
    from.set_read_timeout(Some(Duration::from_millis(1)))
        .unwrap();
    let _ = to.set_nodelay(true);
    let mut queue: VecDeque<(Instant, Vec<u8>)> = VecDeque::new();
    let mut last_due = Instant::now();
    let mut buf = [0u8; 4096];
    // The frames read, and the frames delivered, for the clean-frame count.
    let (mut read_framer, mut sent_framer) = (Framer::default(), Framer::default());
    let mut sent_frames: HashSet<Vec<u8>> = HashSet::new();
    let close = |from: &TcpStream, to: &TcpStream| {
        let _ = from.shutdown(std::net::Shutdown::Both);
        let _ = to.shutdown(std::net::Shutdown::Both);
    };
    loop {
        if c.cut.load(Ordering::Relaxed) != cut_at || c.stop.load(Ordering::Relaxed) {
            close(&from, &to);
            return;
        }
        if c.stalled.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(1));
            continue;
        }
        match from.read(&mut buf) {
            Ok(0) => {
                // Deliver what is queued, then close.
                for (_, chunk) in queue.drain(..) {
                    let _ = deliver(&mut to, &chunk, counts, &mut sent_framer, &sent_frames);
                }
                close(&from, &to);
                return;
            }
            Ok(n) => {
                counts.chunks.fetch_add(1, Ordering::Relaxed);
                sent_frames.extend(read_framer.frames(&buf[..n]));
                if rng.chance(imp.drop_chunk) {
                    counts.dropped.fetch_add(1, Ordering::Relaxed);
                } else {
                    let mut chunk = buf[..n].to_vec();
                    for b in &mut chunk {
                        if rng.chance(imp.bit_error_per_byte) {
                            *b ^= 1 << (rng.next_u64() % 8);
                            counts.flipped.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    let jitter = imp.jitter.mul_f64(rng.unit());
                    let mut due = (Instant::now() + imp.latency + jitter).max(last_due);
                    if imp.rate_bytes_per_s > 0.0 {
                        // A throttled line takes len / rate to carry the chunk once free.
                        due += Duration::from_secs_f64(n as f64 / imp.rate_bytes_per_s);
                    }
                    last_due = due;
                    if rng.chance(imp.dup_chunk) {
                        counts.duplicated.fetch_add(1, Ordering::Relaxed);
                        queue.push_back((due, chunk.clone()));
                    }
                    queue.push_back((due, chunk));
                }
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => {
                close(&from, &to);
                return;
            }
        }
        let now = Instant::now();
        while queue.front().is_some_and(|(due, _)| *due <= now) {
            let (_, chunk) = queue.pop_front().unwrap();
            if !deliver(&mut to, &chunk, counts, &mut sent_framer, &sent_frames) {
                close(&from, &to);
                return;
            }
        }
    }
}

/// Writes `chunk` to `to` and counts the bytes and the frames it completes (clean ones: equal
/// to a frame in `sent`); false, counting nothing, when `to` is gone (the other direction's
/// pump may close it first), so that only what the far end can read is counted.
fn deliver(
    to: &mut TcpStream,
    chunk: &[u8],
    counts: &Counts,
    framer: &mut Framer,
    sent: &HashSet<Vec<u8>>,
) -> bool {
    if to.write_all(chunk).is_err() {
        return false;
    }
    counts
        .bytes
        .fetch_add(chunk.len() as u64, Ordering::Relaxed);
    for f in framer.frames(chunk) {
        counts.frames.fetch_add(1, Ordering::Relaxed);
        let clean = sent.contains(&f);
        if clean {
            counts.clean_frames.fetch_add(1, Ordering::Relaxed);
        }
        counts.history.lock().unwrap().push(clean);
    }
    true
}
