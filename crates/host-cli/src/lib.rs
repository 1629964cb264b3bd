//! # host-cli
//!
//! The host side of the zero-slack ICE manipulator: the `zeroslack` command line as a
//! library, so that the Python package and the tests call the same code.
//!
//! - [`ticks`]: board time on the host (the `u32` tick extended to 64 bits);
//! - [`log`]: MCAP logs (JSON channels with JSON schemas, Foxglove 3D messages);
//! - [`metrics`]: the paper's Table 1 and hysteresis loop widths from aligned samples;
//! - [`report`]: `zeroslack report LOG.mcap`, Table 1 and Fig. 2 from a log alone;
//! - [`plot`]: the paper's Fig. 2 as a PNG;
//! - [`trajectory_csv`]: trajectory files for `zeroslack stream`;
//! - [`cli`]: the command-line arguments;
//! - [`error`]: errors shown to a person, with their exit codes;
//! - [`output`]: output files written whole or not at all;
//! - [`pose`]: model and measured tip poses on the host;
//! - [`board`], [`recorder`], [`experiment`]: board sessions, what they log, and the
//!   paper's experiment;
//! - [`calibrate`]: the paper's parameter identification (K and D) as `zeroslack calibrate`;
//! - [`sweep`]: `zeroslack sweep`, many experiments over plant parameters and options.
//! - [`control`]: `zeroslack clear-fault` and `zeroslack stop`, the ways back.
#![forbid(unsafe_code)]
#![cfg_attr(
    test,
    allow(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod board;
pub mod calibrate;
pub mod calibration_file;
pub mod cli;
pub mod control;
pub mod error;
pub mod experiment;
pub mod log;
pub mod metrics;
pub mod output;
pub mod plot;
pub mod pose;
pub mod recorder;
pub mod report;
pub mod status;
pub mod stream;
#[cfg(feature = "sim")]
pub mod sweep;
pub mod ticks;
pub mod trajectory_csv;
