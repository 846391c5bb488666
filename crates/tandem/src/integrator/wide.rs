//! Several paths per instruction: the path tracer of [`super::path`] for scenes of Lambertian
//! surfaces lit by area lights only.
//!
//! The scalar wave shades one path at a time: per vertex a few hundred dependent floating-point
//! operations and a dozen branches on random data, which leaves most of a core idle. Here the
//! wave is a fixed array of slots in groups of `N` lanes (sixteen where the processor has
//! AVX-512, see [`crate::isa`], eight otherwise), each group's state stored by lane, and every
//! lane of a group that hit a surface is shaded at once: the hit point and its error bound, a
//! light chosen by power and a point on it, the Lambertian value and both densities, the
//! power-heuristic weight, the spawned shadow ray, a cosine-weighted direction in the frame of
//! the geometric normal, Russian roulette and the spawned extension ray. The per-lane lookups
//! (hits, triangles, materials, lights) are branch-free gathers over all lanes, masked
//! afterwards. Events that are rare or need the scalar code (a hit on an emitter, a path that
//! ends, a new camera sample, pushing a ray) visit only the lanes of their mask
//! ([`crate::lanes::Bits`]), so no branch is taken per lane on random data.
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

use super::path::{PathContext, CAMERA_DIMS, VERTEX_DIMS};
use super::{record_sample, SampleSource, WorkerStats};
use crate::bsdf::Bsdf;
use crate::film::FilmWriter;
use crate::geometry::spawn::gamma;
use crate::geometry::Ray;
use crate::interaction::ShadingScene;
use crate::isa::{self, Isa};
use crate::lanes::{array, gather3, gather_column, Fx, Mx, Vx, MAX_GATHER_ELEMENTS};
use crate::rng::{uniform_lanes, SampleKey};
use crate::sampling::{cosine_hemisphere, power_heuristic, Frame};
use crate::tracer::RayBatch;

const NONE: u32 = u32::MAX;

/// What the wide wave needs beyond the shading scene: the albedo of every material.
#[derive(Clone, Debug)]
pub struct DiffuseScene {
    /// Lambertian albedo per material (zero for materials no triangle uses).
    albedo: Vec<[f32; 3]>,
    /// Emitted radiance per material (`ShadingScene::emission`).
    emission: Vec<[f32; 3]>,
}

impl DiffuseScene {
    /// The tables of `scene` when the wide wave can shade it: every material a triangle uses is
    /// Lambertian, the scene has area lights and no environment, neither shading normals nor
    /// textures, and fewer than 2³¹ / 9 triangles. `None` otherwise.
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
        // The lane gathers read the triangle table (nine `f32` per triangle) with 32-bit
        // offsets.
        if scene.scene.mesh.positions.len() > MAX_GATHER_ELEMENTS / 9 {
            return None;
        }
        let mut used = vec![false; scene.bsdfs.len()];
        for &m in &scene.scene.mesh.material {
            *used.get_mut(m as usize)? = true;
        }
        let mut albedo = vec![[0.0; 3]; scene.bsdfs.len()];
        for (i, b) in scene.bsdfs.iter().enumerate() {
            match b {
                Bsdf::Lambertian(l) => albedo[i] = l.albedo.to_array(),
                _ if used[i] => return None,
                _ => {}
            }
        }
        if albedo.is_empty() || scene.emission.len() != albedo.len() {
            return None;
        }
        let emission = scene.emission.iter().map(|e| e.to_array()).collect();
        Some(DiffuseScene { albedo, emission })
    }
}

/// `N` paths, stored by lane.
#[derive(Clone, Copy, Debug)]
struct Group<const N: usize> {
    /// Lanes that hold a path (the rest are empty: the render has no sample left for them).
    live: [bool; N],
    pixel: [u32; N],
    sample: [u32; N],
    key: [u64; N],
    /// Segments traced so far, including the one in flight (camera ray = 1).
    depth: [u32; N],
    /// Index of the extension ray in the batch, or `NONE`.
    ray: [u32; N],
    /// Index of the shadow ray in the batch, or `NONE`.
    shadow: [u32; N],
    throughput: Vx<N>,
    radiance: Vx<N>,
    /// Light-sample contribution waiting for its shadow ray's answer.
    pending: Vx<N>,
    /// Solid-angle density of the BSDF sample that produced the ray in flight.
    prev_pdf: Fx<N>,
}

impl<const N: usize> Group<N> {
    const EMPTY: Self = Group {
        live: [false; N],
        pixel: [0; N],
        sample: [0; N],
        key: [0; N],
        depth: [0; N],
        ray: [NONE; N],
        shadow: [NONE; N],
        throughput: Vx::<N>::ZERO,
        radiance: Vx::<N>::ZERO,
        pending: Vx::<N>::ZERO,
        prev_pdf: Fx([0.0; N]),
    };
}

/// A wave of paths shaded a group of lanes at a time: sixteen with AVX-512, eight otherwise.
pub struct WideWave {
    groups: Groups,
    spare: RayBatch,
}

/// Lanes per group of a wave for the instruction set `isa`: 16 for [`Isa::Avx512`] where the
/// processor has it, else 8.
pub fn lanes(isa: Isa) -> usize {
    if isa == Isa::Avx512 && isa::detected() == Isa::Avx512 {
        16
    } else {
        8
    }
}

/// The wave's groups, at the width of the instruction set it runs with.
enum Groups {
    /// Eight lanes: 256-bit vectors (AVX2).
    Eight(Vec<Group<8>>),
    /// Sixteen lanes: 512-bit vectors, only built when the processor has AVX-512.
    Sixteen(Vec<Group<16>>),
}

impl WideWave {
    /// An empty wave of `capacity` paths for the instruction set `isa` (sixteen lanes per group
    /// for [`Isa::Avx512`] when the processor has it, eight otherwise), rounded up to a whole
    /// number of groups.
    pub fn new(capacity: usize, isa: Isa) -> Self {
        let capacity = capacity.max(1);
        let groups = match lanes(isa) {
            16 => Groups::Sixteen(vec![Group::EMPTY; capacity.div_ceil(16)]),
            _ => Groups::Eight(vec![Group::EMPTY; capacity.div_ceil(8)]),
        };
        WideWave {
            groups,
            spare: RayBatch::default(),
        }
    }

    /// Fills the wave with camera paths and returns the first batch (empty when the source is
    /// exhausted).
    pub fn start(&mut self, ctx: &PathContext, source: &mut SampleSource) -> RayBatch {
        fn fill<const N: usize>(
            groups: &mut [Group<N>],
            ctx: &PathContext,
            source: &mut SampleSource,
            batch: &mut RayBatch,
        ) {
            for g in groups {
                *g = Group::EMPTY;
                start_lanes(g, Mx::ALL, ctx, source, batch);
            }
        }
        let mut batch = std::mem::take(&mut self.spare);
        batch.clear();
        match &mut self.groups {
            Groups::Eight(g) => fill(g, ctx, source, &mut batch),
            Groups::Sixteen(g) => fill(g, ctx, source, &mut batch),
        }
        batch
    }

    /// Whether the wave has no path left.
    pub fn is_empty(&self) -> bool {
        match &self.groups {
            Groups::Eight(g) => g.iter().all(|g| !g.live.iter().any(|&b| b)),
            Groups::Sixteen(g) => g.iter().all(|g| !g.live.iter().any(|&b| b)),
        }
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
        let avx512 = isa::active() == Isa::Avx512;
        match &mut self.groups {
            // SAFETY: `active` is `Avx512` only when the processor has AVX-512, and `new`
            // builds sixteen-lane groups only then.
            Groups::Eight(g) if avx512 => unsafe {
                shade_groups_avx512(g, ctx, diffuse, &batch, &mut sink)
            },
            Groups::Eight(g) => shade_groups(g, ctx, diffuse, &batch, &mut sink),
            Groups::Sixteen(g) => unsafe {
                shade_groups_avx512(g, ctx, diffuse, &batch, &mut sink)
            },
        }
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

/// `f32` lanes from their bit patterns.
#[inline(always)]
fn bits_to_f32<const N: usize>(b: [u32; N]) -> [f32; N] {
    array(|l| f32::from_bits(b[l]))
}

/// pbrt-v4's `OffsetRayOrigin` per lane, as `geometry::spawn::offset_ray_origin`.
#[inline(always)]
fn offset_ray_origin<const N: usize>(p: Vx<N>, p_error: Vx<N>, n: Vx<N>, w: Vx<N>) -> Vx<N> {
    let d = n.abs().dot(p_error);
    let offset = n.scale(d);
    let offset = Vx::<N>::select(w.dot(n).lt(Fx::<N>::splat(0.0)), -offset, offset);
    let po = p + offset;
    let zero = Fx::<N>::splat(0.0);
    Vx {
        x: po.x.step(offset.x.gt(zero), offset.x.lt(zero)),
        y: po.y.step(offset.y.gt(zero), offset.y.lt(zero)),
        z: po.z.step(offset.z.gt(zero), offset.z.lt(zero)),
    }
}

/// `b0 p0 + b1 p1 + b2 p2` with `b0 = 1 − b1 − b2`, and its error bound, per lane, as
/// `geometry::spawn::barycentric_point` (written out: a lane loop over that function does not
/// vectorise).
#[inline(always)]
fn barycentric_point<const N: usize>(p: &[Vx<N>; 3], b1: Fx<N>, b2: Fx<N>) -> (Vx<N>, Vx<N>) {
    let b0 = 1.0 - b1 - b2;
    let (a, b, c) = (p[0].scale(b0), p[1].scale(b1), p[2].scale(b2));
    let point = a + b + c;
    let error = (a.abs() + b.abs() + c.abs()).scale(Fx::<N>::splat(gamma(7)));
    (point, error)
}

/// The power heuristic per lane, as `sampling::power_heuristic`.
#[inline(always)]
fn power_heuristic_lanes<const N: usize>(pdf_a: Fx<N>, pdf_b: Fx<N>) -> Fx<N> {
    let a = pdf_a * pdf_a;
    let b = pdf_b * pdf_b;
    let w = a / (a + b);
    let w = Fx::<N>::select(a.is_finite(), w, Fx::<N>::splat(1.0));
    let w = Fx::<N>::select(b.is_finite(), w, Fx::<N>::splat(0.0));
    Fx::<N>::select(a.eq(Fx::<N>::splat(0.0)), Fx::<N>::splat(0.0), w)
}

/// Lanes where `v` is finite keep it; the others become zero (`bsdf::finite_or_zero`).
#[inline(always)]
fn finite_or_zero<const N: usize>(v: Vx<N>) -> Vx<N> {
    Vx::<N>::select(v.is_finite(), v, Vx::<N>::ZERO)
}

/// Shades every group of a wave.
#[inline(always)]
fn shade_groups<const N: usize>(
    groups: &mut [Group<N>],
    ctx: &PathContext,
    diffuse: &DiffuseScene,
    batch: &RayBatch,
    sink: &mut Sink,
) {
    for g in groups {
        shade_group(g, ctx, diffuse, batch, sink);
    }
}

/// [`shade_groups`] compiled with AVX-512, so that each sixteen-lane loop is one 512-bit
/// instruction (and eight-lane ones get the EVEX forms and 32 registers). Elsewhere than on
/// x86-64 it is the portable code (no sixteen-lane group is built there).
///
/// # Safety
/// On x86-64 the processor must have AVX-512 F, VL, BW and DQ ([`isa::detected`]).
#[cfg_attr(
    target_arch = "x86_64",
    target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq")
)]
unsafe fn shade_groups_avx512<const N: usize>(
    groups: &mut [Group<N>],
    ctx: &PathContext,
    diffuse: &DiffuseScene,
    batch: &RayBatch,
    sink: &mut Sink,
) {
    shade_groups(groups, ctx, diffuse, batch, sink)
}

/// One step of one group: the answers to its rays in `batch`, its next rays onto `out`, and
/// the paths that end replaced by new camera samples.
#[inline(always)]
fn shade_group<const N: usize>(
    g: &mut Group<N>,
    ctx: &PathContext,
    diffuse: &DiffuseScene,
    batch: &RayBatch,
    sink: &mut Sink,
) {
    let ending = shade_hits(g, ctx, diffuse, batch, sink.out);
    finish(g, ending, ctx, sink);
}

/// Shades the lanes of `g` whose rays hit a surface and pushes their next rays onto `out`;
/// returns the lanes whose paths end (missed, reached the depth limit, or did not continue).
#[inline(always)]
fn shade_hits<const N: usize>(
    g: &mut Group<N>,
    ctx: &PathContext,
    diffuse: &DiffuseScene,
    batch: &RayBatch,
    out: &mut RayBatch,
) -> Mx<N> {
    let scene = ctx.scene;
    let settings = ctx.settings;
    let mesh = &scene.scene.mesh;
    let lights = &scene.lights;
    let zero = Fx::<N>::splat(0.0);

    // Shadow answers and the closest hits, gathered for every lane without branches on the
    // answers (an empty lane or one without a ray reads entry 0, or a miss, and is masked).
    let live = Mx::<N>::from_fn(|l| g.live[l]);
    if !batch.occluded.is_empty() {
        let occluded: &[[u32; 1]] = bytemuck::cast_slice(&batch.occluded);
        let answer = gather_column(occluded, &g.shadow, 0);
        let visible = Mx::from_fn(|l| g.shadow[l] != NONE && answer[l] == 0);
        g.radiance = Vx::select(visible, g.radiance + g.pending, g.radiance);
    }
    g.shadow = [NONE; N];
    if batch.hits.is_empty() || batch.hits.len() != batch.closest.len() {
        return live;
    }
    // Lanes without a ray read the last entry and are masked.
    let hits: &[[u32; 4]] = bytemuck::cast_slice(&batch.hits);
    let rays: &[[f32; 8]] = bytemuck::cast_slice(&batch.closest);
    let hit_prim = gather_column(hits, &g.ray, 0);
    let prim: [u32; N] = array(|l| {
        if g.ray[l] == NONE {
            u32::MAX
        } else {
            hit_prim[l]
        }
    });
    let b1 = Fx(bits_to_f32(gather_column(hits, &g.ray, 2)));
    let b2 = Fx(bits_to_f32(gather_column(hits, &g.ray, 3)));
    let o = gather3(rays, &g.ray, 0);
    let d = gather3(rays, &g.ray, 4);
    let mut hit = live & Mx::from_fn(|l| prim[l] != u32::MAX);
    // Misses and paths that only waited for their shadow ray end.
    let mut ending = live & !hit;
    if !hit.any() {
        return ending;
    }

    // The surface points.
    // Lanes that did not hit read triangle 0 (there is one: some lane hit) and are masked.
    let t: [u32; N] = array(|l| if hit.get(l) { prim[l] } else { 0 });
    let positions: &[[f32; 9]] = bytemuck::cast_slice(&mesh.positions);
    let normals: &[[f32; 3]] = bytemuck::cast_slice(&scene.geometric_normals);
    // (Written out: `[0, 3, 6].map(…)` was compiled as a closure out of line, without the
    // AVX-512 build's target features.)
    let tri = [
        gather3(positions, &t, 0),
        gather3(positions, &t, 3),
        gather3(positions, &t, 6),
    ];
    let ng = gather3(normals, &t, 0);
    let materials: &[[u32; 1]] = bytemuck::cast_slice(&mesh.material);
    let material = gather_column(materials, &t, 0);
    let albedo = gather3(&diffuse.albedo, &material, 0);
    let emission = gather3(&diffuse.emission, &material, 0);
    let (p, p_error) = barycentric_point(&tri, b1, b2);
    let wo = -d;
    let cos_o = wo.dot(ng);

    // Emission found by the ray just traced (rare: lane by lane), then the depth limit.
    for l in (hit & cos_o.gt(zero) & !emission.is_zero()).bits() {
        let le = emission.get(l);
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
    let last = hit & Mx::from_fn(|l| g.depth[l] >= settings.max_depth);
    hit = hit & !last;
    ending = ending | last;
    if !hit.any() {
        return ending;
    }

    // Random numbers (every lane: a branch-free loop the compiler vectorises), then the light
    // each lane samples.
    let base: [u32; N] = array(|l| CAMERA_DIMS + g.depth[l].wrapping_sub(1) * VERTEX_DIMS);
    let draw = |k: u32| uniform_lanes(&g.key, base.map(|b| b.wrapping_add(k)));
    let (u_light, u_l1, u_l2, u_d1, u_d2) = (draw(0), draw(1), draw(2), draw(4), draw(5));
    let u_rr = if settings.rr_depth.is_some() {
        draw(6)
    } else {
        zero
    };
    let mut light_ok = Mx::<N>::NONE;
    let mut lp = [Vx::<N>::ZERO; 3];
    let (mut ln, mut le) = (Vx::<N>::ZERO, Vx::<N>::ZERO);
    let (mut l_area, mut l_pick) = (zero, zero);
    let area_lights = lights.area_lights();
    for l in 0..N {
        // Every lane picks (a pure function of its number); lanes that did not hit are masked.
        // (Copied lane by lane: sixteen-column gathers of the light rows measured slower.)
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
    let f = finite_or_zero(Vx::<N>::select(
        same_side,
        albedo.scale(Fx::<N>::splat(FRAC_1_PI)),
        Vx::<N>::ZERO,
    ));
    let both_sides_ok = (cos_o * cos_o).gt(zero) & (cos_i * cos_i).gt(zero);
    let f = Vx::<N>::select(
        both_sides_ok,
        finite_or_zero(f.scale(cos_i.abs())),
        Vx::<N>::ZERO,
    );
    let pdf_bsdf = Fx::<N>::select(same_side, cos_i.abs().max(zero) * FRAC_1_PI, zero);
    let pdf_bsdf = Fx::<N>::select(pdf_bsdf.is_finite() & pdf_bsdf.gt(zero), pdf_bsdf, zero);
    let weight = power_heuristic_lanes(pdf_light, pdf_bsdf);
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
    let (mut s, mut t) = (Vx::<N>::ZERO, Vx::<N>::ZERO);
    for l in 0..N {
        let frame = Frame::from_normal(ng.get(l));
        s.set(l, frame.s);
        t.set(l, frame.t);
    }
    let mut local = Vx::<N>::ZERO;
    for l in 0..N {
        local.set(l, cosine_hemisphere(Vec2::new(u_d1.0[l], u_d2.0[l])));
    }
    local.z = Fx::<N>::select(cos_o.lt(zero), -local.z, local.z);
    let pdf = local.z.abs().max(zero) * FRAC_1_PI;
    let f_sample = albedo.scale(Fx::<N>::splat(FRAC_1_PI));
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
        let roulette = cont & Mx::from_fn(|l| g.depth[l] >= rr);
        if roulette.any() {
            let q = throughput.max_element().min(Fx::<N>::splat(0.95));
            let survive = u_rr.lt(q);
            cont = cont & (!roulette | survive);
            throughput = Vx::<N>::select(roulette, throughput.div_scalar(q), throughput);
        }
    }
    cont = cont & !throughput.is_zero();
    let next_o = offset_ray_origin(p, p_error, ng, dir);
    g.throughput = Vx::<N>::select(hit, throughput, g.throughput);
    g.prev_pdf = Fx::<N>::select(hit, pdf, g.prev_pdf);

    // The rays, lane by lane over the lanes that spawn them; then the paths that end.
    g.pending = Vx::select(nee, contribution, g.pending);
    for l in nee.bits() {
        g.shadow[l] = out.shadow.len() as u32;
        out.shadow
            .push(Ray::new(shadow_o.get(l), shadow_d.get(l), 0.0, 1.0 - 1e-4));
    }
    for l in cont.bits() {
        g.depth[l] += 1;
        g.ray[l] = out.closest.len() as u32;
        out.closest
            .push(Ray::new(next_o.get(l), dir.get(l), 0.0, f32::INFINITY));
    }
    ending | (hit & !cont)
}

/// Ends the paths of the lanes `ending`: a lane whose shadow ray is in flight waits one more
/// batch; the others go to the film and take the next camera samples, whose keys and rays are
/// computed for all lanes at once.
#[inline(always)]
fn finish<const N: usize>(g: &mut Group<N>, ending: Mx<N>, ctx: &PathContext, sink: &mut Sink) {
    let mut free = Mx::<N>::NONE;
    for l in ending.bits() {
        g.ray[l] = NONE;
        if g.shadow[l] != NONE {
            continue;
        }
        record_sample(
            sink.film,
            sink.source,
            sink.stats,
            g.pixel[l],
            g.sample[l],
            g.radiance.get(l),
        );
        free.set(l, true);
    }
    start_lanes(g, free, ctx, sink.source, sink.out);
}

/// Starts the source's next samples in the lanes `free`, lowest lane first, and pushes their
/// camera rays onto `out`; a lane the source has no sample for is left empty. The camera rays
/// are computed for all lanes at once (`camera_ray`) and kept where a sample started.
#[inline(always)]
fn start_lanes<const N: usize>(
    g: &mut Group<N>,
    free: Mx<N>,
    ctx: &PathContext,
    source: &mut SampleSource,
    out: &mut RayBatch,
) {
    let mut fresh = Mx::<N>::NONE;
    let (mut px, mut py) = ([0u32; N], [0u32; N]);
    let (width, seed) = (ctx.settings.width, ctx.settings.seed);
    for l in free.bits() {
        match source.next_sample() {
            Some((pixel, sample)) => {
                fresh.set(l, true);
                g.live[l] = true;
                g.pixel[l] = pixel;
                g.sample[l] = sample;
                // Lane by lane: a few lanes start per step, and the 64-bit products do not
                // vectorise well.
                g.key[l] = SampleKey::new(seed, pixel, sample).0;
                (px[l], py[l]) = (pixel % width, pixel / width);
            }
            None => g.live[l] = false,
        }
    }
    if !fresh.any() {
        return;
    }
    let x = Fx::from_fn(|l| px[l] as f32) + uniform_lanes(&g.key, [0; N]);
    let y = Fx::from_fn(|l| py[l] as f32) + uniform_lanes(&g.key, [1; N]);
    let dir = ctx.camera.directions(x, y);
    let origin = ctx.camera.origin();
    g.throughput = Vx::select(fresh, Vx::splat(Vec3::ONE), g.throughput);
    g.radiance = Vx::select(fresh, Vx::ZERO, g.radiance);
    g.pending = Vx::select(fresh, Vx::ZERO, g.pending);
    g.prev_pdf = Fx::select(fresh, Fx::splat(0.0), g.prev_pdf);
    for l in fresh.bits() {
        g.depth[l] = 1;
        g.ray[l] = out.closest.len() as u32;
        out.closest
            .push(Ray::new(origin, dir.get(l), 0.0, f32::INFINITY));
    }
}
