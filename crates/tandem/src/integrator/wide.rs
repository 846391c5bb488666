//! Eight paths per instruction: the path tracer of [`super::path`] for scenes of Lambertian
//! surfaces lit by area lights only.
//!
//! The scalar wave shades one path at a time: per vertex a few hundred dependent floating-point
//! operations and a dozen branches on random data, which leaves most of a core idle. Here the
//! wave is a fixed array of slots in groups of eight ([`W`]), each group's state stored by lane,
//! and every lane of a group that hit a surface is shaded at once: the hit point and its error
//! bound, a light chosen by power and a point on it, the Lambertian value and both densities,
//! the power-heuristic weight, the spawned shadow ray, a cosine-weighted direction in the frame
//! of the geometric normal, Russian roulette and the spawned extension ray. Events that are rare
//! or need a lookup per lane (a shadow answer, a miss, a hit on an emitter, a path that ends, a
//! new camera sample) are handled lane by lane with the scalar code.
//!
//! Each lane performs the floating-point operations of [`super::path::PathWave`] in the same
//! order (see [`crate::lanes`]), so the image is bit for bit the scalar integrator's
//! (`tests/wide_shading.rs` checks it); only the order in which samples start differs, which the
//! exact film does not see.
//!
//! The render plan decides: [`DiffuseScene::new`] accepts a scene only when every used material
//! is Lambertian, there is at least one area light and no environment, and there are neither
//! shading normals nor textures. Every other scene uses the scalar wave.

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Lane loops index several lane arrays at once; iterators would hide that.
#![allow(clippy::needless_range_loop)]

use glam::{Vec2, Vec3};
use std::f32::consts::FRAC_1_PI;

use super::path::{camera_ray, PathContext, CAMERA_DIMS, VERTEX_DIMS};
use super::{record_sample, SampleSource, WorkerStats};
use crate::bsdf::Bsdf;
use crate::film::FilmWriter;
use crate::geometry::spawn::gamma;
use crate::geometry::Ray;
use crate::interaction::ShadingScene;
use crate::isa;
use crate::lanes::{F8, M8, V8, W};
use crate::rng::{uniform_lanes, SampleKey};
use crate::sampling::{cosine_hemisphere, power_heuristic, Frame};
use crate::tracer::RayBatch;

const NONE: u32 = u32::MAX;

/// What the wide wave needs beyond the shading scene: the albedo of every material.
#[derive(Clone, Debug)]
pub struct DiffuseScene {
    /// Lambertian albedo per material (zero for materials no triangle uses).
    albedo: Vec<Vec3>,
}

impl DiffuseScene {
    /// The tables of `scene` when the wide wave can shade it: every material a triangle uses is
    /// Lambertian, the scene has area lights and no environment, and neither shading normals
    /// nor textures. `None` otherwise.
    pub fn new(scene: &ShadingScene) -> Option<DiffuseScene> {
        let plan = &scene.plan;
        if plan.environment.is_some()
            || scene.lights.environment().is_some()
            || plan.area_lights == 0
            || scene.lights.is_empty()
            || plan.shading_normals
            || plan.textures
            || plan.thin_lens
        {
            return None;
        }
        let mut used = vec![false; scene.bsdfs.len()];
        for &m in &scene.scene.mesh.material {
            *used.get_mut(m as usize)? = true;
        }
        let mut albedo = vec![Vec3::ZERO; scene.bsdfs.len()];
        for (i, b) in scene.bsdfs.iter().enumerate() {
            match b {
                Bsdf::Lambertian(l) => albedo[i] = l.albedo,
                _ if used[i] => return None,
                _ => {}
            }
        }
        Some(DiffuseScene { albedo })
    }
}

/// Eight paths, stored by lane.
#[derive(Clone, Copy, Debug)]
struct Group {
    /// Lanes that hold a path (the rest are empty: the render has no sample left for them).
    live: [bool; W],
    pixel: [u32; W],
    sample: [u32; W],
    key: [u64; W],
    /// Segments traced so far, including the one in flight (camera ray = 1).
    depth: [u32; W],
    /// Index of the extension ray in the batch, or `NONE`.
    ray: [u32; W],
    /// Index of the shadow ray in the batch, or `NONE`.
    shadow: [u32; W],
    throughput: V8,
    radiance: V8,
    /// Light-sample contribution waiting for its shadow ray's answer.
    pending: V8,
    /// Solid-angle density of the BSDF sample that produced the ray in flight.
    prev_pdf: F8,
}

const EMPTY: Group = Group {
    live: [false; W],
    pixel: [0; W],
    sample: [0; W],
    key: [0; W],
    depth: [0; W],
    ray: [NONE; W],
    shadow: [NONE; W],
    throughput: V8::ZERO,
    radiance: V8::ZERO,
    pending: V8::ZERO,
    prev_pdf: F8([0.0; W]),
};

/// A wave of paths shaded eight at a time.
pub struct WideWave {
    groups: Vec<Group>,
    spare: RayBatch,
}

impl WideWave {
    /// An empty wave of `capacity` paths, rounded up to a multiple of eight.
    pub fn new(capacity: usize) -> Self {
        WideWave {
            groups: vec![EMPTY; capacity.max(1).div_ceil(W)],
            spare: RayBatch::default(),
        }
    }

    /// Fills the wave with camera paths and returns the first batch (empty when the source is
    /// exhausted).
    pub fn start(&mut self, ctx: &PathContext, source: &mut SampleSource) -> RayBatch {
        let mut batch = std::mem::take(&mut self.spare);
        batch.clear();
        for g in &mut self.groups {
            *g = EMPTY;
            for l in 0..W {
                begin(g, l, ctx, source, &mut batch);
            }
        }
        batch
    }

    /// Whether the wave has no path left.
    pub fn is_empty(&self) -> bool {
        self.groups.iter().all(|g| !g.live.iter().any(|&b| b))
    }

    /// Shades the traced `batch`, ends and regenerates paths, and returns the next batch.
    pub fn advance(
        &mut self,
        ctx: &PathContext,
        diffuse: &DiffuseScene,
        batch: RayBatch,
        source: &mut SampleSource,
        film: &mut FilmWriter,
        stats: &mut WorkerStats,
    ) -> RayBatch {
        let mut out = std::mem::take(&mut self.spare);
        out.clear();
        let mut sink = Sink {
            source,
            out: &mut out,
            film,
            stats,
        };
        shade_groups(&mut self.groups, ctx, diffuse, &batch, &mut sink);
        self.spare = batch;
        out
    }
}

/// Where a step's results go: new samples come from `source`, rays go to `out`, finished
/// samples to `film` and `stats`.
struct Sink<'s, 'a, 'f> {
    source: &'s mut SampleSource<'a>,
    out: &'s mut RayBatch,
    film: &'s mut FilmWriter<'f>,
    stats: &'s mut WorkerStats,
}

/// Starts the next sample of the source in lane `l`, or leaves the lane empty.
#[inline]
fn begin(
    g: &mut Group,
    l: usize,
    ctx: &PathContext,
    source: &mut SampleSource,
    out: &mut RayBatch,
) {
    g.ray[l] = NONE;
    g.shadow[l] = NONE;
    let Some((pixel, sample)) = source.next_sample() else {
        g.live[l] = false;
        return;
    };
    let key = SampleKey::new(ctx.settings.seed, pixel, sample);
    g.live[l] = true;
    g.pixel[l] = pixel;
    g.sample[l] = sample;
    g.key[l] = key.0;
    g.depth[l] = 1;
    g.throughput.set(l, Vec3::ONE);
    g.radiance.set(l, Vec3::ZERO);
    g.pending.set(l, Vec3::ZERO);
    g.prev_pdf.0[l] = 0.0;
    g.ray[l] = out.closest.len() as u32;
    out.closest.push(camera_ray(ctx, key, pixel));
}

/// Ends the path in lane `l`: it waits one more batch if its shadow ray is in flight, else its
/// radiance goes to the film and the lane starts the next sample.
#[inline]
fn end(g: &mut Group, l: usize, ctx: &PathContext, sink: &mut Sink) {
    g.ray[l] = NONE;
    if g.shadow[l] != NONE {
        return;
    }
    record_sample(
        sink.film,
        sink.source,
        sink.stats,
        g.pixel[l],
        g.sample[l],
        g.radiance.get(l),
    );
    begin(g, l, ctx, sink.source, sink.out);
}

/// pbrt-v4's `OffsetRayOrigin` per lane, as `geometry::spawn::offset_ray_origin`.
#[inline(always)]
fn offset_ray_origin(p: V8, p_error: V8, n: V8, w: V8) -> V8 {
    let d = n.abs().dot(p_error);
    let offset = n.scale(d);
    let offset = V8::select(w.dot(n).lt(F8::splat(0.0)), -offset, offset);
    let po = p + offset;
    let zero = F8::splat(0.0);
    V8 {
        x: po.x.step(offset.x.gt(zero), offset.x.lt(zero)),
        y: po.y.step(offset.y.gt(zero), offset.y.lt(zero)),
        z: po.z.step(offset.z.gt(zero), offset.z.lt(zero)),
    }
}

/// `b0 p0 + b1 p1 + b2 p2` with `b0 = 1 − b1 − b2`, and its error bound, per lane, as
/// `geometry::spawn::barycentric_point` (written out: a lane loop over that function does not
/// vectorise).
#[inline(always)]
fn barycentric_point(p: &[V8; 3], b1: F8, b2: F8) -> (V8, V8) {
    let b0 = 1.0 - b1 - b2;
    let (a, b, c) = (p[0].scale(b0), p[1].scale(b1), p[2].scale(b2));
    let point = a + b + c;
    let error = (a.abs() + b.abs() + c.abs()).scale(F8::splat(gamma(7)));
    (point, error)
}

/// The power heuristic per lane, as `sampling::power_heuristic`.
#[inline(always)]
fn power_heuristic8(pdf_a: F8, pdf_b: F8) -> F8 {
    let a = pdf_a * pdf_a;
    let b = pdf_b * pdf_b;
    let w = a / (a + b);
    let w = F8::select(a.is_finite(), w, F8::splat(1.0));
    let w = F8::select(b.is_finite(), w, F8::splat(0.0));
    F8::select(a.eq(F8::splat(0.0)), F8::splat(0.0), w)
}

/// Lanes where `v` is finite keep it; the others become zero (`bsdf::finite_or_zero`).
#[inline(always)]
fn finite_or_zero(v: V8) -> V8 {
    V8::select(v.is_finite(), v, V8::ZERO)
}

isa::dispatch! {
    /// Shades every group of a wave (the AVX-512 build where the processor has it).
    fn shade_groups(
        groups: &mut [Group],
        ctx: &PathContext,
        diffuse: &DiffuseScene,
        batch: &RayBatch,
        sink: &mut Sink,
    ) => shade_groups_in
}

#[inline(always)]
fn shade_groups_in(
    groups: &mut [Group],
    ctx: &PathContext,
    diffuse: &DiffuseScene,
    batch: &RayBatch,
    sink: &mut Sink,
) {
    for g in groups {
        shade_group(g, ctx, diffuse, batch, sink);
    }
}

/// One step of one group: the answers to its rays in `batch`, its next rays onto `out`.
#[inline(always)]
fn shade_group(
    g: &mut Group,
    ctx: &PathContext,
    diffuse: &DiffuseScene,
    batch: &RayBatch,
    sink: &mut Sink,
) {
    let scene = ctx.scene;
    let settings = ctx.settings;
    let mesh = &scene.scene.mesh;
    let lights = &scene.lights;
    let zero = F8::splat(0.0);

    // Shadow answers, misses and paths that only waited for their shadow ray, lane by lane.
    let mut hit = M8::NONE;
    let mut prim = [0u32; W];
    let (mut b1, mut b2) = (zero, zero);
    let (mut o, mut d) = (V8::ZERO, V8::ZERO);
    for l in 0..W {
        if !g.live[l] {
            continue;
        }
        if g.shadow[l] != NONE {
            if batch.occluded[g.shadow[l] as usize] == 0 {
                g.radiance.set(l, g.radiance.get(l) + g.pending.get(l));
            }
            g.shadow[l] = NONE;
        }
        if g.ray[l] == NONE {
            end(g, l, ctx, sink);
            continue;
        }
        let i = g.ray[l] as usize;
        let (ray, h) = (batch.closest[i], batch.hits[i]);
        if !h.is_hit() {
            end(g, l, ctx, sink);
            continue;
        }
        hit.set(l, true);
        prim[l] = h.prim;
        b1.0[l] = h.u;
        b2.0[l] = h.v;
        o.set(l, ray.o());
        d.set(l, ray.d());
    }
    if !hit.any() {
        return;
    }

    // The surface points.
    let mut tri = [V8::ZERO; 3];
    let mut ng = V8::ZERO;
    let mut albedo = V8::ZERO;
    let mut material = [0u32; W];
    for l in 0..W {
        if hit.get(l) {
            let t = prim[l] as usize;
            let p = &mesh.positions[t];
            for k in 0..3 {
                tri[k].set(l, p[k]);
            }
            ng.set(l, scene.geometric_normals[t]);
            material[l] = mesh.material[t];
            albedo.set(l, diffuse.albedo[material[l] as usize]);
        }
    }
    let (p, p_error) = barycentric_point(&tri, b1, b2);
    let wo = -d;
    let cos_o = wo.dot(ng);

    // Emission found by the ray just traced (rare: lane by lane), then the depth limit.
    for l in 0..W {
        if !hit.get(l) {
            continue;
        }
        if cos_o.0[l] > 0.0 {
            let le = scene.emission[material[l] as usize];
            if le != Vec3::ZERO {
                let w = if g.depth[l] == 1 {
                    1.0
                } else {
                    power_heuristic(
                        g.prev_pdf.0[l],
                        lights.pdf_area_light(prim[l], o.get(l), p.get(l)),
                    )
                };
                let r = g.radiance.get(l) + g.throughput.get(l) * le * w;
                g.radiance.set(l, r);
            }
        }
        if g.depth[l] >= settings.max_depth {
            hit.set(l, false);
            end(g, l, ctx, sink);
        }
    }
    if !hit.any() {
        return;
    }

    // Random numbers (every lane: a branch-free loop the compiler vectorises), then the light
    // each lane samples.
    let base: [u32; W] =
        std::array::from_fn(|l| CAMERA_DIMS + g.depth[l].wrapping_sub(1) * VERTEX_DIMS);
    let draw = |k: u32| uniform_lanes(&g.key, base.map(|b| b.wrapping_add(k)));
    let (u_light, u_l1, u_l2, u_d1, u_d2) = (draw(0), draw(1), draw(2), draw(4), draw(5));
    let u_rr = if settings.rr_depth.is_some() {
        draw(6)
    } else {
        zero
    };
    let mut light_ok = M8::NONE;
    let mut lp = [V8::ZERO; 3];
    let (mut ln, mut le) = (V8::ZERO, V8::ZERO);
    let (mut l_area, mut l_pick) = (zero, zero);
    let area_lights = lights.area_lights();
    for l in 0..W {
        if !hit.get(l) {
            continue;
        }
        if let Some((k, pick)) = lights.choose(u_light.0[l]) {
            if let Some(light) = area_lights.get(k) {
                light_ok.set(l, true);
                for j in 0..3 {
                    lp[j].set(l, light.p[j]);
                }
                ln.set(l, light.n);
                le.set(l, light.radiance);
                l_area.0[l] = light.area;
                l_pick.0[l] = pick;
            }
        }
    }

    // Next-event estimation: the point on the light (`LightSet::sample`), f·cos and the BSDF
    // density (`SurfaceScatter::eval_cos_pdf` for a Lambertian surface), the MIS weight.
    let su = u_l1.sqrt();
    let (q, q_error) = barycentric_point(&lp, su * (1.0 - u_l2), su * u_l2);
    let to_light = q - p;
    let dist2 = to_light.dot(to_light);
    let wi = to_light.div_scalar(dist2.sqrt());
    let cos_l = -wi.dot(ln);
    let pdf_light = (l_pick * dist2) / (l_area * cos_l);
    let cos_i = wi.dot(ng);
    let same_side = (cos_o * cos_i).gt(zero);
    let f = finite_or_zero(V8::select(
        same_side,
        albedo.scale(F8::splat(FRAC_1_PI)),
        V8::ZERO,
    ));
    let both_sides_ok = (cos_o * cos_o).gt(zero) & (cos_i * cos_i).gt(zero);
    let f = V8::select(
        both_sides_ok,
        finite_or_zero(f.scale(cos_i.abs())),
        V8::ZERO,
    );
    let pdf_bsdf = F8::select(same_side, cos_i.abs().max(zero) * FRAC_1_PI, zero);
    let pdf_bsdf = F8::select(pdf_bsdf.is_finite() & pdf_bsdf.gt(zero), pdf_bsdf, zero);
    let weight = power_heuristic8(pdf_light, pdf_bsdf);
    let contribution = (g.throughput * f * le).scale(weight / pdf_light);
    let nee = hit
        & light_ok
        & dist2.gt(zero)
        & !cos_l.le(zero)
        & !f.is_zero()
        & pdf_light.gt(zero)
        & !contribution.is_zero();
    let shadow_o = offset_ray_origin(p, p_error, ng, q - p);
    let shadow_to = offset_ray_origin(q, q_error, ln, shadow_o - q);
    let shadow_d = shadow_to - shadow_o;

    // The next direction: cosine-weighted on the side of `wo`, in the frame of the geometric
    // normal (`Frame::from_normal`, `Lambertian::sample`, `SurfaceScatter::sample`).
    // A lane loop over the scalar frame: the compiler vectorises it (branch-free).
    let (mut s, mut t) = (V8::ZERO, V8::ZERO);
    for l in 0..W {
        let frame = Frame::from_normal(ng.get(l));
        s.set(l, frame.s);
        t.set(l, frame.t);
    }
    let mut local = V8::ZERO;
    for l in 0..W {
        local.set(l, cosine_hemisphere(Vec2::new(u_d1.0[l], u_d2.0[l])));
    }
    local.z = F8::select(cos_o.lt(zero), -local.z, local.z);
    let pdf = local.z.abs().max(zero) * FRAC_1_PI;
    let f_sample = albedo.scale(F8::splat(FRAC_1_PI));
    let dir = s.scale(local.x) + t.scale(local.y) + ng.scale(local.z);
    let gi = dir.dot(ng);
    let sample_weight = f_sample.scale(local.z.abs()).div_scalar(pdf);
    let mut cont = hit
        & cos_o.abs().gt(zero)
        & pdf.is_finite()
        & local.is_finite()
        & f_sample.is_finite()
        & (cos_o * cos_o).gt(zero)
        & (gi * local.z).gt(zero)
        & pdf.gt(zero)
        & dir.is_finite()
        & sample_weight.is_finite();
    let mut throughput = g.throughput * sample_weight;
    if let Some(rr) = settings.rr_depth {
        let mut roulette = cont;
        for l in 0..W {
            roulette.set(l, roulette.get(l) && g.depth[l] >= rr);
        }
        if roulette.any() {
            let q = throughput.max_element().min(F8::splat(0.95));
            let survive = u_rr.lt(q);
            cont = cont & (!roulette | survive);
            throughput = V8::select(roulette, throughput.div_scalar(q), throughput);
        }
    }
    cont = cont & !throughput.is_zero();
    let next_o = offset_ray_origin(p, p_error, ng, dir);
    g.throughput = V8::select(hit, throughput, g.throughput);
    g.prev_pdf = F8::select(hit, pdf, g.prev_pdf);

    // The rays, lane by lane.
    for l in 0..W {
        if !hit.get(l) {
            continue;
        }
        if nee.get(l) {
            g.pending.set(l, contribution.get(l));
            g.shadow[l] = sink.out.shadow.len() as u32;
            sink.out
                .shadow
                .push(Ray::new(shadow_o.get(l), shadow_d.get(l), 0.0, 1.0 - 1e-4));
        }
        if cont.get(l) {
            g.depth[l] += 1;
            g.ray[l] = sink.out.closest.len() as u32;
            sink.out
                .closest
                .push(Ray::new(next_o.get(l), dir.get(l), 0.0, f32::INFINITY));
        } else {
            end(g, l, ctx, sink);
        }
    }
}
