//! The in-process simulator: the firmware and the plant on one simulated clock, talking to the
//! host through the real byte protocol over an in-memory pipe, as fast as the machine allows.
//!
//! Each [`Simulator::tick`] is one board tick: the firmware reads the link and the motors and
//! commands new setpoints, then the plant integrates one tick (at its substep rate, at least
//! 10 kHz) and the clock advances.

use std::collections::VecDeque;

use zeroslack_core::control::ConfigError;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::Pacing;

use crate::plant::{
    AttachError, FrontConfig, Plant, PlantConfig, PlantError, TENDONS, TrackerSample,
};
use zeroslack_firmware::hal::{Clock, Connector, Link, Motors};
use zeroslack_firmware::{Firmware, FirmwareConfig};

/// Why a simulator could not be built or advanced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The plant refused its configuration or a step.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// The firmware refused its calibration or configuration.
    #[error("firmware: {0}")]
    Firmware(ConfigError),
}

/// The board's tick counter in simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SimClock {
    ticks: u32,
    hz: u32,
    pacing: Pacing,
}

impl Clock for SimClock {
    fn ticks(&self) -> u32 {
        self.ticks
    }
    fn tick_hz(&self) -> u32 {
        self.hz
    }
    fn pacing(&self) -> Pacing {
        self.pacing
    }
}

/// The board's end of an in-memory byte pipe.
#[derive(Debug)]
struct BoardEnd<'a> {
    rx: &'a mut VecDeque<u8>,
    tx: &'a mut Vec<u8>,
}

impl Link for BoardEnd<'_> {
    fn read(&mut self, buf: &mut [u8]) -> usize {
        let n = buf.len().min(self.rx.len());
        let (a, b) = self.rx.as_slices();
        let from_a = n.min(a.len());
        let (head, tail) = buf.split_at_mut(from_a);
        head.copy_from_slice(a.get(..from_a).unwrap_or(&[]));
        let rest = n - from_a;
        if let (Some(dst), Some(src)) = (tail.get_mut(..rest), b.get(..rest)) {
            dst.copy_from_slice(src);
        }
        self.rx.drain(..n);
        n
    }
    fn write(&mut self, bytes: &[u8]) -> usize {
        self.tx.extend_from_slice(bytes);
        bytes.len()
    }
}

/// Faults of the board's sensors, between the plant and the firmware: what a loose
/// connector or a drifting current-sense amplifier does on a real bench. The firmware cannot
/// tell them from the truth; the plant is not affected.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SensorFaults {
    /// Added to each driver's force estimate (N).
    pub force_offset_n: [f64; TENDONS],
    /// Added to each encoder's position (m), as the firmware and the drivers' position loops
    /// see it (the drivers servo the faulty reading to the setpoint).
    pub position_offset_m: [f64; TENDONS],
}

/// The plant's motors as the firmware senses them, with [`SensorFaults`] applied.
struct Sensed<'a> {
    plant: &'a mut Plant,
    faults: &'a SensorFaults,
}

impl Motors<TENDONS> for Sensed<'_> {
    fn set_enabled(&mut self, enabled: bool) {
        Motors::set_enabled(self.plant, enabled);
    }
    fn set_positions(&mut self, setpoints: &[f64; TENDONS]) {
        // The drivers' position loops run on the same (faulty) encoders.
        let mut sp = *setpoints;
        for (v, o) in sp.iter_mut().zip(self.faults.position_offset_m.iter()) {
            *v -= o;
        }
        Motors::set_positions(self.plant, &sp);
    }
    fn positions(&self) -> [f64; TENDONS] {
        let mut p = Motors::positions(self.plant);
        for (v, o) in p.iter_mut().zip(self.faults.position_offset_m.iter()) {
            *v += o;
        }
        p
    }
    fn forces(&self) -> [f64; TENDONS] {
        let mut f = Motors::forces(self.plant);
        for (v, o) in f.iter_mut().zip(self.faults.force_offset_n.iter()) {
            *v += o;
        }
        f
    }
    fn connector(&self) -> Connector {
        Motors::connector(self.plant)
    }
}

/// Firmware and plant in one process.
#[derive(Debug, Clone)]
pub struct Simulator {
    firmware: Firmware<TENDONS>,
    plant: Plant,
    clock: SimClock,
    to_board: VecDeque<u8>,
    to_host: Vec<u8>,
    tick_s: f64,
    faults: SensorFaults,
    sensor_faults_on: bool,
}

impl Simulator {
    /// A simulator of the plant `plant` driven by firmware with calibration `cal` and
    /// constants `fw`, at tick 0 with the board in boot.
    pub fn new(
        plant: PlantConfig,
        cal: CatheterParams<TENDONS>,
        fw: FirmwareConfig,
    ) -> Result<Self, SimError> {
        let plant = Plant::new(plant)?;
        let firmware = Firmware::new(cal, fw).map_err(SimError::Firmware)?;
        let hz = fw.tick_hz.max(1);
        Ok(Self {
            firmware,
            plant,
            clock: SimClock {
                ticks: 0,
                hz,
                pacing: Pacing::default(),
            },
            to_board: VecDeque::new(),
            to_host: Vec::new(),
            tick_s: 1.0 / f64::from(hz),
            faults: SensorFaults::default(),
            sensor_faults_on: false,
        })
    }

    /// The same simulator with the board's clock starting at `tick` (to test the `u32`
    /// counter's wrap-around without running 49.7 days first).
    pub fn starting_at_tick(mut self, tick: u32) -> Self {
        self.clock.ticks = tick;
        self
    }

    /// The default plant and the controller's default calibration.
    pub fn with_defaults() -> Result<Self, SimError> {
        Self::new(
            PlantConfig::default(),
            CatheterParams::default(),
            FirmwareConfig::default(),
        )
    }

    /// Bytes from the host to the board (they arrive at the next tick).
    pub fn host_write(&mut self, bytes: &[u8]) {
        self.to_board.extend(bytes);
    }

    /// Bytes the host has written that the board has not read yet.
    pub fn host_pending(&self) -> usize {
        self.to_board.len()
    }

    /// Moves every byte the board has sent into `out`.
    pub fn host_read(&mut self, out: &mut Vec<u8>) {
        if out.is_empty() {
            std::mem::swap(out, &mut self.to_host);
        } else {
            out.append(&mut self.to_host);
        }
    }

    /// One board tick: firmware, then the plant over the tick.
    pub fn tick(&mut self) -> Result<(), SimError> {
        let mut link = BoardEnd {
            rx: &mut self.to_board,
            tx: &mut self.to_host,
        };
        let clock = self.clock;
        if self.sensor_faults_on {
            let mut motors = Sensed {
                plant: &mut self.plant,
                faults: &self.faults,
            };
            self.firmware.tick(&mut motors, &clock, &mut link);
        } else {
            self.firmware.tick(&mut self.plant, &clock, &mut link);
        }
        self.plant.advance(self.tick_s)?;
        self.clock.ticks = self.clock.ticks.wrapping_add(1);
        Ok(())
    }

    /// `n` ticks.
    pub fn run_ticks(&mut self, n: u32) -> Result<(), SimError> {
        for _ in 0..n {
            self.tick()?;
        }
        Ok(())
    }

    /// Injects sensor faults (replacing any present ones); `SensorFaults::default()` removes
    /// them.
    pub fn set_sensor_faults(&mut self, faults: SensorFaults) {
        self.faults = faults;
        self.sensor_faults_on = faults != SensorFaults::default();
    }

    /// The sensor faults in effect.
    pub fn sensor_faults(&self) -> &SensorFaults {
        &self.faults
    }

    /// Bytes written by the host that the board has not read yet.
    pub fn pending_to_board(&self) -> usize {
        self.to_board.len()
    }

    /// The next board tick (the one the next [`Self::tick`] runs).
    pub fn board_tick(&self) -> u32 {
        self.clock.ticks
    }

    /// Tick rate (Hz).
    pub fn tick_hz(&self) -> u32 {
        self.clock.hz
    }

    /// Sets what the board's clock reports of its lag (the standalone board's wall-clock
    /// pacing measures it; in process the simulator has no schedule to fall behind).
    pub fn set_pacing(&mut self, pacing: Pacing) {
        self.clock.pacing = pacing;
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.plant.time_s()
    }

    /// The EM tracker's samples since the last call (a separate device: never through the
    /// board's protocol). Sample times are on the same clock as the board's ticks.
    pub fn tracker_samples(&mut self) -> Vec<TrackerSample> {
        std::iter::from_fn(|| self.plant.tracker_sample()).collect()
    }

    /// The firmware (for tests and status displays).
    pub fn firmware(&self) -> &Firmware<TENDONS> {
        &self.firmware
    }

    /// The plant's truth (for tests and evaluation, never for control).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The bench operation between patients: detaches the catheter (every rod retracted
    /// into the fan lock, as after `Release`) and returns its values.
    pub fn detach_catheter(&mut self) -> Result<FrontConfig, AttachError> {
        self.plant.detach()
    }

    /// Attaches the catheter `front` (none attached, every rod retracted).
    pub fn attach_catheter(&mut self, front: &FrontConfig) -> Result<(), AttachError> {
        self.plant.attach(front)
    }
}
