//! `zeroslack.read_mcap(path)`: a zeroslack MCAP log as numpy columns, read and decoded by
//! host-cli's reader ([`host_cli::log::Log`]), so each message is checked against its record
//! type exactly as `zeroslack report` checks it.
//!
//! The result maps each topic present in the file (`/target`, `/tip/measured`, ...) to a dict
//! of columns: `log_time_s` (board time, s, float64) and one column per JSON field of the
//! record (see [`crate::columns`] for the types; nested objects such as the Foxglove
//! `/transforms` poses are flattened to `translation.x`, ...; `/scene`'s entity lists are a
//! numpy object column of lists of dicts). Messages are in file order. Channels this reader
//! does not know are skipped; a killed run's file without its end is read up to its last
//! complete chunk.

use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use host_cli::log::{Log, ReadError, Topic};
use host_cli::ticks::ns_to_s;
use numpy::PyArray1;
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde::Serialize;

use crate::arrays::{thread_budget, to_array};
use crate::columns::{Column, columns};
use crate::json::to_python;

/// Column name of the log time (s).
pub const LOG_TIME: &str = "log_time_s";

/// The columns of one topic.
#[derive(Debug, Clone)]
struct Table {
    topic: &'static str,
    log_time_s: Vec<f64>,
    columns: Vec<(String, Column)>,
}

fn table<T: Serialize>(topic: Topic, rows: &[(u64, T)]) -> Result<Option<Table>, String> {
    if rows.is_empty() {
        return Ok(None);
    }
    let values = rows
        .iter()
        .map(|(_, r)| serde_json::to_value(r))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| format!("{}: {e}", topic.name()))?;
    Ok(Some(Table {
        topic: topic.name(),
        log_time_s: rows.iter().map(|(t, _)| ns_to_s(*t)).collect(),
        columns: columns(values),
    }))
}

fn topic_table(log: &Log, topic: Topic) -> Result<Option<Table>, String> {
    match topic {
        Topic::Target => table(topic, &log.targets),
        Topic::TipMeasured => table(topic, &log.tip_measured),
        Topic::TipModel => table(topic, &log.tip_model),
        Topic::Motors => table(topic, &log.motors),
        Topic::Tendons => table(topic, &log.tendons),
        Topic::BoardState => table(topic, &log.states),
        Topic::BoardEvents => table(topic, &log.events),
        Topic::BoardStatus => table(topic, &log.statuses),
        Topic::ExperimentRun => table(topic, &log.runs),
        Topic::Transforms => table(topic, &log.transforms),
        Topic::Scene => table(topic, &log.scenes),
        Topic::Log => table(topic, &log.board_log),
    }
}

/// The tables of `topics` that have messages in `log`, in the order of `topics`, built on
/// up to [`thread_budget`] threads (one topic per task).
fn tables(log: &Log, topics: &[Topic]) -> Result<Vec<Table>, String> {
    let threads = thread_budget().min(topics.len()).max(1);
    let next = AtomicUsize::new(0);
    let work = || {
        let mut done = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(&topic) = topics.get(i) else {
                return done;
            };
            done.push((i, topic_table(log, topic)));
        }
    };
    let mut results: Vec<(usize, Result<Option<Table>, String>)> = if threads == 1 {
        work()
    } else {
        std::thread::scope(|scope| {
            let handles: Vec<_> = (0..threads).map(|_| scope.spawn(work)).collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|_| vec![(0, Err("a worker thread panicked".to_owned()))])
                })
                .collect::<Vec<_>>()
                .concat()
        })
    };
    results.sort_by_key(|(i, _)| *i);
    let mut out = Vec::new();
    for (_, t) in results {
        out.extend(t?);
    }
    Ok(out)
}

/// The topics named by `names` (every topic for `None`); an unknown name is a `ValueError`
/// listing the topics.
fn select(names: Option<Vec<String>>) -> PyResult<Vec<Topic>> {
    let Some(names) = names else {
        return Ok(Topic::ALL.to_vec());
    };
    let mut topics = Vec::new();
    for name in names {
        let topic = Topic::from_name(&name).ok_or_else(|| {
            let known: Vec<&str> = Topic::ALL.iter().map(|t| t.name()).collect();
            PyValueError::new_err(format!(
                "topics: unknown topic '{name}' (topics: {})",
                known.join(", ")
            ))
        })?;
        if !topics.contains(&topic) {
            topics.push(topic);
        }
    }
    Ok(topics)
}

/// Why reading failed, as the Python exception it becomes.
enum Failure {
    Read(ReadError),
    Convert(PathBuf, String),
}

/// `OSError(errno, strerror, filename)`, which Python turns into its subclass for the errno
/// (`FileNotFoundError`, `PermissionError`, `IsADirectoryError`, ...).
fn os_error(path: &Path, source: &io::Error, message: String) -> PyErr {
    match source.raw_os_error() {
        Some(code) => {
            let text = source.to_string();
            let strerror = text
                .strip_suffix(&format!(" (os error {code})"))
                .unwrap_or(&text)
                .to_owned();
            PyOSError::new_err((
                code,
                format!("cannot read MCAP log: {strerror}"),
                path.display().to_string(),
            ))
        }
        None => PyOSError::new_err(message),
    }
}

impl From<Failure> for PyErr {
    fn from(f: Failure) -> Self {
        match f {
            Failure::Read(e) => {
                let message = e.to_string();
                match &e {
                    ReadError::Open { path, source } => os_error(path, source, message),
                    _ => PyValueError::new_err(message),
                }
            }
            Failure::Convert(path, reason) => {
                PyValueError::new_err(format!("{}: {reason}", path.display()))
            }
        }
    }
}

fn column<'py>(py: Python<'py>, rows: usize, column: Column) -> PyResult<Bound<'py, PyAny>> {
    Ok(match column {
        Column::Float(v) => PyArray1::from_vec(py, v).into_any(),
        Column::Rows { width, data } => to_array(py, data, &[rows], width)?,
        Column::Bool(v) => PyArray1::from_vec(py, v).into_any(),
        Column::Str(v) => {
            let kwargs = PyDict::new(py);
            kwargs.set_item("dtype", "str")?;
            py.import("numpy")?
                .getattr("asarray")?
                .call((PyList::new(py, v)?,), Some(&kwargs))?
        }
        Column::Object(v) => {
            let objects = v
                .iter()
                .map(|value| to_python(py, value).map(Bound::unbind))
                .collect::<PyResult<Vec<Py<PyAny>>>>()?;
            PyArray1::from_vec(py, objects).into_any()
        }
    })
}

/// A zeroslack MCAP log as numpy columns: ``{topic: {column: array}}``, read and decoded by
/// the Rust reader of ``zeroslack report`` (each message checked against its record type).
///
/// Every topic of ``topics`` (default: all of ``/target``, ``/tip/measured``,
/// ``/tip/model``, ``/motors``, ``/tendons``, ``/board/state``, ``/board/events``,
/// ``/board/status``, ``/experiment/run``, ``/transforms``, ``/scene``) that has messages in
/// the file maps to its columns, one entry per message in file order (naming fewer topics
/// decodes less: ``/scene`` is the slowest to convert). An unknown topic name is a
/// ``ValueError``. The columns:
///
/// - ``log_time_s``: the message's log time (board time, s), float64;
/// - one column per JSON field of the record, named as in the log (units in the names:
///   ``desired_ap_deg``, ``position_mm``, ``tension_n``): numbers (integers such as ``tick``
///   or ``run`` included) as float64, with NaN where a message lacks the field (``wall_s``
///   on ``start`` markers); fixed-length number lists as float64 arrays of shape (M, k)
///   (``position_mm`` (M, 3), ``quaternion_wxyz`` (M, 4), per-tendon lists (M, N));
///   strings as numpy str arrays; booleans as bool;
/// - nested objects flattened with dotted names: the Foxglove ``/transforms`` give
///   ``translation.x``, ``rotation.w``, ``timestamp.sec``, ... as float64;
/// - anything else (``/scene``'s ``entities``, lists of objects or of varying length) as a
///   numpy object array of the JSON values as dicts and lists.
///
/// Channels of other topics are skipped. A killed run's file without its end is read up to
/// its last complete chunk.
///
/// Raises ``OSError`` (``FileNotFoundError``, ``IsADirectoryError``, ... with the path as
/// ``filename``) when the file cannot be read, and ``ValueError`` naming the file (and the
/// topic and time of the message) when it is not MCAP, is damaged, or has a message that
/// does not decode as its record.
#[pyfunction]
#[pyo3(signature = (path, topics = None))]
pub fn read_mcap<'py>(
    py: Python<'py>,
    path: PathBuf,
    topics: Option<Vec<String>>,
) -> PyResult<Bound<'py, PyDict>> {
    let topics = select(topics)?;
    let tables = py.detach(|| -> Result<Vec<Table>, Failure> {
        let log = Log::read_topics(&path, &topics).map_err(Failure::Read)?;
        tables(&log, &topics).map_err(|reason| Failure::Convert(path.clone(), reason))
    })?;
    let out = PyDict::new(py);
    for t in tables {
        let rows = t.log_time_s.len();
        let columns = PyDict::new(py);
        columns.set_item(LOG_TIME, PyArray1::from_vec(py, t.log_time_s))?;
        for (name, c) in t.columns {
            columns.set_item(name, column(py, rows, c)?)?;
        }
        out.set_item(t.topic, columns)?;
    }
    Ok(out)
}
