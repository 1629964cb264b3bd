//! firmware-sim: the motor board's firmware loop and the simulated plant it drives.

pub mod firmware;
pub mod hal;
pub mod plant;
pub mod server;
pub mod sim;
pub mod tracker_server;
