//! Hysteresis compensation of the commanded bending angle, one compensator per axis.
//!
//! The paper's compensator shifts the commanded angle by `+- w/2` in the direction of motion,
//! `w` being the backlash width of the tendon-sheath drive (about 20 degrees). Here the
//! direction is decided by a play operator of width `deadband` on the desired angle, so noise
//! or a stationary command never makes it chatter, and the shift may ramp over `ramp_s`
//! seconds instead of stepping (`ramp_s = 0` is the paper's step).
//!
//! When a calibration measured the backlash, [`CompensatorConfig::Measured`] takes the shifts
//! from it per axis and direction (`+rising` while the desired angle rises, `-falling` while it
//! falls) instead of the constant width. [`CompensatorConfig::Fitted`] commands the exact
//! inverse of the calibration's fitted model (its generalized play
//! ([`crate::generalized_play`]) or envelope play ([`crate::hysteresis`]) where calibration
//! selected one, else its Prandtl-Ishlinskii model), so the model maps the commanded angle back
//! onto the desired one.
//!
//! Every compensator implements [`Compensator`].

use crate::generalized_play::{GeneralizedPlay, GeneralizedState};
use crate::hysteresis::{
    AxisHysteresis, EnvelopePlay, EnvelopeState, PiModel, PlaySum, RateEstimate,
};

/// A per-axis map from the desired bending angle to the commanded one.
pub trait Compensator {
    /// The angle to command (rad) for the desired angle `desired` (rad), `dt` seconds after
    /// the previous call. Inputs are finite (the control step checks them).
    fn compensate(&mut self, desired: f64, dt: f64) -> f64;
    /// Forgets the history (direction of motion), as at power-up.
    fn reset(&mut self);
    /// The other axis's desired bend (rad) for the next calls, for a model whose loop depends
    /// on it ([`SinglePlay::in_other_bend`]); the others ignore it.
    fn set_other_bend(&mut self, _other: f64) {}
}

/// How to compensate, as configured from the host or a file.
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, postcard_schema::Schema,
)]
pub enum CompensatorConfig {
    /// Command the desired angle unchanged.
    None,
    /// The paper's directional shift.
    Directional {
        /// Backlash width `w` (rad); the shift is `+- w/2`. Paper: 20 degrees.
        width: f64,
        /// Reversal of the desired angle (rad) needed to flip the direction of motion.
        deadband: f64,
        /// Time (s) for the shift to swing from `-w/2` to `+w/2`; 0 steps at once.
        ramp_s: f64,
    },
    /// The inverse of the calibration's fitted model, per axis (module docs).
    Fitted,
    /// The directional shift with the calibration's measured backlash, per axis and direction.
    Measured {
        /// Reversal of the desired angle (rad) needed to flip the direction of motion.
        deadband: f64,
        /// Time (s) for the shift to swing from one side to the other; 0 steps at once.
        ramp_s: f64,
    },
}

impl CompensatorConfig {
    /// The paper's `+- 10` degree step, decided with a 0.5 degree deadband.
    pub fn paper() -> Self {
        Self::Directional {
            width: 20.0_f64.to_radians(),
            deadband: 0.5_f64.to_radians(),
            ramp_s: 0.0,
        }
    }

    /// Checks the values: finite and non-negative.
    pub fn validate(&self) -> Result<(), CompensatorError> {
        match *self {
            Self::None | Self::Fitted => Ok(()),
            Self::Measured { deadband, ramp_s } => {
                for (name, v) in [("deadband", deadband), ("ramp_s", ramp_s)] {
                    if !(v.is_finite() && v >= 0.0) {
                        return Err(CompensatorError(name));
                    }
                }
                Ok(())
            }
            Self::Directional {
                width,
                deadband,
                ramp_s,
            } => {
                for (name, v) in [("width", width), ("deadband", deadband), ("ramp_s", ramp_s)] {
                    if !(v.is_finite() && v >= 0.0) {
                        return Err(CompensatorError(name));
                    }
                }
                Ok(())
            }
        }
    }
}

/// A compensator setting that is NaN, infinite or negative, or (`backlash`, `model`) a
/// calibrated compensator whose calibration lacks what it needs; names the field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CompensatorError(pub &'static str);

impl core::fmt::Display for CompensatorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.0 {
            "backlash" | "model" => write!(
                f,
                "compensator: the calibration holds no valid hysteresis `{}` (calibrate first)",
                self.0
            ),
            name => write!(f, "compensator `{name}` must be finite and >= 0"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for CompensatorError {}

/// Passes the desired angle through.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NoCompensation;

impl Compensator for NoCompensation {
    fn compensate(&mut self, desired: f64, _dt: f64) -> f64 {
        desired
    }
    fn reset(&mut self) {}
}

/// The paper's compensator: `commanded = desired + s`, where `s` tends to `+w/2` while the
/// desired angle rises and to `-w/2` while it falls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionalShift {
    /// Shift while rising (rad, >= 0).
    up: f64,
    /// Shift while falling (rad, >= 0): the command is `desired - down`.
    down: f64,
    deadband: f64,
    /// Shift change per second; infinite for a step.
    rate: f64,
    /// +1 rising, -1 falling, 0 not yet known.
    direction: f64,
    /// Extreme of the desired angle since the last reversal.
    extreme: f64,
    shift: f64,
    started: bool,
}

impl DirectionalShift {
    /// A compensator of backlash width `width` (rad), `deadband` (rad) and `ramp_s` (s).
    pub fn new(width: f64, deadband: f64, ramp_s: f64) -> Result<Self, CompensatorError> {
        CompensatorConfig::Directional {
            width,
            deadband,
            ramp_s,
        }
        .validate()?;
        Ok(Self::shifts(0.5 * width, 0.5 * width, deadband, ramp_s))
    }

    /// A compensator shifting by `+up` (rad) while the desired angle rises and by `-down`
    /// while it falls (a measured, possibly asymmetric backlash).
    pub fn asymmetric(
        up: f64,
        down: f64,
        deadband: f64,
        ramp_s: f64,
    ) -> Result<Self, CompensatorError> {
        for (name, v) in [("backlash", up), ("backlash", down)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CompensatorError(name));
            }
        }
        CompensatorConfig::Measured { deadband, ramp_s }.validate()?;
        Ok(Self::shifts(up, down, deadband, ramp_s))
    }

    fn shifts(up: f64, down: f64, deadband: f64, ramp_s: f64) -> Self {
        let width = up + down;
        Self {
            up,
            down,
            deadband,
            rate: if ramp_s > 0.0 {
                width / ramp_s
            } else {
                f64::INFINITY
            },
            direction: 0.0,
            extreme: 0.0,
            shift: 0.0,
            started: false,
        }
    }

    /// Current direction of motion: +1 rising, -1 falling, 0 unknown.
    pub fn direction(&self) -> f64 {
        self.direction
    }
}

impl Compensator for DirectionalShift {
    fn compensate(&mut self, desired: f64, dt: f64) -> f64 {
        if !self.started {
            self.started = true;
            self.extreme = desired;
        }
        // Play operator: the direction flips only once the desired angle has come back from
        // its extreme since the last flip by more than the deadband.
        let rising = desired - self.extreme > self.deadband;
        let falling = self.extreme - desired > self.deadband;
        if self.direction > 0.0 && desired > self.extreme
            || self.direction < 0.0 && desired < self.extreme
        {
            self.extreme = desired;
        } else if self.direction <= 0.0 && rising {
            self.direction = 1.0;
            self.extreme = desired;
        } else if self.direction >= 0.0 && falling {
            self.direction = -1.0;
            self.extreme = desired;
        }
        let target = if self.direction > 0.0 {
            self.up
        } else if self.direction < 0.0 {
            -self.down
        } else {
            0.0
        };
        let step = self.rate * dt.max(0.0);
        self.shift = if step.is_finite() {
            self.shift + (target - self.shift).clamp(-step, step)
        } else {
            target
        };
        desired + self.shift
    }

    fn reset(&mut self) {
        self.direction = 0.0;
        self.shift = 0.0;
        self.started = false;
    }
}

/// The exact inverse of a Prandtl-Ishlinskii model (see [`crate::hysteresis`]):
/// `commanded = PI^-1[desired - y0 + c v]`, `v` the desired angle's rate (rad/s).
/// `MAX_PLAYS` play updates per call, no allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PiInverse {
    model: PiModel,
    inverse: PlaySum,
    rate: RateEstimate,
}

impl PiInverse {
    /// The inverse of `model`, at rest; refused (`model`) when the model is invalid.
    pub fn new(model: &PiModel) -> Result<Self, CompensatorError> {
        let inverse = model.inverse().map_err(|_| CompensatorError("model"))?;
        Ok(Self {
            model: *model,
            inverse,
            rate: RateEstimate::default(),
        })
    }

    /// The model it inverts.
    pub fn model(&self) -> &PiModel {
        &self.model
    }
}

impl Compensator for PiInverse {
    fn compensate(&mut self, desired: f64, dt: f64) -> f64 {
        let rate = self.rate.update(desired, dt);
        self.model.invert(&mut self.inverse, desired, rate)
    }

    fn reset(&mut self) {
        self.inverse.reset();
        self.rate.reset();
    }
}

/// A model of one play whose exact inverse starts from the state nearest the desired angle:
/// the envelope play ([`crate::hysteresis`]) and the generalized play
/// ([`crate::generalized_play`]).
pub trait SinglePlay: Copy {
    /// The play's state.
    type State: Copy + Default + PartialEq + core::fmt::Debug;
    /// Whether the model meets its constraints.
    fn is_valid(&self) -> bool;
    /// The state nearest to output `y` (rad, at reference rate `rate`) that command `x` (rad)
    /// can hold.
    fn holding(&self, x: f64, y: f64, rate: f64) -> Self::State;
    /// The command (rad) whose output is `y` (rad) at reference rate `rate` (rad/s),
    /// advancing `state`.
    fn invert(&self, state: &mut Self::State, y: f64, rate: f64) -> f64;
    /// The play's output that `invert` moves to for `y` at `rate` (rad, the play's own
    /// units: before the envelope play's offset and gain).
    fn target(&self, y: f64, rate: f64) -> f64;
    /// The command (rad) that moves the play's output to `u` (its own units), advancing
    /// `state`.
    fn invert_target(&self, state: &mut Self::State, u: f64) -> f64;
    /// The play's output (rad, its own units) and command (rad) in `state`.
    fn held(state: &Self::State) -> (f64, f64);
    /// The model with the other axis bent by `other` (rad), where that changes it: the
    /// generalized play's band narrows ([`GeneralizedPlay::in_other_bend`]); the envelope
    /// play does not model it.
    fn in_other_bend(&self, other: f64) -> Option<Self>;
}

impl SinglePlay for EnvelopePlay {
    type State = EnvelopeState;
    fn is_valid(&self) -> bool {
        self.validate().is_ok()
    }
    fn holding(&self, x: f64, y: f64, rate: f64) -> EnvelopeState {
        EnvelopePlay::holding(self, x, y, rate)
    }
    fn invert(&self, state: &mut EnvelopeState, y: f64, rate: f64) -> f64 {
        EnvelopePlay::invert(self, state, y, rate)
    }
    fn target(&self, y: f64, rate: f64) -> f64 {
        EnvelopePlay::target(self, y, rate)
    }
    fn invert_target(&self, state: &mut EnvelopeState, u: f64) -> f64 {
        EnvelopePlay::invert_target(self, state, u)
    }
    fn held(state: &EnvelopeState) -> (f64, f64) {
        (state.output(), state.command())
    }
    fn in_other_bend(&self, _other: f64) -> Option<Self> {
        None
    }
}

impl SinglePlay for GeneralizedPlay {
    type State = GeneralizedState;
    fn is_valid(&self) -> bool {
        self.validate().is_ok()
    }
    fn holding(&self, x: f64, y: f64, rate: f64) -> GeneralizedState {
        GeneralizedPlay::holding(self, x, y, rate)
    }
    fn invert(&self, state: &mut GeneralizedState, y: f64, rate: f64) -> f64 {
        GeneralizedPlay::invert(self, state, y, rate)
    }
    fn target(&self, y: f64, rate: f64) -> f64 {
        GeneralizedPlay::target(self, y, rate)
    }
    fn invert_target(&self, state: &mut GeneralizedState, u: f64) -> f64 {
        GeneralizedPlay::invert_target(self, state, u)
    }
    fn held(state: &GeneralizedState) -> (f64, f64) {
        (state.output(), state.command())
    }
    fn in_other_bend(&self, other: f64) -> Option<Self> {
        (self.band_scale(other) < 1.0).then(|| GeneralizedPlay::in_other_bend(self, other))
    }
}

/// The smallest reversal (rad, of the play's output) on which a play's inverse steps to the
/// other edge ([`PlayInverse`]).
///
/// A hundredth of a degree: far above the rounding of a streamed trajectory (single
/// precision: 4e-6 degrees at 60), and below the small reversals the compensation acts on:
/// the droop correction's own turns are a few hundredths to a tenth of a degree, and with a
/// tenth as the threshold the 30 degree rows of the out-of-sample table lost 0.08-0.13 deg
/// (a hundredth: 0.00-0.03). Jitter larger than this is motion to the inverse, which follows
/// it as the plant's model asks; a noisy source is to be filtered before it is streamed.
pub const MIN_REVERSAL_RAD: f64 = 0.01 * core::f64::consts::PI / 180.0;

/// The exact inverse of a [`SinglePlay`], `v` the desired angle's rate (rad/s). Bounded time
/// (constant for the envelope play, at most [`crate::generalized_play::MAX_KNOTS`] segments
/// for the generalized one), no allocation.
///
/// The plant's play state when the compensator starts is unknown: anywhere in the band that
/// the command it was last sent (0 at rest, else [`Self::start_at`]) can hold. The first call
/// takes the state of that band nearest the desired angle ([`SinglePlay::holding`]), so a
/// desired angle the plant may already be at commands no motion: an idle axis is not driven
/// across its play to correct a zero offset the play may have absorbed. (Starting instead
/// from the model run forward on the commands sent before does drive it across, whenever
/// the estimate is off by more than nothing; on a plant without gravity that took the idle
/// axis's error from 0.5 to 3.7 deg.)
///
/// The exact inverse steps across the whole band for any reversal of the desired angle,
/// however small. Fed an idle axis's desired angle of 0 with 1e-4 degrees of jitter, it
/// stepped the command between -7 and +7 degrees, and the plant's tip (whose loop is not
/// exactly the model's) wandered further (its spread 0.27 -> 0.33 degrees). So a reversal, or the first move after the
/// start, moves the command only once the desired output is more than [`MIN_REVERSAL_RAD`]
/// from where the play holds it (a play operator of that width on the direction, as the
/// directional shift's deadband). Until then the command holds and the model's output stays
/// within that of the desired.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlayInverse<M: SinglePlay> {
    model: M,
    state: M::State,
    rate: RateEstimate,
    /// The direction the play's output last moved: +1 up, -1 down, 0 not yet.
    direction: i8,
    started: bool,
    /// The command the plant had when the compensator started (rad).
    start_command: f64,
    /// The other axis's bend (rad), in which the model's band is taken
    /// ([`SinglePlay::in_other_bend`]).
    other_bend: f64,
}

/// The inverse of an [`EnvelopePlay`].
pub type EnvelopeInverse = PlayInverse<EnvelopePlay>;

/// The inverse of a [`GeneralizedPlay`].
pub type GeneralizedInverse = PlayInverse<GeneralizedPlay>;

impl<M: SinglePlay> PlayInverse<M> {
    /// The inverse of `model`, at rest; refused (`model`) when the model is invalid.
    pub fn new(model: &M) -> Result<Self, CompensatorError> {
        if !model.is_valid() {
            return Err(CompensatorError("model"));
        }
        Ok(Self {
            model: *model,
            state: M::State::default(),
            rate: RateEstimate::default(),
            direction: 0,
            started: false,
            start_command: 0.0,
            other_bend: 0.0,
        })
    }

    /// Starts (or starts again) with the plant under the command `command` (rad): the last
    /// one another compensator sent. A non-finite command counts as 0.
    pub fn start_at(&mut self, command: f64) {
        self.reset();
        self.start_command = if command.is_finite() { command } else { 0.0 };
    }
}

impl<M: SinglePlay> Compensator for PlayInverse<M> {
    fn compensate(&mut self, desired: f64, dt: f64) -> f64 {
        let rate = self.rate.update(desired, dt);
        let scaled = self.model.in_other_bend(self.other_bend);
        let model = scaled.as_ref().unwrap_or(&self.model);
        if !self.started {
            self.state = model.holding(self.start_command, desired, rate);
            self.started = true;
        }
        let (z, x) = M::held(&self.state);
        let u = model.target(desired, rate);
        let d = u - z;
        if d * f64::from(self.direction) <= 0.0 && d.abs() <= MIN_REVERSAL_RAD {
            return x;
        }
        if d > 0.0 {
            self.direction = 1;
        } else if d < 0.0 {
            self.direction = -1;
        }
        model.invert_target(&mut self.state, u)
    }

    fn reset(&mut self) {
        self.state = M::State::default();
        self.rate.reset();
        self.direction = 0;
        self.started = false;
        self.start_command = 0.0;
        self.other_bend = 0.0;
    }

    fn set_other_bend(&mut self, other: f64) {
        self.other_bend = other;
    }
}

/// The compensators the configuration can name, as one type for the control step. The fitted
/// one is the largest; it stays inline (no heap on the board).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnyCompensator {
    /// See [`NoCompensation`].
    None(NoCompensation),
    /// See [`DirectionalShift`].
    Directional(DirectionalShift),
    /// See [`PiInverse`].
    Fitted(PiInverse),
    /// See [`EnvelopeInverse`].
    Envelope(EnvelopeInverse),
    /// See [`GeneralizedInverse`].
    Generalized(GeneralizedInverse),
}

impl AnyCompensator {
    /// The compensator `config` describes, for an axis without calibrated hysteresis (the
    /// calibrated compensators are refused: see [`Self::for_axis`]).
    pub fn from_config(config: &CompensatorConfig) -> Result<Self, CompensatorError> {
        Self::for_axis(config, &AxisHysteresis::default())
    }

    /// The compensator `config` describes for an axis whose calibration measured `hysteresis`.
    pub fn for_axis(
        config: &CompensatorConfig,
        hysteresis: &AxisHysteresis,
    ) -> Result<Self, CompensatorError> {
        match *config {
            CompensatorConfig::None => Ok(Self::None(NoCompensation)),
            CompensatorConfig::Directional {
                width,
                deadband,
                ramp_s,
            } => Ok(Self::Directional(DirectionalShift::new(
                width, deadband, ramp_s,
            )?)),
            CompensatorConfig::Measured { deadband, ramp_s } => {
                let b = hysteresis.backlash.ok_or(CompensatorError("backlash"))?;
                Ok(Self::Directional(DirectionalShift::asymmetric(
                    f64::from(b.rising_rad),
                    f64::from(b.falling_rad),
                    deadband,
                    ramp_s,
                )?))
            }
            CompensatorConfig::Fitted => {
                match (
                    hysteresis.generalized,
                    hysteresis.envelope,
                    hysteresis.model,
                ) {
                    (Some(g), _, _) => Ok(Self::Generalized(GeneralizedInverse::new(&g)?)),
                    (None, Some(e), _) => Ok(Self::Envelope(EnvelopeInverse::new(&e)?)),
                    (None, None, Some(m)) => Ok(Self::Fitted(PiInverse::new(&m)?)),
                    (None, None, None) => Err(CompensatorError("model")),
                }
            }
        }
    }
}

impl AnyCompensator {
    /// Starts with the plant under the command `command` (rad), the last one sent: the
    /// envelope and generalized inverses start from the state of their band nearest the
    /// desired angle ([`EnvelopeInverse::start_at`]); the others do not depend on it.
    pub fn start_at(&mut self, command: f64) {
        match self {
            Self::Envelope(c) => c.start_at(command),
            Self::Generalized(c) => c.start_at(command),
            _ => {}
        }
    }
}

impl Compensator for AnyCompensator {
    fn compensate(&mut self, desired: f64, dt: f64) -> f64 {
        match self {
            Self::None(c) => c.compensate(desired, dt),
            Self::Directional(c) => c.compensate(desired, dt),
            Self::Fitted(c) => c.compensate(desired, dt),
            Self::Envelope(c) => c.compensate(desired, dt),
            Self::Generalized(c) => c.compensate(desired, dt),
        }
    }
    fn reset(&mut self) {
        match self {
            Self::None(c) => c.reset(),
            Self::Directional(c) => c.reset(),
            Self::Fitted(c) => c.reset(),
            Self::Envelope(c) => c.reset(),
            Self::Generalized(c) => c.reset(),
        }
    }
    fn set_other_bend(&mut self, other: f64) {
        match self {
            Self::Envelope(c) => c.set_other_bend(other),
            Self::Generalized(c) => c.set_other_bend(other),
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEG: f64 = core::f64::consts::PI / 180.0;

    #[test]
    fn shifts_by_half_width_in_the_direction_of_motion() {
        let mut c = DirectionalShift::new(20.0 * DEG, 0.5 * DEG, 0.0).unwrap();
        assert_eq!(c.compensate(0.0, 1e-3), 0.0);
        let mut out = 0.0;
        for i in 1..=100 {
            out = c.compensate(i as f64 * 0.1 * DEG, 1e-3);
        }
        assert!(
            (out - 20.0 * DEG).abs() < 1e-12,
            "rising: +10 deg on 10 deg"
        );
        for i in (0..100).rev() {
            out = c.compensate(i as f64 * 0.1 * DEG, 1e-3);
        }
        assert!(
            (out - -10.0 * DEG).abs() < 1e-12,
            "falling: -10 deg on 0 deg"
        );
    }

    #[test]
    fn does_not_chatter_on_noise() {
        let mut c = DirectionalShift::new(20.0 * DEG, 0.5 * DEG, 0.0).unwrap();
        for i in 0..=50 {
            c.compensate(i as f64 * 0.2 * DEG, 1e-3);
        }
        assert_eq!(c.direction(), 1.0);
        // +-0.2 degree noise around a held command never flips the direction.
        for i in 0..1000 {
            let noise = if i % 2 == 0 { 0.2 } else { -0.2 } * DEG;
            c.compensate(10.0 * DEG + noise, 1e-3);
            assert_eq!(c.direction(), 1.0);
        }
        // A real reversal does.
        c.compensate(9.0 * DEG, 1e-3);
        assert_eq!(c.direction(), -1.0);
    }

    #[test]
    fn ramp_limits_the_rate_of_the_shift() {
        let mut c = DirectionalShift::new(20.0 * DEG, 0.0, 0.1).unwrap();
        c.compensate(0.0, 1e-3);
        let out = c.compensate(1e-3, 1e-3);
        // 20 degrees over 0.1 s is 0.2 degrees per millisecond.
        assert!((out - 1e-3 - 0.2 * DEG).abs() < 1e-12);
    }

    #[test]
    fn measured_backlash_shifts_each_direction_by_its_own_amount() {
        let mut c = DirectionalShift::asymmetric(6.0 * DEG, 2.0 * DEG, 0.5 * DEG, 0.0).unwrap();
        let mut out = 0.0;
        for i in 0..=100 {
            out = c.compensate(i as f64 * 0.1 * DEG, 1e-3);
        }
        assert!((out - 16.0 * DEG).abs() < 1e-12);
        for i in (0..100).rev() {
            out = c.compensate(i as f64 * 0.1 * DEG, 1e-3);
        }
        assert!((out + 2.0 * DEG).abs() < 1e-12);
        let none = AxisHysteresis::default();
        let measured = CompensatorConfig::Measured {
            deadband: 0.0,
            ramp_s: 0.0,
        };
        assert_eq!(
            AnyCompensator::for_axis(&measured, &none),
            Err(CompensatorError("backlash"))
        );
        assert_eq!(
            AnyCompensator::from_config(&CompensatorConfig::Fitted),
            Err(CompensatorError("model"))
        );
    }

    /// From reset, a desired angle inside the band the rest command holds commands no
    /// motion; past it the command is the exact inverse from that state.
    #[test]
    fn the_envelope_inverse_starts_where_the_play_can_hold() {
        let m = EnvelopePlay {
            offset_rad: 1.5 * DEG,
            gain: 1.0,
            half_width_rad: 5.0 * DEG,
            width_per_rad: 0.15,
            rate_lag_s: 0.0,
        };
        let mut c = EnvelopeInverse::new(&m).unwrap();
        for _ in 0..100 {
            assert_eq!(c.compensate(0.0, 1e-3), 0.0);
        }
        // The forward model from the state the inverse assumed reproduces the desired angle,
        // once the desired angle has left the held output by more than the smallest reversal.
        let mut fwd = m.holding(0.0, 0.0, 0.0);
        for i in 1..=400 {
            let y = i as f64 * 0.1 * DEG;
            let x = c.compensate(y, 1e-3);
            let e = (m.output(&mut fwd, x, 0.0) - y).abs();
            let bound = if y > MIN_REVERSAL_RAD * 1.0001 {
                1e-12
            } else {
                MIN_REVERSAL_RAD
            };
            assert!(e <= bound, "{i}: {e}");
        }
        // Desired beyond the band: the command moves at once.
        c.reset();
        assert!(c.compensate(-10.0 * DEG, 1e-3) < -10.0 * DEG);
    }

    /// A desired angle that jitters by less than the smallest reversal (peak to peak) about a
    /// constant
    /// commands no motion, from rest or from an edge; a larger reversal steps to the other edge
    /// at once, and the model's output never leaves the desired angle by more than it. (The
    /// rate lag, when fitted, turns a jitter's rate into a shift of its own: `c` times the
    /// rate.)
    #[test]
    fn the_play_inverses_hold_still_under_jitter_and_follow_real_reversals() {
        let mut g = GeneralizedPlay {
            first_knot_rad: -1.0,
            knot_step_rad: 1.0,
            count: 3,
            rising_rad: [0.0; crate::generalized_play::MAX_KNOTS],
            falling_rad: [0.0; crate::generalized_play::MAX_KNOTS],
            rate_lag_s: 0.0,
            narrowing_per_rad2: 0.0,
        };
        g.rising_rad[..3].copy_from_slice(&[-1.5, -0.1, 0.7]);
        g.falling_rad[..3].copy_from_slice(&[-0.7, 0.1, 1.5]);
        let mut c = GeneralizedInverse::new(&g).unwrap();
        let jitter =
            |i: u32| 0.45 * MIN_REVERSAL_RAD * if i.is_multiple_of(3) { 1.0 } else { -1.0 };
        for i in 0..1000 {
            assert_eq!(c.compensate(jitter(i), 1e-3), 0.0, "{i}");
        }
        // Up onto the rising edge, then jitter there: the command stays on the edge.
        let mut x = 0.0;
        for i in 0..=300 {
            x = c.compensate(f64::from(i) * 1e-3, 1e-3);
        }
        assert!(x > 0.0);
        let top = 0.3;
        // The jitter's first step goes on up the edge (a rise is followed at once); after it
        // the command holds.
        let x1 = c.compensate(top + jitter(0), 1e-3);
        assert!(x1 > x && x1 - x < 2.0 * MIN_REVERSAL_RAD, "{x} {x1}");
        let x = x1;
        for i in 1..1000 {
            assert_eq!(c.compensate(top + jitter(i), 1e-3), x, "{i}");
        }
        // A reversal past the smallest one reaches the falling edge at once.
        let down = c.compensate(top - 2.0 * MIN_REVERSAL_RAD, 1e-3);
        assert!(down < x - 0.1, "{down} {x}");
        // Along a wavering path the model's output from the inverse's start stays within the
        // smallest reversal of the desired angle.
        let mut c = GeneralizedInverse::new(&g).unwrap();
        let mut fwd = g.holding(0.0, 0.0, 0.0);
        for i in 0..5000 {
            let t = f64::from(i) * 1e-3;
            let y = 0.5 * (1.7 * t).sin() + 0.002 * (97.0 * t).sin();
            let x = c.compensate(y, 1e-3);
            let out = g.output(&mut fwd, x, 0.0);
            assert!(
                (out - y).abs() <= MIN_REVERSAL_RAD + 1e-12,
                "{i}: {out} {y}"
            );
        }
    }

    #[test]
    fn bad_settings_are_named() {
        assert_eq!(
            DirectionalShift::new(f64::NAN, 0.0, 0.0),
            Err(CompensatorError("width"))
        );
        assert_eq!(
            DirectionalShift::new(1.0, -1.0, 0.0),
            Err(CompensatorError("deadband"))
        );
    }
}
