//! The Lambertian lane kernels of the bidirectional wave: a step's light vertices and eye
//! vertices, `N` at a time, and their connections in lanes of vertex pairs.
//!
//! [`shade_vertices`] takes the closest hits of up to `N` slots in the same phase (light or
//! eye) and shades those on a Lambertian surface (textured or not, with or without shading
//! normals) in lanes:
//!
//! - **arrival**: the MIS state's distance and cosine terms (`super::arrive`);
//! - **eye vertices** (`diffuse_eye`): the emitter hit (`s = 0`, lane by lane: rare), light
//!   sampling (`s = 1`) with its weight against every other strategy, the connections to stored
//!   light vertices (`s ≥ 2`, not in `twoway`; `connect_lanes`), and the cosine-weighted next
//!   direction in radiance mode with its MIS recurrence;
//! - **light vertices** (`diffuse_light`): the store (through the generic surface point, which
//!   the store keeps), the lens connection (`t = 1`), and the next direction in importance mode
//!   with Veach's adjoint correction;
//! - **connections** (`connect_pairs`): a vertex's connection count varies from slot to slot,
//!   so (eye lane, light vertex) pairs are queued and joined `N` pairs at a time where the
//!   light vertex is Lambertian too, through the generic `super::connect_vertex` otherwise.
//!
//! Vertices on other surfaces, misses, and a light subpath's first hit from a light at infinity
//! go through the generic per-slot code ([`eye_step`], [`light_step`]). Each lane performs the
//! floating-point operations of the generic code in the same order (through
//! [`crate::integrator::diffuse_lanes`] where the path tracer's kernel does the same work), so
//! the image is the same bit for bit: `tests/wide_shading.rs` renders every bidirectional
//! technique both ways.

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::f32::consts::FRAC_1_PI;

use glam::Vec3;

use super::{
    connect_vertex, emitter_hit, end_eye, eye_pool, eye_step, joined_light_subpaths, light_done,
    light_step, start_sample, strategy_count, two_way, Connection, LightVertex, Out, Slot, Subpath,
    SPLAT,
};
use crate::bsdf::Bsdf;
use crate::geometry::spawn::{barycentric_point_lanes, offset_ray_origin_lanes};
use crate::geometry::{Hit, Ray};
use crate::integrator::context::RenderContext;
use crate::integrator::diffuse_lanes::{
    adjoint_correction, albedo_lanes, lambertian_eval, lambertian_pdf, sample_lambertian,
    sample_lights, smooth_frames, DiffuseSample, ShadingLanes, SurfaceLanes,
};
use crate::integrator::light_tracing::ray_to_lens;
use crate::integrator::path::{MaterialLanes, VertexKernel};
use crate::interaction::SurfacePoint;
use crate::lanes::{array, gather3, gather_column, Fx, Mx, Vx};
use crate::rng::{uniform_lanes, EyeDims, LightDims, SampleKey, VertexDims};
use crate::tracer::RayBatch;

/// `Mis(x) = x²` per lane.
#[inline(always)]
fn mis<const N: usize>(x: Fx<N>) -> Fx<N> {
    x * x
}

/// `1 / (1 + others)` per lane, zero where not finite (`super::weight`).
#[inline(always)]
fn weight<const N: usize>(others: Fx<N>) -> Fx<N> {
    let w = 1.0 / (1.0 + others);
    Fx::select(w.is_finite(), w, Fx::splat(0.0))
}

/// `f32` lanes from their bit patterns.
#[inline(always)]
fn bits_to_f32<const N: usize>(b: [u32; N]) -> [f32; N] {
    array(|l| f32::from_bits(b[l]))
}

/// The lanes' subpaths (light or eye), as the kernels read and write them.
#[derive(Clone, Copy)]
struct PathLanes<const N: usize> {
    slot: [u32; N],
    key: [u64; N],
    /// The first random dimension of each lane's vertex block (`EyeDims::vertex` or
    /// `LightDims::vertex` of its depth).
    dims: [u32; N],
    depth: [u32; N],
    beta: Vx<N>,
    rr: Vx<N>,
    d_vcm: Fx<N>,
    d_vc: Fx<N>,
}

impl<const N: usize> PathLanes<N> {
    /// The lanes' numbers of dimension `k` of their vertex blocks (`VertexDims`).
    #[inline(always)]
    fn draw(&self, k: u32) -> Fx<N> {
        uniform_lanes(&self.key, self.dims.map(|b| b.wrapping_add(k)))
    }

    /// The `dVCM` term of the strategy that splits the path at the lanes' vertices
    /// (`super::split_term`).
    #[inline(always)]
    fn split(&self, ctx: &RenderContext) -> Fx<N> {
        if two_way(ctx) {
            let later = Mx::from_fn(|l| self.depth[l] > 1);
            Fx::select(later, Fx::splat(0.0), self.d_vcm)
        } else {
            self.d_vcm
        }
    }
}

/// Shades the vertices that the closest-hit rays `rays.0[..rays.1]` of `batch` reached (each
/// the ray in flight of a slot in its light phase for `LIGHT`, else its eye phase): those on
/// Lambertian surfaces in lanes, the others through [`light_step`] or [`eye_step`]. Ends the
/// subpaths that end, as those do.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn shade_vertices<const N: usize, const LIGHT: bool>(
    slots: &mut [Slot],
    vertices: &mut [LightVertex],
    cap: usize,
    ray_slot: &[u32],
    rays: (&[u32; N], usize),
    batch: &RayBatch,
    ctx: &RenderContext,
    tables: &MaterialLanes,
    out: &mut Out,
) {
    let (js, count) = rays;
    let scene = ctx.scene;
    let mesh = &scene.scene.mesh;
    let active = Mx::<N>::from_fn(|l| l < count);
    let j: [u32; N] = array(|l| if l < count { js[l] } else { js[0] });
    let slot: [u32; N] = array(|l| ray_slot[j[l] as usize]);
    let hits: &[[u32; 4]] = bytemuck::cast_slice(&batch.hits);
    let prim = gather_column(hits, &j, 0);
    let mut lane = active & Mx::from_fn(|l| prim[l] != u32::MAX);
    // Lanes that did not hit read triangle 0 (there is one where some lane hit) and are masked.
    let t: [u32; N] = array(|l| if lane.get(l) { prim[l] } else { 0 });
    let (mut material, mut kernel) = ([0u32; N], [0u32; N]);
    if lane.any() {
        let materials: &[[u32; 1]] = bytemuck::cast_slice(&mesh.material);
        material = gather_column(materials, &t, 0);
        kernel = gather_column(&tables.kernel, &material, 0);
        // (The first hit of a light subpath from a light at infinity takes the light's
        // density there: the generic code.)
        lane = lane
            & Mx::from_fn(|l| {
                kernel[l] != VertexKernel::Generic as u32
                    && !slots[slot[l] as usize].path.from_infinity
            });
    }
    for l in (active & !lane).bits() {
        let (k, jl) = (slot[l] as usize, j[l] as usize);
        let step = if LIGHT { light_step } else { eye_step };
        step(
            &mut slots[k],
            &mut vertices[k * cap..(k + 1) * cap],
            k,
            &batch.closest[jl],
            &batch.hits[jl],
            ctx,
            out,
        );
    }
    if !lane.any() {
        return;
    }

    // The surface points (`ShadingScene::surface`).
    let rays: &[[f32; 8]] = bytemuck::cast_slice(&batch.closest);
    let b1 = Fx(bits_to_f32(gather_column(hits, &j, 2)));
    let b2 = Fx(bits_to_f32(gather_column(hits, &j, 3)));
    let d = gather3(rays, &j, 4);
    let positions: &[[f32; 9]] = bytemuck::cast_slice(&mesh.positions);
    let normals: &[[f32; 3]] = bytemuck::cast_slice(&scene.geometric_normals);
    let tri = [
        gather3(positions, &t, 0),
        gather3(positions, &t, 3),
        gather3(positions, &t, 6),
    ];
    let ng = gather3(normals, &t, 0);
    let emission = gather3(&tables.emission, &material, 0);
    let (p, p_error) = barycentric_point_lanes(&tri, b1, b2);
    let wo = -d;
    let cos_o = wo.dot(ng);

    // The subpaths' state, and its update on arrival (`super::arrive`; no lane's ray comes
    // from a light at infinity).
    let settings = ctx.settings;
    let mut eye = PathLanes {
        slot,
        key: [0; N],
        dims: [0; N],
        depth: [1; N],
        beta: Vx::ZERO,
        rr: Vx::ZERO,
        d_vcm: Fx::splat(0.0),
        d_vc: Fx::splat(0.0),
    };
    let mut from = Vx::<N>::ZERO;
    for l in lane.bits() {
        let s = &slots[slot[l] as usize];
        let (key, dims) = if LIGHT {
            (
                SampleKey::light(settings.seed, s.pixel, s.sample),
                LightDims::vertex(s.path.depth),
            )
        } else {
            (
                SampleKey::new(settings.seed, s.pixel, s.sample),
                EyeDims::vertex(s.path.depth),
            )
        };
        eye.key[l] = key.0;
        eye.dims[l] = dims.light_choice();
        eye.depth[l] = s.path.depth;
        eye.beta.set(l, s.path.beta);
        eye.rr.set(l, s.path.rr);
        eye.d_vcm.0[l] = s.path.d_vcm;
        eye.d_vc.0[l] = s.path.d_vc;
        from.set(l, s.path.from);
    }
    let zero = Fx::<N>::splat(0.0);
    let cos = cos_o.abs();
    let to = p - from;
    eye.d_vcm = eye.d_vcm * mis(to.dot(to)) / mis(cos);
    eye.d_vc = eye.d_vc / mis(cos);
    let arrived = lane & cos.gt(zero) & eye.d_vcm.is_finite() & eye.d_vc.is_finite();

    // `s = 0`: emitter hits found by eye subpaths (rare: lane by lane).
    let emitters = if LIGHT { Mx::NONE } else { arrived };
    for l in (emitters & cos_o.gt(zero) & !emission.is_zero()).bits() {
        let k = slot[l] as usize;
        let path = lane_subpath(&eye, l, slots[k].path);
        emitter_hit(
            &mut slots[k],
            &path,
            emission.get(l),
            prim[l],
            wo.get(l),
            out.counts,
            ctx,
        );
    }
    // An eye vertex at the depth limit only sees emission; a light vertex there can still be
    // stored and joined to the lens (which `diffuse_light` checks).
    let on = if LIGHT {
        arrived
    } else {
        arrived & Mx::from_fn(|l| eye.depth[l] < settings.max_depth)
    };
    out.stats.lane_vertices += on.bits().count() as u64;

    let mut cont = Mx::<N>::NONE;
    if on.any() {
        // Two copies of the kernels, as the path tracer's: without shading normals and with
        // them (`smooth_frames`).
        let albedo = albedo_lanes(scene, tables, on, (&material, &kernel), &prim, (b1, b2));
        let surface = SurfaceLanes {
            p,
            p_error,
            ng,
            wo,
            albedo,
        };
        let hit_lanes = HitLanes { prim, b1, b2 };
        let mut lanes = VertexLanes {
            path: &eye,
            on,
            surface: &surface,
            frame: ShadingLanes { n: ng, ng },
            hit: hit_lanes,
        };
        cont = match smooth_frames(scene, on, &t, (b1, b2), ng) {
            Some(frame) => {
                lanes.frame = frame;
                diffuse::<N, true, LIGHT>(lanes, slots, vertices, cap, ctx, out)
            }
            None => diffuse::<N, false, LIGHT>(lanes, slots, vertices, cap, ctx, out),
        };
    }
    for l in (lane & !cont).bits() {
        let k = slot[l] as usize;
        let (s, store) = (&mut slots[k], &mut vertices[k * cap..(k + 1) * cap]);
        if !LIGHT {
            end_eye(s, store, k, ctx, out);
        } else if light_done(s, store, k, ctx, out) {
            start_sample(s, store, k, ctx, out);
        }
    }
}

/// What the lanes hit: triangle and barycentrics (for the generic connections' surface points).
#[derive(Clone, Copy)]
struct HitLanes<const N: usize> {
    prim: [u32; N],
    b1: Fx<N>,
    b2: Fx<N>,
}

/// Lane `l`'s subpath as the scalar code holds it: the lanes' state over `base` (the slot's).
#[inline(always)]
fn lane_subpath<const N: usize>(eye: &PathLanes<N>, l: usize, base: Subpath) -> Subpath {
    Subpath {
        beta: eye.beta.get(l),
        rr: eye.rr.get(l),
        d_vcm: eye.d_vcm.0[l],
        d_vc: eye.d_vc.0[l],
        depth: eye.depth[l],
        ..base
    }
}

/// The vertices a kernel shades: their subpaths, the lanes that are on, their surface points,
/// shading frames and hits.
struct VertexLanes<'a, const N: usize> {
    path: &'a PathLanes<N>,
    on: Mx<N>,
    surface: &'a SurfaceLanes<N>,
    frame: ShadingLanes<N>,
    hit: HitLanes<N>,
}

/// The kernel of the light (`LIGHT`) or eye vertices, with shading normals or without
/// (`NORMALS`). Returns the lanes that go on.
#[inline(always)]
fn diffuse<const N: usize, const NORMALS: bool, const LIGHT: bool>(
    v: VertexLanes<N>,
    slots: &mut [Slot],
    vertices: &mut [LightVertex],
    cap: usize,
    ctx: &RenderContext,
    out: &mut Out,
) -> Mx<N> {
    if LIGHT {
        diffuse_light::<N, NORMALS>(&v, slots, vertices, cap, ctx, out)
    } else {
        diffuse_eye::<N, NORMALS>(&v, slots, vertices, cap, ctx, out)
    }
}

/// The cosine of unit direction `w` against the geometric normal of the surface points as the
/// MIS terms take it (`SurfacePoint::ng`, not normalised again), given `gi`, its cosine against
/// the side tests' normal: that cosine itself where there are no shading normals.
#[inline(always)]
fn cos_ng<const N: usize, const NORMALS: bool>(s: &SurfaceLanes<N>, w: Vx<N>, gi: Fx<N>) -> Fx<N> {
    if NORMALS {
        w.dot(s.ng).abs()
    } else {
        gi.abs()
    }
}

/// Light sampling (`s = 1`), the connections to light vertices (`s ≥ 2`) and the next direction
/// at the Lambertian eye vertices of `v`, as `super::eye_vertex` and `super::scatter` compute
/// them. Queues the connections and the next rays; returns the lanes that go on.
#[inline(always)]
fn diffuse_eye<const N: usize, const NORMALS: bool>(
    v: &VertexLanes<N>,
    slots: &mut [Slot],
    vertices: &[LightVertex],
    cap: usize,
    ctx: &RenderContext,
    out: &mut Out,
) -> Mx<N> {
    let lights = &ctx.scene.lights;
    let zero = Fx::<N>::splat(0.0);
    let (eye, on, s, frame) = (v.path, v.on, v.surface, &v.frame);
    let cos_o = frame.cosines::<NORMALS>(s.wo);
    let so = cos_o.0;
    let split = eye.split(ctx);

    // `s = 1`: a light sample, weighted against the strategies with more light vertices
    // (`pdf_fwd`) and with more eye vertices (the light's emission densities).
    let u_light = eye.draw(VertexDims::LIGHT_CHOICE);
    let u_point = [
        eye.draw(VertexDims::LIGHT_POINT),
        eye.draw(VertexDims::LIGHT_POINT + 1),
    ];
    let ls = sample_lights(on, s, frame.n, lights, u_light, u_point);
    let (si, gi) = frame.cosines::<NORMALS>(ls.wi);
    let (f, pdf_fwd) = lambertian_eval::<N, false>(s.albedo, cos_o, (si, gi));
    let pdf_li = ls.pick * ls.pdf_solid_angle;
    let pdf_rev = lambertian_pdf(si, so);
    // `AreaLight::pdf_le(−wi)` (`−wi · n` is the light's cosine), lights at infinity lane by
    // lane.
    let mut pdf_pos = 1.0 / ls.area;
    let mut pdf_dir = ls.cos_light.max(zero) * FRAC_1_PI;
    let mut cos_light = ls.cos_light.abs();
    for l in ls.infinite_ok.bits() {
        let (a, b) = lights.lights()[ls.choice[l] as usize].pdf_le(-ls.wi.get(l));
        pdf_pos.0[l] = a;
        pdf_dir.0[l] = b;
        cos_light.0[l] = 1.0;
    }
    let cos_here = cos_ng::<N, NORMALS>(s, ls.wi, gi);
    let w_light = mis(pdf_fwd / pdf_li);
    let w_eye = mis(pdf_pos * pdf_dir * cos_here / (ls.pdf_solid_angle * cos_light))
        * (split + eye.d_vc * mis(pdf_rev));
    let w = weight(w_light + w_eye);
    let value = (eye.beta * f * ls.radiance).scale(w / pdf_li);
    let nee = on & ls.ok & !f.is_zero() & pdf_li.gt(zero) & !value.is_zero();
    for l in nee.bits() {
        let k = eye.slot[l] as usize;
        slots[k].pending += 1;
        let tmax = if ls.infinite_ok.get(l) {
            f32::INFINITY
        } else {
            1.0 - 1e-4
        };
        out.connect(
            Ray::new(ls.shadow_o.get(l), ls.shadow_d.get(l), 0.0, tmax),
            Connection {
                value: value.get(l),
                raster: glam::Vec2::ZERO,
                slot: k as u32,
                w: w.0[l],
                s: 1,
                t: strategy_count(eye.depth[l] + 1),
            },
        );
    }

    // `s ≥ 2`: the stored light vertices, in lanes of (eye vertex, light vertex) pairs.
    if !two_way(ctx) {
        connect_lanes(v, cos_o, slots, vertices, cap, ctx, out);
    }

    // The next direction (`super::scatter` in radiance mode).
    let u_dir = [
        eye.draw(VertexDims::BSDF_DIRECTION),
        eye.draw(VertexDims::BSDF_DIRECTION + 1),
    ];
    let next = sample_lambertian::<N, NORMALS>(frame, s.albedo, cos_o, u_dir);
    scatter::<N, NORMALS>(v, cos_o, &next, next.weight, on & next.ok, slots, ctx, out)
}

/// The rest of `super::scatter` at the lanes `cont` of `v`, which sampled `next` (from `wo`,
/// whose cosines are `cos_o`) with weight `w` (`f·|cos| / pdf`, with the adjoint correction in
/// importance mode): Russian roulette, the MIS recurrence (`dVC` from the reverse density,
/// `dVCM` for the next vertex), the subpaths' new state and their next rays. Returns the lanes
/// that go on.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn scatter<const N: usize, const NORMALS: bool>(
    v: &VertexLanes<N>,
    (so, _): (Fx<N>, Fx<N>),
    next: &DiffuseSample<N>,
    w: Vx<N>,
    mut cont: Mx<N>,
    slots: &mut [Slot],
    ctx: &RenderContext,
    out: &mut Out,
) -> Mx<N> {
    let (path, s, frame) = (v.path, v.surface, &v.frame);
    let mut rr = path.rr * w;
    let mut beta = path.beta * w;
    if let Some(start) = ctx.settings.rr_depth {
        let roulette = cont & Mx::from_fn(|l| path.depth[l] >= start);
        if roulette.any() {
            let u_rr = path.draw(VertexDims::ROULETTE);
            let q = rr.max_element().min(Fx::splat(0.95));
            cont = cont & (!roulette | u_rr.lt(q));
            rr = Vx::select(roulette, rr.div_scalar(q), rr);
            beta = Vx::select(roulette, beta.div_scalar(q), beta);
        }
    }
    cont = cont & !beta.is_zero() & beta.is_finite();
    let cos_out = cos_ng::<N, NORMALS>(s, next.wi, next.gi);
    // The density of sampling `wo` given the new direction (`SurfaceScatter::pdf`, whose local
    // frame gives the new direction's cosine anew).
    let z = if NORMALS {
        next.wi.dot(frame.n)
    } else {
        next.gi
    };
    let pdf_rev = lambertian_pdf(z, so);
    let d_vc = mis(cos_out / next.pdf) * (path.d_vc * mis(pdf_rev) + path.split(ctx));
    let d_vcm = mis(Fx::splat(out.counts.connections) / next.pdf);
    let origin = offset_ray_origin_lanes(s.p, s.p_error, s.ng, next.wi);
    for l in cont.bits() {
        let k = path.slot[l] as usize;
        let sub = &mut slots[k].path;
        sub.beta = beta.get(l);
        sub.rr = rr.get(l);
        sub.d_vcm = d_vcm.0[l];
        sub.d_vc = d_vc.0[l];
        sub.depth = path.depth[l] + 1;
        sub.from = s.p.get(l);
        sub.from_n = frame.n.get(l);
        out.trace(
            Ray::new(origin.get(l), next.wi.get(l), 0.0, f32::INFINITY),
            k,
        );
    }
    cont
}

/// Up to `N` (eye lane, light vertex) pairs waiting for the connection kernel.
struct Pairs<'v, const N: usize> {
    lane: [usize; N],
    vertex: [Option<&'v LightVertex>; N],
    albedo: [Vec3; N],
    len: usize,
}

/// `s ≥ 2` at the Lambertian eye vertices `on`: each joined to the stored light vertices the
/// depth limit allows (the slot's own, or those of `connections` light subpaths picked from
/// the pool, as `super::connect_light_subpaths` picks them). Pairs whose light vertex is
/// Lambertian too are joined `N` at a time ([`connect_pairs`]); the others through the generic
/// `super::connect_vertex`.
#[inline(always)]
fn connect_lanes<const N: usize>(
    v: &VertexLanes<N>,
    cos_o: (Fx<N>, Fx<N>),
    slots: &mut [Slot],
    vertices: &[LightVertex],
    cap: usize,
    ctx: &RenderContext,
    out: &mut Out,
) {
    let settings = ctx.settings;
    let counts = out.counts;
    let pool = eye_pool(out.stage);
    let eye = v.path;
    let mut pairs = Pairs::<N> {
        lane: [0; N],
        vertex: [None; N],
        albedo: [Vec3::ZERO; N],
        len: 0,
    };
    let mut generic: [Option<SurfacePoint>; N] = [None; N];
    for l in v.on.bits() {
        let k = eye.slot[l] as usize;
        let depth = eye.depth[l];
        let item = (slots[k].pixel, slots[k].sample);
        let store = &vertices[k * cap..k * cap + slots[k].vertices as usize];
        for light in joined_light_subpaths(pool, store, item, depth, settings) {
            for lv in light {
                if depth + lv.depth + 1 > settings.max_depth {
                    break;
                }
                if let Bsdf::Lambertian(b) = lv.sp.scatter.bsdf {
                    let i = pairs.len;
                    pairs.lane[i] = l;
                    pairs.vertex[i] = Some(lv);
                    pairs.albedo[i] = b.albedo;
                    pairs.len += 1;
                    if pairs.len == N {
                        connect_pairs(v, cos_o, &pairs, slots, counts, out);
                        pairs.len = 0;
                    }
                } else {
                    let h = &v.hit;
                    let sp = generic[l].get_or_insert_with(|| {
                        ctx.scene.surface(&Hit {
                            prim: h.prim[l],
                            t: 0.0,
                            u: h.b1.0[l],
                            v: h.b2.0[l],
                        })
                    });
                    let path = lane_subpath(eye, l, slots[k].path);
                    let wo = v.surface.wo.get(l);
                    connect_vertex(&mut slots[k], k, sp, wo, &path, lv, counts, out);
                }
            }
        }
    }
    if pairs.len > 0 {
        connect_pairs(v, cos_o, &pairs, slots, counts, out);
    }
}

/// Joins the eye vertices of `pairs` to their Lambertian light vertices, `N` at a time, as
/// `super::connect_vertices` does (both sides' `f·cos` and densities, the MIS weight against
/// every strategy that samples more of the path from either side) and queues the shadow rays
/// of those whose contribution is not zero, as `super::connect_vertex` does.
#[inline(always)]
fn connect_pairs<const N: usize>(
    here: &VertexLanes<N>,
    (so, go): (Fx<N>, Fx<N>),
    pairs: &Pairs<N>,
    slots: &mut [Slot],
    counts: super::Counts,
    out: &mut Out,
) {
    let zero = Fx::<N>::splat(0.0);
    let lanes = Mx::<N>::from_fn(|i| i < pairs.len);
    // The pairs' two sides, lane by lane (unused lanes repeat the first pair, masked).
    let (eye, s, frame) = (here.path, here.surface, &here.frame);
    let mut e = PairSide::<N>::ZERO;
    let mut v = PairSide::<N>::ZERO;
    let mut e_beta = Vx::<N>::ZERO;
    let (mut e_d_vcm, mut e_d_vc) = (zero, zero);
    let (mut e_so, mut e_go) = (zero, zero);
    let (mut v_beta, mut v_d_vcm, mut v_d_vc) = (Vx::<N>::ZERO, zero, zero);
    for i in 0..N {
        let j = if i < pairs.len { i } else { 0 };
        let l = pairs.lane[j];
        e.p.set(i, s.p.get(l));
        e.p_error.set(i, s.p_error.get(l));
        e.ng.set(i, s.ng.get(l));
        e.n.set(i, frame.n.get(l));
        e.ng_side.set(i, frame.ng.get(l));
        e.albedo.set(i, s.albedo.get(l));
        e.wo.set(i, s.wo.get(l));
        e_so.0[i] = so.0[l];
        e_go.0[i] = go.0[l];
        e_beta.set(i, eye.beta.get(l));
        e_d_vcm.0[i] = eye.d_vcm.0[l];
        e_d_vc.0[i] = eye.d_vc.0[l];
        let lv = pairs.vertex[j].expect("a queued pair has its light vertex");
        v.p.set(i, lv.sp.p);
        v.p_error.set(i, lv.sp.p_error);
        v.ng.set(i, lv.sp.ng);
        v.n.set(i, lv.sp.scatter.frame.n);
        v.ng_side.set(i, lv.sp.scatter.ng);
        v.albedo.set(i, pairs.albedo[j]);
        v.wo.set(i, lv.wo);
        v_beta.set(i, lv.beta);
        v_d_vcm.0[i] = lv.d_vcm;
        v_d_vc.0[i] = lv.d_vc;
    }
    let d = v.p - e.p;
    let dist2 = d.dot(d);
    let w = d.div_scalar(dist2.sqrt());
    // The eye side in radiance mode, the light side in importance mode (with Veach's adjoint
    // correction for shading normals).
    let (e_si, e_gi) = (w.dot(e.n), w.dot(e.ng_side));
    let (f_eye, pdf_eye) = lambertian_eval::<N, false>(e.albedo, (e_so, e_go), (e_si, e_gi));
    let to_eye = -w;
    let (v_so, v_go) = (v.wo.dot(v.n), v.wo.dot(v.ng_side));
    let (v_si, v_gi) = (to_eye.dot(v.n), to_eye.dot(v.ng_side));
    let (f_light, pdf_light) = lambertian_eval::<N, true>(v.albedo, (v_so, v_go), (v_si, v_gi));
    let pdf_eye_rev = lambertian_pdf(e_si, e_so);
    let pdf_light_rev = lambertian_pdf(v_si, v_so);
    // Each side's density of the other's vertex, per unit area.
    let eye_reaches_light = pdf_eye * w.dot(v.ng).abs() / dist2;
    let light_reaches_eye = pdf_light * w.dot(e.ng).abs() / dist2;
    let w_light = mis(eye_reaches_light) * (v_d_vcm + v_d_vc * mis(pdf_light_rev));
    let w_eye = mis(light_reaches_eye) * (e_d_vcm + e_d_vc * mis(pdf_eye_rev));
    let n = Fx::<N>::splat(counts.connections);
    let wgt = weight((w_light + w_eye) / mis(n));
    let value = (e_beta * f_eye * f_light * v_beta).scale(wgt / dist2 / n);
    let ok = lanes & dist2.gt(zero) & !f_eye.is_zero() & !f_light.is_zero() & !value.is_zero();
    // `spawn_ray_to` from the eye vertex to the light vertex.
    let o = offset_ray_origin_lanes(e.p, e.p_error, e.ng, d);
    let target = offset_ray_origin_lanes(v.p, v.p_error, v.ng, o - v.p);
    let dir = target - o;
    let share = wgt / n;
    for i in ok.bits() {
        let l = pairs.lane[i];
        let k = eye.slot[l] as usize;
        let lv = pairs.vertex[i].expect("a queued pair has its light vertex");
        slots[k].pending += 1;
        out.connect(
            Ray::new(o.get(i), dir.get(i), 0.0, 1.0 - 1e-4),
            Connection {
                value: value.get(i),
                raster: glam::Vec2::ZERO,
                slot: k as u32,
                w: share.0[i],
                s: strategy_count(lv.depth + 1),
                t: strategy_count(eye.depth[l] + 1),
            },
        );
    }
}

/// One side of the pairs of [`connect_pairs`]: the surface point (`SurfacePoint::p`,
/// `p_error`, `ng`), its shading frame (`SurfaceScatter::frame.n`, `ng`), its albedo, and the
/// unit direction back along its subpath.
#[derive(Clone, Copy)]
struct PairSide<const N: usize> {
    p: Vx<N>,
    p_error: Vx<N>,
    ng: Vx<N>,
    n: Vx<N>,
    ng_side: Vx<N>,
    albedo: Vx<N>,
    wo: Vx<N>,
}

impl<const N: usize> PairSide<N> {
    const ZERO: Self = PairSide {
        p: Vx::ZERO,
        p_error: Vx::ZERO,
        ng: Vx::ZERO,
        n: Vx::ZERO,
        ng_side: Vx::ZERO,
        albedo: Vx::ZERO,
        wo: Vx::ZERO,
    };
}

/// The Lambertian light vertices of `v` (of light subpaths, in importance mode), as
/// `super::light_vertex` shades them: stored for the eye subpaths (through the generic surface
/// point, which the store keeps), joined to the lens (`t = 1`, `super::connect_to_lens`), and
/// the next direction with its MIS recurrence (`super::scatter`), with Veach's adjoint
/// correction for shading normals. Returns the lanes that go on.
#[inline(always)]
fn diffuse_light<const N: usize, const NORMALS: bool>(
    v: &VertexLanes<N>,
    slots: &mut [Slot],
    vertices: &mut [LightVertex],
    cap: usize,
    ctx: &RenderContext,
    out: &mut Out,
) -> Mx<N> {
    let settings = ctx.settings;
    let zero = Fx::<N>::splat(0.0);
    let (path, on, s, frame, hit) = (v.path, v.on, v.surface, &v.frame, &v.hit);
    let cos_o = frame.cosines::<NORMALS>(s.wo);
    let so = cos_o.0;

    // The vertex store (bdpt, and the pool's light subpaths of cbdpt; twoway stores none).
    if cap > 0 {
        for l in on.bits() {
            let k = path.slot[l] as usize;
            let stored = slots[k].vertices as usize;
            if stored < cap {
                let h = Hit {
                    prim: hit.prim[l],
                    t: 0.0,
                    u: hit.b1.0[l],
                    v: hit.b2.0[l],
                };
                vertices[k * cap + stored] = LightVertex {
                    sp: ctx.scene.surface(&h),
                    wo: s.wo.get(l),
                    beta: path.beta.get(l),
                    d_vcm: path.d_vcm.0[l],
                    d_vc: path.d_vc.0[l],
                    depth: path.depth[l],
                };
                slots[k].vertices += 1;
            }
        }
    }

    // `t = 1`: the lens, one more segment; weighted against the strategies with more eye
    // vertices. The lens point lane by lane (`Camera::sample_incident`).
    let lens_lanes = on & Mx::from_fn(|l| path.depth[l] < settings.max_depth);
    if lens_lanes.any() {
        let u1 = path.draw(VertexDims::LIGHT_POINT);
        let u2 = path.draw(VertexDims::LIGHT_POINT + 1);
        let mut seen = Mx::<N>::NONE;
        let mut wi = Vx::<N>::ZERO;
        let mut lens = Vx::<N>::ZERO;
        let (mut distance, mut pdf_direction, mut importance, mut pdf_sa) =
            (zero, zero, zero, zero);
        let mut raster = [glam::Vec2::ZERO; N];
        for l in lens_lanes.bits() {
            let u = glam::Vec2::new(u1.0[l], u2.0[l]);
            if let Some(cs) = ctx.camera.sample_incident(s.p.get(l), u) {
                seen.set(l, true);
                wi.set(l, cs.wi);
                lens.set(l, cs.lens);
                distance.0[l] = cs.distance;
                pdf_direction.0[l] = cs.pdf_direction;
                importance.0[l] = cs.importance;
                pdf_sa.0[l] = cs.pdf_solid_angle;
                raster[l] = cs.raster;
            }
        }
        let (si, gi) = frame.cosines::<NORMALS>(wi);
        let (f, _) = lambertian_eval::<N, true>(s.albedo, cos_o, (si, gi));
        // The density with which the camera's ray would have reached this vertex, per unit
        // area, and the density of sampling `wo` from the lens direction.
        let camera_pdf_a = pdf_direction * cos_ng::<N, NORMALS>(s, wi, gi) / (distance * distance);
        let pdf_rev = lambertian_pdf(si, so);
        let lens_count = Fx::<N>::splat(out.counts.lens);
        let w = weight(
            mis(camera_pdf_a) * (path.split(ctx) + path.d_vc * mis(pdf_rev)) / mis(lens_count),
        );
        let value = (path.beta * f).scale(importance / pdf_sa * w);
        let splat = seen & !f.is_zero() & pdf_sa.gt(zero) & !value.is_zero();
        for l in splat.bits() {
            out.connect(
                ray_to_lens(s.p.get(l), s.p_error.get(l), s.ng.get(l), lens.get(l)),
                Connection {
                    value: value.get(l),
                    raster: raster[l],
                    slot: SPLAT,
                    w: w.0[l],
                    s: strategy_count(path.depth[l] + 1),
                    t: 1,
                },
            );
        }
    }

    // A further vertex joins at least the lens: one more segment after the next.
    let on = on & Mx::from_fn(|l| path.depth[l] + 1 < settings.max_depth);
    if !on.any() {
        return on;
    }
    let u_dir = [
        path.draw(VertexDims::BSDF_DIRECTION),
        path.draw(VertexDims::BSDF_DIRECTION + 1),
    ];
    let next = sample_lambertian::<N, NORMALS>(frame, s.albedo, cos_o, u_dir);
    // `SurfaceScatter::sample` in importance mode: the weight times the adjoint correction.
    let w = next
        .weight
        .scale(adjoint_correction(cos_o, (next.local_z, next.gi)));
    scatter::<N, NORMALS>(
        v,
        cos_o,
        &next,
        w,
        on & next.ok & w.is_finite(),
        slots,
        ctx,
        out,
    )
}
