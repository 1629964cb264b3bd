//! How far the standalone board's ticks run behind their wall-clock schedule.
//!
//! Tick `n` is due `(n + 1) / (tick_hz * speed)` seconds of wall time after the server
//! started; its lag is how much later it actually runs. A tick more than [`LATE_BOUND`] late
//! counts as late ([`Pacing::late_ticks`]), and the worst lag is kept
//! ([`Pacing::max_lag_us`]). A board too slow for its speed falls behind without bound, and
//! the host's timing (its 100 ms scheduling margin, the watchdog) no longer holds: the
//! board reports both figures in its status, and its log says when it falls behind.

use std::time::{Duration, Instant};

use zeroslack_core::protocol::Pacing;

/// A tick that runs more than this after it was due counts as late: ten ticks at real time,
/// a tenth of the host's scheduling margin for a remote board.
pub const LATE_BOUND: Duration = Duration::from_millis(10);

/// Least wall time between two lines of the board's log about lag.
pub const LOG_EVERY: Duration = Duration::from_secs(5);

/// Counts late ticks and keeps the worst lag.
#[derive(Debug, Clone, Default)]
pub struct LagMeter {
    pacing: Pacing,
    /// Late ticks when the log last said so.
    logged_late: u32,
    last_log: Option<Instant>,
}

impl LagMeter {
    /// A tick ran `lag` after it was due.
    pub fn record(&mut self, lag: Duration) {
        let us = u32::try_from(lag.as_micros()).unwrap_or(u32::MAX);
        self.pacing.max_lag_us = self.pacing.max_lag_us.max(us);
        if lag > LATE_BOUND {
            self.pacing.late_ticks = self.pacing.late_ticks.saturating_add(1);
        }
    }

    /// The figures so far.
    pub fn pacing(&self) -> Pacing {
        self.pacing
    }

    /// A line for the board's log when ticks ran late since the last line, at most one
    /// every [`LOG_EVERY`] (`now` is the wall clock).
    pub fn log_line(&mut self, now: Instant) -> Option<String> {
        if self.pacing.late_ticks == self.logged_late {
            return None;
        }
        if self
            .last_log
            .is_some_and(|t| now.saturating_duration_since(t) < LOG_EVERY)
        {
            return None;
        }
        self.last_log = Some(now);
        self.logged_late = self.pacing.late_ticks;
        Some(describe(&self.pacing))
    }
}

/// The figures as a sentence of the board's log.
pub fn describe(p: &Pacing) -> String {
    format!(
        "behind its clock: {} tick(s) ran more than {} ms late so far, the worst {:.1} ms; \
         the machine cannot keep this speed (lower --speed)",
        p.late_ticks,
        LATE_BOUND.as_millis(),
        f64::from(p.max_lag_us) / 1e3
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_only_ticks_past_the_bound_and_keeps_the_worst() {
        let mut m = LagMeter::default();
        m.record(Duration::ZERO);
        m.record(LATE_BOUND);
        assert_eq!(m.pacing().late_ticks, 0, "the bound itself is on time");
        m.record(LATE_BOUND + Duration::from_micros(1));
        m.record(Duration::from_millis(250));
        m.record(Duration::from_millis(20));
        assert_eq!(
            m.pacing(),
            Pacing {
                late_ticks: 3,
                max_lag_us: 250_000
            }
        );
    }

    #[test]
    fn saturates_instead_of_wrapping() {
        let mut m = LagMeter::default();
        m.record(Duration::from_secs(10_000));
        assert_eq!(m.pacing().max_lag_us, u32::MAX);
        m.pacing.late_ticks = u32::MAX;
        m.record(Duration::from_secs(1));
        assert_eq!(m.pacing().late_ticks, u32::MAX);
    }

    #[test]
    fn logs_once_per_interval_and_only_news() {
        let mut m = LagMeter::default();
        let t0 = Instant::now();
        assert_eq!(m.log_line(t0), None, "nothing late, nothing to say");
        m.record(Duration::from_millis(30));
        let line = m.log_line(t0).unwrap_or_default();
        assert!(
            line.contains("1 tick(s)") && line.contains("30.0 ms"),
            "a first late tick is logged at once: {line:?}"
        );
        m.record(Duration::from_millis(30));
        assert_eq!(m.log_line(t0 + Duration::from_secs(1)), None, "too soon");
        assert!(m.log_line(t0 + LOG_EVERY).is_some());
        assert_eq!(m.log_line(t0 + 3 * LOG_EVERY), None, "no new late tick");
    }
}
