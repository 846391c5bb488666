//! Bidirectional path tracing (`bdpt`): a light subpath and an eye subpath per sample, joined
//! by every (s, t) strategy, weighted by Veach's power heuristic.
//!
//! Estimator (Veach 1997, ch. 10). Each (pixel, sample) work item traces a light subpath
//! `y₀ … y_{s−1}` from an emitter chosen by power (its random numbers keyed by
//! [`SampleKey::light`], as light tracing's) and then an eye subpath `z₀ … z_{t−1}` from the
//! lens (keyed as the path tracer's camera sample, so `z` is the path tracer's path). The
//! strategies:
//!
//! - `s = 0`: the eye subpath hits an emitter, or escapes to a light at infinity;
//! - `s = 1`: next-event estimation at each non-delta eye vertex (a fresh light sample, as the
//!   path tracer takes);
//! - `s ≥ 2, t ≥ 2`: each non-delta eye vertex joined to each stored non-delta light vertex
//!   by a shadow ray;
//! - `t = 1`: each non-delta light vertex joined to the lens and splatted, as light tracing
//!   does.
//!
//! `s = 1, t = 1` (a point on an emitter joined to the lens) is left out, so an emitter seen
//! directly is weighted 1 (as a light at infinity seen directly must be: no light path reaches
//! it). Path length counts segments (`s + t − 1`), so `max_depth` means what it means for the
//! path tracer, and the techniques converge to the same image.
//!
//! # MIS with fixed state per vertex
//!
//! The power-heuristic weight of every strategy is computed in constant time from two running
//! quantities per subpath vertex, `dVCM` and `dVC` (Georgiev, Křivánek, Davidovič, Slusallek,
//! "Light transport simulation with vertex connection and merging", 2012, and its technical
//! report "Implementing Vertex Connection and Merging", with merging switched off; the
//! quantities are kept already squared, `Mis(x) = x²`). Each is a sum over the strategies
//! that sample more of the path from the other side, divided by the density of the current
//! strategy, and is carried forward by a recurrence at each sampled direction and each hit.
//! Densities of positions are per unit area (geometric cosines); a light at infinity's
//! positions are directions (per unit solid angle), and its first segment has no distance
//! term. A delta lobe sets `dVCM` to zero (no strategy can join at it) and scales `dVC` by the
//! cosine only (its forward and reverse probabilities are equal). Russian roulette is left out
//! of the weights, which stay a partition of unity, so the estimator is unbiased.
//!
//! The light subpath uses importance-mode BSDFs ([`TransportMode::Importance`]: Veach's adjoint
//! correction for shading normals), the eye subpath radiance mode.
//!
//! # The wave
//!
//! A [`BdptWave`] holds a fixed number of slots, each running one work item in two phases: the
//! light phase traces the light subpath (storing its non-delta vertices in the slot's fixed
//! vertex store, `max_depth − 1` entries, and sending each one's camera connection), then the
//! eye phase traces the eye subpath, and at each eye vertex queues the light sample and the
//! connections to every stored light vertex together, so one step's connection rays leave in
//! one shadow batch. A contribution waits in the wave until its shadow ray is answered: to the
//! film as a splat (`t = 1`) or to the slot's pixel sum; a slot whose eye subpath ended waits
//! for its last answers before its sample goes to the film and the slot takes the next one.
//!
//! With the lane kernels on ([`Shading::lane_kernels`], the default) each step's hits on
//! Lambertian surfaces are shaded `N` at a time, light vertices and eye vertices apart
//! (`bdpt::lanes`): arrival, light sampling, the lens connection, the connections between
//! Lambertian vertices (in lanes of vertex pairs) and the next direction, with the same
//! floating-point operations as the generic per-slot code, so the image is the same bit for
//! bit. Other vertices (mirror, glass, gloss), misses, and the first hit of a light subpath from
//! a light at infinity take the generic code.
//!
//! # Combinatorial BDPT
//!
//! The same wave runs the two stages of `cbdpt` (`Stage`; the driver sequences them per
//! sample index): `Stage::PoolLight` traces the light subpaths of a sample index's pool
//! (joined to the lens, stored in the worker's buffer), `Stage::PoolEye` the eye subpaths,
//! joining each non-delta eye vertex to the vertices of `connections` light subpaths picked
//! uniformly from the pool. The MIS weights count the strategies' samples per eye sample
//! (`Counts`: `connections` for the vertex connections, pool size over pixel count for the
//! lens connections), put into the recursive `dVCM` as VCM puts its merging factor there; the
//! derivation is in `docs/design.md`.

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::sync::atomic::{AtomicU64, Ordering};

use glam::{Vec2, Vec3};

mod lanes;

use super::context::RenderContext;
use super::driver::{record_sample, SampleSource, WorkerStats};
use super::light_tracing::ray_to_lens;
use super::path::{self, Shading};
use crate::bsdf::TransportMode;
use crate::film::FilmWriter;
use crate::geometry::spawn::{spawn_ray, spawn_ray_to};
use crate::geometry::{Hit, Ray};
use crate::interaction::SurfacePoint;
use crate::isa::{self, Isa};
use crate::light::{LightContext, LightPoint};
use crate::rng::{EyeDims, LightDims, SampleKey};
use crate::scene::IntegratorKind;
use crate::tracer::RayBatch;

/// The vertex stores of a wave take at most about this many bytes (a wave with a long depth
/// limit gets fewer slots), so that a slot's light vertices are still in cache when its eye
/// subpath reads them: at 4096 slots of 7 vertices (10 MB for two waves) a fifth of the
/// shading time went to the misses of those reads; 1 MiB per wave was 13 % faster on
/// CornellBox-Sphere (one thread, AMD EPYC).
const VERTEX_BUDGET: usize = 1 << 20;

/// A wave keeps at least this many slots, whatever the depth limit, so that its batches stay
/// large enough for a GPU.
const MIN_SLOTS: usize = 256;

/// Whether the render is two-way path tracing: only the strategies where one subpath has one
/// vertex (`s ≤ 1` or `t = 1`).
#[inline(always)]
fn two_way(ctx: &RenderContext) -> bool {
    ctx.settings.integrator == IntegratorKind::TwoWay
}

/// The `dVCM` term of a subpath at `path`'s current vertex in a weight or a recurrence: the
/// strategy that splits the path there. Two-way path tracing has it only at each subpath's
/// first vertex (where it is light sampling's or the lens connection's strategy).
#[inline(always)]
fn split_term(path: &Subpath, ctx: &RenderContext) -> f32 {
    if two_way(ctx) && path.depth > 1 {
        0.0
    } else {
        path.d_vcm
    }
}

/// The power heuristic's `Mis(x) = x²`.
#[inline(always)]
fn mis(x: f32) -> f32 {
    x * x
}

/// `1 / (1 + others)`: the weight of a strategy given the sum of the others' squared density
/// ratios; zero where that sum is not finite.
#[inline(always)]
fn weight(others: f32) -> f32 {
    let w = 1.0 / (1.0 + others);
    if w.is_finite() {
        w
    } else {
        0.0
    }
}

/// A strategy's vertex count as [`Connection`] stores it (paths have at most `MAX_DEPTH`
/// (1,024) segments, so it always fits).
#[inline(always)]
fn strategy_count(vertices: u32) -> u16 {
    vertices.min(u16::MAX as u32) as u16
}

/// What a slot is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// No work.
    Empty,
    /// Tracing its light subpath.
    Light,
    /// Tracing its eye subpath.
    Eye,
    /// The eye subpath ended; waiting for the answers of its last connections.
    Draining,
}

/// The subpath a slot is extending, with its MIS state.
#[derive(Clone, Copy, Debug)]
struct Subpath {
    /// Throughput: for a light subpath the emitted radiance over the densities of the emission
    /// times the BSDF weights, for an eye subpath the BSDF weights.
    beta: Vec3,
    /// The BSDF weights alone, which Russian roulette acts on (as for the path tracer).
    rr: Vec3,
    /// Georgiev's `dVCM` and `dVC`, squared, for the vertex the ray in flight will reach.
    d_vcm: f32,
    d_vc: f32,
    /// Segments traced, including the one in flight.
    depth: u32,
    /// Where the ray in flight left from (a surface point, a lens point, a disk point).
    from: Vec3,
    /// The shading normal there (zero off surfaces): lights at infinity may sample by it.
    from_n: Vec3,
    /// Whether the ray in flight is the first of a light subpath from a light at infinity
    /// (whose hit has no distance term).
    from_infinity: bool,
    /// The light a light subpath left (index into the light set).
    light: u32,
}

impl Subpath {
    const EMPTY: Subpath = Subpath {
        beta: Vec3::ZERO,
        rr: Vec3::ZERO,
        d_vcm: 0.0,
        d_vc: 0.0,
        depth: 0,
        from: Vec3::ZERO,
        from_n: Vec3::ZERO,
        from_infinity: false,
        light: 0,
    };
}

/// One work item in flight.
#[derive(Clone, Copy, Debug)]
struct Slot {
    phase: Phase,
    pixel: u32,
    sample: u32,
    /// The subpath being extended.
    path: Subpath,
    /// The pixel sample so far (every strategy but `t = 1`).
    radiance: Vec3,
    /// Light vertices stored.
    vertices: u32,
    /// Connections to the pixel sum in flight.
    pending: u32,
    /// Whether the work item traces a light subpath ([`traces_light_path`]; only for
    /// [`Stage::Full`]).
    light_path: bool,
}

impl Slot {
    const EMPTY: Slot = Slot {
        phase: Phase::Empty,
        pixel: 0,
        sample: 0,
        path: Subpath::EMPTY,
        radiance: Vec3::ZERO,
        vertices: 0,
        pending: 0,
        light_path: false,
    };
}

/// A stored vertex of a light subpath (non-delta, at a surface).
#[derive(Clone, Copy, Debug)]
pub(super) struct LightVertex {
    sp: SurfacePoint,
    /// Unit direction towards the previous vertex of the light subpath.
    wo: Vec3,
    /// Throughput of the light subpath up to this vertex.
    beta: Vec3,
    /// `dVCM` and `dVC` at this vertex, squared.
    d_vcm: f32,
    d_vc: f32,
    /// Segments from the light.
    depth: u32,
}

/// Where the contribution of a shadow ray goes.
const SPLAT: u32 = u32::MAX;

/// A contribution waiting for the answer of its shadow ray.
#[derive(Clone, Copy, Debug)]
struct Connection {
    value: Vec3,
    /// Film position of a splat.
    raster: Vec2,
    /// The slot whose pixel sum it adds to, or [`SPLAT`].
    slot: u32,
    /// Its MIS weight and strategy (light and eye subpath vertices), for the strategy images.
    w: f32,
    s: u16,
    t: u16,
}

/// What a wave's slots do with their work items: every strategy of `bdpt` or `twoway`
/// ([`Stage::Full`]), or one of the two stages of combinatorial BDPT.
pub(super) enum Stage<'p> {
    /// Each work item is a light subpath and an eye subpath joined to each other (`bdpt`,
    /// `twoway`).
    Full,
    /// Each work item (pixel index = path index in the pool) is a light subpath of the pool:
    /// its vertices go to the sink, its lens connections to the film.
    PoolLight(PoolSink<'p>),
    /// Each work item is an eye subpath joined to light subpaths of the pool.
    PoolEye(&'p PoolView<'p>),
}

/// Where a worker writes the light subpaths of the pool it traces.
pub(super) struct PoolSink<'p> {
    /// The worker's own vertex buffer (emptied at the start of each pool).
    pub buf: &'p mut Vec<LightVertex>,
    /// Per path of the pool: where its vertices lie ([`pack_pool_entry`]).
    pub index: &'p [AtomicU64],
    /// The worker's number (its buffer's place among the pool's buffers).
    pub worker: u32,
}

/// The light subpaths of a finished pool, read by every worker's eye subpaths.
pub(super) struct PoolView<'p> {
    /// Every worker's vertex buffer.
    pub bufs: Vec<&'p [LightVertex]>,
    /// Per path of the pool: where its vertices lie ([`pack_pool_entry`]).
    pub index: &'p [AtomicU64],
}

/// The index entry of a pooled light subpath: `count` vertices from `offset` in worker
/// `worker`'s buffer (10, 44 and 10 bits: at most 1024 workers, and `count` ≤ `max_depth − 1`
/// ≤ 1023).
fn pack_pool_entry(worker: u32, offset: usize, count: u32) -> u64 {
    ((worker as u64) << 54) | ((offset as u64) << 10) | count as u64
}

impl PoolView<'_> {
    /// The stored vertices of pool path `j`, in order of depth.
    #[inline]
    fn path(&self, j: usize) -> &[LightVertex] {
        let e = self.index[j].load(Ordering::Relaxed);
        let worker = (e >> 54) as usize;
        let offset = ((e >> 10) & ((1 << 44) - 1)) as usize;
        let count = (e & 1023) as usize;
        &self.bufs[worker][offset..offset + count]
    }
}

/// The sample counts of the strategy classes relative to the path tracer's (one per eye
/// sample), as the MIS weights of combinatorial BDPT need them: `connections` for `s ≥ 2,
/// t ≥ 2`, `lens` (light subpaths per eye sample of a pixel) for `t = 1`; both 1 for `bdpt`
/// and `twoway`, where multiplying and dividing by them changes no bit.
#[derive(Clone, Copy, Debug)]
struct Counts {
    connections: f32,
    lens: f32,
}

/// Whether the work item of `pixel` (of any sample index) in a `bdpt` or `twoway` render
/// traces a light subpath: always for `bdpt`; for `twoway`, the pixels `p` where
/// `⌊(p + 1)·L/N⌋ > ⌊p·L/N⌋` (`L` = [`RenderSettings::two_way_light_paths`](crate::scene::RenderSettings::two_way_light_paths),
/// `N` pixels): exactly `L` per sample index, spread evenly over the image so that every tile
/// traces its share. (Which pixels does not matter otherwise: a light subpath is keyed by its
/// work item and splats anywhere.)
#[inline]
fn traces_light_path(ctx: &RenderContext, pixel: u32) -> bool {
    let s = ctx.settings;
    !two_way(ctx) || selected(pixel, s.two_way_light_paths(), s.pixels())
}

/// Whether pixel `p` of `n` is one of the `l` that `⌊(p + 1)·l/n⌋ > ⌊p·l/n⌋` picks (all of
/// them when `l ≥ n`).
#[inline(always)]
fn selected(p: u32, l: u64, n: u64) -> bool {
    let p = p as u64;
    l >= n || (p + 1) * l / n > p * l / n
}

impl Counts {
    fn of(ctx: &RenderContext) -> Counts {
        let s = ctx.settings;
        if two_way(ctx) {
            // `L` light subpaths per sample index: `L / N` per eye sample of a pixel (one where
            // every work item traces one, which changes no bit).
            return Counts {
                connections: 1.0,
                lens: (s.two_way_light_paths() as f64 / s.pixels() as f64) as f32,
            };
        }
        if s.integrator == IntegratorKind::Combinatorial {
            let pixels = s.width as u64 * s.height as u64;
            Counts {
                connections: s.connections as f32,
                lens: (s.pool_paths() as f64 / pixels as f64) as f32,
            }
        } else {
            Counts {
                connections: 1.0,
                lens: 1.0,
            }
        }
    }
}

/// A wave of bidirectional samples.
pub struct BdptWave {
    /// Lanes of the eye-vertex lane kernel (8 or 16).
    lanes: usize,
    slots: Vec<Slot>,
    /// `capacity` vertices per slot.
    vertices: Vec<LightVertex>,
    capacity: usize,
    /// For each closest-hit ray of the batch in flight: its slot.
    ray_slot: Vec<u32>,
    /// For each shadow ray of the batch in flight: the contribution it decides.
    connections: Vec<Connection>,
    next_ray_slot: Vec<u32>,
    next_connections: Vec<Connection>,
    spare: RayBatch,
}

/// Where one step's results go.
struct Out<'s, 'a, 'f, 'p> {
    stage: &'s mut Stage<'p>,
    counts: Counts,
    source: &'s mut SampleSource<'a>,
    batch: &'s mut RayBatch,
    ray_slot: &'s mut Vec<u32>,
    connections: &'s mut Vec<Connection>,
    film: &'s mut FilmWriter<'f>,
    stats: &'s mut WorkerStats,
    /// Light paths (work items) finished in this step.
    finished: u64,
}

impl Out<'_, '_, '_, '_> {
    #[inline]
    fn trace(&mut self, ray: Ray, slot: usize) {
        self.batch.closest.push(ray);
        self.ray_slot.push(slot as u32);
    }

    #[inline]
    fn connect(&mut self, ray: Ray, c: Connection) {
        self.batch.shadow.push(ray);
        self.connections.push(c);
    }

    fn commit(&mut self) {
        if self.finished > 0 {
            self.film.add_light_paths(self.finished);
            self.finished = 0;
        }
    }
}

impl BdptWave {
    /// An empty wave of up to `capacity` samples for renders with depth limit `max_depth`
    /// (fewer where the vertex stores would pass their budget).
    ///
    /// For two-way path tracing (`two_way`) the slots store no light vertices, so the state per
    /// sample is fixed whatever the depth limit.
    ///
    /// The eye-vertex lane kernel is sixteen lanes wide for [`Isa::Avx512`] where the processor
    /// has it, eight otherwise ([`path::lanes`]).
    pub fn new(capacity: usize, max_depth: u32, two_way: bool, isa: Isa) -> Self {
        let per_slot = if two_way {
            0
        } else {
            (max_depth.max(2) - 1) as usize
        };
        let bytes = (per_slot * std::mem::size_of::<LightVertex>()).max(1);
        let slots = capacity.clamp(1, (VERTEX_BUDGET / bytes).max(MIN_SLOTS));
        let empty = LightVertex {
            sp: SurfacePoint {
                p: Vec3::ZERO,
                p_error: Vec3::ZERO,
                ng: Vec3::Z,
                scatter: crate::bsdf::SurfaceScatter::geometric(
                    crate::bsdf::Bsdf::lambertian(Vec3::ZERO),
                    Vec3::Z,
                ),
                emission: Vec3::ZERO,
            },
            wo: Vec3::Z,
            beta: Vec3::ZERO,
            d_vcm: 0.0,
            d_vc: 0.0,
            depth: 0,
        };
        BdptWave {
            lanes: path::lanes(isa),
            slots: vec![Slot::EMPTY; slots],
            vertices: vec![empty; slots * per_slot],
            capacity: per_slot,
            ray_slot: Vec::new(),
            connections: Vec::new(),
            next_ray_slot: Vec::new(),
            next_connections: Vec::new(),
            spare: RayBatch::default(),
        }
    }

    /// Fills the wave and returns the first batch (empty when the source is exhausted).
    pub(super) fn start(
        &mut self,
        ctx: &RenderContext,
        stage: &mut Stage,
        source: &mut SampleSource,
        film: &mut FilmWriter,
        stats: &mut WorkerStats,
    ) -> RayBatch {
        let mut batch = self.begin_batch();
        let cap = self.capacity;
        let mut out = Out {
            stage,
            counts: Counts::of(ctx),
            source,
            batch: &mut batch,
            ray_slot: &mut self.next_ray_slot,
            connections: &mut self.next_connections,
            film,
            stats,
            finished: 0,
        };
        for slot in 0..self.slots.len() {
            self.slots[slot] = Slot::EMPTY;
            let store = &mut self.vertices[slot * cap..(slot + 1) * cap];
            start_sample(&mut self.slots[slot], store, slot, ctx, &mut out);
        }
        out.commit();
        self.end_batch();
        batch
    }

    fn begin_batch(&mut self) -> RayBatch {
        let mut batch = std::mem::take(&mut self.spare);
        batch.clear();
        self.next_ray_slot.clear();
        self.next_connections.clear();
        batch
    }

    fn end_batch(&mut self) {
        std::mem::swap(&mut self.ray_slot, &mut self.next_ray_slot);
        std::mem::swap(&mut self.connections, &mut self.next_connections);
    }

    /// Whether the wave has no work left.
    pub fn is_empty(&self) -> bool {
        self.slots.iter().all(|s| s.phase == Phase::Empty)
    }

    /// Applies the answered connections of the traced `batch`, shades its hits, ends and
    /// starts samples, and returns the next batch. With `shading.lane_kernels` the eye
    /// vertices on Lambertian surfaces are shaded [`BdptWave::lanes`] at a time (the same
    /// image).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn advance(
        &mut self,
        ctx: &RenderContext,
        shading: Shading,
        stage: &mut Stage,
        batch: RayBatch,
        source: &mut SampleSource,
        film: &mut FilmWriter,
        stats: &mut WorkerStats,
    ) -> RayBatch {
        let args = (ctx, shading, stage, batch, source, film, stats);
        match self.lanes {
            // SAFETY: sixteen lanes are chosen only where the processor has AVX-512
            // (`path::lanes`).
            16 => unsafe { advance_avx512::<16>(self, args) },
            // SAFETY: the AVX2 copy runs only where the processor has AVX2 and FMA.
            #[cfg(target_arch = "x86_64")]
            _ if !cfg!(target_feature = "avx2") && isa::avx2_fma() => unsafe {
                advance_avx2::<8>(self, args)
            },
            _ => self.advance_lanes::<8>(args),
        }
    }

    /// Lanes per group of the eye-vertex lane kernel.
    pub fn lanes(&self) -> usize {
        self.lanes
    }

    /// [`BdptWave::advance`] with the lane kernel `N` lanes wide.
    #[inline(always)]
    fn advance_lanes<const N: usize>(&mut self, args: AdvanceArgs) -> RayBatch {
        let (ctx, shading, stage, batch, source, film, stats) = args;
        debug_assert_eq!(batch.shadow.len(), self.connections.len());
        debug_assert_eq!(batch.closest.len(), self.ray_slot.len());
        let mut next = self.begin_batch();
        let mut out = Out {
            stage,
            counts: Counts::of(ctx),
            source,
            batch: &mut next,
            ray_slot: &mut self.next_ray_slot,
            connections: &mut self.next_connections,
            film,
            stats,
            finished: 0,
        };
        let cap = self.capacity;
        let (mut light_rays, mut eye_rays) = ([0u32; N], [0u32; N]);
        let (mut light_queued, mut eye_queued) = (0, 0);
        for (c, &occluded) in self.connections.iter().zip(&batch.occluded) {
            if c.slot == SPLAT {
                if occluded == 0 {
                    out.stats.record_splat(out.film, c.raster, c.value);
                    if let Some(si) = ctx.strategies {
                        si.add(c.s.into(), c.t.into(), c.raster, c.value, c.w);
                    }
                }
                continue;
            }
            let slot = c.slot as usize;
            let s = &mut self.slots[slot];
            if occluded == 0 {
                s.radiance += c.value;
                if let Some(si) = ctx.strategies {
                    si.add_at_pixel(c.s.into(), c.t.into(), s.pixel, c.value, c.w);
                }
            }
            s.pending -= 1;
            if s.pending == 0 && s.phase == Phase::Draining {
                finish_sample(s, &mut out);
                let store = &mut self.vertices[slot * cap..(slot + 1) * cap];
                start_sample(s, store, slot, ctx, &mut out);
            }
        }
        // The lane kernel of the light (`true`) or eye (`false`) vertices on the first `n` rays
        // queued in `rays`.
        macro_rules! shade_queued {
            ($light:literal, $rays:expr, $n:expr) => {
                lanes::shade_vertices::<N, $light>(
                    &mut self.slots,
                    &mut self.vertices,
                    cap,
                    &self.ray_slot,
                    (&$rays, $n),
                    &batch,
                    ctx,
                    shading.materials,
                    &mut out,
                )
            };
        }
        for (j, &slot) in self.ray_slot.iter().enumerate() {
            let slot = slot as usize;
            let s = &mut self.slots[slot];
            let store = &mut self.vertices[slot * cap..(slot + 1) * cap];
            let ray = &batch.closest[j];
            let hit = &batch.hits[j];
            match s.phase {
                // The lane kernels take the vertices `N` at a time, light and eye vertices
                // apart (they send every vertex they do not shade to `light_step` or
                // `eye_step`).
                Phase::Light if shading.lane_kernels => {
                    light_rays[light_queued] = j as u32;
                    light_queued += 1;
                    if light_queued == N {
                        shade_queued!(true, light_rays, N);
                        light_queued = 0;
                    }
                }
                Phase::Light => light_step(s, store, slot, ray, hit, ctx, &mut out),
                Phase::Eye if shading.lane_kernels => {
                    eye_rays[eye_queued] = j as u32;
                    eye_queued += 1;
                    if eye_queued == N {
                        shade_queued!(false, eye_rays, N);
                        eye_queued = 0;
                    }
                }
                Phase::Eye => eye_step(s, store, slot, ray, hit, ctx, &mut out),
                Phase::Empty | Phase::Draining => debug_assert!(false, "a ray of an idle slot"),
            }
        }
        if light_queued > 0 {
            shade_queued!(true, light_rays, light_queued);
        }
        if eye_queued > 0 {
            shade_queued!(false, eye_rays, eye_queued);
        }
        out.commit();
        self.end_batch();
        self.spare = batch;
        next
    }
}

/// What [`BdptWave::advance`] passes on to its copies.
type AdvanceArgs<'x, 'c, 'm, 'p, 'a, 'f> = (
    &'x RenderContext<'c>,
    Shading<'m>,
    &'x mut Stage<'p>,
    RayBatch,
    &'x mut SampleSource<'a>,
    &'x mut FilmWriter<'f>,
    &'x mut WorkerStats,
);

/// [`BdptWave::advance`] compiled with AVX-512, so that each sixteen-lane loop is one 512-bit
/// instruction. Elsewhere than on x86-64 it is the portable code (no sixteen-lane wave is
/// built there).
///
/// # Safety
/// On x86-64 the processor must have AVX-512 F, VL, BW and DQ ([`isa::detected`]).
#[cfg_attr(
    target_arch = "x86_64",
    target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq")
)]
unsafe fn advance_avx512<const N: usize>(w: &mut BdptWave, args: AdvanceArgs) -> RayBatch {
    w.advance_lanes::<N>(args)
}

/// [`BdptWave::advance`] compiled with AVX2 and FMA, for builds that do not enable them (a
/// dependent crate's, see [`crate::isa`]). Same operations, same image.
///
/// # Safety
/// The processor must have AVX2 and FMA ([`isa::avx2_fma`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn advance_avx2<const N: usize>(w: &mut BdptWave, args: AdvanceArgs) -> RayBatch {
    w.advance_lanes::<N>(args)
}

/// The pixel sample of slot `s` goes to the film; its light path is counted (where the work
/// item traced one: not for the eye subpaths of combinatorial BDPT, whose light subpaths are
/// counted in the pool).
fn finish_sample(s: &mut Slot, out: &mut Out) {
    record_sample(
        out.film, out.source, out.stats, s.pixel, s.sample, s.radiance,
    );
    if matches!(out.stage, Stage::Full) && s.light_path {
        out.finished += 1;
    }
    s.phase = Phase::Empty;
}

/// Starts the source's next sample in slot `s`: its light subpath, or at once its eye subpath
/// where the emission fails (the eye subpath alone for [`Stage::PoolEye`]). Leaves the slot
/// empty when the source has run out.
fn start_sample(
    s: &mut Slot,
    store: &mut [LightVertex],
    slot: usize,
    ctx: &RenderContext,
    out: &mut Out,
) {
    loop {
        let Some((pixel, sample)) = out.source.next_sample() else {
            *s = Slot::EMPTY;
            return;
        };
        *s = Slot {
            phase: Phase::Light,
            pixel,
            sample,
            ..Slot::EMPTY
        };
        if matches!(out.stage, Stage::PoolEye(_)) {
            start_eye(s, slot, ctx, out);
            return;
        }
        if matches!(out.stage, Stage::Full) {
            s.light_path = traces_light_path(ctx, pixel);
            if !s.light_path {
                start_eye(s, slot, ctx, out);
                return;
            }
        }
        if emit(s, slot, ctx, out) {
            return;
        }
        // A pool's light subpath that emitted nothing is stored empty and the slot takes the
        // next (a loop, not a recursion, as a scene may emit nothing at all).
        if !light_done(s, store, slot, ctx, out) {
            return;
        }
    }
}

/// The light subpath of slot `s` ended: its eye subpath starts, or for a pool's light subpath
/// its vertices go to the pool and it is counted. Whether the slot is free for the next work
/// item (only for a pool's light subpath; the caller then starts it).
fn light_done(
    s: &mut Slot,
    store: &mut [LightVertex],
    slot: usize,
    ctx: &RenderContext,
    out: &mut Out,
) -> bool {
    let Stage::PoolLight(sink) = &mut *out.stage else {
        start_eye(s, slot, ctx, out);
        return false;
    };
    let count = s.vertices;
    let offset = sink.buf.len();
    sink.buf.extend_from_slice(&store[..count as usize]);
    sink.index[s.pixel as usize].store(
        pack_pool_entry(sink.worker, offset, count),
        Ordering::Relaxed,
    );
    out.finished += 1;
    s.phase = Phase::Empty;
    true
}

/// Samples the emission of slot `s`'s light subpath and queues the emitted ray. Whether a ray
/// was queued.
fn emit(s: &mut Slot, slot: usize, ctx: &RenderContext, out: &mut Out) -> bool {
    let settings = ctx.settings;
    // A light vertex joins an eye vertex (two more segments at least) or the lens (one).
    if settings.max_depth < 2 {
        return false;
    }
    let key = SampleKey::light(settings.seed, s.pixel, s.sample);
    let lights = &ctx.scene.lights;
    let Some((k, pick)) = lights.choose(key.uniform(LightDims::EMITTER_CHOICE)) else {
        return false;
    };
    let light = &lights.lights()[k];
    let Some(e) = light.sample_le(
        key.uniform2(LightDims::EMITTER_POINT),
        key.uniform2(LightDims::EMITTER_DIRECTION),
    ) else {
        return false;
    };
    let dir = Vec3::from(e.ray.dir);
    let emission_pdf = pick * e.pdf_position * e.pdf_direction;
    if !(emission_pdf > 0.0) {
        return false;
    }
    let infinite = light.is_infinite();
    // Light sampling's density of the same point: by area on an emitter; for a light at
    // infinity (whose "positions" are directions) by solid angle, which may depend on the
    // receiver (the sun and sky choose by its normal), so it joins at the first vertex.
    let direct_pdf = if infinite { 1.0 } else { pick * e.pdf_position };
    let cos = if infinite { 1.0 } else { e.n.dot(dir).abs() };
    let beta = e.radiance * (cos / emission_pdf);
    if !beta.is_finite() || beta == Vec3::ZERO {
        return false;
    }
    s.path = Subpath {
        beta,
        rr: Vec3::ONE,
        d_vcm: mis(direct_pdf / emission_pdf),
        d_vc: mis(cos / emission_pdf),
        depth: 1,
        from: e.p,
        from_n: Vec3::ZERO,
        from_infinity: infinite,
        light: k as u32,
    };
    out.trace(e.ray, slot);
    true
}

/// Updates the MIS state of `path` for the vertex `p` its ray reached, where the ray's unit
/// direction meets the geometric normal at cosine `cos`. Whether the vertex can be used
/// (grazing and degenerate hits cannot).
#[inline]
fn arrive(path: &mut Subpath, p: Vec3, cos: f32) -> bool {
    if !(cos > 0.0) {
        return false;
    }
    if !path.from_infinity {
        path.d_vcm *= mis((p - path.from).length_squared());
    }
    path.d_vcm /= mis(cos);
    path.d_vc /= mis(cos);
    path.from_infinity = false;
    path.d_vcm.is_finite() && path.d_vc.is_finite()
}

/// Samples the next direction of `path` at `sp` (where the path arrived along `-wo`) in
/// `mode`, updates throughput, roulette and MIS state, and returns the next ray.
#[allow(clippy::too_many_arguments)]
#[inline]
fn scatter(
    path: &mut Subpath,
    sp: &SurfacePoint,
    wo: Vec3,
    key: SampleKey,
    dims: crate::rng::VertexDims,
    mode: TransportMode,
    connections: f32,
    ctx: &RenderContext,
) -> Option<Ray> {
    let (wi, w, bs) = sp.scatter.sample(
        wo,
        key.uniform(dims.bsdf_lobe()),
        key.uniform2(dims.bsdf_direction()),
        mode,
    )?;
    let mut rr = path.rr * w;
    let mut beta = path.beta * w;
    if let Some(start) = ctx.settings.rr_depth {
        if path.depth >= start {
            let q = rr.max_element().min(0.95);
            if !(key.uniform(dims.roulette()) < q) {
                return None;
            }
            rr /= q;
            beta /= q;
        }
    }
    if beta == Vec3::ZERO || !beta.is_finite() {
        return None;
    }
    let cos_out = wi.dot(sp.ng).abs();
    if bs.is_delta {
        path.d_vcm = 0.0;
        path.d_vc *= mis(cos_out);
    } else {
        let reverse = match mode {
            TransportMode::Radiance => TransportMode::Importance,
            TransportMode::Importance => TransportMode::Radiance,
        };
        let pdf_rev = sp.scatter.pdf(wi, wo, reverse);
        path.d_vc = mis(cos_out / bs.pdf) * (path.d_vc * mis(pdf_rev) + split_term(path, ctx));
        // The strategy that splits the path at the next vertex joins two subpaths of at
        // least two vertices each: `connections` samples of it per eye sample.
        path.d_vcm = mis(connections / bs.pdf);
    }
    path.beta = beta;
    path.rr = rr;
    path.depth += 1;
    path.from = sp.p;
    path.from_n = sp.scatter.frame.n;
    Some(spawn_ray(sp.p, sp.p_error, sp.ng, wi))
}

/// Shades the vertex the light subpath of slot `s` reached: stores it, joins it to the lens,
/// and queues the next ray. Whether the light subpath goes on.
fn light_vertex(
    s: &mut Slot,
    store: &mut [LightVertex],
    slot: usize,
    ray: &Ray,
    hit: &Hit,
    ctx: &RenderContext,
    out: &mut Out,
) -> bool {
    if !hit.is_hit() {
        return false;
    }
    let settings = ctx.settings;
    let sp = ctx.scene.surface(hit);
    let wo = -Vec3::from(ray.dir);
    if s.path.from_infinity {
        // Light sampling's density of the direction the light at infinity sent, from here.
        let lights = &ctx.scene.lights;
        let k = s.path.light as usize;
        let here = LightContext {
            p: sp.p,
            p_error: sp.p_error,
            n: sp.scatter.frame.n,
            ng: sp.ng,
        };
        let pdf = lights.lights()[k]
            .escaped(Some(&here), wo)
            .map_or(0.0, |(_, pdf)| pdf);
        s.path.d_vcm *= mis(lights.pmf(k) * pdf);
    }
    if !arrive(&mut s.path, sp.p, wo.dot(sp.ng).abs()) {
        return false;
    }
    out.stats.generic_vertices += 1;
    let key = SampleKey::light(settings.seed, s.pixel, s.sample);
    let dims = LightDims::vertex(s.path.depth);
    let path = s.path;
    if !sp.scatter.bsdf.is_delta() {
        if (s.vertices as usize) < store.len() {
            store[s.vertices as usize] = LightVertex {
                sp,
                wo,
                beta: path.beta,
                d_vcm: path.d_vcm,
                d_vc: path.d_vc,
                depth: path.depth,
            };
            s.vertices += 1;
        }
        // `t = 1`: the lens, one more segment.
        if path.depth < settings.max_depth {
            connect_to_lens(&sp, wo, &path, key.uniform2(dims.lens_point()), ctx, out);
        }
    }
    // A further vertex joins at least the lens: one more segment after the next.
    if path.depth + 1 >= settings.max_depth {
        return false;
    }
    match scatter(
        &mut s.path,
        &sp,
        wo,
        key,
        dims,
        TransportMode::Importance,
        out.counts.connections,
        ctx,
    ) {
        Some(r) => {
            out.trace(r, slot);
            true
        }
        None => false,
    }
}

/// The `t = 1` strategy at light vertex `sp` (reached along `-wo` by `path`): joins it to a
/// lens point chosen with `u_lens`, weighted against the strategies with more eye vertices.
fn connect_to_lens(
    sp: &SurfacePoint,
    wo: Vec3,
    path: &Subpath,
    u_lens: Vec2,
    ctx: &RenderContext,
    out: &mut Out,
) {
    let camera = &ctx.camera;
    let Some(cs) = camera.sample_incident(sp.p, u_lens) else {
        return;
    };
    let f = sp.scatter.eval_cos(wo, cs.wi, TransportMode::Importance);
    if f == Vec3::ZERO || !(cs.pdf_solid_angle > 0.0) {
        return;
    }
    // The density with which the camera's ray would have reached this vertex, per unit area.
    let camera_pdf_a = cs.pdf_direction * cs.wi.dot(sp.ng).abs() / (cs.distance * cs.distance);
    let pdf_rev = sp.scatter.pdf(cs.wi, wo, TransportMode::Radiance);
    // Relative to the other strategies, `lens` light subpaths per eye sample of a pixel.
    let w = weight(
        mis(camera_pdf_a) * (split_term(path, ctx) + path.d_vc * mis(pdf_rev))
            / mis(out.counts.lens),
    );
    let value = path.beta * f * (cs.importance / cs.pdf_solid_angle * w);
    if value == Vec3::ZERO {
        return;
    }
    out.connect(
        ray_to_lens(sp.p, sp.p_error, sp.ng, cs.lens),
        Connection {
            value,
            raster: cs.raster,
            slot: SPLAT,
            w,
            s: strategy_count(path.depth + 1),
            t: 1,
        },
    );
}

/// Starts the eye subpath of slot `s`: the camera ray of its (pixel, sample), the path
/// tracer's.
fn start_eye(s: &mut Slot, slot: usize, ctx: &RenderContext, out: &mut Out) {
    let settings = ctx.settings;
    let key = SampleKey::new(settings.seed, s.pixel, s.sample);
    let (x, y) = (s.pixel % settings.width, s.pixel / settings.width);
    let j = key.uniform2(EyeDims::PIXEL_JITTER);
    let u_lens = SampleKey::lens(settings.seed, s.pixel, s.sample).uniform2(EyeDims::LENS);
    let ray = ctx
        .camera
        .generate_through_lens(x as f32 + j.x, y as f32 + j.y, u_lens);
    let origin = ray.o();
    let pdf_dir = ctx.camera.pdf_direction_on_film(ray.d());
    s.phase = Phase::Eye;
    s.path = Subpath {
        beta: Vec3::ONE,
        rr: Vec3::ONE,
        // The light subpaths (`lens` per eye sample: one for bdpt) reach the first vertex
        // through the lens with the camera's density; no light subpath reaches the lens
        // itself.
        d_vcm: mis(out.counts.lens / pdf_dir),
        d_vc: 0.0,
        depth: 1,
        from: origin,
        from_n: Vec3::ZERO,
        from_infinity: false,
        light: 0,
    };
    out.trace(ray, slot);
}

/// `s = 0`: the eye subpath `path` of slot `s` found emitter triangle `prim` along `-wo`, which
/// sends `le` back: added to the pixel sum, weighted against light sampling and the light
/// subpaths that start on that emitter.
#[inline]
fn emitter_hit(
    s: &mut Slot,
    path: &Subpath,
    le: Vec3,
    prim: u32,
    wo: Vec3,
    counts: Counts,
    ctx: &RenderContext,
) {
    let lights = &ctx.scene.lights;
    let depth = path.depth;
    let w = if depth == 1 {
        1.0
    } else {
        match lights.area_light_of(prim) {
            Some((k, pick)) => {
                let (pdf_pos, pdf_dir) = lights.lights()[k].pdf_le(wo);
                // (`d_vcm` counts the split strategy `connections` times; here it is light
                // sampling's, which has one sample.)
                weight(
                    mis(pick * pdf_pos) * (path.d_vcm / mis(counts.connections))
                        + mis(pick * pdf_pos * pdf_dir) * path.d_vc,
                )
            }
            None => 1.0,
        }
    };
    s.radiance += path.beta * le * w;
    if let Some(si) = ctx.strategies {
        si.add_at_pixel(0, depth + 1, s.pixel, path.beta * le * w, w);
    }
}

/// `s ≥ 2`: queues the connections of eye vertex `sp` of slot `s` (reached along `-wo` by
/// `path`) to stored light vertices, in order of depth: the slot's own (`store`), or those of
/// `connections` light subpaths of the pool, each chosen uniformly.
#[allow(clippy::too_many_arguments)]
#[inline]
fn connect_light_subpaths(
    s: &mut Slot,
    store: &[LightVertex],
    slot: usize,
    sp: &SurfacePoint,
    wo: Vec3,
    path: &Subpath,
    ctx: &RenderContext,
    out: &mut Out,
) {
    let settings = ctx.settings;
    let pool = eye_pool(out.stage);
    let store = &store[..s.vertices as usize];
    let item = (s.pixel, s.sample);
    for light in joined_light_subpaths(pool, store, item, path.depth, settings) {
        connect_all(s, slot, sp, wo, path, light, out.counts, settings, out);
    }
}

/// The pool whose light subpaths the eye vertices of `stage` join (only in
/// [`Stage::PoolEye`]).
#[inline]
fn eye_pool<'p>(stage: &Stage<'p>) -> Option<&'p PoolView<'p>> {
    match stage {
        Stage::PoolEye(pool) => Some(*pool),
        _ => None,
    }
}

/// The light subpaths the eye vertex at `depth` of work item `(pixel, sample)` joins: the
/// slot's own stored vertices `store` (bdpt), or, with a `pool`, `connections` light subpaths
/// of it, each picked uniformly with the work item's own stream (`SampleKey::pool`).
#[inline]
fn joined_light_subpaths<'v>(
    pool: Option<&'v PoolView<'v>>,
    store: &'v [LightVertex],
    (pixel, sample): (u32, u32),
    depth: u32,
    settings: &crate::scene::RenderSettings,
) -> impl Iterator<Item = &'v [LightVertex]> + 'v {
    let n = if pool.is_some() {
        settings.connections
    } else {
        1
    };
    let picks = pool.map(|_| SampleKey::pool(settings.seed, pixel, sample));
    (0..n).map(move |c| match (pool, picks) {
        (Some(pool), Some(picks)) => {
            let bits = picks.bits((depth - 1) * n + c);
            let j = ((bits as u64 * pool.index.len() as u64) >> 32) as usize;
            pool.path(j)
        }
        _ => store,
    })
}

/// Shades the vertex the eye subpath of slot `s` reached ([`eye_vertex`]) and, where the
/// subpath ends there, ends the sample: at once, or once its last connections are answered.
#[inline]
fn eye_step(
    s: &mut Slot,
    store: &mut [LightVertex],
    slot: usize,
    ray: &Ray,
    hit: &Hit,
    ctx: &RenderContext,
    out: &mut Out,
) {
    if !eye_vertex(s, store, slot, ray, hit, ctx, out) {
        end_eye(s, store, slot, ctx, out);
    }
}

/// Shades the vertex the light subpath of slot `s` reached ([`light_vertex`]) and, where the
/// subpath ends there, goes on to its eye subpath (or, for a pool's light subpath, to the next
/// work item).
#[inline]
fn light_step(
    s: &mut Slot,
    store: &mut [LightVertex],
    slot: usize,
    ray: &Ray,
    hit: &Hit,
    ctx: &RenderContext,
    out: &mut Out,
) {
    if !light_vertex(s, store, slot, ray, hit, ctx, out) && light_done(s, store, slot, ctx, out) {
        start_sample(s, store, slot, ctx, out);
    }
}

/// The eye subpath of slot `s` ended: the sample goes to the film and the slot takes the next
/// one, or it waits for the answers of its connections in flight.
#[inline]
fn end_eye(
    s: &mut Slot,
    store: &mut [LightVertex],
    slot: usize,
    ctx: &RenderContext,
    out: &mut Out,
) {
    if s.pending > 0 {
        s.phase = Phase::Draining;
    } else {
        finish_sample(s, out);
        start_sample(s, store, slot, ctx, out);
    }
}

/// Shades the vertex the eye subpath of slot `s` reached: emission (`s = 0`), the light sample
/// (`s = 1`), the connections to the stored light vertices, and the next ray. Whether the eye
/// subpath goes on.
fn eye_vertex(
    s: &mut Slot,
    store: &[LightVertex],
    slot: usize,
    ray: &Ray,
    hit: &Hit,
    ctx: &RenderContext,
    out: &mut Out,
) -> bool {
    let scene = ctx.scene;
    let settings = ctx.settings;
    let lights = &scene.lights;
    let dir = Vec3::from(ray.dir);
    if !hit.is_hit() {
        escaped(s, dir, out.counts, ctx);
        return false;
    }
    let sp = scene.surface(hit);
    let wo = -dir;
    if !arrive(&mut s.path, sp.p, wo.dot(sp.ng).abs()) {
        return false;
    }
    let path = s.path;
    let depth = path.depth;
    // `s = 0`: an emitter hit.
    let le = sp.emitted(wo);
    if le != Vec3::ZERO {
        emitter_hit(s, &path, le, hit.prim, wo, out.counts, ctx);
    }
    if depth >= settings.max_depth {
        return false;
    }
    out.stats.generic_vertices += 1;
    let key = SampleKey::new(settings.seed, s.pixel, s.sample);
    let dims = EyeDims::vertex(depth);
    if !sp.scatter.bsdf.is_delta() {
        // `s = 1`: a light sample.
        if let Some((k, pick)) = lights.choose(key.uniform(dims.light_choice())) {
            let here = LightContext {
                p: sp.p,
                p_error: sp.p_error,
                n: sp.scatter.frame.n,
                ng: sp.ng,
            };
            let light = &lights.lights()[k];
            if let Some(ls) = light.sample_li(&here, key.uniform2(dims.light_point())) {
                let (f, pdf_fwd) = sp.scatter.eval_cos_pdf(wo, ls.wi, TransportMode::Radiance);
                let pdf_li = pick * ls.pdf_solid_angle;
                if f != Vec3::ZERO && pdf_li > 0.0 {
                    let pdf_rev = sp.scatter.pdf(ls.wi, wo, TransportMode::Importance);
                    let (pdf_pos, pdf_dir) = light.pdf_le(-ls.wi);
                    let cos_light = match ls.point {
                        LightPoint::Surface { n, .. } => n.dot(ls.wi).abs(),
                        LightPoint::Infinite => 1.0,
                    };
                    let cos_here = ls.wi.dot(sp.ng).abs();
                    let w_light = mis(pdf_fwd / pdf_li);
                    let w_eye = mis(pdf_pos * pdf_dir * cos_here / (ls.pdf_solid_angle * cos_light))
                        * (split_term(&path, ctx) + path.d_vc * mis(pdf_rev));
                    let w = weight(w_light + w_eye);
                    let value = path.beta * f * ls.radiance * (w / pdf_li);
                    if value != Vec3::ZERO {
                        s.pending += 1;
                        out.connect(
                            ls.shadow_ray(&here),
                            Connection {
                                value,
                                raster: Vec2::ZERO,
                                slot: slot as u32,
                                w,
                                s: 1,
                                t: strategy_count(depth + 1),
                            },
                        );
                    }
                }
            }
        }
        if !two_way(ctx) {
            connect_light_subpaths(s, store, slot, &sp, wo, &path, ctx, out);
        }
    }
    match scatter(
        &mut s.path,
        &sp,
        wo,
        key,
        dims,
        TransportMode::Radiance,
        out.counts.connections,
        ctx,
    ) {
        Some(r) => {
            out.trace(r, slot);
            true
        }
        None => false,
    }
}

/// Queues the connections of eye vertex `sp` of slot `s` (reached along `-wo` by `path`) to
/// the vertices of the light subpath `light` that the depth limit allows.
#[allow(clippy::too_many_arguments)]
#[inline]
fn connect_all(
    s: &mut Slot,
    slot: usize,
    sp: &SurfacePoint,
    wo: Vec3,
    path: &Subpath,
    light: &[LightVertex],
    counts: Counts,
    settings: &crate::scene::RenderSettings,
    out: &mut Out,
) {
    for v in light {
        if path.depth + v.depth + 1 > settings.max_depth {
            break;
        }
        connect_vertex(s, slot, sp, wo, path, v, counts, out);
    }
}

/// Queues the connection of eye vertex `sp` of slot `s` (reached along `-wo` by `path`) to
/// light vertex `v`, unless its contribution is zero.
#[allow(clippy::too_many_arguments)]
#[inline]
fn connect_vertex(
    s: &mut Slot,
    slot: usize,
    sp: &SurfacePoint,
    wo: Vec3,
    path: &Subpath,
    v: &LightVertex,
    counts: Counts,
    out: &mut Out,
) {
    if let Some((value, w)) = connect_vertices(sp, wo, path, v, counts) {
        s.pending += 1;
        out.connect(
            spawn_ray_to(sp.p, sp.p_error, sp.ng, v.sp.p, v.sp.p_error, v.sp.ng),
            Connection {
                value,
                raster: Vec2::ZERO,
                slot: slot as u32,
                // Each of the `n` connections of a vertex carries 1/n of the strategy.
                w: w / counts.connections,
                s: strategy_count(v.depth + 1),
                t: strategy_count(path.depth + 1),
            },
        );
    }
}

/// The contribution of joining eye vertex `sp` (reached along `-wo` by `eye`) to light vertex
/// `v`, weighted, before its visibility is known, with its MIS weight; `None` where it is
/// zero. With `counts`, the
/// strategy has `connections` samples per eye sample: its weight's sum over the others is
/// divided by their square, and each sample contributes its share.
#[inline]
fn connect_vertices(
    sp: &SurfacePoint,
    wo: Vec3,
    eye: &Subpath,
    v: &LightVertex,
    counts: Counts,
) -> Option<(Vec3, f32)> {
    let d = v.sp.p - sp.p;
    let dist2 = d.length_squared();
    if !(dist2 > 0.0) {
        return None;
    }
    let w = d / dist2.sqrt();
    let (f_eye, pdf_eye) = sp.scatter.eval_cos_pdf(wo, w, TransportMode::Radiance);
    if f_eye == Vec3::ZERO {
        return None;
    }
    let (f_light, pdf_light) =
        v.sp.scatter
            .eval_cos_pdf(v.wo, -w, TransportMode::Importance);
    if f_light == Vec3::ZERO {
        return None;
    }
    let pdf_eye_rev = sp.scatter.pdf(w, wo, TransportMode::Importance);
    let pdf_light_rev = v.sp.scatter.pdf(-w, v.wo, TransportMode::Radiance);
    // Each side's density of the other's vertex, per unit area.
    let eye_reaches_light = pdf_eye * w.dot(v.sp.ng).abs() / dist2;
    let light_reaches_eye = pdf_light * w.dot(sp.ng).abs() / dist2;
    let w_light = mis(eye_reaches_light) * (v.d_vcm + v.d_vc * mis(pdf_light_rev));
    let w_eye = mis(light_reaches_eye) * (eye.d_vcm + eye.d_vc * mis(pdf_eye_rev));
    let n = counts.connections;
    let w = weight((w_light + w_eye) / mis(n));
    let value = eye.beta * f_eye * f_light * v.beta * (w / dist2 / n);
    (value != Vec3::ZERO).then_some((value, w))
}

/// The eye subpath of slot `s` escaped along `dir`: what each light at infinity sends back,
/// weighted against light sampling and the light subpaths that start there.
fn escaped(s: &mut Slot, dir: Vec3, counts: Counts, ctx: &RenderContext) {
    let lights = &ctx.scene.lights;
    let path = s.path;
    // The receiver light sampling would have been done from: the vertex the ray left.
    let from = LightContext {
        p: path.from,
        p_error: Vec3::ZERO,
        n: path.from_n,
        ng: Vec3::ZERO,
    };
    for &k in lights.infinite_indices() {
        let light = &lights.lights()[k as usize];
        let Some((le, pdf_li)) = light.escaped(Some(&from), dir) else {
            continue;
        };
        let w = if path.depth == 1 {
            1.0
        } else {
            let pick = lights.pmf(k as usize);
            let (pdf_pos, pdf_dir) = light.pdf_le(-dir);
            weight(
                mis(pick * pdf_li) * (path.d_vcm / mis(counts.connections))
                    + mis(pick * pdf_pos * pdf_dir) * path.d_vc,
            )
        };
        s.radiance += path.beta * le * w;
        if let Some(si) = ctx.strategies {
            si.add_at_pixel(0, path.depth + 1, s.pixel, path.beta * le * w, w);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::selected;

    #[test]
    fn two_way_picks_exactly_its_light_paths_per_sample_index_spread_evenly() {
        for (n, l) in [
            (1u64, 1u64),
            (7, 3),
            (100, 25),
            (2304, 583),
            (65536, 16384),
            (10, 10),
        ] {
            let picked: Vec<u32> = (0..n as u32).filter(|&p| selected(p, l, n)).collect();
            assert_eq!(picked.len() as u64, l, "{l} of {n}");
            // Evenly: any run of n / l consecutive pixels holds at least one (rounded up).
            let gap = n.div_ceil(l) as u32;
            for w in picked.windows(2) {
                assert!(
                    w[1] - w[0] <= gap,
                    "{l} of {n}: gap {} > {gap}",
                    w[1] - w[0]
                );
            }
        }
        assert!(
            (0..50).all(|p| selected(p, 80, 50)),
            "more than one per pixel: all"
        );
    }
}
