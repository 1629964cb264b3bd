//! The paper's evaluation: Table 1 (MAE and StD of tip position and bending angle errors,
//! without and with compensation, and the % reduction) and the hysteresis loop widths, from
//! the desired bending angles and the EM tracker's samples of each run.
//!
//! # Definitions
//!
//! For each tracker sample at time `t` inside the run's evaluation window (the full-amplitude
//! cycles, [`zeroslack_core::trajectory::Sinusoid::window`]):
//!
//! - the desired angles `[ap, rl]` at `t` are interpolated linearly between the two
//!   neighbouring `/target` samples (1 kHz, so the interpolation error is below 1e-4 deg for
//!   the paper's sinusoids); samples outside the span of the targets are skipped;
//! - the **desired tip** is the model's tip for those angles ([`crate::pose::Kinematics`]):
//!   the constant-curvature arc on the calibration's `l0` (`q = angles / l0`,
//!   [`zeroslack_core::geometry::tip_pose`]), shifted by the tip's offset from the arc that
//!   calibration identified (none without a calibration that holds one);
//! - the **position error** is the distance `|p_desired - p_measured|` (m);
//! - the **angle error** is the angle between the desired and the measured tip directions
//!   ([`zeroslack_core::geometry::angle_between`]), in [0, pi]. This is the tip's orientation
//!   error regardless of the bending plane: for a planar bend with no out-of-plane motion it
//!   equals the absolute per-axis angle error `|ap_measured - ap_desired|`, and it also counts
//!   any out-of-plane deflection, which a per-axis error on the active axis would hide. It
//!   needs no choice of frame or axis, which matters for logs of mixed-axis trajectories.
//!
//! A Table 1 row pools the errors of every sample of every run of that condition (both axes,
//! all trials): MAE and StD as in [`stats::ErrorStats`]. The % reduction is
//! `100 (no_comp - comp) / no_comp` of the MAEs.
//!
//! The hysteresis loop of a run is its measured angle on the run's axis (the per-axis angle of
//! the measured direction, [`zeroslack_core::geometry::angles_from_direction`]) against its
//! desired angle; its width is [`hysteresis::loop_width`]. The table's
//! `hysteresis_width_deg` is the mean over the runs without compensation.
//!
//! The dead zone of a run is the input travel after each reversal of its desired angle over
//! which the measured angle on the run's axis does not follow (slope below
//! [`dead_zone::STALL_GAIN`]): friction backlash under every drive, plus the slack of a
//! knob-style drive; averaged over the run's reversals ([`dead_zone::dead_zone`]). The table's
//! `dead_zone_deg` is the mean over the runs without compensation, `dead_zone_comp_deg` over
//! those with. Every run of a table has the same drive ([`Table1::drive`]): zero-slack control
//! or the conventional knob-style drive, whose slack shows here.

pub mod dead_zone;
pub mod hysteresis;
pub mod stats;

use serde::Serialize;
use zeroslack_core::geometry::{self, Axis, GeometryError};
use zeroslack_core::protocol::DriveMode;

pub use dead_zone::DeadZone;
pub use hysteresis::{LoopError, LoopWidth, loop_width};
pub use stats::{ErrorStats, reduction_pct};

use crate::log::records::axis_name;
use crate::pose;

/// One EM tracker sample (its time on the board's clock is the log's time).
pub use zeroslack_core::protocol::TrackerSample;

/// One run of the validation: what was asked and what the tracker saw.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// Axis of the sinusoid.
    pub axis: Axis,
    /// Trial number, from 1.
    pub trial: u32,
    /// Whether hysteresis compensation was on.
    pub compensated: bool,
    /// How the board drove the tendons.
    pub drive: DriveMode,
    /// Bending-section length of the model (m).
    pub l0: f64,
    /// The model tip's offset from the arc (m, base frame; [`pose::Kinematics`]).
    pub tip_offset_m: [f64; 3],
    /// Evaluation window `(start, end)` (s, log time).
    pub window_s: (f64, f64),
    /// Desired angles `(t s, [ap, rl] rad)`, time increasing.
    pub desired: Vec<(f64, [f64; 2])>,
    /// Tracker samples, time increasing.
    pub tracker: Vec<TrackerSample>,
}

impl Run {
    /// The kinematics the run's errors are measured against.
    pub fn kinematics(&self) -> pose::Kinematics {
        pose::Kinematics {
            l0: self.l0,
            tip_offset_m: self.tip_offset_m,
        }
    }

    /// `ap trial 2 (comp)`.
    pub fn label(&self) -> String {
        run_label(self.axis, self.trial, self.compensated)
    }
}

/// A run's name in messages: `ap trial 2 (comp)`.
pub fn run_label(axis: Axis, trial: u32, compensated: bool) -> String {
    format!(
        "{} trial {} ({})",
        axis_name::as_str(axis),
        trial,
        if compensated { "comp" } else { "no comp" }
    )
}

/// Why the evaluation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// A run has no tracker sample inside its evaluation window and the targets' span.
    #[error("{0}: no tracker sample inside the evaluation window")]
    NoSamples(String),
    /// A pose could not be computed (non-finite data, a zero quaternion, `l0 <= 0`).
    #[error("{run}: {source}")]
    Geometry {
        /// The run.
        run: String,
        /// Why.
        source: GeometryError,
    },
    /// No run of a condition Table 1 needs.
    #[error("no runs {0}: Table 1 needs runs without and with compensation")]
    MissingCondition(&'static str),
    /// The runs of one table were driven differently.
    #[error("{0}: a different drive than the table's first run: one Table 1 per drive")]
    MixedDrives(String),
}

/// Desired angles at time `t` (s), linear between the samples around it; `None` outside
/// `[first, last]` or for an empty series. `desired` must be sorted by time.
pub fn desired_at(desired: &[(f64, [f64; 2])], t: f64) -> Option<[f64; 2]> {
    let (first, last) = (desired.first()?, desired.last()?);
    if !(t >= first.0 && t <= last.0) {
        return None;
    }
    let k = desired.partition_point(|(ts, _)| *ts < t);
    let b = desired.get(k)?;
    if k == 0 || b.0 == t {
        return Some(b.1);
    }
    let a = desired.get(k - 1)?;
    let f = (t - a.0) / (b.0 - a.0);
    Some([
        a.1[0] + f * (b.1[0] - a.1[0]),
        a.1[1] + f * (b.1[1] - a.1[1]),
    ])
}

/// A tracker sample with the desired angles at its time and its errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignedSample {
    /// Time (s).
    pub t_s: f64,
    /// Desired `[ap, rl]` (rad) at `t_s`.
    pub desired: [f64; 2],
    /// Measured per-axis angles `[ap, rl]` (rad) of the tip direction.
    pub measured: [f64; 2],
    /// Distance between desired (model) and measured tip positions (m).
    pub position_error: f64,
    /// Angle between desired and measured tip directions (rad).
    pub angle_error: f64,
}

/// The tracker samples of `run` inside its evaluation window, aligned with the desired
/// angles (see the module docs).
pub fn align(run: &Run) -> Result<Vec<AlignedSample>, MetricsError> {
    let geo = |source| MetricsError::Geometry {
        run: run.label(),
        source,
    };
    let (w0, w1) = run.window_s;
    let mut out = Vec::new();
    for s in &run.tracker {
        if !(s.time_s >= w0 && s.time_s <= w1) {
            continue;
        }
        let Some(desired) = desired_at(&run.desired, s.time_s) else {
            continue;
        };
        let model = run.kinematics().tip(desired).map_err(geo)?;
        let direction = pose::direction_from_quaternion(s.quaternion).map_err(geo)?;
        let measured = geometry::angles_from_direction(direction).map_err(geo)?;
        if !s.position_m.iter().all(|v| v.is_finite()) {
            return Err(geo(GeometryError::NonFinite));
        }
        let position_error = model
            .position
            .iter()
            .zip(s.position_m.iter())
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let angle_error = geometry::angle_between(model.direction, direction).map_err(geo)?;
        out.push(AlignedSample {
            t_s: s.time_s,
            desired,
            measured,
            position_error,
            angle_error,
        });
    }
    if out.is_empty() {
        return Err(MetricsError::NoSamples(run.label()));
    }
    Ok(out)
}

/// The evaluation of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// Axis.
    pub axis: Axis,
    /// Trial.
    pub trial: u32,
    /// Compensation on.
    pub compensated: bool,
    /// Position errors (m).
    pub position: ErrorStats,
    /// Angle errors (rad).
    pub angle: ErrorStats,
    /// Loop width of the measured against the desired angle on the run's axis (rad); `None`
    /// when the window does not sweep both ways.
    pub loop_width: Option<LoopWidth>,
    /// Dead zone after the reversals (rad, see [`dead_zone`]); `None` when no reversal
    /// gave a figure.
    pub dead_zone: Option<DeadZone>,
    /// How the board drove the tendons.
    pub drive: DriveMode,
    /// The aligned samples (for plots).
    pub samples: Vec<AlignedSample>,
}

/// Evaluates one run.
pub fn evaluate(run: &Run) -> Result<RunResult, MetricsError> {
    let samples = align(run)?;
    let none = || MetricsError::NoSamples(run.label());
    let pos: Vec<f64> = samples.iter().map(|s| s.position_error).collect();
    let ang: Vec<f64> = samples.iter().map(|s| s.angle_error).collect();
    let axis = run.axis;
    let input: Vec<f64> = samples
        .iter()
        .map(|s| pose::on_axis(s.desired, axis))
        .collect();
    let output: Vec<f64> = samples
        .iter()
        .map(|s| pose::on_axis(s.measured, axis))
        .collect();
    Ok(RunResult {
        axis: run.axis,
        trial: run.trial,
        compensated: run.compensated,
        position: ErrorStats::of(&pos).ok_or_else(none)?,
        angle: ErrorStats::of(&ang).ok_or_else(none)?,
        loop_width: loop_width(&input, &output).ok(),
        dead_zone: dead_zone::dead_zone(&input, &output, dead_zone::THRESHOLD_DEG.to_radians()),
        drive: run.drive,
        samples,
    })
}

/// A row of Table 1 (JSON keys as in `zeroslack experiment --json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Row {
    /// MAE of tip position (mm).
    pub position_mae_mm: f64,
    /// StD of tip position error (mm).
    pub position_std_mm: f64,
    /// MAE of bending angle (deg).
    pub angle_mae_deg: f64,
    /// StD of bending angle error (deg).
    pub angle_std_deg: f64,
}

/// `% reduction` row of Table 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reduction {
    /// Position MAE reduction (%).
    pub position: f64,
    /// Angle MAE reduction (%).
    pub angle: f64,
}

/// Per-run line of the evaluation (JSON form).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunLine {
    /// `ap` or `rl`.
    pub axis: &'static str,
    /// Trial.
    pub trial: u32,
    /// Compensation on.
    pub compensated: bool,
    /// Tracker samples evaluated.
    pub samples: usize,
    /// MAE and StD, like [`Row`].
    #[serde(flatten)]
    pub row: Row,
    /// Mean loop width (deg), `null` when not measurable.
    pub hysteresis_width_deg: Option<f64>,
    /// Mean dead zone after the reversals (deg), `null` when not measurable.
    pub dead_zone_deg: Option<f64>,
}

/// Table 1 and the loop widths.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1 {
    /// Without compensation.
    pub no_comp: Row,
    /// With compensation.
    pub comp: Row,
    /// Reduction of the MAEs (%).
    pub reduction_pct: Reduction,
    /// Mean loop width of the runs without compensation (deg); NaN if none measurable.
    pub hysteresis_width_deg: f64,
    /// Mean loop width of the runs with compensation (deg); NaN if none measurable.
    pub hysteresis_width_comp_deg: f64,
    /// The drive of every run.
    pub drive: DriveMode,
    /// Mean dead zone of the runs without compensation (deg); NaN if none measurable.
    pub dead_zone_deg: f64,
    /// Mean dead zone of the runs with compensation (deg); NaN if none measurable.
    pub dead_zone_comp_deg: f64,
    /// With the fitted compensator (the inverse of the calibration's model), when it ran.
    pub fitted: Option<Row>,
    /// Reduction of the MAEs with the fitted compensator against none (%).
    pub fitted_reduction_pct: Option<Reduction>,
    /// Each run (the fitted compensator's last).
    pub runs: Vec<RunResult>,
}

fn pooled_row(results: &[&RunResult]) -> Option<Row> {
    let pos: Vec<f64> = results
        .iter()
        .flat_map(|r| r.samples.iter().map(|s| s.position_error))
        .collect();
    let ang: Vec<f64> = results
        .iter()
        .flat_map(|r| r.samples.iter().map(|s| s.angle_error))
        .collect();
    let p = ErrorStats::of(&pos)?.scaled(1e3);
    let a = ErrorStats::of(&ang)?.scaled(1f64.to_degrees());
    Some(Row {
        position_mae_mm: p.mae,
        position_std_mm: p.std,
        angle_mae_deg: a.mae,
        angle_std_deg: a.std,
    })
}

fn mean_width_deg(results: &[&RunResult]) -> f64 {
    mean_deg(results, |r| r.loop_width.map(|w| w.mean))
}

fn mean_deg(results: &[&RunResult], of: impl Fn(&RunResult) -> Option<f64>) -> f64 {
    let w: Vec<f64> = results
        .iter()
        .filter_map(|r| of(r).map(f64::to_degrees))
        .collect();
    if w.is_empty() {
        f64::NAN
    } else {
        w.iter().sum::<f64>() / w.len() as f64
    }
}

impl RunResult {
    /// The JSON line of this run.
    pub fn line(&self) -> RunLine {
        let p = self.position.scaled(1e3);
        let a = self.angle.scaled(1f64.to_degrees());
        RunLine {
            axis: axis_name::as_str(self.axis),
            trial: self.trial,
            compensated: self.compensated,
            samples: self.samples.len(),
            row: Row {
                position_mae_mm: p.mae,
                position_std_mm: p.std,
                angle_mae_deg: a.mae,
                angle_std_deg: a.std,
            },
            hysteresis_width_deg: self.loop_width.map(|w| w.mean.to_degrees()),
            dead_zone_deg: self.dead_zone.map(|d| d.mean.to_degrees()),
        }
    }
}

/// Evaluates every run and builds Table 1 (see the module docs).
pub fn table1(runs: &[Run]) -> Result<Table1, MetricsError> {
    let results = runs.iter().map(evaluate).collect::<Result<Vec<_>, _>>()?;
    let drive = runs.first().map_or(DriveMode::ZeroSlack, |r| r.drive);
    if let Some(other) = runs.iter().find(|r| r.drive != drive) {
        return Err(MetricsError::MixedDrives(other.label()));
    }
    let off: Vec<&RunResult> = results.iter().filter(|r| !r.compensated).collect();
    let on: Vec<&RunResult> = results.iter().filter(|r| r.compensated).collect();
    let no_comp = pooled_row(&off).ok_or(MetricsError::MissingCondition("without compensation"))?;
    let comp = pooled_row(&on).ok_or(MetricsError::MissingCondition("with compensation"))?;
    Ok(Table1 {
        no_comp,
        comp,
        reduction_pct: Reduction {
            position: reduction_pct(no_comp.position_mae_mm, comp.position_mae_mm),
            angle: reduction_pct(no_comp.angle_mae_deg, comp.angle_mae_deg),
        },
        hysteresis_width_deg: mean_width_deg(&off),
        hysteresis_width_comp_deg: mean_width_deg(&on),
        drive,
        dead_zone_deg: mean_deg(&off, |r| r.dead_zone.map(|d| d.mean)),
        dead_zone_comp_deg: mean_deg(&on, |r| r.dead_zone.map(|d| d.mean)),
        fitted: None,
        fitted_reduction_pct: None,
        runs: results,
    })
}

/// Table 1 of `runs` with the row of the fitted compensator's runs `fitted` (each marked
/// compensated) beside it.
pub fn table1_with_fitted(runs: &[Run], fitted: &[Run]) -> Result<Table1, MetricsError> {
    let mut table = table1(runs)?;
    let results = fitted.iter().map(evaluate).collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&RunResult> = results.iter().collect();
    let row = pooled_row(&refs).ok_or(MetricsError::MissingCondition(
        "with the fitted compensator",
    ))?;
    table.fitted_reduction_pct = Some(Reduction {
        position: reduction_pct(table.no_comp.position_mae_mm, row.position_mae_mm),
        angle: reduction_pct(table.no_comp.angle_mae_deg, row.angle_mae_deg),
    });
    table.fitted = Some(row);
    table.runs.extend(results);
    Ok(table)
}

#[cfg(test)]
mod tests {
    use super::*;

    const L0: f64 = 0.06;

    /// A run on `axis` whose tip is the model's tip for `measured(desired)`, shifted by
    /// `offset` (m) in x; tracker at 40 Hz, targets at 1 kHz.
    fn run(axis: Axis, compensated: bool, measured: impl Fn(f64, f64) -> f64, offset: f64) -> Run {
        let amp = 60f64.to_radians();
        let period = 4.0;
        let desired: Vec<(f64, [f64; 2])> = (0..=8000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let a = amp * (2.0 * std::f64::consts::PI * t / period).sin();
                let mut v = [0.0; 2];
                v[axis.index()] = a;
                (t, v)
            })
            .collect();
        let mut y = 0.0;
        let tracker = (0..=320)
            .map(|k| {
                let t = k as f64 / 40.0;
                let d = desired_at(&desired, t).unwrap()[axis.index()];
                y = measured(y, d);
                let mut v = [0.0; 2];
                v[axis.index()] = y;
                let p = pose::model_tip(v, L0).unwrap();
                TrackerSample {
                    seq: k,
                    time_s: t,
                    position_m: [p.position[0] + offset, p.position[1], p.position[2]],
                    quaternion: p.quaternion,
                }
            })
            .collect();
        Run {
            axis,
            trial: 1,
            compensated,
            drive: DriveMode::ZeroSlack,
            l0: L0,
            tip_offset_m: [0.0; 3],
            window_s: (0.0, 8.0),
            desired,
            tracker,
        }
    }

    #[test]
    fn interpolation_is_linear_and_bounded() {
        let d = vec![(0.0, [0.0, 1.0]), (1.0, [2.0, 1.0]), (3.0, [2.0, -1.0])];
        assert_eq!(desired_at(&d, 0.5), Some([1.0, 1.0]));
        assert_eq!(desired_at(&d, 2.0), Some([2.0, 0.0]));
        assert_eq!(desired_at(&d, 0.0), Some([0.0, 1.0]));
        assert_eq!(desired_at(&d, 3.0), Some([2.0, -1.0]));
        assert_eq!(desired_at(&d, 3.1), None);
        assert_eq!(desired_at(&d, f64::NAN), None);
        assert_eq!(desired_at(&[], 0.0), None);
    }

    #[test]
    fn constant_offset_gives_mae_offset_and_zero_std() {
        let r = evaluate(&run(Axis::Ap, false, |_, d| d, 2e-3)).unwrap();
        assert!((r.position.mae - 2e-3).abs() < 1e-12, "{:?}", r.position);
        assert!(r.position.std < 1e-12);
        assert!(r.angle.mae < 1e-7);
        // A constant angle offset of 3 degrees in one plane.
        let off = 3f64.to_radians();
        let r = evaluate(&run(Axis::Rl, false, |_, d| d + off, 0.0)).unwrap();
        assert!((r.angle.mae - off).abs() < 1e-9, "{:?}", r.angle);
        assert!(r.angle.std < 1e-9);
        let w = r.loop_width.unwrap();
        assert!(w.mean.abs() < 1e-9);
    }

    #[test]
    fn the_kinematics_offset_is_the_model_tips() {
        let shifted = Run {
            tip_offset_m: [2e-3, 0.0, 0.0],
            ..run(Axis::Ap, false, |_, d| d, 2e-3)
        };
        let r = evaluate(&shifted).unwrap();
        assert!(r.position.mae < 1e-12, "{:?}", r.position);
        let against = Run {
            tip_offset_m: [0.0, 1e-3, 0.0],
            ..run(Axis::Ap, false, |_, d| d, 0.0)
        };
        let r = evaluate(&against).unwrap();
        assert!((r.position.mae - 1e-3).abs() < 1e-12, "{:?}", r.position);
    }

    #[test]
    fn backlash_run_gives_its_width_and_compensation_reduces_the_error() {
        let w = 20f64.to_radians();
        let play = move |y: f64, d: f64| y.clamp(d - 0.5 * w, d + 0.5 * w);
        let without = run(Axis::Ap, false, play, 0.0);
        let r = evaluate(&without).unwrap();
        let lw = r.loop_width.unwrap();
        // Tracker samples at 40 Hz are exact points of the branches: the width is exact.
        assert!((lw.mean.to_degrees() - 20.0).abs() < 1e-6, "{lw:?}");
        // With a perfect compensator the output is the input.
        let with = run(Axis::Ap, true, |_, d| d, 0.0);
        let t = table1(&[without, with]).unwrap();
        assert!(t.no_comp.angle_mae_deg > 5.0 && t.no_comp.angle_mae_deg <= 10.0 + 1e-9);
        assert!(t.comp.angle_mae_deg < 1e-6);
        assert!((t.reduction_pct.angle - 100.0).abs() < 1e-6);
        assert!((t.hysteresis_width_deg - 20.0).abs() < 1e-6);
        // After each reversal the output stalls over the play's width.
        let dz = r.dead_zone.unwrap();
        assert!((dz.mean.to_degrees() - 20.0).abs() < 0.05, "{dz:?}");
        assert!((t.dead_zone_deg - 20.0).abs() < 0.05, "{t:?}");
        assert!(t.dead_zone_comp_deg.abs() < 1e-9, "{t:?}");
        assert_eq!(t.drive, DriveMode::ZeroSlack);
        assert!(t.hysteresis_width_comp_deg.abs() < 1e-6);
        assert_eq!(t.runs.len(), 2);
    }

    #[test]
    fn runs_of_two_drives_are_not_pooled() {
        let a = run(Axis::Ap, false, |_, d| d, 0.0);
        let mut b = run(Axis::Ap, true, |_, d| d, 0.0);
        b.drive = DriveMode::Knob;
        let e = table1(&[a, b]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "ap trial 1 (comp): a different drive than the table's first run: one Table 1 per drive"
        );
    }

    #[test]
    fn missing_condition_and_empty_window_are_errors() {
        let only = run(Axis::Ap, false, |_, d| d, 0.0);
        assert_eq!(
            table1(std::slice::from_ref(&only)).unwrap_err(),
            MetricsError::MissingCondition("with compensation")
        );
        let mut empty = only;
        empty.window_s = (100.0, 200.0);
        let e = evaluate(&empty).unwrap_err();
        assert_eq!(
            e.to_string(),
            "ap trial 1 (no comp): no tracker sample inside the evaluation window"
        );
    }
}
