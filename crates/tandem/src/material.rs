//! Materials prepared for shading: every scene material mapped to its BSDF once, its emission,
//! and the per-hit lookup of a diffuse-colour texture.
//!
//! The scene's [`SurfaceModel`] (from the MTL mapping or the scene file) picks the BSDF. Only
//! the models that have a diffuse colour (Lambertian, and the Lambertian base of Blinn–Phong)
//! take a texture; a texture on any other model is not looked up, so an override to a mirror
//! or glass is never silently shaded as a textured Lambertian.

use std::sync::Arc;

use glam::Vec3;

use crate::bsdf::Bsdf;
use crate::geometry::Hit;
use crate::scene::{Scene, SurfaceModel};
use crate::texture::Texture;

/// Per scene material: its BSDF, emission and diffuse texture.
#[derive(Clone, Debug)]
pub struct MaterialTable {
    /// BSDF per material (untextured).
    pub bsdfs: Vec<Bsdf>,
    /// Emitted radiance per material.
    pub emission: Vec<Vec3>,
    /// Diffuse-colour texture per material: only for models with a diffuse colour, and only
    /// when the mesh has texture coordinates.
    pub textures: Vec<Option<Arc<Texture>>>,
}

/// The BSDF of a surface model.
pub fn bsdf_of(surface: &SurfaceModel) -> Bsdf {
    match *surface {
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
        SurfaceModel::RoughGlass { ior, roughness } => Bsdf::rough_dielectric(ior, roughness),
    }
}

impl MaterialTable {
    /// The table of `scene`'s materials.
    pub fn new(scene: &Scene) -> MaterialTable {
        let materials = &scene.materials;
        MaterialTable {
            bsdfs: materials.iter().map(|m| bsdf_of(&m.surface)).collect(),
            emission: materials.iter().map(|m| m.emission).collect(),
            textures: materials
                .iter()
                .map(|m| {
                    m.albedo_texture
                        .clone()
                        .filter(|_| !scene.mesh.uvs.is_empty() && m.surface.uses_diffuse_colour())
                })
                .collect(),
        }
    }

    /// Whether material `material` is textured.
    #[inline]
    pub fn is_textured(&self, material: u32) -> bool {
        self.textures[material as usize].is_some()
    }

    /// The diffuse colour that material `material`'s texture gives the point of `hit` in
    /// `scene` (bilinear at the interpolated texture coordinates), or `None` when the material
    /// has no texture.
    #[inline]
    pub fn texture_colour(&self, scene: &Scene, hit: &Hit, material: u32) -> Option<Vec3> {
        let tex = self.textures[material as usize].as_ref()?;
        let t = &scene.mesh.uvs[hit.prim as usize];
        let uv = (1.0 - hit.u - hit.v) * t[0] + hit.u * t[1] + hit.v * t[2];
        Some(tex.sample(uv))
    }

    /// The BSDF of material `material` at the point of `hit` in `scene`: its own, or built from
    /// its texture's colour there.
    #[inline]
    pub fn bsdf_at(&self, scene: &Scene, hit: &Hit, material: u32) -> Bsdf {
        let bsdf = self.bsdfs[material as usize];
        let Some(c) = self.texture_colour(scene, hit, material) else {
            return bsdf;
        };
        match scene.materials[material as usize].surface {
            SurfaceModel::Glossy {
                specular, exponent, ..
            } => Bsdf::blinn_phong(c, specular, exponent),
            _ => Bsdf::lambertian(c),
        }
    }
}
