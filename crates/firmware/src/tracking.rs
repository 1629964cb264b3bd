//! Tracking: every tick the setpoint queue's target goes through the core's control step
//! (zero-slack drive) or the knob-style pair drive to absolute motor setpoints; the watchdog
//! and an underrun turn tracking into a hold; queued points are checked for a feasible
//! allocation a few a tick.

use zeroslack_core::protocol::{BoardState, DriveMode, EventKind};

use crate::Firmware;
use crate::queue::Sample;

/// Queued points checked against the envelope and for a feasible tension allocation per
/// tick; in a tick that decoded a `Trajectory` batch, one if the batch started the motion (its
/// first point is checked before anything moves), else none: on a Cortex-M4F a check costs about
/// 21,000 instructions, and a tick that takes a 32-point batch 48,000-63,000 in its commands
/// part (the frame's bytes, 15,000 for its CRC and parsing, its checks on arrival; more when
/// a retransmitted copy arrives in the same tick), so a check beside it took the tick to
/// 83,840-87,520 while tracking, against the 84,000 of half a 1 ms tick at 168 MHz. Two a
/// tick in the other ticks get ahead of a stream of a point per tick (62 checks per 32-point
/// batch).
pub const FEASIBILITY_CHECKS_PER_TICK: usize = 2;

impl<const N: usize> Firmware<N> {
    /// Motor setpoints (absolute, m) for desired angles `desired` (rad): the core's control
    /// step (zero-slack) or the knob-style pair drive. `Err` (nothing changed) before
    /// engaging or when the control step refuses the target.
    pub(crate) fn command(&mut self, desired: [f64; 2]) -> Result<(), ()> {
        let Some(off) = self.engagement.offsets else {
            return Err(());
        };
        let dt = self.dt();
        let sp = self.control.step(desired, dt).map_err(|_| ())?;
        let mut abs = off;
        match self.board.drive {
            DriveMode::ZeroSlack => {
                for (a, m) in abs.iter_mut().zip(sp.motor.iter()) {
                    *a += m;
                }
            }
            DriveMode::Knob => {
                // Each tendon moves by its geometric path change d_i . theta (m), so an
                // antagonistic pair moves as one: one pulled, the other paid out as much.
                let ratio = self.cal.spool_ratio;
                for (a, arm) in abs.iter_mut().zip(self.cal.moment_arms().iter()) {
                    *a += ratio * (arm[0] * sp.commanded[0] + arm[1] * sp.commanded[1]);
                }
            }
        }
        self.desired = sp.desired;
        self.commanded = sp.commanded;
        // What is left of the tension floor rides on the plan while it bleeds off (`floor`).
        for (t, a) in self.tendons.iter_mut().zip(abs) {
            t.setpoint = a + t.floor;
        }
        Ok(())
    }

    /// Checks up to `count` queued points, oldest first, against the
    /// bending envelope and for a feasible allocation ([`Self::reachable`]); at the first
    /// that fails the board holds the present target, dropping the queue.
    pub(crate) fn check_queued_points(&mut self, count: usize) {
        if self.state != BoardState::Tracking {
            return;
        }
        for _ in 0..count {
            let Some(p) = self.queue.next_unchecked() else {
                return;
            };
            let a = [f64::from(p.ap_rad), f64::from(p.rl_rad)];
            if self.control.check_target(a).is_err() || !self.reachable(a) {
                self.hold();
                return;
            }
            self.queue.mark_checked();
        }
    }

    /// One tick of tracking: the watchdog, then the queue's target at this tick.
    pub(crate) fn track_step(&mut self) {
        let watchdog_ticks =
            u64::from(self.board.watchdog_ms) * u64::from(self.cfg.tick_hz.max(1)) / 1000;
        if !self.end_of_stream
            && self.board.watchdog_ms > 0
            && u64::from(self.now.wrapping_sub(self.last_motion_tick)) > watchdog_ticks
        {
            self.hold();
            self.event(EventKind::WatchdogHold);
            return;
        }
        match self.queue.sample(self.now) {
            Sample::Target(a) => {
                if self.command(a).is_err() {
                    self.hold();
                }
            }
            Sample::Drained(a) => {
                let _ = self.command(a);
                let ended = self.end_of_stream;
                self.hold();
                if !ended {
                    self.event(EventKind::Underrun);
                }
            }
        }
    }
}
