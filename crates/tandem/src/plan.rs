//! The render plan: which effects a scene calls for, derived once at load.
//!
//! Only the machinery the plan names runs: without an environment, escaped rays end with no
//! lookup; without emitters, no light is sampled; without vertex normals, shading uses the
//! geometric normal directly. `tandem info` prints the plan.

use std::fmt;

use crate::geometry::triangle_area;
use crate::scene::{Environment, Scene, SurfaceModel};

/// The kind of light from infinity a scene has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnvironmentKind {
    /// A uniform dome.
    Uniform,
    /// A latitude–longitude map, importance sampled.
    Map,
    /// The Preetham sun and sky.
    Sky,
}

/// The effects a scene needs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RenderPlan {
    /// Number of emissive triangles that are lights: those of non-zero, finite area
    /// ([`triangle_area`]), as the light set counts them.
    pub area_lights: usize,
    /// The lights at infinity, in the scene's order.
    pub environments: Vec<EnvironmentKind>,
    /// Portals the lights at infinity are sampled through.
    pub portals: usize,
    /// Whether any surface is diffuse.
    pub diffuse: bool,
    /// Whether any surface is glossy (Blinn, GGX).
    pub glossy: bool,
    /// Whether any surface is a delta mirror.
    pub mirror: bool,
    /// Whether any surface is a dielectric (smooth or rough glass).
    pub dielectric: bool,
    /// Whether any triangle carries interpolated shading normals.
    pub shading_normals: bool,
    /// Whether any triangle carries texture coordinates.
    pub texture_coordinates: bool,
    /// Whether any used material has a diffuse texture that the mesh's coordinates can address,
    /// on a surface that [uses a diffuse colour](SurfaceModel::uses_diffuse_colour).
    pub textures: bool,
    /// Whether the camera has a lens (depth of field).
    pub thin_lens: bool,
    /// The delta surfaces' (mirror, smooth glass) share of the surface area that does not emit,
    /// in thousandths: how much of the scene caustic paths can start from.
    pub delta_area_per_mille: u32,
}

impl RenderPlan {
    /// Derives the plan of `scene`.
    pub fn new(scene: &Scene) -> RenderPlan {
        let used: Vec<bool> = {
            let mut u = vec![false; scene.materials.len()];
            for &m in &scene.mesh.material {
                u[m as usize] = true;
            }
            u
        };
        let used_materials = || {
            scene
                .materials
                .iter()
                .zip(&used)
                .filter(|(_, &u)| u)
                .map(|(m, _)| m)
        };
        // The light set's rule: an emissive triangle of zero or non-finite area is no light.
        let area_lights = scene
            .mesh
            .material
            .iter()
            .zip(&scene.mesh.positions)
            .filter(|(&m, p)| {
                scene.materials[m as usize].is_emissive() && triangle_area(p).is_some()
            })
            .count();
        // The delta surfaces' share of the area that does not emit.
        let (mut delta_area, mut all_area) = (0.0f64, 0.0f64);
        for (&m, p) in scene.mesh.material.iter().zip(&scene.mesh.positions) {
            let material = &scene.materials[m as usize];
            if material.is_emissive() {
                continue;
            }
            let a = triangle_area(p).map_or(0.0, f64::from);
            all_area += a;
            if matches!(
                material.surface,
                SurfaceModel::Mirror { .. } | SurfaceModel::Glass { .. }
            ) {
                delta_area += a;
            }
        }
        let delta_area_per_mille = if all_area > 0.0 {
            (1000.0 * delta_area / all_area).round() as u32
        } else {
            0
        };
        RenderPlan {
            delta_area_per_mille,
            area_lights,
            portals: if !scene.environments.is_empty() {
                scene.portals.len()
            } else {
                0
            },
            environments: scene
                .environments
                .iter()
                .map(|e| match e {
                    Environment::Uniform { .. } => EnvironmentKind::Uniform,
                    Environment::Map { .. } => EnvironmentKind::Map,
                    Environment::Sky(_) => EnvironmentKind::Sky,
                })
                .collect(),
            diffuse: used_materials().any(|m| {
                matches!(
                    m.surface,
                    SurfaceModel::Lambertian { .. } | SurfaceModel::Glossy { .. }
                )
            }),
            glossy: used_materials().any(|m| {
                matches!(
                    m.surface,
                    SurfaceModel::Glossy { .. }
                        | SurfaceModel::RoughConductor { .. }
                        | SurfaceModel::RoughGlass { .. }
                )
            }),
            mirror: used_materials().any(|m| matches!(m.surface, SurfaceModel::Mirror { .. })),
            dielectric: used_materials().any(|m| {
                matches!(
                    m.surface,
                    SurfaceModel::Glass { .. } | SurfaceModel::RoughGlass { .. }
                )
            }),
            shading_normals: (0..scene.mesh.len()).any(|i| scene.mesh.has_shading_normals(i)),
            texture_coordinates: !scene.mesh.uvs.is_empty(),
            // A texture counts only where it colours something. The loader never gives one to
            // a surface without a diffuse colour; a hand-built scene might.
            textures: !scene.mesh.uvs.is_empty()
                && used_materials()
                    .any(|m| m.albedo_texture.is_some() && m.surface.uses_diffuse_colour()),
            thin_lens: scene.camera.has_lens(),
        }
    }

    /// Whether there is any light source at all.
    pub fn has_lights(&self) -> bool {
        self.area_lights > 0 || !self.environments.is_empty()
    }

    /// The technique `render.integrator = "auto"` runs for this plan, and why; `reach` is
    /// [`LightReach::measure`]'s answer for the scene (`None` where it was not measured, or
    /// where nothing emits).
    ///
    /// Where the surfaces the camera sees receive under [`HIDDEN_LIGHT_REACH`] of their light
    /// samples unoccluded (a light behind a baffle or around a corner), the image is lit by
    /// interreflection, which eye paths find only where a bounce happens to sample the path to
    /// the light, and light subpaths carry from the light: bidirectional path tracing, 43×
    /// sooner than pt to 10⁻³ on `scenes/cornell-box-hidden-light.toml` (`docs/accuracy.md`;
    /// light tracing was 1.6× sooner still there, but cannot show a mirror or glass seen
    /// directly, and bdpt holds its strategies).
    ///
    /// Otherwise, where mirrors or glass meet at least [`CAUSTIC_DELTA_SEEN`] of the
    /// directions the camera's surfaces scatter to ([`LightReach::delta_seen`]; without a probe,
    /// where they cover at least [`CAUSTIC_DELTA_PER_MILLE`] of the area among diffuse or
    /// glossy ones), and any light shines, caustic paths (light → specular → diffuse → eye)
    /// carry a visible share of the image; eye paths find them only by chance, light subpaths
    /// sample them: two-way path tracing. Measured (`docs/accuracy.md`, relMSE at equal CPU
    /// time): twoway 2.5× ahead of pt on CornellBox-Sphere (12 % of those directions meet the
    /// spheres), 3.7× on spheres-map (7.5 %), 3.2× and 1.7× on the effect scenes with one small
    /// mirror or glass sphere (1.2 %, 0.7 %), while pt stays 1.5× ahead on the courtyard (0.1 %:
    /// its water) and on boxes whose mirrors and glass no path meets (0 %, though they are 13 %
    /// of the area in `tests/scenes/effects/hidden-all.toml`).
    pub fn choose_integrator(
        &self,
        reach: Option<LightReach>,
    ) -> (crate::scene::IntegratorKind, &'static str) {
        use crate::scene::IntegratorKind;
        let delta = self.mirror || self.dielectric;
        let lit_delta = delta && (self.diffuse || self.glossy) && self.has_lights();
        if self.has_lights() && reach.is_some_and(|r| r.share < HIDDEN_LIGHT_REACH) {
            (
                IntegratorKind::Bidirectional,
                "the surfaces the camera sees receive under 10 % of their light samples \
                 unoccluded: the light arrives by interreflection, which light subpaths carry \
                 (bdpt 43x sooner than pt on cornell-box-hidden-light, docs/accuracy.md)",
            )
        } else if let (true, Some(r)) = (lit_delta, reach) {
            if r.delta_seen >= CAUSTIC_DELTA_SEEN {
                (
                    IntegratorKind::TwoWay,
                    "mirrors or glass meet at least 0.3 % of the directions the camera's \
                     surfaces scatter to: caustic paths, which light subpaths sample (1.7-3.7x \
                     sooner than pt, docs/accuracy.md)",
                )
            } else {
                (
                    IntegratorKind::Path,
                    "mirrors or glass meet under 0.3 % of the directions the camera's surfaces \
                     scatter to: too few caustic paths to pay for light subpaths (pt 1.5x ahead \
                     on the courtyard, docs/accuracy.md)",
                )
            }
        } else if lit_delta && self.delta_area_per_mille >= CAUSTIC_DELTA_PER_MILLE {
            (
                IntegratorKind::TwoWay,
                "mirrors or glass cover at least 1 % of the lit diffuse and glossy surfaces: \
                 caustic paths, which light subpaths sample (1.8-3.7x sooner than pt, \
                 docs/accuracy.md)",
            )
        } else if lit_delta {
            (
                IntegratorKind::Path,
                "mirrors or glass cover under 1 % of the surface area: too few caustic paths to \
                 pay for light subpaths (pt 1.5x ahead on the courtyard, docs/accuracy.md)",
            )
        } else {
            (
                IntegratorKind::Path,
                "no caustic path (no mirror or glass among lit diffuse surfaces): path tracing \
                 reaches an error 2-4x sooner than the bidirectional techniques \
                 (docs/accuracy.md)",
            )
        }
    }
}

/// The technique a render of `scene` with `settings` runs: `settings.integrator`, or for
/// `auto` the plan's choice with the light-reach probe through `tracer` (which runs only then).
pub fn technique(
    scene: &crate::interaction::ShadingScene,
    settings: &crate::scene::RenderSettings,
    tracer: &dyn crate::tracer::Tracer,
) -> crate::scene::IntegratorKind {
    match settings.integrator {
        crate::scene::IntegratorKind::Auto => {
            let reach = LightReach::measure(scene, settings, tracer);
            scene.plan.choose_integrator(reach).0
        }
        k => k,
    }
}

/// The share of unoccluded light samples ([`LightReach::share`]) under which `auto` chooses
/// bidirectional path tracing: the hidden-light box measures 0.037 (its walls' strips above
/// the baffle see the light at grazing angles), the other shipped scenes 0.40 (the courtyard)
/// to 0.89, the effect test scenes 0.22 and more (`tandem info`, `tests/render_plan.rs`).
pub const HIDDEN_LIGHT_REACH: f32 = 0.1;

/// How much of the light the surfaces the camera sees receive straight from the lights: the
/// share of next-event light samples from the first hits of a grid of camera rays that reach
/// the light unoccluded, among those that would contribute if nothing were in the way; and how
/// much of what those surfaces scatter to is a mirror or glass ([`LightReach::delta_seen`]).
///
/// A probe of [`LightReach::GRID`]² camera rays through pixel centres, followed through up
/// to [`LightReach::DELTA_BOUNCES`] mirror and glass bounces, and [`LightReach::SAMPLES`]
/// light samples at each first non-delta hit, weighted by their direct-light estimates
/// (so a wall's grazing view of a light counts for little), drawn from a fixed key
/// (not the render's seed, so the choice does not depend on it): a batch or two per bounce
/// through the render's own tracer, about a millisecond. CPU and GPU tracers can disagree on
/// a grazing ray or two, which moves the share by well under a per cent: the choice flips
/// only for a scene within that of [`HIDDEN_LIGHT_REACH`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightReach {
    /// Unoccluded samples over contributing samples, in `[0, 1]`; 0 where no sample would
    /// contribute (every light faces away from what the camera sees).
    pub share: f32,
    /// The share of directions scattered from the same hits (by their BSDFs) whose first hit
    /// is a mirror or smooth glass: how much of what the camera's surfaces see can bring
    /// them caustics.
    pub delta_seen: f32,
    /// Light samples that would contribute if unoccluded (the share's denominator).
    pub samples: u32,
}

impl LightReach {
    /// Camera rays per side of the probe's grid.
    pub const GRID: u32 = 32;
    /// Light samples per first hit.
    pub const SAMPLES: u32 = 4;
    /// Mirror and glass bounces a probe ray follows to reach a surface that samples lights
    /// (a camera behind a window, inside a glass sphere, looking into a mirror).
    pub const DELTA_BOUNCES: u32 = 4;

    /// Probes `scene` as the camera of `settings` sees it, through `tracer`; `None` where the
    /// scene has no light or the probe's rays meet no surface that samples lights (they all
    /// escape, or end in mirrors and glass).
    pub fn measure(
        scene: &crate::interaction::ShadingScene,
        settings: &crate::scene::RenderSettings,
        tracer: &dyn crate::tracer::Tracer,
    ) -> Option<LightReach> {
        use crate::bsdf::TransportMode;
        use crate::geometry::spawn::spawn_ray;
        use crate::light::LightContext;
        use crate::rng::SampleKey;
        use crate::tracer::RayBatch;
        if !scene.plan.has_lights() {
            return None;
        }
        let film = scene
            .scene
            .camera
            .film_rays(settings.width, settings.height);
        let mut rays = RayBatch::default();
        for j in 0..Self::GRID {
            for i in 0..Self::GRID {
                let x = (i as f32 + 0.5) / Self::GRID as f32 * settings.width as f32;
                let y = (j as f32 + 0.5) / Self::GRID as f32 * settings.height as f32;
                rays.closest.push(film.generate(x, y));
            }
        }
        let mut shadow = RayBatch::default();
        // Each sample's direct-light estimate (luminance of f·cos·L / pdf, times the weight of
        // the mirror and glass bounces before it).
        let mut estimates = Vec::new();
        let mut weights = vec![1.0f32; rays.closest.len()];
        // First non-delta hits: none means the camera sees nothing the probe can judge.
        let mut surfaces = 0u32;
        let mut keys: Vec<u32> = (0..rays.closest.len() as u32).collect();
        for bounce in 0..=Self::DELTA_BOUNCES {
            tracer.trace(&mut rays);
            let mut next = RayBatch::default();
            let (mut next_weights, mut next_keys) = (Vec::new(), Vec::new());
            for (k, (ray, hit)) in rays.closest.iter().zip(&rays.hits).enumerate() {
                if !hit.is_hit() {
                    continue;
                }
                let sp = scene.surface(hit);
                let key = SampleKey::new(0, keys[k], bounce);
                let wo = -ray.d();
                if sp.scatter.bsdf.is_delta() {
                    // Seen through a mirror or glass: follow it (one lobe, chosen at random).
                    if let Some((wi, weight, _)) = sp.scatter.sample(
                        wo,
                        key.uniform(0),
                        key.uniform2(1),
                        TransportMode::Radiance,
                    ) {
                        next.closest.push(spawn_ray(sp.p, sp.p_error, sp.ng, wi));
                        next_weights.push(weights[k] * crate::light::luminance(weight));
                        next_keys.push(keys[k]);
                    }
                    continue;
                }
                surfaces += 1;
                let here = LightContext {
                    p: sp.p,
                    p_error: sp.p_error,
                    n: sp.scatter.frame.n,
                    ng: sp.ng,
                };
                for s in 0..Self::SAMPLES {
                    let Some(ls) =
                        scene
                            .lights
                            .sample(&here, key.uniform(3 + 3 * s), key.uniform2(4 + 3 * s))
                    else {
                        continue;
                    };
                    let (f, _) = sp.scatter.eval_cos_pdf(wo, ls.wi, TransportMode::Radiance);
                    let c =
                        weights[k] * crate::light::luminance(f * ls.radiance) / ls.pdf_solid_angle;
                    if ls.pdf_solid_angle > 0.0 && c > 0.0 && c.is_finite() {
                        shadow.shadow.push(ls.shadow_ray(&here));
                        estimates.push(c as f64);
                    }
                }
                // Where the surface scatters to: does it see mirrors or glass?
                for s in 0..Self::SAMPLES {
                    if let Some((wi, _, _)) = sp.scatter.sample(
                        wo,
                        key.uniform(20 + 3 * s),
                        key.uniform2(21 + 3 * s),
                        TransportMode::Radiance,
                    ) {
                        shadow.closest.push(spawn_ray(sp.p, sp.p_error, sp.ng, wi));
                    }
                }
            }
            if next.closest.is_empty() {
                break;
            }
            (rays, weights, keys) = (next, next_weights, next_keys);
        }
        if surfaces == 0 {
            return None;
        }
        let samples = shadow.shadow.len() as u32;
        let all: f64 = estimates.iter().sum();
        if samples == 0 || all <= 0.0 {
            return Some(LightReach {
                share: 0.0,
                samples,
                delta_seen: 0.0,
            });
        }
        tracer.trace(&mut shadow);
        let delta_hits = shadow
            .hits
            .iter()
            .filter(|h| h.is_hit() && scene.surface(h).scatter.bsdf.is_delta())
            .count();
        let delta_seen = delta_hits as f32 / shadow.hits.len().max(1) as f32;
        let reached: f64 = estimates
            .iter()
            .zip(&shadow.occluded)
            .filter(|(_, &o)| o == 0)
            .map(|(c, _)| c)
            .sum();
        Some(LightReach {
            share: (reached / all) as f32,
            samples,
            delta_seen,
        })
    }
}

/// The share of the directions the camera's surfaces scatter to that must meet a mirror or
/// glass ([`LightReach::delta_seen`]) for `auto` to choose two-way path tracing: between the
/// courtyard's 0.001 (pt ahead) and the effect scene with one small glass sphere's 0.007
/// (two-way ahead), `docs/accuracy.md`.
pub const CAUSTIC_DELTA_SEEN: f32 = 0.003;

/// Without a probe ([`LightReach`]): the share of the non-emitting surface area, in
/// thousandths, that delta surfaces must cover for `auto` to choose two-way path tracing: between the courtyard's 3 (pt ahead) and
/// spheres-map's 24 (two-way ahead), `docs/accuracy.md`.
pub const CAUSTIC_DELTA_PER_MILLE: u32 = 10;

impl fmt::Display for RenderPlan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "render plan:")?;
        writeln!(
            f,
            "  area lights        {} emissive triangles",
            self.area_lights
        )?;
        if self.environments.is_empty() {
            writeln!(
                f,
                "  environment        none (escaped rays end without lookup)"
            )?;
        }
        for kind in &self.environments {
            let what = match kind {
                EnvironmentKind::Uniform => "uniform dome",
                EnvironmentKind::Map => "latitude-longitude map, sampled by luminance x sin(theta)",
                EnvironmentKind::Sky => {
                    "Preetham sun and sky, sampled together (sun disk and sky grid)"
                }
            };
            writeln!(f, "  environment        {what}")?;
        }
        if self.environments.len() > 1 {
            writeln!(
                f,
                "                     ({} lights at infinity, summed; chosen by power)",
                self.environments.len()
            )?;
        }
        if self.portals > 0 {
            writeln!(
                f,
                "  portals            {}: light from infinity sampled through them inside",
                self.portals
            )?;
        }
        let mut kinds = Vec::new();
        for (on, name) in [
            (self.diffuse, "diffuse"),
            (self.glossy, "glossy"),
            (self.mirror, "delta mirror"),
            (self.dielectric, "dielectric"),
        ] {
            if on {
                kinds.push(name);
            }
        }
        writeln!(f, "  BSDF kinds         {}", kinds.join(", "))?;
        if self.mirror || self.dielectric {
            writeln!(
                f,
                "  specular paths     yes (delta lobes: no light sampling at those vertices; \
                 {:.1} % of the surface area)",
                self.delta_area_per_mille as f64 / 10.0
            )?;
        } else {
            writeln!(f, "  specular paths     none (no delta surfaces)")?;
        }
        writeln!(
            f,
            "  shading normals    {}",
            if self.shading_normals {
                "interpolated vertex normals"
            } else {
                "geometric only"
            }
        )?;
        writeln!(
            f,
            "  texture coords     {}",
            match (self.texture_coordinates, self.textures) {
                (_, true) => "diffuse textures (map_Kd), bilinear",
                (true, false) => "coordinates present, no texture used",
                _ => "none",
            }
        )?;
        write!(
            f,
            "  camera             {}",
            if self.thin_lens {
                "thin lens (depth of field)"
            } else {
                "pinhole"
            }
        )
    }
}

/// One effect of the plan, for people: whether it is on, why (what in the scene calls for it),
/// and what the renderer runs for it (or leaves out when it is off).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Effect {
    /// The effect's name.
    pub name: &'static str,
    /// Whether the scene calls for it.
    pub on: bool,
    /// What in the scene turns it on, or that nothing does.
    pub why: String,
    /// What runs for it when on; what is skipped when off.
    pub cost: &'static str,
}

/// `names` of at most `n`, then how many more.
fn some_of(names: &[String], n: usize) -> String {
    let mut s = names.iter().take(n).cloned().collect::<Vec<_>>().join(", ");
    if names.len() > n {
        s.push_str(&format!(" and {} more", names.len() - n));
    }
    s
}

impl RenderPlan {
    /// Each effect of the plan with the reason it is on or off in `scene` (the scene this plan
    /// was derived from): the materials, lights and settings that call for it.
    pub fn effects(&self, scene: &Scene) -> Vec<Effect> {
        let mut triangles = vec![0usize; scene.materials.len()];
        for &m in &scene.mesh.material {
            triangles[m as usize] += 1;
        }
        let used = |pred: &dyn Fn(&crate::scene::Material) -> bool| -> Vec<String> {
            scene
                .materials
                .iter()
                .zip(&triangles)
                .filter(|(m, &n)| n > 0 && pred(m))
                .map(|(m, n)| format!("{} ({n} triangles)", m.name))
                .collect()
        };
        let by_materials = |names: Vec<String>, none: &str| {
            if names.is_empty() {
                none.to_string()
            } else {
                format!("materials {}", some_of(&names, 4))
            }
        };
        let emitters = used(&|m| m.is_emissive());
        let env_why = if scene.environments.is_empty() {
            "no [environment] in the scene file".to_string()
        } else {
            scene
                .environments
                .iter()
                .map(|e| match e {
                    Environment::Uniform { radiance } => format!(
                        "a uniform dome of radiance ({}, {}, {})",
                        radiance.x, radiance.y, radiance.z
                    ),
                    Environment::Map { path, .. } => format!("the map {}", path.display()),
                    Environment::Sky(s) => format!("the Preetham sky, turbidity {}", s.turbidity),
                })
                .collect::<Vec<_>>()
                .join("; ")
        };
        vec![
            Effect {
                name: "area lights",
                on: self.area_lights > 0,
                why: if self.area_lights > 0 {
                    format!(
                        "{} emissive triangles of {}",
                        self.area_lights,
                        some_of(&emitters, 4)
                    )
                } else {
                    "no material emits".into()
                },
                cost: if self.area_lights > 0 {
                    "light sampling at every non-delta vertex, MIS at emitter hits"
                } else {
                    "no light sampling of emitters, no emission lookups at hits"
                },
            },
            Effect {
                name: "lights at infinity",
                on: !self.environments.is_empty(),
                why: env_why,
                cost: if self.environments.is_empty() {
                    "escaped rays end with no lookup"
                } else {
                    "a lookup per escaped ray, light sampling of the environment, MIS"
                },
            },
            Effect {
                name: "portals",
                on: self.portals > 0,
                why: if self.portals > 0 {
                    format!(
                        "{} [[portal]] {} in the scene file",
                        self.portals,
                        if self.portals == 1 {
                            "entry"
                        } else {
                            "entries"
                        }
                    )
                } else if !scene.portals.is_empty() {
                    "portals given, but no light at infinity to sample through them".into()
                } else {
                    "no [[portal]] in the scene file".into()
                },
                cost: if self.portals > 0 {
                    "the lights at infinity are sampled through the portals inside them"
                } else {
                    "lights at infinity are sampled over the whole sphere"
                },
            },
            Effect {
                name: "glossy surfaces",
                on: self.glossy,
                why: by_materials(
                    used(&|m| {
                        matches!(
                            m.surface,
                            SurfaceModel::Glossy { .. }
                                | SurfaceModel::RoughConductor { .. }
                                | SurfaceModel::RoughGlass { .. }
                        )
                    }),
                    "no Blinn or GGX material",
                ),
                cost: if self.glossy {
                    "the generic per-lane code at those vertices (the rest keep the lane kernel)"
                } else {
                    "no glossy lobes evaluated"
                },
            },
            Effect {
                name: "delta surfaces",
                on: self.mirror || self.dielectric,
                why: by_materials(
                    used(&|m| {
                        matches!(
                            m.surface,
                            SurfaceModel::Mirror { .. } | SurfaceModel::Glass { .. }
                        )
                    }),
                    "no mirror or smooth glass",
                ),
                cost: if self.mirror || self.dielectric {
                    "no light sampling at those vertices; the generic per-lane code shades them"
                } else {
                    "every vertex samples the lights"
                },
            },
            Effect {
                name: "shading normals",
                on: self.shading_normals,
                why: if self.shading_normals {
                    "the models carry vertex normals (face_normals = true ignores them)".into()
                } else {
                    "no vertex normals (or face_normals = true)".into()
                },
                cost: if self.shading_normals {
                    "a normal interpolated per hit, the adjoint correction in light paths"
                } else {
                    "the geometric normal is the shading frame"
                },
            },
            Effect {
                name: "textures",
                on: self.textures,
                why: by_materials(
                    used(&|m| m.albedo_texture.is_some() && m.surface.uses_diffuse_colour()),
                    "no diffuse texture (map_Kd) on a surface with a diffuse colour",
                ),
                cost: if self.textures {
                    "a bilinear lookup per hit on those materials only"
                } else {
                    "no texture lookups"
                },
            },
            Effect {
                name: "depth of field",
                on: self.thin_lens,
                why: if self.thin_lens {
                    "camera.model = \"thin_lens\"".into()
                } else {
                    "a pinhole camera".into()
                },
                cost: if self.thin_lens {
                    "a lens sample per camera ray and per lens connection"
                } else {
                    "no lens samples"
                },
            },
        ]
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use glam::{Vec2, Vec3};

    use super::*;
    use crate::scene::{Camera, Material, Mesh, RenderSettings};

    fn scene(positions: Vec<[Vec3; 3]>, materials: Vec<Material>, material: Vec<u32>) -> Scene {
        Scene {
            source: PathBuf::from("<plan test>"),
            mesh: Mesh {
                positions,
                normals: Vec::new(),
                uvs: Vec::new(),
                material,
            },
            materials,
            camera: Camera::look_at(Vec3::Z, Vec3::ZERO, Vec3::Y, 40.0).unwrap(),
            environments: Vec::new(),
            portals: Vec::new(),
            settings: RenderSettings::default(),
            warnings: Vec::new(),
        }
    }

    #[test]
    fn area_lights_skip_degenerate_emitters_like_the_light_set() {
        let lamp = Material::lambertian("lamp", Vec3::splat(0.5)).with_emission(Vec3::ONE);
        let grey = Material::lambertian("grey", Vec3::splat(0.5));
        let (o, x, y) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        let positions = vec![
            [o, x, y],                 // a light
            [o, x, 2.0 * x],           // collinear: zero area
            [o, o, y],                 // repeated vertex
            [o, 1e-30 * x, 1e-30 * y], // the area underflows to 0
            [o, 1e30 * x, 1e30 * y],   // the area overflows to infinity
            [o, x, Vec3::new(f32::NAN, 0.0, 0.0)],
            [o, y, x], // a light facing the other way
            [o, x, y], // not emissive
        ];
        let material = vec![0, 0, 0, 0, 0, 0, 0, 1];
        let s = scene(positions, vec![lamp, grey], material);
        let plan = RenderPlan::new(&s);
        assert_eq!(plan.area_lights, 2);
        assert_eq!(
            plan.area_lights,
            crate::light::LightSet::new(&s).area_lights().len()
        );
        assert!(plan.has_lights());
        assert!(plan.to_string().contains("2 emissive triangles"), "{plan}");
        // Only degenerate emitters: no light at all.
        let s = scene(
            vec![[o, x, 2.0 * x]],
            vec![Material::lambertian("lamp", Vec3::ONE).with_emission(Vec3::ONE)],
            vec![0],
        );
        assert_eq!(RenderPlan::new(&s).area_lights, 0);
        assert!(!RenderPlan::new(&s).has_lights());
    }

    #[test]
    fn textures_count_only_on_surfaces_with_a_diffuse_colour() {
        let texture = std::sync::Arc::new(crate::texture::Texture::constant(Vec3::ONE));
        let mut m = Material::lambertian("tiles", Vec3::splat(0.5));
        m.albedo_texture = Some(texture);
        let mut s = scene(
            vec![[Vec3::ZERO, Vec3::X, Vec3::Y]],
            vec![m.clone()],
            vec![0],
        );
        s.mesh.uvs = vec![[Vec2::ZERO, Vec2::X, Vec2::Y]];
        assert!(RenderPlan::new(&s).textures);
        // A mirror given a texture by hand: the texture colours nothing.
        s.materials[0].surface = SurfaceModel::Mirror {
            reflectance: Vec3::ONE,
        };
        assert!(!RenderPlan::new(&s).textures);
        // Without texture coordinates no texture is used either.
        s.materials[0] = m;
        s.mesh.uvs.clear();
        assert!(!RenderPlan::new(&s).textures);
    }

    /// A floor at y = 0 under a light facing down at y = 2, the camera above looking down at
    /// the floor between them; with `baffle`, a grey square between the light and the floor.
    fn lit_floor(baffle: bool) -> Scene {
        let quad = |c: Vec3, a: Vec3, b: Vec3| {
            [
                [c - a - b, c + a - b, c + a + b],
                [c - a - b, c + a + b, c - a + b],
            ]
        };
        let (x, z) = (Vec3::X, Vec3::Z);
        let mut positions = Vec::new();
        let mut material = Vec::new();
        // The floor faces up ((p1 − p0) × (p2 − p0) = +y with a = z, b = x).
        positions.extend(quad(Vec3::ZERO, 3.0 * z, 3.0 * x));
        material.extend([0, 0]);
        // The light faces down.
        positions.extend(quad(2.0 * Vec3::Y, 0.5 * x, 0.5 * z));
        material.extend([1, 1]);
        if baffle {
            positions.extend(quad(1.9 * Vec3::Y, 2.5 * x, 2.5 * z));
            material.extend([0, 0]);
        }
        let grey = Material::lambertian("grey", Vec3::splat(0.5));
        let lamp = Material::lambertian("lamp", Vec3::splat(0.5)).with_emission(Vec3::ONE);
        let mut s = scene(positions, vec![grey, lamp], material);
        // Under the baffle, looking at the floor from the side.
        s.camera = Camera::look_at(Vec3::new(0.0, 1.0, 2.9), Vec3::ZERO, Vec3::Y, 60.0).unwrap();
        s
    }

    fn reach(s: &Scene) -> Option<LightReach> {
        let shading = crate::interaction::ShadingScene::new(s);
        let tracer = crate::tracer::CpuTracer::new(crate::accel::Bvh::build(
            &s.mesh.positions,
            crate::accel::BvhKind::default(),
        ));
        LightReach::measure(&shading, &s.settings, &tracer)
    }

    #[test]
    fn light_reach_is_the_share_of_direct_light_that_arrives() {
        use crate::scene::IntegratorKind;
        let open = reach(&lit_floor(false)).unwrap();
        assert!(open.share > 0.99 && open.samples > 1000, "{open:?}");
        let plan = RenderPlan::new(&lit_floor(false));
        assert_eq!(plan.choose_integrator(Some(open)).0, IntegratorKind::Path);
        let hidden = reach(&lit_floor(true)).unwrap();
        assert!(hidden.share < 0.01 && hidden.samples > 1000, "{hidden:?}");
        assert_eq!(
            plan.choose_integrator(Some(hidden)).0,
            IntegratorKind::Bidirectional
        );
        // Looking away from everything: nothing to judge.
        let mut away = lit_floor(false);
        away.camera = Camera::look_at(
            Vec3::new(0.0, 1.0, 2.9),
            Vec3::new(0.0, 1.0, 9.0),
            Vec3::Y,
            60.0,
        )
        .unwrap();
        assert_eq!(reach(&away), None);
        // No light at all: nothing to reach.
        let mut dark = lit_floor(false);
        dark.materials[1] = Material::lambertian("lamp", Vec3::splat(0.5));
        assert_eq!(reach(&dark), None);
    }
}
