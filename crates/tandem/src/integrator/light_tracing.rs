//! Light tracing (`lt`): paths start on the lights and every vertex is connected to the camera.
//!
//! Estimator (Veach 1997, §10.2; pbrt-v4's `t = 1` strategy of BDPT): a light path
//! `y₀ y₁ … y_k` is sampled from an emitter chosen by power ([`LightSet::sample_emission`]) and
//! continued by importance-mode BSDF sampling ([`TransportMode::Importance`], which applies
//! Veach's adjoint correction for shading normals). Each vertex `y_i` whose BSDF is not a pure
//! delta is joined to the lens ([`FilmRays::sample_incident`](crate::scene::FilmRays::sample_incident)), and the contribution
//! `β_i · f(y_{i−1} → y_i → lens) |cos| · W_e / p_σ(lens)` is splatted where that ray lands on
//! the film, if the connecting shadow ray is unoccluded. `y₀` itself is joined to the lens too
//! (emitters seen directly), with its emitted radiance in place of the BSDF. Path length counts
//! segments, the connection included, so `max_depth` means what it means for the path tracer.
//!
//! Splats are normalised per light path: the film multiplies their sum by
//! `width · height / light paths` ([`crate::film`]), which with the camera's importance
//! normalised over the whole film makes `lt` and `pt` converge to the same image.
//!
//! Lights at infinity cannot be seen directly by a light path (a pinhole is never hit, and a
//! ray towards it from the disk they emit from has probability zero). So where the scene has
//! one, each light path also traces the camera ray of its (pixel, sample) — the same ray the
//! path tracer starts with — and records what it sees of the lights at infinity as a pixel
//! sample: the only strategy that renders them, so it needs no MIS weight.
//!
//! # The wave
//!
//! A [`LightWave`] holds a fixed number of path slots. Each step receives the batch it
//! submitted last time (one extension ray per path, the camera connections of the vertices it
//! shaded, and the camera rays of new paths) and, per slot, shades the hit, pushes the
//! connection and the next ray, or ends the path and starts the source's next sample in the
//! slot. Per-path state is fixed (no vertex storage); the splat of a connection waits in the
//! wave until its shadow ray is answered.

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use glam::{Vec2, Vec3};

use super::context::RenderContext;
use super::driver::{SampleSource, WorkerStats};
use crate::bsdf::TransportMode;
use crate::film::FilmWriter;
use crate::geometry::spawn::{offset_ray_origin, spawn_ray};
use crate::geometry::{Hit, Ray};
use crate::light::LightSet;
use crate::rng::{EyeDims, LightDims, SampleKey};
use crate::tracer::RayBatch;

/// A closest-hit ray in the batch that is the camera ray of a slot's sample, not its light
/// path's extension ray (high bit of the ray's tag).
const CAMERA_RAY: u32 = 1 << 31;

/// One light path in flight.
#[derive(Clone, Copy, Debug)]
struct LightPath {
    /// Key of the light subpath's random numbers.
    key: SampleKey,
    /// Pixel and sample index the path was started for (its camera ray's pixel).
    pixel: u32,
    /// Emitted radiance over the densities of the emission: `L_e |cos θ| / (P(light) p_A p_σ)`.
    power: Vec3,
    /// Product of the BSDF weights so far (starts at one; Russian roulette acts on it, as on the
    /// path tracer's throughput).
    throughput: Vec3,
    /// Segments traced, including the one in flight (the emitted ray is segment 1).
    depth: u32,
    /// Whether the slot holds a path.
    live: bool,
    /// Rays of this path in flight: extension ray and camera ray.
    in_flight: u8,
}

impl LightPath {
    const EMPTY: LightPath = LightPath {
        key: SampleKey(0),
        pixel: 0,
        power: Vec3::ZERO,
        throughput: Vec3::ZERO,
        depth: 0,
        live: false,
        in_flight: 0,
    };
}

/// A contribution waiting for the answer of its shadow ray to the lens.
#[derive(Clone, Copy, Debug)]
struct Splat {
    /// Where on the film, pixels.
    raster: Vec2,
    /// The contribution.
    value: Vec3,
}

/// A wave of light paths.
pub struct LightWave {
    paths: Vec<LightPath>,
    /// For each closest-hit ray of the batch in flight: its slot, with [`CAMERA_RAY`] set for a
    /// camera ray.
    ray_slot: Vec<u32>,
    /// For each shadow ray of the batch in flight: the splat it decides.
    splats: Vec<Splat>,
    /// The same for the batch being built.
    next_ray_slot: Vec<u32>,
    next_splats: Vec<Splat>,
    spare: RayBatch,
}

/// Where one step's results go.
struct Out<'s, 'a, 'f> {
    source: &'s mut SampleSource<'a>,
    batch: &'s mut RayBatch,
    ray_slot: &'s mut Vec<u32>,
    splats: &'s mut Vec<Splat>,
    film: &'s mut FilmWriter<'f>,
    stats: &'s mut WorkerStats,
    /// Light paths finished in this step.
    finished: u64,
}

impl LightWave {
    /// An empty wave of `capacity` light paths.
    pub fn new(capacity: usize) -> Self {
        LightWave {
            paths: vec![LightPath::EMPTY; capacity.max(1)],
            ray_slot: Vec::new(),
            splats: Vec::new(),
            next_ray_slot: Vec::new(),
            next_splats: Vec::new(),
            spare: RayBatch::default(),
        }
    }

    /// Fills the wave with light paths and returns the first batch (empty when the source is
    /// exhausted).
    pub fn start(
        &mut self,
        ctx: &RenderContext,
        source: &mut SampleSource,
        film: &mut FilmWriter,
        stats: &mut WorkerStats,
    ) -> RayBatch {
        let mut batch = self.begin_batch();
        let mut out = Out {
            source,
            batch: &mut batch,
            ray_slot: &mut self.next_ray_slot,
            splats: &mut self.next_splats,
            film,
            stats,
            finished: 0,
        };
        for slot in 0..self.paths.len() {
            self.paths[slot] = LightPath::EMPTY;
            start_path(&mut self.paths, slot, ctx, &mut out);
        }
        out.commit();
        self.end_batch();
        batch
    }

    /// An empty batch to build the next step's rays in, with empty slot and splat lists.
    fn begin_batch(&mut self) -> RayBatch {
        let mut batch = std::mem::take(&mut self.spare);
        batch.clear();
        self.next_ray_slot.clear();
        self.next_splats.clear();
        batch
    }

    /// The lists built with the batch become those of the batch in flight.
    fn end_batch(&mut self) {
        std::mem::swap(&mut self.ray_slot, &mut self.next_ray_slot);
        std::mem::swap(&mut self.splats, &mut self.next_splats);
    }

    /// Whether the wave has no path left.
    pub fn is_empty(&self) -> bool {
        self.paths.iter().all(|p| !p.live)
    }

    /// Splats the answered connections of the traced `batch`, shades its hits, ends and
    /// starts paths, and returns the next batch.
    pub fn advance(
        &mut self,
        ctx: &RenderContext,
        batch: RayBatch,
        source: &mut SampleSource,
        film: &mut FilmWriter,
        stats: &mut WorkerStats,
    ) -> RayBatch {
        debug_assert_eq!(batch.shadow.len(), self.splats.len());
        debug_assert_eq!(batch.closest.len(), self.ray_slot.len());
        for (s, &occluded) in self.splats.iter().zip(&batch.occluded) {
            if occluded == 0 {
                stats.record_splat(film, s.raster, s.value);
            }
        }
        let mut next = self.begin_batch();
        let mut out = Out {
            source,
            batch: &mut next,
            ray_slot: &mut self.next_ray_slot,
            splats: &mut self.next_splats,
            film,
            stats,
            finished: 0,
        };
        // Camera rays first: they only record a pixel sample, and their slot may end below.
        for (j, &tag) in self.ray_slot.iter().enumerate() {
            if tag & CAMERA_RAY != 0 {
                let slot = (tag & !CAMERA_RAY) as usize;
                camera_ray_answered(
                    &mut self.paths[slot],
                    &batch.closest[j],
                    &batch.hits[j],
                    ctx,
                    &mut out,
                );
                end_path(&mut self.paths, slot, ctx, &mut out);
            }
        }
        for (j, &tag) in self.ray_slot.iter().enumerate() {
            if tag & CAMERA_RAY == 0 {
                let slot = tag as usize;
                self.paths[slot].in_flight -= 1;
                let dir = Vec3::from(batch.closest[j].dir);
                if !shade_vertex(
                    &mut self.paths[slot],
                    slot,
                    dir,
                    &batch.hits[j],
                    ctx,
                    &mut out,
                ) {
                    end_path(&mut self.paths, slot, ctx, &mut out);
                }
            }
        }
        out.commit();
        self.end_batch();
        self.spare = batch;
        next
    }
}

impl Out<'_, '_, '_> {
    /// Counts one light path as finished (for the film at [`Out::commit`], and for progress).
    #[inline]
    fn path_done(&mut self) {
        self.finished += 1;
        self.stats.samples += 1;
        self.source.sample_done();
    }

    /// Counts the light paths finished in this step on the film.
    fn commit(&mut self) {
        if self.finished > 0 {
            self.film.add_light_paths(self.finished);
            self.finished = 0;
        }
    }

    /// Queues a shadow ray to the lens deciding splat `s`.
    #[inline]
    fn connect(&mut self, ray: Ray, s: Splat) {
        self.batch.shadow.push(ray);
        self.splats.push(s);
    }

    /// Queues the closest-hit ray `ray` of slot `slot` (`CAMERA_RAY` or 0 in `flag`).
    #[inline]
    fn trace(&mut self, ray: Ray, slot: usize, flag: u32) {
        self.batch.closest.push(ray);
        self.ray_slot.push(slot as u32 | flag);
    }
}

/// The shadow ray from surface point `p` (error bound `p_error`, geometric normal `ng`) to the
/// lens point `lens`, stopping just short of it.
#[inline]
pub(super) fn ray_to_lens(p: Vec3, p_error: Vec3, ng: Vec3, lens: Vec3) -> Ray {
    let o = offset_ray_origin(p, p_error, ng, lens - p);
    Ray::new(o, lens - o, 0.0, 1.0 - 1e-4)
}

/// Ends the path in `slot` once nothing of it is in flight: counts it and starts the source's
/// next sample there.
fn end_path(paths: &mut [LightPath], slot: usize, ctx: &RenderContext, out: &mut Out) {
    let p = &mut paths[slot];
    if !p.live || p.in_flight > 0 {
        return;
    }
    p.live = false;
    out.path_done();
    start_path(paths, slot, ctx, out);
}

/// Starts light paths in `slot` from the source's next samples until one has a ray in flight or
/// the source runs out. A path whose emission fails (no light, a sample of zero density) ends
/// at once, counted: it is a light path that contributed nothing.
fn start_path(paths: &mut [LightPath], slot: usize, ctx: &RenderContext, out: &mut Out) {
    loop {
        let Some((pixel, sample)) = out.source.next_sample() else {
            paths[slot] = LightPath::EMPTY;
            return;
        };
        let settings = ctx.settings;
        let p = &mut paths[slot];
        *p = LightPath {
            key: SampleKey::light(settings.seed, pixel, sample),
            pixel,
            power: Vec3::ZERO,
            throughput: Vec3::ONE,
            depth: 0,
            live: true,
            in_flight: 0,
        };
        let lights = &ctx.scene.lights;
        if lights.infinite_lights().next().is_some() {
            let eye = SampleKey::new(settings.seed, pixel, sample);
            let (x, y) = (pixel % settings.width, pixel / settings.width);
            let j = eye.uniform2(EyeDims::PIXEL_JITTER);
            let u_lens = SampleKey::lens(settings.seed, pixel, sample).uniform2(EyeDims::LENS);
            let ray = ctx
                .camera
                .generate_through_lens(x as f32 + j.x, y as f32 + j.y, u_lens);
            out.trace(ray, slot, CAMERA_RAY);
            p.in_flight += 1;
        }
        emit(p, slot, lights, ctx, out);
        if p.in_flight > 0 {
            return;
        }
        p.live = false;
        out.path_done();
    }
}

/// Samples the emission of path `p`: joins the point on a surface emitter to the lens and
/// queues the emitted ray.
fn emit(p: &mut LightPath, slot: usize, lights: &LightSet, ctx: &RenderContext, out: &mut Out) {
    let max_depth = ctx.settings.max_depth;
    let Some((k, pick)) = lights.choose(p.key.uniform(LightDims::EMITTER_CHOICE)) else {
        return;
    };
    let light = &lights.lights()[k];
    let Some(e) = light.sample_le(
        p.key.uniform2(LightDims::EMITTER_POINT),
        p.key.uniform2(LightDims::EMITTER_DIRECTION),
    ) else {
        return;
    };
    // The emitter seen directly: one segment. (A light at infinity emits from a disk that is
    // no surface; the camera sees it through the camera ray instead.)
    if !light.is_infinite() {
        if let Some(cs) = ctx
            .camera
            .sample_incident(e.p, p.key.uniform2(LightDims::EMITTER_LENS))
        {
            let cos_l = e.n.dot(cs.wi);
            let den = pick * e.pdf_position * cs.pdf_solid_angle;
            if cos_l > 0.0 && den > 0.0 && max_depth >= 1 {
                let value = e.radiance * (cos_l * cs.importance / den);
                if value != Vec3::ZERO {
                    out.connect(
                        ray_to_lens(e.p, e.p_error, e.n, cs.lens),
                        Splat {
                            raster: cs.raster,
                            value,
                        },
                    );
                }
            }
        }
    }
    // The vertices the emitted ray reaches join the lens with a second segment.
    if max_depth < 2 {
        return;
    }
    let dir = Vec3::from(e.ray.dir);
    let den = pick * e.pdf_position * e.pdf_direction;
    if !(den > 0.0) {
        return;
    }
    p.power = e.radiance * (e.n.dot(dir).abs() / den);
    if !p.power.is_finite() || p.power == Vec3::ZERO {
        return;
    }
    p.depth = 1;
    out.trace(e.ray, slot, 0);
    p.in_flight += 1;
}

/// A camera ray of slot `p` has been answered: what it sees of the lights at infinity is a
/// pixel sample.
fn camera_ray_answered(
    p: &mut LightPath,
    ray: &Ray,
    hit: &Hit,
    ctx: &RenderContext,
    out: &mut Out,
) {
    p.in_flight -= 1;
    let mut l = Vec3::ZERO;
    if !hit.is_hit() {
        let dir = Vec3::from(ray.dir);
        for (radiance, _) in ctx.scene.lights.escaped(None, dir) {
            l += radiance;
        }
    }
    if l.is_finite() {
        out.film.add_sample(p.pixel, l);
    } else {
        out.stats.nonfinite += 1;
    }
}

/// Shades the vertex where path `p`'s ray along `dir` ended: joins it to the lens and queues the
/// next ray. Whether the path goes on.
fn shade_vertex(
    p: &mut LightPath,
    slot: usize,
    dir: Vec3,
    hit: &Hit,
    ctx: &RenderContext,
    out: &mut Out,
) -> bool {
    if !hit.is_hit() {
        return false;
    }
    let scene = ctx.scene;
    let settings = ctx.settings;
    let sp = scene.surface(hit);
    let wo = -dir;
    let beta = p.power * p.throughput;
    let dims = LightDims::vertex(p.depth);
    // The connection adds one segment.
    if p.depth < settings.max_depth && !sp.scatter.bsdf.is_delta() {
        if let Some(cs) = ctx
            .camera
            .sample_incident(sp.p, p.key.uniform2(dims.lens_point()))
        {
            let f = sp.scatter.eval_cos(wo, cs.wi, TransportMode::Importance);
            if f != Vec3::ZERO && cs.pdf_solid_angle > 0.0 {
                let value = beta * f * (cs.importance / cs.pdf_solid_angle);
                if value != Vec3::ZERO {
                    out.connect(
                        ray_to_lens(sp.p, sp.p_error, sp.ng, cs.lens),
                        Splat {
                            raster: cs.raster,
                            value,
                        },
                    );
                }
            }
        }
    }
    // The next vertex would join the lens with one more segment.
    if p.depth + 1 >= settings.max_depth {
        return false;
    }
    let Some((wi, weight, _)) = sp.scatter.sample(
        wo,
        p.key.uniform(dims.bsdf_lobe()),
        p.key.uniform2(dims.bsdf_direction()),
        TransportMode::Importance,
    ) else {
        return false;
    };
    let mut throughput = p.throughput * weight;
    if let Some(rr) = settings.rr_depth {
        if p.depth >= rr {
            let q = throughput.max_element().min(0.95);
            if !(p.key.uniform(dims.roulette()) < q) {
                return false;
            }
            throughput /= q;
        }
    }
    if throughput == Vec3::ZERO || !throughput.is_finite() {
        return false;
    }
    p.throughput = throughput;
    p.depth += 1;
    out.trace(spawn_ray(sp.p, sp.p_error, sp.ng, wi), slot, 0);
    p.in_flight += 1;
    true
}
