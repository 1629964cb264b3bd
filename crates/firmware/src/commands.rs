//! The host's commands: one function per message. Each either does what the message asks or
//! returns the reason it was refused, having changed nothing.

use zeroslack_core::protocol::{
    BoardConfig, BoardState as S, DriveMode, EventKind, HostMsg, NackReason, TrajPoint, check_hello,
};

use crate::Firmware;
use crate::guards::Guards;
use crate::procedures::{Procedure, Ramp};
use crate::queue::tick_before;
use crate::rate_limit;

impl<const N: usize> Firmware<N> {
    /// Applies host message `msg` (frame `seq`); `Err` means it changed nothing, `Ok(true)`
    /// that it is staged and answered later (a `LoadCalibration`, `calibration_load`).
    pub(crate) fn apply(&mut self, seq: u16, msg: &HostMsg) -> Result<bool, NackReason> {
        match msg {
            HostMsg::LoadCalibration { cal, checksum } => {
                self.load_calibration(seq, cal, *checksum)
            }
            _ => self.apply_now(msg).map(|()| false),
        }
    }

    /// Applies a host message answered in the same tick; `Err` means it changed nothing.
    fn apply_now(&mut self, msg: &HostMsg) -> Result<(), NackReason> {
        match msg {
            HostMsg::Hello {
                protocol_version,
                schema_hash,
                ..
            } => check_hello(*protocol_version, *schema_hash),
            HostMsg::GetStatus => Ok(()),
            HostMsg::ClearFault => self.clear_fault(),
            _ if self.state == S::Fault => Err(NackReason::Faulted),
            HostMsg::Engage => self.engage(),
            HostMsg::Pretension => self.pretension(),
            HostMsg::Trajectory { points } => self.accept_points(points),
            HostMsg::EndTrajectory => self.end_trajectory(),
            HostMsg::Hold => self.hold_command(),
            HostMsg::Stop => {
                self.stop();
                Ok(())
            }
            // Staged: `Self::apply` hands it to `load_calibration`.
            HostMsg::LoadCalibration { .. } => Err(NackReason::WrongState),
            HostMsg::Configure(board) => self.configure(board),
            HostMsg::Release => self.release(),
        }
    }

    /// `Engage`: search every motor's magnetic contact, from idle, released or stopped, not
    /// engaged.
    fn engage(&mut self) -> Result<(), NackReason> {
        match self.state {
            S::Idle | S::Stopped | S::Released if self.engagement.offsets.is_none() => {
                self.procedure = Procedure::new(self.now, self.positions());
                self.transition(S::Engaging);
                Ok(())
            }
            _ => Err(NackReason::WrongState),
        }
    }

    /// `Pretension` (zero-slack drive): from a straight, engaged catheter, back to its taut
    /// positions (see [`Self::begin_pretension`]); while engaging it is already what follows.
    fn pretension(&mut self) -> Result<(), NackReason> {
        match (self.state, self.board.drive) {
            (S::Engaging, DriveMode::ZeroSlack) => Ok(()),
            (S::Ready | S::Stopped | S::Holding, DriveMode::ZeroSlack)
                if self.engagement.offsets.is_some() && self.is_straight() =>
            {
                self.begin_pretension();
                Ok(())
            }
            _ => Err(NackReason::WrongState),
        }
    }

    /// `EndTrajectory`: the end of the queue is a hold, not an underrun.
    fn end_trajectory(&mut self) -> Result<(), NackReason> {
        match self.state {
            S::Tracking | S::Holding | S::Ready => {
                self.end_of_stream = true;
                Ok(())
            }
            _ => Err(NackReason::WrongState),
        }
    }

    /// `Hold`: drop the queue and hold the present target.
    fn hold_command(&mut self) -> Result<(), NackReason> {
        match self.state {
            S::Tracking | S::Stopping => {
                self.hold();
                Ok(())
            }
            S::Ready | S::Holding => Ok(()),
            _ => Err(NackReason::WrongState),
        }
    }

    /// `Stop`: ramp to straight when bent under control, else stop the rods where they are.
    fn stop(&mut self) {
        match self.state {
            S::Ready | S::Tracking | S::Holding => {
                self.queue.clear(self.now, self.desired);
                self.ramp = Ramp {
                    start: self.now,
                    ticks: ((self.cfg.stop_ramp_s * f64::from(self.cfg.tick_hz)) as u32).max(1),
                    from: self.desired,
                };
                self.transition(S::Stopping);
            }
            S::Boot | S::Idle | S::Engaging | S::Pretensioning | S::Releasing => {
                // Stop where the rods are. Pretensioning keeps the contacts found (so
                // `Pretension` resumes); engaging forgets its partial search; releasing has
                // forgotten the catheter already (`Release` or `Engage` lead on).
                self.hold_here();
                if self.state == S::Engaging {
                    self.engagement.offsets = None;
                }
                self.transition(S::Stopped);
            }
            S::Stopping | S::Stopped | S::Fault | S::Released => {}
        }
    }

    pub(crate) fn is_straight(&self) -> bool {
        self.desired[0].abs() < 1e-9 && self.desired[1].abs() < 1e-9
    }

    /// `Trajectory`: checks the batch whole (all but the envelope and the allocation, which
    /// [`Self::check_queued_points`] checks a few points a tick), then queues it (and starts
    /// tracking).
    fn accept_points(&mut self, points: &[TrajPoint]) -> Result<(), NackReason> {
        if !matches!(self.state, S::Ready | S::Tracking | S::Holding) {
            return Err(NackReason::WrongState);
        }
        // The batch is checked whole before anything is queued. Every point must lie after
        // the present tick and, while tracking, after the last queued point.
        let tracking = self.state == S::Tracking;
        let ahead = tracking && tick_before(self.now, self.queue.last_tick());
        let mut prev = if ahead {
            self.queue.last_tick()
        } else {
            self.now
        };
        // The bend-rate limit applies from the last point queued ahead, else from the present
        // target at the present tick (at rest, or a queue that ran dry), then between the
        // batch's points.
        let mut from = if ahead {
            self.queue.iter().last().map(|p| [p.ap_rad, p.rl_rad])
        } else {
            Some(self.desired.map(|a| a as f32))
        };
        for p in points {
            if !(p.ap_rad.is_finite() && p.rl_rad.is_finite()) {
                return Err(NackReason::NonFiniteTarget);
            }
            if !tick_before(prev, p.tick) {
                return Err(NackReason::TimeInPast);
            }
            let wire = [p.ap_rad, p.rl_rad];
            if let Some(from) = from
                && !rate_limit::within(from, wire, p.tick.wrapping_sub(prev), self.cfg.tick_hz)
            {
                return Err(NackReason::BendRateLimit);
            }
            prev = p.tick;
            from = Some(wire);
        }
        if points.len() > self.queue.room() {
            return Err(NackReason::QueueFull);
        }
        if !tracking {
            self.queue.clear(self.now, self.desired);
            self.end_of_stream = false;
        }
        if !self.queue.extend(points) {
            return Err(NackReason::QueueFull);
        }
        self.last_motion_tick = self.now;
        if !tracking && !points.is_empty() {
            self.transition(S::Tracking);
        }
        Ok(())
    }

    /// Whether the bend `a` (rad), uncompensated, has a tension allocation within
    /// `[tmin, tmax]` whose absolute motor setpoints (offset + relative) lie in the stroke
    /// `[0, stroke]` (zero-slack drive); under the knob drive, whether the pair motion stays
    /// in the stroke.
    pub(crate) fn reachable(&self, a: [f64; 2]) -> bool {
        let off = self.engagement.offsets.unwrap_or([0.0; N]);
        let stroke = self.cal.stroke;
        let in_stroke = |x: f64| (0.0..=stroke).contains(&x);
        match self.board.drive {
            DriveMode::ZeroSlack => match self.control.plan(a, a) {
                Ok(sp) => sp
                    .motor
                    .iter()
                    .zip(off.iter())
                    .all(|(m, o)| in_stroke(m + o)),
                Err(_) => false,
            },
            DriveMode::Knob => {
                let ratio = self.cal.spool_ratio;
                self.cal
                    .moment_arms()
                    .iter()
                    .zip(off.iter())
                    .all(|(arm, o)| in_stroke(o + ratio * (arm[0] * a[0] + arm[1] * a[1])))
            }
        }
    }

    /// `ClearFault`: leaves the fault once every instantaneous guard passes.
    fn clear_fault(&mut self) -> Result<(), NackReason> {
        if self.state != S::Fault {
            return Ok(());
        }
        // The cause must be gone: every instantaneous guard passes on present readings.
        self.hold_here();
        if let Some(kind) = self.instant_violation() {
            self.fault = Some(kind);
            return Err(NackReason::Faulted);
        }
        self.fault = None;
        self.guards = Guards::new();
        self.control.reset();
        self.event(EventKind::FaultCleared);
        // Back to holding only where tracking was allowed (engaged and, under zero-slack
        // drive, proven taut); engaged but not taut: stopped, whence `Pretension`; else idle.
        let e = &self.engagement;
        let engaged = match self.board.drive {
            DriveMode::ZeroSlack => e.taut.is_some() && e.offsets.is_some(),
            DriveMode::Knob => e.offsets.is_some(),
        };
        let has_offsets = e.offsets.is_some();
        self.queue.clear(self.now, self.desired);
        self.end_of_stream = false;
        if engaged {
            self.transition(S::Holding);
        } else if has_offsets {
            self.transition(S::Stopped);
        } else {
            self.transition(S::Idle);
        }
        Ok(())
    }

    /// `Configure`: never while moving; the drive mode only before engaging.
    fn configure(&mut self, board: &BoardConfig) -> Result<(), NackReason> {
        if matches!(
            self.state,
            S::Tracking | S::Stopping | S::Engaging | S::Pretensioning | S::Releasing
        ) {
            return Err(NackReason::WrongState);
        }
        if board.drive != self.board.drive && !matches!(self.state, S::Idle | S::Boot | S::Released)
        {
            return Err(NackReason::WrongState);
        }
        self.control
            .reconfigure(&board.compensator)
            .map_err(|_| NackReason::BadCalibration)?;
        self.board = *board;
        self.comms.restart_telemetry();
        self.event(EventKind::Configured);
        Ok(())
    }
}
