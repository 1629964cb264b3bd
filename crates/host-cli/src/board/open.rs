//! Opening the board the command-line flags name: the in-process simulator (default), a TCP
//! board or a serial one. Every failure is bad input (exit code 2) naming the file or address.

use std::io;
use std::path::Path;

use firmware_sim::plant::{PlantConfig, TrackerSample};
use firmware_sim::sim::Simulator;
use zeroslack_core::params::CatheterParams;
use zeroslack_firmware::FirmwareConfig;

use super::{Board, InProcess, Serial, Tcp, Transport};
use crate::cli::{BoardArgs, BoardTarget};
use crate::error::CliError;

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
    fn min_lead_ticks(&self) -> u32 {
        (**self).min_lead_ticks()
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
    match &args.calibration {
        Some(path) => crate::calibration_file::load(path),
        None => Ok(CatheterParams::default()),
    }
}

fn plant(path: Option<&Path>) -> Result<PlantConfig, CliError> {
    match path {
        Some(p) => PlantConfig::load(p).map_err(|e| CliError::input(e.to_string())),
        None => Ok(PlantConfig::default()),
    }
}

/// Opens a session with the board `args` name, whose controller is calibrated with `cal`.
pub fn open(args: &BoardArgs, cal: &CatheterParams<4>) -> Result<Board<DynTransport>, CliError> {
    let transport: DynTransport = match args.target() {
        BoardTarget::InProcess { plant: file } => {
            let sim = Simulator::new(plant(file.as_deref())?, *cal, FirmwareConfig::default())
                .map_err(|e| CliError::input(format!("in-process simulator: {e}")))?;
            Box::new(InProcess::new(sim))
        }
        BoardTarget::Tcp(addr) => {
            let tracker = args.tracker.clone().or_else(|| default_tracker(&addr));
            Box::new(Tcp::connect(&addr, tracker.as_deref()).map_err(|e| {
                CliError::input(format!("--connect {addr}: cannot reach the board: {e}"))
            })?)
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
    Board::connect(transport).map_err(|e| CliError::input(format!("{what}: {e}")))
}
