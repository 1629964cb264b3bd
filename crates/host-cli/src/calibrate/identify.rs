//! The arithmetic of the calibration loop: fitting gain and cross-coupling to one run's
//! aligned samples, and the parameter update that drives the gains to 1 and the coupling to 0.
//! See the parent module's docs for the equations.

use zeroslack_core::geometry::Axis;
use zeroslack_core::params::CatheterParams;

use super::nnls::{Normal, inverse_subset};
use crate::metrics::{AlignedSample, TrackerSample};
use crate::pose::{direction_from_quaternion, on_axis};

/// Least-squares fit of one run on `axis`: measured against desired angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisFit {
    /// Slope of the measured angle on the run's axis against the desired one (1: the
    /// controller bends as far as asked).
    pub gain: f64,
    /// Slope of the measured angle on the other axis against the desired one (rad per rad).
    pub coupling: f64,
    /// Standard error of `coupling`.
    pub coupling_se: f64,
    /// Samples fitted.
    pub samples: usize,
}

/// Slope of `y` on `x` with an intercept, `cov(x, y) / var(x)`, and its standard error;
/// `None` when `x` does not vary.
fn slope_se(x: &[f64], y: &[f64]) -> Option<(f64, f64)> {
    let s = slope(x, y)?;
    let n = x.len().min(y.len());
    let nf = n as f64;
    let mx = x.iter().take(n).sum::<f64>() / nf;
    let my = y.iter().take(n).sum::<f64>() / nf;
    let (mut sxx, mut sse) = (0.0, 0.0);
    for (a, b) in x.iter().zip(y.iter()) {
        sxx += (a - mx) * (a - mx);
        let e = (b - my) - s * (a - mx);
        sse += e * e;
    }
    let se = (sse / (nf - 2.0).max(1.0) / sxx).sqrt();
    Some((s, if se.is_finite() { se } else { 0.0 }))
}

/// Slope of `y` on `x` with an intercept: `cov(x, y) / var(x)`; `None` when `x` does not vary.
fn slope(x: &[f64], y: &[f64]) -> Option<f64> {
    let n = x.len().min(y.len());
    if n < 2 {
        return None;
    }
    let nf = n as f64;
    let mx = x.iter().take(n).sum::<f64>() / nf;
    let my = y.iter().take(n).sum::<f64>() / nf;
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for (a, b) in x.iter().zip(y.iter()) {
        sxx += (a - mx) * (a - mx);
        sxy += (a - mx) * (b - my);
    }
    let s = sxy / sxx;
    (sxx > 0.0 && s.is_finite()).then_some(s)
}

/// The other axis.
pub fn other(axis: Axis) -> Axis {
    match axis {
        Axis::Ap => Axis::Rl,
        Axis::Rl => Axis::Ap,
    }
}

/// Fits gain and coupling of a run on `axis` (see the module docs); `None` when the
/// desired angle does not vary over the samples or a slope is not finite.
pub fn fit_axis(samples: &[AlignedSample], axis: Axis) -> Option<AxisFit> {
    let d: Vec<f64> = samples.iter().map(|s| on_axis(s.desired, axis)).collect();
    let m: Vec<f64> = samples.iter().map(|s| on_axis(s.measured, axis)).collect();
    let o: Vec<f64> = samples
        .iter()
        .map(|s| on_axis(s.measured, other(axis)))
        .collect();
    let (coupling, coupling_se) = slope_se(&d, &o)?;
    Some(AxisFit {
        gain: slope(&d, &m)?,
        coupling,
        coupling_se,
        samples: samples.len(),
    })
}

/// The idle axis over a run on `axis` ([`droop_fit`]): the even part (the droop) and the
/// linear part (the coupling) of its measured angle in the swept axis's measured angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DroopFit {
    /// `q` (1/rad): offset per squared radian of the swept axis's bend.
    pub q: f64,
    /// Standard error of `q`.
    pub q_se: f64,
    /// `b` (rad/rad): offset per radian of the swept axis's bend.
    pub b: f64,
    /// Standard error of `b`.
    pub b_se: f64,
}

/// The droop of the idle axis over a run on `axis` ([`zeroslack_core::droop`]): the
/// least-squares fit `o = a + b m + q m^2` of the other axis's measured angle `o` on this
/// axis's measured angle `m` (rad), the bend that sets the section's reach. `None` with
/// fewer than four samples or when `m` does not vary.
pub fn droop_fit(samples: &[AlignedSample], axis: Axis) -> Option<DroopFit> {
    let mut n = Normal::new(3);
    for s in samples {
        let m = on_axis(s.measured, axis);
        n.add(&[1.0, m, m * m], on_axis(s.measured, other(axis)));
    }
    if n.rows < 4 {
        return None;
    }
    let inv = inverse_subset(&n, &[0, 1, 2])?;
    let x: Vec<f64> = inv
        .chunks(3)
        .map(|row| row.iter().zip(&n.h).map(|(a, b)| a * b).sum())
        .collect();
    let var = n.sse(&x) / (n.rows as f64 - 3.0);
    let fit = DroopFit {
        q: *x.get(2)?,
        q_se: (var * inv.get(8)?).sqrt(),
        b: *x.get(1)?,
        b_se: (var * inv.get(4)?).sqrt(),
    };
    [fit.q, fit.q_se, fit.b, fit.b_se]
        .iter()
        .all(|v| v.is_finite())
        .then_some(fit)
}

/// The layout rotation (rad) that cancels the coupling of the AP and RL fits:
/// `atan2((c_ap - c_rl) / 2, (g_ap + g_rl) / 2)`.
pub fn rotation_error(ap: &AxisFit, rl: &AxisFit) -> f64 {
    (0.5 * (ap.coupling - rl.coupling)).atan2(0.5 * (ap.gain + rl.gain))
}

/// `params` with the tendon layout `(dx_i, dy_i)` of `base` rotated by `angle` (rad)
/// about the catheter axis (counter-clockwise from +x towards +y).
pub fn rotated(
    base: &CatheterParams<4>,
    params: &CatheterParams<4>,
    angle: f64,
) -> CatheterParams<4> {
    let (s, c) = angle.sin_cos();
    let mut out = *params;
    for ((x, y), (bx, by)) in out
        .dx
        .iter_mut()
        .zip(out.dy.iter_mut())
        .zip(base.dx.iter().zip(base.dy.iter()))
    {
        *x = c * bx - s * by;
        *y = s * bx + c * by;
    }
    out
}

/// The bending section's length (m) from tracker samples, with its standard error: under
/// constant curvature a tip bent by `t` (rad) sits `|p| = l0 * 2 sin(t/2) / t` from the base,
/// whatever the bending plane, so `l0 = sum |p| f / sum f^2`, `f = 2 sin(t/2) / t`, `t` the
/// angle between the tip direction and the base axis. `None` without a usable sample.
pub fn section_length(samples: &[TrackerSample]) -> Option<(f64, f64)> {
    let (mut pf, mut ff, mut n) = (0.0, 0.0, 0usize);
    let mut pairs = Vec::with_capacity(samples.len());
    for s in samples {
        let Ok(d) = direction_from_quaternion(s.quaternion) else {
            continue;
        };
        let t = d[2].clamp(-1.0, 1.0).acos();
        let f = if t < 1e-6 {
            1.0 - t * t / 24.0
        } else {
            2.0 * (0.5 * t).sin() / t
        };
        let p = s.position_m.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(p.is_finite() && f.is_finite()) {
            continue;
        }
        pf += p * f;
        ff += f * f;
        n += 1;
        pairs.push((p, f));
    }
    if n < 3 || ff <= 0.0 {
        return None;
    }
    let l0 = pf / ff;
    let sse: f64 = pairs.iter().map(|(p, f)| (p - l0 * f).powi(2)).sum();
    let se = (sse / (n as f64 - 1.0) / ff).sqrt();
    (l0 > 0.0 && l0.is_finite()).then_some((l0, se))
}

/// The tip's mean offset from the constant-curvature arc (m, base frame) over tracker
/// samples, with its standard error per axis: `mean(p - l0 u(d))`, `l0 u(d)` the arc's tip
/// whose direction is the sample's `d` ([`crate::pose::model_tip`] of its angles). Under its
/// weight a section whose tip direction is held sags below the arc
/// ([`crate::pose::Kinematics`]); the arc cannot show it, as it fixes the tip's position by
/// its direction. `None` with fewer than three usable samples.
pub fn tip_offset(samples: &[TrackerSample], l0: f64) -> Option<([f64; 3], [f64; 3])> {
    let residuals: Vec<[f64; 3]> = samples
        .iter()
        .filter_map(|s| {
            let d = direction_from_quaternion(s.quaternion).ok()?;
            let angles = zeroslack_core::geometry::angles_from_direction(d).ok()?;
            let arc = crate::pose::model_tip(angles, l0).ok()?;
            let ([px, py, pz], [ax, ay, az]) = (s.position_m, arc.position);
            let r = [px - ax, py - ay, pz - az];
            r.iter().all(|v| v.is_finite()).then_some(r)
        })
        .collect();
    let n = residuals.len();
    if n < 3 {
        return None;
    }
    let nf = n as f64;
    let add = |a: [f64; 3], b: [f64; 3]| [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
    let mean = residuals
        .iter()
        .fold([0.0; 3], |acc, r| add(acc, *r))
        .map(|v| v / nf);
    let [mx, my, mz] = mean;
    let ss = residuals.iter().fold([0.0; 3], |acc, [x, y, z]| {
        add(acc, [(x - mx).powi(2), (y - my).powi(2), (z - mz).powi(2)])
    });
    Some((mean, ss.map(|v| (v / (nf - 1.0) / nf).sqrt())))
}

/// `(S, c)` of `axis` (0: AP, moment arms `-dy_i`; 1: RL, `dx_i`): the summed squared moment
/// arms `S` (m^2) and the mean tendon compliance `c = lt / kt` (m/N). The displacement the
/// controller commands per unit curvature, projected on the moment arms, is `a = l0 S + c Kb`
/// (eq 2 with the minimum-energy tensions of eq 1).
pub fn axis_terms(p: &CatheterParams<4>, axis: usize) -> (f64, f64) {
    let s: f64 = if axis == 0 {
        p.dy.iter().map(|v| v * v).sum()
    } else {
        p.dx.iter().map(|v| v * v).sum()
    };
    let c =
        p.lt.iter()
            .zip(p.kt.iter())
            .map(|(l, k)| l / k)
            .sum::<f64>()
            / 4.0;
    (s, c)
}

/// The bending stiffness (N m^2) of `axis` that makes the controller's displacement per
/// curvature match the plant's, from a run with `p` loaded that measured the static gain
/// `gain` (measured / desired angle), given the identified length `l0` (m): the plant's
/// `a_p = a_c l0 / (gain l0_c)`, then `Kb = (a_p - l0 S) / c` (see [`axis_terms`]). `None`
/// when the result is not positive (the gain is not explained by a stiffness).
pub fn stiffness_for_gain(p: &CatheterParams<4>, axis: usize, gain: f64, l0: f64) -> Option<f64> {
    let (s, c) = axis_terms(p, axis);
    let kb = p.kb.get(axis).copied()?;
    let a_c = p.l0 * s + c * kb;
    let a_p = a_c * l0 / (gain * p.l0);
    let out = (a_p - l0 * s) / c;
    (out > 0.0 && out.is_finite()).then_some(out)
}

/// The plant's transmission as one iteration measured it: `ln a_c`, the controller's
/// displacement per curvature (m^2, [`axis_terms`]), and `ln h`, `h = g l0_c / a_c` (1/m),
/// the plant's bend per commanded displacement times its length. A linear plant has the same
/// `h` whatever `a_c`; a plant whose friction takes a fixed share of the stroke has `h` grow
/// with the commanded displacement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transmission {
    /// `ln a_c`.
    pub ln_a: f64,
    /// `ln h`.
    pub ln_h: f64,
}

/// The bending stiffness (N m^2) of `axis` that gives unit gain, from a run with `p` loaded
/// that measured the static gain `gain` and the identified length `l0` (m), and the
/// transmission it measured ([`Transmission`]). With `h` taken as constant, unit gain
/// needs `a = l0 / h`: [`stiffness_for_gain`]'s step. Given the previous iteration's
/// transmission, the secant `ln h = ln h_1 + beta (ln a - ln a_1)` through both is used
/// instead, unit gain at `ln a = (ln l0 - ln h_1 + beta ln a_1) / (1 + beta)`, when `beta`
/// is within `[0, 2]` and the two displacements differ by more than 0.1 %; then
/// `Kb = (a - l0 S) / c`. The plain step overshoots where `beta > 0`, so the loop would
/// oscillate about the stiffness it seeks. `None` when the result is not positive.
pub fn stiffness_for_gain_secant(
    p: &CatheterParams<4>,
    axis: usize,
    gain: f64,
    l0: f64,
    previous: Option<Transmission>,
) -> Option<(f64, Transmission)> {
    let (s, c) = axis_terms(p, axis);
    let kb = p.kb.get(axis).copied()?;
    let a_c = p.l0 * s + c * kb;
    let now = Transmission {
        ln_a: a_c.ln(),
        ln_h: (gain * p.l0 / a_c).ln(),
    };
    if !(now.ln_a.is_finite() && now.ln_h.is_finite()) {
        return None;
    }
    let beta = previous
        .filter(|q| (now.ln_a - q.ln_a).abs() > 1e-3)
        .map(|q| (now.ln_h - q.ln_h) / (now.ln_a - q.ln_a))
        .filter(|b| (0.0..=2.0).contains(b))
        .unwrap_or(0.0);
    let a = ((l0.ln() - now.ln_h + beta * now.ln_a) / (1.0 + beta)).exp();
    let out = (a - l0 * s) / c;
    (out > 0.0 && out.is_finite()).then_some((out, now))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(axis: Axis, gain: f64, coupling: f64) -> Vec<AlignedSample> {
        (0..200)
            .map(|k| {
                let d = (k as f64 * 0.1).sin() * 0.8;
                let mut desired = [0.0; 2];
                let mut measured = [0.0; 2];
                desired[axis.index()] = d;
                measured[axis.index()] = gain * d + 0.01;
                measured[other(axis).index()] = coupling * d - 0.02;
                AlignedSample {
                    t_s: k as f64,
                    desired,
                    measured,
                    position_error: 0.0,
                    angle_error: 0.0,
                }
            })
            .collect()
    }

    #[test]
    fn fit_recovers_gain_and_coupling_despite_offsets() {
        let f = fit_axis(&samples(Axis::Rl, 0.87, -0.04), Axis::Rl).unwrap();
        assert!((f.gain - 0.87).abs() < 1e-12 && (f.coupling + 0.04).abs() < 1e-12);
        assert!(fit_axis(&samples(Axis::Ap, 1.0, 0.0)[..1], Axis::Ap).is_none());
    }

    #[test]
    fn the_droop_is_the_quadratic_part_of_the_idle_axis() {
        // Idle RL = 0.3 deg + 2 % coupling + 0.03 / rad of droop, over an AP sweep.
        let (a, b, q) = (0.3f64.to_radians(), 0.02, 0.03);
        let samples: Vec<AlignedSample> = (0..400)
            .map(|k| {
                let m = (k as f64 * 0.05).sin();
                AlignedSample {
                    t_s: k as f64,
                    desired: [m, 0.0],
                    measured: [m, a + b * m + q * m * m],
                    position_error: 0.0,
                    angle_error: 0.0,
                }
            })
            .collect();
        let got = droop_fit(&samples, Axis::Ap).unwrap();
        assert!((got.q - q).abs() < 1e-12 && got.q_se < 1e-9, "{got:?}");
        assert!((got.b - b).abs() < 1e-12 && got.b_se < 1e-9, "{got:?}");
        // An idle axis without droop gives none, whatever its coupling.
        let flat: Vec<AlignedSample> = samples
            .iter()
            .map(|s| AlignedSample {
                measured: [s.measured[0], a + b * s.measured[0]],
                ..*s
            })
            .collect();
        assert!(droop_fit(&flat, Axis::Ap).unwrap().q.abs() < 1e-12);
        assert!(droop_fit(&samples[..3], Axis::Ap).is_none());
        let still: Vec<AlignedSample> = samples
            .iter()
            .map(|s| AlignedSample {
                measured: [0.1, 0.0],
                ..*s
            })
            .collect();
        assert!(droop_fit(&still, Axis::Ap).is_none());
    }

    #[test]
    fn a_rotated_plant_gives_the_rotation_back() {
        // measured = g R(phi) desired: AP run couples +g sin(phi), RL run -g sin(phi).
        let (g, phi) = (0.9f64, 0.07f64);
        let ap = fit_axis(&samples(Axis::Ap, g * phi.cos(), g * phi.sin()), Axis::Ap).unwrap();
        let rl = fit_axis(&samples(Axis::Rl, g * phi.cos(), -g * phi.sin()), Axis::Rl).unwrap();
        assert!((rotation_error(&ap, &rl) - phi).abs() < 1e-12);
        let base = CatheterParams::<4>::default();
        let r = rotated(&base, &base, std::f64::consts::FRAC_PI_2);
        assert!((r.dx[0] - base.dx[3]).abs() < 1e-15 && (r.dy[0] - base.dy[1]).abs() < 1e-15);
    }

    #[test]
    fn the_secant_finds_unit_gain_on_a_plant_whose_transmission_grows_with_the_stroke() {
        // h = h0 (a / a0)^0.5 at l0 = 62 mm: unit gain where h a = l0, a = (l0 / h0)^(2/3)
        // a0^(1/3).
        let (h0, a0, l0) = (2.6e5, 2.2e-7, 0.062f64);
        let plant_gain = |p: &CatheterParams<4>| {
            let (s, c) = axis_terms(p, 1);
            let a = p.l0 * s + c * p.kb[1];
            h0 * (a / a0).sqrt() * a / p.l0
        };
        let want = (l0 / h0).powf(2.0 / 3.0) * a0.powf(1.0 / 3.0);
        let mut p = CatheterParams::<4>::default();
        let (s, c) = axis_terms(&p, 1);
        let mut previous = None;
        let mut plain = p;
        for _ in 0..3 {
            let (kb, t) = stiffness_for_gain_secant(&p, 1, plant_gain(&p), l0, previous).unwrap();
            previous = Some(t);
            p.kb[1] = kb;
            p.l0 = l0;
            plain.kb[1] = stiffness_for_gain(&plain, 1, plant_gain(&plain), l0).unwrap();
            plain.l0 = l0;
        }
        let a = |p: &CatheterParams<4>| l0 * s + c * p.kb[1];
        // Exact after the second step: the secant is the plant's own line in log-log.
        assert!((a(&p) / want - 1.0).abs() < 1e-9, "{} vs {want}", a(&p));
        // The plain step oscillates about it, a factor -0.5 each step.
        assert!(
            (a(&plain) / want - 1.0).abs() > 1e-3,
            "{} vs {want}",
            a(&plain)
        );
        let flat = stiffness_for_gain_secant(&p, 1, 0.0, l0, None);
        assert!(flat.is_none());
    }

    #[test]
    fn the_one_shot_stiffness_reproduces_the_gain_it_explains() {
        // A plant with Kb 1.5e-4 and l0 62 mm, seen through the default controller.
        let c = CatheterParams::<4>::default();
        let (s, ct) = axis_terms(&c, 0);
        let (kb_p, l0_p) = (1.5e-4, 0.062);
        let a_c = c.l0 * s + ct * c.kb[0];
        let a_p = l0_p * s + ct * kb_p;
        let gain = a_c * l0_p / (a_p * c.l0);
        let kb = stiffness_for_gain(&c, 0, gain, l0_p).unwrap();
        assert!((kb / kb_p - 1.0).abs() < 1e-12, "{kb}");
        assert!(stiffness_for_gain(&c, 0, 10.0, l0_p).is_none());
    }

    #[test]
    fn the_length_comes_from_the_tip_positions() {
        let l0 = 0.0617;
        let samples: Vec<TrackerSample> = (0..50)
            .map(|k| {
                let a = [0.03 * k as f64, -0.01 * k as f64];
                let pose = crate::pose::model_tip(a, l0).unwrap();
                TrackerSample {
                    seq: k as u64,
                    time_s: k as f64,
                    position_m: pose.position,
                    quaternion: pose.quaternion,
                }
            })
            .collect();
        let (got, se) = section_length(&samples).unwrap();
        assert!((got - l0).abs() < 1e-12 && se < 1e-9, "{got} {se}");
    }

    #[test]
    fn the_tip_offset_is_the_mean_distance_from_the_arc() {
        let (l0, offset) = (0.0617, [2e-5, -7.5e-4, -4e-5]);
        let sample = |k: usize, wobble: f64| {
            let a = [0.03 * k as f64 - 0.6, 0.5 - 0.02 * k as f64];
            let pose = crate::pose::model_tip(a, l0).unwrap();
            TrackerSample {
                seq: k as u64,
                time_s: k as f64,
                position_m: [0, 1, 2].map(|i| pose.position[i] + offset[i] + wobble),
                quaternion: pose.quaternion,
            }
        };
        let exact: Vec<TrackerSample> = (0..50).map(|k| sample(k, 0.0)).collect();
        let (got, se) = tip_offset(&exact, l0).unwrap();
        for i in 0..3 {
            assert!(
                (got[i] - offset[i]).abs() < 1e-12 && se[i] < 1e-12,
                "{got:?} {se:?}"
            );
        }
        // Noise of +-0.1 mm on every axis, alternating: the mean is the offset and the error
        // is 0.1 mm over the root of the count.
        let noisy: Vec<TrackerSample> = (0..50)
            .map(|k| sample(k, if k % 2 == 0 { 1e-4 } else { -1e-4 }))
            .collect();
        let (got, se) = tip_offset(&noisy, l0).unwrap();
        for i in 0..3 {
            assert!((got[i] - offset[i]).abs() < 1e-12, "{got:?}");
            assert!(
                (se[i] - 1e-4 * (50.0f64 / 49.0).sqrt() / 50f64.sqrt()).abs() < 1e-9,
                "{se:?}"
            );
        }
        assert!(tip_offset(&exact[..2], l0).is_none());
    }
}
