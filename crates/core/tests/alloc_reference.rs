//! The allocator against two independent references on seeded random problems:
//!
//! - an exhaustive enumeration of all `3^N` active sets (exact, see `support::enumerate`);
//! - clarabel, an interior-point QP solver, run with tolerances near machine precision and its
//!   answer polished on the active set its complementarity pairs identify.
//!
//! 10,000+ problems over N = 3, 4 (symmetric, perturbed and random layouts) and 6, with random
//! positive diagonal weights, random `Kb` per axis, random `tmin`/`tmax` and moments drawn on
//! random rays from the centre of the feasible zonotope, well inside or well outside it (never
//! within 2 % of its boundary, so no tolerance decides feasibility). The tensions must agree to
//! 1e-9 relative; infeasible requests must be reported infeasible by the allocator, by the
//! enumeration and by clarabel alike.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use support::{ClarabelOutcome, ClarabelRef, Layout, Problem, Rng, enumerate, rel_diff};
use zeroslack_core::{AllocError, Allocator, Bound};

/// Relative agreement required on tau: `|tau - tau_ref|_inf <= TOL (|tau_ref|_inf + tmax 1e-3)`;
/// the floor only matters when every tension is (near) zero, i.e. `tmin = 0` and `q = 0`.
const TOL: f64 = 1e-9;
/// Band around the zonotope's boundary (as a fraction of the distance to it) kept empty.
const MARGIN: f64 = 0.02;

#[derive(Debug, Default)]
struct Tally {
    feasible: usize,
    infeasible: usize,
    max_rel_enum: f64,
    max_rel_polished: f64,
    max_rel_raw: f64,
    raw_within_tol: usize,
    polish_failed: usize,
    max_candidates: u32,
}

fn check<const N: usize>(problem: &Problem<N>, clarabel: bool, tally: &mut Tally, rng: &mut Rng) {
    let p = &problem.params;
    let alloc = Allocator::with_weights(p, problem.weights).unwrap();
    let ours = alloc.allocate(problem.q);
    let reference = enumerate(p, &problem.weights, problem.m);
    let feasible = problem.ray_fraction < 1.0;
    let floor = 1e-3 * p.tmax;

    // The generator's geometry and the enumeration agree on feasibility (a check of the test).
    assert_eq!(
        reference.is_some(),
        feasible,
        "enumeration vs zonotope on {problem:?}"
    );

    match (&ours, reference) {
        (Ok(a), Some(tau_ref)) => {
            let rel = rel_diff(&a.tension, &tau_ref, floor);
            assert!(
                rel <= TOL,
                "allocator vs enumeration: rel {rel:e}\n ours {:?}\n ref  {tau_ref:?}\n {problem:?}",
                a.tension
            );
            tally.max_rel_enum = tally.max_rel_enum.max(rel);
            tally.max_candidates = tally.max_candidates.max(a.candidates);
            // The active set labels match the tensions.
            for (t, s) in a.tension.iter().zip(a.active.iter()) {
                match s {
                    Bound::Lower => assert_eq!(*t, p.tmin),
                    Bound::Upper => assert_eq!(*t, p.tmax),
                    Bound::Free => assert!(*t >= p.tmin - 1e-9 && *t <= p.tmax + 1e-9),
                }
            }
            // Any hint gives the same answer.
            let hint: [Bound; N] = core::array::from_fn(|_| match rng.below(3) {
                0 => Bound::Free,
                1 => Bound::Lower,
                _ => Bound::Upper,
            });
            let warm = alloc.allocate_from(problem.q, &hint).unwrap();
            let rel = rel_diff(&warm.tension, &tau_ref, floor);
            assert!(rel <= TOL, "hinted allocation differs: {rel:e} {problem:?}");
            tally.feasible += 1;
        }
        (Err(AllocError::Infeasible), None) => {
            let warm = alloc.allocate_from(problem.q, &[Bound::Free; N]);
            assert_eq!(warm, Err(AllocError::Infeasible));
            tally.infeasible += 1;
        }
        (got, want) => panic!("allocator {got:?} vs enumeration {want:?} on {problem:?}"),
    }

    if !clarabel {
        return;
    }
    let mut solver = ClarabelRef::new(p, &problem.weights);
    match (solver.solve(problem.m), &ours) {
        (ClarabelOutcome::Solved { raw, polished }, Ok(a)) => {
            let raw_rel = rel_diff(&a.tension, &raw, floor);
            // Unpolished, an interior point is only accurate to about sqrt(eps) where a bound
            // is weakly active; it must still be close.
            assert!(
                raw_rel <= 1e-5,
                "allocator vs raw clarabel: {raw_rel:e} {problem:?}"
            );
            tally.max_rel_raw = tally.max_rel_raw.max(raw_rel);
            if raw_rel <= TOL {
                tally.raw_within_tol += 1;
            }
            match polished {
                Some(pol) => {
                    let rel = rel_diff(&a.tension, &pol, floor);
                    assert!(
                        rel <= TOL,
                        "allocator vs polished clarabel: {rel:e}\n ours {:?}\n clarabel {pol:?}\n {problem:?}",
                        a.tension
                    );
                    tally.max_rel_polished = tally.max_rel_polished.max(rel);
                }
                None => tally.polish_failed += 1,
            }
        }
        (ClarabelOutcome::Infeasible, Err(AllocError::Infeasible)) => {}
        (got, want) => panic!("clarabel {got:?} vs allocator {want:?} on {problem:?}"),
    }
}

fn run<const N: usize>(seed: u64, count: usize, kind: Layout, clarabel: bool) -> Tally {
    let mut rng = Rng::new(seed);
    let mut tally = Tally::default();
    for _ in 0..count {
        let problem = support::random_problem::<N>(&mut rng, kind, MARGIN);
        check(&problem, clarabel, &mut tally, &mut rng);
    }
    println!("N = {N} {kind:?}: {tally:?}");
    // Both outcomes must be well represented, or the test would not be testing much.
    assert!(tally.feasible >= count / 3, "{tally:?}");
    assert!(tally.infeasible >= count / 10, "{tally:?}");
    // Polishing must succeed nearly always, or the clarabel comparison is hollow.
    assert!(tally.polish_failed * 100 <= count, "{tally:?}");
    // Speed, deterministically: on these seeds the iteration settles within a few candidates
    // and never needs the exhaustive fallback (3^N candidates).
    assert!(tally.max_candidates <= 16, "{tally:?}");
    tally
}

#[test]
fn n3_random_layouts() {
    run::<3>(0x5EED_0003, 3000, Layout::Random, true);
}

#[test]
fn n4_symmetric_layouts() {
    run::<4>(0x5EED_0004, 1000, Layout::Symmetric, true);
}

#[test]
fn n4_perturbed_layouts() {
    run::<4>(0x5EED_0104, 1000, Layout::Perturbed, true);
}

#[test]
fn n4_random_layouts() {
    run::<4>(0x5EED_0204, 2000, Layout::Random, true);
}

#[test]
fn n6_perturbed_layouts() {
    run::<6>(0x5EED_0006, 1000, Layout::Perturbed, true);
}

#[test]
fn n6_random_layouts() {
    run::<6>(0x5EED_0106, 2000, Layout::Random, true);
}

/// N = 8 (the protocol's maximum) against the enumeration only (6561 active sets each).
#[test]
fn n8_random_layouts_enumeration() {
    run::<8>(0x5EED_0008, 300, Layout::Random, false);
}

/// The straight catheter of a symmetric layout needs every tendon at tmin, exactly.
#[test]
fn zero_curvature_symmetric_is_all_tmin() {
    let mut rng = Rng::new(7);
    for _ in 0..200 {
        let p = support::random_params::<4>(&mut rng, Layout::Symmetric);
        let a = Allocator::new(&p).unwrap().allocate([0.0, 0.0]).unwrap();
        let want = enumerate(&p, &[1.0; 4], [0.0, 0.0]).unwrap();
        assert!(rel_diff(&a.tension, &want, 1e-3 * p.tmax) <= TOL);
        for t in a.tension {
            assert!((t - p.tmin).abs() <= 1e-12 * p.tmax);
        }
    }
}
