//! Byte transports between the host and a board: the in-process simulator (an in-memory
//! pipe), TCP, or a serial port (a pseudo-terminal in simulation). The EM tracker is a
//! separate device and has its own channel ([`Transport::tracker`]).

use std::io;

use zeroslack_core::protocol::{TrackerSample, TrackerStats};

/// A byte link to a board and, beside it, the bench's EM tracker.
pub trait Transport {
    /// Sends `bytes` to the board.
    fn send(&mut self, bytes: &[u8]) -> io::Result<()>;
    /// Appends to `out` what has arrived from the board, after letting about one board tick
    /// pass: a real board is waited for (up to ~1 ms), the in-process simulator runs one tick.
    fn poll(&mut self, out: &mut Vec<u8>) -> io::Result<()>;
    /// The host's clock (us) for timeouts and retransmission: board time in process, wall
    /// time otherwise.
    fn now_us(&self) -> u64;
    /// EM tracker samples since the last call, with times on the board's clock (s).
    fn tracker(&mut self) -> io::Result<Vec<TrackerSample>>;
    /// The tracker link's counters (samples, refusals, losses), if the tracker is a device
    /// on a link of its own; `None` in process, where samples cannot be corrupted.
    fn tracker_stats(&self) -> Option<TrackerStats> {
        None
    }
    /// How long (us) the host's own scheduling may delay a batch beyond the link's measured
    /// round trip: added to it when sizing the stream's lead ([`super::link`]). 0 for the
    /// in-process simulator, which runs in lock step with the host.
    fn scheduling_margin_us(&self) -> u64 {
        0
    }
    /// Whether frames can be lost or corrupted on the way (a wire: TCP to a board, a serial
    /// line), so that the lead and the watchdog allow for retransmissions. False in process.
    fn may_lose_frames(&self) -> bool {
        false
    }
    /// Whether [`Self::now_us`] is the board's own clock (the in-process simulator, which
    /// runs a tick per poll), so that its rate needs no measuring.
    fn clock_is_the_boards(&self) -> bool {
        false
    }
    /// A short description for messages (`in-process simulator`, `tcp 127.0.0.1:7373`, ...).
    fn describe(&self) -> String;
}
