//! The core's hysteresis compensators as stateful Python classes. `compensate` takes one
//! sample; `apply` runs a whole sequence in Rust (GIL released) as repeated `compensate` calls
//! would. Either leaves the state unchanged when it refuses its input.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use zeroslack_core::compensate::{
    Compensator, CompensatorConfig, DirectionalShift, NoCompensation,
};

use crate::arrays::{Rows, map_rows, read_vector, to_values};
use crate::errors::CoreError;

fn check_dt(dt: f64) -> PyResult<()> {
    if dt.is_finite() && dt >= 0.0 {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "dt must be finite and >= 0 (s), got {dt}"
        )))
    }
}

/// One sample through `c`, committed only when input and output are finite.
fn compensate_one<C: Compensator + Clone>(c: &mut C, desired: f64, dt: f64) -> PyResult<f64> {
    check_dt(dt)?;
    if !desired.is_finite() {
        return Err(PyValueError::new_err(format!(
            "desired = {desired}: desired angle is NaN or infinite"
        )));
    }
    let mut next = c.clone();
    let out = next.compensate(desired, dt);
    if !out.is_finite() {
        return Err(PyValueError::new_err(format!(
            "desired = {desired}: the result is NaN or infinite"
        )));
    }
    *c = next;
    Ok(out)
}

/// A sequence `desired` (rad, shape (M,)) sampled every `dt` (s) through `c`, in order;
/// committed only when every row succeeds.
fn apply_all<'py, C: Compensator + Clone + Send>(
    py: Python<'py>,
    c: &mut C,
    desired: &Bound<'py, PyAny>,
    dt: f64,
) -> PyResult<Bound<'py, PyAny>> {
    check_dt(dt)?;
    let data = read_vector(desired, "desired")?;
    let rows = Rows::batch(data, 1);
    let mut next = c.clone();
    let out = map_rows::<1, 1, _>(py, &rows, "desired", |[d]| {
        if !d.is_finite() {
            return Err(CoreError::NonFinite("the desired angle"));
        }
        Ok([next.compensate(d, dt)])
    })?;
    *c = next;
    to_values(py, out, &rows.lead)
}

/// The paper's hysteresis compensator on one axis: ``commanded = desired + s`` with
/// ``s -> +width/2`` while the desired angle rises and ``-width/2`` while it falls, the
/// direction decided by a play operator of width ``deadband`` (rad; ``None``: the paper's
/// 0.5 degree) and the shift swinging over ``ramp_s`` seconds (0: a step). Stateful.
#[pyclass(module = "zeroslack", name = "DirectionalShift")]
#[derive(Debug, Clone)]
pub struct PyDirectionalShift {
    inner: DirectionalShift,
    width: f64,
    deadband: f64,
    ramp_s: f64,
}

/// The paper's deadband (rad), from the core's `CompensatorConfig::paper()`.
fn paper_config() -> (f64, f64, f64) {
    match CompensatorConfig::paper() {
        CompensatorConfig::Directional {
            width,
            deadband,
            ramp_s,
        } => (width, deadband, ramp_s),
        CompensatorConfig::None => (0.0, 0.0, 0.0),
    }
}

#[pymethods]
impl PyDirectionalShift {
    #[new]
    #[pyo3(signature = (width, deadband = None, ramp_s = 0.0))]
    fn new(width: f64, deadband: Option<f64>, ramp_s: f64) -> PyResult<Self> {
        let deadband = deadband.unwrap_or(paper_config().1);
        let inner = DirectionalShift::new(width, deadband, ramp_s).map_err(CoreError::from)?;
        Ok(Self {
            inner,
            width,
            deadband,
            ramp_s,
        })
    }

    /// The paper's +-10 degree step (width 20 degrees) with a 0.5 degree deadband.
    #[staticmethod]
    fn paper() -> PyResult<Self> {
        let (width, deadband, ramp_s) = paper_config();
        Self::new(width, Some(deadband), ramp_s)
    }

    /// Backlash width (rad); the shift is +-width/2.
    #[getter]
    fn width(&self) -> f64 {
        self.width
    }

    /// Reversal (rad) of the desired angle that flips the direction of motion.
    #[getter]
    fn deadband(&self) -> f64 {
        self.deadband
    }

    /// Time (s) for the shift to swing from -width/2 to +width/2.
    #[getter]
    fn ramp_s(&self) -> f64 {
        self.ramp_s
    }

    /// Current direction of motion: +1 rising, -1 falling, 0 not yet known.
    #[getter]
    fn direction(&self) -> f64 {
        self.inner.direction()
    }

    /// The angle to command (rad) for ``desired`` (rad), ``dt`` (s, finite, >= 0) after
    /// the previous call.
    fn compensate(&mut self, desired: f64, dt: f64) -> PyResult<f64> {
        compensate_one(&mut self.inner, desired, dt)
    }

    /// ``compensate`` over a sequence ``desired`` (rad, shape (M,)) sampled every ``dt``
    /// (s), continuing from the current state; returns shape (M,). On an error (naming the
    /// row) the state is unchanged.
    fn apply<'py>(
        &mut self,
        py: Python<'py>,
        desired: &Bound<'py, PyAny>,
        dt: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        apply_all(py, &mut self.inner, desired, dt)
    }

    /// Forgets the direction of motion, as at power-up.
    fn reset(&mut self) {
        self.inner.reset();
    }

    fn __repr__(&self) -> String {
        format!(
            "DirectionalShift(width={:?}, deadband={:?}, ramp_s={:?})",
            self.width, self.deadband, self.ramp_s
        )
    }
}

/// Commands the desired angle unchanged (the same interface as ``DirectionalShift``).
#[pyclass(module = "zeroslack", name = "NoCompensation")]
#[derive(Debug, Clone, Default)]
pub struct PyNoCompensation {
    inner: NoCompensation,
}

#[pymethods]
impl PyNoCompensation {
    #[new]
    fn new() -> Self {
        Self::default()
    }

    /// ``desired`` itself (rad).
    fn compensate(&mut self, desired: f64, dt: f64) -> PyResult<f64> {
        compensate_one(&mut self.inner, desired, dt)
    }

    /// ``desired`` (rad, shape (M,)) itself, checked to be finite.
    fn apply<'py>(
        &mut self,
        py: Python<'py>,
        desired: &Bound<'py, PyAny>,
        dt: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        apply_all(py, &mut self.inner, desired, dt)
    }

    /// Nothing to forget.
    fn reset(&mut self) {
        self.inner.reset();
    }

    fn __repr__(&self) -> String {
        "NoCompensation()".to_owned()
    }
}
