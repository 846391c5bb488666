//! Unidirectional path tracing with next-event estimation and MIS, as a batched state machine.
//!
//! A [`PathWave`] holds a fixed-size array of paths. Each step it receives the traced batch it
//! submitted last time (one extension ray per path, plus the shadow ray of the light sample taken
//! at the path's last vertex), shades every path, and returns the next batch. A path that ends
//! is splatted to the film and its slot regenerates the next camera sample at once, so the wave
//! stays full. Per-path state is fixed (no vertex storage).
//!
//! Estimator (Veach 1997, ch. 9): at each vertex, one light sample weighted by the power
//! heuristic against BSDF sampling, and the emission found by the BSDF-sampled ray weighted by
//! the power heuristic against light sampling. Path length counts segments, as Mitsuba's
//! `max_depth` does: `max_depth = 1` sees emitters directly and nothing else.

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use glam::Vec3;

use super::{record_sample, SampleSource, WorkerStats};
use crate::bsdf::TransportMode;
use crate::film::{Film, FilmWriter};
use crate::geometry::spawn::{spawn_ray, spawn_ray_to};
use crate::geometry::Ray;
use crate::interaction::ShadingScene;
use crate::rng::SampleKey;
use crate::sampling::power_heuristic;
use crate::scene::{FilmRays, RenderSettings};
use crate::tracer::RayBatch;

const NONE: u32 = u32::MAX;
/// Random dimensions used by the camera (pixel jitter).
pub(super) const CAMERA_DIMS: u32 = 2;
/// Random dimensions used per path vertex: light choice, light point (2), BSDF lobe, BSDF
/// direction (2), Russian roulette, and one spare.
pub(super) const VERTEX_DIMS: u32 = 8;

/// The state of one path between two traced batches.
#[derive(Clone, Copy, Debug)]
struct Path {
    pixel: u32,
    sample: u32,
    /// The random-number key of (seed, pixel, sample), computed once.
    key: SampleKey,
    /// Segments traced so far, including the one in flight (camera ray = 1).
    depth: u32,
    throughput: Vec3,
    radiance: Vec3,
    /// Light-sample contribution waiting for its shadow ray's answer.
    pending: Vec3,
    /// Solid-angle density of the BSDF sample that produced the ray in flight.
    prev_pdf: f32,
    prev_delta: bool,
    /// Index of the extension ray in the batch, or `NONE` when the path only waits for its
    /// shadow ray before it ends.
    ray: u32,
    /// Index of the shadow ray in the batch, or `NONE`.
    shadow: u32,
}

/// Everything a wave needs to shade, shared by the worker's waves.
pub struct PathContext<'a> {
    /// Scene, lights, plan.
    pub scene: &'a ShadingScene<'a>,
    /// Settings (image size, depth, roulette, seed).
    pub settings: &'a RenderSettings,
    /// Where finished samples go.
    pub film: &'a Film,
    /// The camera prepared for the image size.
    pub camera: FilmRays,
}

impl<'a> PathContext<'a> {
    /// The context of a render of `scene` with `settings` into `film`.
    pub fn new(scene: &'a ShadingScene<'a>, settings: &'a RenderSettings, film: &'a Film) -> Self {
        PathContext {
            scene,
            settings,
            film,
            camera: scene
                .scene
                .camera
                .film_rays(settings.width, settings.height),
        }
    }
}

/// A wave of paths traced together.
pub struct PathWave {
    capacity: usize,
    paths: Vec<Path>,
    next: Vec<Path>,
    spare: RayBatch,
}

impl PathWave {
    /// An empty wave of at most `capacity` paths.
    pub fn new(capacity: usize) -> Self {
        PathWave {
            capacity,
            paths: Vec::with_capacity(capacity),
            next: Vec::with_capacity(capacity),
            spare: RayBatch::default(),
        }
    }

    /// Fills the wave with camera paths and returns the first batch (empty when the source is
    /// exhausted).
    pub fn start(&mut self, ctx: &PathContext, source: &mut SampleSource) -> RayBatch {
        let mut batch = std::mem::take(&mut self.spare);
        batch.clear();
        self.paths.clear();
        while self.paths.len() < self.capacity {
            let Some((pixel, sample)) = source.next_sample() else {
                break;
            };
            let p = camera_path(ctx, pixel, sample, &mut batch);
            self.paths.push(p);
        }
        batch
    }

    /// Shades the traced `batch`, ends and regenerates paths, and returns the next batch.
    pub fn advance(
        &mut self,
        ctx: &PathContext,
        batch: RayBatch,
        source: &mut SampleSource,
        film: &mut FilmWriter,
        stats: &mut WorkerStats,
    ) -> RayBatch {
        let mut out = std::mem::take(&mut self.spare);
        out.clear();
        self.next.clear();
        let settings = ctx.settings;
        let scene = ctx.scene;
        let lights = &scene.lights;
        let has_lights = scene.plan.has_lights();
        let has_env = scene.plan.environment.is_some();
        for i in 0..self.paths.len() {
            let mut path = self.paths[i];
            if path.shadow != NONE && batch.occluded[path.shadow as usize] == 0 {
                path.radiance += path.pending;
            }
            path.shadow = NONE;
            if path.ray == NONE {
                self.finish(path, source, film, stats);
                continue;
            }
            let ray = batch.closest[path.ray as usize];
            let hit = batch.hits[path.ray as usize];
            path.ray = NONE;
            let dir = ray.d();
            if !hit.is_hit() {
                if has_env {
                    let le = lights.environment_radiance(dir);
                    let w = if path.depth == 1 || path.prev_delta {
                        1.0
                    } else {
                        power_heuristic(path.prev_pdf, lights.pdf_environment(dir))
                    };
                    path.radiance += path.throughput * le * w;
                }
                self.finish(path, source, film, stats);
                continue;
            }
            let sp = scene.surface(&hit);
            let wo = -dir;
            let le = sp.emitted(wo);
            if le != Vec3::ZERO {
                let w = if path.depth == 1 || path.prev_delta {
                    1.0
                } else {
                    power_heuristic(
                        path.prev_pdf,
                        lights.pdf_area_light(hit.prim, ray.o(), sp.p),
                    )
                };
                path.radiance += path.throughput * le * w;
            }
            if path.depth >= settings.max_depth {
                self.finish(path, source, film, stats);
                continue;
            }
            let key = path.key;
            let base = CAMERA_DIMS + (path.depth - 1) * VERTEX_DIMS;
            let bsdf_is_delta = sp.scatter.bsdf.is_delta();

            // Next-event estimation.
            if has_lights && !bsdf_is_delta {
                if let Some(ls) = lights.sample(sp.p, key.uniform(base), key.uniform2(base + 1)) {
                    let (f, pdf_bsdf) = sp.scatter.eval_cos_pdf(wo, ls.wi, TransportMode::Radiance);
                    if f != Vec3::ZERO && ls.pdf_solid_angle > 0.0 {
                        let w = power_heuristic(ls.pdf_solid_angle, pdf_bsdf);
                        let c = path.throughput * f * ls.radiance * (w / ls.pdf_solid_angle);
                        if c != Vec3::ZERO {
                            let r = if ls.is_environment {
                                spawn_ray(sp.p, sp.p_error, sp.ng, ls.wi)
                            } else {
                                spawn_ray_to(sp.p, sp.p_error, sp.ng, ls.p, ls.p_error, ls.n)
                            };
                            path.pending = c;
                            path.shadow = out.shadow.len() as u32;
                            out.shadow.push(r);
                        }
                    }
                }
            }

            // BSDF sampling for the next segment.
            let Some((wi, weight, s)) = sp.scatter.sample(
                wo,
                key.uniform(base + 3),
                key.uniform2(base + 4),
                TransportMode::Radiance,
            ) else {
                self.finish(path, source, film, stats);
                continue;
            };
            path.throughput *= weight;
            path.prev_pdf = s.pdf;
            path.prev_delta = s.is_delta;
            if let Some(rr) = settings.rr_depth {
                if path.depth >= rr {
                    let q = path.throughput.max_element().min(0.95);
                    if !(key.uniform(base + 6) < q) {
                        self.finish(path, source, film, stats);
                        continue;
                    }
                    path.throughput /= q;
                }
            }
            if path.throughput == Vec3::ZERO {
                self.finish(path, source, film, stats);
                continue;
            }
            path.depth += 1;
            path.ray = out.closest.len() as u32;
            out.closest.push(spawn_ray(sp.p, sp.p_error, sp.ng, wi));
            self.next.push(path);
        }
        // Keep the wave full with new camera samples.
        while self.next.len() < self.capacity {
            let Some((pixel, sample)) = source.next_sample() else {
                break;
            };
            let p = camera_path(ctx, pixel, sample, &mut out);
            self.next.push(p);
        }
        std::mem::swap(&mut self.paths, &mut self.next);
        self.spare = batch;
        out
    }

    /// Ends `path`: it waits one more batch if its shadow ray is in flight, else its radiance
    /// goes to the film.
    #[inline]
    fn finish(
        &mut self,
        path: Path,
        source: &mut SampleSource,
        film: &mut FilmWriter,
        stats: &mut WorkerStats,
    ) {
        if path.shadow != NONE {
            self.next.push(path);
            return;
        }
        record_sample(film, source, stats, path.pixel, path.sample, path.radiance);
    }

    /// Whether the wave has no path left.
    pub fn is_empty(&self) -> bool {
        self.paths.is_empty()
    }
}

/// The camera ray of the sample keyed `key` in pixel `pixel`: a box-filtered jittered position
/// in the pixel from dimensions 0 and 1.
#[inline]
pub(super) fn camera_ray(ctx: &PathContext, key: SampleKey, pixel: u32) -> Ray {
    let s = ctx.settings;
    let j = key.uniform2(0);
    let x = (pixel % s.width) as f32 + j.x;
    let y = (pixel / s.width) as f32 + j.y;
    ctx.camera.generate(x, y)
}

/// A new path for sample `sample` of pixel `pixel`, its camera ray pushed onto `batch`.
#[inline]
fn camera_path(ctx: &PathContext, pixel: u32, sample: u32, batch: &mut RayBatch) -> Path {
    let key = SampleKey::new(ctx.settings.seed, pixel, sample);
    let idx = batch.closest.len() as u32;
    batch.closest.push(camera_ray(ctx, key, pixel));
    Path {
        pixel,
        sample,
        key,
        depth: 1,
        throughput: Vec3::ONE,
        radiance: Vec3::ZERO,
        pending: Vec3::ZERO,
        prev_pdf: 0.0,
        prev_delta: false,
        ray: idx,
        shadow: NONE,
    }
}
