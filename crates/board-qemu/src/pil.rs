//! Motors and tick clock of the processor-in-the-loop board: UART1 to a plant server
//! (`firmware-sim --pil`), one [`PilSample`] in and one [`PilCommand`] out per tick.

use crate::uart::Uart;
use zeroslack_core::protocol::pil::{PIL_TENDONS, PilCommand, PilSample};
use zeroslack_core::protocol::{FrameDecoder, MAX_FRAME, encode_frame};
use zeroslack_firmware::hal::{Clock, Motors};

/// The plant's motors as seen through UART1.
pub struct PilMotors {
    uart: Uart,
    decoder: FrameDecoder,
    last: PilSample,
    enabled: bool,
}

impl PilMotors {
    /// The motor port on `uart`, before the first sample.
    pub fn new(uart: Uart) -> Self {
        Self {
            uart,
            decoder: FrameDecoder::default(),
            last: PilSample {
                tick: 0,
                positions_m: [0.0; PIL_TENDONS],
                forces_n: [0.0; PIL_TENDONS],
            },
            enabled: false,
        }
    }

    /// Waits for the plant's next sample (the start of a tick) and keeps it.
    pub fn wait_sample(&mut self) {
        loop {
            let Some(b) = self.uart.try_read() else {
                continue;
            };
            if let Some(Ok((_, s))) = self.decoder.push_msg::<PilSample>(b) {
                self.last = s;
                return;
            }
        }
    }

    /// Sends the commands of this tick to the plant.
    fn send(&mut self, setpoints_m: [f64; PIL_TENDONS]) {
        let cmd = PilCommand {
            enabled: self.enabled,
            setpoints_m,
        };
        let mut out = [0u8; MAX_FRAME];
        if let Ok(frame) = encode_frame(self.last.tick as u16, &cmd, &mut out) {
            self.uart.write_all(frame);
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
