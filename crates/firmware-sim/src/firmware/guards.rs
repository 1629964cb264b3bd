//! The firmware's guards: conditions that latch a fault. Each must persist for a number of
//! ticks (so sensor noise cannot trip it), except a setpoint outside the stroke, which is
//! refused at once.
//!
//! Comparisons are written `!(x <= limit)` on purpose: a NaN reading violates the guard.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::FaultKind;

use super::FirmwareConfig;

/// One tick's readings and commands, per motor.
#[derive(Debug, Clone, Copy)]
pub struct Readings<'a, const N: usize> {
    /// Measured positions (m).
    pub pos: &'a [f64; N],
    /// Commanded positions (m).
    pub setpoints: &'a [f64; N],
    /// Filtered motor forces (N).
    pub force: &'a [f64; N],
}

/// Consecutive-violation counters per motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Guards<const N: usize> {
    following: [u32; N],
    force: [u32; N],
    low: [u32; N],
    high: [u32; N],
    stroke: [u32; N],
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
    pub fn new() -> Self {
        Self {
            following: [0; N],
            force: [0; N],
            low: [0; N],
            high: [0; N],
            stroke: [0; N],
        }
    }

    /// Updates the counters with this tick's readings; the first fault due, if any.
    ///
    /// `tension_guard` enables the `t <= tmax` check (zero-slack drive once taut) and
    /// `low_guard` the `t >= tmin / 2` one (the same, at rest: see `Firmware::low_tension_guard`).
    /// Forces (N) are the filtered motor forces; tensions are `spool_ratio` times them.
    pub fn check(
        &mut self,
        cfg: &FirmwareConfig,
        cal: &CatheterParams<N>,
        tension_guard: bool,
        low_guard: bool,
        readings: Readings<'_, N>,
    ) -> Option<FaultKind> {
        let Readings {
            pos,
            setpoints,
            force,
        } = readings;
        let mut fault = None;
        let persist = cfg.guard_ticks.max(1);
        for (i, (((p, sp), f), c)) in pos
            .iter()
            .zip(setpoints.iter())
            .zip(force.iter())
            .zip(self.counters_mut())
            .enumerate()
        {
            let motor = i as u8;
            let [following, forcec, low, high, stroke] = c;
            let t = f * cal.spool_ratio;
            let setpoint_out = !(sp.is_finite() && *sp >= 0.0 && *sp <= cal.stroke);
            let position_out = !(p.is_finite() && *p >= -1e-4 && *p <= cal.stroke + 1e-4);
            let found = if setpoint_out || count(stroke, position_out) >= persist {
                Some(FaultKind::StrokeLimit { motor })
            } else if count(forcec, !(f.abs() <= cal.motor_force_max)) >= persist {
                Some(FaultKind::ForceLimit { motor })
            } else if count(high, tension_guard && !(t <= cal.tmax)) >= persist {
                Some(FaultKind::TensionHigh { motor })
            } else if count(low, low_guard && !(t >= 0.5 * cal.tmin))
                >= cfg.tension_low_ticks.max(1)
            {
                Some(FaultKind::TensionLow { motor })
            } else if count(following, !((p - sp).abs() <= cfg.following_error_m))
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

    fn counters_mut(&mut self) -> impl Iterator<Item = [&mut u32; 5]> {
        self.following
            .iter_mut()
            .zip(self.force.iter_mut())
            .zip(self.low.iter_mut())
            .zip(self.high.iter_mut())
            .zip(self.stroke.iter_mut())
            .map(|((((a, b), c), d), e)| [a, b, c, d, e])
    }
}

impl<const N: usize> Default for Guards<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// The first guard violated by the present readings alone (no persistence): what must be
/// gone before a fault may be cleared.
pub fn instant<const N: usize>(
    cal: &CatheterParams<N>,
    tension_guard: bool,
    pos: &[f64; N],
    setpoints: &[f64; N],
    force: &[f64; N],
) -> Option<FaultKind> {
    for (i, ((p, sp), f)) in pos
        .iter()
        .zip(setpoints.iter())
        .zip(force.iter())
        .enumerate()
    {
        let motor = i as u8;
        let t = f * cal.spool_ratio;
        let in_stroke = |x: &f64| x.is_finite() && *x >= -1e-4 && *x <= cal.stroke + 1e-4;
        if !in_stroke(p) || !in_stroke(sp) {
            return Some(FaultKind::StrokeLimit { motor });
        }
        if !(f.abs() <= cal.motor_force_max) {
            return Some(FaultKind::ForceLimit { motor });
        }
        if tension_guard && !(t <= cal.tmax) {
            return Some(FaultKind::TensionHigh { motor });
        }
        if tension_guard && !(t >= 0.5 * cal.tmin) {
            return Some(FaultKind::TensionLow { motor });
        }
    }
    None
}
