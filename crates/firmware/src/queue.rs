//! The board's setpoint queue: time-stamped bending-angle targets, interpolated linearly at
//! every tick.

use heapless::Deque;
use zeroslack_core::protocol::TrajPoint;

/// Points the queue holds, as the protocol states them.
pub const QUEUE_CAPACITY: usize = zeroslack_core::protocol::SETPOINT_QUEUE_POINTS;

/// What the queue yields at a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sample {
    /// The interpolated target `[ap, rl]` (rad).
    Target([f64; 2]),
    /// The queue ran dry: the last target (rad) has passed and nothing follows it.
    Drained([f64; 2]),
}

/// Setpoint queue with the point the interpolation starts from.
#[derive(Debug, Clone)]
pub struct SetpointQueue {
    points: Deque<TrajPoint, QUEUE_CAPACITY>,
    /// The point before the front: `(tick, [ap, rl] rad)`.
    from: (u32, [f64; 2]),
    /// Points at the back not yet checked for a feasible tension allocation (the board
    /// checks a few per tick, oldest first).
    unchecked: usize,
}

/// Wrapping tick order: `a` is before `b`.
pub fn tick_before(a: u32, b: u32) -> bool {
    let d = b.wrapping_sub(a);
    d != 0 && d < 0x8000_0000
}

impl SetpointQueue {
    /// An empty queue resting at `angles` (rad) from `tick`.
    pub fn new(tick: u32, angles: [f64; 2]) -> Self {
        Self {
            points: Deque::new(),
            from: (tick, angles),
            unchecked: 0,
        }
    }

    /// The points waiting, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &TrajPoint> {
        self.points.iter()
    }

    /// Points waiting.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether no point waits.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Room for this many more points.
    pub fn room(&self) -> usize {
        QUEUE_CAPACITY - self.points.len()
    }

    /// Tick of the last queued point, or of the interpolation start when empty.
    pub fn last_tick(&self) -> u32 {
        self.points.back().map_or(self.from.0, |p| p.tick)
    }

    /// Forgets every point and rests at `angles` from `tick`.
    pub fn clear(&mut self, tick: u32, angles: [f64; 2]) {
        self.points.clear();
        self.from = (tick, angles);
        self.unchecked = 0;
    }

    /// The oldest point not yet checked for a feasible allocation, if any.
    pub fn next_unchecked(&self) -> Option<&TrajPoint> {
        let i = self.points.len().checked_sub(self.unchecked)?;
        let (front, back) = self.points.as_slices();
        match i.checked_sub(front.len()) {
            None => front.get(i),
            Some(j) => back.get(j),
        }
    }

    /// Marks [`Self::next_unchecked`] as checked.
    pub fn mark_checked(&mut self) {
        self.unchecked = self.unchecked.saturating_sub(1);
    }

    /// Points waiting that have not been checked for a feasible allocation.
    pub fn unchecked(&self) -> usize {
        self.unchecked
    }

    /// Appends points already checked to be in time order after [`Self::last_tick`]; returns
    /// false (and appends nothing) if they do not fit.
    pub fn extend(&mut self, points: &[TrajPoint]) -> bool {
        if points.len() > self.room() {
            return false;
        }
        for p in points {
            if self.points.push_back(*p).is_err() {
                return false;
            }
            self.unchecked += 1;
        }
        true
    }

    /// The target at `now`: pops the points whose time has come and interpolates linearly
    /// between the last passed point and the next one.
    pub fn sample(&mut self, now: u32) -> Sample {
        while let Some(front) = self.points.front() {
            if tick_before(now, front.tick) {
                let (t0, a0) = self.from;
                let span = front.tick.wrapping_sub(t0) as f64;
                let s = if span > 0.0 {
                    (now.wrapping_sub(t0) as f64 / span).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                let a1 = [f64::from(front.ap_rad), f64::from(front.rl_rad)];
                return Sample::Target([a0[0] + (a1[0] - a0[0]) * s, a0[1] + (a1[1] - a0[1]) * s]);
            }
            let p = *front;
            self.points.pop_front();
            self.unchecked = self.unchecked.min(self.points.len());
            self.from = (p.tick, [f64::from(p.ap_rad), f64::from(p.rl_rad)]);
        }
        if now == self.from.0 {
            Sample::Target(self.from.1)
        } else {
            Sample::Drained(self.from.1)
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn pt(tick: u32, ap: f32) -> TrajPoint {
        TrajPoint {
            tick,
            ap_rad: ap,
            rl_rad: 0.0,
        }
    }

    #[test]
    fn interpolates_and_drains() {
        let mut q = SetpointQueue::new(0, [0.0, 0.0]);
        assert!(q.extend(&[pt(10, 1.0), pt(20, 0.0)]));
        assert_eq!(q.sample(5), Sample::Target([0.5, 0.0]));
        assert_eq!(q.sample(10), Sample::Target([1.0, 0.0]));
        assert_eq!(q.sample(15), Sample::Target([0.5, 0.0]));
        assert_eq!(q.sample(20), Sample::Target([0.0, 0.0]));
        assert_eq!(q.sample(21), Sample::Drained([0.0, 0.0]));
    }

    #[test]
    fn points_are_checked_oldest_first_and_passed_points_need_no_check() {
        let mut q = SetpointQueue::new(0, [0.0, 0.0]);
        assert!(q.extend(&[pt(10, 1.0), pt(20, 2.0), pt(30, 3.0)]));
        assert_eq!(q.unchecked(), 3);
        assert_eq!(q.next_unchecked().map(|p| p.tick), Some(10));
        q.mark_checked();
        assert_eq!(q.next_unchecked().map(|p| p.tick), Some(20));
        // Past tick 20 the points at 10 and 20 have left; the one at 30 is still unchecked.
        q.sample(25);
        assert_eq!(q.unchecked(), 1);
        assert_eq!(q.next_unchecked().map(|p| p.tick), Some(30));
        assert!(q.extend(&[pt(40, 4.0)]));
        q.mark_checked();
        assert_eq!(q.next_unchecked().map(|p| p.tick), Some(40));
        q.mark_checked();
        assert_eq!(q.next_unchecked(), None);
        q.clear(50, [0.0; 2]);
        assert_eq!(q.unchecked(), 0);
    }

    #[test]
    fn wraps_around_the_tick_counter() {
        let start = u32::MAX - 4;
        let mut q = SetpointQueue::new(start, [0.0, 0.0]);
        assert!(q.extend(&[pt(start.wrapping_add(10), 1.0)]));
        assert_eq!(q.sample(start.wrapping_add(5)), Sample::Target([0.5, 0.0]));
        assert!(tick_before(u32::MAX, 3));
    }

    /// Largest |linear interpolation - sinusoid| (rad) over two periods of `a sin(w t)`, the
    /// points every `every` ticks at 1 kHz.
    fn sinusoid_error(a: f64, period_s: f64, every: u32) -> f64 {
        let w = 2.0 * core::f64::consts::PI / period_s;
        let target = |tick: u32| a * (w * f64::from(tick) * 1e-3).sin();
        let end = (2.0 * period_s * 1000.0) as u32;
        let mut q = SetpointQueue::new(0, [0.0, 0.0]);
        let mut worst = 0.0f64;
        let mut next = every;
        for now in 1..=end {
            while q.room() > 0 && next <= end + every && q.len() < 8 {
                assert!(q.extend(&[pt(next, target(next) as f32)]));
                next += every;
            }
            let sample = q.sample(now);
            assert!(matches!(sample, Sample::Target(_)), "drained at {now}");
            let (Sample::Target([ap, _]) | Sample::Drained([ap, _])) = sample;
            worst = worst.max((ap - target(now)).abs());
        }
        worst
    }

    #[test]
    fn sparse_points_of_a_sinusoid_are_off_by_the_chord_error() {
        // The chord of a curve of curvature a w^2 over a span h sits at most a w^2 h^2 / 8
        // from it; near the sinusoid's peaks that bound is reached.
        let (a, period_s) = (60f64.to_radians(), 8.0);
        let w = 2.0 * core::f64::consts::PI / period_s;
        for every in [5u32, 10, 20, 40] {
            let h = f64::from(every) * 1e-3;
            let bound = a * w * w * h * h / 8.0;
            let err = sinusoid_error(a, period_s, every);
            // f32 points add up to half an ulp of the amplitude.
            let ulp = f64::from(f32::EPSILON) * a;
            assert!(err <= bound + ulp, "every {every}: {err} > {bound}");
            assert!(err >= 0.95 * bound, "every {every}: {err} << {bound}");
        }
    }

    #[test]
    fn refuses_what_does_not_fit() {
        let mut q = SetpointQueue::new(0, [0.0, 0.0]);
        let many: [TrajPoint; QUEUE_CAPACITY + 1] = core::array::from_fn(|i| pt(i as u32 + 1, 0.0));
        assert!(!q.extend(&many));
        assert!(q.is_empty());
    }
}
