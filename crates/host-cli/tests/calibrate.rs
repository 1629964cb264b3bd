//! `zeroslack calibrate` on the in-process simulator: from the paper's defaults it identifies
//! what the plant implies (the section length, the stiffness inside its interval, a gain that
//! holds at speeds it never ran, a rotated layout), the file it writes loads, its fitted
//! compensator is never worse than none and its row joins Table 1 with the keys of the
//! others; Ctrl-C writes nothing, and a bad output path stops it before any motion. "What the
//! plant implies" is computed from the plant file here only; the calibration never reads it.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

mod common;

use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;

use clap::Parser;
use firmware_sim::plant::PlantConfig;
use host_cli::calibrate::{self, CalibrateReport};
use host_cli::cli::{Cli, Command as Sub};
use host_cli::log::read::Log;
use zeroslack_core::CatheterParams;

use common::{tmp_dir, without_drifts};

/// Shorter runs than the defaults, to keep the tests quick.
const SHORT: [&str; 4] = ["--period-s", "4", "--ease-s", "1"];

/// The stiffness (N m^2) of `axis` that the controller's model needs to bend like `plant`,
/// with the controller's tendon radius and compliance held at `cal`'s: unit gain from the
/// commanded to the plant's curvature. The controller commands `Delta_i = d_ci (l0 + c_c Kb /
/// S_c) q` (eq 1-2 with its own arms `d_c`, `S_c = sum d_ci^2`). Tendon `i` of the plant, of
/// compliance `c_i = L_i / EA_i`, pulls with `T_i = (Delta_i - d_pi l0 q_p) / c_i`, and the
/// section balances `Kb_p (1 + s t^2) q_p = sum d_pi T_i`, so it bends by
/// `q_p = W Delta / (Kb_p (1 + s t^2) + l0 S_p)` with the compliance-weighted sums
/// `S_p = sum d_pi^2 / c_i` and `W Delta = sum d_pi Delta_i / c_i`. Unit gain needs
/// `Kb = (S_c / c_c) ((Kb_p (1 + s t^2) + l0 S_p) / P - l0)`, `P = sum d_pi d_ci / c_i`, the
/// plant's stiffening taken at the RMS angle `t` of a sinusoid of amplitude `amplitude` (rad).
fn implied_kb(
    plant: &PlantConfig,
    cal: &zeroslack_core::CatheterParams<4>,
    axis: usize,
    amplitude: f64,
) -> f64 {
    implied_kb_through(plant, cal, axis, amplitude, 1.0)
}

/// [`implied_kb`] with each of the plant's tendon compliances `c_i` scaled by `sheath`, the
/// sheath's transmission factor ([`sheath_factor`]).
fn implied_kb_through(
    plant: &PlantConfig,
    cal: &zeroslack_core::CatheterParams<4>,
    axis: usize,
    amplitude: f64,
    sheath: f64,
) -> f64 {
    let dot = |a: [f64; 4], b: [f64; 4]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let (dp, dc) = if axis == 0 {
        (plant.catheter.offset_y_mm.map(|v| v * 1e-3), cal.dy)
    } else {
        (plant.catheter.offset_x_mm.map(|v| v * 1e-3), cal.dx)
    };
    let weighted = |a: [f64; 4], b: [f64; 4]| {
        (0..4)
            .map(|i| {
                let compliance =
                    sheath * plant.tendons.length_m[i] / plant.tendons.axial_stiffness_n[i];
                a[i] * b[i] / compliance
            })
            .sum::<f64>()
    };
    let (sp, sc, cross) = (weighted(dp, dp), dot(dc, dc), weighted(dp, dc));
    let cc = cal.lt.iter().zip(cal.kt).map(|(l, k)| l / k).sum::<f64>() / 4.0;
    let l0 = plant.catheter.length_mm * 1e-3;
    let t2 = 0.5 * amplitude * amplitude;
    let kb = plant.catheter.kb_nm2[axis] * (1.0 + plant.catheter.stiffening_per_rad2 * t2);
    sc / cc * ((kb + l0 * sp) / cross - l0)
}

/// The stretch of a tendon per unit tension at its distal end, relative to the stretch of a
/// frictionless one (`int T(s) ds / (T_tip L_t)`), when its whole sheath slips toward the
/// motor (`dir = 1`: pulled, `T(s) = T_tip exp(mu Phi(s))`) or toward the tip (`dir = -1`),
/// `Phi(s)` the wrap of the shaft's routing between `s` and the bending section; the
/// section and the handle's free length carry `T_tip` and `T_tip exp(dir mu Phi)`.
fn sheath_factor(plant: &PlantConfig, tendon: usize, dir: f64) -> f64 {
    let mu = plant.sheath.friction_coefficient[tendon];
    let lt = plant.tendons.length_m[tendon];
    let pieces = &plant.shaft.routing[0].pieces;
    let shaft = plant.shaft.length_mm * 1e-3;
    let total_wrap: f64 = pieces.iter().map(|p| p.bend_deg.abs().to_radians()).sum();
    let mut phi = total_wrap;
    let mut s = 0.0;
    let mut sum = (lt - shaft - plant.catheter.length_mm * 1e-3) * (dir * mu * phi).exp();
    let n = 2000;
    for p in pieces {
        let len = p.length_mm * 1e-3;
        let rate = p.bend_deg.abs().to_radians() / len;
        for _ in 0..n {
            let ds = len / n as f64;
            sum += ds * (dir * mu * (phi - 0.5 * rate * ds)).exp();
            phi -= rate * ds;
        }
        s += len;
    }
    sum += (shaft - s).max(0.0) + plant.catheter.length_mm * 1e-3;
    sum / lt
}

/// `zeroslack calibrate ARGS` in process, with [`SHORT`] runs unless `full`.
fn calibrate_full(
    args: &[&str],
    stop: bool,
    full: bool,
) -> Result<CalibrateReport, host_cli::error::CliError> {
    let short: &[&str] = if full { &[] } else { &SHORT };
    let cli = Cli::try_parse_from(
        ["zeroslack", "calibrate"]
            .iter()
            .chain(short.iter())
            .chain(args.iter()),
    )
    .unwrap();
    let Sub::Calibrate(a) = cli.command else {
        panic!()
    };
    let mut lines = Vec::new();
    let r = calibrate::run_report(&a, &AtomicBool::new(stop), &mut |l| {
        lines.push(l.to_owned())
    });
    for l in &lines {
        eprintln!("{l}");
    }
    if let Ok(r) = &r {
        assert_eq!(lines.len(), r.outcome.iterations.len());
    }
    r
}

fn calibrate_with(args: &[&str], stop: bool) -> Result<CalibrateReport, host_cli::error::CliError> {
    calibrate_full(args, stop, false)
}

/// The `--json` document of `zeroslack experiment --no-progress --out DIR/NAME.mcap ARGS`,
/// with `--calibration` where given.
fn experiment_json_with(
    dir: &Path,
    calibration: Option<&Path>,
    name: &str,
    extra: &[&str],
) -> serde_json::Value {
    try_experiment_json(dir, calibration, name, extra).unwrap()
}

/// [`experiment_json_with`], its error returned.
fn try_experiment_json(
    dir: &Path,
    calibration: Option<&Path>,
    name: &str,
    extra: &[&str],
) -> Result<serde_json::Value, host_cli::error::CliError> {
    let out = dir.join(format!("{name}.mcap"));
    let mut args: Vec<String> = ["zeroslack", "experiment", "--no-progress", "--out"]
        .iter()
        .map(|s| (*s).to_owned())
        .collect();
    args.push(out.display().to_string());
    args.extend(extra.iter().map(|s| (*s).to_owned()));
    if let Some(c) = calibration {
        args.push("--calibration".to_owned());
        args.push(c.display().to_string());
    }
    let Sub::Experiment(a) = Cli::try_parse_from(args).unwrap().command else {
        panic!()
    };
    host_cli::experiment::run_command(&a, false, &AtomicBool::new(false))
}

/// The `--json` document of a short one-trial experiment.
fn experiment_json(dir: &Path, calibration: Option<&Path>, name: &str) -> serde_json::Value {
    let mut args = vec!["--trials", "1", "--cycles", "1", "--amplitude-deg", "45"];
    args.extend(SHORT);
    experiment_json_with(dir, calibration, name, &args)
}

/// `zeroslack calibrate` with its default plan (60 and 30 deg at 8 and 2 s periods, two
/// iterations) on the default plant, writing `cal.toml` and `cal.mcap` into `dir`.
fn default_calibration(dir: &Path) -> CalibrateReport {
    let cal = dir.join("cal.toml");
    let log = dir.join("cal.mcap");
    calibrate_full(
        &[
            "--write-calibration",
            cal.to_str().unwrap(),
            "--out",
            log.to_str().unwrap(),
        ],
        false,
        true,
    )
    .unwrap()
}

#[test]
fn calibration_finds_the_length_and_its_fitted_compensator_is_not_worse_than_none() {
    let dir = tmp_dir("calibrate");
    let r = default_calibration(&dir);
    let (cal, log) = (dir.join("cal.toml"), dir.join("cal.mcap"));
    let its = &r.outcome.iterations;
    assert_eq!(its.len(), 2, "{}", r.text);
    let plant = PlantConfig::default();
    let p = &r.outcome.params;
    // The length is observable from the tip positions alone.
    let l0 = plant.catheter.length_mm * 1e-3;
    assert!(
        (p.l0 / l0 - 1.0).abs() < 0.01,
        "l0 {} m, plant {l0} m",
        p.l0
    );
    // The file holds the parameters, the hysteresis of both axes and the intervals.
    let text = std::fs::read_to_string(&cal).unwrap();
    let loaded = host_cli::calibration_file::load(&cal).unwrap();
    assert_eq!(loaded.kb, p.kb);
    assert_eq!(loaded.dx, p.dx);
    assert!(
        loaded
            .hysteresis
            .iter()
            .all(|h| h.has_fitted_model() && h.backlash.is_some())
    );
    let file: toml::Table = toml::from_str(&text).unwrap();
    let identified = file["identified"].as_table().unwrap();
    for key in ["kb_x_nm2", "kb_y_nm2", "l0_m", "layout_rotation_deg"] {
        let e = identified[key].as_table().unwrap();
        let (lo, v, hi) = (
            e["ci95_low"].as_float().unwrap(),
            e["value"].as_float().unwrap(),
            e["ci95_high"].as_float().unwrap(),
        );
        assert!(lo <= v && v <= hi, "{key}: {v} outside [{lo}, {hi}]");
    }
    assert!(file["residuals"].as_table().unwrap().len() >= 4);
    // The sheath's loop is not a play of straight edges: the generalized play's free edges
    // explain the runs better than the Prandtl-Ishlinskii model, by the information
    // criterion that selected them, on both axes.
    let last = its.last().unwrap();
    for (axis, (g, pi)) in last.generalized.iter().zip(&last.models).enumerate() {
        let g = g
            .as_ref()
            .unwrap_or_else(|| panic!("axis {axis}: no generalized play\n{}", r.text));
        assert!(
            g.rms < pi.rms,
            "axis {axis}: generalized {} vs PI {} rad",
            g.rms,
            pi.rms
        );
        assert!(loaded.hysteresis[axis].generalized.is_some());
    }
    let line = r
        .text
        .lines()
        .find(|l| l.starts_with("fitted compensator"))
        .unwrap();
    assert!(
        line.contains("AP generalized play (residual") && line.contains("RL generalized play"),
        "{line}"
    );
    // Two runs per axis and iteration in the log, and the band run after the last, each with
    // a start and an end marker.
    let l = Log::read(&log).unwrap();
    assert!(!l.truncated);
    assert_eq!(l.runs.len(), 8 * its.len() + 2);
    // The band run fitted each play's narrowing in the other axis's bend, within its
    // bounds, and its residual is no worse than the play's own band's.
    for (axis, f) in r.outcome.band.iter().enumerate() {
        let f = f.unwrap_or_else(|| panic!("axis {axis}: no band fit\n{}", r.text));
        assert!((0.0..=3.0).contains(&f.narrowing_per_rad2), "{f:?}");
        assert!(f.rms <= f.rms_unscaled && f.samples >= 40, "{f:?}");
        assert_eq!(
            loaded.hysteresis[axis]
                .generalized
                .unwrap()
                .narrowing_per_rad2,
            f.narrowing_per_rad2 as f32
        );
    }
    assert!(l.runs.iter().all(|(_, m)| !m.compensated));
    // Table 1 gains the fitted row, with the keys of the others, and it is not worse than none.
    let json = experiment_json(&dir, Some(&cal), "after");
    let keys = |k: &str| {
        let mut v: Vec<String> = json[k].as_object().unwrap().keys().cloned().collect();
        v.sort();
        v
    };
    assert_eq!(keys("fitted"), keys("no_comp"));
    assert_eq!(keys("comp"), keys("no_comp"));
    let mae = |k: &str| json[k]["angle_mae_deg"].as_f64().unwrap();
    eprintln!(
        "angle MAE: none {:.2}, measured directional {:.2}, fitted {:.2} deg",
        mae("no_comp"),
        mae("comp"),
        mae("fitted")
    );
    assert!(mae("fitted") < mae("no_comp"), "{json}");
    // Without a fitted calibration there is no third row.
    let plain = experiment_json(&dir, None, "before");
    assert!(plain.get("fitted").is_none());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The identified `Kb` is a controller parameter: the stiffness that, with the controller's
/// frictionless tendons, gives the plant's displacement per curvature `a = l0 S + c Kb`. The
/// plant's sheath stretches each tendon by `F c T_tip` instead of `c T_tip` ([`sheath_factor`]:
/// `F` = 2.69 pulled, 0.53 released on the default routing), so each branch of the loop has
/// its own `a` where the whole sheath slips. The identified gain is the envelope play's
/// centre line, the mean of the two branches' angles per displacement, so this test takes the
/// harmonic mean of the pulled and released `a` as its reference; it must be within 5 % of
/// it, and of the plant's own centre line ([`plant_centre_line_gain`], measured on runs
/// without drifts). Frictionless, pulled and mean-`F` figures are printed beside it, and the loop's branch
/// slopes over shares of the amplitude: where the sheath slips only in part (near the
/// reversals and where the pair's other tendon takes over) the slope is not the full slip's,
/// so the plant implies a different single stiffness for each share of the loop a fit
/// weighs. [`on_a_linear_plant_the_identified_stiffness_is_the_closed_form`] checks the
/// identification where the plant implies one.
#[test]
fn the_identified_stiffness_is_what_the_plant_implies() {
    let dir = tmp_dir("calibrate-kb");
    let cal = CatheterParams::default();
    let mut offs = Vec::new();
    for (name, plant) in [
        ("default plant", PlantConfig::default()),
        ("without drifts", without_drifts()),
    ] {
        // Converged, not stopped at the default plan's two iterations.
        let (_, r) = calibrate_plant(&dir, &plant, &["--iterations", "8"]);
        eprintln!(
            "{name}: converged {} after {} iterations",
            r.outcome.converged,
            r.outcome.iterations.len()
        );
        print_branch_slopes(name, &dir.join("cal.mcap"));
        let p = &r.outcome.params;
        let plant_gain = plant_centre_line_gain(&dir, &plant, p);
        for (axis, key) in ["kb_x_nm2", "kb_y_nm2"].iter().enumerate() {
            let want = implied_kb(&plant, &cal, axis, 60f64.to_radians() / 2.0);
            let (up, down) = (
                sheath_factor(&plant, 1, 1.0),
                sheath_factor(&plant, 1, -1.0),
            );
            let (s, c) = host_cli::calibrate::identify::axis_terms(p, axis);
            let a = |kb: f64| p.l0 * s + c * kb;
            let centre = 2.0 / (1.0 / a(want * up) + 1.0 / a(want * down));
            let off = a(p.kb[axis]) / centre - 1.0;
            eprintln!(
                "{name}, {key}: identified {:.4e}; displacement per curvature {:+.1} % against the plant's centre line, {:+.1} % against the full-slip centre line's reference, {:+.1} % frictionless ({want:.4e}), {:+.1} % pulled (F {up:.3}), {:+.1} % mean F ({:.3})",
                p.kb[axis],
                100.0 * (plant_gain[axis] - 1.0),
                100.0 * off,
                100.0 * (a(p.kb[axis]) / a(want) - 1.0),
                100.0 * (a(p.kb[axis]) / a(want * up) - 1.0),
                100.0 * (a(p.kb[axis]) / a(want * 0.5 * (up + down)) - 1.0),
                0.5 * (up + down),
            );
            offs.push((name, key, off, plant_gain[axis] - 1.0));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    for (name, key, off, measured) in offs {
        assert!(
            off.abs() <= 0.05,
            "{name}, {key}: {:+.1} % from the full-slip centre line's reference",
            100.0 * off
        );
        assert!(
            measured.abs() <= 0.05,
            "{name}, {key}: {:+.1} % from the plant's centre line",
            100.0 * measured
        );
    }
}

/// The centre-line gain `[ap, rl]` of the uncompensated runs in the experiment log at `path`:
/// the envelope play ([`host_cli::calibrate::envelope_fit`], the calibration's own estimator
/// of the gain) fitted per axis over that axis's runs, with half-widths up to a quarter of
/// `amplitude` (rad) as calibration allows.
fn centre_line_gains(path: &Path, amplitude: f64) -> [f64; 2] {
    use host_cli::calibrate::pi_fit::AxisRun;
    let logged = host_cli::report::runs_from_log(&Log::read(path).unwrap()).unwrap();
    [0, 1].map(|axis| {
        let runs: Vec<AxisRun> = logged
            .runs
            .iter()
            .filter(|r| !r.compensated && r.axis.index() == axis)
            .map(|r| {
                let t0 = r.desired[0].0;
                let dt = r.desired[1].0 - t0;
                let commanded: Vec<f64> = r.desired.iter().map(|(_, d)| d[axis]).collect();
                let samples = r
                    .tracker
                    .iter()
                    .filter_map(|s| {
                        let k = ((s.time_s - t0) / dt).round();
                        let angles = host_cli::pose::angles_from_quaternion(s.quaternion).ok()?;
                        (k >= 0.0 && (k as usize) < commanded.len())
                            .then(|| (k as usize, angles[axis]))
                    })
                    .collect();
                AxisRun {
                    commanded,
                    dt,
                    samples,
                }
            })
            .collect();
        host_cli::calibrate::envelope_fit::fit(&runs, 0.25 * amplitude)
            .unwrap()
            .model
            .gain
    })
}

/// Out of sample, the identified gain: the default plant without its drifts calibrated once
/// (default plan: 60 degrees at 8 s and 30 at 2 s), then uncompensated runs under that
/// calibration at other periods and amplitudes, and their centre-line gain
/// ([`centre_line_gains`]). The sheath's friction is Coulomb's, so the loop does not depend on
/// the speed: at the calibration's amplitude the gain must be within 5 % of 1 at 4, 16 and
/// 32 s, which the calibration never ran. With every tendon taut the transmission depends
/// little on the amplitude (measured 0.99-1.05 over 30-75 degrees at 8 s, the smaller bend's
/// the higher): within 10 % at 30, 45 and 75 degrees. The table is printed; in CI one period
/// (4 s) and two amplitudes run.
#[test]
fn the_identified_gain_holds_at_other_speeds_and_amplitudes() {
    let dir = tmp_dir("calibrate-gain-oos");
    let (plant_file, _) = calibrate_plant(&dir, &without_drifts(), &[]);
    let cal = dir.join("cal.toml");
    // (period, amplitude): off the calibration's speed at its amplitude, then the amplitudes
    // at one period.
    let (periods, sweep_period, amplitudes): (&[&str], &str, &[&str]) = if long() {
        (&["4", "16", "32"], "8", &["30", "45", "60", "75"])
    } else {
        (&["4"], "4", &["30", "60"])
    };
    let mut cells: Vec<(&str, &str)> = periods.iter().map(|p| (*p, "60")).collect();
    cells.extend(amplitudes.iter().map(|a| (sweep_period, *a)));
    let mut gains = std::collections::BTreeMap::new();
    for &(period, amplitude) in &cells {
        if gains.contains_key(&(period, amplitude)) {
            continue;
        }
        let name = format!("gain-{period}-{amplitude}");
        experiment_json_with(
            &dir,
            Some(&cal),
            &name,
            &[
                "--plant",
                plant_file.to_str().unwrap(),
                "--compensator",
                "none",
                "--trials",
                "2",
                "--period-s",
                period,
                "--amplitude-deg",
                amplitude,
            ],
        );
        let a: f64 = amplitude.parse().unwrap();
        let g = centre_line_gains(&dir.join(format!("{name}.mcap")), a.to_radians());
        eprintln!(
            "{period} s, {amplitude} deg: centre-line gain AP {:.4} RL {:.4}",
            g[0], g[1]
        );
        gains.insert((period, amplitude), g);
    }
    let _ = std::fs::remove_dir_all(&dir);
    for (&(period, amplitude), g) in &gains {
        let band = if amplitude == "60" { 0.05 } else { 0.10 };
        for g in g {
            assert!(
                (g - 1.0).abs() <= band,
                "{period} s, {amplitude} deg: gain {g:.4}"
            );
        }
    }
}

/// Prints the slopes of the loop of each axis's main run (the amplitude's) in the last
/// iteration of the calibration log at `path`: the measured angle per commanded angle on the
/// rising and the falling branch, fitted where the command is within a share of the
/// amplitude, and the peak-to-peak ratio. A loop of two parallel lines gives one slope
/// throughout; the sheath's loop does not.
fn print_branch_slopes(name: &str, path: &Path) {
    let logged = host_cli::report::runs_from_log(&Log::read(path).unwrap()).unwrap();
    let last = &logged.runs[logged.runs.len().saturating_sub(4)..];
    for run in [&last[0], &last[2]] {
        let axis = run.axis.index();
        let samples = host_cli::metrics::align(run).unwrap();
        let xy: Vec<(f64, f64)> = samples
            .iter()
            .map(|s| (s.desired[axis], s.measured[axis]))
            .collect();
        let amplitude = xy.iter().map(|(x, _)| x.abs()).fold(0.0, f64::max);
        let branch_slope = |rising: bool, share: f64| {
            let branch: Vec<(f64, f64)> = xy
                .windows(2)
                .filter(|w| (w[1].0 > w[0].0) == rising && w[1].0.abs() <= share * amplitude)
                .map(|w| w[1])
                .collect();
            slope(&branch)
        };
        let shares: Vec<String> = [0.2, 0.4, 0.6, 0.8, 0.95]
            .iter()
            .map(|f| {
                format!(
                    "{:.2} within {:.0} %",
                    0.5 * (branch_slope(true, *f) + branch_slope(false, *f)),
                    100.0 * f
                )
            })
            .collect();
        let span = |v: &dyn Fn(&(f64, f64)) -> f64| {
            let (lo, hi) = xy
                .iter()
                .map(v)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(x), b.max(x))
                });
            hi - lo
        };
        eprintln!(
            "{name}, {:?} run: branch slope {}; peak to peak {:.2}",
            run.axis,
            shares.join(", "),
            span(&|p| p.1) / span(&|p| p.0)
        );
    }
}

/// The plant where [`implied_kb`] is exact: the default one without friction in its sheaths
/// and lumens, without gravity, stiffening and drifts. Its tracker keeps its noise.
fn linear_plant() -> PlantConfig {
    let mut p = without_drifts();
    p.sheath.friction_coefficient = [0.0; 4];
    p.sheath.coulomb_n = [0.0; 4];
    p.sheath.viscous_n_s_per_m = [0.0; 4];
    p.catheter.lumen_friction_coefficient = [0.0; 4];
    p.catheter.gravity_m_per_s2 = [0.0; 3];
    p.catheter.stiffening_per_rad2 = 0.0;
    p
}

/// Where the plant's bending is linear in the tendon displacements, the stiffness it implies
/// is the closed form of [`implied_kb`] with nothing left to define: calibrated from the
/// paper's defaults, the identified displacement per curvature (the observable) must be
/// within 5 % of it on each axis, the section's length within 1 % and the layout rotation
/// within 0.75 degrees, on the default plant and on each variant that changes the bending
/// section or the tendons (all of them with `ZEROSLACK_LONG_TESTS=1`, Kb -30 % and offsets
/// -20 % otherwise). The closed form holds while every tendon is taut. A variant whose arms
/// are more than 5 % shorter than the controller's held ones bends more per displacement
/// than any positive stiffness explains (20 % shorter: the closed form asks a negative one),
/// and calibration refuses it naming the gain; it is calibrated again from a guess that
/// holds its arms, as a user who measured them would, and must then stay taut and meet the
/// closed form.
#[test]
fn on_a_linear_plant_the_identified_stiffness_is_the_closed_form() {
    let dir = tmp_dir("calibrate-linear");
    let all = variants();
    let mechanical: Vec<&Variant> = all
        .iter()
        .filter(|v| !v.name.contains("friction") && !v.name.contains("routing"))
        .collect();
    let chosen = mechanical
        .into_iter()
        .filter(|v| long() || v.name == "kb -30 %" || v.name == "offsets -20 %");
    let mut failures = Vec::new();
    for v in std::iter::once(None).chain(chosen.map(Some)) {
        let mut plant = linear_plant();
        if let Some(v) = v {
            (v.change)(&mut plant);
        }
        let name = v.map_or("default", |v| v.name);
        let guess = CatheterParams::<4>::default();
        let shorter = arm(plant.catheter.offset_x_mm, plant.catheter.offset_y_mm) * 1e-3
            < 0.95 * arm(guess.dx, guess.dy);
        let first = closed_form_check(&dir, name, &plant, &[]);
        let mut check = match first {
            Ok(check) => check,
            Err(e) if shorter && e.contains("as a stiffness would explain") => {
                eprintln!("{name}: refused from the default arms: {e}");
                ClosedFormCheck {
                    line: format!("{name}: refused: {e}"),
                    meets: false,
                    slack_share: 0.0,
                }
            }
            Err(e) => panic!("{name}: {e}"),
        };
        if shorter && !check.meets {
            // What a user who measured the arms does: start from a guess that holds them.
            let guess = CatheterParams {
                dx: plant.catheter.offset_x_mm.map(|v| v * 1e-3),
                dy: plant.catheter.offset_y_mm.map(|v| v * 1e-3),
                ..CatheterParams::default()
            };
            let file = dir.join("guess.toml");
            let text = host_cli::calibration_file::to_toml(&guess, &Default::default(), "guess");
            std::fs::write(&file, text.unwrap()).unwrap();
            let given = format!("{name}, the arms given");
            check = closed_form_check(
                &dir,
                &given,
                &plant,
                &["--calibration", file.to_str().unwrap()],
            )
            .unwrap_or_else(|e| panic!("{given}: {e}"));
        }
        if !check.meets || check.slack_share > 0.01 {
            failures.push(check.line);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The reference of the seeded variants' stiffness, [`plant_centre_line_gain`], measures the
/// plant's displacement per curvature: where the plant implies one, it reads the closed form.
/// The paper's defaults, uncalibrated, on the linear plant and on it with stiffer tendons:
/// the measured gain within 0.5 % of `a(Kb) / a(implied)`, the controller's displacement per
/// curvature over the plant's (measured: within 0.1 %).
#[test]
fn the_plants_centre_line_reads_the_closed_form_where_there_is_one() {
    let dir = tmp_dir("calibrate-reference");
    // The section's length the plant's, as calibration finds it, so the gain in angle is the
    // gain in curvature.
    let params = CatheterParams::<4> {
        l0: linear_plant().catheter.length_mm * 1e-3,
        ..CatheterParams::default()
    };
    let mut stiff = linear_plant();
    stiff.tendons.axial_stiffness_n = stiff.tendons.axial_stiffness_n.map(|k| 2.0 * k);
    for (name, plant) in [
        ("linear", linear_plant()),
        ("linear, stiffer tendons", stiff),
    ] {
        let measured = plant_centre_line_gain(&dir, &plant, &params);
        for (axis, g) in measured.into_iter().enumerate() {
            let (s, c) = host_cli::calibrate::identify::axis_terms(&params, axis);
            let a = |kb: f64| params.l0 * s + c * kb;
            let want = a(params.kb[axis]) / a(implied_kb(&plant, &params, axis, 0.0));
            eprintln!("{name}, axis {axis}: centre-line gain {g:.4}, closed form {want:.4}");
            assert!(
                (g / want - 1.0).abs() <= 0.005,
                "{name}, axis {axis}: {g} vs {want}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// What [`closed_form_check`] found.
struct ClosedFormCheck {
    /// The figures, for the test's output.
    line: String,
    /// The displacement per curvature within 5 %, the length within 1 % and the rotation within
    /// 0.75 degrees.
    meets: bool,
    /// [`slack_share_of_last_iteration`].
    slack_share: f64,
}

/// The sum of the tendons' distances from the section's axis for offsets `x`, `y`.
fn arm(x: [f64; 4], y: [f64; 4]) -> f64 {
    (0..4).map(|i| x[i].hypot(y[i])).sum::<f64>()
}

/// Calibrates `plant` (four iterations at most, then `extra` flags) and compares what it
/// identified with the closed form of [`implied_kb`], in displacement per curvature (the
/// observable) and in the stiffness, which is a quarter of it on the default plant and so
/// four times as sensitive.
fn closed_form_check(
    dir: &Path,
    name: &str,
    plant: &PlantConfig,
    extra: &[&str],
) -> Result<ClosedFormCheck, String> {
    let mut args = vec!["--iterations", "4"];
    args.extend(extra);
    let r = try_calibrate_plant(dir, plant, &args).map_err(|e| e.message)?;
    let p = &r.outcome.params;
    let rotation = r.outcome.iterations.last().unwrap().next_rotation;
    let (a_off, kb_off): (Vec<f64>, Vec<f64>) = (0..2)
        .map(|axis| {
            let want = implied_kb(plant, p, axis, 0.0);
            let (s, c) = host_cli::calibrate::identify::axis_terms(p, axis);
            let a = |kb: f64| p.l0 * s + c * kb;
            (a(p.kb[axis]) / a(want) - 1.0, p.kb[axis] / want - 1.0)
        })
        .unzip();
    let l0_off = p.l0 / (plant.catheter.length_mm * 1e-3) - 1.0;
    let slack_share = slack_share_of_last_iteration(&dir.join("cal.mcap"), plant);
    let rotation_off = (rotation - layout_rotation(plant)).to_degrees();
    let line = format!(
        "{name}: displacement per curvature {:+.2} % / {:+.2} % (Kb {:+.2} % / {:+.2} %), l0 {:+.2} %, rotation {rotation_off:+.3} deg, after {} iterations; a bending tendon slack {:.1} % of the time",
        100.0 * a_off[0],
        100.0 * a_off[1],
        100.0 * kb_off[0],
        100.0 * kb_off[1],
        100.0 * l0_off,
        r.outcome.iterations.len(),
        100.0 * slack_share
    );
    eprintln!("{line}");
    Ok(ClosedFormCheck {
        meets: a_off.iter().all(|o| o.abs() <= 0.05)
            && l0_off.abs() <= 0.01
            && rotation_off.abs() <= 0.75,
        line,
        slack_share,
    })
}

/// Tension (N) below which a tendon counts as slack: five times the driver's force noise.
const MIN_TAUT_N: f64 = 0.05;

/// The largest share of the board's ticks in which a tendon that bends the run's axis was
/// slack (below [`MIN_TAUT_N`]), over the runs of the last calibration iteration (two per
/// axis) in the log at `path`. A tendon bends an axis where its arm about it in `plant` is
/// at least half the largest.
fn slack_share_of_last_iteration(path: &Path, plant: &PlantConfig) -> f64 {
    use host_cli::log::records::RunPhase;
    let log = Log::read(path).unwrap();
    let starts: Vec<&host_cli::log::records::RunMarker> = log
        .runs
        .iter()
        .filter(|(_, m)| m.phase == RunPhase::Start)
        .map(|(_, m)| m)
        .collect();
    let mut worst: f64 = 0.0;
    for m in &starts[starts.len().saturating_sub(4)..] {
        let arms = match m.axis {
            zeroslack_core::geometry::Axis::Ap => plant.catheter.offset_y_mm,
            zeroslack_core::geometry::Axis::Rl => plant.catheter.offset_x_mm,
        }
        .map(f64::abs);
        let largest = arms.iter().copied().fold(0.0, f64::max);
        let ticks: Vec<&Vec<f64>> = log
            .tendons
            .iter()
            .filter(|(t, _)| (m.eval_start_s..=m.eval_end_s).contains(&(*t as f64 * 1e-9)))
            .map(|(_, r)| &r.tension_n)
            .collect();
        for i in (0..4).filter(|i| arms[*i] >= 0.5 * largest) {
            let slack = ticks.iter().filter(|r| r[i] < MIN_TAUT_N).count();
            worst = worst.max(slack as f64 / ticks.len().max(1) as f64);
        }
    }
    worst
}

/// Rotates `plant`'s tendon layout by `deg` degrees about the section's axis.
fn rotate_layout(plant: &mut PlantConfig, deg: f64) {
    let (s, c) = deg.to_radians().sin_cos();
    let (x, y) = (plant.catheter.offset_x_mm, plant.catheter.offset_y_mm);
    for i in 0..4 {
        plant.catheter.offset_x_mm[i] = c * x[i] - s * y[i];
        plant.catheter.offset_y_mm[i] = s * x[i] + c * y[i];
    }
}

/// Writes `plant` to `dir/plant.toml` and calibrates it from the paper's defaults with the
/// default plan and `extra` flags, into `dir/cal.toml` and `dir/cal.mcap`.
fn calibrate_plant(
    dir: &Path,
    plant: &PlantConfig,
    extra: &[&str],
) -> (std::path::PathBuf, CalibrateReport) {
    let r = try_calibrate_plant(dir, plant, extra).unwrap();
    (dir.join("plant.toml"), r)
}

/// [`calibrate_plant`], with calibration's error instead of a panic.
fn try_calibrate_plant(
    dir: &Path,
    plant: &PlantConfig,
    extra: &[&str],
) -> Result<CalibrateReport, host_cli::error::CliError> {
    let plant_file = write_plant(dir, plant);
    let (cal, log) = (dir.join("cal.toml"), dir.join("cal.mcap"));
    let mut args = vec![
        "--plant",
        plant_file.to_str().unwrap(),
        "--write-calibration",
        cal.to_str().unwrap(),
        "--out",
        log.to_str().unwrap(),
    ];
    args.extend(extra);
    calibrate_full(&args, false, true)
}

/// Writes `plant` to `dir/plant.toml`, returning that path.
fn write_plant(dir: &Path, plant: &PlantConfig) -> std::path::PathBuf {
    let plant_file = dir.join("plant.toml");
    std::fs::write(&plant_file, plant.to_toml().unwrap()).unwrap();
    plant_file
}

/// The calibration runs go along the layout's frame, so the other tendon pair holds still
/// and the coupling measures the rotation alone.
#[test]
fn a_rotated_tendon_layout_is_identified() {
    let dir = tmp_dir("calibrate-rot");
    let mut plant = PlantConfig::default();
    rotate_layout(&mut plant, 15.0);
    let (_, r) = calibrate_plant(&dir, &plant, &["--iterations", "3"]);
    let its = &r.outcome.iterations;
    let first = its.first().unwrap();
    let last = its.last().unwrap();
    // The rotation shows as opposite couplings; the identified rotation removes them. The
    // plant's own layout is rotated by ~0.3 deg from the nominal one already.
    assert!(
        first.ap.coupling > 0.15 && first.rl.coupling < -0.15,
        "{first:?}"
    );
    let found = last.next_rotation.to_degrees();
    eprintln!("rotation: identified {found:.3} deg, plant 15 deg");
    assert!((found - 15.0).abs() < 0.75, "rotation {found} deg");
    let antisym = |i: &calibrate::Iteration| (i.ap.coupling - i.rl.coupling).abs();
    assert!(antisym(last) < 0.1 * antisym(first), "{first:?}\n{last:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The droop is the section's weight: calibration finds it on the axis gravity bends; what
/// stays without gravity is the section's own even kinematics (measured: 30 % of the
/// weight's part on AP, the part that gravity adds); the weight's part doubles with twice the
/// load (measured 1.99 times) and moves to the RL axis when the bench is turned a quarter.
#[test]
fn the_identified_droop_is_the_sections_weight() {
    let droop = |name: &str, gravity: [f64; 3]| {
        let dir = tmp_dir(&format!("calibrate-droop-{name}"));
        let mut plant = PlantConfig::default();
        plant.catheter.gravity_m_per_s2 = gravity;
        let (_, r) = calibrate_plant(&dir, &plant, &["--iterations", "1"]);
        let _ = std::fs::remove_dir_all(&dir);
        let it = r.outcome.iterations.last().unwrap();
        // What the compensator removes is what the summary says it removes.
        let removed = r.outcome.params.hysteresis[0]
            .droop
            .is_some_and(|d| d.quadratic != 0.0);
        let line = r.text.lines().find(|l| l.starts_with("droop: ")).unwrap();
        let ap_part = line.split(", RL per AP^2").next().unwrap();
        let said = if removed {
            "(removed)"
        } else {
            "(not removed)"
        };
        assert!(ap_part.ends_with(said), "{line}");
        // Per degree, the idle axis's offset per squared degree: [RL per AP^2, AP per RL^2].
        let per_deg = [it.droop[0].q.to_radians(), it.droop[1].q.to_radians()];
        eprintln!(
            "gravity {gravity:?}: droop rl per ap^2 {:+.6}, ap per rl^2 {:+.6} /deg",
            per_deg[0], per_deg[1]
        );
        (per_deg, removed)
    };
    let g = PlantConfig::default().catheter.gravity_m_per_s2;
    let ([_, ap], removed) = droop("g", g);
    let ([rl0, ap0], _) = droop("none", [0.0; 3]);
    let ([_, ap2], _) = droop("2g", g.map(|v| 2.0 * v));
    let ([rl_turned, ap_turned], _) = droop("turned", [g[1], g[0], g[2]]);
    // The weight's droop is removed. Without gravity the even part is 0.5 deg at 60, and
    // whether it goes with the linear part (the plant's coupling, which gravity does not
    // make) depends on that coupling.
    assert!(removed, "the weight's droop is not removed");
    let weight = ap - ap0;
    assert!(
        ap > 1e-4 && weight > 1e-4,
        "the weight shows on AP: {ap} ({ap0} without)"
    );
    assert!(ap0.abs() < 0.5 * weight, "without gravity {ap0} vs {ap}");
    let ratio = (ap2 - ap0) / weight;
    assert!(
        (1.5..=2.2).contains(&ratio),
        "twice the load: {ratio:.2} times the droop"
    );
    assert!(
        (rl_turned - rl0).abs() > 0.5 * weight && (ap_turned - ap0).abs() < 0.25 * weight,
        "turned bench: rl {rl_turned} ap {ap_turned} ({rl0}, {ap0} without gravity)"
    );
}

fn long() -> bool {
    std::env::var("ZEROSLACK_LONG_TESTS").is_ok_and(|v| v == "1")
}

/// Whether a test that runs only in long mode is skipped (saying so).
fn skipped_unless_long() -> bool {
    let skip = !long();
    if skip {
        eprintln!("skipped: set ZEROSLACK_LONG_TESTS=1");
    }
    skip
}

/// Out of sample: the default plant calibrated once (its board and wall time printed), then
/// the paper's protocol (3 trials per axis, two cycles) at every period and amplitude of the
/// table, with none, the directional shift of the measured width and the fitted compensator.
/// The fitted one must never be worse than none in angle. Prints the README's table. With
/// `ZEROSLACK_LONG_TESTS=1` only (about 4,300 s of board time).
#[test]
fn out_of_sample_the_fitted_compensator_is_never_worse_than_none() {
    if skipped_unless_long() {
        return;
    }
    let dir = tmp_dir("calibrate-oos");
    let wall = std::time::Instant::now();
    let r = default_calibration(&dir);
    let wall_s = wall.elapsed().as_secs_f64();
    let plan = host_cli::calibrate::CalibrationPlan::from_args(&default_args());
    let band_s = if r.outcome.band.iter().any(Option::is_some) {
        plan.band_s()
    } else {
        0.0
    };
    let trajectory_s = r.outcome.iterations.len() as f64 * plan.iteration_s() + band_s;
    // Board time as the log has it: from the first run's start to the last run's end, and
    // before that the board's engaging and pretension, which every command that starts the
    // board has.
    let log = Log::read(dir.join("cal.mcap")).unwrap();
    let (Some(first), Some(last)) = (log.runs.first(), log.runs.last()) else {
        panic!("no runs in the calibration's log")
    };
    let runs_s = (last.0 - first.0) as f64 * 1e-9;
    let startup_s = first.0 as f64 * 1e-9;
    assert!(runs_s <= 60.0, "{runs_s} s of board time");
    eprintln!(
        "calibration: {} iterations, {runs_s:.2} s of board time from its first run's start to its last run's end ({trajectory_s:.2} of trajectory, {band_s:.2} of them the band run), after {startup_s:.2} s of engaging and pretension; {wall_s:.2} s wall",
        r.outcome.iterations.len()
    );
    let cal = dir.join("cal.toml");
    let mut worse = Vec::new();
    eprintln!(
        "| period | amplitude | angle MAE none / directional / fitted (deg) | position MAE none / directional / fitted (mm) |"
    );
    eprintln!("|---|---|---|---|");
    for period in ["4", "8", "16", "32"] {
        for amplitude in ["30", "60"] {
            let json = experiment_json_with(
                &dir,
                Some(&cal),
                "oos",
                &["--period-s", period, "--amplitude-deg", amplitude],
            );
            let f = |row: &str, key: &str| json[row][key].as_f64().unwrap();
            eprintln!(
                "| {period} s | {amplitude} deg | {:.2} / {:.2} / {:.2} | {:.2} / {:.2} / {:.2} |",
                f("no_comp", "angle_mae_deg"),
                f("comp", "angle_mae_deg"),
                f("fitted", "angle_mae_deg"),
                f("no_comp", "position_mae_mm"),
                f("comp", "position_mae_mm"),
                f("fitted", "position_mae_mm"),
            );
            if f("fitted", "angle_mae_deg") > f("no_comp", "angle_mae_deg") {
                worse.push(format!("{period} s, {amplitude} deg"));
            }
        }
    }
    assert!(worse.is_empty(), "fitted worse than none at {worse:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Calibrates `plant` (default plan) into `dir` and runs the paper's protocol on it with that
/// calibration, or with `stale` where given, logging to `dir/protocol.mcap`: `(none, fitted)`
/// angle MAE (deg) and the fitted row's position MAE (mm).
fn calibrated_protocol(dir: &Path, plant: &PlantConfig, stale: Option<&Path>) -> [f64; 3] {
    let (plant_file, _) = calibrate_plant(dir, plant, &[]);
    let own = dir.join("cal.toml");
    protocol_on(dir, &plant_file, stale.unwrap_or(&own))
}

/// The paper's protocol on the plant file `plant_file` with `calibration`, logging to
/// `dir/protocol.mcap`: `(none, fitted)` angle MAE (deg) and the fitted row's position MAE
/// (mm).
fn protocol_on(dir: &Path, plant_file: &Path, calibration: &Path) -> [f64; 3] {
    let json = experiment_json_with(
        dir,
        Some(calibration),
        "protocol",
        &["--plant", plant_file.to_str().unwrap()],
    );
    let f = |row: &str, key: &str| json[row][key].as_f64().unwrap();
    [
        f("no_comp", "angle_mae_deg"),
        f("fitted", "angle_mae_deg"),
        f("fitted", "position_mae_mm"),
    ]
}

/// The tendons of the default layout's pair that bends `axis` (`ap` or `rl`).
fn pair_of(axis: zeroslack_core::geometry::Axis) -> [usize; 2] {
    match axis {
        zeroslack_core::geometry::Axis::Ap => [1, 3],
        zeroslack_core::geometry::Axis::Rl => [0, 2],
    }
}

/// The force loop of each tendon of a pair, with the tendon's index.
type PairLoops = [Option<(usize, f64)>; 2];

/// Each run of the log at `path`: its middle time (s) and, per tendon of the pair it bends,
/// the force loop, the mean gap in log tension between the tendon's pulling and releasing
/// branches at equal motor setpoint (`metrics::loop_width` of `ln T` against the setpoint,
/// sign turned so that pulling above releasing is positive). A tendon whose whole sheath
/// slips has `T = T_tip exp(+-mu Phi)` on the two branches, a gap of `2 mu Phi`. `None` for a
/// tendon whose setpoint does not sweep its range both ways in one go (the fitted inverse's
/// steps at a reversal break its branches).
fn force_loops(path: &Path) -> Vec<(f64, PairLoops)> {
    let log = Log::read(path).unwrap();
    let tension_at: std::collections::BTreeMap<u64, _> =
        log.tendons.iter().map(|(t, r)| (*t, r)).collect();
    let ns = |s: f64| (s * 1e9) as u64;
    log.runs
        .iter()
        .filter(|(_, m)| m.phase == host_cli::log::records::RunPhase::End)
        .map(|(_, m)| {
            let inside = |t: u64| t >= ns(m.eval_start_s) && t <= ns(m.eval_end_s);
            let loops = pair_of(m.axis).map(|i| {
                // A tendon paid out to its slack counts at 10 mN.
                let (setpoint, log_tension): (Vec<f64>, Vec<f64>) = log
                    .motors
                    .iter()
                    .filter(|(t, _)| inside(*t))
                    .filter_map(|(t, motors)| {
                        let tension = tension_at.get(t)?.tension_n[i];
                        Some((motors.setpoint_mm[i], tension.max(0.01).ln()))
                    })
                    .unzip();
                host_cli::metrics::loop_width(&setpoint, &log_tension)
                    .ok()
                    .map(|gap| (i, -gap.mean))
            });
            (0.5 * (m.eval_start_s + m.eval_end_s), loops)
        })
        .collect()
}

fn correlation(pairs: &[(f64, f64)]) -> f64 {
    let (sxy, sxx, syy) = centred_sums(pairs);
    sxy / (sxx * syy).sqrt()
}

/// The least-squares slope of `y` on `x` over `pairs`.
fn slope(pairs: &[(f64, f64)]) -> f64 {
    let (sxy, sxx, _) = centred_sums(pairs);
    sxy / sxx
}

/// `(sum dx dy, sum dx^2, sum dy^2)` of `pairs` about their means.
fn centred_sums(pairs: &[(f64, f64)]) -> (f64, f64, f64) {
    let n = pairs.len() as f64;
    let (mx, my) = pairs
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    pairs.iter().fold((0.0, 0.0, 0.0), |(a, b, c), (x, y)| {
        (
            a + (x - mx) * (y - my),
            b + (x - mx).powi(2),
            c + (y - my).powi(2),
        )
    })
}

/// The fitted compensator is a model of the friction it was calibrated on. Over twelve seeds
/// of the default plant's drift (each calibrated, then the paper's protocol, whose fitted
/// trials run from 40 to 360 s of plant time), it must keep its 70 % reduction on every one,
/// both calibrated on each seed and calibrated once at the friction's mean (on the plant
/// without drifts), and the latter, the most a compensator calibrated once can know of a
/// drifting friction, must do better over the seeds on average. On the plant without drifts
/// with its sheath's friction 10 % lower or higher, the plant's own calibration must beat the
/// default plant's on each. The board's force loop
/// ([`force_loops`]) must follow the default plant's friction drift over the protocol's
/// trials, which all send the same commands (correlation above 0.5 per tendon); how much it
/// moves with the command alone (the protocol at 30 degrees on the plant without drifts) is
/// printed. Prints the figures of `docs/calibration.md` ("The paper's protocol"). With
/// `ZEROSLACK_LONG_TESTS=1` only (about 90 s in release).
#[test]
fn the_fitted_compensator_holds_the_friction_it_was_calibrated_on() {
    if skipped_unless_long() {
        return;
    }
    let dir = tmp_dir("calibrate-drift");
    let still = |scale: f64| {
        let mut p = without_drifts();
        p.sheath.friction_coefficient = p.sheath.friction_coefficient.map(|mu| mu * scale);
        p
    };
    // Calibrated on the plant without drifts, the compensator holds the friction's mean: the
    // best a compensator calibrated once can know of a drifting friction.
    let nominal = dir.join("nominal.toml");
    let [_, at_nominal, _] = calibrated_protocol(&dir, &still(1.0), None);
    std::fs::copy(dir.join("cal.toml"), &nominal).unwrap();
    eprintln!("without drifts: fitted {at_nominal:.2} deg on the plant it was calibrated on");
    let mean_loop = |log: &Path| {
        let loops: Vec<f64> = force_loops(log)
            .into_iter()
            .flat_map(|(_, loops)| loops.into_iter().flatten().map(|(_, w)| w))
            .collect();
        loops.iter().sum::<f64>() / loops.len() as f64
    };
    let at_60 = mean_loop(&dir.join("protocol.mcap"));
    let mut reductions = Vec::new();
    let mut followed = Vec::new();
    let mut own_and_mean = Vec::new();
    eprintln!(
        "| drift seed | angle MAE none / fitted (deg) | fitted position MAE (mm) | fitted at the friction's mean (deg / mm) |"
    );
    eprintln!("|---|---|---|---|");
    for seed in 1..=12 {
        let mut plant = PlantConfig::default();
        plant.drift.seed = seed;
        let at_mean = protocol_on(&dir, &write_plant(&dir, &plant), &nominal);
        let [none, fitted, position] = calibrated_protocol(&dir, &plant, None);
        eprintln!(
            "| {seed} | {none:.2} / {fitted:.2} | {position:.2} | {:.2} / {:.2} |",
            at_mean[1], at_mean[2]
        );
        own_and_mean.push((fitted, at_mean[1]));
        reductions.push((seed, "its own", 1.0 - fitted / none));
        reductions.push((seed, "the mean's", 1.0 - at_mean[1] / at_mean[0]));
        if seed == PlantConfig::default().drift.seed {
            // The plant's friction multiplier of each tendon at a run's middle, the wear left
            // out (the tendon's travel is the plant's).
            let d = &plant.drift;
            let mut drift = firmware_sim::plant::drift::Drift::new(
                d.friction_rms,
                d.stiffness_rms,
                d.time_constant_s,
                0.0,
                d.seed,
            );
            let mut per_tendon: [Vec<(f64, f64)>; 4] = Default::default();
            for (t, loops) in force_loops(&dir.join("protocol.mcap")) {
                let multiplier = drift.scales(t).0;
                for (i, w) in loops.into_iter().flatten() {
                    per_tendon[i].push((w, multiplier.get(i).unwrap()));
                }
            }
            for (i, pairs) in per_tendon.iter().enumerate() {
                let (lo, hi) = pairs.iter().fold((f64::INFINITY, 0f64), |(a, b), (w, _)| {
                    (a.min(*w), b.max(*w))
                });
                let r = correlation(pairs);
                eprintln!(
                    "tendon {i}: force loop {lo:.2}-{hi:.2} over the protocol's {} runs, correlation {r:.2} with the friction multiplier",
                    pairs.len()
                );
                followed.push((i, r));
            }
        }
    }
    let mean = |v: &mut dyn Iterator<Item = f64>| v.sum::<f64>() / 12.0;
    let (own_mean, at_mean_mean) = (
        mean(&mut own_and_mean.iter().map(|p| p.0)),
        mean(&mut own_and_mean.iter().map(|p| p.1)),
    );
    let at_mean_best = own_and_mean
        .iter()
        .map(|p| p.1)
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "fitted angle MAE over the seeds: mean {own_mean:.2} deg calibrated on each, {at_mean_mean:.2} at the friction's mean (best {at_mean_best:.2})"
    );
    // The same plant and friction under another command: the protocol at 30 degrees.
    write_plant(&dir, &still(1.0));
    experiment_json_with(
        &dir,
        Some(&nominal),
        "protocol",
        &[
            "--plant",
            dir.join("plant.toml").to_str().unwrap(),
            "--amplitude-deg",
            "30",
        ],
    );
    let at_30 = mean_loop(&dir.join("protocol.mcap"));
    eprintln!(
        "without drifts: mean force loop {at_60:.2} at 60 degrees, {at_30:.2} at 30 ({:+.1} %)",
        100.0 * (at_30 / at_60 - 1.0)
    );
    let mut stale_worse = Vec::new();
    for scale in [0.9, 1.1] {
        let [_, own, _] = calibrated_protocol(&dir, &still(scale), None);
        let [_, stale, _] = calibrated_protocol(&dir, &still(scale), Some(&nominal));
        eprintln!(
            "sheath friction x{scale}: fitted {own:.2} deg calibrated on it, {stale:.2} deg calibrated at x1"
        );
        stale_worse.push((scale, own < stale));
    }
    let _ = std::fs::remove_dir_all(&dir);
    for (seed, calibration, r) in reductions {
        assert!(
            r >= 0.7,
            "drift seed {seed}, {calibration} calibration: {:.0} % reduction",
            100.0 * r
        );
    }
    assert!(
        at_mean_mean < own_mean,
        "calibrated at the friction's mean {at_mean_mean:.2} deg, on each seed {own_mean:.2}"
    );
    for (scale, ok) in stale_worse {
        assert!(
            ok,
            "friction x{scale}: the stale calibration did as well as the plant's own"
        );
    }
    for (i, r) in followed {
        assert!(r > 0.5, "tendon {i}: force loop correlation {r:.2}");
    }
}

/// A seeded plant variant: its name and how it differs from the default plant.
struct Variant {
    name: &'static str,
    change: fn(&mut PlantConfig),
    /// The experiment's amplitude (deg) where the paper's 60 is past what the motors can
    /// pull through the variant's friction.
    amplitude_deg: Option<&'static str>,
}

/// The plant variants the calibration must handle as a user's own catheter: each parameter
/// family the issue names, one change per variant.
fn variants() -> Vec<Variant> {
    fn scale_offsets(p: &mut PlantConfig, f: f64) {
        p.catheter.offset_x_mm = p.catheter.offset_x_mm.map(|v| v * f);
        p.catheter.offset_y_mm = p.catheter.offset_y_mm.map(|v| v * f);
    }
    vec![
        Variant {
            name: "kb +30 %",
            change: |p| p.catheter.kb_nm2 = p.catheter.kb_nm2.map(|v| v * 1.3),
            amplitude_deg: None,
        },
        Variant {
            name: "kb -30 %",
            change: |p| p.catheter.kb_nm2 = p.catheter.kb_nm2.map(|v| v * 0.7),
            amplitude_deg: None,
        },
        Variant {
            name: "offsets +20 %",
            change: |p| scale_offsets(p, 1.2),
            amplitude_deg: None,
        },
        Variant {
            name: "offsets -20 %",
            change: |p| scale_offsets(p, 0.8),
            amplitude_deg: None,
        },
        Variant {
            name: "layout rotated 15 deg",
            change: |p| rotate_layout(p, 15.0),
            amplitude_deg: None,
        },
        Variant {
            name: "low friction",
            change: |p| {
                p.sheath.friction_coefficient = p.sheath.friction_coefficient.map(|v| v * 0.7)
            },
            amplitude_deg: None,
        },
        Variant {
            name: "high friction",
            change: |p| {
                p.sheath.friction_coefficient = p.sheath.friction_coefficient.map(|v| v * 1.3)
            },
            amplitude_deg: Some("40"),
        },
        Variant {
            name: "softer tendons",
            change: |p| p.tendons.axial_stiffness_n = p.tendons.axial_stiffness_n.map(|v| v * 0.5),
            amplitude_deg: None,
        },
        Variant {
            name: "one U-turn routing",
            change: |p| {
                let piece = |length_mm, bend_deg, toward_deg| firmware_sim::plant::routing::Piece {
                    length_mm,
                    bend_deg,
                    toward_deg,
                };
                if let Some(r) = p.shaft.routing.first_mut() {
                    r.pieces = vec![
                        piece(300.0, 0.0, 0.0),
                        piece(320.0, 180.0, 45.0),
                        piece(180.0, 0.0, 0.0),
                    ];
                }
            },
            amplitude_deg: None,
        },
    ]
}

/// The mean rotation (rad) of `plant`'s tendon layout from the nominal one (tendon `i` at
/// `i` quarter turns from +x).
fn layout_rotation(plant: &PlantConfig) -> f64 {
    let (mut s, mut c) = (0.0, 0.0);
    for i in 0..4 {
        let nominal = i as f64 * std::f64::consts::FRAC_PI_2;
        let a = plant.catheter.offset_y_mm[i].atan2(plant.catheter.offset_x_mm[i]) - nominal;
        s += a.sin();
        c += a.cos();
    }
    s.atan2(c)
}

/// What one variant gave: the identified parameters against the plant's, and Table 1.
struct VariantResult {
    line: String,
    reduction_pct: f64,
    l0_error: f64,
    /// Identified minus the plant's layout rotation (rad).
    rotation_error: f64,
    fitted_not_worse: bool,
    /// The plant's centre-line gain `[ap, rl]` under the calibration ([`plant_centre_line_gain`]).
    plant_gain: [f64; 2],
}

/// The centre-line gain `[ap, rl]` ([`centre_line_gains`]) of `plant` without its drifts under
/// the identified parameters `params`, uncompensated at the calibration's amplitude and
/// period (60 deg, 8 s): the plant's own displacement per curvature `a_p` on the
/// calibration's measure of the loop, against the identified `a`, is `a / a_p = gain`. With
/// the sheath's friction the plant implies no single stiffness (the branches' slopes change
/// over the loop), so this is the one the calibration's model of the loop defines, read from
/// runs it never saw on a plant whose friction holds still. The hysteresis models are left
/// out, so no fitted run (whose inverse can ask more than the motors give at 60 deg on the
/// high friction) precedes the second trial.
fn plant_centre_line_gain(dir: &Path, plant: &PlantConfig, params: &CatheterParams<4>) -> [f64; 2] {
    let mut still = plant.clone();
    common::drifts_off(&mut still);
    let file = dir.join("still.toml");
    std::fs::write(&file, still.to_toml().unwrap()).unwrap();
    let cal = dir.join("still-cal.toml");
    let bare = CatheterParams {
        hysteresis: Default::default(),
        ..*params
    };
    let text = host_cli::calibration_file::to_toml(&bare, &Default::default(), "identified");
    std::fs::write(&cal, text.unwrap()).unwrap();
    experiment_json_with(
        dir,
        Some(&cal),
        "still",
        &[
            "--plant",
            file.to_str().unwrap(),
            "--compensator",
            "none",
            "--trials",
            "2",
        ],
    );
    centre_line_gains(&dir.join("still.mcap"), 60f64.to_radians())
}

/// Calibrates `variant` from the paper's defaults (the default plan) and runs `protocol`
/// with the calibration.
fn run_variant(dir: &Path, variant: &Variant, protocol: &[&str]) -> VariantResult {
    let mut plant = PlantConfig::default();
    (variant.change)(&mut plant);
    let (plant_file, r) = calibrate_plant(dir, &plant, &[]);
    let cal = dir.join("cal.toml");
    let p = &r.outcome.params;
    let last = r.outcome.iterations.last().unwrap();
    let l0 = plant.catheter.length_mm * 1e-3;
    // The identified stiffness against the plant's, in displacement per curvature `a`, the
    // observable: first the plant's own centre line, measured on runs without drifts; then
    // the full-slip closed form, with the sheath's stretch taken as the centre line between
    // the pulled and released branches (the harmonic mean of their `a`, the reference of
    // `the_identified_stiffness_is_what_the_plant_implies`) and as the mean transmission.
    let plant_gain = plant_centre_line_gain(dir, &plant, p);
    let (up, down) = (
        sheath_factor(&plant, 1, 1.0),
        sheath_factor(&plant, 1, -1.0),
    );
    let columns: Vec<[String; 3]> = (0..2)
        .map(|axis| {
            let implied = |f: f64| implied_kb_through(&plant, p, axis, 60f64.to_radians() / 2.0, f);
            let (s, c) = host_cli::calibrate::identify::axis_terms(p, axis);
            let a = |kb: f64| p.l0 * s + c * kb;
            let g = plant_gain[axis];
            let mean = a(implied(0.5 * (up + down)));
            let centre = 2.0 / (1.0 / a(implied(up)) + 1.0 / a(implied(down)));
            [
                format!("{:.3e}", p.kb[axis]),
                format!(
                    "{:+.1} % ({:.3e})",
                    100.0 * (g - 1.0),
                    (a(p.kb[axis]) / g - p.l0 * s) / c
                ),
                format!(
                    "{:+.1} % ({:+.1} %)",
                    100.0 * (a(p.kb[axis]) / centre - 1.0),
                    100.0 * (a(p.kb[axis]) / mean - 1.0)
                ),
            ]
        })
        .collect();
    let mut args = vec!["--plant", plant_file.to_str().unwrap()];
    args.extend(protocol);
    if let Some(a) = variant.amplitude_deg {
        args.extend(["--amplitude-deg", a]);
    }
    let json = match try_experiment_json(dir, Some(&cal), "variant", &args) {
        Ok(j) => j,
        Err(e) => {
            let line = format!(
                "| {} | the experiment failed: {} |",
                variant.name, e.message
            );
            eprintln!("{line}");
            return VariantResult {
                line,
                reduction_pct: f64::NAN,
                l0_error: (p.l0 / l0 - 1.0).abs(),
                rotation_error: last.next_rotation - layout_rotation(&plant),
                fitted_not_worse: false,
                plant_gain,
            };
        }
    };
    let mae = |k: &str| json[k]["angle_mae_deg"].as_f64().unwrap();
    let reduction_pct = 100.0 * (1.0 - mae("fitted") / mae("no_comp"));
    let line = format!(
        "| {} | {:.2} / {:.2} | {} / {} | {} / {} | {} / {} | {:+.2} / {:+.2} | {:.1} | {:.2} / {:.2} / {:.2} | {:.0} % |",
        variant.name,
        p.l0 * 1e3,
        l0 * 1e3,
        columns[0][0],
        columns[1][0],
        columns[0][1],
        columns[1][1],
        columns[0][2],
        columns[1][2],
        last.next_rotation.to_degrees(),
        layout_rotation(&plant).to_degrees(),
        json["hysteresis_width_deg"].as_f64().unwrap_or(f64::NAN),
        mae("no_comp"),
        mae("comp"),
        mae("fitted"),
        reduction_pct,
    );
    eprintln!("{line}");
    VariantResult {
        line,
        reduction_pct,
        l0_error: (p.l0 / l0 - 1.0).abs(),
        rotation_error: last.next_rotation - layout_rotation(&plant),
        fitted_not_worse: mae("fitted") <= mae("no_comp"),
        plant_gain,
    }
}

const VARIANT_HEADER: &str = "| variant | l0 found / plant (mm) | Kb x / y found (N m^2) | its `a` vs the plant's centre line, x / y (the Kb that gives it) | vs the full-slip centre line (mean transmission) | rotation found / plant (deg) | loop (deg) | angle MAE none / directional / fitted (deg) | fitted vs none |";

/// Every seeded plant variant (`ZEROSLACK_LONG_TESTS=1`; otherwise the first alone, on a
/// short protocol), each calibrated from scratch: the section length within 5 % of the
/// plant's, the layout rotation within 0.75 degrees (5 % of the rotated variant's), and the
/// fitted compensator never worse than none in angle and, on the paper's protocol, at least
/// 70 % better. The identified displacement per curvature within 5 % of the plant's centre
/// line ([`plant_centre_line_gain`]) on both axes: on every variant run, but with all nine on
/// at least eight, the count, as a calibration stopped within its 10 % settling band
/// while the friction drifts can land a little past 5 %. Prints the README's table.
#[test]
fn seeded_variants_are_identified_and_compensated() {
    let dir = tmp_dir("calibrate-variants");
    let all = variants();
    let (chosen, protocol): (&[Variant], Vec<&str>) = if long() {
        (&all, vec![])
    } else {
        let mut p = vec!["--trials", "1", "--cycles", "1", "--amplitude-deg", "45"];
        p.extend(SHORT);
        (&all[..1], p)
    };
    eprintln!("{VARIANT_HEADER}\n|---|---|---|---|---|---|---|---|---|");
    // `ZEROSLACK_VARIANT=NAME` runs that variant alone; each keeps its files in its own
    // directory until the test passes.
    let only = std::env::var("ZEROSLACK_VARIANT").ok();
    let results: Vec<VariantResult> = chosen
        .iter()
        .enumerate()
        .filter(|(_, v)| only.as_deref().is_none_or(|n| n == v.name))
        .map(|(i, v)| {
            let d = dir.join(format!("variant-{i}"));
            std::fs::create_dir_all(&d).unwrap();
            run_variant(&d, v, &protocol)
        })
        .collect();
    let met = results.iter().filter(|r| r.reduction_pct >= 70.0).count();
    eprintln!(
        "fitted at least 70 % better than none on {met} of {}",
        results.len()
    );
    let kb_met = results
        .iter()
        .filter(|r| r.plant_gain.iter().all(|g| (g - 1.0).abs() <= 0.05))
        .count();
    eprintln!(
        "displacement per curvature within 5 % of the plant's centre line on {kb_met} of {}",
        results.len()
    );
    let allowed = if results.len() == all.len() { 1 } else { 0 };
    assert!(
        kb_met + allowed >= results.len(),
        "{kb_met} of {} within 5 % of the plant's centre line",
        results.len()
    );
    for r in &results {
        assert!(r.l0_error < 0.05, "{}", r.line);
        // 5 % of the rotated variant's 15 degrees.
        assert!(r.rotation_error.abs() < 0.75f64.to_radians(), "{}", r.line);
        assert!(r.fitted_not_worse, "{}", r.line);
        if long() {
            assert!(r.reduction_pct >= 70.0, "{}", r.line);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without `--iterations` the loop goes on past its second iteration while an axis's
/// measured gain is more than 10 % from 1, up to four, and stops once both are within: from
/// a guess four times too stiff (each step changes Kb by a factor of 2 at most) it takes a
/// third; from the paper's defaults two. With `--iterations 2` the stiff guess stops at two.
#[test]
fn the_default_plan_iterates_until_the_measured_gain_is_within_10_percent() {
    let dir = tmp_dir("calibrate-settled");
    let default = CatheterParams::<4>::default();
    let stiff = CatheterParams {
        kb: default.kb.map(|k| 4.0 * k),
        ..default
    };
    let guess = dir.join("stiff.toml");
    let text = host_cli::calibration_file::to_toml(&stiff, &Default::default(), "guess");
    std::fs::write(&guess, text.unwrap()).unwrap();
    let from_stiff = ["--calibration", guess.to_str().unwrap()];
    let gains = |r: &CalibrateReport| -> Vec<[f64; 2]> {
        r.outcome
            .iterations
            .iter()
            .map(|it| {
                [0, 1].map(|a| calibrate::axis_gain(&it.models[a], it.envelopes[a].as_ref()).0)
            })
            .collect()
    };
    let settled = |g: &[f64; 2]| g.iter().all(|g| (g - 1.0).abs() <= calibrate::SETTLED_GAIN);
    let plant = PlantConfig::default();
    let (_, r) = calibrate_plant(&dir, &plant, &from_stiff);
    let g = gains(&r);
    eprintln!("from a guess 4 x too stiff: gains per iteration {g:.4?}");
    assert!(
        g.len() >= 3 && g.len() <= 4,
        "{} iterations: {g:?}",
        g.len()
    );
    assert!(g[1..g.len() - 1].iter().all(|g| !settled(g)), "{g:?}");
    assert!(settled(&g[g.len() - 1]) || g.len() == 4, "{g:?}");
    assert!(r.outcome.gain_settled || r.outcome.converged || g.len() == 4);
    let (_, r) = calibrate_plant(
        &dir,
        &plant,
        &[&from_stiff[..], &["--iterations", "2"]].concat(),
    );
    assert_eq!(r.outcome.iterations.len(), 2);
    assert!(!r.outcome.gain_settled);
    let (_, r) = calibrate_plant(&dir, &plant, &[]);
    let g = gains(&r);
    eprintln!("default plant: gains per iteration {g:.4?}");
    assert_eq!(g.len(), 2, "{g:?}");
    assert!(r.outcome.gain_settled && settled(&g[1]), "{g:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The default options of `zeroslack calibrate`.
fn default_args() -> host_cli::cli::CalibrateArgs {
    let cli = Cli::try_parse_from(["zeroslack", "calibrate", "--write-calibration", "x"]).unwrap();
    let Sub::Calibrate(a) = cli.command else {
        panic!()
    };
    a
}

/// The nominal calibration with a two-play model per axis of unit static gain, as
/// `zeroslack calibrate` writes it.
fn fitted_calibration(dir: &Path) -> std::path::PathBuf {
    let mut p = CatheterParams::<4>::default();
    let mut thresholds_rad = [0.0; zeroslack_core::hysteresis::MAX_PLAYS];
    let mut weights = thresholds_rad;
    thresholds_rad[..2].copy_from_slice(&[2f64.to_radians(), 4f64.to_radians()]);
    weights[..2].copy_from_slice(&[0.4, 0.4]);
    let m = zeroslack_core::hysteresis::PiModel {
        offset_rad: 0.0,
        linear: 0.2,
        thresholds_rad,
        weights,
        count: 2,
        rate_lag_s: 0.0,
    };
    m.validate().unwrap();
    // The backlash of the same loop, 2.4 deg each way (the file holds both or neither).
    let b = zeroslack_core::hysteresis::Backlash {
        rising_rad: 2.4f32.to_radians(),
        falling_rad: 2.4f32.to_radians(),
    };
    for h in p.hysteresis.iter_mut() {
        h.model = Some(m);
        h.backlash = Some(b);
    }
    let path = dir.join("fitted.toml");
    let text = host_cli::calibration_file::to_toml(&p, &Default::default(), "test").unwrap();
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn the_report_gives_the_fitted_runs_their_own_row() {
    let dir = tmp_dir("calibrate-report");
    let cal = fitted_calibration(&dir);
    let json = experiment_json(&dir, Some(&cal), "fitted");
    let report = host_cli::report::compute(&dir.join("fitted.mcap")).unwrap();
    assert_eq!(report.logged.fitted.len(), 2);
    assert_eq!(report.logged.runs.len(), 4);
    let t = &report.table;
    let fitted = t.fitted.expect("a fitted row");
    for (row, key) in [(t.no_comp, "no_comp"), (t.comp, "comp"), (fitted, "fitted")] {
        let want = json[key]["angle_mae_deg"].as_f64().unwrap();
        assert!(
            (row.angle_mae_deg - want).abs() < 1e-3,
            "{key}: {row:?} {json}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stream_runs_the_fitted_compensator_and_refuses_it_without_a_model() {
    let dir = tmp_dir("calibrate-stream");
    let cal = fitted_calibration(&dir);
    let traj = dir.join("bend.csv");
    std::fs::write(&traj, "t_s,ap_deg,rl_deg\n0,0,0\n2,40,0\n3,40,0\n5,0,0\n").unwrap();
    let out = dir.join("stream.mcap");
    let stream = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_zeroslack"))
            .arg("stream")
            .arg(&traj)
            .args(["--compensator", "fitted", "--no-progress", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let o = stream(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--compensator fitted"));
    assert!(!out.exists());
    let o = stream(&["--calibration", cal.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let l = Log::read(&out).unwrap();
    assert!(!l.truncated);
    assert_eq!(l.states.last().unwrap().1.state, "holding");
    // The inverse of `w0 x + 0.4 (x -+ 2 deg) + 0.4 (x -+ 4 deg)` once both plays engage:
    // the command leads the desired angle by 2.4 deg rising and lags it by 2.4 deg falling.
    let lead = |lo: f64, hi: f64, rising: bool| {
        let d: Vec<f64> = l
            .targets
            .windows(2)
            .filter(|w| {
                let (a, b) = (w[0].1.desired_ap_deg, w[1].1.desired_ap_deg);
                (lo..hi).contains(&b) && (b > a) == rising && (b - a).abs() > 1e-6
            })
            .map(|w| w[1].1.commanded_ap_deg - w[1].1.desired_ap_deg)
            .collect();
        assert!(!d.is_empty());
        d.iter().sum::<f64>() / d.len() as f64
    };
    let (up, down) = (lead(10.0, 35.0, true), lead(5.0, 30.0, false));
    assert!((up - 2.4).abs() < 0.1, "rising lead {up} deg");
    assert!((down + 2.4).abs() < 0.1, "falling lead {down} deg");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ctrl_c_stops_the_board_finishes_the_log_and_writes_nothing() {
    let dir = tmp_dir("calibrate-stop");
    let cal = dir.join("cal.toml");
    let log = dir.join("cal.mcap");
    let e = calibrate_with(
        &[
            "--write-calibration",
            cal.to_str().unwrap(),
            "--out",
            log.to_str().unwrap(),
        ],
        true,
    )
    .unwrap_err();
    assert_eq!(e.code, 1);
    assert!(e.message.contains("interrupted"), "{}", e.message);
    assert!(!cal.exists());
    let l = Log::read(&log).unwrap();
    assert!(!l.truncated);
    assert!(
        l.states.iter().any(|(_, s)| s.state == "stopped"),
        "the board was not stopped"
    );
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["cal.mcap".to_owned()]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unwritable_calibration_path_exits_2_before_any_motion() {
    let dir = tmp_dir("calibrate-bad");
    let log = dir.join("never.mcap");
    for bad in [
        dir.join("no-such-dir").join("cal.toml"),
        Path::new("/proc/zeroslack-cal.toml").to_path_buf(),
        dir.to_path_buf(),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_zeroslack"))
            .args(["calibrate", "--write-calibration"])
            .arg(&bad)
            .arg("--out")
            .arg(&log)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{}: {stderr}", bad.display());
        assert!(stderr.contains("--write-calibration"), "{stderr}");
        assert!(out.stdout.is_empty());
        assert!(!log.exists(), "a log was written for {}", bad.display());
    }
    // The flag is required.
    let out = Command::new(env!("CARGO_BIN_EXE_zeroslack"))
        .arg("calibrate")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--write-calibration"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The mean of `p_measured - p_arc` over the tracker samples of `runs` whose measured bend is
/// within `max_bend` (rad) of straight (all with `INFINITY`), `p_arc` the constant-curvature
/// tip at the measured tip direction on the run's `l0` (m), and the count.
fn off_the_arc(runs: &[host_cli::metrics::Run], max_bend: f64) -> ([f64; 3], usize) {
    let (mut sum, mut n) = ([0.0; 3], 0);
    for r in runs {
        let at: std::collections::HashMap<u64, [f64; 3]> = r
            .tracker
            .iter()
            .map(|s| (s.time_s.to_bits(), s.position_m))
            .collect();
        for s in host_cli::metrics::align(r).unwrap() {
            if s.measured[0].hypot(s.measured[1]) > max_bend {
                continue;
            }
            let arc = host_cli::pose::model_tip(s.measured, r.l0)
                .unwrap()
                .position;
            let measured = at[&s.t_s.to_bits()];
            for k in 0..3 {
                sum[k] += measured[k] - arc[k];
            }
            n += 1;
        }
    }
    (sum.map(|v| v / n.max(1) as f64), n)
}

/// The pooled position MAE (mm) of `runs`, their errors measured against the arc alone when
/// `arc_only`, else against each run's kinematics.
fn position_mae_mm(runs: &[host_cli::metrics::Run], arc_only: bool) -> f64 {
    let (mut sum, mut n) = (0.0, 0.0);
    for r in runs {
        let mut r = r.clone();
        if arc_only {
            r.tip_offset_m = [0.0; 3];
        }
        let e = host_cli::metrics::evaluate(&r).unwrap();
        let k = e.samples.len() as f64;
        sum += e.position.mae * k;
        n += k;
    }
    1e3 * sum / n
}

/// The constant-curvature arc alone cannot place the tip: under its weight, with the tip's
/// direction held (the droop compensated), a cantilever of weight `w` per length and tip
/// load `F` bends by `kappa(s) = kappa_t - (w (L - s)^2 / 2 + F (L - s)) / EI`, and its tip
/// sits `(w L^4 / 24 + F L^3 / 12) / EI` below the arc of the same tip angle (small
/// deflection); the plant's per-step model, whose segments balance at their midpoints
/// (`SEGMENTS`), gives the midpoint rule of it, `sum (w x_j^2 / 2 + F x_j) (x_j - L / 2) h /
/// EI` at `x_j = (j + 1/2) h` from the tip (15/16 of it with 4 segments). On the default plant
/// without drifts, calibrated, then tracking the paper's sinusoids (one trial: none,
/// directional, fitted):
/// - the tip's mean offset from the arc at its measured direction, within 10 degrees of
///   straight, is that along gravity (-y) within 5 %, and under 0.1 mm across it;
/// - the offset calibration identified (its mean over the bends of the calibration's runs)
///   is the experiment's within 0.1 mm on every axis, out of sample (the sag is smaller in a
///   larger bend, and the calibration's runs at half the amplitude spend more of their time
///   near straight: measured 0.04 mm apart);
/// - with it in the model tip, the fitted runs' position MAE is at least 20 % below the
///   arc's alone.
///
/// With gravity off the offsets are under 0.1 mm and the MAE moves by less than 2 %.
#[test]
fn the_tip_sags_below_the_arc_by_the_cantilevers_closed_form_and_calibration_finds_it() {
    let dir = tmp_dir("calibrate-sag");
    let mut level = without_drifts();
    level.catheter.gravity_m_per_s2 = [0.0; 3];
    for (name, plant) in [("gravity", without_drifts()), ("no gravity", level)] {
        let (plant_file, r) = calibrate_plant(&dir, &plant, &[]);
        let identified = r.outcome.iterations.last().unwrap().tip_offset.0;
        experiment_json_with(
            &dir,
            Some(&dir.join("cal.toml")),
            "sag",
            &["--plant", plant_file.to_str().unwrap(), "--trials", "1"],
        );
        let logged =
            host_cli::report::runs_from_log(&Log::read(dir.join("sag.mcap")).unwrap()).unwrap();
        let every: Vec<_> = logged.runs.iter().chain(&logged.fitted).cloned().collect();
        let (near, n) = off_the_arc(&every, 10f64.to_radians());
        let (all, _) = off_the_arc(&every, f64::INFINITY);
        let c = &plant.catheter;
        let g = -c.gravity_m_per_s2[1];
        let (l, ei) = (c.length_mm * 1e-3, c.kb_nm2[0]);
        let w = c.mass_per_length_g_per_m * 1e-3 * g;
        let f = c.tip_mass_g * 1e-3 * g;
        let exact = (w * l.powi(4) / 24.0 + f * l.powi(3) / 12.0) / ei;
        let segments = firmware_sim::plant::catheter::SEGMENTS;
        let h = l / segments as f64;
        let sag = (0..segments)
            .map(|j| {
                let x = (j as f64 + 0.5) * h;
                (w * x * x / 2.0 + f * x) * (x - l / 2.0) * h / ei
            })
            .sum::<f64>();
        let (with, arc) = (
            position_mae_mm(&logged.fitted, false),
            position_mae_mm(&logged.fitted, true),
        );
        let mm = |v: [f64; 3]| {
            format!(
                "[{:+.3}, {:+.3}, {:+.3}] mm",
                1e3 * v[0],
                1e3 * v[1],
                1e3 * v[2]
            )
        };
        eprintln!(
            "{name}: tip off the arc within 10 deg of straight {} over {n} samples (closed form {:+.3} mm along gravity, the plant's segments {:+.3}); over every bend {}, identified {}; fitted position MAE {with:.3} mm, {arc:.3} against the arc alone",
            mm(near),
            -1e3 * exact,
            -1e3 * sag,
            mm(all),
            mm(identified),
        );
        assert!(n > 100, "{name}: {n} samples near straight");
        assert!(near[0].hypot(near[2]) < 1e-4, "{name}: {near:?}");
        for k in 0..3 {
            assert!(
                (identified[k] - all[k]).abs() < 1e-4,
                "{name}: identified {identified:?}, measured {all:?}"
            );
        }
        if g > 0.0 {
            assert!(
                ((-near[1]) / sag - 1.0).abs() <= 0.05,
                "{name}: {near:?} against {sag}"
            );
            assert!(with <= 0.8 * arc, "{name}: {with} against {arc}");
        } else {
            assert!(near[1].abs() < 1e-4, "{name}: {near:?}");
            assert!(identified.iter().all(|v| v.abs() < 1e-4), "{identified:?}");
            assert!(
                (with / arc - 1.0).abs() < 0.02,
                "{name}: {with} against {arc}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
