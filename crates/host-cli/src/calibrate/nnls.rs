//! Non-negative least squares, `min |A x - b|^2` subject to `x >= 0`, by Lawson and Hanson's
//! active-set algorithm (Solving Least Squares Problems, 1974, ch. 23), on the normal equations
//! `G = A^T A`, `h = A^T b` (the problems here have at most a dozen columns and thousands of
//! rows, so `G` is small and well scaled by [`Normal::scales`]).

/// The normal equations of a least-squares problem with `k` columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Normal {
    /// `A^T A`, row-major `k x k`.
    pub g: Vec<f64>,
    /// `A^T b`.
    pub h: Vec<f64>,
    /// `b^T b`.
    pub bb: f64,
    /// Rows accumulated.
    pub rows: usize,
    k: usize,
}

impl Normal {
    /// Empty equations of `k` columns.
    pub fn new(k: usize) -> Self {
        Self {
            g: vec![0.0; k * k],
            h: vec![0.0; k],
            bb: 0.0,
            rows: 0,
            k,
        }
    }

    /// Columns.
    pub fn k(&self) -> usize {
        self.k
    }

    /// Adds the row `a` (length `k`) with right-hand side `b`.
    pub fn add(&mut self, a: &[f64], b: f64) {
        for (i, ai) in a.iter().enumerate().take(self.k) {
            for (j, aj) in a.iter().enumerate().take(self.k) {
                if let Some(g) = self.g.get_mut(i * self.k + j) {
                    *g += ai * aj;
                }
            }
            if let Some(h) = self.h.get_mut(i) {
                *h += ai * b;
            }
        }
        self.bb += b * b;
        self.rows += 1;
    }

    /// Sum of squared residuals `|A x - b|^2 = x^T G x - 2 h^T x + b^T b`.
    pub fn sse(&self, x: &[f64]) -> f64 {
        let gx = self.gx(x);
        let xgx: f64 = x.iter().zip(gx.iter()).map(|(a, b)| a * b).sum();
        let hx: f64 = x.iter().zip(self.h.iter()).map(|(a, b)| a * b).sum();
        (xgx - 2.0 * hx + self.bb).max(0.0)
    }

    fn gx(&self, x: &[f64]) -> Vec<f64> {
        (0..self.k)
            .map(|i| {
                self.g
                    .get(i * self.k..(i + 1) * self.k)
                    .map_or(0.0, |row| row.iter().zip(x).map(|(a, b)| a * b).sum())
            })
            .collect()
    }

    /// The column scales `sqrt(G_ii)` (1 for an all-zero column).
    pub fn scales(&self) -> Vec<f64> {
        (0..self.k)
            .map(|i| {
                let d = self.g.get(i * self.k + i).copied().unwrap_or(0.0).sqrt();
                if d > 0.0 && d.is_finite() { d } else { 1.0 }
            })
            .collect()
    }
}

/// Solves `G_SS s = h_S` for the columns `set` by Cholesky (the unconstrained least squares
/// with the other columns held at 0); `None` when singular.
pub fn solve_subset(n: &Normal, set: &[usize]) -> Option<Vec<f64>> {
    let m = set.len();
    let mut l = vec![0.0; m * m];
    let at = |i: usize, j: usize| n.g.get(i * n.k + j).copied().unwrap_or(0.0);
    for i in 0..m {
        for j in 0..=i {
            let mut s = at(*set.get(i)?, *set.get(j)?);
            for p in 0..j {
                s -= l.get(i * m + p)? * l.get(j * m + p)?;
            }
            if i == j {
                let bound = 1e-13 * at(*set.get(i)?, *set.get(i)?).max(1e-300);
                if s.is_nan() || s <= bound {
                    return None;
                }
                *l.get_mut(i * m + i)? = s.sqrt();
            } else {
                *l.get_mut(i * m + j)? = s / l.get(j * m + j)?;
            }
        }
    }
    let mut y = vec![0.0; m];
    for i in 0..m {
        let mut s = *n.h.get(*set.get(i)?)?;
        for p in 0..i {
            s -= l.get(i * m + p)? * y.get(p)?;
        }
        *y.get_mut(i)? = s / l.get(i * m + i)?;
    }
    let mut x = vec![0.0; m];
    for i in (0..m).rev() {
        let mut s = *y.get(i)?;
        for p in i + 1..m {
            s -= l.get(p * m + i)? * x.get(p)?;
        }
        *x.get_mut(i)? = s / l.get(i * m + i)?;
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The non-negative least-squares solution of `n`. Columns whose values may take either sign
/// are passed as two columns, `a` and `-a`. At most `3 k` outer iterations (the algorithm
/// terminates in finitely many; the bound keeps a degenerate problem bounded in time).
pub fn nnls(n: &Normal) -> Vec<f64> {
    let k = n.k;
    let mut x = vec![0.0; k];
    let mut passive = vec![false; k];
    let tol = 1e-12 * n.h.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    for _ in 0..3 * k + 1 {
        let gx = n.gx(&x);
        let w: Vec<f64> = n.h.iter().zip(gx.iter()).map(|(h, g)| h - g).collect();
        let Some((t, wt)) = w
            .iter()
            .enumerate()
            .filter(|(j, _)| !passive.get(*j).copied().unwrap_or(true))
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(j, v)| (j, *v))
        else {
            break;
        };
        if wt <= tol {
            break;
        }
        if let Some(p) = passive.get_mut(t) {
            *p = true;
        }
        for _ in 0..3 * k + 1 {
            let set: Vec<usize> = (0..k).filter(|j| passive.get(*j) == Some(&true)).collect();
            let Some(s_set) = solve_subset(n, &set) else {
                // Dependent column: leave it out for good.
                if let Some(p) = passive.get_mut(t) {
                    *p = false;
                }
                return x;
            };
            let mut s = vec![0.0; k];
            for (j, v) in set.iter().zip(s_set.iter()) {
                if let Some(sj) = s.get_mut(*j) {
                    *sj = *v;
                }
            }
            if set.iter().all(|j| s.get(*j).is_some_and(|v| *v > 0.0)) {
                x = s;
                break;
            }
            let mut alpha = 1.0f64;
            for j in &set {
                let (xj, sj) = (
                    x.get(*j).copied().unwrap_or(0.0),
                    s.get(*j).copied().unwrap_or(0.0),
                );
                if sj <= 0.0 && xj - sj > 0.0 {
                    alpha = alpha.min(xj / (xj - sj));
                }
            }
            for (xj, sj) in x.iter_mut().zip(s.iter()) {
                *xj += alpha * (sj - *xj);
            }
            for (xj, p) in x.iter_mut().zip(passive.iter_mut()) {
                if *p && *xj <= 1e-15 {
                    *xj = 0.0;
                    *p = false;
                }
            }
        }
    }
    x
}

/// `(G_SS)^-1` of the columns `set` (row-major), for the covariance of an active-set solution;
/// `None` when singular.
pub fn inverse_subset(n: &Normal, set: &[usize]) -> Option<Vec<f64>> {
    let m = set.len();
    let mut out = vec![0.0; m * m];
    for c in 0..m {
        // Column c of the inverse: solve G_SS x = e_c with a unit right-hand side.
        let mut unit = Normal {
            g: n.g.clone(),
            h: vec![0.0; n.k],
            bb: 0.0,
            rows: n.rows,
            k: n.k,
        };
        if let Some(h) = unit.h.get_mut(*set.get(c)?) {
            *h = 1.0;
        }
        let x = solve_subset(&unit, set)?;
        for (r, v) in x.iter().enumerate() {
            *out.get_mut(r * m + c)? = *v;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every subset solved without constraints; the best one with all entries >= 0.
    fn brute_force(n: &Normal) -> f64 {
        let k = n.k();
        let mut best = n.sse(&vec![0.0; k]);
        for mask in 1u32..(1 << k) {
            let set: Vec<usize> = (0..k).filter(|j| mask & (1 << j) != 0).collect();
            if let Some(s) = solve_subset(n, &set)
                && s.iter().all(|v| *v >= 0.0)
            {
                let mut x = vec![0.0; k];
                for (j, v) in set.iter().zip(s) {
                    x[*j] = v;
                }
                best = best.min(n.sse(&x));
            }
        }
        best
    }

    #[test]
    fn matches_brute_force_on_random_problems() {
        // A small LCG keeps the test deterministic without a dependency.
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for k in 1..=7 {
            for _ in 0..40 {
                let mut n = Normal::new(k);
                for _ in 0..(k + 5) {
                    let a: Vec<f64> = (0..k).map(|_| rnd()).collect();
                    n.add(&a, rnd());
                }
                let x = nnls(&n);
                assert!(x.iter().all(|v| *v >= 0.0), "{x:?}");
                let (got, want) = (n.sse(&x), brute_force(&n));
                assert!(got <= want * (1.0 + 1e-9) + 1e-12, "k {k}: {got} > {want}");
            }
        }
    }

    #[test]
    fn recovers_a_non_negative_truth_exactly() {
        let truth = [0.5, 0.0, 2.0, 0.25];
        let mut n = Normal::new(4);
        for i in 0..50 {
            let t = i as f64 * 0.1;
            let a = [1.0, t, t.sin(), (2.0 * t).cos()];
            let b: f64 = a.iter().zip(truth).map(|(x, w)| x * w).sum();
            n.add(&a, b);
        }
        let x = nnls(&n);
        for (a, b) in x.iter().zip(truth) {
            assert!((a - b).abs() < 1e-9, "{x:?}");
        }
        let inv = inverse_subset(&n, &[0, 2]).unwrap();
        assert_eq!(inv.len(), 4);
    }
}
