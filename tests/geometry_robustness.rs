//! Hard geometric cases for the triangle test, ray spawning and every BVH layout:
//!
//! - self-intersection after pbrt-v4's `Triangle.Reintersect` test, over coordinates from 1e-8
//!   to 1e8, and shadow rays between two surfaces;
//! - watertightness: rays aimed exactly at shared edges and vertices of closed meshes;
//! - BVH against brute force on the Stanford bunny and a random soup;
//! - the ray packets of tiny scenes (closest hits and occlusion) against brute force and the
//!   tree on the Cornell box, spawned and shadow rays included, and their tie rule.

use glam::{DVec3, Vec3};
use tandem::accel::{BuildPreset, Bvh, BvhKind, BvhOptions};
use tandem::geometry::spawn::{barycentric_point, spawn_ray, spawn_ray_to};
use tandem::geometry::triangle::WatertightRay;
use tandem::geometry::{Hit, Ray, Triangle};

const KINDS: [BvhKind; 3] = [BvhKind::Bvh2, BvhKind::Cwbvh, BvhKind::Wide8];

/// SplitMix64: a small deterministic generator for the tests.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn f(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * self.f()
    }
    fn vec(&mut self, r: f32) -> Vec3 {
        Vec3::new(self.range(-r, r), self.range(-r, r), self.range(-r, r))
    }
    fn sphere(&mut self) -> Vec3 {
        let z = self.range(-1.0, 1.0);
        let phi = self.range(0.0, std::f32::consts::TAU);
        let s = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(s * phi.cos(), s * phi.sin(), z)
    }
    /// Barycentric weights (b1, b2) uniform over the triangle.
    fn bary(&mut self) -> (f32, f32) {
        let (u, v) = (self.f(), self.f());
        if u + v > 1.0 {
            (1.0 - u, 1.0 - v)
        } else {
            (u, v)
        }
    }
}

/// A random triangle with coordinates of log-uniform magnitude in [1e-8, 1e8], sometimes far
/// from the origin relative to its size.
fn random_triangle(rng: &mut Rng) -> Triangle {
    loop {
        let r = 10f32.powf(rng.range(-8.0, 8.0));
        let offset = if rng.f() < 0.5 {
            Vec3::ZERO
        } else {
            let far = r * 10f32.powf(rng.range(0.0, 3.0));
            rng.vec(far)
        };
        let t = Triangle::new(
            offset + rng.vec(r),
            offset + rng.vec(r),
            offset + rng.vec(r),
        );
        if t.is_valid() && offset.abs().max_element() < 1e9 {
            return t;
        }
    }
}

fn normal(t: &Triangle) -> Vec3 {
    // Normalised in double precision: the cross product of tiny edges underflows in f32.
    let a = t.p[1].as_dvec3() - t.p[0].as_dvec3();
    let b = t.p[2].as_dvec3() - t.p[0].as_dvec3();
    a.cross(b).normalize().as_vec3()
}

#[test]
fn spawned_rays_never_reintersect_their_triangle() {
    let mut rng = Rng(0x5e1f);
    let (triangles, rays_per) = (1000, 1000);
    let mut failures = Vec::new();
    let mut bvh_checked = 0;
    let mut packet_failures = 0;
    for ti in 0..triangles {
        let tri = random_triangle(&mut rng);
        let n = normal(&tri);
        // A BVH of every layout over the single triangle, for a tenth of the triangles (builds
        // are not free), traced ray by ray (tree walks).
        let bvhs: Vec<Bvh> = if ti % 10 == 0 {
            KINDS.iter().map(|&k| Bvh::build(&[tri.p], k)).collect()
        } else {
            Vec::new()
        };
        let mut rays = Vec::with_capacity(rays_per);
        for _ in 0..rays_per {
            let (b1, b2) = rng.bary();
            let (p, err) = barycentric_point(&tri.p, b1, b2);
            let dir = rng.sphere();
            let ray = spawn_ray(p, err, n, dir);
            rays.push(ray);
            if let Some(h) = WatertightRay::new(&ray).intersect(&ray, &tri.p) {
                failures.push((tri, ray, h.t));
            }
            for b in &bvhs {
                bvh_checked += 1;
                assert!(
                    !b.intersect(&ray).is_hit() && !b.occluded(&ray),
                    "{:?}: ray {ray:?} re-hit its own triangle {tri:?}",
                    b.options().kind
                );
            }
        }
        // Every triangle's rays as one batch: a one-triangle scene is traced by ray packets.
        let packets = Bvh::build(&[tri.p], BvhKind::Wide8);
        let mut hits = vec![Hit::MISS; rays.len()];
        packets.intersect_batch(&rays, &mut hits);
        packet_failures += hits.iter().filter(|h| h.is_hit()).count();
        let mut occ = vec![0u32; rays.len()];
        packets.occluded_batch(&rays, &mut occ);
        packet_failures += occ.iter().filter(|&&o| o != 0).count();
    }
    assert!(bvh_checked > 0);
    assert!(
        failures.is_empty(),
        "{} of {} spawned rays re-hit their triangle; first: {:?}",
        failures.len(),
        triangles * rays_per,
        failures[0]
    );
    assert_eq!(
        packet_failures, 0,
        "{packet_failures} spawned rays re-hit (or were occluded by) their triangle through ray packets"
    );
}

#[test]
fn shadow_rays_between_surfaces_are_not_blocked_by_their_endpoints() {
    let mut rng = Rng(0x5bad);
    let mut failures = 0;
    let mut total = 0;
    for _ in 0..2000 {
        let a = random_triangle(&mut rng);
        // A second triangle of similar scale somewhere near the first.
        let scale = (a.p[1] - a.p[0]).length().max((a.p[2] - a.p[0]).length());
        let shift = rng.sphere() * scale * rng.range(0.5, 5.0);
        let b = Triangle::new(
            a.p[0] + shift + rng.vec(scale),
            a.p[1] + shift + rng.vec(scale),
            a.p[2] + shift + rng.vec(scale),
        );
        if !b.is_valid() {
            continue;
        }
        let (na, nb) = (normal(&a), normal(&b));
        let bvh = Bvh::build(&[a.p, b.p], BvhKind::default());
        for _ in 0..200 {
            let (u, v) = rng.bary();
            let (p, pe) = barycentric_point(&a.p, u, v);
            let (u, v) = rng.bary();
            let (q, qe) = barycentric_point(&b.p, u, v);
            if p == q {
                continue;
            }
            let ray = spawn_ray_to(p, pe, na, q, qe, nb);
            total += 1;
            let wt = WatertightRay::new(&ray);
            let by_a = wt.intersect(&ray, &a.p);
            let by_b = wt.intersect(&ray, &b.p);
            // The segment may genuinely cross the other triangle in between; only a hit at the
            // very ends (the endpoints' own surfaces) is a failure.
            let end_a = by_a.is_some_and(|h| h.t < 1e-3);
            let end_b = by_b.is_some_and(|h| h.t > 1.0 - 2e-3);
            if end_a || end_b {
                failures += 1;
                if failures < 5 {
                    eprintln!("shadow ray {ray:?} blocked by an endpoint: {by_a:?} {by_b:?}");
                }
            }
            // The BVH answers the same as the two triangle tests, for a single ray (tree walk)
            // and in a batch (ray packets: the scene is small).
            let mut batch = [0u32];
            bvh.occluded_batch(&[ray], &mut batch);
            assert_eq!(
                (bvh.occluded(&ray), batch[0] == 1),
                (
                    by_a.is_some() || by_b.is_some(),
                    by_a.is_some() || by_b.is_some()
                ),
                "{ray:?}"
            );
        }
    }
    assert_eq!(
        failures, 0,
        "{failures} of {total} shadow rays blocked by an endpoint"
    );
}

/// An icosphere of radius 1: shared vertices are exactly equal floats.
fn icosphere(subdivisions: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut cache = std::collections::HashMap::new();
        let mut mid = |a: u32, b: u32, v: &mut Vec<DVec3>| -> u32 {
            *cache.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                v.len() as u32 - 1
            })
        };
        let mut nf = Vec::new();
        for [a, b, c] in f {
            let ab = mid(a, b, &mut v);
            let bc = mid(b, c, &mut v);
            let ca = mid(c, a, &mut v);
            nf.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = nf;
    }
    (v.iter().map(|p| p.as_vec3()).collect(), f)
}

/// A cube [-1, 1]^3 with each face split into an n×n grid of quads, two triangles each.
fn grid_cube(n: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut v = Vec::new();
    let mut index = std::collections::HashMap::new();
    let mut f = Vec::new();
    let mut id = |p: [i32; 3], v: &mut Vec<Vec3>| -> u32 {
        *index.entry(p).or_insert_with(|| {
            let s = |c: i32| -1.0 + 2.0 * c as f32 / n as f32;
            v.push(Vec3::new(s(p[0]), s(p[1]), s(p[2])));
            v.len() as u32 - 1
        })
    };
    let n = n as i32;
    for axis in 0..3 {
        for side in [0, n] {
            for i in 0..n {
                for j in 0..n {
                    let at = |a: i32, b: i32| {
                        let mut p = [0; 3];
                        p[axis] = side;
                        p[(axis + 1) % 3] = a;
                        p[(axis + 2) % 3] = b;
                        p
                    };
                    let q = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
                    let q = q.map(|p| id(p, &mut v));
                    // Alternate the diagonal so vertices have different valences.
                    if (i + j) % 2 == 0 {
                        f.push([q[0], q[1], q[2]]);
                        f.push([q[0], q[2], q[3]]);
                    } else {
                        f.push([q[0], q[1], q[3]]);
                        f.push([q[1], q[2], q[3]]);
                    }
                }
            }
        }
    }
    (v, f)
}

fn watertight_mesh(name: &str, verts: &[Vec3], faces: &[[u32; 3]], seed: u64) {
    let tris: Vec<[Vec3; 3]> = faces.iter().map(|f| f.map(|i| verts[i as usize])).collect();
    // Targets: every vertex and the exact float midpoints of every edge (not exactly on the
    // edge in floats, but within an ulp: the rays pass as close to the edge as floats allow),
    // and points at 1/3 and 2/3 along edges.
    let mut targets: Vec<Vec3> = verts.to_vec();
    let mut edges = std::collections::HashSet::new();
    for f in faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            edges.insert((a.min(b), a.max(b)));
        }
    }
    let mut edges: Vec<_> = edges.into_iter().collect();
    edges.sort();
    for &(a, b) in &edges {
        let (pa, pb) = (verts[a as usize], verts[b as usize]);
        targets.push((pa + pb) * 0.5);
        targets.push(pa.lerp(pb, 1.0 / 3.0));
        targets.push(pa.lerp(pb, 2.0 / 3.0));
    }
    let mut rng = Rng(seed);
    for kind in [BvhKind::Wide8, BvhKind::Cwbvh, BvhKind::Bvh2] {
        let bvh = Bvh::build(&tris, kind);
        let mut misses = Vec::new();
        let mut brute_misses = 0;
        let mut count = 0;
        let mut all_rays = Vec::new();
        for &target in &targets {
            let n = target.normalize();
            for k in 0..6 {
                let origin = if k < 3 {
                    // Inside: near the centre.
                    rng.vec(0.3)
                } else {
                    // Outside, in front of the target.
                    target + (n + rng.vec(0.4)).normalize() * rng.range(0.5, 4.0)
                };
                let ray = Ray::new(origin, target - origin, 0.0, f32::INFINITY);
                all_rays.push(ray);
                let h = bvh.intersect(&ray);
                count += 1;
                if !h.is_hit() || (h.t - 1.0).abs() > 1e-4 || !bvh.occluded(&ray) {
                    misses.push((ray, h));
                }
                let (bf, _) = brute_force(&tris, &ray);
                if !bf.is_hit() || (bf.t - 1.0).abs() > 1e-4 {
                    brute_misses += 1;
                }
            }
        }
        eprintln!(
            "{name} {kind:?}: {} of {count} rays slipped through (brute force: {brute_misses})",
            misses.len()
        );
        assert_eq!(
            brute_misses, 0,
            "{name}: the triangle test itself is not watertight"
        );
        // obvhs's own traversals (Bvh2, Cwbvh) use a box test that is not conservative (and
        // clamps tiny direction components to 1/ε), so they are measured above but only the
        // Wide8 layout, which widens the far slab distance, is required to be watertight.
        if kind == BvhKind::Wide8 {
            assert!(
                misses.is_empty(),
                "{name} {kind:?}: {} of {count} rays through edges and vertices slipped through; first: {:?}",
                misses.len(),
                misses[0]
            );
            // The same rays in one batch through ray packets over every triangle.
            let options = BvhOptions {
                packet_triangles: usize::MAX,
                ..Default::default()
            };
            let packets = Bvh::build_with(&tris, options);
            let mut hits = vec![Hit::MISS; all_rays.len()];
            let mut occ = vec![0u32; all_rays.len()];
            packets.intersect_batch(&all_rays, &mut hits);
            packets.occluded_batch(&all_rays, &mut occ);
            let slipped = (0..all_rays.len())
                .filter(|&i| !hits[i].is_hit() || (hits[i].t - 1.0).abs() > 1e-4 || occ[i] == 0)
                .count();
            assert_eq!(
                slipped, 0,
                "{name}: {slipped} of {count} packet-traced rays slipped through"
            );
        }
    }
}

#[test]
fn rays_through_shared_edges_and_vertices_hit_icosphere() {
    let (v, f) = icosphere(3);
    watertight_mesh("icosphere", &v, &f, 11);
}

#[test]
fn rays_through_shared_edges_and_vertices_hit_cube() {
    let (v, f) = grid_cube(6);
    watertight_mesh("cube", &v, &f, 12);
}

/// The closest hit by testing every triangle, and how many triangles tie at that `t`.
fn brute_force(tris: &[[Vec3; 3]], ray: &Ray) -> (Hit, usize) {
    let wt = WatertightRay::new(ray);
    let mut best = Hit::MISS;
    let mut ties = 0;
    for (i, t) in tris.iter().enumerate() {
        if let Some(h) = wt.intersect(ray, t) {
            if h.t < best.t {
                best = Hit {
                    prim: i as u32,
                    t: h.t,
                    u: h.u,
                    v: h.v,
                };
                ties = 1;
            } else if h.t == best.t {
                ties += 1;
            }
        }
    }
    (best, ties)
}

fn random_rays(rng: &mut Rng, tris: &[[Vec3; 3]], count: usize) -> Vec<Ray> {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for t in tris {
        for p in t {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
    }
    let c = (lo + hi) * 0.5;
    let e = (hi - lo) * 0.5;
    (0..count)
        .map(|i| {
            let o = c + e * 1.2 * rng.vec(1.0);
            match i % 4 {
                // Aimed at a random point of a random triangle.
                0 => {
                    let t = &tris[(rng.next_u64() % tris.len() as u64) as usize];
                    let (u, v) = rng.bary();
                    let target = t[0] * (1.0 - u - v) + t[1] * u + t[2] * v;
                    Ray::new(o, target - o, 0.0, f32::INFINITY)
                }
                // A short segment.
                1 => Ray::new(o, rng.sphere(), 0.0, e.length() * rng.f()),
                // Unnormalised direction and a positive tmin.
                2 => Ray::new(o, rng.sphere() * 7.5, e.length() * 0.01, f32::INFINITY),
                _ => Ray::new(o, rng.sphere(), 0.0, f32::INFINITY),
            }
        })
        .collect()
}

fn compare_with_brute_force(name: &str, tris: &[[Vec3; 3]], rays: &[Ray], presets: &[BuildPreset]) {
    let truth: Vec<(Hit, usize)> = rays.iter().map(|r| brute_force(tris, r)).collect();
    let hits = truth.iter().filter(|t| t.0.is_hit()).count();
    assert!(
        hits > rays.len() / 4,
        "{name}: too few hits ({hits}) to test anything"
    );
    for &preset in presets {
        // Each layout walking its tree, then the packet tracer of small scenes (forced here,
        // whatever the size).
        let configs = KINDS
            .iter()
            .map(|&kind| (kind, 0))
            .chain([(BvhKind::Wide8, usize::MAX)]);
        for (kind, packet_triangles) in configs {
            let options = BvhOptions {
                kind,
                preset,
                packet_triangles,
            };
            let bvh = Bvh::build_with(tris, options);
            let kind = format!("{kind:?} packets<={packet_triangles}");
            let mut out = vec![Hit::MISS; rays.len()];
            bvh.intersect_batch(rays, &mut out);
            let mut occ = vec![0u32; rays.len()];
            bvh.occluded_batch(rays, &mut occ);
            for (i, ((want, ties), got)) in truth.iter().zip(&out).enumerate() {
                let ctx = || format!("{name} {kind:?} {preset:?} ray {i} {:?}", rays[i]);
                assert_eq!(want.t, got.t, "{}: t differs ({want:?} vs {got:?})", ctx());
                if *ties == 1 {
                    assert_eq!(want.prim, got.prim, "{}", ctx());
                    assert_eq!((want.u, want.v), (got.u, got.v), "{}", ctx());
                }
                assert_eq!(occ[i] == 1, want.is_hit(), "{}: occlusion", ctx());
            }
        }
    }
}

#[test]
fn bvh_matches_brute_force_on_random_soup() {
    let mut rng = Rng(77);
    let tris: Vec<[Vec3; 3]> = (0..3000)
        .map(|_| {
            let c = rng.vec(10.0);
            [c + rng.vec(1.0), c + rng.vec(1.0), c + rng.vec(1.0)]
        })
        .collect();
    let rays = random_rays(&mut rng, &tris, 4000);
    compare_with_brute_force(
        "soup",
        &tris,
        &rays,
        &[
            BuildPreset::Sah,
            BuildPreset::Fast,
            BuildPreset::Medium,
            BuildPreset::Slow,
        ],
    );
}

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn bvh_matches_brute_force_on_bunny() {
    let Some(path) = tandem::testdata::shared_data("meshes/stanford-bunny.obj") else {
        return;
    };
    let tris = tandem::rayfile::read_obj_triangles(&path).unwrap();
    assert_eq!(tris.len(), 69451);
    let mut rng = Rng(78);
    let rays = random_rays(&mut rng, &tris, 2000);
    compare_with_brute_force(
        "bunny",
        &tris,
        &rays,
        &[BuildPreset::Sah, BuildPreset::Medium, BuildPreset::Slow],
    );
}

/// The Cornell box (36 triangles, so traced by ray packets by default): closest hits and
/// occlusion of random rays, of rays spawned off every surface and of shadow rays between
/// surface points agree with brute force and with the tree walk (packets off).
#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn tiny_scene_packets_match_brute_force_and_tree_on_cornell_box() {
    let Some(path) = tandem::testdata::shared_data("cornell-box/CornellBox-Original.obj") else {
        return;
    };
    let tris = tandem::rayfile::read_obj_triangles(&path).unwrap();
    assert_eq!(tris.len(), 36);
    let packets = Bvh::build(&tris, BvhKind::Wide8);
    let tree = Bvh::build_with(
        &tris,
        BvhOptions {
            packet_triangles: 0,
            ..Default::default()
        },
    );
    let mut rng = Rng(0xc0b0);
    let mut rays = random_rays(&mut rng, &tris, 3000);
    // Rays spawned off random surface points in random directions, and shadow rays between
    // two surface points (finite tmax just short of the target).
    let hittable: Vec<usize> = (0..tris.len())
        .filter(|&i| Triangle { p: tris[i] }.is_valid())
        .collect();
    let pick = |rng: &mut Rng| {
        let i = hittable[(rng.next_u64() % hittable.len() as u64) as usize];
        let t = Triangle { p: tris[i] };
        let (u, v) = rng.bary();
        let (p, e) = barycentric_point(&t.p, u, v);
        (p, e, normal(&t))
    };
    for _ in 0..3000 {
        let (p, e, n) = pick(&mut rng);
        rays.push(spawn_ray(p, e, n, rng.sphere()));
        let (q, qe, qn) = pick(&mut rng);
        if p != q {
            rays.push(spawn_ray_to(p, e, n, q, qe, qn));
        }
    }
    let mut hits = vec![Hit::MISS; rays.len()];
    let mut tree_hits = vec![Hit::MISS; rays.len()];
    packets.intersect_batch(&rays, &mut hits);
    tree.intersect_batch(&rays, &mut tree_hits);
    let mut occ = vec![0u32; rays.len()];
    let mut tree_occ = vec![0u32; rays.len()];
    packets.occluded_batch(&rays, &mut occ);
    tree.occluded_batch(&rays, &mut tree_occ);
    let (mut hit_count, mut blocked) = (0, 0);
    for (i, r) in rays.iter().enumerate() {
        let (want, ties) = brute_force(&tris, r);
        let got = hits[i];
        assert_eq!(want.t, got.t, "ray {i} {r:?}: t ({want:?} vs {got:?})");
        assert_eq!(tree_hits[i].t, got.t, "ray {i} {r:?}: t against the tree");
        if ties == 1 {
            assert_eq!(want, got, "ray {i} {r:?}");
            assert_eq!(tree_hits[i], got, "ray {i} {r:?}: against the tree");
        } else if want.is_hit() {
            // Coincident triangles (the tall box repeats a face): the lowest index wins.
            assert_eq!(want.prim, got.prim, "ray {i} {r:?}: tie rule");
        }
        assert_eq!(occ[i] == 1, want.is_hit(), "ray {i} {r:?}: occlusion");
        assert_eq!(
            occ[i], tree_occ[i],
            "ray {i} {r:?}: occlusion against the tree"
        );
        hit_count += want.is_hit() as usize;
        blocked += (occ[i] == 1 && r.tmax.is_finite()) as usize;
    }
    // Enough of both answers to test anything.
    assert!(hit_count > rays.len() / 2 && hit_count < rays.len());
    assert!(blocked > 100, "{blocked} shadow rays blocked");
}

/// Packets pick the lowest caller index among triangles hit at exactly the same `t`, whatever
/// the order their groups are tested in, and never let a ray's own `tmax` count as a tie.
#[test]
fn tiny_scene_packets_break_exact_ties_by_lowest_index() {
    let quad = |z: f32| {
        [
            [
                Vec3::new(-1.0, -1.0, z),
                Vec3::new(1.0, -1.0, z),
                Vec3::new(1.0, 1.0, z),
            ],
            [
                Vec3::new(-1.0, -1.0, z),
                Vec3::new(1.0, 1.0, z),
                Vec3::new(-1.0, 1.0, z),
            ],
        ]
    };
    // The near quad (z = 1) twice, coincident, among far ones, in several orders: the
    // groups (tree leaves) need not follow the caller's order.
    let layouts: [&[f32]; 4] = [
        &[3.0, 1.0, 2.0, 1.0],
        &[1.0, 5.0, 4.0, 3.0, 2.0, 1.0],
        &[2.0, 3.0, 1.0, 4.0, 1.0, 6.0, 5.0],
        &[1.0, 1.0, 7.0, 6.0, 5.0, 4.0, 3.0, 2.0],
    ];
    for zs in layouts {
        let tris: Vec<[Vec3; 3]> = zs.iter().flat_map(|&z| quad(z)).collect();
        check_ties(&tris);
    }
}

fn check_ties(tris: &[[Vec3; 3]]) {
    let bvh = Bvh::build(tris, BvhKind::Wide8);
    let mut rng = Rng(0x7e5);
    let rays: Vec<Ray> = (0..4000)
        .map(|i| {
            let o = Vec3::new(rng.range(-0.9, 0.9), rng.range(-0.9, 0.9), -1.0);
            // Every fourth ray ends exactly at the near quad (tmax = its t): a miss.
            let tmax = if i % 4 == 0 { 2.0 } else { f32::INFINITY };
            Ray::new(o, Vec3::Z, 0.0, tmax)
        })
        .collect();
    let mut hits = vec![Hit::MISS; rays.len()];
    bvh.intersect_batch(&rays, &mut hits);
    let mut occ = vec![0u32; rays.len()];
    bvh.occluded_batch(&rays, &mut occ);
    for (i, r) in rays.iter().enumerate() {
        let (want, ties) = brute_force(tris, r);
        if i % 4 == 0 {
            assert!(!hits[i].is_hit() && occ[i] == 0, "ray {i}: {:?}", hits[i]);
            continue;
        }
        assert!(want.is_hit() && ties >= 2, "ray {i}: {want:?} {ties}");
        assert_eq!(hits[i], want, "ray {i} {r:?} in {tris:?}");
        assert_eq!(occ[i], 1);
    }
}
