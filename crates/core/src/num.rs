//! Small numeric helpers shared by the modules (libm keeps them available without std).

/// `sin(x) / x`, exact at 0 and accurate near it (no 0/0).
#[inline]
pub(crate) fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        // Taylor series; the next term, x^4/120, is below 1e-18 here.
        1.0 - x * x / 6.0
    } else {
        libm::sin(x) / x
    }
}

#[inline]
pub(crate) fn hypot(x: f64, y: f64) -> f64 {
    libm::hypot(x, y)
}

/// True when every value is finite.
#[inline]
pub(crate) fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}
