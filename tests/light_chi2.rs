//! Chi-square tests of the samplers of the lights at infinity: environment maps (one hot texel
//! in a dark map, a 3 × 2 map) and the Preetham sun and sky (the sky alone at low and high sun;
//! sun and sky together through a chart focused on the sun's disk, both ways of choosing between
//! them, receivers facing the sun, edge-on to it and facing up; a large sun on the horizon). Each sample must carry the density `pdf_li` gives
//! its direction and the radiance `radiance_along` does. All cases form one suite for the Šidák
//! correction.

use std::sync::Arc;

use glam::{Vec2, Vec3};
use tandem::chi2::{chi2_test, Chart, Chi2Config, DirSample};
use tandem::light::{
    EnvironmentMap, Light, LightContext, Portal, PortalLight, Portals, SceneBounds, SunSky,
    SunSkySampling, SunSkySettings, UniformEnvironment,
};
use tandem::texture::Texture;

struct Case {
    name: String,
    light: Light,
    ctx: LightContext,
    chart: Chart,
}

fn receiver(n: Vec3) -> LightContext {
    LightContext {
        p: Vec3::ZERO,
        p_error: Vec3::ZERO,
        n,
        ng: n,
    }
}

fn map(w: usize, h: usize, texel: impl Fn(usize, usize) -> Vec3, up: Vec3, turn: f32) -> Light {
    let texels = (0..w * h).map(|i| texel(i % w, i / w)).collect();
    let image = Arc::new(Texture::from_linear(w, h, texels).unwrap());
    let mut m = EnvironmentMap::new(image, 1.0, up, turn).unwrap();
    m.preprocess(SceneBounds::UNIT);
    Light::Map(m)
}

fn sky(elevation: f32, sampling: SunSkySampling, diameter: f32) -> SunSky {
    let mut s = SunSky::new(&SunSkySettings {
        turbidity: 3.0,
        sun_elevation: elevation,
        sun_azimuth: 25.0,
        up: Vec3::new(0.0, 0.3, 1.0), // z up: the chart's cells are bands of elevation
        intensity: 1e-4,
        sun_diameter: diameter,
        sampling,
        ..SunSkySettings::default()
    })
    .unwrap();
    s.preprocess(SceneBounds::UNIT);
    s
}

fn cases() -> Vec<Case> {
    let mut cases = Vec::new();
    // One hot texel (1e4 against 1e-3) in a 32 × 16 map, turned and tilted.
    let hot = map(
        32,
        16,
        |x, y| {
            if (x, y) == (11, 5) {
                Vec3::splat(1e4)
            } else {
                Vec3::splat(1e-3)
            }
        },
        Vec3::new(0.2, 1.0, 0.1),
        40.0,
    );
    cases.push(Case {
        name: "map with one hot texel".into(),
        light: hot,
        ctx: receiver(Vec3::Z),
        chart: Chart::Sphere,
    });
    // A 3 × 2 map: texels far wider than the chart's cells, the seam and both poles in view.
    let tiny = map(
        3,
        2,
        |x, y| Vec3::new(1.0 + x as f32, 0.5 + 2.0 * y as f32, 0.3),
        Vec3::Z,
        0.0,
    );
    cases.push(Case {
        name: "3 × 2 map".into(),
        light: tiny,
        ctx: receiver(Vec3::Z),
        chart: Chart::Sphere,
    });
    for elevation in [4.0, 70.0] {
        // The sky alone over the whole sphere.
        let mut alone = sky(elevation, SunSkySampling::Contribution, 0.53);
        alone = SunSky::new(&SunSkySettings {
            sun: false,
            ..alone.settings()
        })
        .unwrap();
        cases.push(Case {
            name: format!("sky alone, sun at {elevation}°"),
            light: Light::Sky(Box::new(alone)),
            ctx: receiver(Vec3::Z),
            chart: Chart::Sphere,
        });
        // Sun and sky together, through cells focused on the sun's disk (0.53°, radius 4.6
        // mrad), for receivers that choose the sun often, rarely, and by the sky's share.
        for sampling in [SunSkySampling::Power, SunSkySampling::Contribution] {
            let s = sky(elevation, sampling, 0.53);
            let sun = s.sun_direction();
            let edge = sun.cross(Vec3::X).normalize();
            let normals = match sampling {
                // The same share everywhere: one receiver.
                SunSkySampling::Power => vec![("any receiver", Vec3::Z)],
                SunSkySampling::Contribution => {
                    vec![("facing the sun", sun), ("edge-on", edge), ("up", Vec3::Z)]
                }
            };
            for (what, n) in normals {
                cases.push(Case {
                    name: format!(
                        "sun and sky, sun at {elevation}°, {}, {what}",
                        sampling.name()
                    ),
                    light: Light::Sky(Box::new(s.clone())),
                    ctx: receiver(n),
                    chart: Chart::Focused {
                        axis: sun,
                        theta0: 1e-3,
                    },
                });
            }
        }
    }
    // Portals (a uniform dome through them): one seen from inside at grazing angles, and two.
    let v = Vec3::new;
    let through = |portals: Vec<Portal>| {
        let mut dome = UniformEnvironment::new(Vec3::ONE);
        dome.preprocess(SceneBounds::UNIT);
        Light::Portal(Box::new(PortalLight {
            light: Light::Uniform(dome),
            portals: Portals::new(portals),
        }))
    };
    let roof = Portal::new([
        v(-1., 2., -1.),
        v(1., 2., -1.),
        v(1., 2., 1.),
        v(-1., 2., 1.),
    ])
    .unwrap();
    for (what, p) in [
        ("below it", v(0.2, 0.5, 0.1)),
        ("at grazing angles", v(3.0, 1.8, 0.5)),
    ] {
        cases.push(Case {
            name: format!("a portal seen from {what}"),
            light: through(vec![roof]),
            ctx: LightContext {
                p,
                ..receiver(Vec3::Y)
            },
            chart: Chart::Sphere,
        });
    }
    let side = Portal::new([v(3., 0., -1.), v(3., 0., 1.), v(3., 2., 1.), v(3., 2., -1.)]).unwrap();
    assert!(side.n.x < 0.0);
    cases.push(Case {
        name: "two portals".into(),
        light: through(vec![roof, side]),
        ctx: LightContext {
            p: v(0.5, 1.0, 0.0),
            ..receiver(Vec3::Y)
        },
        chart: Chart::Sphere,
    });
    // A large sun (10°) half below the horizon.
    let setting = sky(0.0, SunSkySampling::Contribution, 10.0);
    let sun = setting.sun_direction();
    cases.push(Case {
        name: "a 10° sun setting".into(),
        light: Light::Sky(Box::new(setting)),
        ctx: receiver(sun),
        chart: Chart::Focused {
            axis: sun,
            theta0: 0.02,
        },
    });
    cases
}

#[test]
fn light_samplers_pass_chi_square() {
    let cases = cases();
    let n = cases.len();
    let mut failed = Vec::new();
    for case in &cases {
        let mut cfg = Chi2Config::new(&case.name);
        cfg.samples = 200_000;
        cfg.n_theta = 31;
        cfg.n_phi = 61;
        cfg.n_tests = n;
        cfg.chart = case.chart;
        let light = &case.light;
        let ctx = case.ctx;
        let report = chi2_test(
            &cfg,
            |u| {
                let Some(s) = light.sample_li(&ctx, Vec2::new(u[0], u[1])) else {
                    return Ok(None);
                };
                let (l, pdf) = light
                    .escaped(Some(&ctx), s.wi)
                    .ok_or("a light at infinity answers for every direction")?;
                if (pdf / s.pdf_solid_angle - 1.0).abs() > 2e-3 {
                    return Err(format!(
                        "sample pdf {} but pdf_li {pdf} at {:?}",
                        s.pdf_solid_angle, s.wi
                    ));
                }
                if l != s.radiance {
                    return Err(format!(
                        "sample radiance {} but {l} at {:?}",
                        s.radiance, s.wi
                    ));
                }
                Ok(Some(DirSample {
                    dir: s.wi,
                    pdf: s.pdf_solid_angle,
                    weight: s.radiance / s.pdf_solid_angle,
                }))
            },
            // Directions that carry no light (a sun's disk below the horizon) are never returned.
            |d| match light.escaped(Some(&ctx), d) {
                Some((l, pdf)) if l != Vec3::ZERO => pdf,
                _ => 0.0,
            },
        );
        eprintln!("{report}");
        if !report.passed() {
            failed.push(report.name.clone());
        }
    }
    assert!(failed.is_empty(), "failed: {failed:?}");
}
