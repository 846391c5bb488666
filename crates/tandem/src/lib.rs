//! # Tandem
//!
//! A physically based renderer in which CPU threads shade and sample while a tracer (the CPU BVH
//! here, a GPU in `tandem-gpu`) answers batches of ray queries.
//!
//! Data flows one way: [`scene`] → [`plan`] → [`accel`] → [`integrator`] ↔ [`tracer`] →
//! [`film`]. See `docs/design.md` for the shape of the system.
//!
//! # Rendering in one call
//!
//! [`Renderer`] loads a scene, checks its settings, builds the CPU BVH and runs the driver:
//!
//! ```no_run
//! let image = tandem::Renderer::from_path("scenes/cornell-box.toml")?.spp(16).render()?;
//! image.write_exr("cornell.exr")?;
//! # Ok::<(), tandem::RenderError>(())
//! ```
//!
//! The parts it puts together stay public for programs that need them: [`scene::load`],
//! [`interaction::ShadingScene`], [`accel::Bvh`], [`tracer::CpuTracer`] (or any
//! [`tracer::Tracer`]), [`film::Film`] and [`integrator::render`]. The crate's `examples/`
//! show each way in: a file, a scene built in code, a custom tracer, and the GPU.
//!
//! # Speed
//!
//! The hot loops choose their instruction set when they run ([`isa`]): AVX-512 copies where
//! the processor has it, and AVX2 + FMA copies of the wave, the ray packets and the BVH walk in
//! a build that does not enable AVX2 itself, as a dependent crate's default build does not (the
//! workspace's `x86-64-v3` flag in `.cargo/config.toml` is not inherited). Those copies run the
//! same intrinsics as the `tandem` command's build, so a dependent crate's default build
//! renders as fast as the command (`examples/embed_bench.rs`; figures in
//! `docs/performance.md`), and the image is the same bit for bit.

#![warn(missing_docs)]

pub mod accel;
pub mod bsdf;
/// Test support: the chi-square harness of the BSDF and light sampling tests (not API).
#[doc(hidden)]
pub mod chi2;
pub mod film;
pub mod geometry;
mod input;
pub mod integrator;
pub mod interaction;
pub mod isa;
pub mod lanes;
pub mod light;
pub mod material;
pub mod metric;
pub mod plan;
pub mod rayfile;
pub mod renderer;
pub mod rng;
pub mod sampling;
pub mod scene;
pub mod shard;
/// Test support: where the shared test data lives (not API).
#[doc(hidden)]
pub mod testdata;
pub mod texture;
pub mod tracer;

pub use renderer::{Image, RenderError, Renderer};
