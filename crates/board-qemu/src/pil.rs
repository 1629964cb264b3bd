//! Motors and tick clock of the processor-in-the-loop board: two files of a plant server
//! (`firmware-sim --pil DIR`, QEMU started in `DIR`), one [`PilSample`] in and one
//! [`PilCommand`] out per tick.
//!
//! The samples come in a regular file the server appends to, read without blocking (a read at
//! its end returns nothing), so the board can keep its UART served while the plant steps:
//! QEMU runs a semihosting call holding its global lock, and a read that blocked until the
//! next sample would keep the UART's bytes from arriving (measured: 1.3-6 kB/s from the host,
//! short of what the stream sends when retransmissions start). The commands go out on a named
//! pipe, which takes a tick's frame without blocking.

use crate::hostfile::HostFile;
use zeroslack_core::protocol::pil::{PIL_TENDONS, PilCommand, PilSample};
use zeroslack_core::protocol::{FrameDecoder, MAX_FRAME, encode_frame};
use zeroslack_firmware::hal::{Clock, Motors};

/// The file the plant's samples come in on.
pub const TO_BOARD: &[u8] = b"pil-to-board\0";
/// The pipe the board's commands go out on.
pub const TO_PLANT: &[u8] = b"pil-to-plant\0";

/// The plant's motors as seen through the motor port.
pub struct PilMotors {
    rx: HostFile,
    tx: HostFile,
    /// Bytes read but not yet decoded, `pending[start..end]`.
    pending: [u8; 256],
    start: usize,
    end: usize,
    decoder: FrameDecoder,
    last: PilSample,
    enabled: bool,
}

impl PilMotors {
    /// Opens the motor port (waiting for the plant server's files), before the first sample.
    pub fn open() -> Self {
        let rx = HostFile::open_read(TO_BOARD);
        let tx = HostFile::open_write(TO_PLANT);
        Self {
            rx,
            tx,
            pending: [0; 256],
            start: 0,
            end: 0,
            decoder: FrameDecoder::default(),
            last: PilSample {
                tick: 0,
                positions_m: [0.0; PIL_TENDONS],
                forces_n: [0.0; PIL_TENDONS],
            },
            enabled: false,
        }
    }

    /// Takes the plant's next sample (the start of a tick) if it has come, and keeps it;
    /// returns whether it had. Never blocks.
    pub fn poll_sample(&mut self) -> bool {
        if self.start == self.end {
            self.start = 0;
            self.end = self.rx.read(&mut self.pending);
        }
        let bytes = self.pending.get(self.start..self.end).unwrap_or_default();
        for (i, &b) in bytes.iter().enumerate() {
            if let Some(Ok((_, s))) = self.decoder.push_msg::<PilSample>(b) {
                self.start += i + 1;
                self.last = s;
                return true;
            }
        }
        self.start = self.end;
        false
    }

    /// Sends the commands of this tick to the plant.
    fn send(&mut self, setpoints_m: [f64; PIL_TENDONS]) {
        let cmd = PilCommand {
            enabled: self.enabled,
            setpoints_m,
        };
        let mut out = [0u8; MAX_FRAME];
        if let Ok(frame) = encode_frame(self.last.tick as u16, &cmd, &mut out) {
            self.tx.write_all(frame);
        }
    }

    /// Disables the drivers at once (the panic handler's safe state).
    pub fn disable_now(&mut self) {
        self.enabled = false;
        self.send(self.last.positions_m);
    }
}

impl Motors<PIL_TENDONS> for PilMotors {
    fn set_enabled(&mut self, enabled: bool) {
        self.enabled = enabled;
    }

    fn set_positions(&mut self, setpoints: &[f64; PIL_TENDONS]) {
        self.send(*setpoints);
    }

    fn positions(&self) -> [f64; PIL_TENDONS] {
        self.last.positions_m
    }

    fn forces(&self) -> [f64; PIL_TENDONS] {
        self.last.forces_n
    }
}

/// The tick clock: the plant's tick number at 1 kHz.
pub struct PilClock {
    /// The tick of the last sample.
    pub tick: u32,
}

impl Clock for PilClock {
    fn ticks(&self) -> u32 {
        self.tick
    }

    fn tick_hz(&self) -> u32 {
        1000
    }
}

impl PilMotors {
    /// The tick of the last sample.
    pub fn tick(&self) -> u32 {
        self.last.tick
    }
}
