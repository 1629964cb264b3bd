//! `zeroslack.run_experiment(...)`: `zeroslack experiment` from Python.
//!
//! The keyword arguments are set on host-cli's [`ExperimentArgs`], starting from the command
//! line's own defaults ([`ExperimentArgs::defaults`]): an argument left out (or `None`) keeps
//! the command line's default, so the two cannot differ. The options are checked by
//! host-cli ([`ExperimentArgs::check`]) and the experiment is
//! [`host_cli::experiment::run_checked`]; every error names the keyword argument it concerns.
//!
//! The experiment runs on a worker thread with the GIL released. The calling thread wakes
//! every [`POLL`] to run Python's signal handlers, so Ctrl-C (`KeyboardInterrupt`) stops the
//! experiment the way it stops the command line: the board is held and stopped, the log
//! finished, and the `KeyboardInterrupt` raised.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex, PoisonError};
use std::time::Duration;

use clap::{CommandFactory, ValueEnum};
use host_cli::cli::{Cli, CompensatorKind, DriveArg, ExperimentArgs, TelemetryFieldsArg};
use host_cli::error::{CliError, EXIT_INPUT};
use host_cli::experiment::{ExperimentReport, RunError, TRIALS};
use host_cli::log::records::axis_name;
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyList, PyString, PyTuple};
use zeroslack_core::geometry::Axis;

use crate::board::PySimulatedBoard;
use crate::json::to_python;

/// How often the waiting thread runs Python's signal handlers.
pub const POLL: Duration = Duration::from_millis(20);

/// Bad input (exit code 2: a bad option, file or board address) is a `ValueError`; any
/// other failure (the board, the log, an interruption) a `RuntimeError`.
pub fn cli_error(e: CliError) -> PyErr {
    if e.code == EXIT_INPUT {
        PyValueError::new_err(e.message)
    } else {
        PyRuntimeError::new_err(e.message)
    }
}

/// The long flags of `zeroslack experiment` (`amplitude-deg`).
fn experiment_flags() -> Vec<String> {
    Cli::command()
        .find_subcommand("experiment")
        .map(|cmd| {
            cmd.get_arguments()
                .filter_map(|a| a.get_long().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default()
}

/// A command-line message in Python's words: the command line's messages name the flag
/// first (`--connect 127.0.0.1:1: cannot reach the board`), which becomes the keyword
/// argument (`connect = 127.0.0.1:1: cannot reach the board`); a message about `field`
/// that names no flag gets the field in front (`calibration: cal.toml: cannot read`).
fn python_words(message: &str, field: Option<&str>) -> String {
    for long in experiment_flags() {
        if let Some(rest) = message.strip_prefix(&format!("--{long} ")) {
            return format!("{} = {rest}", long.replace('-', "_"));
        }
    }
    match field {
        Some(field) => format!("{field}: {message}"),
        None => message.to_owned(),
    }
}

/// The Python exception of a failed run, naming the keyword argument it concerns.
fn run_error(e: RunError) -> PyErr {
    match e {
        RunError::Option(e) => PyValueError::new_err(e.to_string()),
        RunError::Other { field, mut error } => {
            error.message = python_words(&error.message, field);
            cli_error(error)
        }
    }
}

fn type_name(value: &Bound<'_, PyAny>) -> String {
    value
        .get_type()
        .name()
        .map_or_else(|_| "?".to_owned(), |n| n.to_string())
}

/// `axes`: `"ap"`, `"ap,rl"` or a sequence of axis names.
fn read_axes(value: &Bound<'_, PyAny>) -> PyResult<Vec<Axis>> {
    let names: Vec<String> = if let Ok(text) = value.cast::<PyString>() {
        let text: String = text.extract()?;
        if text.trim().is_empty() {
            Vec::new()
        } else {
            text.split(',').map(|s| s.trim().to_owned()).collect()
        }
    } else if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
        value
            .try_iter()?
            .map(|item| {
                let item = item?;
                item.extract::<String>().map_err(|_| {
                    PyTypeError::new_err(format!(
                        "axes: expected axis names (str), got a {}",
                        type_name(&item)
                    ))
                })
            })
            .collect::<PyResult<_>>()?
    } else {
        return Err(PyTypeError::new_err(format!(
            "axes: expected a str or a list or tuple of str, got {}",
            type_name(value)
        )));
    };
    names
        .iter()
        .map(|name| {
            axis_name::parse(name).ok_or_else(|| {
                PyValueError::new_err(format!(
                    "axes = {}: '{name}' is not an axis ('ap' or 'rl')",
                    value
                        .repr()
                        .map_or_else(|_| "?".to_owned(), |r| r.to_string())
                ))
            })
        })
        .collect()
}

/// `compensator`: one of the command line's compensator names (any case).
fn read_compensator(name: &str) -> PyResult<CompensatorKind> {
    CompensatorKind::from_str(name, true).map_err(|_| {
        let names: Vec<String> = CompensatorKind::value_variants()
            .iter()
            .filter_map(|k| k.to_possible_value())
            .map(|v| format!("'{}'", v.get_name()))
            .collect();
        PyValueError::new_err(format!(
            "compensator = '{name}': not one of {}",
            names.join(", ")
        ))
    })
}

/// `drive`: `"zero-slack"` or `"knob"`.
fn read_drive(name: &str) -> PyResult<DriveArg> {
    DriveArg::from_str(name, true).map_err(|_| {
        PyValueError::new_err(format!("drive = '{name}': not one of 'zero-slack', 'knob'"))
    })
}

/// `trials`: an integer (anything with `__index__`, not a bool) in [`TRIALS`].
fn read_trials(value: &Bound<'_, PyAny>) -> PyResult<u32> {
    let n = read_index("trials", value)?;
    n.extract::<i128>()
        .ok()
        .and_then(|wide| u32::try_from(wide).ok())
        .filter(|n| TRIALS.contains(n))
        .ok_or_else(|| {
            PyValueError::new_err(format!(
                "trials = {}: must be from {} to {}",
                repr(&n),
                TRIALS.start(),
                TRIALS.end()
            ))
        })
}

/// The integer argument `name` (anything with `__index__`, not a bool) as an `N`; a value
/// outside `N`'s range is refused naming it (the option's own range is checked with the
/// other options).
fn read_int<N: TryFrom<i128>>(name: &str, value: &Bound<'_, PyAny>) -> PyResult<N> {
    let n = read_index(name, value)?;
    n.extract::<i128>()
        .ok()
        .and_then(|wide| N::try_from(wide).ok())
        .ok_or_else(|| PyValueError::new_err(format!("{name} = {}: out of range", repr(&n))))
}

/// `value` through `operator.index` (an int, or anything with `__index__`), refusing a bool.
fn read_index<'py>(name: &str, value: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    if value.is_instance_of::<PyBool>() {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected an int, got bool"
        )));
    }
    let index = value.py().import("operator")?.getattr("index")?;
    index.call1((value,)).map_err(|_| {
        PyTypeError::new_err(format!("{name}: expected an int, got {}", type_name(value)))
    })
}

/// `repr(value)`, or `?` when Python cannot give one.
fn repr(value: &Bound<'_, PyAny>) -> String {
    value
        .repr()
        .map_or_else(|_| "?".to_owned(), |r| r.to_string())
}

/// `telemetry_fields`: `"all"` or `"angles"`.
fn read_telemetry_fields(name: &str) -> PyResult<TelemetryFieldsArg> {
    TelemetryFieldsArg::from_str(name, true).map_err(|_| {
        PyValueError::new_err(format!(
            "telemetry_fields = '{name}': not one of 'all', 'angles'"
        ))
    })
}

/// `path` as text: `tracker` is a `HOST:PORT` or a device path.
fn path_text(name: &str, path: PathBuf) -> PyResult<String> {
    path.into_os_string()
        .into_string()
        .map_err(|p| PyValueError::new_err(format!("{name} = {p:?}: not valid UTF-8")))
}

/// A flag the worker sets when it is done, and the waiting thread waits on.
#[derive(Debug, Default)]
struct Done {
    done: Mutex<bool>,
    changed: Condvar,
}

impl Done {
    fn set(&self) {
        *self.done.lock().unwrap_or_else(PoisonError::into_inner) = true;
        self.changed.notify_all();
    }

    /// Waits up to `timeout`; whether the worker is done.
    fn wait(&self, timeout: Duration) -> bool {
        let guard = self.done.lock().unwrap_or_else(PoisonError::into_inner);
        let (guard, _) = self
            .changed
            .wait_timeout_while(guard, timeout, |done| !*done)
            .unwrap_or_else(PoisonError::into_inner);
        *guard
    }
}

/// Runs the paper's validation experiment (``zeroslack experiment``): per axis and trial an
/// eased sinusoid of bending angle without and then with hysteresis compensation, the EM
/// tracker as ground truth, everything logged to the MCAP file ``out``; returns the
/// ``ExperimentResult`` that ``zeroslack experiment --json`` writes.
///
/// The keyword arguments are the command line's options (``amplitude_deg`` is
/// ``--amplitude-deg``), with its defaults; ``None`` keeps the default. The board is the
/// in-process simulator unless ``connect`` (``HOST:PORT``) or ``serial`` (a device path)
/// names a standalone one; ``plant`` (a plant file) is for the in-process board only and
/// ``tracker`` (``HOST:PORT`` or a device path) for a standalone one; ``calibration`` is the
/// controller's calibration file, refused when it was identified on another catheter than
/// the attached one unless ``ignore_catheter_id``. ``board``, a ``SimulatedBoard``, runs the
/// experiment on that board as it stands (its catheter engaged, or engaged first) instead of
/// a fresh one, and leaves it ready for the next call; it cannot be combined with
/// ``connect``, ``serial``, ``plant`` or ``tracker``. ``axes`` is ``"ap"``, ``"rl"``, ``"ap,rl"`` or a sequence
/// of them, in the order to run. ``compensator`` (default ``"directional"``, the paper's) and
/// ``comp_width_deg``, ``comp_deadband_deg``, ``comp_ramp_s`` set the compensated runs.
/// ``drive`` is ``"zero-slack"`` (the paper's) or ``"knob"`` (the conventional drive).
/// ``telemetry_every`` (board ticks between telemetry frames), ``telemetry_fields``
/// (``"all"`` or ``"angles"``), ``point_every`` (ticks between trajectory points, which the
/// board interpolates) and ``lead_ticks`` size the link for a slow board or UART. ``live``
/// (``"IP:PORT"``) also serves the run to Foxglove over its WebSocket protocol, in a build
/// with the live view.
/// The log is written to ``out`` only (no other file or folder is created); ``json`` also
/// writes the result there as JSON.
///
/// The progress bar (``no_progress=False``) is drawn on stderr only when stderr is a
/// terminal. Runs with the GIL released. Ctrl-C (``KeyboardInterrupt``) holds and stops the
/// board and finishes the log, as on the command line, then raises.
///
/// Raises ``TypeError`` for an argument of the wrong type, ``ValueError`` naming the
/// argument for a bad value (``period_s = -1: must be greater than 0``), conflicting
/// arguments, an amplitude past the envelope, an output folder that does not exist, an
/// unreadable calibration or an unreachable board, and ``RuntimeError`` when the board,
/// the link or the log fails during the run.
#[pyfunction]
#[pyo3(
    signature = (
        *, connect = None, serial = None, plant = None, calibration = None,
        ignore_catheter_id = None, tracker = None, amplitude_deg = None, period_s = None, cycles = None, trials = None, axes = None,
        ease_s = None, compensator = None, comp_width_deg = None, comp_deadband_deg = None,
        comp_ramp_s = None, drive = None, telemetry_every = None, telemetry_fields = None,
        point_every = None, lead_ticks = None, out, live = None, json = None, no_progress = None,
        board = None
    ),
    text_signature = "(*, connect=None, serial=None, plant=None, calibration=None, \
        ignore_catheter_id=False, tracker=None, amplitude_deg=60.0, period_s=8.0, cycles=2.0, trials=3, \
        axes=('ap', 'rl'), ease_s=2.0, compensator=None, comp_width_deg=None, \
        comp_deadband_deg=0.5, comp_ramp_s=0.0, drive='zero-slack', telemetry_every=1, \
        telemetry_fields='all', point_every=1, lead_ticks=60, out, live=None, json=None, \
        no_progress=False, board=None)"
)]
#[allow(clippy::too_many_arguments)]
pub fn run_experiment<'py>(
    py: Python<'py>,
    connect: Option<String>,
    serial: Option<PathBuf>,
    plant: Option<PathBuf>,
    calibration: Option<PathBuf>,
    ignore_catheter_id: Option<bool>,
    tracker: Option<PathBuf>,
    amplitude_deg: Option<f64>,
    period_s: Option<f64>,
    cycles: Option<f64>,
    trials: Option<Bound<'py, PyAny>>,
    axes: Option<Bound<'py, PyAny>>,
    ease_s: Option<f64>,
    compensator: Option<String>,
    comp_width_deg: Option<f64>,
    comp_deadband_deg: Option<f64>,
    comp_ramp_s: Option<f64>,
    drive: Option<String>,
    telemetry_every: Option<Bound<'py, PyAny>>,
    telemetry_fields: Option<String>,
    point_every: Option<Bound<'py, PyAny>>,
    lead_ticks: Option<Bound<'py, PyAny>>,
    out: PathBuf,
    live: Option<String>,
    json: Option<PathBuf>,
    no_progress: Option<bool>,
    board: Option<Bound<'py, PySimulatedBoard>>,
) -> PyResult<Bound<'py, PyAny>> {
    let simulated = board;
    if simulated.is_some() {
        refuse_with_board(&[
            ("connect", connect.is_some()),
            ("serial", serial.is_some()),
            ("plant", plant.is_some()),
            ("tracker", tracker.is_some()),
        ])?;
    }
    let mut args = ExperimentArgs::defaults().map_err(cli_error)?;
    let board = &mut args.board;
    board.connect = connect.or(board.connect.take());
    board.serial = serial.or(board.serial.take());
    board.plant = plant.or(board.plant.take());
    board.calibration = calibration.or(board.calibration.take());
    if let Some(ignore) = ignore_catheter_id {
        board.ignore_catheter_id = ignore;
    }
    if let Some(tracker) = tracker {
        board.tracker = Some(path_text("tracker", tracker)?);
    }
    let set = |slot: &mut f64, value: Option<f64>| {
        if let Some(v) = value {
            *slot = v;
        }
    };
    set(&mut args.amplitude_deg, amplitude_deg);
    set(&mut args.period_s, period_s);
    set(&mut args.cycles, cycles);
    set(&mut args.ease_s, ease_s);
    if let Some(trials) = trials {
        args.trials = read_trials(&trials)?;
    }
    if let Some(axes) = axes {
        args.axes = read_axes(&axes)?;
    }
    let comp = &mut args.compensation;
    if let Some(name) = compensator {
        comp.compensator = Some(read_compensator(&name)?);
    }
    if comp_width_deg.is_some() {
        comp.comp_width_deg = comp_width_deg;
    }
    set(&mut comp.comp_deadband_deg, comp_deadband_deg);
    set(&mut comp.comp_ramp_s, comp_ramp_s);
    if let Some(drive) = drive {
        args.drive = read_drive(&drive)?;
    }
    let link = &mut args.link;
    if let Some(n) = telemetry_every {
        link.telemetry_every = read_int("telemetry_every", &n)?;
    }
    if let Some(name) = telemetry_fields {
        link.telemetry_fields = read_telemetry_fields(&name)?;
    }
    if let Some(n) = point_every {
        link.point_every = read_int("point_every", &n)?;
    }
    if let Some(n) = lead_ticks {
        link.lead_ticks = read_int("lead_ticks", &n)?;
    }
    args.out = Some(out);
    if let Some(addr) = live {
        args.live.live = Some(addr.parse().map_err(|_| {
            PyValueError::new_err(format!(
                "live = {addr}: not IP:PORT (such as 127.0.0.1:8765)"
            ))
        })?);
    }
    args.json = json.or(args.json.take());
    if let Some(no_progress) = no_progress {
        args.no_progress = no_progress;
    }
    args.check().map_err(|e| run_error(e.into()))?;
    let show_progress = !args.no_progress;
    match simulated {
        None => run(py, |stop| {
            host_cli::experiment::run_checked(&args, show_progress, stop)
        }),
        Some(board) => {
            let board = board.get();
            run(py, |stop| {
                host_cli::experiment::run_on(&args, &mut board.session(), show_progress, stop)
            })
        }
    }
}

/// Refuses the board options a `SimulatedBoard` replaces, naming the first one given.
fn refuse_with_board(given: &[(&str, bool)]) -> PyResult<()> {
    match given.iter().find(|(_, set)| *set) {
        Some((name, _)) => Err(PyValueError::new_err(format!(
            "{name}: cannot be used with board (the experiment runs on the SimulatedBoard given)"
        ))),
        None => Ok(()),
    }
}

/// Runs `experiment` on a worker thread (see the module docs); it gets the stop flag that
/// Ctrl-C sets.
fn run<'py>(
    py: Python<'py>,
    experiment: impl FnOnce(&AtomicBool) -> Result<ExperimentReport, RunError> + Send,
) -> PyResult<Bound<'py, PyAny>> {
    let stop = AtomicBool::new(false);
    let done = Done::default();
    let mut interrupt: Option<PyErr> = None;
    let joined = std::thread::scope(|scope| {
        let worker = scope.spawn(|| {
            let result = experiment(&stop);
            done.set();
            result
        });
        while !py.detach(|| done.wait(POLL)) {
            if interrupt.is_none()
                && let Err(e) = py.check_signals()
            {
                // Ctrl-C: the experiment holds and stops the board, finishes the log and
                // returns; the exception is raised once it has.
                stop.store(true, Ordering::Relaxed);
                interrupt = Some(e);
            }
        }
        worker.join()
    });
    if let Some(e) = interrupt {
        return Err(e);
    }
    let report = joined
        .map_err(|_| PyRuntimeError::new_err("internal error: the experiment thread panicked"))?
        .map_err(run_error)?;
    to_python(py, &report.json)
}

/// The options of ``zeroslack experiment`` with their defaults as its parser defines them:
/// ``{name: default}`` with names as keyword arguments (``amplitude_deg``), each default as
/// the command line's text (``"60"``), a list of texts for a list option (``["ap", "rl"]``),
/// ``"false"`` for a bare flag, ``None`` without a default. For the tests, which compare it
/// with ``run_experiment``'s signature.
#[pyfunction]
#[pyo3(name = "_experiment_defaults")]
pub fn experiment_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let out = PyDict::new(py);
    let mut cli = Cli::command();
    // Building fills in what clap derives itself (the `false` default of a bare flag).
    cli.build();
    let experiment = cli
        .get_subcommands()
        .find(|c| c.get_name() == "experiment")
        .ok_or_else(|| PyRuntimeError::new_err("internal error: no `experiment` command"))?;
    for arg in experiment.get_arguments() {
        let Some(long) = arg.get_long() else {
            continue;
        };
        if matches!(long, "help" | "version") {
            continue;
        }
        let defaults: Vec<String> = arg
            .get_default_values()
            .iter()
            .map(|v| v.to_string_lossy().into_owned())
            .collect();
        let name = long.replace('-', "_");
        match defaults.as_slice() {
            [] => out.set_item(name, py.None())?,
            [one] => out.set_item(name, one)?,
            many => out.set_item(name, many.to_vec())?,
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_keyword_argument() {
        assert_eq!(
            python_words("--connect 127.0.0.1:1: cannot reach the board", None),
            "connect = 127.0.0.1:1: cannot reach the board"
        );
        assert_eq!(
            python_words("--comp-width-deg 3: x", Some("out")),
            "comp_width_deg = 3: x"
        );
        assert_eq!(
            python_words("c.toml: cannot read", Some("calibration")),
            "calibration: c.toml: cannot read"
        );
        assert_eq!(python_words("the board faulted", None), "the board faulted");
    }

    #[test]
    fn done_wakes_the_waiter() {
        let done = Done::default();
        assert!(!done.wait(Duration::from_millis(1)));
        done.set();
        assert!(done.wait(Duration::from_secs(5)));
    }
}
