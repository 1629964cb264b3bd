//! The plant file: the default text, unknown keys and bad values.
#![allow(
    missing_docs,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use firmware_sim::plant::{Plant, PlantConfig, PlantConfigError, default_toml};

fn err(text: &str) -> String {
    PlantConfig::from_toml_str(text, "plant.toml")
        .expect_err("must be refused")
        .to_string()
}

#[test]
fn default_file_parses_to_the_default() {
    let cfg = PlantConfig::from_toml_str(default_toml(), "default").unwrap();
    assert_eq!(cfg, PlantConfig::default());
    // And the serialised default parses back to itself.
    let text = PlantConfig::default().to_toml().unwrap();
    assert_eq!(
        PlantConfig::from_toml_str(&text, "x").unwrap(),
        PlantConfig::default()
    );
}

#[test]
fn default_file_marks_estimates_and_documents_every_key() {
    let text = default_toml();
    for key in [
        "force_continuous_n = 3.6  # estimate",
        "force_peak_n = 10.0  # estimate",
        "speed_max_m_per_s = 1.8  # estimate",
        "stroke_mm = 80.0\n",
        "ratio = 3.0\n",
    ] {
        assert!(text.contains(key), "missing `{key}`");
    }
    // Every key line is preceded by a comment line or carries one.
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        if line.contains(" = ") && !line.starts_with('#') {
            let prev = lines[..i]
                .iter()
                .rev()
                .find(|l| !l.trim().is_empty())
                .unwrap();
            assert!(
                prev.starts_with('#') || line.contains('#') || lines[i - 1].contains(" = "),
                "undocumented key: {line}"
            );
        }
    }
}

#[test]
fn empty_and_partial_files_take_defaults() {
    assert_eq!(
        PlantConfig::from_toml_str("", "e").unwrap(),
        PlantConfig::default()
    );
    let cfg = PlantConfig::from_toml_str("[motors]\nforce_peak_n = 8.0\n", "p").unwrap();
    assert_eq!(cfg.motors.force_peak_n, 8.0);
    assert_eq!(cfg.motors.stroke_mm, 80.0);
    assert_eq!(cfg.tracker, PlantConfig::default().tracker);
}

#[test]
fn unknown_keys_are_refused_by_name() {
    let e = err("[motors]\nforce_peek_n = 8.0\n");
    assert!(e.starts_with("plant.toml: "), "{e}");
    assert!(e.contains("force_peek_n"), "{e}");
    let e = err("[motor]\nforce_peak_n = 8.0\n");
    assert!(e.contains("motor"), "{e}");
}

#[test]
fn bad_values_are_refused_by_key() {
    assert_eq!(
        err("[motors]\nforce_peak_n = -1.0\n"),
        "plant.toml: motors.force_peak_n must be > 0"
    );
    assert_eq!(
        err("[motors]\nforce_peak_n = nan\n"),
        "plant.toml: motors.force_peak_n must be finite"
    );
    assert_eq!(
        err("[tendons]\nslack_mm = [0.1, -0.2, 0.1, 0.1]\n"),
        "plant.toml: tendons.slack_mm[1] must be >= 0"
    );
    assert_eq!(
        err("[sim]\nsubstep_hz = 1000.0\n"),
        "plant.toml: sim.substep_hz must be in 10000 ..= 1000000"
    );
    // A rate that would make a simulated second take forever is refused, not run.
    assert_eq!(
        err("[sim]\nsubstep_hz = 1e300\n"),
        "plant.toml: sim.substep_hz must be in 10000 ..= 1000000"
    );
    assert!(err("[tracker]\nrate_hz = 5000.0\n").contains("tracker.rate_hz must be <= 1000"));
    assert!(
        err("[tendons]\nfriction_nodes = 65\n")
            .contains("tendons.friction_nodes must be in 1 ..= 64")
    );
    assert!(err("[drift]\ntime_constant_s = 0.0\n").contains("drift.time_constant_s"));
    assert!(err("[shaft]\nlength_mm = 2000.0\n").contains("tendons.length_m[0]"));
    let sharp =
        "[[shaft.routing]]\nat_s = 0.0\npieces = [{ length_mm = 10.0, bend_deg = 180.0 }]\n";
    assert!(
        err(sharp).contains("shaft.routing[0].pieces[0].bend_deg"),
        "{}",
        err(sharp)
    );
    let late = "[[shaft.routing]]\nat_s = 1.0\npieces = []\n";
    assert!(
        err(late).contains("shaft.routing[0].at_s must be 0"),
        "{}",
        err(late)
    );
    let order = "[[shaft.routing]]\nat_s = 0.0\npieces = []\n[[shaft.routing]]\nat_s = 5.0\nramp_s = 2.0\npieces = []\n[[shaft.routing]]\nat_s = 6.0\npieces = []\n";
    assert!(
        err(order).contains("shaft.routing[2].at_s"),
        "{}",
        err(order)
    );
    assert_eq!(
        err("[motors]\nforce_continuous_n = 12.0\n"),
        "plant.toml: motors.force_continuous_n must be <= motors.force_peak_n"
    );
    assert!(
        err("[catheter]\nkb_nm2 = [1e-4, inf]\n").contains("catheter.kb_nm2[1] must be finite")
    );
    assert!(
        err("[catheter]\noffset_y_mm = [0.0, 0.0, 0.0, 0.0]\n")
            .contains("must span both bending axes")
    );
    assert!(err("[tracker]\nrate_hz = 0\n").contains("tracker.rate_hz"));
    assert_eq!(
        err("[sim]\nquasi_static_every = 0\n"),
        "plant.toml: sim.quasi_static_every must be in 1 ..= 50"
    );
}

#[test]
fn wrong_types_and_lengths_name_the_key() {
    let e = err("[motors]\nstroke_mm = \"eighty\"\n");
    assert!(e.contains("stroke_mm"), "{e}");
    let e = err("[tendons]\nslack_mm = [0.1, 0.2]\n");
    assert!(e.contains("slack_mm"), "{e}");
    // A fifth value is an error naming the file, the line and the key, never dropped.
    let e =
        err("[motors]\nstroke_mm = 80.0\n\n[catheter]\noffset_x_mm = [1.2, 0.0, -1.2, 0.0, 0.5]\n");
    assert!(e.starts_with("plant.toml: "), "{e}");
    assert!(
        e.contains("line 5") && e.contains("offset_x_mm") && e.contains("5"),
        "{e}"
    );
    for key in [
        "[sheath]\nfriction_coefficient",
        "[shaft]\noffset_y_mm",
        "[motors]\ncontact_gap_mm",
    ] {
        let e = err(&format!("{key} = [1.0, 1.0, 1.0]\n"));
        assert!(e.contains("line 2") && e.contains("one per tendon"), "{e}");
    }
    // Bad TOML names the line.
    let e = err("[motors\n");
    assert!(e.contains("line 1"), "{e}");
}

#[test]
fn load_names_the_file() {
    let dir = std::env::temp_dir().join(format!("zeroslack-plant-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(&path, "[spools]\nratio = 0\n").unwrap();
    let e = PlantConfig::load(&path).unwrap_err();
    assert!(matches!(e, PlantConfigError::Invalid { .. }));
    assert_eq!(
        e.to_string(),
        format!("{}: spools.ratio must be > 0", path.display())
    );
    let missing = dir.join("missing.toml");
    let e = PlantConfig::load(&missing).unwrap_err();
    assert!(e.to_string().starts_with(&missing.display().to_string()));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn plant_new_validates_too() {
    let mut cfg = PlantConfig::default();
    cfg.motors.rod_mass_g = 0.0;
    let e = Plant::new(cfg).unwrap_err();
    assert!(
        e.to_string().contains("motors.rod_mass_g must be > 0"),
        "{e}"
    );
    assert!(Plant::new(PlantConfig::default()).is_ok());
}
