//! Materials as the scene describes them: a surface model plus emission.
//!
//! Materials come from MTL files (see `docs/scene-format.md` for the mapping) or from material
//! overrides in a scene file. The raw MTL statements are kept in [`MtlParams`] so that later
//! surface models (mirror, glass, glossy) can be derived from them without re-reading the file.

use std::collections::BTreeMap;

use glam::Vec3;

/// The albedo of the grey Lambertian given to faces without a material, and to MTL materials
/// without `Kd`.
pub const DEFAULT_ALBEDO: f32 = 0.8;

/// How a surface scatters light.
#[derive(Clone, Debug, PartialEq)]
pub enum SurfaceModel {
    /// Lambertian diffuse reflection with the given albedo (reflectance, 0..1 per channel).
    Lambertian {
        /// Diffuse reflectance.
        albedo: Vec3,
    },
    /// A perfect specular mirror (MTL `illum 3`/`5`, reflectance `Ks`).
    Mirror {
        /// Reflectance per channel, 0..1.
        reflectance: Vec3,
    },
    /// Smooth glass: Fresnel reflection and refraction (MTL `illum 4`/`6`/`7`/`9`, `Ni`).
    Glass {
        /// Index of refraction of the inside (the side the geometric normal points away from).
        ior: f32,
    },
    /// Normalised Blinn–Phong gloss over a Lambertian base (MTL `Ks` > 0 with `Ns`).
    Glossy {
        /// Diffuse reflectance of the base.
        diffuse: Vec3,
        /// Specular reflectance of the glossy lobe.
        specular: Vec3,
        /// Blinn exponent (`Ns`).
        exponent: f32,
    },
    /// A rough conductor with GGX microfacets (scene files only).
    RoughConductor {
        /// Reflectance at normal incidence per channel.
        reflectance: Vec3,
        /// GGX α (1e-4 .. 1).
        roughness: f32,
    },
    /// Rough glass with GGX microfacets (scene files only).
    RoughGlass {
        /// Index of refraction of the inside.
        ior: f32,
        /// GGX α (1e-4 .. 1).
        roughness: f32,
    },
}

impl SurfaceModel {
    /// Whether every lobe is a Dirac delta (mirror, smooth glass).
    pub fn is_delta(&self) -> bool {
        matches!(
            self,
            SurfaceModel::Mirror { .. } | SurfaceModel::Glass { .. }
        )
    }

    /// Whether the model has a diffuse colour: Lambertian, and the base of a glossy surface.
    /// These are the only models a diffuse texture (`map_Kd`) can colour.
    pub fn uses_diffuse_colour(&self) -> bool {
        matches!(
            self,
            SurfaceModel::Lambertian { .. } | SurfaceModel::Glossy { .. }
        )
    }

    /// The model's name as the scene file writes it (`kind = "..."`).
    pub fn kind(&self) -> &'static str {
        match self {
            SurfaceModel::Lambertian { .. } => "lambertian",
            SurfaceModel::Mirror { .. } => "mirror",
            SurfaceModel::Glass { .. } => "glass",
            SurfaceModel::Glossy { .. } => "glossy",
            SurfaceModel::RoughConductor { .. } => "conductor",
            SurfaceModel::RoughGlass { .. } => "rough_glass",
        }
    }
}

/// The statements of one MTL material as written in the file, before any mapping to a
/// [`SurfaceModel`]. `None` means the statement was absent.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MtlParams {
    /// `Ka`: ambient colour (ignored by a physically based renderer).
    pub ambient: Option<[f32; 3]>,
    /// `Kd`: diffuse colour.
    pub diffuse: Option<[f32; 3]>,
    /// `Ks`: specular colour.
    pub specular: Option<[f32; 3]>,
    /// `Ke`: emitted radiance.
    pub emissive: Option<[f32; 3]>,
    /// `Ns`: Phong specular exponent.
    pub shininess: Option<f32>,
    /// `Ni`: index of refraction.
    pub optical_density: Option<f32>,
    /// `d`: dissolve (opacity), 1 = opaque.
    pub dissolve: Option<f32>,
    /// `Tf`: transmission filter colour.
    pub transmission_filter: Option<[f32; 3]>,
    /// `illum`: the illumination model number.
    pub illum: Option<u8>,
    /// Texture statements (`map_Kd`, `map_Ks`, `map_Bump`, ...) by statement name, file names as
    /// written (relative to the MTL file).
    pub textures: BTreeMap<String, String>,
    /// Every other statement, by keyword, with the rest of its line.
    pub other: BTreeMap<String, String>,
}

/// A named material.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Name from the MTL file or scene file.
    pub name: String,
    /// Scattering.
    pub surface: SurfaceModel,
    /// Emitted radiance (W·m⁻²·sr⁻¹ per RGB channel), leaving the side the geometric normal
    /// `(p1 − p0) × (p2 − p0)` points to (counter-clockwise winding seen from the lit side).
    pub emission: Vec3,
    /// The raw MTL statements this material was made from, when it came from an MTL file.
    pub mtl: Option<Box<MtlParams>>,
    /// A diffuse-colour texture (`map_Kd`), looked up bilinearly at the hit's interpolated
    /// texture coordinates; it replaces the diffuse albedo of Lambertian and glossy surfaces.
    /// The loader gives one only to a surface that [uses a diffuse
    /// colour](SurfaceModel::uses_diffuse_colour), and [`Material::set_surface`] keeps it so.
    pub albedo_texture: Option<std::sync::Arc<crate::texture::Texture>>,
}

impl Material {
    /// A Lambertian material that does not emit.
    ///
    /// ```
    /// use glam::Vec3;
    /// use tandem::scene::Material;
    /// let m = Material::lambertian("white", Vec3::splat(0.5));
    /// assert!(!m.is_emissive());
    /// ```
    pub fn lambertian(name: impl Into<String>, albedo: Vec3) -> Material {
        Material {
            name: name.into(),
            surface: SurfaceModel::Lambertian { albedo },
            emission: Vec3::ZERO,
            mtl: None,
            albedo_texture: None,
        }
    }

    /// This material with emitted radiance `emission` (W·m⁻²·sr⁻¹ per RGB channel).
    pub fn with_emission(mut self, emission: Vec3) -> Material {
        self.emission = emission;
        self
    }

    /// Changes the surface model. A model without a diffuse colour
    /// ([`SurfaceModel::uses_diffuse_colour`]) takes the diffuse texture off: it is returned, so
    /// the caller can say so. Otherwise the texture stays and colours the new model.
    ///
    /// ```
    /// use std::sync::Arc;
    /// use glam::Vec3;
    /// use tandem::scene::{Material, SurfaceModel};
    /// use tandem::texture::Texture;
    /// let mut m = Material::lambertian("tiles", Vec3::splat(0.5));
    /// m.albedo_texture = Some(Arc::new(Texture::from_linear(1, 1, vec![Vec3::ONE]).unwrap()));
    /// let glossy = SurfaceModel::Glossy {
    ///     diffuse: Vec3::splat(0.5),
    ///     specular: Vec3::splat(0.04),
    ///     exponent: 20.0,
    /// };
    /// assert!(m.set_surface(glossy).is_none() && m.albedo_texture.is_some());
    /// let dropped = m.set_surface(SurfaceModel::Mirror { reflectance: Vec3::ONE });
    /// assert!(dropped.is_some() && m.albedo_texture.is_none());
    /// ```
    pub fn set_surface(
        &mut self,
        surface: SurfaceModel,
    ) -> Option<std::sync::Arc<crate::texture::Texture>> {
        self.surface = surface;
        if self.surface.uses_diffuse_colour() {
            None
        } else {
            self.albedo_texture.take()
        }
    }

    /// Whether the material emits light.
    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }
}

impl Default for Material {
    /// The grey Lambertian ([`DEFAULT_ALBEDO`]) named `default`, given to faces without a
    /// material.
    fn default() -> Self {
        Material::lambertian("default", Vec3::splat(DEFAULT_ALBEDO))
    }
}
