//! Board time on the host: the board counts ticks in a `u32` that wraps (after 49.7 days at
//! 1 kHz); the host extends it to 64 bits and turns it into MCAP log time (ns).

/// Extends a wrapping `u32` tick counter to a monotonic `u64`.
///
/// Each new tick is placed at the 64-bit value nearest to the previous one, i.e. the step
/// `tick - last` is read as a signed 32-bit difference. So forward wraps are followed, and a
/// tick that comes slightly late (a telemetry frame overtaken by a newer one) maps to its true,
/// earlier time instead of jumping forward by 2^32. Consecutive ticks given to `extend` must be
/// less than 2^31 ticks apart (24.8 days at 1 kHz), which any live link satisfies.
///
/// The first tick seen is taken as is (no wrap before it).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TickExtender {
    /// The last extended tick, `None` before the first call.
    last: Option<u64>,
}

impl TickExtender {
    /// An extender that has seen no tick yet.
    pub const fn new() -> Self {
        Self { last: None }
    }

    /// The 64-bit tick for the board's `tick`. Never fails: a step backward past 0 (only
    /// possible when the very first ticks arrive out of order) saturates at 0.
    pub fn extend(&mut self, tick: u32) -> u64 {
        let ext = match self.last {
            None => u64::from(tick),
            Some(last) => {
                // Low 32 bits of `last` are the previous board tick.
                let step = tick.wrapping_sub(last as u32) as i32;
                if step >= 0 {
                    last.saturating_add(step.unsigned_abs().into())
                } else {
                    last.saturating_sub(step.unsigned_abs().into())
                }
            }
        };
        // Only move the reference forward, so one late tick cannot drag later ones back.
        if self.last.is_none_or(|last| ext > last) {
            self.last = Some(ext);
        }
        ext
    }

    /// The latest (largest) extended tick so far.
    pub fn latest(&self) -> Option<u64> {
        self.last
    }
}

/// The board's clock seen from the host: a [`TickExtender`] and the tick rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoardClock {
    extender: TickExtender,
    tick_hz: u32,
}

impl BoardClock {
    /// A clock ticking at `tick_hz` ticks per second (the board's `HelloAck` reports it; the
    /// paper's board runs at 1000). `None` for 0.
    pub fn new(tick_hz: u32) -> Option<Self> {
        (tick_hz > 0).then_some(Self {
            extender: TickExtender::new(),
            tick_hz,
        })
    }

    /// Ticks per second.
    pub fn tick_hz(&self) -> u32 {
        self.tick_hz
    }

    /// Extends `tick` and converts it to log time: `ns = ext * 1e9 / tick_hz`, exact for
    /// `tick_hz` dividing 1e9, else rounded down.
    pub fn log_time_ns(&mut self, tick: u32) -> u64 {
        let ext = self.extender.extend(tick);
        ticks_to_ns(ext, self.tick_hz)
    }
}

/// `ticks * 1e9 / tick_hz` (ns), rounded down, saturating at `u64::MAX`; 0 for `tick_hz = 0`.
pub fn ticks_to_ns(ticks: u64, tick_hz: u32) -> u64 {
    if tick_hz == 0 {
        return 0;
    }
    let ns = u128::from(ticks) * 1_000_000_000 / u128::from(tick_hz);
    u64::try_from(ns).unwrap_or(u64::MAX)
}

/// Log time (ns) as seconds.
pub fn ns_to_s(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// Seconds as log time (ns), rounded to the nearest ns; negative or NaN gives 0.
pub fn s_to_ns(s: f64) -> u64 {
    if s.is_nan() || s <= 0.0 {
        0
    } else {
        // `as` saturates at u64::MAX for large values.
        (s * 1e9).round() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_through_the_wrap() {
        let mut e = TickExtender::new();
        assert_eq!(e.extend(u32::MAX - 2), u64::from(u32::MAX - 2));
        assert_eq!(e.extend(u32::MAX), u64::from(u32::MAX));
        assert_eq!(e.extend(0), 1 << 32);
        assert_eq!(e.extend(5), (1 << 32) + 5);
        // Many wraps in big steps.
        let mut t: u64 = (1 << 32) + 5;
        for _ in 0..20 {
            t += 1 << 30;
            assert_eq!(e.extend(t as u32), t);
        }
    }

    #[test]
    fn late_ticks_map_to_their_past_time() {
        let mut e = TickExtender::new();
        e.extend(u32::MAX - 1);
        assert_eq!(e.extend(1), (1 << 32) + 1);
        // A frame from before the wrap arrives late.
        assert_eq!(e.extend(u32::MAX - 3), u64::from(u32::MAX - 3));
        // The reference did not move back.
        assert_eq!(e.latest(), Some((1 << 32) + 1));
        assert_eq!(e.extend(2), (1 << 32) + 2);
    }

    #[test]
    fn early_out_of_order_saturates_at_zero() {
        let mut e = TickExtender::new();
        e.extend(3);
        assert_eq!(e.extend(u32::MAX), 0);
        assert_eq!(e.extend(4), 4);
    }

    #[test]
    fn clock_converts_to_ns() {
        let mut c = BoardClock::new(1000).unwrap();
        assert_eq!(c.log_time_ns(1500), 1_500_000_000);
        assert_eq!(
            c.log_time_ns(u32::MAX / 2 + 1500),
            (u64::from(u32::MAX / 2) + 1500) * 1_000_000
        );
        assert_eq!(c.log_time_ns(0), (1u64 << 32) * 1_000_000);
        assert!(BoardClock::new(0).is_none());
        assert_eq!(ticks_to_ns(3, 3), 1_000_000_000);
        assert_eq!(ticks_to_ns(u64::MAX, 1), u64::MAX);
        assert_eq!(s_to_ns(1.5), 1_500_000_000);
        assert_eq!(s_to_ns(f64::NAN), 0);
        assert!((ns_to_s(2_500_000_000) - 2.5).abs() < 1e-12);
    }
}
