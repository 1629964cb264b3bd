//! The paper's premise on the plant: under zero-slack drive no tendon goes slack, at the tip
//! (its distal segment, what pulls on the bending section) as well as at the spool. The board
//! sees only the spool side, and a tendon pulled through its sheath keeps only `exp(-mu Phi)`
//! of that tension at the tip (the capstan equation, `Phi` the routing's total wrap); the
//! plant's own distal tensions say what the section feels.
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
/// [`MIN_TAUT_N`] while the paper's sinusoid (60 deg, 8 s) ran on `axis` under `cal`, and
/// the least distal tension (N) of any tendon.
fn slack_at_the_tip(cal: CatheterParams<4>, axis: Axis) -> ([f64; 4], f64) {
    let fw = FirmwareConfig::default();
    let sim = Simulator::new(PlantConfig::default(), cal, fw).unwrap();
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
fn the_default_minimum_keeps_every_tendon_taut_at_the_tip_and_one_below_the_capstans_does_not() {
    let plant = PlantConfig::default();
    let wrap = plant.shaft.routing.first().map_or(0.0, |r| r.total_wrap());
    let mu = plant.sheath.friction_coefficient;
    let capstan = (mu.iter().sum::<f64>() / 4.0 * wrap).exp();
    let default = CatheterParams::<4>::default();
    println!(
        "capstan factor exp(mu Phi) {capstan:.2} (mu {mu:?}, Phi {:.0} deg): the default \
         {} N at the spool is {:.2} N at the tip",
        wrap.to_degrees(),
        default.tmin,
        default.tmin / capstan
    );
    // The bound a tendon pulled through the sheath keeps at the tip is what the section
    // feels; a spool-side minimum of what the tip should keep leaves nothing there.
    let below = CatheterParams {
        tmin: default.tmin / capstan,
        ..default
    };
    for axis in [Axis::Ap, Axis::Rl] {
        let (shares, least) = slack_at_the_tip(default, axis);
        println!(
            "{axis:?} sinusoid, tmin {} N: % of ticks slack at the tip {:?}, least tip-side \
             tension {least:.3} N",
            default.tmin,
            percent(shares)
        );
        assert!(shares.iter().all(|s| *s == 0.0), "{axis:?}: {shares:?}");
        assert!(least >= MIN_TAUT_N, "{axis:?}: {least} N");
        let (shares, least) = slack_at_the_tip(below, axis);
        println!(
            "{axis:?} sinusoid, tmin {:.2} N: % of ticks slack at the tip {:?}, least {least:.3} N",
            below.tmin,
            percent(shares)
        );
        // The pair that does not bend is the one the bend's compression unloads.
        let idle = match axis {
            Axis::Ap => [0, 2],
            Axis::Rl => [1, 3],
        };
        assert!(
            idle.iter().any(|&i| shares[i] > 0.5),
            "{axis:?}: {shares:?}"
        );
    }
}
