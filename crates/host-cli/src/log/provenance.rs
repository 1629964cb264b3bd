//! What a log records about the run that wrote it, so the log alone says how to reproduce it:
//! MCAP `Metadata` records
//!
//! | name          | keys                                                                |
//! |---------------|---------------------------------------------------------------------|
//! | `zeroslack`   | `command_line` (JSON array of the arguments), `version`, `git_revision`, `board` |
//! | `calibration` | `source` (the file, or `defaults`), `toml` (the calibration as loaded) |
//! | `plant`       | `source` (the file, `defaults`, or `remote`), `toml` (the plant as simulated; absent for a remote board) |
//! | `clock`       | `tick_hz`, `tick0_unix_ns` (wall-clock time of board tick 0, ns since the Unix epoch), `tick_at_connect` |
//!
//! and the calibration and plant files, when given, as `Attachment`s under their file names
//! (media type `application/toml`).

use std::collections::BTreeMap;
use std::path::Path;

use zeroslack_core::params::CatheterParams;

use super::writer::{LogError, LogWriter};
use crate::cli::{BoardArgs, BoardTarget};

/// The git revision the host was built from (`unknown` outside a git checkout).
pub const GIT_REVISION: &str = env!("ZEROSLACK_GIT_REV");

/// The run's facts that go into the log's metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// The command line, program name first.
    pub command_line: Vec<String>,
    /// The board, as [`crate::board::Transport::describe`] says.
    pub board: String,
    /// The calibration loaded into the board's controller.
    pub calibration: CatheterParams<4>,
    /// The board's tick rate (Hz).
    pub tick_hz: u32,
    /// The 64-bit board tick at `unix_ns`, if the board reported one.
    pub tick: Option<u64>,
    /// Wall-clock time (ns since the Unix epoch) when the board was at `tick`.
    pub unix_ns: u64,
}

impl Provenance {
    /// Wall-clock time of board tick 0 (ns since the Unix epoch): `unix_ns - tick / tick_hz`.
    pub fn tick0_unix_ns(&self) -> Option<u64> {
        let since_tick0 = crate::ticks::ticks_to_ns(self.tick?, self.tick_hz.max(1));
        Some(self.unix_ns.saturating_sub(since_tick0))
    }
}

/// Wall-clock time now (ns since the Unix epoch; 0 if the clock is before it).
pub fn unix_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

fn entries(pairs: &[(&str, String)]) -> BTreeMap<String, String> {
    pairs
        .iter()
        .map(|(k, v)| ((*k).to_owned(), v.clone()))
        .collect()
}

fn attach_file(log: &mut LogWriter, flag: &str, path: &Path) -> Result<(), LogError> {
    // The file was read (and validated) a moment ago; if it is gone now the metadata's
    // `toml` still holds what was used.
    if let Ok(bytes) = std::fs::read(path) {
        let name = path
            .file_name()
            .map_or_else(|| flag.to_owned(), |n| n.to_string_lossy().into_owned());
        log.attach(0, &name, "application/toml", &bytes)?;
    }
    Ok(())
}

/// The plant as the in-process simulator runs it: its source and TOML.
#[cfg(feature = "sim")]
fn plant_toml(file: Option<&Path>) -> (String, Option<String>) {
    use firmware_sim::plant::PlantConfig;
    match file {
        Some(p) => (
            p.display().to_string(),
            PlantConfig::load(p).ok().and_then(|c| c.to_toml().ok()),
        ),
        None => ("defaults".to_owned(), PlantConfig::default().to_toml().ok()),
    }
}

#[cfg(not(feature = "sim"))]
fn plant_toml(file: Option<&Path>) -> (String, Option<String>) {
    (
        file.map_or_else(|| "defaults".to_owned(), |p| p.display().to_string()),
        None,
    )
}

/// Writes the run's metadata records and attachments (see the module docs).
pub fn record(log: &mut LogWriter, board: &BoardArgs, p: &Provenance) -> Result<(), LogError> {
    let command_line = serde_json::to_string(&p.command_line).unwrap_or_default();
    log.metadata(
        "zeroslack",
        entries(&[
            ("command_line", command_line),
            ("version", env!("CARGO_PKG_VERSION").to_owned()),
            ("git_revision", GIT_REVISION.to_owned()),
            ("board", p.board.clone()),
        ]),
    )?;
    let cal_toml = crate::calibration_file::to_toml(
        &p.calibration,
        &crate::calibration_file::FitReport::default(),
        "as loaded into the board",
    )
    .unwrap_or_default();
    let cal_source = board
        .calibration
        .as_ref()
        .map_or_else(|| "defaults".to_owned(), |f| f.display().to_string());
    log.metadata(
        "calibration",
        entries(&[("source", cal_source), ("toml", cal_toml)]),
    )?;
    let plant = match board.target() {
        BoardTarget::InProcess { plant } => {
            let (source, toml) = plant_toml(plant.as_deref());
            let mut e = entries(&[("source", source)]);
            if let Some(t) = toml {
                e.insert("toml".to_owned(), t);
            }
            e
        }
        BoardTarget::Tcp(_) | BoardTarget::Serial(_) => entries(&[(
            "source",
            "remote (the standalone board's own plant file)".to_owned(),
        )]),
    };
    log.metadata("plant", plant)?;
    if let (Some(tick), Some(t0)) = (p.tick, p.tick0_unix_ns()) {
        log.metadata(
            "clock",
            entries(&[
                ("tick_hz", p.tick_hz.to_string()),
                ("tick0_unix_ns", t0.to_string()),
                ("tick_at_connect", tick.to_string()),
            ]),
        )?;
    }
    if let Some(f) = &board.calibration {
        attach_file(log, "calibration.toml", f)?;
    }
    if let Some(f) = &board.plant {
        attach_file(log, "plant.toml", f)?;
    }
    Ok(())
}

/// [`record`] for a session with `board` just opened: the process's command line, and the
/// board's clock against the wall clock (from a status request when no tick was heard yet;
/// without an answer the `clock` record is left out).
pub fn record_session<T: crate::board::Transport>(
    log: &mut LogWriter,
    args: &BoardArgs,
    calibration: &CatheterParams<4>,
    board: &mut crate::board::Board<T>,
) -> Result<(), LogError> {
    if board.board_tick().is_none() {
        let _ = board.status();
    }
    let p = Provenance {
        command_line: std::env::args().collect(),
        board: board.transport().describe(),
        calibration: *calibration,
        tick_hz: board.tick_hz(),
        tick: board.board_tick(),
        unix_ns: unix_now_ns(),
    };
    record(log, args, &p)
}
