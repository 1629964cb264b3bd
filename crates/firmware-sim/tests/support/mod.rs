//! A minimal host for the firmware tests: the real byte protocol over the simulator's
//! in-memory pipe, with the core's reliable sender.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use firmware_sim::sim::Simulator;
use zeroslack_core::protocol::reliable::Outcome;
use zeroslack_core::protocol::{
    BoardMsg, BoardState, EventKind, FrameDecoder, HostMsg, NackReason, ReliableSender,
    StatusReport, Telemetry, TrajPoint,
};

pub struct TestHost {
    pub sim: Simulator,
    sender: ReliableSender,
    decoder: FrameDecoder,
    pub telemetry: Vec<Telemetry>,
    pub events: Vec<(u32, EventKind)>,
    pub status: Option<StatusReport>,
    pub outcomes: Vec<Outcome>,
    rx: Vec<u8>,
}

impl TestHost {
    pub fn new(sim: Simulator) -> Self {
        Self {
            sim,
            sender: ReliableSender::new(0, 20_000),
            decoder: FrameDecoder::new(),
            telemetry: Vec::new(),
            events: Vec::new(),
            status: None,
            outcomes: Vec::new(),
            rx: Vec::new(),
        }
    }

    pub fn defaults() -> Self {
        Self::new(Simulator::with_defaults().unwrap())
    }

    fn now_us(&self) -> u64 {
        u64::from(self.sim.board_tick()) * 1_000_000 / u64::from(self.sim.tick_hz())
    }

    /// Runs `n` ticks, collecting what the board sends and retransmitting as needed.
    pub fn run(&mut self, n: u32) {
        for _ in 0..n {
            self.sim.tick().unwrap();
            self.pump();
        }
    }

    pub fn pump(&mut self) {
        self.rx.clear();
        self.sim.host_read(&mut self.rx);
        let bytes = std::mem::take(&mut self.rx);
        for b in &bytes {
            if let Some(Ok((_, msg))) = self.decoder.push_msg::<BoardMsg>(*b) {
                if let Some(o) = self.sender.on_board_msg(&msg) {
                    self.outcomes.push(o);
                }
                match msg {
                    BoardMsg::Telemetry(t) => self.telemetry.push(t),
                    BoardMsg::Event { tick, kind } => self.events.push((tick, kind)),
                    BoardMsg::Status(s) => self.status = Some(s),
                    _ => {}
                }
            }
        }
        self.rx = bytes;
        let now = self.now_us();
        while let Some(frame) = self.sender.poll(now) {
            let f = frame.to_vec();
            self.sim.host_write(&f);
        }
    }

    /// Sends `msg` and runs ticks until it is answered; returns the answer.
    pub fn request(&mut self, msg: HostMsg) -> Result<(), NackReason> {
        let now = self.now_us();
        let (seq, frame) = self.sender.send(&msg, now).expect("send");
        let f = frame.to_vec();
        self.sim.host_write(&f);
        for _ in 0..1000 {
            self.run(1);
            if let Some(i) = self.outcomes.iter().position(|o| o.seq == seq) {
                return self.outcomes.remove(i).result;
            }
        }
        panic!("no answer to {msg:?}");
    }

    pub fn hello(&mut self) {
        self.request(HostMsg::hello(7)).expect("hello");
    }

    pub fn state(&self) -> BoardState {
        self.sim.firmware().state()
    }

    /// Runs until the board is in `state` (at most `max_ticks`).
    pub fn run_until(&mut self, state: BoardState, max_ticks: u32) -> bool {
        for _ in 0..max_ticks {
            if self.state() == state {
                return true;
            }
            self.run(1);
        }
        self.state() == state
    }

    /// Boots, opens a session, engages and pretensions: the board ends ready.
    pub fn ready(&mut self) {
        self.run(2);
        self.hello();
        self.request(HostMsg::Engage).expect("engage");
        assert!(
            self.run_until(BoardState::Ready, 20_000),
            "not ready: {:?}",
            self.state()
        );
    }

    /// Streams targets `f(t)` (rad) from `start` ticks ahead for `ticks` ticks, 32 points per
    /// frame, keeping ~100 ms queued, then ends the trajectory.
    pub fn stream(&mut self, ticks: u32, f: impl Fn(f64) -> [f64; 2]) {
        let hz = f64::from(self.sim.tick_hz());
        let t0 = self.sim.board_tick() + 20;
        let mut next = 0u32;
        while next < ticks {
            let queued_until = t0 + next;
            if queued_until > self.sim.board_tick() + 100 {
                self.run(1);
                continue;
            }
            let mut points = heapless::Vec::new();
            while next < ticks && points.len() < 32 {
                let a = f(f64::from(next) / hz);
                let _ = points.push(TrajPoint {
                    tick: t0 + next,
                    ap_rad: a[0] as f32,
                    rl_rad: a[1] as f32,
                });
                next += 1;
            }
            if let Err(e) = self.request(HostMsg::Trajectory { points }) {
                panic!(
                    "trajectory: {e:?}; events {:?}; last telemetry {:?}",
                    self.events,
                    self.telemetry.last()
                );
            }
        }
        self.request(HostMsg::EndTrajectory).expect("end");
    }
}
