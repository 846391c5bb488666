//! The Preetham sun and sky as one light at infinity, sampled together.
//!
//! The sky's radiance is evaluated from the model ([`super::preetham`]) in every direction
//! above the horizon (none below: the ground is the scene's geometry); the sun is a disk of
//! constant radiance (no limb darkening) around the sun's direction, added to the sky. Both are
//! sampled by one light so that the choice between the sun's tiny solid angle and the sky's large
//! one is made per shading point, with one density for both (the mixture), which MIS against
//! BSDF sampling then sees:
//!
//! - the **sky** by a piecewise-constant density over a latitude–longitude grid of the upper
//!   hemisphere (256 × 64 texels, by the luminance at each texel's centre times the row's mean
//!   `sin θ`); the radiance stays analytic, the density is positive wherever it is;
//! - the **sun** uniformly over its cone (density `1 / 2π(1 − cos α)`);
//! - the **choice** with probability `q` for the sun, by [`SunSkySampling`]: `Power`, the
//!   sun's share of the light's power (the same everywhere), or `Contribution` (the default,
//!   chosen by measurement, `docs/performance.md`), the sun's share of an estimate of what each
//!   would give a two-sided diffuse receiver with the shading point's normal,
//!   `E_sun = L_sun Ω |n·s|` against the sky's `∫ L |n·ω| dω` from its projection onto
//!   spherical harmonics up to order 2 (Ramamoorthi and Hanrahan 2001), kept within
//!   `[0.05, 0.95]` so that neither is ever left out. Emitted rays (light paths) choose by power.
//!
//! Coordinates: the light's frame ([`SkyFrame`]) has `y` along the scene's `up`; the sun's
//! azimuth is measured about `up` from `−z` towards `+x`, as an environment map's columns are.

use glam::{DVec3, Vec2, Vec3};
use std::f32::consts::PI;
use std::sync::Arc;

use super::orientation::SkyFrame;
use super::preetham::{disk_solid_angle, sun_xyz, xyz_to_rgb, PreethamSky, SUN_DIAMETER_DEGREES};
use super::{luminance, EmittedRay, LightContext, LightPoint, LightSample, SceneBounds};
use crate::sampling::{Frame, PiecewiseConstant2D};

/// Columns and rows of the sky's sampling grid (rows over the upper hemisphere).
const GRID: (usize, usize) = (256, 64);

/// The smallest and largest probability of choosing the sun by contribution.
const MIN_SHARE: f32 = 0.05;

/// How [`SunSky`] chooses between the sun and the sky when it samples a direction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum SunSkySampling {
    /// By each one's share of the power (the same at every shading point).
    Power,
    /// By an estimate of each one's contribution at the shading point (its normal).
    #[default]
    Contribution,
}

impl SunSkySampling {
    /// The scene file's name.
    pub fn name(self) -> &'static str {
        match self {
            SunSkySampling::Power => "power",
            SunSkySampling::Contribution => "contribution",
        }
    }

    /// From the scene file's name.
    pub fn from_name(name: &str) -> Option<SunSkySampling> {
        match name {
            "power" => Some(SunSkySampling::Power),
            "contribution" => Some(SunSkySampling::Contribution),
            _ => None,
        }
    }
}

/// What a scene gives the sun and sky.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SunSkySettings {
    /// Atmospheric turbidity (1.7 to 10: clear to hazy).
    pub turbidity: f32,
    /// The sun's elevation above the horizon, degrees (below it: the sky of a sun on the horizon,
    /// no sun disk).
    pub sun_elevation: f32,
    /// The sun's azimuth about `up`, degrees from `−z` towards `+x`.
    pub sun_azimuth: f32,
    /// The zenith direction.
    pub up: Vec3,
    /// Multiplier on the model's units (cd/m²).
    pub intensity: f32,
    /// Whether the sun's disk is there (the sky alone otherwise).
    pub sun: bool,
    /// The sun disk's angular diameter, degrees (0.53 for the real sun); a larger sun keeps the
    /// real sun's illuminance.
    pub sun_diameter: f32,
    /// How the sun and the sky share the light samples.
    pub sampling: SunSkySampling,
}

impl Default for SunSkySettings {
    fn default() -> Self {
        SunSkySettings {
            turbidity: 3.0,
            sun_elevation: 45.0,
            sun_azimuth: 0.0,
            up: Vec3::Y,
            intensity: 1.0,
            sun: true,
            sun_diameter: SUN_DIAMETER_DEGREES as f32,
            sampling: SunSkySampling::Contribution,
        }
    }
}

/// The sun's disk.
#[derive(Clone, Copy, Debug)]
struct SunDisk {
    /// Unit direction towards the sun's centre, and a frame around it.
    frame: Frame,
    /// `1 − cos α` and `sin² α` of the disk's angular radius α.
    one_minus_cos: f32,
    sin2: f32,
    /// Radiance (RGB, times the intensity).
    radiance: Vec3,
    /// `luminance(radiance) · Ω`: the irradiance at normal incidence, luminance units.
    irradiance: f32,
    /// Density of its directions, `1 / Ω`.
    pdf: f32,
}

impl SunDisk {
    #[inline]
    fn contains(&self, w: Vec3) -> bool {
        let s = self.frame.n;
        w.dot(s) > 0.0 && w.cross(s).length_squared() <= self.sin2
    }

    /// A direction uniform over the disk, one that [`SunDisk::contains`] holds.
    ///
    /// An f32 unit vector resolves angles near the axis only to ~1e-7 rad, ~1e-3 of the radius
    /// of a 0.01° disk: a draw near the rim can round to just outside it (where `pdf_sun` and
    /// `radiance_along` say 0). Such a draw is pulled in towards the axis (by 1/1024 of its
    /// offset, then 1/64, 1/2, and at last onto the axis itself, which the disk always holds):
    /// every direction returned lies in the disk by the very test that reads it, and only the
    /// draws within rounding of the rim move, by at most rounding.
    #[inline]
    fn sample(&self, u: Vec2) -> Vec3 {
        let a = u.x * self.one_minus_cos;
        let cos = 1.0 - a;
        let sin = (a * (2.0 - a)).max(0.0).sqrt();
        let (sp, cp) = (2.0 * PI * u.y).sin_cos();
        for f in [1.0, 1.0 - 1.0 / 1024.0, 1.0 - 1.0 / 64.0, 0.5] {
            let s = f * sin;
            let w = self
                .frame
                .to_world(Vec3::new(s * cp, s * sp, cos))
                .normalize();
            if self.contains(w) {
                return w;
            }
        }
        self.frame.n
    }
}

/// The Preetham sun and sky (see the module documentation).
#[derive(Clone, Debug)]
pub struct SunSky {
    sky: PreethamSky,
    frame: SkyFrame,
    /// Unit direction towards the sun, double precision.
    sun_dir: DVec3,
    /// The sun the sky is evaluated for (its `γ` is measured from it): the sun's direction,
    /// raised to the horizon when it lies below.
    sky_sun: DVec3,
    sun: Option<SunDisk>,
    intensity: f32,
    /// Over the sky's grid, by luminance × `sin θ`.
    distribution: Arc<PiecewiseConstant2D>,
    /// `∫ luminance(L_sky) dω`.
    sky_integral: f32,
    /// The sky's luminance projected on the even real spherical harmonics (orders 0 and 2), as
    /// `∫ L |n·ω| dω` needs them: `[c₀, c₂₋₂, c₂₋₁, c₂₀, c₂₁, c₂₂]` in the light's frame, with the
    /// convolution's factors folded in.
    sh: [f32; 6],
    sampling: SunSkySampling,
    settings: SunSkySettings,
    /// The sphere bounding the scene ([`SunSky::preprocess`]).
    pub bounds: SceneBounds,
}

/// The even real spherical harmonics (orders 0 and 2) of unit direction `d`, in the order of
/// [`SunSky::sh`].
#[inline]
fn even_sh(d: Vec3) -> [f32; 6] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        0.282_095,
        1.092_548 * x * y,
        1.092_548 * y * z,
        0.315_392 * (3.0 * z * z - 1.0),
        1.092_548 * x * z,
        0.546_274 * (x * x - y * y),
    ]
}

impl SunSky {
    /// The sun and sky of `settings`; an error names the setting that is out of range.
    pub fn new(settings: &SunSkySettings) -> Result<SunSky, String> {
        let s = settings;
        if !(super::preetham::TURBIDITY_RANGE.contains(&(s.turbidity as f64))) {
            return Err(format!(
                "turbidity = {} is outside the model's range, 1.7 to 10",
                s.turbidity
            ));
        }
        if !(s.sun_elevation.is_finite() && (-90.0..=90.0).contains(&s.sun_elevation)) {
            return Err(format!(
                "sun_elevation = {} must be within -90 to 90 degrees",
                s.sun_elevation
            ));
        }
        if !s.sun_azimuth.is_finite() {
            return Err(format!("sun_azimuth = {} must be finite", s.sun_azimuth));
        }
        if !(s.intensity.is_finite() && s.intensity > 0.0) {
            return Err(format!(
                "intensity = {} must be finite and positive",
                s.intensity
            ));
        }
        if !(s.sun_diameter.is_finite() && (0.01..=30.0).contains(&s.sun_diameter)) {
            return Err(format!(
                "sun_diameter = {} must be within 0.01 to 30 degrees (sun = false leaves the sun \
                 out)",
                s.sun_diameter
            ));
        }
        let frame = SkyFrame::new(s.up, 0.0)
            .ok_or_else(|| format!("up = {:?} must be a finite non-zero vector", s.up))?;
        let elevation = (s.sun_elevation as f64).to_radians();
        let sky = PreethamSky::new(s.turbidity as f64, 0.5 * std::f64::consts::PI - elevation)
            .ok_or_else(|| format!("turbidity = {}: the model has no sky", s.turbidity))?;
        let sun_world = frame.direction(s.sun_elevation.to_radians(), s.sun_azimuth.to_radians());
        let sun_dir = sun_world.as_dvec3().normalize();
        let sky_sun = frame
            .direction(
                s.sun_elevation.max(0.0).to_radians(),
                s.sun_azimuth.to_radians(),
            )
            .as_dvec3()
            .normalize();

        // The sun's disk, unless it lies wholly below the horizon.
        let radius = 0.5 * (s.sun_diameter as f64).to_radians();
        let sun = (s.sun && elevation > -radius).then(|| {
            let omega = disk_solid_angle(2.0 * radius);
            let real = disk_solid_angle(SUN_DIAMETER_DEGREES.to_radians());
            let xyz = sun_xyz(s.turbidity as f64, elevation).map(|v| v * real / omega);
            let rgb = xyz_to_rgb(xyz).map(|v| (v * s.intensity as f64) as f32);
            let radiance = Vec3::from_array(rgb);
            let half = (0.5 * radius).sin();
            SunDisk {
                frame: Frame::from_normal(sun_world),
                one_minus_cos: (2.0 * half * half) as f32,
                sin2: (radius.sin() * radius.sin()) as f32,
                radiance,
                irradiance: luminance(radiance) * omega as f32,
                pdf: (1.0 / omega) as f32,
            }
        });
        // A sun attenuated to nothing (on the horizon of the haziest sky) is left out.
        let sun = sun.filter(|s| s.irradiance > 0.0 && s.radiance.is_finite());

        let mut light = SunSky {
            sky,
            frame,
            sun_dir,
            sky_sun,
            sun,
            intensity: s.intensity,
            distribution: Arc::new(PiecewiseConstant2D::new(&[1.0], 1, 1).expect("one cell")),
            sky_integral: 0.0,
            sh: [0.0; 6],
            sampling: s.sampling,
            settings: *s,
            bounds: SceneBounds::UNIT,
        };
        // The sampling grid, the sky's integral and its harmonics, from the texels' centres.
        let (w, h) = GRID;
        let mut weights = Vec::with_capacity(w * h);
        let (mut integral, mut sh) = (0.0f64, [0.0f64; 6]);
        for y in 0..h {
            let (t0, t1) = (
                0.5 * std::f64::consts::PI * y as f64 / h as f64,
                0.5 * std::f64::consts::PI * (y + 1) as f64 / h as f64,
            );
            let band = t0.cos() - t1.cos();
            let mean_sin = band / (t1 - t0);
            let texel_omega = band * 2.0 * std::f64::consts::PI / w as f64;
            for x in 0..w {
                let uv = Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
                let dir = light.grid_direction(uv).0;
                let l = luminance(light.sky_radiance(dir)) as f64;
                weights.push((l * mean_sin) as f32);
                integral += l * texel_omega;
                let local = light.frame.local(dir);
                for (c, y_lm) in sh.iter_mut().zip(even_sh(local)) {
                    *c += l * texel_omega * y_lm as f64;
                }
            }
        }
        // Every texel above the horizon keeps a density (the radiance is positive there).
        let mean = weights.iter().map(|&v| v as f64).sum::<f64>() / weights.len() as f64;
        let floor = (1e-4 * mean) as f32;
        for v in &mut weights {
            if !(*v >= floor) {
                *v = floor;
            }
        }
        light.distribution = Arc::new(
            PiecewiseConstant2D::new(&weights, w, h)
                .ok_or_else(|| "the sky has no light".to_string())?,
        );
        light.sky_integral = integral as f32;
        // ∫ L |n·ω| dω = 2 Σ_even Â_l L_lm Y_lm(n), Â₀ = π, Â₂ = π/4.
        light.sh = [
            (2.0 * std::f64::consts::PI * sh[0]) as f32,
            (0.5 * std::f64::consts::PI * sh[1]) as f32,
            (0.5 * std::f64::consts::PI * sh[2]) as f32,
            (0.5 * std::f64::consts::PI * sh[3]) as f32,
            (0.5 * std::f64::consts::PI * sh[4]) as f32,
            (0.5 * std::f64::consts::PI * sh[5]) as f32,
        ];
        Ok(light)
    }

    /// The settings it was made from.
    pub fn settings(&self) -> SunSkySettings {
        self.settings
    }

    /// Receives the bounding sphere of the scene.
    pub fn preprocess(&mut self, bounds: SceneBounds) {
        self.bounds = bounds;
    }

    /// The underlying sky model.
    pub fn model(&self) -> &PreethamSky {
        &self.sky
    }

    /// Unit direction towards the sun.
    pub fn sun_direction(&self) -> Vec3 {
        self.sun_dir.as_vec3()
    }

    /// Whether the sun's disk is part of the light.
    pub fn has_sun(&self) -> bool {
        self.sun.is_some()
    }

    /// The sun disk's radiance (zero without it).
    pub fn sun_radiance(&self) -> Vec3 {
        self.sun.map_or(Vec3::ZERO, |s| s.radiance)
    }

    /// The sky alone seen looking along `dir` (unit): zero at and below the horizon.
    #[inline]
    pub fn sky_radiance(&self, dir: Vec3) -> Vec3 {
        let cos_theta = self.frame.local(dir).y as f64;
        if !(cos_theta > 0.0) {
            return Vec3::ZERO;
        }
        let gamma = dir.as_dvec3().dot(self.sky_sun).clamp(-1.0, 1.0).acos();
        let rgb = self.sky.rgb(cos_theta, gamma);
        Vec3::from_array(rgb.map(|v| (v * self.intensity as f64) as f32))
    }

    /// Radiance arriving from direction `-dir`, seen looking along `dir` (unit): the sky, plus
    /// the sun inside its disk; nothing below the horizon.
    #[inline]
    pub fn radiance_along(&self, dir: Vec3) -> Vec3 {
        if !(self.frame.local(dir).y > 0.0) {
            return Vec3::ZERO;
        }
        let mut l = self.sky_radiance(dir);
        if let Some(sun) = &self.sun {
            if sun.contains(dir) {
                l += sun.radiance;
            }
        }
        l
    }

    /// Direction of the grid point `uv`, and `sin θ`.
    #[inline]
    fn grid_direction(&self, uv: Vec2) -> (Vec3, f32) {
        self.frame.polar(uv.y * 0.5 * PI, (uv.x - 0.5) * 2.0 * PI)
    }

    /// Density per unit solid angle of the sky's sampling grid at `dir`.
    #[inline]
    fn pdf_sky(&self, dir: Vec3) -> f32 {
        let d = self.frame.local(dir);
        if !(d.y > 0.0) {
            return 0.0;
        }
        let cos_theta = d.y.min(1.0);
        let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
        if !(sin_theta > 0.0) {
            return 0.0;
        }
        let theta = cos_theta.acos();
        let u = 0.5 + d.x.atan2(-d.z) * (0.5 / PI);
        let u = if u >= 1.0 { u - 1.0 } else { u.max(0.0) };
        let v = (theta * (2.0 / PI)).min(1.0);
        // dω = sin θ dθ dφ = π² sin θ du dv.
        self.distribution.pdf(Vec2::new(u, v)) / (PI * PI * sin_theta)
    }

    /// A direction uniform over the sun's cone from `u` (`None` without the sun).
    #[inline]
    pub fn sample_sun(&self, u: Vec2) -> Option<Vec3> {
        Some(self.sun.as_ref()?.sample(u))
    }

    /// Density per unit solid angle of the sun's cone at `dir` (of [`SunSky::sample_sun`]).
    #[inline]
    pub fn pdf_sun(&self, dir: Vec3) -> f32 {
        match &self.sun {
            Some(s) if s.contains(dir) => s.pdf,
            _ => 0.0,
        }
    }

    /// The probability of sampling the sun rather than the sky at the receiver of `ctx`
    /// (`None`: by power).
    #[inline]
    pub fn sun_share(&self, ctx: Option<&LightContext>) -> f32 {
        let Some(sun) = &self.sun else {
            return 0.0;
        };
        let by_power = sun.irradiance / (sun.irradiance + self.sky_integral);
        let n = match (self.sampling, ctx) {
            (SunSkySampling::Contribution, Some(c)) if c.n != Vec3::ZERO => c.n,
            _ => return by_power,
        };
        let e_sun = sun.irradiance * n.dot(sun.frame.n).abs();
        let y = even_sh(self.frame.local(n));
        let e_sky = self
            .sh
            .iter()
            .zip(y)
            .map(|(c, y)| c * y)
            .sum::<f32>()
            .max(0.0);
        let q = e_sun / (e_sun + e_sky);
        if q.is_finite() {
            q.clamp(MIN_SHARE, 1.0 - MIN_SHARE)
        } else {
            by_power
        }
    }

    /// Density per unit solid angle with which [`SunSky::sample_li`] chooses `wi` at the
    /// receiver of `ctx`.
    #[inline]
    pub fn pdf_li(&self, ctx: Option<&LightContext>, wi: Vec3) -> f32 {
        let q = self.sun_share(ctx);
        let sky = self.pdf_sky(wi);
        if q > 0.0 {
            q * self.pdf_sun(wi) + (1.0 - q) * sky
        } else {
            sky
        }
    }

    /// A direction with share `q` for the sun, from `u`, and its mixture density.
    #[inline]
    fn sample_direction(&self, q: f32, u: Vec2) -> Option<(Vec3, f32)> {
        let wi = match &self.sun {
            Some(sun) if u.x < q => sun.sample(Vec2::new(u.x / q, u.y)),
            _ => {
                let ux = if q > 0.0 {
                    ((u.x - q) / (1.0 - q)).clamp(0.0, 1.0 - f32::EPSILON / 2.0)
                } else {
                    u.x
                };
                let (uv, _) = self.distribution.sample(Vec2::new(ux, u.y));
                self.grid_direction(uv).0
            }
        };
        let pdf = q * self.pdf_sun(wi) + (1.0 - q) * self.pdf_sky(wi);
        (pdf > 0.0 && pdf.is_finite()).then_some((wi, pdf))
    }

    /// A direction towards the sun or the sky (see the module documentation), with `u`;
    /// `None` where the direction carries no light (below the horizon).
    #[inline]
    pub fn sample_li(&self, ctx: &LightContext, u: Vec2) -> Option<LightSample> {
        let q = self.sun_share(Some(ctx));
        let (wi, pdf) = self.sample_direction(q, u)?;
        let radiance = self.radiance_along(wi);
        (radiance != Vec3::ZERO).then_some(LightSample {
            wi,
            radiance,
            pdf_solid_angle: pdf,
            point: LightPoint::Infinite,
        })
    }

    /// An emitted ray: a direction towards the sun or the sky chosen by power from `u_dir`, an
    /// origin uniform on the disk of the scene's bounding radius perpendicular to it, from
    /// `u_pos`.
    #[inline]
    pub fn sample_le(&self, u_pos: Vec2, u_dir: Vec2) -> Option<EmittedRay> {
        let (w, pdf) = self.sample_direction(self.sun_share(None), u_dir)?;
        let radiance = self.radiance_along(w);
        (radiance != Vec3::ZERO).then(|| self.bounds.emitted_from_infinity(w, u_pos, radiance, pdf))
    }

    /// The densities of [`SunSky::sample_le`] for a ray travelling along `dir`.
    #[inline]
    pub fn pdf_le(&self, dir: Vec3) -> (f32, f32) {
        (self.bounds.disk_density(), self.pdf_li(None, -dir))
    }

    /// The brightest radiance it sends, per channel: the sun's, or the sky's largest over a
    /// grid of directions and the sun's own (the circumsolar peak).
    pub fn peak_radiance(&self) -> Vec3 {
        let (w, h) = (64, 32);
        let mut peak = self.sky_radiance(self.sun_direction());
        for y in 0..h {
            for x in 0..w {
                let uv = Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
                peak = peak.max(self.sky_radiance(self.grid_direction(uv).0));
            }
        }
        peak + self.sun_radiance()
    }

    /// The light baked into a latitude–longitude image of `width` × `width / 2` texels, row
    /// by row from the top, in the layout of [`super::EnvironmentMap`] with the same `up` and no
    /// rotation (so that `[environment] type = "map"` with that `up` shows the same sky): each
    /// texel the mean radiance over it, the sky from 2 × 2 points, the sun's disk by its covered
    /// fraction (32 × 32 points) in the texels near it.
    pub fn bake(&self, width: usize) -> Vec<Vec3> {
        let (w, h) = (width.max(2), (width / 2).max(1));
        let texel = |x: f32, y: f32| -> Vec3 {
            let (theta, phi) = (y / h as f32 * PI, (x / w as f32 - 0.5) * 2.0 * PI);
            self.frame.polar(theta, phi).0
        };
        // A texel's angular size bounds how far from the sun its points can lie.
        let reach = self.sun.map(|s| {
            let radius = s.sin2.sqrt().asin();
            (radius + 2.0 * PI / w as f32 * 2.0).cos()
        });
        let mut image = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let mut sky = Vec3::ZERO;
                for (dx, dy) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                    sky += self.sky_radiance(texel(x as f32 + dx, y as f32 + dy));
                }
                let mut l = 0.25 * sky;
                if let (Some(sun), Some(reach)) = (&self.sun, reach) {
                    let centre = texel(x as f32 + 0.5, y as f32 + 0.5);
                    if centre.dot(sun.frame.n) >= reach {
                        let n = 32;
                        let mut covered = 0u32;
                        for j in 0..n {
                            for i in 0..n {
                                let d = texel(
                                    x as f32 + (i as f32 + 0.5) / n as f32,
                                    y as f32 + (j as f32 + 0.5) / n as f32,
                                );
                                if sun.contains(d) && self.frame.local(d).y > 0.0 {
                                    covered += 1;
                                }
                            }
                        }
                        l += sun.radiance * (covered as f32 / (n * n) as f32);
                    }
                }
                image.push(l);
            }
        }
        image
    }

    /// Power entering the scene's bounding sphere, in luminance units:
    /// `π r² (∫ luminance(L_sky) dω + luminance(L_sun) Ω)`.
    pub fn power(&self) -> f32 {
        let r = self.bounds.radius;
        let sun = self.sun.map_or(0.0, |s| s.irradiance);
        PI * r * r * (self.sky_integral + sun)
    }
}
