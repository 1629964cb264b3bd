//! The controller's calibration of one catheter: geometry, stiffnesses, tension bounds and the
//! actuator limits. These are the values the paper identifies (K and D by the calibration loop,
//! L0, Lt and Kt by measurement); the plant's true values live elsewhere and are never read here.

use core::fmt;

use crate::hysteresis::{AxisHysteresis, HysteresisError};
use crate::num::{all_finite, hypot};

/// Parameters of an `N`-tendon bending section and its drive, in SI units.
///
/// Tendon `i` runs at offset `(dx[i], dy[i])` from the central axis; pulling it with tension
/// `T_i` produces the moment of eq (1): `Kb_x kx = -sum dy_i T_i`, `Kb_y ky = sum dx_i T_i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CatheterParams<const N: usize> {
    /// Undeformed length of the bending section `l0` (m). Default 60 mm: an estimate for a
    /// 10 Fr AcuNav-type ICE catheter (DESIGN.md).
    pub l0: f64,
    /// Bending stiffness `Kb` about the x and y axes (N*m^2). Default 2e-4 N*m^2 for both: an
    /// estimate that puts 160 degrees of deflection at about 8 N of tendon tension difference.
    pub kb: [f64; 2],
    /// x offset of each tendon from the central axis (m). Default: tendons at 0, 90, 180 and 270
    /// degrees on a 1.2 mm radius (DESIGN.md estimate for a 3.3 mm outer diameter).
    pub dx: [f64; N],
    /// y offset of each tendon from the central axis (m).
    pub dy: [f64; N],
    /// Unstretched length of each tendon `l_t` (m). Default 1 m (catheter shaft length estimate).
    pub lt: [f64; N],
    /// Length-normalised stiffness of each tendon `k_t = E A` (N). Default 6.3e3 N: a 0.2 mm
    /// steel tendon stretches about 0.16 mm per newton over 1 m (DESIGN.md).
    pub kt: [f64; N],
    /// Minimum tension of every tendon at the spool (N): the zero-slack bound. A tendon pulled
    /// through its sheath keeps `exp(-mu Phi)` of it at the tip (the capstan equation, `mu` the
    /// sheath's friction coefficient, `Phi` its routing's total wrap), so the bound at the
    /// spool is the tip's minimum times `exp(mu Phi)`. Default 2.5 N: 0.5 N at the tip through
    /// about 450 degrees of routing at `mu` 0.2 (estimate).
    pub tmin: f64,
    /// Maximum tension of every tendon (N). Default 30 N: 3 x the motor's ~10 N peak force.
    pub tmax: f64,
    /// Motor displacement per unit tendon displacement; tendon tension per unit motor force.
    /// Default 3.0: the paper's 3:1 spool.
    pub spool_ratio: f64,
    /// Usable motor stroke (m). Default 80 mm: the LM 1483-080-11-C's part number.
    pub stroke: f64,
    /// Largest motor force the drive may command (N). Default 10 N: the LM 1483's peak force
    /// (estimate, not from a datasheet; about 3.6 N continuous).
    pub motor_force_max: f64,
    /// Largest bending angle the envelope allows in any plane (rad). Default 160 degrees: the
    /// deflection of an AcuNav-type catheter each way.
    pub max_bending_angle: f64,
    /// Hysteresis of the AP and RL axes as calibrated (backlash, fitted model, droop),
    /// each along its axis of the layout's frame ([`Self::layout_rotation`],
    /// [`crate::control`]): AP and RL themselves on a symmetric layout. Default: nothing
    /// measured.
    pub hysteresis: [AxisHysteresis; 2],
}

/// Why a set of parameters was refused. Each variant names the offending field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamError {
    /// A value is NaN or infinite.
    NonFinite(&'static str),
    /// A length, stiffness or limit that must be strictly positive is not.
    NotPositive(&'static str),
    /// `tmin` is negative or larger than `tmax`.
    TensionBounds,
    /// The tendon layout cannot produce moments about both axes (rank of D below 2).
    RankDeficient,
    /// The tendon compliance matrix G is not positive definite (cannot happen for valid
    /// lengths and stiffnesses; reported rather than assumed).
    SingularCompliance,
    /// A value is outside its physical range (for example a bending envelope past 180 degrees).
    OutOfRange(&'static str),
    /// A list of per-tendon values has the wrong length.
    TendonCount,
    /// The hysteresis of an axis (0: AP, 1: RL) is invalid.
    Hysteresis(usize, HysteresisError),
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFinite(k) => write!(f, "`{k}` must be finite"),
            Self::NotPositive(k) => write!(f, "`{k}` must be greater than zero"),
            Self::TensionBounds => write!(f, "tension bounds must satisfy 0 <= tmin <= tmax"),
            Self::RankDeficient => write!(
                f,
                "tendon offsets (dx, dy) must span both bending axes (D has rank < 2)"
            ),
            Self::SingularCompliance => write!(f, "compliance matrix G is not positive definite"),
            Self::OutOfRange(k) => write!(f, "`{k}` is outside its physical range"),
            Self::TendonCount => write!(f, "per-tendon lists must all have one entry per tendon"),
            Self::Hysteresis(axis, e) => {
                write!(f, "{} axis: {e}", if *axis == 0 { "AP" } else { "RL" })
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ParamError {}

impl<const N: usize> CatheterParams<N> {
    /// Tendons spaced evenly on a circle of radius `r` (m), the first at +x, with the other
    /// values at their defaults.
    pub fn symmetric(r: f64) -> Self {
        let mut dx = [0.0; N];
        let mut dy = [0.0; N];
        for (i, (x, y)) in dx.iter_mut().zip(dy.iter_mut()).enumerate() {
            let phi = 2.0 * core::f64::consts::PI * (i as f64) / (N as f64);
            *x = r * libm::cos(phi);
            *y = r * libm::sin(phi);
        }
        Self {
            l0: 0.060,
            kb: [2e-4, 2e-4],
            dx,
            dy,
            lt: [1.0; N],
            kt: [6.3e3; N],
            tmin: 2.5,
            tmax: 30.0,
            spool_ratio: 3.0,
            stroke: 0.080,
            motor_force_max: 10.0,
            max_bending_angle: 160.0_f64.to_radians(),
            hysteresis: [AxisHysteresis::default(); 2],
        }
    }

    /// Checks every field; `Ok(())` means every model built from these parameters is well posed.
    pub fn validate(&self) -> Result<(), ParamError> {
        let scalars: [(&'static str, f64); 8] = [
            ("l0", self.l0),
            ("kb", self.kb[0]),
            ("kb", self.kb[1]),
            ("spool_ratio", self.spool_ratio),
            ("stroke", self.stroke),
            ("motor_force_max", self.motor_force_max),
            ("max_bending_angle", self.max_bending_angle),
            ("tmax", self.tmax),
        ];
        for (name, v) in scalars {
            if !v.is_finite() {
                return Err(ParamError::NonFinite(name));
            }
            if v <= 0.0 {
                return Err(ParamError::NotPositive(name));
            }
        }
        if !self.tmin.is_finite() {
            return Err(ParamError::NonFinite("tmin"));
        }
        if self.tmin < 0.0 || self.tmin > self.tmax {
            return Err(ParamError::TensionBounds);
        }
        if self.max_bending_angle > core::f64::consts::PI {
            return Err(ParamError::OutOfRange("max_bending_angle"));
        }
        for (name, list) in [("dx", &self.dx), ("dy", &self.dy)] {
            if !all_finite(list) {
                return Err(ParamError::NonFinite(name));
            }
        }
        for (name, list) in [("lt", &self.lt), ("kt", &self.kt)] {
            if !all_finite(list) {
                return Err(ParamError::NonFinite(name));
            }
            if list.iter().any(|v| *v <= 0.0) {
                return Err(ParamError::NotPositive(name));
            }
        }
        if N < 3 {
            // Two tendons cannot hold both axes with tension bounded below.
            return Err(ParamError::TendonCount);
        }
        // rank(D) = 2 iff some pair of moment arms is not parallel. Compare the largest 2x2
        // minor with the arms' scale so the test does not depend on units.
        let mut scale: f64 = 0.0;
        for (x, y) in self.dx.iter().zip(self.dy.iter()) {
            scale = scale.max(hypot(*x, *y));
        }
        let mut minor: f64 = 0.0;
        for (i, (xi, yi)) in self.dx.iter().zip(self.dy.iter()).enumerate() {
            for (xj, yj) in self.dx.iter().zip(self.dy.iter()).skip(i + 1) {
                minor = minor.max((xi * yj - yi * xj).abs());
            }
        }
        if !(scale > 0.0 && minor > 1e-9 * scale * scale) {
            return Err(ParamError::RankDeficient);
        }
        for (axis, h) in self.hysteresis.iter().enumerate() {
            h.validate().map_err(|e| ParamError::Hysteresis(axis, e))?;
        }
        Ok(())
    }

    /// The rotation (rad) of the tendon layout about the catheter's axis from
    /// [`Self::symmetric`]'s (the first tendon at +x): the `N`-fold mean angle
    /// `atan2(sum sin(N a_i), sum cos(N a_i)) / N`, `a_i = atan2(dy_i, dx_i)`, in
    /// `[-pi/N, pi/N]`. Exact for an evenly spaced layout turned by less than `pi/N`; 0 when
    /// the tendons' angles cancel.
    pub fn layout_rotation(&self) -> f64 {
        let n = N as f64;
        let (mut s, mut c) = (0.0, 0.0);
        for (x, y) in self.dx.iter().zip(self.dy.iter()) {
            let a = n * libm::atan2(*y, *x);
            s += libm::sin(a);
            c += libm::cos(a);
        }
        let phi = libm::atan2(s, c) / n;
        if phi.is_finite() { phi } else { 0.0 }
    }

    /// Tendon `i`'s column of D (eq 1): `[-dy_i, dx_i]` (m).
    pub fn moment_arms(&self) -> [[f64; 2]; N] {
        let mut d = [[0.0; 2]; N];
        for (col, (x, y)) in d.iter_mut().zip(self.dx.iter().zip(self.dy.iter())) {
            *col = [-*y, *x];
        }
        d
    }
}

impl CatheterParams<4> {
    /// The paper's robot: a 10 Fr ICE catheter with four tendons at 0/90/180/270 degrees on a
    /// 1.2 mm radius. See each field for the source of its value.
    pub fn paper_default() -> Self {
        Self::symmetric(1.2e-3)
    }
}

impl Default for CatheterParams<4> {
    fn default() -> Self {
        Self::paper_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid() {
        assert_eq!(CatheterParams::<4>::default().validate(), Ok(()));
        assert_eq!(CatheterParams::<3>::symmetric(1e-3).validate(), Ok(()));
        assert_eq!(CatheterParams::<8>::symmetric(1e-3).validate(), Ok(()));
    }

    #[test]
    fn each_bad_value_is_named() {
        let good = CatheterParams::<4>::default();
        let mut p = good;
        p.l0 = f64::NAN;
        assert_eq!(p.validate(), Err(ParamError::NonFinite("l0")));
        let mut p = good;
        p.kt[2] = 0.0;
        assert_eq!(p.validate(), Err(ParamError::NotPositive("kt")));
        let mut p = good;
        p.tmin = 40.0;
        assert_eq!(p.validate(), Err(ParamError::TensionBounds));
        let mut p = good;
        p.dy = [0.0; 4];
        assert_eq!(p.validate(), Err(ParamError::RankDeficient));
        let mut p = good;
        p.dx[1] = f64::INFINITY;
        assert_eq!(p.validate(), Err(ParamError::NonFinite("dx")));
        let mut p = good;
        p.max_bending_angle = 4.0;
        assert_eq!(
            p.validate(),
            Err(ParamError::OutOfRange("max_bending_angle"))
        );
    }

    #[test]
    fn the_layout_rotation_is_the_turn_from_the_symmetric_layout() {
        assert!(CatheterParams::<4>::default().layout_rotation().abs() < 1e-15);
        assert!(
            CatheterParams::<3>::symmetric(0.002)
                .layout_rotation()
                .abs()
                < 1e-15
        );
        for deg in [-44.0, -15.0, -0.3, 0.0, 2.0, 15.0, 30.0, 44.0] {
            let phi = f64::to_radians(deg);
            let mut p = CatheterParams::<4>::default();
            for (x, y) in p.dx.iter_mut().zip(p.dy.iter_mut()) {
                let (a, r) = (y.atan2(*x) + phi, x.hypot(*y));
                (*x, *y) = (r * a.cos(), r * a.sin());
            }
            assert!((p.layout_rotation() - phi).abs() < 1e-12, "{deg}");
        }
    }

    #[test]
    fn symmetric_layout_matches_the_paper() {
        let p = CatheterParams::<4>::default();
        let d = p.moment_arms();
        // Tendon 0 at +x: pulling it makes ky positive (bends toward +x).
        assert!((d[0][1] - 1.2e-3).abs() < 1e-15 && d[0][0].abs() < 1e-15);
        // Tendon 1 at +y: pulling it makes kx negative.
        assert!((d[1][0] + 1.2e-3).abs() < 1e-15);
    }
}
