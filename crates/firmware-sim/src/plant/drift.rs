//! Slow drifts of a bench catheter: friction and bending stiffness change with time and use,
//! so repeated trials differ by more than the tracker's noise.
//!
//! Each drifting quantity is a multiplier `1 + sigma x(t)` with `x` a stationary-rate
//! Ornstein-Uhlenbeck process of unit variance and time constant `tau`, started at 0 (the
//! plant as assembled), sampled at knots `tau / 8` apart and interpolated linearly between
//! them; the samples come from a generator seeded with the plant file's seed, so a plant's
//! drift is a pure function of its time. Friction also grows with use: by `w` per metre that
//! the tendon has travelled at the spool (`1 + w travel`). Both multipliers are kept within
//! `[MIN_SCALE, MAX_SCALE]`.

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::config::TENDONS;
use super::lanes::Lanes;

/// Least multiplier a drift gives.
pub const MIN_SCALE: f64 = 0.5;
/// Largest multiplier a drift gives.
pub const MAX_SCALE: f64 = 1.5;

/// Processes: one friction multiplier per tendon, then the bending stiffness's.
const PROCESSES: usize = TENDONS + 1;

/// The drift processes and the travel each tendon has made.
#[derive(Debug, Clone, PartialEq)]
pub struct Drift {
    sigma_friction: f64,
    sigma_stiffness: f64,
    wear_per_m: f64,
    /// Knot spacing (s) and one-step correlation `exp(-spacing / tau)`.
    spacing: f64,
    rho: f64,
    rng: Xoshiro256PlusPlus,
    /// Knots `k` and `k + 1` of every process, with `k` the knot index.
    knot: u64,
    x0: [f64; PROCESSES],
    x1: [f64; PROCESSES],
    /// Travel of each tendon at the spool (m).
    travel: Lanes,
    last_u0: Lanes,
}

impl Drift {
    /// Drifts of relative RMS `sigma_friction` and `sigma_stiffness`, time constant `tau` (s,
    /// > 0), friction wear `wear_per_m` (1/m), seeded with `seed`.
    pub fn new(
        sigma_friction: f64,
        sigma_stiffness: f64,
        tau: f64,
        wear_per_m: f64,
        seed: u64,
    ) -> Self {
        let spacing = tau / 8.0;
        let mut d = Self {
            sigma_friction,
            sigma_stiffness,
            wear_per_m,
            spacing,
            rho: (-spacing / tau).exp(),
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            knot: 0,
            x0: [0.0; PROCESSES],
            x1: [0.0; PROCESSES],
            travel: Lanes::splat(0.0),
            last_u0: Lanes::splat(0.0),
        };
        d.x1 = d.next_knot(d.x0);
        d
    }

    /// Whether anything drifts at all.
    pub fn is_active(&self) -> bool {
        self.sigma_friction > 0.0 || self.sigma_stiffness > 0.0 || self.wear_per_m > 0.0
    }

    fn next_knot(&mut self, x: [f64; PROCESSES]) -> [f64; PROCESSES] {
        let s = (1.0 - self.rho * self.rho).sqrt();
        x.map(|v| {
            let e: f64 = self.rng.sample(StandardNormal);
            self.rho * v + s * e
        })
    }

    /// The processes at time `t` (s); `t` never decreases between calls.
    fn at(&mut self, t: f64) -> [f64; PROCESSES] {
        let k = (t / self.spacing).floor().max(0.0);
        // Time only moves forward; catch up knot by knot (a few per call at most).
        while (self.knot as f64) < k {
            self.x0 = self.x1;
            self.x1 = self.next_knot(self.x1);
            self.knot += 1;
        }
        let frac = (t / self.spacing - self.knot as f64).clamp(0.0, 1.0);
        std::array::from_fn(|i| {
            let (a, b) = (
                self.x0.get(i).copied().unwrap_or(0.0),
                self.x1.get(i).copied().unwrap_or(0.0),
            );
            a + (b - a) * frac
        })
    }

    /// Records the tendons' spool-end displacements `u0` (m) for the wear term.
    pub fn track(&mut self, u0: Lanes) {
        self.travel = self.travel + (u0 - self.last_u0).abs();
        self.last_u0 = u0;
    }

    /// Friction multipliers of the tendons and the bending stiffness multiplier at `t` (s).
    pub fn scales(&mut self, t: f64) -> (Lanes, f64) {
        let x = self.at(t);
        let friction = Lanes::new(std::array::from_fn(|i| {
            1.0 + self.sigma_friction * x.get(i).copied().unwrap_or(0.0)
        })) * (self.travel * self.wear_per_m + 1.0);
        let friction = friction
            .max(Lanes::splat(MIN_SCALE))
            .min(Lanes::splat(MAX_SCALE));
        let stiffness = 1.0 + self.sigma_stiffness * x.get(TENDONS).copied().unwrap_or(0.0);
        (friction, stiffness.clamp(MIN_SCALE, MAX_SCALE))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drift_is_seeded_starts_nominal_and_has_the_stated_spread() {
        let mut a = Drift::new(0.1, 0.05, 10.0, 0.0, 3);
        let mut b = Drift::new(0.1, 0.05, 10.0, 0.0, 3);
        assert_eq!(a.scales(0.0), (Lanes::splat(1.0), 1.0));
        let mut sum2 = 0.0;
        let n = 20_000;
        for k in 1..=n {
            let t = f64::from(k) * 0.5;
            let (fa, sa) = a.scales(t);
            assert_eq!((fa, sa), b.scales(t));
            sum2 += (sa - 1.0).powi(2);
        }
        // Interpolation between knots lowers the variance a little (by ~1/3 of a knot's
        // share): the RMS is close to, and below, the stated 5 %.
        let rms = (sum2 / f64::from(n)).sqrt();
        assert!((0.04..0.056).contains(&rms), "{rms}");
        let mut c = Drift::new(0.1, 0.05, 10.0, 0.0, 4);
        assert_ne!(
            c.scales(100.0),
            Drift::new(0.1, 0.05, 10.0, 0.0, 3).scales(100.0)
        );
    }

    #[test]
    fn friction_grows_with_use() {
        let mut d = Drift::new(0.0, 0.0, 10.0, 0.5, 1);
        d.track(Lanes::splat(0.0));
        for k in 0..1000 {
            d.track(Lanes::splat(if k % 2 == 0 { 1e-3 } else { 0.0 }));
        }
        let (f, _) = d.scales(1.0);
        assert!((f.to_array()[0] - 1.5).abs() < 1e-9, "{f:?}");
    }
}
