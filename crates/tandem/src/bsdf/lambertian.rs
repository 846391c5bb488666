//! Ideal diffuse reflection, two-sided: `f = albedo / π` whenever `wo` and `wi` lie on the same
//! side of the surface; cosine-weighted sampling on the side of `wo`.

use glam::{Vec2, Vec3};
use std::f32::consts::FRAC_1_PI;

use super::{BsdfSample, TransportMode};
use crate::sampling::{cosine_hemisphere, cosine_hemisphere_pdf};

/// Lambertian reflector with albedo (directional-hemispherical reflectance) per RGB channel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lambertian {
    /// Albedo, each channel in `[0, 1]`.
    pub albedo: Vec3,
}

impl Lambertian {
    /// `albedo / π` when both directions are on the same side, else zero. Symmetric, so the
    /// transport mode does not matter.
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3, _mode: TransportMode) -> Vec3 {
        if wo.z * wi.z > 0.0 {
            self.albedo * FRAC_1_PI
        } else {
            Vec3::ZERO
        }
    }

    /// `|cos θi| / π` on the side of `wo`.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3, _mode: TransportMode) -> f32 {
        if wo.z * wi.z > 0.0 {
            cosine_hemisphere_pdf(wi.z.abs())
        } else {
            0.0
        }
    }

    /// Cosine-weighted direction on the side of `wo`.
    #[inline]
    pub fn sample(&self, wo: Vec3, u: Vec2, _mode: TransportMode) -> Option<BsdfSample> {
        if !(wo.z.abs() > 0.0) {
            return None;
        }
        let mut wi = cosine_hemisphere(u);
        if wo.z < 0.0 {
            wi.z = -wi.z;
        }
        let pdf = cosine_hemisphere_pdf(wi.z.abs());
        if pdf <= 0.0 {
            return None;
        }
        Some(BsdfSample {
            wi,
            f: self.albedo * FRAC_1_PI,
            pdf,
            is_delta: false,
            eta: 1.0,
        })
    }
}
