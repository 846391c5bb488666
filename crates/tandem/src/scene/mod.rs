//! Scenes: what is loaded from OBJ/MTL and scene files, before any acceleration structure.

pub mod camera;
pub mod material;

use std::path::PathBuf;

use glam::{Vec2, Vec3};

pub use camera::{Camera, Projection};
pub use material::{Material, SurfaceModel};

/// Flat per-triangle geometry: every array is indexed by triangle.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Vertex positions, world space.
    pub positions: Vec<[Vec3; 3]>,
    /// Per-vertex shading normals (unit length), or empty when no triangle has any. A triangle
    /// without normals in a mesh that has some stores its geometric normal three times.
    pub normals: Vec<[Vec3; 3]>,
    /// Per-vertex texture coordinates, or empty when no triangle has any.
    pub uvs: Vec<[Vec2; 3]>,
    /// Material index per triangle, into [`Scene::materials`].
    pub material: Vec<u32>,
}

impl Mesh {
    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether the mesh has no triangles.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

/// Light arriving from infinitely far away.
#[derive(Clone, Debug, PartialEq)]
pub enum Environment {
    /// The same radiance from every direction (W·m⁻²·sr⁻¹ per RGB channel).
    Uniform {
        /// Radiance.
        radiance: Vec3,
    },
}

/// Which light-transport technique renders the scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum IntegratorKind {
    /// Unidirectional path tracing with next-event estimation and MIS.
    #[default]
    Path,
}

/// Settings of a render that the scene file may give and the command line may override.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Maximum number of path segments (Mitsuba's `max_depth`: 1 = emitters seen directly).
    pub max_depth: u32,
    /// Russian roulette starts after this many segments; `None` disables it.
    pub rr_depth: Option<u32>,
    /// The technique.
    pub integrator: IntegratorKind,
    /// Seed of the counter-based random numbers.
    pub seed: u64,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 512,
            height: 512,
            spp: 64,
            max_depth: 16,
            rr_depth: Some(5),
            integrator: IntegratorKind::Path,
            seed: 0,
        }
    }
}

/// A loaded scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The file it was loaded from.
    pub source: PathBuf,
    /// All triangles, flattened.
    pub mesh: Mesh,
    /// Materials referenced by `mesh.material`.
    pub materials: Vec<Material>,
    /// The camera.
    pub camera: Camera,
    /// Light from infinity, if any.
    pub environment: Option<Environment>,
    /// Image size, samples and integrator settings.
    pub settings: RenderSettings,
    /// Things the loader approximated, skipped or defaulted, for the user to read.
    pub warnings: Vec<String>,
}
