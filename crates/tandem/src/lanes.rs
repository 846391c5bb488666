//! Eight-lane vectors for shading several paths per instruction.
//!
//! [`F8`], [`M8`] and [`V8`] are plain arrays whose operations are loops over the eight lanes;
//! with AVX2 enabled (`.cargo/config.toml` builds for x86-64-v3) each loop compiles to one vector
//! instruction, and without it the same code runs lane by lane. Every operation is the IEEE
//! operation of the scalar code it mirrors, in the same order, so a lane computes bit for bit
//! what the scalar path computes (see `integrator::wide`).
//!
//! Vector arithmetic follows glam's `Vec3` operation order (`dot` is `(x·x + y·y) + z·z`), which
//! is what makes the lanes agree with the scalar integrator.

// Lane loops index several lane arrays at once; iterators would hide that.
#![allow(clippy::needless_range_loop)]

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

use glam::Vec3;

/// Lanes per vector.
pub const W: usize = 8;

/// Eight `f32` lanes.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct F8(pub [f32; W]);

/// Eight lane flags, each all ones (set) or all zeros, as vector comparisons produce them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(32))]
pub struct M8([i32; W]);

/// Eight 3-vectors, one per lane, stored by component.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct V8 {
    /// x components.
    pub x: F8,
    /// y components.
    pub y: F8,
    /// z components.
    pub z: F8,
}

macro_rules! lanewise {
    ($a:expr, |$i:ident| $e:expr) => {{
        let mut r = $a;
        for $i in 0..W {
            r[$i] = $e;
        }
        r
    }};
}

macro_rules! f8_binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for F8 {
            type Output = F8;
            #[inline(always)]
            fn $f(self, o: F8) -> F8 {
                F8(lanewise!([0.0; W], |i| self.0[i] $op o.0[i]))
            }
        }
        impl $tr<f32> for F8 {
            type Output = F8;
            #[inline(always)]
            fn $f(self, o: f32) -> F8 {
                F8(lanewise!([0.0; W], |i| self.0[i] $op o))
            }
        }
        impl $tr<F8> for f32 {
            type Output = F8;
            #[inline(always)]
            fn $f(self, o: F8) -> F8 {
                F8(lanewise!([0.0; W], |i| self $op o.0[i]))
            }
        }
    };
}

f8_binop!(Add, add, +);
f8_binop!(Sub, sub, -);
f8_binop!(Mul, mul, *);
f8_binop!(Div, div, /);

impl Neg for F8 {
    type Output = F8;
    #[inline(always)]
    fn neg(self) -> F8 {
        F8(lanewise!([0.0; W], |i| -self.0[i]))
    }
}

macro_rules! f8_cmp {
    ($f:ident, $op:tt) => {
        #[doc = concat!("Lanes where `self ", stringify!($op), " o`.")]
        #[inline(always)]
        pub fn $f(self, o: F8) -> M8 {
            M8(lanewise!([0; W], |i| -((self.0[i] $op o.0[i]) as i32)))
        }
    };
}

impl F8 {
    /// Every lane `v`.
    #[inline(always)]
    pub fn splat(v: f32) -> F8 {
        F8([v; W])
    }

    /// Lane `i` is `f(i)`.
    #[inline(always)]
    pub fn from_fn(f: impl FnMut(usize) -> f32) -> F8 {
        F8(std::array::from_fn(f))
    }

    /// Square root.
    #[inline(always)]
    pub fn sqrt(self) -> F8 {
        F8(lanewise!([0.0; W], |i| self.0[i].sqrt()))
    }

    /// Absolute value.
    #[inline(always)]
    pub fn abs(self) -> F8 {
        F8(lanewise!([0.0; W], |i| self.0[i].abs()))
    }

    /// `f32::max` per lane (a NaN lane takes the other operand).
    #[inline(always)]
    pub fn max(self, o: F8) -> F8 {
        F8(lanewise!([0.0; W], |i| self.0[i].max(o.0[i])))
    }

    /// `f32::min` per lane (a NaN lane takes the other operand).
    #[inline(always)]
    pub fn min(self, o: F8) -> F8 {
        F8(lanewise!([0.0; W], |i| self.0[i].min(o.0[i])))
    }

    /// `1.0` with the sign of each lane (`f32::copysign`).
    #[inline(always)]
    pub fn sign(self) -> F8 {
        F8(lanewise!([0.0; W], |i| 1.0f32.copysign(self.0[i])))
    }

    /// Lanes that are neither infinite nor NaN.
    #[inline(always)]
    pub fn is_finite(self) -> M8 {
        M8(lanewise!([0; W], |i| -(self.0[i].is_finite() as i32)))
    }

    /// `a` where `m` is set, else `b`.
    #[inline(always)]
    pub fn select(m: M8, a: F8, b: F8) -> F8 {
        F8(lanewise!([0.0; W], |i| if m.0[i] < 0 {
            a.0[i]
        } else {
            b.0[i]
        }))
    }

    /// The next representable value towards +∞ where `up` is set and towards −∞ where `down`
    /// is set (pbrt's `NextFloatUp`/`NextFloatDown`: infinities stay, zeros of either sign step
    /// to the smallest subnormal), else unchanged.
    #[inline(always)]
    pub fn step(self, up: M8, down: M8) -> F8 {
        // Integer masks only (no branches, no selects of bools), so the loop vectorises.
        #[inline(always)]
        fn m(c: bool) -> i32 {
            -(c as i32)
        }
        let (up, down) = (up.0, down.0);
        F8(lanewise!([0.0; W], |i| {
            let v = self.0[i];
            let b = v.to_bits() as i32;
            let (u, d) = (up[i], down[i] & !up[i]);
            // Zeros of either sign step from +0 upwards and from −0 downwards.
            let zero = m(v == 0.0);
            let (zu, zd) = (zero & u, zero & d);
            let base = (b & !(zu | zd)) | (zd & i32::MIN);
            // ±1 in the bit pattern: away from zero for increasing magnitude.
            let du = !m(v >= 0.0) | 1;
            let dd = m(v > 0.0) | 1;
            let delta = (u & m(v != f32::INFINITY) & du) | (d & m(v != f32::NEG_INFINITY) & dd);
            f32::from_bits(base.wrapping_add(delta) as u32)
        }))
    }

    f8_cmp!(lt, <);
    f8_cmp!(le, <=);
    f8_cmp!(gt, >);
    f8_cmp!(ge, >=);
    f8_cmp!(eq, ==);
    f8_cmp!(ne, !=);
}

impl M8 {
    /// No lane set.
    pub const NONE: M8 = M8([0; W]);

    /// Every lane set.
    pub const ALL: M8 = M8([-1; W]);

    /// Whether any lane is set.
    #[inline(always)]
    pub fn any(self) -> bool {
        self.0.iter().fold(0, |a, &b| a | b) != 0
    }

    /// Whether lane `i` is set.
    #[inline(always)]
    pub fn get(self, i: usize) -> bool {
        self.0[i] != 0
    }

    /// Sets or clears lane `i`.
    #[inline(always)]
    pub fn set(&mut self, i: usize, on: bool) {
        self.0[i] = -(on as i32);
    }
}

impl BitAnd for M8 {
    type Output = M8;
    #[inline(always)]
    fn bitand(self, o: M8) -> M8 {
        M8(lanewise!([0; W], |i| self.0[i] & o.0[i]))
    }
}

impl BitOr for M8 {
    type Output = M8;
    #[inline(always)]
    fn bitor(self, o: M8) -> M8 {
        M8(lanewise!([0; W], |i| self.0[i] | o.0[i]))
    }
}

impl Not for M8 {
    type Output = M8;
    #[inline(always)]
    fn not(self) -> M8 {
        M8(lanewise!([0; W], |i| !self.0[i]))
    }
}

impl V8 {
    /// Every lane zero.
    pub const ZERO: V8 = V8 {
        x: F8([0.0; W]),
        y: F8([0.0; W]),
        z: F8([0.0; W]),
    };

    /// Every lane `v`.
    #[inline(always)]
    pub fn splat(v: Vec3) -> V8 {
        V8 {
            x: F8::splat(v.x),
            y: F8::splat(v.y),
            z: F8::splat(v.z),
        }
    }

    /// Lane `i` is `f(i)`.
    #[inline(always)]
    pub fn from_fn(mut f: impl FnMut(usize) -> Vec3) -> V8 {
        let mut r = V8::ZERO;
        for i in 0..W {
            r.set(i, f(i));
        }
        r
    }

    /// Lane `i`.
    #[inline(always)]
    pub fn get(&self, i: usize) -> Vec3 {
        Vec3::new(self.x.0[i], self.y.0[i], self.z.0[i])
    }

    /// Sets lane `i`.
    #[inline(always)]
    pub fn set(&mut self, i: usize, v: Vec3) {
        self.x.0[i] = v.x;
        self.y.0[i] = v.y;
        self.z.0[i] = v.z;
    }

    /// `(x·x' + y·y') + z·z'`, glam's order.
    #[inline(always)]
    pub fn dot(self, o: V8) -> F8 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// Per-component absolute value.
    #[inline(always)]
    pub fn abs(self) -> V8 {
        self.map(F8::abs)
    }

    /// Each component times the lane's scalar.
    #[inline(always)]
    pub fn scale(self, s: F8) -> V8 {
        self.map(|c| c * s)
    }

    /// Each component divided by the lane's scalar.
    #[inline(always)]
    pub fn div_scalar(self, s: F8) -> V8 {
        self.map(|c| c / s)
    }

    /// Lanes whose three components are finite.
    #[inline(always)]
    pub fn is_finite(self) -> M8 {
        self.x.is_finite() & self.y.is_finite() & self.z.is_finite()
    }

    /// Lanes whose three components are zero (`Vec3 == Vec3::ZERO`).
    #[inline(always)]
    pub fn is_zero(self) -> M8 {
        let z = F8::splat(0.0);
        self.x.eq(z) & self.y.eq(z) & self.z.eq(z)
    }

    /// `a` where `m` is set, else `b`.
    #[inline(always)]
    pub fn select(m: M8, a: V8, b: V8) -> V8 {
        V8 {
            x: F8::select(m, a.x, b.x),
            y: F8::select(m, a.y, b.y),
            z: F8::select(m, a.z, b.z),
        }
    }

    /// glam's `max_element`: `max(max(x, y), z)` with `if a > b { a } else { b }`.
    #[inline(always)]
    pub fn max_element(self) -> F8 {
        let xy = F8::select(self.x.gt(self.y), self.x, self.y);
        F8::select(xy.gt(self.z), xy, self.z)
    }

    #[inline(always)]
    fn map(self, f: impl Fn(F8) -> F8) -> V8 {
        V8 {
            x: f(self.x),
            y: f(self.y),
            z: f(self.z),
        }
    }

    #[inline(always)]
    fn zip(self, o: V8, f: impl Fn(F8, F8) -> F8) -> V8 {
        V8 {
            x: f(self.x, o.x),
            y: f(self.y, o.y),
            z: f(self.z, o.z),
        }
    }
}

impl Add for V8 {
    type Output = V8;
    #[inline(always)]
    fn add(self, o: V8) -> V8 {
        self.zip(o, |a, b| a + b)
    }
}

impl Sub for V8 {
    type Output = V8;
    #[inline(always)]
    fn sub(self, o: V8) -> V8 {
        self.zip(o, |a, b| a - b)
    }
}

impl Mul for V8 {
    type Output = V8;
    #[inline(always)]
    fn mul(self, o: V8) -> V8 {
        self.zip(o, |a, b| a * b)
    }
}

impl Neg for V8 {
    type Output = V8;
    #[inline(always)]
    fn neg(self) -> V8 {
        self.map(|c| -c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_match_scalar_operations() {
        let a = F8([1.5, -2.0, 0.0, -0.0, f32::INFINITY, f32::NAN, 3.0, 1e-30]);
        let b = F8([0.5, 4.0, -1.0, 2.0, 1.0, 1.0, f32::NEG_INFINITY, 7.0]);
        for i in 0..W {
            let (x, y) = (a.0[i], b.0[i]);
            assert_eq!((a + b).0[i].to_bits(), (x + y).to_bits());
            assert_eq!((a * b).0[i].to_bits(), (x * y).to_bits());
            assert_eq!((a / b).0[i].to_bits(), (x / y).to_bits());
            assert_eq!(a.max(b).0[i].to_bits(), x.max(y).to_bits());
            assert_eq!(a.sign().0[i].to_bits(), 1.0f32.copysign(x).to_bits());
            assert_eq!(a.lt(b).get(i), x < y);
        }
    }

    #[test]
    fn step_matches_next_float() {
        let v = F8([
            0.0,
            -0.0,
            1.0,
            -1.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1e-45,
            -1e-45,
        ]);
        let up = v.step(M8::ALL, M8::NONE);
        let down = v.step(M8::NONE, M8::ALL);
        for i in 0..W {
            let x = v.0[i];
            if x.is_infinite() {
                assert!(up.0[i] == x || x < 0.0 && up.0[i] == f32::MIN);
                assert!(down.0[i] == x || x > 0.0 && down.0[i] == f32::MAX);
                continue;
            }
            assert!(
                up.0[i] > x && down.0[i] < x,
                "{x}: {} {}",
                up.0[i],
                down.0[i]
            );
            assert_eq!(x.next_up(), up.0[i]);
            assert_eq!(x.next_down(), down.0[i]);
        }
        assert_eq!(v.step(M8::NONE, M8::NONE), v);
    }

    #[test]
    fn vector_dot_and_max_follow_glam() {
        let p = [Vec3::new(1.0, 2.0, 3.0), Vec3::new(-0.1, 0.7, 1e8)];
        let q = [Vec3::new(0.3, -5.0, 0.25), Vec3::new(9.0, 1e-8, -1e-8)];
        let a = V8::from_fn(|i| p[i % 2]);
        let b = V8::from_fn(|i| q[i % 2]);
        for i in 0..W {
            assert_eq!(a.dot(b).0[i].to_bits(), p[i % 2].dot(q[i % 2]).to_bits());
            assert_eq!(a.max_element().0[i], p[i % 2].max_element());
        }
    }
}
