//! Constant-curvature geometry of the core over numpy rows: the tip pose, and bending angles
//! `[ap, rl] = l0 q` (rad) <-> curvature `q` (1/m).

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use zeroslack_core::geometry;

use crate::arrays::{map_rows_parallel, read_rows, to_array, to_values};
use crate::errors::CoreError;

/// Checks `l0` through the core (finite, > 0) so that an empty batch is refused too.
fn check_length(l0: f64) -> Result<(), CoreError> {
    geometry::tip_pose([0.0, 0.0], l0)?;
    Ok(())
}

/// Constant-curvature tip pose ``TipPose(bending_angle_rad, position_m)`` for curvature
/// ``q`` (1/m) and section length ``l0`` (m): ``t = |q| l0``,
/// ``p = [ky (1 - cos t), -kx (1 - cos t), k sin t] / k^2`` (continuous through k = 0).
///
/// ``q`` of shape (..., 2) gives a bending angle of shape (...) and a position of shape
/// (..., 3): one row, shape (2,), gives a float and an array of shape (3,); a batch,
/// shape (M, 2), arrays of shapes (M,) and (M, 3).
#[pyfunction]
pub fn tip_pose<'py>(q: &Bound<'py, PyAny>, l0: f64) -> PyResult<Bound<'py, PyAny>> {
    let py = q.py();
    check_length(l0)?;
    let rows = read_rows(q, "q", 2)?;
    let out = map_rows_parallel::<2, 4, _>(py, &rows, "q", |q| {
        let pose = geometry::tip_pose(q, l0)?;
        let [x, y, z] = pose.position;
        Ok([pose.bending_angle, x, y, z])
    })?;
    let mut angles = Vec::with_capacity(rows.count);
    let mut positions = Vec::with_capacity(rows.count * 3);
    for chunk in out.chunks_exact(4) {
        if let [t, x, y, z] = *chunk {
            angles.push(t);
            positions.extend_from_slice(&[x, y, z]);
        }
    }
    let positions = to_array(py, positions, &rows.lead, 3)?;
    let angles = to_values(py, angles, &rows.lead)?;
    static TIP_POSE: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    let tip_pose = TIP_POSE.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        Ok(py
            .import("zeroslack._results")?
            .getattr("TipPose")?
            .unbind())
    })?;
    tip_pose.bind(py).call1((angles, positions))
}

/// Per-axis bending angles ``[ap, rl] = l0 q`` (rad) for curvature ``q`` (1/m):
/// (..., 2) -> (..., 2).
#[pyfunction]
pub fn angles_from_curvature<'py>(q: &Bound<'py, PyAny>, l0: f64) -> PyResult<Bound<'py, PyAny>> {
    let py = q.py();
    check_length(l0)?;
    let rows = read_rows(q, "q", 2)?;
    let out = map_rows_parallel::<2, 2, _>(py, &rows, "q", |q| {
        Ok(geometry::angles_from_curvature(q, l0)?)
    })?;
    to_array(py, out, &rows.lead, 2)
}

/// Curvature ``q = [ap, rl] / l0`` (1/m) for per-axis bending angles (rad):
/// (..., 2) -> (..., 2).
#[pyfunction]
pub fn curvature_from_angles<'py>(
    angles: &Bound<'py, PyAny>,
    l0: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let py = angles.py();
    check_length(l0)?;
    let rows = read_rows(angles, "angles", 2)?;
    let out = map_rows_parallel::<2, 2, _>(py, &rows, "angles", |a| {
        Ok(geometry::curvature_from_angles(a, l0)?)
    })?;
    to_array(py, out, &rows.lead, 2)
}
