//! Lights: emissive triangles (area lights) and light from infinity, sampled together.
//!
//! One light is chosen in proportion to its power (an [`AliasTable`]); on an area light a point
//! is chosen uniformly by area. [`LightSet::sample`] returns the density of the whole choice per
//! unit solid angle at the receiving point, and [`LightSet::pdf_area_light`] /
//! [`LightSet::pdf_environment`] return the same density for a direction found by BSDF sampling,
//! which is what multiple importance sampling needs.

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use glam::{Vec2, Vec3};
use std::f32::consts::PI;

use crate::geometry::spawn::barycentric_point;
use crate::sampling::{uniform_sphere, uniform_triangle, AliasTable, UNIFORM_SPHERE_PDF};
use crate::scene::{Environment, Scene};

/// One emissive triangle.
#[derive(Clone, Copy, Debug)]
pub struct AreaLight {
    /// Index of the triangle in the scene mesh.
    pub triangle: u32,
    /// Vertices.
    pub p: [Vec3; 3],
    /// Unit geometric normal, the side light leaves from.
    pub n: Vec3,
    /// Area.
    pub area: f32,
    /// Emitted radiance.
    pub radiance: Vec3,
}

/// Light arriving from a direction, infinitely far.
#[derive(Clone, Copy, Debug)]
pub struct UniformEnvironment {
    /// Radiance from every direction.
    pub radiance: Vec3,
}

/// A sampled light point or direction, as seen from a receiving point.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Unit direction from the receiver towards the light.
    pub wi: Vec3,
    /// Point on the light (area lights only).
    pub p: Vec3,
    /// Rounding-error bound of `p`.
    pub p_error: Vec3,
    /// Unit normal at `p` (area lights only).
    pub n: Vec3,
    /// Whether the sample is on the environment (the shadow ray is then unbounded).
    pub is_environment: bool,
    /// Radiance arriving along `-wi`.
    pub radiance: Vec3,
    /// Density of the sample per unit solid angle at the receiver, light choice included.
    pub pdf_solid_angle: f32,
}

/// Luminance of linear sRGB/Rec.709 RGB.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// Every light of a scene, with the distribution used to choose among them.
#[derive(Clone, Debug, Default)]
pub struct LightSet {
    area: Vec<AreaLight>,
    environment: Option<UniformEnvironment>,
    /// Per scene triangle: index into `area`, or `u32::MAX`.
    triangle_light: Vec<u32>,
    /// Over `area` followed by the environment.
    choice: Option<AliasTable>,
}

impl LightSet {
    /// Collects the emissive triangles and the environment of `scene`.
    pub fn new(scene: &Scene) -> LightSet {
        let mesh = &scene.mesh;
        let mut area = Vec::new();
        let mut triangle_light = vec![u32::MAX; mesh.len()];
        for (i, p) in mesh.positions.iter().enumerate() {
            let m = &scene.materials[mesh.material[i] as usize];
            if !m.is_emissive() {
                continue;
            }
            let c = (p[1] - p[0]).cross(p[2] - p[0]);
            let a = 0.5 * c.length();
            if !(a > 0.0) || !a.is_finite() {
                continue;
            }
            triangle_light[i] = area.len() as u32;
            area.push(AreaLight {
                triangle: i as u32,
                p: *p,
                n: c / (2.0 * a),
                area: a,
                radiance: m.emission,
            });
        }
        let environment = scene.environment.as_ref().map(|e| match e {
            Environment::Uniform { radiance } => UniformEnvironment {
                radiance: *radiance,
            },
        });
        let (lo, hi) = mesh.positions.iter().flatten().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let radius = if lo.x <= hi.x {
            0.5 * (hi - lo).length()
        } else {
            1.0
        };
        let mut weights: Vec<f32> = area
            .iter()
            .map(|l| luminance(l.radiance).max(1e-12) * l.area * PI)
            .collect();
        if let Some(env) = &environment {
            // Power entering a sphere of the scene's radius (pbrt-v4's UniformInfiniteLight::Phi).
            weights.push(4.0 * PI * PI * radius * radius * luminance(env.radiance).max(1e-12));
        }
        let choice = AliasTable::new(&weights);
        LightSet {
            area,
            environment,
            triangle_light,
            choice,
        }
    }

    /// Whether there is any light to sample.
    pub fn is_empty(&self) -> bool {
        self.choice.is_none()
    }

    /// The area lights.
    pub fn area_lights(&self) -> &[AreaLight] {
        &self.area
    }

    /// The environment, if any.
    pub fn environment(&self) -> Option<&UniformEnvironment> {
        self.environment.as_ref()
    }

    /// Radiance from the environment along direction `-dir` (i.e. seen looking along `dir`).
    #[inline]
    pub fn environment_radiance(&self, _dir: Vec3) -> Vec3 {
        self.environment.map_or(Vec3::ZERO, |e| e.radiance)
    }

    /// The light that [`LightSet::sample`] chooses with `u_choice`, and the probability of that
    /// choice: an index into [`LightSet::area_lights`], or `area_lights().len()` for the
    /// environment.
    #[inline]
    pub fn choose(&self, u_choice: f32) -> Option<(usize, f32)> {
        Some(self.choice.as_ref()?.sample(u_choice))
    }

    /// Samples a light as seen from `p` with numbers `u_choice` and `u`.
    #[inline]
    pub fn sample(&self, p: Vec3, u_choice: f32, u: Vec2) -> Option<LightSample> {
        let (k, pick) = self.choose(u_choice)?;
        if k == self.area.len() {
            let env = self.environment?;
            let wi = uniform_sphere(u);
            return Some(LightSample {
                wi,
                p: Vec3::ZERO,
                p_error: Vec3::ZERO,
                n: Vec3::ZERO,
                is_environment: true,
                radiance: env.radiance,
                pdf_solid_angle: pick * UNIFORM_SPHERE_PDF,
            });
        }
        let l = &self.area[k];
        let (b1, b2) = uniform_triangle(u);
        let (q, q_error) = barycentric_point(&l.p, b1, b2);
        let d = q - p;
        let dist2 = d.length_squared();
        if !(dist2 > 0.0) {
            return None;
        }
        let wi = d / dist2.sqrt();
        let cos_l = -wi.dot(l.n);
        if cos_l <= 0.0 {
            // One-sided emitter seen from behind.
            return None;
        }
        Some(LightSample {
            wi,
            p: q,
            p_error: q_error,
            n: l.n,
            is_environment: false,
            radiance: l.radiance,
            pdf_solid_angle: pick * dist2 / (l.area * cos_l),
        })
    }

    /// The direction and radiance [`LightSet::sample`] draws from the environment with numbers
    /// `u` once it has chosen the environment (zero radiance when there is none).
    #[inline]
    pub fn sample_environment(&self, u: Vec2) -> (Vec3, Vec3) {
        let radiance = self.environment.map_or(Vec3::ZERO, |e| e.radiance);
        (uniform_sphere(u), radiance)
    }

    /// Density per unit solid angle with which [`LightSet::sample`] chooses the point `q` on
    /// triangle `triangle` as seen from `p`; zero when the triangle does not emit towards `p`.
    #[inline]
    pub fn pdf_area_light(&self, triangle: u32, p: Vec3, q: Vec3) -> f32 {
        let Some(table) = &self.choice else {
            return 0.0;
        };
        let k = self.triangle_light[triangle as usize];
        if k == u32::MAX {
            return 0.0;
        }
        let l = &self.area[k as usize];
        let d = q - p;
        let dist2 = d.length_squared();
        let cos_l = -d.dot(l.n) / dist2.sqrt();
        if !(cos_l > 0.0) {
            return 0.0;
        }
        table.pmf(k as usize) * dist2 / (l.area * cos_l)
    }

    /// Density per unit solid angle with which [`LightSet::sample`] picks direction `dir` on the
    /// environment.
    #[inline]
    pub fn pdf_environment(&self, _dir: Vec3) -> f32 {
        match (&self.choice, &self.environment) {
            (Some(t), Some(_)) => t.pmf(self.area.len()) * UNIFORM_SPHERE_PDF,
            _ => 0.0,
        }
    }
}
