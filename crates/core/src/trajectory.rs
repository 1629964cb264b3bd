//! Bending-angle trajectories `[ap, rl]` (rad) over time (s).
//!
//! - [`Sinusoid`]: the paper's validation target on one axis, with an eased start and end so no
//!   motor sees a step in position, velocity or acceleration;
//! - [`MinJerk`]: rest-to-rest minimum-jerk segments through waypoints (Flash and Hogan's
//!   quintic `10 s^3 - 15 s^4 + 6 s^5`).

use crate::geometry::Axis;
use crate::num::all_finite;

/// A bending-angle target over time.
pub trait Trajectory {
    /// Target `[ap, rl]` (rad) at time `t` (s); held at the ends outside `[0, duration]`.
    fn sample(&self, t: f64) -> [f64; 2];
    /// Length (s).
    fn duration(&self) -> f64;
}

/// Why a trajectory was refused; names the field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrajectoryError {
    /// A value is NaN or infinite.
    NonFinite(&'static str),
    /// A value that must be > 0 (or >= 0) is not.
    NotPositive(&'static str),
    /// Waypoint times are not strictly increasing (index of the first offending waypoint).
    NotIncreasing(usize),
    /// Fewer than one waypoint.
    Empty,
}

impl core::fmt::Display for TrajectoryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite(k) => write!(f, "`{k}` must be finite"),
            Self::NotPositive(k) => write!(f, "`{k}` must be positive"),
            Self::NotIncreasing(i) => write!(f, "waypoint {i}: time must increase"),
            Self::Empty => write!(f, "a trajectory needs at least one waypoint"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for TrajectoryError {}

/// The quintic smoothstep `10 s^3 - 15 s^4 + 6 s^5` on `s` clamped to [0, 1]: zero velocity
/// and acceleration at both ends.
pub fn smoothstep5(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
}

/// `offset + A e(t) sin(2 pi (t - ease) / period)` on one axis; the envelope `e` rises from 0
/// to 1 during the first `ease` seconds and falls back during the last, so the trajectory
/// starts and ends at `offset` at rest. The `cycles` full-amplitude cycles run from `ease` to
/// `ease + cycles * period`: that is the window to evaluate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sinusoid {
    axis: Axis,
    amplitude: f64,
    period: f64,
    cycles: f64,
    offset: f64,
    ease: f64,
}

impl Sinusoid {
    /// Validates and builds: `amplitude` (rad) finite, `period` (s) > 0, `cycles` > 0,
    /// `offset` (rad) finite, `ease` (s) >= 0.
    pub fn new(
        axis: Axis,
        amplitude: f64,
        period: f64,
        cycles: f64,
        offset: f64,
        ease: f64,
    ) -> Result<Self, TrajectoryError> {
        for (name, v) in [
            ("amplitude", amplitude),
            ("period", period),
            ("cycles", cycles),
            ("offset", offset),
            ("ease", ease),
        ] {
            if !v.is_finite() {
                return Err(TrajectoryError::NonFinite(name));
            }
        }
        if period <= 0.0 {
            return Err(TrajectoryError::NotPositive("period"));
        }
        if cycles <= 0.0 {
            return Err(TrajectoryError::NotPositive("cycles"));
        }
        if ease < 0.0 {
            return Err(TrajectoryError::NotPositive("ease"));
        }
        Ok(Self {
            axis,
            amplitude,
            period,
            cycles,
            offset,
            ease,
        })
    }

    /// The axis the sinusoid moves.
    pub fn axis(&self) -> Axis {
        self.axis
    }

    /// Start and end (s) of the full-amplitude cycles.
    pub fn window(&self) -> (f64, f64) {
        (self.ease, self.ease + self.cycles * self.period)
    }

    /// Largest absolute angle (rad) the trajectory reaches.
    pub fn peak(&self) -> f64 {
        self.offset.abs() + self.amplitude.abs()
    }
}

impl Trajectory for Sinusoid {
    fn sample(&self, t: f64) -> [f64; 2] {
        let (start, end) = self.window();
        let envelope = if self.ease > 0.0 {
            smoothstep5(t / self.ease).min(smoothstep5((end + self.ease - t) / self.ease))
        } else if (0.0..=end).contains(&t) {
            1.0
        } else {
            0.0
        };
        let phase = 2.0 * core::f64::consts::PI * (t - start) / self.period;
        let v = self.offset + self.amplitude * envelope * libm::sin(phase);
        let mut out = [0.0; 2];
        if let Some(slot) = out.get_mut(self.axis.index()) {
            *slot = v;
        }
        out
    }

    fn duration(&self) -> f64 {
        self.window().1 + self.ease
    }
}

/// A waypoint: time (s) and target `[ap, rl]` (rad).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Waypoint {
    /// Time (s) from the start of the trajectory.
    pub t: f64,
    /// Target `[ap, rl]` (rad).
    pub angles: [f64; 2],
}

/// Minimum-jerk rest-to-rest segments through borrowed waypoints (no heap).
#[derive(Debug, Clone, Copy)]
pub struct MinJerk<'a> {
    points: &'a [Waypoint],
}

impl<'a> MinJerk<'a> {
    /// Validates the waypoints: at least one, finite, times strictly increasing.
    pub fn new(points: &'a [Waypoint]) -> Result<Self, TrajectoryError> {
        if points.is_empty() {
            return Err(TrajectoryError::Empty);
        }
        let mut prev = f64::NEG_INFINITY;
        for (i, p) in points.iter().enumerate() {
            if !all_finite(&[p.t, p.angles[0], p.angles[1]]) {
                return Err(TrajectoryError::NonFinite("waypoint"));
            }
            if p.t <= prev {
                return Err(TrajectoryError::NotIncreasing(i));
            }
            prev = p.t;
        }
        Ok(Self { points })
    }
}

impl Trajectory for MinJerk<'_> {
    fn sample(&self, t: f64) -> [f64; 2] {
        let (Some(first), Some(last)) = (self.points.first(), self.points.last()) else {
            return [0.0; 2];
        };
        if t <= first.t {
            return first.angles;
        }
        if t >= last.t {
            return last.angles;
        }
        // The segment [a, b] with a.t <= t < b.t; waypoints are few, a linear scan is enough.
        for pair in self.points.windows(2) {
            if let [a, b] = pair
                && t < b.t
            {
                let s = smoothstep5((t - a.t) / (b.t - a.t));
                return [
                    a.angles[0] + (b.angles[0] - a.angles[0]) * s,
                    a.angles[1] + (b.angles[1] - a.angles[1]) * s,
                ];
            }
        }
        last.angles
    }

    fn duration(&self) -> f64 {
        match (self.points.first(), self.points.last()) {
            (Some(a), Some(b)) => b.t - a.t,
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sinusoid_starts_and_ends_at_rest() {
        let s = Sinusoid::new(Axis::Ap, 1.0, 10.0, 2.0, 0.1, 2.5).unwrap();
        assert_eq!(s.duration(), 25.0);
        let dt = 1e-4;
        for t in [0.0, s.duration()] {
            let x0 = s.sample(t)[0];
            assert!((x0 - 0.1).abs() < 1e-12);
            // velocity and acceleration vanish at the ends (finite differences).
            let v = (s.sample(t + dt)[0] - s.sample(t - dt)[0]) / (2.0 * dt);
            assert!(v.abs() < 1e-6, "velocity {v} at {t}");
        }
        assert_eq!(s.sample(5.0)[1], 0.0);
        // Full amplitude inside the window.
        let (a, _) = s.window();
        assert!((s.sample(a + 2.5)[0] - 1.1).abs() < 1e-12);
    }

    #[test]
    fn sinusoid_velocity_is_continuous() {
        let s = Sinusoid::new(Axis::Rl, 0.5, 4.0, 1.0, 0.0, 1.0).unwrap();
        let dt = 1e-3;
        let mut prev_v = 0.0;
        let mut t = 0.0;
        while t < s.duration() {
            let v = (s.sample(t + dt)[1] - s.sample(t)[1]) / dt;
            assert!((v - prev_v).abs() < 0.01, "velocity jump at {t}");
            prev_v = v;
            t += dt;
        }
    }

    #[test]
    fn min_jerk_passes_through_waypoints_at_rest() {
        let pts = [
            Waypoint {
                t: 0.0,
                angles: [0.0, 0.0],
            },
            Waypoint {
                t: 1.0,
                angles: [1.0, -0.5],
            },
            Waypoint {
                t: 3.0,
                angles: [0.0, 0.5],
            },
        ];
        let mj = MinJerk::new(&pts).unwrap();
        assert_eq!(mj.sample(1.0), [1.0, -0.5]);
        assert_eq!(mj.sample(-1.0), [0.0, 0.0]);
        assert_eq!(mj.sample(9.0), [0.0, 0.5]);
        let mid = mj.sample(0.5);
        assert!((mid[0] - 0.5).abs() < 1e-15);
        let dt = 1e-5;
        let v = (mj.sample(1.0 + dt)[0] - mj.sample(1.0 - dt)[0]) / (2.0 * dt);
        assert!(v.abs() < 1e-6);
    }

    #[test]
    fn bad_trajectories_are_named() {
        assert_eq!(
            Sinusoid::new(Axis::Ap, 1.0, 0.0, 1.0, 0.0, 0.0),
            Err(TrajectoryError::NotPositive("period"))
        );
        assert_eq!(
            Sinusoid::new(Axis::Ap, f64::NAN, 1.0, 1.0, 0.0, 0.0),
            Err(TrajectoryError::NonFinite("amplitude"))
        );
        let pts = [
            Waypoint {
                t: 0.0,
                angles: [0.0, 0.0],
            },
            Waypoint {
                t: 0.0,
                angles: [1.0, 0.0],
            },
        ];
        assert_eq!(
            MinJerk::new(&pts).err(),
            Some(TrajectoryError::NotIncreasing(1))
        );
        assert_eq!(MinJerk::new(&[]).err(), Some(TrajectoryError::Empty));
    }
}
