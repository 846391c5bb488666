//! # Tandem
//!
//! A physically based renderer in which CPU threads shade and sample while a tracer (the CPU BVH
//! here, a GPU in `tandem-gpu`) answers batches of ray queries.
//!
//! Data flows one way: [`scene`] → [`plan`] → [`accel`] → [`integrator`] ↔ [`tracer`] →
//! [`film`]. See `docs/design.md` for the shape of the system.

pub mod accel;
pub mod bsdf;
pub mod chi2;
pub mod film;
pub mod geometry;
pub mod integrator;
pub mod interaction;
pub mod isa;
pub mod lanes;
pub mod light;
pub mod material;
pub mod plan;
pub mod rayfile;
pub mod rng;
pub mod sampling;
pub mod scene;
pub mod testdata;
pub mod texture;
pub mod tracer;
