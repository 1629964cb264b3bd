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

/// State of one motor and its driver.
#[derive(Debug, Clone, PartialEq)]
pub struct Motor {
    /// Rod position (m), 0 retracted.
    pub x: f64,
    /// Rod velocity (m/s).
    pub v: f64,
    /// Position setpoint (m).
    pub setpoint: f64,
    /// Position where the rod meets its anchor (m).
    pub contact: f64,
    /// Whether rod and anchor are magnetically latched.
    pub latched: bool,
    /// Driver enabled.
    pub enabled: bool,
    /// Force the driver applies (N).
    pub force: f64,
    /// Profile velocity (m/s).
    v_ref: f64,
    /// Velocity-loop integral (N).
    integral: f64,
    /// I^2 t estimate (N^2).
    heat: f64,
}

impl Motor {
    /// A retracted, disabled motor whose rod meets its anchor at `contact` (m).
    pub fn new(contact: f64) -> Self {
        Self {
            x: 0.0,
            v: 0.0,
            setpoint: 0.0,
            contact,
            latched: false,
            enabled: false,
            force: 0.0,
            v_ref: 0.0,
            integral: 0.0,
            heat: 0.0,
        }
    }

    /// Encoder reading (m): the position quantised to the resolution.
    pub fn encoder(&self, p: &MotorParams) -> f64 {
        // Round half away from zero through a saturating integer cast (no libm call); rod
        // positions are within the stroke, far inside i64's range.
        let v = self.x * p.inv_resolution;
        let n = (v + 0.5_f64.copysign(v)) as i64;
        n as f64 * p.resolution
    }

    /// Enables or disables the driver; enabling holds the present position.
    pub fn set_enabled(&mut self, enabled: bool, p: &MotorParams) {
        if enabled && !self.enabled {
            self.setpoint = self.encoder(p);
            self.v_ref = self.v;
            self.integral = 0.0;
        }
        if !enabled {
            self.force = 0.0;
            self.integral = 0.0;
        }
        self.enabled = enabled;
    }

    /// New setpoint (m), clamped to the stroke; a non-finite one is ignored.
    pub fn set_setpoint(&mut self, sp: f64, p: &MotorParams) {
        if sp.is_finite() {
            self.setpoint = sp.clamp(0.0, p.stroke);
        }
    }

    /// Displacement (m) of the tendon's proximal end through a spool of `ratio`: zero until
    /// the magnets latch, `(x - c) / ratio` after.
    pub fn tendon_end(&self, ratio: f64) -> f64 {
        if self.latched {
            (self.x - self.contact) / ratio
        } else {
            0.0
        }
    }

    /// [`Self::tendon_end`] with `1 / ratio` precomputed.
    #[inline]
    pub fn tendon_end_inv(&self, inv_ratio: f64) -> f64 {
        if self.latched {
            (self.x - self.contact) * inv_ratio
        } else {
            0.0
        }
    }

    /// The present force limit (N): peak, or continuous while the I^2 t estimate is over.
    pub fn force_limit(&self, p: &MotorParams) -> f64 {
        if self.heat > p.force_continuous_sq {
            p.force_continuous
        } else {
            p.force_peak
        }
    }

    /// Advances driver and rod by `dt` (s) under the tendon tension `tension` (N) at the
    /// spool's tendon side, through a spool of `1 / inv_ratio`.
    #[inline]
    pub fn step(&mut self, dt: f64, tension: f64, inv_ratio: f64, p: &MotorParams) {
        if self.enabled {
            let e = self.setpoint - self.encoder(p);
            let v_cmd = limit_abs(p.kp * e, p.speed_max);
            let dv = p.accel_max * dt;
            self.v_ref += limit_abs(v_cmd - self.v_ref, dv);
            let ev = self.v_ref - self.v;
            let limit = self.force_limit(p);
            let integral = self.integral + p.ki * ev * dt;
            let unsat = p.kv * ev + integral;
            self.force = limit_abs(unsat, limit);
            // Conditional integration (anti-windup): keep the integral only while the output
            // is not saturated, or when it unwinds.
            if unsat == self.force || (integral.abs() < self.integral.abs()) {
                self.integral = limit_abs(integral, limit);
            }
        } else {
            self.force = 0.0;
        }
        let alpha = dt * p.inv_thermal_tau;
        let alpha = if alpha < 1.0 { alpha } else { 1.0 };
        self.heat += (self.force * self.force - self.heat) * alpha;

        let magnet = if self.latched || p.magnet_force == 0.0 {
            0.0
        } else {
            p.magnet_force * (-(self.contact - self.x).max(0.0) / p.magnet_range).exp()
        };
        let load = if self.latched {
            tension * inv_ratio
        } else {
            0.0
        };
        let a = (self.force - load + magnet - p.damping * self.v) * p.inv_mass;
        self.v += a * dt;
        self.x += self.v * dt;
        if self.x <= 0.0 {
            self.x = 0.0;
            self.v = self.v.max(0.0);
        } else if self.x >= p.stroke {
            self.x = p.stroke;
            self.v = self.v.min(0.0);
        }
        if !self.latched && self.x >= self.contact {
            self.latched = true;
        }
    }
}

/// `x` limited to `[-limit, limit]` (`limit >= 0`), by plain comparisons (one `minsd` and
/// one `maxsd`: `f64::clamp` and `f64::max` add NaN handling and a panic check here).
#[inline(always)]
fn limit_abs(x: f64, limit: f64) -> f64 {
    let x = if x < limit { x } else { limit };
    if x > -limit { x } else { -limit }
}
