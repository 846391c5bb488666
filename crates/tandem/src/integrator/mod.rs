//! Integrators and the driver that runs them.
//!
//! - [`driver`]: worker threads, work items (tiles × passes), waves in flight, statistics: how a
//!   render runs, whatever technique it runs.
//! - [`context`]: what every technique reads while it shades (scene, settings, film, camera).
//! - [`path`]: unidirectional path tracing as one wave that advances its paths in stages, with
//!   lane-wide kernels per BSDF kind.
//! - [`light_tracing`]: light paths from the emitters, every vertex joined to the camera.
//! - [`bdpt`]: bidirectional path tracing, every (s, t) strategy, Veach's power heuristic in
//!   Georgiev's recursive form; two-way path tracing and combinatorial BDPT (a pool of light
//!   subpaths per sample index shared by every pixel) on the same wave, its Lambertian
//!   vertices and connections shaded in lanes.
//! - `diffuse_lanes` (private): the Lambertian vertex `N` lanes at a time (light sample, BSDF
//!   value and densities, cosine-weighted direction), shared by both waves' lane kernels.
//!
//! - [`path_log`]: the record of one path tracer sample, vertex by vertex, for a person
//!   (`tandem render --debug-pixel`).
//!
//! Every random number is keyed by (seed, pixel, sample, dimension) and the film accumulates
//! exactly, so the image does not depend on the thread count, the wave size, or which tracer
//! answered.

pub mod bdpt;
pub mod context;
mod diffuse_lanes;
pub mod driver;
pub mod light_tracing;
pub mod path;
pub mod path_log;
pub mod progressive;
pub mod strategies;

pub use context::RenderContext;
pub use driver::{
    render, replay_path, replay_sample, RenderControl, RenderOptions, RenderStats, ReplayError,
    WorkerStats, MAX_THREADS, MAX_WAVE_SIZE,
};
