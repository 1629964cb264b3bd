//! One `f64` per tendon, operated on all at once.
//!
//! The plant's four drives and four tendons follow the same equations with their own values,
//! so its state is stored lane-wise ([`Lanes`], structure of arrays) and every equation is
//! written once for all four lanes, on [`wide::f64x4`] (packed SSE2 or AVX on x86-64, NEON on
//! aarch64, scalar elsewhere). Conditions are lane masks ([`Mask`]) resolved by
//! [`Mask::select`] instead of branches. Every lane computes exactly the IEEE operations the
//! scalar formula does, in the same order, so results are bit for bit those of scalar code;
//! [`Lanes::min`] and [`Lanes::max`] are the one-comparison forms (`a < b ? a : b`,
//! `a > b ? a : b`) that the scalar code uses too.

use core::ops::{Add, BitAnd, BitOr, BitXor, Div, Mul, Neg, Not, Sub};

use wide::f64x4;

use super::config::TENDONS;

/// One value per tendon (or drive), lane `i` for tendon `i`.
#[derive(Clone, Copy, PartialEq, Default)]
pub struct Lanes(f64x4);

/// One condition per lane (all bits set where true).
#[derive(Clone, Copy, Default)]
pub struct Mask(f64x4);

impl PartialEq for Mask {
    fn eq(&self, other: &Self) -> bool {
        self.0.to_bitmask() == other.0.to_bitmask()
    }
}

impl core::fmt::Debug for Lanes {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        self.to_array().fmt(f)
    }
}

impl core::fmt::Debug for Mask {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        self.to_array().fmt(f)
    }
}

impl Lanes {
    /// The lanes `v`.
    #[inline(always)]
    pub const fn new(v: [f64; TENDONS]) -> Self {
        Self(f64x4::new(v))
    }

    /// Every lane `v`.
    #[inline(always)]
    pub const fn splat(v: f64) -> Self {
        Self(f64x4::splat(v))
    }

    /// The lanes as an array.
    #[inline(always)]
    pub const fn to_array(self) -> [f64; TENDONS] {
        self.0.to_array()
    }

    /// Lane `i` (`None` past the last).
    #[inline]
    pub fn get(&self, i: usize) -> Option<f64> {
        self.0.as_array().get(i).copied()
    }

    /// `f` applied to each lane (a scalar loop: for what has no packed form).
    #[inline]
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Self::new(self.to_array().map(f))
    }

    /// Lane-wise `self > other`.
    #[inline(always)]
    pub fn gt(self, other: Self) -> Mask {
        Mask(self.0.simd_gt(other.0))
    }

    /// Lane-wise `self >= other`.
    #[inline(always)]
    pub fn ge(self, other: Self) -> Mask {
        Mask(self.0.simd_ge(other.0))
    }

    /// Lane-wise `self < other`.
    #[inline(always)]
    pub fn lt(self, other: Self) -> Mask {
        Mask(self.0.simd_lt(other.0))
    }

    /// Lane-wise `self <= other`.
    #[inline(always)]
    pub fn le(self, other: Self) -> Mask {
        Mask(self.0.simd_le(other.0))
    }

    /// Lane-wise `self == other`.
    #[inline(always)]
    pub fn eq(self, other: Self) -> Mask {
        Mask(self.0.simd_eq(other.0))
    }

    /// Lane-wise `|self|`.
    #[inline(always)]
    pub fn abs(self) -> Self {
        Self(self.0.abs())
    }

    /// Lane-wise magnitude of `self` with the sign of `sign`.
    #[inline(always)]
    pub fn copysign(self, sign: Self) -> Self {
        Self(self.0.copysign(sign.0))
    }

    /// Lane-wise `self < hi ? self : hi` (one `minpd`).
    #[inline(always)]
    pub fn min(self, hi: Self) -> Self {
        Self(self.0.fast_min(hi.0))
    }

    /// Lane-wise `self > lo ? self : lo` (one `maxpd`).
    #[inline(always)]
    pub fn max(self, lo: Self) -> Self {
        Self(self.0.fast_max(lo.0))
    }

    /// Lane-wise `max(self, 0)`.
    #[inline(always)]
    pub fn positive_part(self) -> Self {
        self.max(Self::splat(0.0))
    }

    /// Each lane limited to `[-limit, limit]` (`limit >= 0`).
    #[inline(always)]
    pub fn limit_abs(self, limit: Self) -> Self {
        self.min(limit).max(-limit)
    }
}

impl Mask {
    /// Every lane `v`.
    #[inline(always)]
    pub fn splat(v: bool) -> Self {
        Self(f64x4::splat(if v { f64::from_bits(u64::MAX) } else { 0.0 }))
    }

    /// The lanes as booleans.
    #[inline]
    pub fn to_array(self) -> [bool; TENDONS] {
        let bits = self.0.to_bitmask();
        core::array::from_fn(|i| bits & (1 << i) != 0)
    }

    /// Lane `i` (`None` past the last).
    #[inline]
    pub fn get(&self, i: usize) -> Option<bool> {
        self.to_array().get(i).copied()
    }

    /// Lane `i` of `yes` where lane `i` of the mask is set, else of `no`.
    #[inline(always)]
    pub fn select(self, yes: Lanes, no: Lanes) -> Lanes {
        Lanes(self.0.bitselect(yes.0, no.0))
    }

    /// Lane `i` of `yes` where lane `i` of the mask is set, else of `no`.
    #[inline(always)]
    pub fn select_mask(self, yes: Mask, no: Mask) -> Mask {
        Mask(self.0.bitselect(yes.0, no.0))
    }

    /// Lane `i` of `v` where lane `i` of the mask is set, else `0.0`: `select(v, 0)` by
    /// one bitwise and.
    #[inline(always)]
    pub fn keep(self, v: Lanes) -> Lanes {
        Lanes(self.0 & v.0)
    }

    /// Whether any lane is set.
    #[inline(always)]
    pub fn any(self) -> bool {
        self.0.any()
    }

    /// Whether every lane is set.
    #[inline(always)]
    pub fn all(self) -> bool {
        self.0.all()
    }
}

macro_rules! lane_op {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for Lanes {
            type Output = Lanes;
            #[inline(always)]
            fn $method(self, rhs: Lanes) -> Lanes {
                Lanes(self.0 $op rhs.0)
            }
        }
        impl $trait<f64> for Lanes {
            type Output = Lanes;
            #[inline(always)]
            fn $method(self, rhs: f64) -> Lanes {
                Lanes(self.0 $op f64x4::splat(rhs))
            }
        }
        impl $trait<Lanes> for f64 {
            type Output = Lanes;
            #[inline(always)]
            fn $method(self, rhs: Lanes) -> Lanes {
                Lanes(f64x4::splat(self) $op rhs.0)
            }
        }
    };
}

lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl Neg for Lanes {
    type Output = Lanes;
    #[inline(always)]
    fn neg(self) -> Lanes {
        Lanes(-self.0)
    }
}

impl BitAnd for Mask {
    type Output = Mask;
    #[inline(always)]
    fn bitand(self, rhs: Mask) -> Mask {
        Mask(self.0 & rhs.0)
    }
}

impl BitOr for Mask {
    type Output = Mask;
    #[inline(always)]
    fn bitor(self, rhs: Mask) -> Mask {
        Mask(self.0 | rhs.0)
    }
}

impl BitXor for Mask {
    type Output = Mask;
    #[inline(always)]
    fn bitxor(self, rhs: Mask) -> Mask {
        Mask(self.0 ^ rhs.0)
    }
}

impl Not for Mask {
    type Output = Mask;
    #[inline(always)]
    fn not(self) -> Mask {
        Mask(!self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operations_match_the_scalar_formulas() {
        let a = Lanes::new([1.5, -2.0, 0.0, 3.25]);
        let b = Lanes::new([0.5, 4.0, -1.0, 3.25]);
        assert_eq!((a + b).to_array(), [2.0, 2.0, -1.0, 6.5]);
        assert_eq!((a - b).to_array(), [1.0, -6.0, 1.0, 0.0]);
        assert_eq!((a * 2.0).to_array(), [3.0, -4.0, 0.0, 6.5]);
        assert_eq!((1.0 - a).to_array(), [-0.5, 3.0, 1.0, -2.25]);
        assert_eq!((a / 2.0).to_array(), [0.75, -1.0, 0.0, 1.625]);
        assert_eq!((-a).to_array(), [-1.5, 2.0, -0.0, -3.25]);
        assert_eq!(a.min(b).to_array(), [0.5, -2.0, -1.0, 3.25]);
        assert_eq!(a.max(b).to_array(), [1.5, 4.0, 0.0, 3.25]);
        assert_eq!(a.abs().to_array(), [1.5, 2.0, 0.0, 3.25]);
        assert_eq!(b.copysign(a).to_array(), [0.5, -4.0, 1.0, 3.25]);
        assert_eq!(a.positive_part().to_array(), [1.5, 0.0, 0.0, 3.25]);
        assert_eq!(
            a.limit_abs(Lanes::splat(1.0)).to_array(),
            [1.0, -1.0, 0.0, 1.0]
        );
        assert_eq!(a.map(|v| v * v).to_array(), [2.25, 4.0, 0.0, 10.5625]);
        assert_eq!(a.get(3), Some(3.25));
        assert_eq!(a.get(4), None);
        assert_eq!(a.gt(b).to_array(), [true, false, true, false]);
        assert_eq!(a.ge(b).to_array(), [true, false, true, true]);
        assert_eq!(a.eq(b).to_array(), [false, false, false, true]);
        assert_eq!(a.le(b), !a.gt(b));
        assert_eq!(a.lt(b), !a.ge(b));
        let m = Mask::splat(true) & !a.gt(b) | a.eq(Lanes::splat(1.5));
        assert_eq!(m.to_array(), [true, true, false, true]);
        assert_eq!(m.select(a, b).to_array(), [1.5, -2.0, -1.0, 3.25]);
        assert_eq!(m.keep(a).to_array(), [1.5, -2.0, 0.0, 3.25]);
        assert!(m.any() && !m.all() && Mask::splat(true).all() && !Mask::splat(false).any());
        assert_eq!(m.get(2), Some(false));
    }

    #[test]
    fn min_and_max_keep_the_scalar_tie_and_nan_rules() {
        // `a < b ? a : b` and `a > b ? a : b`: on ties and NaN the second operand.
        let a = Lanes::new([0.0, f64::NAN, 1.0, -0.0]);
        let b = Lanes::new([-0.0, 2.0, f64::NAN, 0.0]);
        let scalar_min = |x: f64, y: f64| if x < y { x } else { y };
        let scalar_max = |x: f64, y: f64| if x > y { x } else { y };
        for ((lo, hi), (x, y)) in a
            .min(b)
            .to_array()
            .iter()
            .zip(a.max(b).to_array())
            .zip(a.to_array().into_iter().zip(b.to_array()))
        {
            assert_eq!(lo.to_bits(), scalar_min(x, y).to_bits());
            assert_eq!(hi.to_bits(), scalar_max(x, y).to_bits());
        }
    }
}
