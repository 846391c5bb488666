//! Fresnel reflectance (unpolarised) for dielectric and conductor interfaces, and the
//! reflection / refraction of directions in the local shading frame.
//!
//! Conventions: `cos_i` is the cosine between the incident direction (pointing away from the
//! surface) and the normal; `eta` is the relative index of refraction η_t / η_i across the
//! interface seen from the side the normal points to (η_inside / η_outside).

use glam::Vec3;

/// Unpolarised Fresnel reflectance of a dielectric interface (exact, from the s and p
/// amplitudes; Born & Wolf §1.5). A negative `cos_i` means the direction lies on the inside,
/// so `eta` is inverted. Returns 1 under total internal reflection.
///
/// ```
/// let f = tandem::bsdf::fresnel_dielectric(1.0, 1.5);
/// assert!((f - 0.04).abs() < 1e-6);
/// ```
#[inline]
pub fn fresnel_dielectric(cos_i: f32, eta: f32) -> f32 {
    let (cos_i, eta) = if cos_i < 0.0 {
        (-cos_i, 1.0 / eta)
    } else {
        (cos_i, eta)
    };
    if eta == 1.0 {
        return 0.0; // no interface (avoids a rounding residue of ~1e-15)
    }
    let cos_i = cos_i.min(1.0);
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if !(sin2_t < 1.0) {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).max(0.0).sqrt();
    let r_parl = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let f = 0.5 * (r_parl * r_parl + r_perp * r_perp);
    if f.is_finite() {
        f.clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// A complex number, just enough for the conductor Fresnel equations.
#[derive(Clone, Copy, Debug)]
struct Complex {
    re: f32,
    im: f32,
}

impl Complex {
    fn new(re: f32, im: f32) -> Self {
        Complex { re, im }
    }
    fn add(self, o: Complex) -> Complex {
        Complex::new(self.re + o.re, self.im + o.im)
    }
    fn sub(self, o: Complex) -> Complex {
        Complex::new(self.re - o.re, self.im - o.im)
    }
    fn mul(self, o: Complex) -> Complex {
        Complex::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
    fn scale(self, s: f32) -> Complex {
        Complex::new(self.re * s, self.im * s)
    }
    fn norm2(self) -> f32 {
        self.re * self.re + self.im * self.im
    }
    fn div(self, o: Complex) -> Complex {
        let d = o.norm2();
        Complex::new(
            (self.re * o.re + self.im * o.im) / d,
            (self.im * o.re - self.re * o.im) / d,
        )
    }
    /// Principal square root.
    fn sqrt(self) -> Complex {
        let n = self.norm2().sqrt();
        if n == 0.0 {
            return Complex::new(0.0, 0.0);
        }
        let t1 = (0.5 * (n + self.re.abs())).sqrt();
        let t2 = 0.5 * self.im / t1;
        if self.re >= 0.0 {
            Complex::new(t1, t2)
        } else {
            Complex::new(t2.abs(), t1.copysign(self.im))
        }
    }
}

/// Unpolarised Fresnel reflectance of a conductor with complex relative index `eta + i k`
/// (exact; `cos_i` is clamped to `[0, 1]`). With `k = 0` it equals [`fresnel_dielectric`].
#[inline]
pub fn fresnel_conductor(cos_i: f32, eta: f32, k: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let eta_c = Complex::new(eta, k);
    let sin2_i = 1.0 - cos_i * cos_i;
    let sin2_t = Complex::new(sin2_i, 0.0).div(eta_c.mul(eta_c));
    let cos_t = Complex::new(1.0, 0.0).sub(sin2_t).sqrt();
    let ci = Complex::new(cos_i, 0.0);
    let r_parl = eta_c
        .scale(cos_i)
        .sub(cos_t)
        .div(eta_c.scale(cos_i).add(cos_t));
    let r_perp = ci.sub(eta_c.mul(cos_t)).div(ci.add(eta_c.mul(cos_t)));
    let f = 0.5 * (r_parl.norm2() + r_perp.norm2());
    if f.is_finite() {
        f.clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// [`fresnel_conductor`] per RGB channel.
#[inline]
pub fn fresnel_conductor_rgb(cos_i: f32, eta: Vec3, k: Vec3) -> Vec3 {
    Vec3::new(
        fresnel_conductor(cos_i, eta.x, k.x),
        fresnel_conductor(cos_i, eta.y, k.y),
        fresnel_conductor(cos_i, eta.z, k.z),
    )
}

/// Mirror reflection of `wo` about the local normal +z.
#[inline]
pub fn reflect_z(wo: Vec3) -> Vec3 {
    Vec3::new(-wo.x, -wo.y, wo.z)
}

/// Mirror reflection of `wo` about the unit vector `m`.
#[inline]
pub fn reflect(wo: Vec3, m: Vec3) -> Vec3 {
    2.0 * wo.dot(m) * m - wo
}

/// Refraction of `wo` through an interface with unit normal `n` (on the side of `wo`:
/// `wo·n > 0`) and relative index `eta = η_t / η_i` (η_t on the far side). Returns `None`
/// under total internal reflection. Snell: `sin θt = sin θi / eta`.
#[inline]
pub fn refract(wo: Vec3, n: Vec3, eta: f32) -> Option<Vec3> {
    let cos_i = wo.dot(n);
    let sin2_i = (1.0 - cos_i * cos_i).max(0.0);
    let sin2_t = sin2_i / (eta * eta);
    if !(sin2_t < 1.0) {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some(-wo / eta + (cos_i / eta - cos_t) * n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dielectric_normal_incidence() {
        assert!((fresnel_dielectric(1.0, 1.5) - 0.04).abs() < 1e-6);
        assert!((fresnel_dielectric(-1.0, 1.5) - 0.04).abs() < 1e-6);
        assert_eq!(fresnel_dielectric(0.3, 1.0), 0.0);
        assert_eq!(fresnel_dielectric(0.0, 1.5), 1.0);
    }

    #[test]
    fn conductor_matches_dielectric_without_absorption() {
        for i in 0..=100 {
            let c = i as f32 / 100.0;
            let a = fresnel_conductor(c, 1.5, 0.0);
            let b = fresnel_dielectric(c, 1.5);
            assert!((a - b).abs() < 1e-5, "cos {c}: {a} vs {b}");
        }
        // Gold-ish at normal incidence: ((n-1)^2 + k^2) / ((n+1)^2 + k^2).
        let (n, k) = (0.2f32, 3.0f32);
        let r0 = ((n - 1.0).powi(2) + k * k) / ((n + 1.0).powi(2) + k * k);
        assert!((fresnel_conductor(1.0, n, k) - r0).abs() < 1e-5);
    }

    #[test]
    fn refraction_obeys_snell() {
        let t = 80f32.to_radians();
        let wo = Vec3::new(t.sin(), 0.0, t.cos());
        let wi = refract(wo, Vec3::Z, 1.5).unwrap();
        assert!((wi.length() - 1.0).abs() < 1e-6);
        assert!(wi.z < 0.0);
        let sin_t = (wi.x * wi.x + wi.y * wi.y).sqrt();
        assert!((sin_t - t.sin() / 1.5).abs() < 1e-6);
        assert!(wi.x < 0.0);
        assert!(refract(wo, Vec3::Z, 1.0 / 1.5).is_none());
    }
}
