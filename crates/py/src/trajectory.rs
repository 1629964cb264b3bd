//! The core's bending-angle trajectories `[ap, rl]` (rad) over time (s) as Python classes;
//! `sample` takes a time or a vector of times and evaluates them in Rust (GIL released).

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use zeroslack_core::geometry::Axis;
use zeroslack_core::trajectory::{self, Trajectory, Waypoint};

use crate::arrays::{map_rows_parallel, read_rows, read_scalars, to_array};
use crate::errors::CoreError;

/// `trajectory` at the times `t` (s): a float gives shape (2,), shape (M,) gives (M, 2).
fn sample_at<'py, T: Trajectory + Sync>(
    trajectory: &T,
    t: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let py = t.py();
    let rows = read_scalars(t, "t")?;
    let out = map_rows_parallel::<1, 2, _>(py, &rows, "t", |[t]| {
        if !t.is_finite() {
            return Err(CoreError::NonFinite("the time"));
        }
        Ok(trajectory.sample(t))
    })?;
    to_array(py, out, rows.count, 2, rows.batched)
}

fn parse_axis(axis: &str) -> PyResult<Axis> {
    match axis.to_ascii_lowercase().as_str() {
        "ap" => Ok(Axis::Ap),
        "rl" => Ok(Axis::Rl),
        _ => Err(PyValueError::new_err(format!(
            "axis must be 'ap' or 'rl', got {axis:?}"
        ))),
    }
}

/// `offset + amplitude e(t) sin(2 pi (t - ease) / period)` on one axis, eased in and out over
/// `ease` seconds, with `cycles` full-amplitude cycles in between.
#[pyclass(module = "zeroslack", name = "Sinusoid", frozen)]
#[derive(Debug, Clone)]
pub struct PySinusoid {
    inner: trajectory::Sinusoid,
    amplitude: f64,
    period: f64,
    cycles: f64,
    offset: f64,
    ease: f64,
}

#[pymethods]
impl PySinusoid {
    #[new]
    #[pyo3(signature = (axis, amplitude, period, cycles, offset = 0.0, ease = 0.0))]
    fn new(
        axis: &str,
        amplitude: f64,
        period: f64,
        cycles: f64,
        offset: f64,
        ease: f64,
    ) -> PyResult<Self> {
        let inner =
            trajectory::Sinusoid::new(parse_axis(axis)?, amplitude, period, cycles, offset, ease)
                .map_err(CoreError::from)?;
        Ok(Self {
            inner,
            amplitude,
            period,
            cycles,
            offset,
            ease,
        })
    }

    /// `"ap"` or `"rl"`.
    #[getter]
    fn axis(&self) -> &'static str {
        match self.inner.axis() {
            Axis::Ap => "ap",
            Axis::Rl => "rl",
        }
    }

    #[getter]
    fn amplitude(&self) -> f64 {
        self.amplitude
    }

    #[getter]
    fn period(&self) -> f64 {
        self.period
    }

    #[getter]
    fn cycles(&self) -> f64 {
        self.cycles
    }

    #[getter]
    fn offset(&self) -> f64 {
        self.offset
    }

    #[getter]
    fn ease(&self) -> f64 {
        self.ease
    }

    /// Total length (s): the eased start, the cycles and the eased end.
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration()
    }

    /// Start and end (s) of the full-amplitude cycles: the window to evaluate.
    #[getter]
    fn window(&self) -> (f64, f64) {
        self.inner.window()
    }

    /// Largest absolute angle (rad) the trajectory reaches.
    #[getter]
    fn peak(&self) -> f64 {
        self.inner.peak()
    }

    fn sample<'py>(&self, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        sample_at(&self.inner, t)
    }

    fn __repr__(&self) -> String {
        format!(
            "Sinusoid(axis='{}', amplitude={:?}, period={:?}, cycles={:?}, offset={:?}, \
             ease={:?})",
            self.axis(),
            self.amplitude,
            self.period,
            self.cycles,
            self.offset,
            self.ease
        )
    }
}

/// Rest-to-rest minimum-jerk segments through waypoints `[t_s, ap_rad, rl_rad]`.
#[pyclass(module = "zeroslack", name = "MinJerk", frozen)]
#[derive(Debug, Clone)]
pub struct PyMinJerk {
    points: Vec<Waypoint>,
}

impl PyMinJerk {
    fn trajectory(&self) -> PyResult<trajectory::MinJerk<'_>> {
        Ok(trajectory::MinJerk::new(&self.points).map_err(CoreError::from)?)
    }
}

#[pymethods]
impl PyMinJerk {
    #[new]
    fn new(waypoints: &Bound<'_, PyAny>) -> PyResult<Self> {
        let rows = read_rows(waypoints, "waypoints", 3)?;
        let points = rows
            .data
            .chunks_exact(3)
            .filter_map(|row| match *row {
                [t, ap, rl] => Some(Waypoint {
                    t,
                    angles: [ap, rl],
                }),
                _ => None,
            })
            .collect();
        let this = Self { points };
        this.trajectory()?;
        Ok(this)
    }

    /// The waypoints, shape (K, 3): `[t_s, ap_rad, rl_rad]` per row.
    #[getter]
    fn waypoints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let data = self
            .points
            .iter()
            .flat_map(|p| {
                let [ap, rl] = p.angles;
                [p.t, ap, rl]
            })
            .collect();
        to_array(py, data, self.points.len(), 3, true)
    }

    /// Time (s) from the first waypoint to the last.
    #[getter]
    fn duration(&self) -> PyResult<f64> {
        Ok(self.trajectory()?.duration())
    }

    fn sample<'py>(&self, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        sample_at(&self.trajectory()?, t)
    }

    fn __repr__(&self) -> String {
        format!("MinJerk(<{} waypoints>)", self.points.len())
    }
}
