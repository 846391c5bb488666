//! The Preetham, Shirley and Smits (1999) daylight model, "A Practical Analytic Model for
//! Daylight": the sky's luminance and chromaticity from the Perez distribution with the paper's
//! turbidity-dependent coefficients and zenith formulas (Appendix A.2), and the sun's disk
//! attenuated by the atmosphere as the paper's appendix on sunlight does (Rayleigh scattering
//! and Ångström's aerosol turbidity formula), along the relative optical mass of Kasten and
//! Young.
//!
//! Everything here is in double precision and in the paper's units: luminance `Y` in cd/m²
//! (the zenith formula gives kcd/m², times 1000), chromaticity `x, y` of CIE 1931. Colours are
//! converted to linear Rec. 709 RGB (D65 white), so that the luminance of the RGB
//! (`0.2126 R + 0.7152 G + 0.0722 B`) is `Y`; channels outside the gamut are clamped to zero.
//!
//! The sun: the paper attenuates a tabulated extraterrestrial solar spectrum by Rayleigh,
//! aerosol, ozone, mixed-gas and water-vapour transmittances. Tandem keeps the first two in the
//! paper's form, `τ_R(λ) = exp(−0.008735 λ^−4.08 m)` and `τ_a(λ) = exp(−β λ^−α m)` with
//! `α = 1.3`, `β = 0.04608 T − 0.04586` (λ in µm, `m` the relative optical mass), and leaves out
//! the absorption bands of ozone, gases and water (a few per cent of the visible light); the
//! extraterrestrial spectrum is a 5778 K black body scaled to the luminous solar constant,
//! 133.8 klx (Darula, Kittler and Gueymard 2005, "Reference luminous solar constant and solar
//! luminance for illuminance calculations"). Spectra are integrated against the CIE 1931
//! observer in the multi-lobe fit of Wyman, Sloan and Shirley (2013), from 380 to 780 nm in
//! 5 nm steps.

use std::f64::consts::PI;

/// The range of turbidity the paper's fits cover (and Tandem accepts).
pub const TURBIDITY_RANGE: std::ops::RangeInclusive<f64> = 1.7..=10.0;

/// Angular diameter of the sun seen from the earth, degrees.
pub const SUN_DIAMETER_DEGREES: f64 = 0.53;

/// Illuminance of the sun outside the atmosphere at normal incidence, lux (Darula et al. 2005).
pub const LUMINOUS_SOLAR_CONSTANT: f64 = 133_800.0;

/// The five Perez coefficients `A … E` of one quantity.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Perez([f64; 5]);

impl Perez {
    /// `F(θ, γ) = (1 + A e^{B / cos θ}) (1 + C e^{D γ} + E cos² γ)`; `cos_theta > 0`.
    #[inline]
    fn f(&self, cos_theta: f64, gamma: f64) -> f64 {
        let [a, b, c, d, e] = self.0;
        let cos_gamma = gamma.cos();
        (1.0 + a * (b / cos_theta).exp())
            * (1.0 + c * (d * gamma).exp() + e * cos_gamma * cos_gamma)
    }
}

/// The sky of one turbidity and sun position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreethamSky {
    /// Perez coefficients of `Y`, `x`, `y`.
    perez: [Perez; 3],
    /// Zenith values of `Y` (cd/m²), `x`, `y`, each divided by its `F(0, θ_s)`.
    zenith_over_f0: [f64; 3],
    /// Zenith values `Y`, `x`, `y`.
    zenith: [f64; 3],
    /// Zenith angle of the sun the model is evaluated with, radians (at most π/2).
    pub sun_theta: f64,
    /// Turbidity.
    pub turbidity: f64,
}

impl PreethamSky {
    /// The sky for turbidity `t` (within [`TURBIDITY_RANGE`]) and the sun at zenith angle
    /// `sun_theta` (radians). The paper's formulas hold for a sun above the horizon; a sun
    /// below it gives the sky of the sun on the horizon. `None` for a turbidity out of range or
    /// a non-finite angle.
    pub fn new(t: f64, sun_theta: f64) -> Option<PreethamSky> {
        if !TURBIDITY_RANGE.contains(&t) || !sun_theta.is_finite() {
            return None;
        }
        let ts = sun_theta.clamp(0.0, 0.5 * PI);
        let perez = [
            Perez([
                0.1787 * t - 1.4630,
                -0.3554 * t + 0.4275,
                -0.0227 * t + 5.3251,
                0.1206 * t - 2.5771,
                -0.0670 * t + 0.3703,
            ]),
            Perez([
                -0.0193 * t - 0.2592,
                -0.0665 * t + 0.0008,
                -0.0004 * t + 0.2125,
                -0.0641 * t - 0.8989,
                -0.0033 * t + 0.0452,
            ]),
            Perez([
                -0.0167 * t - 0.2608,
                -0.0950 * t + 0.0092,
                -0.0079 * t + 0.2102,
                -0.0441 * t - 1.6537,
                -0.0109 * t + 0.0529,
            ]),
        ];
        // Zenith luminance, kcd/m² in the paper.
        let chi = (4.0 / 9.0 - t / 120.0) * (PI - 2.0 * ts);
        let y_z = 1000.0 * ((4.0453 * t - 4.9710) * chi.tan() - 0.2155 * t + 2.4192);
        // Zenith chromaticity: [T² T 1] M [θ³ θ² θ 1]ᵀ.
        const MX: [[f64; 4]; 3] = [
            [0.00166, -0.00375, 0.00209, 0.0],
            [-0.02903, 0.06377, -0.03202, 0.00394],
            [0.11693, -0.21196, 0.06052, 0.25886],
        ];
        const MY: [[f64; 4]; 3] = [
            [0.00275, -0.00610, 0.00317, 0.0],
            [-0.04214, 0.08970, -0.04153, 0.00516],
            [0.15346, -0.26756, 0.06670, 0.26688],
        ];
        let tt = [t * t, t, 1.0];
        let th = [ts * ts * ts, ts * ts, ts, 1.0];
        let chroma = |m: &[[f64; 4]; 3]| -> f64 {
            (0..3)
                .map(|i| tt[i] * (0..4).map(|j| m[i][j] * th[j]).sum::<f64>())
                .sum()
        };
        let zenith = [y_z, chroma(&MX), chroma(&MY)];
        let mut zenith_over_f0 = [0.0; 3];
        for k in 0..3 {
            zenith_over_f0[k] = zenith[k] / perez[k].f(1.0, ts);
        }
        let sky = PreethamSky {
            perez,
            zenith_over_f0,
            zenith,
            sun_theta: ts,
            turbidity: t,
        };
        sky.zenith
            .iter()
            .all(|v| v.is_finite() && *v > 0.0)
            .then_some(sky)
    }

    /// The zenith's `x`, `y`, `Y` (cd/m²).
    pub fn zenith_xyy(&self) -> [f64; 3] {
        [self.zenith[1], self.zenith[2], self.zenith[0]]
    }

    /// `x`, `y`, `Y` (cd/m²) of the sky seen in a direction of zenith cosine `cos_theta` at
    /// angle `gamma` (radians) from the sun; `None` at and below the horizon, where the model
    /// gives no sky.
    #[inline]
    pub fn xyy(&self, cos_theta: f64, gamma: f64) -> Option<[f64; 3]> {
        if !(cos_theta > 0.0) {
            return None;
        }
        let v = |k: usize| self.zenith_over_f0[k] * self.perez[k].f(cos_theta, gamma);
        Some([v(1), v(2), v(0).max(0.0)])
    }

    /// `x`, `y`, `Y` (cd/m²) of the sky seen at `elevation` above the horizon and `azimuth`
    /// from the sun (radians, the sun at the elevation the model uses); `None` at and below the
    /// horizon.
    pub fn xyy_at(&self, elevation: f64, azimuth: f64) -> Option<[f64; 3]> {
        let (se, ce) = elevation.sin_cos();
        let (ss, cs) = (0.5 * PI - self.sun_theta).sin_cos();
        let cos_gamma = (se * ss + ce * cs * azimuth.cos()).clamp(-1.0, 1.0);
        self.xyy(se, cos_gamma.acos())
    }

    /// Linear Rec. 709 RGB of the sky (luminance in cd/m²), zero below the horizon.
    #[inline]
    pub fn rgb(&self, cos_theta: f64, gamma: f64) -> [f64; 3] {
        self.xyy(cos_theta, gamma).map_or([0.0; 3], xyy_to_rgb)
    }
}

/// Linear Rec. 709 RGB (D65) of CIE `x, y, Y`, channels outside the gamut clamped to zero.
pub fn xyy_to_rgb([x, y, lum]: [f64; 3]) -> [f64; 3] {
    if !(y > 0.0) || !(lum > 0.0) {
        return [0.0; 3];
    }
    xyz_to_rgb([x * lum / y, lum, (1.0 - x - y) * lum / y])
}

/// Linear Rec. 709 RGB (D65) of CIE XYZ, channels outside the gamut clamped to zero.
pub fn xyz_to_rgb([x, y, z]: [f64; 3]) -> [f64; 3] {
    let r = 3.240_454_2 * x - 1.537_138_5 * y - 0.498_531_4 * z;
    let g = -0.969_266_0 * x + 1.876_010_8 * y + 0.041_556_0 * z;
    let b = 0.055_643_4 * x - 0.204_025_9 * y + 1.057_225_2 * z;
    [r.max(0.0), g.max(0.0), b.max(0.0)]
}

/// The CIE 1931 colour-matching functions at `lambda` nm, in the multi-lobe fit of Wyman,
/// Sloan and Shirley (2013).
pub fn cie_xyz(lambda: f64) -> [f64; 3] {
    let g = |mu: f64, s1: f64, s2: f64| {
        let s = if lambda < mu { s1 } else { s2 };
        let t = (lambda - mu) / s;
        (-0.5 * t * t).exp()
    };
    [
        1.056 * g(599.8, 37.9, 31.0) + 0.362 * g(442.0, 16.0, 26.7) - 0.065 * g(501.1, 20.4, 26.2),
        0.821 * g(568.8, 46.9, 40.5) + 0.286 * g(530.9, 16.3, 31.1),
        1.217 * g(437.0, 11.8, 36.0) + 0.681 * g(459.0, 26.0, 13.8),
    ]
}

/// Spectral radiance of a black body at `kelvin`, `lambda` nm (W·m⁻²·sr⁻¹·m⁻¹).
fn planck(lambda: f64, kelvin: f64) -> f64 {
    const H: f64 = 6.626_070_15e-34;
    const C: f64 = 2.997_924_58e8;
    const K: f64 = 1.380_649e-23;
    let l = lambda * 1e-9;
    2.0 * H * C * C / (l.powi(5) * ((H * C / (l * K * kelvin)).exp_m1()))
}

/// Solid angle of a disk of angular diameter `diameter` radians (robust for tiny disks).
pub fn disk_solid_angle(diameter: f64) -> f64 {
    let s = (0.25 * diameter).sin();
    4.0 * PI * s * s
}

/// The sun's disk seen through the atmosphere of turbidity `t` at elevation `elevation`
/// (radians; below zero it is taken as zero, the model's end): CIE XYZ of its radiance with
/// `Y` in cd/m², for the real disk (0.53°). A disk of another size with the same illuminance
/// has this radiance times `disk_solid_angle(0.53°) / disk_solid_angle(size)`.
pub fn sun_xyz(t: f64, elevation: f64) -> [f64; 3] {
    let zenith_deg = 90.0 - elevation.clamp(0.0, 0.5 * PI).to_degrees();
    // Relative optical mass (Kasten and Young, as in the paper).
    let m = 1.0 / (zenith_deg.to_radians().cos() + 0.15 * (93.885 - zenith_deg).powf(-1.253));
    let beta = 0.046_083_658_22 * t - 0.045_860_259_28;
    let (mut xyz, mut y0) = ([0.0f64; 3], 0.0f64);
    for i in 0..=80 {
        let lambda = 380.0 + 5.0 * i as f64;
        let um = lambda / 1000.0;
        let tau = (-0.008735 * um.powf(-4.08) * m - beta * um.powf(-1.3) * m).exp();
        let b = planck(lambda, 5778.0);
        let cmf = cie_xyz(lambda);
        for k in 0..3 {
            xyz[k] += b * cmf[k] * tau;
        }
        y0 += b * cmf[1];
    }
    // Scale: outside the atmosphere the disk's luminance is the luminous solar constant over
    // its solid angle.
    let l0 = LUMINOUS_SOLAR_CONSTANT / disk_solid_angle(SUN_DIAMETER_DEGREES.to_radians());
    xyz.map(|v| v * l0 / y0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sun_outside_the_atmosphere_has_the_solar_constant_and_reddens_at_the_horizon() {
        let omega = disk_solid_angle(SUN_DIAMETER_DEGREES.to_radians());
        // A clear sky's zenith sun: about 1.6e9 cd/m² (the textbook figure), 12 % below the
        // extraterrestrial value; near the horizon far dimmer and redder.
        let high = sun_xyz(2.0, 0.5 * PI);
        assert!((1.5e9..1.7e9).contains(&high[1]), "{high:?}");
        assert!(high[1] < LUMINOUS_SOLAR_CONSTANT / omega);
        let low = sun_xyz(2.0, 5f64.to_radians());
        let chroma = |c: [f64; 3]| c[0] / (c[0] + c[1] + c[2]);
        assert!(low[1] < 0.5 * high[1] && chroma(low) > chroma(high) + 0.05);
        // Haze dims it.
        assert!(sun_xyz(10.0, 0.5 * PI)[1] < 0.6 * high[1]);
        // Below the horizon: the horizon's value, finite.
        assert_eq!(sun_xyz(3.0, -0.1), sun_xyz(3.0, 0.0));
        assert!(sun_xyz(10.0, 0.0)
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0));
    }

    #[test]
    fn rgb_of_the_sky_keeps_its_luminance() {
        let sky = PreethamSky::new(3.0, 1.0).unwrap();
        let [x, y, lum] = sky.xyy(0.5, 0.7).unwrap();
        let rgb = xyy_to_rgb([x, y, lum]);
        let l = 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2];
        assert!((l / lum - 1.0).abs() < 1e-4, "{l} vs {lum}");
        assert!(sky.xyy(0.0, 0.7).is_none() && sky.xyy(-0.2, 0.7).is_none());
        assert!(PreethamSky::new(1.0, 0.5).is_none() && PreethamSky::new(3.0, f64::NAN).is_none());
    }
}
