//! `zeroslack.SimulatedBoard`: an in-process simulated board kept between calls, for the
//! separable workflow (release a catheter, swap it on the bench, engage the next one) and
//! `zeroslack.write_calibration`, a calibration file of given parameters and catheter id.
//!
//! Every operation is host-cli's (the `zeroslack` command of the same name: `release`,
//! `engage`, `stop`, `clear-fault`, `status --json`) on a session that stays open, and the
//! bench operations are the simulator's (`attach_catheter`, `detach_catheter`). Each runs
//! with the GIL released.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Mutex, MutexGuard, PoisonError};

use host_cli::board::{Board, InProcess, Transport, open};
use host_cli::calibration_file;
use host_cli::calibration_file::FitReport;
use host_cli::error::CliError;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use zeroslack_core::CatheterParams;
use zeroslack_core::protocol::HostMsg;

use crate::experiment::cli_error;
use crate::json::to_python;
use crate::params::{AnyParams, PyCatheterParams};

/// A simulated board (firmware and plant) in this process that keeps its state between
/// calls: its catheter can be released, detached and another attached, then engaged, as
/// between two patients. ``plant`` is a plant file (the default plant without); the
/// controller starts with the default calibration.
///
/// ``zeroslack.run_experiment(board=...)`` runs the experiment on it. Operations the board
/// or the fan lock refuses raise ``RuntimeError`` saying what was refused and why; a bad
/// file raises ``ValueError`` naming it. Every call runs with the GIL released; one call at
/// a time (a call from another thread waits).
#[pyclass(module = "zeroslack", name = "SimulatedBoard", frozen)]
pub struct PySimulatedBoard {
    // Boxed: the simulator holds SIMD values aligned to 32 bytes, and a Python object's
    // storage is aligned to 16 only.
    board: Box<Mutex<Board<InProcess>>>,
}

impl PySimulatedBoard {
    /// The open session (a panic in an earlier call leaves it usable: the board's own state
    /// machine is what holds its state).
    pub fn session(&self) -> MutexGuard<'_, Board<InProcess>> {
        self.board.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Runs `f` on the session with the GIL released.
    fn with<T: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut Board<InProcess>) -> Result<T, CliError> + Send,
    ) -> PyResult<T> {
        py.detach(|| f(&mut self.session())).map_err(cli_error)
    }

    /// The status after `f` ran on the session.
    fn then_status<'py>(
        &self,
        py: Python<'py>,
        f: impl FnOnce(&mut Board<InProcess>) -> Result<String, CliError> + Send,
    ) -> PyResult<Bound<'py, PyAny>> {
        let value = self.with(py, |board| {
            f(board)?;
            status_of(board)
        })?;
        to_python(py, &value)
    }
}

/// The status document of the board (`zeroslack status --json`).
fn status_of(board: &mut Board<InProcess>) -> Result<serde_json::Value, CliError> {
    let s = board
        .status()
        .map_err(|e| CliError::failure(format!("{}: {e}", board.transport().describe())))?;
    Ok(host_cli::status::status_json(board, &s))
}

#[pymethods]
impl PySimulatedBoard {
    #[new]
    #[pyo3(signature = (plant = None))]
    fn new(py: Python<'_>, plant: Option<PathBuf>) -> PyResult<Self> {
        let board = py
            .detach(|| open::in_process(plant.as_deref(), &CatheterParams::default()))
            .map_err(|e| match plant.as_deref() {
                Some(_) => PyValueError::new_err(format!("plant: {}", e.message)),
                None => cli_error(e),
            })?;
        Ok(Self {
            board: Box::new(Mutex::new(board)),
        })
    }

    /// The board's status (``zeroslack status --json``): its state, whether a catheter is
    /// attached and its id, the counters, the motors and tensions, and how far its ticks
    /// ran behind its clock (``late_ticks``, ``max_lag_ms``; an in-process board has no
    /// clock to fall behind).
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let value = self.with(py, status_of)?;
        to_python(py, &value)
    }

    /// Releases the catheter (``zeroslack release``): tensions ramp down, the rods retract
    /// clear of the anchors and the board forgets the contacts and zeros; returns the status
    /// once released. Accepted only straight and at rest (stopped, ready, or holding
    /// straight): otherwise ``RuntimeError`` with the board's state and what to do, and
    /// nothing moves.
    fn release<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.then_status(py, host_cli::control::release_on)
    }

    /// Engages the attached catheter (``zeroslack engage``): the rods find the anchors by
    /// magnetic contact, then pretension; returns the status once ready. With no catheter
    /// attached the board finds no contact within the engage travel and faults
    /// (``EngageFailed``): ``RuntimeError`` saying so and what to do (``clear_fault``,
    /// ``release``, attach a catheter, engage again).
    fn engage<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.then_status(py, host_cli::control::engage_on)
    }

    /// Stops the board straight, every tendon at ``tmin`` (``zeroslack stop``); returns the
    /// status.
    fn stop<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.then_status(py, host_cli::control::stop_on)
    }

    /// Clears a latched fault (``zeroslack clear-fault``); returns the status.
    /// ``RuntimeError`` while the cause is still present.
    fn clear_fault<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.then_status(py, host_cli::control::clear_fault_on)
    }

    /// The bench operation between patients: detaches the attached catheter and returns its
    /// id (``None`` for a catheter without one). ``RuntimeError`` when none is attached or a
    /// rod is forward of the fan lock (``release`` first).
    fn detach_catheter(&self, py: Python<'_>) -> PyResult<Option<u32>> {
        py.detach(|| self.session().transport_mut().detach_catheter())
            .map_err(PyRuntimeError::new_err)
    }

    /// Attaches the catheter of the catheter file ``catheter`` (a plant file's front portion:
    /// ``[front]`` with its id, ``motors.contact_gap_mm``, ``[tendons]``, ``[sheath]``,
    /// ``[shaft]``, ``[drift]``, ``[catheter]``) and returns its id. ``ValueError`` naming the
    /// file and key when it cannot be read; ``RuntimeError`` when a catheter is attached
    /// already or a rod is forward of the fan lock, as the fan lock would refuse it.
    fn attach_catheter(&self, py: Python<'_>, catheter: PathBuf) -> PyResult<Option<u32>> {
        py.detach(|| {
            self.session()
                .transport_mut()
                .attach_catheter_file(&catheter)
        })
        .map_err(|e| {
            if e.starts_with("attach ") {
                PyRuntimeError::new_err(e)
            } else {
                PyValueError::new_err(format!("catheter: {e}"))
            }
        })
    }

    /// Loads the calibration file ``calibration`` into the controller (the catheter straight:
    /// released, idle, stopped or ready). A file identified on another catheter than the
    /// attached one is refused with ``ValueError`` naming both ids, unless
    /// ``ignore_catheter_id``; an unreadable file is a ``ValueError`` naming it, and a board
    /// that refuses the load (the catheter bent) a ``RuntimeError``.
    #[pyo3(signature = (calibration, *, ignore_catheter_id = false))]
    fn load_calibration(
        &self,
        py: Python<'_>,
        calibration: PathBuf,
        ignore_catheter_id: bool,
    ) -> PyResult<()> {
        self.with(py, |board| {
            let args = host_cli::cli::BoardArgs {
                connect: None,
                serial: None,
                plant: None,
                calibration: Some(calibration.clone()),
                ignore_catheter_id,
                tracker: None,
            };
            let cal = open::calibration(&args)?;
            open::check_calibration_catheter(&args, board)?;
            let what = board.transport().describe();
            let msg = HostMsg::load_calibration(&cal)
                .map_err(|e| CliError::input(format!("{}: {e}", calibration.display())))?;
            board
                .request(msg)
                .map_err(|e| CliError::failure(format!("{what}: load-calibration refused: {e}")))
        })
    }

    /// Calibrates the attached catheter (``zeroslack calibrate``): per iteration and axis an
    /// uncompensated sinusoid of ``amplitude_deg`` and ``period_s`` and one of half the
    /// amplitude and a quarter of the period (``iterations`` of them; without it 2, and up to
    /// 4 while the last measured a gain more than 10 % from 1), the parameters and the
    /// hysteresis model fitted from the tracker's data, logged to the MCAP file ``out``;
    /// writes the calibration file ``write_calibration`` with the attached catheter's id and
    /// returns a dict: ``converged``, ``gain_settled``, ``iterations``, ``kb`` (N m^2 per
    /// axis), ``rotation_deg`` (the layout's identified rotation), ``catheter_id``, ``calibration`` and ``log`` (the two
    /// paths) and ``text`` (what the command prints). ``calibration`` is the initial guess
    /// (the default calibration without), refused when identified on another catheter unless
    /// ``ignore_catheter_id``. The controller keeps its calibration: load the written file
    /// with ``load_calibration``. ``ValueError`` names a bad argument or file,
    /// ``RuntimeError`` a refusal or failure of the board; nothing is written then.
    #[pyo3(signature = (
        write_calibration, *, out, iterations = None, tolerance = 0.01, amplitude_deg = 60.0,
        period_s = 8.0, cycles = 1.0, ease_s = 1.0, calibration = None,
        ignore_catheter_id = false
    ))]
    #[allow(clippy::too_many_arguments)]
    fn calibrate<'py>(
        &self,
        py: Python<'py>,
        write_calibration: PathBuf,
        out: PathBuf,
        iterations: Option<u32>,
        tolerance: f64,
        amplitude_deg: f64,
        period_s: f64,
        cycles: f64,
        ease_s: f64,
        calibration: Option<PathBuf>,
        ignore_catheter_id: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        if let Some(n) = iterations.filter(|n| !(1..=100).contains(n)) {
            return Err(PyValueError::new_err(format!(
                "iterations = {n}: must be from 1 to 100"
            )));
        }
        for (name, v, zero_ok) in [
            ("tolerance", tolerance, false),
            ("amplitude_deg", amplitude_deg, false),
            ("period_s", period_s, false),
            ("cycles", cycles, false),
            ("ease_s", ease_s, true),
        ] {
            let ok = v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0));
            if !ok {
                let bound = if zero_ok {
                    "0 or more"
                } else {
                    "greater than 0"
                };
                return Err(PyValueError::new_err(format!(
                    "{name} = {v}: must be finite and {bound}"
                )));
            }
        }
        let args = host_cli::cli::CalibrateArgs {
            board: host_cli::cli::BoardArgs {
                connect: None,
                serial: None,
                plant: None,
                calibration,
                ignore_catheter_id,
                tracker: None,
            },
            iterations,
            tolerance,
            amplitude_deg,
            period_s,
            cycles,
            ease_s,
            out: Some(out),
            live: host_cli::cli::LiveArgs { live: None },
            write_calibration,
        };
        let stop = AtomicBool::new(false);
        let value = self.with(py, |board| {
            let report = host_cli::calibrate::run_on(&args, board, &stop, &mut |_| {})?;
            let catheter_id = board
                .status()
                .map_err(|e| CliError::failure(format!("{}: {e}", board.transport().describe())))?
                .catheter_id;
            let o = &report.outcome;
            Ok(serde_json::json!({
                "converged": o.converged,
                "gain_settled": o.gain_settled,
                "iterations": o.iterations.len(),
                "kb": o.params.kb,
                "rotation_deg": o.iterations.last().map_or(0.0, |i| i.next_rotation.to_degrees()),
                "catheter_id": catheter_id,
                "calibration": args.write_calibration.display().to_string(),
                "log": args.out_path().display().to_string(),
                "text": report.text,
            }))
        })?;
        to_python(py, &value)
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        py.detach(|| {
            let mut board = self.session();
            match board.status() {
                Ok(s) => format!(
                    "SimulatedBoard(state={:?}, catheter={:?})",
                    s.state.name(),
                    host_cli::control::catheter_words(&s)
                ),
                Err(e) => format!("SimulatedBoard(<{e}>)"),
            }
        })
    }
}

/// Writes a calibration file (as ``zeroslack calibrate --write-calibration`` does) holding
/// ``params``, a catheter of 4 tendons, and, when given, the id of the catheter it was
/// identified on, ``catheter_id``: a board with another catheter attached refuses it unless
/// told to ignore the id. ``ValueError`` for another tendon count or a path that cannot be
/// written.
#[pyfunction]
#[pyo3(signature = (path, params, *, catheter_id = None))]
pub fn write_calibration(
    path: PathBuf,
    params: &Bound<'_, PyCatheterParams>,
    catheter_id: Option<u32>,
) -> PyResult<()> {
    let AnyParams::N4(p) = &params.get().params else {
        return Err(PyValueError::new_err(format!(
            "params: a calibration file is for a catheter of 4 tendons, these have {}",
            crate::dispatch::dispatch!(AnyParams, &params.get().params, p => p.dx.len())
        )));
    };
    let header = match catheter_id {
        Some(id) => format!("zeroslack.write_calibration, catheter {id}"),
        None => "zeroslack.write_calibration".to_owned(),
    };
    let text = calibration_file::to_toml_for(p, &FitReport::default(), &header, catheter_id)
        .map_err(cli_error)?;
    host_cli::output::write_bytes_atomic(&path, text.as_bytes())
        .map_err(|e| PyValueError::new_err(format!("path = {}: cannot write: {e}", path.display())))
}
