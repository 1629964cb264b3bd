//! Constant-curvature geometry of the core over numpy rows: the tip pose, and bending angles
//! `[ap, rl] = l0 q` (rad) <-> curvature `q` (1/m).

use pyo3::prelude::*;
use zeroslack_core::geometry;

use crate::arrays::{map_rows_parallel, read_rows, to_array};
use crate::errors::CoreError;

/// Checks `l0` through the core (finite, > 0) so that an empty batch is refused too.
fn check_length(l0: f64) -> Result<(), CoreError> {
    geometry::tip_pose([0.0, 0.0], l0)?;
    Ok(())
}

/// Tip pose of a constant-curvature section of length `l0` (m) at curvature `q` (1/m):
/// `(bending_angle_rad, position_m)` with `t = |q| l0` and
/// `p = [ky (1 - cos t), -kx (1 - cos t), k sin t] / k^2`.
///
/// For `q` of shape (M, 2) the results have shapes (M,) and (M, 3); for one row, shape (2,),
/// a float and shape (3,).
#[pyfunction]
pub fn tip_pose<'py>(
    q: &Bound<'py, PyAny>,
    l0: f64,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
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
    let positions = to_array(py, positions, rows.count, 3, rows.batched)?;
    let angles = match (rows.batched, angles.as_slice()) {
        (false, [t]) => t.into_pyobject(py)?.into_any(),
        _ => numpy::PyArray1::from_vec(py, angles).into_any(),
    };
    Ok((angles, positions))
}

/// Per-axis bending angles `[ap, rl] = l0 q` (rad) for curvature `q` (1/m), shape (2,) or
/// (M, 2).
#[pyfunction]
pub fn angles_from_curvature<'py>(q: &Bound<'py, PyAny>, l0: f64) -> PyResult<Bound<'py, PyAny>> {
    let py = q.py();
    check_length(l0)?;
    let rows = read_rows(q, "q", 2)?;
    let out = map_rows_parallel::<2, 2, _>(py, &rows, "q", |q| {
        Ok(geometry::angles_from_curvature(q, l0)?)
    })?;
    to_array(py, out, rows.count, 2, rows.batched)
}

/// Curvature `q = [ap, rl] / l0` (1/m) for per-axis bending angles (rad), shape (2,) or
/// (M, 2).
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
    to_array(py, out, rows.count, 2, rows.batched)
}
