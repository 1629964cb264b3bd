//! `zeroslack.CatheterParams`: the controller's calibration of one catheter, validated by the
//! core (`CatheterParams::validate`) when it is built, and immutable afterwards.

use std::hash::{Hash, Hasher};

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple, PyType};
use zeroslack_core::CatheterParams;

use crate::arrays::read_vector;
use crate::dispatch::{MAX_TENDONS, MIN_TENDONS, dispatch, tendon_enum, with_tendons};
use crate::errors::CoreError;

tendon_enum!(
    /// Catheter parameters for any supported number of tendons.
    #[derive(Debug, Clone, Copy, PartialEq)]
    AnyParams,
    CatheterParams
);

/// Required keys of `to_dict`/`from_dict`, in the constructor's order.
const REQUIRED: [&str; 8] = ["l0", "kb", "dx", "dy", "lt", "kt", "tmin", "tmax"];
/// Optional keys, with the core's defaults.
const OPTIONAL: [&str; 4] = [
    "spool_ratio",
    "stroke",
    "motor_force_max",
    "max_bending_angle",
];

/// Every field, with per-tendon lists of run-time length.
struct Fields {
    l0: f64,
    kb: [f64; 2],
    dx: Vec<f64>,
    dy: Vec<f64>,
    lt: Vec<f64>,
    kt: Vec<f64>,
    tmin: f64,
    tmax: f64,
    spool_ratio: f64,
    stroke: f64,
    motor_force_max: f64,
    max_bending_angle: f64,
}

fn tendon_array<const N: usize>(name: &str, values: &[f64]) -> PyResult<[f64; N]> {
    <[f64; N]>::try_from(values).map_err(|_| {
        PyValueError::new_err(format!(
            "`{name}` has {} entries where {N} are expected",
            values.len()
        ))
    })
}

impl Fields {
    fn to_core<const N: usize>(&self) -> PyResult<CatheterParams<N>> {
        Ok(CatheterParams {
            l0: self.l0,
            kb: self.kb,
            dx: tendon_array("dx", &self.dx)?,
            dy: tendon_array("dy", &self.dy)?,
            lt: tendon_array("lt", &self.lt)?,
            kt: tendon_array("kt", &self.kt)?,
            tmin: self.tmin,
            tmax: self.tmax,
            spool_ratio: self.spool_ratio,
            stroke: self.stroke,
            motor_force_max: self.motor_force_max,
            max_bending_angle: self.max_bending_angle,
            hysteresis: Default::default(),
        })
    }

    /// Checks the tendon count and validates through the core.
    fn build(&self) -> PyResult<AnyParams> {
        let n = self.dx.len();
        let lengths = [
            ("dx", self.dx.len()),
            ("dy", self.dy.len()),
            ("lt", self.lt.len()),
            ("kt", self.kt.len()),
        ];
        if lengths.iter().any(|(_, len)| *len != n) {
            let listed: Vec<String> = lengths
                .iter()
                .map(|(name, len)| format!("{name} has {len}"))
                .collect();
            return Err(PyValueError::new_err(format!(
                "per-tendon lists must all have one entry per tendon: {}",
                listed.join(", ")
            )));
        }
        with_tendons!(n, N => {
            let params = self.to_core::<N>()?;
            params.validate().map_err(CoreError::from)?;
            Ok(AnyParams::from(params))
        }, else Err(PyValueError::new_err(format!(
            "{n} tendons are not supported: dx, dy, lt and kt need {MIN_TENDONS} to \
             {MAX_TENDONS} entries each"
        ))))
    }
}

/// `kb` as a float (both axes) or a pair `[kb_x, kb_y]`.
fn read_kb(kb: &Bound<'_, PyAny>) -> PyResult<[f64; 2]> {
    if let Ok(value) = kb.extract::<f64>() {
        return Ok([value, value]);
    }
    match read_vector(kb, "kb")?.as_slice() {
        [x, y] => Ok([*x, *y]),
        other => Err(PyValueError::new_err(format!(
            "kb: expected a float or a pair [kb_x, kb_y], got {} values",
            other.len()
        ))),
    }
}

/// The controller's calibration of one catheter with N tendons (3 <= N <= 8), in SI units.
///
/// Validated by the core when built (``ValueError`` with the core's reason) and immutable;
/// use ``replace`` for a changed copy. Per-tendon values (``dx``, ``dy``, ``lt``, ``kt``) are
/// sequences of one entry per tendon; ``kb`` is a float (both axes) or a pair
/// ``[kb_x, kb_y]``. Keyword-only values left as ``None`` take the core's defaults (80 mm
/// stroke, 10 N motor force, 160 degree envelope).
///
/// Equal parameters compare and hash equal (usable as dict keys and in sets); they pickle
/// (for multiprocessing and Dask) through ``to_dict``.
#[pyclass(module = "zeroslack", name = "CatheterParams", frozen, eq)]
#[derive(Debug, Clone, PartialEq)]
pub struct PyCatheterParams {
    /// The validated parameters.
    pub params: AnyParams,
}

impl From<AnyParams> for PyCatheterParams {
    fn from(params: AnyParams) -> Self {
        Self { params }
    }
}

#[pymethods]
impl PyCatheterParams {
    #[new]
    #[pyo3(signature = (
        l0, kb, dx, dy, lt, kt, tmin, tmax, spool_ratio = 3.0, *,
        stroke = None, motor_force_max = None, max_bending_angle = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        l0: f64,
        kb: &Bound<'_, PyAny>,
        dx: &Bound<'_, PyAny>,
        dy: &Bound<'_, PyAny>,
        lt: &Bound<'_, PyAny>,
        kt: &Bound<'_, PyAny>,
        tmin: f64,
        tmax: f64,
        spool_ratio: f64,
        stroke: Option<f64>,
        motor_force_max: Option<f64>,
        max_bending_angle: Option<f64>,
    ) -> PyResult<Self> {
        let defaults = CatheterParams::<4>::paper_default();
        let fields = Fields {
            l0,
            kb: read_kb(kb)?,
            dx: read_vector(dx, "dx")?,
            dy: read_vector(dy, "dy")?,
            lt: read_vector(lt, "lt")?,
            kt: read_vector(kt, "kt")?,
            tmin,
            tmax,
            spool_ratio,
            stroke: stroke.unwrap_or(defaults.stroke),
            motor_force_max: motor_force_max.unwrap_or(defaults.motor_force_max),
            max_bending_angle: max_bending_angle.unwrap_or(defaults.max_bending_angle),
        };
        Ok(fields.build()?.into())
    }

    /// The paper's robot: four tendons at 0/90/180/270 degrees on a 1.2 mm radius, a
    /// 60 mm bending section, tmin 2.5 N at the spool (0.5 N at the tip through the sheath),
    /// tmax 30 N, a 3:1 spool.
    #[staticmethod]
    fn default() -> Self {
        AnyParams::from(CatheterParams::<4>::paper_default()).into()
    }

    /// ``n_tendons`` tendons evenly spaced on a circle of ``radius`` (m), the first at +x,
    /// everything else at the defaults.
    #[staticmethod]
    fn symmetric(n_tendons: usize, radius: f64) -> PyResult<Self> {
        with_tendons!(n_tendons, N => {
            let params = CatheterParams::<N>::symmetric(radius);
            params.validate().map_err(CoreError::from)?;
            Ok(AnyParams::from(params).into())
        }, else Err(PyValueError::new_err(format!(
            "{n_tendons} tendons are not supported: {MIN_TENDONS} to {MAX_TENDONS}"
        ))))
    }

    /// Number of tendons N.
    #[getter]
    fn n_tendons(&self) -> usize {
        dispatch!(AnyParams, &self.params, p => p.dx.len())
    }

    /// Length of the bending section (m).
    #[getter]
    fn l0(&self) -> f64 {
        dispatch!(AnyParams, &self.params, p => p.l0)
    }

    /// Bending stiffness about x and y (N*m^2).
    #[getter]
    fn kb(&self) -> (f64, f64) {
        let [x, y] = dispatch!(AnyParams, &self.params, p => p.kb);
        (x, y)
    }

    /// x offset of each tendon from the central axis (m).
    #[getter]
    fn dx<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        PyTuple::new(py, dispatch!(AnyParams, &self.params, p => p.dx.to_vec()))
    }

    /// y offset of each tendon from the central axis (m).
    #[getter]
    fn dy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        PyTuple::new(py, dispatch!(AnyParams, &self.params, p => p.dy.to_vec()))
    }

    /// Unstretched length of each tendon (m).
    #[getter]
    fn lt<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        PyTuple::new(py, dispatch!(AnyParams, &self.params, p => p.lt.to_vec()))
    }

    /// Length-normalised stiffness E*A of each tendon (N).
    #[getter]
    fn kt<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        PyTuple::new(py, dispatch!(AnyParams, &self.params, p => p.kt.to_vec()))
    }

    /// Minimum tension of every tendon (N): the zero-slack bound.
    #[getter]
    fn tmin(&self) -> f64 {
        dispatch!(AnyParams, &self.params, p => p.tmin)
    }

    /// Maximum tension of every tendon (N).
    #[getter]
    fn tmax(&self) -> f64 {
        dispatch!(AnyParams, &self.params, p => p.tmax)
    }

    /// Motor displacement per unit tendon displacement (the paper's 3:1 spool).
    #[getter]
    fn spool_ratio(&self) -> f64 {
        dispatch!(AnyParams, &self.params, p => p.spool_ratio)
    }

    /// Usable motor stroke (m).
    #[getter]
    fn stroke(&self) -> f64 {
        dispatch!(AnyParams, &self.params, p => p.stroke)
    }

    /// Largest motor force the drive may command (N).
    #[getter]
    fn motor_force_max(&self) -> f64 {
        dispatch!(AnyParams, &self.params, p => p.motor_force_max)
    }

    /// Largest bending angle the envelope allows in any plane (rad).
    #[getter]
    fn max_bending_angle(&self) -> f64 {
        dispatch!(AnyParams, &self.params, p => p.max_bending_angle)
    }

    /// Every field as floats and lists of floats (JSON-ready); ``kb`` is a pair.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        dispatch!(AnyParams, &self.params, p => {
            d.set_item("l0", p.l0)?;
            d.set_item("kb", p.kb.to_vec())?;
            d.set_item("dx", p.dx.to_vec())?;
            d.set_item("dy", p.dy.to_vec())?;
            d.set_item("lt", p.lt.to_vec())?;
            d.set_item("kt", p.kt.to_vec())?;
            d.set_item("tmin", p.tmin)?;
            d.set_item("tmax", p.tmax)?;
            d.set_item("spool_ratio", p.spool_ratio)?;
            d.set_item("stroke", p.stroke)?;
            d.set_item("motor_force_max", p.motor_force_max)?;
            d.set_item("max_bending_angle", p.max_bending_angle)?;
        });
        Ok(d)
    }

    /// Parameters from a dict like ``to_dict()``'s. Unknown or missing keys raise
    /// ``ValueError`` naming the key; optional keys take the defaults.
    #[classmethod]
    fn from_dict<'py>(
        cls: &Bound<'py, PyType>,
        d: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let d = d.cast::<PyDict>().map_err(|_| {
            PyTypeError::new_err(format!(
                "CatheterParams.from_dict expects a dict, got {}",
                d.get_type()
                    .name()
                    .map_or_else(|_| "?".into(), |n| n.to_string())
            ))
        })?;
        for key in d.keys() {
            let name: String = key
                .extract()
                .map_err(|_| PyValueError::new_err(format!("key {key}: keys must be strings")))?;
            if !REQUIRED.contains(&name.as_str()) && !OPTIONAL.contains(&name.as_str()) {
                return Err(PyValueError::new_err(format!(
                    "unknown key `{name}` (known keys: {}, {})",
                    REQUIRED.join(", "),
                    OPTIONAL.join(", ")
                )));
            }
        }
        for name in REQUIRED {
            if !d.contains(name)? {
                return Err(PyValueError::new_err(format!("missing key `{name}`")));
            }
        }
        cls.call((), Some(d))
    }

    /// A validated copy with some fields changed: ``p.replace(tmin=1.0)``.
    #[pyo3(signature = (**changes))]
    fn replace<'py>(
        slf: &Bound<'py, Self>,
        changes: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let d = slf.get().to_dict(slf.py())?;
        if let Some(changes) = changes {
            d.update(changes.as_mapping())?;
        }
        Self::from_dict(&slf.get_type(), d.as_any())
    }

    fn __hash__(&self) -> u64 {
        let mut hasher = std::hash::DefaultHasher::new();
        dispatch!(AnyParams, &self.params, p => {
            p.dx.len().hash(&mut hasher);
            let scalars = [p.l0, p.tmin, p.tmax, p.spool_ratio, p.stroke, p.motor_force_max,
                p.max_bending_angle];
            let lists = [&p.kb[..], &p.dx[..], &p.dy[..], &p.lt[..], &p.kt[..]];
            for v in scalars.iter().chain(lists.into_iter().flatten()) {
                // Equal floats hash equal: -0.0 == 0.0 (adding 0.0 turns -0.0 into 0.0);
                // NaN never gets past validation.
                (v + 0.0).to_bits().hash(&mut hasher);
            }
        });
        hasher.finish()
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let from_dict = slf.get_type().getattr("from_dict")?;
        let args = PyTuple::new(py, [slf.get().to_dict(py)?])?;
        PyTuple::new(py, [from_dict, args.into_any()])
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let d = self.to_dict(py)?;
        let mut parts = Vec::with_capacity(d.len());
        for (key, value) in d.iter() {
            parts.push(format!("{key}={}", value.repr()?));
        }
        Ok(format!("CatheterParams({})", parts.join(", ")))
    }
}
