//! The routing of the catheter's proximal shaft: its curvature along its length, and how that
//! changes during a run (the catheter re-routed, as through a vessel or on a bench).
//!
//! The shaft runs from the handle (sheath coordinate `s = 0`) to the base of the bending
//! section (`s = L`). A routing is a list of pieces from the handle, each turning its
//! centreline by a constant curvature: a piece of length `l` that turns through `theta` toward
//! the direction `psi` of the cross-section (`psi = 0` toward +x, 90 deg toward +y) has the
//! curvature vector (the convention of eq 1: rotation rates about x and y)
//!
//! ```text
//! q = (theta / l) [-sin psi, cos psi]   (1/m),   |q| = theta / l
//! ```
//!
//! and the shaft past the last piece is straight. Two things follow for a tendon at offset
//! `(x_i, y_i)` from the shaft's axis, with moment arm `d_i = [-y_i, x_i]`:
//!
//! - its sheath presses on it with `T |q|` per metre (the capstan law's normal load), so a
//!   stretch of sheath wraps it through `phi = int |q| ds`;
//! - its path over a stretch of shaft is shorter than the axis by `delta_i = d_i . int q ds`
//!   (it runs on the inside of the bend where `d_i . q > 0`): bending the shaft pulls tendons
//!   on the inside and pays out those on the outside.
//!
//! A schedule lists routings with the plant time from which each holds; over `ramp_s` after
//! that time the shaft moves linearly from the previous routing to the new one (every
//! integral above is blended linearly, which is exact for pieces that keep their place and
//! change their bend).

use serde::{Deserialize, Serialize};

use super::config::TENDONS;
use super::lanes::Lanes;

/// Largest number of pieces in one routing.
pub const MAX_PIECES: usize = 64;

/// Largest number of routings in a schedule.
pub const MAX_ROUTINGS: usize = 64;

/// Tightest bend a piece may take: curvature at most this (1/m), a 5 mm radius (a 10 Fr shaft
/// kinks long before).
pub const MAX_CURVATURE_PER_M: f64 = 200.0;

/// One piece of shaft of constant curvature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Piece {
    /// Length along the shaft (mm).
    pub length_mm: f64,
    /// Angle the centreline turns through along the piece (deg, >= 0).
    pub bend_deg: f64,
    /// Direction it turns toward in the cross-section (deg from +x toward +y).
    #[serde(default)]
    pub toward_deg: f64,
}

/// The shaft's routing from a given plant time on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Routing {
    /// Plant time (s) from which this routing holds (the first routing: 0).
    pub at_s: f64,
    /// Time (s) over which the shaft moves from the previous routing into this one.
    #[serde(default)]
    pub ramp_s: f64,
    /// Pieces from the handle; the shaft past the last one is straight.
    pub pieces: Vec<Piece>,
}

/// A routing integrated over the tendons' segments and the friction elements of a sheath
/// discretised in `n` equal elements (see [`super::tendon`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Discretised {
    /// Wrap angle `int |q| ds` of each friction element (rad), proximal first (`n`).
    pub wrap: Vec<f64>,
    /// Path shortening `d_i . int q ds` of each tendon over the sheath part of each segment
    /// (m), proximal first (`n + 1`).
    pub shortening: Vec<Lanes>,
}

impl Discretised {
    /// The blend `(1 - t) self + t other` (`0 <= t <= 1`) of two discretisations of the same
    /// sheath.
    pub fn blend(&self, other: &Self, t: f64) -> Self {
        Self {
            wrap: self
                .wrap
                .iter()
                .zip(&other.wrap)
                .map(|(a, b)| a + (b - a) * t)
                .collect(),
            shortening: self
                .shortening
                .iter()
                .zip(&other.shortening)
                .map(|(a, b)| *a + (*b - *a) * t)
                .collect(),
        }
    }

    /// Total wrap angle of the sheath (rad).
    pub fn total_wrap(&self) -> f64 {
        self.wrap.iter().sum()
    }
}

impl Routing {
    /// The curvature vector `q` (1/m) of each piece and the sheath interval `[s0, s1)` (m) it
    /// covers.
    fn spans(&self) -> impl Iterator<Item = (f64, f64, [f64; 2])> + '_ {
        let mut s = 0.0;
        self.pieces.iter().map(move |p| {
            let l = p.length_mm * 1e-3;
            let k = if l > 0.0 {
                p.bend_deg.to_radians() / l
            } else {
                0.0
            };
            let (sin, cos) = p.toward_deg.to_radians().sin_cos();
            let span = (s, s + l, [-k * sin, k * cos]);
            s += l;
            span
        })
    }

    /// `int q ds` (1/m * m, i.e. rad per axis) and `int |q| ds` (rad) over `[a, b]` (m).
    fn integrals(&self, a: f64, b: f64) -> ([f64; 2], f64) {
        let mut q = [0.0; 2];
        let mut wrap = 0.0;
        for (s0, s1, k) in self.spans() {
            let overlap = (b.min(s1) - a.max(s0)).max(0.0);
            q[0] += k[0] * overlap;
            q[1] += k[1] * overlap;
            wrap += k[0].hypot(k[1]) * overlap;
        }
        (q, wrap)
    }

    /// Total wrap angle (rad) of the routing.
    pub fn total_wrap(&self) -> f64 {
        self.pieces.iter().map(|p| p.bend_deg.to_radians()).sum()
    }

    /// This routing integrated over a sheath of length `length` (m) in `n >= 1` equal friction
    /// elements, node `j` (1-based) at the middle of element `j`, for tendons with moment arms
    /// `arms = [d_x, d_y]` (m). Segment 0 covers `[0, l_e/2]` of the sheath, segment `j`
    /// `[(j - 1/2) l_e, (j + 1/2) l_e]`, segment `n` `[L - l_e/2, L]`.
    pub fn discretise(&self, length: f64, n: usize, arms: [Lanes; 2]) -> Discretised {
        let n = n.max(1);
        let le = length / n as f64;
        let wrap = (0..n)
            .map(|j| self.integrals(j as f64 * le, (j + 1) as f64 * le).1)
            .collect();
        let shortening = (0..=n)
            .map(|j| {
                let a = (j as f64 - 0.5).max(0.0) * le;
                let b = ((j as f64 + 0.5) * le).min(length);
                let (q, _) = self.integrals(a, b);
                arms[0] * q[0] + arms[1] * q[1]
            })
            .collect();
        Discretised { wrap, shortening }
    }
}

/// A schedule of routings, discretised once for the sheath, and the one that holds at a given
/// time.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// `(at, ramp, discretised)`, in time order.
    entries: Vec<(f64, f64, Discretised)>,
}

impl Schedule {
    /// Discretises every routing of `routings` (sorted by `at_s`, the first at 0, checked by
    /// the plant file) for a sheath of `length` (m) in `n` elements, tendons at moment arms
    /// `arms` (m). An empty list is a straight shaft.
    ///
    /// The tendons' lengths (and their slack) are those of the catheter as first routed: the
    /// path shortenings are stored relative to the first routing's, so only re-routing
    /// changes the tendons' paths.
    pub fn new(routings: &[Routing], length: f64, n: usize, arms: [Lanes; 2]) -> Self {
        let mut entries: Vec<_> = routings
            .iter()
            .map(|r| (r.at_s, r.ramp_s, r.discretise(length, n, arms)))
            .collect();
        if entries.is_empty() {
            let straight = Routing {
                at_s: 0.0,
                ramp_s: 0.0,
                pieces: Vec::new(),
            };
            entries.push((0.0, 0.0, straight.discretise(length, n, arms)));
        }
        let reference = entries
            .first()
            .map(|(_, _, d)| d.shortening.clone())
            .unwrap_or_default();
        for (_, _, d) in &mut entries {
            for (s, r) in d.shortening.iter_mut().zip(&reference) {
                *s = *s - *r;
            }
        }
        Self { entries }
    }

    /// Index of the routing that holds at time `t` (s) and whether the shaft is still moving
    /// into it.
    pub fn phase(&self, t: f64) -> (usize, bool) {
        let i = self
            .entries
            .iter()
            .rposition(|(at, _, _)| *at <= t)
            .unwrap_or(0);
        let moving = self
            .entries
            .get(i)
            .is_some_and(|(at, ramp, _)| i > 0 && t < at + ramp);
        (i, moving)
    }

    /// The discretised routing at time `t` (s).
    pub fn at(&self, t: f64) -> Discretised {
        let (i, moving) = self.phase(t);
        let now = self.entries.get(i).or(self.entries.first());
        match (now, i.checked_sub(1).and_then(|p| self.entries.get(p))) {
            (Some((at, ramp, new)), Some((_, _, old))) if moving => {
                old.blend(new, ((t - at) / ramp).clamp(0.0, 1.0))
            }
            (Some((_, _, d)), _) => d.clone(),
            (None, _) => Discretised {
                wrap: Vec::new(),
                shortening: Vec::new(),
            },
        }
    }
}

/// The tendons' moment arms `[-y_i, x_i]` (m) from offsets in mm.
pub fn arms_from_offsets_mm(x_mm: &[f64; TENDONS], y_mm: &[f64; TENDONS]) -> [Lanes; 2] {
    [
        Lanes::new(y_mm.map(|y| -y * 1e-3)),
        Lanes::new(x_mm.map(|x| x * 1e-3)),
    ]
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    fn arc(bend_deg: f64, toward_deg: f64) -> Routing {
        Routing {
            at_s: 0.0,
            ramp_s: 0.0,
            pieces: vec![
                Piece {
                    length_mm: 100.0,
                    bend_deg: 0.0,
                    toward_deg: 0.0,
                },
                Piece {
                    length_mm: 300.0,
                    bend_deg,
                    toward_deg,
                },
            ],
        }
    }

    #[test]
    fn integrals_add_up_whatever_the_element_count() {
        let r = arc(180.0, 0.0);
        let arms = arms_from_offsets_mm(&[1.2, 0.0, -1.2, 0.0], &[0.0, 1.2, 0.0, -1.2]);
        for n in [1, 3, 16, 64] {
            let d = r.discretise(0.8, n, arms);
            assert!((d.total_wrap() - std::f64::consts::PI).abs() < 1e-12);
            let total: Vec<f64> = (0..4)
                .map(|i| d.shortening.iter().map(|s| s.to_array()[i]).sum())
                .collect();
            // Tendon at +x on the inside of a bend toward +x: shorter by r * theta.
            assert!((total[0] - 1.2e-3 * std::f64::consts::PI).abs() < 1e-12);
            assert!((total[2] + 1.2e-3 * std::f64::consts::PI).abs() < 1e-12);
            assert!(total[1].abs() < 1e-15 && total[3].abs() < 1e-15);
        }
    }

    #[test]
    fn a_schedule_ramps_between_routings() {
        let mut b = arc(90.0, 90.0);
        b.at_s = 10.0;
        b.ramp_s = 2.0;
        let arms = arms_from_offsets_mm(&[1.0, 0.0, -1.0, 0.0], &[0.0, 1.0, 0.0, -1.0]);
        let s = Schedule::new(&[arc(0.0, 0.0), b], 0.8, 8, arms);
        // Relative to the first routing: nothing at first.
        assert!(s.at(0.0).shortening.iter().all(|v| *v == Lanes::splat(0.0)));
        assert_eq!(s.phase(5.0), (0, false));
        assert_eq!(s.phase(11.0), (1, true));
        assert_eq!(s.phase(12.5), (1, false));
        let half = std::f64::consts::FRAC_PI_4;
        assert!((s.at(11.0).total_wrap() - half).abs() < 1e-12);
        assert!((s.at(20.0).total_wrap() - 2.0 * half).abs() < 1e-12);
        // Toward +y: the tendon at +y is shortened.
        let sh: f64 = s.at(20.0).shortening.iter().map(|v| v.to_array()[1]).sum();
        assert!((sh - 1e-3 * std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
