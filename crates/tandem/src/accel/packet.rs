//! Ray packets against every triangle: closest hits and occlusion for scenes small enough that
//! a hierarchy does not pay.
//!
//! In a closed room of a few dozen triangles (the Cornell box) a ray's segment overlaps most leaf
//! boxes, so a BVH walk spends its time on node tests, sorting and mispredicted branches for
//! about one and a half leaf packets per ray. Here eight rays at a time are tested against the
//! triangles, with few branches that depend on the geometry.
//!
//! The watertight test needs each ray's axis permutation (`kz` the largest direction component,
//! `kx`/`ky` swapped when it is negative), so the batch is first sorted into the six permutation
//! classes; within a packet every lane shares the permutation and only the shear differs.
//!
//! The triangles are grouped by the Wide8 tree's leaves, each group with its bounding box and
//! its own distinct vertices and edges. A packet first tests each group's box against its eight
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
//! Then (4.) only the listed triangles get the distance, the range test and the `t` error
//! bound, and the closest hit is kept by blends in registers.
//!
//! Every value is produced by exactly the floating-point operations of
//! [`WatertightRay::intersect`] in the same order (only shared), lanes whose edge functions
//! are exactly zero (or whose product of edge functions underflows or is NaN, a superset) are
//! decided by that scalar test itself, and the `t` error bound is the same formula, so hits are
//! bit-identical to the tree traversals'. Among hits at exactly the same `t` (coincident
//! triangles) the lowest caller index wins, whatever the order of the groups, where the tree
//! may pick another. Occlusion answers are exactly the tree's.

// Lane loops index several lane arrays at once; iterators would hide that.
#![allow(clippy::needless_range_loop)]

use std::collections::HashMap;

use glam::Vec3;

use super::ray_is_traceable;
use crate::geometry::spawn::gamma;
use crate::geometry::triangle::WatertightRay;
use crate::geometry::{Hit, Ray};
use crate::isa;

/// Rays per packet.
const L: usize = 8;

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
    2 * kz + (ray.dir[kz] < 0.0) as usize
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
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    mod imp {
        use std::arch::x86_64::*;

        #[derive(Clone, Copy)]
        pub(crate) struct F8(__m256);

        // SAFETY (every `unsafe` block below): `avx2` is enabled at compile time (this module
        // only exists then), and loads and stores cover one whole `[f32; 8]`.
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

    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    mod imp {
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
            #[inline(always)]
            pub(crate) fn ne(self, b: F8) -> F8 {
                map2(self, b, |x, y| mask(x < y || x > y))
            }
            /// Lanes `a == b` or unordered (true for NaN).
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
            /// All-ones lanes where bit `i` of `bits` is set.
            #[inline(always)]
            pub(crate) fn from_bits(bits: u32) -> F8 {
                F8(std::array::from_fn(|i| mask(bits >> i & 1 != 0)))
            }
        }
    }

    pub(crate) use imp::F8;
}

use f8::F8;

/// Lane row `i` of `rows`, unchecked.
///
/// # Safety
/// `i < rows.len()`.
#[inline(always)]
unsafe fn ld(rows: &[[f32; L]], i: usize) -> F8 {
    debug_assert!(i < rows.len());
    F8::load(rows.get_unchecked(i))
}

/// Lanes where `t` is closer than the closest hit so far (`tmax`, triangle `best`), or ties
/// it with a lower caller index `id`: exact ties go to the lowest index whatever the order of
/// the tests. `best` is `u32::MAX` (−1 as `i32`) before any hit, so `t == tmax` (the ray's own
/// bound) never passes; indices are below 2³¹.
#[inline(always)]
fn closer(t: F8, tmax: F8, id: F8, best: F8) -> F8 {
    t.lt(tmax).or(t.eq(tmax).and(id.lt_i32(best)))
}

/// `γ`-widening of the far slab distance of the group boxes, as in the Wide8 node test.
const FAR_SCALE: f32 = 1.0 + 2.0 * gamma(3);

/// The per-lane constants of one packet: origin in permuted axes, shear, bounds.
struct Lanes {
    ox: [f32; L],
    oy: [f32; L],
    oz: [f32; L],
    sx: [f32; L],
    sy: [f32; L],
    sz: [f32; L],
    /// Inverse permuted directions for the box tests, zero components made tiny (±10⁻³⁵) as
    /// in the Wide8 traversal.
    ix: [f32; L],
    iy: [f32; L],
    iz: [f32; L],
    tmin: [f32; L],
    tmax: [f32; L],
    /// Lanes that hold a ray.
    active: u32,
}

impl Lanes {
    #[inline(always)]
    fn new(rays: &[Ray], idx: &[u32], k: [usize; 3]) -> Lanes {
        let mut l = Lanes {
            ox: [0.0; L],
            oy: [0.0; L],
            oz: [0.0; L],
            sx: [0.0; L],
            sy: [0.0; L],
            sz: [0.0; L],
            ix: [0.0; L],
            iy: [0.0; L],
            iz: [0.0; L],
            tmin: [0.0; L],
            tmax: [f32::NEG_INFINITY; L],
            active: 0,
        };
        // Permuted directions; unused lanes get +z so the shear below stays finite.
        let mut dx = [0.0f32; L];
        let mut dy = [0.0f32; L];
        let mut dz = [1.0f32; L];
        for (i, &r) in idx.iter().enumerate() {
            let ray = &rays[r as usize];
            l.ox[i] = ray.origin[k[0]];
            l.oy[i] = ray.origin[k[1]];
            l.oz[i] = ray.origin[k[2]];
            dx[i] = ray.dir[k[0]];
            dy[i] = ray.dir[k[1]];
            dz[i] = ray.dir[k[2]];
            l.tmin[i] = ray.tmin;
            l.tmax[i] = ray.tmax;
            l.active |= 1 << i;
        }
        // The shear of `WatertightRay::new`, lane by lane (vectorised by the compiler).
        for i in 0..L {
            let sz = 1.0 / dz[i];
            l.sx[i] = dx[i] * sz;
            l.sy[i] = dy[i] * sz;
            l.sz[i] = sz;
            let inv = |c: f32| {
                1.0 / if c.abs() < 1e-35 {
                    1e-35f32.copysign(c)
                } else {
                    c
                }
            };
            l.ix[i] = inv(dx[i]);
            l.iy[i] = inv(dy[i]);
            l.iz[i] = inv(dz[i]);
        }
        l
    }
}

/// Per-packet working arrays, reused across the packets of a batch.
struct Scratch {
    /// Sheared vertices `x`, `y` and scaled depth `z = Sz·(p_kz − o_kz)`, per vertex.
    x: Vec<[f32; L]>,
    y: Vec<[f32; L]>,
    z: Vec<[f32; L]>,
    /// Edge functions, two slots per edge (see [`PacketScene::edges`]).
    e: Vec<[f32; L]>,
    /// Triangles with candidate or scalar lanes, in scene order, with those lane masks.
    list: Vec<u32>,
    cand: Vec<u32>,
    scalar: Vec<u32>,
}

/// What one packet asks.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Query {
    Closest,
    Occlusion,
}

/// The answers of one packet.
struct Answers {
    /// Closest `t` so far (the ray's `tmax` until something is hit).
    t: [f32; L],
    u: [f32; L],
    v: [f32; L],
    /// The caller's index of the triangle hit, as `f32` bit patterns (`u32::MAX`: none).
    tri: [f32; L],
    /// Occlusion: lanes found blocked.
    blocked: u32,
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
        }
    }

    /// Bytes held.
    pub(crate) fn memory_bytes(&self) -> usize {
        6 * self.verts[0].len() * 12 + self.edges.len() * 8 + self.tris.len() * (36 + 24 + 4)
    }

    fn scratch(&self) -> Scratch {
        let nv = self.verts[0].len();
        let nt = self.tris.len();
        Scratch {
            x: vec![[0.0; L]; nv],
            y: vec![[0.0; L]; nv],
            z: vec![[0.0; L]; nv],
            e: vec![[0.0; L]; 2 * self.edges.len()],
            list: vec![0; nt],
            cand: vec![0; nt],
            scalar: vec![0; nt],
        }
    }

    /// Phases 1–3 of the module docs for one packet: fills `s` and returns the length of the
    /// triangle list.
    #[inline(always)]
    fn candidates(&self, c: usize, l: &Lanes, s: &mut Scratch) -> usize {
        // The unchecked accesses below stay inside these arrays: every index stored in the
        // scene is smaller than the counts `scratch()` sized them with.
        assert!(
            s.x.len() == self.verts[c].len()
                && s.e.len() == 2 * self.edges.len()
                && s.list.len() == self.tris.len()
        );
        let (ox, oy, oz) = (F8::load(&l.ox), F8::load(&l.oy), F8::load(&l.oz));
        let (sx, sy, sz) = (F8::load(&l.sx), F8::load(&l.sy), F8::load(&l.sz));
        let (ix, iy, iz) = (F8::load(&l.ix), F8::load(&l.iy), F8::load(&l.iz));
        let (tmin, tmax) = (F8::load(&l.tmin), F8::load(&l.tmax));
        let far_scale = F8::splat(FAR_SCALE);
        let zero = F8::splat(0.0);
        let mut n = 0;
        let (mut v0, mut k0, mut j0) = (0usize, 0usize, 0usize);
        for (g, b) in self.groups.iter().zip(&self.boxes[c]) {
            let (v1, k1, j1) = (g.verts as usize, g.edges as usize, g.tris as usize);
            // The group's box against every lane's segment: the slab test of the Wide8 nodes
            // (far distance widened by 1 + 2γ(3)), so no lane is culled that could hit.
            let slab = |lo: f32, hi: f32, o: F8, inv: F8| {
                let t0 = F8::splat(lo).sub(o).mul(inv);
                let t1 = F8::splat(hi).sub(o).mul(inv);
                (t0.min(t1), t0.max(t1))
            };
            let (nx, fx) = slab(b[0], b[3], ox, ix);
            let (ny, fy) = slab(b[1], b[4], oy, iy);
            let (nz, fz) = slab(b[2], b[5], oz, iz);
            let near = nx.max(ny).max(nz.max(tmin));
            let far = fx.min(fy).min(fz).mul(far_scale).min(tmax);
            let overlap = near.le(far).signs() & l.active;
            if overlap != 0 {
                for i in v0..v1 {
                    let p = &self.verts[c][i];
                    let az = F8::splat(p[2]).sub(oz);
                    // SAFETY: see the assertion above.
                    unsafe {
                        F8::splat(p[0])
                            .sub(ox)
                            .sub(sx.mul(az))
                            .store(s.x.get_unchecked_mut(i));
                        F8::splat(p[1])
                            .sub(oy)
                            .sub(sy.mul(az))
                            .store(s.y.get_unchecked_mut(i));
                        sz.mul(az).store(s.z.get_unchecked_mut(i));
                    }
                }
                for k in k0..k1 {
                    let [p, q] = self.edges[k];
                    let (p, q) = (p as usize, q as usize);
                    // SAFETY: see the assertion above.
                    unsafe {
                        let e = ld(&s.x, q)
                            .mul(ld(&s.y, p))
                            .sub(ld(&s.y, q).mul(ld(&s.x, p)));
                        e.store(s.e.get_unchecked_mut(2 * k));
                        e.neg().store(s.e.get_unchecked_mut(2 * k + 1));
                    }
                }
                for j in j0..j1 {
                    let te = &self.tri_edges[j];
                    // SAFETY: see the assertion above.
                    let (e0, e1, e2) = unsafe {
                        (
                            ld(&s.e, te[0] as usize),
                            ld(&s.e, te[1] as usize),
                            ld(&s.e, te[2] as usize),
                        )
                    };
                    // Edge functions of both signs: outside (exact for lanes without a zero).
                    let outside = e0.xor(e1).or(e0.xor(e2)).signs();
                    // A zero (or an underflow, or NaN) in the product: the scalar test decides.
                    let scalar = e0.mul(e1).mul(e2).eq_or_nan(zero).signs() & overlap;
                    let cand = overlap & !outside & !scalar;
                    // SAFETY: `n <= j` < the list's length (see the assertion above).
                    unsafe {
                        *s.list.get_unchecked_mut(n) = j as u32;
                        *s.cand.get_unchecked_mut(n) = cand;
                        *s.scalar.get_unchecked_mut(n) = scalar;
                    }
                    n += ((cand | scalar) != 0) as usize;
                }
            }
            (v0, k0, j0) = (v1, k1, j1);
        }
        n
    }

    /// Phase 4 of the module docs: distances, error bounds and the answers of one packet.
    #[inline(always)]
    fn resolve(
        &self,
        q: Query,
        rays: &[Ray],
        chunk: &[u32],
        l: &Lanes,
        s: &Scratch,
        n: usize,
    ) -> Answers {
        assert!(
            s.x.len() == self.verts[0].len()
                && s.e.len() == 2 * self.edges.len()
                && n <= s.list.len()
        );
        let zero = F8::splat(0.0);
        let tmin = F8::load(&l.tmin);
        let mut tmax = F8::load(&l.tmax);
        let mut bu = zero;
        let mut bv = zero;
        let mut btri = F8::splat(f32::from_bits(u32::MAX));
        let mut blocked = 0u32;
        let (g2, g3, g5) = (
            F8::splat(gamma(2)),
            F8::splat(gamma(3)),
            F8::splat(gamma(5)),
        );
        for at in 0..n {
            let j = s.list[at] as usize;
            let mut cand = s.cand[at] & !blocked;
            let scalar = s.scalar[at] & !blocked;
            let te = &self.tri_edges[j];
            let tv = &self.tri_verts[j];
            if cand != 0 {
                let id = F8::splat(f32::from_bits(self.ids[j]));
                let [a, b, c] = tv.map(|v| v as usize);
                // SAFETY: the indices stored in the scene are below the scratch sizes
                // (asserted above).
                let (e0, e1, e2, az, bz, cz, x, y) = unsafe {
                    (
                        ld(&s.e, te[0] as usize),
                        ld(&s.e, te[1] as usize),
                        ld(&s.e, te[2] as usize),
                        ld(&s.z, a),
                        ld(&s.z, b),
                        ld(&s.z, c),
                        [ld(&s.x, a), ld(&s.x, b), ld(&s.x, c)],
                        [ld(&s.y, a), ld(&s.y, b), ld(&s.y, c)],
                    )
                };
                let det = e0.add(e1).add(e2);
                let ts = e0.mul(az).add(e1.mul(bz)).add(e2.mul(cz));
                let inv_det = F8::splat(1.0).div(det);
                let t = ts.mul(inv_det);
                let ok = det
                    .ne(zero)
                    .and(det.abs().lt(F8::splat(f32::INFINITY)))
                    .and(t.gt(tmin))
                    .and(closer(t, tmax, id, btri));
                // The error bound of `triangle::t_error_bound`, operation for operation.
                let max3 = |a: F8, b: F8, c: F8| a.abs().max(b.abs()).max(c.abs());
                let max_zt = max3(az, bz, cz);
                let max_xt = max3(x[0], x[1], x[2]);
                let max_yt = max3(y[0], y[1], y[2]);
                let delta_z = g3.mul(max_zt);
                let delta_x = g5.mul(max_xt.add(max_zt));
                let delta_y = g5.mul(max_yt.add(max_zt));
                let delta_e = F8::splat(2.0).mul(
                    g2.mul(max_xt)
                        .mul(max_yt)
                        .add(delta_y.mul(max_xt))
                        .add(delta_x.mul(max_yt)),
                );
                let max_e = max3(e0, e1, e2);
                let bound = F8::splat(3.0)
                    .mul(
                        g3.mul(max_e)
                            .mul(max_zt)
                            .add(delta_e.mul(max_zt))
                            .add(delta_z.mul(max_e)),
                    )
                    .mul(inv_det.abs());
                let hit = ok.and(t.gt(bound)).and(F8::from_bits(cand));
                cand &= hit.signs();
                if q == Query::Closest {
                    tmax = tmax.select(t, hit);
                    bu = bu.select(e1.mul(inv_det), hit);
                    bv = bv.select(e2.mul(inv_det), hit);
                    btri = btri.select(id, hit);
                } else {
                    blocked |= cand;
                }
            }
            if scalar != 0 {
                // Exact zeros (rare): the scalar test, with its double-precision fallback.
                let mut a = Answers {
                    t: [0.0; L],
                    u: [0.0; L],
                    v: [0.0; L],
                    tri: [0.0; L],
                    blocked,
                };
                tmax.store(&mut a.t);
                bu.store(&mut a.u);
                bv.store(&mut a.v);
                btri.store(&mut a.tri);
                let mut m = scalar;
                while m != 0 {
                    let i = m.trailing_zeros() as usize;
                    m &= m - 1;
                    let mut ray = rays[chunk[i] as usize];
                    let (best_t, best_id) = (a.t[i], a.tri[i].to_bits());
                    let has = best_id != u32::MAX;
                    if q == Query::Closest {
                        // A tie with the closest hit so far counts too (`t <= best`): the
                        // lower caller index wins it, as in the vector lanes.
                        ray.tmax = if has { best_t.next_up() } else { best_t };
                    }
                    if let Some(h) = WatertightRay::new(&ray).intersect(&ray, &self.tris[j]) {
                        if !has || h.t < best_t || self.ids[j] < best_id {
                            a.t[i] = h.t;
                            a.u[i] = h.u;
                            a.v[i] = h.v;
                            a.tri[i] = f32::from_bits(self.ids[j]);
                        }
                        a.blocked |= 1 << i;
                    }
                }
                tmax = F8::load(&a.t);
                bu = F8::load(&a.u);
                bv = F8::load(&a.v);
                btri = F8::load(&a.tri);
                if q == Query::Occlusion {
                    blocked = a.blocked;
                }
            }
            if q == Query::Occlusion && blocked == l.active {
                break;
            }
        }
        let mut a = Answers {
            t: [0.0; L],
            u: [0.0; L],
            v: [0.0; L],
            tri: [0.0; L],
            blocked,
        };
        tmax.store(&mut a.t);
        bu.store(&mut a.u);
        bv.store(&mut a.v);
        btri.store(&mut a.tri);
        a
    }

    /// Closest hits of `rays` into `hits` (as long as `rays`).
    pub(crate) fn intersect_batch(&self, rays: &[Ray], hits: &mut [Hit]) {
        closest_batch(self, rays, hits);
    }

    /// Occlusion answers (1 blocked, 0 free) of `rays` into `out` (as long as `rays`).
    pub(crate) fn occluded_batch(&self, rays: &[Ray], out: &mut [u32]) {
        occlusion_batch(self, rays, out);
    }
}

isa::dispatch! {
    /// [`PacketScene::intersect_batch`] (the AVX-512 build where the processor has it).
    fn closest_batch(scene: &PacketScene, rays: &[Ray], hits: &mut [Hit]) => closest_batch_in
}

isa::dispatch! {
    /// [`PacketScene::occluded_batch`] (the AVX-512 build where the processor has it).
    fn occlusion_batch(scene: &PacketScene, rays: &[Ray], out: &mut [u32]) => occlusion_batch_in
}

#[inline(always)]
fn closest_batch_in(scene: &PacketScene, rays: &[Ray], hits: &mut [Hit]) {
    let (order, starts) = sort_by_class(rays);
    let mut s = scene.scratch();
    for c in 0..UNTRACEABLE {
        let k = permutation(c);
        for chunk in order[starts[c]..starts[c + 1]].chunks(L) {
            let l = Lanes::new(rays, chunk, k);
            let n = scene.candidates(c, &l, &mut s);
            let a = scene.resolve(Query::Closest, rays, chunk, &l, &s, n);
            for (i, &r) in chunk.iter().enumerate() {
                let prim = a.tri[i].to_bits();
                hits[r as usize] = if prim == u32::MAX {
                    Hit::MISS
                } else {
                    Hit {
                        prim,
                        t: a.t[i],
                        u: a.u[i],
                        v: a.v[i],
                    }
                };
            }
        }
    }
    for &r in &order[starts[UNTRACEABLE]..] {
        hits[r as usize] = Hit::MISS;
    }
}

#[inline(always)]
fn occlusion_batch_in(scene: &PacketScene, rays: &[Ray], out: &mut [u32]) {
    let (order, starts) = sort_by_class(rays);
    let mut s = scene.scratch();
    for c in 0..UNTRACEABLE {
        let k = permutation(c);
        for chunk in order[starts[c]..starts[c + 1]].chunks(L) {
            let l = Lanes::new(rays, chunk, k);
            let n = scene.candidates(c, &l, &mut s);
            let a = scene.resolve(Query::Occlusion, rays, chunk, &l, &s, n);
            for (i, &r) in chunk.iter().enumerate() {
                out[r as usize] = (a.blocked >> i) & 1;
            }
        }
    }
    for &r in &order[starts[UNTRACEABLE]..] {
        out[r as usize] = 0;
    }
}

/// The class of rays that cannot hit anything (`accel::ray_is_traceable` is false), after the six
/// permutation classes.
const UNTRACEABLE: usize = 6;

/// Indices of all rays sorted by class (a counting sort): the six permutation classes, then
/// [`UNTRACEABLE`]. Class `c` is `order[starts[c]..starts[c + 1]]`.
#[inline(always)]
fn sort_by_class(rays: &[Ray]) -> (Vec<u32>, [usize; 8]) {
    let mut count = [0usize; 7];
    let classes: Vec<u8> = rays
        .iter()
        .map(|r| {
            let c = if ray_is_traceable(r) {
                class_of(r)
            } else {
                UNTRACEABLE
            };
            count[c] += 1;
            c as u8
        })
        .collect();
    let mut starts = [0usize; 8];
    for c in 0..7 {
        starts[c + 1] = starts[c] + count[c];
    }
    let mut next = starts;
    let mut order = vec![0u32; rays.len()];
    for (i, &c) in classes.iter().enumerate() {
        order[next[c as usize]] = i as u32;
        next[c as usize] += 1;
    }
    (order, starts)
}

#[cfg(test)]
mod tests {
    use super::*;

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
