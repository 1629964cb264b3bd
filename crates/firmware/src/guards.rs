//! The firmware's guards: conditions that latch a fault. Each must persist for a number of
//! ticks (so sensor noise cannot trip it), except a setpoint outside the stroke, which is
//! refused at once.
//!
//! Comparisons are written `!(x <= limit)` on purpose: a NaN reading violates the guard.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardState, DriveMode, FaultKind};

use crate::{Firmware, FirmwareConfig, TendonState};

/// Ticks the tension floor needs for its whole travel at its rate (`floor_travel_m /
/// floor_speed_m_per_s`), the part of the `tmin / 2` guard's allowance in which the floor
/// may still be restoring the tendon; 0 with the floor off.
fn floor_ticks(cfg: &FirmwareConfig) -> u32 {
    let s = cfg.floor_travel_m / cfg.floor_speed_m_per_s * f64::from(cfg.tick_hz);
    if s.is_finite() && s > 0.0 {
        // Rounded up without libm (`f64::ceil` is std's); the cast saturates, so a huge
        // ratio is u32::MAX, never a wrap.
        let t = s as u32;
        if f64::from(t) < s {
            t.saturating_add(1)
        } else {
            t
        }
    } else {
        0
    }
}

/// The least spool-side tension (N) tendon `i`'s encoder travel allows at rest:
///
/// ```text
/// t_implied = tmin + (kt / lt) x / spool_ratio - F,   x = pos - (setpoint - floor)
/// ```
///
/// with `x` the motor travel (m) the encoder measures beyond the control step's plan (the
/// tension floor's pull, as the rod followed it). The plan puts every tendon at or above
/// `tmin` from the pretension reference (the taut positions); pulling `x` more stretches it
/// by `x / spool_ratio`, at `kt / lt` for the whole tendon, the least stiff span (a sticking
/// sheath shortens the span that stretches, which only stiffens it). `F` is the sheath's
/// friction range (`FirmwareConfig::sheath_friction_max_n`): the spool side may read that
/// much below the rest of the tendon, or be slack by the stretch that much tension holds.
/// A reading below `t_implied` is not a tendon the floor is restoring but a force sensor
/// reading low or a tendon binding in its sheath beyond its range.
pub(crate) fn implied_tension_min<const N: usize>(
    cfg: &FirmwareConfig,
    cal: &CatheterParams<N>,
    i: usize,
    tendon: &TendonState,
) -> f64 {
    let (Some(kt), Some(lt)) = (cal.kt.get(i), cal.lt.get(i)) else {
        return f64::NEG_INFINITY;
    };
    let x = tendon.pos - (tendon.setpoint - tendon.floor);
    cal.tmin + kt / lt * x / cal.spool_ratio - cfg.sheath_friction_max_n
}

/// Whether tendon `i`'s tension reading is below what its travel implies (a NaN is).
fn implausible<const N: usize>(
    cfg: &FirmwareConfig,
    cal: &CatheterParams<N>,
    i: usize,
    tendon: &TendonState,
) -> bool {
    !(tendon.force * cal.spool_ratio >= implied_tension_min(cfg, cal, i, tendon))
}

/// One motor's consecutive-violation counters (ticks).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Counters {
    following: u32,
    force: u32,
    low: u32,
    implausible: u32,
    high: u32,
    stroke: u32,
}

/// Consecutive-violation counters per motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Guards<const N: usize> {
    counters: [Counters; N],
}

fn count(counter: &mut u32, violated: bool) -> u32 {
    *counter = if violated {
        counter.saturating_add(1)
    } else {
        0
    };
    *counter
}

impl<const N: usize> Guards<N> {
    /// Counters at zero.
    pub(crate) fn new() -> Self {
        Self {
            counters: [Counters::default(); N],
        }
    }

    /// Updates the counters with this tick's readings and commands; the first fault due, if
    /// any.
    ///
    /// `tension_guard` enables the `t <= tmax` check (zero-slack drive once taut) and
    /// `low_guard` the `t >= tmin / 2` one (the same, at rest: see `Firmware::low_tension_guard`),
    /// whose allowance is `tension_low_ticks` plus the floor's whole travel at its rate: a low
    /// reading the floor is still restoring is the sheath's relaxation, one it cannot restore
    /// within its travel is a slack, detached or broken tendon.
    /// Forces (N) are the filtered motor forces; tensions are `spool_ratio` times them.
    pub(crate) fn check(
        &mut self,
        cfg: &FirmwareConfig,
        cal: &CatheterParams<N>,
        tension_guard: bool,
        low_guard: bool,
        tendons: &[TendonState; N],
    ) -> Option<FaultKind> {
        let mut fault = None;
        let persist = cfg.guard_ticks.max(1);
        let low_ticks = cfg
            .tension_low_ticks
            .saturating_add(floor_ticks(cfg))
            .max(1);
        for (i, (tendon, c)) in tendons.iter().zip(self.counters.iter_mut()).enumerate() {
            let motor = i as u8;
            let (p, sp, f) = (tendon.pos, tendon.setpoint, tendon.force);
            let t = f * cal.spool_ratio;
            let setpoint_out = !(sp.is_finite() && sp >= 0.0 && sp <= cal.stroke);
            let position_out = !(p.is_finite() && p >= -1e-4 && p <= cal.stroke + 1e-4);
            let found = if setpoint_out || count(&mut c.stroke, position_out) >= persist {
                Some(FaultKind::StrokeLimit { motor })
            } else if count(&mut c.force, !(f.abs() <= cal.motor_force_max)) >= persist {
                Some(FaultKind::ForceLimit { motor })
            } else if count(&mut c.high, tension_guard && !(t <= cal.tmax)) >= persist {
                Some(FaultKind::TensionHigh { motor })
            } else if count(
                &mut c.implausible,
                low_guard && implausible(cfg, cal, i, tendon),
            ) >= persist
            {
                Some(FaultKind::TensionImplausible { motor })
            } else if count(&mut c.low, low_guard && !(t >= 0.5 * cal.tmin)) >= low_ticks {
                Some(FaultKind::TensionLow { motor })
            } else if count(&mut c.following, !((p - sp).abs() <= cfg.following_error_m))
                >= cfg.following_error_ticks.max(1)
            {
                Some(FaultKind::FollowingError { motor })
            } else {
                None
            };
            if fault.is_none() {
                fault = found;
            }
        }
        fault
    }
}

impl<const N: usize> Default for Guards<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// The first guard violated by the present readings alone (no persistence): what must be
/// gone before a fault may be cleared.
fn instant<const N: usize>(
    cfg: &FirmwareConfig,
    cal: &CatheterParams<N>,
    tension_guard: bool,
    tendons: &[TendonState; N],
) -> Option<FaultKind> {
    for (i, tendon) in tendons.iter().enumerate() {
        let motor = i as u8;
        let f = tendon.force;
        let t = f * cal.spool_ratio;
        let in_stroke = |x: f64| x.is_finite() && x >= -1e-4 && x <= cal.stroke + 1e-4;
        if !in_stroke(tendon.pos) || !in_stroke(tendon.setpoint) {
            return Some(FaultKind::StrokeLimit { motor });
        }
        if !(f.abs() <= cal.motor_force_max) {
            return Some(FaultKind::ForceLimit { motor });
        }
        if tension_guard && !(t <= cal.tmax) {
            return Some(FaultKind::TensionHigh { motor });
        }
        if tension_guard && implausible(cfg, cal, i, tendon) {
            return Some(FaultKind::TensionImplausible { motor });
        }
        if tension_guard && !(t >= 0.5 * cal.tmin) {
            return Some(FaultKind::TensionLow { motor });
        }
    }
    None
}

impl<const N: usize> Firmware<N> {
    /// Each tendon's tension estimate less the least its encoder travel allows (N,
    /// `implied_tension_min`): the plausibility guard's margin, negative when violated.
    pub fn plausibility_margin(&self) -> [f64; N] {
        let mut m = [0.0; N];
        for (i, (m, t)) in m.iter_mut().zip(self.tendons.iter()).enumerate() {
            *m = t.force * self.cal.spool_ratio - implied_tension_min(&self.cfg, &self.cal, i, t);
        }
        m
    }

    /// The first guard the present readings violate, without persistence.
    pub(crate) fn instant_violation(&self) -> Option<FaultKind> {
        instant(&self.cfg, &self.cal, self.guarded_tension(), &self.tendons)
    }

    /// Whether the tension guards apply: zero-slack drive, proven taut, not before ready.
    fn guarded_tension(&self) -> bool {
        use BoardState as S;
        self.board.drive == DriveMode::ZeroSlack
            && self.engagement.taut.is_some()
            && matches!(
                self.state,
                S::Ready | S::Tracking | S::Holding | S::Stopping | S::Stopped | S::Fault
            )
    }

    /// The `tension >= tmin / 2` guard watches the tendons at rest (ready, holding, stopped).
    /// While the tendons move, sheath friction unloads the spool side of every tendon being
    /// paid out: its spool-side tension (all the board can measure) drops by up to the
    /// sheath's friction while the tension along the sheath and at the tip stays up, so a low
    /// reading then says nothing about slack in the catheter. At rest it reveals a tendon that
    /// has gone slack, detached or broken. (Lead's decision, from the plant calibration: with
    /// the default plant a ~20 degree loop needs sheath friction that unloads the spool side
    /// below tmin / 2 for seconds during every sinusoid, so a guard during motion would fault
    /// every run of the paper's experiment. Tests of TensionLow must use a tendon at rest.)
    pub(crate) fn low_tension_guard(&self) -> bool {
        use BoardState as S;
        self.guarded_tension() && matches!(self.state, S::Ready | S::Holding | S::Stopped)
    }

    /// Checks this tick's guards and latches the first fault due.
    pub(crate) fn check_guards(&mut self) {
        if self.state == BoardState::Fault || self.state == BoardState::Boot {
            return;
        }
        let low = self.low_tension_guard();
        let tension = self.guarded_tension();
        if let Some(kind) = self
            .guards
            .check(&self.cfg, &self.cal, tension, low, &self.tendons)
        {
            self.latch(kind);
        }
    }
}
