//! Prandtl-Ishlinskii (PI) hysteresis of one bending axis, its exact inverse, and the backlash
//! a calibration measures.
//!
//! # The model
//!
//! The measured bending angle `y` (rad) as a function of the commanded one `x` (rad) is
//!
//! ```text
//! y(t) = y0 + w0 x(t) + sum_{i=1..n} w_i F_{r_i}[x](t) - c v(t),
//! F_r[x](t) = max(x(t) - r, min(x(t) + r, F_r[x](t-)))      (play operator, rest state 0)
//! ```
//!
//! with thresholds `0 < r_1 < ... < r_n` (rad), weights `w0 > 0`, `w_i >= 0` (so the model is
//! monotone and invertible), the zero offset `y0` (rad), and `n <= MAX_PLAYS`. `w0` is the
//! slope just after a reversal, `w0 + sum w_i` the slope once every play has engaged (the
//! static gain of a long monotone stroke).
//!
//! The rate-dependent extension is the lag `c v`, `v` the rate of the reference (the desired
//! angle, rad/s) and `c >= 0` (s): the viscous drag of a lubricated sheath adds a tension, and
//! so an angle, proportional to the tendon's speed, so the loop widens with speed. `c = 0` is
//! the classical PI operator. (Thresholds that grow with the rate, the other common
//! extension, lose the exact inverse whenever the rate falls: a shrinking play pushes its
//! neighbours out of order.)
//!
//! # The inverse
//!
//! The inverse of a PI operator is a PI operator (Kuhnen 2003; Krejci and Kuhnen 2001): with
//! `r_0 = 0` and `W_i = w0 + w_1 + ... + w_i`,
//!
//! ```text
//! r'_i = sum_{j=0..i} w_j (r_i - r_j),   w'_0 = 1 / w0,   w'_i = -w_i / (W_i W_{i-1}),
//! x = w'_0 u + sum_i w'_i F_{r'_i}[u](t),   u = y - y0 + c v,
//! ```
//!
//! both starting at rest; exact for the same reference rate `v`.
//!
//! Every evaluation costs `n <= MAX_PLAYS` play updates and never allocates.
//!
//! # The envelope play
//!
//! A tendon-sheath drive's friction is proportional to the tension (the capstan law), and the
//! tension to the angle it holds, so its loop widens with the angle: a play of fixed width
//! (the PI model's) cannot follow it. [`EnvelopePlay`] is one generalised play whose half-width
//! grows with the command:
//!
//! ```text
//! y(t) = y0 + g z(t) - c v(t),
//! z(t) = max(x - h(x), min(x + h(x), z(t-))),   h(x) = r + k |x|,   (rest state 0)
//! ```
//!
//! with `g > 0` the gain of the loop's centre line `y = y0 + g x`, `r >= 0` (rad) the
//! half-width at zero, `0 <= k < 1` its growth per radian. While `|x|` grows the output follows
//! `g (1 - k) x - g r` (the pulled tendon stretches more), while it shrinks
//! `g (1 + k) x + g r`, and after a reversal it holds until the other edge is reached.
//!
//! Its exact inverse takes the desired centre-line value `u = (y - y0 + c v) / g` and
//! commands the edge that moves `z` to `u`: rising (`u > z`) the `x` with `x - h(x) = u`,
//! `x = (u + r) / (1 - k sgn(u + r))`; falling the `x` with `x + h(x) = u`,
//! `x = (u - r) / (1 + k sgn(u - r))`; unchanged while `u = z`.

use postcard_schema::Schema;
use serde::{Deserialize, Serialize};

use crate::droop::Droop;
use crate::generalized_play::GeneralizedPlay;

/// Most play operators of a model.
pub const MAX_PLAYS: usize = 6;

/// Largest rate lag `|c v|` (rad) applied, so a rate spike cannot throw the command far.
pub const MAX_RATE_LAG_RAD: f64 = 0.35;

/// One play (backlash) operator of half-width `r` (rad) from state `z`: the new state.
#[inline]
pub fn play(x: f64, r: f64, z: f64) -> f64 {
    (x - r).max((x + r).min(z))
}

/// A PI model of one axis: see the module docs for the equation. Entries of `thresholds` and
/// `weights` past `count` are unused (zero in models built here).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Schema)]
pub struct PiModel {
    /// Zero offset `y0` (rad): the measured angle at rest with zero command.
    pub offset_rad: f64,
    /// Weight `w0` of the linear term (> 0, dimensionless).
    pub linear: f64,
    /// Play thresholds `r_i` (rad), strictly increasing and positive.
    pub thresholds_rad: [f64; MAX_PLAYS],
    /// Play weights `w_i` (>= 0, dimensionless).
    pub weights: [f64; MAX_PLAYS],
    /// Number of plays `n` (<= [`MAX_PLAYS`]).
    pub count: u8,
    /// Rate lag `c` (s): the output lags by `c v`, `v` the reference rate.
    pub rate_lag_s: f64,
}

/// Backlash measured per direction (rad): while the command rises the tip lags it by
/// `rising`, while it falls the tip leads by `falling`. The loop's width is their sum.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Schema)]
pub struct Backlash {
    /// Lag on the rising branch (rad, >= 0). Single precision, as measured (a hundredth of a
    /// degree), so the largest calibration fits in one frame.
    pub rising_rad: f32,
    /// Lead on the falling branch (rad, >= 0).
    pub falling_rad: f32,
}

/// What a calibration measured of one axis's hysteresis and droop; `None` where it measured
/// nothing.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, Schema)]
pub struct AxisHysteresis {
    /// Backlash per direction (the paper's directional compensator takes its shifts from it).
    pub backlash: Option<Backlash>,
    /// The fitted PI model (the fitted compensator is its inverse unless `envelope` or
    /// `generalized` is set).
    pub model: Option<PiModel>,
    /// The fitted envelope play, where calibration selected it over the PI model (the fitted
    /// compensator is then its inverse).
    pub envelope: Option<EnvelopePlay>,
    /// The fitted generalized play, where calibration selected it over both (the fitted
    /// compensator is then its inverse).
    pub generalized: Option<GeneralizedPlay>,
    /// The droop even in the bend ([`crate::droop`]), which the fitted compensator removes.
    pub droop: Option<Droop>,
}

/// One generalised play of half-width `r + k |x|` (module docs, "The envelope play").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Schema)]
pub struct EnvelopePlay {
    /// Zero offset `y0` (rad).
    pub offset_rad: f64,
    /// Gain `g` of the loop's centre line (> 0, dimensionless).
    pub gain: f64,
    /// Half-width `r` at zero command (rad, >= 0).
    pub half_width_rad: f64,
    /// Growth `k` of the half-width per radian of command (0 <= k < 1).
    pub width_per_rad: f64,
    /// Rate lag `c` (s), as in [`PiModel`].
    pub rate_lag_s: f64,
}

/// The state of an [`EnvelopePlay`] or of its inverse: the play's output `z` (rad) and the
/// last command (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnvelopeState {
    z: f64,
    x: f64,
}

impl EnvelopeState {
    /// The play's output `z` (rad, before the offset and gain).
    pub fn output(&self) -> f64 {
        self.z
    }

    /// The command `x` (rad) the state was last moved by.
    pub fn command(&self) -> f64 {
        self.x
    }
}

impl EnvelopePlay {
    /// Checks the constraints of the module docs; names the field.
    pub fn validate(&self) -> Result<(), HysteresisError> {
        for (name, v) in [
            ("offset_rad", self.offset_rad),
            ("gain", self.gain),
            ("half_width_rad", self.half_width_rad),
            ("width_per_rad", self.width_per_rad),
            ("rate_lag_s", self.rate_lag_s),
        ] {
            if !v.is_finite() {
                return Err(HysteresisError::NonFinite(name));
            }
        }
        if self.gain <= 0.0 {
            return Err(HysteresisError::Invalid("gain"));
        }
        if self.half_width_rad < 0.0 {
            return Err(HysteresisError::Invalid("half_width_rad"));
        }
        if !(0.0..0.95).contains(&self.width_per_rad) {
            return Err(HysteresisError::Invalid("width_per_rad"));
        }
        if self.rate_lag_s < 0.0 {
            return Err(HysteresisError::Invalid("rate_lag_s"));
        }
        Ok(())
    }

    /// The half-width `h(x) = r + k |x|` (rad).
    #[inline]
    pub fn half_width(&self, x: f64) -> f64 {
        self.half_width_rad + self.width_per_rad * x.abs()
    }

    /// The play alone (`g = 1`, no offset, no lag): the new `z` for command `x`.
    #[inline]
    pub fn play(&self, state: &mut EnvelopeState, x: f64) -> f64 {
        let h = self.half_width(x);
        state.z = (x - h).max((x + h).min(state.z));
        state.x = x;
        state.z
    }

    /// The state nearest to output `y` (rad, at reference rate `rate`) that command `x` (rad)
    /// can hold: `z = clamp(u, x - h(x), x + h(x))`, `u` the centre-line value of `y` as in
    /// [`Self::invert`]. A play's state after an unknown history is anywhere in that band;
    /// this one moves the command least.
    pub fn holding(&self, x: f64, y: f64, rate: f64) -> EnvelopeState {
        let u = (y - self.offset_rad + lag(self.rate_lag_s, rate)) / self.gain;
        let h = self.half_width(x);
        let z = if u.is_finite() {
            u.clamp(x - h, x + h)
        } else {
            x
        };
        EnvelopeState { z, x }
    }

    /// The model's output (rad) for command `x` (rad) at reference rate `rate` (rad/s).
    #[inline]
    pub fn output(&self, state: &mut EnvelopeState, x: f64, rate: f64) -> f64 {
        self.offset_rad + self.gain * self.play(state, x) - lag(self.rate_lag_s, rate)
    }

    /// The play's output `z = (y - y0 + c v) / g` (rad) the output `y` (rad) asks for at
    /// reference rate `rate` (rad/s).
    pub fn target(&self, y: f64, rate: f64) -> f64 {
        (y - self.offset_rad + lag(self.rate_lag_s, rate)) / self.gain
    }

    /// The command (rad) whose output is `y` (rad) at reference rate `rate` (rad/s): the exact
    /// inverse of the module docs, advancing `state`.
    #[inline]
    pub fn invert(&self, state: &mut EnvelopeState, y: f64, rate: f64) -> f64 {
        self.invert_target(state, self.target(y, rate))
    }

    /// The command (rad) that moves the play's output to `u` ([`Self::target`]), advancing
    /// `state`.
    #[inline]
    pub fn invert_target(&self, state: &mut EnvelopeState, u: f64) -> f64 {
        let (r, k) = (self.half_width_rad, self.width_per_rad);
        let x = if u > state.z {
            let a = u + r;
            a / (1.0 - k * a.signum())
        } else if u < state.z {
            let a = u - r;
            a / (1.0 + k * a.signum())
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

/// The rate lag `c v` (rad) within `+-MAX_RATE_LAG_RAD`; 0 for a non-finite product.
#[inline]
pub(crate) fn lag(c: f64, rate: f64) -> f64 {
    let l = c * rate;
    if l.is_finite() {
        l.clamp(-MAX_RATE_LAG_RAD, MAX_RATE_LAG_RAD)
    } else {
        0.0
    }
}

/// Why a hysteresis model was refused; names the field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HysteresisError {
    /// A value is NaN or infinite.
    NonFinite(&'static str),
    /// A weight or threshold is negative, `w0` not positive, or the thresholds not
    /// increasing.
    Invalid(&'static str),
    /// `count` is above [`MAX_PLAYS`].
    TooManyPlays,
    /// `count` is above [`crate::generalized_play::MAX_KNOTS`].
    TooManyKnots,
}

impl core::fmt::Display for HysteresisError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite(k) => write!(f, "hysteresis `{k}` must be finite"),
            Self::Invalid(k) => write!(f, "hysteresis `{k}` is out of range"),
            Self::TooManyPlays => write!(f, "hysteresis `count` is above {MAX_PLAYS}"),
            Self::TooManyKnots => write!(
                f,
                "hysteresis `count` is above {}",
                crate::generalized_play::MAX_KNOTS
            ),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for HysteresisError {}

/// A weighted sum of plays with a linear term, with its state: the model and its inverse alike
/// (the inverse's play weights are negative).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaySum {
    linear: f64,
    thresholds: [f64; MAX_PLAYS],
    weights: [f64; MAX_PLAYS],
    count: usize,
    state: [f64; MAX_PLAYS],
}

impl PlaySum {
    /// `linear x + sum_i weights_i F_{r_i}[x]`, advancing every play by one step.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let mut y = self.linear * x;
        for ((z, r), w) in self
            .state
            .iter_mut()
            .zip(self.thresholds.iter())
            .zip(self.weights.iter())
            .take(self.count)
        {
            *z = play(x, *r, *z);
            y += w * *z;
        }
        y
    }

    /// Every play back at rest (0).
    pub fn reset(&mut self) {
        self.state = [0.0; MAX_PLAYS];
    }

    /// The plays' current states (rad).
    pub fn state(&self) -> &[f64] {
        self.state.get(..self.count).unwrap_or(&[])
    }
}

impl PiModel {
    /// The identity: no plays, `w0 = 1`, no offset.
    pub fn identity() -> Self {
        Self {
            offset_rad: 0.0,
            linear: 1.0,
            thresholds_rad: [0.0; MAX_PLAYS],
            weights: [0.0; MAX_PLAYS],
            count: 0,
            rate_lag_s: 0.0,
        }
    }

    /// The plays in use, `(r_i, w_i)`.
    pub fn plays(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.thresholds_rad
            .iter()
            .copied()
            .zip(self.weights.iter().copied())
            .take(usize::from(self.count))
    }

    /// The static gain `w0 + sum w_i`: the slope once every play has engaged.
    pub fn static_gain(&self) -> f64 {
        self.linear + self.plays().map(|(_, w)| w).sum::<f64>()
    }

    /// Checks the constraints of the module docs.
    pub fn validate(&self) -> Result<(), HysteresisError> {
        if usize::from(self.count) > MAX_PLAYS {
            return Err(HysteresisError::TooManyPlays);
        }
        for (name, v) in [
            ("offset_rad", self.offset_rad),
            ("linear", self.linear),
            ("rate_lag_s", self.rate_lag_s),
        ] {
            if !v.is_finite() {
                return Err(HysteresisError::NonFinite(name));
            }
        }
        if self.linear <= 0.0 {
            return Err(HysteresisError::Invalid("linear"));
        }
        if self.rate_lag_s < 0.0 {
            return Err(HysteresisError::Invalid("rate_lag_s"));
        }
        let mut last = 0.0;
        for (r, w) in self.plays() {
            if !r.is_finite() {
                return Err(HysteresisError::NonFinite("thresholds_rad"));
            }
            if !w.is_finite() {
                return Err(HysteresisError::NonFinite("weights"));
            }
            if r <= last {
                return Err(HysteresisError::Invalid("thresholds_rad"));
            }
            if w < 0.0 {
                return Err(HysteresisError::Invalid("weights"));
            }
            last = r;
        }
        Ok(())
    }

    /// The rate lag `c v` (rad) for a reference rate `rate` (rad/s), within
    /// `+-MAX_RATE_LAG_RAD`; 0 for a non-finite rate.
    #[inline]
    pub fn lag(&self, rate: f64) -> f64 {
        lag(self.rate_lag_s, rate)
    }

    /// The model's output (rad) for the command `x` (rad) at reference rate `rate` (rad/s),
    /// advancing `op` (this model's [`Self::operator`]).
    #[inline]
    pub fn output(&self, op: &mut PlaySum, x: f64, rate: f64) -> f64 {
        self.offset_rad + op.step(x) - self.lag(rate)
    }

    /// The command (rad) whose output is `y` (rad) at reference rate `rate` (rad/s),
    /// advancing `inv` (this model's [`Self::inverse`]).
    #[inline]
    pub fn invert(&self, inv: &mut PlaySum, y: f64, rate: f64) -> f64 {
        inv.step(y - self.offset_rad + self.lag(rate))
    }

    /// The plays and linear term as an operator at rest (see [`Self::output`]).
    pub fn operator(&self) -> Result<PlaySum, HysteresisError> {
        self.validate()?;
        Ok(PlaySum {
            linear: self.linear,
            thresholds: self.thresholds_rad,
            weights: self.weights,
            count: usize::from(self.count),
            state: [0.0; MAX_PLAYS],
        })
    }

    /// The exact inverse of the plays and linear term (module docs) as an operator at rest
    /// (see [`Self::invert`]).
    pub fn inverse(&self) -> Result<PlaySum, HysteresisError> {
        self.validate()?;
        let n = usize::from(self.count);
        let mut thresholds = [0.0; MAX_PLAYS];
        let mut weights = [0.0; MAX_PLAYS];
        // W_{i-1} and sum_{j<i} w_j r_j, carried along i.
        let mut w_before = self.linear;
        let mut wr_before = 0.0;
        for ((ri, wi), (r_out, w_out)) in self
            .plays()
            .zip(thresholds.iter_mut().zip(weights.iter_mut()))
        {
            let w_upto = w_before + wi;
            // sum_{j=0..i} w_j (r_i - r_j) = W_i r_i - sum_{j<=i} w_j r_j.
            *r_out = w_upto * ri - (wr_before + wi * ri);
            *w_out = -wi / (w_upto * w_before);
            w_before = w_upto;
            wr_before += wi * ri;
        }
        Ok(PlaySum {
            linear: 1.0 / self.linear,
            thresholds,
            weights,
            count: n,
            state: [0.0; MAX_PLAYS],
        })
    }
}

impl Backlash {
    /// Checks that both shifts are finite and non-negative.
    pub fn validate(&self) -> Result<(), HysteresisError> {
        for (name, v) in [
            ("rising_rad", f64::from(self.rising_rad)),
            ("falling_rad", f64::from(self.falling_rad)),
        ] {
            if !v.is_finite() {
                return Err(HysteresisError::NonFinite(name));
            }
            if v < 0.0 {
                return Err(HysteresisError::Invalid(name));
            }
        }
        Ok(())
    }

    /// The loop's width `rising + falling` (rad).
    pub fn width(&self) -> f64 {
        f64::from(self.rising_rad) + f64::from(self.falling_rad)
    }
}

impl AxisHysteresis {
    /// Whether a fitted model (PI, envelope or generalized play) is present: the fitted
    /// compensator needs one.
    pub fn has_fitted_model(&self) -> bool {
        self.model.is_some() || self.envelope.is_some() || self.generalized.is_some()
    }

    /// Checks whatever is present.
    pub fn validate(&self) -> Result<(), HysteresisError> {
        if let Some(b) = &self.backlash {
            b.validate()?;
        }
        if let Some(m) = &self.model {
            m.validate()?;
        }
        if let Some(e) = &self.envelope {
            e.validate()?;
        }
        if let Some(g) = &self.generalized {
            g.validate()?;
        }
        if let Some(d) = &self.droop {
            d.validate()?;
        }
        Ok(())
    }
}

/// The rate of a sampled reference, as the compensator and the calibration both estimate it:
/// the backward difference over `dt`, the previous rate when `dt` is not positive.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RateEstimate {
    last: Option<f64>,
    rate: f64,
}

impl RateEstimate {
    /// The rate (rad/s) after the reference reached `x` (rad) `dt` seconds after the previous
    /// sample.
    #[inline]
    pub fn update(&mut self, x: f64, dt: f64) -> f64 {
        if let Some(last) = self.last
            && dt > 0.0
        {
            let v = (x - last) / dt;
            if v.is_finite() {
                self.rate = v;
            }
        }
        self.last = Some(x);
        self.rate
    }

    /// Forgets the history.
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(rs: &[f64], ws: &[f64], w0: f64, c: f64) -> PiModel {
        let mut m = PiModel::identity();
        m.linear = w0;
        m.rate_lag_s = c;
        m.count = rs.len() as u8;
        for (i, (r, w)) in rs.iter().zip(ws).enumerate() {
            m.thresholds_rad[i] = *r;
            m.weights[i] = *w;
        }
        m
    }

    #[test]
    fn a_single_play_is_backlash() {
        // w0 -> 0 with one play of half-width 0.1: the output lags by 0.1 on both branches.
        let m = model(&[0.1], &[1.0], 1e-9, 0.0);
        let mut op = m.operator().unwrap();
        let mut y = 0.0;
        for k in 0..=100 {
            y = op.step(k as f64 * 0.01);
        }
        assert!((y - 0.9).abs() < 1e-6, "{y}");
        y = op.step(0.85);
        assert!(
            (y - 0.9).abs() < 1e-6,
            "inside the play the output holds: {y}"
        );
        y = op.step(0.5);
        assert!((y - 0.6).abs() < 1e-6, "{y}");
    }

    #[test]
    fn the_inverse_of_a_known_pair_is_in_closed_form() {
        // w0 = 1, one play r = 1, w = 1: slope 1 then 2. Inverse: slope 1 then 1/2, its play at
        // r' = w0 (r - 0) = 1 with weight -1 / (2 * 1).
        let m = model(&[1.0], &[1.0], 1.0, 0.0);
        let inv = m.inverse().unwrap();
        assert_eq!(inv.linear, 1.0);
        assert_eq!(inv.thresholds[0], 1.0);
        assert_eq!(inv.weights[0], -0.5);
    }

    #[test]
    fn invalid_models_are_named() {
        let mut m = model(&[0.1, 0.05], &[0.2, 0.3], 0.5, 0.0);
        assert_eq!(
            m.validate(),
            Err(HysteresisError::Invalid("thresholds_rad"))
        );
        m.thresholds_rad[1] = 0.2;
        assert_eq!(m.validate(), Ok(()));
        m.weights[0] = -0.1;
        assert_eq!(m.validate(), Err(HysteresisError::Invalid("weights")));
        m.weights[0] = 0.1;
        m.linear = 0.0;
        assert_eq!(m.validate(), Err(HysteresisError::Invalid("linear")));
        m.linear = f64::NAN;
        assert_eq!(m.validate(), Err(HysteresisError::NonFinite("linear")));
        m.linear = 1.0;
        m.count = MAX_PLAYS as u8 + 1;
        assert_eq!(m.validate(), Err(HysteresisError::TooManyPlays));
    }

    fn envelope(r: f64, k: f64) -> EnvelopePlay {
        EnvelopePlay {
            offset_rad: 0.01,
            gain: 0.9,
            half_width_rad: r,
            width_per_rad: k,
            rate_lag_s: 0.02,
        }
    }

    #[test]
    fn the_envelope_plays_edges_are_the_pulled_and_released_lines() {
        // g = 1, r = 0.05, k = 0.2: rising from rest the output is (1 - k) x - r once engaged;
        // after the reversal at 1.0 it holds 0.75 until (1 + k) x + r = 0.75, x = 0.583.
        let m = EnvelopePlay {
            offset_rad: 0.0,
            gain: 1.0,
            half_width_rad: 0.05,
            width_per_rad: 0.2,
            rate_lag_s: 0.0,
        };
        let mut s = EnvelopeState::default();
        let mut y = 0.0;
        for k in 0..=100 {
            y = m.output(&mut s, k as f64 * 0.01, 0.0);
        }
        assert!((y - 0.75).abs() < 1e-12, "{y}");
        assert!((m.output(&mut s, 0.6, 0.0) - 0.75).abs() < 1e-12);
        let x = (0.75 - 0.05) / 1.2;
        assert!((m.output(&mut s, x - 0.01, 0.0) - (1.2 * (x - 0.01) + 0.05)).abs() < 1e-12);
        // Below zero the roles swap: still falling, |x| grows, the slope is 1 - k.
        let y = m.output(&mut s, -0.5, 0.0);
        assert!((y - (0.8 * -0.5 + 0.05)).abs() < 1e-12, "{y}");
    }

    #[test]
    fn the_envelope_inverse_is_exact() {
        let m = envelope(0.04, 0.25);
        let (mut fwd, mut inv) = (EnvelopeState::default(), EnvelopeState::default());
        let mut rate = RateEstimate::default();
        let dt = 1e-3;
        for k in 0..6000 {
            let t = k as f64 * dt;
            let y = 0.8 * (2.0 * core::f64::consts::PI * t / 2.0).sin()
                + 0.2 * (2.0 * core::f64::consts::PI * t / 0.7).sin();
            let v = rate.update(y, dt);
            let x = m.invert(&mut inv, y, v);
            let out = m.output(&mut fwd, x, v);
            assert!((out - y).abs() < 1e-9, "t {t}: {out} for {y}");
        }
        assert_eq!(
            envelope(0.0, 1.0).validate(),
            Err(HysteresisError::Invalid("width_per_rad"))
        );
        assert_eq!(
            envelope(-0.1, 0.1).validate(),
            Err(HysteresisError::Invalid("half_width_rad"))
        );
    }

    #[test]
    fn rate_lag_is_bounded() {
        let m = model(&[0.1], &[1.0], 1.0, 0.05);
        assert_eq!(m.lag(0.0), 0.0);
        assert!((m.lag(-2.0) + 0.1).abs() < 1e-15);
        assert_eq!(m.lag(1e300), MAX_RATE_LAG_RAD);
        assert_eq!(m.lag(f64::NAN), 0.0);
        let mut r = RateEstimate::default();
        assert_eq!(r.update(1.0, 0.1), 0.0);
        assert!((r.update(1.5, 0.1) - 5.0).abs() < 1e-12);
        assert!((r.update(1.5, 0.0) - 5.0).abs() < 1e-12);
    }
}
