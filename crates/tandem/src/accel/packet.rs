//! Ray packets against every triangle: closest hits and occlusion for scenes small enough that
//! a hierarchy does not pay.
//!
//! In a closed room of a few dozen triangles (the Cornell box) a ray's segment overlaps most leaf
//! boxes, so a BVH walk spends its time on node tests, sorting and mispredicted branches for
//! about one and a half leaf packets per ray. Here eight rays at a time (sixteen where the
//! processor has AVX-512) are tested against the triangles, with few branches that depend on the
//! geometry.
//!
//! The watertight test needs each ray's axis permutation (`kz` the largest direction component,
//! `kx`/`ky` swapped when it is negative), so the batch is first sorted into the six permutation
//! classes; within a packet every lane shares the permutation and only the shear differs. Within
//! a class the rays are ordered by the cell of their origin in a 4 × 4 × 4 grid over the scene's
//! box (a stable counting sort, so otherwise in the caller's order), which makes a packet's
//! segments overlap fewer groups.
//!
//! The triangles are grouped by the Wide8 tree's leaves, each group with its bounding box and
//! its own distinct vertices and edges. A packet first tests each group's box against its
//! segments (the Wide8 node's conservative slab test) and skips the groups no lane reaches; lanes
//! that miss a box are masked out of its triangles. In every group still needed:
//!
//! 1. every distinct vertex is sheared once (`x = (p_kx − o_kx) − Sx·(p_kz − o_kz)`, …), not
//!    once per triangle that uses it (the Cornell box has 28 distinct vertices for 108
//!    corners);
//! 2. every distinct edge's function `E(p, q) = q_x·p_y − q_y·p_x` is computed once; the
//!    triangle on the other side uses `E(q, p) = −E(p, q)`, which is exact in floating point
//!    (the two products are the same numbers, and `a − b = −(b − a)`);
//! 3. every triangle's three edge functions give its lanes inside the triangle (all signs equal)
//!    and those with an exact zero (any product zero: the scalar test decides them); triangles
//!    with any such lane are appended to a list without a branch.
//!
//! Then (4.) only the listed triangles get the distance and the range test, only those with a
//! lane still in the running the `t` error bound, and the closest hit is kept by blends in
//! registers.
//!
//! The kernel (phases 1–4 and the batch loops) is one file, `packet/kernel.rs`, compiled twice:
//! as `x8` with eight lanes of [`f8::F8`] (AVX2, or plain arrays without it), the build for
//! every machine, and as `x16` with sixteen lanes of `f16::F16` (`__m512`, comparisons in
//! `__mmask16`) inside `#[target_feature]` functions that run when [`isa::active`] is AVX-512
//! (`TANDEM_ISA=avx2` keeps `x8`; `TANDEM_PACKET_LANES=8` runs `x8` with EVEX encoding in the
//! AVX-512 build, for comparisons: docs/performance.md measured no difference in speed). Both
//! builds give the same bits (a unit test compares them).
//! Each thread keeps its sort arrays and packet scratch between batches.
//!
//! Every value is produced by exactly the floating-point operations of
//! [`WatertightRay::intersect`](crate::geometry::triangle::WatertightRay::intersect) in the same
//! order (only shared), lanes whose edge functions
//! are exactly zero (or whose product of edge functions underflows or is NaN, a superset) are
//! decided by that scalar test itself, and the `t` error bound is the same formula, so hits are
//! bit-identical to the tree traversals'. Among hits at exactly the same `t` (coincident
//! triangles) the lowest caller index wins, whatever the order of the groups, where the tree
//! may pick another. Occlusion answers are the tree's. (One known exception, in the Bvh2 walk:
//! a ray that grazes the shared edge of two faces meeting at an angle can hit the second face
//! at a `t` one ulp below the first, and obvhs's box test, which is not widened, may miss that
//! face's flat box and report the farther hit. The Wide8 walk had the same fault, culling with
//! the shrunken `tmax`; it now widens it as it widens the boxes' far distances.)

// Lane loops index several lane arrays at once; iterators would hide that.
#![allow(clippy::needless_range_loop)]

use std::collections::HashMap;

use glam::Vec3;

use crate::geometry::spawn::gamma;
use crate::geometry::{Hit, Ray};
use crate::isa;
use crate::lanes::{array, gather_column, Fx};

/// The triangles of a small scene in groups (the Wide8 tree's leaves), each with its shared
/// vertices and edges and a bounding box.
pub(crate) struct PacketScene {
    /// Distinct vertices of each group (equal bit patterns merged), per permutation class in
    /// permuted axis order `[p_kx, p_ky, p_kz]`: `verts[class][vertex]`.
    verts: [Vec<[f32; 3]>; 6],
    /// Distinct undirected edges `(p, q)`, `p < q` (vertex indices): edge `k`'s function
    /// `E(p, q)` goes to slot `2k` of the edge scratch, `−E(p, q) = E(q, p)` to slot `2k + 1`.
    edges: Vec<[u32; 2]>,
    /// Per triangle `(a, b, c)`: the edge slots of `e0 = E(b, c)`, `e1 = E(c, a)`,
    /// `e2 = E(a, b)`.
    tri_edges: Vec<[u32; 3]>,
    /// Per triangle: its vertex indices.
    tri_verts: Vec<[u32; 3]>,
    /// Vertices, for the scalar test of lanes with a zero edge function.
    tris: Vec<[Vec3; 3]>,
    /// The caller's index of each triangle.
    ids: Vec<u32>,
    /// The groups: consecutive ranges of vertices, edges and triangles.
    groups: Vec<Group>,
    /// Each group's box per permutation class, axes permuted like the vertices:
    /// `boxes[class][group] = [lo_kx, lo_ky, lo_kz, hi_kx, hi_ky, hi_kz]`.
    boxes: [Vec<[f32; 6]>; 6],
    /// Within a class, rays are ordered by the cell of their origin in a grid over the scene's
    /// bounding box, so that a packet's rays start near each other.
    grid: Grid,
}

/// One group of triangles: ends (exclusive) of its vertex, edge and triangle ranges, which
/// start where the previous group's end.
#[derive(Clone, Copy)]
struct Group {
    verts: u32,
    edges: u32,
    tris: u32,
}

/// The permutation class of a ray, `2 kz + swapped` in 0..6: `kz` is the axis of the largest
/// direction component and `swapped` whether it is negative, exactly as
/// [`WatertightRay::new`] chooses them (ties included).
#[inline(always)]
fn class_of(ray: &Ray) -> usize {
    let [dx, dy, dz] = ray.dir;
    let (ax, ay, az) = (dx.abs(), dy.abs(), dz.abs());
    // kz = ax > ay ? (ax > az ? 0 : 2) : (ay > az ? 1 : 2), in arithmetic: directions are
    // random along paths, so branches here would mispredict.
    let (xy, xz, yz) = ((ax > ay) as usize, (ax > az) as usize, (ay > az) as usize);
    let kz = xy * (2 - 2 * xz) + (1 - xy) * (2 - yz);
    // `dir[kz] < 0` from the three signs already in registers (no load indexed by `kz`,
    // which would wait for the comparisons).
    let neg = [
        (dx < 0.0) as usize,
        (dy < 0.0) as usize,
        (dz < 0.0) as usize,
    ];
    let swapped = (neg[0] & (kz == 0) as usize)
        | (neg[1] & (kz == 1) as usize)
        | (neg[2] & (kz == 2) as usize);
    2 * kz + swapped
}

/// The axis permutation `[kx, ky, kz]` of class `c`.
#[inline(always)]
fn permutation(c: usize) -> [usize; 3] {
    let kz = c / 2;
    let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
    if c % 2 == 1 {
        [ky, kx, kz]
    } else {
        [kx, ky, kz]
    }
}

/// Eight `f32` lanes: AVX2 where the build enables it, plain arrays otherwise. Both forms do
/// the same IEEE operations lane by lane, so results do not depend on which is compiled.
mod f8 {
    /// `__m256` lanes. Compiled on every x86-64 build: where the build does not enable AVX2 (a
    /// dependent crate's), only the `#[target_feature(enable = "avx2,fma")]` copy of the kernel
    /// (`x8avx2`) uses them, and the `#[inline(always)]` methods and their intrinsics inline
    /// there.
    #[cfg(target_arch = "x86_64")]
    pub(crate) mod avx2 {
        use std::arch::x86_64::*;

        #[derive(Clone, Copy)]
        pub(crate) struct F8(__m256);

        // SAFETY (every `unsafe` block below): the code that uses these is compiled with AVX2
        // (the build's target features, or the `#[target_feature]` functions of `x8avx2` and
        // `x8`, which run only where the processor has it), and loads and stores cover one
        // whole `[f32; 8]`.
        impl F8 {
            #[inline(always)]
            pub(crate) fn splat(x: f32) -> F8 {
                unsafe { F8(_mm256_set1_ps(x)) }
            }
            #[inline(always)]
            pub(crate) fn load(a: &[f32; 8]) -> F8 {
                unsafe { F8(_mm256_loadu_ps(a.as_ptr())) }
            }
            #[inline(always)]
            pub(crate) fn store(self, a: &mut [f32; 8]) {
                unsafe { _mm256_storeu_ps(a.as_mut_ptr(), self.0) }
            }
            #[inline(always)]
            pub(crate) fn add(self, b: F8) -> F8 {
                unsafe { F8(_mm256_add_ps(self.0, b.0)) }
            }
            #[inline(always)]
            pub(crate) fn sub(self, b: F8) -> F8 {
                unsafe { F8(_mm256_sub_ps(self.0, b.0)) }
            }
            #[inline(always)]
            pub(crate) fn mul(self, b: F8) -> F8 {
                unsafe { F8(_mm256_mul_ps(self.0, b.0)) }
            }
            #[inline(always)]
            pub(crate) fn div(self, b: F8) -> F8 {
                unsafe { F8(_mm256_div_ps(self.0, b.0)) }
            }
            /// `a > b ? a : b` per lane (`maxps`).
            #[inline(always)]
            pub(crate) fn max(self, b: F8) -> F8 {
                unsafe { F8(_mm256_max_ps(self.0, b.0)) }
            }
            /// `a < b ? a : b` per lane (`minps`).
            #[inline(always)]
            pub(crate) fn min(self, b: F8) -> F8 {
                unsafe { F8(_mm256_min_ps(self.0, b.0)) }
            }
            #[inline(always)]
            pub(crate) fn abs(self) -> F8 {
                unsafe { F8(_mm256_andnot_ps(_mm256_set1_ps(-0.0), self.0)) }
            }
            #[inline(always)]
            pub(crate) fn neg(self) -> F8 {
                unsafe { F8(_mm256_xor_ps(_mm256_set1_ps(-0.0), self.0)) }
            }
            #[inline(always)]
            pub(crate) fn xor(self, b: F8) -> F8 {
                unsafe { F8(_mm256_xor_ps(self.0, b.0)) }
            }
            #[inline(always)]
            pub(crate) fn or(self, b: F8) -> F8 {
                unsafe { F8(_mm256_or_ps(self.0, b.0)) }
            }
            #[inline(always)]
            pub(crate) fn and(self, b: F8) -> F8 {
                unsafe { F8(_mm256_and_ps(self.0, b.0)) }
            }
            /// Lanes `a > b` (ordered) as an all-ones mask.
            #[inline(always)]
            pub(crate) fn gt(self, b: F8) -> F8 {
                unsafe { F8(_mm256_cmp_ps::<_CMP_GT_OQ>(self.0, b.0)) }
            }
            #[inline(always)]
            pub(crate) fn lt(self, b: F8) -> F8 {
                unsafe { F8(_mm256_cmp_ps::<_CMP_LT_OQ>(self.0, b.0)) }
            }
            #[inline(always)]
            pub(crate) fn le(self, b: F8) -> F8 {
                unsafe { F8(_mm256_cmp_ps::<_CMP_LE_OQ>(self.0, b.0)) }
            }
            /// Lanes `a != b`, ordered (false for NaN).
            #[inline(always)]
            pub(crate) fn ne(self, b: F8) -> F8 {
                unsafe { F8(_mm256_cmp_ps::<_CMP_NEQ_OQ>(self.0, b.0)) }
            }
            /// Lanes `a == b` or unordered (true for NaN).
            #[inline(always)]
            pub(crate) fn eq_or_nan(self, b: F8) -> F8 {
                unsafe { F8(_mm256_cmp_ps::<_CMP_EQ_UQ>(self.0, b.0)) }
            }
            /// Lanes `a == b`, ordered.
            #[inline(always)]
            pub(crate) fn eq(self, b: F8) -> F8 {
                unsafe { F8(_mm256_cmp_ps::<_CMP_EQ_OQ>(self.0, b.0)) }
            }
            /// Lanes where the bits of `a` are less than those of `b`, as `i32`.
            #[inline(always)]
            pub(crate) fn lt_i32(self, b: F8) -> F8 {
                unsafe {
                    F8(_mm256_castsi256_ps(_mm256_cmpgt_epi32(
                        _mm256_castps_si256(b.0),
                        _mm256_castps_si256(self.0),
                    )))
                }
            }
            /// The sign bits as a lane mask.
            #[inline(always)]
            pub(crate) fn signs(self) -> u32 {
                unsafe { _mm256_movemask_ps(self.0) as u32 }
            }
            /// `mask ? b : self` per lane (`mask` all-ones or zero lanes).
            #[inline(always)]
            pub(crate) fn select(self, b: F8, mask: F8) -> F8 {
                unsafe { F8(_mm256_blendv_ps(self.0, b.0, mask.0)) }
            }
            /// The lanes of an all-ones mask as bits `0..8`.
            #[inline(always)]
            pub(crate) fn bits(self) -> u32 {
                self.signs()
            }
            /// All-ones lanes where bit `i` of `bits` is set.
            #[inline(always)]
            pub(crate) fn from_bits(bits: u32) -> F8 {
                unsafe {
                    let lane = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
                    let m = _mm256_and_si256(_mm256_set1_epi32(bits as i32), lane);
                    F8(_mm256_castsi256_ps(_mm256_cmpeq_epi32(m, lane)))
                }
            }
        }
    }

    /// Plain arrays, for builds without AVX2 at compile time.
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    mod plain {
        #[derive(Clone, Copy)]
        pub(crate) struct F8([f32; 8]);

        #[inline(always)]
        fn map2(a: F8, b: F8, f: impl Fn(f32, f32) -> f32) -> F8 {
            F8(std::array::from_fn(|i| f(a.0[i], b.0[i])))
        }
        #[inline(always)]
        fn bits2(a: F8, b: F8, f: impl Fn(u32, u32) -> u32) -> F8 {
            map2(a, b, |x, y| f32::from_bits(f(x.to_bits(), y.to_bits())))
        }
        #[inline(always)]
        fn mask(c: bool) -> f32 {
            f32::from_bits(if c { u32::MAX } else { 0 })
        }

        impl F8 {
            #[inline(always)]
            pub(crate) fn splat(x: f32) -> F8 {
                F8([x; 8])
            }
            #[inline(always)]
            pub(crate) fn load(a: &[f32; 8]) -> F8 {
                F8(*a)
            }
            #[inline(always)]
            pub(crate) fn store(self, a: &mut [f32; 8]) {
                *a = self.0;
            }
            #[inline(always)]
            pub(crate) fn add(self, b: F8) -> F8 {
                map2(self, b, |x, y| x + y)
            }
            #[inline(always)]
            pub(crate) fn sub(self, b: F8) -> F8 {
                map2(self, b, |x, y| x - y)
            }
            #[inline(always)]
            pub(crate) fn mul(self, b: F8) -> F8 {
                map2(self, b, |x, y| x * y)
            }
            #[inline(always)]
            pub(crate) fn div(self, b: F8) -> F8 {
                map2(self, b, |x, y| x / y)
            }
            /// `a > b ? a : b` per lane (`maxps`).
            #[inline(always)]
            pub(crate) fn max(self, b: F8) -> F8 {
                map2(self, b, |x, y| if x > y { x } else { y })
            }
            /// `a < b ? a : b` per lane (`minps`).
            #[inline(always)]
            pub(crate) fn min(self, b: F8) -> F8 {
                map2(self, b, |x, y| if x < y { x } else { y })
            }
            #[inline(always)]
            pub(crate) fn abs(self) -> F8 {
                F8(self.0.map(f32::abs))
            }
            #[inline(always)]
            pub(crate) fn neg(self) -> F8 {
                F8(self.0.map(|x| -x))
            }
            #[inline(always)]
            pub(crate) fn xor(self, b: F8) -> F8 {
                bits2(self, b, |x, y| x ^ y)
            }
            #[inline(always)]
            pub(crate) fn or(self, b: F8) -> F8 {
                bits2(self, b, |x, y| x | y)
            }
            #[inline(always)]
            pub(crate) fn and(self, b: F8) -> F8 {
                bits2(self, b, |x, y| x & y)
            }
            /// Lanes `a > b` (ordered) as an all-ones mask.
            #[inline(always)]
            pub(crate) fn gt(self, b: F8) -> F8 {
                map2(self, b, |x, y| mask(x > y))
            }
            #[inline(always)]
            pub(crate) fn lt(self, b: F8) -> F8 {
                map2(self, b, |x, y| mask(x < y))
            }
            #[inline(always)]
            pub(crate) fn le(self, b: F8) -> F8 {
                map2(self, b, |x, y| mask(x <= y))
            }
            /// Lanes `a != b`, ordered (false for NaN).
            // Not `x != y`, which is true for NaN (clippy's `double_comparisons` suggests it).
            #[allow(clippy::double_comparisons)]
            #[inline(always)]
            pub(crate) fn ne(self, b: F8) -> F8 {
                map2(self, b, |x, y| mask(x < y || x > y))
            }
            /// Lanes `a == b` or unordered (true for NaN).
            #[allow(clippy::double_comparisons)]
            #[inline(always)]
            pub(crate) fn eq_or_nan(self, b: F8) -> F8 {
                map2(self, b, |x, y| mask(!(x < y || x > y)))
            }
            /// Lanes `a == b`, ordered.
            #[inline(always)]
            pub(crate) fn eq(self, b: F8) -> F8 {
                map2(self, b, |x, y| mask(x == y))
            }
            /// Lanes where the bits of `a` are less than those of `b`, as `i32`.
            #[inline(always)]
            pub(crate) fn lt_i32(self, b: F8) -> F8 {
                map2(self, b, |x, y| {
                    mask((x.to_bits() as i32) < (y.to_bits() as i32))
                })
            }
            /// The sign bits as a lane mask.
            #[inline(always)]
            pub(crate) fn signs(self) -> u32 {
                (0..8).fold(0, |m, i| m | ((self.0[i].to_bits() >> 31) << i))
            }
            /// `mask ? b : self` per lane (`mask` all-ones or zero lanes).
            #[inline(always)]
            pub(crate) fn select(self, b: F8, mask: F8) -> F8 {
                F8(std::array::from_fn(|i| {
                    if mask.0[i].to_bits() >> 31 != 0 {
                        b.0[i]
                    } else {
                        self.0[i]
                    }
                }))
            }
            /// The lanes of an all-ones mask as bits `0..8`.
            #[inline(always)]
            pub(crate) fn bits(self) -> u32 {
                self.signs()
            }
            /// All-ones lanes where bit `i` of `bits` is set.
            #[inline(always)]
            pub(crate) fn from_bits(bits: u32) -> F8 {
                F8(std::array::from_fn(|i| mask(bits >> i & 1 != 0)))
            }
        }
    }

    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    pub(crate) use avx2::F8;
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    pub(crate) use plain::F8;
}

/// Sixteen `f32` lanes in a `__m512` and their comparison masks in a `__mmask16`: the same IEEE
/// operations as [`f8::F8`], lane by lane. Only for code compiled with AVX-512 F and DQ (the
/// `x16` module's `#[target_feature]` functions): the methods are `#[inline(always)]` so that
/// they, and the intrinsics they call, inline there.
#[cfg(target_arch = "x86_64")]
mod f16 {
    use std::arch::x86_64::*;

    #[derive(Clone, Copy)]
    pub(crate) struct F16(__m512);

    /// A lane mask: bit `i` for lane `i`.
    #[derive(Clone, Copy)]
    pub(crate) struct M16(__mmask16);

    // SAFETY (every `unsafe` block below): these are called only from functions compiled with
    // `avx512f,avx512vl,avx512bw,avx512dq` and run where the processor has them (see `x16`),
    // and loads and stores cover one whole `[f32; 16]`.
    impl F16 {
        #[inline(always)]
        pub(crate) fn splat(x: f32) -> F16 {
            unsafe { F16(_mm512_set1_ps(x)) }
        }
        #[inline(always)]
        pub(crate) fn load(a: &[f32; 16]) -> F16 {
            unsafe { F16(_mm512_loadu_ps(a.as_ptr())) }
        }
        #[inline(always)]
        pub(crate) fn store(self, a: &mut [f32; 16]) {
            unsafe { _mm512_storeu_ps(a.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        pub(crate) fn add(self, b: F16) -> F16 {
            unsafe { F16(_mm512_add_ps(self.0, b.0)) }
        }
        #[inline(always)]
        pub(crate) fn sub(self, b: F16) -> F16 {
            unsafe { F16(_mm512_sub_ps(self.0, b.0)) }
        }
        #[inline(always)]
        pub(crate) fn mul(self, b: F16) -> F16 {
            unsafe { F16(_mm512_mul_ps(self.0, b.0)) }
        }
        #[inline(always)]
        pub(crate) fn div(self, b: F16) -> F16 {
            unsafe { F16(_mm512_div_ps(self.0, b.0)) }
        }
        /// `a > b ? a : b` per lane (`vmaxps`, as `maxps`).
        #[inline(always)]
        pub(crate) fn max(self, b: F16) -> F16 {
            unsafe { F16(_mm512_max_ps(self.0, b.0)) }
        }
        /// `a < b ? a : b` per lane (`vminps`).
        #[inline(always)]
        pub(crate) fn min(self, b: F16) -> F16 {
            unsafe { F16(_mm512_min_ps(self.0, b.0)) }
        }
        #[inline(always)]
        pub(crate) fn abs(self) -> F16 {
            unsafe { F16(_mm512_andnot_ps(_mm512_set1_ps(-0.0), self.0)) }
        }
        #[inline(always)]
        pub(crate) fn neg(self) -> F16 {
            unsafe { F16(_mm512_xor_ps(_mm512_set1_ps(-0.0), self.0)) }
        }
        #[inline(always)]
        pub(crate) fn xor(self, b: F16) -> F16 {
            unsafe { F16(_mm512_xor_ps(self.0, b.0)) }
        }
        #[inline(always)]
        pub(crate) fn or(self, b: F16) -> F16 {
            unsafe { F16(_mm512_or_ps(self.0, b.0)) }
        }
        /// Lanes `a > b` (ordered).
        #[inline(always)]
        pub(crate) fn gt(self, b: F16) -> M16 {
            unsafe { M16(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(self.0, b.0)) }
        }
        #[inline(always)]
        pub(crate) fn lt(self, b: F16) -> M16 {
            unsafe { M16(_mm512_cmp_ps_mask::<_CMP_LT_OQ>(self.0, b.0)) }
        }
        #[inline(always)]
        pub(crate) fn le(self, b: F16) -> M16 {
            unsafe { M16(_mm512_cmp_ps_mask::<_CMP_LE_OQ>(self.0, b.0)) }
        }
        /// Lanes `a != b`, ordered (false for NaN).
        #[inline(always)]
        pub(crate) fn ne(self, b: F16) -> M16 {
            unsafe { M16(_mm512_cmp_ps_mask::<_CMP_NEQ_OQ>(self.0, b.0)) }
        }
        /// Lanes `a == b` or unordered (true for NaN).
        #[inline(always)]
        pub(crate) fn eq_or_nan(self, b: F16) -> M16 {
            unsafe { M16(_mm512_cmp_ps_mask::<_CMP_EQ_UQ>(self.0, b.0)) }
        }
        /// Lanes `a == b`, ordered.
        #[inline(always)]
        pub(crate) fn eq(self, b: F16) -> M16 {
            unsafe { M16(_mm512_cmp_ps_mask::<_CMP_EQ_OQ>(self.0, b.0)) }
        }
        /// Lanes where the bits of `a` are less than those of `b`, as `i32`.
        #[inline(always)]
        pub(crate) fn lt_i32(self, b: F16) -> M16 {
            unsafe {
                M16(_mm512_cmplt_epi32_mask(
                    _mm512_castps_si512(self.0),
                    _mm512_castps_si512(b.0),
                ))
            }
        }
        /// The sign bits as a lane mask.
        #[inline(always)]
        pub(crate) fn signs(self) -> u32 {
            unsafe { _mm512_movepi32_mask(_mm512_castps_si512(self.0)) as u32 }
        }
        /// `mask ? b : self` per lane.
        #[inline(always)]
        pub(crate) fn select(self, b: F16, mask: M16) -> F16 {
            unsafe { F16(_mm512_mask_blend_ps(mask.0, self.0, b.0)) }
        }
    }

    impl M16 {
        #[inline(always)]
        pub(crate) fn and(self, b: M16) -> M16 {
            M16(self.0 & b.0)
        }
        #[inline(always)]
        pub(crate) fn or(self, b: M16) -> M16 {
            M16(self.0 | b.0)
        }
        /// The lanes as bits `0..16`.
        #[inline(always)]
        pub(crate) fn bits(self) -> u32 {
            self.0 as u32
        }
        /// The mask of the lanes whose bit is set in `bits`.
        #[inline(always)]
        pub(crate) fn from_bits(bits: u32) -> M16 {
            M16(bits as __mmask16)
        }
    }
}

/// `γ`-widening of the far slab distance of the group boxes, as in the Wide8 node test.
const FAR_SCALE: f32 = 1.0 + 2.0 * gamma(3);

/// What one packet asks.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Query {
    Closest,
    Occlusion,
}

impl PacketScene {
    /// The scene of the hittable triangles `valid` (indices into `triangles`), grouped as
    /// `groups` (the Wide8 leaves: caller's indices; a triangle in several groups is kept in
    /// the first, one in none gets a group of its own).
    pub(crate) fn new(triangles: &[[Vec3; 3]], valid: &[u32], groups: &[Vec<u32>]) -> PacketScene {
        let mut seen = std::collections::HashSet::new();
        let mut lists: Vec<Vec<u32>> = groups
            .iter()
            .map(|g| g.iter().copied().filter(|&i| seen.insert(i)).collect())
            .collect();
        let rest: Vec<u32> = valid.iter().copied().filter(|&i| seen.insert(i)).collect();
        lists.push(rest);
        lists.retain(|g| !g.is_empty());

        let mut verts: Vec<[f32; 3]> = Vec::new();
        let mut edges: Vec<[u32; 2]> = Vec::new();
        let mut tri_edges = Vec::new();
        let mut tri_verts = Vec::new();
        let mut tris = Vec::new();
        let mut ids = Vec::new();
        let mut out_groups = Vec::new();
        let mut world_boxes = Vec::new();
        for list in &lists {
            let mut vertex_of: HashMap<[u32; 3], u32> = HashMap::new();
            let mut edge_of: HashMap<[u32; 2], u32> = HashMap::new();
            let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
            for &i in list {
                assert!(i < i32::MAX as u32, "triangle indices are below 2^31");
                let t = triangles[i as usize];
                let tv = t.map(|p| {
                    lo = lo.min(p);
                    hi = hi.max(p);
                    let key = p.to_array().map(f32::to_bits);
                    *vertex_of.entry(key).or_insert_with(|| {
                        verts.push(p.to_array());
                        verts.len() as u32 - 1
                    })
                });
                let mut slot = |p: u32, q: u32| {
                    let key = [p.min(q), p.max(q)];
                    let k = *edge_of.entry(key).or_insert_with(|| {
                        edges.push(key);
                        edges.len() as u32 - 1
                    });
                    2 * k + (p > q) as u32
                };
                let [a, b, c] = tv;
                tri_edges.push([slot(b, c), slot(c, a), slot(a, b)]);
                tri_verts.push(tv);
                tris.push(t);
                ids.push(i);
            }
            out_groups.push(Group {
                verts: verts.len() as u32,
                edges: edges.len() as u32,
                tris: tris.len() as u32,
            });
            world_boxes.push((lo, hi));
        }
        let (lo, hi) = world_boxes
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(l, h), &(a, b)| {
                (l.min(a), h.max(b))
            });
        let grid = Grid::new(lo, hi, GRID_CELLS);
        let perm = |c: usize| {
            let [kx, ky, kz] = permutation(c);
            (
                verts.iter().map(|p| [p[kx], p[ky], p[kz]]).collect(),
                world_boxes
                    .iter()
                    .map(|(lo, hi)| [lo[kx], lo[ky], lo[kz], hi[kx], hi[ky], hi[kz]])
                    .collect(),
            )
        };
        let mut pv: [Vec<[f32; 3]>; 6] = Default::default();
        let mut pb: [Vec<[f32; 6]>; 6] = Default::default();
        for c in 0..6 {
            (pv[c], pb[c]) = perm(c);
        }
        PacketScene {
            verts: pv,
            edges,
            tri_edges,
            tri_verts,
            tris,
            ids,
            groups: out_groups,
            boxes: pb,
            grid,
        }
    }

    /// Bytes held.
    pub(crate) fn memory_bytes(&self) -> usize {
        6 * self.verts[0].len() * 12 + self.edges.len() * 8 + self.tris.len() * (36 + 24 + 4)
    }

    /// Closest hits of `rays` into `hits` (as long as `rays`).
    pub(crate) fn intersect_batch(&self, rays: &[Ray], hits: &mut [Hit]) {
        for (r, h) in rays.chunks(MAX_BATCH).zip(hits.chunks_mut(MAX_BATCH)) {
            closest_batch(self, r, h);
        }
    }

    /// Occlusion answers (1 blocked, 0 free) of `rays` into `out` (as long as `rays`).
    pub(crate) fn occluded_batch(&self, rays: &[Ray], out: &mut [u32]) {
        for (r, o) in rays.chunks(MAX_BATCH).zip(out.chunks_mut(MAX_BATCH)) {
            occlusion_batch(self, r, o);
        }
    }
}

/// The most rays the kernel takes at once: longer batches are traced in parts of this many, so
/// that the lane gathers of a batch's rays (eight `f32` each) stay within
/// [`lanes::MAX_GATHER_ELEMENTS`](crate::lanes::MAX_GATHER_ELEMENTS). The answers do not depend
/// on the split.
const MAX_BATCH: usize = 1 << 24;

/// Whether the AVX-512 build traces sixteen lanes (`true`, the default) or the eight-lane
/// kernel with EVEX encoding (`TANDEM_PACKET_LANES=8`, for comparisons). Read once.
#[cfg(target_arch = "x86_64")]
fn sixteen_lanes() -> bool {
    static SIXTEEN: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *SIXTEEN.get_or_init(|| std::env::var("TANDEM_PACKET_LANES").as_deref() != Ok("8"))
}

/// [`PacketScene::intersect_batch`]: sixteen lanes where [`isa::active`] is AVX-512, eight with
/// AVX2 (or plain arrays) otherwise.
fn closest_batch(scene: &PacketScene, rays: &[Ray], hits: &mut [Hit]) {
    #[cfg(target_arch = "x86_64")]
    if isa::active() == isa::Isa::Avx512 {
        // SAFETY: `active` is `Avx512` only when the processor reports every feature these
        // builds enable.
        unsafe {
            if sixteen_lanes() {
                x16::closest_batch(scene, rays, hits)
            } else {
                x8simd::closest_batch_evex(scene, rays, hits)
            }
        }
        return;
    }
    #[cfg(all(target_arch = "x86_64", not(target_feature = "avx2")))]
    if isa::avx2_fma() {
        // SAFETY: the processor has AVX2 and FMA.
        unsafe { x8avx2::closest_batch_avx2(scene, rays, hits) };
        return;
    }
    x8::closest_batch_in(scene, rays, hits)
}

/// [`PacketScene::occluded_batch`], with the lane width of [`closest_batch`].
fn occlusion_batch(scene: &PacketScene, rays: &[Ray], out: &mut [u32]) {
    #[cfg(target_arch = "x86_64")]
    if isa::active() == isa::Isa::Avx512 {
        // SAFETY: as in `closest_batch`.
        unsafe {
            if sixteen_lanes() {
                x16::occlusion_batch(scene, rays, out)
            } else {
                x8simd::occlusion_batch_evex(scene, rays, out)
            }
        }
        return;
    }
    #[cfg(all(target_arch = "x86_64", not(target_feature = "avx2")))]
    if isa::avx2_fma() {
        // SAFETY: the processor has AVX2 and FMA.
        unsafe { x8avx2::occlusion_batch_avx2(scene, rays, out) };
        return;
    }
    x8::occlusion_batch_in(scene, rays, out)
}

/// The eight-lane build of the kernel (`packet/kernel.rs`).
mod x8;

/// The eight-lane kernel with `__m256` lanes, for builds that do not enable AVX2 (a dependent
/// crate's): its `#[target_feature]` functions run where the processor has AVX2 and FMA (or
/// AVX-512), and then perform the operations of the AVX2 build.
#[cfg(all(target_arch = "x86_64", not(target_feature = "avx2")))]
mod x8avx2;

/// Where the eight-lane AVX-512 (EVEX) copies live: `x8` where the build has AVX2, `x8avx2`
/// otherwise (`__m256` lanes either way).
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
use x8 as x8simd;
#[cfg(all(target_arch = "x86_64", not(target_feature = "avx2")))]
use x8avx2 as x8simd;

/// The sixteen-lane build of the kernel (`packet/kernel.rs`).
#[cfg(target_arch = "x86_64")]
mod x16;

/// The class of rays that cannot hit anything (`accel::ray_is_traceable` is false), after the six
/// permutation classes.
const UNTRACEABLE: usize = 6;

/// Cells per axis of [`Grid`] (at most 4).
const GRID_CELLS: u32 = 4;

/// A grid of `cells³` cells over a box, for ordering rays by origin.
#[derive(Clone, Copy)]
struct Grid {
    lo: [f32; 3],
    /// `cells / (hi − lo)` per axis.
    scale: [f32; 3],
    cells: u32,
}

impl Grid {
    fn new(lo: Vec3, hi: Vec3, cells: u32) -> Grid {
        Grid {
            lo: lo.to_array(),
            scale: (Vec3::splat(cells as f32) / (hi - lo)).to_array(),
            cells,
        }
    }

    /// The cell of `p`, `x + 4y + 16z` in `0..64` (outside the box: the nearest cell, by the
    /// saturating float-to-integer conversion; NaN: cell 0).
    #[inline(always)]
    fn cell(&self, p: [f32; 3]) -> u16 {
        let c =
            |i: usize| ((((p[i] - self.lo[i]) * self.scale[i]) as u32).min(self.cells - 1)) as u16;
        c(0) | c(1) << 2 | c(2) << 4
    }
}

/// The sort key of `ray`: `64 ×` its class ([`class_or_untraceable`]) plus the [`Grid`] cell of
/// its origin.
#[inline(always)]
fn sort_key(ray: &Ray, grid: &Grid) -> u16 {
    (class_or_untraceable(ray) as u16) << 6 | grid.cell(ray.origin)
}

/// [`sort_key`] of every ray of `rays` into `keys` (as long), `N` rays at a time in vector
/// lanes (the ray fields gathered from the array of rays), the rest one by one. The keys are
/// exactly [`sort_key`]'s (a unit test compares them): the same comparisons, and the saturating
/// float-to-integer conversion of [`Grid::cell`] written as a clamp to `[0, cells − 1]`
/// (NaN to 0) and a truncation.
#[inline(always)]
fn sort_keys<const N: usize>(rays: &[Ray], grid: &Grid, keys: &mut [u16]) {
    assert_eq!(rays.len(), keys.len());
    let full = rays.len() / N * N;
    if full > 0 {
        let rows: &[[f32; 8]] = bytemuck::cast_slice(rays);
        let zero = Fx::<N>::splat(0.0);
        let top = Fx::<N>::splat((grid.cells - 1) as f32);
        // Gathers of rows 0..N of each chunk: offsets known at compile time.
        let iota: [u32; N] = array(|l| l as u32);
        for (chunk, out) in rows.chunks_exact(N).zip(keys.chunks_exact_mut(N)) {
            let col = |k: usize| Fx(gather_column(chunk, &iota, k));
            // `Ray` is `origin, tmin, dir, tmax`.
            let (o, d) = ([col(0), col(1), col(2)], [col(4), col(5), col(6)]);
            let (tmin, tmax) = (col(3), col(7));
            // `class_or_untraceable`.
            let finite = o[0].is_finite()
                & o[1].is_finite()
                & o[2].is_finite()
                & d[0].is_finite()
                & d[1].is_finite()
                & d[2].is_finite();
            let nonzero = !(d[0].eq(zero) & d[1].eq(zero) & d[2].eq(zero));
            let traceable = finite & nonzero & tmin.lt(tmax);
            // `class_of`: kz = ax > ay ? (ax > az ? 0 : 2) : (ay > az ? 1 : 2).
            let (ax, ay, az) = (d[0].abs(), d[1].abs(), d[2].abs());
            let (xy, xz, yz) = (ax.gt(ay), ax.gt(az), ay.gt(az));
            let kz0 = xy & xz;
            let kz1 = !xy & yz;
            let kz2 = !(kz0 | kz1);
            let swapped = (kz0 & d[0].lt(zero)) | (kz1 & d[1].lt(zero)) | (kz2 & d[2].lt(zero));
            let one = Fx::<N>::splat(1.0);
            let class = Fx::select(kz1, Fx::splat(2.0), zero)
                + Fx::select(kz2, Fx::splat(4.0), zero)
                + Fx::select(swapped, one, zero);
            let class = Fx::select(traceable, class, Fx::splat(UNTRACEABLE as f32));
            let cell = |i: usize| grid_cell_lanes(o[i], grid.lo[i], grid.scale[i], top);
            let (c0, c1, c2, cl) = (cell(0).0, cell(1).0, cell(2).0, class.0);
            for l in 0..N {
                // SAFETY: every value is finite, at least 0 and below 2³² (clamped above:
                // cells to `[0, cells − 1]`, the class to `0..=UNTRACEABLE`).
                let int = |x: f32| unsafe { x.to_int_unchecked::<u32>() };
                out[l] = (int(cl[l]) << 6 | int(c2[l]) << 4 | int(c1[l]) << 2 | int(c0[l])) as u16;
            }
        }
    }
    for (k, r) in keys[full..].iter_mut().zip(&rays[full..]) {
        *k = sort_key(r, grid);
    }
}

/// One axis of [`Grid::cell`] in lanes, before the truncation: `(o − lo) · scale` clamped to
/// `[0, top]` (`v > 0` is false for NaN, which gives 0). A function, not a closure: a closure
/// was compiled out of line, outside the AVX-512 build's target features.
#[inline(always)]
fn grid_cell_lanes<const N: usize>(o: Fx<N>, lo: f32, scale: f32, top: Fx<N>) -> Fx<N> {
    let zero = Fx::splat(0.0);
    let v = (o - Fx::splat(lo)) * Fx::splat(scale);
    let v = Fx::select(v.gt(zero), v, zero);
    Fx::select(v.lt(top), v, top)
}

/// The class of `ray`: [`class_of`] where [`ray_is_traceable`](super::ray_is_traceable), else
/// [`UNTRACEABLE`]. The same answers without branches (`&` and `|` of all the tests;
/// `tmin < tmax` is false when either is NaN).
#[inline(always)]
fn class_or_untraceable(ray: &Ray) -> u8 {
    let [ox, oy, oz] = ray.origin;
    let [dx, dy, dz] = ray.dir;
    let finite = ox.is_finite()
        & oy.is_finite()
        & oz.is_finite()
        & dx.is_finite()
        & dy.is_finite()
        & dz.is_finite();
    let nonzero = (dx != 0.0) | (dy != 0.0) | (dz != 0.0);
    let traceable = finite & nonzero & (ray.tmin < ray.tmax);
    if traceable {
        class_of(ray) as u8
    } else {
        UNTRACEABLE as u8
    }
}

/// The arrays of [`sort_by_class`], kept between batches.
#[derive(Default)]
struct SortBuffers {
    /// Each ray's sort key ([`sort_key`]).
    keys: Vec<u16>,
    /// Ray indices by key.
    order: Vec<u32>,
}

/// Parts of a batch counted and scattered side by side by [`sort_by_class`]: each part has its
/// own counters, so consecutive rays of one key do not wait on one counter's store.
const SORT_PARTS: usize = 4;

/// Sort keys: 64 origin cells for each of the six classes and [`UNTRACEABLE`].
const KEYS: usize = 64 * (UNTRACEABLE + 1);

/// Indices of all rays sorted by [`sort_key`] (a stable counting sort) into `buf.order`: the six
/// permutation classes, then [`UNTRACEABLE`], each ordered by origin cell. Class `c` is
/// `order[starts[c]..starts[c + 1]]`.
#[inline(always)]
fn sort_by_class<const N: usize>(rays: &[Ray], grid: &Grid, buf: &mut SortBuffers) -> [usize; 8] {
    let n = rays.len();
    buf.keys.clear();
    // Written by index into a buffer of the right length: `extend` would keep the length in
    // memory between iterations.
    buf.keys.resize(n, 0);
    sort_keys::<N>(rays, grid, &mut buf.keys);
    buf.order.resize(n, 0);
    let (keys, order) = (&buf.keys[..], &mut buf.order[..]);
    // Part `p` is rays `p·q .. (p + 1)·q` (the last one shorter).
    let q = n.div_ceil(SORT_PARTS);
    let mut count = [[0u32; KEYS]; SORT_PARTS];
    for i in 0..q {
        for (p, cp) in count.iter_mut().enumerate() {
            if let Some(&k) = keys.get(p * q + i) {
                cp[k as usize] += 1;
            }
        }
    }
    // Key by key, part by part: where each part's rays of each key go.
    let mut starts = [0usize; 8];
    let mut next = [[0u32; KEYS]; SORT_PARTS];
    let mut at = 0u32;
    for k in 0..KEYS {
        if k % 64 == 0 {
            starts[k / 64] = at as usize;
        }
        for p in 0..SORT_PARTS {
            next[p][k] = at;
            at += count[p][k];
        }
    }
    starts[7] = at as usize;
    for i in 0..q {
        for (p, np) in next.iter_mut().enumerate() {
            let j = p * q + i;
            if let Some(&k) = keys.get(j) {
                // SAFETY: `next[p][k]` stays below the start of the next key, at most `n`, the
                // length of `order`: part `p` holds `count[p][k]` rays of key `k`.
                unsafe { *order.get_unchecked_mut(np[k as usize] as usize) = j as u32 };
                np[k as usize] += 1;
            }
        }
    }
    starts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::{ray_is_traceable, Bvh, BvhOptions};
    use crate::geometry::triangle::WatertightRay;

    /// A small deterministic generator (xorshift64*) for the test rays and triangles.
    struct Gen(u64);

    impl Gen {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
        /// Uniform in `[0, 1)`.
        fn f(&mut self) -> f32 {
            (self.next() >> 40) as f32 / (1u64 << 24) as f32
        }
        fn range(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * self.f()
        }
        fn dir(&mut self) -> Vec3 {
            loop {
                let d = Vec3::new(
                    self.range(-1.0, 1.0),
                    self.range(-1.0, 1.0),
                    self.range(-1.0, 1.0),
                );
                if d.length_squared() > 1e-4 && d.length_squared() <= 1.0 {
                    return d;
                }
            }
        }
        /// Sign times a magnitude log-uniform in `1e-8..1e8`.
        fn wild(&mut self) -> f32 {
            let m = 10f32.powf(self.range(-8.0, 8.0));
            if self.next() & 1 == 0 {
                m
            } else {
                -m
            }
        }
    }

    /// A closed room with two blocks (36 triangles with shared vertices and edges) and random
    /// rays in it: uniform directions, rays aimed exactly at vertices and along edges, short
    /// segments, and a few untraceable ones.
    fn room(g: &mut Gen) -> (Vec<[Vec3; 3]>, Vec<Ray>) {
        let tris = crate::accel::room_triangles();
        let corners: Vec<Vec3> = tris.iter().flatten().copied().collect();
        let mut rays = Vec::new();
        for i in 0..3000 {
            let o = Vec3::new(
                g.range(-0.99, 0.99),
                g.range(-0.99, 0.99),
                g.range(-0.99, 0.99),
            );
            let target = match i % 4 {
                // A vertex, or a point of an edge (the segment between two corners of one
                // triangle), exactly.
                0 => corners[(g.next() % corners.len() as u64) as usize],
                1 => {
                    let t = tris[(g.next() % tris.len() as u64) as usize];
                    t[0].lerp(t[1], g.f())
                }
                _ => o + g.dir(),
            };
            let d = target - o;
            let (tmin, tmax) = match i % 7 {
                0 => (0.0, g.range(0.0, 2.0)),
                1 => (g.range(0.0, 0.5), f32::INFINITY),
                2 => (0.0, 1.0),
                _ => (0.0, f32::INFINITY),
            };
            rays.push(Ray::new(o, d, tmin, tmax));
        }
        rays.push(Ray::new(Vec3::ZERO, Vec3::ZERO, 0.0, 1.0));
        rays.push(Ray::new(Vec3::splat(f32::NAN), Vec3::X, 0.0, 1.0));
        (tris, rays)
    }

    /// Forty random triangles with coordinates of magnitude 1e-8..1e8 and rays from random
    /// points towards their vertices, edges and interiors.
    fn wild(g: &mut Gen) -> (Vec<[Vec3; 3]>, Vec<Ray>) {
        let tris: Vec<[Vec3; 3]> = (0..40)
            .map(|_| std::array::from_fn(|_| Vec3::new(g.wild(), g.wild(), g.wild())))
            .collect();
        let mut rays = Vec::new();
        for i in 0..3000 {
            let t = tris[(g.next() % tris.len() as u64) as usize];
            let o = match i % 3 {
                0 => Vec3::new(g.wild(), g.wild(), g.wild()),
                1 => Vec3::ZERO,
                _ => t[0] * 0.5 + Vec3::new(g.wild(), g.wild(), g.wild()),
            };
            let target = match i % 5 {
                0 => t[(i / 5) % 3],
                1 => t[0].lerp(t[1], g.f()),
                2 => t[0] * g.f() + t[1] * g.f() + t[2] * g.f(),
                _ => o + g.dir(),
            };
            let tmax = if i % 4 == 0 {
                g.range(0.0, 1.5)
            } else {
                f32::INFINITY
            };
            rays.push(Ray::new(o, target - o, 0.0, tmax));
        }
        (tris, rays)
    }

    #[test]
    #[cfg_attr(tandem_no_avx512, ignore = "this processor has no AVX-512")]
    fn sixteen_lanes_answer_as_eight_lanes() {
        #[cfg(target_arch = "x86_64")]
        let avx512 = isa::detected() == isa::Isa::Avx512;
        #[cfg(not(target_arch = "x86_64"))]
        let avx512 = false;
        if !avx512 {
            eprintln!(
                "SKIPPED sixteen_lanes_answer_as_eight_lanes: this processor has no AVX-512, \
                 so the sixteen-lane packet kernel cannot run here"
            );
            return;
        }
        let mut g = Gen(0x9E37_79B9_7F4A_7C15);
        for (name, (tris, rays)) in [("room", room(&mut g)), ("wild", wild(&mut g))] {
            let bvh = Bvh::build_with(&tris, BvhOptions::default());
            let scene = bvh.packet.as_ref().expect("a packet scene");
            let n = rays.len();
            let (mut h8, mut h16) = (vec![Hit::MISS; n], vec![Hit::MISS; n]);
            let (mut o8, mut o16) = (vec![7u32; n], vec![7u32; n]);
            x8::closest_batch_in(scene, &rays, &mut h8);
            x8::occlusion_batch_in(scene, &rays, &mut o8);
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the processor has AVX-512 F, VL, BW and DQ (checked above).
            unsafe {
                x16::closest_batch(scene, &rays, &mut h16);
                x16::occlusion_batch(scene, &rays, &mut o16);
            }
            let bits = |h: &Hit| (h.prim, h.t.to_bits(), h.u.to_bits(), h.v.to_bits());
            let mut hit_count = 0;
            for i in 0..n {
                assert_eq!(bits(&h8[i]), bits(&h16[i]), "{name} ray {i}: {:?}", rays[i]);
                assert_eq!(o8[i], o16[i], "{name} ray {i}: {:?}", rays[i]);
                hit_count += h8[i].is_hit() as usize;
            }
            let blocked: u32 = o8.iter().sum();
            assert!(
                hit_count > n / 10 && blocked > 0 && (blocked as usize) < n,
                "{name}"
            );
        }
    }

    #[test]
    fn branch_free_class_matches_traceable_and_class_of() {
        let odd = [
            0.0,
            -0.0,
            1.0,
            -2.5,
            1e-40,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        let mut rays = Vec::new();
        for &a in &odd {
            for &b in &odd {
                rays.push(Ray::new(
                    Vec3::new(a, 0.5, -1.0),
                    Vec3::new(b, 0.0, a),
                    0.0,
                    1.0,
                ));
                rays.push(Ray::new(Vec3::ZERO, Vec3::new(0.0, b, 0.0), a, b));
                rays.push(Ray::new(
                    Vec3::new(0.0, 0.0, b),
                    Vec3::new(a, a, -1.0),
                    0.0,
                    a,
                ));
            }
        }
        for r in &rays {
            let want = if ray_is_traceable(r) {
                class_of(r)
            } else {
                UNTRACEABLE
            };
            assert_eq!(class_or_untraceable(r) as usize, want, "{r:?}");
        }
        // The keys computed in lanes are the scalar keys, with the rays in every lane position
        // and ties between direction components (the generator's rays add origins inside,
        // outside and on the grid's box).
        let grid = Grid::new(Vec3::splat(-1.0), Vec3::new(1.0, 2.0, 0.5), 4);
        let mut g = Gen(7);
        let mut all = rays.clone();
        for _ in 0..200 {
            let o = Vec3::new(g.range(-3.0, 3.0), g.range(-3.0, 3.0), g.range(-3.0, 3.0));
            let d = g.dir();
            let tie = Vec3::new(d.x, d.x.copysign(d.y), d.z.abs().min(d.x.abs()));
            all.push(Ray::new(o, d, 0.0, 1.0));
            all.push(Ray::new(o * 1e30, tie, 0.0, f32::INFINITY));
            all.push(Ray::new(Vec3::new(1.0, 2.0, 0.5), tie, 0.0, 1.0));
        }
        for shift in 0..16 {
            let part = &all[shift..];
            let want: Vec<u16> = part.iter().map(|r| sort_key(r, &grid)).collect();
            let (mut k8, mut k16) = (vec![0u16; part.len()], vec![0u16; part.len()]);
            sort_keys::<8>(part, &grid, &mut k8);
            sort_keys::<16>(part, &grid, &mut k16);
            assert_eq!(k8, want);
            assert_eq!(k16, want);
        }
        // The sort: stable, every ray once, classes in order, for lengths around the parts.
        let mut buf = SortBuffers::default();
        for n in [0, 1, 3, 4, 5, 17, rays.len()] {
            let grid = Grid::new(Vec3::splat(-1.0), Vec3::new(1.0, 2.0, 0.5), 4);
            let starts = sort_by_class::<8>(&rays[..n], &grid, &mut buf);
            assert_eq!((starts[0], starts[7]), (0, n));
            for c in 0..7 {
                let part = &buf.order[starts[c]..starts[c + 1]];
                let key = |i: u32| sort_key(&rays[i as usize], &grid);
                assert!(part
                    .windows(2)
                    .all(|w| (key(w[0]), w[0]) < (key(w[1]), w[1])));
                assert!(part
                    .iter()
                    .all(|&i| class_or_untraceable(&rays[i as usize]) as usize == c));
            }
        }
    }

    #[test]
    fn permutation_matches_watertight_ray() {
        let dirs = [
            Vec3::X,
            -Vec3::X,
            Vec3::Y,
            -Vec3::Y,
            Vec3::Z,
            -Vec3::Z,
            Vec3::new(0.3, -0.9, 0.1),
            Vec3::new(-0.5, 0.2, -0.6),
        ];
        for d in dirs {
            let r = Ray::new(Vec3::ZERO, d, 0.0, 1.0);
            assert_eq!(
                permutation(class_of(&r)),
                WatertightRay::new(&r).k,
                "direction {d}"
            );
        }
    }
}
