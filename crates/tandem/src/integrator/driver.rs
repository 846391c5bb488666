//! The render driver: worker threads, work items, waves, and statistics.
//!
//! The image is cut into tiles and the samples into passes; a work item is one tile for one
//! pass. Workers take items from a shared counter. Each worker owns two or more waves of paths
//! and a [`TraceQueue`]: while one wave's batch is being traced, it shades another. Every random
//! number is keyed by (seed, pixel, sample, dimension) and the film accumulates exactly, so the
//! image does not depend on the thread count, the wave size, or which tracer answered.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Barrier, OnceLock, RwLock};
use std::time::{Duration, Instant};

use super::bdpt::{BdptWave, LightVertex, PoolSink, PoolView, Stage};
use super::context::RenderContext;
use super::light_tracing::LightWave;
use super::path::{self, MaterialLanes, PathWave, Shading};
use super::path_log::{NoLog, PathLog, Recorder};
use crate::film::{Film, FilmWriter};
use crate::interaction::ShadingScene;
use crate::isa::{self, Isa};
use crate::scene::{IntegratorKind, RenderSettings};
use crate::tracer::{RayBatch, TraceQueue, Tracer};

/// The largest wave: 2²⁰ paths, whose batches stay far below what the wide wave's gathers
/// address ([`lanes::MAX_GATHER_ELEMENTS`](crate::lanes::MAX_GATHER_ELEMENTS)) and beyond
/// which a larger wave gains nothing.
pub const MAX_WAVE_SIZE: usize = 1 << 20;

/// The most worker threads a render runs ([`RenderOptions::threads`] is clamped to it): far
/// more than any machine has cores, and few enough that the operating system grants them.
pub const MAX_THREADS: usize = 1024;

/// How a render is run (as opposed to what it computes, which is [`RenderSettings`]).
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// Worker threads, from 1 to [`MAX_THREADS`] (values outside are clamped). If the operating
    /// system refuses a thread, the render runs with those it got ([`RenderStats::threads`]).
    pub threads: usize,
    /// Stop after this long (samples in flight still finish), or run to the full sample count.
    pub time_limit: Option<Duration>,
    /// Paths per wave (each wave submits batches of about this many closest-hit rays), from 1
    /// to [`MAX_WAVE_SIZE`] (larger values are clamped).
    pub wave_size: usize,
    /// Waves per worker: at least two, so one is shaded while another is traced.
    pub waves_per_worker: usize,
    /// Tile edge in pixels.
    pub tile_size: u32,
    /// Samples per pixel in one pass over the image.
    pub samples_per_pass: u32,
    /// Shade the vertices of the BSDF kinds that have a lane kernel (Lambertian) a group of
    /// eight or sixteen paths per instruction ([`path`]); false runs every vertex through the
    /// generic per-lane code. The image is the same either way.
    pub wide_shading: bool,
    /// The instruction set of the wave: [`Isa::Avx512`] shades sixteen lanes per group where
    /// the processor has AVX-512, [`Isa::Baseline`] eight with the AVX2 build. Defaults to
    /// [`isa::active`]; the image is the same either way.
    pub isa: Isa,
    /// Index of the first sample per pixel: the render computes samples `first_sample ..
    /// first_sample + spp` of every pixel. A render continued into the same film with
    /// `first_sample` = the samples already taken adds new samples, and the film then holds
    /// exactly what one longer render would (the random numbers are keyed by sample index).
    pub first_sample: u32,
    /// Step between the sample indices of a pixel (0 is taken as 1): the render computes
    /// samples `first_sample + k · sample_stride` for `k` in `0 .. spp`. With stride `N` and
    /// `first_sample` `0 .. N`, `N` renders take disjoint shares of the samples that together
    /// are those of one render with stride 1 (a shard of a distributed render); the last index
    /// must fit in a `u32`.
    pub sample_stride: u32,
    /// Where the bidirectional techniques (`bdpt`, `twoway`, `cbdpt`) record each strategy's
    /// contributions, weighted and unweighted ([`super::strategies`]); `None` (the default)
    /// records nothing, and the other techniques never do. The image is the same either way.
    pub strategies: Option<std::sync::Arc<super::strategies::StrategyImages>>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            time_limit: None,
            wave_size: 4096,
            waves_per_worker: 2,
            tile_size: 16,
            samples_per_pass: 4,
            wide_shading: true,
            isa: isa::active(),
            first_sample: 0,
            sample_stride: 1,
            strategies: None,
        }
    }
}

/// Shared between the render and whoever watches it (a progress bar, a Ctrl-C handler).
#[derive(Debug, Default)]
pub struct RenderControl {
    /// Set to stop early: no new samples start; those in flight finish and are kept.
    pub cancel: AtomicBool,
    /// Samples finished so far.
    pub samples_done: AtomicU64,
}

/// Counts one worker keeps without sharing.
#[derive(Clone, Debug, Default)]
pub struct WorkerStats {
    /// Samples finished.
    pub samples: u64,
    /// Closest-hit rays submitted.
    pub closest_rays: u64,
    /// Shadow rays submitted.
    pub shadow_rays: u64,
    /// Batches submitted.
    pub batches: u64,
    /// Time spent shading (generating, shading, splatting).
    pub shade_time: Duration,
    /// Time spent handing batches to the tracer (the CPU tracer traces inside this).
    pub submit_time: Duration,
    /// Time spent blocked waiting for traced batches.
    pub wait_time: Duration,
    /// Vertices shaded by a lane kernel ([`path`], stage 5).
    pub lane_vertices: u64,
    /// Vertices shaded by the generic per-lane code.
    pub generic_vertices: u64,
    /// Samples whose radiance was NaN or infinite (kept out of the image).
    pub nonfinite: u64,
    /// The first such sample: (pixel, sample index), for replay.
    pub first_nonfinite: Option<(u32, u32)>,
    /// Light-path contributions splatted onto the film.
    pub splats: u64,
    /// Splats that fell outside the film (kept out of the image).
    pub splats_outside: u64,
    /// Splats whose value was NaN or infinite (kept out of the image).
    pub nonfinite_splats: u64,
}

impl WorkerStats {
    fn record_nonfinite(&mut self, pixel: u32, sample: u32) {
        self.nonfinite += 1;
        if self.first_nonfinite.is_none() {
            self.first_nonfinite = Some((pixel, sample));
        }
    }

    /// Splats the light-path contribution `l` at film position `raster` (pixels) through
    /// `film`, with the checks and counts that samples get: a non-finite value is counted and
    /// kept out of the image, as is a position outside the film. Whether it was added.
    #[inline]
    pub fn record_splat(
        &mut self,
        film: &mut FilmWriter,
        raster: glam::Vec2,
        l: glam::Vec3,
    ) -> bool {
        if !l.is_finite() {
            self.nonfinite_splats += 1;
            return false;
        }
        if film.add_splat(raster.x, raster.y, l) {
            self.splats += 1;
            true
        } else {
            self.splats_outside += 1;
            false
        }
    }

    /// Adds `o`'s counts and times to these.
    pub fn merge(&mut self, o: &WorkerStats) {
        self.samples += o.samples;
        self.closest_rays += o.closest_rays;
        self.shadow_rays += o.shadow_rays;
        self.batches += o.batches;
        self.shade_time += o.shade_time;
        self.submit_time += o.submit_time;
        self.wait_time += o.wait_time;
        self.lane_vertices += o.lane_vertices;
        self.generic_vertices += o.generic_vertices;
        self.nonfinite += o.nonfinite;
        self.splats += o.splats;
        self.splats_outside += o.splats_outside;
        self.nonfinite_splats += o.nonfinite_splats;
        if self.first_nonfinite.is_none() {
            self.first_nonfinite = o.first_nonfinite;
        }
    }
}

/// What a finished render reports.
#[derive(Clone, Debug)]
pub struct RenderStats {
    /// Wall-clock time of the render.
    pub wall: Duration,
    /// Worker threads used (fewer than asked where the system refused some).
    pub threads: usize,
    /// The tracer's name.
    pub tracer: String,
    /// Totals over all workers (times are summed over workers).
    pub totals: WorkerStats,
    /// Whether the render stopped before its full sample count.
    pub stopped_early: bool,
    /// Whether the lane kernels ran ([`RenderOptions::wide_shading`]).
    pub wide_shading: bool,
    /// Lanes per group of the wave (8 or 16).
    pub lanes: usize,
    /// The technique that ran.
    pub integrator: IntegratorKind,
}

impl RenderStats {
    /// Samples per second of wall time.
    pub fn samples_per_second(&self) -> f64 {
        self.totals.samples as f64 / self.wall.as_secs_f64().max(1e-9)
    }

    /// Rays (closest-hit and shadow) per second of wall time.
    pub fn rays_per_second(&self) -> f64 {
        (self.totals.closest_rays + self.totals.shadow_rays) as f64
            / self.wall.as_secs_f64().max(1e-9)
    }

    /// Mean rays per batch.
    pub fn mean_batch_size(&self) -> f64 {
        (self.totals.closest_rays + self.totals.shadow_rays) as f64
            / self.totals.batches.max(1) as f64
    }
}

/// A finished sample of pixel `pixel`: its radiance goes to the film when finite and is counted
/// as non-finite otherwise; either way the sample is done. (Always inlined: left out of line,
/// it was a call per finishing lane of a wave.)
#[inline(always)]
pub(super) fn record_sample(
    film: &mut FilmWriter,
    source: &mut SampleSource,
    stats: &mut WorkerStats,
    pixel: u32,
    sample: u32,
    radiance: glam::Vec3,
) {
    if radiance.is_finite() {
        film.add_sample(pixel, radiance);
    } else {
        stats.record_nonfinite(pixel, sample);
    }
    stats.samples += 1;
    source.sample_done();
}

impl WorkQueue {
    /// The items of a `size` = (width, height) image in tiles of `tile` pixels for `samples` =
    /// (first index, count, stride), `per_pass` sample indices per pass.
    fn new(
        size: (u32, u32),
        tile: u32,
        samples: (u32, u32, u32),
        per_pass: u32,
        deadline: Option<Instant>,
    ) -> WorkQueue {
        let (width, height) = size;
        let (first, spp, stride) = samples;
        let tile = tile.max(1);
        let tiles_x = width.div_ceil(tile);
        let tiles = tiles_x as u64 * height.div_ceil(tile) as u64;
        let per_pass = per_pass.max(1);
        let passes = spp.div_ceil(per_pass) as u64;
        WorkQueue {
            next: AtomicU64::new(0),
            tiles_x,
            tiles,
            items: tiles * passes,
            tile,
            first,
            end: (first as u64 + spp as u64 * stride as u64).min(u32::MAX as u64) as u32,
            stride,
            per_pass,
            width,
            height,
            deadline,
        }
    }
}

/// The work items of a render and the shared counter that hands them out.
pub(super) struct WorkQueue {
    next: AtomicU64,
    tiles_x: u32,
    tiles: u64,
    /// Item count, or `u64::MAX` for a time-limited render without a sample count.
    items: u64,
    tile: u32,
    /// The first sample index of every pixel.
    first: u32,
    /// One past the last sample index of every pixel.
    end: u32,
    /// Step between sample indices.
    stride: u32,
    per_pass: u32,
    width: u32,
    height: u32,
    deadline: Option<Instant>,
}

impl WorkQueue {
    fn take(&self, control: &RenderControl) -> Option<Item> {
        if control.cancel.load(Ordering::Relaxed)
            || self.deadline.is_some_and(|d| Instant::now() >= d)
        {
            return None;
        }
        let i = self.next.fetch_add(1, Ordering::Relaxed);
        if i >= self.items {
            return None;
        }
        let pass = i / self.tiles;
        let t = (i % self.tiles) as u32;
        let (tx, ty) = (t % self.tiles_x, t / self.tiles_x);
        let span = self.per_pass as u64 * self.stride as u64;
        let s0 = (self.first as u64 + pass * span).min(u32::MAX as u64) as u32;
        let s1 = (s0 as u64 + span).min(self.end as u64) as u32;
        let x0 = tx * self.tile;
        let y0 = ty * self.tile;
        Some(Item {
            x0,
            x1: (x0 + self.tile).min(self.width),
            y1: (y0 + self.tile).min(self.height),
            s1,
            x: x0,
            y: y0,
            s: s0,
            y0,
        })
    }
}

/// One tile for one pass, iterated sample-major then row-major.
#[derive(Clone, Copy, Debug)]
struct Item {
    x0: u32,
    x1: u32,
    y0: u32,
    y1: u32,
    s1: u32,
    x: u32,
    y: u32,
    s: u32,
}

/// A worker's supply of (pixel, sample) pairs.
pub struct SampleSource<'a> {
    queue: &'a WorkQueue,
    /// A single sample to replay instead of the queue's items.
    single: Option<Option<(u32, u32)>>,
    control: &'a RenderControl,
    item: Option<Item>,
    done_unreported: u64,
}

impl SampleSource<'_> {
    /// The next sample to start, or `None` when the render has no more to start.
    #[inline]
    pub fn next_sample(&mut self) -> Option<(u32, u32)> {
        if let Some(one) = &mut self.single {
            return one.take();
        }
        loop {
            if let Some(it) = &mut self.item {
                if it.s < it.s1 {
                    let r = (it.y * self.queue.width + it.x, it.s);
                    it.x += 1;
                    if it.x == it.x1 {
                        it.x = it.x0;
                        it.y += 1;
                        if it.y == it.y1 {
                            it.y = it.y0;
                            it.s = it.s.saturating_add(self.queue.stride);
                        }
                    }
                    return Some(r);
                }
            }
            self.item = Some(self.queue.take(self.control)?);
        }
    }

    /// Counts a finished sample for progress reporting.
    #[inline]
    pub fn sample_done(&mut self) {
        self.done_unreported += 1;
        if self.done_unreported >= 1024 {
            self.flush();
        }
    }

    fn flush(&mut self) {
        self.control
            .samples_done
            .fetch_add(self.done_unreported, Ordering::Relaxed);
        self.done_unreported = 0;
    }
}

/// Renders `scene` with `settings` into `film` through `tracer`.
///
/// Returns when every sample is done, the time limit has passed, or `control.cancel` was set;
/// samples already started always finish, so the film holds every sample counted.
pub fn render(
    scene: &ShadingScene,
    settings: &RenderSettings,
    tracer: &dyn Tracer,
    film: &Film,
    options: &RenderOptions,
    control: &RenderControl,
) -> RenderStats {
    let start = Instant::now();
    // `auto` becomes the technique the plan picks; nothing below sees it.
    let resolved;
    let settings = if settings.integrator == IntegratorKind::Auto {
        resolved = RenderSettings {
            integrator: crate::plan::technique(scene, settings, tracer),
            ..settings.clone()
        };
        &resolved
    } else {
        settings
    };
    let deadline = options.time_limit.map(|t| start + t);
    let stride = options.sample_stride.max(1);
    let queue = WorkQueue::new(
        (settings.width, settings.height),
        options.tile_size,
        (options.first_sample, settings.spp, stride),
        options.samples_per_pass,
        deadline,
    );
    let mut ctx = RenderContext::new(scene, settings, film);
    ctx.strategies = options.strategies.as_deref();
    let threads = options.threads.clamp(1, MAX_THREADS);
    let waves = options.waves_per_worker.max(1);
    let wave_size = options.wave_size.clamp(1, MAX_WAVE_SIZE);
    let materials = MaterialLanes::new(scene);
    let kind = WaveKind {
        shading: Shading {
            materials: &materials,
            lane_kernels: options.wide_shading,
        },
        size: wave_size,
        isa: options.isa,
        own_film: FilmWriter::own_bytes(film) * threads as u64 <= OWN_FILM_BUDGET,
    };
    let mut totals = WorkerStats::default();
    if settings.integrator == IntegratorKind::Combinatorial {
        let threads = combinatorial(
            &ctx,
            tracer,
            control,
            (threads, waves, kind),
            options,
            deadline,
            &mut totals,
        );
        return RenderStats {
            wall: start.elapsed(),
            threads,
            tracer: tracer.name(),
            stopped_early: totals.samples
                < settings.width as u64 * settings.height as u64 * settings.spp as u64,
            totals,
            wide_shading: options.wide_shading,
            lanes: path::lanes(options.isa),
            integrator: settings.integrator,
        };
    }
    let threads = std::thread::scope(|s| {
        let run = || worker(&ctx, tracer, &queue, control, waves, kind);
        // A thread the system refuses (too many threads, too little memory) is not a failure:
        // the render runs on those it got, or on this thread when it got none.
        let handles: Vec<_> = (0..threads)
            .map_while(|i| {
                std::thread::Builder::new()
                    .name(format!("tandem-worker-{i}"))
                    .spawn_scoped(s, run)
                    .ok()
            })
            .collect();
        if handles.is_empty() {
            totals.merge(&run());
            return 1;
        }
        let spawned = handles.len();
        for h in handles {
            match h.join() {
                Ok(st) => totals.merge(&st),
                Err(e) => std::panic::resume_unwind(e),
            }
        }
        spawned
    });
    let stopped_early =
        totals.samples < settings.width as u64 * settings.height as u64 * settings.spp as u64;
    RenderStats {
        wall: start.elapsed(),
        threads,
        tracer: tracer.name(),
        totals,
        stopped_early,
        wide_shading: options.wide_shading,
        lanes: path::lanes(options.isa),
        integrator: settings.integrator,
    }
}

/// The waves a worker runs (their shading, size and instruction set), and whether it keeps its
/// own copy of the film's sums.
#[derive(Clone, Copy)]
struct WaveKind<'a> {
    shading: Shading<'a>,
    size: usize,
    isa: Isa,
    own_film: bool,
}

/// Workers keep their own copies of the film's sums (plain adds instead of atomic ones, merged
/// when they end) while all copies together take at most this many bytes.
const OWN_FILM_BUDGET: u64 = 256 << 20;

/// A worker's wave, of the technique the render runs.
enum Wave {
    /// Eye paths ([`path`]).
    Path(PathWave),
    /// Light paths ([`super::light_tracing`]).
    Light(LightWave),
    /// Light and eye subpaths, every strategy or two-way ([`super::bdpt`]).
    Bidirectional(BdptWave),
}

fn worker(
    ctx: &RenderContext,
    tracer: &dyn Tracer,
    queue: &WorkQueue,
    control: &RenderControl,
    waves: usize,
    kind: WaveKind,
) -> WorkerStats {
    let mut stats = WorkerStats::default();
    let mut source = SampleSource {
        queue,
        single: None,
        control,
        item: None,
        done_unreported: 0,
    };
    let mut film = if kind.own_film {
        FilmWriter::own(ctx.film)
    } else {
        FilmWriter::Shared(ctx.film)
    };
    let mut q = tracer.queue();
    let mut wave: Vec<Wave> = (0..waves)
        .map(|_| match ctx.settings.integrator {
            // (`render` resolved `auto`; the path tracer is its fallback all the same.)
            IntegratorKind::Path | IntegratorKind::Auto => {
                Wave::Path(PathWave::new(kind.size, kind.isa))
            }
            IntegratorKind::LightTracing => Wave::Light(LightWave::new(kind.size)),
            // (`render` runs combinatorial BDPT's stages itself; this is never reached for it.)
            k @ (IntegratorKind::Bidirectional
            | IntegratorKind::TwoWay
            | IntegratorKind::Combinatorial) => Wave::Bidirectional(BdptWave::new(
                kind.size,
                ctx.settings.max_depth,
                k == IntegratorKind::TwoWay,
                kind.isa,
            )),
        })
        .collect();
    for (tag, w) in wave.iter_mut().enumerate() {
        let t = Instant::now();
        let b = match w {
            Wave::Path(w) => w.start(ctx, &mut source),
            Wave::Light(w) => w.start(ctx, &mut source, &mut film, &mut stats),
            Wave::Bidirectional(w) => {
                w.start(ctx, &mut Stage::Full, &mut source, &mut film, &mut stats)
            }
        };
        stats.shade_time += t.elapsed();
        submit(&mut *q, tag, b, &mut stats);
    }
    loop {
        let t = Instant::now();
        let Some((tag, batch)) = q.receive() else {
            break;
        };
        stats.wait_time += t.elapsed();
        let t = Instant::now();
        let next = match &mut wave[tag] {
            Wave::Path(w) => {
                w.advance(ctx, kind.shading, batch, &mut source, &mut film, &mut stats)
            }
            Wave::Light(w) => w.advance(ctx, batch, &mut source, &mut film, &mut stats),
            Wave::Bidirectional(w) => w.advance(
                ctx,
                kind.shading,
                &mut Stage::Full,
                batch,
                &mut source,
                &mut film,
                &mut stats,
            ),
        };
        stats.shade_time += t.elapsed();
        submit(&mut *q, tag, next, &mut stats);
    }
    film.flush();
    source.flush();
    stats
}

/// Hands `batch` (unless empty) to the tracer's queue under `tag`, counting it.
fn submit(q: &mut dyn TraceQueue, tag: usize, batch: RayBatch, stats: &mut WorkerStats) {
    if batch.is_empty() {
        return;
    }
    stats.closest_rays += batch.closest.len() as u64;
    stats.shadow_rays += batch.shadow.len() as u64;
    stats.batches += 1;
    let t = Instant::now();
    q.submit(tag, batch);
    stats.submit_time += t.elapsed();
}

/// What the workers of a combinatorial BDPT render share.
struct PoolShared<'a> {
    /// Every worker meets every other between the stages (set once the threads have
    /// started: the barrier counts those the system granted).
    barrier: OnceLock<Barrier>,
    /// Set (by the last worker at a barrier) when no further sample index is to be rendered.
    stop: AtomicBool,
    /// Sample indices finished or in progress.
    round: AtomicU32,
    /// The work of the current sample index: its pool's light subpaths (a "pixel" per path),
    /// and its eye subpaths (every pixel).
    queues: RwLock<(WorkQueue, WorkQueue)>,
    /// Per path of the pool: where its vertices lie.
    index: Vec<AtomicU64>,
    /// Per worker: the pool vertices it traced.
    bufs: Vec<RwLock<Vec<LightVertex>>>,
    ctx: &'a RenderContext<'a>,
    options: &'a RenderOptions,
    deadline: Option<Instant>,
    control: &'a RenderControl,
}

impl PoolShared<'_> {
    /// The two queues of sample index `first_sample + round · stride`.
    fn queues(&self, round: u32) -> (WorkQueue, WorkQueue) {
        let s = self.ctx.settings;
        let stride = self.options.sample_stride.max(1);
        let index = (self.options.first_sample as u64 + round as u64 * stride as u64)
            .min(u32::MAX as u64) as u32;
        let paths = self.index.len() as u32;
        (
            WorkQueue::new((paths, 1), 1024, (index, 1, stride), 1, self.deadline),
            WorkQueue::new(
                (s.width, s.height),
                self.options.tile_size,
                (index, 1, stride),
                1,
                self.deadline,
            ),
        )
    }
}

/// Runs a combinatorial BDPT render (`threads`, waves per worker, their kind), adding the
/// workers' counts to `totals`; returns the threads that ran.
///
/// Sample index by sample index: first the pool of that index (light subpaths keyed by
/// (path, sample index), traced by every worker, joined to the lens), then, after every worker
/// has finished its part, the eye subpaths of every pixel for that index, joined to light
/// subpaths chosen from the pool. The pool is a function of the sample index alone, so the
/// image does not depend on tiles, threads, tracers, or the share of sample indices a shard
/// renders.
fn combinatorial(
    ctx: &RenderContext,
    tracer: &dyn Tracer,
    control: &RenderControl,
    (threads, waves, kind): (usize, usize, WaveKind),
    options: &RenderOptions,
    deadline: Option<Instant>,
    totals: &mut WorkerStats,
) -> usize {
    let s = ctx.settings;
    let paths = s.pool_paths() as usize;
    let mut shared = PoolShared {
        barrier: OnceLock::new(),
        stop: AtomicBool::new(false),
        round: AtomicU32::new(0),
        queues: RwLock::new((
            WorkQueue::new((1, 1), 1, (0, 1, 1), 1, None),
            WorkQueue::new((1, 1), 1, (0, 1, 1), 1, None),
        )),
        index: (0..paths).map(|_| AtomicU64::new(0)).collect(),
        bufs: (0..threads).map(|_| RwLock::new(Vec::new())).collect(),
        ctx,
        options,
        deadline,
        control,
    };
    *shared.queues.get_mut().unwrap_or_else(|e| e.into_inner()) = shared.queues(0);
    let shared = &shared;
    std::thread::scope(|sc| {
        let handles: Vec<_> = (0..threads)
            .map_while(|i| {
                std::thread::Builder::new()
                    .name(format!("tandem-worker-{i}"))
                    .spawn_scoped(sc, move || pool_worker(shared, tracer, i, waves, kind))
                    .ok()
            })
            .collect();
        let n = handles.len().max(1);
        let _ = shared.barrier.set(Barrier::new(n));
        if handles.is_empty() {
            totals.merge(&pool_worker(shared, tracer, 0, waves, kind));
            return 1;
        }
        for h in &handles {
            h.thread().unpark();
        }
        for h in handles {
            match h.join() {
                Ok(st) => totals.merge(&st),
                Err(e) => std::panic::resume_unwind(e),
            }
        }
        n
    })
}

/// Worker `me` of a combinatorial BDPT render.
fn pool_worker(
    shared: &PoolShared,
    tracer: &dyn Tracer,
    me: usize,
    waves: usize,
    kind: WaveKind,
) -> WorkerStats {
    // Wait until every thread has started and the barrier knows how many did.
    let barrier = loop {
        if let Some(b) = shared.barrier.get() {
            break b;
        }
        std::thread::park();
    };
    let ctx = shared.ctx;
    let control = shared.control;
    let mut stats = WorkerStats::default();
    let mut film = if kind.own_film {
        FilmWriter::own(ctx.film)
    } else {
        FilmWriter::Shared(ctx.film)
    };
    let mut q = tracer.queue();
    let mut wave: Vec<BdptWave> = (0..waves)
        .map(|_| BdptWave::new(kind.size, ctx.settings.max_depth, false, kind.isa))
        .collect();
    let wait = || barrier.wait().is_leader();
    loop {
        {
            let queues = shared.queues.read().unwrap_or_else(|e| e.into_inner());
            let mut buf = shared.bufs[me].write().unwrap_or_else(|e| e.into_inner());
            buf.clear();
            let mut stage = Stage::PoolLight(PoolSink {
                buf: &mut buf,
                index: &shared.index,
                worker: me as u32,
            });
            let mut source = SampleSource::new(&queues.0, control);
            run_stage(
                ctx,
                kind.shading,
                &mut wave,
                &mut *q,
                &mut stage,
                &mut source,
                &mut film,
                &mut stats,
            );
            source.flush();
        }
        wait();
        {
            let queues = shared.queues.read().unwrap_or_else(|e| e.into_inner());
            let guards: Vec<_> = shared
                .bufs
                .iter()
                .map(|b| b.read().unwrap_or_else(|e| e.into_inner()))
                .collect();
            let view = PoolView {
                bufs: guards.iter().map(|g| g.as_slice()).collect(),
                index: &shared.index,
            };
            let mut stage = Stage::PoolEye(&view);
            let mut source = SampleSource::new(&queues.1, control);
            run_stage(
                ctx,
                kind.shading,
                &mut wave,
                &mut *q,
                &mut stage,
                &mut source,
                &mut film,
                &mut stats,
            );
            source.flush();
        }
        if wait() {
            // Every worker is between the stages: the last to arrive sets up the next index.
            let round = shared.round.load(Ordering::Relaxed) + 1;
            let stop = round >= ctx.settings.spp
                || control.cancel.load(Ordering::Relaxed)
                || shared.deadline.is_some_and(|d| Instant::now() >= d);
            if stop {
                shared.stop.store(true, Ordering::Relaxed);
            } else {
                shared.round.store(round, Ordering::Relaxed);
                *shared.queues.write().unwrap_or_else(|e| e.into_inner()) = shared.queues(round);
            }
        }
        wait();
        if shared.stop.load(Ordering::Relaxed) {
            break;
        }
    }
    film.flush();
    stats
}

/// Runs `waves` through one stage of combinatorial BDPT until `source` has no more work and
/// every ray is answered.
#[allow(clippy::too_many_arguments)]
fn run_stage(
    ctx: &RenderContext,
    shading: Shading,
    waves: &mut [BdptWave],
    q: &mut dyn TraceQueue,
    stage: &mut Stage,
    source: &mut SampleSource,
    film: &mut FilmWriter,
    stats: &mut WorkerStats,
) {
    for (tag, w) in waves.iter_mut().enumerate() {
        let t = Instant::now();
        let b = w.start(ctx, stage, source, film, stats);
        stats.shade_time += t.elapsed();
        submit(q, tag, b, stats);
    }
    while let Some((tag, batch)) = {
        let t = Instant::now();
        let r = q.receive();
        stats.wait_time += t.elapsed();
        r
    } {
        let t = Instant::now();
        let next = waves[tag].advance(ctx, shading, stage, batch, source, film, stats);
        stats.shade_time += t.elapsed();
        submit(q, tag, next, stats);
    }
}

impl<'a> SampleSource<'a> {
    fn new(queue: &'a WorkQueue, control: &'a RenderControl) -> Self {
        SampleSource {
            queue,
            single: None,
            control,
            item: None,
            done_unreported: 0,
        }
    }
}

/// Renders one sample alone and returns its radiance (NaN and all), for replaying a sample that
/// a render reported as non-finite. The result equals that sample's contribution in the render.
pub fn replay_sample(
    scene: &ShadingScene,
    settings: &RenderSettings,
    tracer: &dyn Tracer,
    pixel: u32,
    sample: u32,
) -> glam::Vec3 {
    replay_with(scene, settings, tracer, pixel, sample, &mut NoLog)
}

/// Why [`replay_path`] cannot replay a sample.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReplayError {
    /// The pixel lies outside the image.
    #[error("pixel ({x}, {y}) is outside the {width} × {height} image")]
    PixelOutside {
        /// Column asked for.
        x: u32,
        /// Row asked for.
        y: u32,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
    },
    /// The technique is not the path tracer.
    #[error(
        "only the path tracer (pt) records its paths; this render runs {0} (choose pt with \
         --integrator pt)"
    )]
    Technique(IntegratorKind),
}

/// Renders sample `sample` of pixel `(x, y)` alone through the path tracer's wave, recording
/// each vertex ([`PathLog`]): the same computation as in a render, so
/// [`PathLog::film_value`] equals that sample's contribution to the film (and
/// [`replay_sample`]'s answer). `settings.integrator` must be the path tracer (or `auto`
/// resolving to it).
pub fn replay_path(
    scene: &ShadingScene,
    settings: &RenderSettings,
    tracer: &dyn Tracer,
    (x, y): (u32, u32),
    sample: u32,
) -> Result<PathLog, ReplayError> {
    if x >= settings.width || y >= settings.height {
        return Err(ReplayError::PixelOutside {
            x,
            y,
            width: settings.width,
            height: settings.height,
        });
    }
    let kind = crate::plan::technique(scene, settings, tracer);
    if kind != IntegratorKind::Path {
        return Err(ReplayError::Technique(kind));
    }
    let pixel = y * settings.width + x;
    let mut log = PathLog {
        pixel,
        sample,
        ..PathLog::default()
    };
    log.film_value = replay_with(scene, settings, tracer, pixel, sample, &mut log);
    Ok(log)
}

/// [`replay_sample`] with the recorder `rec`.
fn replay_with<R: Recorder>(
    scene: &ShadingScene,
    settings: &RenderSettings,
    tracer: &dyn Tracer,
    pixel: u32,
    sample: u32,
    rec: &mut R,
) -> glam::Vec3 {
    let film = Film::new(settings.width, settings.height);
    let queue = WorkQueue {
        next: AtomicU64::new(0),
        tiles_x: 1,
        tiles: 1,
        items: 0,
        tile: 1,
        first: 0,
        end: 0,
        stride: 1,
        per_pass: 1,
        width: settings.width,
        height: settings.height,
        deadline: None,
    };
    let control = RenderControl::default();
    let mut source = SampleSource {
        queue: &queue,
        single: Some(Some((pixel, sample))),
        control: &control,
        item: None,
        done_unreported: 0,
    };
    let ctx = RenderContext::new(scene, settings, &film);
    let mut stats = WorkerStats::default();
    let mut writer = FilmWriter::Shared(&film);
    let materials = MaterialLanes::new(scene);
    let shading = Shading {
        materials: &materials,
        lane_kernels: true,
    };
    let mut wave = PathWave::new(1, isa::active());
    let mut batch = wave.start(&ctx, &mut source);
    while !batch.is_empty() || !wave.is_empty() {
        tracer.trace(&mut batch);
        batch = wave.advance_with(
            &ctx,
            shading,
            batch,
            &mut source,
            &mut writer,
            &mut stats,
            rec,
        );
    }
    if stats.nonfinite > 0 {
        return glam::Vec3::NAN;
    }
    film.image()[pixel as usize]
}
