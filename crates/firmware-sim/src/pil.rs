//! Processor-in-the-loop plant server (`firmware-sim --pil ADDR`): the plant behind a board
//! image's motor port (a QEMU UART exposed as a TCP server), stepped one tick per exchange.
//!
//! Per tick: send the drivers' readings ([`PilSample`]: tick, encoder positions, force
//! estimates), wait for the board's [`PilCommand`], apply it, advance the plant by one tick,
//! and stream the EM tracker's samples on its own port. The board's tick is thus the plant's,
//! whatever the emulator's speed, and the order of events is that of [`crate::sim::Simulator`]
//! (readings, firmware tick, commands, plant over the tick).

use std::io::{self, ErrorKind, Read, Write};
use std::net::TcpStream;
use std::time::Duration;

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
    port: TcpStream,
    tracker: TrackerPort,
    tick_s: f64,
    tick: u32,
    timeout: Duration,
}

impl PilServer {
    /// Connects to the board's motor port at `addr` (retrying while the emulator starts, up to
    /// `timeout`), with the plant of `config` at tick 0 and the tracker on `tracker`.
    pub fn connect(
        addr: &str,
        config: PlantConfig,
        tracker: TrackerPort,
        tick_hz: u32,
        timeout: Duration,
    ) -> Result<Self, PilError> {
        let plant = Plant::new(config)?;
        let start = std::time::Instant::now();
        let port = loop {
            match TcpStream::connect(addr) {
                Ok(s) => break s,
                Err(e) if start.elapsed() < timeout => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(e) => return Err(e.into()),
            }
        };
        port.set_nodelay(true)?;
        port.set_read_timeout(Some(timeout))?;
        Ok(Self {
            plant,
            port,
            tracker,
            tick_s: 1.0 / f64::from(tick_hz.max(1)),
            tick: 0,
            timeout,
        })
    }

    /// The tracker's port.
    pub fn tracker(&self) -> &TrackerPort {
        &self.tracker
    }

    /// Runs until the board stops answering (`Timeout`) or its port closes; `ticks` bounds
    /// the run when given.
    pub fn run(mut self, ticks: Option<u32>) -> Result<(), PilError> {
        let mut decoder = FrameDecoder::default();
        let mut out = [0u8; MAX_FRAME];
        let mut buf = [0u8; 256];
        while ticks.is_none_or(|n| self.tick < n) {
            let sample = PilSample {
                tick: self.tick,
                positions_m: self.plant.encoder_positions(),
                forces_n: self.plant.force_readings(),
            };
            let frame = encode_frame(self.tick as u16, &sample, &mut out)
                .map_err(|e| io::Error::other(e.to_string()))?;
            self.port.write_all(frame)?;
            let cmd = self.read_command(&mut decoder, &mut buf)?;
            self.plant.set_enabled_all(cmd.enabled);
            self.plant.set_setpoints(&cmd.setpoints_m);
            self.plant.advance(self.tick_s)?;
            self.tick = self.tick.wrapping_add(1);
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
        loop {
            let n = match self.port.read(buf) {
                Ok(0) => return Err(io::Error::from(ErrorKind::UnexpectedEof).into()),
                Ok(n) => n,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    return Err(PilError::Timeout(self.tick, self.timeout));
                }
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
