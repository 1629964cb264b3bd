//! Processor-in-the-loop: the messages between a board image's motor port and a plant server
//! that steps the simulated motors and catheter one tick per exchange, in lockstep.
//!
//! The board sends one [`PilCommand`] per tick (what it commands the drivers) and waits for the
//! plant's [`PilSample`] (what the drivers and encoders read after the plant stepped one tick),
//! so the simulated outcome does not depend on how fast the processor is emulated. Both travel
//! in the protocol's frames ([`super::encode_frame`], [`super::FrameDecoder`]), with the
//! tick number as sequence number.

use serde::{Deserialize, Serialize};

/// Tendons on the PIL port.
pub const PIL_TENDONS: usize = 4;

/// Board -> plant, once per tick: what the board commands its drivers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PilCommand {
    /// Whether the drivers are enabled (a disabled motor holds no force).
    pub enabled: bool,
    /// Position setpoints (m along the stroke) for the drivers' position loops.
    pub setpoints_m: [f64; PIL_TENDONS],
}

/// Plant -> board, once per tick: the drivers' and encoders' readings and the plant's tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PilSample {
    /// Ticks since the plant started (the board's tick clock).
    pub tick: u32,
    /// Measured rod positions (m).
    pub positions_m: [f64; PIL_TENDONS],
    /// Motor force estimates (N), positive when pulling on the tendon.
    pub forces_n: [f64; PIL_TENDONS],
}
