//! Area lights: emissive triangles, one-sided (light leaves the side the geometric normal
//! `(p1 − p0) × (p2 − p0)` points to), of uniform radiance.

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use glam::{Vec2, Vec3};
use std::f32::consts::PI;

use super::{luminance, EmittedRay, LightContext, LightPoint, LightSample};
use crate::geometry::spawn::{barycentric_point, spawn_ray};
use crate::sampling::{cosine_hemisphere, cosine_hemisphere_pdf, uniform_triangle, Frame};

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

impl AreaLight {
    /// The light of triangle `triangle` with vertices `p` emitting `radiance`, or `None` when
    /// the triangle is degenerate (zero or non-finite area: it could never be sampled).
    pub fn new(triangle: u32, p: [Vec3; 3], radiance: Vec3) -> Option<AreaLight> {
        // The rule the render plan counts lights by (`geometry::triangle_area`).
        let area = crate::geometry::triangle_area(&p)?;
        let c = (p[1] - p[0]).cross(p[2] - p[0]);
        Some(AreaLight {
            triangle,
            p,
            n: c / (2.0 * area),
            area,
            radiance,
        })
    }

    /// Radiance leaving the light in direction `w` (zero from the back).
    #[inline]
    pub fn radiance_towards(&self, w: Vec3) -> Vec3 {
        if w.dot(self.n) > 0.0 {
            self.radiance
        } else {
            Vec3::ZERO
        }
    }

    /// A point on the light chosen uniformly by area with numbers `u`, as seen from the
    /// receiver of `ctx`; the density is per unit solid angle at the receiver. `None` when the
    /// point is the receiver itself or the light faces away.
    #[inline]
    pub fn sample_li(&self, ctx: &LightContext, u: Vec2) -> Option<LightSample> {
        let (b1, b2) = uniform_triangle(u);
        let (q, q_error) = barycentric_point(&self.p, b1, b2);
        let d = q - ctx.p;
        let dist2 = d.length_squared();
        if !(dist2 > 0.0) {
            return None;
        }
        let wi = d / dist2.sqrt();
        let cos_l = -wi.dot(self.n);
        if cos_l <= 0.0 {
            // One-sided emitter seen from behind.
            return None;
        }
        Some(LightSample {
            wi,
            radiance: self.radiance,
            pdf_solid_angle: dist2 / (self.area * cos_l),
            point: LightPoint::Surface {
                p: q,
                p_error: q_error,
                n: self.n,
            },
        })
    }

    /// Density per unit solid angle at the receiver of `ctx` with which
    /// [`AreaLight::sample_li`] chooses the point `q` of the light; zero where the light faces
    /// away from the receiver.
    #[inline]
    pub fn pdf_li(&self, ctx: &LightContext, q: Vec3) -> f32 {
        let d = q - ctx.p;
        let dist2 = d.length_squared();
        let cos_l = -d.dot(self.n) / dist2.sqrt();
        if !(cos_l > 0.0) {
            return 0.0;
        }
        dist2 / (self.area * cos_l)
    }

    /// An emitted ray: a point uniform by area from `u_pos`, a cosine-weighted direction on the
    /// emitting side from `u_dir`.
    #[inline]
    pub fn sample_le(&self, u_pos: Vec2, u_dir: Vec2) -> Option<EmittedRay> {
        let (b1, b2) = uniform_triangle(u_pos);
        let (q, q_error) = barycentric_point(&self.p, b1, b2);
        let local = cosine_hemisphere(u_dir);
        let pdf_direction = cosine_hemisphere_pdf(local.z);
        if !(pdf_direction > 0.0) {
            return None;
        }
        let dir = Frame::from_normal(self.n).to_world(local);
        Some(EmittedRay {
            ray: spawn_ray(q, q_error, self.n, dir),
            p: q,
            p_error: q_error,
            n: self.n,
            radiance: self.radiance,
            pdf_position: 1.0 / self.area,
            pdf_direction,
        })
    }

    /// The densities of [`AreaLight::sample_le`] for a ray leaving the light along `dir`: per
    /// unit area of its origin and per unit solid angle of its direction.
    #[inline]
    pub fn pdf_le(&self, dir: Vec3) -> (f32, f32) {
        (1.0 / self.area, cosine_hemisphere_pdf(dir.dot(self.n)))
    }

    /// Emitted power in luminance units: `luminance(L) · area · π`.
    #[inline]
    pub fn power(&self) -> f32 {
        luminance(self.radiance) * self.area * PI
    }
}
