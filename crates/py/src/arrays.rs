//! numpy in and out: array-likes become row-major `f64` rows of a fixed width, results go back
//! as float64 arrays of the matching shape, and batches run in Rust with the GIL released.
//!
//! As numpy's own functions do, an input of shape `(..., W)` is a stack of rows: one row
//! `(W,)`, a batch `(M, W)` or any number of leading axes `(A, B, W)`, and the result keeps
//! the leading axes (`(A, B, O)`). Masked arrays are refused: the values under a mask are
//! arbitrary, and computing with them would drop the mask silently.
//!
//! numpy arrays are row-major whatever their strides; the values are copied out in logical
//! (C) order while the GIL is held, so no Python thread can change them during a batch, and the
//! core's column-major nalgebra matrices never see numpy's layout.

use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyType};

use crate::errors::{CoreError, RowError};

/// Values read from an array-like, row-major.
#[derive(Debug, Clone)]
pub struct Rows {
    /// `count * width` values.
    pub data: Vec<f64>,
    /// Number of rows: the product of `lead` (1 for a single row).
    pub count: usize,
    /// Values per row.
    pub width: usize,
    /// The input's shape before the row axis: `[]` for one row `(width,)`, `[M]` for a batch
    /// `(M, width)`, `[A, B]` for a stack `(A, B, width)`.
    pub lead: Vec<usize>,
}

impl Rows {
    /// `data` as one flat batch of rows (shape `(data.len() / width, width)`).
    pub fn batch(data: Vec<f64>, width: usize) -> Self {
        let count = data.len() / width.max(1);
        Self {
            data,
            count,
            width,
            lead: vec![count],
        }
    }
}

/// Refuses a `numpy.ma.MaskedArray`, naming the argument.
fn refuse_masked(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
    static MASKED: PyOnceLock<Py<PyType>> = PyOnceLock::new();
    let py = obj.py();
    let masked = MASKED.get_or_try_init(py, || -> PyResult<Py<PyType>> {
        Ok(py
            .import("numpy.ma")?
            .getattr("MaskedArray")?
            .cast_into::<PyType>()?
            .unbind())
    })?;
    if obj.is_instance(masked.bind(py).as_any())? {
        return Err(PyTypeError::new_err(format!(
            "{name}: masked arrays are not accepted (the values under the mask would be used): \
             pass {name}.filled(value), or drop the masked rows with \
             numpy.ma.compress_rows({name})"
        )));
    }
    Ok(())
}

/// `obj` as a float64 numpy array: numpy arrays of float64 as they are, anything else through
/// `numpy.asarray(obj, dtype="float64")` (so lists, tuples, integer arrays and scalars work,
/// with numpy's own conversion rules and errors). Masked arrays are refused; `name` is the
/// argument's name for the error message.
pub fn as_f64_array<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    refuse_masked(obj, name)?;
    if let Ok(array) = obj.cast::<PyArrayDyn<f64>>() {
        return Ok(array.clone());
    }
    static ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    let py = obj.py();
    let asarray = ASARRAY.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
        Ok(py.import("numpy")?.getattr("asarray")?.unbind())
    })?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", "float64")?;
    let converted = asarray.bind(py).call((obj,), Some(&kwargs))?;
    Ok(converted.cast_into::<PyArrayDyn<f64>>()?)
}

/// Formats a shape as numpy prints it: `(3,)`, `(4, 2)`, `()`.
pub fn shape_text(shape: &[usize]) -> String {
    match shape {
        [one] => format!("({one},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
            format!("({})", parts.join(", "))
        }
    }
}

/// Copies the values of `array` out in logical row-major order.
fn values_of(array: &Bound<'_, PyArrayDyn<f64>>) -> PyResult<Vec<f64>> {
    let readonly = array.try_readonly()?;
    let view = readonly.as_array();
    Ok(match view.as_slice() {
        Some(slice) => slice.to_vec(),
        None => view.iter().copied().collect(),
    })
}

/// Reads `obj` as rows of `width` values: shape `(width,)`, `(M, width)` or any stack
/// `(..., width)`; `name` is the argument's name for the error message.
pub fn read_rows(obj: &Bound<'_, PyAny>, name: &str, width: usize) -> PyResult<Rows> {
    let array = as_f64_array(obj, name)?;
    let lead = match array.shape().split_last() {
        Some((&w, lead)) if w == width => lead.to_vec(),
        _ => {
            return Err(PyValueError::new_err(format!(
                "{name}: expected shape ({width},), (M, {width}) or (..., {width}), got {}",
                shape_text(array.shape())
            )));
        }
    };
    Ok(Rows {
        data: values_of(&array)?,
        count: lead.iter().product(),
        width,
        lead,
    })
}

/// Reads `obj` as one value per row: a scalar (shape `()`, `lead` empty), a vector (shape
/// `(M,)`) or any array (its shape is `lead`).
pub fn read_scalars(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Rows> {
    let array = as_f64_array(obj, name)?;
    let lead = array.shape().to_vec();
    Ok(Rows {
        data: values_of(&array)?,
        count: lead.iter().product(),
        width: 1,
        lead,
    })
}

/// Reads `obj` as a vector of shape `(M,)` only.
pub fn read_vector(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    let array = as_f64_array(obj, name)?;
    match *array.shape() {
        [_] => values_of(&array),
        ref other => Err(PyValueError::new_err(format!(
            "{name}: expected shape (M,), got {}",
            shape_text(other)
        ))),
    }
}

/// `data` as a float64 array of shape `(*lead, width)`: `(width,)` for an empty `lead`.
pub fn to_array<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    lead: &[usize],
    width: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let flat = PyArray1::from_vec(py, data);
    if lead.is_empty() {
        return Ok(flat.into_any());
    }
    let mut shape = lead.to_vec();
    shape.push(width);
    Ok(flat.reshape(shape)?.into_any())
}

/// `data` as a float64 array of shape `lead`, one value per row; for an empty `lead` a
/// `numpy.float64` scalar (a Python float too), as numpy's own functions return one.
pub fn to_values<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    lead: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    static FLOAT64: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    match (lead, data.as_slice()) {
        ([], [one]) => {
            let float64 = FLOAT64.get_or_try_init(py, || -> PyResult<Py<PyAny>> {
                Ok(py.import("numpy")?.getattr("float64")?.unbind())
            })?;
            float64.bind(py).call1((*one,))
        }
        _ => Ok(PyArray1::from_vec(py, data)
            .reshape(lead.to_vec())?
            .into_any()),
    }
}

/// Batches of at least this many rows per thread are split across threads.
const ROWS_PER_THREAD_MIN: usize = 16_384;

/// Threads a batch may use: `ZEROSLACK_NUM_THREADS` when set to a positive integer, else the
/// cores available to this process.
pub fn thread_budget() -> usize {
    std::env::var("ZEROSLACK_NUM_THREADS")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|n| *n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Runs `f` over consecutive rows of `input` (`I` values each, the first being row
/// `first_row` of the batch) into `out` (`O` values each), stopping at the first failure.
fn run_rows<const I: usize, const O: usize, F>(
    input: &[f64],
    out: &mut [f64],
    first_row: usize,
    name: &'static str,
    mut f: F,
) -> Result<(), RowError>
where
    F: FnMut([f64; I]) -> Result<[f64; O], CoreError>,
{
    for (i, (chunk, slot)) in input
        .chunks_exact(I)
        .zip(out.chunks_exact_mut(O))
        .enumerate()
    {
        let mut row = [0.0; I];
        row.copy_from_slice(chunk);
        let fail = |error| RowError {
            row: first_row + i,
            input: format!("{name} = {row:?}"),
            error,
        };
        let value = f(row).map_err(fail)?;
        if !value.iter().all(|v| v.is_finite()) {
            return Err(fail(CoreError::NonFinite("the result")));
        }
        slot.copy_from_slice(&value);
    }
    Ok(())
}

fn check_width<const I: usize>(rows: &Rows, name: &str) -> PyResult<()> {
    if rows.width == I {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name}: rows of {} values where {I} are expected",
            rows.width
        )))
    }
}

/// Applies `f` to each row of `rows` in order, in Rust with the GIL released, and returns the
/// results row-major, `O` values per row. The first failing row stops the batch; a result
/// that is not finite is a failure too, so NaN never comes back silently. For stateful maps
/// (compensators); stateless ones use [`map_rows_parallel`].
pub fn map_rows<const I: usize, const O: usize, F>(
    py: Python<'_>,
    rows: &Rows,
    name: &'static str,
    f: F,
) -> PyResult<Vec<f64>>
where
    F: FnMut([f64; I]) -> Result<[f64; O], CoreError> + Send,
{
    check_width::<I>(rows, name)?;
    let input = rows.data.as_slice();
    let mut out = vec![0.0; rows.count * O];
    py.detach(|| run_rows(input, &mut out, 0, name, f))
        .map_err(|e| e.into_pyerr(&rows.lead))?;
    Ok(out)
}

/// As [`map_rows`] for a stateless `f`: a large batch is split into contiguous blocks of rows
/// run on [`thread_budget`] threads. The result and the error (the lowest failing row) are
/// the same as one thread would give.
pub fn map_rows_parallel<const I: usize, const O: usize, F>(
    py: Python<'_>,
    rows: &Rows,
    name: &'static str,
    f: F,
) -> PyResult<Vec<f64>>
where
    F: Fn([f64; I]) -> Result<[f64; O], CoreError> + Sync,
{
    check_width::<I>(rows, name)?;
    let threads = thread_budget().min(rows.count / ROWS_PER_THREAD_MIN).max(1);
    let input = rows.data.as_slice();
    let mut out = vec![0.0; rows.count * O];
    let per_thread = rows.count.div_ceil(threads).max(1);
    let result = py.detach(|| {
        if threads == 1 {
            return run_rows(input, &mut out, 0, name, &f);
        }
        let f = &f;
        std::thread::scope(|scope| {
            let handles: Vec<_> = input
                .chunks(per_thread * I)
                .zip(out.chunks_mut(per_thread * O))
                .enumerate()
                .map(|(block, (input, out))| {
                    scope.spawn(move || run_rows(input, out, block * per_thread, name, f))
                })
                .collect();
            // Join every thread, then report the failure of the lowest block.
            let results: Vec<_> = handles.into_iter().map(|h| h.join()).collect();
            for result in results {
                match result {
                    Ok(Ok(())) => {}
                    Ok(Err(e)) => return Err(e),
                    Err(_) => {
                        return Err(RowError {
                            row: 0,
                            input: format!("{name} batch"),
                            error: CoreError::Internal("a worker thread panicked"),
                        });
                    }
                }
            }
            Ok(())
        })
    });
    result.map_err(|e| e.into_pyerr(&rows.lead))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]

    use super::*;

    #[test]
    fn shapes_print_like_numpy() {
        assert_eq!(shape_text(&[]), "()");
        assert_eq!(shape_text(&[3]), "(3,)");
        assert_eq!(shape_text(&[4, 2]), "(4, 2)");
    }

    #[test]
    fn rows_are_mapped_in_order_and_the_first_failure_is_named() {
        let input = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut out = [0.0; 3];
        run_rows::<2, 1, _>(&input, &mut out, 0, "q", |[a, b]| Ok([a + b])).unwrap();
        assert_eq!(out, [3.0, 7.0, 11.0]);
        // Row numbers count from the block's first row; a non-finite result is a failure.
        let err = run_rows::<2, 1, _>(&input, &mut out, 10, "q", |[a, b]| {
            Ok([if a > 2.0 { f64::INFINITY } else { b }])
        })
        .unwrap_err();
        assert_eq!(err.row, 11);
        assert_eq!(err.input, "q = [3.0, 4.0]");
        assert_eq!(err.error, CoreError::NonFinite("the result"));
        let err = run_rows::<2, 1, _>(&input, &mut out, 0, "y", |_| {
            Err(CoreError::Alloc(zeroslack_core::AllocError::Infeasible))
        })
        .unwrap_err();
        assert_eq!(err.row, 0);
        assert_eq!(err.error.kind(), crate::errors::ErrorKind::Infeasible);
    }
}
