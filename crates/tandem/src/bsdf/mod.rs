//! Bidirectional scattering distribution functions.
//!
//! One interface for every BSDF: [`Bsdf::eval`] (the BSDF value `f`, without the cosine),
//! [`Bsdf::pdf`] (density of [`Bsdf::sample`] per unit **solid angle** of `wi`) and
//! [`Bsdf::sample`]. All three work in the local shading frame, where the shading normal is +z
//! and both `wo` and `wi` point away from the surface. Dispatch is an enum with a `match` per
//! method: no allocation or virtual call per hit.
//!
//! [`TransportMode`] says whether the quantity carried is radiance (eye paths) or importance
//! (light paths); the BSDFs that are not symmetric (refraction, shading normals) differ between
//! the two. [`SurfaceScatter`] adds the world-space side: geometric versus shading normal and
//! Veach's adjoint correction (Veach 1997, §5.3).

// Negated comparisons such as `!(x > 0.0)` are deliberate here: they are true for NaN, which
// is how every routine rejects degenerate input without a separate `is_nan` test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod blinn;
mod dielectric;
mod fresnel;
mod lambertian;
pub mod microfacet;
mod mirror;
mod rough_conductor;
mod rough_dielectric;

use glam::{Vec2, Vec3};

use crate::sampling::Frame;

pub use blinn::{BlinnPhong, MAX_BLINN_EXPONENT};
pub use dielectric::Dielectric;
pub use fresnel::{
    fresnel_conductor, fresnel_conductor_rgb, fresnel_dielectric, reflect, reflect_z, refract,
};
pub use lambertian::Lambertian;
pub use microfacet::{alpha_from_blinn_exponent, Ggx};
pub use mirror::Mirror;
pub use rough_conductor::RoughConductor;
pub use rough_dielectric::RoughDielectric;

/// What the path carries: radiance from lights (eye paths) or importance from the camera
/// (light paths).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransportMode {
    /// Eye paths: the quantity is radiance, `wo` points towards the camera.
    Radiance,
    /// Light paths: the quantity is importance, `wo` points towards the light.
    Importance,
}

/// The result of [`Bsdf::sample`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BsdfSample {
    /// Sampled direction, local frame.
    pub wi: Vec3,
    /// BSDF value `f(wo, wi)` (for delta lobes, the value with the delta factored out).
    pub f: Vec3,
    /// Density per unit solid angle (for delta lobes, the discrete probability of the lobe).
    pub pdf: f32,
    /// Whether the sample came from a Dirac delta lobe.
    pub is_delta: bool,
    /// Relative index of refraction η(side of `wi`) / η(side of `wo`) crossed by the sample:
    /// 1 for reflection, `eta` of the dielectric when refracting from outside into it.
    pub eta: f32,
}

impl BsdfSample {
    /// The Monte Carlo weight `f |cos θi| / pdf`.
    #[inline]
    pub fn weight(&self) -> Vec3 {
        if self.pdf > 0.0 {
            self.f * self.wi.z.abs() / self.pdf
        } else {
            Vec3::ZERO
        }
    }
}

/// What kinds of lobe a BSDF has, for the render plan and the integrators.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BsdfFlags {
    /// Has a lobe with a finite density (can be evaluated, so light sampling helps).
    pub non_delta: bool,
    /// Has a Dirac delta lobe (only [`Bsdf::sample`] reaches it).
    pub delta: bool,
    /// Can transmit (scatter to the other side of the surface).
    pub transmission: bool,
}

/// A BSDF at one surface point. Each variant lives in its own module; see its docs for the
/// model, its parameters and their units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bsdf {
    /// Ideal diffuse reflection.
    Lambertian(Lambertian),
    /// Perfect specular reflection (delta).
    Mirror(Mirror),
    /// Smooth dielectric: Fresnel-weighted delta reflection and refraction.
    Dielectric(Dielectric),
    /// Normalised Blinn–Phong microfacet gloss over a Lambertian base (MTL `Kd`, `Ks`, `Ns`).
    BlinnPhong(BlinnPhong),
    /// GGX rough conductor (metal).
    RoughConductor(RoughConductor),
    /// GGX rough dielectric (frosted glass), reflection and refraction.
    RoughDielectric(RoughDielectric),
}

/// Clamps each channel to `[0, 1]`; non-finite channels become 0.
#[inline]
pub(crate) fn clamp_unit(v: Vec3) -> Vec3 {
    let c = |x: f32| {
        if x.is_finite() {
            x.clamp(0.0, 1.0)
        } else {
            0.0
        }
    };
    Vec3::new(c(v.x), c(v.y), c(v.z))
}

/// A usable relative index of refraction: positive and finite, else 1.
#[inline]
pub(crate) fn sanitize_eta(eta: f32) -> f32 {
    if eta.is_finite() && eta > 1e-3 {
        eta.min(1e3)
    } else {
        1.0
    }
}

#[inline]
fn finite_or_zero(v: Vec3) -> Vec3 {
    if v.is_finite() {
        v
    } else {
        Vec3::ZERO
    }
}

impl Bsdf {
    /// A Lambertian reflector (albedo clamped to `[0, 1]`). For a texture, look the albedo
    /// up at the hit's uv ([`crate::texture::Texture::sample`]) and build the BSDF per hit:
    /// construction is a few copies.
    #[inline]
    pub fn lambertian(albedo: Vec3) -> Bsdf {
        Bsdf::Lambertian(Lambertian {
            albedo: clamp_unit(albedo),
        })
    }

    /// A perfect mirror with the given reflectance.
    #[inline]
    pub fn mirror(reflectance: Vec3) -> Bsdf {
        Bsdf::Mirror(Mirror::new(reflectance))
    }

    /// A clear smooth dielectric with relative index `eta` (inside / outside).
    #[inline]
    pub fn dielectric(eta: f32) -> Bsdf {
        Bsdf::Dielectric(Dielectric::new(eta))
    }

    /// Blinn–Phong gloss (`specular`, exponent `exponent`) over a Lambertian base
    /// (`diffuse`); see [`BlinnPhong::new`] for the clamping. `diffuse = 0` gives the glossy
    /// reflector alone.
    #[inline]
    pub fn blinn_phong(diffuse: Vec3, specular: Vec3, exponent: f32) -> Bsdf {
        Bsdf::BlinnPhong(BlinnPhong::new(diffuse, specular, exponent))
    }

    /// A GGX rough conductor with roughness `alpha` and complex index `eta + i k` per channel.
    #[inline]
    pub fn rough_conductor(alpha: f32, eta: Vec3, k: Vec3) -> Bsdf {
        Bsdf::RoughConductor(RoughConductor::new(alpha, eta, k))
    }

    /// A GGX rough conductor with the given normal-incidence reflectance (e.g. MTL `Ks`).
    #[inline]
    pub fn rough_conductor_reflectance(alpha: f32, reflectance: Vec3) -> Bsdf {
        Bsdf::RoughConductor(RoughConductor::from_reflectance(alpha, reflectance))
    }

    /// A GGX rough dielectric with relative index `eta` and roughness `alpha`. With `eta = 1`
    /// there is no interface to scatter from, so this returns the smooth
    /// [`Bsdf::Dielectric`], which passes light straight through.
    #[inline]
    pub fn rough_dielectric(eta: f32, alpha: f32) -> Bsdf {
        let d = RoughDielectric::new(eta, alpha);
        if d.eta == 1.0 {
            Bsdf::dielectric(1.0)
        } else {
            Bsdf::RoughDielectric(d)
        }
    }

    /// The BSDF value `f(wo, wi)` (no cosine), local frame, per steradian. Zero for delta
    /// lobes; never NaN or infinite.
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> Vec3 {
        let f = match self {
            Bsdf::Lambertian(b) => b.eval(wo, wi, mode),
            Bsdf::Mirror(b) => b.eval(wo, wi, mode),
            Bsdf::Dielectric(b) => b.eval(wo, wi, mode),
            Bsdf::BlinnPhong(b) => b.eval(wo, wi, mode),
            Bsdf::RoughConductor(b) => b.eval(wo, wi, mode),
            Bsdf::RoughDielectric(b) => b.eval(wo, wi, mode),
        };
        finite_or_zero(f)
    }

    /// Density per unit solid angle with which [`Bsdf::sample`] returns `wi` given `wo`
    /// (zero for delta lobes); never NaN or infinite.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> f32 {
        let p = match self {
            Bsdf::Lambertian(b) => b.pdf(wo, wi, mode),
            Bsdf::Mirror(b) => b.pdf(wo, wi, mode),
            Bsdf::Dielectric(b) => b.pdf(wo, wi, mode),
            Bsdf::BlinnPhong(b) => b.pdf(wo, wi, mode),
            Bsdf::RoughConductor(b) => b.pdf(wo, wi, mode),
            Bsdf::RoughDielectric(b) => b.pdf(wo, wi, mode),
        };
        if p.is_finite() && p > 0.0 {
            p
        } else {
            0.0
        }
    }

    /// Samples `wi` given `wo`, from a lobe-choice number `u_lobe ∈ [0, 1)` and a 2D number
    /// `u ∈ [0, 1)²`. `None` when no direction could be made (the density of those events is
    /// missing from [`Bsdf::pdf`], so estimators stay unbiased). A returned sample always has a
    /// finite unit `wi`, finite non-negative `f` and a finite positive `pdf`.
    #[inline]
    pub fn sample(
        &self,
        wo: Vec3,
        u_lobe: f32,
        u: Vec2,
        mode: TransportMode,
    ) -> Option<BsdfSample> {
        let s = match self {
            Bsdf::Lambertian(b) => b.sample(wo, u, mode),
            Bsdf::Mirror(b) => b.sample(wo, u, mode),
            Bsdf::Dielectric(b) => b.sample(wo, u_lobe, u, mode),
            Bsdf::BlinnPhong(b) => b.sample(wo, u_lobe, u, mode),
            Bsdf::RoughConductor(b) => b.sample(wo, u, mode),
            Bsdf::RoughDielectric(b) => b.sample(wo, u_lobe, u, mode),
        }?;
        if s.pdf > 0.0 && s.pdf.is_finite() && s.wi.is_finite() && s.f.is_finite() {
            Some(s)
        } else {
            None
        }
    }

    /// Whether every lobe is a Dirac delta (so light sampling cannot help).
    #[inline]
    pub fn is_delta(&self) -> bool {
        let f = self.flags();
        f.delta && !f.non_delta
    }

    /// The kinds of lobe this BSDF has.
    #[inline]
    pub fn flags(&self) -> BsdfFlags {
        match self {
            Bsdf::Lambertian(_) | Bsdf::BlinnPhong(_) | Bsdf::RoughConductor(_) => BsdfFlags {
                non_delta: true,
                ..Default::default()
            },
            Bsdf::Mirror(_) => BsdfFlags {
                delta: true,
                ..Default::default()
            },
            Bsdf::Dielectric(_) => BsdfFlags {
                delta: true,
                transmission: true,
                ..Default::default()
            },
            Bsdf::RoughDielectric(_) => BsdfFlags {
                non_delta: true,
                transmission: true,
                ..Default::default()
            },
        }
    }
}

/// A BSDF placed at a surface point: the shading frame and the geometric normal.
///
/// Directions here are world-space. Evaluation returns `f · |cos θ|` with the cosine taken
/// against the shading normal and, for importance transport, Veach's correction
/// `|wo·ns| |wi·ng| / (|wo·ng| |wi·ns|)`, which keeps light tracing and path tracing consistent
/// on meshes with interpolated normals.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceScatter {
    /// The BSDF.
    pub bsdf: Bsdf,
    /// Shading frame (z = shading normal).
    pub frame: Frame,
    /// Unit geometric normal.
    pub ng: Vec3,
}

impl SurfaceScatter {
    /// Places `bsdf` at a point with shading normal `ns` and geometric normal `ng` (neither
    /// needs to be normalised). A shading normal that is zero, not finite or perpendicular to
    /// `ng` falls back to `ng`, and `ng` turns to the shading normal's side; when `ng` itself
    /// is unusable the result scatters nothing (`eval_cos` is zero and `sample` is `None`)
    /// rather than producing NaN.
    #[inline]
    pub fn new(bsdf: Bsdf, ns: Vec3, ng: Vec3) -> SurfaceScatter {
        let ng = ng.normalize_or_zero();
        let mut n = ns.normalize_or_zero();
        if !n.is_finite() || n == Vec3::ZERO || n.dot(ng).abs() < 1e-6 {
            n = ng;
        }
        if !ng.is_finite() || ng == Vec3::ZERO {
            return SurfaceScatter {
                bsdf,
                frame: Frame::from_normal(Vec3::Z),
                ng: Vec3::ZERO,
            };
        }
        // As pbrt-v4 does for meshes with normals: the geometric normal of the side tests is
        // turned to the shading normal's hemisphere, so that vertex normals against the winding
        // (an OBJ wound inward, its normals outward) shade as the normals say rather than
        // failing every side test. (`SurfacePoint::ng`, which spawns rays and sides emission,
        // keeps the winding.)
        let ng = if n.dot(ng) < 0.0 { -ng } else { ng };
        SurfaceScatter {
            bsdf,
            frame: Frame::from_normal(n),
            ng,
        }
    }

    /// Places `bsdf` at a point without a separate shading normal: `ng` must be the unit
    /// geometric normal (finite, length 1 up to rounding), which also serves as shading normal.
    /// The same result as [`SurfaceScatter::new`]`(bsdf, ng, ng)` without re-normalising.
    #[inline]
    pub fn geometric(bsdf: Bsdf, ng: Vec3) -> SurfaceScatter {
        SurfaceScatter {
            bsdf,
            frame: Frame::from_normal(ng),
            ng,
        }
    }

    /// `f(wo, wi) |cos θi|` and the density of sampling `wi` given `wo` together, as
    /// [`SurfaceScatter::eval_cos`] and [`SurfaceScatter::pdf`] give them (next-event estimation
    /// needs both), with the local directions computed once.
    #[inline]
    pub fn eval_cos_pdf(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> (Vec3, f32) {
        let (wo_l, wi_l) = (self.frame.to_local(wo), self.frame.to_local(wi));
        let f = self.eval_cos_local(wo, wi, wo_l, wi_l, mode);
        (f, self.bsdf.pdf(wo_l, wi_l, mode))
    }

    /// `f(wo, wi) |cos θi|` for world-space unit directions, including the adjoint correction
    /// for importance transport. Zero where the geometric and shading normals disagree on the
    /// side of either direction (light leaks). Never NaN or infinite.
    #[inline]
    pub fn eval_cos(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> Vec3 {
        let (wo_l, wi_l) = (self.frame.to_local(wo), self.frame.to_local(wi));
        self.eval_cos_local(wo, wi, wo_l, wi_l, mode)
    }

    /// [`SurfaceScatter::eval_cos`] given the directions in world space and in the local frame.
    #[inline(always)]
    fn eval_cos_local(
        &self,
        wo: Vec3,
        wi: Vec3,
        wo_l: Vec3,
        wi_l: Vec3,
        mode: TransportMode,
    ) -> Vec3 {
        let (go, gi) = (wo.dot(self.ng), wi.dot(self.ng));
        if !(go * wo_l.z > 0.0) || !(gi * wi_l.z > 0.0) {
            return Vec3::ZERO;
        }
        let f = self.bsdf.eval(wo_l, wi_l, mode);
        finite_or_zero(f * wi_l.z.abs() * self.adjoint_correction(wo_l.z, wi_l.z, go, gi, mode))
    }

    /// Density per unit solid angle of sampling world-space `wi` given `wo`.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> f32 {
        self.bsdf
            .pdf(self.frame.to_local(wo), self.frame.to_local(wi), mode)
    }

    /// Samples a world-space direction; returns it, the weight `f |cos| / pdf` (with the
    /// adjoint correction) and the sample itself (local frame). `None` when the sample is
    /// lost, including when it would cross the geometric surface on the wrong side.
    #[inline]
    pub fn sample(
        &self,
        wo: Vec3,
        u_lobe: f32,
        u: Vec2,
        mode: TransportMode,
    ) -> Option<(Vec3, Vec3, BsdfSample)> {
        let wo_l = self.frame.to_local(wo);
        let s = self.bsdf.sample(wo_l, u_lobe, u, mode)?;
        let wi = self.frame.to_world(s.wi);
        let (go, gi) = (wo.dot(self.ng), wi.dot(self.ng));
        if !(go * wo_l.z > 0.0) || !(gi * s.wi.z > 0.0) || !(s.pdf > 0.0) || !wi.is_finite() {
            return None;
        }
        let weight = s.weight() * self.adjoint_correction(wo_l.z, s.wi.z, go, gi, mode);
        if !weight.is_finite() {
            return None;
        }
        Some((wi, weight, s))
    }

    /// Veach's `|wo·ns| |wi·ng| / (|wo·ng| |wi·ns|)` for importance, 1 for radiance.
    #[inline]
    fn adjoint_correction(&self, so: f32, si: f32, go: f32, gi: f32, mode: TransportMode) -> f32 {
        match mode {
            TransportMode::Radiance => 1.0,
            TransportMode::Importance => {
                let den = go.abs() * si.abs();
                let c = (so.abs() * gi.abs()) / den;
                if den > 0.0 && c.is_finite() {
                    c
                } else {
                    0.0
                }
            }
        }
    }
}

/// Sampling shared by the two-sided reflection lobes (Blinn, rough conductor): `wo` is mirrored
/// to the +z side, `sample_upper` draws a direction there, and the result is mirrored back to the
/// side of `wo`. `f` and `pdf` come from `eval` and `pdf` so the three always agree.
#[inline]
pub(crate) fn sample_two_sided_reflection(
    wo: Vec3,
    sample_upper: impl FnOnce(Vec3) -> Option<Vec3>,
    eval: impl FnOnce(Vec3, Vec3) -> Vec3,
    pdf: impl FnOnce(Vec3, Vec3) -> f32,
) -> Option<BsdfSample> {
    if !(wo.z.abs() > 0.0) {
        return None;
    }
    let flip = wo.z < 0.0;
    let wi_u = sample_upper(Vec3::new(wo.x, wo.y, wo.z.abs()))?;
    if !(wi_u.z > 0.0) {
        return None;
    }
    let wi = if flip {
        Vec3::new(wi_u.x, wi_u.y, -wi_u.z)
    } else {
        wi_u
    };
    let pdf = pdf(wo, wi);
    if !(pdf > 0.0) {
        return None;
    }
    Some(BsdfSample {
        wi,
        f: eval(wo, wi),
        pdf,
        is_delta: false,
        eta: 1.0,
    })
}
