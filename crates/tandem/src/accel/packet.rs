//! Ray packets against every triangle: closest hits for scenes small enough that a hierarchy
//! does not pay.
//!
//! In a closed room of a few dozen triangles (the Cornell box) a ray's segment overlaps most leaf
//! boxes, so a BVH walk spends its time on node tests, sorting and mispredicted branches for
//! about one and a half leaf packets per ray. Here eight rays are tested against one triangle at
//! a time instead, with no branches that depend on the geometry: the cost is a fixed `N / 8`
//! triangle tests per ray (the triangles stay in the L1 cache).
//!
//! The watertight test needs each ray's axis permutation (`kz` the largest direction component,
//! `kx`/`ky` swapped when it is negative), so the batch is first sorted into the six permutation
//! classes; within a packet every lane shares the permutation and only the shear differs. Every
//! lane performs exactly the floating-point operations of
//! [`WatertightRay::intersect`] in the same order, lanes whose edge functions are exactly zero are
//! decided by that scalar test itself, and the `t` error bound is the same function, so hits are
//! bit-identical to the tree traversals'. Among hits at exactly the same `t` (coincident
//! triangles) the first in the list wins, where the tree may pick another.
//!
//! Only closest hits use packets: an occlusion query stops at its first blocker in the tree,
//! and measured faster there (see `docs/performance.md`).

// Lane loops index several lane arrays at once; iterators would hide that.
#![allow(clippy::needless_range_loop)]

use glam::Vec3;

use super::ray_is_traceable;
use crate::geometry::triangle::WatertightRay;
use crate::geometry::{Hit, Ray};

/// Rays per packet.
const L: usize = 8;

/// The triangles of a small scene, in the order they are tested.
pub(crate) struct PacketScene {
    /// Vertices `[vertex][axis]`.
    tris: Vec<[[f32; 3]; 3]>,
    /// The caller's index of each triangle.
    ids: Vec<u32>,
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

/// The per-lane constants of one packet: origin in permuted axes, shear, bounds.
struct Lanes {
    ox: [f32; L],
    oy: [f32; L],
    oz: [f32; L],
    sx: [f32; L],
    sy: [f32; L],
    sz: [f32; L],
    tmin: [f32; L],
    /// Upper bound, shrinking to the closest hit so far.
    tmax: [f32; L],
    /// Lanes that hold a ray still being traced.
    active: u32,
}

impl Lanes {
    fn new(rays: &[Ray], idx: &[u32], k: [usize; 3]) -> Lanes {
        let mut l = Lanes {
            ox: [0.0; L],
            oy: [0.0; L],
            oz: [0.0; L],
            sx: [0.0; L],
            sy: [0.0; L],
            sz: [0.0; L],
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
        }
        l
    }
}

/// The watertight test of one triangle against a packet, up to the candidate lanes.
struct TriangleLanes {
    e: [[f32; L]; 3],
    inv_det: [f32; L],
    t: [f32; L],
    /// Lanes that hit within `(tmin, tmax)` and pass the `t` error bound.
    hit: u32,
    /// Active lanes with an exactly zero edge function: the scalar test decides them.
    scalar: u32,
}

impl PacketScene {
    /// The scene of `triangles` (each with the caller's index in `ids`).
    pub(crate) fn new(triangles: impl Iterator<Item = ([Vec3; 3], u32)>) -> PacketScene {
        let (tris, ids) = triangles
            .map(|(t, id)| (t.map(|p| p.to_array()), id))
            .unzip();
        PacketScene { tris, ids }
    }

    /// Bytes held.
    pub(crate) fn memory_bytes(&self) -> usize {
        self.tris.len() * (36 + 4)
    }

    /// Tests triangle `j` (axes permuted by `k`) against the active lanes of `l`: the AVX2
    /// form of the portable test below (same operations, same results).
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    #[inline(always)]
    fn test(&self, j: usize, k: [usize; 3], l: &Lanes) -> TriangleLanes {
        use super::simd::{distances, edge_functions};
        use crate::geometry::spawn::gamma;
        use std::arch::x86_64::*;
        const _: () = assert!(L == 8, "the AVX2 packet test is written for 8 lanes");
        let p = &self.tris[j];
        let [kx, ky, kz] = k;
        // SAFETY: `avx2` is enabled at compile time (this function only exists then); every
        // load and store covers one whole `[f32; 8]` lane array.
        unsafe {
            let ld = |a: &[f32; L]| _mm256_loadu_ps(a.as_ptr());
            let (ox, oy, oz) = (ld(&l.ox), ld(&l.oy), ld(&l.oz));
            let (sx, sy) = (ld(&l.sx), ld(&l.sy));
            let shear = |v: usize| {
                let az = _mm256_sub_ps(_mm256_set1_ps(p[v][kz]), oz);
                let x = _mm256_sub_ps(
                    _mm256_sub_ps(_mm256_set1_ps(p[v][kx]), ox),
                    _mm256_mul_ps(sx, az),
                );
                let y = _mm256_sub_ps(
                    _mm256_sub_ps(_mm256_set1_ps(p[v][ky]), oy),
                    _mm256_mul_ps(sy, az),
                );
                (x, y, az)
            };
            let (ax, ay, a_dz) = shear(0);
            let (bx, by, b_dz) = shear(1);
            let (cx, cy, c_dz) = shear(2);
            let ([e0, e1, e2], zero_mask, outside) = edge_functions((ax, ay), (bx, by), (cx, cy));
            let mut out = TriangleLanes {
                e: [[0.0; L]; 3],
                inv_det: [0.0; L],
                t: [0.0; L],
                hit: 0,
                scalar: zero_mask & l.active,
            };
            let cand = l.active & !zero_mask & !outside;
            if cand == 0 {
                return out;
            }
            let sz = ld(&l.sz);
            let (az, bz, cz) = (
                _mm256_mul_ps(sz, a_dz),
                _mm256_mul_ps(sz, b_dz),
                _mm256_mul_ps(sz, c_dz),
            );
            let (t, id, in_range) = distances([e0, e1, e2], [az, bz, cz], ld(&l.tmin), ld(&l.tmax));
            let cand = in_range & cand;
            if cand == 0 {
                return out;
            }
            let abs = |v: __m256| _mm256_andnot_ps(_mm256_set1_ps(-0.0), v);
            let c = |x: f32| _mm256_set1_ps(x);
            // The error bound of `triangle::t_error_bound`, operation for operation.
            let max3 = |a: __m256, b: __m256, c: __m256| {
                _mm256_max_ps(_mm256_max_ps(abs(a), abs(b)), abs(c))
            };
            let max_zt = max3(az, bz, cz);
            let max_xt = max3(ax, bx, cx);
            let max_yt = max3(ay, by, cy);
            let delta_z = _mm256_mul_ps(c(gamma(3)), max_zt);
            let delta_x = _mm256_mul_ps(c(gamma(5)), _mm256_add_ps(max_xt, max_zt));
            let delta_y = _mm256_mul_ps(c(gamma(5)), _mm256_add_ps(max_yt, max_zt));
            let delta_e = _mm256_mul_ps(
                c(2.0),
                _mm256_add_ps(
                    _mm256_add_ps(
                        _mm256_mul_ps(_mm256_mul_ps(c(gamma(2)), max_xt), max_yt),
                        _mm256_mul_ps(delta_y, max_xt),
                    ),
                    _mm256_mul_ps(delta_x, max_yt),
                ),
            );
            let max_e = max3(e0, e1, e2);
            let bound = _mm256_mul_ps(
                _mm256_mul_ps(
                    c(3.0),
                    _mm256_add_ps(
                        _mm256_add_ps(
                            _mm256_mul_ps(_mm256_mul_ps(c(gamma(3)), max_e), max_zt),
                            _mm256_mul_ps(delta_e, max_zt),
                        ),
                        _mm256_mul_ps(delta_z, max_e),
                    ),
                ),
                abs(id),
            );
            out.hit = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(t, bound)) as u32 & cand;
            if out.hit == 0 {
                return out;
            }
            let st = |dst: &mut [f32; L], v: __m256| _mm256_storeu_ps(dst.as_mut_ptr(), v);
            st(&mut out.t, t);
            st(&mut out.inv_det, id);
            st(&mut out.e[1], e1);
            st(&mut out.e[2], e2);
            out
        }
    }

    /// Tests triangle `j` (axes permuted by `k`) against the active lanes of `l`.
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    #[inline(always)]
    fn test(&self, j: usize, k: [usize; 3], l: &Lanes) -> TriangleLanes {
        let p = &self.tris[j];
        let [kx, ky, kz] = k;
        let mut x = [[0.0f32; L]; 3];
        let mut y = [[0.0f32; L]; 3];
        let mut z = [[0.0f32; L]; 3];
        for v in 0..3 {
            let (px, py, pz) = (p[v][kx], p[v][ky], p[v][kz]);
            for i in 0..L {
                let az = pz - l.oz[i];
                x[v][i] = (px - l.ox[i]) - l.sx[i] * az;
                y[v][i] = (py - l.oy[i]) - l.sy[i] * az;
                z[v][i] = az;
            }
        }
        let mut e = [[0.0f32; L]; 3];
        let mut zero = 0u32;
        let mut outside = 0u32;
        for i in 0..L {
            let (ax, ay) = (x[0][i], y[0][i]);
            let (bx, by) = (x[1][i], y[1][i]);
            let (cx, cy) = (x[2][i], y[2][i]);
            let e0 = cx * by - cy * bx;
            let e1 = ax * cy - ay * cx;
            let e2 = bx * ay - by * ax;
            e[0][i] = e0;
            e[1][i] = e1;
            e[2][i] = e2;
            let z0 = (e0 == 0.0) | (e1 == 0.0) | (e2 == 0.0);
            let neg = (e0 < 0.0) | (e1 < 0.0) | (e2 < 0.0);
            let pos = (e0 > 0.0) | (e1 > 0.0) | (e2 > 0.0);
            zero |= (z0 as u32) << i;
            outside |= ((neg & pos) as u32) << i;
        }
        let scalar = zero & l.active;
        let cand = l.active & !zero & !outside;
        let mut out = TriangleLanes {
            e,
            inv_det: [0.0; L],
            t: [0.0; L],
            hit: 0,
            scalar,
        };
        if cand == 0 {
            return out;
        }
        let mut ok = 0u32;
        for i in 0..L {
            let (e0, e1, e2) = (e[0][i], e[1][i], e[2][i]);
            let det = e0 + e1 + e2;
            let az = l.sz[i] * z[0][i];
            let bz = l.sz[i] * z[1][i];
            let cz = l.sz[i] * z[2][i];
            let t_scaled = e0 * az + e1 * bz + e2 * cz;
            let inv_det = 1.0 / det;
            let t = t_scaled * inv_det;
            let col = |r: &[[f32; L]; 3]| [r[0][i], r[1][i], r[2][i]];
            let bound = crate::geometry::triangle::t_error_bound(
                col(&x),
                col(&y),
                [az, bz, cz],
                [e0, e1, e2],
                inv_det,
            );
            let pass = (det != 0.0)
                & (det.abs() < f32::INFINITY)
                & (t > l.tmin[i])
                & (t < l.tmax[i])
                & (t > bound);
            out.inv_det[i] = inv_det;
            out.t[i] = t;
            ok |= (pass as u32) << i;
        }
        out.hit = ok & cand;
        out
    }

    /// Closest hits of `rays` into `hits` (as long as `rays`).
    pub(crate) fn intersect_batch(&self, rays: &[Ray], hits: &mut [Hit]) {
        let (order, starts) = sort_by_class(rays);
        for c in 0..UNTRACEABLE {
            let k = permutation(c);
            for chunk in order[starts[c]..starts[c + 1]].chunks(L) {
                let mut l = Lanes::new(rays, chunk, k);
                let mut best = [Hit::MISS; L];
                for j in 0..self.tris.len() {
                    let h = self.test(j, k, &l);
                    let mut m = h.hit;
                    while m != 0 {
                        let i = m.trailing_zeros() as usize;
                        m &= m - 1;
                        l.tmax[i] = h.t[i];
                        best[i] = Hit {
                            prim: self.ids[j],
                            t: h.t[i],
                            u: h.e[1][i] * h.inv_det[i],
                            v: h.e[2][i] * h.inv_det[i],
                        };
                    }
                    let mut m = h.scalar;
                    while m != 0 {
                        let i = m.trailing_zeros() as usize;
                        m &= m - 1;
                        let mut ray = rays[chunk[i] as usize];
                        ray.tmax = l.tmax[i];
                        let tri = self.tris[j].map(Vec3::from_array);
                        if let Some(th) = WatertightRay::new(&ray).intersect(&ray, &tri) {
                            l.tmax[i] = th.t;
                            best[i] = Hit {
                                prim: self.ids[j],
                                t: th.t,
                                u: th.u,
                                v: th.v,
                            };
                        }
                    }
                }
                for (i, &r) in chunk.iter().enumerate() {
                    hits[r as usize] = best[i];
                }
            }
        }
        for &r in &order[starts[UNTRACEABLE]..] {
            hits[r as usize] = Hit::MISS;
        }
    }
}

/// The class of rays that cannot hit anything (`accel::ray_is_traceable` is false), after the six
/// permutation classes.
const UNTRACEABLE: usize = 6;

/// Indices of all rays sorted by class (a counting sort): the six permutation classes, then
/// [`UNTRACEABLE`]. Class `c` is `order[starts[c]..starts[c + 1]]`.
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
