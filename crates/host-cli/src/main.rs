//! `zeroslack`: the host command line. The work is in the `host_cli` library; this parses
//! the arguments, runs the command and turns its error into one message and an exit code
//! (2 for bad input, as clap does for usage errors; 130 after Ctrl-C, once the board is held
//! and the log finished). Output to a closed pipe (`zeroslack ... | head`) ends quietly.

#![forbid(unsafe_code)]

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::{CommandFactory, Parser};
use host_cli::cli::{Cli, Command};
use host_cli::error::CliError;
use host_cli::output::{is_stdout, write_stdout};

/// Set by Ctrl-C: the commands then hold and stop the board and finish the log.
static STOP: AtomicBool = AtomicBool::new(false);

/// Exit code after Ctrl-C (128 + SIGINT, as shells report it).
const EXIT_INTERRUPTED: u8 = 130;

/// Prints `text` on standard output (a closed pipe is not an error).
fn emit(text: &str) -> Result<(), CliError> {
    write_stdout(text.as_bytes()).map_err(|e| CliError::failure(format!("standard output: {e}")))
}

/// Prints `text` on standard error.
fn emit_err(text: &str) {
    use std::io::Write;
    let _ = std::io::stderr().lock().write_all(text.as_bytes());
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        #[cfg(feature = "sim")]
        Command::Report(args) if host_cli::sweep::is_results(&args.log) => {
            let options = args.options()?;
            print!(
                "{}",
                host_cli::sweep::report_command(&options.log, options.plot.as_deref())?
            );
            Ok(())
        }
        Command::Report(args) => {
            let options = args.options()?;
            host_cli::report::run(
                &options,
                &mut std::io::stdout().lock(),
                &mut std::io::stderr().lock(),
            )?;
            Ok(())
        }
        Command::Experiment(args) => {
            let stop = ctrl_c();
            let report = host_cli::experiment::run_report(&args, !args.no_progress, stop)?;
            match &args.json {
                // Standard output carries the JSON alone.
                Some(path) if is_stdout(path) => emit_err(&report.text),
                Some(path) => emit(&format!(
                    "{}JSON written to {}\n",
                    report.text,
                    path.display()
                ))?,
                None => emit(&report.text)?,
            }
            Ok(())
        }
        Command::Calibrate(args) => {
            let stop = ctrl_c();
            let report = host_cli::calibrate::run_report(&args, stop, &mut |line| {
                let _ = emit(&format!("{line}\n"));
            })?;
            emit(&report.text)
        }
        Command::Stream(args) => {
            let stop = ctrl_c();
            emit(&host_cli::stream::run(&args, !args.no_progress, stop)?)
        }
        Command::Status(args) => emit(&host_cli::status::run(&args)?),
        Command::Completions(args) => {
            let mut script = Vec::new();
            clap_complete::generate(args.shell, &mut Cli::command(), "zeroslack", &mut script);
            write_stdout(&script).map_err(|e| CliError::failure(format!("standard output: {e}")))
        }
        Command::ClearFault(args) => {
            print!("{}", host_cli::control::clear_fault(&args)?);
            Ok(())
        }
        Command::Stop(args) => {
            print!("{}", host_cli::control::stop(&args)?);
            Ok(())
        }
        Command::Release(args) => {
            print!("{}", host_cli::control::release(&args)?);
            Ok(())
        }
        Command::Engage(args) => {
            print!("{}", host_cli::control::engage(&args)?);
            Ok(())
        }
        Command::Recover(args) => {
            print!(
                "{}",
                host_cli::log::recover::run(&args.partial, &args.out_path())?
            );
            Ok(())
        }
        #[cfg(not(feature = "sim"))]
        Command::Sweep(_) => Err(CliError::input(
            "zeroslack sweep runs every variant on an in-process board: this zeroslack was built without the simulator (cargo feature `sim`)",
        )),
        #[cfg(feature = "sim")]
        Command::Sweep(args) => {
            let stop = ctrl_c();
            print!(
                "{}",
                host_cli::sweep::run_command(&args, !args.no_progress, stop)?
            );
            Ok(())
        }
    }
}

/// The Ctrl-C flag, with its handler installed.
fn ctrl_c() -> &'static AtomicBool {
    // If the handler cannot be installed, Ctrl-C simply ends the process.
    let _ = ctrlc::set_handler(|| STOP.store(true, Ordering::Relaxed));
    &STOP
}

fn main() -> ExitCode {
    let result = run(Cli::parse());
    let interrupted = STOP.load(Ordering::Relaxed);
    match result {
        Ok(()) if interrupted => ExitCode::from(EXIT_INTERRUPTED),
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            emit_err(&format!("zeroslack: {e}\n"));
            ExitCode::from(if interrupted {
                EXIT_INTERRUPTED
            } else {
                e.code
            })
        }
    }
}
