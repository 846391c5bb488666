//! The light interface: sampled densities agree with the stated ones, and each density
//! integrates to one over its domain (estimated against closed forms).

use super::*;
use crate::sampling::uniform_sphere;
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// Low-discrepancy-enough numbers for the estimates (a 2D lattice of `n` points).
fn lattice(n: u32) -> impl Iterator<Item = Vec2> {
    let g = 0.618_034_f64;
    (0..n).map(move |i| {
        let x = (i as f64 + 0.5) / n as f64;
        let y = (i as f64 * g).fract();
        Vec2::new(x as f32, y as f32)
    })
}

fn context(p: Vec3) -> LightContext {
    LightContext {
        p,
        p_error: Vec3::ZERO,
        n: Vec3::Y,
        ng: Vec3::Y,
    }
}

/// The solid angle a triangle subtends at `o` (Van Oosterom and Strackee 1983).
fn solid_angle(o: Vec3, t: [Vec3; 3]) -> f64 {
    let [a, b, c] = t.map(|v| (v - o).as_dvec3());
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c)).abs();
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * num.atan2(den)
}

fn triangle() -> AreaLight {
    // Facing -y (light leaves downwards).
    AreaLight::new(
        0,
        [
            Vec3::new(-0.5, 2.0, -0.3),
            Vec3::new(0.6, 2.0, -0.5),
            Vec3::new(0.4, 2.0, 0.6),
        ],
        Vec3::new(4.0, 2.0, 1.0),
    )
    .unwrap()
}

#[test]
fn area_light_densities_integrate_to_its_solid_angle() {
    let l = triangle();
    assert!(l.n.y < 0.0, "the test light faces down");
    let ctx = context(Vec3::new(0.2, 0.3, 0.1));
    let n = 200_000;
    let mut sum = 0.0f64;
    for u in lattice(n) {
        let s = l.sample_li(&ctx, u).expect("the receiver sees the light");
        let LightPoint::Surface { p, .. } = s.point else {
            panic!("an area light gives a point")
        };
        let pdf = l.pdf_li(&ctx, p);
        assert!(
            (pdf - s.pdf_solid_angle).abs() <= 1e-5 * pdf,
            "{pdf} vs {}",
            s.pdf_solid_angle
        );
        assert!((s.wi - (p - ctx.p).normalize()).length() < 1e-5);
        assert_eq!(s.radiance, l.radiance);
        sum += 1.0 / s.pdf_solid_angle as f64;
    }
    let omega = solid_angle(ctx.p, l.p);
    let est = sum / n as f64;
    assert!(
        (est - omega).abs() < 2e-3 * omega,
        "E[1/pdf] {est} vs solid angle {omega}"
    );
    // From above, the one-sided light is dark and never sampled.
    let above = context(Vec3::new(0.0, 3.0, 0.0));
    assert!(l.sample_li(&above, Vec2::splat(0.3)).is_none());
    assert_eq!(l.pdf_li(&above, l.p[0] * 0.5 + l.p[1] * 0.5), 0.0);
    assert_eq!(l.radiance_towards(Vec3::Y), Vec3::ZERO);
    assert_eq!(l.radiance_towards(-Vec3::Y), l.radiance);
}

#[test]
fn area_light_emission_carries_its_power() {
    let l = triangle();
    let n = 100_000;
    let mut sum = 0.0f64;
    for (u, v) in lattice(n).zip(lattice(n).map(|u| Vec2::new(u.y, u.x))) {
        let e = l.sample_le(u, v).unwrap();
        let d = e.ray.d();
        let cos = d.dot(e.n);
        assert!(cos > 0.0, "emitted towards the back");
        let (pp, pd) = l.pdf_le(d);
        assert!((pp - e.pdf_position).abs() <= 1e-6 * pp);
        assert!((pd - e.pdf_direction).abs() <= 1e-4 * pd.max(1e-3));
        // The origin is on the triangle's plane, just off it on the emitting side.
        assert!((e.ray.o().y - 2.0).abs() < 1e-5 && e.ray.o().y <= 2.0);
        sum += (luminance(e.radiance) * cos / (e.pdf_position * e.pdf_direction)) as f64;
    }
    let est = sum / n as f64;
    let power = l.power() as f64;
    assert!(
        (est - power).abs() < 1e-3 * power,
        "E[L cos / pdf] {est} vs power {power}"
    );
    assert!((power - (luminance(l.radiance) * l.area * PI) as f64).abs() < 1e-4 * power);
}

#[test]
fn uniform_environment_emits_through_the_scene_sphere() {
    let mut e = UniformEnvironment::new(Vec3::new(0.5, 1.0, 2.0));
    let bounds = SceneBounds {
        centre: Vec3::new(1.0, -2.0, 0.5),
        radius: 3.0,
    };
    e.preprocess(bounds);
    let n = 100_000;
    let mut sum = 0.0f64;
    let mut through = 0u32;
    for (u, v) in lattice(n).zip(lattice(n).map(|u| Vec2::new(u.y, u.x))) {
        let r = e.sample_le(u, v).unwrap();
        let (o, d) = (r.ray.o(), r.ray.d());
        assert!((d.length() - 1.0).abs() < 1e-5);
        // The origin lies outside the bounding sphere, behind it along the ray.
        assert!((o - bounds.centre).length() >= bounds.radius * 0.999);
        let to_centre = bounds.centre - o;
        let closest = (to_centre - d * to_centre.dot(d)).length();
        assert!(
            closest <= bounds.radius * 1.0001,
            "the ray misses the scene sphere"
        );
        if closest < bounds.radius * 0.5 {
            through += 1;
        }
        let (pp, pd) = e.pdf_le(d);
        assert_eq!((pp, pd), (r.pdf_position, r.pdf_direction));
        sum += (luminance(r.radiance) / (r.pdf_position * r.pdf_direction)) as f64;
    }
    // A quarter of the disk's area lies within half its radius.
    let f = through as f64 / n as f64;
    assert!(
        (f - 0.25).abs() < 0.01,
        "{f} of the rays within half the radius"
    );
    let est = sum / n as f64;
    let power = e.power() as f64;
    assert!((est - power).abs() < 1e-3 * power, "{est} vs power {power}");
    // Incident sampling: uniform on the sphere, the stated density everywhere.
    let ctx = context(Vec3::ZERO);
    for u in lattice(1000) {
        let s = e.sample_li(&ctx, u);
        assert_eq!(s.point, LightPoint::Infinite);
        assert_eq!(s.pdf_solid_angle, e.pdf_li(s.wi));
        assert_eq!(s.wi, uniform_sphere(u));
    }
}

#[test]
fn the_set_chooses_by_power_and_its_densities_include_the_choice() {
    let a = triangle();
    let mut b = triangle();
    b.radiance *= 3.0;
    let mut env = UniformEnvironment::new(Vec3::splat(0.01));
    env.preprocess(SceneBounds::UNIT);
    let lights = vec![Light::Area(a), Light::Area(b), Light::Uniform(env)];
    let set = LightSet::from_lights(lights, vec![0, 1, u32::MAX, u32::MAX, u32::MAX, u32::MAX]);
    let total = a.power() + b.power() + env.power();
    for (k, p) in [a.power(), b.power(), env.power()].into_iter().enumerate() {
        assert!((set.pmf(k) - p / total).abs() < 1e-6);
    }
    assert_eq!(set.area_lights().len(), 2);
    assert_eq!(set.infinite_lights().count(), 1);
    let ctx = context(Vec3::new(0.1, 0.5, 0.0));
    let mut seen = [0u32; 3];
    for (i, u) in lattice(3000).enumerate() {
        let uc = (i as f32 + 0.5) / 3000.0;
        let (k, pick) = set.choose(uc).unwrap();
        seen[k] += 1;
        let s = set.sample(&ctx, uc, u).unwrap();
        match s.point {
            LightPoint::Surface { p, .. } => {
                let pdf = set.pdf_area_light(k as u32, &ctx, p);
                assert!((pdf - s.pdf_solid_angle).abs() <= 1e-5 * pdf);
            }
            LightPoint::Infinite => {
                let (le, pdf): (Vec3, f32) = set.escaped(None, s.wi).next().unwrap();
                assert_eq!(le, s.radiance);
                assert!((pdf - pick * UNIFORM_SPHERE_PDF_TEST).abs() < 1e-9);
                assert_eq!(pdf, s.pdf_solid_angle);
            }
        }
    }
    for (k, &n) in seen.iter().enumerate() {
        let want = set.pmf(k) * 3000.0;
        assert!((n as f32 - want).abs() < 3.0, "light {k}: {n} vs {want}");
    }
    // A triangle that is not a light has no density.
    assert_eq!(set.pdf_area_light(5, &ctx, Vec3::ZERO), 0.0);
}

const UNIFORM_SPHERE_PDF_TEST: f32 = 1.0 / (4.0 * PI);

/// A small map with a bright patch, a dim gradient, black texels and a coloured row.
fn test_map(up: Vec3, rotation: f32) -> EnvironmentMap {
    let (w, h) = (16usize, 8usize);
    let texels = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            if (5..7).contains(&x) && y == 2 {
                Vec3::new(40.0, 30.0, 20.0)
            } else if y == 7 {
                Vec3::new(0.0, 0.0, 0.5)
            } else if x == 0 {
                Vec3::ZERO
            } else {
                Vec3::splat(0.1 + 0.05 * x as f32)
            }
        })
        .collect();
    let image = std::sync::Arc::new(crate::texture::Texture::from_linear(w, h, texels).unwrap());
    let mut m = EnvironmentMap::new(image, 2.0, up, rotation).unwrap();
    m.preprocess(SceneBounds {
        centre: Vec3::new(1.0, 2.0, 3.0),
        radius: 2.5,
    });
    m
}

#[test]
fn environment_map_density_integrates_to_one_and_matches_its_samples() {
    for (up, rot) in [
        (Vec3::Y, 0.0),
        (Vec3::new(0.3, 1.0, -0.2).normalize(), 70.0),
    ] {
        let m = test_map(up, rot);
        // ∫ pdf dω over the sphere, by uniform directions.
        let n = 200_000;
        let integral: f64 = lattice(n)
            .map(|u| m.pdf_li(uniform_sphere(u)) as f64 * 4.0 * std::f64::consts::PI)
            .sum::<f64>()
            / n as f64;
        assert!((integral - 1.0).abs() < 1e-2, "∫ pdf dω = {integral}");
        // Samples carry the density and radiance of their direction.
        let ctx = context(Vec3::ZERO);
        for u in lattice(5000) {
            // (The lattice's first point lies on a pole, which has density zero.)
            let Some(s) = m.sample_li(&ctx, u) else {
                assert_eq!(u.y, 0.0);
                continue;
            };
            assert!((s.wi.length() - 1.0).abs() < 1e-5);
            let pdf = m.pdf_li(s.wi);
            assert!(
                (pdf / s.pdf_solid_angle - 1.0).abs() < 2e-3,
                "{pdf} vs {}",
                s.pdf_solid_angle
            );
            assert_eq!(s.radiance, m.radiance_along(s.wi));
            assert!(s.radiance.max_element() > 0.0, "sampled a black texel");
            assert_eq!(s.pdf_solid_angle, pdf);
            let e = m.sample_le(u, u).unwrap();
            let (pa, pd) = m.pdf_le(e.ray.d());
            assert!(
                (pa - e.pdf_position).abs() < 1e-6 && (pd / e.pdf_direction - 1.0).abs() < 2e-3
            );
        }
        // E[L / pdf] over light samples = ∫ L dω, which the power is π r² times.
        let mut est = 0.0f64;
        let k = 100_000;
        for u in lattice(k) {
            if let Some(s) = m.sample_li(&ctx, u) {
                est += (luminance(s.radiance) / s.pdf_solid_angle) as f64;
            }
        }
        let r = 2.5f64;
        let phi = std::f64::consts::PI * r * r * est / k as f64;
        assert!(
            (phi / m.power() as f64 - 1.0).abs() < 1e-2,
            "{phi} vs {}",
            m.power()
        );
    }
}

#[test]
fn environment_map_layout_top_is_up_centre_is_minus_z_and_the_seam_wraps() {
    let m = test_map(Vec3::Y, 0.0);
    // Up: the top row (y = 0), a grey texel: 2 × (0.1 + 0.05 x).
    let top = m.radiance_along(Vec3::new(0.0, 1.0, -1e-4).normalize());
    assert!(top.x > 0.0 && top.x == top.z);
    // Down: the blue bottom row.
    assert_eq!(m.radiance_along(-Vec3::Y), Vec3::new(0.0, 0.0, 1.0));
    // The horizontal centre (u = 0.5, column 8) looks along −z; +x is u = 0.75 (column 12).
    let row = |x: usize| 2.0 * (0.1 + 0.05 * x as f32);
    let horizon = |d: Vec3| m.radiance_along(d.normalize() + Vec3::new(0.0, -0.2, 0.0));
    assert!((horizon(Vec3::NEG_Z).x - row(8)).abs() < 1e-6);
    assert!((horizon(Vec3::X).x - row(12)).abs() < 1e-6);
    // The seam (+z, u = 0 or 1): column 0 (black) on one side, 15 on the other.
    let left = m.radiance_along(Vec3::new(-1e-3, -0.2, 1.0).normalize());
    let right = m.radiance_along(Vec3::new(1e-3, -0.2, 1.0).normalize());
    assert!(left.is_finite() && right.is_finite());
    assert_eq!(left.max(right).x, row(15));
    assert_eq!(left.min(right), Vec3::ZERO);
    // A rotation by 90° about up moves −z to where −x was.
    let turned = test_map(Vec3::Y, 90.0);
    assert_eq!(
        turned.radiance_along(Vec3::new(-1.0, -0.2, 0.0).normalize()),
        horizon(Vec3::NEG_Z)
    );
    // The poles have density zero and finite radiance.
    assert_eq!(m.pdf_li(Vec3::Y), 0.0);
    assert!(m.radiance_along(Vec3::Y).is_finite());
}

#[test]
fn a_constant_environment_map_has_the_power_of_the_uniform_dome() {
    let image = std::sync::Arc::new(
        crate::texture::Texture::from_linear(8, 4, vec![Vec3::splat(0.7); 32]).unwrap(),
    );
    let mut m = EnvironmentMap::new(image, 1.0, Vec3::Y, 0.0).unwrap();
    let mut u = UniformEnvironment::new(Vec3::splat(0.7));
    let b = SceneBounds {
        centre: Vec3::ZERO,
        radius: 3.0,
    };
    m.preprocess(b);
    u.preprocess(b);
    assert!(
        (m.power() / u.power() - 1.0).abs() < 1e-5,
        "{} vs {}",
        m.power(),
        u.power()
    );
    // Its density is uniform over the sphere at the rows' centres, up to the row's mean sin θ
    // against the centre's (2.6 % for four rows).
    let c = (67.5f32).to_radians();
    let p = m.pdf_li(Vec3::new(c.sin() * 0.6, c.cos(), -c.sin() * 0.8));
    assert!((p * 4.0 * PI - 1.0).abs() < 0.03, "{p}");
}

fn sun_sky(elevation: f32, turbidity: f32, sampling: SunSkySampling) -> SunSky {
    let mut s = SunSky::new(&SunSkySettings {
        turbidity,
        sun_elevation: elevation,
        sun_azimuth: 35.0,
        up: Vec3::new(0.1, 1.0, -0.2),
        intensity: 1e-4,
        sun_diameter: 2.0,
        sampling,
        ..SunSkySettings::default()
    })
    .unwrap();
    s.preprocess(SceneBounds {
        centre: Vec3::ZERO,
        radius: 3.0,
    });
    s
}

/// `∫ f dω` over the sphere, split into the sun's cone (of `radius` about `sun`) and the
/// rest, each by its own uniform directions.
fn integrate_split(sun: Vec3, radius: f32, f: impl Fn(Vec3) -> f64) -> f64 {
    let frame = crate::sampling::Frame::from_normal(sun);
    let omc = 1.0 - (radius as f64).cos();
    let omega_cone = 2.0 * std::f64::consts::PI * omc;
    let n = 200_000;
    let (mut cone, mut rest) = (0.0f64, 0.0f64);
    for u in lattice(n) {
        let c = 1.0 - u.x as f64 * omc;
        let s = (1.0 - c * c).max(0.0).sqrt();
        let phi = 2.0 * std::f64::consts::PI * u.y as f64;
        let d = frame
            .to_world(Vec3::new(
                (s * phi.cos()) as f32,
                (s * phi.sin()) as f32,
                c as f32,
            ))
            .normalize();
        cone += f(d);
        let w = uniform_sphere(u);
        if w.dot(sun) < (radius * 1.02).cos() {
            rest += f(w);
        }
    }
    cone * omega_cone / n as f64 + rest * 4.0 * std::f64::consts::PI / n as f64
}

#[test]
fn sun_and_sky_density_integrates_to_one_and_matches_its_samples() {
    let radius = 1f32.to_radians();
    for elevation in [3.0, 30.0, 85.0] {
        for sampling in [SunSkySampling::Power, SunSkySampling::Contribution] {
            let sky = sun_sky(elevation, 3.0, sampling);
            let sun = sky.sun_direction();
            for n in [Vec3::Y, sun, -sun, Vec3::new(1.0, 0.2, 0.3).normalize()] {
                let ctx = LightContext {
                    n,
                    ..context(Vec3::ZERO)
                };
                let integral = integrate_split(sun, radius, |d| sky.pdf_li(Some(&ctx), d) as f64);
                assert!(
                    (integral - 1.0).abs() < 1e-2,
                    "elevation {elevation}, {sampling:?}, n {n}: ∫ pdf dω = {integral}"
                );
                // The samples carry the density and radiance of their direction, and
                // E[L / pdf] = ∫ L dω.
                let mut est = 0.0f64;
                let k = 100_000;
                for u in lattice(k) {
                    let Some(s) = sky.sample_li(&ctx, u) else {
                        continue;
                    };
                    let pdf = sky.pdf_li(Some(&ctx), s.wi);
                    assert!(
                        (pdf / s.pdf_solid_angle - 1.0).abs() < 1e-3,
                        "{pdf} vs {}",
                        s.pdf_solid_angle
                    );
                    assert_eq!(s.radiance, sky.radiance_along(s.wi));
                    assert!(s.radiance.is_finite() && s.pdf_solid_angle.is_finite());
                    est += (luminance(s.radiance) / s.pdf_solid_angle) as f64;
                }
                let exact =
                    integrate_split(sun, radius, |d| luminance(sky.radiance_along(d)) as f64);
                let est = est / k as f64;
                assert!(
                    (est / exact - 1.0).abs() < 1e-2,
                    "elevation {elevation}, {sampling:?}: E[L/pdf] = {est} vs ∫ L dω = {exact}"
                );
                let power = std::f64::consts::PI * 9.0 * exact;
                assert!(
                    (sky.power() as f64 / power - 1.0).abs() < 1e-2,
                    "power {} vs {power}",
                    sky.power()
                );
            }
            // Emitted rays: their densities are those pdf_le gives.
            for u in lattice(2000) {
                if let Some(e) = sky.sample_le(u, u) {
                    let (pa, pd) = sky.pdf_le(e.ray.d());
                    assert!(
                        (pa - e.pdf_position).abs() < 1e-6
                            && (pd / e.pdf_direction - 1.0).abs() < 1e-3
                    );
                }
            }
        }
    }
}

#[test]
fn the_sun_is_chosen_where_it_lights_the_receiver() {
    let sky = sun_sky(40.0, 3.0, SunSkySampling::Contribution);
    let sun = sky.sun_direction();
    let at = |n: Vec3| {
        sky.sun_share(Some(&LightContext {
            n,
            ..context(Vec3::ZERO)
        }))
    };
    // Facing the sun (either side of a two-sided receiver): mostly the sun (a clear sky at 40°
    // gives about a third of the sun's illuminance on a surface facing it, on both sides).
    assert!(
        at(sun) > 0.6 && at(-sun) == at(sun),
        "{} {}",
        at(sun),
        at(-sun)
    );
    // Edge-on to the sun: the sky, but never less than the floor.
    let edge = sun.cross(Vec3::X).normalize();
    assert!((at(edge) - 0.05).abs() < 1e-6, "{}", at(edge));
    // Without a normal, and by power: the sun's share of the power, the same everywhere.
    let power = sun_sky(40.0, 3.0, SunSkySampling::Power);
    assert_eq!(
        sky.sun_share(None),
        power.sun_share(Some(&context(Vec3::ZERO)))
    );
    assert!(sky.sun_share(None) > 0.5);
    // Without the sun, the sky takes every sample.
    let mut no_sun = SunSkySettings {
        sun: false,
        ..SunSkySettings::default()
    };
    assert_eq!(SunSky::new(&no_sun).unwrap().sun_share(None), 0.0);
    // A sun wholly below the horizon is left out; the sky stays, as for a sun on it.
    no_sun.sun = true;
    no_sun.sun_elevation = -5.0;
    let below = SunSky::new(&no_sun).unwrap();
    assert!(!below.has_sun() && below.power() > 0.0);
}

#[test]
fn sun_and_sky_stay_finite_at_the_ends_of_their_ranges() {
    for (elevation, turbidity, diameter) in [
        (90.0, 3.0, 0.53),
        (0.0, 3.0, 0.53),
        (-0.1, 3.0, 0.53),
        (-1.0, 3.0, 0.53),
        (-30.0, 6.0, 0.53),
        (10.0, 1.7, 0.53),
        (10.0, 10.0, 0.53),
        (0.0, 10.0, 0.53),
        (45.0, 3.0, 0.01),
        (45.0, 3.0, 30.0),
    ] {
        for sampling in [SunSkySampling::Power, SunSkySampling::Contribution] {
            let settings = SunSkySettings {
                turbidity,
                sun_elevation: elevation,
                sun_diameter: diameter,
                sampling,
                ..SunSkySettings::default()
            };
            let label = format!("elevation {elevation}, T {turbidity}, diameter {diameter}");
            let sky = SunSky::new(&settings).unwrap_or_else(|e| panic!("{label}: {e}"));
            assert!(sky.power().is_finite() && sky.power() > 0.0, "{label}");
            let peak = sky.peak_radiance();
            assert!(peak.is_finite() && peak.max_element() > 0.0, "{label}");
            for n in [Vec3::Y, sky.sun_direction(), Vec3::X] {
                let ctx = LightContext {
                    n,
                    ..context(Vec3::ZERO)
                };
                for u in lattice(4000) {
                    if let Some(s) = sky.sample_li(&ctx, u) {
                        assert!(
                            s.pdf_solid_angle.is_finite()
                                && s.pdf_solid_angle > 0.0
                                && s.radiance.is_finite()
                                && s.radiance.min_element() >= 0.0
                                && s.wi.is_finite(),
                            "{label}: {s:?}"
                        );
                    }
                    let d = uniform_sphere(u);
                    let pdf = sky.pdf_li(Some(&ctx), d);
                    let l = sky.radiance_along(d);
                    assert!(
                        pdf.is_finite() && pdf >= 0.0 && l.is_finite(),
                        "{label}: {d}"
                    );
                    // Light arrives only where it is sampled.
                    assert!(
                        l == Vec3::ZERO || pdf > 0.0,
                        "{label}: {d} has {l} but no density"
                    );
                }
            }
            assert!(sky
                .bake(64)
                .iter()
                .all(|v| v.is_finite() && v.min_element() >= 0.0));
        }
    }
    // Out of range: one clear message naming the setting.
    for (settings, key) in [
        (
            SunSkySettings {
                turbidity: 1.0,
                ..Default::default()
            },
            "turbidity",
        ),
        (
            SunSkySettings {
                turbidity: f32::NAN,
                ..Default::default()
            },
            "turbidity",
        ),
        (
            SunSkySettings {
                sun_elevation: 91.0,
                ..Default::default()
            },
            "sun_elevation",
        ),
        (
            SunSkySettings {
                sun_diameter: 0.0,
                ..Default::default()
            },
            "sun_diameter",
        ),
        (
            SunSkySettings {
                intensity: -1.0,
                ..Default::default()
            },
            "intensity",
        ),
        (
            SunSkySettings {
                up: Vec3::ZERO,
                ..Default::default()
            },
            "up",
        ),
    ] {
        let e = SunSky::new(&settings).unwrap_err();
        assert!(e.starts_with(key), "{e}");
    }
}

#[test]
fn the_baked_sky_holds_the_light_of_the_analytic_one() {
    let sky = sun_sky(30.0, 3.0, SunSkySampling::Contribution);
    let (w, h) = (512usize, 256usize);
    let image = sky.bake(w);
    assert_eq!(image.len(), w * h);
    // ∫ luminance dω of the texels (each its solid angle) against the light's.
    let mut baked = 0.0f64;
    for y in 0..h {
        let t0 = std::f64::consts::PI * y as f64 / h as f64;
        let t1 = std::f64::consts::PI * (y + 1) as f64 / h as f64;
        let omega = (t0.cos() - t1.cos()) * 2.0 * std::f64::consts::PI / w as f64;
        for x in 0..w {
            baked += luminance(image[y * w + x]) as f64 * omega;
        }
    }
    let exact = sky.power() as f64 / (std::f64::consts::PI * 9.0);
    assert!((baked / exact - 1.0).abs() < 1e-2, "{baked} vs {exact}");
    // Loaded as a map with the same up, it is the same light.
    let texture = crate::texture::Texture::from_linear(w, h, image).unwrap();
    let mut map = EnvironmentMap::new(
        std::sync::Arc::new(texture),
        1.0,
        Vec3::new(0.1, 1.0, -0.2),
        0.0,
    )
    .unwrap();
    map.preprocess(SceneBounds {
        centre: Vec3::ZERO,
        radius: 3.0,
    });
    assert!((map.power() / sky.power() - 1.0).abs() < 1e-2);
    let d = Vec3::new(0.3, 0.5, 0.8).normalize();
    let (a, b) = (map.radiance_along(d), sky.radiance_along(d));
    assert!(
        (a - b).abs().max_element() < 0.02 * b.max_element(),
        "{a} vs {b}"
    );
}

#[test]
fn sun_samples_lie_in_the_disk_that_reads_them_and_move_by_at_most_rounding() {
    // Every direction `sample_sun` draws has the density `pdf_sun` gives the disk (the same
    // f32 test as `radiance_along`), from the smallest sun (0.01°) to the largest (30°); a
    // draw that rounded to just outside the rim was pulled in by at most 1/64 of its offset
    // (or by rounding alone).
    for diameter in [0.01f32, 0.02, 0.53, 5.0, 30.0] {
        let mut s = SunSky::new(&SunSkySettings {
            sun_elevation: 40.0,
            sun_diameter: diameter,
            intensity: 1e-4,
            ..SunSkySettings::default()
        })
        .unwrap();
        s.preprocess(SceneBounds::UNIT);
        let axis = s.sun_direction().as_dvec3();
        let pdf = s.pdf_sun(s.sun_direction());
        assert!(pdf > 0.0 && pdf.is_finite());
        let radius = 0.5 * (diameter as f64).to_radians();
        let omc = 2.0 * (0.5 * radius).sin().powi(2);
        let (mut moved, n) = (0, 200_000);
        for u in lattice(n) {
            let w = s.sample_sun(u).unwrap();
            assert_eq!(s.pdf_sun(w), pdf, "{diameter}°: {w:?} outside the disk");
            assert!(s.radiance_along(w).cmpge(s.sun_radiance()).all());
            let angle = w.as_dvec3().cross(axis).length().asin();
            let ideal = 2.0 * (0.5 * u.x as f64 * omc).sqrt().asin();
            assert!(
                (angle - ideal).abs() <= (ideal / 64.0).max(4e-7),
                "{diameter}°: {angle} rad against {ideal}"
            );
            moved += (angle < ideal - 4e-7) as u32;
        }
        assert!(moved < n / 1000, "{diameter}°: {moved} of {n} draws moved");
    }
}
