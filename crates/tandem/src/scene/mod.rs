//! Scenes: what is loaded from OBJ/MTL and scene files, before any acceleration structure.
//!
//! [`load`] reads either a scene file (`.toml`, see `docs/scene-format.md`) or a bare OBJ model
//! (`.obj`), which gets an automatic camera ([`Camera::framing`]) and, when it has no emitters, a
//! uniform white environment.

pub mod camera;
pub mod error;
pub mod file;
pub mod generate;
pub mod material;
mod mtl;
pub mod obj;
pub mod transform;

use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};

pub use camera::{Camera, CameraSample, FilmRays, Projection};
pub use error::SceneError;
pub use material::{Material, MtlParams, SurfaceModel};

/// Loads a scene: a `.toml` path is a scene file, a `.obj` path a bare model (the extension is
/// matched without regard to case).
///
/// A bare model gets the camera of [`Camera::framing`] for the default image size, and when no
/// material emits, the environment `Uniform { radiance: 1 }` (with a note in
/// [`Scene::warnings`]).
///
/// ```no_run
/// let scene = tandem::scene::load("scenes/cornell-box.toml".as_ref()).unwrap();
/// for w in &scene.warnings {
///     eprintln!("warning: {w}");
/// }
/// ```
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    load_with(path, |_| {})
}

/// [`load`], with `adjust` applied to the render settings (image size, samples, ...) before
/// the automatic camera is placed, so that command-line overrides of the image size frame a bare
/// model correctly. The adjusted settings are validated like the file's
/// ([`RenderSettings::validate`]).
pub fn load_with(
    path: &Path,
    adjust: impl FnOnce(&mut RenderSettings),
) -> Result<Scene, SceneError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("toml") => file::load_scene_file(path, adjust),
        Some("obj") => load_obj_with(path, adjust),
        _ => Err(SceneError::UnsupportedFileType {
            path: path.to_path_buf(),
        }),
    }
}

/// Loads an OBJ model (and its MTL files) as a whole scene, with the automatic camera and
/// default light described at [`load`].
pub fn load_obj(path: &Path) -> Result<Scene, SceneError> {
    load_obj_with(path, |_| {})
}

/// Validates settings changed by a caller's `adjust` (not the file's own values).
pub(crate) fn check_adjusted(path: &Path, settings: &RenderSettings) -> Result<(), SceneError> {
    settings.validate().map_err(|e| SceneError::Invalid {
        path: path.to_path_buf(),
        line: error::LineRef(None),
        message: format!("{e} (after overrides of the scene's settings)"),
    })
}

fn load_obj_with(
    path: &Path,
    adjust: impl FnOnce(&mut RenderSettings),
) -> Result<Scene, SceneError> {
    let model = obj::read_obj(path, glam::Mat4::IDENTITY, obj::ObjOptions::default())?;
    let mut settings = RenderSettings::default();
    adjust(&mut settings);
    check_adjusted(path, &settings)?;
    let mut scene = Scene {
        source: path.to_path_buf(),
        mesh: model.mesh,
        materials: model.materials,
        camera: Camera::look_at(Vec3::Z, Vec3::ZERO, Vec3::Y, Camera::AUTO_FOV_Y_DEGREES)
            .expect("a fixed valid camera"),
        environments: Vec::new(),
        portals: Vec::new(),
        settings,
        warnings: model.warnings,
    };
    scene.camera = scene.auto_camera().ok_or_else(|| SceneError::Invalid {
        path: path.to_path_buf(),
        line: error::LineRef(None),
        message: "cannot place a camera: the model's bounds are not finite".into(),
    })?;
    scene.add_default_light_if_dark();
    Ok(scene)
}

/// Flat per-triangle geometry: every array is indexed by triangle.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Vertex positions, world space.
    pub positions: Vec<[Vec3; 3]>,
    /// Per-vertex shading normals (unit length), or empty when no triangle has any. A triangle
    /// without normals in a mesh that has some stores its geometric normal three times; so does
    /// every triangle of a model loaded with `face_normals = true`, whose vertex normals are
    /// ignored.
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

    /// The axis-aligned bounds `(min, max)` of all vertices, or `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut it = self.positions.iter().flatten();
        let first = *it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p))))
    }

    /// The geometric normal `(p1 − p0) × (p2 − p0)` of triangle `i`, normalised: emitters emit
    /// on this side.
    pub fn geometric_normal(&self, i: usize) -> Vec3 {
        crate::geometry::triangle::unit_normal(&self.positions[i]).unwrap_or(Vec3::ZERO)
    }

    /// Whether triangle `i` has a shading normal of its own: vertex normals that are not all
    /// its geometric normal (which is what a triangle without normals, or one of a model
    /// loaded with `face_normals = true`, stores in a mesh that has some).
    pub fn has_shading_normals(&self, i: usize) -> bool {
        self.normals
            .get(i)
            .is_some_and(|n| *n != [self.geometric_normal(i); 3])
    }

    /// Keeps the triangles `i` with `keep(i)`, in order (with their normals, coordinates and
    /// materials).
    pub fn retain(&mut self, keep: impl Fn(usize) -> bool) {
        fn filter<T: Copy>(v: &mut Vec<T>, keep: &impl Fn(usize) -> bool) {
            if v.is_empty() {
                return;
            }
            let mut i = 0;
            v.retain(|_| {
                i += 1;
                keep(i - 1)
            });
        }
        filter(&mut self.positions, &keep);
        filter(&mut self.normals, &keep);
        filter(&mut self.uvs, &keep);
        filter(&mut self.material, &keep);
    }

    /// Appends `other`, whose material indices are shifted by `material_offset`.
    pub fn append(&mut self, other: Mesh, material_offset: u32) {
        let (n_self, n_other) = (self.len(), other.len());
        let pad_normals = !self.normals.is_empty() || !other.normals.is_empty();
        let pad_uvs = !self.uvs.is_empty() || !other.uvs.is_empty();
        let flat = |m: &Mesh, i: usize| {
            let n = m.geometric_normal(i);
            [n; 3]
        };
        if pad_normals && self.normals.is_empty() {
            self.normals = (0..n_self).map(|i| flat(self, i)).collect();
        }
        if pad_uvs && self.uvs.is_empty() {
            self.uvs = vec![obj::DEFAULT_UVS; n_self];
        }
        if pad_normals {
            if other.normals.is_empty() {
                self.normals.extend((0..n_other).map(|i| flat(&other, i)));
            } else {
                self.normals.extend_from_slice(&other.normals);
            }
        }
        if pad_uvs {
            if other.uvs.is_empty() {
                self.uvs
                    .extend(std::iter::repeat_n(obj::DEFAULT_UVS, n_other));
            } else {
                self.uvs.extend_from_slice(&other.uvs);
            }
        }
        self.positions.extend_from_slice(&other.positions);
        self.material
            .extend(other.material.iter().map(|m| m + material_offset));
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
    /// A latitude–longitude image of radiance ([`crate::light::EnvironmentMap`] has the
    /// layout).
    Map {
        /// The file it was loaded from.
        path: PathBuf,
        /// Linear RGB radiance per texel, before `scale`.
        image: std::sync::Arc<crate::texture::Texture>,
        /// Radiance multiplier (`intensity` in the scene file).
        scale: f32,
        /// The direction the map's top row looks along (unit).
        up: Vec3,
        /// Turn of the map about `up`, degrees.
        rotation_degrees: f32,
    },
    /// The Preetham sun and sky ([`crate::light::SunSky`]).
    Sky(crate::light::SunSkySettings),
}

/// Which light-transport technique renders the scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum IntegratorKind {
    /// Unidirectional path tracing with next-event estimation and MIS (`pt`, or `path`).
    #[default]
    Path,
    /// Light tracing: paths from the lights, every vertex joined to the camera (`lt`).
    LightTracing,
    /// Two-way path tracing: eye paths that hit and sample the lights, light paths joined to
    /// the lens, weighted by the power heuristic over those strategies alone (`twoway`).
    TwoWay,
    /// Bidirectional path tracing: every (s, t) strategy joining a light and an eye subpath,
    /// weighted by the power heuristic (`bdpt`).
    Bidirectional,
    /// Combinatorial bidirectional path tracing (Pajot et al. 2011): a pool of light subpaths
    /// per sample index shared by every pixel's eye subpath of that index, each eye vertex
    /// joined to [`RenderSettings::connections`] light subpaths of the pool (`cbdpt`).
    Combinatorial,
    /// The technique the render plan picks ([`crate::plan::RenderPlan::choose_integrator`]);
    /// resolved before the render starts (`auto`).
    Auto,
}

impl IntegratorKind {
    /// Every technique, in the order the documentation lists them ([`IntegratorKind::Auto`]
    /// picks one of these).
    pub const ALL: [IntegratorKind; 5] = [
        IntegratorKind::Path,
        IntegratorKind::LightTracing,
        IntegratorKind::TwoWay,
        IntegratorKind::Bidirectional,
        IntegratorKind::Combinatorial,
    ];

    /// The short name the scene file and the command line use.
    pub fn name(self) -> &'static str {
        match self {
            IntegratorKind::Path => "pt",
            IntegratorKind::LightTracing => "lt",
            IntegratorKind::TwoWay => "twoway",
            IntegratorKind::Bidirectional => "bdpt",
            IntegratorKind::Combinatorial => "cbdpt",
            IntegratorKind::Auto => "auto",
        }
    }

    /// The technique named `name` (`pt` or its older name `path`, `lt`, `twoway`, `bdpt`,
    /// `cbdpt`, `auto`), or `None`.
    pub fn from_name(name: &str) -> Option<IntegratorKind> {
        match name {
            "pt" | "path" => Some(IntegratorKind::Path),
            "lt" => Some(IntegratorKind::LightTracing),
            "twoway" => Some(IntegratorKind::TwoWay),
            "bdpt" => Some(IntegratorKind::Bidirectional),
            "cbdpt" => Some(IntegratorKind::Combinatorial),
            "auto" => Some(IntegratorKind::Auto),
            _ => None,
        }
    }

    /// The names [`IntegratorKind::from_name`] accepts, for error messages.
    pub fn names() -> String {
        let v: Vec<String> = IntegratorKind::ALL
            .iter()
            .chain([&IntegratorKind::Auto])
            .map(|k| format!("\"{}\"", k.name()))
            .collect();
        v.join(", ")
    }
}

impl IntegratorKind {
    /// The technique that runs for a scene with render plan `plan` and light reach `reach`
    /// ([`crate::plan::LightReach::measure`]): this one, or for [`IntegratorKind::Auto`] the
    /// plan's choice.
    pub fn resolve(
        self,
        plan: &crate::plan::RenderPlan,
        reach: Option<crate::plan::LightReach>,
    ) -> IntegratorKind {
        match self {
            IntegratorKind::Auto => plan.choose_integrator(reach).0,
            k => k,
        }
    }
}

impl std::fmt::Display for IntegratorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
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
    /// Combinatorial BDPT only: the light subpaths of the pool each eye vertex is joined to
    /// (`render.connections`, 1 to [`RenderSettings::MAX_CONNECTIONS`]).
    pub connections: u32,
    /// Combinatorial BDPT and two-way path tracing: the light subpaths of each sample index
    /// (`render.pool`, at most [`RenderSettings::MAX_POOL`]). For `cbdpt` the pool shared by
    /// that index's eye subpaths, 0 taking one per four pixels, at most
    /// [`RenderSettings::DEFAULT_MAX_POOL`] ([`RenderSettings::pool_paths`]); for `twoway` the
    /// work items of that index that trace a light subpath beside their eye subpath, at most
    /// one per pixel, 0 taking one per four pixels
    /// ([`RenderSettings::two_way_light_paths`]).
    pub pool: u32,
}

impl RenderSettings {
    /// The image's pixel count.
    pub fn pixels(&self) -> u64 {
        self.width as u64 * self.height as u64
    }

    /// The light subpaths in each pool of combinatorial BDPT: [`RenderSettings::pool`], or
    /// where that is 0 one per four pixels (at least one), at most
    /// [`RenderSettings::DEFAULT_MAX_POOL`] (the default measured best,
    /// `docs/performance.md`).
    pub fn pool_paths(&self) -> u32 {
        if self.pool > 0 {
            self.pool
        } else {
            (self.width as u64 * self.height as u64)
                .div_ceil(4)
                .min(Self::DEFAULT_MAX_POOL as u64) as u32
        }
    }

    /// The light subpaths two-way path tracing traces per sample index:
    /// [`RenderSettings::pool`], at most one per pixel, or where that is 0 one per four pixels
    /// (at least one). A quarter reached a given error in 0.66× the time of one per pixel on
    /// CornellBox-Sphere and 0.70× on CornellBox-Original (`docs/performance.md`): a light
    /// subpath and its lens connections cost about as much as an eye subpath, and the eye
    /// subpaths' light samples already find most of what the others would.
    pub fn two_way_light_paths(&self) -> u64 {
        let pixels = self.pixels();
        if self.pool > 0 {
            (self.pool as u64).min(pixels)
        } else {
            pixels.div_ceil(4)
        }
    }
}

/// A render setting out of its valid range.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key} = {value} is invalid: {expected}")]
pub struct InvalidSetting {
    /// The setting, as named in the scene file (`image.width`, `render.spp`, ...).
    pub key: &'static str,
    /// The value given.
    pub value: String,
    /// What is allowed.
    pub expected: String,
}

impl RenderSettings {
    /// The largest image width or height, pixels.
    pub const MAX_DIMENSION: u32 = 16384;
    /// The largest number of pixels (8192²): the film alone needs tens of bytes per pixel.
    pub const MAX_PIXELS: u64 = 1 << 26;
    /// The largest number of samples per pixel.
    pub const MAX_SPP: u32 = 1 << 24;
    /// The largest `max_depth` (and Russian-roulette start depth).
    pub const MAX_DEPTH: u32 = 1024;
    /// The most light subpaths combinatorial BDPT joins each eye vertex to.
    pub const MAX_CONNECTIONS: u32 = 64;
    /// The default of [`RenderSettings::connections`] (chosen by measurement,
    /// `docs/performance.md`).
    pub const DEFAULT_CONNECTIONS: u32 = 1;
    /// The largest pool of combinatorial BDPT ([`RenderSettings::pool`]).
    pub const MAX_POOL: u32 = 1 << 20;
    /// The largest pool [`RenderSettings::pool`] = 0 takes (bounds the pool's memory).
    pub const DEFAULT_MAX_POOL: u32 = 1 << 16;

    /// Checks every setting against its range (the same rules as the scene file, so that the
    /// command line can check its overrides with it).
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let bad = |key, value: &dyn std::fmt::Display, expected: String| InvalidSetting {
            key,
            value: value.to_string(),
            expected,
        };
        let dim = format!("must be in 1..={}", Self::MAX_DIMENSION);
        if !(1..=Self::MAX_DIMENSION).contains(&self.width) {
            return Err(bad("image.width", &self.width, dim));
        }
        if !(1..=Self::MAX_DIMENSION).contains(&self.height) {
            return Err(bad("image.height", &self.height, dim));
        }
        let pixels = u64::from(self.width) * u64::from(self.height);
        if pixels > Self::MAX_PIXELS {
            return Err(bad(
                "image.width × image.height",
                &format!("{} × {} = {pixels}", self.width, self.height),
                format!("must be at most {} pixels (8192 × 8192)", Self::MAX_PIXELS),
            ));
        }
        if !(1..=Self::MAX_SPP).contains(&self.spp) {
            return Err(bad(
                "render.spp",
                &self.spp,
                format!("must be in 1..={}", Self::MAX_SPP),
            ));
        }
        if !(1..=Self::MAX_DEPTH).contains(&self.max_depth) {
            return Err(bad(
                "render.max_depth",
                &self.max_depth,
                format!("must be in 1..={}", Self::MAX_DEPTH),
            ));
        }
        if !(1..=Self::MAX_CONNECTIONS).contains(&self.connections) {
            return Err(bad(
                "render.connections",
                &self.connections,
                format!("must be in 1..={}", Self::MAX_CONNECTIONS),
            ));
        }
        if self.pool > Self::MAX_POOL {
            return Err(bad(
                "render.pool",
                &self.pool,
                format!(
                    "must be in 0..={} (0: one light subpath per four pixels)",
                    Self::MAX_POOL
                ),
            ));
        }
        if let Some(rr) = self.rr_depth {
            if !(1..=Self::MAX_DEPTH).contains(&rr) {
                return Err(bad(
                    "render.rr_depth",
                    &rr,
                    format!("must be in 1..={} or \"off\"", Self::MAX_DEPTH),
                ));
            }
        }
        Ok(())
    }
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
            connections: Self::DEFAULT_CONNECTIONS,
            pool: 0,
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
    /// Lights at infinity (none, one, or several whose radiance adds up).
    pub environments: Vec<Environment>,
    /// Openings through which light from infinity is sampled ([`crate::light::Portal`]).
    pub portals: Vec<crate::light::Portal>,
    /// Image size, samples and integrator settings.
    pub settings: RenderSettings,
    /// Things the loader approximated, skipped or defaulted, for the user to read.
    pub warnings: Vec<String>,
}

impl Scene {
    /// The axis-aligned bounds `(min, max)` of the geometry, or `None` when it is empty.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        self.mesh.bounds()
    }

    /// Whether any triangle has an emitting material.
    pub fn has_emitters(&self) -> bool {
        self.mesh
            .material
            .iter()
            .any(|&m| self.materials[m as usize].is_emissive())
    }

    /// The camera of [`Camera::framing`] for these bounds and the settings' aspect ratio.
    pub fn auto_camera(&self) -> Option<Camera> {
        let (lo, hi) = self.bounds()?;
        let aspect = self.settings.width as f32 / self.settings.height.max(1) as f32;
        Camera::framing(lo, hi, aspect)
    }

    /// Gives a scene with neither emitters nor an environment the default light,
    /// `Environment::Uniform { radiance: 1 }`, and says so in the warnings.
    pub fn add_default_light_if_dark(&mut self) {
        if self.environments.is_empty() && !self.has_emitters() {
            self.environments.push(Environment::Uniform {
                radiance: Vec3::ONE,
            });
            self.warnings.push(format!(
                "{}: the scene has no emitters and no environment; added a uniform white \
                 environment of radiance 1",
                self.source.display()
            ));
        }
    }
}
