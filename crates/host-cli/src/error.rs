//! Errors shown to a person, with the process exit code.

use std::fmt;

/// Exit code for bad input: a missing or malformed file, a bad flag, an unreachable board
/// (clap's own usage errors also exit with 2).
pub const EXIT_INPUT: u8 = 2;
/// Exit code for a failure that is not the input's fault.
pub const EXIT_FAILURE: u8 = 1;
/// Exit code after Ctrl-C (128 + SIGINT, as a shell reports a process ended by it): the
/// board was held and stopped and the log finished.
pub const EXIT_INTERRUPTED: u8 = 130;

/// One clear message and an exit code.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CliError {
    /// Exit code.
    pub code: u8,
    /// The message, naming the file, line, key or flag.
    pub message: String,
}

impl CliError {
    /// Bad input (exit code 2).
    pub fn input(message: impl fmt::Display) -> Self {
        Self {
            code: EXIT_INPUT,
            message: message.to_string(),
        }
    }

    /// Ctrl-C (exit code 130).
    pub fn interrupted(message: impl fmt::Display) -> Self {
        Self {
            code: EXIT_INTERRUPTED,
            message: message.to_string(),
        }
    }

    /// Another failure (exit code 1).
    pub fn failure(message: impl fmt::Display) -> Self {
        Self {
            code: EXIT_FAILURE,
            message: message.to_string(),
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for CliError {}
