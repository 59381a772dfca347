//! The arithmetic the single-particle formulas are written over.
//!
//! The same formula code runs in `f64` (the fast path) and in multiprecision binary floats
//! ([`Mp`], backed by `dashu-float`) where the f64 evaluation would cancel too many digits.
//! Every constant enters through [`Real::num`] with a context, so that a multiprecision
//! evaluation never silently drops to the 53-bit precision of an `f64` literal.

use core::ops::{Add, Div, Mul, Neg, Sub};

use dashu_float::FBig;
use dashu_float::round::mode::HalfEven;

/// A real number type with the operations the scattering-coefficient formulas need.
pub trait Real:
    Clone
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// What a constant needs to be created at the right precision.
    type Ctx: Copy;
    /// The value `v` (exact for an f64 input) at the context's precision.
    fn num(ctx: Self::Ctx, v: f64) -> Self;
    /// The context of this value (its precision).
    fn ctx(&self) -> Self::Ctx;
    fn exp(&self) -> Self;
    fn abs(&self) -> Self;
    /// Nearest f64 (infinite on overflow, which callers treat as an error).
    fn to_f64(&self) -> f64;
    /// Unit roundoff of the context: the relative size of one rounding error.
    fn unit_roundoff(ctx: Self::Ctx) -> f64;

    fn is_zero(&self) -> bool {
        self.to_f64() == 0.0
    }
    fn sqr(&self) -> Self {
        self.clone() * self.clone()
    }
    /// Integer power by repeated squaring (n >= 0).
    fn powu(&self, mut n: u32) -> Self {
        let mut base = self.clone();
        let mut acc = Self::num(self.ctx(), 1.0);
        while n > 0 {
            if n & 1 == 1 {
                acc = acc * base.clone();
            }
            n >>= 1;
            if n > 0 {
                base = base.sqr();
            }
        }
        acc
    }
}

impl Real for f64 {
    type Ctx = ();
    fn num(_: (), v: f64) -> Self {
        v
    }
    fn ctx(&self) {}
    fn exp(&self) -> Self {
        f64::exp(*self)
    }
    fn abs(&self) -> Self {
        f64::abs(*self)
    }
    fn to_f64(&self) -> f64 {
        *self
    }
    fn unit_roundoff(_: ()) -> f64 {
        f64::EPSILON / 2.0
    }
}

/// A binary multiprecision float with a fixed number of significand bits.
#[derive(Clone, Debug, PartialEq, PartialOrd)]
pub struct Mp(FBig<HalfEven, 2>);

impl Mp {
    fn wrap(v: FBig<HalfEven, 2>, bits: usize) -> Self {
        Mp(v.with_precision(bits).value())
    }
}

macro_rules! mp_binop {
    ($tr:ident, $f:ident) => {
        impl $tr for Mp {
            type Output = Mp;
            fn $f(self, rhs: Mp) -> Mp {
                Mp($tr::$f(self.0, rhs.0))
            }
        }
    };
}
mp_binop!(Add, add);
mp_binop!(Sub, sub);
mp_binop!(Mul, mul);
mp_binop!(Div, div);

impl Neg for Mp {
    type Output = Mp;
    fn neg(self) -> Mp {
        Mp(-self.0)
    }
}

impl Real for Mp {
    /// Significand bits.
    type Ctx = usize;
    fn num(bits: usize, v: f64) -> Self {
        // Callers pass only finite values; a non-finite one is a bug in this crate.
        let f = FBig::<HalfEven, 2>::try_from(v).expect("finite constant");
        Mp::wrap(f, bits)
    }
    fn ctx(&self) -> usize {
        self.0.precision()
    }
    fn exp(&self) -> Self {
        Mp(self.0.exp())
    }
    fn abs(&self) -> Self {
        if self.0 < FBig::<HalfEven, 2>::ZERO {
            Mp(-self.0.clone())
        } else {
            self.clone()
        }
    }
    fn to_f64(&self) -> f64 {
        self.0.to_f64().value()
    }
    fn unit_roundoff(bits: usize) -> f64 {
        2f64.powi(-(bits as i32))
    }
    fn is_zero(&self) -> bool {
        self.0 == FBig::<HalfEven, 2>::ZERO
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mp_keeps_its_precision_through_arithmetic() {
        let third = Mp::num(200, 1.0) / Mp::num(200, 3.0);
        let back = third.clone() * Mp::num(200, 3.0) - Mp::num(200, 1.0);
        assert!(back.abs().to_f64() < 1e-58, "residual {}", back.to_f64());
        assert_eq!(third.ctx(), 200);
    }

    #[test]
    fn powu_matches_repeated_multiplication() {
        assert_eq!(3.0f64.powu(5), 243.0);
        assert_eq!(Mp::num(100, 1.5).powu(7).to_f64(), 1.5f64.powi(7));
        assert_eq!(2.0f64.powu(0), 1.0);
    }
}
