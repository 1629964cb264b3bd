//! The paper's linear model of the bending section, eqs (1)-(3), and the spool between tendon
//! and motor.
//!
//! - eq (1): `K q = D tau`, with `K = diag(Kb_x, Kb_y)` and `D` of columns `[-dy_i, dx_i]`;
//! - eq (2): `y = G tau`, `G = D^T L0 K^-1 D + Lt Kt^-1` (the conservation of strain);
//! - eq (3): `q = K^-1 D G^-1 y`.
//!
//! `y` is each tendon's displacement (m, positive when pulled) from where it is straight and
//! unloaded; the motor moves `spool_ratio` times as far and feels `1/spool_ratio` of the tension.

use nalgebra::{Cholesky, SMatrix, SVector};

use crate::num::all_finite;
use crate::params::{CatheterParams, ParamError};

/// A 2x2 matrix (K).
pub type Mat2 = SMatrix<f64, 2, 2>;

/// Errors of the model's maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelError {
    /// An input value is NaN or infinite.
    NonFinite,
}

impl core::fmt::Display for ModelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite => write!(f, "input contains NaN or infinity"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ModelError {}

/// The model of eqs (1)-(3) for one set of parameters, with its matrices precomputed.
#[derive(Debug, Clone)]
pub struct Model<const N: usize> {
    params: CatheterParams<N>,
    k: Mat2,
    d: SMatrix<f64, 2, N>,
    g: SMatrix<f64, N, N>,
    /// `K^-1 D G^-1`: the forward kinematics of eq (3) as one 2xN matrix.
    forward: SMatrix<f64, 2, N>,
}

impl<const N: usize> Model<N> {
    /// Validates `params` and precomputes K, D, G and the forward map.
    pub fn new(params: CatheterParams<N>) -> Result<Self, ParamError> {
        params.validate()?;
        let k = Mat2::new(params.kb[0], 0.0, 0.0, params.kb[1]);
        let mut d = SMatrix::<f64, 2, N>::zeros();
        for (mut col, arm) in d.column_iter_mut().zip(params.moment_arms().iter()) {
            col.copy_from_slice(arm);
        }
        let k_inv = Mat2::new(1.0 / params.kb[0], 0.0, 0.0, 1.0 / params.kb[1]);
        let mut g: SMatrix<f64, N, N> = d.transpose() * k_inv * d * params.l0;
        for (i, (lt, kt)) in params.lt.iter().zip(params.kt.iter()).enumerate() {
            if let Some(gii) = g.get_mut((i, i)) {
                *gii += lt / kt;
            }
        }
        let chol = Cholesky::new(g).ok_or(ParamError::SingularCompliance)?;
        // K^-1 D G^-1 = (G^-1 D^T K^-1)^T, G symmetric.
        let forward = (chol.solve(&(d.transpose() * k_inv))).transpose();
        // A subnormal kt or a huge offset makes G overflow even for finite parameters.
        if !all_finite(forward.as_slice()) || !all_finite(g.as_slice()) {
            return Err(ParamError::SingularCompliance);
        }
        Ok(Self {
            params,
            k,
            d,
            g,
            forward,
        })
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &CatheterParams<N> {
        &self.params
    }

    /// Bending stiffness matrix `K = diag(Kb_x, Kb_y)` (N*m^2), eq (1).
    pub fn k(&self) -> &Mat2 {
        &self.k
    }

    /// Moment-arm matrix `D` (m), eq (1): column `i` is `[-dy_i, dx_i]`.
    pub fn d(&self) -> &SMatrix<f64, 2, N> {
        &self.d
    }

    /// Compliance matrix `G` (m/N), eq (2).
    pub fn g(&self) -> &SMatrix<f64, N, N> {
        &self.g
    }

    /// Moment the tensions produce, `D tau` (N*m), eq (1).
    pub fn moment(&self, tau: &[f64; N]) -> [f64; 2] {
        let m = self.d * SVector::<f64, N>::from_column_slice(tau);
        [m.x, m.y]
    }

    /// Curvature in static equilibrium under tensions `tau` (N): `q = K^-1 D tau` (1/m), eq (1).
    pub fn curvature_from_tension(&self, tau: &[f64; N]) -> Result<[f64; 2], ModelError> {
        if !all_finite(tau) {
            return Err(ModelError::NonFinite);
        }
        let m = self.moment(tau);
        Ok([m[0] / self.params.kb[0], m[1] / self.params.kb[1]])
    }

    /// Moment needed to hold curvature `q` (1/m): `K q` (N*m).
    pub fn moment_for(&self, q: [f64; 2]) -> [f64; 2] {
        [self.params.kb[0] * q[0], self.params.kb[1] * q[1]]
    }

    /// Tendon displacements under tensions `tau` (N): `y = G tau` (m), eq (2).
    pub fn tendon_displacement(&self, tau: &[f64; N]) -> Result<[f64; N], ModelError> {
        if !all_finite(tau) {
            return Err(ModelError::NonFinite);
        }
        let y = self.g * SVector::<f64, N>::from_column_slice(tau);
        Ok(y.into())
    }

    /// Forward kinematics `q = K^-1 D G^-1 y` (1/m) from tendon displacements `y` (m), eq (3).
    pub fn forward(&self, y: &[f64; N]) -> Result<[f64; 2], ModelError> {
        if !all_finite(y) {
            return Err(ModelError::NonFinite);
        }
        let q = self.forward * SVector::<f64, N>::from_column_slice(y);
        Ok([q.x, q.y])
    }

    /// Motor positions (m from the tendons' unloaded contact point) for tendon displacements
    /// `y` (m): `m = spool_ratio * y`.
    pub fn motor_from_tendon(&self, y: &[f64; N]) -> [f64; N] {
        y.map(|v| v * self.params.spool_ratio)
    }

    /// Tendon displacements (m) for motor positions `m` (m): `y = m / spool_ratio`.
    pub fn tendon_from_motor(&self, m: &[f64; N]) -> [f64; N] {
        m.map(|v| v / self.params.spool_ratio)
    }

    /// Tendon tension (N) for a motor force (N) through the spool: `T = spool_ratio * F`.
    pub fn tension_from_motor_force(&self, f: &[f64; N]) -> [f64; N] {
        f.map(|v| v * self.params.spool_ratio)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model<4> {
        Model::new(CatheterParams::default()).unwrap()
    }

    #[test]
    fn matrices_match_hand_derivation() {
        let m = model();
        let r = 1.2e-3;
        // D for tendons at +x, +y, -x, -y: columns [-dy, dx].
        let d = m.d();
        let expect = [[0.0, r], [-r, 0.0], [0.0, -r], [r, 0.0]];
        for (j, col) in expect.iter().enumerate() {
            assert!((d[(0, j)] - col[0]).abs() < 1e-15);
            assert!((d[(1, j)] - col[1]).abs() < 1e-15);
        }
        // G = D^T L0 K^-1 D + Lt/Kt: opposite tendons couple with -r^2 l0/Kb, neighbours 0.
        let a = r * r * 0.06 / 2e-4;
        let c = 1.0 / 6.3e3;
        let g = m.g();
        assert!((g[(0, 0)] - (a + c)).abs() < 1e-15);
        assert!((g[(0, 2)] + a).abs() < 1e-15);
        assert!(g[(0, 1)].abs() < 1e-15);
        assert!((g[(1, 3)] + a).abs() < 1e-15);
    }

    #[test]
    fn forward_inverts_displacement_of_tensions() {
        let m = model();
        let tau = [3.0, 0.5, 0.5, 7.25];
        let y = m.tendon_displacement(&tau).unwrap();
        let q = m.forward(&y).unwrap();
        let q_direct = m.curvature_from_tension(&tau).unwrap();
        for (a, b) in q.iter().zip(q_direct.iter()) {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{a} vs {b}");
        }
        // Hand value: ky = r (T0 - T2) / Kb, kx = -r (T1 - T3) / Kb.
        assert!((q_direct[1] - 1.2e-3 * 2.5 / 2e-4).abs() < 1e-9);
        assert!((q_direct[0] + 1.2e-3 * (0.5 - 7.25) / 2e-4).abs() < 1e-9);
    }

    #[test]
    fn spool_is_three_to_one() {
        let m = model();
        let mm = m.motor_from_tendon(&[1e-3, 0.0, -1e-3, 2e-3]);
        assert_eq!(mm, [3e-3, 0.0, -3e-3, 6e-3]);
        assert_eq!(m.tendon_from_motor(&mm)[3], 2e-3);
        assert_eq!(m.tension_from_motor_force(&[1.0; 4]), [3.0; 4]);
    }

    #[test]
    fn non_finite_inputs_are_errors() {
        let m = model();
        assert_eq!(
            m.forward(&[f64::NAN, 0.0, 0.0, 0.0]),
            Err(ModelError::NonFinite)
        );
        assert_eq!(
            m.tendon_displacement(&[f64::INFINITY, 0.0, 0.0, 0.0]),
            Err(ModelError::NonFinite)
        );
    }
}
