//! The core's bending-angle trajectories `[ap, rl]` (rad) over time (s) as Python classes;
//! `sample` takes a time or a vector of times and evaluates them in Rust (GIL released).

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use zeroslack_core::geometry::Axis;
use zeroslack_core::trajectory::{self, Trajectory, Waypoint};

use crate::arrays::{map_rows_parallel, read_rows, read_scalars, shape_text, to_array};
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
    to_array(py, out, &rows.lead, 2)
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

/// ``offset + amplitude e(t) sin(2 pi (t - ease) / period)`` (rad) on one axis, the
/// envelope ``e`` easing in over the first ``ease`` seconds and out over the last, with
/// ``cycles`` full-amplitude cycles between: the paper's validation target.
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

    /// The axis that moves: ``"ap"`` (about x, kx) or ``"rl"`` (about y, ky).
    #[getter]
    fn axis(&self) -> &'static str {
        match self.inner.axis() {
            Axis::Ap => "ap",
            Axis::Rl => "rl",
        }
    }

    /// Amplitude (rad).
    #[getter]
    fn amplitude(&self) -> f64 {
        self.amplitude
    }

    /// Period (s).
    #[getter]
    fn period(&self) -> f64 {
        self.period
    }

    /// Number of full-amplitude cycles.
    #[getter]
    fn cycles(&self) -> f64 {
        self.cycles
    }

    /// Centre angle (rad).
    #[getter]
    fn offset(&self) -> f64 {
        self.offset
    }

    /// Ease-in and ease-out time (s).
    #[getter]
    fn ease(&self) -> f64 {
        self.ease
    }

    /// Total length (s): ``cycles * period + 2 * ease``.
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration()
    }

    /// Start and end (s) of the full-amplitude cycles.
    #[getter]
    fn window(&self) -> (f64, f64) {
        self.inner.window()
    }

    /// Largest absolute angle (rad) reached.
    #[getter]
    fn peak(&self) -> f64 {
        self.inner.peak()
    }

    /// Target ``[ap, rl]`` (rad) at time ``t`` (s): a float gives shape (2,), shape (M,)
    /// gives (M, 2), any shape (...) gives (..., 2). Held at the ends outside
    /// ``[0, duration]``.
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

/// Rest-to-rest minimum-jerk segments (``10 s^3 - 15 s^4 + 6 s^5``) through waypoints,
/// given as rows ``[t_s, ap_rad, rl_rad]`` with strictly increasing times.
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
        if rows.lead.len() > 1 {
            return Err(PyValueError::new_err(format!(
                "waypoints: expected shape (K, 3), got {}",
                shape_text(&[rows.lead.as_slice(), &[3]].concat())
            )));
        }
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

    /// The waypoints, shape (K, 3).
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
        to_array(py, data, &[self.points.len()], 3)
    }

    /// Time (s) from the first waypoint to the last.
    #[getter]
    fn duration(&self) -> PyResult<f64> {
        Ok(self.trajectory()?.duration())
    }

    /// Target ``[ap, rl]`` (rad) at time ``t`` (s, measured on the waypoints' clock): a
    /// float gives shape (2,), shape (M,) gives (M, 2), any shape (...) gives (..., 2).
    /// Held outside the waypoints.
    fn sample<'py>(&self, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        sample_at(&self.trajectory()?, t)
    }

    fn __repr__(&self) -> String {
        format!("MinJerk(<{} waypoints>)", self.points.len())
    }
}
