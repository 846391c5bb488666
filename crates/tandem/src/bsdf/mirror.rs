//! Perfect specular mirror, two-sided: all light leaving along `wo` arrives from the mirror
//! direction `(-wo.x, -wo.y, wo.z)`, scaled by a constant reflectance.
//!
//! A Dirac delta lobe: [`Mirror::eval`] and [`Mirror::pdf`] are zero for every pair of
//! directions; only [`Mirror::sample`] returns the reflection, with `f = R / |cos θi|` (the
//! delta factored out) and discrete probability 1, so the weight is `R`.

use glam::{Vec2, Vec3};

use super::{fresnel::reflect_z, BsdfSample, TransportMode};

/// A perfect mirror.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mirror {
    /// Reflectance per RGB channel, in `[0, 1]` (1 is lossless).
    pub reflectance: Vec3,
}

impl Mirror {
    /// A mirror with reflectance `reflectance` (clamped to `[0, 1]`; non-finite → 0).
    pub fn new(reflectance: Vec3) -> Mirror {
        Mirror {
            reflectance: super::clamp_unit(reflectance),
        }
    }

    /// Always zero: a delta lobe has no finite value.
    #[inline]
    pub fn eval(&self, _wo: Vec3, _wi: Vec3, _mode: TransportMode) -> Vec3 {
        Vec3::ZERO
    }

    /// Always zero: a delta lobe has no density per solid angle.
    #[inline]
    pub fn pdf(&self, _wo: Vec3, _wi: Vec3, _mode: TransportMode) -> f32 {
        0.0
    }

    /// The mirror direction, with probability 1.
    #[inline]
    pub fn sample(&self, wo: Vec3, _u: Vec2, _mode: TransportMode) -> Option<BsdfSample> {
        if !(wo.z.abs() > 0.0) {
            return None;
        }
        let wi = reflect_z(wo);
        Some(BsdfSample {
            wi,
            f: self.reflectance / wi.z.abs(),
            pdf: 1.0,
            is_delta: true,
            eta: 1.0,
        })
    }
}
