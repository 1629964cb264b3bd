//! One linear motor (Faulhaber LM 1483-080-11-C-like) with its driver, and the magnetic
//! coupling of its rod to the tendon anchor.
//!
//! The driver runs a cascade loop every substep, as motion controllers of this class do:
//!
//! ```text
//! v_cmd = clamp(kp (x_sp - x_enc), -v_max, v_max)                  position P
//! v_ref += clamp(v_cmd - v_ref, -a_max dt, a_max dt)               acceleration limit
//! F = clamp(kv (v_ref - v) + I, -F_lim, F_lim),  I' = ki (v_ref - v)  velocity PI
//! ```
//!
//! with `kv = m w`, `ki = kv w / 4`, `w = 2 pi f_v` (velocity-loop bandwidth `f_v`), and
//! `F_lim` the peak force, or the continuous force once the I^2 t estimate
//! `h' = (F^2 - h) / tau_th` exceeds its square. The rod obeys
//! `m a = F - T0 / ratio + F_mag - b v` (semi-implicit Euler), between hard stops at 0 and the
//! stroke. Before contact the anchor is held by the fan lock and the rod feels the magnets'
//! attraction `F_mag = F_m exp(-(c - x) / r_m)`, so the driver's force estimate dips by up to
//! `F_m` just before contact (the snap-in signature); once `x >= c` the magnets latch and the
//! anchor moves with the rod: the tendon's proximal end is displaced by `(x - c) / ratio`.

use super::config::TENDONS;
use super::lanes::{Lanes, Mask};

/// A motor's fixed values in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorParams {
    /// Stroke (m).
    pub stroke: f64,
    /// Rod mass (kg).
    pub mass: f64,
    /// Continuous force (N).
    pub force_continuous: f64,
    /// Peak force (N).
    pub force_peak: f64,
    /// Thermal time constant (s).
    pub thermal_tau: f64,
    /// Speed limit (m/s).
    pub speed_max: f64,
    /// Acceleration limit (m/s^2).
    pub accel_max: f64,
    /// Position gain (1/s).
    pub kp: f64,
    /// Velocity-loop proportional gain (N*s/m).
    pub kv: f64,
    /// Velocity-loop integral gain (N/m).
    pub ki: f64,
    /// Viscous friction (N*s/m).
    pub damping: f64,
    /// Encoder resolution (m).
    pub resolution: f64,
    /// `1 / mass` (1/kg).
    pub inv_mass: f64,
    /// `1 / resolution` (1/m).
    pub inv_resolution: f64,
    /// `1 / thermal_tau` (1/s).
    pub inv_thermal_tau: f64,
    /// `force_continuous^2` (N^2).
    pub force_continuous_sq: f64,
    /// Magnetic attraction at contact (N).
    pub magnet_force: f64,
    /// Attraction decay length (m).
    pub magnet_range: f64,
}

/// State of the four motors and their drivers, one lane per motor.
#[derive(Debug, Clone, PartialEq)]
pub struct Drives {
    /// Rod positions (m), 0 retracted; only [`Self::step`] moves them, within `[0, stroke]`.
    x: Lanes,
    /// Rod velocities (m/s).
    pub v: Lanes,
    /// Position setpoints (m).
    pub setpoint: Lanes,
    /// Positions where the rods meet their anchors (m).
    pub contact: Lanes,
    /// Whether rod and anchor are magnetically latched.
    pub latched: Mask,
    /// Drivers enabled.
    pub enabled: Mask,
    /// Forces the drivers apply (N).
    pub force: Lanes,
    /// Profile velocities (m/s).
    v_ref: Lanes,
    /// Velocity-loop integrals (N).
    integral: Lanes,
    /// I^2 t estimates (N^2).
    heat: Lanes,
}

/// `2^52`: from there on every `f64` is an integer.
const TWO_52: f64 = 4_503_599_627_370_496.0;

impl Drives {
    /// Retracted, disabled motors whose rods meet their anchors at `contact` (m).
    pub fn new(contact: [f64; TENDONS]) -> Self {
        let zero = Lanes::splat(0.0);
        Self {
            x: zero,
            v: zero,
            setpoint: zero,
            contact: Lanes::new(contact),
            latched: Mask::splat(false),
            enabled: Mask::splat(false),
            force: zero,
            v_ref: zero,
            integral: zero,
            heat: zero,
        }
    }

    /// Encoder readings (m): the positions quantised to the resolution, rounded half away
    /// from zero (the positions are never negative: the rods stop at 0).
    ///
    /// `floor(v + 0.5)` by the `2^52` trick (below `2^52`, `t + 2^52 - 2^52` is `t` rounded
    /// to the nearest integer; one less where that rounded up), which stays in packed floating
    /// point where an integer cast would not.
    #[inline(always)]
    pub fn encoder(&self, p: &MotorParams) -> Lanes {
        let t = self.x * p.inv_resolution + 0.5;
        let r = (t + TWO_52) - TWO_52;
        let floor = r - r.gt(t).keep(Lanes::splat(1.0));
        let n = t.lt(Lanes::splat(TWO_52)).select(floor, t);
        n * p.resolution
    }

    /// Rod positions (m), in `[0, stroke]`.
    pub fn positions(&self) -> Lanes {
        self.x
    }

    /// Enables or disables every driver; enabling holds the present positions.
    pub fn set_enabled(&mut self, enabled: bool, p: &MotorParams) {
        let enc = self.encoder(p);
        let start = Mask::splat(enabled) & !self.enabled;
        self.setpoint = start.select(enc, self.setpoint);
        self.v_ref = start.select(self.v, self.v_ref);
        let zero = Lanes::splat(0.0);
        self.integral = start.select(zero, self.integral);
        if !enabled {
            self.force = zero;
            self.integral = zero;
        }
        self.enabled = Mask::splat(enabled);
    }

    /// New setpoints (m), clamped to the stroke; a non-finite one is ignored.
    pub fn set_setpoints(&mut self, setpoints: &[f64; TENDONS], p: &MotorParams) {
        let mut current = self.setpoint.to_array();
        for (s, sp) in current.iter_mut().zip(setpoints) {
            if sp.is_finite() {
                *s = sp.clamp(0.0, p.stroke);
            }
        }
        self.setpoint = Lanes::new(current);
    }

    /// Displacements (m) of the tendons' proximal ends through a spool of `1 / inv_ratio`:
    /// zero until the magnets latch, `(x - c) / ratio` after.
    #[inline(always)]
    pub fn tendon_ends(&self, inv_ratio: f64) -> Lanes {
        self.latched.keep((self.x - self.contact) * inv_ratio)
    }

    /// [`Self::tendon_ends`] of one motor, dividing by `ratio` (`None` past the last).
    pub fn tendon_end(&self, i: usize, ratio: f64) -> Option<f64> {
        let (x, c) = (self.x.get(i)?, self.contact.get(i)?);
        Some(if self.latched.get(i)? {
            (x - c) / ratio
        } else {
            0.0
        })
    }

    /// Advances drivers and rods by `dt` (s) under the tendon tensions `tension` (N) at the
    /// spools' tendon side, through spools of `1 / inv_ratio`.
    #[inline(always)]
    pub fn step(&mut self, dt: f64, tension: Lanes, inv_ratio: f64, p: &MotorParams) {
        // Cascade loop (position P, acceleration limit, velocity PI), in every lane; the
        // disabled lanes keep their state.
        let e = self.setpoint - self.encoder(p);
        let v_cmd = (p.kp * e).limit_abs(Lanes::splat(p.speed_max));
        let dv = Lanes::splat(p.accel_max * dt);
        let v_ref = self.v_ref + (v_cmd - self.v_ref).limit_abs(dv);
        let ev = v_ref - self.v;
        let hot = self.heat.gt(Lanes::splat(p.force_continuous_sq));
        let limit = if hot.any() {
            hot.select(Lanes::splat(p.force_continuous), Lanes::splat(p.force_peak))
        } else {
            Lanes::splat(p.force_peak)
        };
        let integral = self.integral + p.ki * ev * dt;
        let unsat = p.kv * ev + integral;
        let force = unsat.limit_abs(limit);
        // Conditional integration (anti-windup): keep the integral only while the output is
        // not saturated, or when it unwinds. Usually every driver is on and none saturated.
        let unsaturated = unsat.eq(force);
        let on = self.enabled;
        if (on & unsaturated).all() {
            self.v_ref = v_ref;
            self.integral = integral.limit_abs(limit);
            self.force = force;
        } else {
            let keep = unsaturated | integral.abs().lt(self.integral.abs());
            self.v_ref = on.select(v_ref, self.v_ref);
            self.integral = (on & keep).select(integral.limit_abs(limit), self.integral);
            self.force = on.keep(force);
        }

        let alpha = dt * p.inv_thermal_tau;
        let alpha = if alpha < 1.0 { alpha } else { 1.0 };
        self.heat = self.heat + (self.force * self.force - self.heat) * alpha;

        // Once engaged every rod is latched: the whole tension, no magnet force.
        let engaged = self.latched.all();
        let a = if engaged {
            (self.force - tension * inv_ratio - p.damping * self.v) * p.inv_mass
        } else {
            let load = self.latched.keep(tension * inv_ratio);
            (self.force - load + self.magnet(p) - p.damping * self.v) * p.inv_mass
        };
        let v = self.v + a * dt;
        let x = self.x + v * dt;
        let stroke = Lanes::splat(p.stroke);
        // Hard stops at 0 and the stroke (> 0): the rod stops there and loses the velocity
        // into the stop.
        let low = x.le(Lanes::splat(0.0));
        let high = x.ge(stroke);
        self.x = x.positive_part().min(stroke);
        self.v = if (low | high).any() {
            low.select(v.positive_part(), high.select(v.min(Lanes::splat(0.0)), v))
        } else {
            v
        };
        if !engaged {
            self.latched = self.latched | self.x.ge(self.contact);
        }
    }

    /// The magnets' attraction on each rod not yet latched (N):
    /// `F_m exp(-max(c - x, 0) / r_m)`.
    #[inline(always)]
    fn magnet(&self, p: &MotorParams) -> Lanes {
        if p.magnet_force == 0.0 {
            return Lanes::splat(0.0);
        }
        let mut out = [0.0; TENDONS];
        for (((o, latched), c), x) in out
            .iter_mut()
            .zip(self.latched.to_array())
            .zip(self.contact.to_array())
            .zip(self.x.to_array())
        {
            if !latched {
                *o = p.magnet_force * (-(c - x).max(0.0) / p.magnet_range).exp();
            }
        }
        Lanes::new(out)
    }
}
