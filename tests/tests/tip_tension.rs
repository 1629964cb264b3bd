//! The paper's premise on the plant: under zero-slack drive no tendon goes slack, at the tip
//! (its distal segment, what pulls on the bending section) as well as at the spool. The board
//! sees only the spool side; the plant's own distal tensions say what the section feels.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use firmware_sim::plant::PlantConfig;
use firmware_sim::sim::Simulator;
use host_cli::board::{Board, InProcess};
use host_cli::experiment::{Plan, per_tick, prepare};
use zeroslack_core::geometry::Axis;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardState, DriveMode};
use zeroslack_firmware::FirmwareConfig;

/// Tension (N) below which a tendon counts as slack: five times the driver's force noise.
const MIN_TAUT_N: f64 = 0.05;

/// Share of the board's ticks, per tendon, in which the plant's distal tension was below
/// [`MIN_TAUT_N`] while the paper's sinusoid (60 deg, 8 s) ran on `axis`, on `plant` under
/// the paper's default calibration, and the least distal tension (N) of any tendon.
fn slack_at_the_tip(plant: PlantConfig, axis: Axis) -> [f64; 4] {
    slack_at_the_tip_with(plant, CatheterParams::<4>::default(), axis).0
}

/// [`slack_at_the_tip`] under the calibration `cal`, with the least distal tension (N).
fn slack_at_the_tip_with(
    plant: PlantConfig,
    cal: CatheterParams<4>,
    axis: Axis,
) -> ([f64; 4], f64) {
    let fw = FirmwareConfig::default();
    let sim = Simulator::new(plant, cal, fw).unwrap();
    let mut b = Board::connect(InProcess::new(sim)).unwrap();
    prepare(&mut b, &cal, DriveMode::ZeroSlack).unwrap();
    let plan = Plan::default();
    let targets = per_tick(&plan.sinusoid(axis).unwrap(), b.tick_hz());
    let lead = b.stream_lead(plan.lead_ticks);
    let (mut ticks, mut slack, mut least) = (0usize, [0usize; 4], f64::INFINITY);
    b.stream(&targets, lead, |b| {
        b.inbox.telemetry.clear();
        b.inbox.events.clear();
        ticks += 1;
        for (s, t) in slack
            .iter_mut()
            .zip(b.transport().sim().plant().distal_tensions())
        {
            *s += usize::from(t < MIN_TAUT_N);
            least = least.min(t);
        }
        true
    })
    .unwrap();
    b.wait_for(BoardState::Holding, 5_000).unwrap();
    (slack.map(|s| s as f64 / ticks.max(1) as f64), least)
}

fn percent(shares: [f64; 4]) -> [f64; 4] {
    shares.map(|s| (1000.0 * s).round() / 10.0)
}

#[test]
#[ignore = "measured, not yet fixed: on the default plant under the paper's defaults the idle \
            pair's tip-side tension is below 0.05 N for 91 % of an AP sinusoid, and the lower AP \
            tendon's for all of an RL one; without gravity the idle pair's for 93-96 % of either; \
            with a rigid section and shaft 60-65 % of the AP one. The 0.5 N minimum stretches a \
            tendon by 0.08 mm, less than the path that the section's compression, its droop and \
            what the controller's model leaves out take from the idle pair"]
fn no_tendon_goes_slack_at_the_tip_during_the_papers_sinusoid() {
    let mut rigid = PlantConfig::default();
    rigid.catheter.axial_stiffness_n = 1e9;
    rigid.shaft.axial_stiffness_n = 1e12;
    let mut worst: f64 = 0.0;
    for axis in [Axis::Ap, Axis::Rl] {
        let shares = slack_at_the_tip(PlantConfig::default(), axis);
        let rigid_shares = slack_at_the_tip(rigid.clone(), axis);
        let mut weightless = PlantConfig::default();
        weightless.catheter.gravity_m_per_s2 = [0.0; 3];
        let weightless_shares = slack_at_the_tip(weightless, axis);
        println!(
            "{axis:?} sinusoid: % of ticks with a tendon's tip-side tension below {MIN_TAUT_N} N: \
             {:?}; with a rigid section and shaft {:?}; without gravity {:?}",
            percent(shares),
            percent(rigid_shares),
            percent(weightless_shares)
        );
        worst = shares.iter().copied().fold(worst, f64::max);
    }
    assert!(
        worst <= 0.01,
        "a tendon was slack at the tip {:.1} % of a run",
        100.0 * worst
    );
}

#[test]
fn a_minimum_raised_by_the_sheaths_capstan_factor_keeps_every_tendon_taut_at_the_tip() {
    // The board holds the spool side at tmin or above; a tendon pulled through the sheath
    // keeps `exp(-mu Phi)` of that at its far end (the capstan equation, Phi the routing's
    // total wrap). Raised by the worst tendon's factor, the bound holds at the tip as well.
    let plant = PlantConfig::default();
    let wrap = plant.shaft.routing.first().map_or(0.0, |r| r.total_wrap());
    let factor = plant
        .sheath
        .friction_coefficient
        .iter()
        .map(|mu| (mu * wrap).exp())
        .fold(1.0, f64::max);
    let mut cal = CatheterParams::<4>::default();
    let tip_min = cal.tmin;
    cal.tmin = tip_min * factor;
    for axis in [Axis::Ap, Axis::Rl] {
        let (shares, least) = slack_at_the_tip_with(plant.clone(), cal, axis);
        println!(
            "{axis:?} sinusoid, tmin {tip_min} N x {factor:.2} = {:.2} N at the spool: % of \
             ticks slack at the tip {:?}, least tip-side tension {least:.3} N",
            cal.tmin,
            percent(shares)
        );
        assert!(shares.iter().all(|s| *s == 0.0), "{axis:?}: {shares:?}");
        assert!(least >= MIN_TAUT_N, "{axis:?}: {least} N");
    }
}
