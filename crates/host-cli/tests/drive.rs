//! `zeroslack experiment --drive knob` end to end through the binary: the same protocol with
//! the conventional knob-style drive, its own Table 1 rows, and the dead zone after each
//! reversal, which the knob drive's slack causes and zero-slack control removes (the paper's
//! central claim, measured, not pinned to a figure); `zeroslack report` recovers the drive and
//! the dead zone from the log.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

mod common;

use std::path::Path;

use common::{tmp_dir, zeroslack};
use zeroslack_core::params::CatheterParams;

/// The default plant's slack at magnetic contact (mm), `[tendons] slack_mm`.
const SLACK_MM: [f64; 4] = [0.35, 0.25, 0.45, 0.30];

fn experiment(dir: &Path, drive: &str, plant: Option<&Path>) -> (serde_json::Value, String) {
    let name = match plant {
        Some(p) => format!("{drive}-{}", p.file_stem().unwrap().to_str().unwrap()),
        None => drive.to_owned(),
    };
    let log = dir.join(format!("{name}.mcap"));
    let json = dir.join(format!("{name}.json"));
    let plant_args = plant.map_or_else(Vec::new, |p| vec!["--plant", p.to_str().unwrap()]);
    let mut args = vec![
        "experiment",
        "--drive",
        drive,
        "--trials",
        "1",
        "--axes",
        "ap",
        "--period-s",
        "4",
        "--cycles",
        "2",
        "--ease-s",
        "1",
        "--no-progress",
        "--out",
        log.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ];
    args.extend(plant_args);
    let out = zeroslack(&args);
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(
        out.status.success(),
        "{drive}: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    (v, stdout)
}

/// The knob drive moves tendon `i` by `d_i . theta` per input angle `theta` (`d_i` the
/// calibration's moment arm, `|d|` for the AP pair) with no pretension: on the way through
/// straight the released tendon goes slack before its antagonist has taken up its own slack
/// at contact, so the bend stands still over an input span of `(s_a + s_b) / |d|` on top of
/// the friction backlash that both drives show. So the knob drive's dead zone exceeds
/// zero-slack control's (the backlash alone) by at least that span less a quarter (the tendons
/// stretch and the arms differ from the plant's), and adding `ds` to every tendon's slack adds
/// `2 ds / |d|`, within 30 % (the peak bend and tension shrink with it).
#[test]
fn the_knob_drive_shows_the_dead_zone_that_zero_slack_control_removes() {
    let dir = tmp_dir("drive");
    let (zs, zs_text) = experiment(&dir, "zero-slack", None);
    let (knob, knob_text) = experiment(&dir, "knob", None);
    assert_eq!(zs["drive"], "zero-slack");
    assert_eq!(knob["drive"], "knob");
    // The knob drive's rows carry its name; zero-slack's are the paper's rows.
    assert!(
        knob_text.contains("\nknob no comp.") && knob_text.contains("\nknob comp."),
        "{knob_text}"
    );
    assert!(
        zs_text.contains("\nno comp.") && !zs_text.contains("knob"),
        "{zs_text}"
    );
    for text in [&zs_text, &knob_text] {
        assert!(text.contains("Dead zone after each reversal ("), "{text}");
    }

    // The same knob drive with more slack at contact on every tendon.
    let more_mm = 0.3;
    let slack: Vec<String> = SLACK_MM
        .iter()
        .map(|s| format!("{}", s + more_mm))
        .collect();
    let plant = dir.join("slack.toml");
    std::fs::write(
        &plant,
        format!("[tendons]\nslack_mm = [{}]\n", slack.join(", ")),
    )
    .unwrap();
    let (slacker, _) = experiment(&dir, "knob", Some(&plant));

    let dead = |v: &serde_json::Value| v["dead_zone_deg"].as_f64().unwrap();
    let arm_ap = CatheterParams::<4>::default()
        .moment_arms()
        .iter()
        .map(|d| d[0].abs())
        .fold(0.0, f64::max);
    let pair_deg = ((SLACK_MM[1] + SLACK_MM[3]) * 1e-3 / arm_ap).to_degrees();
    let growth_deg = (2.0 * more_mm * 1e-3 / arm_ap).to_degrees();
    eprintln!(
        "dead zone without compensation: zero-slack {:.2} deg, knob {:.2} deg (slack span \
         {pair_deg:.1}), knob with {more_mm} mm more slack {:.2} deg (expected +{growth_deg:.1})",
        dead(&zs),
        dead(&knob),
        dead(&slacker)
    );
    assert!(
        dead(&knob) - dead(&zs) > 0.75 * pair_deg,
        "knob {} vs zero-slack {}: slack span {pair_deg}",
        dead(&knob),
        dead(&zs)
    );
    let grew = dead(&slacker) - dead(&knob);
    assert!(
        (grew - growth_deg).abs() < 0.3 * growth_deg,
        "grew by {grew} deg, expected {growth_deg}"
    );
    for run in knob["runs"].as_array().unwrap() {
        assert!(run["dead_zone_deg"].is_number(), "{run}");
    }

    // The report of the knob log says the same, from the log alone.
    let log = dir.join("knob.mcap");
    let json = dir.join("report.json");
    let out = zeroslack(&[
        "report",
        log.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("knob no comp.") && text.contains("(knob drive;"),
        "{text}"
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(r["drive"], "knob");
    // The log rounds angles to 1e-4 deg.
    assert!(
        (dead(&r) - dead(&knob)).abs() < 1e-2,
        "{} vs {}",
        dead(&r),
        dead(&knob)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
