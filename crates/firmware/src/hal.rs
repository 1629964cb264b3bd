//! The board's view of its hardware: the traits the firmware loop is generic over. A real board
//! implements them on its motor drivers, timer and UART/USB; the simulator implements them on
//! the plant and an in-memory pipe or socket.

pub use zeroslack_core::protocol::Pacing;

/// The four (or `N`) linear motors with their drivers' position loops.
///
/// Positions are the rod positions (m) along the stroke, 0 at the retracted end and increasing
/// toward pulling the tendon; forces are the drivers' force estimates (N, from the motor
/// current), positive when the rod pulls on its tendon.
pub trait Motors<const N: usize> {
    /// Enables or disables the drivers; a disabled motor holds no force.
    fn set_enabled(&mut self, enabled: bool);
    /// New position setpoints (m) for the drivers' position loops.
    fn set_positions(&mut self, setpoints: &[f64; N]);
    /// Measured rod positions (m) from the encoders.
    fn positions(&self) -> [f64; N];
    /// Measured motor forces (N).
    fn forces(&self) -> [f64; N];
    /// What the catheter's connector reports. A board that cannot sense it reports a
    /// catheter attached, without an id.
    fn connector(&self) -> Connector {
        Connector {
            attached: true,
            id: None,
        }
    }
}

/// The catheter (front portion) as its connector shows it to the back portion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Connector {
    /// Whether a catheter is attached.
    pub attached: bool,
    /// The id stored in the catheter's connector memory, if it has one.
    pub id: Option<u32>,
}

/// The board's tick clock.
pub trait Clock {
    /// Ticks since boot; wraps at `u32::MAX`.
    fn ticks(&self) -> u32;
    /// Tick rate (Hz).
    fn tick_hz(&self) -> u32;
    /// How far the ticks so far ran behind their due times, as the clock's driver measures
    /// them. A clock that does not measure it reports none.
    fn pacing(&self) -> Pacing {
        Pacing::default()
    }
}

/// A byte link to the host (UART, USB CDC, TCP in simulation). Never blocks.
pub trait Link {
    /// Reads what has arrived into `buf`; returns the number of bytes (0 when none).
    fn read(&mut self, buf: &mut [u8]) -> usize;
    /// Queues `bytes` for sending; returns how many were accepted (a full link drops the rest).
    fn write(&mut self, bytes: &[u8]) -> usize;
}
