//! The ray-origin offset against a fixed epsilon (`docs/accuracy.md`, "The ray-origin offset
//! against a fixed epsilon").
//!
//! The shipped Cornell box (its 34 triangles), scaled by `s` = 10⁻⁸ … 10⁸ about the origin
//! (the box in `[0, 556 s]`) and also moved `10⁵ s` off the origin (about 200 box sizes), is
//! seen by its camera, scaled and moved alike. Each pixel's camera ray is traced by the
//! library's CPU tracer; from its hit the pixel spawns a cosine-distributed diffuse ray (fixed
//! seed per pixel) and a shadow ray to the centroid of one of the light's triangles, under each
//! rule: Tandem's offset by the rounding-error bound (`spawn_ray`, `spawn_ray_to`), a fixed
//! `t_min` of 10⁻⁴ or 10⁻³ scene units (and the shadow ray shortened by as much at the light),
//! and the origin pushed 10⁻⁴ or 10⁻³ along the normal (both ends of the shadow ray; its
//! `t_max` Tandem's `1 − 10⁻⁴`).
//!
//! The truth is computed in f64 on the same f32 triangles from the same camera rays: the exact
//! hit point on the triangle the camera ray hit, the closest other triangle along the same
//! diffuse direction, and whether any triangle other than the two endpoints' lies on the
//! segment to the light point. A pixel is wrong when either answer differs: the diffuse ray's
//! triangle, or occluded or not. Pixels on the light's plane (the ceiling, the light) or behind
//! it get no shadow ray (the light emits downwards only).
//!
//! `the_robust_offset_is_right_at_every_scale_where_fixed_epsilons_fail` (fast, 64² pixels)
//! asserts what must hold; the ignored `ray_offset_study` prints the tables of the document:
//!
//! ```text
//! cargo test --release -p tandem --test ray_offset -- --ignored --nocapture
//! ```

mod common;

use std::hint::black_box;
use std::time::Instant;

use glam::{DVec3, Vec3};
use tandem::accel::{Bvh, BvhKind};
use tandem::geometry::spawn::{barycentric_point, spawn_ray, spawn_ray_to};
use tandem::geometry::{Hit, Ray};
use tandem::interaction::ShadingScene;
use tandem::scene::{Camera, Scene};
use tandem::tracer::{CpuTracer, RayBatch, Tracer};

/// The scales studied: 10⁻⁸, 10⁻⁶, …, 10⁸.
const SCALES: [i32; 9] = [-8, -6, -4, -2, 0, 2, 4, 6, 8];
/// A diffuse ray that hits another triangle than the truth's, within this much (relative to the
/// size of the coordinates, about 256 f32 ulps) of the truth's hit point, hit the same point:
/// an edge shared with a neighbour, which rounding may give to either.
const SAME_POINT: f64 = 1.0 / 65536.0;
/// How far the moved box sits from the origin, in units of the scale.
const OFFSET: f32 = 1e5;

/// Spawns a ray from the hit `(u, v)` of a triangle with normal `n` along `d` (timed).
type Spawn = dyn Fn(&[Vec3; 3], f32, f32, Vec3, Vec3) -> Ray;

/// A rule for where a spawned ray starts.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Rule {
    /// Tandem's: the origin offset by the hit point's rounding-error bound.
    Robust,
    /// The origin on the surface, `t_min` = ε (scene units); shadow rays end ε short.
    TMin(f32),
    /// The origin pushed ε along the normal to the ray's side (both ends of a shadow ray).
    Normal(f32),
}

impl Rule {
    const ALL: [Rule; 5] = [
        Rule::Robust,
        Rule::TMin(1e-4),
        Rule::TMin(1e-3),
        Rule::Normal(1e-4),
        Rule::Normal(1e-3),
    ];

    fn name(self) -> String {
        match self {
            Rule::Robust => "robust offset (Tandem)".into(),
            Rule::TMin(e) => format!("t_min = {e:e}"),
            Rule::Normal(e) => format!("normal push {e:e}"),
        }
    }

    /// The diffuse ray from `h` along `d`.
    #[inline(always)]
    fn spawn(self, h: &Surface, d: Vec3) -> Ray {
        match self {
            Rule::Robust => spawn_ray(h.p, h.p_error, h.n, d),
            Rule::TMin(e) => Ray::new(h.p, d, e, f32::INFINITY),
            Rule::Normal(e) => Ray::new(push(h.p, h.n, e, d), d, 0.0, f32::INFINITY),
        }
    }

    /// The shadow ray from `h` to the light point `l`.
    #[inline(always)]
    fn spawn_to(self, h: &Surface, l: &Surface) -> Ray {
        match self {
            Rule::Robust => spawn_ray_to(h.p, h.p_error, h.n, l.p, l.p_error, l.n),
            Rule::TMin(e) => {
                let d = l.p - h.p;
                let t = e / d.length();
                Ray::new(h.p, d, t, 1.0 - t)
            }
            Rule::Normal(e) => {
                let o = push(h.p, h.n, e, l.p - h.p);
                let target = push(l.p, l.n, e, o - l.p);
                Ray::new(o, target - o, 0.0, 1.0 - 1e-4)
            }
        }
    }
}

/// `p` moved `e` along `n` to the side `w` points to.
#[inline(always)]
fn push(p: Vec3, n: Vec3, e: f32, w: Vec3) -> Vec3 {
    if w.dot(n) < 0.0 {
        p - e * n
    } else {
        p + e * n
    }
}

/// A point on a triangle as the renderer has it: the barycentric point, its error bound and
/// the triangle's geometric normal (f32, as `ShadingScene` computes it).
#[derive(Clone, Copy, Debug)]
struct Surface {
    p: Vec3,
    p_error: Vec3,
    n: Vec3,
}

use common::SplitMix64 as Rng;

/// A cosine-distributed direction about the unit normal `n` (f64), from two uniform numbers.
fn cosine_direction(n: DVec3, u1: f64, u2: f64) -> DVec3 {
    let (r, phi) = (u1.sqrt(), std::f64::consts::TAU * u2);
    let sign = 1f64.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    let t = DVec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
    let bt = DVec3::new(b, sign + n.y * n.y * a, -n.y);
    (r * phi.cos() * t + r * phi.sin() * bt + (1.0 - u1).max(0.0).sqrt() * n).normalize()
}

/// Möller–Trumbore in f64: the ray parameter of the hit of `o + t d` with `tri`, if any.
fn intersect64(o: DVec3, d: DVec3, tri: &[DVec3; 3]) -> Option<f64> {
    let (e1, e2) = (tri[1] - tri[0], tri[2] - tri[0]);
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det.abs() <= 1e-12 * e1.length() * e2.length() * d.length() {
        return None;
    }
    let inv = 1.0 / det;
    let tv = o - tri[0];
    let u = tv.dot(pv) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some(e2.dot(qv) * inv)
}

fn cornell() -> Scene {
    let path = tandem::testdata::repo_root().join("scenes/cornell-box.toml");
    tandem::scene::load(&path).unwrap()
}

/// One pixel: its primary hit and the true answers of its two secondary rays.
struct Pixel {
    prim: u32,
    /// The camera ray's barycentric hit (`Hit::u`, `Hit::v`).
    uv: (f32, f32),
    surface: Surface,
    /// The diffuse direction (f32, the same for every rule).
    d: Vec3,
    /// The triangle the diffuse ray truly hits first (`u32::MAX`: none), and where.
    diffuse: u32,
    diffuse_at: DVec3,
    /// How far from `diffuse_at` a hit on another triangle still counts as the same point.
    tolerance: f64,
    /// Whether the segment to the light point is truly blocked; `None`: no shadow ray.
    shadow: Option<bool>,
}

/// The box at one scale and place, seen from its camera, with the truth for every pixel.
struct Setup {
    tracer: CpuTracer,
    light: Surface,
    pixels: Vec<Pixel>,
}

/// The shipped box scaled by `10^k` (and moved [`OFFSET`] scales off the origin when `moved`),
/// its `size²` camera rays traced and their truth computed.
fn setup(scene: &Scene, k: i32, moved: bool, size: u32) -> Setup {
    let s = 10f32.powi(k);
    let off = if moved {
        Vec3::new(1.0, -0.5, 0.25) * (OFFSET * s)
    } else {
        Vec3::ZERO
    };
    let place = |p: Vec3| p * s + off;
    let tris: Vec<[Vec3; 3]> = scene.mesh.positions.iter().map(|t| t.map(place)).collect();
    let tris64: Vec<[DVec3; 3]> = tris.iter().map(|t| t.map(Vec3::as_dvec3)).collect();
    // The geometric normals the renderer shades with.
    let mut placed = scene.clone();
    placed.mesh.positions = tris.clone();
    let normals = ShadingScene::new(&placed).geometric_normals;
    let light_prim = (0..tris.len())
        .find(|&i| {
            scene.materials[scene.mesh.material[i] as usize]
                .emission
                .max_element()
                > 0.0
        })
        .unwrap();
    let (lp, le) = barycentric_point(&tris[light_prim], 1.0 / 3.0, 1.0 / 3.0);
    let light = Surface {
        p: lp,
        p_error: le,
        n: normals[light_prim],
    };
    let l64 = tris64[light_prim].iter().sum::<DVec3>() / 3.0;
    let nl64 = {
        let t = &tris64[light_prim];
        (t[1] - t[0]).cross(t[2] - t[0]).normalize()
    };
    // The published camera (scenes/cornell-box.toml), scaled and moved with the box.
    let camera = Camera::look_at(
        place(Vec3::new(278.0, 273.0, -800.0)),
        place(Vec3::new(278.0, 273.0, 0.0)),
        Vec3::Y,
        39.3077,
    )
    .unwrap();
    let tracer = CpuTracer::new(Bvh::build(&tris, BvhKind::default()));
    let film = camera.film_rays(size, size);
    let mut batch = RayBatch::default();
    for y in 0..size {
        for x in 0..size {
            batch
                .closest
                .push(film.generate(x as f32 + 0.5, y as f32 + 0.5));
        }
    }
    tracer.trace(&mut batch);
    let scale = s as f64 * 556.0 + off.as_dvec3().abs().max_element();
    let mut pixels = Vec::new();
    for (i, (ray, hit)) in batch.closest.iter().zip(&batch.hits).enumerate() {
        if !hit.is_hit() {
            continue;
        }
        let prim = hit.prim;
        let tri = &tris[prim as usize];
        let (p, p_error) = barycentric_point(tri, hit.u, hit.v);
        let n = normals[prim as usize];
        // The exact hit point of the same camera ray on the same triangle's plane.
        let t64 = &tris64[prim as usize];
        let n64 = (t64[1] - t64[0]).cross(t64[2] - t64[0]).normalize();
        let (o, dir) = (ray.o().as_dvec3(), ray.d().as_dvec3());
        let p64 = o + dir * ((t64[0] - o).dot(n64) / dir.dot(n64));
        // The diffuse direction on the camera's side.
        let nf = if dir.dot(n64) < 0.0 { n64 } else { -n64 };
        let mut rng = Rng(0xd1ff ^ (i as u64) << 20);
        let d = cosine_direction(nf, rng.f64(), rng.f64()).as_vec3();
        let d64 = d.as_dvec3();
        let eps = 1e-10 * scale;
        let (diffuse, diffuse_at) = (0..tris64.len())
            .filter(|&j| j != prim as usize)
            .filter_map(|j| intersect64(p64, d64, &tris64[j]).map(|t| (t, j)))
            .filter(|&(t, _)| t > eps)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map_or((u32::MAX, DVec3::ZERO), |(t, j)| (j as u32, p64 + t * d64));
        let to_light = l64 - p64;
        let shadow = ((p64 - l64).dot(nl64) > 1e-3 * to_light.length()).then(|| {
            (0..tris64.len())
                .filter(|&j| j != prim as usize && j != light_prim)
                .filter_map(|j| intersect64(p64, to_light, &tris64[j]))
                .any(|t| t > 1e-9 && t < 1.0 - 1e-9)
        });
        pixels.push(Pixel {
            prim,
            uv: (hit.u, hit.v),
            surface: Surface { p, p_error, n },
            d,
            diffuse,
            diffuse_at,
            tolerance: SAME_POINT * scale,
            shadow,
        });
    }
    Setup {
        tracer,
        light,
        pixels,
    }
}

/// How one rule did on one setup.
#[derive(Clone, Copy, Debug, Default)]
struct Outcome {
    pixels: usize,
    /// Pixels with either answer wrong.
    wrong: usize,
    /// Of the secondary rays: diffuse rays hitting their own triangle and false shadows (acne),
    /// and geometry missed (a diffuse ray passing what it should hit, a shadow ray passing its
    /// blocker: leaks).
    self_hits: usize,
    missed: usize,
}

impl Outcome {
    fn share(&self) -> f64 {
        self.wrong as f64 / self.pixels as f64
    }
}

fn run(setup: &Setup, rule: Rule) -> Outcome {
    let mut batch = RayBatch::default();
    let mut shadow_of = Vec::new();
    for (i, px) in setup.pixels.iter().enumerate() {
        batch.closest.push(rule.spawn(&px.surface, px.d));
        if px.shadow.is_some() {
            let r = rule.spawn_to(&px.surface, &setup.light);
            batch.shadow.push(r);
            shadow_of.push(i);
        }
    }
    setup.tracer.trace(&mut batch);
    let mut wrong = vec![false; setup.pixels.len()];
    let mut out = Outcome {
        pixels: setup.pixels.len(),
        ..Outcome::default()
    };
    for (i, px) in setup.pixels.iter().enumerate() {
        let h: &Hit = &batch.hits[i];
        let at = batch.closest[i].o().as_dvec3() + h.t as f64 * batch.closest[i].d().as_dvec3();
        let same_point = h.is_hit()
            && px.diffuse != u32::MAX
            && (at - px.diffuse_at).abs().max_element() <= px.tolerance;
        if h.prim != px.diffuse && !same_point {
            wrong[i] = true;
            if h.prim == px.prim {
                out.self_hits += 1;
            } else {
                out.missed += 1;
            }
        }
    }
    for (k, &i) in shadow_of.iter().enumerate() {
        let px = &setup.pixels[i];
        let occluded = batch.occluded[k] != 0;
        if Some(occluded) != px.shadow {
            wrong[i] = true;
            // A false shadow: nothing but the endpoints' own surfaces lies on the segment.
            if occluded {
                out.self_hits += 1;
            } else {
                out.missed += 1;
            }
        }
    }
    out.wrong = wrong.iter().filter(|&&w| w).count();
    out
}

/// Every rule on the box at `10^k` (moved or not), `size²` pixels.
fn outcomes(scene: &Scene, k: i32, moved: bool, size: u32) -> Vec<Outcome> {
    let setup = setup(scene, k, moved, size);
    assert!(setup.pixels.len() > (size * size * 9 / 10) as usize);
    Rule::ALL.iter().map(|&r| run(&setup, r)).collect()
}

#[test]
fn the_robust_offset_is_right_at_every_scale_where_fixed_epsilons_fail() {
    let start = Instant::now();
    let scene = cornell();
    for moved in [false, true] {
        for k in SCALES {
            let o = outcomes(&scene, k, moved, 64);
            let what = format!("1e{k}, moved {moved}");
            eprintln!(
                "{what}: {:?}",
                o.iter().map(Outcome::share).collect::<Vec<_>>()
            );
            // The robust offset: no wrong pixel from 1e-6 to 1e8 at the origin; moved 1e5 s
            // off it, at most 1 of the 3844 pixels at 1e8 (a diffuse ray at a corner). At 1e-8
            // 2.5 % of the pixels leak light (open, see `..._at_1e_minus_8`).
            let bound = match (k, moved) {
                (-8, _) => 0.04,
                (8, true) => 1e-3,
                _ => 0.0,
            };
            assert!(o[0].share() <= bound, "robust offset at {what}: {:?}", o[0]);
            // Every fixed epsilon is wrong on 83 % of the pixels at 1e-8 (it skips the box)
            // and on 6.7 % to 30 % at 1e8 (self-intersection).
            if k.abs() == 8 {
                let floor = if k < 0 { 0.5 } else { 0.03 };
                for (rule, o) in Rule::ALL.iter().zip(&o).skip(1) {
                    assert!(o.share() >= floor, "{} at {what}: {o:?}", rule.name());
                }
            }
        }
    }
    eprintln!("ray_offset: {:.1} s", start.elapsed().as_secs_f64());
}

/// Open: at 10⁻⁸ the robust rule's shadow rays pass 2.5 % of their blockers. The triangle
/// test's bound on the error of `t` (`t_error_bound`, after pbrt-v4) adds world-unit x and y
/// errors to the z extent already divided by the ray's `|d_z|`; a shadow ray's direction is the
/// unnormalised segment (length ~5·10⁻⁶ here), so the bound grows by `1 / |d|` and rejects true
/// hits at `t` ≈ 0.1 (bound 0.51 for one of them).
#[test]
#[ignore = "open: t_error_bound mixes world units with t units for unnormalised rays"]
fn the_robust_offset_is_right_at_1e_minus_8() {
    let scene = cornell();
    for moved in [false, true] {
        let o = outcomes(&scene, -8, moved, 64);
        assert_eq!(o[0].wrong, 0, "moved {moved}: {:?}", o[0]);
    }
}

#[test]
#[ignore = "study: prints the tables of docs/accuracy.md"]
fn ray_offset_study() {
    let scene = cornell();
    let size = 256;
    for moved in [false, true] {
        println!(
            "\nbox {}: share of wrong pixels (of them: self-hits, missed geometry)",
            if moved {
                "moved 1e5 s off the origin"
            } else {
                "scaled about the origin"
            }
        );
        let names: Vec<String> = Rule::ALL.iter().map(|r| r.name()).collect();
        println!("| scale | {} |", names.join(" | "));
        println!("|---|{}", "---|".repeat(names.len()));
        for k in SCALES {
            let setup = setup(&scene, k, moved, size);
            if k == 0 {
                println!(
                    "({} of {} pixels hit the box)",
                    setup.pixels.len(),
                    size * size
                );
            }
            let cells: Vec<String> = Rule::ALL
                .iter()
                .map(|&r| {
                    let o = run(&setup, r);
                    format!(
                        "{:.2} % ({} / {})",
                        100.0 * o.share(),
                        o.self_hits,
                        o.missed
                    )
                })
                .collect();
            println!("| 1e{k} | {} |", cells.join(" | "));
        }
    }
    // Time per spawned ray, one thread: the hit's point (and error bound) and the ray, over the
    // pixels of the box at scale 1.
    let setup = setup(&scene, 0, false, size);
    let hits: Vec<(u32, f32, f32, Vec3, Vec3)> = setup
        .pixels
        .iter()
        .map(|px| (px.prim, px.uv.0, px.uv.1, px.surface.n, px.d))
        .collect();
    let positions = scene.mesh.positions.clone();
    let time = |f: &Spawn| {
        let reps = 64;
        (0..5)
            .map(|_| {
                let t = Instant::now();
                let mut acc = 0.0f32;
                for _ in 0..reps {
                    for &(prim, u, v, n, d) in &hits {
                        let r = f(black_box(&positions[prim as usize]), u, v, n, d);
                        acc += black_box(r).origin[0];
                    }
                }
                black_box(acc);
                t.elapsed().as_secs_f64() * 1e9 / (reps * hits.len()) as f64
            })
            .fold(f64::INFINITY, f64::min)
    };
    let robust = time(&|t, u, v, n, d| {
        let (p, e) = barycentric_point(t, u, v);
        spawn_ray(p, e, n, d)
    });
    let tmin = time(&|t, u, v, _, d| {
        let p = (1.0 - u - v) * t[0] + u * t[1] + v * t[2];
        Ray::new(p, d, 1e-4, f32::INFINITY)
    });
    let normal = time(&|t, u, v, n, d| {
        let p = (1.0 - u - v) * t[0] + u * t[1] + v * t[2];
        Ray::new(push(p, n, 1e-4, d), d, 0.0, f32::INFINITY)
    });
    // A traced diffuse ray, for scale: the robust rule's rays through the tracer.
    let rays: Vec<Ray> = setup
        .pixels
        .iter()
        .map(|px| Rule::Robust.spawn(&px.surface, px.d))
        .collect();
    let trace = (0..5)
        .map(|_| {
            let mut batch = RayBatch {
                closest: rays.clone(),
                ..RayBatch::default()
            };
            let t = Instant::now();
            setup.tracer.trace(&mut batch);
            t.elapsed().as_secs_f64() * 1e9 / rays.len() as f64
        })
        .fold(f64::INFINITY, f64::min);
    println!("\ntime per spawned ray (hit point and ray), one thread, best of 5:");
    println!("| rule | ns per ray |");
    println!("|---|---|");
    println!("| robust offset (Tandem) | {robust:.2} |");
    println!("| t_min = ε | {tmin:.2} |");
    println!("| normal push ε | {normal:.2} |");
    println!("| (tracing one such ray, 34 triangles) | {trace:.1} |");
}

/// At every scale of the study the box's light stays a light: `triangle_area` took the length
/// of an f32 cross product whose squares overflow from about 10⁸ (and underflow below 10⁻¹³), so
/// the light set dropped the emitter and the plan counted none (fixed: the squares in f64).
#[test]
fn the_light_is_sampled_at_every_scale() {
    for k in [-12, -8, 0, 8, 12] {
        let mut scene = cornell();
        let s = 10f32.powi(k);
        for tri in &mut scene.mesh.positions {
            for v in tri.iter_mut() {
                *v *= s;
            }
        }
        let shading = ShadingScene::new(&scene);
        assert_eq!(
            shading.lights.lights().len(),
            2,
            "1e{k}: the light's two triangles"
        );
        assert_eq!(shading.plan.area_lights, 2, "1e{k}");
    }
}
