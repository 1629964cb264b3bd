//! The options of `zeroslack experiment` built in code rather than parsed from a command line
//! (the Python package's `run_experiment`): the command line's defaults, and the checks its
//! parser makes of each flag, with errors that name the field.
//!
//! A field's name is its flag's without the dashes (`amplitude_deg` is `--amplitude-deg`);
//! the fields of the flattened board and compensator groups count as the experiment's own.

use std::fmt;
use std::ops::RangeInclusive;

use clap::Parser;

use crate::cli::{Cli, Command, ExperimentArgs, parse_host_port};
use crate::error::CliError;

/// Trials per axis and condition the command line accepts (`--trials`).
pub const TRIALS: RangeInclusive<u32> = 1..=1000;

/// An option that the command line would refuse, or that failed a check before the run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field} = {value}: {reason}")]
pub struct OptionError {
    /// The field (`amplitude_deg`).
    pub field: &'static str,
    /// The refused value, as text.
    pub value: String,
    /// Why it was refused.
    pub reason: String,
}

impl OptionError {
    fn new(field: &'static str, value: impl fmt::Display, reason: impl fmt::Display) -> Self {
        Self {
            field,
            value: value.to_string(),
            reason: reason.to_string(),
        }
    }

    /// The field's flag: `--amplitude-deg`.
    pub fn flag(&self) -> String {
        format!("--{}", self.field.replace('_', "-"))
    }

    /// The message as the command line words it: `--amplitude-deg 170: <reason>`.
    pub fn cli_message(&self) -> String {
        format!("{} {}: {}", self.flag(), self.value, self.reason)
    }
}

fn finite(field: &'static str, v: f64) -> Result<f64, OptionError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(OptionError::new(field, v, "must be finite"))
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), OptionError> {
    if finite(field, v)? > 0.0 {
        Ok(())
    } else {
        Err(OptionError::new(field, v, "must be greater than 0"))
    }
}

fn non_negative(field: &'static str, v: f64) -> Result<(), OptionError> {
    if finite(field, v)? >= 0.0 {
        Ok(())
    } else {
        Err(OptionError::new(field, v, "must be 0 or more"))
    }
}

/// Ticks the link options accept (`--telemetry-every`, `--point-every`).
const LINK_TICKS: RangeInclusive<u32> = 1..=1000;

fn in_ticks(field: &'static str, v: u32) -> Result<(), OptionError> {
    if LINK_TICKS.contains(&v) {
        Ok(())
    } else {
        let (lo, hi) = (LINK_TICKS.start(), LINK_TICKS.end());
        Err(OptionError::new(
            field,
            v,
            format!("must be from {lo} to {hi} ticks"),
        ))
    }
}

impl ExperimentArgs {
    /// The options of `zeroslack experiment` without flags: the command line's defaults, as
    /// its own parser gives them (an error here is a bug of the command line's definition).
    pub fn defaults() -> Result<Self, CliError> {
        match Cli::try_parse_from(["zeroslack", "experiment"]) {
            Ok(Cli {
                command: Command::Experiment(args),
            }) => Ok(args),
            Ok(_) => Err(CliError::failure(
                "internal error: `zeroslack experiment` parsed as another command",
            )),
            Err(e) => Err(CliError::failure(format!(
                "internal error: `zeroslack experiment` without flags does not parse: {e}"
            ))),
        }
    }

    /// Checks every option as the command line's parser checks its flag: numbers finite and
    /// in range, trials in [`TRIALS`], at least one axis, `connect` as `HOST:PORT`, and one
    /// board at most (`connect` or `serial`; a `plant` only for the in-process board, and no
    /// `tracker` with it).
    pub fn check(&self) -> Result<(), OptionError> {
        positive("amplitude_deg", self.amplitude_deg)?;
        positive("period_s", self.period_s)?;
        positive("cycles", self.cycles)?;
        if !TRIALS.contains(&self.trials) {
            return Err(OptionError::new(
                "trials",
                self.trials,
                format!("must be from {} to {}", TRIALS.start(), TRIALS.end()),
            ));
        }
        if self.axes.is_empty() {
            return Err(OptionError::new("axes", "[]", "name at least one axis"));
        }
        non_negative("ease_s", self.ease_s)?;
        let link = &self.link;
        in_ticks("telemetry_every", u32::from(link.telemetry_every))?;
        in_ticks("point_every", link.point_every)?;
        if !(1..=60_000).contains(&link.lead_ticks) {
            return Err(OptionError::new(
                "lead_ticks",
                link.lead_ticks,
                "must be from 1 to 60000 ticks",
            ));
        }
        let comp = &self.compensation;
        if let Some(w) = comp.comp_width_deg {
            non_negative("comp_width_deg", w)?;
        }
        non_negative("comp_deadband_deg", comp.comp_deadband_deg)?;
        non_negative("comp_ramp_s", comp.comp_ramp_s)?;
        let board = &self.board;
        if let Some(addr) = &board.connect {
            parse_host_port(addr).map_err(|reason| OptionError::new("connect", addr, reason))?;
        }
        if let (Some(_), Some(serial)) = (&board.connect, &board.serial) {
            return Err(OptionError::new(
                "serial",
                serial.display(),
                "cannot be used with connect: one board at a time",
            ));
        }
        if let Some(plant) = &board.plant
            && (board.connect.is_some() || board.serial.is_some())
        {
            return Err(OptionError::new(
                "plant",
                plant.display(),
                "only for the in-process simulator, not with connect or serial",
            ));
        }
        if let (Some(tracker), Some(_)) = (&board.tracker, &board.plant) {
            return Err(OptionError::new(
                "tracker",
                tracker,
                "cannot be used with plant: the in-process simulator has its own tracker",
            ));
        }
        Ok(())
    }

    /// Checks that the amplitude lies within the catheter's bending envelope
    /// (`max_bending_angle`, rad, from the calibration).
    pub fn check_envelope(&self, max_bending_angle: f64) -> Result<(), OptionError> {
        if self.amplitude_deg.to_radians() > max_bending_angle {
            return Err(OptionError::new(
                "amplitude_deg",
                self.amplitude_deg,
                format!(
                    "past the catheter's bending envelope of {:.1} deg",
                    max_bending_angle.to_degrees()
                ),
            ));
        }
        Ok(())
    }
}

/// Why an experiment did not run or did not finish, for callers that name options their own
/// way (the Python package).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunError {
    /// An option is invalid.
    Option(OptionError),
    /// Anything else, with the option it concerns when it concerns one (`out` for a log
    /// that cannot be written); the message is the command line's.
    Other {
        /// The field the failure is about, if any.
        field: Option<&'static str>,
        /// The command line's error.
        error: CliError,
    },
}

impl RunError {
    /// `error`, about the option `field`.
    pub fn about(field: &'static str, error: CliError) -> Self {
        Self::Other {
            field: Some(field),
            error,
        }
    }

    /// The error as the command line reports it.
    pub fn into_cli(self) -> CliError {
        match self {
            Self::Option(e) => CliError::input(e.cli_message()),
            Self::Other { error, .. } => error,
        }
    }
}

impl From<OptionError> for RunError {
    fn from(e: OptionError) -> Self {
        Self::Option(e)
    }
}

impl From<CliError> for RunError {
    fn from(error: CliError) -> Self {
        Self::Other { field: None, error }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::CompensatorKind;

    fn parse(flags: &[&str]) -> Result<ExperimentArgs, clap::Error> {
        let argv = ["zeroslack", "experiment"]
            .into_iter()
            .chain(flags.iter().copied());
        match Cli::try_parse_from(argv)?.command {
            Command::Experiment(a) => Ok(a),
            _ => unreachable!(),
        }
    }

    #[test]
    fn defaults_are_the_command_lines() {
        let d = ExperimentArgs::defaults().unwrap();
        assert_eq!(d, parse(&[]).unwrap());
        assert_eq!(d.check(), Ok(()));
        assert_eq!(d.compensation.compensator, None::<CompensatorKind>);
    }

    /// Each flag value the parser refuses, set on the defaults, is refused by `check` naming
    /// its field; each value it accepts is accepted.
    #[test]
    fn check_refuses_what_the_parser_refuses() {
        type Case = (
            &'static [&'static str],
            &'static str,
            fn(&mut ExperimentArgs),
        );
        fn case(
            flags: &'static [&'static str],
            field: &'static str,
            set: fn(&mut ExperimentArgs),
        ) -> Case {
            (flags, field, set)
        }
        let cases = [
            case(&["--amplitude-deg=0"], "amplitude_deg", |a| {
                a.amplitude_deg = 0.0
            }),
            case(&["--amplitude-deg=inf"], "amplitude_deg", |a| {
                a.amplitude_deg = f64::INFINITY;
            }),
            case(&["--period-s=-1"], "period_s", |a| a.period_s = -1.0),
            case(&["--cycles=NaN"], "cycles", |a| a.cycles = f64::NAN),
            case(&["--trials=0"], "trials", |a| a.trials = 0),
            case(&["--trials=1001"], "trials", |a| a.trials = 1001),
            case(&["--ease-s=-0.5"], "ease_s", |a| a.ease_s = -0.5),
            case(&["--comp-width-deg=-2"], "comp_width_deg", |a| {
                a.compensation.comp_width_deg = Some(-2.0);
            }),
            case(&["--comp-deadband-deg=-1"], "comp_deadband_deg", |a| {
                a.compensation.comp_deadband_deg = -1.0;
            }),
            case(&["--comp-ramp-s=inf"], "comp_ramp_s", |a| {
                a.compensation.comp_ramp_s = f64::INFINITY;
            }),
            case(&["--connect=localhost"], "connect", |a| {
                a.board.connect = Some("localhost".into());
            }),
            case(&["--connect=h:1", "--serial=/dev/x"], "serial", |a| {
                a.board.connect = Some("h:1".into());
                a.board.serial = Some("/dev/x".into());
            }),
            case(&["--serial=/dev/x", "--plant=p.toml"], "plant", |a| {
                a.board.serial = Some("/dev/x".into());
                a.board.plant = Some("p.toml".into());
            }),
            case(&["--plant=p.toml", "--tracker=h:2"], "tracker", |a| {
                a.board.plant = Some("p.toml".into());
                a.board.tracker = Some("h:2".into());
            }),
        ];
        for (flags, field, set) in cases {
            assert!(parse(flags).is_err(), "{flags:?} parsed");
            let mut a = ExperimentArgs::defaults().unwrap();
            set(&mut a);
            let e = a.check().unwrap_err();
            assert_eq!(e.field, field, "{flags:?}: {e}");
        }
        for flags in [
            &["--amplitude-deg=1e-3", "--trials=1000", "--ease-s=0"][..],
            &[
                "--comp-width-deg=0",
                "--connect=[::1]:7878",
                "--tracker=h:2",
            ][..],
            &["--plant=p.toml", "--calibration=c.toml"][..],
        ] {
            assert_eq!(parse(flags).unwrap().check(), Ok(()), "{flags:?}");
        }
        let mut a = ExperimentArgs::defaults().unwrap();
        a.axes.clear();
        assert_eq!(a.check().unwrap_err().field, "axes");
    }

    #[test]
    fn messages_name_the_field_or_the_flag() {
        let d = ExperimentArgs::defaults().unwrap();
        let e = d.check_envelope(50f64.to_radians()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "amplitude_deg = 60: past the catheter's bending envelope of 50.0 deg"
        );
        assert_eq!(
            RunError::from(e).into_cli().message,
            "--amplitude-deg 60: past the catheter's bending envelope of 50.0 deg"
        );
        assert_eq!(d.check_envelope(60f64.to_radians()), Ok(()));
    }
}
