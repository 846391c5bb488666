//! Rough conductor (metal): GGX microfacet reflection with the exact conductor Fresnel term,
//! two-sided (Walter et al. 2007; Heitz 2014).
//!
//! `f = F(wo·h) D(h) G2(wo, wi) / (4 cos θo cos θi)`, `h = normalize(wo + wi)`, with `F` the
//! unpolarised Fresnel reflectance of the complex index `eta + i k` per RGB channel.
//! Sampling draws a visible normal from `wo` and reflects about it, so
//! `pdf = D_wo(h) / (4 wo·h) = G1(wo) D(h) / (4 cos θo)` per unit solid angle and the weight is
//! `F G2 / G1 ≤ 1`. Reciprocal. Energy lost to multiple scattering between microfacets is not
//! returned (the albedo at α = 1 is about 0.6–0.8).

use glam::{Vec2, Vec3};

use super::{
    fresnel::{fresnel_conductor_rgb, reflect},
    microfacet::Ggx,
    sample_two_sided_reflection, BsdfSample, TransportMode,
};

/// A rough conductor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoughConductor {
    /// Microfacet distribution.
    pub distribution: Ggx,
    /// Real part of the relative index of refraction per channel.
    pub eta: Vec3,
    /// Imaginary part (absorption) per channel.
    pub k: Vec3,
}

impl RoughConductor {
    /// A conductor of roughness `alpha` and complex index `eta + i k` (per channel; `eta`
    /// floored at 1e-3, `k` at 0).
    pub fn new(alpha: f32, eta: Vec3, k: Vec3) -> RoughConductor {
        let fix = |v: Vec3, lo: f32| {
            Vec3::new(
                if v.x.is_finite() { v.x.max(lo) } else { 1.0 },
                if v.y.is_finite() { v.y.max(lo) } else { 1.0 },
                if v.z.is_finite() { v.z.max(lo) } else { 1.0 },
            )
        };
        RoughConductor {
            distribution: Ggx::new(alpha),
            eta: fix(eta, 1e-3),
            k: fix(k, 0.0),
        }
    }

    /// A conductor whose normal-incidence reflectance is `reflectance` (MTL `Ks`), using a
    /// real index `(1 + √R) / (1 − √R)` per channel (R clamped to `[0, 0.9999]`), whose
    /// Fresnel curve stays near `R` until grazing angles like a metal's.
    pub fn from_reflectance(alpha: f32, reflectance: Vec3) -> RoughConductor {
        let r = super::clamp_unit(reflectance).min(Vec3::splat(0.9999));
        let s = Vec3::new(r.x.sqrt(), r.y.sqrt(), r.z.sqrt());
        RoughConductor::new(alpha, (Vec3::ONE + s) / (Vec3::ONE - s), Vec3::ZERO)
    }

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

    /// `f(wo, wi)`.
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3, _mode: TransportMode) -> Vec3 {
        let Some((wo, wi)) = Self::upper(wo, wi) else {
            return Vec3::ZERO;
        };
        let h = (wo + wi).normalize_or_zero();
        let oh = wo.dot(h);
        if !(oh > 0.0) {
            return Vec3::ZERO;
        }
        let g = self.distribution.d(h) * self.distribution.g2_over_cos(wo, wi) * 0.25;
        fresnel_conductor_rgb(oh, self.eta, self.k) * g
    }

    /// Density per unit solid angle of [`RoughConductor::sample`].
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3, _mode: TransportMode) -> f32 {
        let Some((wo, wi)) = Self::upper(wo, wi) else {
            return 0.0;
        };
        let h = (wo + wi).normalize_or_zero();
        if !(wo.dot(h) > 0.0) {
            return 0.0;
        }
        0.25 * self.distribution.d(h) * self.distribution.g1_over_cos(wo)
    }

    /// Reflects `wo` about a visible normal sampled with `u`.
    #[inline]
    pub fn sample(&self, wo: Vec3, u: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        sample_two_sided_reflection(
            wo,
            |wo_u| Some(reflect(wo_u, self.distribution.sample_visible(wo_u, u)?)),
            |wo, wi| self.eval(wo, wi, mode),
            |wo, wi| self.pdf(wo, wi, mode),
        )
    }
}
