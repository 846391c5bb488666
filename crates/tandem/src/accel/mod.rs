//! The CPU acceleration structure: an obvhs BVH over the scene's triangles, traversed in the
//! calling thread.
//!
//! Triangles are stored in BVH order so a leaf's primitives are contiguous; hits report the
//! caller's original triangle index.

use std::time::{Duration, Instant};

use glam::Vec3;
use obvhs::cwbvh::{builder::build_cwbvh_from_tris, CwBvh};
use obvhs::ray::{Ray as BvhRay, RayHit};
use obvhs::triangle::Triangle as BvhTriangle;
use obvhs::BvhBuildParams;

use crate::geometry::triangle::WatertightRay;
use crate::geometry::{Hit, Ray};

/// Which obvhs node layout backs the BVH.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BvhKind {
    /// Binary BVH (obvhs `Bvh2`, 48-byte nodes).
    Bvh2,
    /// Compressed wide BVH8 (obvhs `CwBvh`, 80-byte nodes).
    #[default]
    Cwbvh,
}

/// A BVH over a triangle soup with triangles reordered into leaf order.
pub struct Bvh {
    cwbvh: CwBvh,
    /// Triangles in BVH order.
    tris: Vec<[Vec3; 3]>,
    /// For each BVH-order triangle, its index in the caller's array.
    original: Vec<u32>,
    build_time: Duration,
}

impl Bvh {
    /// Builds a BVH over `triangles`, which must be valid (finite, non-zero area).
    pub fn build(triangles: &[[Vec3; 3]], _kind: BvhKind) -> Bvh {
        let start = Instant::now();
        let src: Vec<BvhTriangle> = triangles
            .iter()
            .map(|t| BvhTriangle {
                v0: t[0].into(),
                v1: t[1].into(),
                v2: t[2].into(),
            })
            .collect();
        let mut core = Duration::default();
        let cwbvh = build_cwbvh_from_tris(&src, BvhBuildParams::medium_build(), &mut core);
        let original: Vec<u32> = cwbvh.primitive_indices.clone();
        let tris = original.iter().map(|&i| triangles[i as usize]).collect();
        Bvh {
            cwbvh,
            tris,
            original,
            build_time: start.elapsed(),
        }
    }

    /// Wall time the build took.
    pub fn build_time(&self) -> Duration {
        self.build_time
    }

    /// The obvhs CWBVH8 nodes, `repr(C)` and `Pod`, for upload to a GPU as they are.
    pub fn cwbvh_nodes(&self) -> &[obvhs::cwbvh::node::CwBvhNode] {
        &self.cwbvh.nodes
    }

    /// Triangles in BVH order: leaf primitive indices of the nodes index this array directly.
    pub fn triangles_bvh_order(&self) -> &[[Vec3; 3]] {
        &self.tris
    }

    /// For each BVH-order triangle, the index of the triangle the caller passed to
    /// [`Bvh::build`].
    pub fn original_indices(&self) -> &[u32] {
        &self.original
    }

    /// Number of triangles referenced by leaves.
    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// The closest hit of `ray`, or [`Hit::MISS`].
    pub fn intersect(&self, ray: &Ray) -> Hit {
        if self.tris.is_empty() {
            return Hit::MISS;
        }
        let pre = WatertightRay::new(ray);
        let bray = BvhRay::new(ray.o().into(), ray.d().into(), ray.tmin, ray.tmax);
        let mut rh = RayHit::none();
        let mut best = Hit::MISS;
        let mut r = *ray;
        self.cwbvh.ray_traverse(bray, &mut rh, |_, id| {
            match pre.intersect(&r, &self.tris[id]) {
                Some(h) => {
                    r.tmax = h.t;
                    best = Hit {
                        prim: self.original[id],
                        t: h.t,
                        u: h.u,
                        v: h.v,
                    };
                    h.t
                }
                None => f32::INFINITY,
            }
        });
        best
    }

    /// Whether anything lies along `ray` within `(tmin, tmax)`.
    pub fn occluded(&self, ray: &Ray) -> bool {
        if self.tris.is_empty() {
            return false;
        }
        let pre = WatertightRay::new(ray);
        let bray = BvhRay::new(ray.o().into(), ray.d().into(), ray.tmin, ray.tmax);
        !self.cwbvh.ray_traverse_miss(bray, |_, id| {
            pre.intersect(ray, &self.tris[id])
                .map_or(f32::INFINITY, |h| h.t)
        })
    }

    /// Closest hits for a batch of rays.
    pub fn intersect_batch(&self, rays: &[Ray], hits: &mut [Hit]) {
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.intersect(r);
        }
    }

    /// Occlusion answers (1 occluded, 0 free) for a batch of rays.
    pub fn occluded_batch(&self, rays: &[Ray], out: &mut [u32]) {
        for (r, o) in rays.iter().zip(out.iter_mut()) {
            *o = self.occluded(r) as u32;
        }
    }
}
