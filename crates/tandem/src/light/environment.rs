//! Light from infinity: the uniform dome (environment maps, the sun and the sky join it here as
//! further kinds of [`super::Light`]).

use glam::{Vec2, Vec3};
use std::f32::consts::PI;

use super::{luminance, EmittedRay, LightContext, LightPoint, LightSample, SceneBounds};
use crate::sampling::{uniform_sphere, UNIFORM_SPHERE_PDF};

/// The same radiance from every direction, infinitely far.
#[derive(Clone, Copy, Debug)]
pub struct UniformEnvironment {
    /// Radiance from every direction.
    pub radiance: Vec3,
    /// The sphere bounding the scene (from [`UniformEnvironment::preprocess`]), which emitted
    /// rays start from and which the power is measured through.
    pub bounds: SceneBounds,
}

impl UniformEnvironment {
    /// A dome of `radiance` around the unit sphere until [`UniformEnvironment::preprocess`]
    /// receives the scene's bounds.
    pub fn new(radiance: Vec3) -> Self {
        UniformEnvironment {
            radiance,
            bounds: SceneBounds::UNIT,
        }
    }

    /// Receives the bounding sphere of the scene.
    pub fn preprocess(&mut self, bounds: SceneBounds) {
        self.bounds = bounds;
    }

    /// Radiance arriving from direction `-dir`, seen looking along `dir`: the same for every
    /// direction.
    #[inline]
    pub fn radiance_along(&self, dir: Vec3) -> Vec3 {
        debug_assert!(dir.is_finite());
        self.radiance
    }

    /// A direction towards the dome, uniform on the sphere (the receiver's normal does not
    /// matter to a uniform dome seen through no portal).
    #[inline]
    pub fn sample_li(&self, ctx: &LightContext, u: Vec2) -> LightSample {
        debug_assert!(ctx.p.is_finite());
        LightSample {
            wi: uniform_sphere(u),
            radiance: self.radiance,
            pdf_solid_angle: UNIFORM_SPHERE_PDF,
            point: LightPoint::Infinite,
        }
    }

    /// Density per unit solid angle of [`UniformEnvironment::sample_li`] choosing `wi`: the
    /// same for every direction.
    #[inline]
    pub fn pdf_li(&self, wi: Vec3) -> f32 {
        debug_assert!(wi.is_finite());
        UNIFORM_SPHERE_PDF
    }

    /// An emitted ray (pbrt-v4's `UniformInfiniteLight::SampleLe`): a direction towards the
    /// dome uniform on the sphere from `u_dir`, and an origin uniform on the disk of the scene's
    /// bounding radius perpendicular to it, pushed out of the bounding sphere, from `u_pos`.
    #[inline]
    pub fn sample_le(&self, u_pos: Vec2, u_dir: Vec2) -> Option<EmittedRay> {
        let w = uniform_sphere(u_dir);
        Some(
            self.bounds
                .emitted_from_infinity(w, u_pos, self.radiance, UNIFORM_SPHERE_PDF),
        )
    }

    /// The densities of [`UniformEnvironment::sample_le`] for a ray travelling along `dir`:
    /// per unit area of the disk and per unit solid angle.
    #[inline]
    pub fn pdf_le(&self, dir: Vec3) -> (f32, f32) {
        debug_assert!(dir.is_finite());
        (self.bounds.disk_density(), UNIFORM_SPHERE_PDF)
    }

    /// Power entering the scene's bounding sphere, in luminance units (pbrt-v4's
    /// `UniformInfiniteLight::Phi`: `4π · π r² · luminance(L)`).
    #[inline]
    pub fn power(&self) -> f32 {
        let r = self.bounds.radius;
        4.0 * PI * PI * r * r * luminance(self.radiance)
    }
}
