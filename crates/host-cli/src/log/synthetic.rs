//! A synthetic run with realistic noise, written through the same records as a real one: for
//! measuring log size and logging speed without a board, and for tests of the readers.
//!
//! The values imitate the paper's validation: a sinusoidal AP target, the +-10 degree
//! directional compensation, motor positions near a 20 mm offset with encoder-like noise
//! (1 um steps, a few um of following error), tensions between the 0.5 N floor and a few N
//! with 5 mN noise, an EM tracker at 40 Hz with 0.5 mm and 0.3 degree noise and a 20 degree
//! backlash between target and tip.

use zeroslack_core::geometry::{Axis, GeometryError};
use zeroslack_core::protocol::TrackerSample;

use super::foxglove;
use super::records::{
    MotorsRecord, RunMarker, RunPhase, StateRecord, TargetRecord, TendonsRecord, TipMeasuredRecord,
    TipModelRecord,
};
use super::writer::{LogError, LogWriter};
use crate::pose;

/// A small deterministic generator (xorshift64*), with normal samples by Box-Muller.
#[derive(Debug, Clone)]
pub struct Noise {
    state: u64,
    spare: Option<f64>,
}

impl Noise {
    /// Seeded generator (a zero seed is replaced by a fixed odd constant).
    pub fn new(seed: u64) -> Self {
        Self {
            state: if seed == 0 {
                0x9E37_79B9_7F4A_7C15
            } else {
                seed
            },
            spare: None,
        }
    }

    /// Uniform in (0, 1].
    pub fn uniform(&mut self) -> f64 {
        self.state ^= self.state >> 12;
        self.state ^= self.state << 25;
        self.state ^= self.state >> 27;
        let x = self.state.wrapping_mul(0x2545_F491_4F6C_DD1D);
        ((x >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let r = (-2.0 * self.uniform().ln()).sqrt();
        let a = 2.0 * core::f64::consts::PI * self.uniform();
        self.spare = Some(r * a.sin());
        r * a.cos()
    }
}

/// Shape of a synthetic run.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticRun {
    /// Length (s).
    pub duration_s: f64,
    /// Telemetry rate (Hz): `/target`, `/motors`, `/tendons`, `/board/state`.
    pub tick_hz: f64,
    /// Tracker rate (Hz): `/tip/measured`, `/tip/model`, two `/transforms`.
    pub tracker_hz: f64,
    /// 3D scene rate (Hz): `/scene`.
    pub scene_hz: f64,
    /// Axis of the sinusoid.
    pub axis: Axis,
    /// Trial number written in the run markers.
    pub trial: u32,
    /// Sinusoid amplitude (deg).
    pub amplitude_deg: f64,
    /// Sinusoid period (s).
    pub period_s: f64,
    /// Backlash between commanded angle and tip (deg, full width).
    pub backlash_deg: f64,
    /// Compensation shift (deg, full width; 0 for none).
    pub compensation_deg: f64,
    /// Number of tendons.
    pub tendons: usize,
    /// Noise seed.
    pub seed: u64,
}

impl Default for SyntheticRun {
    fn default() -> Self {
        Self {
            duration_s: 10.0,
            tick_hz: 1000.0,
            tracker_hz: 40.0,
            scene_hz: 50.0,
            axis: Axis::Ap,
            trial: 1,
            amplitude_deg: 45.0,
            period_s: 8.0,
            backlash_deg: 20.0,
            compensation_deg: 20.0,
            tendons: 4,
            seed: 1,
        }
    }
}

/// What [`write_run`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Written {
    /// Telemetry ticks.
    pub ticks: u64,
    /// Messages on all channels.
    pub messages: u64,
}

/// A play (backlash) operator of full width `w`: the output follows the input at `+- w/2`.
fn play(out: f64, input: f64, w: f64) -> f64 {
    out.clamp(input - 0.5 * w, input + 0.5 * w)
}

/// Writes `run` starting at log time `t0_ns`, bracketed by `/experiment/run` markers (run
/// index `index`). Returns the counts and the log time just after the run.
pub fn write_run(
    log: &mut LogWriter,
    run: &SyntheticRun,
    index: u32,
    t0_ns: u64,
) -> Result<(Written, u64), SyntheticError> {
    let mut noise = Noise::new(run.seed ^ (u64::from(index) << 32));
    let l0 = 0.06;
    let n_ticks = (run.duration_s * run.tick_hz).round().max(0.0) as u64;
    let dt_ns = (1e9 / run.tick_hz).round() as u64;
    let tracker_every = (run.tick_hz / run.tracker_hz).round().max(1.0) as u64;
    let scene_every = (run.tick_hz / run.scene_hz).round().max(1.0) as u64;
    let t0_s = t0_ns as f64 * 1e-9;
    let marker = |phase, wall_s| RunMarker {
        phase,
        run: index,
        axis: run.axis,
        trial: run.trial,
        compensated: run.compensation_deg > 0.0,
        drive: zeroslack_core::protocol::DriveMode::ZeroSlack,
        compensator: if run.compensation_deg > 0.0 {
            format!("directional width={}deg", run.compensation_deg)
        } else {
            "none".to_owned()
        },
        amplitude_deg: run.amplitude_deg,
        period_s: run.period_s,
        cycles: (run.duration_s / run.period_s).floor(),
        l0_mm: l0 * 1e3,
        tip_offset_mm: [0.0; 3],
        eval_start_s: t0_s,
        eval_end_s: t0_s + run.duration_s,
        wall_s,
    };
    let on_axis = |v: f64| match run.axis {
        Axis::Ap => [v, 0.0],
        Axis::Rl => [0.0, v],
    };
    let mut w = Written::default();
    log.write(t0_ns, &marker(RunPhase::Start, None))?;
    w.messages += 1;
    let amp = run.amplitude_deg.to_radians();
    let back = run.backlash_deg.to_radians();
    let comp = run.compensation_deg.to_radians();
    let mut tip_angle = 0.0;
    let mut measured_angles = [0.0, 0.0];
    let offset_mm = 20.0;
    let r_mm = 1.2;
    let mut last_ns = t0_ns;
    for k in 0..n_ticks {
        let ns = t0_ns + k * dt_ns;
        last_ns = ns;
        let t = k as f64 / run.tick_hz;
        let phase = 2.0 * core::f64::consts::PI * t / run.period_s;
        let desired = amp * phase.sin();
        let rising = phase.cos() >= 0.0;
        let commanded = desired + if rising { 0.5 * comp } else { -0.5 * comp };
        tip_angle = play(tip_angle, commanded, back);
        log.write(
            ns,
            &TargetRecord::from_rad(on_axis(desired), on_axis(commanded)),
        )?;
        // Tendon i at angle 90 i degrees: displacement r * theta * cos(phi_i), 3:1 spool.
        let mut setpoint = Vec::with_capacity(run.tendons);
        let mut position = Vec::with_capacity(run.tendons);
        let mut force = Vec::with_capacity(run.tendons);
        let mut tension = Vec::with_capacity(run.tendons);
        for i in 0..run.tendons {
            let phi = 2.0 * core::f64::consts::PI * i as f64 / run.tendons as f64;
            let [cap, crl] = on_axis(commanded);
            let lift = -phi.sin() * cap + phi.cos() * crl;
            let sp_mm = offset_mm + 3.0 * r_mm * lift + 0.3;
            let pos_mm = ((sp_mm + 0.004 * noise.normal()) * 1e3).round() / 1e3;
            let tau = (0.5 + 4.0 * lift.max(0.0) + 0.2 * commanded.abs()) + 0.005 * noise.normal();
            setpoint.push(sp_mm * 1e-3);
            position.push(pos_mm * 1e-3);
            force.push(tau / 3.0 + 0.01 * noise.normal());
            tension.push(tau);
        }
        log.write(ns, &MotorsRecord::from_si(&setpoint, &position, &force))?;
        log.write(ns, &TendonsRecord { tension_n: tension })?;
        log.write(
            ns,
            &StateRecord {
                state: "tracking".to_owned(),
                tick: (ns / 1_000_000) as u32,
            },
        )?;
        w.messages += 4;
        if k % tracker_every == 0 {
            let mut noisy = [
                0.3f64.to_radians() * noise.normal(),
                0.3f64.to_radians() * noise.normal(),
            ];
            if let Some(a) = noisy.get_mut(run.axis.index()) {
                *a += tip_angle;
            }
            let p = pose::model_tip(noisy, l0)?;
            let pos = p
                .position
                .map(|v| v + 0.5e-3 / 3f64.sqrt() * noise.normal());
            let measured = TipMeasuredRecord::from_sample(&TrackerSample {
                seq: k / tracker_every,
                time_s: ns as f64 * 1e-9,
                position_m: pos,
                quaternion: p.quaternion,
            })?;
            measured_angles = [measured.ap_deg.to_radians(), measured.rl_deg.to_radians()];
            let model =
                TipModelRecord::compare(on_axis(desired), &pose::Kinematics::arc(l0), &measured)?;
            let mp = pose::model_tip(on_axis(desired), l0)?;
            log.write(ns, &measured)?;
            log.write(ns, &model)?;
            log.write(
                ns,
                &foxglove::in_base(ns, foxglove::TIP_MEASURED_FRAME, pos, p.quaternion),
            )?;
            log.write(
                ns,
                &foxglove::in_base(ns, foxglove::TIP_MODEL_FRAME, mp.position, mp.quaternion),
            )?;
            w.messages += 4;
        }
        if k % scene_every == 0 {
            let scene = foxglove::bending_section(ns, l0, on_axis(desired), Some(measured_angles))?;
            log.write(ns, &scene)?;
            w.messages += 1;
        }
        w.ticks += 1;
    }
    let end_ns = last_ns + dt_ns;
    log.write(end_ns, &marker(RunPhase::End, Some(0.0)))?;
    w.messages += 1;
    Ok((w, end_ns))
}

/// Why a synthetic run could not be written.
#[derive(Debug, thiserror::Error)]
pub enum SyntheticError {
    /// The log writer failed.
    #[error(transparent)]
    Log(#[from] LogError),
    /// A pose could not be computed (non-finite settings).
    #[error("synthetic run: {0}")]
    Geometry(#[from] GeometryError),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_standard_normal() {
        let mut n = Noise::new(7);
        let xs: Vec<f64> = (0..100_000).map(|_| n.normal()).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.02, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
    }
}
