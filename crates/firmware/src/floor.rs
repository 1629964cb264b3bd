//! The tension floor: at rest, a tendon whose spool-side tension reads below `tmin` is pulled
//! back up to it by a bounded correction of its motor setpoint.
//!
//! After a move the sheath's friction keeps the tendons tensioned toward the tip while the
//! spool side of those paid out last relaxes, on the default plant far below `tmin` (the
//! sheath holds the difference), for longer than the `tmin / 2` guard allows at rest. What the board
//! measures (the spool side) then says nothing about slack at the tip, and the guard latched a
//! fault at the end of every run. The floor restores what the board measures instead of
//! loosening the guard: each tendon's correction `c` (m of motor travel, added to its setpoint)
//! follows
//!
//! ```text
//! dc/dt = clamp(k (tmin - t), -v, v),   0 <= c <= c_max
//! ```
//!
//! at rest (ready, holding, stopped, once taut under zero-slack drive), with `t` the
//! spool-side tension estimate, `k = floor_gain_m_per_s_per_n`, `v = floor_speed_m_per_s`,
//! `c_max = floor_travel_m`; it falls back to 0 where it is not needed (`t > tmin`). While the
//! catheter moves (tracking, stopping) it bleeds off at `v`, riding on the control step's
//! setpoints until it is gone.
//!
//! Why it is safe: it only pulls, toward `tmin`, the tension the allocation never goes below
//! anyway, by at most `c_max` and at most `v`; a spool side brought to `tmin` is still below
//! the tension the sheath holds toward the tip, so the sticking sheath does not slip and the
//! tip does not move (`tests/tests/end_state.rs` measures it on the plant); the `tmax`, force,
//! stroke and following-error guards still watch every tick, and a tendon the floor cannot
//! bring back to `tmin / 2` within its travel (slack, detached, broken) still trips the guard,
//! whose allowance covers the floor's whole travel at its rate. A reading the floor's own
//! travel makes implausible (below `guards::implied_tension_min`: a force sensor reading low,
//! a tendon binding in its sheath) stops the floor at once and latches `TensionImplausible`.
//! The travel is sized from the sheath's friction:
//! a hold in mid-motion leaves the spool side of the tendon being paid out slack by what the
//! motor ran ahead of the sticking sheath, up to 1.9 mm of motor travel on the default plant
//! (`tests/tests/end_state.rs` measures it, and the tip moving by less than 1 degree while the
//! floor takes it up).

use zeroslack_core::protocol::BoardState;

use super::Firmware;
use crate::guards::implied_tension_min;

impl<const N: usize> Firmware<N> {
    /// One tick of the tension floor (see the module docs).
    pub(crate) fn tension_floor_step(&mut self) {
        use BoardState as S;
        let rest = self.low_tension_guard();
        let moving = matches!(self.state, S::Tracking | S::Stopping);
        if !rest && !moving {
            return;
        }
        let dt = self.dt();
        let tmin = self.cal.tmin;
        let ratio = self.cal.spool_ratio;
        let v = self.cfg.floor_speed_m_per_s.max(0.0);
        let k = self.cfg.floor_gain_m_per_s_per_n;
        let c_max = self.cfg.floor_travel_m.max(0.0);
        for (i, t) in self.tendons.iter_mut().enumerate() {
            let rate = if rest {
                let r = k * (tmin - t.force * ratio);
                let r = if r.is_finite() { r.clamp(-v, v) } else { 0.0 };
                // A reading below what the travel implies is no slack to take up: pull no
                // further (the plausibility guard latches it).
                if t.force * ratio >= implied_tension_min(&self.cfg, &self.cal, i, t) {
                    r
                } else {
                    r.min(0.0)
                }
            } else {
                -v
            };
            let next = (t.floor + rate * dt).clamp(0.0, c_max);
            if rest {
                // At rest nothing else moves the setpoint: it takes the change.
                t.setpoint += next - t.floor;
            }
            t.floor = next;
        }
    }
}
