//! firmware-sim: the simulated plant the motor board's firmware ([`zeroslack_firmware`])
//! drives, the in-process simulator and the standalone board servers.

pub mod board_hal;
pub mod pacing;
pub mod pil;
pub mod plant;
pub mod server;
pub mod sim;
pub mod tracker_server;
