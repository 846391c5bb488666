//! Materials as the scene describes them: a surface model plus emission.

use glam::Vec3;

/// How a surface scatters light.
#[derive(Clone, Debug, PartialEq)]
pub enum SurfaceModel {
    /// Lambertian diffuse reflection with the given albedo (reflectance, 0..1 per channel).
    Lambertian {
        /// Diffuse reflectance.
        albedo: Vec3,
    },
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
}

impl Material {
    /// Whether the material emits light.
    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }
}
