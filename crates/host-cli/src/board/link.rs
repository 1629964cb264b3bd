//! What the host measures of its link to a board: the round-trip time of its commands and the
//! rate of the board's clock against the host's. From them it sizes the retransmission
//! timeout and how far ahead of the board a trajectory is streamed, as Klipper sizes its
//! scheduling lead from its clock synchronisation.
//!
//! - Round trip (RFC 6298): `srtt += (r - srtt) / 8`, `rttvar += (|r - srtt| - rttvar) / 4`
//!   per sample `r` (us), the first sample setting `srtt = r`, `rttvar = r / 2`. Only frames
//!   answered without a retransmission in between are sampled (Karn's rule).
//! - Retransmission timeout: `rto = srtt + 4 rttvar`, clamped to [`RTO_MIN_US`, `RTO_MAX_US`].
//! - Board clock: board ticks per host second, `(tick_b - tick_a) / (t_b - t_a)` over the
//!   last window of at least [`CLOCK_WINDOW_US`] of host time; `tick_hz` (real time) until a
//!   window has been seen (a host waits for one before it streams: `Board::measure_clock`).
//! - Lead (ticks): `ceil((srtt + 4 rttvar + margin) * board ticks per host second)`, so a
//!   point sent when the host last heard of the board at `now` still arrives before its tick
//!   when the link is as slow as its measured worst; clamped to [`LEAD_MIN_TICKS`,
//!   [`LEAD_MAX_TICKS`]].
//! - Watchdog (ms of board time): `ceil((rto + srtt + 4 rttvar + margin) * board ticks per
//!   host second * 1000 / tick_hz)`, so that a batch as late as the lead allows, and then
//!   lost once more, still reaches the board before it holds; clamped to
//!   [`WATCHDOG_MIN_MS`, `WATCHDOG_MAX_MS`]. A board simulated faster than real time gets a
//!   longer watchdog in its own time, since the host's delays are in real time.
//! - The margin is the caller's: the host's own scheduling and, on a link that can lose
//!   frames, a number of retransmission timeouts (see `Board::stream_lead`).

use zeroslack_core::protocol::SETPOINT_QUEUE_POINTS;

/// Smallest retransmission timeout (us).
pub const RTO_MIN_US: u64 = 20_000;
/// Largest retransmission timeout (us), as far as the sender backs off.
pub const RTO_MAX_US: u64 = zeroslack_core::protocol::reliable::RTO_MAX_US;
/// Timeout before the first sample (us): the handshake's.
pub const RTO_INITIAL_US: u64 = 200_000;
/// Host time over which the board's clock rate is measured (us).
pub const CLOCK_WINDOW_US: u64 = 200_000;
/// Fewest ticks of lead.
pub const LEAD_MIN_TICKS: u32 = 60;
/// Longest extrapolation of the board's clock past its last report (us): a host that hears
/// nothing for longer (a stalled link, a host descheduled) does not assume the board raced on.
pub const MAX_EXTRAPOLATION_US: u64 = 250_000;
/// Most ticks of lead: three quarters of the board's setpoint queue
/// ([`SETPOINT_QUEUE_POINTS`]), so a batch always fits.
pub const LEAD_MAX_TICKS: u32 = (SETPOINT_QUEUE_POINTS * 3 / 4) as u32;
/// Shortest watchdog (ms of board time): the hold after a host vanished on a fast link.
pub const WATCHDOG_MIN_MS: u16 = 100;
/// Longest watchdog (ms of board time).
pub const WATCHDOG_MAX_MS: u16 = 2_000;

/// Round-trip and clock estimates of one session.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkTiming {
    srtt_us: Option<f64>,
    rttvar_us: f64,
    samples: u32,
    tick_hz: u32,
    clock_anchor: Option<(u64, u64)>,
    ticks_per_host_s: Option<f64>,
}

impl LinkTiming {
    /// No samples yet, for a board whose nominal clock is `tick_hz`.
    pub fn new(tick_hz: u32) -> Self {
        Self {
            srtt_us: None,
            rttvar_us: 0.0,
            samples: 0,
            tick_hz: tick_hz.max(1),
            clock_anchor: None,
            ticks_per_host_s: None,
        }
    }

    /// Sets the board's nominal clock (from its `HelloAck`).
    pub fn set_tick_hz(&mut self, tick_hz: u32) {
        self.tick_hz = tick_hz.max(1);
    }

    /// One round trip of `rtt_us` (us).
    pub fn rtt_sample(&mut self, rtt_us: u64) {
        let r = rtt_us as f64;
        match self.srtt_us {
            None => {
                self.srtt_us = Some(r);
                self.rttvar_us = r / 2.0;
            }
            Some(s) => {
                self.rttvar_us += ((r - s).abs() - self.rttvar_us) / 4.0;
                self.srtt_us = Some(s + (r - s) / 8.0);
            }
        }
        self.samples = self.samples.saturating_add(1);
    }

    /// The board reported tick `tick` (64-bit) when the host's clock read `host_us`.
    pub fn clock_sample(&mut self, host_us: u64, tick: u64) {
        let Some((a_us, a_tick)) = self.clock_anchor else {
            self.clock_anchor = Some((host_us, tick));
            return;
        };
        let span = host_us.saturating_sub(a_us);
        if span >= CLOCK_WINDOW_US && tick >= a_tick {
            let rate = (tick - a_tick) as f64 * 1e6 / span as f64;
            self.ticks_per_host_s = Some(rate);
            self.clock_anchor = Some((host_us, tick));
        }
    }

    /// Smoothed round trip (us), if measured.
    pub fn srtt_us(&self) -> Option<f64> {
        self.srtt_us
    }

    /// Round-trip variation (us).
    pub fn rttvar_us(&self) -> f64 {
        self.rttvar_us
    }

    /// Round trips sampled.
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// Whether the board's clock rate has been measured.
    pub fn clock_measured(&self) -> bool {
        self.ticks_per_host_s.is_some()
    }

    /// Board ticks per second of host time: measured, else the nominal rate.
    pub fn ticks_per_host_s(&self) -> f64 {
        self.ticks_per_host_s.unwrap_or(f64::from(self.tick_hz))
    }

    /// The retransmission timeout (us).
    pub fn rto_us(&self) -> u64 {
        match self.srtt_us {
            None => RTO_INITIAL_US,
            Some(s) => ((s + 4.0 * self.rttvar_us) as u64).clamp(RTO_MIN_US, RTO_MAX_US),
        }
    }

    /// The lead (ticks) for a host whose own scheduling may delay a batch by `margin_us`.
    pub fn lead_ticks(&self, margin_us: u64) -> u32 {
        self.lead_ticks_every(margin_us, 1)
    }

    /// [`Self::lead_ticks`] for a stream with a point every `every` ticks: the board's queue
    /// holds points, so the most lead is [`LEAD_MAX_TICKS`] points, `every` times the ticks.
    pub fn lead_ticks_every(&self, margin_us: u64, every: u32) -> u32 {
        let most = LEAD_MAX_TICKS.saturating_mul(every.max(1));
        let rtt = self.srtt_us.unwrap_or(0.0) + 4.0 * self.rttvar_us;
        let ticks = ((rtt + margin_us as f64) * 1e-6 * self.ticks_per_host_s()).ceil();
        if ticks.is_finite() {
            (ticks.clamp(0.0, f64::from(most)) as u32).max(LEAD_MIN_TICKS)
        } else {
            most
        }
    }

    /// The watchdog (ms of board time) for a host whose own scheduling may delay a batch by
    /// `margin_us` (see the module docs).
    pub fn watchdog_ms(&self, margin_us: u64) -> u16 {
        let host_us = self.rto_us() as f64
            + self.srtt_us.unwrap_or(0.0)
            + 4.0 * self.rttvar_us
            + margin_us as f64;
        let board_ms = (host_us * 1e-3 * self.ticks_per_host_s() / f64::from(self.tick_hz)).ceil();
        if board_ms.is_finite() {
            (board_ms.max(0.0).min(f64::from(WATCHDOG_MAX_MS)) as u16).max(WATCHDOG_MIN_MS)
        } else {
            WATCHDOG_MAX_MS
        }
    }

    /// The board tick the host expects the board to be at, at host time `host_us`, from the
    /// last tick heard `tick` at `heard_us`: `tick + (host_us - heard_us) * rate + srtt / 2 *
    /// rate` (the report was half a round trip old when it arrived), the age capped at
    /// [`MAX_EXTRAPOLATION_US`].
    pub fn board_now(&self, tick: u64, heard_us: u64, host_us: u64) -> u64 {
        let age_us = host_us.saturating_sub(heard_us).min(MAX_EXTRAPOLATION_US);
        let age_s = (age_us as f64 + self.srtt_us.unwrap_or(0.0) / 2.0) * 1e-6;
        let ahead = (age_s * self.ticks_per_host_s()).max(0.0);
        tick.saturating_add(ahead as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rtt_follows_rfc_6298() {
        let mut l = LinkTiming::new(1000);
        assert_eq!(l.rto_us(), RTO_INITIAL_US);
        l.rtt_sample(10_000);
        assert_eq!(l.srtt_us(), Some(10_000.0));
        assert_eq!(l.rttvar_us(), 5_000.0);
        assert_eq!(l.rto_us(), 30_000);
        l.rtt_sample(18_000);
        // rttvar = 5000 + (8000 - 5000) / 4, srtt = 10000 + 8000 / 8.
        assert_eq!(l.rttvar_us(), 5_750.0);
        assert_eq!(l.srtt_us(), Some(11_000.0));
        assert_eq!(l.rto_us(), 34_000);
        // A steady link converges: the variation decays, the timeout falls to its floor.
        for _ in 0..200 {
            l.rtt_sample(1_000);
        }
        assert!((l.srtt_us().unwrap() - 1_000.0).abs() < 1.0);
        assert_eq!(l.rto_us(), RTO_MIN_US);
    }

    #[test]
    fn lead_scales_with_the_round_trip_and_the_board_clock() {
        let mut l = LinkTiming::new(1000);
        // 200 ms round trip, real-time board: about 200 ticks plus 4 variations.
        for _ in 0..100 {
            l.rtt_sample(200_000);
        }
        let real_time = l.lead_ticks(0);
        assert!((200..=210).contains(&real_time), "{real_time}");
        // The same link to a board 3x faster than real time: three times the ticks.
        l.clock_sample(0, 0);
        l.clock_sample(1_000_000, 3_000);
        assert!((l.ticks_per_host_s() - 3000.0).abs() < 1e-9);
        let fast = l.lead_ticks(0);
        assert!(fast.abs_diff(3 * real_time) <= 3, "{fast} vs {real_time}");
        // Clamped to what the queue holds, and never below the floor.
        l.clock_sample(2_000_000, 1_000_000);
        assert_eq!(l.lead_ticks(0), LEAD_MAX_TICKS);
        // With a point every 4 ticks the queue's points cover four times the ticks.
        assert_eq!(l.lead_ticks_every(0, 4), 4 * LEAD_MAX_TICKS);
        assert_eq!(LinkTiming::new(1000).lead_ticks(0), LEAD_MIN_TICKS);
    }

    #[test]
    fn watchdog_outlasts_a_retransmission_on_the_board_clock() {
        let mut l = LinkTiming::new(1000);
        // A fast link to a real-time board: the floor.
        for _ in 0..100 {
            l.rtt_sample(500);
        }
        assert_eq!(l.watchdog_ms(0), WATCHDOG_MIN_MS);
        // 50 ms of scheduling margin: rto 20 ms + 0.5 ms + 50 ms, about 71 ms: still the floor;
        // 150 ms: 171 ms.
        assert_eq!(l.watchdog_ms(150_000), 171);
        // The same host to a board 5x faster than real time: five times the board's ms.
        l.clock_sample(0, 0);
        l.clock_sample(1_000_000, 5_000);
        assert_eq!(l.watchdog_ms(150_000), 853);
        // Clamped: a board far faster than the host keeps a bounded hold time.
        l.clock_sample(2_000_000, 1_000_000);
        assert_eq!(l.watchdog_ms(150_000), WATCHDOG_MAX_MS);
        // Before any round trip, the handshake's timeout: 200 ms on a real-time board.
        assert_eq!(LinkTiming::new(1000).watchdog_ms(0), 200);
    }

    #[test]
    fn board_now_extrapolates_from_the_last_report() {
        let mut l = LinkTiming::new(1000);
        l.rtt_sample(20_000);
        // Heard tick 500 at 1.000 s; at 1.050 s the board is ~50 + 10 ticks further.
        assert_eq!(l.board_now(500, 1_000_000, 1_050_000), 560);
        // Silent for 10 s: no more than the cap is assumed.
        assert_eq!(l.board_now(500, 1_000_000, 11_000_000), 500 + 250 + 10);
    }
}
