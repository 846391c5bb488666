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

mod lambertian;

use glam::{Vec2, Vec3};

use crate::sampling::Frame;

pub use lambertian::Lambertian;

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

/// A BSDF at one surface point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bsdf {
    /// Ideal diffuse reflection.
    Lambertian(Lambertian),
}

impl Bsdf {
    /// The BSDF value `f(wo, wi)` (no cosine), local frame.
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> Vec3 {
        match self {
            Bsdf::Lambertian(b) => b.eval(wo, wi, mode),
        }
    }

    /// Density per unit solid angle with which [`Bsdf::sample`] returns `wi` given `wo`.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> f32 {
        match self {
            Bsdf::Lambertian(b) => b.pdf(wo, wi, mode),
        }
    }

    /// Samples `wi` given `wo`, from a lobe-choice number `u_lobe` and a 2D number `u`.
    #[inline]
    pub fn sample(
        &self,
        wo: Vec3,
        u_lobe: f32,
        u: Vec2,
        mode: TransportMode,
    ) -> Option<BsdfSample> {
        let _ = u_lobe;
        match self {
            Bsdf::Lambertian(b) => b.sample(wo, u, mode),
        }
    }

    /// Whether every lobe is a Dirac delta (so light sampling cannot help).
    #[inline]
    pub fn is_delta(&self) -> bool {
        match self {
            Bsdf::Lambertian(_) => false,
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
    /// `f(wo, wi) |cos θi|` for world-space unit directions, including the adjoint correction
    /// for importance transport. Zero where the geometric and shading normals disagree on the
    /// side of either direction (light leaks).
    #[inline]
    pub fn eval_cos(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> Vec3 {
        let wo_l = self.frame.to_local(wo);
        let wi_l = self.frame.to_local(wi);
        let (go, gi) = (wo.dot(self.ng), wi.dot(self.ng));
        if go * wo_l.z <= 0.0 || gi * wi_l.z <= 0.0 {
            return Vec3::ZERO;
        }
        let f = self.bsdf.eval(wo_l, wi_l, mode);
        f * wi_l.z.abs() * self.adjoint_correction(wo_l.z, wi_l.z, go, gi, mode)
    }

    /// Density per unit solid angle of sampling world-space `wi` given `wo`.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3, mode: TransportMode) -> f32 {
        self.bsdf
            .pdf(self.frame.to_local(wo), self.frame.to_local(wi), mode)
    }

    /// Samples a world-space direction; returns it, the weight `f |cos| / pdf` (with the
    /// adjoint correction) and the sample itself.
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
        if go * wo_l.z <= 0.0 || gi * s.wi.z <= 0.0 || !(s.pdf > 0.0) {
            return None;
        }
        let weight = s.weight() * self.adjoint_correction(wo_l.z, s.wi.z, go, gi, mode);
        Some((wi, weight, s))
    }

    #[inline]
    fn adjoint_correction(&self, so: f32, si: f32, go: f32, gi: f32, mode: TransportMode) -> f32 {
        match mode {
            TransportMode::Radiance => 1.0,
            TransportMode::Importance => {
                let den = go.abs() * si.abs();
                if den > 0.0 {
                    (so.abs() * gi.abs()) / den
                } else {
                    0.0
                }
            }
        }
    }
}
