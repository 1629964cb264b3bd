//! The procedures the board runs on its own, one step per tick: engaging (find each motor's
//! magnetic contact), pretensioning (pull every tendon to `tmin` and call that taut) and the
//! stop ramp (bend back to straight).

use zeroslack_core::control::ControlStep;
use zeroslack_core::protocol::{BoardState, DriveMode, FaultKind};
use zeroslack_core::trajectory::smoothstep5;

use crate::{Engagement, Firmware};

/// One tendon's progress through engaging and pretensioning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TendonProgress {
    /// Rod position (m) when the procedure started.
    start_pos: f64,
    /// Whether the magnets' snap-in (a negative force dip) has been seen.
    dip_seen: bool,
    /// Rod position (m) where the rod latched onto its anchor.
    contact: Option<f64>,
    /// Consecutive ticks the tension has been within the band around `tmin`.
    settled: u32,
}

/// Progress of the engaging and pretensioning procedures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Procedure<const N: usize> {
    start_tick: u32,
    tendons: [TendonProgress; N],
    /// Pretensioning again with the taut positions of this engagement known: the rods go
    /// back to them rather than search again.
    return_to: Option<[f64; N]>,
}

impl<const N: usize> Procedure<N> {
    /// A procedure starting at `tick` with the rods at `pos` (m).
    pub(crate) fn new(tick: u32, pos: [f64; N]) -> Self {
        Self {
            start_tick: tick,
            tendons: pos.map(|start_pos| TendonProgress {
                start_pos,
                dip_seen: false,
                contact: None,
                settled: 0,
            }),
            return_to: None,
        }
    }
}

/// How close (m) a rod going back to its taut position must come to count as there: a
/// tenth of a millimetre of motor travel, well inside the following-error bound.
const RETURN_TOLERANCE_M: f64 = 1e-4;

/// The ramp of `Stop`: from `from` (rad) at `start` to straight over `ticks`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Ramp {
    pub(crate) start: u32,
    pub(crate) ticks: u32,
    pub(crate) from: [f64; 2],
}

impl Default for Ramp {
    fn default() -> Self {
        Self {
            start: 0,
            ticks: 1,
            from: [0.0; 2],
        }
    }
}

impl<const N: usize> Firmware<N> {
    /// Starts pretensioning from where the rods are: a search for the taut positions or,
    /// when this engagement has found them at the calibration's `tmin`, the way back to
    /// them.
    ///
    /// A second search would not find the same positions: the sheath's friction holds
    /// whatever bend the last motion left (the hysteresis loop's half-width at a straight
    /// command), a force loop on the spool-side tension cannot see it, and every search
    /// would take the catheter as bent as it was then for straight, each bend adding its
    /// residue to the next (measured in `firmware_states`). The taut positions found from
    /// the catheter just engaged are the zero its calibration was identified against.
    pub(crate) fn begin_pretension(&mut self) {
        self.procedure = Procedure::new(self.now, self.positions());
        self.procedure.return_to = self
            .engagement
            .taut
            .filter(|_| self.engagement.taut_tmin == self.cal.tmin);
        self.hold_here();
        self.transition(BoardState::Pretensioning);
    }

    /// Each motor's zero-tension position (m): the taut position `taut` (m), where every
    /// tendon carried `tmin` (N), less the motor travel that stretches the tendons to `tmin`
    /// under `control`'s model: `offset = taut - ratio * G * [tmin; N]` (eq 2).
    pub(crate) fn offsets_from_taut(
        control: &ControlStep<N>,
        taut: &[f64; N],
        tmin: f64,
    ) -> Option<[f64; N]> {
        let model = control.model();
        let stretch = model.tendon_displacement(&[tmin; N]).ok()?;
        let motor = model.motor_from_tendon(&stretch);
        let mut off = *taut;
        for (o, m) in off.iter_mut().zip(motor.iter()) {
            *o -= m;
        }
        off.iter().all(|o| o.is_finite()).then_some(off)
    }

    /// Engaging: every rod not yet in contact advances at `engage_speed_m_per_s` until its
    /// force shows the magnets' snap-in; more than `engage_travel_m` without it is a fault.
    pub(crate) fn engage_step(&mut self) {
        let step = self.cfg.engage_speed_m_per_s * self.dt();
        let dip = self.cfg.contact_dip_n;
        let travel = self.cfg.engage_travel_m;
        let mut failed = None;
        for (i, (t, p)) in self
            .tendons
            .iter_mut()
            .zip(self.procedure.tendons.iter_mut())
            .enumerate()
        {
            if p.contact.is_some() {
                continue;
            }
            // The magnets' snap-in pulls the rod ahead: the driver's force dips negative, then
            // recovers once the rod has latched onto the anchor.
            if t.force_raw < -dip {
                p.dip_seen = true;
            } else if p.dip_seen && t.force_raw > -0.5 * dip {
                p.contact = Some(t.pos);
                t.setpoint = t.pos;
                continue;
            }
            if t.setpoint - p.start_pos > travel {
                failed = Some(i as u8);
            } else {
                t.setpoint += step;
            }
        }
        if let Some(motor) = failed {
            self.latch(FaultKind::EngageFailed { motor });
            return;
        }
        if self.procedure.tendons.iter().all(|p| p.contact.is_some()) {
            let contact = self.procedure.tendons.map(|p| p.contact.unwrap_or(0.0));
            self.engagement.offsets = Some(contact);
            match self.board.drive {
                DriveMode::Knob => {
                    self.engagement.taut = None;
                    self.desired = [0.0; 2];
                    self.commanded = [0.0; 2];
                    self.transition(BoardState::Ready);
                }
                DriveMode::ZeroSlack => self.begin_pretension(),
            }
        }
    }

    /// Pretensioning: a force loop drives every tendon's tension to `tmin`; once all have
    /// stayed within the band for `pretension_settle_ticks`, the positions are the taut ones
    /// and the offsets follow from them. Longer than `pretension_timeout_ticks` is a fault.
    ///
    /// Going back to known taut positions, each rod's setpoint moves to its taut position at
    /// `pretension_speed_m_per_s`; once every rod has been within `RETURN_TOLERANCE_M` of it
    /// for `pretension_settle_ticks`, those positions are the taut ones again.
    pub(crate) fn pretension_step(&mut self) {
        let dt = self.dt();
        let tmin = self.cal.tmin;
        let ratio = self.cal.spool_ratio;
        let band = self.cfg.pretension_tolerance * tmin.max(1e-3);
        let vmax = self.cfg.pretension_speed_m_per_s;
        let gain = self.cfg.pretension_gain_m_per_s_per_n;
        let return_to = self.procedure.return_to;
        for (i, (t, p)) in self
            .tendons
            .iter_mut()
            .zip(self.procedure.tendons.iter_mut())
            .enumerate()
        {
            let within = if let Some(taut) = &return_to {
                let goal = taut.get(i).copied().unwrap_or(t.setpoint);
                t.setpoint += (goal - t.setpoint).clamp(-vmax * dt, vmax * dt);
                (t.pos - goal).abs() <= RETURN_TOLERANCE_M
            } else {
                let err = tmin - t.force * ratio;
                t.setpoint += (gain * err).clamp(-vmax, vmax) * dt;
                err.abs() <= band
            };
            p.settled = if within {
                p.settled.saturating_add(1)
            } else {
                0
            };
        }
        let settle = self.cfg.pretension_settle_ticks;
        if self.procedure.tendons.iter().all(|p| p.settled >= settle) {
            let taut = return_to.unwrap_or_else(|| self.positions());
            match Self::offsets_from_taut(&self.control, &taut, tmin) {
                Some(off) => {
                    self.engagement = Engagement {
                        offsets: Some(off),
                        taut: Some(taut),
                        taut_tmin: tmin,
                    };
                    for t in &mut self.tendons {
                        t.setpoint = t.pos;
                    }
                    self.desired = [0.0; 2];
                    self.commanded = [0.0; 2];
                    self.control.reset();
                    self.transition(BoardState::Ready);
                }
                None => self.latch(FaultKind::PretensionFailed { motor: 0 }),
            }
            return;
        }
        if self.now.wrapping_sub(self.procedure.start_tick) > self.cfg.pretension_timeout_ticks {
            // Blame the tendon furthest from tmin.
            let mut worst = 0u8;
            let mut worst_err = -1.0;
            for (i, t) in self.tendons.iter().enumerate() {
                let err = (tmin - t.force * ratio).abs();
                if err > worst_err {
                    worst_err = err;
                    worst = i as u8;
                }
            }
            self.latch(FaultKind::PretensionFailed { motor: worst });
        }
    }

    /// The stop ramp: the bend falls from where `Stop` found it to straight along a quintic
    /// over `stop_ramp_s`, then the board is stopped.
    pub(crate) fn stop_step(&mut self) {
        let elapsed = self.now.wrapping_sub(self.ramp.start);
        let s = f64::from(elapsed) / f64::from(self.ramp.ticks.max(1));
        let k = 1.0 - smoothstep5(s);
        let target = [self.ramp.from[0] * k, self.ramp.from[1] * k];
        if self.command(target).is_err() {
            self.hold();
            return;
        }
        if s >= 1.0 {
            self.transition(BoardState::Stopped);
        }
    }
}
