//! `zeroslack`: the host command line. The work is in the `host_cli` library; this parses
//! the arguments, runs the command and turns its error into one message and an exit code
//! (2 for bad input, as clap does for usage errors).

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use host_cli::cli::{Cli, Command};
use host_cli::error::CliError;

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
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
            print!("{}", report.text);
            if let Some(path) = &args.json {
                println!("JSON written to {}", path.display());
            }
            Ok(())
        }
        Command::Calibrate(args) => {
            let stop = ctrl_c();
            let report = host_cli::calibrate::run_report(&args, stop, &mut |line| {
                println!("{line}");
            })?;
            print!("{}", report.text);
            Ok(())
        }
        Command::Stream(args) => {
            let stop = ctrl_c();
            print!("{}", host_cli::stream::run(&args, !args.no_progress, stop)?);
            Ok(())
        }
        Command::Sweep(args) => {
            let stop = ctrl_c();
            print!(
                "{}",
                host_cli::sweep::run_command(&args, !args.no_progress, stop)?
            );
            Ok(())
        }
        Command::Status(args) => {
            print!("{}", host_cli::status::run(&args)?);
            Ok(())
        }
    }
}

/// A flag set by Ctrl-C: the commands then hold and stop the board and finish the log.
fn ctrl_c() -> &'static AtomicBool {
    static STOP: AtomicBool = AtomicBool::new(false);
    // If the handler cannot be installed, Ctrl-C simply ends the process.
    let _ = ctrlc::set_handler(|| STOP.store(true, Ordering::Relaxed));
    &STOP
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("zeroslack: {e}");
            ExitCode::from(e.code)
        }
    }
}
