//! `zeroslack.sweep`'s native half: a sweep file (or the same structure as JSON) read into its
//! runs by host-cli's sweep reader, and runs executed by host-cli's sweep runner, with the
//! GIL released. Each run travels as a JSON string ([`host_cli::sweep::RunSpec`] in,
//! [`host_cli::sweep::RunRecord`] out), so a Dask task pickles nothing but a string.
//!
//! While runs execute, the calling thread wakes every [`crate::experiment::POLL`] to run
//! Python's signal handlers: Ctrl-C stops the runs (their boards held and stopped) and raises
//! `KeyboardInterrupt` once they have.

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use host_cli::sweep::{self, RunRecord, RunSpec, Sweep};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::experiment::POLL;

/// The runs of a sweep, each as the JSON of its `RunSpec`. `spec` is a path to a sweep
/// file, or, with `is_json`, the sweep file's structure as JSON text (relative paths in it
/// are relative to `base_dir`). `logs_dir`, when given, keeps each run's MCAP log there.
#[pyfunction]
#[pyo3(signature = (spec, is_json=false, base_dir=None, logs_dir=None))]
pub fn sweep_runs(
    spec: PathBuf,
    is_json: bool,
    base_dir: Option<PathBuf>,
    logs_dir: Option<PathBuf>,
) -> PyResult<(Vec<String>, Vec<String>, Vec<String>)> {
    let sweep = if is_json {
        let text = spec.to_string_lossy();
        let table: toml::Table = serde_json::from_str(&text)
            .map_err(|e| PyValueError::new_err(format!("sweep spec: {e}")))?;
        let toml_text = toml::to_string(&table)
            .map_err(|e| PyValueError::new_err(format!("sweep spec: {e}")))?;
        Sweep::parse(&toml_text, "sweep spec", &base_dir.unwrap_or_default())
    } else {
        Sweep::load(&spec)
    }
    .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let runs = sweep
        .runs
        .iter()
        .map(|r| {
            let mut r = r.clone();
            if let Some(dir) = &logs_dir {
                r.log = Some(dir.join(format!("run-{:05}.mcap", r.run)));
            }
            serde_json::to_string(&r).map_err(|e| PyRuntimeError::new_err(e.to_string()))
        })
        .collect::<PyResult<Vec<_>>>()?;
    Ok((runs, sweep.varied, sweep.compensators))
}

fn spec_of(json: &str) -> PyResult<RunSpec> {
    serde_json::from_str(json).map_err(|e| PyValueError::new_err(format!("not a sweep run: {e}")))
}

fn record_json(r: &RunRecord) -> PyResult<String> {
    serde_json::to_string(r).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Runs `work` on a worker thread with the GIL released, waking to run Python's signal
/// handlers; Ctrl-C sets the stop flag and raises once `work` returned.
fn detached<T: Send>(py: Python<'_>, work: impl FnOnce(&AtomicBool) -> T + Send) -> PyResult<T> {
    let stop = AtomicBool::new(false);
    let done = AtomicBool::new(false);
    let mut interrupt = None;
    let waiter = std::thread::current();
    let out = std::thread::scope(|scope| {
        let worker = scope.spawn(|| {
            let r = work(&stop);
            done.store(true, Ordering::Release);
            waiter.unpark();
            r
        });
        while !done.load(Ordering::Acquire) {
            py.detach(|| std::thread::park_timeout(POLL));
            if interrupt.is_none()
                && let Err(e) = py.check_signals()
            {
                stop.store(true, Ordering::Relaxed);
                interrupt = Some(e);
            }
        }
        worker.join()
    });
    if let Some(e) = interrupt {
        return Err(e);
    }
    out.map_err(|_| PyRuntimeError::new_err("internal error: a sweep thread panicked"))
}

/// Runs one run (the JSON of a `RunSpec`) and returns its record's JSON. A failed run is a
/// record with `status` `failed`, not an exception.
#[pyfunction]
pub fn sweep_run(py: Python<'_>, run: &str) -> PyResult<String> {
    let spec = spec_of(run)?;
    let record = detached(py, |stop| sweep::execute(&spec, None, stop, &mut |_| {}))?;
    record_json(&record)
}

/// Runs every run on `threads` worker threads in this process and returns the records'
/// JSON in run order.
#[pyfunction]
#[pyo3(signature = (runs, threads=None))]
pub fn sweep_local(
    py: Python<'_>,
    runs: Vec<String>,
    threads: Option<usize>,
) -> PyResult<Vec<String>> {
    let specs = runs
        .iter()
        .map(|r| spec_of(r))
        .collect::<PyResult<Vec<_>>>()?;
    let threads = threads.unwrap_or_else(sweep::default_threads).max(1);
    let records = Mutex::new(Vec::with_capacity(specs.len()));
    let result = detached(py, |stop| {
        sweep::run_all(&specs, threads, None, stop, &mut |_, _| {}, &mut |r| {
            records.lock().map_err(|_| "poisoned".to_owned())?.push(r);
            Ok(())
        })
    })?;
    result.map_err(PyRuntimeError::new_err)?;
    let records = records
        .into_inner()
        .map_err(|_| PyRuntimeError::new_err("internal error: poisoned"))?;
    records.iter().map(record_json).collect()
}
