//! The controller's calibration as a TOML file (`--calibration FILE`, written by
//! `zeroslack calibrate`): the values the paper identifies, in SI units named in the keys, the
//! hysteresis of each axis, and what the calibration measured of each identified parameter.
//! Every key of the top level is required, unknown keys are refused, and per-tendon lists
//! need one entry per tendon; a file of another `version` is refused with the key named.
//!
//! ```toml
//! version = 2
//! l0_m = 0.060
//! kb_nm2 = [2.0e-4, 2.0e-4]
//! dx_m = [1.2e-3, 0.0, -1.2e-3, 0.0]
//! dy_m = [0.0, 1.2e-3, 0.0, -1.2e-3]
//! lt_m = [1.0, 1.0, 1.0, 1.0]
//! kt_n = [6300.0, 6300.0, 6300.0, 6300.0]
//! tmin_n = 2.5
//! tmax_n = 30.0
//! spool_ratio = 3.0
//! stroke_m = 0.080
//! motor_force_max_n = 10.0
//! max_bending_angle_deg = 160.0
//! catheter_id = 2            # optional: the catheter it was identified on
//! tip_offset_m = [0.0, -7.0e-4, 0.0]  # optional: the tip's offset from the arc (host only)
//!
//! [ap]                       # optional: the AP axis's hysteresis (same keys under [rl])
//! backlash_rising_deg = 4.1  # lag of the tip while the command rises
//! backlash_falling_deg = 3.9 # lead while it falls
//! pi_offset_deg = 0.2        # Prandtl-Ishlinskii model (zeroslack_core::hysteresis)
//! pi_linear = 0.12
//! pi_thresholds_deg = [1.25, 5.0, 11.25, 20.0]
//! pi_weights = [0.3, 0.4, 0.1, 0.08]
//! pi_rate_lag_s = 0.01
//!
//! [ap.envelope]              # optional: the envelope play, when calibration selected it
//! offset_deg = 0.2
//! gain = 1.0
//! half_width_deg = 5.2       # r
//! width_per_deg = 0.15       # k (per degree of command: dimensionless)
//! rate_lag_s = 0.003
//!
//! [ap.generalized]           # optional: the generalized play, when calibration selected it
//! first_knot_deg = -90.0     # command at the first knot (zeroslack_core::generalized_play)
//! knot_step_deg = 90.0       # spacing of the knots
//! rising_deg = [-105.0, -4.0, 62.0]  # the rising edge at each knot
//! falling_deg = [-62.0, 4.0, 105.0]  # the falling edge at each knot
//! rate_lag_s = 0.003
//! band_narrowing_per_deg2 = 4.5e-5  # optional: the band's narrowing in the other axis's bend
//!
//! [ap.droop]                 # optional: the offset in the other axis's bend (zeroslack_core::droop)
//! per_deg_rl = 0.0006        # deg of offset per squared degree of RL bend (1/deg); in
//!                            # [rl.droop], per_deg_ap. The own axis's key, which files
//!                            # before the linear term held, is accepted at 0
//! linear = 0.01              # optional: deg of offset per degree of RL bend
//!
//! [identified]               # optional, informational: each identified parameter
//! l0_m = { value = 0.062, ci95_low = 0.0619, ci95_high = 0.0621 }
//!
//! [residuals]                # optional, informational: RMS residual of each fit
//! ap_hysteresis_deg = 0.4
//! ```
//!
//! The informational tables hold only the keys a calibration writes ([`IDENTIFIED_KEYS`],
//! [`RESIDUAL_KEYS`]), so a key misspelt or added there is refused like one anywhere else.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use zeroslack_core::droop::{Droop, MAX_COUPLING, MAX_DROOP_PER_RAD};
use zeroslack_core::generalized_play::{GeneralizedPlay, MAX_KNOTS};
use zeroslack_core::hysteresis::{AxisHysteresis, Backlash, EnvelopePlay, MAX_PLAYS, PiModel};
use zeroslack_core::params::CatheterParams;

use crate::error::CliError;
use crate::pose::Kinematics;

/// The version this build reads and writes.
pub const VERSION: u32 = 2;

/// The keys of `[identified]`: each parameter calibration identifies, its unit in its name.
pub const IDENTIFIED_KEYS: [&str; 16] = [
    "l0_m",
    "tip_offset_x_m",
    "tip_offset_y_m",
    "tip_offset_z_m",
    "kb_x_nm2",
    "kb_y_nm2",
    "ap_static_gain",
    "rl_static_gain",
    "ap_zero_offset_deg",
    "rl_zero_offset_deg",
    "layout_rotation_deg",
    "cross_coupling",
    "ap_droop_per_deg_rl",
    "rl_droop_per_deg_ap",
    "ap_droop_linear",
    "rl_droop_linear",
];

/// The keys of `[residuals]`: each fit's RMS residual (deg), in sample or held out.
pub const RESIDUAL_KEYS: [&str; 14] = [
    "ap_hysteresis_deg",
    "rl_hysteresis_deg",
    "ap_hysteresis_heldout_deg",
    "rl_hysteresis_heldout_deg",
    "ap_envelope_deg",
    "rl_envelope_deg",
    "ap_envelope_heldout_deg",
    "rl_envelope_heldout_deg",
    "ap_generalized_deg",
    "rl_generalized_deg",
    "ap_band_deg",
    "rl_band_deg",
    "ap_band_unscaled_deg",
    "rl_band_unscaled_deg",
];

/// Tendons of the catheter the host drives.
const TENDONS: usize = 4;

/// The file's keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// File format version ([`VERSION`]).
    pub version: u32,
    /// Bending-section length (m).
    pub l0_m: f64,
    /// Bending stiffness about x and y (N*m^2).
    pub kb_nm2: [f64; 2],
    /// Tendon x offsets (m).
    pub dx_m: Vec<f64>,
    /// Tendon y offsets (m).
    pub dy_m: Vec<f64>,
    /// Tendon lengths (m).
    pub lt_m: Vec<f64>,
    /// Tendon stiffnesses EA (N).
    pub kt_n: Vec<f64>,
    /// Minimum tension (N).
    pub tmin_n: f64,
    /// Maximum tension (N).
    pub tmax_n: f64,
    /// Spool ratio.
    pub spool_ratio: f64,
    /// Motor stroke (m).
    pub stroke_m: f64,
    /// Motor force limit (N).
    pub motor_force_max_n: f64,
    /// Bending envelope (deg).
    pub max_bending_angle_deg: f64,
    /// The id of the catheter the calibration was identified on (from the board's status),
    /// if it had one. Loading the file onto another catheter is refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub catheter_id: Option<u32>,
    /// The tip's offset from the constant-curvature arc at its direction (m, base frame),
    /// which the host's model tip adds ([`crate::pose::Kinematics`]); the board does not use
    /// it. None: the arc alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip_offset_m: Option<Vec<f64>>,
    /// Hysteresis of the AP axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ap: Option<AxisTable>,
    /// Hysteresis of the RL axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rl: Option<AxisTable>,
    /// Each identified parameter with its 95 % confidence interval (informational).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identified: Option<BTreeMap<String, Estimate>>,
    /// RMS residual of each fit (informational).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residuals: Option<BTreeMap<String, f64>>,
}

/// One axis's hysteresis in the file (angles in degrees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisTable {
    /// Lag of the tip while the command rises (deg).
    pub backlash_rising_deg: f64,
    /// Lead of the tip while the command falls (deg).
    pub backlash_falling_deg: f64,
    // The PI model's keys: all present, or all absent where `envelope` or `generalized` is
    // given (`hysteresis` names the one missing).
    /// Zero offset `y0` (deg).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pi_offset_deg: Option<f64>,
    /// Weight of the linear term `w0`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pi_linear: Option<f64>,
    /// Play thresholds (deg), increasing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pi_thresholds_deg: Option<Vec<f64>>,
    /// Play weights, one per threshold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pi_weights: Option<Vec<f64>>,
    /// Rate lag `c` (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pi_rate_lag_s: Option<f64>,
    /// The envelope play, where calibration selected it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub envelope: Option<EnvelopeTable>,
    /// The generalized play, where calibration selected it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generalized: Option<GeneralizedTable>,
    /// The droop even in the bend, where calibration measured it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub droop: Option<DroopTable>,
}

/// An axis's droop in the file: offset (deg) per squared degree (1/deg) and per degree of
/// the other axis's bend. The key of the axis's own bend is read, and accepted at 0 only.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroopTable {
    /// Per squared degree of AP bend (1/deg): the RL axis's droop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_deg_ap: Option<f64>,
    /// Per squared degree of RL bend (1/deg): the AP axis's droop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_deg_rl: Option<f64>,
    /// Per degree of the other axis's bend (deg/deg).
    #[serde(default)]
    pub linear: f64,
}

/// An envelope play in the file (angles in degrees).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvelopeTable {
    /// Zero offset `y0` (deg).
    pub offset_deg: f64,
    /// Gain of the loop's centre line.
    pub gain: f64,
    /// Half-width `r` at zero command (deg).
    pub half_width_deg: f64,
    /// Growth `k` of the half-width per unit command (dimensionless).
    pub width_per_deg: f64,
    /// Rate lag `c` (s).
    pub rate_lag_s: f64,
}

/// A generalized play in the file (angles in degrees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneralizedTable {
    /// Command at the first knot (deg).
    pub first_knot_deg: f64,
    /// Spacing of the knots (deg).
    pub knot_step_deg: f64,
    /// The rising edge at each knot (deg).
    pub rising_deg: Vec<f64>,
    /// The falling edge at each knot (deg), as many as `rising_deg`.
    pub falling_deg: Vec<f64>,
    /// Rate lag `c` (s).
    pub rate_lag_s: f64,
    /// Narrowing of the band per squared degree of the other axis's bend (1/deg^2,
    /// [`zeroslack_core::generalized_play`]); absent: 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub band_narrowing_per_deg2: Option<f64>,
}

impl GeneralizedTable {
    /// The model; the error names the key of a list of the wrong length.
    fn model(&self, axis: &str) -> Result<GeneralizedPlay, String> {
        let n = self.rising_deg.len();
        if !(2..=MAX_KNOTS).contains(&n) {
            return Err(format!(
                "key `{axis}.generalized.rising_deg` has {n} entries, 2 to {MAX_KNOTS} are carried"
            ));
        }
        if self.falling_deg.len() != n {
            return Err(format!(
                "key `{axis}.generalized.falling_deg` has {} entries, `{axis}.generalized.rising_deg` has {n}",
                self.falling_deg.len()
            ));
        }
        let mut m = GeneralizedPlay {
            first_knot_rad: self.first_knot_deg.to_radians() as f32,
            knot_step_rad: self.knot_step_deg.to_radians() as f32,
            count: n as u8,
            rising_rad: [0.0; MAX_KNOTS],
            falling_rad: [0.0; MAX_KNOTS],
            rate_lag_s: self.rate_lag_s as f32,
            narrowing_per_rad2: (self.band_narrowing_per_deg2.unwrap_or(0.0) * DEG_PER_RAD_2)
                as f32,
        };
        for (dst, src) in m.rising_rad.iter_mut().zip(&self.rising_deg) {
            *dst = src.to_radians() as f32;
        }
        for (dst, src) in m.falling_rad.iter_mut().zip(&self.falling_deg) {
            *dst = src.to_radians() as f32;
        }
        m.validate()
            .map_err(|e| format!("[{axis}.generalized]: {e}"))?;
        Ok(m)
    }

    fn from_model(m: &GeneralizedPlay) -> Self {
        let n = usize::from(m.count).min(MAX_KNOTS);
        let deg = |v: &[f32]| {
            v.iter()
                .take(n)
                .map(|r| f64::from(*r).to_degrees())
                .collect()
        };
        Self {
            first_knot_deg: f64::from(m.first_knot_rad).to_degrees(),
            knot_step_deg: f64::from(m.knot_step_rad).to_degrees(),
            rising_deg: deg(&m.rising_rad),
            falling_deg: deg(&m.falling_rad),
            rate_lag_s: f64::from(m.rate_lag_s),
            band_narrowing_per_deg2: (m.narrowing_per_rad2 != 0.0)
                .then(|| f64::from(m.narrowing_per_rad2) / DEG_PER_RAD_2),
        }
    }
}

/// Squared degrees per squared radian.
const DEG_PER_RAD_2: f64 = (180.0 / std::f64::consts::PI) * (180.0 / std::f64::consts::PI);

/// An identified value and its 95 % confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Estimate {
    /// The value (unit in the key's name).
    pub value: f64,
    /// Lower end of the interval.
    pub ci95_low: f64,
    /// Upper end of the interval.
    pub ci95_high: f64,
}

/// What `zeroslack calibrate` reports beside the parameters.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FitReport {
    /// Identified parameters (key with unit -> estimate).
    pub identified: BTreeMap<String, Estimate>,
    /// RMS residuals (key with unit -> value).
    pub residuals: BTreeMap<String, f64>,
    /// The tip's identified offset from the arc (m), written as `tip_offset_m`.
    pub tip_offset_m: Option<[f64; 3]>,
}

fn tendons(key: &str, v: &[f64]) -> Result<[f64; TENDONS], String> {
    <[f64; TENDONS]>::try_from(v).map_err(|_| {
        format!(
            "key `{key}` has {} entries, the catheter has {TENDONS} tendons",
            v.len()
        )
    })
}

impl AxisTable {
    fn hysteresis(&self, axis: &str) -> Result<AxisHysteresis, String> {
        let p = self;
        let present = [
            ("pi_offset_deg", p.pi_offset_deg.is_some()),
            ("pi_linear", p.pi_linear.is_some()),
            ("pi_thresholds_deg", p.pi_thresholds_deg.is_some()),
            ("pi_weights", p.pi_weights.is_some()),
            ("pi_rate_lag_s", p.pi_rate_lag_s.is_some()),
        ];
        let model = match (
            p.pi_offset_deg,
            p.pi_linear,
            &p.pi_thresholds_deg,
            &p.pi_weights,
            p.pi_rate_lag_s,
        ) {
            (Some(offset), Some(linear), Some(thresholds), Some(weights), Some(lag)) => Some(
                Self::pi_model(axis, offset, linear, thresholds, weights, lag)?,
            ),
            _ if (self.envelope.is_some() || self.generalized.is_some())
                && present.iter().all(|(_, p)| !p) =>
            {
                None
            }
            _ => {
                let missing = present
                    .iter()
                    .find(|(_, p)| !p)
                    .map_or("pi_linear", |(k, _)| *k);
                return Err(format!(
                    "missing key `{axis}.{missing}` (or give `[{axis}.envelope]` or `[{axis}.generalized]` without the pi_ keys)"
                ));
            }
        };
        let h = AxisHysteresis {
            backlash: Some(Backlash {
                rising_rad: self.backlash_rising_deg.to_radians() as f32,
                falling_rad: self.backlash_falling_deg.to_radians() as f32,
            }),
            model,
            envelope: self.envelope.map(|e| EnvelopePlay {
                offset_rad: e.offset_deg.to_radians(),
                gain: e.gain,
                half_width_rad: e.half_width_deg.to_radians(),
                width_per_rad: e.width_per_deg,
                rate_lag_s: e.rate_lag_s,
            }),
            generalized: self
                .generalized
                .as_ref()
                .map(|g| g.model(axis))
                .transpose()?,
            droop: self.droop.map(|d| d.droop(axis)).transpose()?,
        };
        h.validate().map_err(|e| format!("[{axis}]: {e}"))?;
        Ok(h)
    }

    fn pi_model(
        axis: &str,
        offset_deg: f64,
        linear: f64,
        thresholds_deg: &[f64],
        weights: &[f64],
        rate_lag_s: f64,
    ) -> Result<PiModel, String> {
        let n = thresholds_deg.len();
        if n > MAX_PLAYS {
            return Err(format!(
                "key `{axis}.pi_thresholds_deg` has {n} entries, at most {MAX_PLAYS} are carried"
            ));
        }
        if weights.len() != n {
            return Err(format!(
                "key `{axis}.pi_weights` has {} entries, `{axis}.pi_thresholds_deg` has {n}",
                weights.len()
            ));
        }
        let mut m = PiModel::identity();
        m.offset_rad = offset_deg.to_radians();
        m.linear = linear;
        m.rate_lag_s = rate_lag_s;
        m.count = n as u8;
        for (dst, src) in m.thresholds_rad.iter_mut().zip(thresholds_deg) {
            *dst = src.to_radians();
        }
        for (dst, src) in m.weights.iter_mut().zip(weights) {
            *dst = *src;
        }
        Ok(m)
    }

    fn from_hysteresis(h: &AxisHysteresis, axis: &str) -> Option<Self> {
        let b = h.backlash?;
        if !h.has_fitted_model() {
            return None;
        }
        let m = h.model;
        Some(Self {
            backlash_rising_deg: f64::from(b.rising_rad).to_degrees(),
            backlash_falling_deg: f64::from(b.falling_rad).to_degrees(),
            pi_offset_deg: m.map(|m| m.offset_rad.to_degrees()),
            pi_linear: m.map(|m| m.linear),
            pi_thresholds_deg: m.map(|m| m.plays().map(|(r, _)| r.to_degrees()).collect()),
            pi_weights: m.map(|m| m.plays().map(|(_, w)| w).collect()),
            pi_rate_lag_s: m.map(|m| m.rate_lag_s),
            envelope: h.envelope.map(|e| EnvelopeTable {
                offset_deg: e.offset_rad.to_degrees(),
                gain: e.gain,
                half_width_deg: e.half_width_rad.to_degrees(),
                width_per_deg: e.width_per_rad,
                rate_lag_s: e.rate_lag_s,
            }),
            generalized: h.generalized.as_ref().map(GeneralizedTable::from_model),
            droop: h.droop.map(|d| {
                let q = Some(f64::from(d.quadratic).to_radians());
                let (per_deg_ap, per_deg_rl) = if axis == "ap" { (None, q) } else { (q, None) };
                DroopTable {
                    per_deg_ap,
                    per_deg_rl,
                    linear: f64::from(d.linear),
                }
            }),
        })
    }
}

impl DroopTable {
    /// The droop of `axis` (`ap` or `rl`), each coefficient checked against its limit
    /// ([`MAX_DROOP_PER_RAD`], [`MAX_COUPLING`]); the error names the key.
    fn droop(&self, axis: &str) -> Result<Droop, String> {
        let (own_key, own, other_key, other) = if axis == "ap" {
            ("per_deg_ap", self.per_deg_ap, "per_deg_rl", self.per_deg_rl)
        } else {
            ("per_deg_rl", self.per_deg_rl, "per_deg_ap", self.per_deg_ap)
        };
        if let Some(v) = own.filter(|v| *v != 0.0) {
            return Err(format!(
                "key `{axis}.droop.{own_key}` = {v}: an axis's droop in its own bend is not modelled (only 0 is accepted)"
            ));
        }
        let q = other.ok_or_else(|| format!("key `{axis}.droop.{other_key}` is missing"))?;
        // Offset deg per deg^2 is (180 / pi) times offset rad per rad^2.
        let limit = MAX_DROOP_PER_RAD.to_radians();
        if !(q.is_finite() && q.abs() <= limit) {
            return Err(format!(
                "key `{axis}.droop.{other_key}` = {q}: must be finite and within +-{limit:.4} per degree"
            ));
        }
        let b = self.linear;
        if !(b.is_finite() && b.abs() <= MAX_COUPLING) {
            return Err(format!(
                "key `{axis}.droop.linear` = {b}: must be finite and within +-{MAX_COUPLING}"
            ));
        }
        Ok(Droop {
            quadratic: q.to_degrees() as f32,
            linear: b as f32,
        })
    }
}

impl CalibrationFile {
    /// The parameters; the error names the key.
    pub fn params(&self) -> Result<CatheterParams<4>, String> {
        let d = CatheterParams::<4>::default();
        let mut hysteresis = d.hysteresis;
        for (h, (name, table)) in hysteresis
            .iter_mut()
            .zip([("ap", &self.ap), ("rl", &self.rl)])
        {
            if let Some(t) = table {
                *h = t.hysteresis(name)?;
            }
        }
        Ok(CatheterParams {
            l0: self.l0_m,
            kb: self.kb_nm2,
            dx: tendons("dx_m", &self.dx_m)?,
            dy: tendons("dy_m", &self.dy_m)?,
            lt: tendons("lt_m", &self.lt_m)?,
            kt: tendons("kt_n", &self.kt_n)?,
            tmin: self.tmin_n,
            tmax: self.tmax_n,
            spool_ratio: self.spool_ratio,
            stroke: self.stroke_m,
            motor_force_max: self.motor_force_max_n,
            max_bending_angle: self.max_bending_angle_deg.to_radians(),
            hysteresis,
        })
    }

    /// Every key set from `p` (angles in degrees, the rest in SI units), with `report`.
    pub fn new(p: &CatheterParams<4>, report: &FitReport) -> Self {
        let [ap, rl] = &p.hysteresis;
        Self {
            version: VERSION,
            l0_m: p.l0,
            kb_nm2: p.kb,
            dx_m: p.dx.to_vec(),
            dy_m: p.dy.to_vec(),
            lt_m: p.lt.to_vec(),
            kt_n: p.kt.to_vec(),
            tmin_n: p.tmin,
            tmax_n: p.tmax,
            spool_ratio: p.spool_ratio,
            stroke_m: p.stroke,
            motor_force_max_n: p.motor_force_max,
            max_bending_angle_deg: p.max_bending_angle.to_degrees(),
            catheter_id: None,
            tip_offset_m: report.tip_offset_m.map(|o| o.to_vec()),
            ap: AxisTable::from_hysteresis(ap, "ap"),
            rl: AxisTable::from_hysteresis(rl, "rl"),
            identified: (!report.identified.is_empty()).then(|| report.identified.clone()),
            residuals: (!report.residuals.is_empty()).then(|| report.residuals.clone()),
        }
    }
}

/// The text of a calibration file holding every value of `params` and `report` (the keys
/// [`load`] reads), after a `#` comment line per line of `header`.
pub fn to_toml(
    params: &CatheterParams<4>,
    report: &FitReport,
    header: &str,
) -> Result<String, CliError> {
    to_toml_for(params, report, header, None)
}

/// [`to_toml`] of a calibration identified on the catheter `catheter_id`.
pub fn to_toml_for(
    params: &CatheterParams<4>,
    report: &FitReport,
    header: &str,
    catheter_id: Option<u32>,
) -> Result<String, CliError> {
    let file = CalibrationFile {
        catheter_id,
        ..CalibrationFile::new(params, report)
    };
    let body = toml::to_string(&file).map_err(CliError::failure)?;
    let mut text = String::new();
    for line in header.lines() {
        text.push_str("# ");
        text.push_str(line);
        text.push('\n');
    }
    text.push_str(&body);
    Ok(text)
}

/// Parses a calibration file's text; errors name the key.
fn parse_text(text: &str) -> Result<(CatheterParams<4>, Kinematics), String> {
    let table: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
    match table.get("version") {
        None => {
            return Err(format!(
                "key `version` missing: the file is from an older zeroslack (this one reads calibration files of version {VERSION}); run `zeroslack calibrate` again"
            ));
        }
        Some(toml::Value::Integer(v)) if *v == i64::from(VERSION) => {}
        Some(v) => {
            return Err(format!(
                "key `version` is {v}: this zeroslack reads calibration files of version {VERSION}"
            ));
        }
    }
    let file: CalibrationFile = toml::from_str(text).map_err(|e| e.to_string())?;
    known_keys("identified", file.identified.as_ref(), &IDENTIFIED_KEYS)?;
    known_keys("residuals", file.residuals.as_ref(), &RESIDUAL_KEYS)?;
    let params = file.params()?;
    params.validate().map_err(|e| e.to_string())?;
    let tip_offset_m = match &file.tip_offset_m {
        None => [0.0; 3],
        Some(v) => tip_offset(v)?,
    };
    Ok((
        params,
        Kinematics {
            l0: params.l0,
            tip_offset_m,
        },
    ))
}

/// Refuses a key of the informational table `[name]` that is not in `known`.
fn known_keys<V>(
    name: &str,
    table: Option<&BTreeMap<String, V>>,
    known: &[&str],
) -> Result<(), String> {
    match table
        .into_iter()
        .flat_map(BTreeMap::keys)
        .find(|k| !known.contains(&k.as_str()))
    {
        Some(k) => Err(format!(
            "key `{name}.{k}`: unknown, expected one of `{}`",
            known.join("`, `")
        )),
        None => Ok(()),
    }
}

/// The largest tip offset a file may give (m): a tenth of a metre is no sag.
const MAX_TIP_OFFSET_M: f64 = 0.1;

fn tip_offset(v: &[f64]) -> Result<[f64; 3], String> {
    let o = <[f64; 3]>::try_from(v).map_err(|_| {
        format!(
            "key `tip_offset_m` has {} entries, it needs 3 (x, y, z)",
            v.len()
        )
    })?;
    if !o
        .iter()
        .all(|x| x.is_finite() && x.abs() <= MAX_TIP_OFFSET_M)
    {
        return Err(format!(
            "key `tip_offset_m` must be finite and at most {MAX_TIP_OFFSET_M} m per axis, got {o:?}"
        ));
    }
    Ok(o)
}

/// Reads and validates a calibration file; errors name the file and the key.
pub fn load(path: &Path) -> Result<CatheterParams<4>, CliError> {
    load_with_kinematics(path).map(|(p, _)| p)
}

/// [`load`], with the host's kinematics the file describes: its `l0` and `tip_offset_m`.
pub fn load_with_kinematics(path: &Path) -> Result<(CatheterParams<4>, Kinematics), CliError> {
    let name = path.display();
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::input(format!("{name}: cannot read: {e}")))?;
    parse_with_kinematics(&name.to_string(), &text)
}

/// The catheter id a calibration file records (`catheter_id`), if any; errors name the file.
pub fn catheter_id(path: &Path) -> Result<Option<u32>, CliError> {
    let name = path.display();
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::input(format!("{name}: cannot read: {e}")))?;
    parse(&name.to_string(), &text)?;
    let file: CalibrationFile =
        toml::from_str(&text).map_err(|e| CliError::input(format!("{name}: {e}")))?;
    Ok(file.catheter_id)
}

/// Refuses a calibration identified on catheter `file_id` for a board whose connector
/// reports `attached` and `board_id`, naming both; `override_id` accepts it anyway. A file
/// without an id fits any catheter.
pub fn check_catheter(
    name: &str,
    file_id: Option<u32>,
    attached: bool,
    board_id: Option<u32>,
    override_id: bool,
) -> Result<(), CliError> {
    let Some(want) = file_id else {
        return Ok(());
    };
    if override_id || board_id == Some(want) {
        return Ok(());
    }
    let have = match (attached, board_id) {
        (false, _) => "no catheter attached".to_owned(),
        (true, None) => "a catheter without an id attached".to_owned(),
        (true, Some(id)) => format!("catheter {id} attached"),
    };
    Err(CliError::input(format!(
        "--calibration {name}: identified on catheter {want}, but the board has {have}; \
         calibrate this catheter (zeroslack calibrate), or pass --ignore-catheter-id to load it \
         anyway"
    )))
}

/// Parses and validates the text of a calibration file named `name` in errors.
pub fn parse(name: &str, text: &str) -> Result<CatheterParams<4>, CliError> {
    parse_with_kinematics(name, text).map(|(p, _)| p)
}

/// [`parse`], with the host's kinematics the text describes (see [`load_with_kinematics`]).
pub fn parse_with_kinematics(
    name: &str,
    text: &str,
) -> Result<(CatheterParams<4>, Kinematics), CliError> {
    parse_text(text).map_err(|e| CliError::input(format!("{name}: {}", e.trim_end())))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The parameters of a file's text.
    fn parse_text(text: &str) -> Result<CatheterParams<4>, String> {
        super::parse_text(text).map(|(p, _)| p)
    }

    #[test]
    fn the_tip_offset_is_written_read_and_checked_naming_the_key() {
        let p = CatheterParams::<4>::default();
        let report = FitReport {
            tip_offset_m: Some([1e-5, -7.2e-4, -6e-5]),
            ..FitReport::default()
        };
        let text = to_toml(&p, &report, "").unwrap();
        let (q, k) = super::parse_text(&text).unwrap();
        assert_eq!(q, p);
        assert_eq!(k.tip_offset_m, [1e-5, -7.2e-4, -6e-5]);
        assert_eq!(k.l0, p.l0);
        // Without the key: the arc alone.
        let (_, k) = super::parse_text(&full()).unwrap();
        assert_eq!(k, Kinematics::arc(p.l0));
        let line = text
            .lines()
            .find(|l| l.starts_with("tip_offset_m"))
            .unwrap()
            .to_owned();
        for (bad, says) in [
            ("tip_offset_m = [0.0, 1e-3]", "has 2 entries, it needs 3"),
            (
                "tip_offset_m = [0.0, 1e-3, 0.0, 0.0]",
                "has 4 entries, it needs 3",
            ),
            ("tip_offset_m = [0.0, nan, 0.0]", "must be finite"),
            ("tip_offset_m = [0.0, 2.0, 0.0]", "at most 0.1 m"),
        ] {
            let e = super::parse_text(&text.replace(&line, bad)).unwrap_err();
            assert!(e.contains("tip_offset_m") && e.contains(says), "{bad}: {e}");
        }
    }

    fn full() -> String {
        to_toml(&CatheterParams::<4>::default(), &FitReport::default(), "").unwrap()
    }

    #[test]
    fn every_informational_key_loads_and_any_other_is_refused_naming_it() {
        let p = CatheterParams::<4>::default();
        let estimate = Estimate {
            value: 1.0,
            ci95_low: 0.9,
            ci95_high: 1.1,
        };
        let mut report = FitReport::default();
        for k in IDENTIFIED_KEYS {
            report.identified.insert(k.to_owned(), estimate);
        }
        for k in RESIDUAL_KEYS {
            report.residuals.insert(k.to_owned(), 0.2);
        }
        let text = to_toml(&p, &report, "").unwrap();
        assert_eq!(parse_text(&text).unwrap(), p);
        // Appended at the end, a key lands in the last table, `[residuals]`.
        let e = parse_text(&format!("{text}bogus = 1.0\n")).unwrap_err();
        assert!(e.starts_with("key `residuals.bogus`: unknown"), "{e}");
        let mut misspelt = report.clone();
        misspelt.identified.insert("l0_mm".to_owned(), estimate);
        let e = parse_text(&to_toml(&p, &misspelt, "").unwrap()).unwrap_err();
        assert!(e.starts_with("key `identified.l0_mm`: unknown"), "{e}");
        assert!(e.contains("`l0_m`"), "{e}");
    }

    #[test]
    fn the_catheter_id_is_written_and_a_mismatch_is_refused_naming_both() {
        let p = CatheterParams::<4>::default();
        let text = to_toml_for(&p, &FitReport::default(), "", Some(1)).unwrap();
        assert!(text.contains("catheter_id = 1"), "{text}");
        assert_eq!(parse_text(&text).unwrap(), p);
        let file: CalibrationFile = toml::from_str(&text).unwrap();
        assert_eq!(file.catheter_id, Some(1));
        assert!(!full().contains("catheter_id"));
        let e = check_catheter("a.toml", Some(1), true, Some(2), false)
            .unwrap_err()
            .message;
        assert!(
            e.contains("a.toml") && e.contains("catheter 1") && e.contains("catheter 2"),
            "{e}"
        );
        assert!(e.contains("--ignore-catheter-id"), "{e}");
        let e = check_catheter("a.toml", Some(1), false, None, false)
            .unwrap_err()
            .message;
        assert!(e.contains("no catheter attached"), "{e}");
        assert!(check_catheter("a.toml", Some(1), true, Some(2), true).is_ok());
        assert!(check_catheter("a.toml", Some(1), true, Some(1), false).is_ok());
        assert!(check_catheter("a.toml", None, true, Some(2), false).is_ok());
    }

    #[test]
    fn written_files_load_back_to_the_same_parameters() {
        let mut p = CatheterParams::<4> {
            kb: [1.234_567_890_123e-4, 2.5e-4],
            ..CatheterParams::default()
        };
        p.dx[1] = 1.0e-5;
        let mut m = PiModel::identity();
        m.count = 2;
        m.linear = 0.25;
        m.thresholds_rad[..2].copy_from_slice(&[0.02, 0.08]);
        m.weights[..2].copy_from_slice(&[0.5, 0.25]);
        p.hysteresis[1] = AxisHysteresis {
            backlash: Some(Backlash {
                rising_rad: 0.07,
                falling_rad: 0.06,
            }),
            model: Some(m),
            envelope: None,
            generalized: None,
            droop: Some(Droop {
                quadratic: 0.0125,
                linear: -0.03,
            }),
        };
        let mut report = FitReport::default();
        report.identified.insert(
            "l0_m".to_owned(),
            Estimate {
                value: 0.06,
                ci95_low: 0.059,
                ci95_high: 0.061,
            },
        );
        report.residuals.insert("ap_hysteresis_deg".to_owned(), 0.3);
        let text = to_toml(&p, &report, "made by a test\nsecond line").unwrap();
        assert!(
            text.starts_with("# made by a test\n# second line\n"),
            "{text}"
        );
        let q = parse_text(&text).unwrap();
        assert_eq!(q.kb, p.kb);
        assert_eq!(q.dx, p.dx);
        assert_eq!(q.hysteresis[0], p.hysteresis[0]);
        let (a, b) = (q.hysteresis[1].model.unwrap(), m);
        assert!((a.thresholds_rad[1] - b.thresholds_rad[1]).abs() < 1e-15);
        assert_eq!(a.weights, b.weights);
        let (a, b) = (
            q.hysteresis[1].droop.unwrap(),
            p.hysteresis[1].droop.unwrap(),
        );
        assert_eq!(a, b);
        assert!((q.max_bending_angle - p.max_bending_angle).abs() < 1e-12);
    }

    #[test]
    fn old_missing_extra_and_short_keys_are_named() {
        let good = full();
        assert!(parse_text(&good).is_ok());
        let old = good.replace("version = 2\n", "");
        let e = parse_text(&old).unwrap_err();
        assert!(e.contains("`version`") && e.contains("older"), "{e}");
        let e = parse_text(&good.replace("version = 2", "version = 1")).unwrap_err();
        assert!(e.contains("`version`"), "{e}");
        let missing: String = good
            .lines()
            .filter(|l| !l.starts_with("tmin_n"))
            .map(|l| format!("{l}\n"))
            .collect();
        let e = parse_text(&missing).unwrap_err();
        assert!(e.contains("tmin_n"), "{e}");
        let e = parse_text(&format!("{good}l0 = 0.05\n")).unwrap_err();
        assert!(e.contains("`l0`"), "{e}");
        let short = good.replace("lt_m = [1.0, 1.0, 1.0, 1.0]", "lt_m = [1.0, 1.0, 1.0]");
        assert_ne!(short, good);
        let e = parse_text(&short).unwrap_err();
        assert!(e.contains("`lt_m`") && e.contains("3 entries"), "{e}");
    }

    #[test]
    fn a_bad_droop_table_is_named_by_its_key() {
        let mut p = CatheterParams::<4>::default();
        p.hysteresis[1] = AxisHysteresis {
            backlash: Some(Backlash {
                rising_rad: 0.07,
                falling_rad: 0.06,
            }),
            model: Some(PiModel::identity()),
            ..AxisHysteresis::default()
        };
        let text = to_toml(&p, &FitReport::default(), "").unwrap();
        // As files before the linear term wrote it: both keys, the own one 0.
        let old = format!("{text}\n[rl.droop]\nper_deg_ap = 0.0002\nper_deg_rl = 0.0\n");
        let p = parse_text(&old).unwrap();
        let d = p.hysteresis[1].droop.unwrap();
        assert_eq!(d.quadratic, 0.0002_f64.to_degrees() as f32, "{d:?}");
        assert_eq!(d.linear, 0.0, "{d:?}");
        let good = format!("{text}\n[rl.droop]\nper_deg_ap = 0.0002\nlinear = -0.01\n");
        let d = parse_text(&good).unwrap().hysteresis[1].droop.unwrap();
        assert_eq!(d.linear, -0.01, "{d:?}");
        let e = parse_text(&old.replace("per_deg_rl = 0.0", "per_deg_rl = 0.001")).unwrap_err();
        assert!(
            e.contains("`rl.droop.per_deg_rl`") && e.contains("own bend"),
            "{e}"
        );
        let e = parse_text(&good.replace("per_deg_ap = 0.0002\n", "")).unwrap_err();
        assert!(e.contains("`rl.droop.per_deg_ap` is missing"), "{e}");
        let e = parse_text(&good.replace("linear = -0.01", "linear = 0.3")).unwrap_err();
        assert!(e.contains("`rl.droop.linear`"), "{e}");
        let e = parse_text(&format!("{good}per_deg_z = 0.0\n")).unwrap_err();
        assert!(e.contains("per_deg_z"), "{e}");
        let e = parse_text(&good.replace("per_deg_ap = 0.0002", "per_deg_ap = 0.5")).unwrap_err();
        assert!(e.contains("`rl.droop.per_deg_ap`"), "{e}");
        let e = parse_text(&good.replace("per_deg_ap = 0.0002", "per_deg_ap = nan")).unwrap_err();
        assert!(e.contains("`rl.droop.per_deg_ap`"), "{e}");
    }

    #[test]
    fn a_generalized_play_loads_back_exactly_and_bad_tables_are_named_by_key() {
        let mut g = GeneralizedPlay {
            first_knot_rad: -1.5,
            knot_step_rad: 0.25,
            count: MAX_KNOTS as u8,
            rising_rad: [0.0; MAX_KNOTS],
            falling_rad: [0.0; MAX_KNOTS],
            rate_lag_s: 0.003,
            narrowing_per_rad2: 0.4,
        };
        for j in 0..MAX_KNOTS {
            let x = g.knot(j);
            g.rising_rad[j] = (if x < 0.0 { 1.3 * x } else { 0.9 * x } - 0.06) as f32;
            g.falling_rad[j] = (if x > 0.0 { 1.3 * x } else { 0.9 * x } + 0.07) as f32;
        }
        let mut p = CatheterParams::<4>::default();
        p.hysteresis[0] = AxisHysteresis {
            backlash: Some(Backlash {
                rising_rad: 0.07,
                falling_rad: 0.06,
            }),
            generalized: Some(g),
            ..AxisHysteresis::default()
        };
        let good = to_toml(&p, &FitReport::default(), "").unwrap();
        assert!(
            good.contains("[ap.generalized]") && !good.contains("pi_linear"),
            "{good}"
        );
        assert_eq!(parse_text(&good).unwrap(), p);
        // The file with its `[ap.generalized]` table (the last one) replaced by `table`.
        let head = good.split("[ap.generalized]").next().unwrap().to_owned();
        let with = |table: &str| format!("{head}[ap.generalized]\n{table}");
        let list = |v: &[f64]| format!("{v:?}");
        let rising: Vec<f64> = g
            .rising_rad
            .iter()
            .map(|r| f64::from(*r).to_degrees())
            .collect();
        let falling: Vec<f64> = g
            .falling_rad
            .iter()
            .map(|r| f64::from(*r).to_degrees())
            .collect();
        let table = |r: &[f64], f: &[f64]| {
            format!(
                "first_knot_deg = -85.9\nknot_step_deg = 14.3\nrising_deg = {}\nfalling_deg = {}\nrate_lag_s = 0.003\n",
                list(r),
                list(f)
            )
        };
        assert!(parse_text(&with(&table(&rising, &falling))).is_ok());
        let e = parse_text(&with(&table(&rising, &falling[..12]))).unwrap_err();
        assert!(
            e.contains("`ap.generalized.falling_deg` has 12 entries"),
            "{e}"
        );
        let longer: Vec<f64> = [-100.0].iter().chain(&rising).copied().collect();
        let e = parse_text(&with(&table(&longer, &longer))).unwrap_err();
        assert!(
            e.contains("`ap.generalized.rising_deg` has 14 entries"),
            "{e}"
        );
        let e = parse_text(&with(&table(&rising[..1], &falling[..1]))).unwrap_err();
        assert!(
            e.contains("`ap.generalized.rising_deg` has 1 entries"),
            "{e}"
        );
        let missing = table(&rising, &falling).replace("rate_lag_s = 0.003\n", "");
        let e = parse_text(&with(&missing)).unwrap_err();
        assert!(e.contains("rate_lag_s"), "{e}");
        let unknown = table(&rising, &falling).replace("knot_step_deg", "knot_spacing_deg");
        let e = parse_text(&with(&unknown)).unwrap_err();
        assert!(e.contains("knot_spacing_deg"), "{e}");
        let mut crossed = rising.clone();
        crossed[6] = falling[6] + 1.0;
        let e = parse_text(&with(&table(&crossed, &falling))).unwrap_err();
        assert!(e.contains("[ap.generalized]"), "{e}");
    }

    #[test]
    fn invalid_values_name_the_file_and_key() {
        let dir = std::env::temp_dir().join(format!("zs-cal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cal.toml");
        std::fs::write(&path, full().replace("l0_m = 0.06", "l0_m = -1.0")).unwrap();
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
