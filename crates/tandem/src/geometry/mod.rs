//! Geometry shared by every part of the renderer: rays, hits, triangles, bounds, and robust
//! spawning of rays from surfaces.

mod ray;
pub mod spawn;
pub mod triangle;

pub use ray::{Hit, Ray};
pub use triangle::{triangle_area, Triangle};
