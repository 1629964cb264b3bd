//! The controller's calibration as carried by [`super::HostMsg::LoadCalibration`]: the fields of
//! [`CatheterParams`] with per-tendon arrays as bounded vectors, so one message type serves any
//! tendon count up to [`MAX_TENDONS`]. The hysteresis a calibration measured travels with it,
//! so the board's calibrated compensators use the same values the host identified.

use heapless::Vec;
use postcard_schema::Schema;
use serde::{Deserialize, Serialize};

use super::frame::{MAX_PAYLOAD, crc32};
use crate::MAX_TENDONS;
use crate::hysteresis::AxisHysteresis;
use crate::params::{CatheterParams, ParamError};

/// [`CatheterParams`] on the wire. Each field mirrors the field of the same stem there (same
/// SI unit, named in the suffix).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Schema)]
pub struct WireCalibration {
    /// Undeformed length of the bending section `l0` (m).
    pub l0_m: f64,
    /// Bending stiffness `Kb` about x and y (N*m^2).
    pub kb_nm2: [f64; 2],
    /// x offset of each tendon from the central axis (m).
    pub dx_m: Vec<f64, MAX_TENDONS>,
    /// y offset of each tendon from the central axis (m).
    pub dy_m: Vec<f64, MAX_TENDONS>,
    /// Unstretched length of each tendon (m).
    pub lt_m: Vec<f64, MAX_TENDONS>,
    /// Length-normalised stiffness `E A` of each tendon (N).
    pub kt_n: Vec<f64, MAX_TENDONS>,
    /// Minimum tension (N).
    pub tmin_n: f64,
    /// Maximum tension (N).
    pub tmax_n: f64,
    /// Motor displacement per tendon displacement (dimensionless; 3 for a 3:1 spool).
    pub spool_ratio: f64,
    /// Usable motor stroke (m).
    pub stroke_m: f64,
    /// Largest motor force the drive may command (N).
    pub motor_force_max_n: f64,
    /// Largest bending angle of the envelope (rad).
    pub max_bending_angle_rad: f64,
    /// Hysteresis of the AP and RL axes (backlash, fitted model, droop), as calibrated.
    pub hysteresis: [AxisHysteresis; 2],
}

/// Why a [`WireCalibration`] was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibrationError {
    /// A per-tendon list does not have one entry per tendon of the receiver.
    TendonCount {
        /// Tendons of the receiver (`N`).
        expected: usize,
        /// Entries found in the list.
        found: usize,
        /// The list's field name.
        field: &'static str,
    },
    /// The values fail [`CatheterParams::validate`].
    Invalid(ParamError),
    /// The calibration does not fit in one frame's payload: possible only with more than
    /// four tendons and full hysteresis models on both axes.
    TooLarge,
}

impl core::fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::TendonCount {
                expected,
                found,
                field,
            } => write!(
                f,
                "calibration `{field}` has {found} entries, the board has {expected} tendons"
            ),
            Self::Invalid(e) => write!(f, "calibration refused: {e}"),
            Self::TooLarge => write!(f, "calibration does not fit in one frame"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for CalibrationError {}

/// Copies `src` into a bounded vector; `N <= MAX_TENDONS` is checked at compile time by the
/// callers, so nothing is ever dropped.
fn to_vec<const N: usize>(src: &[f64; N]) -> Vec<f64, MAX_TENDONS> {
    let mut v = Vec::new();
    for x in src {
        // Cannot fail: N <= MAX_TENDONS (const assertion in `from_params`).
        let _ = v.push(*x);
    }
    v
}

fn to_array<const N: usize>(
    src: &Vec<f64, MAX_TENDONS>,
    field: &'static str,
) -> Result<[f64; N], CalibrationError> {
    let mut out = [0.0; N];
    if src.len() != N {
        return Err(CalibrationError::TendonCount {
            expected: N,
            found: src.len(),
            field,
        });
    }
    for (o, s) in out.iter_mut().zip(src.iter()) {
        *o = *s;
    }
    Ok(out)
}

impl WireCalibration {
    /// The wire form of `p`, exactly (f64 throughout). `N > MAX_TENDONS` does not compile.
    pub fn from_params<const N: usize>(p: &CatheterParams<N>) -> Self {
        const {
            assert!(
                N <= MAX_TENDONS,
                "more tendons than the wire protocol carries"
            );
        }
        Self {
            l0_m: p.l0,
            kb_nm2: p.kb,
            dx_m: to_vec(&p.dx),
            dy_m: to_vec(&p.dy),
            lt_m: to_vec(&p.lt),
            kt_n: to_vec(&p.kt),
            tmin_n: p.tmin,
            tmax_n: p.tmax,
            spool_ratio: p.spool_ratio,
            stroke_m: p.stroke,
            motor_force_max_n: p.motor_force_max,
            max_bending_angle_rad: p.max_bending_angle,
            hysteresis: p.hysteresis,
        }
    }

    /// The parameters of an `N`-tendon catheter, checked by [`CatheterParams::validate`].
    pub fn to_params<const N: usize>(&self) -> Result<CatheterParams<N>, CalibrationError> {
        let p = CatheterParams {
            l0: self.l0_m,
            kb: self.kb_nm2,
            dx: to_array(&self.dx_m, "dx_m")?,
            dy: to_array(&self.dy_m, "dy_m")?,
            lt: to_array(&self.lt_m, "lt_m")?,
            kt: to_array(&self.kt_n, "kt_n")?,
            tmin: self.tmin_n,
            tmax: self.tmax_n,
            spool_ratio: self.spool_ratio,
            stroke: self.stroke_m,
            motor_force_max: self.motor_force_max_n,
            max_bending_angle: self.max_bending_angle_rad,
            hysteresis: self.hysteresis,
        };
        p.validate().map_err(CalibrationError::Invalid)?;
        Ok(p)
    }

    /// CRC-32 (ISO-HDLC, as zlib) of this calibration's postcard bytes: the `checksum` of
    /// [`super::HostMsg::LoadCalibration`].
    pub fn checksum(&self) -> Result<u32, CalibrationError> {
        let mut buf = [0u8; MAX_PAYLOAD];
        let bytes = postcard::to_slice(self, &mut buf).map_err(|_| CalibrationError::TooLarge)?;
        Ok(crc32(bytes))
    }

    /// True when `checksum` is this calibration's [`Self::checksum`].
    pub fn verify(&self, checksum: u32) -> bool {
        self.checksum() == Ok(checksum)
    }
}

impl super::HostMsg {
    /// `LoadCalibration` for `p`, its checksum filled in.
    pub fn load_calibration<const N: usize>(
        p: &CatheterParams<N>,
    ) -> Result<Self, CalibrationError> {
        let cal = WireCalibration::from_params(p);
        let checksum = cal.checksum()?;
        Ok(Self::LoadCalibration { cal, checksum })
    }
}
