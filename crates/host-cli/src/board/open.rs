//! Opening the board the command-line flags name: the in-process simulator (default; only in
//! a host built with the `sim` feature), a TCP board or a serial one. Every failure is bad
//! input (exit code 2) naming the file or address.

use std::io;
#[cfg(feature = "sim")]
use std::path::Path;

#[cfg(feature = "sim")]
use firmware_sim::{plant::PlantConfig, sim::Simulator};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{TrackerSample, TrackerStats};
#[cfg(feature = "sim")]
use zeroslack_firmware::FirmwareConfig;

use super::{Board, Serial, Tcp, Transport};
use crate::cli::{BoardArgs, BoardTarget};
use crate::error::CliError;
use crate::pose::Kinematics;

/// A transport chosen at run time.
pub type DynTransport = Box<dyn Transport + Send>;

impl Transport for DynTransport {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        (**self).send(bytes)
    }
    fn poll(&mut self, out: &mut Vec<u8>) -> io::Result<()> {
        (**self).poll(out)
    }
    fn now_us(&self) -> u64 {
        (**self).now_us()
    }
    fn tracker(&mut self) -> io::Result<Vec<TrackerSample>> {
        (**self).tracker()
    }
    fn tracker_stats(&self) -> Option<TrackerStats> {
        (**self).tracker_stats()
    }
    fn scheduling_margin_us(&self) -> u64 {
        (**self).scheduling_margin_us()
    }
    fn may_lose_frames(&self) -> bool {
        (**self).may_lose_frames()
    }
    fn clock_is_the_boards(&self) -> bool {
        (**self).clock_is_the_boards()
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
}

/// The tracker next to a TCP board: `--tracker`, else the board's port + 1.
fn default_tracker(addr: &str) -> Option<String> {
    let (host, port) = addr.rsplit_once(':')?;
    let port: u16 = port.parse().ok()?;
    Some(format!("{host}:{}", port.checked_add(1)?))
}

/// The controller calibration: `--calibration FILE` or the paper's defaults.
pub fn calibration(args: &BoardArgs) -> Result<CatheterParams<4>, CliError> {
    calibration_with_kinematics(args).map(|(p, _)| p)
}

/// [`calibration`], with the host's kinematics it describes (the arc alone without a file).
pub fn calibration_with_kinematics(
    args: &BoardArgs,
) -> Result<(CatheterParams<4>, Kinematics), CliError> {
    match &args.calibration {
        Some(path) => crate::calibration_file::load_with_kinematics(path),
        None => {
            let p = CatheterParams::default();
            Ok((p, Kinematics::arc(p.l0)))
        }
    }
}

#[cfg(feature = "sim")]
fn plant(path: Option<&Path>) -> Result<PlantConfig, CliError> {
    match path {
        Some(p) => PlantConfig::load(p).map_err(|e| CliError::input(e.to_string())),
        None => Ok(PlantConfig::default()),
    }
}

#[cfg(feature = "sim")]
fn in_process_sim(
    plant_file: Option<&Path>,
    cal: &CatheterParams<4>,
) -> Result<super::InProcess, CliError> {
    let sim = Simulator::new(plant(plant_file)?, *cal, FirmwareConfig::default())
        .map_err(|e| CliError::input(format!("in-process simulator: {e}")))?;
    Ok(super::InProcess::new(sim))
}

/// Opens a session with an in-process simulated board of the plant file `plant_file` (the
/// default plant without), its controller calibrated with `cal`, kept by the caller between
/// commands (the Python package's `SimulatedBoard`).
#[cfg(feature = "sim")]
pub fn in_process(
    plant_file: Option<&Path>,
    cal: &CatheterParams<4>,
) -> Result<Board<super::InProcess>, CliError> {
    let transport = in_process_sim(plant_file, cal)?;
    let what = transport.describe();
    Board::connect(transport).map_err(|e| CliError::input(format!("{what}: {e}")))
}

/// Opens a session with the board `args` name, whose controller is calibrated with `cal`,
/// and with its EM tracker (`--tracker`, or the board's port + 1 with `--connect`).
pub fn open(args: &BoardArgs, cal: &CatheterParams<4>) -> Result<Board<DynTransport>, CliError> {
    open_with(args, cal, true)
}

/// Opens a session for a command that reads no tracker samples (status, stop, release, ...):
/// the tracker is connected only when `--tracker` names it.
pub fn open_control(
    args: &BoardArgs,
    cal: &CatheterParams<4>,
) -> Result<Board<DynTransport>, CliError> {
    open_with(args, cal, false)
}

fn open_with(
    args: &BoardArgs,
    cal: &CatheterParams<4>,
    default_tracker_too: bool,
) -> Result<Board<DynTransport>, CliError> {
    let transport: DynTransport = match args.target() {
        #[cfg(feature = "sim")]
        BoardTarget::InProcess { plant: file } => Box::new(in_process_sim(file.as_deref(), cal)?),
        #[cfg(not(feature = "sim"))]
        BoardTarget::InProcess { .. } => {
            // The calibration is loaded into a remote board by the session, not here.
            let _ = cal;
            return Err(CliError::input(
                "this zeroslack was built without the simulator (cargo feature `sim`): \
                 name a board with --connect HOST:PORT or --serial PATH",
            ));
        }
        BoardTarget::Tcp(addr) => {
            let tracker = args.tracker.clone().or_else(|| {
                default_tracker_too
                    .then(|| default_tracker(&addr))
                    .flatten()
            });
            Box::new(
                Tcp::connect(&addr, tracker.as_deref())
                    .map_err(|e| CliError::input(format!("--connect {addr}: {e}")))?,
            )
        }
        BoardTarget::Serial(path) => Box::new(
            Serial::open(&path.to_string_lossy(), args.tracker.as_deref()).map_err(|e| {
                CliError::input(format!(
                    "--serial {}: cannot open the board: {e}",
                    path.display()
                ))
            })?,
        ),
    };
    let what = transport.describe();
    let mut board =
        Board::connect(transport).map_err(|e| CliError::input(format!("{what}: {e}")))?;
    check_calibration_catheter(args, &mut board)?;
    Ok(board)
}

/// Refuses `--calibration` when its file was identified on another catheter than the one
/// `board` reports attached, naming both (unless `--ignore-catheter-id`).
pub fn check_calibration_catheter<T: Transport>(
    args: &BoardArgs,
    board: &mut Board<T>,
) -> Result<(), CliError> {
    let Some(path) = &args.calibration else {
        return Ok(());
    };
    let file_id = crate::calibration_file::catheter_id(path)?;
    if file_id.is_none() {
        return Ok(());
    }
    let s = board
        .status()
        .map_err(|e| CliError::failure(format!("{}: {e}", board.transport().describe())))?;
    crate::calibration_file::check_catheter(
        &path.display().to_string(),
        file_id,
        s.catheter_attached,
        s.catheter_id,
        args.ignore_catheter_id,
    )
}
