//! The generalized play: one play operator whose rising and falling edges are any increasing
//! piecewise-linear functions of the command, and its exact inverse.
//!
//! # The model
//!
//! The generalized play operator (Al Janaideh, Rakheja and Su, Mechatronics 2009; the
//! envelope functions `gamma_r`, `gamma_f` of its rising and falling edges) gives the measured
//! bending angle `y` (rad) for the commanded one `x` (rad) as
//!
//! ```text
//! y(t) = z(t) - c v(t),
//! z(t) = max(gamma_r(x(t)), min(gamma_f(x(t)), z(t-))),
//! ```
//!
//! `v` the reference's rate (rad/s) and `c >= 0` (s) its lag, as in [`crate::hysteresis`].
//! Each edge is linear between the knots `x_j = x_0 + j d` (`j = 0..n`, `2 <= n <=
//! MAX_KNOTS`) through its values there, and continues past the first and the last knot with
//! its end segment's slope. Both edges rise with at least [`MIN_SLOPE`], and the rising edge
//! never passes the falling one: `gamma_r <= gamma_f` at every knot, and the band does not
//! narrow past the ends.
//!
//! The edges hold the offset, the gain and the loop's shape at once: a tendon-sheath drive
//! has a steep edge where the pulled tendon releases, a shallow one where it pulls, and a kink
//! where the other tendon of the pair takes over, none of which one threshold or one width law
//! `r + k |x|` ([`crate::hysteresis::EnvelopePlay`], the special case of straight edges
//! kinked at zero) can follow.
//!
//! # In the other axis's bend
//!
//! The play of an axis's tendon pair narrows as the other pair bends the section: on the
//! default plant the idle RL pair's loop, swept by +-10 degrees of command, is 12.2 degrees
//! wide with AP straight, 10.8 with AP at +60 and 9.7 at -60. The band in the other axis's
//! bend `x_o` (rad) is the own one scaled about its centre line by
//!
//! ```text
//! s = max(1 - n x_o^2, MIN_BAND_SCALE),
//! gamma_r,s = m + s (gamma_r - m),  gamma_f,s = m + s (gamma_f - m),  m = (gamma_r + gamma_f) / 2,
//! ```
//!
//! `n` (1/rad^2, `0 <= n <= MAX_NARROWING`) the band's narrowing. Both scaled edges are
//! weighted means of the two with non-negative weights, so they keep every constraint above
//! ([`GeneralizedPlay::in_other_bend`]).
//!
//! # The inverse
//!
//! With `u = y + c v` the desired state of the play: `u > z` commands the rising edge's
//! inverse `x = gamma_r^-1(u)`, `u < z` the falling edge's `x = gamma_f^-1(u)`, and `u = z`
//! keeps the last command; then `z = u`. Each edge is increasing and piecewise linear, so its
//! inverse is too and is found by a scan of at most [`MAX_KNOTS`] segments: bounded time, no
//! allocation.

use postcard_schema::Schema;
use serde::{Deserialize, Serialize};

use crate::hysteresis::{HysteresisError, lag};

/// Most knots of an edge.
pub const MAX_KNOTS: usize = 13;

/// Least slope of an edge (output per command): the inverse's largest gain is its reciprocal.
pub const MIN_SLOPE: f64 = 0.05;

/// Largest narrowing `n` of the band in the other axis's bend (1/rad^2): the band halves at
/// 23 degrees.
pub const MAX_NARROWING: f64 = 3.0;

/// Least scale of the band in the other axis's bend (module docs).
pub const MIN_BAND_SCALE: f64 = 0.5;

/// A generalized play (module docs): its edges' values at evenly spaced knots.
///
/// Single precision, as fitted (a millionth of a degree), so the largest calibration fits in
/// one frame. Entries past `count` are unused (zero in models built here).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Schema)]
pub struct GeneralizedPlay {
    /// Command at the first knot `x_0` (rad).
    pub first_knot_rad: f32,
    /// Spacing `d` of the knots (rad, > 0).
    pub knot_step_rad: f32,
    /// Number of knots `n` (`2 ..= MAX_KNOTS`).
    pub count: u8,
    /// Rising edge `gamma_r(x_j)` (rad).
    pub rising_rad: [f32; MAX_KNOTS],
    /// Falling edge `gamma_f(x_j)` (rad).
    pub falling_rad: [f32; MAX_KNOTS],
    /// Rate lag `c` (s).
    pub rate_lag_s: f32,
    /// Narrowing `n` of the band in the other axis's bend (1/rad^2; module docs): 0 where the
    /// band does not depend on it.
    pub narrowing_per_rad2: f32,
}

/// The state of a [`GeneralizedPlay`] or of its inverse: the play's output `z` (rad) and the
/// last command (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GeneralizedState {
    z: f64,
    x: f64,
}

impl GeneralizedState {
    /// The play's output `z` (rad).
    pub fn output(&self) -> f64 {
        self.z
    }

    /// The command `x` (rad) the state was last moved by.
    pub fn command(&self) -> f64 {
        self.x
    }
}

/// One edge: knots `x_0 + j d`, values `v_j`.
#[derive(Clone, Copy)]
struct Edge<'a> {
    x0: f64,
    d: f64,
    v: &'a [f32],
}

impl Edge<'_> {
    fn at(&self, j: usize) -> f64 {
        self.v.get(j).map_or(0.0, |v| f64::from(*v))
    }

    fn last(&self) -> usize {
        self.v.len().saturating_sub(1)
    }

    /// Slope of segment `j` (from knot `j` to `j + 1`).
    fn slope(&self, j: usize) -> f64 {
        (self.at(j + 1) - self.at(j)) / self.d
    }

    /// `gamma(x)`.
    fn value(&self, x: f64) -> f64 {
        // The cast truncates toward zero and saturates (NaN and below zero give 0), which is
        // the floor wherever it is not clamped to the first segment anyway.
        let j = (((x - self.x0) / self.d) as usize).min(self.last().saturating_sub(1));
        self.at(j) + (x - (self.x0 + j as f64 * self.d)) * self.slope(j)
    }

    /// `gamma^-1(u)`: the segment holding `u`, else the end segments continued.
    fn inverse(&self, u: f64) -> f64 {
        let last = self.last();
        let j = (0..last.saturating_sub(1))
            .find(|&j| u < self.at(j + 1))
            .unwrap_or(last.saturating_sub(1));
        self.x0 + j as f64 * self.d + (u - self.at(j)) / self.slope(j)
    }
}

impl GeneralizedPlay {
    fn n(&self) -> usize {
        usize::from(self.count).min(MAX_KNOTS)
    }

    fn edge<'a>(&self, v: &'a [f32; MAX_KNOTS]) -> Edge<'a> {
        Edge {
            x0: f64::from(self.first_knot_rad),
            d: f64::from(self.knot_step_rad),
            v: v.get(..self.n()).unwrap_or(&[]),
        }
    }

    /// The rising edge `gamma_r(x)` (rad) at command `x` (rad).
    pub fn rising(&self, x: f64) -> f64 {
        self.edge(&self.rising_rad).value(x)
    }

    /// The falling edge `gamma_f(x)` (rad) at command `x` (rad).
    pub fn falling(&self, x: f64) -> f64 {
        self.edge(&self.falling_rad).value(x)
    }

    /// The command at knot `j` (rad).
    pub fn knot(&self, j: usize) -> f64 {
        f64::from(self.first_knot_rad) + j as f64 * f64::from(self.knot_step_rad)
    }

    /// Checks the constraints of the module docs; names the field.
    pub fn validate(&self) -> Result<(), HysteresisError> {
        let n = usize::from(self.count);
        if n > MAX_KNOTS {
            return Err(HysteresisError::TooManyKnots);
        }
        if n < 2 {
            return Err(HysteresisError::Invalid("count"));
        }
        for (name, v) in [
            ("first_knot_rad", self.first_knot_rad),
            ("knot_step_rad", self.knot_step_rad),
            ("rate_lag_s", self.rate_lag_s),
        ] {
            if !v.is_finite() {
                return Err(HysteresisError::NonFinite(name));
            }
        }
        if self.knot_step_rad <= 0.0 {
            return Err(HysteresisError::Invalid("knot_step_rad"));
        }
        if self.rate_lag_s < 0.0 {
            return Err(HysteresisError::Invalid("rate_lag_s"));
        }
        if !self.narrowing_per_rad2.is_finite() {
            return Err(HysteresisError::NonFinite("narrowing_per_rad2"));
        }
        if !(0.0..=MAX_NARROWING).contains(&f64::from(self.narrowing_per_rad2)) {
            return Err(HysteresisError::Invalid("narrowing_per_rad2"));
        }
        let (r, f) = (self.edge(&self.rising_rad), self.edge(&self.falling_rad));
        for (name, e) in [("rising_rad", r), ("falling_rad", f)] {
            if e.v.iter().any(|v| !v.is_finite()) {
                return Err(HysteresisError::NonFinite(name));
            }
            // A step too fine for f32 to resolve a slope gives an infinite one.
            if (0..n - 1).any(|j| !(e.slope(j).is_finite() && e.slope(j) >= MIN_SLOPE)) {
                return Err(HysteresisError::Invalid(name));
            }
        }
        if (0..n).any(|j| r.at(j) > f.at(j))
            || f.slope(n - 2) < r.slope(n - 2)
            || f.slope(0) > r.slope(0)
        {
            return Err(HysteresisError::Invalid("falling_rad"));
        }
        Ok(())
    }

    /// The scale `s` of the band with the other axis bent by `other` (rad; module docs): 1
    /// for a non-finite bend.
    pub fn band_scale(&self, other: f64) -> f64 {
        let s = 1.0 - f64::from(self.narrowing_per_rad2) * other * other;
        if s.is_finite() {
            s.clamp(MIN_BAND_SCALE, 1.0)
        } else {
            1.0
        }
    }

    /// The play with the other axis bent by `other` (rad): its edges scaled about their
    /// centre line by [`Self::band_scale`], its narrowing then 0 (module docs). The play
    /// itself where the scale is 1.
    pub fn in_other_bend(&self, other: f64) -> Self {
        let s = self.band_scale(other);
        if s >= 1.0 {
            return *self;
        }
        let (a, b) = ((0.5 * (1.0 + s)) as f32, (0.5 * (1.0 - s)) as f32);
        let mut m = *self;
        for (r, f) in m.rising_rad.iter_mut().zip(m.falling_rad.iter_mut()) {
            (*r, *f) = (a * *r + b * *f, b * *r + a * *f);
        }
        m.narrowing_per_rad2 = 0.0;
        m
    }

    /// The state nearest to output `y` (rad, at reference rate `rate`) that command `x` (rad)
    /// can hold: `z = clamp(y + c v, gamma_r(x), gamma_f(x))`. A play's state after an unknown
    /// history is anywhere in that band; this one moves the command least.
    pub fn holding(&self, x: f64, y: f64, rate: f64) -> GeneralizedState {
        let u = y + lag(f64::from(self.rate_lag_s), rate);
        let (lo, hi) = (self.rising(x), self.falling(x));
        let z = if u.is_finite() && lo <= hi {
            u.clamp(lo, hi)
        } else {
            lo
        };
        GeneralizedState { z, x }
    }

    /// The model's output (rad) for command `x` (rad) at reference rate `rate` (rad/s),
    /// advancing `state`.
    #[inline]
    pub fn output(&self, state: &mut GeneralizedState, x: f64, rate: f64) -> f64 {
        state.z = self.rising(x).max(self.falling(x).min(state.z));
        state.x = x;
        state.z - lag(f64::from(self.rate_lag_s), rate)
    }

    /// The play's output `z = y + c v` (rad) the output `y` (rad) asks for at reference rate
    /// `rate` (rad/s).
    pub fn target(&self, y: f64, rate: f64) -> f64 {
        y + lag(f64::from(self.rate_lag_s), rate)
    }

    /// The command (rad) whose output is `y` (rad) at reference rate `rate` (rad/s): the exact
    /// inverse of the module docs, advancing `state`.
    #[inline]
    pub fn invert(&self, state: &mut GeneralizedState, y: f64, rate: f64) -> f64 {
        self.invert_target(state, self.target(y, rate))
    }

    /// The command (rad) that moves the play's output to `u` ([`Self::target`]), advancing
    /// `state`.
    #[inline]
    pub fn invert_target(&self, state: &mut GeneralizedState, u: f64) -> f64 {
        let x = if u > state.z {
            self.edge(&self.rising_rad).inverse(u)
        } else if u < state.z {
            self.edge(&self.falling_rad).inverse(u)
        } else {
            state.x
        };
        if x.is_finite() {
            state.z = u;
            state.x = x;
        }
        state.x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Knots at -1, 0, 1 rad; the rising edge has slopes 1.4 then 0.8, the falling one 0.8 then
    /// 1.4, and the band at zero is `[-0.1, 0.1]`.
    fn model() -> GeneralizedPlay {
        let mut m = GeneralizedPlay {
            first_knot_rad: -1.0,
            knot_step_rad: 1.0,
            count: 3,
            rising_rad: [0.0; MAX_KNOTS],
            falling_rad: [0.0; MAX_KNOTS],
            rate_lag_s: 0.0,
            narrowing_per_rad2: 0.0,
        };
        m.rising_rad[..3].copy_from_slice(&[-1.5, -0.1, 0.7]);
        m.falling_rad[..3].copy_from_slice(&[-0.7, 0.1, 1.5]);
        m
    }

    #[test]
    fn the_edges_interpolate_and_extend_their_end_segments() {
        let m = model();
        m.validate().unwrap();
        assert!((m.rising(-0.5) - (-0.8)).abs() < 1e-6);
        assert!((m.rising(0.5) - 0.3).abs() < 1e-6);
        // Past the last knot the slope of the last segment, 0.8.
        assert!((m.rising(2.0) - 1.5).abs() < 1e-6);
        // Before the first the slope of the first, 1.4.
        assert!((m.rising(-2.0) - (-2.9)).abs() < 1e-6);
        assert!((m.falling(2.0) - 2.9).abs() < 1e-6);
    }

    #[test]
    fn the_play_holds_inside_the_band_and_follows_the_edges() {
        let m = model();
        let mut s = GeneralizedState::default();
        assert_eq!(m.output(&mut s, 0.0, 0.0), 0.0);
        // Rising to 1: on the rising edge.
        let y = m.output(&mut s, 1.0, 0.0);
        assert!((y - 0.7).abs() < 1e-6);
        // Back to 0.5: the falling edge there is 0.8 > 0.7, so it holds.
        assert!((m.output(&mut s, 0.5, 0.0) - 0.7).abs() < 1e-6);
        // At 0: the falling edge (0.1) is below 0.7, so it follows it.
        assert!((m.output(&mut s, 0.0, 0.0) - 0.1).abs() < 1e-6);
    }

    #[test]
    fn the_inverse_is_exact_along_any_path() {
        let m = GeneralizedPlay {
            rate_lag_s: 0.01,
            ..model()
        };
        let mut inv = GeneralizedState::default();
        let mut fwd = GeneralizedState::default();
        for k in 0..4000 {
            let t = k as f64 * 1e-3;
            let y = 1.2 * (2.0 * t).sin() + 0.3 * (7.0 * t).sin();
            let v = 2.4 * (2.0 * t).cos() + 2.1 * (7.0 * t).cos();
            let x = m.invert(&mut inv, y, v);
            let back = m.output(&mut fwd, x, v);
            assert!((back - y).abs() < 1e-9, "t {t}: {y} -> {x} -> {back}");
        }
    }

    #[test]
    fn holding_clamps_into_the_band_the_command_can_hold() {
        let m = model();
        let s = m.holding(0.0, 0.5, 0.0);
        assert!((s.output() - 0.1).abs() < 1e-6);
        let s = m.holding(0.0, -0.05, 0.0);
        assert!((s.output() - (-0.05)).abs() < 1e-6);
    }

    #[test]
    fn invalid_models_are_named() {
        let mut m = model();
        m.count = 1;
        assert_eq!(m.validate(), Err(HysteresisError::Invalid("count")));
        m.count = MAX_KNOTS as u8 + 1;
        assert_eq!(m.validate(), Err(HysteresisError::TooManyKnots));
        m = model();
        m.knot_step_rad = 0.0;
        assert_eq!(m.validate(), Err(HysteresisError::Invalid("knot_step_rad")));
        m = model();
        m.rising_rad[1] = -1.6;
        assert_eq!(m.validate(), Err(HysteresisError::Invalid("rising_rad")));
        m = model();
        m.falling_rad[1] = f32::NAN;
        assert_eq!(m.validate(), Err(HysteresisError::NonFinite("falling_rad")));
        m = model();
        m.rising_rad[1] = 0.2;
        assert_eq!(m.validate(), Err(HysteresisError::Invalid("falling_rad")));
        m = model();
        // Edges that would cross past the last knot.
        m.falling_rad[2] = 0.75;
        assert_eq!(m.validate(), Err(HysteresisError::Invalid("falling_rad")));
        m = model();
        m.rate_lag_s = -0.1;
        assert_eq!(m.validate(), Err(HysteresisError::Invalid("rate_lag_s")));
        m = model();
        m.narrowing_per_rad2 = -0.1;
        assert_eq!(
            m.validate(),
            Err(HysteresisError::Invalid("narrowing_per_rad2"))
        );
        m.narrowing_per_rad2 = f32::NAN;
        assert_eq!(
            m.validate(),
            Err(HysteresisError::NonFinite("narrowing_per_rad2"))
        );
    }

    #[test]
    fn the_band_narrows_about_its_centre_line_in_the_other_axis_s_bend() {
        let m = GeneralizedPlay {
            narrowing_per_rad2: 0.5,
            ..model()
        };
        m.validate().unwrap();
        assert_eq!(m.in_other_bend(0.0), m);
        assert_eq!(m.band_scale(f64::NAN), 1.0);
        // At 1 rad the band is half as wide (the floor); at 0.5 rad 7/8 of it.
        for (other, s) in [
            (0.5, 0.875),
            (-0.5, 0.875),
            (1.0, 0.5),
            (3.0, MIN_BAND_SCALE),
        ] {
            let b = m.in_other_bend(other);
            b.validate().unwrap();
            assert_eq!(b.narrowing_per_rad2, 0.0);
            for x in [-1.5, -0.3, 0.0, 0.4, 2.0] {
                let (w0, w) = (m.falling(x) - m.rising(x), b.falling(x) - b.rising(x));
                let (c0, c) = (m.falling(x) + m.rising(x), b.falling(x) + b.rising(x));
                assert!((w - s * w0).abs() < 1e-6, "{other} {x}: {w} {w0}");
                assert!((c - c0).abs() < 1e-6);
            }
        }
    }
}
