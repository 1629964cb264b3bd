//! Plant-level test harness: drives the plant's motors directly, every 1 ms, with either the
//! zero-slack controller (pretension + `ControlStep`) or a conventional knob drive, and
//! measures the bending angle with the plant's tracker. This is not the firmware (that is
//! another module's job); it is the simplest driver that exercises the plant the way the paper's
//! experiment does.
#![allow(
    dead_code,
    missing_docs,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use firmware_sim::plant::{Plant, PlantConfig};
use zeroslack_core::compensate::CompensatorConfig;
use zeroslack_core::control::ControlStep;
use zeroslack_core::geometry::{Axis, angles_from_direction, curvature_from_angles, tip_pose};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::trajectory::{Sinusoid, Trajectory};
use zeroslack_firmware::hal::Motors;

pub const TICK: f64 = 1e-3;
pub const DEG: f64 = std::f64::consts::PI / 180.0;

/// The paper's validation trajectory: 60 degrees amplitude, 8 s period, 2 cycles, 2 s ease.
pub fn paper_sinusoid(axis: Axis) -> Sinusoid {
    Sinusoid::new(axis, 60.0 * DEG, 8.0, 2.0, 0.0, 2.0).unwrap()
}

/// One tracker observation against the target.
#[derive(Debug, Clone, Copy)]
pub struct Obs {
    pub t: f64,
    /// Desired angle on the experiment's axis (rad).
    pub desired: f64,
    /// Measured angle on that axis (rad), from the tracker's orientation.
    pub measured: f64,
    /// Tip position error |measured - desired| (m).
    pub position_error: f64,
}

/// One dense (1 kHz) record of truth.
#[derive(Debug, Clone, Copy)]
pub struct Dense {
    pub t: f64,
    pub desired: f64,
    pub truth: f64,
}

#[derive(Debug, Clone, Default)]
pub struct Run {
    pub obs: Vec<Obs>,
    pub dense: Vec<Dense>,
    /// Smallest proximal tension of any tendon during the window (N).
    pub min_proximal_tension: f64,
    /// Largest proximal tension (N).
    pub max_proximal_tension: f64,
    /// Largest |driver force| (N).
    pub max_force: f64,
    /// Evaluation window (s).
    pub window: (f64, f64),
    /// Fraction of the window during which some proximal tension was below `tmin / 2`.
    pub low_tension_fraction: f64,
    /// Longest such stretch (s).
    pub low_tension_longest_s: f64,
}

/// Drives the motors until each is latched to its anchor, detected from the force and
/// position signature (the rod snaps ahead of its setpoint and the driver's force dips while
/// the magnets pull). Returns each motor's contact position estimate (m).
pub fn engage(plant: &mut Plant) -> [f64; 4] {
    plant.set_enabled(true);
    let speed = 2e-3; // m/s
    let mut sp = plant.positions();
    let mut found = [None; 4];
    for _ in 0..20_000 {
        for i in 0..4 {
            if found[i].is_none() {
                sp[i] += speed * TICK;
            }
        }
        plant.set_positions(&sp);
        plant.advance(TICK).unwrap();
        let f = plant.forces();
        let x = plant.positions();
        for i in 0..4 {
            if found[i].is_none() && (f[i] < -0.25 || x[i] - sp[i] > 50e-6) {
                found[i] = Some(x[i]);
                // Let the magnets close the last bit, then hold there.
                sp[i] = x[i] + 0.3e-3;
            }
        }
        if found.iter().all(Option::is_some) {
            break;
        }
    }
    plant.set_positions(&sp);
    plant.advance(0.2).unwrap();
    found.map(|f| f.expect("every motor reaches contact"))
}

/// Advances each motor slowly until its force estimate shows tension `tmin` (N) through the
/// spool (motor force `tmin / ratio`), then holds it there. Returns the positions (m).
pub fn pretension(plant: &mut Plant, tmin: f64, ratio: f64) -> [f64; 4] {
    let threshold = tmin / ratio;
    let speed = 1e-3; // m/s
    let mut sp = plant.positions();
    let mut done = [false; 4];
    let mut filt = plant.forces();
    for _ in 0..30_000 {
        for i in 0..4 {
            if !done[i] {
                sp[i] += speed * TICK;
            }
        }
        plant.set_positions(&sp);
        plant.advance(TICK).unwrap();
        let f = plant.forces();
        for i in 0..4 {
            filt[i] += 0.2 * (f[i] - filt[i]);
            if !done[i] && filt[i] >= threshold {
                done[i] = true;
            }
        }
        if done.iter().all(|d| *d) {
            break;
        }
    }
    assert!(done.iter().all(|d| *d), "pretension did not finish");
    plant.set_positions(&sp);
    plant.advance(0.5).unwrap();
    sp
}

/// Zero-slack control as the paper runs it: engage, pretension to `tmin`, then track the
/// sinusoid with `ControlStep` (controller's default calibration) every 1 ms, motors at
/// `offset + Setpoint.motor`, the plant integrating at its own substep.
pub fn run_zero_slack(config: PlantConfig, axis: Axis, compensation: CompensatorConfig) -> Run {
    let params = CatheterParams::<4>::default();
    let mut plant = Plant::new(config).unwrap();
    engage(&mut plant);
    let pos = pretension(&mut plant, params.tmin, params.spool_ratio);
    let mut zero = ControlStep::<4>::new(params, &CompensatorConfig::None).unwrap();
    let at_zero = zero.step([0.0, 0.0], TICK).unwrap();
    let offsets: [f64; 4] = std::array::from_fn(|i| pos[i] - at_zero.motor[i]);
    let mut ctrl = ControlStep::<4>::new(params, &compensation).unwrap();
    let traj = paper_sinusoid(axis);
    drive(&mut plant, &traj, params.l0, |t| {
        let sp = ctrl.step(traj.sample(t), TICK).unwrap();
        std::array::from_fn(|i| offsets[i] + sp.motor[i])
    })
}

/// Motor displacement (m) per radian of bend for a knob drive, from the controller's linear
/// model with no pretension: the pulled tendon carries `Kb q / r`, its partner nothing, and
/// the knob moves both by half their difference, `(2 a + c) T / 2` of tendon.
pub fn knob_gain(params: &CatheterParams<4>) -> f64 {
    let r = params.dx[0];
    let a = r * r * params.l0 / params.kb[0];
    let c = params.lt[0] / params.kt[0];
    let tension_per_rad = params.kb[0] / (r * params.l0);
    params.spool_ratio * 0.5 * (2.0 * a + c) * tension_per_rad
}

/// A conventional knob drive: engage (magnetic contact, tendons left slack), then drive each
/// antagonistic pair as one from the contact positions: one tendon pulled by the same amount
/// its partner is paid out.
pub fn run_knob(config: PlantConfig, axis: Axis) -> Run {
    let params = CatheterParams::<4>::default();
    let mut plant = Plant::new(config).unwrap();
    let zero = engage(&mut plant);
    let gain = knob_gain(&params);
    let traj = paper_sinusoid(axis);
    drive(&mut plant, &traj, params.l0, |t| {
        let a = traj.sample(t);
        // Tendon 0 (+x) bends toward +ky (RL+), tendon 2 opposite; tendon 3 (-y) bends
        // toward +kx (AP+), tendon 1 opposite.
        let rl = gain * a[1];
        let ap = gain * a[0];
        [zero[0] + rl, zero[1] - ap, zero[2] - rl, zero[3] + ap]
    })
}

fn drive(
    plant: &mut Plant,
    traj: &Sinusoid,
    l0_ctrl: f64,
    mut command: impl FnMut(f64) -> [f64; 4],
) -> Run {
    let axis = traj.axis().index();
    let (w0, w1) = traj.window();
    let t0 = plant.time_s();
    let mut run = Run {
        min_proximal_tension: f64::INFINITY,
        window: (w0, w1),
        ..Run::default()
    };
    // Drop samples taken before the experiment.
    while plant.tracker_sample().is_some() {}
    let ticks = (traj.duration() / TICK).round() as usize;
    let (mut low_ticks, mut in_window, mut streak, mut longest) = (0usize, 0usize, 0usize, 0usize);
    for k in 0..ticks {
        let t = k as f64 * TICK;
        let sp = command(t);
        plant.set_positions(&sp);
        plant.advance(TICK).unwrap();
        let now = t + TICK;
        if now >= w0 && now <= w1 {
            let tp = plant.proximal_tensions();
            in_window += 1;
            if tp.iter().any(|v| *v < 0.25) {
                low_ticks += 1;
                streak += 1;
                longest = longest.max(streak);
            } else {
                streak = 0;
            }
            for v in tp {
                run.min_proximal_tension = run.min_proximal_tension.min(v);
                run.max_proximal_tension = run.max_proximal_tension.max(v);
            }
            for f in plant.driver_forces() {
                run.max_force = run.max_force.max(f.abs());
            }
            run.dense.push(Dense {
                t: now,
                desired: traj.sample(now)[axis],
                truth: plant.bending_angles()[axis],
            });
        }
        while let Some(s) = plant.tracker_sample() {
            let ts = s.time_s - t0;
            if ts < w0 || ts > w1 {
                continue;
            }
            let desired = traj.sample(ts);
            let measured = angles_from_direction(s.direction()).unwrap();
            let q = curvature_from_angles(desired, l0_ctrl).unwrap();
            let p = tip_pose(q, l0_ctrl).unwrap().position;
            let e = (0..3)
                .map(|j| (s.position_m[j] - p[j]).powi(2))
                .sum::<f64>()
                .sqrt();
            run.obs.push(Obs {
                t: ts,
                desired: desired[axis],
                measured: measured[axis],
                position_error: e,
            });
        }
    }
    run.low_tension_fraction = low_ticks as f64 / in_window.max(1) as f64;
    run.low_tension_longest_s = longest as f64 * TICK;
    run
}

impl Run {
    /// Mean absolute angle error (rad) over the tracker samples in the window.
    pub fn angle_mae(&self) -> f64 {
        self.obs
            .iter()
            .map(|o| (o.measured - o.desired).abs())
            .sum::<f64>()
            / self.obs.len() as f64
    }

    /// Mean tip position error (m).
    pub fn position_mae(&self) -> f64 {
        self.obs.iter().map(|o| o.position_error).sum::<f64>() / self.obs.len() as f64
    }

    /// Per-branch mean output in 1-degree input bins, from the dense truth after the first
    /// peak (the virgin curve excluded): `(rising, falling)`, indexed by bin from -90 deg.
    fn branches(&self) -> (Vec<Option<f64>>, Vec<Option<f64>>) {
        let nb = 181;
        let mut sum = [vec![0.0; nb], vec![0.0; nb]];
        let mut cnt = [vec![0usize; nb], vec![0usize; nb]];
        let start = self.window.0 + 2.0; // first peak: a quarter period after the start
        for w in self.dense.windows(2) {
            let (a, b) = (w[0], w[1]);
            if b.t < start {
                continue;
            }
            let slope = b.desired - a.desired;
            if slope.abs() < 1e-9 {
                continue;
            }
            let branch = usize::from(slope < 0.0);
            let bin = ((b.desired / DEG).round() + 90.0) as usize;
            if bin < nb {
                sum[branch][bin] += b.truth;
                cnt[branch][bin] += 1;
            }
        }
        let mean = |b: usize| -> Vec<Option<f64>> {
            (0..nb)
                .map(|i| (cnt[b][i] > 0).then(|| sum[b][i] / cnt[b][i] as f64))
                .collect()
        };
        (mean(0), mean(1))
    }

    /// Loop width (rad): the vertical gap between the falling and rising branches at the same
    /// input, `(largest, mean over the middle half of the input range)`.
    pub fn loop_width(&self, amplitude: f64) -> (f64, f64) {
        let (rise, fall) = self.branches();
        let mut max: f64 = 0.0;
        let mut mid_sum = 0.0;
        let mut mid_n = 0usize;
        for (i, (r, f)) in rise.iter().zip(fall.iter()).enumerate() {
            let x = (i as f64 - 90.0) * DEG;
            if let (Some(r), Some(f)) = (r, f) {
                // Bins at the extremes see one branch only for a moment; skip the last 2 deg.
                if x.abs() <= amplitude - 2.0 * DEG {
                    max = max.max(f - r);
                }
                if x.abs() <= 0.5 * amplitude {
                    mid_sum += f - r;
                    mid_n += 1;
                }
            }
        }
        (max, mid_sum / mid_n.max(1) as f64)
    }

    /// Dead zone (rad): on either branch, the input span within the middle half of the range
    /// over which the output moves less than a quarter of the input (slope < 0.25); the
    /// larger of the two branches.
    pub fn dead_zone(&self, amplitude: f64) -> f64 {
        let (rise, fall) = self.branches();
        let mut worst: f64 = 0.0;
        for b in [&rise, &fall] {
            let mut span = 0.0;
            for i in 0..b.len() - 1 {
                let x = (i as f64 - 90.0 + 0.5) * DEG;
                if x.abs() > 0.5 * amplitude {
                    continue;
                }
                if let (Some(y0), Some(y1)) = (b[i], b[i + 1])
                    && (y1 - y0) / DEG < 0.25
                {
                    span += DEG;
                }
            }
            worst = worst.max(span);
        }
        worst
    }
}
