//! A minimal host for the firmware tests: the real byte protocol over the simulator's
//! in-memory pipe, with the core's reliable sender.
#![allow(
    dead_code,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use firmware_sim::plant::PlantConfig;
use firmware_sim::sim::Simulator;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::reliable::Outcome;
use zeroslack_core::protocol::{
    BoardMsg, BoardState, EventKind, FaultKind, FrameDecoder, HostMsg, NackReason, ReliableSender,
    StatusReport, TRAJ_POINTS_MAX, Telemetry, TrajPoint,
};
use zeroslack_firmware::FirmwareConfig;

/// Whether a spool-side tension `t` (N) is the default calibration's `tmin`, within 5 % and
/// the driver's force noise.
pub fn near_tmin(t: f64) -> bool {
    let tmin = CatheterParams::<4>::default().tmin;
    (t - tmin).abs() < 0.05 * tmin + 0.05
}

/// The default plant with a fiftieth of its capstan friction (friction x wrap about 0.03), a
/// tenth of its tension-independent friction and a twentieth of its viscous drag: the
/// default plant's friction drops the paying-out tendon below `tmin / 2` while tracking;
/// tests of the state machine that are not about friction use this one so that the default
/// calibration tracks without a fault.
pub fn quiet_plant() -> PlantConfig {
    let mut p = PlantConfig::default();
    for v in p.sheath.friction_coefficient.iter_mut() {
        *v *= 0.02;
    }
    for v in p.sheath.coulomb_n.iter_mut() {
        *v *= 0.1;
    }
    for v in p.sheath.viscous_n_s_per_m.iter_mut() {
        *v *= 0.05;
    }
    for v in p.catheter.lumen_friction_coefficient.iter_mut() {
        *v *= 0.1;
    }
    // Nor do they need the bench's drifts or the shaft's compression.
    p.drift.friction_rms = 0.0;
    p.drift.stiffness_rms = 0.0;
    p.drift.friction_wear_per_m = 0.0;
    p.shaft.axial_stiffness_n = 1e12;
    p
}

/// Points `f(t)` (rad) every `step` ticks from tick `t0` for `count` points; `t` (s) is from
/// `t0`.
pub fn points(
    t0: u32,
    step: u32,
    count: usize,
    f: impl Fn(f64) -> [f64; 2],
) -> heapless::Vec<TrajPoint, TRAJ_POINTS_MAX> {
    let mut out = heapless::Vec::new();
    for k in 0..count as u32 {
        let a = f(f64::from(k * step) / 1000.0);
        out.push(TrajPoint {
            tick: t0 + k * step,
            ap_rad: a[0] as f32,
            rl_rad: a[1] as f32,
        })
        .unwrap();
    }
    out
}

#[derive(Clone)]
pub struct TestHost {
    pub sim: Simulator,
    sender: ReliableSender,
    decoder: FrameDecoder,
    pub telemetry: Vec<Telemetry>,
    pub events: Vec<(u32, EventKind)>,
    pub status: Option<StatusReport>,
    pub outcomes: Vec<Outcome>,
    /// Every board message decoded, in order.
    pub log: Vec<BoardMsg>,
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
            log: Vec::new(),
            rx: Vec::new(),
        }
    }

    pub fn defaults() -> Self {
        Self::new(Simulator::with_defaults().unwrap())
    }

    /// A host of the plant `plant` with the default calibration and firmware.
    pub fn with_plant(plant: PlantConfig) -> Self {
        Self::with(plant, CatheterParams::default(), FirmwareConfig::default())
    }

    pub fn with(plant: PlantConfig, cal: CatheterParams<4>, fw: FirmwareConfig) -> Self {
        Self::new(Simulator::new(plant, cal, fw).unwrap())
    }

    /// The quiet plant ([`quiet_plant`]) with the default calibration and firmware.
    pub fn quiet() -> Self {
        Self::with_plant(quiet_plant())
    }

    pub fn now_us(&self) -> u64 {
        u64::from(self.sim.board_tick()) * 1_000_000 / u64::from(self.sim.tick_hz())
    }

    /// The next board tick.
    pub fn tick(&self) -> u32 {
        self.sim.board_tick()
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
                match &msg {
                    BoardMsg::Telemetry(t) => self.telemetry.push(t.clone()),
                    BoardMsg::Event { tick, kind } => self.events.push((*tick, *kind)),
                    BoardMsg::Status(s) => self.status = Some(s.clone()),
                    _ => {}
                }
                self.log.push(msg);
            }
        }
        self.rx = bytes;
        let now = self.now_us();
        while let Some(frame) = self.sender.poll(now) {
            let f = frame.to_vec();
            self.sim.host_write(&f);
        }
    }

    /// Sends `msg` without waiting; returns its sequence number.
    pub fn send(&mut self, msg: &HostMsg) -> u16 {
        let now = self.now_us();
        let (seq, frame) = self.sender.send(msg, now).expect("send");
        let f = frame.to_vec();
        self.sim.host_write(&f);
        seq
    }

    /// Runs ticks until frame `seq` is answered; returns the answer.
    pub fn wait(&mut self, seq: u16) -> Result<(), NackReason> {
        for _ in 0..1000 {
            if let Some(i) = self.outcomes.iter().position(|o| o.seq == seq) {
                return self.outcomes.remove(i).result;
            }
            self.run(1);
        }
        panic!("no answer to frame {seq}");
    }

    /// Sends `msg` and runs ticks until it is answered; returns the answer.
    pub fn request(&mut self, msg: HostMsg) -> Result<(), NackReason> {
        let seq = self.send(&msg);
        self.wait(seq)
    }

    /// Writes raw bytes to the board (no framing, no sequence number).
    pub fn raw(&mut self, bytes: &[u8]) {
        self.sim.host_write(bytes);
    }

    pub fn hello(&mut self) {
        self.request(HostMsg::hello(7)).expect("hello");
    }

    /// Asks for a status report and returns it.
    pub fn get_status(&mut self) -> StatusReport {
        self.status = None;
        self.request(HostMsg::GetStatus).expect("status");
        for _ in 0..10 {
            if let Some(s) = self.status.take() {
                return s;
            }
            self.run(1);
        }
        panic!("no status");
    }

    pub fn state(&self) -> BoardState {
        self.sim.firmware().state()
    }

    /// Every state change reported, in order.
    pub fn transitions(&self) -> Vec<(BoardState, BoardState)> {
        self.events
            .iter()
            .filter_map(|(_, e)| match e {
                EventKind::StateChanged { from, to } => Some((*from, *to)),
                _ => None,
            })
            .collect()
    }

    /// Every fault reported, in order.
    pub fn faults(&self) -> Vec<FaultKind> {
        self.events
            .iter()
            .filter_map(|(_, e)| match e {
                EventKind::Fault(k) => Some(*k),
                _ => None,
            })
            .collect()
    }

    /// Ticks of the events equal to `kind`.
    pub fn event_ticks(&self, kind: EventKind) -> Vec<u32> {
        self.events
            .iter()
            .filter(|(_, e)| *e == kind)
            .map(|(t, _)| *t)
            .collect()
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
            "not ready: {:?}, events {:?}",
            self.state(),
            self.events
        );
    }

    /// Sends one trajectory batch and waits for its answer.
    pub fn batch(
        &mut self,
        points: heapless::Vec<TrajPoint, TRAJ_POINTS_MAX>,
    ) -> Result<(), NackReason> {
        self.request(HostMsg::Trajectory { points })
    }

    /// Streams targets `f(t)` (rad) from `start` ticks ahead for `ticks` ticks, 32 points per
    /// frame, keeping ~100 ms queued, then ends the trajectory.
    pub fn stream(&mut self, ticks: u32, f: impl Fn(f64) -> [f64; 2]) {
        self.stream_open(ticks, f);
        self.request(HostMsg::EndTrajectory).expect("end");
    }

    /// As [`Self::stream`], without ending the trajectory.
    pub fn stream_open(&mut self, ticks: u32, f: impl Fn(f64) -> [f64; 2]) {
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
    }

    /// Streams a smooth ramp (quintic smoothstep) to `target` (rad) over `ms` ticks, ends the
    /// trajectory and waits until the board holds there.
    pub fn bend_to(&mut self, target: [f64; 2], ms: u32) {
        let dur = f64::from(ms) / 1000.0;
        self.stream(ms, move |t| {
            let s = (t / dur).clamp(0.0, 1.0);
            let k = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
            [target[0] * k, target[1] * k]
        });
        assert!(
            self.run_until(BoardState::Holding, 500),
            "bend: {:?} {:?}",
            self.state(),
            self.events
        );
    }
}
