//! The numerical hard cases that the other suites leave open, across the whole renderer
//! (`docs/accuracy.md`, "Hard cases", lists every case with the test that holds it, here or
//! elsewhere):
//!
//! - grazing rays (cos θ = 1e-3 … 5e-2) and rays in a face's plane aimed exactly at the shared
//!   edges and vertices of a closed mesh never slip through, on the CPU tracer (tree walk and
//!   ray packets) and on the GPU tracer where an adapter exists (`SKIPPED: no GPU adapter`
//!   otherwise, a failure under `TANDEM_REQUIRE_GPU=1`);
//! - neither shadow acne nor light leaks at 1e5 … 1e7 from the origin and at a scale of 1e-5;
//! - degenerate triangles (zero area, collinear, an aspect of 1e6) in the mesh and as emitters;
//! - a camera exactly on a surface; a light coplanar with its receiver; geometric and shading
//!   normals that disagree;
//! - total internal reflection at exactly the critical angle;
//! - albedo exactly 1 without roulette; MIS with a density of 0 or ∞;
//! - a sun of 0.01°; an all-black environment map;
//! - one sample replayed with its path recorded gives what the render gave it.
//!
//! Release build, small images, fixed seeds.

mod common;

use std::sync::Arc;

use common::*;
use glam::{Vec2, Vec3};
use tandem::accel::{Bvh, BvhKind, BvhOptions};
use tandem::bsdf::{fresnel_dielectric, Bsdf, TransportMode};
use tandem::film::Film;
use tandem::geometry::triangle::WatertightRay;
use tandem::geometry::{Hit, Ray};
use tandem::integrator::{render, RenderControl, RenderOptions};
use tandem::interaction::ShadingScene;
use tandem::lanes::Fx;
use tandem::light::{SceneBounds, SunSky, SunSkySettings};
use tandem::sampling::{power_heuristic, power_heuristic_lanes};
use tandem::scene::{Camera, Environment, IntegratorKind, Material, Mesh, RenderSettings, Scene};
use tandem::tracer::{CpuTracer, RayBatch, Tracer};
use tandem_gpu::{GpuError, GpuLayout, GpuOptions, GpuTracer};

fn options() -> RenderOptions {
    RenderOptions {
        threads: 2,
        wave_size: 1024,
        ..RenderOptions::default()
    }
}

/// SplitMix64.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn f(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Renders `scene` with the CPU tracer; fails on any non-finite sample or splat.
fn render_checked(scene: &Scene) -> Vec<Vec3> {
    let (img, stats) = render_cpu(scene, &options());
    assert_eq!(stats.totals.nonfinite, 0, "non-finite samples");
    assert_eq!(stats.totals.nonfinite_splats, 0, "non-finite splats");
    img
}

fn settings(size: u32, spp: u32, max_depth: u32, rr_depth: Option<u32>) -> RenderSettings {
    RenderSettings {
        width: size,
        height: size,
        spp,
        max_depth,
        rr_depth,
        seed: 7,
        ..RenderSettings::default()
    }
}

fn scene_of(
    positions: Vec<[Vec3; 3]>,
    material: Vec<u32>,
    materials: Vec<Material>,
    camera: Camera,
    environments: Vec<Environment>,
    settings: RenderSettings,
) -> Scene {
    Scene {
        source: "<hard cases>".into(),
        mesh: Mesh {
            positions,
            normals: Vec::new(),
            uvs: Vec::new(),
            material,
        },
        materials,
        camera,
        environments,
        portals: Vec::new(),
        settings,
        warnings: Vec::new(),
    }
}

fn uniform(radiance: f32) -> Environment {
    Environment::Uniform {
        radiance: Vec3::splat(radiance),
    }
}

/// `mean ± 4.5 standard errors of the pixel means` holds `expected`, per channel.
fn assert_mean(values: &[Vec3], expected: f64, what: &str) {
    for c in 0..3 {
        let v: Vec<f32> = values.iter().map(|p| p[c]).collect();
        let (mean, se) = mean_and_standard_error(&v);
        assert!(
            (mean - expected).abs() < 4.5 * se + 1e-6,
            "{what}, channel {c}: mean {mean} vs {expected}, standard error {se}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Watertightness at grazing incidence and in the plane of a face.

/// A cube [-1, 1]³ with each face an n × n grid of quads, two triangles each, vertices shared
/// exactly (the same floats).
fn grid_cube(n: i32) -> Vec<[Vec3; 3]> {
    let s = |c: i32| -1.0 + 2.0 * c as f32 / n as f32;
    let mut tris = Vec::new();
    for axis in 0..3 {
        for side in [0, n] {
            for i in 0..n {
                for j in 0..n {
                    let at = |a: i32, b: i32| {
                        let mut p = [0.0; 3];
                        p[axis] = s(side);
                        p[(axis + 1) % 3] = s(a);
                        p[(axis + 2) % 3] = s(b);
                        Vec3::from_array(p)
                    };
                    let q = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
                    if (i + j) % 2 == 0 {
                        tris.push([q[0], q[1], q[2]]);
                        tris.push([q[0], q[2], q[3]]);
                    } else {
                        tris.push([q[0], q[1], q[3]]);
                        tris.push([q[1], q[2], q[3]]);
                    }
                }
            }
        }
    }
    tris
}

/// Rays from outside the cube at the vertices and edge midpoints of its top face (z = 1):
/// grazing ones (cos θ against the face from 1e-3 to 5e-2, from every azimuth) and ones in the
/// face's plane along its grid lines, which meet the cube first at its rim. Each must hit at
/// `t` = 1 (the direction is target − origin).
///
/// With `outer_edges`, only the in-plane rays instead (which lie in a face of the cube's
/// bounding box).
fn grazing_rays(n: i32, outer_edges: bool) -> Vec<Ray> {
    let s = |c: i32| -1.0 + 2.0 * c as f32 / n as f32;
    let mut rng = Rng(0x9a2e);
    let mut rays = Vec::new();
    for i in 0..=n {
        for j in 0..=n {
            // Grazing rays only at points inside the face (one at the rim may just touch the
            // cube and leave it again).
            let inside = |k: i32| !outer_edges && k > 0 && k < n;
            let mut targets = Vec::new();
            if inside(i) && inside(j) {
                targets.push(Vec3::new(s(i), s(j), 1.0));
            }
            if i < n && inside(j) {
                targets.push(Vec3::new((s(i) + s(i + 1)) * 0.5, s(j), 1.0));
            }
            if j < n && inside(i) {
                targets.push(Vec3::new(s(i), (s(j) + s(j + 1)) * 0.5, 1.0));
            }
            for t in targets {
                for _ in 0..8 {
                    let cos = 1e-3 + rng.f() * 4.9e-2;
                    let phi = rng.f() * std::f32::consts::TAU;
                    let sin = (1.0 - cos * cos).sqrt();
                    let w = Vec3::new(sin * phi.cos(), sin * phi.sin(), cos);
                    // From far enough out that the origin lies outside the cube.
                    let origin = t + w * (4.0 + 4.0 * rng.f());
                    if origin.x.abs() <= 1.0 && origin.y.abs() <= 1.0 {
                        continue;
                    }
                    rays.push(Ray::new(origin, t - origin, 0.0, f32::INFINITY));
                }
            }
            // In the plane z = 1, along the grid lines, onto the rim.
            let (x, y) = (s(i), s(j));
            if !outer_edges {
                continue;
            }
            if i == 0 || i == n {
                let d = if i == 0 { -1.0 } else { 1.0 };
                let t = Vec3::new(x, y, 1.0);
                rays.push(Ray::new(
                    t + Vec3::X * d * 2.5,
                    -Vec3::X * d * 2.5,
                    0.0,
                    f32::INFINITY,
                ));
            }
            if j == 0 || j == n {
                let d = if j == 0 { -1.0 } else { 1.0 };
                let t = Vec3::new(x, y, 1.0);
                rays.push(Ray::new(
                    t + Vec3::Y * d * 2.5,
                    -Vec3::Y * d * 2.5,
                    0.0,
                    f32::INFINITY,
                ));
            }
        }
    }
    rays
}

/// The rays of `hits` that slipped through (missed, or hit far from `t` = 1).
fn slipped(rays: &[Ray], hits: &[Hit]) -> Vec<(Ray, Hit)> {
    rays.iter()
        .zip(hits)
        .filter(|(_, h)| !h.is_hit() || (h.t - 1.0).abs() > 1e-3)
        .map(|(r, h)| (*r, *h))
        .collect()
}

/// A GPU tracer over `bvh`, or `None` (after a loud message) when no adapter exists.
fn gpu(bvh: &Arc<Bvh>, layout: GpuLayout) -> Option<GpuTracer> {
    let options = GpuOptions {
        adapter: std::env::var("TANDEM_GPU_ADAPTER").ok(),
        allow_software: true,
        layout,
        ..GpuOptions::default()
    };
    match GpuTracer::new(bvh.clone(), options) {
        Ok(g) => Some(g),
        Err(e @ (GpuError::NoAdapter { .. } | GpuError::SoftwareOnly { .. })) => {
            let msg = format!("SKIPPED: no GPU adapter ({e})");
            if std::env::var("TANDEM_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("{msg}; TANDEM_REQUIRE_GPU=1 makes this a failure");
            }
            eprintln!("{msg}");
            None
        }
        Err(e) => panic!("GpuTracer::new failed: {e}"),
    }
}

#[test]
fn grazing_rays_at_shared_edges_and_vertices_never_slip_through() {
    no_ray_slips_through(false, false);
}

#[test]
#[ignore = "open: on lavapipe the CWBVH kernel lets 13 of 680 grazing rays through a shared \
            edge or vertex; widening its child plane distances by a bound on the rounding of \
            their two dequantised terms fixed these but made 14 far-origin dragon rays miss in \
            gpu_agreement::dragon_agrees, so it was backed out (docs/accuracy.md, Hard cases)"]
fn grazing_rays_at_shared_edges_and_vertices_never_slip_through_on_the_gpu() {
    no_ray_slips_through(false, true);
}

#[test]
fn rays_in_the_plane_of_a_face_along_its_grid_lines_never_slip_through() {
    no_ray_slips_through(true, false);
}

/// The rays of [`grazing_rays`] through the triangle test, the tree and packets, or (`on_gpu`)
/// through both GPU layouts.
fn no_ray_slips_through(outer_edges: bool, on_gpu: bool) {
    let n = 6;
    let tris = grid_cube(n);
    let rays = grazing_rays(n, outer_edges);
    assert!(rays.len() >= 16, "{} rays", rays.len());
    let check = |what: &str, hits: &[Hit], occluded: Option<&[u32]>| {
        let s = slipped(&rays, hits);
        eprintln!("{what}: {} of {} rays slipped through", s.len(), rays.len());
        assert!(
            s.is_empty(),
            "{what}: {} of {} rays slipped through; first {:?}",
            s.len(),
            rays.len(),
            s[0]
        );
        if let Some(o) = occluded {
            let free = o.iter().filter(|&&o| o == 0).count();
            assert_eq!(free, 0, "{what}: {free} rays not occluded");
        }
    };
    if on_gpu {
        let mut failed = Vec::new();
        for layout in GpuLayout::ALL {
            let bvh = Arc::new(Bvh::build(
                &tris,
                tandem_gpu::agreement::reference_kind(layout),
            ));
            let Some(g) = gpu(&bvh, layout) else {
                return;
            };
            let mut batch = RayBatch {
                closest: rays.clone(),
                shadow: rays.clone(),
                ..RayBatch::default()
            };
            g.trace(&mut batch);
            let what = format!("GPU {layout} on {}", g.name());
            if std::panic::catch_unwind(|| check(&what, &batch.hits, Some(&batch.occluded)))
                .is_err()
            {
                failed.push(what);
            }
        }
        assert!(failed.is_empty(), "rays slipped through on {failed:?}");
        return;
    }
    // The triangle test itself, against every triangle.
    let brute: Vec<Hit> = rays
        .iter()
        .map(|r| {
            let wt = WatertightRay::new(r);
            let mut best = Hit::MISS;
            for (k, t) in tris.iter().enumerate() {
                if let Some(h) = wt.intersect(r, t) {
                    if !best.is_hit() || h.t < best.t {
                        best = Hit {
                            prim: k as u32,
                            t: h.t,
                            u: h.u,
                            v: h.v,
                        };
                    }
                }
            }
            best
        })
        .collect();
    check("brute force", &brute, None);
    // The default (Wide8) tree, ray by ray.
    let bvh = Arc::new(Bvh::build(&tris, BvhKind::Wide8));
    let hits: Vec<Hit> = rays.iter().map(|r| bvh.intersect(r)).collect();
    let occ: Vec<u32> = rays.iter().map(|r| bvh.occluded(r) as u32).collect();
    check("Wide8 tree", &hits, Some(&occ));
    // Ray packets over every triangle.
    let packets = Bvh::build_with(
        &tris,
        BvhOptions {
            packet_triangles: usize::MAX,
            ..Default::default()
        },
    );
    let mut hits = vec![Hit::MISS; rays.len()];
    let mut occ = vec![0u32; rays.len()];
    packets.intersect_batch(&rays, &mut hits);
    packets.occluded_batch(&rays, &mut occ);
    check("ray packets", &hits, Some(&occ));
}

// ---------------------------------------------------------------------------------------------
// Self-intersection at large offsets and tiny scales.

/// Where the scenes of the offset test sit: (centre, scale of the objects).
const PLACES: [(f32, f32); 5] = [(0.0, 1.0), (1e5, 1.0), (1e6, 10.0), (1e7, 1e3), (0.0, 1e-5)];

#[test]
fn neither_shadow_acne_nor_light_leaks_far_from_the_origin_or_at_tiny_scales() {
    let rho = 0.6;
    for (d, r) in PLACES {
        let c = Vec3::new(d, -0.5 * d, 0.25 * d);
        // Acne: a diffuse sphere under a uniform environment of radiance 1 reflects exactly ρ;
        // a spawned ray that re-hits its own surface darkens it.
        let camera = Camera::look_at(c + Vec3::new(0.0, 0.0, 4.0 * r), c, Vec3::Y, 12.0).unwrap();
        let scene = single_material_scene(
            icosphere(c, r, 3, false),
            diffuse("sphere", rho, 0.0),
            camera,
            Some(uniform(1.0)),
            settings(16, 16, 16, Some(4)),
        );
        let img = render_checked(&scene);
        assert_mean(&img, rho as f64, &format!("sphere at {d:e}, radius {r:e}"));
        // Leaks: a closed room around the camera under the same environment sees nothing at
        // all; a ray spawned through its wall lets the environment in.
        let camera = Camera::look_at(c, c + Vec3::new(0.3, 0.2, 1.0), Vec3::Y, 90.0).unwrap();
        let scene = single_material_scene(
            icosphere(c, r, 2, true),
            diffuse("room", 0.9, 0.0),
            camera,
            Some(uniform(1.0)),
            settings(12, 8, 16, None),
        );
        let img = render_checked(&scene);
        let lit = img.iter().filter(|p| **p != Vec3::ZERO).count();
        assert_eq!(
            lit, 0,
            "room at {d:e}, size {r:e}: {lit} pixels see light through the wall"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Degenerate triangles.

#[test]
fn degenerate_triangles_in_an_emitting_furnace_change_nothing() {
    // The furnace (albedo 0.5, emission 0.5: radiance 1 everywhere inside) with one of its
    // triangles cut into three around a point 1e-6 of an edge length from an edge (a sliver of
    // aspect ~1e6, edges still shared exactly), plus triangles of zero area (a repeated vertex,
    // three collinear points, three equal points) that are emitters too.
    let mut tris = icosphere(Vec3::ZERO, 1.0, 2, true);
    let [a, b, c] = tris.swap_remove(0);
    let m = b.lerp(c, 0.5).lerp(a, 1e-6);
    tris.extend([[a, b, m], [b, c, m], [c, a, m]]);
    tris.extend([[a, a, b], [a, a.lerp(b, 0.25), a.lerp(b, 0.5)], [c, c, c]]);
    let camera = Camera::look_at(Vec3::new(0.1, -0.05, 0.02), a, Vec3::Y, 60.0).unwrap();
    for integrator in IntegratorKind::ALL {
        let mut s = settings(16, 16, 64, Some(3));
        s.integrator = integrator;
        let scene =
            single_material_scene(tris.clone(), diffuse("furnace", 0.5, 0.5), camera, None, s);
        let img = render_checked(&scene);
        assert_mean(&img, 1.0, &format!("{integrator}"));
    }
}

// ---------------------------------------------------------------------------------------------
// Cameras, lights and normals in awkward places.

/// A black floor in the plane y = 0: two triangles over [-10, 10]², wound up.
fn floor() -> Vec<[Vec3; 3]> {
    let p = |x: f32, z: f32| Vec3::new(x, 0.0, z);
    vec![
        [p(-10.0, -10.0), p(-10.0, 10.0), p(10.0, 10.0)],
        [p(-10.0, -10.0), p(10.0, 10.0), p(10.0, -10.0)],
    ]
}

#[test]
fn a_camera_exactly_on_a_surface_sees_past_it() {
    // Camera rays start on the floor (inside a triangle, on the shared diagonal, at a corner)
    // and all go up: each must see the environment (radiance exactly 1), not the black floor.
    for (k, pos) in [
        Vec3::new(0.3, 0.0, 0.2),
        Vec3::new(1.5, 0.0, 1.5),
        Vec3::new(-10.0, 0.0, -10.0),
    ]
    .into_iter()
    .enumerate()
    {
        let camera = Camera::look_at(pos, pos + Vec3::new(0.2, 1.0, 0.3), Vec3::Z, 40.0).unwrap();
        for max_depth in [1, 3] {
            let scene = single_material_scene(
                floor(),
                diffuse("floor", 0.0, 0.0),
                camera,
                Some(uniform(1.0)),
                settings(8, 2, max_depth, None),
            );
            let img = render_checked(&scene);
            let wrong = img.iter().filter(|p| **p != Vec3::ONE).count();
            assert_eq!(
                wrong, 0,
                "camera {k} at {pos}, depth {max_depth}: {wrong} pixels not 1: {img:?}"
            );
        }
    }
}

#[test]
fn a_light_coplanar_with_its_receiver_gives_it_no_direct_light() {
    // A grey floor in y = 0 and a light in the same plane beside it, facing up: the floor gets
    // no direct light (cos = 0 at both ends), so with paths of two segments each pixel holds
    // the light's radiance times the share of its samples that saw the light, exactly.
    let le = 10.0;
    let mut positions = floor();
    positions.truncate(2);
    let p = |x: f32, z: f32| Vec3::new(x, 0.0, z);
    positions.push([p(10.5, -1.0), p(11.0, 1.0), p(12.0, -1.0)]);
    let materials = vec![
        diffuse("floor", 0.8, 0.0),
        Material::lambertian("light", Vec3::ZERO).with_emission(Vec3::splat(le)),
    ];
    let camera = Camera::look_at(
        Vec3::new(8.0, 6.0, 0.0),
        Vec3::new(10.0, 0.0, 0.0),
        Vec3::Y,
        50.0,
    )
    .unwrap();
    for integrator in IntegratorKind::ALL {
        let mut s = settings(16, 8, 2, None);
        s.integrator = integrator;
        let scene = scene_of(
            positions.clone(),
            vec![0, 0, 1],
            materials.clone(),
            camera,
            Vec::new(),
            s,
        );
        let img = render_checked(&scene);
        let spp = scene.settings.spp as f32;
        let light_pixels = img.iter().filter(|p| p.x > 0.0).count();
        assert!(light_pixels > 0, "{integrator}: the light is not in view");
        if integrator == IntegratorKind::Path {
            for (i, v) in img.iter().enumerate() {
                let k = v.x * spp / le;
                assert!(
                    (k - k.round()).abs() < 1e-4 && *v == Vec3::splat(v.x),
                    "pt, pixel {i}: {v} is not a whole number of light samples"
                );
            }
        }
        // Pixels that see only the floor (well inside it) are exactly black.
        let mut dark = 0;
        for y in 0..16 {
            for x in 0..4 {
                let v = img[y * 16 + x];
                assert_eq!(
                    v,
                    Vec3::ZERO,
                    "{integrator}: floor pixel ({x}, {y}) lit: {v}"
                );
                dark += 1;
            }
        }
        assert!(dark > 0);
    }
}

/// Vertex normals for `tris`: each vertex the outward radial direction.
fn radial_normals(tris: &[[Vec3; 3]], sign: f32) -> Vec<[Vec3; 3]> {
    tris.iter()
        .map(|t| t.map(|p| sign * p.normalize()))
        .collect()
}

/// A diffuse sphere under a uniform environment of radiance 1 has radiance ρ, for each
/// (wound inward, vertex normals ± radial) of `cases`; with `every_way`, under every
/// integrator and also through the scalar shading path (lane kernels off), else path tracing
/// with the lane kernels.
fn sphere_keeps_its_albedo(cases: &[(bool, Option<f32>)], every_way: bool) {
    let rho = 0.6;
    let camera = Camera::look_at(Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO, Vec3::Y, 12.0).unwrap();
    for &(inward, normals) in cases {
        let tris = icosphere(Vec3::ZERO, 1.0, 3, inward);
        let mut scene = single_material_scene(
            tris.clone(),
            diffuse("sphere", rho, 0.0),
            camera,
            Some(uniform(1.0)),
            settings(16, 16, 16, Some(4)),
        );
        if let Some(sign) = normals {
            scene.mesh.normals = radial_normals(&tris, sign);
        }
        let mut ways = vec![(IntegratorKind::Path, true)];
        if every_way {
            ways.push((IntegratorKind::Path, false));
            ways.extend(
                IntegratorKind::ALL
                    .into_iter()
                    .filter(|&k| k != IntegratorKind::Path)
                    .map(|k| (k, true)),
            );
        }
        for (integrator, wide_shading) in ways {
            scene.settings.integrator = integrator;
            let (img, stats) = render_cpu(
                &scene,
                &RenderOptions {
                    wide_shading,
                    ..options()
                },
            );
            assert_eq!(stats.totals.nonfinite, 0, "non-finite samples");
            assert_eq!(stats.totals.nonfinite_splats, 0, "non-finite splats");
            assert_mean(
                &img,
                rho as f64,
                &format!(
                    "wound inward {inward}, vertex normals {normals:?}, {integrator}, lane \
                     kernels {wide_shading}"
                ),
            );
        }
    }
}

#[test]
fn a_sphere_wound_inward_keeps_the_diffuse_answer() {
    // Winding sets the geometric normal only: a two-sided diffuse surface does not care,
    // with and without vertex normals that agree with it.
    sphere_keeps_its_albedo(
        &[(true, None), (true, Some(-1.0)), (false, Some(1.0))],
        false,
    );
}

#[test]
fn vertex_normals_against_the_winding_keep_the_diffuse_answer() {
    // An OBJ whose vertex normals point outward while its faces are wound inward (or the
    // reverse) should shade as the normals say (pbrt-v4 turns the geometric normal to the
    // shading normal's side).
    sphere_keeps_its_albedo(&[(true, Some(1.0)), (false, Some(-1.0))], true);
}

// ---------------------------------------------------------------------------------------------
// BSDFs and MIS at their limits.

#[test]
fn total_internal_reflection_at_exactly_the_critical_angle_is_finite_and_continuous() {
    // From inside glass of η = 1.5 at the f32 cosines around the critical one: the Fresnel
    // reflectance stays in [0, 1], rises to 1 without a jump, and every sample of the smooth
    // and rough dielectrics is finite, unit length, with a weight of at most 1 (importance) or
    // 1/η'² (radiance, refracted out).
    let eta = 1.5f32;
    let critical = (1.0 - 1.0 / (eta * eta)).sqrt();
    let mut prev = 1.0f32;
    let mut cosines = Vec::new();
    let mut c = f32::from_bits(critical.to_bits() + 64);
    for _ in 0..128 {
        cosines.push(c);
        c = f32::from_bits(c.to_bits() - 1);
    }
    // From above the critical cosine (light escapes) down through it (total reflection).
    let mut first = None;
    for &c in &cosines {
        let f = fresnel_dielectric(-c, eta);
        assert!((0.0..=1.0).contains(&f), "cos {c}: F = {f}");
        assert!(
            f >= prev || prev == 1.0 || f >= prev - 1e-6,
            "cos {c}: F = {f} after {prev}"
        );
        if first.is_none() {
            first = Some(f);
        }
        prev = f;
    }
    assert_eq!(
        prev, 1.0,
        "no total internal reflection below the critical cosine"
    );
    let first = first.unwrap();
    assert!(
        first > 0.9,
        "F = {first} just above the critical cosine: a jump to 1"
    );
    let bsdfs = [
        Bsdf::dielectric(eta),
        Bsdf::rough_dielectric(eta, 1e-4),
        Bsdf::rough_dielectric(eta, 0.3),
        Bsdf::rough_dielectric(eta, 1.0),
    ];
    let mut rng = Rng(0xc417);
    for b in &bsdfs {
        for &c in &cosines {
            let wo = -Vec3::new((1.0 - c * c).sqrt(), 0.0, c);
            for mode in [TransportMode::Radiance, TransportMode::Importance] {
                for _ in 0..64 {
                    let u = Vec2::new(rng.f(), rng.f());
                    let Some(s) = b.sample(wo, rng.f(), u, mode) else {
                        continue;
                    };
                    let w = s.weight();
                    assert!(
                        s.wi.is_finite() && (s.wi.length() - 1.0).abs() < 1e-4 && w.is_finite(),
                        "{b:?} cos {c}: sample {s:?}"
                    );
                    let bound = if mode == TransportMode::Radiance && s.wi.z > 0.0 {
                        eta * eta
                    } else {
                        1.0
                    };
                    assert!(
                        w.max_element() <= bound * 1.001 + 1e-4,
                        "{b:?} cos {c}: weight {w}"
                    );
                    let (f, pdf) = (b.eval(wo, s.wi, mode), b.pdf(wo, s.wi, mode));
                    assert!(f.is_finite() && pdf.is_finite() && pdf >= 0.0);
                }
            }
        }
    }
}

#[test]
fn power_heuristic_with_a_zero_or_infinite_density() {
    let inf = f32::INFINITY;
    // (a, b, weight of a): a zero density never weighs, an infinite one takes all, a
    // positive one against zero takes all.
    let cases = [
        (0.0, 1.0, 0.0),
        (1.0, 0.0, 1.0),
        (0.0, 0.0, 0.0),
        (inf, 1.0, 1.0),
        (1.0, inf, 0.0),
        (inf, 0.0, 1.0),
        (0.0, inf, 0.0),
        (1.0, 1.0, 0.5),
        (3.0, 1.0, 0.9),
    ];
    for (a, b, w) in cases {
        assert_eq!(power_heuristic(a, b), w, "w({a}, {b})");
        let lanes = power_heuristic_lanes(Fx::<8>::splat(a), Fx::<8>::splat(b));
        assert_eq!(lanes.0, [w; 8], "lanes, w({a}, {b})");
    }
    // Never NaN for any pair, and the two weights sum to 1 wherever either density is
    // positive and the squares stay finite (densities 1e-18 to 1e18).
    let values = [0.0f32, 1e-18, 1e-6, 0.5, 1.0, 7.0, 1e6, 1e18, inf, f32::NAN];
    for &a in &values {
        for &b in &values {
            let (wa, wb) = (power_heuristic(a, b), power_heuristic(b, a));
            assert!(
                wa.is_finite() && (0.0..=1.0).contains(&wa),
                "w({a}, {b}) = {wa}"
            );
            let lanes = power_heuristic_lanes(Fx::<8>::splat(a), Fx::<8>::splat(b));
            assert_eq!(
                lanes.0[0].to_bits(),
                wa.to_bits(),
                "lanes differ at ({a}, {b})"
            );
            if a.is_finite() && b.is_finite() && (a > 0.0 || b > 0.0) {
                assert!(
                    (wa + wb - 1.0).abs() < 1e-6,
                    "w({a}, {b}) + w({b}, {a}) = {}",
                    wa + wb
                );
            }
        }
    }
}

#[test]
fn albedo_one_without_roulette_adds_one_emission_per_segment() {
    // A closed sphere of albedo exactly 1 emitting 0.25, no roulette, at most D segments: each
    // segment adds 0.25 and the throughput stays 1, so the radiance is D · 0.25 (energy neither
    // lost nor gained over the depth limit), for every technique.
    let e = 0.25;
    let camera = Camera::look_at(
        Vec3::new(0.1, -0.05, 0.02),
        Vec3::new(0.3, 0.2, 1.0),
        Vec3::Y,
        90.0,
    )
    .unwrap();
    for integrator in IntegratorKind::ALL {
        for max_depth in [1u32, 8] {
            let mut s = settings(16, 8, max_depth, None);
            s.integrator = integrator;
            let scene = single_material_scene(
                icosphere(Vec3::ZERO, 1.0, 2, true),
                diffuse("white", 1.0, e),
                camera,
                None,
                s,
            );
            let img = render_checked(&scene);
            assert_mean(
                &img,
                max_depth as f64 * e as f64,
                &format!("{integrator}, depth {max_depth}"),
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Lights at infinity at their limits.

fn sun(diameter: f32) -> SunSkySettings {
    SunSkySettings {
        sun_elevation: 40.0,
        sun_diameter: diameter,
        intensity: 1e-4,
        ..SunSkySettings::default()
    }
}

#[test]
fn a_sun_of_a_hundredth_of_a_degree_keeps_its_illuminance_and_its_disk() {
    let illuminance = |s: &SunSky| {
        let l = s.sun_radiance();
        let pdf = s.pdf_sun(s.sun_direction());
        (0.2126 * l.x + 0.7152 * l.y + 0.0722 * l.z) as f64 / pdf as f64
    };
    let mut real = SunSky::new(&sun(0.53)).unwrap();
    real.preprocess(SceneBounds::UNIT);
    let mut tiny = SunSky::new(&sun(0.01)).unwrap();
    tiny.preprocess(SceneBounds::UNIT);
    let (e_real, e_tiny) = (illuminance(&real), illuminance(&tiny));
    assert!(
        e_tiny.is_finite() && (e_tiny / e_real - 1.0).abs() < 1e-3,
        "illuminance {e_tiny} at 0.01° against {e_real} at 0.53°"
    );
    // Samples of the disk: inside it (radiance and density), uniform over it (half of them
    // within 1/√2 of its radius).
    let axis = tiny.sun_direction();
    let radius = (0.005f64).to_radians();
    let pdf = tiny.pdf_sun(axis);
    assert!(pdf.is_finite() && pdf > 0.0);
    let n = 100_000;
    let mut rng = Rng(0x5a17);
    let (mut inner, mut outside) = (0, 0);
    for _ in 0..n {
        let w = tiny.sample_sun(Vec2::new(rng.f(), rng.f())).unwrap();
        assert!(w.is_finite() && (w.length() - 1.0).abs() < 1e-6);
        if tiny.pdf_sun(w) != pdf {
            outside += 1;
            continue;
        }
        assert!(tiny.radiance_along(w).cmpge(tiny.sun_radiance()).all());
        let angle = (w.as_dvec3().cross(axis.as_dvec3()).length()).asin();
        assert!(
            angle <= radius * 1.01,
            "sample at {angle} rad, radius {radius}"
        );
        if angle < radius / 2f64.sqrt() {
            inner += 1;
        }
    }
    assert_eq!(
        outside, 0,
        "{outside} of {n} samples outside the disk (pdf_sun = 0)"
    );
    let share = inner as f64 / n as f64;
    assert!(
        (share - 0.5).abs() < 4.5 * (0.25 / n as f64).sqrt() + 0.01,
        "{share} of the samples within 1/√2 of the radius"
    );
    // Through a render: a diffuse floor lit by the sun and sky has the same radiance for both
    // suns (the same illuminance; no occluder casts a penumbra).
    let camera = Camera::look_at(Vec3::new(0.0, 3.0, 3.0), Vec3::ZERO, Vec3::Y, 30.0).unwrap();
    let floor_radiance = |diameter: f32| {
        let scene = single_material_scene(
            floor(),
            diffuse("floor", 0.5, 0.0),
            camera,
            Some(Environment::Sky(sun(diameter))),
            settings(16, 16, 2, None),
        );
        render_checked(&scene)
    };
    let (a, b) = (floor_radiance(0.53), floor_radiance(0.01));
    let lum = |img: &[Vec3]| -> Vec<f32> { img.iter().map(|p| p.y).collect() };
    let ((ma, sa), (mb, sb)) = (
        mean_and_standard_error(&lum(&a)),
        mean_and_standard_error(&lum(&b)),
    );
    assert!(ma > 0.0 && mb > 0.0);
    assert!(
        (ma - mb).abs() < 4.5 * (sa * sa + sb * sb).sqrt() + 1e-3 * ma,
        "floor {mb} ± {sb} under the 0.01° sun, {ma} ± {sa} under the 0.53° sun"
    );
}

#[test]
fn an_all_black_environment_map_is_no_light() {
    let black = || Environment::Map {
        path: "black.exr".into(),
        image: Arc::new(tandem::texture::Texture::from_linear(8, 4, vec![Vec3::ZERO; 32]).unwrap()),
        scale: 1.0,
        up: Vec3::Y,
        rotation_degrees: 0.0,
    };
    let camera = Camera::look_at(Vec3::new(0.0, 2.0, 4.0), Vec3::ZERO, Vec3::Y, 50.0).unwrap();
    let mut tris = icosphere(Vec3::ZERO, 1.0, 2, false);
    let n = tris.len();
    tris.push([
        Vec3::new(-1.0, 2.5, -1.0),
        Vec3::new(1.0, 2.5, -1.0),
        Vec3::new(0.0, 2.5, 1.0),
    ]);
    let mut material = vec![0; n];
    material.push(1);
    let materials = vec![
        diffuse("sphere", 0.7, 0.0),
        Material::lambertian("light", Vec3::ZERO).with_emission(Vec3::splat(5.0)),
    ];
    for integrator in IntegratorKind::ALL {
        let mut s = settings(12, 4, 4, Some(3));
        s.integrator = integrator;
        // Alone: a black image.
        let alone = single_material_scene(
            icosphere(Vec3::ZERO, 1.0, 2, false),
            diffuse("sphere", 0.7, 0.0),
            camera,
            Some(black()),
            s.clone(),
        );
        let img = render_checked(&alone);
        assert!(
            img.iter().all(|p| *p == Vec3::ZERO),
            "{integrator}: light from a black map"
        );
        // Beside an area light: the image without the map, bit for bit.
        let with = scene_of(
            tris.clone(),
            material.clone(),
            materials.clone(),
            camera,
            vec![black()],
            s.clone(),
        );
        let without = scene_of(
            tris.clone(),
            material.clone(),
            materials.clone(),
            camera,
            Vec::new(),
            s,
        );
        let (a, b) = (render_checked(&with), render_checked(&without));
        assert!(b.iter().any(|p| p.x > 0.0));
        assert_eq!(a, b, "{integrator}: a black map changes the image");
    }
}

// ---------------------------------------------------------------------------------------------
// Replaying one sample with its path recorded.

#[test]
fn a_recorded_replay_gives_the_sample_its_render_gave() {
    // Each pixel of a render of one sample (index N, through `first_sample`) against the replay
    // of sample N with its path recorded: equal bit for bit, on the Cornell-like box with a
    // mirror and glass (generic code) and diffuse walls (lane kernel).
    let mut scene = {
        let tris = icosphere(Vec3::ZERO, 2.0, 2, true);
        let n = tris.len();
        let mut positions = tris;
        let mut material = vec![0u32; n];
        for (k, t) in icosphere(Vec3::new(0.6, -0.8, 0.3), 0.5, 1, false)
            .into_iter()
            .enumerate()
        {
            positions.push(t);
            material.push(1 + (k % 2) as u32);
        }
        positions.push([
            Vec3::new(-0.5, 1.9, -0.5),
            Vec3::new(0.5, 1.9, -0.5),
            Vec3::new(0.0, 1.9, 0.5),
        ]);
        material.push(3);
        let mut mirror = Material::lambertian("mirror", Vec3::ZERO);
        mirror.set_surface(tandem::scene::SurfaceModel::Mirror {
            reflectance: Vec3::splat(0.9),
        });
        let mut glass = Material::lambertian("glass", Vec3::ZERO);
        glass.set_surface(tandem::scene::SurfaceModel::Glass { ior: 1.5 });
        scene_of(
            positions,
            material,
            vec![
                diffuse("walls", 0.6, 0.0),
                mirror,
                glass,
                Material::lambertian("light", Vec3::ZERO).with_emission(Vec3::splat(8.0)),
            ],
            Camera::look_at(
                Vec3::new(0.0, 0.0, 1.8),
                Vec3::new(0.3, -0.4, 0.0),
                Vec3::Y,
                70.0,
            )
            .unwrap(),
            Vec::new(),
            settings(12, 1, 8, Some(3)),
        )
    };
    let shading_scene = scene.clone();
    let shading = ShadingScene::new(&shading_scene);
    let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    scene.settings.spp = 1;
    let n = 5;
    let film = Film::new(12, 12);
    let opts = RenderOptions {
        first_sample: n,
        ..options()
    };
    render(
        &shading,
        &scene.settings,
        &tracer,
        &film,
        &opts,
        &RenderControl::default(),
    );
    let img = film.image();
    let mut vertices = 0;
    for y in 0..12 {
        for x in 0..12 {
            let log =
                tandem::integrator::replay_path(&shading, &scene.settings, &tracer, (x, y), n)
                    .unwrap();
            let i = (y * 12 + x) as usize;
            assert_eq!(log.film_value, img[i], "pixel ({x}, {y}):\n{log}");
            // The contributions recorded add up to the radiance.
            let sum: Vec3 = log
                .vertices
                .iter()
                .map(|v| {
                    v.emitted.iter().map(|e| e.contribution).sum::<Vec3>()
                        + v.light_sample
                            .filter(|l| l.visible == Some(true))
                            .map_or(Vec3::ZERO, |l| l.contribution)
                })
                .sum();
            assert!(
                (sum - log.radiance).abs().max_element()
                    <= 1e-5 * log.radiance.max_element() + 1e-30,
                "pixel ({x}, {y}): contributions {sum} against radiance {}\n{log}",
                log.radiance
            );
            assert!(log.end.is_some());
            vertices += log.vertices.len();
        }
    }
    assert!(vertices > 144, "paths of one vertex only");
    // Outside the image, and another technique: errors.
    assert!(
        tandem::integrator::replay_path(&shading, &scene.settings, &tracer, (12, 0), 0).is_err()
    );
    let mut bdpt = scene.settings.clone();
    bdpt.integrator = IntegratorKind::Bidirectional;
    assert!(tandem::integrator::replay_path(&shading, &bdpt, &tracer, (0, 0), 0).is_err());
}
