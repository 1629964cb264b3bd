//! `zeroslack.run_experiment(**options)`: `zeroslack experiment` from Python.
//!
//! The keyword arguments become the command line they stand for
//! (`amplitude_deg=45, axes=["ap"]` -> `zeroslack experiment --amplitude-deg=45 --axes=ap`),
//! which host-cli's own clap parser turns into its `ExperimentArgs`: options, defaults,
//! validation and messages are the command line's. The experiment is
//! [`host_cli::experiment::run_command`]; its `--json` document comes back as a dict.
//!
//! The experiment runs on a worker thread with the GIL released. The calling thread wakes
//! every [`POLL`] to run Python's signal handlers, so Ctrl-C (`KeyboardInterrupt`) stops the
//! experiment the way it stops the command line: the board is held and stopped, the log
//! finished, and the `KeyboardInterrupt` raised.

use std::ffi::OsString;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex, PoisonError};
use std::time::Duration;

use clap::{ArgAction, CommandFactory, Parser};
use host_cli::cli::{Cli, Command, ExperimentArgs};
use host_cli::error::{CliError, EXIT_INPUT};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use crate::json::to_python;

/// The subcommand `run_experiment` stands for.
const SUBCOMMAND: &str = "experiment";
/// How often the waiting thread runs Python's signal handlers.
pub const POLL: Duration = Duration::from_millis(20);

/// One option of `zeroslack experiment`, as Python names it.
#[derive(Debug, Clone, PartialEq, Eq)]
struct OptionSpec {
    /// Keyword argument: the long flag with `_` for `-` (`amplitude_deg`).
    name: String,
    /// Long flag without the dashes (`amplitude-deg`).
    long: String,
    /// A bare flag (`--no-progress`), set by `True`.
    flag: bool,
    /// Separator of a list value (`,` for `--axes`).
    delimiter: Option<char>,
}

/// The options of `zeroslack experiment`, read from its clap definition.
fn option_specs() -> Vec<OptionSpec> {
    let cli = Cli::command();
    let Some(cmd) = cli.get_subcommands().find(|c| c.get_name() == SUBCOMMAND) else {
        return Vec::new();
    };
    cmd.get_arguments()
        .filter_map(|arg| {
            let long = arg.get_long()?;
            if matches!(long, "help" | "version") {
                return None;
            }
            Some(OptionSpec {
                name: long.replace('-', "_"),
                long: long.to_owned(),
                flag: matches!(arg.get_action(), ArgAction::SetTrue),
                delimiter: arg.get_value_delimiter(),
            })
        })
        .collect()
}

fn type_name(value: &Bound<'_, PyAny>) -> String {
    value
        .get_type()
        .name()
        .map_or_else(|_| "?".to_owned(), |n| n.to_string())
}

/// The text of one value: a str as it is, a number as Python prints it, a path as
/// `os.fspath` gives it.
fn scalar_text(spec: &OptionSpec, value: &Bound<'_, PyAny>) -> PyResult<OsString> {
    if value.is_instance_of::<PyBool>() {
        return Err(PyTypeError::new_err(format!(
            "{}: takes a value, not a bool",
            spec.name
        )));
    }
    if let Ok(text) = value.cast::<PyString>() {
        return Ok(OsString::from(text.extract::<String>()?));
    }
    if value.is_instance_of::<PyInt>() || value.is_instance_of::<PyFloat>() {
        return Ok(OsString::from(value.str()?.extract::<String>()?));
    }
    if value.hasattr("__index__")? {
        let index = value
            .py()
            .import("operator")?
            .getattr("index")?
            .call1((value,))?;
        return Ok(OsString::from(index.str()?.extract::<String>()?));
    }
    if value.hasattr("__fspath__")? {
        return Ok(value.extract::<std::path::PathBuf>()?.into_os_string());
    }
    Err(PyTypeError::new_err(format!(
        "{}: expected a str, a number or a path, got {}",
        spec.name,
        type_name(value)
    )))
}

/// The command-line text of an option's value; lists and tuples are joined with the
/// option's separator.
fn value_text(spec: &OptionSpec, value: &Bound<'_, PyAny>) -> PyResult<OsString> {
    let items = if let Ok(list) = value.cast::<PyList>() {
        Some(list.iter().collect::<Vec<_>>())
    } else {
        value
            .cast::<PyTuple>()
            .ok()
            .map(|t| t.iter().collect::<Vec<_>>())
    };
    let Some(items) = items else {
        return scalar_text(spec, value);
    };
    let Some(delimiter) = spec.delimiter else {
        return Err(PyTypeError::new_err(format!(
            "{}: takes one value, not a {}",
            spec.name,
            type_name(value)
        )));
    };
    let mut joined = OsString::new();
    for (i, item) in items.iter().enumerate() {
        if i > 0 {
            joined.push(delimiter.to_string());
        }
        joined.push(scalar_text(spec, item)?);
    }
    Ok(joined)
}

/// `zeroslack experiment ...` for the keyword arguments `options`: `None` leaves an option
/// out, `True`/`False` set or leave out a bare flag. Unknown names raise `TypeError`.
fn argv(options: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<OsString>> {
    let specs = option_specs();
    let mut argv = vec![OsString::from("zeroslack"), OsString::from(SUBCOMMAND)];
    let Some(options) = options else {
        return Ok(argv);
    };
    for (key, value) in options.iter() {
        let key: String = key.extract()?;
        let Some(spec) = specs.iter().find(|s| s.name == key) else {
            let names: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
            return Err(PyTypeError::new_err(format!(
                "run_experiment() got an unexpected keyword argument '{key}' (options: {})",
                names.join(", ")
            )));
        };
        if value.is_none() {
            continue;
        }
        if spec.flag {
            let on = value.cast::<PyBool>().map_err(|_| {
                PyTypeError::new_err(format!(
                    "{}: a flag, expected True or False, got {}",
                    spec.name,
                    type_name(&value)
                ))
            })?;
            if on.is_true() {
                argv.push(OsString::from(format!("--{}", spec.long)));
            }
            continue;
        }
        // `--flag=value`, so that a value starting with `-` is never taken for a flag.
        let mut arg = OsString::from(format!("--{}=", spec.long));
        arg.push(value_text(spec, &value)?);
        argv.push(arg);
    }
    Ok(argv)
}

/// The first paragraph of a clap error on one line, without its `error: ` prefix:
/// `invalid value 'x' for '--amplitude-deg <DEG>': not a number: 'x'` (the usage and the
/// pointer to `--help` that follow it do not apply to Python).
fn clap_message(e: &clap::Error) -> String {
    let text = e.to_string();
    let first = text.split("\n\n").next().unwrap_or(&text);
    let first = first.trim().strip_prefix("error: ").unwrap_or(first.trim());
    first
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// `argv` parsed by the command line's own parser; a usage error is a `ValueError` with
/// clap's message.
fn parse(argv: Vec<OsString>) -> PyResult<ExperimentArgs> {
    let cli = Cli::try_parse_from(argv).map_err(|e| PyValueError::new_err(clap_message(&e)))?;
    match cli.command {
        Command::Experiment(args) => Ok(args),
        _ => Err(PyRuntimeError::new_err(
            "internal error: the arguments did not parse as `zeroslack experiment`",
        )),
    }
}

/// Bad input (exit code 2: a bad option, file or board address) is a `ValueError`; any
/// other failure (the board, the log, an interruption) a `RuntimeError`.
fn cli_error(e: CliError) -> PyErr {
    if e.code == EXIT_INPUT {
        PyValueError::new_err(e.message)
    } else {
        PyRuntimeError::new_err(e.message)
    }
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

/// Runs `zeroslack experiment` with the command line's options as keyword arguments and
/// returns its `--json` document as a dict. See `_native.pyi` for the options and errors.
#[pyfunction]
#[pyo3(signature = (**options))]
pub fn run_experiment<'py>(
    py: Python<'py>,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let args = parse(argv(options)?)?;
    let show_progress = !args.no_progress;
    let stop = AtomicBool::new(false);
    let done = Done::default();
    let mut interrupt: Option<PyErr> = None;
    let joined = std::thread::scope(|scope| {
        let worker = scope.spawn(|| {
            let result = host_cli::experiment::run_command(&args, show_progress, &stop);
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
    let value = joined
        .map_err(|_| PyRuntimeError::new_err("internal error: the experiment thread panicked"))?
        .map_err(cli_error)?;
    to_python(py, &value)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]

    use super::*;

    #[test]
    fn options_come_from_the_command_line() {
        let specs = option_specs();
        let get = |name: &str| specs.iter().find(|s| s.name == name).unwrap();
        assert_eq!(get("amplitude_deg").long, "amplitude-deg");
        assert!(!get("amplitude_deg").flag);
        assert!(get("no_progress").flag);
        assert_eq!(get("axes").delimiter, Some(','));
        assert!(specs.iter().all(|s| s.name != "help"));
        // Every option of the flattened board and compensator groups is there too.
        for name in [
            "connect",
            "serial",
            "plant",
            "calibration",
            "comp_width_deg",
            "out",
        ] {
            assert!(specs.iter().any(|s| s.name == name), "{name}");
        }
    }

    #[test]
    fn usage_errors_keep_the_command_lines_message() {
        let e = Cli::try_parse_from(["zeroslack", "experiment", "--period-s=-1"]).unwrap_err();
        let m = clap_message(&e);
        assert!(m.starts_with("invalid value '-1' for '--period-s"), "{m}");
        assert!(m.contains("must be greater than 0"), "{m}");
        assert!(!m.contains('\n'), "{m}");
        let e =
            Cli::try_parse_from(["zeroslack", "experiment", "--compensator=linear"]).unwrap_err();
        assert_eq!(
            clap_message(&e),
            "invalid value 'linear' for '--compensator <COMPENSATOR>' \
             [possible values: directional, none]"
        );
    }

    #[test]
    fn done_wakes_the_waiter() {
        let done = Done::default();
        assert!(!done.wait(Duration::from_millis(1)));
        done.set();
        assert!(done.wait(Duration::from_secs(5)));
    }
}
