//! The 6-DoF electromagnetic tracker at the tip (NDI Aurora-like): a separate device that
//! samples the true tip pose at a fixed rate and adds noise.
//!
//! Noise model: the position error is isotropic Gaussian with per-axis standard deviation
//! `sigma_p = rms_p / sqrt(3)`, so its 3-D RMS is `rms_p`; the orientation error is the
//! rotation `exp(e)` with `e` isotropic Gaussian of per-axis `sigma_r = rms_r / sqrt(3)`, so
//! the RMS of the error's rotation angle `|e|` is `rms_r`. The measured orientation is
//! `exp(e) * q_true`. Positions are in the frame at the base of the bending section (z along
//! the straight section), as [`super::catheter::Bending::tip_pose`] gives them.

use std::collections::VecDeque;

use super::catheter::TipPose;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

/// One tracker measurement: the tracker's wire type, defined once in the protocol.
pub use zeroslack_core::protocol::TrackerSample;

/// Samples kept for the caller at most; older ones are dropped (and counted).
pub const QUEUE_CAPACITY: usize = 1024;

/// The tracker's state: schedule, noise generator and undelivered samples.
#[derive(Debug, Clone)]
pub struct Tracker {
    period: f64,
    next_due: f64,
    seq: u64,
    sigma_p: f64,
    sigma_r: f64,
    rng: Xoshiro256PlusPlus,
    queue: VecDeque<(TrackerSample, TipPose)>,
    dropped: u64,
}

impl Tracker {
    /// A tracker at `rate_hz` with 3-D position RMS `position_rms` (m) and orientation RMS
    /// `orientation_rms` (rad), seeded with `seed`. The first sample is taken at time 0.
    pub fn new(rate_hz: f64, position_rms: f64, orientation_rms: f64, seed: u64) -> Self {
        let k = 1.0 / 3.0_f64.sqrt();
        Self {
            period: 1.0 / rate_hz,
            next_due: 0.0,
            seq: 0,
            sigma_p: position_rms * k,
            sigma_r: orientation_rms * k,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            queue: VecDeque::with_capacity(64),
            dropped: 0,
        }
    }

    /// Time (s) the next sample is due.
    pub fn next_due(&self) -> f64 {
        self.next_due
    }

    /// Samples dropped because the caller did not collect them.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Takes a sample of `truth` at time `t` (s) if one is due.
    pub fn observe(&mut self, t: f64, truth: &TipPose) {
        if t + 1e-12 < self.next_due {
            return;
        }
        self.next_due += self.period;
        if self.next_due <= t {
            // Fell behind (a long step): resynchronise rather than burst.
            self.next_due = t + self.period;
        }
        let mut n = || -> f64 { self.rng.sample(StandardNormal) };
        let p = truth.position;
        let position_m = [
            p[0] + self.sigma_p * n(),
            p[1] + self.sigma_p * n(),
            p[2] + self.sigma_p * n(),
        ];
        let e = [self.sigma_r * n(), self.sigma_r * n(), self.sigma_r * n()];
        let quaternion = quat_mul(quat_exp(e), truth.quaternion);
        let sample = TrackerSample {
            seq: self.seq,
            time_s: t,
            position_m,
            quaternion,
        };
        self.seq += 1;
        if self.queue.len() >= QUEUE_CAPACITY {
            self.queue.pop_front();
            self.dropped += 1;
        }
        self.queue.push_back((sample, *truth));
    }

    /// The oldest undelivered sample with the true pose it measured.
    pub fn pop(&mut self) -> Option<(TrackerSample, TipPose)> {
        self.queue.pop_front()
    }
}

/// Unit quaternion `[w, x, y, z]` of the rotation vector `e` (rad).
pub fn quat_exp(e: [f64; 3]) -> [f64; 4] {
    let angle = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    let half = 0.5 * angle;
    // sin(angle/2) / angle, with its series near 0.
    let s = if angle < 1e-6 {
        0.5 - angle * angle / 48.0
    } else {
        half.sin() / angle
    };
    [half.cos(), e[0] * s, e[1] * s, e[2] * s]
}

/// Hamilton product `a * b` of quaternions `[w, x, y, z]`.
pub fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [aw, ax, ay, az] = a;
    let [bw, bx, by, bz] = b;
    [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]
}

/// Rotation angle (rad, in [0, pi]) between two unit quaternions.
pub fn quat_angle(a: [f64; 4], b: [f64; 4]) -> f64 {
    let d = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]).abs();
    2.0 * d.min(1.0).acos()
}
