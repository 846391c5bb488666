//! Rough dielectric interface (frosted glass): GGX microfacet reflection and refraction with
//! the exact dielectric Fresnel term at each microfacet (Walter et al. 2007, in the form of
//! pbrt-v4's `DielectricBxDF`).
//!
//! Parameters: `eta` = η_inside / η_outside (inside is −z) and the GGX roughness. For `wo` and
//! `wi` on one side, `f = F D G2 / (4 |cos θo cos θi|)` about `h = normalize(wo + wi)`; on
//! opposite sides, with η' = η(side of wi) / η(side of wo) and the generalised half vector
//! `m ∝ wo + η' wi`, `f = (1 − F) D G2 |wi·m| |wo·m| / (|cos θi| |cos θo| (wi·m + wo·m/η')²)`,
//! divided by η'² when carrying radiance (not for importance), so that
//! `f_radiance(wo, wi) = f_importance(wi, wo)`. `F = F(wo·m)`; microfacets facing away from
//! either direction contribute nothing.
//!
//! Sampling draws a visible normal from the side of `wo`, then reflects with probability
//! `F(wo·m)` and refracts otherwise (total internal reflection at a microfacet always
//! reflects). Multiple scattering between microfacets is not modelled, so the albedo is
//! below 1 at large roughness.

use glam::{Vec2, Vec3};

use super::{
    fresnel::{fresnel_dielectric, reflect, refract},
    microfacet::Ggx,
    BsdfSample, TransportMode,
};

/// A rough dielectric boundary.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoughDielectric {
    /// Relative index of refraction η_inside / η_outside (≠ 1; see [`super::Bsdf::rough_dielectric`]).
    pub eta: f32,
    /// Microfacet distribution.
    pub distribution: Ggx,
}

/// The pieces shared by `eval` and `pdf` for one pair of directions.
struct Config {
    /// Microfacet normal, upper hemisphere.
    m: Vec3,
    /// `wo·m`, `wi·m`.
    dom: f32,
    dim: f32,
    /// η' (1 for reflection).
    etap: f32,
    reflect: bool,
    /// Fresnel reflectance at `wo·m`.
    f: f32,
}

impl RoughDielectric {
    /// A rough dielectric of relative index `eta` (sanitised as for
    /// [`super::Dielectric::new`]) and GGX roughness `alpha`.
    pub fn new(eta: f32, alpha: f32) -> RoughDielectric {
        RoughDielectric {
            eta: super::sanitize_eta(eta),
            distribution: Ggx::new(alpha),
        }
    }

    #[inline]
    fn config(&self, wo: Vec3, wi: Vec3) -> Option<Config> {
        let (co, ci) = (wo.z, wi.z);
        if !(co.abs() > 0.0) || !(ci.abs() > 0.0) {
            return None;
        }
        let reflect = co * ci > 0.0;
        let etap = if reflect {
            1.0
        } else if co > 0.0 {
            self.eta
        } else {
            1.0 / self.eta
        };
        let mut m = (wi * etap + wo).normalize_or_zero();
        if m == Vec3::ZERO || !m.is_finite() {
            return None;
        }
        if m.z < 0.0 {
            m = -m;
        }
        let (dom, dim) = (wo.dot(m), wi.dot(m));
        // Discard microfacets that face away from either direction.
        if !(dom * co > 0.0) || !(dim * ci > 0.0) {
            return None;
        }
        Some(Config {
            m,
            dom,
            dim,
            etap,
            reflect,
            // For a refraction pair F is the same from both sides; evaluate it from the
            // outside (z > 0), where it is well conditioned near the critical angle.
            f: if reflect || co > 0.0 {
                fresnel_dielectric(dom, self.eta)
            } else {
                fresnel_dielectric(dim, self.eta)
            },
        })
    }

    /// `f(wo, wi)` for the given transport mode.
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> Vec3 {
        let Some(c) = self.config(wo, wi) else {
            return Vec3::ZERO;
        };
        let dg = self.distribution.d(c.m) * self.distribution.g2_over_cos(wo, wi);
        let v = if c.reflect {
            0.25 * dg * c.f
        } else {
            let s = c.dim + c.dom / c.etap;
            let denom = s * s;
            if !(denom > 0.0) {
                return Vec3::ZERO;
            }
            let mut ft = (1.0 - c.f) * dg * (c.dim * c.dom).abs() / denom;
            if mode == TransportMode::Radiance {
                ft /= c.etap * c.etap;
            }
            ft
        };
        Vec3::splat(v)
    }

    /// Density per unit solid angle of [`RoughDielectric::sample`].
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3, _mode: TransportMode) -> f32 {
        let Some(c) = self.config(wo, wi) else {
            return 0.0;
        };
        let pm = self.distribution.pdf_visible(wo, c.m);
        if c.reflect {
            pm / (4.0 * c.dom.abs()) * c.f
        } else {
            let s = c.dim + c.dom / c.etap;
            let denom = s * s;
            if !(denom > 0.0) {
                return 0.0;
            }
            pm * c.dim.abs() / denom * (1.0 - c.f)
        }
    }

    /// Samples a visible normal from `wo`'s side, then reflection (probability `F`) or
    /// refraction through it.
    #[inline]
    pub fn sample(
        &self,
        wo: Vec3,
        u_lobe: f32,
        u: Vec2,
        mode: TransportMode,
    ) -> Option<BsdfSample> {
        if !(wo.z.abs() > 0.0) {
            return None;
        }
        let m = self
            .distribution
            .sample_visible(if wo.z > 0.0 { wo } else { -wo }, u)?;
        let dom = wo.dot(m);
        if dom == 0.0 {
            return None;
        }
        let etap = if dom > 0.0 { self.eta } else { 1.0 / self.eta };
        let refracted = refract(wo, if dom > 0.0 { m } else { -m }, etap);
        // Fresnel from the outside side, as in `config` (well conditioned near the critical
        // angle); no refracted direction means total internal reflection.
        let fr = match refracted {
            None => 1.0,
            Some(t) if dom < 0.0 => fresnel_dielectric(t.dot(m), self.eta),
            Some(_) => fresnel_dielectric(dom, self.eta),
        };
        let (wi, eta) = if u_lobe < fr {
            let wi = reflect(wo, m);
            if !(wi.z * wo.z > 0.0) {
                return None;
            }
            (wi, 1.0)
        } else {
            let wi = refracted?.normalize();
            if !(wi.z * wo.z < 0.0) {
                return None;
            }
            (wi, etap)
        };
        let pdf = self.pdf(wo, wi, mode);
        if !(pdf > 0.0) {
            return None;
        }
        Some(BsdfSample {
            wi,
            f: self.eval(wo, wi, mode),
            pdf,
            is_delta: false,
            eta,
        })
    }
}
