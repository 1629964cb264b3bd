//! The standalone board over TCP and a pty, run in process on a thread
//! ([`firmware_sim::server::spawn_tcp`]), and the binary's plant-file handling.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use std::io::{ErrorKind, Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use firmware_sim::server::{BoardPort, Pty, Server, ServerConfig, spawn, spawn_tcp};
use firmware_sim::tracker_server::TrackerPort;
use support::quiet_plant;
use zeroslack_core::protocol::{
    BoardMsg, BoardState, EventKind, FrameDecoder, HostMsg, NackReason, ReliableSender,
    StatusReport, TrackerDecoder, TrajPoint,
};

/// A host on a real byte stream (wall-clock timeouts).
struct NetHost<S: Read + Write> {
    stream: S,
    sender: ReliableSender,
    decoder: FrameDecoder,
    start: Instant,
    status: Option<StatusReport>,
    events: Vec<EventKind>,
    answers: Vec<(u16, Result<(), NackReason>)>,
    eof: bool,
}

impl<S: Read + Write> NetHost<S> {
    fn new(stream: S, first_seq: u16) -> Self {
        Self {
            stream,
            sender: ReliableSender::new(first_seq, 50_000),
            decoder: FrameDecoder::new(),
            start: Instant::now(),
            status: None,
            events: Vec::new(),
            answers: Vec::new(),
            eof: false,
        }
    }

    fn now_us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    fn pump(&mut self) {
        let mut buf = [0u8; 4096];
        match self.stream.read(&mut buf) {
            Ok(0) => self.eof = true,
            Ok(n) => {
                for b in &buf[..n] {
                    if let Some(Ok((_, m))) = self.decoder.push_msg::<BoardMsg>(*b) {
                        if let Some(o) = self.sender.on_board_msg(&m) {
                            self.answers.push((o.seq, o.result));
                        }
                        match m {
                            BoardMsg::Status(s) => self.status = Some(s),
                            BoardMsg::Event { kind, .. } => self.events.push(kind),
                            _ => {}
                        }
                    }
                }
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                std::thread::sleep(Duration::from_micros(200));
            }
            Err(e) => panic!("read: {e}"),
        }
        let now = self.now_us();
        while let Some(f) = self.sender.poll(now) {
            let f = f.to_vec();
            self.stream.write_all(&f).unwrap();
        }
    }

    fn request(&mut self, msg: HostMsg) -> Result<(), NackReason> {
        let now = self.now_us();
        let (seq, f) = self.sender.send(&msg, now).unwrap();
        let f = f.to_vec();
        self.stream.write_all(&f).unwrap();
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            self.pump();
            if let Some(i) = self.answers.iter().position(|(s, _)| *s == seq) {
                return self.answers.remove(i).1;
            }
            assert!(!self.eof, "the board closed the connection");
        }
        panic!("no answer to {msg:?}");
    }

    fn status(&mut self) -> StatusReport {
        self.status = None;
        self.request(HostMsg::GetStatus).unwrap();
        let deadline = Instant::now() + Duration::from_secs(2);
        while Instant::now() < deadline {
            if let Some(s) = self.status.take() {
                return s;
            }
            self.pump();
        }
        panic!("no status");
    }

    /// Polls the status until `state` (at most `secs` of wall time).
    fn wait_state(&mut self, state: BoardState, secs: f64) -> StatusReport {
        let deadline = Instant::now() + Duration::from_secs_f64(secs);
        loop {
            let s = self.status();
            if s.state == state || Instant::now() > deadline {
                return s;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

fn connect(addr: std::net::SocketAddr) -> TcpStream {
    let s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(2))).unwrap();
    s.set_nodelay(true).unwrap();
    s
}

fn fast_config() -> ServerConfig {
    ServerConfig {
        plant: quiet_plant(),
        speed: 10.0,
        ..ServerConfig::default()
    }
}

#[test]
fn the_board_keeps_its_state_between_hosts() {
    let server = spawn_tcp(fast_config(), "127.0.0.1:0", "127.0.0.1:0").unwrap();
    let addr = server.addr().unwrap();
    assert!(addr.ip().is_loopback());
    // Host A engages and starts tracking, then goes away without a word.
    {
        let mut a = NetHost::new(connect(addr), 0);
        a.request(HostMsg::hello(1)).unwrap();
        a.request(HostMsg::Engage).unwrap();
        let s = a.wait_state(BoardState::Ready, 5.0);
        assert_eq!(s.state, BoardState::Ready, "{:?}", a.events);
        let t0 = s.tick + 300;
        let points: heapless::Vec<TrajPoint, 32> = (0..32)
            .map(|k| TrajPoint {
                tick: t0 + 100 * k,
                ap_rad: 0.01 * k as f32,
                rl_rad: 0.0,
            })
            .collect();
        a.request(HostMsg::Trajectory { points }).unwrap();
        assert_eq!(a.status().state, BoardState::Tracking);
    }
    // The watchdog holds the board 100 ms (board time) later, long before the 3.2 s ramp
    // could run out; host B finds it holding.
    std::thread::sleep(Duration::from_millis(100));
    let mut b = NetHost::new(connect(addr), 40_000);
    b.request(HostMsg::hello(2)).unwrap();
    let s = b.status();
    assert_eq!(s.state, BoardState::Holding);
    assert_eq!(s.fault, None);
    let snap = server.snapshot();
    assert_eq!(snap.state, BoardState::Holding);
    assert!(snap.host_connected);
    // A third host, while B is connected, is refused: closed before any byte.
    let mut c = connect(addr);
    let mut buf = [0u8; 16];
    let deadline = Instant::now() + Duration::from_secs(2);
    // It gets one line saying why, then the connection closes.
    let mut said = Vec::new();
    let refused = loop {
        match c.read(&mut buf) {
            Ok(0) => break String::from_utf8_lossy(&said).contains("another host"),
            Ok(n) => said.extend_from_slice(buf.get(..n).unwrap_or(&[])),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                assert!(Instant::now() < deadline, "not refused");
            }
            Err(_) => break true,
        }
    };
    assert!(refused);
    // B still works, and can resume tracking from the hold.
    let t0 = b.status().tick + 300;
    let points: heapless::Vec<TrajPoint, 32> = (0..4)
        .map(|k| TrajPoint {
            tick: t0 + 10 * k,
            ap_rad: 0.0,
            rl_rad: 0.0,
        })
        .collect();
    b.request(HostMsg::Trajectory { points }).unwrap();
    assert_eq!(server.snapshot().hosts_refused, 1);
    let sim = server.stop().unwrap();
    assert!(sim.board_tick() > 2000);
}

#[test]
fn the_tracker_streams_checked_frames_on_its_own_port() {
    let server = spawn_tcp(fast_config(), "127.0.0.1:0", "127.0.0.1:0").unwrap();
    let tracker = server.tracker_addr().unwrap();
    assert_ne!(Some(tracker), server.addr());
    let mut s = TcpStream::connect(tracker).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
    let mut decoder = TrackerDecoder::new();
    let mut samples = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(5);
    while samples.len() < 30 && Instant::now() < deadline {
        let mut buf = [0u8; 4096];
        match s.read(&mut buf) {
            Ok(n) => decoder.feed(&buf[..n], |r| samples.push(r.unwrap())),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => panic!("{e}"),
        }
    }
    let board_tick = server.snapshot().tick;
    assert!(samples.len() >= 30, "{} samples", samples.len());
    // Each client gets whole frames from its first one on.
    let stats = decoder.stats();
    assert_eq!(stats.refused(), 0, "{stats:?}");
    assert_eq!(stats.lost, 0);
    let mut prev: Option<(u64, f64)> = None;
    for s in &samples {
        let norm: f64 = s.quaternion.iter().map(|x| x.powi(2)).sum();
        assert!((norm - 1.0).abs() < 1e-6);
        // A straight catheter 62 mm long, to within the tracker's noise.
        assert!((s.position_m[2] - 0.062).abs() < 0.005, "{s:?}");
        if let Some((ps, pt)) = prev {
            assert_eq!(s.seq, ps + 1);
            assert!(
                (s.time_s - pt - 0.025).abs() < 1e-3,
                "40 Hz: {pt} -> {}",
                s.time_s
            );
        }
        prev = Some((s.seq, s.time_s));
        // On the board's clock.
        assert!(s.time_s * 1000.0 <= f64::from(board_tick) + 1.0);
    }
    server.stop().unwrap();
}

#[test]
fn the_board_serves_a_pty_like_a_serial_port() {
    let board = BoardPort::Pty(Pty::open().unwrap());
    let server = Server::new(fast_config(), board, TrackerPort::None).unwrap();
    let server = spawn(server).unwrap();
    let path = server.pty_path().unwrap().to_path_buf();
    assert!(path.starts_with("/dev/pts"), "{path:?}");
    let port = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&path)
        .unwrap();
    use nix::fcntl::{FcntlArg, OFlag, fcntl};
    fcntl(&port, FcntlArg::F_SETFL(OFlag::O_NONBLOCK)).unwrap();
    let mut host = NetHost::new(port, 7);
    host.request(HostMsg::hello(3)).unwrap();
    assert_eq!(host.status().state, BoardState::Idle);
    host.request(HostMsg::Engage).unwrap();
    assert_eq!(host.status().state, BoardState::Engaging);
    server.stop().unwrap();
}

#[test]
fn a_speed_that_is_not_positive_is_refused() {
    for speed in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let cfg = ServerConfig {
            speed,
            ..ServerConfig::default()
        };
        let board = BoardPort::bind("127.0.0.1:0").unwrap();
        assert!(Server::new(cfg, board, TrackerPort::None).is_err());
    }
}

#[test]
fn the_binary_prints_the_default_plant_and_refuses_bad_plant_files() {
    let exe = env!("CARGO_BIN_EXE_firmware-sim");
    let out = std::process::Command::new(exe)
        .arg("--print-default-plant")
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let parsed = firmware_sim::plant::PlantConfig::from_toml_str(&text, "stdout").unwrap();
    assert_eq!(parsed, firmware_sim::plant::PlantConfig::default());
    let dir = std::env::temp_dir().join(format!("firmware-sim-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (body, key) in [
        ("[motors]\nforce_peak_n = -1.0\n", "motors.force_peak_n"),
        ("[motors]\nfrobnicate = 1\n", "frobnicate"),
    ] {
        let file = dir.join("plant.toml");
        std::fs::write(&file, body).unwrap();
        let out = std::process::Command::new(exe)
            .arg("--plant")
            .arg(&file)
            .arg("--listen")
            .arg("127.0.0.1:0")
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(err.contains(key) && err.contains("plant.toml"), "{err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
