//! Lane vectors (eight or sixteen lanes) for shading several paths per instruction.
//!
//! [`Fx<N>`], [`Mx<N>`] and [`Vx<N>`] are plain arrays whose operations are loops over their `N`
//! lanes; with AVX2 enabled (`.cargo/config.toml` builds for x86-64-v3) each eight-lane loop
//! compiles to one vector instruction (a sixteen-lane one to one AVX-512 instruction in the
//! copies compiled with it), and without either the same code runs lane by lane. Every operation is the IEEE
//! operation of the scalar code it mirrors, in the same order, so a lane computes bit for bit
//! what the scalar path computes (see `integrator::path`).
//!
//! Vector arithmetic follows glam's `Vec3` operation order (`dot` is `(x·x + y·y) + z·z`), which
//! is what makes the lanes agree with the scalar integrator.

// Lane loops index several lane arrays at once; iterators would hide that.
#![allow(clippy::needless_range_loop)]

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

use glam::Vec3;

/// Lanes per vector of the AVX2 build (eight `f32` in a 256-bit register).
pub const W: usize = 8;

/// `N` `f32` lanes.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct Fx<const N: usize>(pub [f32; N]);

/// `N` lane flags, each all ones (set) or all zeros, as vector comparisons produce them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(32))]
pub struct Mx<const N: usize>([i32; N]);

/// `N` 3-vectors, one per lane, stored by component.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vx<const N: usize> {
    /// x components.
    pub x: Fx<N>,
    /// y components.
    pub y: Fx<N>,
    /// z components.
    pub z: Fx<N>,
}

/// Eight `f32` lanes.
pub type F8 = Fx<8>;
/// Eight lane flags.
pub type M8 = Mx<8>;
/// Eight 3-vectors.
pub type V8 = Vx<8>;

macro_rules! lanewise {
    ($a:expr, |$i:ident| $e:expr) => {{
        let mut r = $a;
        for $i in 0..N {
            r[$i] = $e;
        }
        r
    }};
}

/// `[f(0), f(1), …, f(N − 1)]`, as `std::array::from_fn` but a plain loop that is always
/// inlined: `from_fn` goes through `try_from_fn`, which the compiler may leave out of line (and
/// then outside an AVX-512 caller's target features).
#[inline(always)]
pub fn array<T: Copy + Default, const N: usize>(mut f: impl FnMut(usize) -> T) -> [T; N] {
    let mut r = [T::default(); N];
    for (i, x) in r.iter_mut().enumerate() {
        *x = f(i);
    }
    r
}

macro_rules! f8_binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $tr for Fx<N> {
            type Output = Fx<N>;
            #[inline(always)]
            fn $f(self, o: Fx<N>) -> Fx<N> {
                Fx(lanewise!([0.0; N], |i| self.0[i] $op o.0[i]))
            }
        }
        impl<const N: usize> $tr<f32> for Fx<N> {
            type Output = Fx<N>;
            #[inline(always)]
            fn $f(self, o: f32) -> Fx<N> {
                Fx(lanewise!([0.0; N], |i| self.0[i] $op o))
            }
        }
        impl<const N: usize> $tr<Fx<N>> for f32 {
            type Output = Fx<N>;
            #[inline(always)]
            fn $f(self, o: Fx<N>) -> Fx<N> {
                Fx(lanewise!([0.0; N], |i| self $op o.0[i]))
            }
        }
    };
}

f8_binop!(Add, add, +);
f8_binop!(Sub, sub, -);
f8_binop!(Mul, mul, *);
f8_binop!(Div, div, /);

impl<const N: usize> Neg for Fx<N> {
    type Output = Fx<N>;
    #[inline(always)]
    fn neg(self) -> Fx<N> {
        Fx(lanewise!([0.0; N], |i| -self.0[i]))
    }
}

macro_rules! f8_cmp {
    ($f:ident, $op:tt) => {
        #[doc = concat!("Lanes where `self ", stringify!($op), " o`.")]
        #[inline(always)]
        pub fn $f(self, o: Fx<N>) -> Mx<N> {
            Mx(lanewise!([0; N], |i| -((self.0[i] $op o.0[i]) as i32)))
        }
    };
}

impl<const N: usize> Fx<N> {
    /// Every lane `v`.
    #[inline(always)]
    pub fn splat(v: f32) -> Fx<N> {
        Fx([v; N])
    }

    /// Lane `i` is `f(i)`.
    #[inline(always)]
    pub fn from_fn(f: impl FnMut(usize) -> f32) -> Fx<N> {
        Fx(array(f))
    }

    /// Square root.
    #[inline(always)]
    pub fn sqrt(self) -> Fx<N> {
        Fx(lanewise!([0.0; N], |i| self.0[i].sqrt()))
    }

    /// Absolute value.
    #[inline(always)]
    pub fn abs(self) -> Fx<N> {
        Fx(lanewise!([0.0; N], |i| self.0[i].abs()))
    }

    /// `f32::max` per lane (a NaN lane takes the other operand).
    #[inline(always)]
    pub fn max(self, o: Fx<N>) -> Fx<N> {
        Fx(lanewise!([0.0; N], |i| self.0[i].max(o.0[i])))
    }

    /// `f32::min` per lane (a NaN lane takes the other operand).
    #[inline(always)]
    pub fn min(self, o: Fx<N>) -> Fx<N> {
        Fx(lanewise!([0.0; N], |i| self.0[i].min(o.0[i])))
    }

    /// `1.0` with the sign of each lane (`f32::copysign`).
    #[inline(always)]
    pub fn sign(self) -> Fx<N> {
        Fx(lanewise!([0.0; N], |i| 1.0f32.copysign(self.0[i])))
    }

    /// Lanes that are neither infinite nor NaN.
    #[inline(always)]
    pub fn is_finite(self) -> Mx<N> {
        Mx(lanewise!([0; N], |i| -(self.0[i].is_finite() as i32)))
    }

    /// `a` where `m` is set, else `b`.
    #[inline(always)]
    pub fn select(m: Mx<N>, a: Fx<N>, b: Fx<N>) -> Fx<N> {
        Fx(lanewise!([0.0; N], |i| if m.0[i] < 0 {
            a.0[i]
        } else {
            b.0[i]
        }))
    }

    /// The next representable value towards +∞ where `up` is set and towards −∞ where `down`
    /// is set (pbrt's `NextFloatUp`/`NextFloatDown`: infinities stay, zeros of either sign step
    /// to the smallest subnormal), else unchanged.
    #[inline(always)]
    pub fn step(self, up: Mx<N>, down: Mx<N>) -> Fx<N> {
        // Integer masks only (no branches, no selects of bools), so the loop vectorises.
        #[inline(always)]
        fn m(c: bool) -> i32 {
            -(c as i32)
        }
        let (up, down) = (up.0, down.0);
        Fx(lanewise!([0.0; N], |i| {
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

impl<const N: usize> Mx<N> {
    /// No lane set.
    pub const NONE: Mx<N> = Mx([0; N]);

    /// Every lane set.
    pub const ALL: Mx<N> = Mx([-1; N]);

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

    /// Lane `i` set where `f(i)` (a branch-free loop when `f` is).
    #[inline(always)]
    pub fn from_fn(mut f: impl FnMut(usize) -> bool) -> Mx<N> {
        Mx(lanewise!([0; N], |i| -(f(i) as i32)))
    }

    /// The set lanes as bits (lane `i` is bit `i`), for visiting them with [`Bits`].
    #[inline(always)]
    pub fn bits(self) -> Bits {
        let mut b = 0u32;
        // Only the AVX loop below advances `at` (a build without AVX has none).
        #[cfg_attr(
            not(all(target_arch = "x86_64", target_feature = "avx")),
            allow(unused_mut)
        )]
        let mut at = 0;
        // Eight lanes per `vmovmskps` (the sign bits) where the build has AVX: the compiler
        // writes the loop below as variable shifts and a horizontal OR, which `perf` found
        // taking 5 % of the wide wave's shading.
        #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
        while at + 8 <= N {
            use std::arch::x86_64::{_mm256_loadu_ps, _mm256_movemask_ps};
            // SAFETY: AVX is enabled at compile time, and lanes `at..at + 8` are in the array.
            let m = unsafe { _mm256_movemask_ps(_mm256_loadu_ps(self.0.as_ptr().add(at).cast())) };
            b |= (m as u32) << at;
            at += 8;
        }
        for i in at..N {
            b |= ((self.0[i] < 0) as u32) << i;
        }
        Bits(b)
    }
}

/// The most elements (rows × columns) a table read by [`gather_column`] may have: its offsets
/// are 32-bit.
pub const MAX_GATHER_ELEMENTS: usize = i32::MAX as usize;

/// Column `k` of the rows `idx` of a table: lane `i` is `rows[idx[i]][k]`, an index past the
/// end reading the last row. The loop has no branch and computes 32-bit offsets, so with AVX2
/// or AVX-512 it compiles to one `vgatherdps` instead of one scalar load and lane insert per
/// lane (whose vector reload would wait for the lane stores to retire) or, with 64-bit
/// offsets, two gathers of half the lanes each and their shuffles.
///
/// # Panics
/// If `rows` is empty, `k >= S`, or the table has more than [`MAX_GATHER_ELEMENTS`] elements
/// (callers bound their tables: a wave's batches by its size, the scenes it shades by their
/// triangle count, ray packets by splitting batches).
#[inline(always)]
pub fn gather_column<T: Copy + Default, const N: usize, const S: usize>(
    rows: &[[T; S]],
    idx: &[u32; N],
    k: usize,
) -> [T; N] {
    assert!(!rows.is_empty() && k < S && rows.len() <= MAX_GATHER_ELEMENTS / S);
    let flat = rows.as_flattened();
    let last = (rows.len() - 1) as u32;
    array(|l| {
        // At most `last · S + k < rows.len() · S <= i32::MAX`.
        let at = idx[l].min(last) as i32 * S as i32 + k as i32;
        // SAFETY: `0 <= at < flat.len()` (above).
        unsafe { *flat.get_unchecked(at as usize) }
    })
}

/// [`gather_column`] of `f32` rows as lanes.
#[inline(always)]
pub fn gather<const N: usize, const S: usize>(
    rows: &[[f32; S]],
    idx: &[u32; N],
    k: usize,
) -> Fx<N> {
    Fx(gather_column(rows, idx, k))
}

/// [`gather`] of the three columns `k..k + 3` as vectors.
#[inline(always)]
pub fn gather3<const N: usize, const S: usize>(
    rows: &[[f32; S]],
    idx: &[u32; N],
    k: usize,
) -> Vx<N> {
    Vx {
        x: gather(rows, idx, k),
        y: gather(rows, idx, k + 1),
        z: gather(rows, idx, k + 2),
    }
}

/// The set lanes of a mask, lowest first: one loop exit per set of lanes instead of a branch
/// per lane, for the rare events handled lane by lane.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bits(pub u32);

impl Iterator for Bits {
    type Item = usize;
    #[inline(always)]
    fn next(&mut self) -> Option<usize> {
        if self.0 == 0 {
            return None;
        }
        let i = self.0.trailing_zeros() as usize;
        self.0 &= self.0 - 1;
        Some(i)
    }
}

impl<const N: usize> BitAnd for Mx<N> {
    type Output = Mx<N>;
    #[inline(always)]
    fn bitand(self, o: Mx<N>) -> Mx<N> {
        Mx(lanewise!([0; N], |i| self.0[i] & o.0[i]))
    }
}

impl<const N: usize> BitOr for Mx<N> {
    type Output = Mx<N>;
    #[inline(always)]
    fn bitor(self, o: Mx<N>) -> Mx<N> {
        Mx(lanewise!([0; N], |i| self.0[i] | o.0[i]))
    }
}

impl<const N: usize> Not for Mx<N> {
    type Output = Mx<N>;
    #[inline(always)]
    fn not(self) -> Mx<N> {
        Mx(lanewise!([0; N], |i| !self.0[i]))
    }
}

impl<const N: usize> Vx<N> {
    /// Every lane zero.
    pub const ZERO: Vx<N> = Vx {
        x: Fx([0.0; N]),
        y: Fx([0.0; N]),
        z: Fx([0.0; N]),
    };

    /// Every lane `v`.
    #[inline(always)]
    pub fn splat(v: Vec3) -> Vx<N> {
        Vx {
            x: Fx::<N>::splat(v.x),
            y: Fx::<N>::splat(v.y),
            z: Fx::<N>::splat(v.z),
        }
    }

    /// Lane `i` is `f(i)`.
    #[inline(always)]
    pub fn from_fn(mut f: impl FnMut(usize) -> Vec3) -> Vx<N> {
        let mut r = Vx::<N>::ZERO;
        for i in 0..N {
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
    pub fn dot(self, o: Vx<N>) -> Fx<N> {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// Per-component absolute value.
    #[inline(always)]
    pub fn abs(self) -> Vx<N> {
        self.map(Fx::<N>::abs)
    }

    /// Each component times the lane's scalar.
    #[inline(always)]
    pub fn scale(self, s: Fx<N>) -> Vx<N> {
        self.map(|c| c * s)
    }

    /// Each component divided by the lane's scalar.
    #[inline(always)]
    pub fn div_scalar(self, s: Fx<N>) -> Vx<N> {
        self.map(|c| c / s)
    }

    /// Lanes whose three components are finite.
    #[inline(always)]
    pub fn is_finite(self) -> Mx<N> {
        self.x.is_finite() & self.y.is_finite() & self.z.is_finite()
    }

    /// Lanes whose three components are zero (`Vec3 == Vec3::ZERO`).
    #[inline(always)]
    pub fn is_zero(self) -> Mx<N> {
        let z = Fx::<N>::splat(0.0);
        self.x.eq(z) & self.y.eq(z) & self.z.eq(z)
    }

    /// `a` where `m` is set, else `b`.
    #[inline(always)]
    pub fn select(m: Mx<N>, a: Vx<N>, b: Vx<N>) -> Vx<N> {
        Vx {
            x: Fx::<N>::select(m, a.x, b.x),
            y: Fx::<N>::select(m, a.y, b.y),
            z: Fx::<N>::select(m, a.z, b.z),
        }
    }

    /// glam's `max_element`: `max(max(x, y), z)` with `if a > b { a } else { b }`.
    #[inline(always)]
    pub fn max_element(self) -> Fx<N> {
        let xy = Fx::<N>::select(self.x.gt(self.y), self.x, self.y);
        Fx::<N>::select(xy.gt(self.z), xy, self.z)
    }

    #[inline(always)]
    fn map(self, f: impl Fn(Fx<N>) -> Fx<N>) -> Vx<N> {
        Vx {
            x: f(self.x),
            y: f(self.y),
            z: f(self.z),
        }
    }

    #[inline(always)]
    fn zip(self, o: Vx<N>, f: impl Fn(Fx<N>, Fx<N>) -> Fx<N>) -> Vx<N> {
        Vx {
            x: f(self.x, o.x),
            y: f(self.y, o.y),
            z: f(self.z, o.z),
        }
    }
}

impl<const N: usize> Add for Vx<N> {
    type Output = Vx<N>;
    #[inline(always)]
    fn add(self, o: Vx<N>) -> Vx<N> {
        self.zip(o, |a, b| a + b)
    }
}

impl<const N: usize> Sub for Vx<N> {
    type Output = Vx<N>;
    #[inline(always)]
    fn sub(self, o: Vx<N>) -> Vx<N> {
        self.zip(o, |a, b| a - b)
    }
}

impl<const N: usize> Mul for Vx<N> {
    type Output = Vx<N>;
    #[inline(always)]
    fn mul(self, o: Vx<N>) -> Vx<N> {
        self.zip(o, |a, b| a * b)
    }
}

impl<const N: usize> Neg for Vx<N> {
    type Output = Vx<N>;
    #[inline(always)]
    fn neg(self) -> Vx<N> {
        self.map(|c| -c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_match_scalar_operations() {
        let a = Fx([1.5, -2.0, 0.0, -0.0, f32::INFINITY, f32::NAN, 3.0, 1e-30]);
        let b = Fx([0.5, 4.0, -1.0, 2.0, 1.0, 1.0, f32::NEG_INFINITY, 7.0]);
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
    fn mask_bits_visit_the_set_lanes() {
        let m = Mx::<16>::from_fn(|i| i % 3 == 0 || i == 7);
        let lanes: Vec<usize> = m.bits().collect();
        assert_eq!(lanes, [0, 3, 6, 7, 9, 12, 15]);
        assert_eq!(Mx::<8>::NONE.bits().count(), 0);
        assert_eq!(Mx::<8>::ALL.bits().0, 0xff);
    }

    #[test]
    fn step_matches_next_float() {
        let v = Fx([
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
