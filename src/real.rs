//! The floating-point type of the CPU engine's particle arithmetic: f64 (the
//! reference) or f32 (the GPU's precision, for measuring what f32 costs in
//! accuracy). Totals and observables are always accumulated in f64.

use serde::Serialize;
use serde::de::DeserializeOwned;
use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

pub trait Real:
    Copy
    + Default
    + Debug
    + PartialEq
    + PartialOrd
    + Send
    + Sync
    + Serialize
    + DeserializeOwned
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + 'static
{
    const ZERO: Self;
    const ONE: Self;
    /// "f32" or "f64".
    const NAME: &'static str;
    fn of(x: f64) -> Self;
    fn f64(self) -> f64;
    fn sqrt(self) -> Self;
    fn floor(self) -> Self;
    /// A velocity after the stream stage's growth by e^{γτ} = 1 + δ. In f64
    /// `w · (1 + δ)`; in f32 `w + w δ`, because 1 + δ rounded to f32 is off
    /// by up to 6 × 10⁻⁸, a systematic error of the injection rate γ of
    /// 2.5 × 10⁻⁵ at Δs = 0.01 (measured in ζ: docs/method.md §3), while δ
    /// itself is held to 6 × 10⁻⁸ of δ.
    fn grow(self, growth: Self, delta: Self) -> Self;
    /// The factor by which [`Real::grow`] multiplies the kinetic energy.
    fn energy_growth(growth: Self, delta: Self) -> f64;
}

macro_rules! real {
    ($t:ty, $name:literal, |$w:ident, $g:ident, $d:ident| $grow:expr, $factor:expr) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const NAME: &'static str = $name;
            #[inline(always)]
            fn of(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn floor(self) -> Self {
                <$t>::floor(self)
            }
            #[inline(always)]
            fn grow(self, growth: Self, delta: Self) -> Self {
                let ($w, $g, $d) = (self, growth, delta);
                $grow
            }
            fn energy_growth(growth: Self, delta: Self) -> f64 {
                let ($g, $d) = (growth as f64, delta as f64);
                $factor
            }
        }
    };
}
real!(
    f32,
    "f32",
    |w, g, d| {
        let _ = g;
        w + w * d
    },
    {
        let _ = g;
        (1.0 + d) * (1.0 + d)
    }
);
real!(
    f64,
    "f64",
    |w, g, d| {
        let _ = d;
        w * g
    },
    {
        let _ = d;
        g * g
    }
);
