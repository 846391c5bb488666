//! Environment maps: light from infinity given by a latitude–longitude image, importance
//! sampled by a piecewise-constant 2D density over the image weighted by `sin θ`.
//!
//! Layout (equirectangular): in the map's own frame, whose `y` axis is the scene's `up` and
//! which is turned by `rotation` degrees about it, the top row looks along `+y`, the bottom row
//! along `−y`, and the image's horizontal centre looks along `−z`; `u = ½ + atan2(x, −z)/2π`
//! runs left to right and `v = θ/π` top to bottom, `θ` the angle from `+y`. Lookups are
//! **nearest-texel**, so radiance is constant on each texel, exactly as the sampling density
//! is: light sampling then has the same support as the radiance, which light paths (that only
//! leave the map where it is sampled) need. The density per unit solid angle is
//! `p(u, v) / (2π² sin θ)`; directions at the poles (`sin θ = 0`) have density zero and are
//! never sampled. The column index wraps at the seam.

use glam::{Vec2, Vec3};
use std::f32::consts::PI;
use std::sync::Arc;

use super::orientation::SkyFrame;
use super::{luminance, EmittedRay, LightContext, LightPoint, LightSample, SceneBounds};
use crate::sampling::PiecewiseConstant2D;
use crate::texture::Texture;

/// A latitude–longitude environment map.
#[derive(Clone, Debug)]
pub struct EnvironmentMap {
    /// The image (linear RGB radiance before `scale`).
    image: Arc<Texture>,
    /// Radiance multiplier.
    scale: f32,
    /// The map's frame.
    frame: SkyFrame,
    /// Over `(u, v)`, by luminance × `sin θ` per texel.
    distribution: Arc<PiecewiseConstant2D>,
    /// The sphere bounding the scene ([`EnvironmentMap::preprocess`]).
    pub bounds: SceneBounds,
}

impl EnvironmentMap {
    /// The map `image` (linear radiance) times `scale`, with its `+y` along `up` (unit) and
    /// turned by `rotation_degrees` about it. `None` when the image has no light at all, or
    /// `up` or `scale` are unusable.
    pub fn new(image: Arc<Texture>, scale: f32, up: Vec3, rotation_degrees: f32) -> Option<Self> {
        let frame = SkyFrame::new(up, rotation_degrees)?;
        if !(scale > 0.0 && scale.is_finite()) {
            return None;
        }
        let (w, h) = (image.width(), image.height());
        let mut weights = Vec::with_capacity(w * h);
        for y in 0..h {
            // The row's mean sin θ (its band's exact solid angle over its height in θ).
            let (t0, t1) = (PI * y as f32 / h as f32, PI * (y + 1) as f32 / h as f32);
            let sin_theta = (t0.cos() - t1.cos()) * h as f32 / PI;
            for x in 0..w {
                let l = luminance(image.texel(x, y));
                if !(l.is_finite() && l >= 0.0) {
                    return None;
                }
                weights.push(l * sin_theta);
            }
        }
        if !weights.iter().any(|&x| x > 0.0) {
            return None;
        }
        let distribution = PiecewiseConstant2D::new(&weights, w, h)?;
        Some(EnvironmentMap {
            image,
            scale,
            frame,
            distribution: Arc::new(distribution),
            bounds: SceneBounds::UNIT,
        })
    }

    /// Receives the bounding sphere of the scene.
    pub fn preprocess(&mut self, bounds: SceneBounds) {
        self.bounds = bounds;
    }

    /// `(u, v)` of world direction `dir` (unit), and `sin θ`.
    #[inline]
    fn uv(&self, dir: Vec3) -> (Vec2, f32) {
        let d = self.frame.local(dir);
        let cos_theta = d.y.clamp(-1.0, 1.0);
        let theta = cos_theta.acos();
        let phi = d.x.atan2(-d.z);
        let u = 0.5 + phi * (0.5 / PI);
        let u = if u >= 1.0 { u - 1.0 } else { u.max(0.0) };
        (
            Vec2::new(u, theta / PI),
            (1.0 - cos_theta * cos_theta).max(0.0).sqrt(),
        )
    }

    /// World direction of `(u, v)`, and `sin θ`.
    #[inline]
    fn direction(&self, uv: Vec2) -> (Vec3, f32) {
        self.frame.polar(uv.y * PI, (uv.x - 0.5) * 2.0 * PI)
    }

    /// The texel at `uv` (nearest, wrapping in `u`), times the scale.
    #[inline]
    fn lookup(&self, uv: Vec2) -> Vec3 {
        let (w, h) = (self.image.width(), self.image.height());
        let x = ((uv.x * w as f32) as usize) % w;
        let y = ((uv.y * h as f32) as usize).min(h - 1);
        self.scale * self.image.texel(x, y)
    }

    /// Radiance arriving from direction `-dir`, seen looking along `dir` (unit).
    #[inline]
    pub fn radiance_along(&self, dir: Vec3) -> Vec3 {
        self.lookup(self.uv(dir).0)
    }

    /// Density per unit solid angle with which [`EnvironmentMap::sample_li`] chooses `wi`.
    #[inline]
    pub fn pdf_li(&self, wi: Vec3) -> f32 {
        let (uv, sin_theta) = self.uv(wi);
        if !(sin_theta > 0.0) {
            return 0.0;
        }
        self.distribution.pdf(uv) / (2.0 * PI * PI * sin_theta)
    }

    /// A direction towards the map by the image's density, with `u`; `None` at a pole.
    #[inline]
    pub fn sample_li(&self, ctx: &LightContext, u: Vec2) -> Option<LightSample> {
        debug_assert!(ctx.p.is_finite());
        let (wi, pdf) = self.sample_direction(u)?;
        Some(LightSample {
            wi,
            radiance: self.radiance_along(wi),
            pdf_solid_angle: pdf,
            point: LightPoint::Infinite,
        })
    }

    /// A direction towards the map by the image's density, with its density per unit solid
    /// angle. The density and the radiance are those [`EnvironmentMap::pdf_li`] and
    /// [`EnvironmentMap::radiance_along`] give the returned direction (the texel is found again
    /// from it), so that every stage agrees even where rounding moves a direction across a
    /// texel's edge; `None` at a pole or where that texel is black.
    #[inline]
    fn sample_direction(&self, u: Vec2) -> Option<(Vec3, f32)> {
        let (uv, _) = self.distribution.sample(u);
        let (wi, sin_theta) = self.direction(uv);
        if !(sin_theta > 0.0) {
            return None;
        }
        let pdf = self.pdf_li(wi);
        (pdf > 0.0).then_some((wi, pdf))
    }

    /// An emitted ray (pbrt-v4's `ImageInfiniteLight::SampleLe`): a direction towards the map
    /// by its density from `u_dir`, and an origin uniform on the disk of the scene's bounding
    /// radius perpendicular to it, pushed out of the bounding sphere, from `u_pos`.
    #[inline]
    pub fn sample_le(&self, u_pos: Vec2, u_dir: Vec2) -> Option<EmittedRay> {
        let (w, pdf_direction) = self.sample_direction(u_dir)?;
        Some(
            self.bounds
                .emitted_from_infinity(w, u_pos, self.radiance_along(w), pdf_direction),
        )
    }

    /// The densities of [`EnvironmentMap::sample_le`] for a ray travelling along `dir`: per
    /// unit area of the disk and per unit solid angle.
    #[inline]
    pub fn pdf_le(&self, dir: Vec3) -> (f32, f32) {
        (self.bounds.disk_density(), self.pdf_li(-dir))
    }

    /// Power entering the scene's bounding sphere, in luminance units:
    /// `π r² ∫ luminance(L) dω`, the integral exact for the nearest-texel radiance (each
    /// texel's solid angle is `(2π / w)(cos θ₀ − cos θ₁)`).
    pub fn power(&self) -> f32 {
        let (w, h) = (self.image.width(), self.image.height());
        let mut sum = 0.0f64;
        for y in 0..h {
            let t0 = std::f64::consts::PI * y as f64 / h as f64;
            let t1 = std::f64::consts::PI * (y + 1) as f64 / h as f64;
            let band = t0.cos() - t1.cos();
            for x in 0..w {
                sum += luminance(self.image.texel(x, y)) as f64 * band;
            }
        }
        let r = self.bounds.radius as f64;
        let d_phi = 2.0 * std::f64::consts::PI / w as f64;
        (std::f64::consts::PI * r * r * sum * d_phi * self.scale as f64) as f32
    }
}
