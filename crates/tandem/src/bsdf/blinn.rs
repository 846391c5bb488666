//! Blinn microfacet reflection (the normalised Blinn–Phong distribution of MTL `Ns`) over an
//! optional Lambertian base, two-sided.
//!
//! `f = Kd / π + Ks · D(h) G(wo, wi) / (4 cos θo cos θi)` with the normalised Blinn
//! distribution `D(h) = (e + 2) / (2π) · cos^e θh` (so `∫ D cos θh dω = 1`), the
//! Cook–Torrance V-cavity shadowing `G = min(1, 2 cos θh cos θo / (wo·h), 2 cos θh cos θi /
//! (wo·h))`, and no Fresnel factor (`Ks` is the specular reflectance, as in MTL). The V-cavity
//! masking is a valid Smith-style term for any distribution (Heitz 2014, §5), so the glossy
//! lobe's albedo is at most 1 and the whole BSDF's is at most `Kd + Ks` ≤ 1 per channel: the
//! constructor scales `Kd` and `Ks` down where their sum exceeds 1.
//!
//! Sampling: the glossy lobe with probability `Σ Ks / (Σ Ks + Σ Kd)`, by exact inversion of
//! `D(h) cos θh` (`cos θh = u^{1/(e+2)}`), reflected about `h`; otherwise cosine-weighted.
//! `pdf` is the mixture's density per unit solid angle (`D cos θh / (4 wo·h)` for the glossy
//! part). Reciprocal, so the transport mode does not matter.

use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, PI};

use super::{fresnel::reflect, sample_two_sided_reflection, BsdfSample, TransportMode};
use crate::sampling::{cosine_hemisphere, cosine_hemisphere_pdf};

/// Largest accepted Blinn exponent.
pub const MAX_BLINN_EXPONENT: f32 = 1e6;

/// Glossy Blinn microfacet reflection over a diffuse base.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlinnPhong {
    /// Diffuse reflectance `Kd` per channel.
    pub diffuse: Vec3,
    /// Specular reflectance `Ks` per channel.
    pub specular: Vec3,
    /// Blinn exponent `e` (MTL `Ns`), in `[0, MAX_BLINN_EXPONENT]`.
    pub exponent: f32,
}

impl BlinnPhong {
    /// A Blinn–Phong BSDF. Channels are clamped to `[0, 1]` and, where `Kd + Ks > 1`, both are
    /// scaled by `1 / (Kd + Ks)` so the BSDF cannot create energy. The exponent is clamped to
    /// `[0, MAX_BLINN_EXPONENT]` (non-finite → 0).
    pub fn new(diffuse: Vec3, specular: Vec3, exponent: f32) -> BlinnPhong {
        let mut kd = super::clamp_unit(diffuse);
        let mut ks = super::clamp_unit(specular);
        let sum = kd + ks;
        for c in 0..3 {
            if sum[c] > 1.0 {
                kd[c] /= sum[c];
                ks[c] /= sum[c];
            }
        }
        let exponent = if exponent.is_finite() {
            exponent.clamp(0.0, MAX_BLINN_EXPONENT)
        } else {
            0.0
        };
        BlinnPhong {
            diffuse: kd,
            specular: ks,
            exponent,
        }
    }

    /// Probability of sampling the glossy lobe.
    #[inline]
    fn p_specular(&self) -> f32 {
        let s = self.specular.element_sum();
        let d = self.diffuse.element_sum();
        if s + d > 0.0 {
            s / (s + d)
        } else {
            0.0
        }
    }

    /// `D(h)`, computed from the tangential part of `h` so that large exponents keep their
    /// precision: `cos^e θh = exp(e/2 · ln(1 − sin² θh))`.
    #[inline]
    fn d(&self, h: Vec3) -> f32 {
        if !(h.z > 0.0) {
            return 0.0;
        }
        let sin2 = (h.x * h.x + h.y * h.y).min(1.0);
        let e = self.exponent;
        (e + 2.0) * (0.5 * FRAC_1_PI) * (0.5 * e * (-sin2).ln_1p()).exp()
    }

    /// Both directions on the +z side (or `None` when they are on different sides).
    #[inline]
    fn upper(wo: Vec3, wi: Vec3) -> Option<(Vec3, Vec3)> {
        if !(wo.z * wi.z > 0.0) {
            return None;
        }
        if wo.z > 0.0 {
            Some((wo, wi))
        } else {
            Some((Vec3::new(wo.x, wo.y, -wo.z), Vec3::new(wi.x, wi.y, -wi.z)))
        }
    }

    /// Glossy value `D G / (4 cos θo cos θi)` and density `D cos θh / (4 wo·h)`, for both
    /// directions on the +z side.
    #[inline]
    fn glossy(&self, wo: Vec3, wi: Vec3) -> (f32, f32) {
        let h = (wo + wi).normalize_or_zero();
        let oh = wo.dot(h);
        if !(oh > 0.0) || !(h.z > 0.0) {
            return (0.0, 0.0);
        }
        let d = self.d(h);
        // G / (cos θo cos θi) = min(1/(cos θo cos θi), a / cos θi, a / cos θo), a = 2 cos θh / wo·h:
        // finite down to cosines of 0.
        let a = 2.0 * h.z / oh;
        let g_over = (1.0 / (wo.z * wi.z)).min(a / wi.z).min(a / wo.z);
        (0.25 * d * g_over, 0.25 * d * h.z / oh)
    }

    /// `f(wo, wi)`.
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3, _mode: TransportMode) -> Vec3 {
        let Some((wo, wi)) = Self::upper(wo, wi) else {
            return Vec3::ZERO;
        };
        let (g, _) = self.glossy(wo, wi);
        self.diffuse * FRAC_1_PI + self.specular * g
    }

    /// Density per unit solid angle of [`BlinnPhong::sample`].
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3, _mode: TransportMode) -> f32 {
        let Some((wo, wi)) = Self::upper(wo, wi) else {
            return 0.0;
        };
        let ps = self.p_specular();
        let (_, pg) = self.glossy(wo, wi);
        ps * pg + (1.0 - ps) * cosine_hemisphere_pdf(wi.z)
    }

    /// Chooses a lobe with `u_lobe`, then a direction with `u`.
    #[inline]
    pub fn sample(
        &self,
        wo: Vec3,
        u_lobe: f32,
        u: Vec2,
        mode: TransportMode,
    ) -> Option<BsdfSample> {
        let ps = self.p_specular();
        sample_two_sided_reflection(
            wo,
            |wo_u| {
                Some(if u_lobe < ps {
                    // Invert ∫ D cos θh: 1 − cos θh = −expm1(ln u / (e + 2)), precise for large e.
                    let one_minus = -(u.x.ln() / (self.exponent + 2.0)).exp_m1();
                    let cos_h = 1.0 - one_minus;
                    let sin_h = (one_minus * (2.0 - one_minus)).max(0.0).sqrt();
                    let phi = 2.0 * PI * u.y;
                    let h = Vec3::new(sin_h * phi.cos(), sin_h * phi.sin(), cos_h);
                    reflect(wo_u, h)
                } else {
                    cosine_hemisphere(u)
                })
            },
            |wo, wi| self.eval(wo, wi, mode),
            |wo, wi| self.pdf(wo, wi, mode),
        )
    }
}
