//! Lights: one [`Light`] kind per emitter type, and the [`LightSet`] that chooses among them.
//!
//! Every kind answers the same questions, which is what unidirectional and bidirectional
//! techniques need:
//! - incident radiance at a shading point ([`LightContext`]): sample a direction or point with
//!   its density per unit solid angle (`sample_li`), and the density of a given one (`pdf_li`);
//! - emitted radiance towards a direction;
//! - an emitted ray for light paths with its positional and directional densities
//!   (`sample_le`), and those densities for a given ray (`pdf_le`);
//! - total power, by which [`LightSet`] chooses a light (an [`AliasTable`]);
//! - a preprocess step that receives the scene's bounds ([`SceneBounds`]), which lights at
//!   infinity need for their power and emitted rays.
//!
//! Kinds: [`AreaLight`] (an emissive triangle), and the lights at infinity: [`UniformEnvironment`],
//! [`EnvironmentMap`] and [`SunSky`] (the Preetham sun and sky, [`preetham`]).
//! Densities returned by [`LightSet`] include the probability of choosing the light, which is
//! what multiple importance sampling needs.

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod area;
mod environment;
mod envmap;
mod orientation;
mod portal;
pub mod preetham;
pub mod solar;
mod sunsky;

use glam::{Vec2, Vec3};

use crate::geometry::spawn::{spawn_ray, spawn_ray_to};
use crate::geometry::Ray;
use crate::sampling::AliasTable;
use crate::scene::{Environment, Scene};

pub use area::AreaLight;
pub use environment::UniformEnvironment;
pub use envmap::EnvironmentMap;
pub use orientation::SkyFrame;
pub use portal::{Portal, PortalLight, Portals};
pub use sunsky::{SunSky, SunSkySampling, SunSkySettings};

/// Luminance of linear sRGB/Rec.709 RGB.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// The sphere bounding a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneBounds {
    /// Centre.
    pub centre: Vec3,
    /// Radius (positive).
    pub radius: f32,
}

impl SceneBounds {
    /// The unit sphere at the origin (for a scene without geometry).
    pub const UNIT: SceneBounds = SceneBounds {
        centre: Vec3::ZERO,
        radius: 1.0,
    };

    /// The sphere around the bounding box of the triangles `positions` (the unit sphere when
    /// there is none).
    pub fn of_triangles(positions: &[[Vec3; 3]]) -> SceneBounds {
        let (lo, hi) = positions.iter().flatten().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        if lo.x <= hi.x {
            SceneBounds {
                centre: 0.5 * (lo + hi),
                radius: (0.5 * (hi - lo).length()).max(f32::MIN_POSITIVE),
            }
        } else {
            SceneBounds::UNIT
        }
    }
}

impl SceneBounds {
    /// Density per unit area of the origins of [`SceneBounds::emitted_from_infinity`]: uniform
    /// on a disk of the bounding radius.
    #[inline]
    pub fn disk_density(&self) -> f32 {
        1.0 / (std::f32::consts::PI * self.radius * self.radius)
    }

    /// The emitted ray of a light at infinity arriving from direction `w` (unit, towards the
    /// light) with `radiance` (pbrt-v4's `SampleLe` of its infinite lights): the origin uniform
    /// on the disk of the bounding radius perpendicular to `w` from `u_pos`, pushed out of the
    /// bounding sphere; `pdf_direction` is the light's density of `w`.
    #[inline]
    pub fn emitted_from_infinity(
        &self,
        w: Vec3,
        u_pos: Vec2,
        radiance: Vec3,
        pdf_direction: f32,
    ) -> EmittedRay {
        let frame = crate::sampling::Frame::from_normal(-w);
        let d = crate::sampling::concentric_disk(u_pos);
        let r = self.radius;
        let on_disk = self.centre + r * frame.to_world(Vec3::new(d.x, d.y, 0.0));
        let origin = on_disk + r * w;
        EmittedRay {
            ray: Ray::new(origin, -w, 0.0, f32::INFINITY),
            p: origin,
            p_error: Vec3::ZERO,
            n: -w,
            radiance,
            pdf_position: self.disk_density(),
            pdf_direction,
        }
    }
}

/// The shading point a light is sampled from: position with its error bound, the shading
/// normal and the geometric normal (portals and cosine-aware sampling use the normals).
#[derive(Clone, Copy, Debug)]
pub struct LightContext {
    /// Position.
    pub p: Vec3,
    /// Rounding-error bound of `p`, per axis.
    pub p_error: Vec3,
    /// Unit shading normal (the geometric one where the surface has none).
    pub n: Vec3,
    /// Unit geometric normal, which shadow rays leave along.
    pub ng: Vec3,
}

/// Where a light sample lies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightPoint {
    /// A point on a surface emitter.
    Surface {
        /// The point.
        p: Vec3,
        /// Rounding-error bound of `p`.
        p_error: Vec3,
        /// Unit normal of the emitter at `p`.
        n: Vec3,
    },
    /// Infinitely far along the sample's direction: the shadow ray is unbounded.
    Infinite,
}

/// A sampled light point or direction, as seen from a receiving point.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Unit direction from the receiver towards the light.
    pub wi: Vec3,
    /// Radiance arriving along `-wi`.
    pub radiance: Vec3,
    /// Density of the sample per unit solid angle at the receiver (from [`LightSet`]: the
    /// choice of the light included; from a [`Light`]: the light's alone).
    pub pdf_solid_angle: f32,
    /// Where the sample lies.
    pub point: LightPoint,
}

impl LightSample {
    /// The shadow ray from the receiver of `ctx` to the sample: stopping just short of a point
    /// on a surface emitter, unbounded towards a light at infinity.
    #[inline]
    pub fn shadow_ray(&self, ctx: &LightContext) -> Ray {
        match self.point {
            LightPoint::Surface { p, p_error, n } => {
                spawn_ray_to(ctx.p, ctx.p_error, ctx.ng, p, p_error, n)
            }
            LightPoint::Infinite => spawn_ray(ctx.p, ctx.p_error, ctx.ng, self.wi),
        }
    }
}

/// A ray leaving a light, for light paths.
#[derive(Clone, Copy, Debug)]
pub struct EmittedRay {
    /// The ray (its origin offset off an emitting surface).
    pub ray: Ray,
    /// The sampled point before the offset: on the emitter, or on the disk of a light at
    /// infinity (light paths connect it to the camera).
    pub p: Vec3,
    /// Rounding-error bound of `p`, per axis.
    pub p_error: Vec3,
    /// Unit normal at the origin: the emitter's, or the ray's direction for a light at
    /// infinity (whose origin lies on a disk perpendicular to it).
    pub n: Vec3,
    /// Radiance carried along the ray.
    pub radiance: Vec3,
    /// Density of the origin per unit area (of the emitter, or of the disk).
    pub pdf_position: f32,
    /// Density of the direction per unit solid angle.
    pub pdf_direction: f32,
}

/// One light of a scene.
#[derive(Clone, Debug)]
pub enum Light {
    /// An emissive triangle.
    Area(AreaLight),
    /// Uniform light from infinity.
    Uniform(UniformEnvironment),
    /// Light from infinity given by a latitude–longitude image.
    Map(EnvironmentMap),
    /// The Preetham sun and sky (boxed: its model is the largest light by far).
    Sky(Box<SunSky>),
    /// A light at infinity sampled through the scene's portals.
    Portal(Box<PortalLight>),
}

impl Light {
    /// Whether the light lies at infinity (rays that escape the scene see it).
    #[inline]
    pub fn is_infinite(&self) -> bool {
        matches!(
            self,
            Light::Uniform(_) | Light::Map(_) | Light::Sky(_) | Light::Portal(_)
        )
    }

    /// Receives the scene's bounds (lights at infinity need them).
    pub fn preprocess(&mut self, bounds: SceneBounds) {
        match self {
            Light::Area(_) => {}
            Light::Uniform(e) => e.preprocess(bounds),
            Light::Map(e) => e.preprocess(bounds),
            Light::Sky(e) => e.preprocess(bounds),
            Light::Portal(p) => p.light.preprocess(bounds),
        }
    }

    /// Samples incident radiance at the receiver of `ctx` with numbers `u`; the density is the
    /// light's alone, per unit solid angle.
    #[inline]
    pub fn sample_li(&self, ctx: &LightContext, u: Vec2) -> Option<LightSample> {
        match self {
            Light::Area(l) => l.sample_li(ctx, u),
            Light::Uniform(e) => Some(e.sample_li(ctx, u)),
            Light::Map(e) => e.sample_li(ctx, u),
            Light::Sky(e) => e.sample_li(ctx, u),
            Light::Portal(p) => p.sample_li(ctx, u),
        }
    }

    /// An emitted ray from numbers `u_pos` (its origin) and `u_dir` (its direction).
    #[inline]
    pub fn sample_le(&self, u_pos: Vec2, u_dir: Vec2) -> Option<EmittedRay> {
        match self {
            Light::Area(l) => l.sample_le(u_pos, u_dir),
            Light::Uniform(e) => e.sample_le(u_pos, u_dir),
            Light::Map(e) => e.sample_le(u_pos, u_dir),
            Light::Sky(e) => e.sample_le(u_pos, u_dir),
            Light::Portal(p) => p.sample_le(u_pos, u_dir),
        }
    }

    /// The densities (per unit area, per unit solid angle) with which
    /// [`Light::sample_le`] emits a ray travelling along `dir` from a point of the light.
    #[inline]
    pub fn pdf_le(&self, dir: Vec3) -> (f32, f32) {
        match self {
            Light::Area(l) => l.pdf_le(dir),
            Light::Uniform(e) => e.pdf_le(dir),
            Light::Map(e) => e.pdf_le(dir),
            Light::Sky(e) => e.pdf_le(dir),
            Light::Portal(p) => p.light.pdf_le(dir),
        }
    }

    /// What a ray travelling along `dir` out of the scene receives from this light, if it lies
    /// at infinity: the radiance and the density per unit solid angle with which
    /// [`Light::sample_li`] chooses that direction (the light's alone) at the receiver `from`
    /// the ray left (its position and shading normal; `None` where no light sample was taken
    /// there, the density is then that of emitted rays).
    #[inline]
    pub fn escaped(&self, from: Option<&LightContext>, dir: Vec3) -> Option<(Vec3, f32)> {
        self.is_infinite()
            .then(|| (self.radiance_along(dir), self.pdf_along(from, dir)))
    }

    /// Radiance arriving looking along `dir` from this light if it lies at infinity (zero for
    /// an area light).
    #[inline]
    pub fn radiance_along(&self, dir: Vec3) -> Vec3 {
        match self {
            Light::Area(_) => Vec3::ZERO,
            Light::Uniform(e) => e.radiance_along(dir),
            Light::Map(e) => e.radiance_along(dir),
            Light::Sky(e) => e.radiance_along(dir),
            Light::Portal(p) => p.radiance_along(dir),
        }
    }

    /// The density of [`Light::escaped`] alone: with which [`Light::sample_li`] chooses `dir`
    /// at the receiver `from` (zero for an area light).
    #[inline]
    pub fn pdf_along(&self, from: Option<&LightContext>, dir: Vec3) -> f32 {
        match self {
            Light::Area(_) => 0.0,
            Light::Uniform(e) => e.pdf_li(dir),
            Light::Map(e) => e.pdf_li(dir),
            Light::Sky(e) => e.pdf_li(from, dir),
            Light::Portal(p) => p.pdf_li(from, dir),
        }
    }

    /// Emitted power in luminance units.
    #[inline]
    pub fn power(&self) -> f32 {
        match self {
            Light::Area(l) => l.power(),
            Light::Uniform(e) => e.power(),
            Light::Map(e) => e.power(),
            Light::Sky(e) => e.power(),
            Light::Portal(p) => p.light.power(),
        }
    }
}

/// Every light of a scene, with the distribution used to choose among them.
#[derive(Clone, Debug, Default)]
pub struct LightSet {
    lights: Vec<Light>,
    /// The area lights (copies of those in `lights`, in the same order, for the lane kernels).
    area: Vec<AreaLight>,
    /// Indices into `lights` of the lights at infinity.
    infinite: Vec<u32>,
    /// Per scene triangle: index into `lights` of its area light, or `u32::MAX`.
    triangle_light: Vec<u32>,
    /// Over `lights`, by power.
    choice: Option<AliasTable>,
}

impl LightSet {
    /// Collects the emissive triangles and the environment of `scene` (degenerate triangles,
    /// which could never be sampled, are left out), preprocesses them with the scene's bounds,
    /// and builds the choice by power.
    pub fn new(scene: &Scene) -> LightSet {
        let mesh = &scene.mesh;
        let mut lights = Vec::new();
        let mut triangle_light = vec![u32::MAX; mesh.len()];
        for (i, p) in mesh.positions.iter().enumerate() {
            let m = &scene.materials[mesh.material[i] as usize];
            if !m.is_emissive() {
                continue;
            }
            if let Some(l) = AreaLight::new(i as u32, *p, m.emission) {
                triangle_light[i] = lights.len() as u32;
                lights.push(Light::Area(l));
            }
        }
        for e in &scene.environments {
            match e {
                Environment::Uniform { radiance } => {
                    lights.push(Light::Uniform(UniformEnvironment::new(*radiance)))
                }
                Environment::Map {
                    image,
                    scale,
                    up,
                    rotation_degrees,
                    ..
                } => {
                    // A map without light (all black) is no light; the loader warns.
                    if let Some(m) =
                        EnvironmentMap::new(image.clone(), *scale, *up, *rotation_degrees)
                    {
                        lights.push(Light::Map(m));
                    }
                }
                // Settings the loader did not check (a scene built in code) that the model
                // refuses give no light; the loader reports them as errors.
                Environment::Sky(settings) => {
                    if let Ok(sky) = SunSky::new(settings) {
                        lights.push(Light::Sky(Box::new(sky)));
                    }
                }
            }
        }
        let bounds = SceneBounds::of_triangles(&mesh.positions);
        for l in &mut lights {
            l.preprocess(bounds);
        }
        // With portals, every light at infinity is sampled through them.
        if !scene.portals.is_empty() {
            let portals = Portals::new(scene.portals.clone());
            for l in &mut lights {
                if l.is_infinite() {
                    let light =
                        std::mem::replace(l, Light::Uniform(UniformEnvironment::new(Vec3::ZERO)));
                    *l = Light::Portal(Box::new(PortalLight {
                        light,
                        portals: portals.clone(),
                    }));
                }
            }
        }
        LightSet::from_lights(lights, triangle_light)
    }

    /// The set of `lights`, with `triangle_light` mapping scene triangles to their indices.
    fn from_lights(lights: Vec<Light>, triangle_light: Vec<u32>) -> LightSet {
        // A light whose power underflows to zero keeps the smallest positive weight, so that it
        // is still sampled (rarely) and MIS stays unbiased.
        let weights: Vec<f32> = lights
            .iter()
            .map(|l| l.power().max(f32::MIN_POSITIVE))
            .collect();
        let choice = AliasTable::new(&weights);
        let area = lights
            .iter()
            .filter_map(|l| match l {
                Light::Area(a) => Some(*a),
                _ => None,
            })
            .collect();
        let infinite = (0..lights.len() as u32)
            .filter(|&i| lights[i as usize].is_infinite())
            .collect();
        LightSet {
            lights,
            area,
            infinite,
            triangle_light,
            choice,
        }
    }

    /// Whether there is any light to sample.
    pub fn is_empty(&self) -> bool {
        self.choice.is_none()
    }

    /// Every light, in the order [`LightSet::choose`] indexes them: the area lights first (in
    /// triangle order), then the lights at infinity.
    pub fn lights(&self) -> &[Light] {
        &self.lights
    }

    /// The area lights (the first `area_lights().len()` entries of [`LightSet::lights`]).
    pub fn area_lights(&self) -> &[AreaLight] {
        &self.area
    }

    /// The lights at infinity.
    pub fn infinite_lights(&self) -> impl Iterator<Item = &Light> + '_ {
        self.infinite.iter().map(|&i| &self.lights[i as usize])
    }

    /// The uniform environment, if any.
    pub fn environment(&self) -> Option<&UniformEnvironment> {
        self.infinite_lights().find_map(|l| match l {
            Light::Uniform(e) => Some(e),
            Light::Portal(p) => match &p.light {
                Light::Uniform(e) => Some(e),
                _ => None,
            },
            _ => None,
        })
    }

    /// The probability that [`LightSet::choose`] picks light `k`.
    #[inline]
    pub fn pmf(&self, k: usize) -> f32 {
        self.choice.as_ref().map_or(0.0, |t| t.pmf(k))
    }

    /// The light that [`LightSet::sample`] chooses with `u_choice`, and the probability of that
    /// choice: an index into [`LightSet::lights`].
    #[inline]
    pub fn choose(&self, u_choice: f32) -> Option<(usize, f32)> {
        Some(self.choice.as_ref()?.sample(u_choice))
    }

    /// Samples a light as seen from the receiver of `ctx` with numbers `u_choice` (the light)
    /// and `u` (the point or direction on it); the density includes the choice.
    #[inline]
    pub fn sample(&self, ctx: &LightContext, u_choice: f32, u: Vec2) -> Option<LightSample> {
        let (k, pick) = self.choose(u_choice)?;
        let mut s = self.lights[k].sample_li(ctx, u)?;
        s.pdf_solid_angle *= pick;
        Some(s)
    }

    /// Density per unit solid angle with which [`LightSet::sample`] chooses the point `q` on
    /// triangle `triangle` as seen from the receiver of `ctx`; zero when the triangle does not
    /// emit towards it.
    #[inline]
    pub fn pdf_area_light(&self, triangle: u32, ctx: &LightContext, q: Vec3) -> f32 {
        let k = self.triangle_light[triangle as usize];
        if k == u32::MAX {
            return 0.0;
        }
        match &self.lights[k as usize] {
            Light::Area(l) => self.pmf(k as usize) * l.pdf_li(ctx, q),
            _ => 0.0,
        }
    }

    /// What a ray travelling along `dir` out of the scene receives from each light at
    /// infinity: its radiance and the density per unit solid angle with which
    /// [`LightSet::sample`] would have chosen that direction on it (the choice included) at
    /// the receiver `from` the ray left, for weighting each light's share by MIS.
    #[inline]
    pub fn escaped<'s>(
        &'s self,
        from: Option<&'s LightContext>,
        dir: Vec3,
    ) -> impl Iterator<Item = (Vec3, f32)> + 's {
        self.infinite.iter().filter_map(move |&k| {
            let (radiance, pdf) = self.lights[k as usize].escaped(from, dir)?;
            Some((radiance, self.pmf(k as usize) * pdf))
        })
    }

    /// The radiances of [`LightSet::escaped`] alone, in the same order, for a ray whose
    /// contribution takes no MIS weight (a camera ray, or one after a delta lobe).
    #[inline]
    pub fn escaped_radiance(&self, dir: Vec3) -> impl Iterator<Item = Vec3> + '_ {
        self.infinite
            .iter()
            .map(move |&k| self.lights[k as usize].radiance_along(dir))
    }

    /// Indices into [`LightSet::lights`] of the lights at infinity.
    #[inline]
    pub fn infinite_indices(&self) -> &[u32] {
        &self.infinite
    }

    /// The area light of scene triangle `triangle`: its index into [`LightSet::lights`] and
    /// the probability that [`LightSet::choose`] picks it; `None` where the triangle emits
    /// nothing.
    #[inline]
    pub fn area_light_of(&self, triangle: u32) -> Option<(usize, f32)> {
        let k = *self.triangle_light.get(triangle as usize)?;
        (k != u32::MAX).then(|| (k as usize, self.pmf(k as usize)))
    }

    /// An emitted ray of a light chosen by power with `u_choice`, and the probability of that
    /// choice (light paths start here).
    #[inline]
    pub fn sample_emission(
        &self,
        u_choice: f32,
        u_pos: Vec2,
        u_dir: Vec2,
    ) -> Option<(EmittedRay, f32)> {
        let (k, pick) = self.choose(u_choice)?;
        Some((self.lights[k].sample_le(u_pos, u_dir)?, pick))
    }
}

#[cfg(test)]
mod tests;
