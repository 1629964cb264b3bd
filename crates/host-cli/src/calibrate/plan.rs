//! What one calibration runs: its sinusoids, its iterations and when the loop stops.

use zeroslack_core::geometry::Axis;
use zeroslack_core::trajectory::{Sinusoid, Trajectory, TrajectoryError};

use super::band;
use crate::cli::CalibrateArgs;

/// The default plan's iterations: at least this many, then more while the last measured a
/// gain further than [`SETTLED_GAIN`] from 1, up to [`SETTLED_MAX_ITERATIONS`].
pub const SETTLED_MIN_ITERATIONS: u32 = 2;
/// The most iterations of the default plan.
pub const SETTLED_MAX_ITERATIONS: u32 = 4;
/// The default plan's largest relative gain error `|g - 1|` of the last iteration at which
/// the loop stops (module docs, "Stop").
pub const SETTLED_GAIN: f64 = 0.10;

/// What one calibration does.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationPlan {
    /// Sinusoid amplitude (rad).
    pub amplitude: f64,
    /// Period (s).
    pub period_s: f64,
    /// Full-amplitude cycles per run.
    pub cycles: f64,
    /// Ease-in and ease-out (s).
    pub ease_s: f64,
    /// Most iterations.
    pub iterations: u32,
    /// Relative parameter change below which the loop stops.
    pub tolerance: f64,
    /// Where set, the loop also stops after [`SETTLED_MIN_ITERATIONS`] once every axis's
    /// measured gain is within this of 1 (relative).
    pub settled_gain: Option<f64>,
    /// How far ahead of the board the trajectory is streamed (ticks).
    pub lead_ticks: u32,
}

impl CalibrationPlan {
    /// The plan the flags describe.
    pub fn from_args(args: &CalibrateArgs) -> Self {
        Self {
            amplitude: args.amplitude_deg.to_radians(),
            period_s: args.period_s,
            cycles: args.cycles,
            ease_s: args.ease_s,
            iterations: args.iterations.unwrap_or(SETTLED_MAX_ITERATIONS),
            tolerance: args.tolerance,
            settled_gain: args.iterations.is_none().then_some(SETTLED_GAIN),
            lead_ticks: 60,
        }
    }

    /// The sinusoid of the main run.
    pub fn sinusoid(&self, axis: Axis) -> Result<Sinusoid, TrajectoryError> {
        Sinusoid::new(
            axis,
            self.amplitude,
            self.period_s,
            self.cycles,
            0.0,
            self.ease_s,
        )
    }

    /// The runs of one axis: the main sinusoid and one of half its amplitude at four times
    /// its speed (module docs).
    pub fn sinusoids(&self, axis: Axis) -> Result<[Sinusoid; 2], TrajectoryError> {
        Ok([
            self.sinusoid(axis)?,
            Sinusoid::new(
                axis,
                0.5 * self.amplitude,
                0.25 * self.period_s,
                self.cycles,
                0.0,
                0.25 * self.ease_s,
            )?,
        ])
    }

    /// Board time (s) of the band run ([`band`]), made after the last iteration where a
    /// generalized play was selected.
    pub fn band_s(&self) -> f64 {
        let hz = 1000;
        band::targets(self.amplitude, [band::MAX_SWING_RAD; 2], hz)
            .0
            .len()
            .saturating_sub(1) as f64
            / f64::from(hz)
    }

    /// Board time (s) of one iteration's runs.
    pub fn iteration_s(&self) -> f64 {
        self.sinusoids(Axis::Ap).map_or(0.0, |r| {
            2.0 * r.iter().map(Trajectory::duration).sum::<f64>()
        })
    }
}
