//! From a hit record to a shading point: position with its error bound, normals, and the
//! material's BSDF there ([`crate::material`]).

use glam::Vec3;

use crate::bsdf::SurfaceScatter;
use crate::geometry::spawn::barycentric_point;
use crate::geometry::Hit;
use crate::light::LightSet;
use crate::material::MaterialTable;
use crate::plan::RenderPlan;
use crate::scene::Scene;

/// A scene prepared for shading: per-material BSDFs and emission, the lights and the plan.
pub struct ShadingScene<'a> {
    /// The loaded scene.
    pub scene: &'a Scene,
    /// BSDF, emission and texture per material.
    pub materials: MaterialTable,
    /// Unit geometric normal per triangle (`(p1 − p0) × (p2 − p0)` normalised; `+z` for a
    /// degenerate triangle, which is never hit).
    pub geometric_normals: Vec<Vec3>,
    /// Per triangle, whether it shades with interpolated vertex normals
    /// ([`crate::scene::Mesh::has_shading_normals`]); empty where the plan has no shading
    /// normals. The others shade with their geometric normal alone, in every technique and in
    /// the lane kernels alike, so a few smooth objects do not slow the flat rest.
    pub smooth: Vec<bool>,
    /// Every light.
    pub lights: LightSet,
    /// Which effects run.
    pub plan: RenderPlan,
}

impl<'a> ShadingScene<'a> {
    /// Prepares `scene` for shading.
    pub fn new(scene: &'a Scene) -> Self {
        let geometric_normals = scene
            .mesh
            .positions
            .iter()
            .map(|p| crate::geometry::triangle::unit_normal(p).unwrap_or(Vec3::Z))
            .collect();
        let plan = RenderPlan::new(scene);
        let smooth = if plan.shading_normals {
            (0..scene.mesh.len())
                .map(|i| scene.mesh.has_shading_normals(i))
                .collect()
        } else {
            Vec::new()
        };
        ShadingScene {
            scene,
            materials: MaterialTable::new(scene),
            geometric_normals,
            smooth,
            lights: LightSet::new(scene),
            plan,
        }
    }

    /// The shading point of `hit`.
    #[inline]
    pub fn surface(&self, hit: &Hit) -> SurfacePoint {
        let mesh = &self.scene.mesh;
        let tri = hit.prim as usize;
        let p = &mesh.positions[tri];
        let (point, error) = barycentric_point(p, hit.u, hit.v);
        let ng = self.geometric_normals[tri];
        let ns = self.smooth.get(tri).is_some_and(|&s| s).then(|| {
            let n = &mesh.normals[tri];
            let w = 1.0 - hit.u - hit.v;
            let ns = (w * n[0] + hit.u * n[1] + hit.v * n[2]).normalize_or(ng);
            if ns.is_finite() {
                ns
            } else {
                ng
            }
        });
        let material = mesh.material[tri];
        let bsdf = self.materials.bsdf_at(self.scene, hit, material);
        SurfacePoint {
            p: point,
            p_error: error,
            ng,
            scatter: match ns {
                Some(ns) => SurfaceScatter::new(bsdf, ns, ng),
                None => SurfaceScatter::geometric(bsdf, ng),
            },
            emission: self.materials.emission[material as usize],
        }
    }
}

/// A point on a surface, ready for shading.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    /// Position.
    pub p: Vec3,
    /// Rounding-error bound of `p`, per axis.
    pub p_error: Vec3,
    /// Unit geometric normal (winding order).
    pub ng: Vec3,
    /// BSDF with its frames.
    pub scatter: SurfaceScatter,
    /// Emitted radiance towards the side `ng` points to.
    pub emission: Vec3,
}

impl SurfacePoint {
    /// Radiance emitted towards direction `wo` (one-sided: only where `wo · ng > 0`).
    #[inline]
    pub fn emitted(&self, wo: Vec3) -> Vec3 {
        if wo.dot(self.ng) > 0.0 {
            self.emission
        } else {
            Vec3::ZERO
        }
    }
}
