//! Rays and hit records: the two structs that cross the batch interface.
//!
//! Both are `#[repr(C)]` and [`bytemuck::Pod`] so a batch uploads to a GPU as it is: a [`Ray`] is
//! 32 bytes up, a [`Hit`] 16 bytes back (48 bytes per closest-hit query), an occlusion answer
//! 4 bytes back.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

/// A ray segment `origin + t * dir` for `t` in `[tmin, tmax]`.
///
/// `dir` need not be normalised; `t` is measured in units of `|dir|`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct Ray {
    /// Origin, world space.
    pub origin: [f32; 3],
    /// Smallest accepted parameter.
    pub tmin: f32,
    /// Direction, world space.
    pub dir: [f32; 3],
    /// Largest accepted parameter (`f32::INFINITY` for an unbounded ray).
    pub tmax: f32,
}

impl Ray {
    /// A ray from `origin` along `dir` over `[tmin, tmax]`.
    ///
    /// ```
    /// use tandem::geometry::Ray;
    /// use glam::Vec3;
    /// let r = Ray::new(Vec3::ZERO, Vec3::Z, 0.0, f32::INFINITY);
    /// assert_eq!(r.at(2.0), Vec3::new(0.0, 0.0, 2.0));
    /// ```
    #[inline]
    pub fn new(origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Self {
        Ray {
            origin: origin.to_array(),
            tmin,
            dir: dir.to_array(),
            tmax,
        }
    }

    /// Origin as a vector.
    #[inline]
    pub fn o(&self) -> Vec3 {
        Vec3::from_array(self.origin)
    }

    /// Direction as a vector.
    #[inline]
    pub fn d(&self) -> Vec3 {
        Vec3::from_array(self.dir)
    }

    /// The point at parameter `t`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.o() + t * self.d()
    }
}

/// The answer to a closest-hit query.
///
/// `prim` indexes the scene's triangles in their original (file) order; [`Hit::MISS`] marks no
/// hit. `u`, `v` are the barycentric weights of the triangle's second and third vertices.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct Hit {
    /// Triangle index, or `u32::MAX` for a miss.
    pub prim: u32,
    /// Ray parameter of the hit.
    pub t: f32,
    /// Barycentric weight of vertex 1.
    pub u: f32,
    /// Barycentric weight of vertex 2.
    pub v: f32,
}

impl Hit {
    /// The record of a ray that hit nothing.
    pub const MISS: Hit = Hit {
        prim: u32::MAX,
        t: f32::INFINITY,
        u: 0.0,
        v: 0.0,
    };

    /// Whether the ray hit a triangle.
    #[inline]
    pub fn is_hit(&self) -> bool {
        self.prim != u32::MAX
    }
}

impl Default for Hit {
    fn default() -> Self {
        Hit::MISS
    }
}
