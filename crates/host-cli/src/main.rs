//! `zeroslack`: the host command line. The work is in the `host_cli` library; this parses
//! the arguments, runs the command and turns its error into one message and an exit code
//! (2 for bad input, as clap does for usage errors).

use std::process::ExitCode;

use clap::Parser;
use host_cli::cli::{Cli, Command};
use host_cli::error::CliError;

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Report(args) => {
            let options = args.options()?;
            host_cli::report::run(
                &options,
                &mut std::io::stdout().lock(),
                &mut std::io::stderr().lock(),
            )?;
            Ok(())
        }
        // TODO(lead): wire `experiment` to host_cli::experiment.
        Command::Experiment(_) => Err(CliError::failure("experiment: not yet implemented")),
        // TODO(lead): wire `stream` to the board session and trajectory_csv.
        Command::Stream(_) => Err(CliError::failure("stream: not yet implemented")),
        // TODO(lead): wire `status` to host_cli::board.
        Command::Status(_) => Err(CliError::failure("status: not yet implemented")),
    }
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
