//! `zeroslack.Model`: the paper's model (eqs 1-3) and the minimum-energy tension allocation of
//! the core, over numpy rows and batches.
//!
//! - `forward(y)`: `q = K^-1 D G^-1 y` (1/m) from tendon displacements `y` (m), eq (3);
//! - `allocate(q)`: `tau = argmin 0.5 |tau|^2` with `D tau = K q`, `tmin <= tau <= tmax` (N);
//! - `inverse(q)`: `y = G tau(q)` (m), eq (2) applied to the allocation;
//! - `motor_positions(q)`: `spool_ratio * y` (m from the zero-tension contact).

use nalgebra::SMatrix;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use zeroslack_core::{Allocator, Model};

use crate::arrays::{map_rows_parallel, read_rows, to_array};
use crate::dispatch::dispatch;
use crate::errors::CoreError;
use crate::params::{AnyParams, PyCatheterParams};

/// The core's model and allocator for one catheter of `N` tendons.
#[derive(Debug, Clone)]
pub struct Kernel<const N: usize> {
    model: Model<N>,
    allocator: Allocator<N>,
}

#[allow(clippy::large_enum_variant)]
mod kernels {
    use super::Kernel;
    use crate::dispatch::tendon_enum;

    tendon_enum!(
        /// A model for any supported number of tendons.
        #[derive(Debug, Clone)]
        AnyKernel,
        Kernel
    );
}
use kernels::AnyKernel;

/// `m` as a row-major float64 array (nalgebra stores columns first).
fn matrix<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &SMatrix<f64, R, C>,
) -> PyResult<Bound<'py, PyAny>> {
    to_array(py, m.transpose().as_slice().to_vec(), &[R], C)
}

impl<const N: usize> Kernel<N> {
    fn new(params: &zeroslack_core::CatheterParams<N>) -> Result<Self, CoreError> {
        Ok(Self {
            model: Model::new(*params)?,
            allocator: Allocator::new(params)?,
        })
    }

    fn tensions(&self, q: [f64; 2]) -> Result<[f64; N], CoreError> {
        Ok(self.allocator.allocate(q)?.tension)
    }

    fn displacements(&self, q: [f64; 2]) -> Result<[f64; N], CoreError> {
        Ok(self.model.tendon_displacement(&self.tensions(q)?)?)
    }

    fn forward<'py>(&self, y: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let py = y.py();
        let rows = read_rows(y, "y", N)?;
        let out = map_rows_parallel::<N, 2, _>(py, &rows, "y", |y| Ok(self.model.forward(&y)?))?;
        to_array(py, out, &rows.lead, 2)
    }

    fn allocate<'py>(&self, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let py = q.py();
        let rows = read_rows(q, "q", 2)?;
        let out = map_rows_parallel::<2, N, _>(py, &rows, "q", |q| self.tensions(q))?;
        to_array(py, out, &rows.lead, N)
    }

    fn inverse<'py>(&self, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let py = q.py();
        let rows = read_rows(q, "q", 2)?;
        let out = map_rows_parallel::<2, N, _>(py, &rows, "q", |q| self.displacements(q))?;
        to_array(py, out, &rows.lead, N)
    }

    fn motor_positions<'py>(&self, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let py = q.py();
        let rows = read_rows(q, "q", 2)?;
        let out = map_rows_parallel::<2, N, _>(py, &rows, "q", |q| {
            Ok(self.model.motor_from_tendon(&self.displacements(q)?))
        })?;
        to_array(py, out, &rows.lead, N)
    }
}

/// The paper's model, eqs (1)-(3), and the minimum-energy tension allocation:
/// ``K q = D tau``, ``y = G tau``, ``q = K^-1 D G^-1 y``, with
/// ``tau = argmin 0.5 |tau|^2`` subject to ``D tau = K q`` and ``tmin <= tau <= tmax``.
///
/// Immutable; pickles (for multiprocessing and Dask) as its parameters.
#[pyclass(module = "zeroslack", name = "Model", frozen)]
#[derive(Debug, Clone)]
pub struct PyModel {
    kernel: AnyKernel,
}

#[pymethods]
impl PyModel {
    #[new]
    fn new(params: &Bound<'_, PyCatheterParams>) -> PyResult<Self> {
        let kernel = dispatch!(AnyParams, &params.get().params, p => {
            AnyKernel::from(Kernel::new(p)?)
        });
        Ok(Self { kernel })
    }

    /// The parameters the model was built from.
    #[getter]
    fn params(&self) -> PyCatheterParams {
        dispatch!(AnyKernel, &self.kernel, k => AnyParams::from(*k.model.params()).into())
    }

    /// Number of tendons N.
    #[getter]
    fn n_tendons(&self) -> usize {
        dispatch!(AnyKernel, &self.kernel, k => k.model.params().dx.len())
    }

    /// Bending stiffness ``diag(kb_x, kb_y)`` (N*m^2), shape (2, 2).
    #[getter(K)]
    fn k<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        dispatch!(AnyKernel, &self.kernel, k => matrix(py, k.model.k()))
    }

    /// Moment arms (m), shape (2, N): column i is ``[-dy_i, dx_i]``.
    #[getter(D)]
    fn d<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        dispatch!(AnyKernel, &self.kernel, k => matrix(py, k.model.d()))
    }

    /// Compliance ``D^T l0 K^-1 D + diag(lt / kt)`` (m/N), shape (N, N).
    #[getter(G)]
    fn g<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        dispatch!(AnyKernel, &self.kernel, k => matrix(py, k.model.g()))
    }

    /// Curvature ``q = K^-1 D G^-1 y`` (1/m) from tendon displacements ``y`` (m):
    /// (N,) -> (2,), (M, N) -> (M, 2), (..., N) -> (..., 2).
    fn forward<'py>(&self, y: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        dispatch!(AnyKernel, &self.kernel, k => k.forward(y))
    }

    /// Minimum-energy tensions (N) holding curvature ``q`` (1/m): (2,) -> (N,),
    /// (M, 2) -> (M, N), (..., 2) -> (..., N). Raises ``InfeasibleError`` naming the row
    /// when no tensions in ``[tmin, tmax]`` do.
    fn allocate<'py>(&self, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        dispatch!(AnyKernel, &self.kernel, k => k.allocate(q))
    }

    /// Tendon displacements ``y = G tau(q)`` (m) for curvature ``q`` (1/m):
    /// (2,) -> (N,), (M, 2) -> (M, N), (..., 2) -> (..., N). ``forward(inverse(q)) == q``.
    fn inverse<'py>(&self, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        dispatch!(AnyKernel, &self.kernel, k => k.inverse(q))
    }

    /// Motor positions ``spool_ratio * y`` (m from the zero-tension contact) for
    /// curvature ``q`` (1/m): (2,) -> (N,), (M, 2) -> (M, N), (..., 2) -> (..., N). Stroke
    /// limits are not checked here (the control step does).
    fn motor_positions<'py>(&self, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        dispatch!(AnyKernel, &self.kernel, k => k.motor_positions(q))
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let params = Bound::new(py, slf.get().params())?;
        let args = PyTuple::new(py, [params])?;
        PyTuple::new(py, [slf.get_type().into_any(), args.into_any()])
    }

    fn __repr__(&self) -> String {
        format!("Model(n_tendons={})", self.n_tendons())
    }
}
