//! Processor-in-the-loop plant server (`firmware-sim --pil DIR`): the plant behind a board
//! image's motor port, stepped one tick per exchange.
//!
//! The port is two files in `DIR`, which the server creates and the board image opens through
//! semihosting (QEMU started in `DIR`); see the board image's `hostfile` and `pil` modules for
//! why files and not a UART. `pil-to-board` is a regular file the server appends each sample
//! to (the board polls it without blocking; about 80 bytes a tick, 290 MB an hour);
//! `pil-to-plant` a named pipe the board writes its commands to, which the server holds open
//! for reading and writing, so neither side's open waits for the other and a board that has
//! not started yet is a timeout, not a hang.
//!
//! Per tick: send the drivers' readings ([`PilSample`]: tick, encoder positions, force
//! estimates), wait for the board's [`PilCommand`], apply it, advance the plant by one tick,
//! and stream the EM tracker's samples on its own port. The board's tick is thus the plant's,
//! whatever the emulator's speed, and the order of events is that of [`crate::sim::Simulator`]
//! (readings, firmware tick, commands, plant over the tick).

use std::fs::{File, OpenOptions};
use std::io::{self, ErrorKind, Read, Write};
use std::os::fd::AsFd;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::sys::stat::Mode;

use zeroslack_core::protocol::pil::{PilCommand, PilSample};
use zeroslack_core::protocol::{FrameDecoder, MAX_FRAME, encode_frame};

use crate::plant::{Plant, PlantConfig, PlantError};
use crate::tracker_server::TrackerPort;

/// Why the PIL server stopped.
#[derive(Debug, thiserror::Error)]
pub enum PilError {
    /// The plant refused its configuration or a step.
    #[error("plant: {0}")]
    Plant(#[from] PlantError),
    /// The motor port failed or closed.
    #[error("motor port: {0}")]
    Io(#[from] io::Error),
    /// No command came from the board within the timeout.
    #[error("the board sent no command for tick {0} within {1:?}")]
    Timeout(u32, Duration),
}

/// The plant stepped in lockstep with a board image.
#[derive(Debug)]
pub struct PilServer {
    plant: Plant,
    to_board: File,
    to_plant: File,
    tracker: TrackerPort,
    tick_s: f64,
    tick: u32,
    /// The plant's tick, for whoever watches the run from another thread.
    shared_tick: Arc<AtomicU32>,
    timeout: Duration,
}

impl PilServer {
    /// Opens the motor port in `dir` (creating its pipes where they are missing), with the
    /// plant of `config` at tick 0 and the tracker on `tracker`; the board has `timeout` to
    /// answer each sample.
    pub fn open(
        dir: &Path,
        config: PlantConfig,
        tracker: TrackerPort,
        tick_hz: u32,
        timeout: Duration,
    ) -> Result<Self, PilError> {
        let plant = Plant::new(config)?;
        // The pipe first: the board opens it (creating a regular file if it is missing) once
        // it has found the samples file.
        let to_plant = open_pipe(&dir.join(TO_PLANT))?;
        let to_board = create_samples_file(&dir.join(TO_BOARD))?;
        Ok(Self {
            plant,
            to_board,
            to_plant,
            tracker,
            tick_s: 1.0 / f64::from(tick_hz.max(1)),
            tick: 0,
            shared_tick: Arc::new(AtomicU32::new(0)),
            timeout,
        })
    }

    /// The plant's tick (the board's clock) as the run advances it, readable from another
    /// thread (a test or a bench display).
    pub fn shared_tick(&self) -> Arc<AtomicU32> {
        Arc::clone(&self.shared_tick)
    }

    /// The tracker's port.
    pub fn tracker(&self) -> &TrackerPort {
        &self.tracker
    }

    /// Runs until the board stops answering (`Timeout`) or its port closes; `ticks` bounds
    /// the run when given. The ticks are paced to at most `speed` times real time (the
    /// emulated board may be slower).
    pub fn run(mut self, ticks: Option<u32>, speed: f64) -> Result<(), PilError> {
        let mut decoder = FrameDecoder::default();
        let mut out = [0u8; MAX_FRAME];
        let mut buf = [0u8; 256];
        let start = std::time::Instant::now();
        let tick_wall_s = self.tick_s / speed;
        while ticks.is_none_or(|n| self.tick < n) {
            let due = start + Duration::from_secs_f64(tick_wall_s * f64::from(self.tick));
            if let Some(wait) = due.checked_duration_since(std::time::Instant::now()) {
                std::thread::sleep(wait);
            }
            let sample = PilSample {
                tick: self.tick,
                positions_m: self.plant.encoder_positions(),
                forces_n: self.plant.force_readings(),
            };
            let frame = encode_frame(self.tick as u16, &sample, &mut out)
                .map_err(|e| io::Error::other(e.to_string()))?;
            self.to_board.write_all(frame)?;
            let cmd = self.read_command(&mut decoder, &mut buf)?;
            self.plant.set_enabled_all(cmd.enabled);
            self.plant.set_setpoints(&cmd.setpoints_m);
            self.plant.advance(self.tick_s)?;
            self.tick = self.tick.wrapping_add(1);
            self.shared_tick.store(self.tick, Ordering::Relaxed);
            self.tracker.accept();
            let samples: Vec<_> = std::iter::from_fn(|| self.plant.tracker_sample()).collect();
            self.tracker.send(&samples);
        }
        Ok(())
    }

    fn read_command(
        &mut self,
        decoder: &mut FrameDecoder,
        buf: &mut [u8],
    ) -> Result<PilCommand, PilError> {
        let ms = u16::try_from(self.timeout.as_millis()).unwrap_or(u16::MAX);
        loop {
            let mut fds = [PollFd::new(self.to_plant.as_fd(), PollFlags::POLLIN)];
            match poll(&mut fds, PollTimeout::from(ms)) {
                Ok(0) => return Err(PilError::Timeout(self.tick, self.timeout)),
                Ok(_) => {}
                Err(nix::errno::Errno::EINTR) => continue,
                Err(e) => return Err(io::Error::from(e).into()),
            }
            let n = match self.to_plant.read(buf) {
                Ok(0) => return Err(io::Error::from(ErrorKind::UnexpectedEof).into()),
                Ok(n) => n,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) => return Err(e.into()),
            };
            for &b in buf.get(..n).unwrap_or_default() {
                if let Some(Ok((_, cmd))) = decoder.push_msg::<PilCommand>(b) {
                    return Ok(cmd);
                }
            }
        }
    }
}

/// The file the plant's samples go out on (the board's input).
pub const TO_BOARD: &str = "pil-to-board";
/// The pipe the board's commands come in on.
pub const TO_PLANT: &str = "pil-to-plant";

/// Creates the samples file at `path`, empty (replacing a file or pipe of an earlier run).
fn create_samples_file(path: &Path) -> Result<File, PilError> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => {
            return Err(io::Error::new(
                ErrorKind::AlreadyExists,
                format!("{} is a directory", path.display()),
            )
            .into());
        }
        Ok(_) => std::fs::remove_file(path).map_err(|e| naming(path, &e))?,
        Err(e) if e.kind() == ErrorKind::NotFound => {}
        Err(e) => return Err(e.into()),
    }
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(|e| naming(path, &e).into())
}

/// `e`, its message naming `path`.
fn naming(path: &Path, e: &io::Error) -> io::Error {
    io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// Opens the named pipe at `path` for reading and writing, creating it (mode 0600) if it is
/// missing; a path that exists and is not a pipe is refused.
fn open_pipe(path: &Path) -> Result<File, PilError> {
    use std::os::unix::fs::FileTypeExt;
    match std::fs::metadata(path) {
        Ok(m) if m.file_type().is_fifo() => {}
        Ok(_) => {
            return Err(io::Error::new(
                ErrorKind::AlreadyExists,
                format!("{} exists and is not a named pipe", path.display()),
            )
            .into());
        }
        Err(e) if e.kind() == ErrorKind::NotFound => {
            nix::unistd::mkfifo(path, Mode::S_IRUSR | Mode::S_IWUSR)
                .map_err(|e| io::Error::other(format!("mkfifo {}: {e}", path.display())))?;
        }
        Err(e) => return Err(e.into()),
    }
    OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(|e| naming(path, &e).into())
}
