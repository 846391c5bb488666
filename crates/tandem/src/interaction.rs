//! From a hit record to a shading point: position with its error bound, normals, material.

use glam::Vec3;

use crate::bsdf::{Bsdf, SurfaceScatter};
use crate::geometry::spawn::barycentric_point;
use crate::geometry::Hit;
use crate::light::LightSet;
use crate::plan::RenderPlan;
use crate::scene::{Scene, SurfaceModel};

/// A scene prepared for shading: per-material BSDFs and emission, the lights and the plan.
pub struct ShadingScene<'a> {
    /// The loaded scene.
    pub scene: &'a Scene,
    /// BSDF per material.
    pub bsdfs: Vec<Bsdf>,
    /// Emitted radiance per material.
    pub emission: Vec<Vec3>,
    /// Unit geometric normal per triangle (`(p1 − p0) × (p2 − p0)` normalised; `+z` for a
    /// degenerate triangle, which is never hit).
    pub geometric_normals: Vec<Vec3>,
    /// Diffuse-colour texture per material (used only when the mesh has texture coordinates).
    pub textures: Vec<Option<std::sync::Arc<crate::texture::Texture>>>,
    /// Every light.
    pub lights: LightSet,
    /// Which effects run.
    pub plan: RenderPlan,
}

impl<'a> ShadingScene<'a> {
    /// Prepares `scene` for shading.
    pub fn new(scene: &'a Scene) -> Self {
        let bsdfs = scene
            .materials
            .iter()
            .map(|m| match m.surface {
                SurfaceModel::Lambertian { albedo } => Bsdf::lambertian(albedo),
                SurfaceModel::Mirror { reflectance } => Bsdf::mirror(reflectance),
                SurfaceModel::Glass { ior } => Bsdf::dielectric(ior),
                SurfaceModel::Glossy {
                    diffuse,
                    specular,
                    exponent,
                } => Bsdf::blinn_phong(diffuse, specular, exponent),
                SurfaceModel::RoughConductor {
                    reflectance,
                    roughness,
                } => Bsdf::rough_conductor_reflectance(roughness, reflectance),
                SurfaceModel::RoughGlass { ior, roughness } => {
                    Bsdf::rough_dielectric(ior, roughness)
                }
            })
            .collect();
        let emission = scene.materials.iter().map(|m| m.emission).collect();
        let textures = scene
            .materials
            .iter()
            .map(|m| {
                m.albedo_texture
                    .clone()
                    .filter(|_| !scene.mesh.uvs.is_empty())
            })
            .collect();
        let geometric_normals = scene
            .mesh
            .positions
            .iter()
            .map(|p| (p[1] - p[0]).cross(p[2] - p[0]).normalize_or(Vec3::Z))
            .collect();
        ShadingScene {
            scene,
            bsdfs,
            emission,
            geometric_normals,
            textures,
            lights: LightSet::new(scene),
            plan: RenderPlan::new(scene),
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
        let ns = self.plan.shading_normals.then(|| {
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
        let mut bsdf = self.bsdfs[material as usize];
        if let Some(c) = self.texture_colour(hit, material) {
            bsdf = match self.scene.materials[material as usize].surface {
                SurfaceModel::Glossy {
                    specular, exponent, ..
                } => Bsdf::blinn_phong(c, specular, exponent),
                _ => Bsdf::lambertian(c),
            };
        }
        SurfacePoint {
            p: point,
            p_error: error,
            ng,
            scatter: match ns {
                Some(ns) => SurfaceScatter::new(bsdf, ns, ng),
                None => SurfaceScatter::geometric(bsdf, ng),
            },
            emission: self.emission[material as usize],
        }
    }
}

impl ShadingScene<'_> {
    /// The diffuse colour that material `material`'s texture gives the point of `hit` (bilinear
    /// at the interpolated texture coordinates), or `None` when the material has no texture.
    #[inline]
    pub fn texture_colour(&self, hit: &Hit, material: u32) -> Option<Vec3> {
        if !self.plan.textures {
            return None;
        }
        let tex = self.textures[material as usize].as_ref()?;
        let t = &self.scene.mesh.uvs[hit.prim as usize];
        let uv = (1.0 - hit.u - hit.v) * t[0] + hit.u * t[1] + hit.v * t[2];
        Some(tex.sample(uv))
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
