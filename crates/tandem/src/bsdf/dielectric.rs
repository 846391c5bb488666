//! Smooth dielectric interface (glass, water): exact unpolarised Fresnel reflection and
//! Snell refraction, both Dirac delta lobes.
//!
//! Parameters: `eta`, the index of refraction of the inside (the side opposite the shading
//! normal) relative to the outside, e.g. 1.5 for glass in air. Directions with `z > 0` are
//! outside. [`Dielectric::sample`] picks reflection with probability `F` (the Fresnel
//! reflectance at `wo`) and refraction with `1 − F`, so the weight is 1 (times the tints) for
//! reflection and, for refraction, `1 / η'²` when carrying radiance (η' = η_t/η_i, the ratio of
//! the index on the side of `wi` to that of `wo`; radiance is compressed into the denser
//! medium) and 1 when carrying importance (Veach 1997, §5.2). Total internal reflection
//! returns reflection only. With `eta = 1` every sample passes straight through.

use glam::{Vec2, Vec3};

use super::{
    fresnel::{fresnel_dielectric, reflect_z},
    BsdfSample, TransportMode,
};

/// A smooth dielectric boundary.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dielectric {
    /// Relative index of refraction η_inside / η_outside (> 0).
    pub eta: f32,
    /// Scale on the reflected lobe (1 is physical).
    pub reflect_tint: Vec3,
    /// Scale on the transmitted lobe (1 is physical; MTL `Tf`).
    pub transmit_tint: Vec3,
}

impl Dielectric {
    /// A clear dielectric with relative index `eta` (non-finite or non-positive → 1).
    pub fn new(eta: f32) -> Dielectric {
        Dielectric::tinted(eta, Vec3::ONE, Vec3::ONE)
    }

    /// A dielectric whose reflected and transmitted lobes are scaled by the given tints
    /// (each clamped to `[0, 1]`).
    pub fn tinted(eta: f32, reflect_tint: Vec3, transmit_tint: Vec3) -> Dielectric {
        Dielectric {
            eta: super::sanitize_eta(eta),
            reflect_tint: super::clamp_unit(reflect_tint),
            transmit_tint: super::clamp_unit(transmit_tint),
        }
    }

    /// Always zero: both lobes are deltas.
    #[inline]
    pub fn eval(&self, _wo: Vec3, _wi: Vec3, _mode: TransportMode) -> Vec3 {
        Vec3::ZERO
    }

    /// Always zero: both lobes are deltas.
    #[inline]
    pub fn pdf(&self, _wo: Vec3, _wi: Vec3, _mode: TransportMode) -> f32 {
        0.0
    }

    /// Reflection if `u_lobe < F(wo)`, refraction otherwise; `pdf` is the discrete
    /// probability of the chosen lobe.
    #[inline]
    pub fn sample(
        &self,
        wo: Vec3,
        u_lobe: f32,
        _u: Vec2,
        mode: TransportMode,
    ) -> Option<BsdfSample> {
        if !(wo.z.abs() > 0.0) {
            return None;
        }
        let f_r = fresnel_dielectric(wo.z, self.eta);
        if u_lobe < f_r {
            let wi = reflect_z(wo);
            return Some(BsdfSample {
                wi,
                f: self.reflect_tint * (f_r / wi.z.abs()),
                pdf: f_r,
                is_delta: true,
                eta: 1.0,
            });
        }
        // Refraction: η' = η(wi side) / η(wo side).
        let (eta_p, n) = if wo.z > 0.0 {
            (self.eta, Vec3::Z)
        } else {
            (1.0 / self.eta, -Vec3::Z)
        };
        let wi = super::fresnel::refract(wo, n, eta_p)?;
        if !(wi.z.abs() > 0.0) {
            return None;
        }
        let t = 1.0 - f_r;
        let mut f = self.transmit_tint * (t / wi.z.abs());
        if mode == TransportMode::Radiance {
            f /= eta_p * eta_p;
        }
        Some(BsdfSample {
            wi,
            f,
            pdf: t,
            is_delta: true,
            eta: eta_p,
        })
    }
}
