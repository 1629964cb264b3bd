//! What a board session puts in the log: each telemetry frame, event and status report of the
//! board, and each EM tracker sample, as the log's records (see [`crate::log::records`]).
//! Shared by `zeroslack experiment` and `zeroslack stream`.

use std::collections::VecDeque;

use zeroslack_core::protocol::{
    BoardState, EventKind, StatusReport, Telemetry, TrackerSample, TrackerStats,
};

use crate::log::foxglove::{self, Severity};
use crate::log::records::{
    EventRecord, MotorsRecord, StateRecord, StatusRecord, TargetRecord, TendonsRecord,
    TipMeasuredRecord, TipModelRecord,
};
use crate::log::{LogError, LogWriter};
use crate::metrics;
use crate::pose;
use crate::ticks::{s_to_ns, ticks_to_ns};

/// Rate of the 3D scene (`SceneUpdate` of the bending section), Hz.
pub const SCENE_HZ: u32 = 50;

/// Writes a board event at log time `ns`: its record on `/board/events` and, for Foxglove's
/// Log panel, a `foxglove.Log` line on `/board/log`.
fn write_event(
    log: &mut LogWriter,
    ns: u64,
    tick: u64,
    kind: &str,
    detail: String,
    severity: Severity,
) -> Result<(), LogError> {
    log.write(ns, &foxglove::board_log(ns, severity, kind, &detail))?;
    log.write(
        ns,
        &EventRecord {
            tick: tick as u32,
            kind: kind.to_owned(),
            detail,
        },
    )
}

/// Why the board stopped following a trajectory before its end, as the host saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldCause {
    /// The board's watchdog: no motion frame for its watchdog time.
    Watchdog,
    /// The setpoint queue ran dry before the trajectory's end.
    Underrun,
    /// Telemetry showed the board holding (its event was lost on the way).
    Holding,
}

impl HoldCause {
    /// What it means, for messages.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Watchdog => "its watchdog fired (no motion frame reached it in time)",
            Self::Underrun => "its setpoint queue ran dry",
            Self::Holding => "it was holding",
        }
    }
}

/// Writes a session's messages into a log.
#[derive(Debug)]
pub struct Recorder {
    tick_hz: u32,
    kinematics: pose::Kinematics,
    scene_every: u64,
    last_state: Option<BoardState>,
    last_measured: Option<[f64; 2]>,
    /// Tracker samples whose model tip waits for the telemetry of their time.
    pending: VecDeque<(TrackerSample, TipMeasuredRecord)>,
    /// Desired angles `(t s, [ap, rl] rad)` of the telemetry seen, for the tracker's model
    /// comparison and the evaluation.
    desired: Vec<(f64, [f64; 2])>,
    /// The 64-bit board tick of the last telemetry frame.
    last_tick: u64,
    /// Refused and lost tracker samples already reported in the log.
    tracker_reported: (u64, u64),
    /// Holds seen since the last [`Self::take_holds`]: (64-bit board tick, cause).
    holds: Vec<(u64, HoldCause)>,
}

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|x| f64::from(*x)).collect()
}

impl Recorder {
    /// A recorder for a board at `tick_hz`, its model tips those of `kinematics`.
    pub fn new(tick_hz: u32, kinematics: pose::Kinematics) -> Self {
        Self {
            tick_hz: tick_hz.max(1),
            kinematics,
            scene_every: u64::from((tick_hz / SCENE_HZ).max(1)),
            last_state: None,
            last_measured: None,
            pending: VecDeque::new(),
            desired: Vec::new(),
            last_tick: 0,
            tracker_reported: (0, 0),
            holds: Vec::new(),
        }
    }

    /// Log time (ns) of a 64-bit board tick.
    pub fn ns(&self, tick: u64) -> u64 {
        ticks_to_ns(tick, self.tick_hz)
    }

    /// Takes the desired series gathered since the last call.
    pub fn take_desired(&mut self) -> Vec<(f64, [f64; 2])> {
        std::mem::take(&mut self.desired)
    }

    /// Takes the holds seen since the last call: every watchdog hold and underrun the board
    /// reported, and every change to `holding` its telemetry showed, by board tick.
    pub fn take_holds(&mut self) -> Vec<(u64, HoldCause)> {
        std::mem::take(&mut self.holds)
    }

    /// One telemetry frame at the 64-bit board tick `tick`.
    pub fn telemetry(
        &mut self,
        log: &mut LogWriter,
        tick: u64,
        t: &Telemetry,
    ) -> Result<(), LogError> {
        let ns = self.ns(tick);
        self.last_tick = tick;
        let desired = t.desired_rad.map(f64::from);
        let commanded = t.commanded_rad.map(f64::from);
        self.desired.push((ns as f64 * 1e-9, desired));
        self.write_models(log)?;
        log.write(ns, &TargetRecord::from_rad(desired, commanded))?;
        // Fields the board was configured not to send arrive empty and are not logged.
        if !(t.motor_setpoint_m.is_empty()
            && t.motor_pos_m.is_empty()
            && t.motor_force_n.is_empty())
        {
            log.write(
                ns,
                &MotorsRecord::from_si(
                    &f64s(&t.motor_setpoint_m),
                    &f64s(&t.motor_pos_m),
                    &f64s(&t.motor_force_n),
                ),
            )?;
        }
        if !t.tension_n.is_empty() {
            log.write(
                ns,
                &TendonsRecord {
                    tension_n: f64s(&t.tension_n),
                },
            )?;
        }
        if self.last_state != Some(t.state) {
            self.last_state = Some(t.state);
            if t.state == BoardState::Holding {
                self.holds.push((tick, HoldCause::Holding));
            }
            log.write(
                ns,
                &StateRecord {
                    state: t.state.name().to_owned(),
                    tick: t.tick,
                },
            )?;
        }
        if tick.is_multiple_of(self.scene_every)
            && let Ok(scene) =
                foxglove::bending_section(ns, self.kinematics.l0, desired, self.last_measured)
        {
            log.write(ns, &scene)?;
        }
        Ok(())
    }

    /// One board event.
    pub fn event(
        &mut self,
        log: &mut LogWriter,
        tick: u64,
        kind: &EventKind,
    ) -> Result<(), LogError> {
        let (name, detail, severity) = match kind {
            EventKind::StateChanged { from, to } => (
                "state_changed",
                format!("{} -> {}", from.name(), to.name()),
                Severity::Info,
            ),
            EventKind::Fault(f) => ("fault", format!("{f:?}"), Severity::Error),
            EventKind::FaultCleared => ("fault_cleared", String::new(), Severity::Info),
            EventKind::Underrun => {
                self.holds.push((tick, HoldCause::Underrun));
                ("underrun", String::new(), Severity::Warning)
            }
            EventKind::WatchdogHold => {
                self.holds.push((tick, HoldCause::Watchdog));
                ("watchdog_hold", String::new(), Severity::Warning)
            }
            EventKind::CalibrationLoaded { checksum } => (
                "calibration_loaded",
                format!("checksum {checksum:#010x}"),
                Severity::Info,
            ),
            EventKind::Configured => ("configured", String::new(), Severity::Info),
        };
        write_event(log, self.ns(tick), tick, name, detail, severity)
    }

    /// One status report, with the host's retransmission count.
    pub fn status(
        &mut self,
        log: &mut LogWriter,
        tick: u64,
        s: &StatusReport,
        retransmissions: u32,
    ) -> Result<(), LogError> {
        let c = &s.counters;
        log.write(
            self.ns(tick),
            &StatusRecord {
                state: s.state.name().to_owned(),
                tick: s.tick,
                queue_depth: u32::from(s.queue_depth),
                frames_ok: c.frames_ok,
                crc_errors: c.crc_errors,
                malformed: c.malformed,
                nacks: c.nacks,
                duplicates: c.duplicates,
                out_of_order: c.out_of_order,
                retransmissions,
                fault: s.fault.map(|f| format!("{f:?}")).unwrap_or_default(),
            },
        )
    }

    /// One EM tracker sample (time on the board's clock). The model tip of the desired
    /// angles at the sample's time follows once the telemetry around that time has arrived.
    pub fn tracker(&mut self, log: &mut LogWriter, s: &TrackerSample) -> Result<(), LogError> {
        let ns = s_to_ns(s.time_s);
        let Ok(measured) = TipMeasuredRecord::from_sample(s) else {
            return Ok(());
        };
        self.last_measured = Some([measured.ap_deg.to_radians(), measured.rl_deg.to_radians()]);
        log.write(ns, &measured)?;
        log.write(
            ns,
            &foxglove::in_base(ns, foxglove::TIP_MEASURED_FRAME, s.position_m, s.quaternion),
        )?;
        self.pending.push_back((*s, measured));
        self.write_models(log)
    }

    /// The tracker link's counters: when samples were refused or lost since the last call,
    /// a `tracker_link` event (at the last telemetry's time) says how many and why.
    pub fn tracker_link(&mut self, log: &mut LogWriter, st: &TrackerStats) -> Result<(), LogError> {
        let now = (st.refused(), st.lost);
        if now == self.tracker_reported {
            return Ok(());
        }
        self.tracker_reported = now;
        write_event(
            log,
            self.ns(self.last_tick),
            self.last_tick,
            "tracker_link",
            crate::board::tracker::describe_stats(st),
            Severity::Warning,
        )
    }

    /// Writes the model tip for every pending tracker sample the desired series now covers;
    /// samples before the series (between runs) get none.
    fn write_models(&mut self, log: &mut LogWriter) -> Result<(), LogError> {
        let Some(&(last_t, _)) = self.desired.last() else {
            self.pending.clear();
            return Ok(());
        };
        while let Some((s, measured)) = self.pending.front() {
            if s.time_s > last_t {
                break;
            }
            let ns = s_to_ns(s.time_s);
            if let Some(d) = metrics::desired_at(&self.desired, s.time_s)
                && let (Ok(model), Ok(tip)) = (
                    TipModelRecord::compare(d, &self.kinematics, measured),
                    self.kinematics.tip(d),
                )
            {
                log.write(ns, &model)?;
                log.write(
                    ns,
                    &foxglove::in_base(ns, foxglove::TIP_MODEL_FRAME, tip.position, tip.quaternion),
                )?;
            }
            self.pending.pop_front();
        }
        Ok(())
    }
}
