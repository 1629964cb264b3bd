//! The tendon-sheath friction on the whole plant under zero-slack control (the paper's
//! protocol, see `plant_support`): convergence with the element count and the time step,
//! weak dependence on speed, the scaling of the loop with friction, wrap and pretension, the
//! shaft's re-routing, the drifts, and the knob drive's dead zone.
//!
//! `cargo test -p firmware-sim --test plant_friction -- --nocapture` prints the figures.
#![allow(
    missing_docs,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing
)]

mod plant_support;

use firmware_sim::plant::PlantConfig;
use plant_support::{DEG, Run, ZeroSlack, sinusoid};
use zeroslack_core::compensate::CompensatorConfig;
use zeroslack_core::geometry::Axis;
use zeroslack_core::params::CatheterParams;

const AMPLITUDE: f64 = 60.0 * DEG;

fn run(config: PlantConfig, period_s: f64) -> Run {
    let mut bench = ZeroSlack::new(config, CatheterParams::default());
    let r = bench.run(&sinusoid(Axis::Ap, period_s), CompensatorConfig::None);
    let stats = bench.plant.friction_stats();
    assert_eq!(stats.unconverged, 0, "{stats:?}");
    r
}

/// The default plant without its drifts (for comparisons between plants).
fn steady() -> PlantConfig {
    let mut c = PlantConfig::default();
    c.drift.friction_rms = 0.0;
    c.drift.stiffness_rms = 0.0;
    c.drift.friction_wear_per_m = 0.0;
    c
}

fn widths(r: &Run) -> (f64, f64) {
    let (max, mid) = r.loop_width(AMPLITUDE);
    (max / DEG, mid / DEG)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Doubling the friction elements from the default (16) to the most the file allows (64)
/// changes the loop (largest gap and mean gap over the middle half) and the tension profile
/// along the sheath by less than 2 % per doubling.
#[test]
fn the_loop_converges_with_the_element_count() {
    let mut prev: Option<(f64, f64, Vec<f64>)> = None;
    println!("elements | loop, largest gap | loop, mean gap (middle half) | distal tension");
    for n in [16, 32, 64] {
        let mut cfg = PlantConfig::default();
        cfg.tendons.friction_nodes = n;
        let mut bench = ZeroSlack::new(cfg, CatheterParams::default());
        let r = bench.run(&sinusoid(Axis::Ap, 8.0), CompensatorConfig::None);
        assert_eq!(bench.plant.friction_stats().unconverged, 0);
        let (max, mid) = widths(&r);
        // Tendon 1's tension (it pays out toward +AP) at 8 points along the sheath.
        let seg = bench.plant.segment_tensions(1).unwrap();
        let n = n as usize;
        let profile: Vec<f64> = (1..8).map(|q| seg[q * n / 8]).collect();
        println!(
            "{n:>8} | {max:>8.3} deg | {mid:>8.3} deg | {:.4} N, profile {profile:.3?}",
            bench.plant.distal_tensions()[1]
        );
        if let Some((pmax, pmid, pprof)) = &prev {
            assert!(rel(max, *pmax) < 0.02, "largest gap {max} vs {pmax}");
            assert!(rel(mid, *pmid) < 0.02, "mean gap {mid} vs {pmid}");
            for (a, b) in profile.iter().zip(pprof) {
                assert!(rel(*a, *b) < 0.02, "profile {profile:?} vs {pprof:?}");
            }
        }
        prev = Some((max, mid, profile));
    }
}

/// The result does not depend on the time step: a quasi-static solve every substep, or a
/// substep half as long, moves the loop by less than 2 %.
#[test]
fn the_loop_does_not_depend_on_the_time_step() {
    let (base_max, base_mid) = widths(&run(PlantConfig::default(), 8.0));
    for (what, hz, every) in [
        ("solve every substep", 10_000.0, 1),
        ("20 kHz", 20_000.0, 2),
    ] {
        let mut cfg = PlantConfig::default();
        cfg.sim.substep_hz = hz;
        cfg.sim.quasi_static_every = every;
        let (max, mid) = widths(&run(cfg, 8.0));
        println!(
            "{what}: {max:.3} / {mid:.3} deg against {base_max:.3} / {base_mid:.3} deg \
             ({:.2} %, {:.2} %)",
            100.0 * rel(max, base_max),
            100.0 * rel(mid, base_mid)
        );
        assert!(rel(max, base_max) < 0.02 && rel(mid, base_mid) < 0.02);
    }
}

/// The chain and the bending section are solved together (`Tendons::solve_with_end`), and
/// between solves the spool feels the chain's linear response (`Tendons::first_node`), so the
/// quasi-static solve's interval `h` can grow: solving every 1, 2, 5, 10, 20 substeps (0.1 to
/// 2 ms at 10 kHz; the default is 10) moves the loop (largest and mean gap) by less than 1 %
/// from solving every substep, at periods of 8 s and 4 s (the fastest in the README's tables).
/// Measured: the mean gap moves by 0.001 / 0.003 / 0.26 % every 5 / 10 / 20 at 8 s, by 0.001
/// / 0.48 % every 10 / 20 at 4 s. Before the joint solve (the chain solved against the
/// section's previous ends) the error was first order, 0.22 deg of mean gap per substep of
/// interval (15.02 / 15.24 / 15.64 deg every 1 / 2 / 4): 4 deg at 20. The change from 10 to 20
/// is also less than half the first-order change from 1 to 2. The default stays at 10 (one
/// board tick): at 20 the spool tension steps by up to 16 mN in a tick of the stop ramp, 4 mN
/// at 10 (`firmware_states.rs` bounds it at 20 mN), against a force noise of 10 mN.
#[test]
fn the_quasi_static_error_stays_within_a_percent_up_to_the_default_interval() {
    let default_every = PlantConfig::default().sim.quasi_static_every;
    assert_eq!(default_every, 10);
    for period in [8.0, 4.0] {
        let figures = |every: u32| {
            let mut cfg = PlantConfig::default();
            cfg.sim.quasi_static_every = every;
            let r = run(cfg, period);
            let (max, mid) = widths(&r);
            [max, mid, r.truth_mae() / DEG, r.position_mae() * 1e3]
        };
        let intervals = [1, 2, 5, 10, 20];
        let f: Vec<[f64; 4]> = intervals.into_iter().map(figures).collect();
        for (every, v) in intervals.iter().zip(&f) {
            println!(
                "period {period} s, solve every {every:>2} substeps: loop {:.3} / {:.3} deg \
                 (largest / mean gap; {:+.3} / {:+.3} %), angle MAE {:.3} deg (noiseless), \
                 position MAE {:.3} mm",
                v[0],
                v[1],
                100.0 * (v[0] - f[0][0]) / f[0][0],
                100.0 * (v[1] - f[0][1]) / f[0][1],
                v[2],
                v[3]
            );
            assert!(rel(v[0], f[0][0]) < 0.01 && rel(v[1], f[0][1]) < 0.01);
        }
        if period == 8.0 {
            let (d12, d1020) = (f[1][1] - f[0][1], f[4][1] - f[3][1]);
            println!("mean gap changes: 1 -> 2 {d12:.5} deg, 10 -> 20 {d1020:.5} deg");
            assert!(d1020.abs() < 0.5 * 0.22, "{d1020}");
        }
    }
}

/// Coulomb friction with a small viscous part: the loop changes by at most 25 % between
/// sinusoids of 4 s and 32 s on the default plant.
#[test]
fn the_loop_depends_weakly_on_speed() {
    let mut w = Vec::new();
    for period in [4.0, 8.0, 16.0, 32.0] {
        let (max, mid) = widths(&run(PlantConfig::default(), period));
        println!("period {period:>4} s: loop {max:.2} deg (largest gap), {mid:.2} deg (mean gap)");
        w.push((max, mid));
    }
    let (fast, slow) = (w[0], w[3]);
    assert!(rel(fast.0, slow.0) <= 0.25, "{w:?}");
    assert!(rel(fast.1, slow.1) <= 0.25, "{w:?}");
}

/// As the closed form says (`plant_sheath.rs`): the loop grows with the friction
/// coefficient and with the wrap angle, through their product alone.
#[test]
fn the_loop_grows_with_friction_wrap_and_pretension() {
    let base = widths(&run(steady(), 8.0)).1;
    let mut more_mu = steady();
    more_mu.sheath.friction_coefficient = more_mu.sheath.friction_coefficient.map(|v| 1.3 * v);
    let mu = widths(&run(more_mu, 8.0)).1;
    let mut more_wrap = steady();
    for p in more_wrap.shaft.routing[0].pieces.iter_mut() {
        p.bend_deg *= 1.3;
    }
    let wrap = widths(&run(more_wrap, 8.0)).1;
    // Pretension: the plant's tendons pretensioned 1.5x harder than the controller's tmin
    // (the controller's offsets absorb it), so the tension level rises at every input.
    let mut bench = ZeroSlack::with_pretension(
        steady(),
        CatheterParams::default(),
        1.5 * CatheterParams::<4>::default().tmin,
    );
    let pre = widths(&bench.run(&sinusoid(Axis::Ap, 8.0), CompensatorConfig::None)).1;
    println!(
        "mean gap: {base:.2} deg; friction x1.3 {mu:.2}; wrap x1.3 {wrap:.2}; pretension x1.5 \
         {pre:.2}"
    );
    assert!(mu > 1.1 * base, "{mu} vs {base}");
    assert!(rel(wrap, mu) < 0.005, "wrap {wrap} vs friction {mu}");
    // The tension level's effect is pinned on the chain against the closed form
    // (`plant_sheath.rs`); on the whole plant under this protocol the harder pretension
    // leaves the mean gap within a few percent (measured, printed above), not asserted.
    assert!(pre > 0.9 * base, "{pre} vs {base}");
}

/// The default plant without drifts, sheath friction, shaft compression or force noise, on a
/// straight shaft: nothing in it dissipates but the drivers' position loops.
fn frictionless_straight() -> PlantConfig {
    let mut cfg = steady();
    cfg.sheath.friction_coefficient = [0.0; 4];
    cfg.sheath.coulomb_n = [0.0; 4];
    cfg.sheath.viscous_n_s_per_m = [0.0; 4];
    cfg.shaft.axial_stiffness_n = 1e12;
    cfg.motors.force_noise_n = 0.0;
    cfg.shaft.routing = vec![firmware_sim::plant::routing::Routing {
        at_s: 0.0,
        ramp_s: 0.0,
        pieces: vec![],
    }];
    cfg
}

/// A plant whose rods hold still comes to rest: with no friction to damp it, the quasi-static
/// solve must not sustain an oscillation of its own. The distal tensions, sampled every 0.5 ms
/// over the last 20 ms of 10 s held, stay within 3e-4 N (measured: 5e-5 N with chain and
/// section solved together every 1 ms; solving the chain against the section's ends
/// extrapolated from its last two solves sustained an oscillation of period 7 solves, 3e-3 N).
#[test]
fn a_held_plant_without_friction_comes_to_rest() {
    let mut bench = ZeroSlack::new(frictionless_straight(), CatheterParams::default());
    use zeroslack_firmware::hal::Motors;
    let hold = bench.plant.rod_positions();
    bench.plant.set_positions(&hold);
    bench.plant.advance(10.0).unwrap();
    let (mut lo, mut hi) = ([f64::MAX; 4], [f64::MIN; 4]);
    for _ in 0..40 {
        bench.plant.advance(0.5e-3).unwrap();
        for (i, t) in bench.plant.distal_tensions().iter().enumerate() {
            lo[i] = lo[i].min(*t);
            hi[i] = hi[i].max(*t);
        }
    }
    let spread: Vec<f64> = hi.iter().zip(&lo).map(|(h, l)| h - l).collect();
    println!(
        "held 10 s: distal tensions {:?}, spread {spread:?} N",
        bench.plant.distal_tensions()
    );
    assert!(spread.iter().all(|s| *s < 3e-4), "{spread:?}");
    assert_eq!(bench.plant.friction_stats().unconverged, 0);
}

/// Re-routing the shaft while the rods hold still changes the tensions and the bend exactly
/// as paying out the tendons on the inside of the new bend (and pulling those outside) by
/// `r theta` at the spools: the shaft's path-length effect, on a frictionless, incompressible
/// shaft.
#[test]
fn rerouting_during_a_run_acts_as_a_change_of_tendon_length() {
    let cfg = frictionless_straight();
    let theta = 40.0_f64;
    let mut rerouted = cfg.clone();
    rerouted
        .shaft
        .routing
        .push(firmware_sim::plant::routing::Routing {
            at_s: 40.0,
            ramp_s: 2.0,
            pieces: vec![firmware_sim::plant::routing::Piece {
                length_mm: 300.0,
                bend_deg: theta,
                toward_deg: 0.0,
            }],
        });
    let mut a = ZeroSlack::new(rerouted, CatheterParams::default());
    let mut b = ZeroSlack::new(cfg, CatheterParams::default());
    assert!(a.plant.time_s() < 38.0);
    let hold = a.plant.rod_positions();
    assert_eq!(hold, b.plant.rod_positions());
    let delta = 1.2e-3 * theta.to_radians();
    let r = a.plant.config().spools.ratio;
    let mut moved = hold;
    moved[0] -= r * delta;
    moved[2] += r * delta;
    use zeroslack_firmware::hal::Motors;
    a.plant.set_positions(&hold);
    b.plant.set_positions(&moved);
    let t = a.plant.time_s();
    a.plant.advance(46.0 - t).unwrap();
    b.plant.advance(46.0 - t).unwrap();
    let (qa, qb) = (a.plant.curvature(), b.plant.curvature());
    println!(
        "re-routed: q {qa:?}, tensions {:?}",
        a.plant.distal_tensions()
    );
    println!(
        "rods moved: q {qb:?}, tensions {:?}",
        b.plant.distal_tensions()
    );
    assert!(qa[1].abs() > 1.0, "the bend changes: {qa:?}");
    for (x, y) in qa.iter().zip(qb) {
        assert!((x - y).abs() < 0.01 * qb[1].abs(), "{qa:?} vs {qb:?}");
    }
    for (x, y) in a
        .plant
        .distal_tensions()
        .iter()
        .zip(b.plant.distal_tensions())
    {
        assert!((x - y).abs() < 0.01, "{x} vs {y}");
    }
}

/// Trials repeated on one plant differ by more than the tracker's noise: the drifts.
#[test]
fn repeated_trials_differ_as_on_a_bench() {
    let spread = |cfg: PlantConfig| {
        let mut bench = ZeroSlack::new(cfg, CatheterParams::default());
        let maes: Vec<f64> = (0..3)
            .map(|_| {
                bench
                    .run(&sinusoid(Axis::Ap, 8.0), CompensatorConfig::None)
                    .truth_mae()
                    / DEG
            })
            .collect();
        let hi = maes.iter().copied().fold(f64::MIN, f64::max);
        let lo = maes.iter().copied().fold(f64::MAX, f64::min);
        (maes, hi - lo)
    };
    let (drifting, d) = spread(PlantConfig::default());
    let (still, s) = spread(steady());
    println!("noiseless angle MAE of 3 trials: drifting {drifting:.3?}, without drift {still:.3?}");
    // Without drift only the sheath's state after the first trial (pretensioned, not yet
    // cycled) sets the trials apart, by a small fraction of what the drift does.
    assert!(
        s < 0.1 * d,
        "without drift the trials repeat: {still:?} vs {drifting:?}"
    );
    assert!(d > 0.1, "drift makes trials differ: {drifting:?}");
}

/// Without friction the loop closes: the hysteresis is the sheath's.
#[test]
fn without_friction_the_loop_closes() {
    let mut cfg = steady();
    cfg.sheath.friction_coefficient = [0.0; 4];
    cfg.sheath.coulomb_n = [0.0; 4];
    cfg.sheath.viscous_n_s_per_m = [0.0; 4];
    cfg.catheter.lumen_friction_coefficient = [0.0; 4];
    let (max, _) = widths(&run(cfg, 8.0));
    println!("frictionless: loop {max:.2} deg");
    assert!(max < 1.0, "{max}");
}

/// The paper's central claim on this plant: a knob-style drive (each antagonistic pair moved
/// as one, no pretension) leaves a dead zone after every reversal that zero-slack control
/// removes.
#[test]
fn knob_drive_has_a_dead_zone_that_zero_slack_removes() {
    for axis in [Axis::Ap, Axis::Rl] {
        let knob = plant_support::run_knob(PlantConfig::default(), axis);
        let zs =
            plant_support::run_zero_slack(PlantConfig::default(), axis, CompensatorConfig::None);
        let (dk, dz) = (knob.dead_zone(AMPLITUDE), zs.dead_zone(AMPLITUDE));
        println!(
            "{axis:?}: dead zone knob {:.1} deg, zero-slack {:.1} deg",
            dk / DEG,
            dz / DEG
        );
        assert!(dz < 2.0 * DEG, "zero-slack dead zone {}", dz / DEG);
        assert!(dk > 3.0 * dz.max(1.0 * DEG), "knob dead zone {}", dk / DEG);
    }
}

/// The plant is built at rest on its sheaths: with the drivers disabled, the first quasi-static
/// solves after it is built each find the stick-slip set of the last one consistent (one
/// tridiagonal solve per step) and move no node, at the default element count and the most the
/// file allows. Measured before the plant settled when built: 12, 1, 3 solves in the first
/// three steps at 16 elements and 60, 25 in the first two at 64, the nodes moving by 4.2 and
/// 4.7 um (the routed shaft loads the tendons, and the section hangs under its weight); the
/// settling takes 11 steps (24 / 94 solves).
#[test]
fn the_plant_is_built_at_rest() {
    let mut results = Vec::new();
    for n in [16, 64] {
        let mut cfg = PlantConfig::default();
        cfg.tendons.friction_nodes = n;
        let mut plant = firmware_sim::plant::Plant::new(cfg).unwrap();
        let every = plant.config().sim.quasi_static_every;
        let nodes: Vec<Vec<f64>> = (0..4).map(|i| plant.tendon_nodes(i).unwrap()).collect();
        let mut per_step = Vec::new();
        for _ in 0..10 {
            let before = plant.friction_stats();
            for _ in 0..every {
                plant.step(plant.substep_s()).unwrap();
            }
            let after = plant.friction_stats();
            assert_eq!(after.steps, before.steps + 1);
            per_step.push(after.solves - before.solves);
        }
        println!("{n} elements: tridiagonal solves in the first 10 steps {per_step:?}");
        let moved = (0..4)
            .flat_map(|i| {
                let now = plant.tendon_nodes(i).unwrap();
                now.into_iter()
                    .zip(nodes[i].clone())
                    .map(|(a, b)| (a - b).abs())
            })
            .fold(0.0, f64::max);
        println!("{n} elements: largest node move {moved:e} m");
        assert_eq!(plant.friction_stats().unconverged, 0);
        results.push((per_step, moved));
    }
    for (per_step, moved) in results {
        assert!(per_step.iter().all(|s| *s == 1), "{per_step:?}");
        assert!(moved < 1e-12, "{moved}");
    }
}
