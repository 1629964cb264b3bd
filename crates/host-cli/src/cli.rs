//! The command line: `zeroslack experiment | calibrate | stream | status | clear-fault | stop |
//! release | engage | report | recover`.
//!
//! Flags carry their unit in their name (`--amplitude-deg`, `--period-s`). Numbers are checked
//! as they are parsed (finite, positive where it matters), so a bad flag ends with clap's usage
//! error (exit code 2) naming the flag, before anything runs.

use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand, ValueEnum};
use zeroslack_core::compensate::CompensatorConfig;
use zeroslack_core::geometry::Axis;
use zeroslack_core::protocol::{DriveMode, TelemetryFields};

use crate::error::CliError;
use crate::report::ReportOptions;

const ABOUT: &str = "Host command line of the zero-slack separable ICE catheter manipulator";

const LONG_ABOUT: &str = "Host command line of the zero-slack separable ICE catheter \
manipulator (DeBuys et al.): runs the paper's validation against a board (the in-process \
simulator by default, or a standalone board over TCP or a serial port), streams trajectories, \
shows a board's status, and recomputes the paper's Table 1 and Fig. 2 from MCAP logs.";

const EXAMPLES: &str = "\
Examples:
  zeroslack experiment                       the paper's validation in process, Table 1
  zeroslack calibrate --write-calibration cal.toml   identify K and D, then --calibration cal.toml
  zeroslack stream traj.csv --connect 127.0.0.1:7373
  zeroslack status --json -                  the board's state as JSON on standard output
  zeroslack clear-fault --connect 127.0.0.1:7373   leave a latched fault once its cause is gone
  zeroslack stop --connect 127.0.0.1:7373          straighten and release to tmin
  zeroslack release --connect 127.0.0.1:7373       let go of the catheter (between patients)
  zeroslack engage --connect 127.0.0.1:7373        engage the catheter attached
  zeroslack report runs/experiment.mcap --plot fig2.png --json table.json
  zeroslack recover runs/killed.mcap.partial       a killed run's log, complete and indexed
  zeroslack completions bash > ~/.local/share/bash-completion/completions/zeroslack";

/// `zeroslack`.
#[derive(Debug, Clone, PartialEq, Parser)]
#[command(name = "zeroslack", version, about = ABOUT, long_about = LONG_ABOUT, after_help = EXAMPLES)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Clone, PartialEq, Subcommand)]
pub enum Command {
    /// Run the paper's validation: per axis and trial a sinusoidal bending-angle target for
    /// some cycles, without and then with hysteresis compensation, EM tracker as ground
    /// truth; print Table 1 beside the paper's.
    #[command(after_help = "\
Examples:
  zeroslack experiment
  zeroslack experiment --axes ap --trials 1 --amplitude-deg 45 --out runs/ap.mcap --json ap.json
  zeroslack experiment --drive knob        the conventional knob-style drive, its dead zone
  zeroslack experiment --connect 127.0.0.1:7373 --calibration cal.toml")]
    Experiment(ExperimentArgs),
    /// Identify the catheter from the EM tracker (the paper's calibration loop, extended): per
    /// iteration two sinusoids per axis without compensation, from which the bending
    /// stiffnesses K, the tendon layout's rotation (D), the section's length, the zero
    /// offsets, each axis's hysteresis model and the droop of the section's weight are
    /// fitted; K and D are updated until they converge; then all is written as a calibration
    /// file.
    #[command(after_help = "\
Examples:
  zeroslack calibrate --write-calibration cal.toml
  zeroslack calibrate --connect 127.0.0.1:7373 --iterations 8 --tolerance 0.005 --write-calibration cal.toml
  zeroslack experiment --calibration cal.toml")]
    Calibrate(CalibrateArgs),
    /// Stream a trajectory file (columns t_s, ap_deg, rl_deg) to the board, logging
    /// everything and showing a live progress line.
    #[command(after_help = "\
Trajectory file: a header naming t_s, ap_deg, rl_deg (any order), then one row per target;
times in seconds from the start, strictly increasing; lines starting with # are comments.

Examples:
  zeroslack stream traj.csv
  zeroslack stream traj.csv --serial /dev/ttyACM0 --out runs/traj.mcap")]
    Stream(StreamArgs),
    /// Show a board's state and counters (frames, CRC errors, nacks, retransmissions, queue).
    #[command(after_help = "\
Examples:
  zeroslack status
  zeroslack status --connect 127.0.0.1:7373 --json -")]
    Status(StatusArgs),
    /// Leave the board's latched fault: refused, with the reason, while its cause is still
    /// present. The board then holds (engaged and taut), is stopped (engaged, not taut: the
    /// next run pretensions) or idle.
    #[command(after_help = "\
Examples:
  zeroslack clear-fault --connect 127.0.0.1:7373
  zeroslack clear-fault --serial /dev/ttyACM0")]
    ClearFault(BoardCommandArgs),
    /// Stop the board: straighten the catheter along the stop ramp and release every tendon
    /// to tmin (from ready, tracking or holding), or stop the rods where they are (while
    /// engaging or pretensioning). Waits until the board reports stopped.
    #[command(after_help = "\
Examples:
  zeroslack stop --connect 127.0.0.1:7373
  zeroslack stop --serial /dev/ttyACM0")]
    Stop(BoardCommandArgs),
    /// Release the catheter between patients: only straight and at rest (ready, stopped,
    /// idle or holding straight), the rods retract clear of the anchors and the board forgets
    /// the catheter's contacts and zeros. Waits until the board reports released.
    #[command(after_help = "\
Examples:
  zeroslack release --connect 127.0.0.1:7373
  zeroslack engage --connect 127.0.0.1:7373    the next catheter, once attached")]
    Release(BoardCommandArgs),
    /// Engage the attached catheter: find every tendon anchor by magnetic contact and
    /// pretension (from idle, stopped or released). Waits until the board is ready; with no
    /// catheter attached it faults and says so.
    #[command(after_help = "\
Examples:
  zeroslack engage --connect 127.0.0.1:7373
  zeroslack calibrate --connect 127.0.0.1:7373 --write-calibration b.toml")]
    Engage(BoardCommandArgs),
    /// Recompute Table 1 and the hysteresis loops from a log alone; optionally draw the
    /// paper's Fig. 2 and write the table as JSON.
    #[command(after_help = "\
Examples:
  zeroslack report runs/experiment.mcap
  zeroslack report runs/experiment.mcap --plot fig2.png --plot-axis rl --plot-trial 2
  zeroslack report runs/experiment.mcap --json table.json
  zeroslack report runs/experiment.mcap --json - | jq .comp")]
    Report(ReportArgs),
    /// Print a shell completion script for zeroslack.
    #[command(after_help = "\
Examples:
  zeroslack completions bash > ~/.local/share/bash-completion/completions/zeroslack
  zeroslack completions zsh > ~/.zfunc/_zeroslack
  zeroslack completions fish > ~/.config/fish/completions/zeroslack.fish")]
    Completions(CompletionsArgs),
    /// Rewrite a killed run's log (`X.mcap.partial`, no summary) as a complete, indexed MCAP
    /// file of every message up to its last flush.
    #[command(after_help = "\
Examples:
  zeroslack recover runs/stream-1700000000.mcap.partial
  zeroslack recover runs/x.mcap.partial --out runs/x-recovered.mcap")]
    Recover(RecoverArgs),
    /// Run the experiment over a grid or a seeded random sample of plant parameters and
    /// experiment options, in parallel on the machine's cores; write every run's Table 1.
    #[command(after_help = "\
The sweep file (TOML) names the base plant, the parameters to vary (plant.<plant-file key> or
experiment.<option>, a grid of values or a distribution), the calibration and the
compensators; see the host-cli sweep module's documentation.

Examples:
  zeroslack sweep friction.toml --out runs/friction
  zeroslack sweep friction.toml --threads 1 --logs
  zeroslack report runs/friction --plot friction.png")]
    Sweep(SweepArgs),
}

/// `zeroslack completions`.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct CompletionsArgs {
    /// The shell to complete in.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
}

/// `zeroslack clear-fault` and `zeroslack stop`: the board and nothing else.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct BoardCommandArgs {
    /// The board.
    #[command(flatten)]
    pub board: BoardArgs,
}

/// `zeroslack recover`.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct RecoverArgs {
    /// The partial log of a killed run.
    #[arg(value_name = "LOG.mcap.partial")]
    pub partial: PathBuf,
    /// The complete file to write [default: the name without `.partial`].
    #[arg(long, value_name = "FILE.mcap")]
    pub out: Option<PathBuf>,
}

impl RecoverArgs {
    /// The output path: `--out`, else the input without `.partial` (else with `.recovered.mcap`).
    pub fn out_path(&self) -> PathBuf {
        if let Some(o) = &self.out {
            return o.clone();
        }
        let name = self.partial.to_string_lossy();
        match name.strip_suffix(".partial") {
            Some(stem) => PathBuf::from(stem),
            None => PathBuf::from(format!("{name}.recovered.mcap")),
        }
    }
}

/// How to reach the board, shared by the commands that talk to one. With neither
/// `--connect` nor `--serial`, the in-process simulator is used.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct BoardArgs {
    /// Talk to a standalone board over TCP (for example firmware-sim listening on a port).
    #[arg(long, value_name = "HOST:PORT", value_parser = parse_host_port, conflicts_with = "serial")]
    pub connect: Option<String>,
    /// Talk to a standalone board over a serial port (or a pty in simulation).
    #[arg(long, value_name = "PATH")]
    pub serial: Option<PathBuf>,
    /// Plant file (TOML) of the in-process simulator: the simulated catheter, tendons,
    /// motors and tracker. Only without --connect and --serial.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["connect", "serial"])]
    pub plant: Option<PathBuf>,
    /// Controller calibration (TOML) to load into the board; default: the paper's defaults.
    /// One identified on another catheter than the board's is refused.
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Load --calibration even if it was identified on another catheter than the attached one.
    #[arg(long, requires = "calibration")]
    pub ignore_catheter_id: bool,
    /// The bench's EM tracker: HOST:PORT or a device path [default with --connect: the
    /// board's port + 1].
    #[arg(long, value_name = "HOST:PORT|PATH", conflicts_with = "plant")]
    pub tracker: Option<String>,
}

/// Where the board is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BoardTarget {
    /// The in-process simulator, with an optional plant file.
    InProcess {
        /// Plant file.
        plant: Option<PathBuf>,
    },
    /// A standalone board over TCP.
    Tcp(String),
    /// A standalone board over a serial port.
    Serial(PathBuf),
}

impl BoardArgs {
    /// Which board these flags select.
    pub fn target(&self) -> BoardTarget {
        match (&self.connect, &self.serial) {
            (Some(addr), _) => BoardTarget::Tcp(addr.clone()),
            (None, Some(path)) => BoardTarget::Serial(path.clone()),
            (None, None) => BoardTarget::InProcess {
                plant: self.plant.clone(),
            },
        }
    }
}

/// How the board drives the tendons (`--drive`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum DriveArg {
    /// Zero-slack control (the paper): all four tendons driven at once by the tension
    /// allocation, none below tmin.
    #[default]
    ZeroSlack,
    /// The conventional knob-style drive: each antagonistic pair moved as one (one tendon
    /// pulled, its partner paid out as much), no pretension; shows the dead zone after every
    /// reversal.
    Knob,
}

impl DriveArg {
    /// The board's drive mode.
    pub fn mode(self) -> DriveMode {
        match self {
            Self::ZeroSlack => DriveMode::ZeroSlack,
            Self::Knob => DriveMode::Knob,
        }
    }
}

/// The link budget of an experiment: how much telemetry the board sends and how densely the
/// host sends the trajectory. The defaults (every tick, every field, a point per tick) need
/// about 125 kB/s board -> host; `--telemetry-every 10 --telemetry-fields angles
/// --point-every 20` fits a 921,600-baud UART (92 kB/s) with room to spare.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Args)]
pub struct LinkArgs {
    /// Telemetry every this many board ticks (the log's desired angles are interpolated
    /// linearly between two frames).
    #[arg(long, value_name = "TICKS", default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=1000))]
    pub telemetry_every: u16,
    /// The per-motor fields telemetry carries (Table 1 and Fig. 2 need only the angles).
    #[arg(long, value_enum, default_value_t = TelemetryFieldsArg::All)]
    pub telemetry_fields: TelemetryFieldsArg,
    /// One trajectory point every this many ticks; the board interpolates linearly between
    /// them (off by at most A w^2 (TICKS / 1 kHz)^2 / 8 on a sinusoid of amplitude A, angular
    /// frequency w).
    #[arg(long, value_name = "TICKS", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub point_every: u32,
    /// Stream the trajectory at least this many ticks ahead of the board (more when the
    /// measured round trip needs it); a slow link needs room for a batch's transfer time.
    #[arg(long, value_name = "TICKS", default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..=60_000))]
    pub lead_ticks: u32,
}

/// `--telemetry-fields`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum TelemetryFieldsArg {
    /// Angles, motor setpoints, positions, forces and tensions.
    #[default]
    All,
    /// The desired and commanded angles only (with the tick and the state).
    Angles,
}

impl TelemetryFieldsArg {
    /// The board's field selection.
    pub fn fields(self) -> TelemetryFields {
        match self {
            Self::All => TelemetryFields::ALL,
            Self::Angles => TelemetryFields::ANGLES,
        }
    }
}

/// Hysteresis compensator kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CompensatorKind {
    /// The paper's directional shift: +- width/2 in the direction of motion.
    Directional,
    /// No compensation.
    None,
    /// The inverse of the calibration's fitted hysteresis model, per axis (`--calibration` from
    /// `zeroslack calibrate`).
    Fitted,
}

/// The compensator of the compensated runs (experiment) or of the stream.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct CompensatorArgs {
    /// Compensator [default: directional for experiment, none for stream].
    #[arg(long, value_enum)]
    pub compensator: Option<CompensatorKind>,
    /// Backlash width of the directional compensator; the shift is +- half of it
    /// [default: the calibration's measured backlash per axis and direction, else 20].
    #[arg(long, value_name = "DEG", value_parser = non_negative, allow_negative_numbers = true)]
    pub comp_width_deg: Option<f64>,
    /// Reversal of the desired angle needed to flip the direction of motion.
    #[arg(long, value_name = "DEG", default_value_t = 0.5, value_parser = non_negative, allow_negative_numbers = true)]
    pub comp_deadband_deg: f64,
    /// Time for the shift to swing from one side to the other (0: a step, as in the paper).
    #[arg(long, value_name = "S", default_value_t = 0.0, value_parser = non_negative, allow_negative_numbers = true)]
    pub comp_ramp_s: f64,
}

impl CompensatorArgs {
    /// The compensator configuration, `default` when `--compensator` is not given; the
    /// directional one with `--comp-width-deg` (default 20).
    pub fn config(&self, default: CompensatorKind) -> CompensatorConfig {
        match self.compensator.unwrap_or(default) {
            CompensatorKind::None => CompensatorConfig::None,
            CompensatorKind::Directional => CompensatorConfig::Directional {
                width: self.comp_width_deg.unwrap_or(20.0).to_radians(),
                deadband: self.comp_deadband_deg.to_radians(),
                ramp_s: self.comp_ramp_s,
            },
            CompensatorKind::Fitted => CompensatorConfig::Fitted,
        }
    }

    /// Whether `cal` holds fitted hysteresis models for both axes; `--compensator fitted`
    /// without them is an input error (exit code 2) naming the flag.
    pub fn fitted_models(&self, cal: &zeroslack_core::CatheterParams<4>) -> Result<bool, CliError> {
        let fitted = cal.hysteresis.iter().all(|h| h.has_fitted_model());
        if self.compensator == Some(CompensatorKind::Fitted) && !fitted {
            return Err(CliError::input(
                "--compensator fitted: the calibration holds no fitted hysteresis model for both axes (give --calibration FILE written by zeroslack calibrate)",
            ));
        }
        Ok(fitted)
    }

    /// The directional compensator for a catheter calibrated as `cal`: the measured backlash
    /// when the calibration holds it for both axes and `--comp-width-deg` is not given, else
    /// the constant width.
    pub fn directional(&self, cal: &zeroslack_core::CatheterParams<4>) -> CompensatorConfig {
        let measured = cal.hysteresis.iter().all(|h| h.backlash.is_some());
        if measured && self.comp_width_deg.is_none() {
            CompensatorConfig::Measured {
                deadband: self.comp_deadband_deg.to_radians(),
                ramp_s: self.comp_ramp_s,
            }
        } else {
            CompensatorConfig::Directional {
                width: self.comp_width_deg.unwrap_or(20.0).to_radians(),
                deadband: self.comp_deadband_deg.to_radians(),
                ramp_s: self.comp_ramp_s,
            }
        }
    }
}

/// `zeroslack experiment`.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct ExperimentArgs {
    /// The board.
    #[command(flatten)]
    pub board: BoardArgs,
    /// Amplitude of the sinusoidal bending-angle target.
    #[arg(long, value_name = "DEG", default_value_t = 60.0, value_parser = positive, allow_negative_numbers = true)]
    pub amplitude_deg: f64,
    /// Period of the sinusoid.
    #[arg(long, value_name = "S", default_value_t = 8.0, value_parser = positive, allow_negative_numbers = true)]
    pub period_s: f64,
    /// Full-amplitude cycles per trial (the paper: 2).
    #[arg(long, value_name = "N", default_value_t = 2.0, value_parser = positive, allow_negative_numbers = true)]
    pub cycles: f64,
    /// Trials per axis and condition (the paper: 3).
    #[arg(long, value_name = "N", default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub trials: u32,
    /// Axes to bend, in order: comma separated (`ap,rl`) or the flag repeated.
    #[arg(long, value_name = "AXIS", value_delimiter = ',', default_value = "ap,rl", value_parser = parse_axis)]
    pub axes: Vec<Axis>,
    /// Ease-in and ease-out of each sinusoid, so no motor sees a step.
    #[arg(long, value_name = "S", default_value_t = 2.0, value_parser = non_negative, allow_negative_numbers = true)]
    pub ease_s: f64,
    /// The compensation of the compensated runs.
    #[command(flatten)]
    pub compensation: CompensatorArgs,
    /// How the board drives the tendons (chosen before it engages: a standalone board that
    /// is already engaged keeps its drive).
    #[arg(long, value_enum, default_value_t = DriveArg::ZeroSlack)]
    pub drive: DriveArg,
    /// What crosses the link each way.
    #[command(flatten)]
    pub link: LinkArgs,
    /// MCAP log to write [default: runs/experiment-UNIXTIME.mcap].
    #[arg(long, value_name = "FILE.mcap")]
    pub out: Option<PathBuf>,
    /// The live view.
    #[command(flatten)]
    pub live: LiveArgs,
    /// Also write Table 1 as JSON (keys no_comp, comp, reduction_pct, hysteresis_width_deg,
    /// simulated_s, wall_s; fitted and fitted_reduction_pct with a fitted calibration); `-` is
    /// standard output (the table then goes to standard error).
    #[arg(long, value_name = "FILE|-")]
    pub json: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

impl ExperimentArgs {
    /// The compensator of the compensated runs (default: the paper's +- 10 degrees).
    pub fn compensator(&self) -> CompensatorConfig {
        self.compensation.config(CompensatorKind::Directional)
    }

    /// The log path: `--out` or a fresh name under `runs/`.
    pub fn out_path(&self) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| default_log_path("experiment"))
    }
}

/// `zeroslack calibrate`.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct CalibrateArgs {
    /// The board (`--calibration` is the initial guess; default the paper's defaults).
    #[command(flatten)]
    pub board: BoardArgs,
    /// Most calibration iterations (each runs two sinusoids per axis) [default: 2, and up to
    /// 4 while the last one measured a centre-line gain more than 10 % from 1]
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=100))]
    pub iterations: Option<u32>,
    /// Stop when every parameter's relative change in an iteration is below this.
    #[arg(long, value_name = "REL", default_value_t = 0.01, value_parser = positive, allow_negative_numbers = true)]
    pub tolerance: f64,
    /// Amplitude of the main sinusoid (the second run has half of it).
    #[arg(long, value_name = "DEG", default_value_t = 60.0, value_parser = positive, allow_negative_numbers = true)]
    pub amplitude_deg: f64,
    /// Period of the main sinusoid (the second run has a quarter of it).
    #[arg(long, value_name = "S", default_value_t = 8.0, value_parser = positive, allow_negative_numbers = true)]
    pub period_s: f64,
    /// Full-amplitude cycles per calibration run.
    #[arg(long, value_name = "N", default_value_t = 1.0, value_parser = positive, allow_negative_numbers = true)]
    pub cycles: f64,
    /// Ease-in and ease-out of each sinusoid.
    #[arg(long, value_name = "S", default_value_t = 1.0, value_parser = non_negative, allow_negative_numbers = true)]
    pub ease_s: f64,
    /// MCAP log to write [default: runs/calibrate-UNIXTIME.mcap].
    #[arg(long, value_name = "FILE.mcap")]
    pub out: Option<PathBuf>,
    /// The live view.
    #[command(flatten)]
    pub live: LiveArgs,
    /// Calibration file (TOML) to write with the identified parameters.
    #[arg(long, value_name = "FILE.toml", required = true)]
    pub write_calibration: PathBuf,
}

impl CalibrateArgs {
    /// The log path: `--out` or a fresh name under `runs/`.
    pub fn out_path(&self) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| default_log_path("calibrate"))
    }
}

/// `zeroslack stream`.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct StreamArgs {
    /// Trajectory file (CSV with header t_s,ap_deg,rl_deg).
    #[arg(value_name = "TRAJ.csv")]
    pub trajectory: PathBuf,
    /// The board.
    #[command(flatten)]
    pub board: BoardArgs,
    /// Compensation while streaming.
    #[command(flatten)]
    pub compensation: CompensatorArgs,
    /// How the board drives the tendons (chosen before it engages).
    #[arg(long, value_enum, default_value_t = DriveArg::ZeroSlack)]
    pub drive: DriveArg,
    /// MCAP log to write [default: runs/stream-UNIXTIME.mcap].
    #[arg(long, value_name = "FILE.mcap")]
    pub out: Option<PathBuf>,
    /// The live view.
    #[command(flatten)]
    pub live: LiveArgs,
    /// No progress line.
    #[arg(long)]
    pub no_progress: bool,
}

impl StreamArgs {
    /// The compensator (default: none).
    pub fn compensator(&self) -> CompensatorConfig {
        self.compensation.config(CompensatorKind::None)
    }

    /// The log path: `--out` or a fresh name under `runs/`.
    pub fn out_path(&self) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| default_log_path("stream"))
    }
}

/// `--live [ADDR]`, shared by the commands that write a run's log.
#[derive(Debug, Clone, PartialEq, Eq, Default, Args)]
pub struct LiveArgs {
    /// Also serve the run live over Foxglove's WebSocket protocol at ADDR (IP:PORT; port 0
    /// picks a free one), with the log's channels: in Foxglove, "Open connection" ->
    /// ws://ADDR. A viewer never slows the run (a client that does not keep up loses messages).
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = LIVE_DEFAULT_ADDR,
        value_parser = parse_socket_addr,
    )]
    pub live: Option<std::net::SocketAddr>,
}

/// `--live` without a value: loopback, Foxglove's default port.
pub const LIVE_DEFAULT_ADDR: &str = "127.0.0.1:8765";

impl LiveArgs {
    /// With `--live`, starts the live view and makes `log` publish to it (its address goes to
    /// standard error); on an error (the address in use, or a build without the `live`
    /// feature) `log` is discarded.
    pub fn serve(&self, log: crate::log::LogWriter) -> Result<crate::log::LogWriter, CliError> {
        let Some(addr) = self.live else {
            return Ok(log);
        };
        #[cfg(feature = "live")]
        {
            let mut log = log;
            match crate::log::live::LiveView::serve(addr) {
                Ok(live) => {
                    eprintln!("live view: {} (in Foxglove: Open connection)", live.url());
                    log.serve_live(live);
                    Ok(log)
                }
                Err(e) => {
                    let _ = log.discard();
                    Err(CliError::input(e))
                }
            }
        }
        #[cfg(not(feature = "live"))]
        {
            let _ = log.discard();
            Err(CliError::input(format!(
                "--live {addr}: this zeroslack was built without the live view (cargo feature \
                 `live` of host-cli)"
            )))
        }
    }
}

/// `IP:PORT` (IPv6 as `[::1]:8765`).
fn parse_socket_addr(s: &str) -> Result<std::net::SocketAddr, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("'{s}' is not IP:PORT (for example {LIVE_DEFAULT_ADDR})"))
}

/// `zeroslack sweep`.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct SweepArgs {
    /// The sweep file.
    #[arg(value_name = "SWEEP.toml")]
    pub sweep: PathBuf,
    /// Directory for results.csv, results.jsonl and the logs [default: runs/sweep-UNIXTIME].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads [default: one per core].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub threads: Option<u32>,
    /// Keep each run's MCAP log in the output directory.
    #[arg(long)]
    pub logs: bool,
    /// List the runs without running them.
    #[arg(long)]
    pub dry_run: bool,
    /// No progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

/// `zeroslack status`.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct StatusArgs {
    /// The board.
    #[command(flatten)]
    pub board: BoardArgs,
    /// Write the status as one JSON object (`state`, e.g. holding, and the counters) to FILE;
    /// `-` is standard output (instead of the text).
    #[arg(long, value_name = "FILE|-")]
    pub json: Option<PathBuf>,
}

/// `zeroslack report`.
#[derive(Debug, Clone, PartialEq, Args)]
pub struct ReportArgs {
    /// The log of a `zeroslack experiment`, or a sweep's results (its directory or
    /// results.jsonl).
    #[arg(value_name = "LOG.mcap")]
    pub log: PathBuf,
    /// Write Table 1 as JSON (the keys of `experiment --json`, plus one line per run); `-` is
    /// standard output (the table then goes to standard error).
    #[arg(long, value_name = "FILE|-")]
    pub json: Option<PathBuf>,
    /// Draw the paper's Fig. 2 (time and input-output plots of one run pair) as a PNG; `-` is
    /// standard output.
    #[arg(long, value_name = "FILE.png|-")]
    pub plot: Option<PathBuf>,
    /// Axis of the run pair to plot.
    #[arg(long, value_name = "AXIS", default_value = "ap", value_parser = parse_axis)]
    pub plot_axis: Axis,
    /// Trial of the run pair to plot.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub plot_trial: u32,
}

impl ReportArgs {
    /// Checks the output paths before anything is computed: their directories exist and the
    /// plot is a `.png`.
    pub fn options(&self) -> Result<ReportOptions, CliError> {
        if let Some(p) = &self.json {
            check_output("--json", p)?;
        }
        if let Some(p) = &self.plot {
            check_output("--plot", p)?;
            let png = p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"));
            if !png && !is_stream(p) {
                return Err(CliError::input(format!(
                    "--plot {}: the file name must end in .png",
                    p.display()
                )));
            }
        }
        let stdout = |p: &Option<PathBuf>| p.as_deref().is_some_and(crate::output::is_stdout);
        if stdout(&self.json) && stdout(&self.plot) {
            return Err(CliError::input(
                "--json - and --plot -: only one of them can go to standard output",
            ));
        }
        Ok(ReportOptions {
            log: self.log.clone(),
            json: self.json.clone(),
            plot: self.plot.clone(),
            plot_axis: self.plot_axis,
            plot_trial: self.plot_trial,
        })
    }
}

/// Checks the `--out` log path `out` of a command: when `--out` was not given (`explicit`
/// false) its default folder is created first; then [`check_output`].
pub fn prepare_log_output(explicit: bool, out: &Path) -> Result<(), CliError> {
    if !explicit && let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::input(format!("{}: {e}", dir.display())))?;
    }
    check_output("--out", out)
}

/// Whether an output path is `-` (standard output) or an existing FIFO, device or socket
/// (or a symlink to one): written in place, whatever its name.
fn is_stream(path: &Path) -> bool {
    crate::output::is_stdout(path)
        || std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir())
}

/// Checks that `path` can be written: `-` (standard output), an existing FIFO or device, or
/// a file in an existing directory.
pub fn check_output(flag: &str, path: &Path) -> Result<(), CliError> {
    if is_stream(path) {
        return Ok(());
    }
    if path.file_name().is_none() || path.is_dir() {
        return Err(CliError::input(format!(
            "{flag} {}: not a file name",
            path.display()
        )));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(CliError::input(format!(
            "{flag} {}: directory {} does not exist",
            path.display(),
            dir.display()
        )));
    }
    Ok(())
}

/// `runs/<prefix>-<unix seconds>.mcap` (the `runs/` directory is git-ignored).
pub fn default_log_path(prefix: &str) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from("runs").join(format!("{prefix}-{secs}.mcap"))
}

fn parse_number(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a number: '{s}'"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be finite, got '{s}'"))
    }
}

fn positive(s: &str) -> Result<f64, String> {
    let v = parse_number(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be greater than 0, got {v}"))
    }
}

fn non_negative(s: &str) -> Result<f64, String> {
    let v = parse_number(s)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("must be 0 or more, got {v}"))
    }
}

fn parse_axis(s: &str) -> Result<Axis, String> {
    crate::log::records::axis_name::parse(s.trim())
        .ok_or_else(|| format!("'{s}' is not an axis (ap or rl)"))
}

/// `HOST:PORT` with a non-empty host and a port in 1..=65535 (IPv6 as `[::1]:7373`).
pub fn parse_host_port(s: &str) -> Result<String, String> {
    let Some((host, port)) = s.rsplit_once(':') else {
        return Err(format!("'{s}' is not HOST:PORT"));
    };
    if host.is_empty() {
        return Err(format!("'{s}': the host is empty"));
    }
    match port.parse::<u16>() {
        Ok(p) if p > 0 => Ok(s.to_owned()),
        _ => Err(format!("'{s}': the port must be a number from 1 to 65535")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("zeroslack").chain(args.iter().copied()))
    }

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn experiment_defaults_are_the_papers() {
        let Command::Experiment(a) = parse(&["experiment"]).unwrap().command else {
            panic!()
        };
        assert_eq!(a.trials, 3);
        assert_eq!(a.cycles, 2.0);
        assert_eq!(a.axes, vec![Axis::Ap, Axis::Rl]);
        assert_eq!(a.compensator(), CompensatorConfig::paper());
        assert_eq!(a.board.target(), BoardTarget::InProcess { plant: None });
        assert!(a.out_path().starts_with("runs"));
        let Command::Experiment(a) = parse(&[
            "experiment",
            "--axes",
            "rl",
            "--compensator",
            "none",
            "--connect",
            "127.0.0.1:7373",
        ])
        .unwrap()
        .command
        else {
            panic!()
        };
        assert_eq!(a.axes, vec![Axis::Rl]);
        assert_eq!(a.compensator(), CompensatorConfig::None);
        assert_eq!(a.board.target(), BoardTarget::Tcp("127.0.0.1:7373".into()));
    }

    #[test]
    fn bad_flags_are_usage_errors_naming_the_flag() {
        for (args, needle) in [
            (
                &["experiment", "--amplitude-deg", "x"][..],
                "--amplitude-deg",
            ),
            (&["experiment", "--period-s", "-1"][..], "greater than 0"),
            (&["experiment", "--period-s", "inf"][..], "finite"),
            (
                &["experiment", "--axes", "ap,xy"][..],
                "'xy' is not an axis",
            ),
            (&["experiment", "--trials", "0"][..], "--trials"),
            (&["status", "--connect", "localhost"][..], "HOST:PORT"),
            (&["status", "--connect", "h:99999"][..], "port"),
            (
                &["status", "--connect", "h:1", "--serial", "/dev/x"][..],
                "--serial",
            ),
            (
                &["stream", "t.csv", "--plant", "p.toml", "--serial", "/dev/x"][..],
                "--plant",
            ),
            (&["report"][..], "LOG.mcap"),
        ] {
            let e = parse(args).unwrap_err();
            assert_eq!(e.exit_code(), 2, "{args:?}");
            let text = e.to_string();
            assert!(text.contains(needle), "{args:?}: {text}");
        }
    }

    #[test]
    fn every_command_has_an_example() {
        let mut cmd = Cli::command();
        for sub in [
            "experiment",
            "calibrate",
            "stream",
            "status",
            "clear-fault",
            "stop",
            "report",
            "sweep",
            "recover",
            "completions",
        ] {
            let help = cmd
                .find_subcommand_mut(sub)
                .unwrap()
                .render_long_help()
                .to_string();
            assert!(
                help.contains("Examples:") && help.contains(&format!("zeroslack {sub}")),
                "{sub}"
            );
        }
    }

    #[test]
    fn axes_take_a_list_or_a_repeated_flag_and_show_their_default_as_typed() {
        for args in [
            &["experiment", "--axes", "rl,ap"][..],
            &["experiment", "--axes", "rl", "--axes", "ap"][..],
        ] {
            let Command::Experiment(a) = parse(args).unwrap().command else {
                panic!()
            };
            assert_eq!(a.axes, vec![Axis::Rl, Axis::Ap], "{args:?}");
        }
        let help = Cli::command()
            .find_subcommand_mut("experiment")
            .unwrap()
            .render_help()
            .to_string();
        assert!(help.contains("[default: ap,rl]"), "{help}");
    }

    #[test]
    fn json_is_a_file_or_standard_output_in_every_command() {
        for args in [
            &["experiment", "--json", "-"][..],
            &["status", "--json", "-"][..],
            &["report", "x.mcap", "--json", "-"][..],
        ] {
            let json = match parse(args).unwrap().command {
                Command::Experiment(a) => a.json,
                Command::Status(a) => a.json,
                Command::Report(a) => a.json,
                _ => panic!(),
            };
            assert_eq!(json, Some(PathBuf::from("-")), "{args:?}");
        }
        // A switch no more: `status --json` wants its file.
        assert!(parse(&["status", "--json"]).is_err());
        let Command::Report(a) = parse(&["report", "x.mcap", "--plot", "-", "--json", "-"])
            .unwrap()
            .command
        else {
            panic!()
        };
        assert!(a.options().unwrap_err().message.contains("only one"));
        let Command::Report(a) = parse(&["report", "x.mcap", "--plot", "-"]).unwrap().command
        else {
            panic!()
        };
        assert!(a.options().is_ok());
    }

    #[test]
    fn live_is_off_unless_asked_loopback_by_default_and_any_ip_port_given() {
        let live = |args: &[&str]| match parse(args).unwrap().command {
            Command::Experiment(a) => a.live.live,
            Command::Stream(a) => a.live.live,
            Command::Calibrate(a) => a.live.live,
            other => panic!("{other:?}"),
        };
        for command in [
            &["experiment"][..],
            &["stream", "t.csv"],
            &["calibrate", "--write-calibration", "c.toml"],
        ] {
            let with = |extra: &[&'static str]| [command, extra].concat();
            assert_eq!(live(command), None, "{command:?}");
            let default = live(&with(&["--live"])).unwrap();
            assert!(default.ip().is_loopback(), "{command:?}");
            assert_eq!(default.port(), 8765, "{command:?}");
            assert_eq!(
                live(&with(&["--live", "[::1]:9000"])),
                Some("[::1]:9000".parse().unwrap())
            );
            assert_eq!(
                live(&with(&["--live=0.0.0.0:0"])),
                Some("0.0.0.0:0".parse().unwrap())
            );
        }
    }

    #[test]
    fn completions_cover_every_command() {
        for shell in ["bash", "zsh", "fish"] {
            let Command::Completions(a) = parse(&["completions", shell]).unwrap().command else {
                panic!()
            };
            let mut out = Vec::new();
            clap_complete::generate(a.shell, &mut Cli::command(), "zeroslack", &mut out);
            let text = String::from_utf8(out).unwrap();
            for word in [
                "experiment",
                "calibrate",
                "stream",
                "status",
                "report",
                "amplitude-deg",
            ] {
                assert!(text.contains(word), "{shell}: {word}");
            }
        }
        assert!(parse(&["completions", "tcsh"]).is_err());
    }

    #[test]
    fn report_outputs_are_checked_first() {
        let Command::Report(a) = parse(&["report", "x.mcap", "--plot", "/no/dir/f.png"])
            .unwrap()
            .command
        else {
            panic!()
        };
        let e = a.options().unwrap_err();
        assert_eq!(e.code, 2);
        assert!(e.message.contains("/no/dir does not exist"), "{e}");
        let Command::Report(a) = parse(&["report", "x.mcap", "--plot", "f.jpg"])
            .unwrap()
            .command
        else {
            panic!()
        };
        assert!(
            a.options()
                .unwrap_err()
                .message
                .contains("must end in .png")
        );
    }
}
