//! Tandem's own CPU layout: an 8-wide BVH with exact float boxes and SIMD triangle leaves.
//!
//! It is derived from the obvhs binary build (one primitive per leaf). Bottom-up, a surface-area
//! cost decides which subtrees of at most [`LEAF_MAX`] triangles become leaves; top-down, each
//! wide node takes the binary children of a node and keeps opening the one of largest surface
//! area until it has eight. Boxes are stored as structure of arrays (`lo_x[8]`, `hi_x[8]`, …) so
//! one node test is a few 8-lane vector operations (AVX2 on x86-64-v3); leaves are packets of
//! eight triangles, vertices in structure of arrays, tested eight at once with the watertight
//! test of Woop, Benthin and Wald. The box test is conservative (the far distance is widened by
//! `1 + 2γ(3)`, Ize 2013), so the traversal never loses a hit the triangle test would report.
//!
//! The triangle test gives bit-identical results to
//! [`WatertightRay::intersect`](crate::geometry::triangle::WatertightRay::intersect): lanes
//! whose edge functions are exactly zero fall back to that scalar test, and the error bound on
//! `t` is checked with the same function.

// Lane loops index several structure-of-arrays rows at once; iterators would hide that.
#![allow(clippy::needless_range_loop)]

use glam::Vec3;
use obvhs::bvh2::Bvh2;

use super::huge::HugeSlice;
use crate::geometry::triangle::{t_error_bound, WatertightRay};
use crate::geometry::{Hit, Ray};

/// Triangles per leaf packet (8 measured faster than 4 on the bunny: fewer, larger leaves).
pub const P: usize = 8;
/// Largest leaf, in triangles (one or more packets).
pub const LEAF_MAX: usize = 8;
/// Node width.
const W: usize = 8;
/// A child reference: an inner node index, or `LEAF_BIT | first_packet << 2 | (packets - 1)`.
const LEAF_BIT: u32 = 1 << 31;
const EMPTY: u32 = u32::MAX;
/// Cost of a leaf packet test relative to a binary node step in the SAH used for leaf choice.
const COST_PACKET: f32 = 1.0;
const COST_NODE: f32 = 0.5;
/// Extra cost per triangle of a leaf (0: a packet costs the same however full it is).
const COST_TRIANGLE: f32 = 0.0;

/// One 8-wide node: child boxes (structure of arrays) and child references.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Node {
    /// `[lo_x, lo_y, lo_z, hi_x, hi_y, hi_z]`, one lane per child. Empty lanes hold an inverted
    /// box (`+∞` low, `−∞` high) that no ray hits.
    b: [[f32; W]; 6],
    child: [u32; W],
}

/// [`P`] triangles, vertices as structure of arrays: `v[vertex][axis][lane]`.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct Packet {
    v: [[[f32; P]; 3]; 3],
    /// Caller's triangle index per lane; unused lanes repeat the last triangle.
    id: [u32; P],
}

/// The 8-wide BVH. Built by [`crate::accel::Bvh`]; see the module docs.
pub struct Wide8 {
    nodes: HugeSlice<Node>,
    packets: HugeSlice<Packet>,
    /// Reference to the root (an inner node, or a leaf when the tree is one leaf).
    root: u32,
    /// Deepest path in nodes, bounding the traversal stack.
    depth: usize,
}

/// The arrays of a [`Wide8`] while it is built.
struct Builder {
    nodes: Vec<Node>,
    packets: Vec<Packet>,
    root: u32,
    depth: usize,
}

impl Builder {
    fn finish(self) -> Wide8 {
        Wide8 {
            nodes: HugeSlice::from_slice(&self.nodes),
            packets: HugeSlice::from_slice(&self.packets),
            root: self.root,
            depth: self.depth,
        }
    }
}

/// Per-ray constants of the traversal.
///
/// `o` and `inv` are padded to four lanes: unpadded, the compiler merged the loads of `o[2]`
/// and `inv[0]` into one 8-byte load straight after the separate stores that wrote them, and
/// that store-forwarding stall took about 10 % of an incoherent walk (`perf`, bunny).
struct RayPre {
    o: [f32; 4],
    inv: [f32; 4],
    /// Which of `b` rows is the near plane per axis (0..3 for `lo`, 3..6 for `hi`).
    near: [usize; 3],
    far: [usize; 3],
    tmin: f32,
    wt: WatertightRay,
}

impl RayPre {
    #[inline(always)]
    fn new(ray: &Ray) -> RayPre {
        let d = ray.d();
        let mut inv = [0.0; 4];
        let mut near = [0; 3];
        let mut far = [0; 3];
        for a in 0..3 {
            // A zero component gives +∞ (see `slab_inverse`; `Node::intersect` drops NaN).
            inv[a] = slab_inverse(d[a]);
            if inv[a] >= 0.0 {
                near[a] = a;
                far[a] = a + 3;
            } else {
                near[a] = a + 3;
                far[a] = a;
            }
        }
        let [ox, oy, oz] = ray.origin;
        RayPre {
            o: [ox, oy, oz, 0.0],
            inv,
            near,
            far,
            tmin: ray.tmin,
            wt: WatertightRay::new(ray),
        }
    }
}

/// `1 / c` for the slab tests, with `|c| < 1e-35` (zero, or too small to matter) taken as
/// +0: +∞. A ray with a zero component then has the slab (−∞, ∞) on that axis where its origin
/// lies strictly between the planes, an empty one outside them, and a NaN distance
/// (`0 · ∞`) at a plane through its origin, which every node and group test drops rather than
/// culling the box. (A tiny finite stand-in, as before, put both planes of a flat box in the
/// ray's plane at `t` = 0 and culled a box that the triangle test hits.) Always +∞ rather than
/// −∞ so that the packets' `min(t1, t0)`, `max(t0, t1)` order drops the NaN on every lane.
#[inline(always)]
pub(super) fn slab_inverse(c: f32) -> f32 {
    1.0 / if c.abs() < 1e-35 { 0.0 } else { c }
}

/// `γ`-widening of the far slab distance (Ize 2013, pbrt-v4 `Bounds3::IntersectP`).
pub(super) const FAR_SCALE: f32 = 1.0 + 2.0 * crate::geometry::spawn::gamma(3);

/// Which form of the node and packet tests a walk runs: [`Portable`] code, or AVX2 intrinsics
/// where an [`Avx2`] token proves the processor has them. Both perform the same IEEE
/// operations, so every walk gives the same bits; the token lets a build that does not enable
/// AVX2 (a dependent crate's) run the intrinsic forms inside its `#[target_feature]` copies
/// of the batch walks (`accel::wide_closest_avx2`), where the plain loops vectorise poorly.
trait Tests: Copy {
    /// [`Node::intersect_avx2`] or its portable form.
    fn node(self, node: &Node, r: &RayPre, tmax: f32) -> (u32, [f32; W]);
    /// [`Packet::test_avx2`] or its portable form.
    fn packet(self, p: &Packet, r: &RayPre, tmax: f32) -> (u32, Option<PacketHits>);
}

/// The tests as plain loops, for processors without AVX2 (and for comparisons). Unused in an
/// AVX2 build outside its tests.
#[cfg_attr(
    all(target_arch = "x86_64", target_feature = "avx2", not(test)),
    allow(dead_code)
)]
#[derive(Clone, Copy)]
struct Portable;

impl Tests for Portable {
    #[inline(always)]
    fn node(self, node: &Node, r: &RayPre, tmax: f32) -> (u32, [f32; W]) {
        node.intersect_portable(r, tmax)
    }
    #[inline(always)]
    fn packet(self, p: &Packet, r: &RayPre, tmax: f32) -> (u32, Option<PacketHits>) {
        p.test_portable(r, tmax)
    }
}

/// Proof that the processor has AVX2 and FMA: the tests as `__m256` intrinsics. Walks given
/// one inline the intrinsics where the calling function is compiled with AVX2 (the build's
/// target features, or a `#[target_feature(enable = "avx2,fma")]` function).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct Avx2(());

#[cfg(target_arch = "x86_64")]
impl Avx2 {
    /// # Safety
    /// The processor has AVX2 and FMA (`crate::isa::avx2_fma`).
    #[inline(always)]
    pub(crate) unsafe fn new_unchecked() -> Avx2 {
        Avx2(())
    }
}

#[cfg(target_arch = "x86_64")]
impl Tests for Avx2 {
    #[inline(always)]
    fn node(self, node: &Node, r: &RayPre, tmax: f32) -> (u32, [f32; W]) {
        // SAFETY: the token exists only where the processor has AVX2.
        unsafe { node.intersect_avx2(r, tmax) }
    }
    #[inline(always)]
    fn packet(self, p: &Packet, r: &RayPre, tmax: f32) -> (u32, Option<PacketHits>) {
        // SAFETY: as above.
        unsafe { p.test_avx2(r, tmax) }
    }
}

/// The tests a build runs by default: the intrinsics where it enables AVX2, else portable.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
const BUILD: Avx2 = Avx2(());
#[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
const BUILD: Portable = Portable;

impl Node {
    /// Bit mask of the children whose box the ray overlaps within `(tmin, tmax)`, and the near
    /// distance per lane.
    ///
    /// # Safety
    /// The processor has AVX2 ([`Avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn intersect_avx2(&self, r: &RayPre, tmax: f32) -> (u32, [f32; W]) {
        use std::arch::x86_64::*;
        // SAFETY: the processor has AVX2 (the caller's contract), and every load reads a
        // whole `[f32; 8]` row of `self.b`.
        unsafe {
            // A macro, not a closure (see `Packet::test_avx2`).
            macro_rules! ld {
                ($row:expr) => {
                    _mm256_loadu_ps(self.b[$row].as_ptr())
                };
            }
            let ox = _mm256_set1_ps(r.o[0]);
            let oy = _mm256_set1_ps(r.o[1]);
            let oz = _mm256_set1_ps(r.o[2]);
            let ix = _mm256_set1_ps(r.inv[0]);
            let iy = _mm256_set1_ps(r.inv[1]);
            let iz = _mm256_set1_ps(r.inv[2]);
            let nx = _mm256_mul_ps(_mm256_sub_ps(ld!(r.near[0]), ox), ix);
            let ny = _mm256_mul_ps(_mm256_sub_ps(ld!(r.near[1]), oy), iy);
            let nz = _mm256_mul_ps(_mm256_sub_ps(ld!(r.near[2]), oz), iz);
            let fx = _mm256_mul_ps(_mm256_sub_ps(ld!(r.far[0]), ox), ix);
            let fy = _mm256_mul_ps(_mm256_sub_ps(ld!(r.far[1]), oy), iy);
            let fz = _mm256_mul_ps(_mm256_sub_ps(ld!(r.far[2]), oz), iz);
            // `max_ps(a, b)` and `min_ps(a, b)` return `b` where either is NaN, so a NaN
            // distance (a ray in the plane of a face: `RayPre::new`) drops out wherever the
            // second operand is never NaN: `max(nx, tmin)`, `min(fx, ∞)` and the outer
            // operations. (A NaN `nz` or `fz` also drops `ny` or `fy` with it: a wider slab,
            // which is conservative.) Elsewhere the same values as the plain min and max.
            let near = _mm256_max_ps(
                _mm256_max_ps(ny, nz),
                _mm256_max_ps(nx, _mm256_set1_ps(r.tmin)),
            );
            let far = _mm256_min_ps(
                _mm256_min_ps(fy, fz),
                _mm256_min_ps(fx, _mm256_set1_ps(f32::INFINITY)),
            );
            let far = _mm256_mul_ps(far, _mm256_set1_ps(FAR_SCALE));
            let far = _mm256_min_ps(far, _mm256_set1_ps(tmax));
            let mask = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(near, far)) as u32;
            let mut tn = [0.0f32; W];
            _mm256_storeu_ps(tn.as_mut_ptr(), near);
            (mask, tn)
        }
    }

    /// Portable form of the AVX2 node test above (same operations, same results: `max` and
    /// `min` below return their second operand where either is NaN, as `max_ps` and `min_ps`
    /// do).
    #[cfg_attr(
        all(target_arch = "x86_64", target_feature = "avx2", not(test)),
        allow(dead_code)
    )]
    #[inline(always)]
    fn intersect_portable(&self, r: &RayPre, tmax: f32) -> (u32, [f32; W]) {
        let bnx = &self.b[r.near[0]];
        let bny = &self.b[r.near[1]];
        let bnz = &self.b[r.near[2]];
        let bfx = &self.b[r.far[0]];
        let bfy = &self.b[r.far[1]];
        let bfz = &self.b[r.far[2]];
        let mut tn = [0.0f32; W];
        let mut mask = 0u32;
        for i in 0..W {
            let nx = (bnx[i] - r.o[0]) * r.inv[0];
            let ny = (bny[i] - r.o[1]) * r.inv[1];
            let nz = (bnz[i] - r.o[2]) * r.inv[2];
            let fx = (bfx[i] - r.o[0]) * r.inv[0];
            let fy = (bfy[i] - r.o[1]) * r.inv[1];
            let fz = (bfz[i] - r.o[2]) * r.inv[2];
            let near = max(max(ny, nz), max(nx, r.tmin));
            let far = min(min(fy, fz), min(fx, f32::INFINITY)) * FAR_SCALE;
            let far = min(far, tmax);
            tn[i] = near;
            mask |= ((near <= far) as u32) << i;
        }
        (mask, tn)
    }
}

#[cfg_attr(
    all(target_arch = "x86_64", target_feature = "avx2", not(test)),
    allow(dead_code)
)]
#[inline(always)]
fn max(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

#[cfg_attr(
    all(target_arch = "x86_64", target_feature = "avx2", not(test)),
    allow(dead_code)
)]
#[inline(always)]
fn min(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// The candidate hits of a packet: lanes whose watertight test passed, with their `t`.
///
/// [`Packet::test`] builds one only when some lane passed: most packet tests find none, and
/// writing these fourteen rows (zeros, for the early exits) on every test cost a store stream
/// of 448 bytes per packet, 28 store slots on processors that split 256-bit stores.
struct PacketHits {
    mask: u32,
    t: [f32; P],
    e: [[f32; P]; 3],
    inv_det: [f32; P],
    /// Sheared coordinates, kept for the `t` error bound: `x[vertex][lane]`, …
    x: [[f32; P]; 3],
    y: [[f32; P]; 3],
    z: [[f32; P]; 3],
}

impl Packet {
    /// The watertight test on all lanes, within `(tmin, tmax)`: the lanes whose edge functions
    /// had an exact zero (decided by the scalar test instead), and the candidate hits if any.
    ///
    /// # Safety
    /// The processor has AVX2 ([`Avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn test_avx2(&self, r: &RayPre, tmax: f32) -> (u32, Option<PacketHits>) {
        use super::simd::{distances, edge_functions};
        use std::arch::x86_64::*;
        const _: () = assert!(P == 8, "the AVX2 packet test is written for 8 lanes");
        let [kx, ky, kz] = r.wt.k;
        // SAFETY: the processor has AVX2 (the caller's contract); every load and store covers
        // one whole `[f32; 8]` row.
        unsafe {
            // Macros, not closures: a closure is a function of its own without the caller's
            // target features, so in a build without AVX2 its intrinsics stayed calls (the
            // shear took a fifth of a walk's time).
            macro_rules! ld {
                ($v:expr, $a:expr) => {
                    _mm256_loadu_ps(self.v[$v][$a].as_ptr())
                };
            }
            let (ox, oy, oz) = (
                _mm256_set1_ps(r.o[kx]),
                _mm256_set1_ps(r.o[ky]),
                _mm256_set1_ps(r.o[kz]),
            );
            let (sx, sy, sz) = (
                _mm256_set1_ps(r.wt.s.x),
                _mm256_set1_ps(r.wt.s.y),
                _mm256_set1_ps(r.wt.s.z),
            );
            macro_rules! shear {
                ($v:expr) => {{
                    let az = _mm256_sub_ps(ld!($v, kz), oz);
                    let x = _mm256_sub_ps(_mm256_sub_ps(ld!($v, kx), ox), _mm256_mul_ps(sx, az));
                    let y = _mm256_sub_ps(_mm256_sub_ps(ld!($v, ky), oy), _mm256_mul_ps(sy, az));
                    (x, y, az)
                }};
            }
            let (ax, ay, a_dz) = shear!(0);
            let (bx, by, b_dz) = shear!(1);
            let (cx, cy, c_dz) = shear!(2);
            let ([e0, e1, e2], scalar, outside) = edge_functions((ax, ay), (bx, by), (cx, cy));
            let cand = !outside & !scalar & 0xff;
            if cand == 0 {
                return (scalar, None);
            }
            let (az, bz, cz) = (
                _mm256_mul_ps(sz, a_dz),
                _mm256_mul_ps(sz, b_dz),
                _mm256_mul_ps(sz, c_dz),
            );
            let (t, id, ok) = distances(
                [e0, e1, e2],
                [az, bz, cz],
                _mm256_set1_ps(r.tmin),
                _mm256_set1_ps(tmax),
            );
            let mask = ok & cand;
            if mask == 0 {
                return (scalar, None);
            }
            macro_rules! row {
                ($v:expr) => {{
                    let mut a = [0.0f32; P];
                    _mm256_storeu_ps(a.as_mut_ptr(), $v);
                    a
                }};
            }
            let h = PacketHits {
                mask,
                t: row!(t),
                e: [row!(e0), row!(e1), row!(e2)],
                inv_det: row!(id),
                x: [row!(ax), row!(bx), row!(cx)],
                y: [row!(ay), row!(by), row!(cy)],
                z: [row!(az), row!(bz), row!(cz)],
            };
            (scalar, Some(h))
        }
    }

    /// Portable form of the AVX2 packet test above (same operations, same results).
    #[cfg_attr(
        all(target_arch = "x86_64", target_feature = "avx2", not(test)),
        allow(dead_code)
    )]
    #[inline(always)]
    fn test_portable(&self, r: &RayPre, tmax: f32) -> (u32, Option<PacketHits>) {
        let [kx, ky, kz] = r.wt.k;
        let (sx, sy, sz) = (r.wt.s.x, r.wt.s.y, r.wt.s.z);
        let (ox, oy, oz) = (r.o[kx], r.o[ky], r.o[kz]);
        let mut x = [[0.0f32; P]; 3];
        let mut y = [[0.0f32; P]; 3];
        let mut z = [[0.0f32; P]; 3];
        for v in 0..3 {
            let px = &self.v[v][kx];
            let py = &self.v[v][ky];
            let pz = &self.v[v][kz];
            for i in 0..P {
                let az = pz[i] - oz;
                x[v][i] = (px[i] - ox) - sx * az;
                y[v][i] = (py[i] - oy) - sy * az;
                z[v][i] = sz * az;
            }
        }
        let mut e = [[0.0f32; P]; 3];
        let mut t = [0.0f32; P];
        let mut inv_det = [0.0f32; P];
        let mut mask = 0u32;
        let mut scalar = 0u32;
        for i in 0..P {
            let (ax, ay) = (x[0][i], y[0][i]);
            let (bx, by) = (x[1][i], y[1][i]);
            let (cx, cy) = (x[2][i], y[2][i]);
            let e0 = cx * by - cy * bx;
            let e1 = ax * cy - ay * cx;
            let e2 = bx * ay - by * ax;
            let zero = (e0 == 0.0) | (e1 == 0.0) | (e2 == 0.0);
            let neg = (e0 < 0.0) | (e1 < 0.0) | (e2 < 0.0);
            let pos = (e0 > 0.0) | (e1 > 0.0) | (e2 > 0.0);
            let det = e0 + e1 + e2;
            let ts = e0 * z[0][i] + e1 * z[1][i] + e2 * z[2][i];
            let id = 1.0 / det;
            let ti = ts * id;
            let finite = (det != 0.0) & (det.abs() < f32::INFINITY);
            let ok = !(neg & pos) & finite & (ti > r.tmin) & (ti < tmax);
            e[0][i] = e0;
            e[1][i] = e1;
            e[2][i] = e2;
            t[i] = ti;
            inv_det[i] = id;
            mask |= ((ok & !zero) as u32) << i;
            scalar |= (zero as u32) << i;
        }
        let h = PacketHits {
            mask,
            t,
            e,
            inv_det,
            x,
            y,
            z,
        };
        (scalar, (mask != 0).then_some(h))
    }

    fn triangle(&self, lane: usize) -> [Vec3; 3] {
        let v = |k: usize| Vec3::new(self.v[k][0][lane], self.v[k][1][lane], self.v[k][2][lane]);
        [v(0), v(1), v(2)]
    }
}

impl PacketHits {
    /// Whether lane `i` (a candidate) survives the conservative `t` error bound.
    #[inline(always)]
    fn passes_error_bound(&self, i: usize) -> bool {
        let col = |a: &[[f32; P]; 3]| [a[0][i], a[1][i], a[2][i]];
        self.t[i]
            > t_error_bound(
                col(&self.x),
                col(&self.y),
                col(&self.z),
                col(&self.e),
                self.inv_det[i],
            )
    }
}

impl Wide8 {
    /// Derives the wide layout from an obvhs binary BVH whose primitive indices index `valid`,
    /// which in turn holds indices into the caller's `triangles`. The binary tree is dropped
    /// before the arrays move to their final (huge-page) memory, so the two copies of the wide
    /// arrays never coexist with it: at 10 million triangles that is about a gigabyte less at
    /// the build's peak.
    pub(crate) fn from_bvh2(bvh2: Bvh2, triangles: &[[Vec3; 3]], valid: &[u32]) -> Wide8 {
        let w = Self::build(&bvh2, triangles, valid);
        drop(bvh2);
        w.finish()
    }

    fn build(bvh2: &Bvh2, triangles: &[[Vec3; 3]], valid: &[u32]) -> Builder {
        let n = bvh2.nodes.len();
        // Pre-order list of binary nodes, then bottom-up counts and SAH costs.
        let mut order = Vec::with_capacity(n);
        let mut stack = vec![0u32];
        while let Some(i) = stack.pop() {
            order.push(i);
            let node = &bvh2.nodes[i as usize];
            if !node.is_leaf() {
                stack.push(node.first_index);
                stack.push(node.first_index + 1);
            }
        }
        let mut count = vec![0u32; n];
        let mut cost = vec![0f32; n];
        let mut leaf = vec![false; n];
        let area = |i: usize| bvh2.nodes[i].aabb().half_area().max(0.0);
        let (ca, cb, cn) = (COST_PACKET, COST_TRIANGLE, COST_NODE);
        let leaf_cost = |n: u32| ca * (n as usize).div_ceil(P) as f32 + cb * n as f32;
        for &i in order.iter().rev() {
            let i = i as usize;
            let node = &bvh2.nodes[i];
            if node.is_leaf() {
                count[i] = node.prim_count;
                cost[i] = area(i) * leaf_cost(node.prim_count);
                leaf[i] = node.prim_count as usize <= LEAF_MAX;
                continue;
            }
            let (l, r) = (node.first_index as usize, node.first_index as usize + 1);
            count[i] = count[l] + count[r];
            let split = area(i) * cn + cost[l] + cost[r];
            let as_leaf = area(i) * leaf_cost(count[i]);
            if (count[i] as usize) <= LEAF_MAX && as_leaf <= split {
                leaf[i] = true;
                cost[i] = as_leaf;
            } else {
                cost[i] = split;
            }
        }

        let mut w = Builder {
            nodes: Vec::with_capacity(n / 4 + 1),
            packets: Vec::with_capacity(count[0] as usize / 2 + 1),
            root: 0,
            depth: 1,
        };
        let mut prims = Vec::with_capacity(LEAF_MAX);
        if leaf[0] {
            collect_prims(bvh2, 0, &mut prims);
            w.root = w.push_leaf(&prims, triangles, valid);
            return w;
        }
        w.nodes.push(empty_node());
        // (binary node, wide node index, depth) still to fill.
        let mut todo = vec![(0usize, 0usize, 1usize)];
        while let Some((bi, wi, depth)) = todo.pop() {
            w.depth = w.depth.max(depth);
            let node = &bvh2.nodes[bi];
            let mut kids: Vec<usize> =
                vec![node.first_index as usize, node.first_index as usize + 1];
            while kids.len() < W {
                let open = kids
                    .iter()
                    .enumerate()
                    .filter(|(_, &k)| !leaf[k] && !bvh2.nodes[k].is_leaf())
                    .max_by(|a, b| area(*a.1).total_cmp(&area(*b.1)))
                    .map(|(j, _)| j);
                let Some(j) = open else { break };
                let k = kids.swap_remove(j);
                let f = bvh2.nodes[k].first_index as usize;
                kids.push(f);
                kids.push(f + 1);
            }
            let mut out = empty_node();
            for (lane, &k) in kids.iter().enumerate() {
                let aabb = bvh2.nodes[k].aabb();
                for a in 0..3 {
                    out.b[a][lane] = aabb.min[a];
                    out.b[a + 3][lane] = aabb.max[a];
                }
                if leaf[k] || bvh2.nodes[k].is_leaf() {
                    prims.clear();
                    collect_prims(bvh2, k, &mut prims);
                    out.child[lane] = w.push_leaf(&prims, triangles, valid);
                } else {
                    let idx = w.nodes.len();
                    w.nodes.push(empty_node());
                    out.child[lane] = idx as u32;
                    todo.push((k, idx, depth + 1));
                }
            }
            w.nodes[wi] = out;
        }
        w
    }
}

impl Builder {
    /// Packs `prims` (indices into `valid`) into packets and returns the leaf reference.
    fn push_leaf(&mut self, prims: &[u32], triangles: &[[Vec3; 3]], valid: &[u32]) -> u32 {
        let first = self.packets.len() as u32;
        let chunks = prims.chunks(P);
        let n = chunks.len() as u32;
        for chunk in chunks {
            let mut p = Packet {
                v: [[[0.0; P]; 3]; 3],
                id: [0; P],
            };
            for lane in 0..P {
                let prim = chunk[lane.min(chunk.len() - 1)];
                let orig = valid[prim as usize];
                let tri = &triangles[orig as usize];
                for v in 0..3 {
                    for a in 0..3 {
                        p.v[v][a][lane] = tri[v][a];
                    }
                }
                p.id[lane] = orig;
            }
            self.packets.push(p);
        }
        debug_assert!((1..=4).contains(&n));
        LEAF_BIT | (first << 2) | (n - 1)
    }
}

impl Wide8 {
    /// Asks the cache for the nodes or leaf packets of the children in `mask`, so their loads
    /// overlap the work on the nearest one.
    #[inline(always)]
    fn prefetch_children(&self, node: &Node, mask: u32) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            let mut m = mask;
            while m != 0 {
                let c = node.child[m.trailing_zeros() as usize];
                m &= m - 1;
                let (ptr, bytes) = if c & LEAF_BIT != 0 {
                    let first = ((c & !LEAF_BIT) >> 2) as usize;
                    (
                        self.packets[first..].as_ptr() as *const i8,
                        std::mem::size_of::<Packet>(),
                    )
                } else {
                    (
                        self.nodes[c as usize..].as_ptr() as *const i8,
                        std::mem::size_of::<Node>(),
                    )
                };
                for off in (0..bytes).step_by(64) {
                    // SAFETY: prefetching has no architectural effect; the address lies in
                    // the slice (or one past a 64-byte step inside the same object).
                    unsafe { _mm_prefetch::<_MM_HINT_T0>(ptr.wrapping_add(off)) };
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = (node, mask);
    }

    /// The caller's triangle indices of every leaf, leaves in depth-first order (with
    /// pre-splits a triangle can appear in several leaves).
    pub(crate) fn leaves(&self) -> Vec<Vec<u32>> {
        let mut out = Vec::new();
        let mut stack = vec![self.root];
        while let Some(c) = stack.pop() {
            if c == EMPTY {
                continue;
            }
            if c & LEAF_BIT != 0 {
                let first = ((c & !LEAF_BIT) >> 2) as usize;
                let n = (c & 3) as usize + 1;
                let mut ids: Vec<u32> = Vec::with_capacity(n * P);
                for p in &self.packets[first..first + n] {
                    for &id in &p.id {
                        // Unused lanes repeat the packet's last triangle.
                        if ids.last() != Some(&id) {
                            ids.push(id);
                        }
                    }
                }
                out.push(ids);
            } else {
                stack.extend(self.nodes[c as usize].child.iter().rev());
            }
        }
        out
    }

    /// The caller's index and vertices of every triangle in the leaves, leaf by leaf (with
    /// pre-splits a triangle appears once per leaf it is in).
    pub(crate) fn triangles(&self) -> Vec<(u32, [Vec3; 3])> {
        let mut out = Vec::with_capacity(self.packets.len() * P);
        for p in self.packets.iter() {
            for lane in 0..P {
                // Unused lanes repeat the packet's last triangle.
                if lane > 0 && p.id[lane] == p.id[lane - 1] {
                    continue;
                }
                out.push((p.id[lane], p.triangle(lane)));
            }
        }
        out
    }

    /// Number of wide nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Bytes of nodes and leaf packets.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Node>()
            + self.packets.len() * std::mem::size_of::<Packet>()
    }

    /// Runs `f` with a traversal stack large enough for this tree.
    #[inline(always)]
    fn with_stack<R>(&self, f: impl FnOnce(&mut [(u32, f32)]) -> R) -> R {
        const FIXED: usize = 128;
        let need = self.depth * (W - 1) + 1;
        if need <= FIXED {
            let mut s = [(0u32, 0f32); FIXED];
            f(&mut s)
        } else {
            let mut s = vec![(0u32, 0f32); need];
            f(&mut s)
        }
    }

    /// A traversal stack for this tree, to reuse across rays.
    fn new_stack(&self) -> Vec<(u32, f32)> {
        vec![(0u32, 0f32); self.depth * (W - 1) + 1]
    }

    /// Closest hits of a batch with the build's tests (untraceable rays miss).
    #[inline(always)]
    pub(crate) fn closest_batch(&self, rays: &[Ray], hits: &mut [Hit]) {
        self.closest_batch_with(BUILD, rays, hits)
    }

    /// [`Wide8::closest_batch`] with the AVX2 tests, for a caller compiled with AVX2.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub(crate) fn closest_batch_avx2(&self, avx2: Avx2, rays: &[Ray], hits: &mut [Hit]) {
        self.closest_batch_with(avx2, rays, hits)
    }

    /// Occlusion answers (1 occluded) of a batch with the build's tests.
    #[inline(always)]
    pub(crate) fn occluded_batch(&self, rays: &[Ray], out: &mut [u32]) {
        self.occluded_batch_with(BUILD, rays, out)
    }

    /// [`Wide8::occluded_batch`] with the AVX2 tests, for a caller compiled with AVX2.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub(crate) fn occluded_batch_avx2(&self, avx2: Avx2, rays: &[Ray], out: &mut [u32]) {
        self.occluded_batch_with(avx2, rays, out)
    }

    /// The batch loop of closest hits: one stack for the whole batch.
    #[inline(always)]
    fn closest_batch_with<T: Tests>(&self, tests: T, rays: &[Ray], hits: &mut [Hit]) {
        let mut stack = self.new_stack();
        for (ray, h) in rays.iter().zip(hits.iter_mut()) {
            *h = if super::ray_is_traceable(ray) {
                self.intersect_with(tests, ray, &RayPre::new(ray), &mut stack)
            } else {
                Hit::MISS
            };
        }
    }

    /// The batch loop of occlusion answers.
    #[inline(always)]
    fn occluded_batch_with<T: Tests>(&self, tests: T, rays: &[Ray], out: &mut [u32]) {
        let mut stack = self.new_stack();
        for (ray, o) in rays.iter().zip(out.iter_mut()) {
            *o = (super::ray_is_traceable(ray)
                && self.occluded_with(tests, ray, &RayPre::new(ray), &mut stack))
                as u32;
        }
    }

    /// Closest hit; `ray` must be traceable (see `ray_is_traceable`).
    pub(crate) fn intersect(&self, ray: &Ray) -> Hit {
        let r = RayPre::new(ray);
        self.with_stack(|stack| self.intersect_with(BUILD, ray, &r, stack))
    }

    #[inline(always)]
    fn intersect_with<T: Tests>(
        &self,
        tests: T,
        ray: &Ray,
        r: &RayPre,
        stack: &mut [(u32, f32)],
    ) -> Hit {
        let mut best = Hit::MISS;
        let mut tmax = ray.tmax;
        let mut sp = 0usize;
        let mut cur = self.root;
        loop {
            if cur & LEAF_BIT != 0 {
                let first = ((cur & !LEAF_BIT) >> 2) as usize;
                let n = (cur & 3) as usize + 1;
                for p in &self.packets[first..first + n] {
                    Self::leaf_closest(tests, p, ray, r, &mut tmax, &mut best);
                }
            } else {
                let node = &self.nodes[cur as usize];
                // The closest hit so far bounds the boxes widened by `FAR_SCALE`, as their far
                // distances are: a box's computed near distance can round past the `t` of a hit
                // inside it, and a triangle of that box one ulp nearer than the hit so far (a
                // ray grazing a shared edge) must not be culled.
                let (mask, tn) = tests.node(node, r, tmax * FAR_SCALE);
                if mask != 0 {
                    let cnt = mask.count_ones();
                    if cnt == 1 {
                        cur = node.child[mask.trailing_zeros() as usize];
                        continue;
                    }
                    self.prefetch_children(node, mask);
                    if cnt == 2 {
                        // What the insertion sort below does with two children, by selects
                        // instead of a branch on the distances (mispredicted about half the
                        // time): lane `b` goes under lane `a` only if `a` is strictly nearer.
                        let a = mask.trailing_zeros() as usize;
                        let b = (mask & (mask - 1)).trailing_zeros() as usize;
                        let (ca, cb) = (node.child[a], node.child[b]);
                        let (da, db) = (tn[a], tn[b]);
                        let a_first = da < db;
                        let near = if a_first { ca } else { cb };
                        let far = if a_first { cb } else { ca };
                        let dfar = if a_first { db } else { da };
                        stack[sp] = (far, dfar);
                        sp += 1;
                        cur = near;
                        continue;
                    }
                    // Push the hit children far to near; continue with the nearest.
                    let base = sp;
                    let mut m = mask;
                    while m != 0 {
                        let i = m.trailing_zeros() as usize;
                        m &= m - 1;
                        let item = (node.child[i], tn[i]);
                        // Insertion sort into stack[base..sp], descending by distance.
                        let mut j = sp;
                        while j > base && stack[j - 1].1 < item.1 {
                            stack[j] = stack[j - 1];
                            j -= 1;
                        }
                        stack[j] = item;
                        sp += 1;
                    }
                    sp -= 1;
                    cur = stack[sp].0;
                    continue;
                }
            }
            // Pop the next node still nearer than the closest hit.
            loop {
                if sp == 0 {
                    return best;
                }
                sp -= 1;
                let (c, d) = stack[sp];
                if d <= tmax * FAR_SCALE {
                    cur = c;
                    break;
                }
            }
        }
    }

    #[inline(always)]
    fn leaf_closest<T: Tests>(
        tests: T,
        p: &Packet,
        ray: &Ray,
        r: &RayPre,
        tmax: &mut f32,
        best: &mut Hit,
    ) {
        let (scalar, hits) = tests.packet(p, r, *tmax);
        if let Some(h) = hits {
            let mut m = h.mask;
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                if h.t[i] < *tmax && h.passes_error_bound(i) {
                    *tmax = h.t[i];
                    *best = Hit {
                        prim: p.id[i],
                        t: h.t[i],
                        u: h.e[1][i] * h.inv_det[i],
                        v: h.e[2][i] * h.inv_det[i],
                    };
                }
            }
        }
        let mut m = scalar;
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            let mut rr = *ray;
            rr.tmax = *tmax;
            if let Some(th) = r.wt.intersect(&rr, &p.triangle(i)) {
                *tmax = th.t;
                *best = Hit {
                    prim: p.id[i],
                    t: th.t,
                    u: th.u,
                    v: th.v,
                };
            }
        }
    }

    /// Whether anything lies strictly inside `(tmin, tmax)`; `ray` must be traceable.
    pub(crate) fn occluded(&self, ray: &Ray) -> bool {
        let r = RayPre::new(ray);
        self.with_stack(|stack| self.occluded_with(BUILD, ray, &r, stack))
    }

    #[inline(always)]
    fn occluded_with<T: Tests>(
        &self,
        tests: T,
        ray: &Ray,
        r: &RayPre,
        stack: &mut [(u32, f32)],
    ) -> bool {
        let tmax = ray.tmax;
        let mut sp = 0usize;
        let mut cur = self.root;
        loop {
            if cur & LEAF_BIT != 0 {
                let first = ((cur & !LEAF_BIT) >> 2) as usize;
                let n = (cur & 3) as usize + 1;
                for p in &self.packets[first..first + n] {
                    let (scalar, hits) = tests.packet(p, r, tmax);
                    if let Some(h) = hits {
                        let mut m = h.mask;
                        while m != 0 {
                            let i = m.trailing_zeros() as usize;
                            m &= m - 1;
                            if h.passes_error_bound(i) {
                                return true;
                            }
                        }
                    }
                    let mut m = scalar;
                    while m != 0 {
                        let i = m.trailing_zeros() as usize;
                        m &= m - 1;
                        if r.wt.intersect(ray, &p.triangle(i)).is_some() {
                            return true;
                        }
                    }
                }
            } else {
                let node = &self.nodes[cur as usize];
                let (mut mask, _) = tests.node(node, r, tmax);
                if mask != 0 {
                    if mask & (mask - 1) != 0 {
                        self.prefetch_children(node, mask);
                    }
                    cur = node.child[mask.trailing_zeros() as usize];
                    mask &= mask - 1;
                    while mask != 0 {
                        stack[sp] = (node.child[mask.trailing_zeros() as usize], 0.0);
                        sp += 1;
                        mask &= mask - 1;
                    }
                    continue;
                }
            }
            if sp == 0 {
                return false;
            }
            sp -= 1;
            cur = stack[sp].0;
        }
    }
}

fn empty_node() -> Node {
    let mut b = [[0.0; W]; 6];
    for a in 0..3 {
        b[a] = [f32::INFINITY; W];
        b[a + 3] = [f32::NEG_INFINITY; W];
    }
    Node {
        b,
        child: [EMPTY; W],
    }
}

/// The primitive indices (into `valid`) of the binary subtree at `i`.
fn collect_prims(bvh2: &Bvh2, i: usize, out: &mut Vec<u32>) {
    let mut stack = vec![i];
    while let Some(i) = stack.pop() {
        let node = &bvh2.nodes[i];
        if node.is_leaf() {
            let f = node.first_index as usize;
            out.extend_from_slice(&bvh2.primitive_indices[f..f + node.prim_count as usize]);
        } else {
            stack.push(node.first_index as usize);
            stack.push(node.first_index as usize + 1);
        }
    }
}

// The comparison needs the AVX2 forms, which exist on x86-64 only.
#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::accel::{Bvh, BvhKind, Layout};

    /// Deterministic numbers for the rays and triangles below: the renderer's counter-based
    /// generator, one dimension after the other.
    struct Mix(crate::rng::SampleKey, u32);
    impl Mix {
        fn f(&mut self) -> f32 {
            self.1 += 1;
            self.0.uniform(self.1)
        }
        fn v(&mut self) -> Vec3 {
            Vec3::new(self.f(), self.f(), self.f()) * 2.0 - 1.0
        }
    }

    #[test]
    fn portable_and_avx2_tests_give_the_same_bits() {
        if !crate::isa::avx2_fma() {
            eprintln!("SKIPPED: the processor has no AVX2; only the portable tests can run");
            return;
        }
        let mut g = Mix(crate::rng::SampleKey::new(7, 0, 0), 0);
        // Small triangles in the unit cube, the room's walls and blocks (faces in the
        // planes of boxes), and rays from inside with directions that have zero
        // components, lie in those planes, or are random.
        let mut tris = crate::accel::room_triangles();
        for _ in 0..3000 {
            let c = g.v();
            tris.push([c, c + g.v() * 0.1, c + g.v() * 0.1]);
        }
        let bvh = Bvh::build(&tris, BvhKind::Wide8);
        let Layout::Wide8(w) = &bvh.layout else {
            panic!("not a Wide8 tree")
        };
        // SAFETY: the processor has AVX2 and FMA (checked above).
        let avx2 = unsafe { Avx2::new_unchecked() };
        let mut stack = w.new_stack();
        let mut hits = 0;
        for i in 0..20_000 {
            let o = if i % 4 == 0 {
                Vec3::new(g.f().round() * 2.0 - 1.0, g.v().y, g.v().z)
            } else {
                g.v()
            };
            let mut d = g.v();
            match i % 5 {
                0 => d.x = 0.0,
                1 => d = Vec3::new(0.0, 0.0, d.z),
                _ => {}
            }
            let ray = Ray::new(o, d, 0.0, if i % 3 == 0 { 0.7 } else { f32::INFINITY });
            if !crate::accel::ray_is_traceable(&ray) {
                continue;
            }
            let r = RayPre::new(&ray);
            let a = w.intersect_with(Portable, &ray, &r, &mut stack);
            let b = w.intersect_with(avx2, &ray, &r, &mut stack);
            assert_eq!(
                (a.prim, a.t.to_bits(), a.u.to_bits(), a.v.to_bits()),
                (b.prim, b.t.to_bits(), b.u.to_bits(), b.v.to_bits()),
                "{ray:?}"
            );
            assert_eq!(
                w.occluded_with(Portable, &ray, &r, &mut stack),
                w.occluded_with(avx2, &ray, &r, &mut stack),
                "{ray:?}"
            );
            hits += a.is_hit() as u32;
        }
        assert!(
            hits > 5_000,
            "{hits} hits: the rays should mostly hit something"
        );
    }
}
