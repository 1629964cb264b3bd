//! # zeroslack-firmware
//!
//! The motor board's firmware loop, written as it runs on the microcontroller: `no_std`, no
//! heap, no panics, generic over the [`hal`] traits, one call of [`Firmware::tick`] per control
//! tick (1 kHz by default).
//!
//! Every tick: read the link (frames -> reliable receiver -> commands), read the motors,
//! advance the state machine (which calls the core's control step while tracking), check the
//! guards, command the motors, and send answers, events and telemetry.
//!
//! ```text
//! boot -> idle -> engaging -> pretensioning -> ready -> tracking <-> holding
//!   any -> fault (latched; clear-fault leaves it once the cause is gone)
//!   ready | tracking | holding -> stopping (ramp to straight, tmin) -> stopped
//!   idle | ready | stopped | holding straight -> releasing (rods retract) -> released
//!   released -> engaging (a new catheter)
//! ```
//!
//! `Engage` runs engaging and, under zero-slack drive, pretensioning right after it;
//! `Pretension` from a straight, stopped or ready catheter goes back to the taut positions
//! this engagement found (searching again only when the calibration's `tmin` changed). Under the
//! knob-style drive there is no pretension: the zero of each motor is its contact position.
//!
//! Rules the tests pin down:
//! - A trajectory batch is checked whole before anything is queued: every point finite
//!   (`NonFiniteTarget`), after the present tick and, while tracking, after the last queued
//!   point (`TimeInPast`), no faster than the bend-rate limit from the point before it (the
//!   first from the last one queued ahead, else from the present target; `BendRateLimit`,
//!   `rate_limit`), and fitting in the queue (`QueueFull`). A refused batch changes nothing. An empty batch while tracking only
//!   resets the watchdog (a keep-alive).
//! - Whether each queued point lies inside the bending envelope and has a tension allocation
//!   in `[tmin, tmax]` whose absolute motor setpoints stay in `[0, stroke]` is checked after
//!   it is queued, [`FEASIBILITY_CHECKS_PER_TICK`] points a tick (in a tick that decoded a
//!   batch, one if it started the motion, else none), oldest first, from the tick the batch
//!   arrives: on a Cortex-M4F (f64 in
//!   software) an allocation costs about 19,500 instructions and the envelope about 1,300, so a 32-point batch checked whole on arrival
//!   took 646,600 in one tick, 7.7 times the budget of half a 1 ms tick at 168 MHz. A point
//!   that fails makes the board hold at once, before it reaches the point, dropping the
//!   queue; a batch of up to that many points is so stopped before any of it moves. A point
//!   that comes due before its check (a lead shorter than the backlog) meets the control
//!   step's own checks, which hold on the same failures.
//! - `Hold` (or an underrun, reported as `Underrun`, or the watchdog, reported as
//!   `WatchdogHold`) drops the queue and holds the present target; `EndTrajectory` makes the
//!   end of the queue a hold without an underrun and rests the watchdog until the next batch.
//! - `Stop` from ready, tracking or holding ramps the bend to straight (quintic, `stop_ramp_s`)
//!   so the tensions fall smoothly to `tmin`; from boot, idle, engaging or pretensioning it
//!   stops the rods where they are (pretensioning keeps the contacts found).
//! - A fault holds every motor where it is. `ClearFault` is refused (`Faulted`) while any
//!   instantaneous guard still fails; accepted, it leads to holding when engaged and taut,
//!   to stopped when engaged but not taut (then `Pretension`), else to idle.
//! - `LoadCalibration` only while the catheter is straight (idle, ready, stopped, or holding
//!   straight): a new calibration moves the motors for the same bend. It is checked on
//!   arrival, built over the next two ticks and answered when in force (`calibration_load`). `Configure` never while
//!   moving; the drive mode only before engaging.
//! - `Release` only with the catheter straight and at rest (idle, ready, stopped, holding
//!   straight; refused `WrongState` otherwise, nothing moves): every rod retracts to the
//!   retracted end of its stroke at `engage_speed_m_per_s` (its tension falls to zero on the
//!   way and the rod leaves its anchor), and the board forgets the contacts, the taut positions
//!   and every motor's zero; once all rods are back it is released, whence only `Engage`.
//!   Engaging with no catheter attached meets no magnet within `engage_travel_m` and latches
//!   `EngageFailed`, holding where it is (never a run to the end of the stroke).
//! - No driver ever gets a non-finite setpoint, whatever the encoders read.
//! - At rest (ready, holding, stopped; zero-slack drive, taut) a tendon whose spool-side
//!   tension reads below `tmin` is pulled back up to it by the tension floor (`floor`), a
//!   bounded, rate-limited correction of its motor setpoint that only pulls and bleeds off
//!   once the catheter moves again; the `tmin / 2` guard then catches what the floor cannot
//!   restore within its travel at its rate and the guard's 500 ms (a slack, detached or
//!   broken tendon).
//!
//! Where things live:
//!
//! | module        | what it does                                                        |
//! |---------------|---------------------------------------------------------------------|
//! | this file     | the board's state and the tick                                      |
//! | [`hal`]       | the traits the loop runs on (motors, tick clock, byte link)         |
//! | `link`        | frames in and out: receiving, answers, events, telemetry, status    |
//! | `commands`    | one function per host message                                       |
//! | `calibration_load` | `LoadCalibration`, checked on arrival, built over two more ticks |
//! | `machine`     | moving between states: transitions, the fault latch, holds          |
//! | `procedures`  | engaging, pretensioning and the stop ramp                           |
//! | `release`     | letting go of the catheter: retracting the rods, forgetting it      |
//! | `tracking`    | following the setpoint queue through the core's control step        |
//! | `guards`      | the conditions that latch a fault                                   |
//! | `floor`       | the tension floor: spool-side tension back to `tmin` at rest        |
//! | `queue`       | the time-stamped setpoint queue ([`SetpointQueue`])                 |
//! | `rate_limit`  | the bend-rate limit a trajectory batch must keep                    |
//! | `config`      | the firmware's fixed settings ([`FirmwareConfig`])                  |
#![no_std]

mod calibration_load;
mod commands;
mod config;
mod floor;
mod guards;
pub mod hal;
mod link;
mod machine;
mod procedures;
mod queue;
mod rate_limit;
mod release;
mod tracking;

pub use config::FirmwareConfig;
pub use queue::{QUEUE_CAPACITY, SetpointQueue};
pub use tracking::FEASIBILITY_CHECKS_PER_TICK;

use zeroslack_core::control::{ConfigError, ControlStep};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardConfig, BoardState, FaultKind, WireCalibration};

use guards::Guards;
use hal::{Clock, Link, Motors};
use link::Comms;
use procedures::{Procedure, Ramp};

/// One motor and its tendon as the firmware sees them at a tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct TendonState {
    /// Measured rod position (m along the stroke).
    pos: f64,
    /// The driver's force estimate as read this tick (N).
    force_raw: f64,
    /// Low-passed motor force (N).
    force: f64,
    /// Absolute motor setpoint (m along the stroke) being commanded.
    setpoint: f64,
    /// Absolute motor setpoint (m) last sent to the driver (always finite).
    sent: f64,
    /// The tension floor's part of `setpoint` (m of motor travel, >= 0).
    floor: f64,
}

/// Where each motor's zero lies, once found by engaging (and pretensioning).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Engagement<const N: usize> {
    /// Absolute motor position of each motor's zero (the model's zero-tension contact).
    offsets: Option<[f64; N]>,
    /// Motor positions where every tendon was proven taut at `tmin`.
    taut: Option<[f64; N]>,
    /// The `tmin` (N) of the calibration in use when `taut` was measured.
    taut_tmin: f64,
}

/// The board firmware for `N` tendons.
#[derive(Debug, Clone)]
pub struct Firmware<const N: usize = 4> {
    cfg: FirmwareConfig,
    /// The tick (s): `1 / cfg.tick_hz`.
    tick_s: f64,
    /// The force filter's gain per tick: `min(tick_s / 10 ms, 1)`.
    force_alpha: f64,
    board: BoardConfig,
    cal: CatheterParams<N>,
    cal_checksum: u32,
    control: ControlStep<N>,
    /// A `LoadCalibration` checked on arrival, completed over the next ticks.
    staged_calibration: Option<calibration_load::StagedCalibration<N>>,
    state: BoardState,
    fault: Option<FaultKind>,
    comms: Comms,
    queue: SetpointQueue,
    end_of_stream: bool,
    last_motion_tick: u32,
    /// Desired angles `[ap, rl]` (rad) of the present target.
    desired: [f64; 2],
    commanded: [f64; 2],
    tendons: [TendonState; N],
    engagement: Engagement<N>,
    procedure: Procedure<N>,
    ramp: Ramp,
    guards: Guards<N>,
    now: u32,
    booted: bool,
    /// The catheter's connector as read this tick.
    connector: hal::Connector,
    /// The clock's lag behind its due times as read this tick.
    pacing: hal::Pacing,
}

impl<const N: usize> Firmware<N> {
    /// Firmware with calibration `cal` and constants `cfg`, in state boot.
    pub fn new(cal: CatheterParams<N>, cfg: FirmwareConfig) -> Result<Self, ConfigError> {
        let control = ControlStep::new(cal, &cfg.boot_config.compensator)?;
        let checksum = WireCalibration::from_params(&cal).checksum().unwrap_or(0);
        let tick_s = 1.0 / f64::from(cfg.tick_hz.max(1));
        Ok(Self {
            cfg,
            tick_s,
            force_alpha: (tick_s / 0.010).min(1.0),
            board: cfg.boot_config,
            cal,
            cal_checksum: checksum,
            control,
            staged_calibration: None,
            state: BoardState::Boot,
            fault: None,
            comms: Comms::new(),
            queue: SetpointQueue::new(0, [0.0; 2]),
            end_of_stream: false,
            last_motion_tick: 0,
            desired: [0.0; 2],
            commanded: [0.0; 2],
            tendons: [TendonState::default(); N],
            engagement: Engagement {
                offsets: None,
                taut: None,
                taut_tmin: 0.0,
            },
            procedure: Procedure::new(0, [0.0; N]),
            ramp: Ramp::default(),
            guards: Guards::new(),
            now: 0,
            booted: false,
            connector: hal::Connector {
                attached: false,
                id: None,
            },
            pacing: hal::Pacing::default(),
        })
    }

    /// Present state.
    pub fn state(&self) -> BoardState {
        self.state
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<FaultKind> {
        self.fault
    }

    /// The tension floor's part of each motor setpoint (m).
    pub fn tension_floor(&self) -> [f64; N] {
        self.tendons.map(|t| t.floor)
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &CatheterParams<N> {
        &self.cal
    }

    /// The run-time configuration in use.
    pub fn board_config(&self) -> &BoardConfig {
        &self.board
    }

    /// Absolute motor setpoints (m) commanded at the last tick.
    pub fn setpoints(&self) -> [f64; N] {
        self.tendons.map(|t| t.setpoint)
    }

    /// Each motor's zero (m): the model's zero-tension contact, once engaged.
    pub fn offsets(&self) -> Option<&[f64; N]> {
        self.engagement.offsets.as_ref()
    }

    /// Desired and commanded angles `[ap, rl]` (rad) of the last tick.
    pub fn target(&self) -> ([f64; 2], [f64; 2]) {
        (self.desired, self.commanded)
    }

    /// The setpoint queue (the points waiting, oldest first, for tests and displays).
    pub fn queue(&self) -> &SetpointQueue {
        &self.queue
    }

    /// Trajectory points waiting.
    pub fn queue_depth(&self) -> usize {
        self.queue.len()
    }

    /// Outgoing bytes dropped because the link or the buffer was full.
    pub fn tx_dropped(&self) -> u32 {
        self.comms.tx_dropped()
    }

    fn dt(&self) -> f64 {
        self.tick_s
    }

    /// Measured rod positions (m).
    fn positions(&self) -> [f64; N] {
        self.tendons.map(|t| t.pos)
    }

    /// Tension estimates (N): the spool ratio times the filtered motor forces.
    fn tensions(&self) -> [f64; N] {
        let ratio = self.cal.spool_ratio;
        self.tendons.map(|t| t.force * ratio)
    }

    /// One control tick.
    pub fn tick<M: Motors<N>, C: Clock, L: Link>(
        &mut self,
        motors: &mut M,
        clock: &C,
        link: &mut L,
    ) {
        self.tick_marked(motors, clock, link, &mut |_| {});
    }

    /// [`Self::tick`], calling `mark` as each [`TickPart`] ends (a board times its parts).
    pub fn tick_marked<M: Motors<N>, C: Clock, L: Link>(
        &mut self,
        motors: &mut M,
        clock: &C,
        link: &mut L,
        mark: &mut impl FnMut(TickPart),
    ) {
        self.now = clock.ticks();
        for ((t, p), f) in self
            .tendons
            .iter_mut()
            .zip(motors.positions())
            .zip(motors.forces())
        {
            t.pos = p;
            t.force_raw = f;
        }
        self.connector = motors.connector();
        self.pacing = clock.pacing();
        if !self.booted {
            self.booted = true;
            for t in &mut self.tendons {
                t.force = if t.force_raw.is_finite() {
                    t.force_raw
                } else {
                    0.0
                };
                t.sent = if t.pos.is_finite() { t.pos } else { 0.0 };
                t.setpoint = t.sent;
            }
            self.hold_here();
            motors.set_enabled(true);
            self.transition(BoardState::Idle);
        }
        // First-order low pass with a 10 ms time constant at 1 kHz.
        let alpha = self.force_alpha;
        for t in &mut self.tendons {
            if t.force_raw.is_finite() {
                t.force += alpha * (t.force_raw - t.force);
            }
        }
        mark(TickPart::Sense);
        self.step_calibration_load();
        let tracking = self.state == BoardState::Tracking;
        let batch = self.receive(link);
        // A batch that starts the motion gets its first point checked before it moves; one
        // joining a tracking queue is checked from the next tick, well before it comes due.
        self.check_queued_points(match (batch, tracking) {
            (false, _) => FEASIBILITY_CHECKS_PER_TICK,
            (true, false) => 1,
            (true, true) => 0,
        });
        mark(TickPart::Commands);
        self.advance();
        self.tension_floor_step();
        self.check_guards();
        // Never a non-finite setpoint to a driver: a motor whose setpoint is not finite (the
        // guards latched a fault for it) keeps the last one sent.
        for t in &mut self.tendons {
            if t.setpoint.is_finite() {
                t.sent = t.setpoint;
            } else {
                t.setpoint = t.sent;
            }
        }
        motors.set_positions(&self.setpoints());
        mark(TickPart::Control);
        self.send_telemetry();
        self.comms.flush(link);
        mark(TickPart::Report);
    }
}

/// The parts of a tick, in order, as [`Firmware::tick_marked`] reports their ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TickPart {
    /// Motor readings in, force filter.
    Sense,
    /// Host frames decoded and applied (a `Trajectory` batch's checks of every point), and
    /// the allocation checks of queued points.
    Commands,
    /// The state machine's step (the control step while tracking), tension floor, guards,
    /// setpoints out.
    Control,
    /// Telemetry encoded and framed, the tick's frames written to the link.
    Report,
}

impl TickPart {
    /// Every part, in order.
    pub const ALL: [Self; 4] = [Self::Sense, Self::Commands, Self::Control, Self::Report];
}
