//! The GGX (Trowbridge–Reitz) microfacet distribution with Smith height-correlated
//! shadowing–masking, and sampling of its visible normals (Heitz 2018; the spherical-cap
//! form of Dupuy & Benyoub 2023). Shared by [`super::RoughConductor`] and
//! [`super::RoughDielectric`].
//!
//! Local frame, z = macro-surface normal. `D(m)` is a density of microfacet normals per unit
//! solid angle of `m` with `∫ D(m) cos θm dm = 1`; the visible-normal density seen from `w` is
//! `D_w(m) = G1(w) max(0, w·m) D(m) / cos θw`, also per unit solid angle of `m`.

use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, PI};

/// Smallest accepted roughness α: below it `D` no longer fits comfortably in `f32` and the
/// smooth BSDFs ([`super::Mirror`], [`super::Dielectric`]) are the right model.
pub const MIN_ALPHA: f32 = 1e-4;
/// Largest accepted roughness α.
pub const MAX_ALPHA: f32 = 1.0;

/// The GGX distribution, possibly anisotropic (α along x and y of the shading frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ggx {
    /// Roughness along the tangent (x).
    pub alpha_x: f32,
    /// Roughness along the bitangent (y).
    pub alpha_y: f32,
}

/// Clamps a roughness to `[MIN_ALPHA, MAX_ALPHA]` (non-finite → `MAX_ALPHA`).
#[inline]
fn clamp_alpha(a: f32) -> f32 {
    if a.is_finite() {
        a.clamp(MIN_ALPHA, MAX_ALPHA)
    } else {
        MAX_ALPHA
    }
}

/// The GGX α that matches a Blinn exponent `ns` (MTL `Ns`) to second order, `sqrt(2 / (ns +
/// 2))` (Walter et al. 2007, §5.2), clamped to the accepted range.
#[inline]
pub fn alpha_from_blinn_exponent(ns: f32) -> f32 {
    clamp_alpha((2.0 / (ns.max(0.0) + 2.0)).sqrt())
}

impl Ggx {
    /// An isotropic distribution with roughness `alpha` (the GGX α, i.e. the slope scale;
    /// clamped to `[MIN_ALPHA, MAX_ALPHA]`).
    #[inline]
    pub fn new(alpha: f32) -> Ggx {
        let a = clamp_alpha(alpha);
        Ggx {
            alpha_x: a,
            alpha_y: a,
        }
    }

    /// An anisotropic distribution.
    #[inline]
    pub fn anisotropic(alpha_x: f32, alpha_y: f32) -> Ggx {
        Ggx {
            alpha_x: clamp_alpha(alpha_x),
            alpha_y: clamp_alpha(alpha_y),
        }
    }

    /// `D(m)` per unit solid angle, for unit `m` (0 below the surface):
    /// `1 / (π αx αy ((mx/αx)² + (my/αy)² + mz²)²)`.
    #[inline]
    pub fn d(&self, m: Vec3) -> f32 {
        if !(m.z > 0.0) {
            return 0.0;
        }
        let (ax, ay) = (self.alpha_x, self.alpha_y);
        let t = (m.x / ax) * (m.x / ax) + (m.y / ay) * (m.y / ay) + m.z * m.z;
        FRAC_1_PI / (ax * ay * t * t)
    }

    /// `Λ(w) · |cos θw|`, which stays finite (and is `√(αx² wx² + αy² wy²) / 2`) in the tangent
    /// plane: `a² / (2 (√(cos² + a²) + |cos|))` with `a² = αx² wx² + αy² wy²`.
    #[inline]
    pub fn lambda_cos(&self, w: Vec3) -> f32 {
        let a2 = (self.alpha_x * w.x).powi(2) + (self.alpha_y * w.y).powi(2);
        let c = w.z.abs();
        let den = 2.0 * ((c * c + a2).sqrt() + c);
        if den > 0.0 {
            a2 / den
        } else {
            0.0
        }
    }

    /// Smith masking `G1(w) = 1 / (1 + Λ(w))`.
    #[inline]
    pub fn g1(&self, w: Vec3) -> f32 {
        let c = w.z.abs();
        let l = self.lambda_cos(w);
        if c + l > 0.0 {
            c / (c + l)
        } else {
            0.0
        }
    }

    /// Height-correlated shadowing–masking divided by both cosines,
    /// `G2 / (|cos θo| |cos θi|) = 1 / (|co||ci| + Λo|co| |ci| + Λi|ci| |co|)`, finite whenever
    /// one cosine is non-zero.
    #[inline]
    pub fn g2_over_cos(&self, wo: Vec3, wi: Vec3) -> f32 {
        let (co, ci) = (wo.z.abs(), wi.z.abs());
        let den = co * ci + self.lambda_cos(wo) * ci + self.lambda_cos(wi) * co;
        if den > 0.0 {
            1.0 / den
        } else {
            0.0
        }
    }

    /// `G1(w) / |cos θw| = 1 / (|cos θw| + Λ(w)|cos θw|)`.
    #[inline]
    pub fn g1_over_cos(&self, w: Vec3) -> f32 {
        let den = w.z.abs() + self.lambda_cos(w);
        if den > 0.0 {
            1.0 / den
        } else {
            0.0
        }
    }

    /// Visible-normal density `D_w(m) = G1(w) |w·m| D(m) / |cos θw|` per unit solid angle of
    /// `m`, for `w` on either side (seen from the side `w` is on; `m` in the upper hemisphere).
    #[inline]
    pub fn pdf_visible(&self, w: Vec3, m: Vec3) -> f32 {
        self.g1_over_cos(w) * w.dot(m).abs() * self.d(m)
    }

    /// Samples a visible normal seen from `w` (`w.z > 0`) by the spherical-cap method of Dupuy
    /// & Benyoub 2023: `m` has density [`Ggx::pdf_visible`]`(w, m)`.
    #[inline]
    pub fn sample_visible(&self, w: Vec3, u: Vec2) -> Option<Vec3> {
        let (ax, ay) = (self.alpha_x, self.alpha_y);
        let wh = Vec3::new(ax * w.x, ay * w.y, w.z).normalize_or_zero();
        if !(wh.z > 0.0) {
            return None;
        }
        let phi = 2.0 * PI * u.x;
        let z = (1.0 - u.y) * (1.0 + wh.z) - wh.z;
        let sin_t = (1.0 - z * z).clamp(0.0, 1.0).sqrt();
        let c = Vec3::new(sin_t * phi.cos(), sin_t * phi.sin(), z);
        let h = c + wh;
        let m = Vec3::new(ax * h.x, ay * h.y, h.z.max(0.0)).normalize_or_zero();
        if m.z > 0.0 {
            Some(m)
        } else {
            None
        }
    }
}
