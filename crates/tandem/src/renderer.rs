//! The one-call entry point: a scene in, an image out.
//!
//! ```no_run
//! let image = tandem::Renderer::from_path("scenes/cornell-box.toml")?.spp(16).render()?;
//! image.write_exr("cornell.exr")?;
//! println!("centre pixel: {}", image.pixel(128, 128));
//! # Ok::<(), tandem::RenderError>(())
//! ```
//!
//! [`Renderer`] validates its settings as the command line does (a sample count of zero is an
//! error, not a black image), prepares the scene ([`ShadingScene`]), builds the CPU BVH
//! ([`Bvh`]) unless another [`Tracer`] is given, and runs the driver
//! ([`integrator::render`]). Those parts stay public for programs
//! that need them; this module only puts them together.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use glam::Vec3;

use crate::accel::{Bvh, BvhKind};
use crate::film::{peak_radiance, Film, FilmError};
use crate::integrator::{self, RenderControl, RenderOptions, RenderStats, MAX_THREADS};
use crate::interaction::ShadingScene;
use crate::lanes::MAX_GATHER_ELEMENTS;
use crate::scene::{self, RenderSettings, Scene, SceneError};
use crate::tracer::{CpuTracer, Tracer};

/// Why a render could not be run or its image not written.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The scene file or model could not be loaded.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// A setting is out of range or the scene is inconsistent; the message names it and what is
    /// allowed.
    #[error("{0}")]
    Invalid(String),
    /// The image could not be written.
    #[error(transparent)]
    Film(#[from] FilmError),
}

/// A scene with the settings and the tracer to render it: build one with
/// [`Renderer::from_path`] or [`Renderer::new`], adjust it with the builder methods, and call
/// [`Renderer::render`].
///
/// Every builder method overrides the scene's own setting; nothing is checked until
/// [`render`](Renderer::render), which returns an error for a value out of range.
pub struct Renderer {
    scene: Scene,
    options: RenderOptions,
    tracer: Option<Arc<dyn Tracer>>,
}

impl Renderer {
    /// Loads a scene file (`.toml`) or a bare model (`.obj`, which gets a camera framing it and
    /// a default light when it has none), as [`scene::load`] does.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Renderer, RenderError> {
        Ok(Renderer::new(scene::load(path.as_ref())?))
    }

    /// A renderer for a scene built in code (or loaded and changed). The scene is checked when
    /// it is rendered.
    pub fn new(scene: Scene) -> Renderer {
        Renderer {
            scene,
            options: RenderOptions::default(),
            tracer: None,
        }
    }

    /// Samples per pixel, 1 to [`RenderSettings::MAX_SPP`].
    pub fn spp(mut self, spp: u32) -> Renderer {
        self.scene.settings.spp = spp;
        self
    }

    /// Image size in pixels (each 1 to [`RenderSettings::MAX_DIMENSION`]). The camera is not
    /// moved: a bare model's automatic camera keeps the aspect ratio it was placed for.
    pub fn size(mut self, width: u32, height: u32) -> Renderer {
        self.scene.settings.width = width;
        self.scene.settings.height = height;
        self
    }

    /// Seed of the random numbers: renders with the same seed and settings give the same image
    /// bit for bit, whatever the thread count or tracer.
    pub fn seed(mut self, seed: u64) -> Renderer {
        self.scene.settings.seed = seed;
        self
    }

    /// Worker threads, 0 (the default: every core) to [`MAX_THREADS`].
    pub fn threads(mut self, threads: usize) -> Renderer {
        self.options.threads = if threads == 0 {
            RenderOptions::default().threads
        } else {
            threads
        };
        self
    }

    /// Stop after this long (samples in flight finish and are kept); the render's
    /// [`RenderStats::stopped_early`] says whether it came before the last sample.
    pub fn time_limit(mut self, limit: Duration) -> Renderer {
        self.options.time_limit = Some(limit);
        self
    }

    /// Traces the rays with `tracer` instead of a CPU BVH of the scene built at the first render
    /// (a GPU tracer from `tandem-gpu`, or one of your own). It must answer for this scene's
    /// triangles, in the order of [`Scene::mesh`].
    pub fn tracer(mut self, tracer: impl Tracer + 'static) -> Renderer {
        self.tracer = Some(Arc::new(tracer));
        self
    }

    /// The run settings for what the builder methods do not cover (wave size, tile size, lane
    /// kernels): the driver's own [`RenderOptions`].
    pub fn options(mut self, options: RenderOptions) -> Renderer {
        self.options = options;
        self
    }

    /// The scene, with the settings as the builder methods left them.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The render settings (image size, samples, depth, seed), to change what the builder
    /// methods do not cover.
    pub fn settings_mut(&mut self) -> &mut RenderSettings {
        &mut self.scene.settings
    }

    /// Checks every setting and the scene's consistency: the rules of the scene file and of
    /// the command line.
    pub fn validate(&self) -> Result<(), RenderError> {
        let invalid = |m: String| Err(RenderError::Invalid(m));
        if let Err(e) = self.scene.settings.validate() {
            return invalid(e.to_string());
        }
        let o = &self.options;
        if !(1..=MAX_THREADS).contains(&o.threads) {
            return invalid(format!(
                "threads = {} is invalid: must be in 0..={MAX_THREADS} (0: every core)",
                o.threads
            ));
        }
        if let Some(t) = o.time_limit {
            if t.is_zero() {
                return invalid("the time limit must be positive".into());
            }
        }
        if o.sample_stride > 1 {
            return invalid(format!(
                "sample_stride = {} is invalid here: a Renderer renders consecutive samples (a \
                 shard of a distributed render runs integrator::render with shard::ShardSpec's \
                 options)",
                o.sample_stride
            ));
        }
        if !(1..=integrator::MAX_WAVE_SIZE).contains(&o.wave_size) {
            return invalid(format!(
                "wave_size = {} is invalid: must be in 1..={}",
                o.wave_size,
                integrator::MAX_WAVE_SIZE
            ));
        }
        check_scene(&self.scene)
    }

    /// Renders the scene: an image of `spp` samples per pixel (fewer where the time limit came
    /// first), which can be written, read as pixels, or continued with [`Renderer::resume`].
    pub fn render(&mut self) -> Result<Image, RenderError> {
        self.validate()?;
        let film = Film::with_peak(
            self.scene.settings.width,
            self.scene.settings.height,
            peak_radiance(&self.scene),
        );
        let mut image = Image {
            film,
            next_sample: 0,
            stats: Vec::new(),
        };
        self.resume(&mut image, self.scene.settings.spp)?;
        Ok(image)
    }

    /// Adds `spp` more samples per pixel to `image` (one this renderer made): the result is
    /// the image one render of all the samples would give, bit for bit, when neither stopped
    /// early. A render that stopped early leaves its unfinished samples out; the next one
    /// starts after them, so no sample is counted twice.
    pub fn resume(&mut self, image: &mut Image, spp: u32) -> Result<(), RenderError> {
        let s = &self.scene.settings;
        if (image.film.width(), image.film.height()) != (s.width, s.height) {
            return Err(RenderError::Invalid(format!(
                "the image is {}×{} but the renderer renders {}×{}",
                image.film.width(),
                image.film.height(),
                s.width,
                s.height
            )));
        }
        let mut settings = s.clone();
        settings.spp = spp;
        let total = image.next_sample as u64 + spp as u64;
        if spp == 0 || total > RenderSettings::MAX_SPP as u64 {
            return Err(RenderError::Invalid(format!(
                "{spp} more samples per pixel is invalid: the image has {} and may have at \
                 most {} (and at least one more)",
                image.next_sample,
                RenderSettings::MAX_SPP
            )));
        }
        self.validate()?;
        let tracer = match &self.tracer {
            Some(t) => Arc::clone(t),
            None => {
                let bvh = Bvh::build(&self.scene.mesh.positions, BvhKind::default());
                let t: Arc<dyn Tracer> = Arc::new(CpuTracer::new(bvh));
                self.tracer = Some(Arc::clone(&t));
                t
            }
        };
        let shading = ShadingScene::new(&self.scene);
        let options = RenderOptions {
            first_sample: image.next_sample,
            ..self.options.clone()
        };
        let stats = integrator::render(
            &shading,
            &settings,
            tracer.as_ref(),
            &image.film,
            &options,
            &RenderControl::default(),
        );
        image.next_sample += spp;
        image.stats.push(stats);
        Ok(())
    }
}

/// What [`Renderer::validate`] checks of a scene beyond its settings: triangles to render, a
/// material for every triangle, per-vertex arrays of the right length, finite positions, and
/// no more triangles than the wave's gathers address.
fn check_scene(scene: &Scene) -> Result<(), RenderError> {
    let invalid = |m: String| {
        Err(RenderError::Invalid(format!(
            "{}: {m}",
            scene.source.display()
        )))
    };
    let mesh = &scene.mesh;
    let n = mesh.positions.len();
    if n == 0 {
        return invalid("the scene has no triangles".into());
    }
    if n > MAX_GATHER_ELEMENTS / 9 {
        return invalid(format!(
            "{n} triangles: at most {} can be rendered",
            MAX_GATHER_ELEMENTS / 9
        ));
    }
    if mesh.material.len() != n {
        return invalid(format!(
            "{n} triangles but {} material indices",
            mesh.material.len()
        ));
    }
    if let Some(m) = mesh
        .material
        .iter()
        .find(|&&m| m as usize >= scene.materials.len())
    {
        return invalid(format!(
            "material index {m} but only {} materials",
            scene.materials.len()
        ));
    }
    for (what, len) in [("normals", mesh.normals.len()), ("uvs", mesh.uvs.len())] {
        if len != 0 && len != n {
            return invalid(format!("{n} triangles but {len} triangles of {what}"));
        }
    }
    if !mesh.positions.iter().flatten().all(|p| p.is_finite()) {
        return invalid("a vertex position is not finite".into());
    }
    Ok(())
}

/// A rendered image: linear-light RGB radiance per pixel, with the samples behind it, which a
/// [`Renderer`] can add to ([`Renderer::resume`]).
pub struct Image {
    film: Film,
    /// The sample index the next resumed render starts at.
    next_sample: u32,
    stats: Vec<RenderStats>,
}

impl Image {
    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.film.width()
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.film.height()
    }

    /// Every pixel's radiance (the mean of its samples), row-major from the top-left.
    pub fn pixels(&self) -> Vec<Vec3> {
        self.film.image()
    }

    /// The radiance of pixel (`x`, `y`), from the top-left.
    ///
    /// # Panics
    /// If the pixel is outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Vec3 {
        assert!(
            x < self.width() && y < self.height(),
            "pixel outside the image"
        );
        let i = y as usize * self.width() as usize + x as usize;
        self.film.image()[i]
    }

    /// Writes the image as 32-bit float linear-light OpenEXR.
    pub fn write_exr(&self, path: impl AsRef<Path>) -> Result<(), RenderError> {
        Ok(self.film.write_exr(path.as_ref())?)
    }

    /// Writes an 8-bit sRGB PNG preview, `exposure` stops brighter (0: as rendered).
    pub fn write_png(&self, path: impl AsRef<Path>, exposure: f32) -> Result<(), RenderError> {
        Ok(self.film.write_png(path.as_ref(), exposure)?)
    }

    /// Samples finished, over every pixel and every render that went into the image.
    pub fn samples(&self) -> u64 {
        self.film.total_samples()
    }

    /// What each render that went into the image reported (the first, then each resume).
    pub fn stats(&self) -> &[RenderStats] {
        &self.stats
    }

    /// The film itself: exact sums, sample counts per pixel.
    pub fn film(&self) -> &Film {
        &self.film
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Camera, Material, Mesh};

    /// A quad light above a floor, built in code.
    fn scene() -> Scene {
        let quad = |y: f32, s: f32, flip: bool| {
            let (a, b, c, d) = (
                Vec3::new(-s, y, -s),
                Vec3::new(s, y, -s),
                Vec3::new(s, y, s),
                Vec3::new(-s, y, s),
            );
            if flip {
                [[a, b, c], [a, c, d]]
            } else {
                [[a, c, b], [a, d, c]]
            }
        };
        let mut positions = quad(0.0, 2.0, false).to_vec();
        positions.extend(quad(2.0, 0.5, true));
        Scene {
            source: "(in code)".into(),
            mesh: Mesh {
                positions,
                material: vec![0, 0, 1, 1],
                ..Mesh::default()
            },
            materials: vec![
                Material::lambertian("floor", Vec3::splat(0.5)),
                Material::lambertian("light", Vec3::ZERO).with_emission(Vec3::splat(4.0)),
            ],
            camera: Camera::look_at(Vec3::new(0.0, 1.0, 4.0), Vec3::ZERO, Vec3::Y, 45.0).unwrap(),
            environments: Vec::new(),
            portals: Vec::new(),
            settings: RenderSettings {
                width: 16,
                height: 12,
                spp: 4,
                ..RenderSettings::default()
            },
            warnings: Vec::new(),
        }
    }

    #[test]
    fn zero_samples_is_an_error_not_a_black_image() {
        let e = Renderer::new(scene()).spp(0).render().err().unwrap();
        assert!(e.to_string().contains("render.spp = 0"), "{e}");
        let e = Renderer::new(scene()).threads(MAX_THREADS + 1).render();
        assert!(e.err().unwrap().to_string().contains("threads"));
        let mut bad = scene();
        bad.mesh.material[0] = 7;
        let e = Renderer::new(bad).render().err().unwrap();
        assert!(e.to_string().contains("material index 7"), "{e}");
    }

    #[test]
    fn resuming_equals_one_longer_render() {
        let mut r = Renderer::new(scene()).spp(3).threads(2);
        let mut a = r.render().unwrap();
        r.resume(&mut a, 5).unwrap();
        let b = Renderer::new(scene()).spp(8).threads(1).render().unwrap();
        assert_eq!(a.samples(), 16 * 12 * 8);
        assert_eq!(a.pixels(), b.pixels());
        assert!(a.pixels().iter().any(|p| p.x > 0.0));
        assert_eq!(a.stats().len(), 2);
        assert_eq!(a.pixel(3, 2), a.pixels()[2 * 16 + 3]);
    }
}
