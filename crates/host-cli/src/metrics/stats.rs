//! Mean absolute error and standard deviation, as in the paper's Table 1.

/// MAE and StD of a set of errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// Mean absolute error `sum |e_i| / n`.
    pub mae: f64,
    /// Standard deviation of the absolute errors, `sqrt(sum (|e_i| - mae)^2 / n)` (population
    /// form, as `numpy.std`; with hundreds of samples per run the `n - 1` form differs by
    /// less than 0.5 %).
    pub std: f64,
    /// Number of errors.
    pub n: usize,
}

impl ErrorStats {
    /// Stats of `errors` (their absolute values are taken); `None` when empty or when any
    /// error is not finite.
    pub fn of(errors: &[f64]) -> Option<Self> {
        if errors.is_empty() || errors.iter().any(|e| !e.is_finite()) {
            return None;
        }
        let n = errors.len() as f64;
        let mae = errors.iter().map(|e| e.abs()).sum::<f64>() / n;
        let var = errors
            .iter()
            .map(|e| (e.abs() - mae) * (e.abs() - mae))
            .sum::<f64>()
            / n;
        Some(Self {
            mae,
            std: var.sqrt(),
            n: errors.len(),
        })
    }

    /// The same stats with every value multiplied by `k` (unit conversion).
    pub fn scaled(self, k: f64) -> Self {
        Self {
            mae: self.mae * k,
            std: self.std * k.abs(),
            n: self.n,
        }
    }
}

/// Percent reduction from `before` to `after`: `100 (before - after) / before`; `NaN` when
/// `before` is 0.
pub fn reduction_pct(before: f64, after: f64) -> f64 {
    if before == 0.0 {
        f64::NAN
    } else {
        100.0 * (before - after) / before
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_offset_has_mae_offset_and_no_spread() {
        let s = ErrorStats::of(&[2.5; 100]).unwrap();
        assert_eq!(s.mae, 2.5);
        assert_eq!(s.std, 0.0);
        assert_eq!(s.n, 100);
        // Signs do not matter: the errors are absolute.
        let s = ErrorStats::of(&[2.5, -2.5, 2.5, -2.5]).unwrap();
        assert_eq!((s.mae, s.std), (2.5, 0.0));
    }

    #[test]
    fn by_hand() {
        // |e| = 1, 2, 3: mean 2, population variance 2/3.
        let s = ErrorStats::of(&[1.0, -2.0, 3.0]).unwrap();
        assert!((s.mae - 2.0).abs() < 1e-15);
        assert!((s.std - (2.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert!(ErrorStats::of(&[]).is_none());
        assert!(ErrorStats::of(&[1.0, f64::NAN]).is_none());
        let k = s.scaled(1e3);
        assert!((k.mae - 2e3).abs() < 1e-9);
    }

    #[test]
    fn paper_reductions() {
        // Table 1: 4.80 -> 3.31 mm is 31.0 %, 6.11 -> 3.26 deg is 46.6 %.
        assert!((reduction_pct(4.80, 3.31) - 31.0).abs() < 0.05);
        assert!((reduction_pct(6.11, 3.26) - 46.6).abs() < 0.05);
        assert!(reduction_pct(0.0, 1.0).is_nan());
    }
}
