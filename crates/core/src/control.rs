//! The control step: one target in, motor setpoints out. The firmware calls it every tick and
//! the host calls the very same function to predict, plan and analyse.
//!
//! ```text
//! desired [ap, rl] (rad) -> u = R(-phi) [ap, rl], the layout's frame
//!   -> minus the droop (fitted only) -> compensate (per axis of the frame) -> R(phi) u
//!   -> q = angles / l0 (1/m)
//!   -> tau = argmin 0.5 tau^T W tau, D tau = K q, tmin <= tau <= tmax (N)
//!   -> y = G tau (m, eq 2) -> motor = spool_ratio * y (m)
//! ```
//!
//! `phi` is the layout's rotation ([`CatheterParams::layout_rotation`], see
//! [`compensation_frame`]): the hysteresis lives in the tendons and their sheaths, so each
//! compensator acts along the axis one tendon pair bends. On a layout rotated against AP and
//! RL, a bend along AP moves the other pair too; compensated per AP and RL axis instead,
//! that pair's share would stay inside its play. On a symmetric layout the frame is AP and RL.
//!
//! Motor positions are relative to each motor's position where its tendon is just taut at zero
//! tension; the firmware adds that offset, found while pretensioning.

use crate::alloc::{AllocError, Allocator, Bound};
use crate::compensate::{AnyCompensator, Compensator, CompensatorConfig, CompensatorError};
use crate::droop::Droop;
use crate::geometry::{Axis, BendFrame};
use crate::model::Model;
use crate::num::all_finite;
use crate::params::{CatheterParams, ParamError};

/// The smallest layout rotation (rad) the compensators turn with: 1 degree.
///
/// Below it the layout counts as aligned with AP and RL. The other pair's share of a bend is
/// then under 1.7 %, about 1 degree at the paper's 60, while the plays' inverses step across
/// their whole band (about 11 degrees wide at zero on the default plant) for any reversal of
/// their input past [`crate::compensate::MIN_REVERSAL_RAD`], and the idle pair's loop while
/// the other pair bends is not the one calibration measured, so the plant does not follow
/// those steps as the model says. On
/// the default plant (layout turned 0.3 degrees) the fitted row's angle MAE was 1.71 deg with
/// the compensators in the identified frame (-0.19 degrees) and 1.23 in AP and RL; on the
/// same plant turned by 3, 6 and 10 degrees the frame gave 1.28, 1.92 and 2.12 deg against
/// 1.96, 3.03 and 4.16.
pub const MIN_FRAME_ROTATION_RAD: f64 = core::f64::consts::PI / 180.0;

/// The frame the droop and the compensators of `params` act in: its layout's rotation
/// ([`CatheterParams::layout_rotation`]) where that reaches [`MIN_FRAME_ROTATION_RAD`], AP
/// and RL otherwise.
pub fn compensation_frame<const N: usize>(params: &CatheterParams<N>) -> BendFrame {
    let phi = params.layout_rotation();
    if phi.abs() >= MIN_FRAME_ROTATION_RAD {
        BendFrame::new(phi)
    } else {
        BendFrame::IDENTITY
    }
}

/// Everything one control step computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint<const N: usize> {
    /// Desired bending angles `[ap, rl]` (rad).
    pub desired: [f64; 2],
    /// Commanded angles after hysteresis compensation (rad).
    pub commanded: [f64; 2],
    /// Commanded curvature `q` (1/m).
    pub curvature: [f64; 2],
    /// Allocated tensions (N).
    pub tension: [f64; N],
    /// Which tension bound is active per tendon.
    pub active: [Bound; N],
    /// Tendon displacements `y = G tau` (m).
    pub tendon: [f64; N],
    /// Motor positions (m) relative to the zero-tension contact.
    pub motor: [f64; N],
}

/// Why a control step produced no setpoint. The step's state is then left as it was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepError {
    /// A target or the time step is NaN or infinite, or the time step is negative.
    NonFinite,
    /// The target bends past the envelope (`max_bending_angle`) on the named axis: 0 = AP,
    /// 1 = RL, 2 = the combined bend.
    OutOfEnvelope(u8),
    /// The commanded bend needs tensions outside `[tmin, tmax]`.
    Infeasible,
    /// A motor would leave its stroke (index of the first such motor).
    Stroke(u8),
}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite => write!(f, "target or time step is not finite"),
            Self::OutOfEnvelope(0) => write!(f, "AP target is past the bending envelope"),
            Self::OutOfEnvelope(1) => write!(f, "RL target is past the bending envelope"),
            Self::OutOfEnvelope(_) => write!(f, "combined bend is past the bending envelope"),
            Self::Infeasible => write!(f, "target needs tensions outside [tmin, tmax]"),
            Self::Stroke(i) => write!(f, "motor {i} would leave its stroke"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for StepError {}

impl From<AllocError> for StepError {
    fn from(e: AllocError) -> Self {
        match e {
            AllocError::NonFinite => Self::NonFinite,
            AllocError::Infeasible => Self::Infeasible,
        }
    }
}

/// Why a control step could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConfigError {
    /// The catheter parameters are invalid.
    Params(ParamError),
    /// The compensator settings are invalid.
    Compensator(CompensatorError),
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Params(e) => write!(f, "catheter parameters: {e}"),
            Self::Compensator(e) => write!(f, "{e}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ConfigError {}

impl From<ParamError> for ConfigError {
    fn from(e: ParamError) -> Self {
        Self::Params(e)
    }
}

impl From<CompensatorError> for ConfigError {
    fn from(e: CompensatorError) -> Self {
        Self::Compensator(e)
    }
}

/// The controller of one catheter: model, allocator and one compensator per axis.
#[derive(Debug, Clone)]
pub struct ControlStep<const N: usize, C: Compensator + Clone = AnyCompensator> {
    model: Model<N>,
    allocator: Allocator<N>,
    compensators: [C; 2],
    /// The droop removed from the desired angles before compensation, `[ap, rl]`: the
    /// calibrated one with the fitted compensator, none otherwise.
    droop: [Droop; 2],
    /// Where the droop and the compensators act ([`compensation_frame`]).
    frame: BendFrame,
    /// The angles last commanded (rad), in `frame`: where a fresh compensator finds the plant.
    commanded: [f64; 2],
    last_active: [Bound; N],
}

impl<const N: usize> ControlStep<N, AnyCompensator> {
    /// A control step for `params` with the compensator `config` describes on both axes
    /// (the calibrated ones from each axis's `params.hysteresis`).
    pub fn new(params: CatheterParams<N>, config: &CompensatorConfig) -> Result<Self, ConfigError> {
        let c = Self::compensators(&params, config)?;
        let mut step = Self::with_compensators(params, c)?;
        step.droop = Self::droop(&params, config);
        Ok(step)
    }

    /// [`Self::new`] from a model and an allocator already built, each for the model's
    /// parameters (`Allocator::new(model.params())`): a board builds them in separate ticks.
    pub fn from_parts(
        model: Model<N>,
        allocator: Allocator<N>,
        config: &CompensatorConfig,
    ) -> Result<Self, CompensatorError> {
        let compensators = Self::compensators(model.params(), config)?;
        let droop = Self::droop(model.params(), config);
        let frame = compensation_frame(model.params());
        Ok(Self {
            model,
            allocator,
            compensators,
            droop,
            frame,
            commanded: [0.0; 2],
            last_active: [Bound::Lower; N],
        })
    }

    /// Replaces both axes' compensators with fresh ones `config` describes, starting where
    /// the last commands left the plant ([`AnyCompensator::start_at`]), and forgets the
    /// allocation's history, without rebuilding the model and the allocator. A refused
    /// `config` changes nothing.
    pub fn reconfigure(&mut self, config: &CompensatorConfig) -> Result<(), CompensatorError> {
        let mut compensators = Self::compensators(self.model.params(), config)?;
        for (c, x) in compensators.iter_mut().zip(self.commanded) {
            c.start_at(x);
        }
        self.compensators = compensators;
        self.droop = Self::droop(self.model.params(), config);
        self.last_active = [Bound::Lower; N];
        Ok(())
    }

    /// The droop `config` removes: each axis's calibrated droop with the fitted compensator,
    /// none otherwise (the droop belongs to the fitted model).
    fn droop(params: &CatheterParams<N>, config: &CompensatorConfig) -> [Droop; 2] {
        match config {
            CompensatorConfig::Fitted => params.hysteresis.map(|h| h.droop.unwrap_or(Droop::NONE)),
            _ => [Droop::NONE; 2],
        }
    }

    /// The compensators `config` describes for `params`' hysteresis, `[ap, rl]`.
    fn compensators(
        params: &CatheterParams<N>,
        config: &CompensatorConfig,
    ) -> Result<[AnyCompensator; 2], CompensatorError> {
        let [h_ap, h_rl] = &params.hysteresis;
        Ok([
            AnyCompensator::for_axis(config, h_ap)?,
            AnyCompensator::for_axis(config, h_rl)?,
        ])
    }
}

impl<const N: usize, C: Compensator + Clone> ControlStep<N, C> {
    /// A control step with the given per-axis compensators `[ap, rl]`.
    pub fn with_compensators(
        params: CatheterParams<N>,
        compensators: [C; 2],
    ) -> Result<Self, ParamError> {
        let model = Model::new(params)?;
        let allocator = Allocator::new(&params)?;
        Ok(Self {
            model,
            allocator,
            compensators,
            droop: [Droop::NONE; 2],
            frame: compensation_frame(&params),
            commanded: [0.0; 2],
            last_active: [Bound::Lower; N],
        })
    }

    /// The model the step uses.
    pub fn model(&self) -> &Model<N> {
        &self.model
    }

    /// The allocator the step uses.
    pub fn allocator(&self) -> &Allocator<N> {
        &self.allocator
    }

    /// Forgets the compensators' history and the last command (the plant at rest, straight:
    /// just engaged or pretensioned).
    pub fn reset(&mut self) {
        for c in self.compensators.iter_mut() {
            c.reset();
        }
        self.commanded = [0.0; 2];
        self.last_active = [Bound::Lower; N];
    }

    /// Checks a desired bend `[ap, rl]` (rad) against the envelope without changing anything.
    pub fn check_target(&self, desired: [f64; 2]) -> Result<(), StepError> {
        if !all_finite(&desired) {
            return Err(StepError::NonFinite);
        }
        let limit = self.model.params().max_bending_angle;
        if desired[0].abs() > limit {
            return Err(StepError::OutOfEnvelope(0));
        }
        if desired[1].abs() > limit {
            return Err(StepError::OutOfEnvelope(1));
        }
        // Squares, not libm's hypot: both angles are within the limit here, so nothing can
        // overflow, and hypot's scaling made it the dearest part of a check that runs for
        // every queued point and every tick.
        if desired[0] * desired[0] + desired[1] * desired[1] > limit * limit {
            return Err(StepError::OutOfEnvelope(2));
        }
        Ok(())
    }

    /// One step toward the desired bend `[ap, rl]` (rad), `dt` (s) after the previous one.
    /// On error nothing changes (the compensators keep their history).
    pub fn step(&mut self, desired: [f64; 2], dt: f64) -> Result<Setpoint<N>, StepError> {
        self.check_target(desired)?;
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(StepError::NonFinite);
        }
        let mut comp = self.compensators.clone();
        let [c_ap, c_rl] = &mut comp;
        let [d_u, d_v] = &self.droop;
        let u = self.frame.to_frame(desired);
        c_ap.set_other_bend(u[1]);
        c_rl.set_other_bend(u[0]);
        let in_frame = [
            c_ap.compensate(u[0] - d_u.at(u, Axis::Ap), dt),
            c_rl.compensate(u[1] - d_v.at(u, Axis::Rl), dt),
        ];
        let setpoint = self.plan(desired, self.frame.from_frame(in_frame))?;
        self.compensators = comp;
        self.commanded = in_frame;
        self.last_active = setpoint.active;
        Ok(setpoint)
    }

    /// The setpoint for an already compensated command (rad), without touching any state:
    /// the part of [`Self::step`] after compensation.
    pub fn plan(&self, desired: [f64; 2], commanded: [f64; 2]) -> Result<Setpoint<N>, StepError> {
        if !all_finite(&commanded) {
            return Err(StepError::NonFinite);
        }
        let l0 = self.model.params().l0;
        let curvature = [commanded[0] / l0, commanded[1] / l0];
        let alloc = self.allocator.allocate_from(curvature, &self.last_active)?;
        let tendon = self
            .model
            .tendon_displacement(&alloc.tension)
            .map_err(|_| StepError::NonFinite)?;
        let motor = self.model.motor_from_tendon(&tendon);
        let stroke = self.model.params().stroke;
        // A NaN position is refused too.
        if let Some(i) = motor.iter().position(|m| m.is_nan() || m.abs() > stroke) {
            return Err(StepError::Stroke(i as u8));
        }
        Ok(Setpoint {
            desired,
            commanded,
            curvature,
            tension: alloc.tension,
            active: alloc.active,
            tendon,
            motor,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step() -> ControlStep<4> {
        ControlStep::new(CatheterParams::default(), &CompensatorConfig::None).unwrap()
    }

    /// An envelope play of unit gain, half-width 0.09 rad at rest growing by 0.15 per rad.
    fn play_of_0_09_rad() -> crate::hysteresis::EnvelopePlay {
        crate::hysteresis::EnvelopePlay {
            offset_rad: 0.0,
            gain: 1.0,
            half_width_rad: 0.09,
            width_per_rad: 0.15,
            rate_lag_s: 0.0,
        }
    }

    #[test]
    fn forward_of_the_setpoint_is_the_target() {
        let mut s = step();
        for target in [[0.0, 0.0], [0.5, 0.0], [0.0, -1.2], [0.7, 1.1], [-2.5, 0.8]] {
            let sp = s.step(target, 1e-3).unwrap();
            let q = s.model().forward(&sp.tendon).unwrap();
            let l0 = s.model().params().l0;
            for (got, want) in q.iter().zip(target.iter()) {
                assert!(
                    (got * l0 - want).abs() <= 1e-12 * want.abs().max(1e-3),
                    "{target:?}"
                );
            }
            // The motors move three times as far as the tendons.
            assert!((sp.motor[0] - 3.0 * sp.tendon[0]).abs() < 1e-18);
        }
    }

    #[test]
    fn envelope_and_bad_input_change_nothing() {
        let mut s =
            ControlStep::<4>::new(CatheterParams::default(), &CompensatorConfig::paper()).unwrap();
        s.step([0.1, 0.0], 1e-3).unwrap();
        let before = s.compensators;
        assert_eq!(s.step([3.0, 0.0], 1e-3), Err(StepError::OutOfEnvelope(0)));
        assert_eq!(s.step([0.0, f64::NAN], 1e-3), Err(StepError::NonFinite));
        assert_eq!(s.step([2.0, 2.0], 1e-3), Err(StepError::OutOfEnvelope(2)));
        assert_eq!(s.step([0.0, 0.0], f64::INFINITY), Err(StepError::NonFinite));
        assert_eq!(before, s.compensators);
    }

    #[test]
    fn compensation_shifts_the_command() {
        let mut s =
            ControlStep::<4>::new(CatheterParams::default(), &CompensatorConfig::paper()).unwrap();
        let mut sp = s.step([0.0, 0.0], 1e-3).unwrap();
        for i in 1..=100 {
            sp = s.step([i as f64 * 0.002, 0.0], 1e-3).unwrap();
        }
        assert!((sp.commanded[0] - sp.desired[0] - 10f64.to_radians()).abs() < 1e-12);
    }

    /// Steps of `s` along a ramp to 0.2 rad and back (the compensator's branch changes).
    fn ramp_steps(s: &mut ControlStep<4>) -> Vec<Setpoint<4>> {
        (0..200)
            .map(|i| {
                let a = 0.002 * f64::from(if i < 100 { i } else { 200 - i });
                s.step([a, -0.5 * a], 1e-3).unwrap()
            })
            .collect()
    }

    #[test]
    fn built_from_parts_or_reconfigured_it_steps_as_new() {
        let p = CatheterParams::<4>::default();
        let paper = CompensatorConfig::paper();
        let mut whole = ControlStep::<4>::new(p, &paper).unwrap();
        let model = Model::new(p).unwrap();
        let alloc = Allocator::new(&p).unwrap();
        let mut parts = ControlStep::<4>::from_parts(model, alloc, &paper).unwrap();
        assert_eq!(ramp_steps(&mut whole), ramp_steps(&mut parts));
        // Reconfigured after steps under another compensator: its history is forgotten.
        let mut re = ControlStep::<4>::new(p, &CompensatorConfig::None).unwrap();
        ramp_steps(&mut re);
        re.reconfigure(&paper).unwrap();
        let mut fresh = ControlStep::<4>::new(p, &paper).unwrap();
        assert_eq!(ramp_steps(&mut re), ramp_steps(&mut fresh));
        // A refused configuration changes nothing.
        let bad = CompensatorConfig::Directional {
            width: f64::NAN,
            deadband: 0.0,
            ramp_s: 0.0,
        };
        let before = re.clone();
        assert!(re.reconfigure(&bad).is_err());
        assert_eq!(ramp_steps(&mut re), ramp_steps(&mut before.clone()));
    }

    #[test]
    fn a_fitted_inverse_configured_later_starts_where_the_last_command_left_the_plant() {
        use crate::hysteresis::AxisHysteresis;
        let play = AxisHysteresis {
            envelope: Some(play_of_0_09_rad()),
            ..AxisHysteresis::default()
        };
        let p = CatheterParams::<4> {
            hysteresis: [play, play],
            ..CatheterParams::default()
        };
        let mut s = ControlStep::<4>::new(p, &CompensatorConfig::None).unwrap();
        for i in 0..=100 {
            s.step([f64::from(i) * 1e-3, 0.0], 1e-3).unwrap();
        }
        // The plant was last commanded 0.1 rad on AP, 0 on RL; 0.08 and 0.05 rad are outputs
        // the play may hold there, so the fitted inverse moves neither command...
        s.reconfigure(&CompensatorConfig::Fitted).unwrap();
        let sp = s.step([0.08, 0.05], 1e-3).unwrap();
        assert!((sp.commanded[0] - 0.1).abs() < 1e-12, "{:?}", sp.commanded);
        assert!(sp.commanded[1].abs() < 1e-12, "{:?}", sp.commanded);
        // ... while a desired angle beyond the band at 0.1 rad moves AP to its rising edge.
        let sp = s.step([0.3, 0.05], 1e-3).unwrap();
        assert!((sp.commanded[0] - (0.3 + 0.09) / 0.85).abs() < 1e-12);
        // After a reset (engaged again) the plant is taken to rest at 0.
        s.reset();
        s.reconfigure(&CompensatorConfig::Fitted).unwrap();
        let sp = s.step([0.08, 0.0], 1e-3).unwrap();
        assert!(sp.commanded[0].abs() < 1e-12, "{:?}", sp.commanded);
    }

    #[test]
    fn the_fitted_compensator_removes_the_calibrated_droop_and_no_other_does() {
        use crate::hysteresis::{AxisHysteresis, EnvelopePlay};
        // A play-free unit-gain model, so the fitted inverse passes its input through.
        let identity = EnvelopePlay {
            offset_rad: 0.0,
            gain: 1.0,
            half_width_rad: 0.0,
            width_per_rad: 0.0,
            rate_lag_s: 0.0,
        };
        let axis = |droop| AxisHysteresis {
            envelope: Some(identity),
            droop: Some(droop),
            ..AxisHysteresis::default()
        };
        let p = CatheterParams::<4> {
            hysteresis: [
                axis(Droop {
                    quadratic: 0.04,
                    linear: 0.01,
                }),
                axis(Droop {
                    quadratic: -0.01,
                    linear: -0.02,
                }),
            ],
            ..CatheterParams::default()
        };
        let x = [0.3, -0.5];
        let mut fitted = ControlStep::<4>::new(p, &CompensatorConfig::Fitted).unwrap();
        let sp = fitted.step(x, 1e-3).unwrap();
        // Each axis's offset in the other axis's bend: even (droop) and linear (coupling).
        let want = [
            x[0] - (0.04 * 0.25 + 0.01 * -0.5),
            x[1] - (-0.01 * 0.09 - 0.02 * 0.3),
        ];
        assert!(
            (sp.commanded[0] - want[0]).abs() < 1e-8,
            "{:?}",
            sp.commanded
        );
        assert!(
            (sp.commanded[1] - want[1]).abs() < 1e-8,
            "{:?}",
            sp.commanded
        );
        // The droop belongs to the fitted model: the other compensators leave it.
        let mut none = ControlStep::<4>::new(p, &CompensatorConfig::None).unwrap();
        assert_eq!(none.step(x, 1e-3).unwrap().commanded, x);
        // Reconfigured to fitted, the droop comes with the model.
        none.reconfigure(&CompensatorConfig::Fitted).unwrap();
        let sp = none.step(x, 1e-3).unwrap();
        assert!(
            (sp.commanded[0] - want[0]).abs() < 1e-8,
            "{:?}",
            sp.commanded
        );
    }

    /// `p` with its tendon layout turned by `angle` (rad) about the catheter's axis.
    fn turned(p: CatheterParams<4>, angle: f64) -> CatheterParams<4> {
        let (sin, cos) = (angle.sin(), angle.cos());
        let mut q = p;
        for i in 0..4 {
            q.dx[i] = cos * p.dx[i] - sin * p.dy[i];
            q.dy[i] = sin * p.dx[i] + cos * p.dy[i];
        }
        q
    }

    #[test]
    fn on_a_turned_layout_each_compensator_acts_along_its_tendon_pair() {
        use crate::hysteresis::AxisHysteresis;
        let play = AxisHysteresis {
            envelope: Some(play_of_0_09_rad()),
            droop: Some(Droop {
                quadratic: 0.03,
                linear: 0.02,
            }),
            ..AxisHysteresis::default()
        };
        // The first pair droops in the second's bend; the second pair does not.
        let p = CatheterParams::<4> {
            hysteresis: [
                play,
                AxisHysteresis {
                    droop: None,
                    ..play
                },
            ],
            ..CatheterParams::default()
        };
        let phi = 15f64.to_radians();
        let frame = BendFrame::new(phi);
        let mut plain = ControlStep::<4>::new(p, &CompensatorConfig::Fitted).unwrap();
        let mut rotated =
            ControlStep::<4>::new(turned(p, phi), &CompensatorConfig::Fitted).unwrap();
        // A path through both branches of both plays: the turned layout's step is the
        // symmetric one's turned with it.
        for i in 0..400 {
            let t = f64::from(i) * 0.01;
            let u = [0.6 * (1.3 * t).sin(), 0.3 * (0.7 * t).sin() - 0.1];
            let a = plain.step(u, 1e-3).unwrap();
            let b = rotated.step(frame.from_frame(u), 1e-3).unwrap();
            let want = frame.from_frame(a.commanded);
            for k in 0..2 {
                assert!(
                    (b.commanded[k] - want[k]).abs() < 1e-12,
                    "{i}: {b:?} {want:?}"
                );
            }
            for (x, y) in a.tension.iter().zip(b.tension.iter()) {
                assert!((x - y).abs() < 1e-9, "{i}: {a:?} {b:?}");
            }
        }
        // A bend along the first pair leaves the second pair's command where it was.
        let sp = rotated.step(frame.from_frame([0.5, -0.1]), 1e-3).unwrap();
        let still = rotated.step(frame.from_frame([0.55, -0.1]), 1e-3).unwrap();
        let (u0, u1) = (
            frame.to_frame(sp.commanded),
            frame.to_frame(still.commanded),
        );
        assert!((u0[1] - u1[1]).abs() < 1e-12, "{u0:?} {u1:?}");
    }

    #[test]
    fn a_layout_turned_by_less_than_a_degree_is_compensated_in_ap_and_rl() {
        let p = CatheterParams::<4>::default();
        assert_eq!(compensation_frame(&p), BendFrame::IDENTITY);
        assert_eq!(
            compensation_frame(&turned(p, 0.99f64.to_radians())),
            BendFrame::IDENTITY
        );
        assert_eq!(
            compensation_frame(&turned(p, -0.99f64.to_radians())),
            BendFrame::IDENTITY
        );
        for deg in [-1.01, 1.01, 3.0, -30.0] {
            let phi = f64::to_radians(deg);
            let u = compensation_frame(&turned(p, phi)).to_frame([phi.cos(), phi.sin()]);
            assert!(
                (u[0] - 1.0).abs() < 1e-12 && u[1].abs() < 1e-12,
                "{deg}: {u:?}"
            );
        }
    }
}
