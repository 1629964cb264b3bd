//! The controller's calibration as a TOML file (`--calibration FILE`): the values the paper
//! identifies, in SI units named in the keys. Every key is optional (missing ones keep the
//! paper's defaults); unknown keys are refused.
//!
//! ```toml
//! l0_m = 0.060
//! kb_nm2 = [2.0e-4, 2.0e-4]
//! dx_m = [1.2e-3, 0.0, -1.2e-3, 0.0]
//! dy_m = [0.0, 1.2e-3, 0.0, -1.2e-3]
//! lt_m = [1.0, 1.0, 1.0, 1.0]
//! kt_n = [6300.0, 6300.0, 6300.0, 6300.0]
//! tmin_n = 0.5
//! tmax_n = 30.0
//! spool_ratio = 3.0
//! stroke_m = 0.080
//! motor_force_max_n = 10.0
//! max_bending_angle_deg = 160.0
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};
use zeroslack_core::params::CatheterParams;

use crate::error::CliError;

/// The file's keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// Bending-section length (m).
    pub l0_m: Option<f64>,
    /// Bending stiffness about x and y (N*m^2).
    pub kb_nm2: Option<[f64; 2]>,
    /// Tendon x offsets (m).
    pub dx_m: Option<[f64; 4]>,
    /// Tendon y offsets (m).
    pub dy_m: Option<[f64; 4]>,
    /// Tendon lengths (m).
    pub lt_m: Option<[f64; 4]>,
    /// Tendon stiffnesses EA (N).
    pub kt_n: Option<[f64; 4]>,
    /// Minimum tension (N).
    pub tmin_n: Option<f64>,
    /// Maximum tension (N).
    pub tmax_n: Option<f64>,
    /// Spool ratio.
    pub spool_ratio: Option<f64>,
    /// Motor stroke (m).
    pub stroke_m: Option<f64>,
    /// Motor force limit (N).
    pub motor_force_max_n: Option<f64>,
    /// Bending envelope (deg).
    pub max_bending_angle_deg: Option<f64>,
}

impl CalibrationFile {
    /// The parameters: the file's values over the paper's defaults.
    pub fn params(&self) -> CatheterParams<4> {
        let d = CatheterParams::<4>::default();
        CatheterParams {
            l0: self.l0_m.unwrap_or(d.l0),
            kb: self.kb_nm2.unwrap_or(d.kb),
            dx: self.dx_m.unwrap_or(d.dx),
            dy: self.dy_m.unwrap_or(d.dy),
            lt: self.lt_m.unwrap_or(d.lt),
            kt: self.kt_n.unwrap_or(d.kt),
            tmin: self.tmin_n.unwrap_or(d.tmin),
            tmax: self.tmax_n.unwrap_or(d.tmax),
            spool_ratio: self.spool_ratio.unwrap_or(d.spool_ratio),
            stroke: self.stroke_m.unwrap_or(d.stroke),
            motor_force_max: self.motor_force_max_n.unwrap_or(d.motor_force_max),
            max_bending_angle: self
                .max_bending_angle_deg
                .map_or(d.max_bending_angle, f64::to_radians),
        }
    }
}

impl From<&CatheterParams<4>> for CalibrationFile {
    /// Every key set from `p` (the bending envelope in degrees, the rest in SI units).
    fn from(p: &CatheterParams<4>) -> Self {
        Self {
            l0_m: Some(p.l0),
            kb_nm2: Some(p.kb),
            dx_m: Some(p.dx),
            dy_m: Some(p.dy),
            lt_m: Some(p.lt),
            kt_n: Some(p.kt),
            tmin_n: Some(p.tmin),
            tmax_n: Some(p.tmax),
            spool_ratio: Some(p.spool_ratio),
            stroke_m: Some(p.stroke),
            motor_force_max_n: Some(p.motor_force_max),
            max_bending_angle_deg: Some(p.max_bending_angle.to_degrees()),
        }
    }
}

/// The text of a calibration file holding every value of `params` (the keys [`load`] reads),
/// after a `#` comment line per line of `header`.
pub fn to_toml(params: &CatheterParams<4>, header: &str) -> Result<String, CliError> {
    let body = toml::to_string(&CalibrationFile::from(params)).map_err(CliError::failure)?;
    let mut text = String::new();
    for line in header.lines() {
        text.push_str("# ");
        text.push_str(line);
        text.push('\n');
    }
    text.push_str(&body);
    Ok(text)
}

/// Reads and validates a calibration file; errors name the file and the key.
pub fn load(path: &Path) -> Result<CatheterParams<4>, CliError> {
    let name = path.display();
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::input(format!("{name}: cannot read: {e}")))?;
    parse(&text, &name.to_string())
}

/// Parses and validates a calibration file's text; `name` names it in errors.
pub fn parse(text: &str, name: &str) -> Result<CatheterParams<4>, CliError> {
    let file: CalibrationFile =
        toml::from_str(text).map_err(|e| CliError::input(format!("{name}: {e}")))?;
    let params = file.params();
    params
        .validate()
        .map_err(|e| CliError::input(format!("{name}: {e}")))?;
    Ok(params)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_override_defaults_and_unknown_keys_are_refused() {
        let f: CalibrationFile = toml::from_str("l0_m = 0.05\ntmin_n = 0.8\n").unwrap();
        let p = f.params();
        assert_eq!(p.l0, 0.05);
        assert_eq!(p.tmin, 0.8);
        assert_eq!(p.kb, CatheterParams::<4>::default().kb);
        let e = toml::from_str::<CalibrationFile>("l0 = 0.05\n").unwrap_err();
        assert!(e.to_string().contains("unknown field `l0`"), "{e}");
    }

    #[test]
    fn written_files_load_back_to_the_same_parameters() {
        let mut p = CatheterParams::<4> {
            kb: [1.234_567_890_123e-4, 2.5e-4],
            ..CatheterParams::default()
        };
        p.dx[1] = 1.0e-5;
        let text = to_toml(&p, "made by a test\nsecond line").unwrap();
        assert!(
            text.starts_with("# made by a test\n# second line\n"),
            "{text}"
        );
        let f: CalibrationFile = toml::from_str(&text).unwrap();
        let q = f.params();
        assert_eq!(q.kb, p.kb);
        assert_eq!(q.dx, p.dx);
        assert_eq!(q.dy, p.dy);
        assert!((q.max_bending_angle - p.max_bending_angle).abs() < 1e-12);
    }

    #[test]
    fn invalid_values_name_the_file_and_key() {
        let dir = std::env::temp_dir().join(format!("zs-cal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cal.toml");
        std::fs::write(&path, "l0_m = -1.0\n").unwrap();
        let e = load(&path).unwrap_err();
        assert_eq!(e.code, 2);
        assert!(
            e.message.contains("cal.toml") && e.message.contains("l0"),
            "{}",
            e.message
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
