//! White furnace per BSDF: the directional albedo `∫ f |cos θi| dωi`, estimated from each
//! BSDF's own sampler, is at most 1 (+1 %) at every incident angle tried, and 1 for the
//! lossless cases (white Lambertian, white mirror, smooth dielectric summed over both sides).
//! For broad lobes the sampler's estimate is cross-checked against stratified quadrature of
//! `eval` over the sphere, which does not use the sampler at all.

use glam::{Vec2, Vec3};
use tandem::bsdf::{fresnel_dielectric, Bsdf, TransportMode};
use tandem::rng::SampleKey;
use tandem::sampling::uniform_sphere;

const COSINES: [f32; 7] = [1.0, 0.8, 0.5, 0.2, 0.05, 0.01, 1e-3];

fn dir(cos_theta: f32) -> Vec3 {
    let s = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    Vec3::new(s * 0.7f32.cos(), s * 0.7f32.sin(), cos_theta)
}

/// Mean sample weight over `n` samples, per channel, with its standard error.
fn albedo(b: &Bsdf, wo: Vec3, mode: TransportMode, n: u32) -> (Vec3, Vec3) {
    let (mut sum, mut sum2) = (glam::DVec3::ZERO, glam::DVec3::ZERO);
    for i in 0..n {
        let k = SampleKey::new(11, i, 7);
        if let Some(s) = b.sample(wo, k.uniform(0), k.uniform2(1), mode) {
            let w = s.weight().as_dvec3();
            assert!(
                w.is_finite() && w.min_element() >= 0.0,
                "{b:?} wo {wo:?}: weight {w:?}"
            );
            sum += w;
            sum2 += w * w;
        }
    }
    let mean = sum / n as f64;
    let var = (sum2 / n as f64 - mean * mean).max(glam::DVec3::ZERO);
    (mean.as_vec3(), (var / n as f64).as_vec3().powf(0.5))
}

/// `∫ f |cos| dω` by stratified uniform-sphere quadrature of `eval` (independent of sampling).
fn albedo_quadrature(b: &Bsdf, wo: Vec3, mode: TransportMode, m: u32) -> Vec3 {
    let mut sum = glam::DVec3::ZERO;
    for i in 0..m {
        for j in 0..m {
            let k = SampleKey::new(5, i, j);
            let u = Vec2::new(
                (i as f32 + k.uniform(0)) / m as f32,
                (j as f32 + k.uniform(1)) / m as f32,
            );
            let wi = uniform_sphere(u);
            sum += (b.eval(wo, wi, mode) * wi.z.abs()).as_dvec3();
        }
    }
    (sum * (4.0 * std::f64::consts::PI) / (m as f64 * m as f64)).as_vec3()
}

fn lossy_cases() -> Vec<(String, Bsdf)> {
    let mut v = vec![(
        "lambertian-0.5".to_string(),
        Bsdf::lambertian(Vec3::splat(0.5)),
    )];
    for e in [0.0f32, 1.0, 10.0, 100.0, 1e3, 1e4] {
        v.push((
            format!("blinn-e{e}"),
            Bsdf::blinn_phong(Vec3::ZERO, Vec3::ONE, e),
        ));
        v.push((
            format!("blinn-mix-e{e}"),
            Bsdf::blinn_phong(Vec3::splat(0.6), Vec3::splat(0.6), e),
        ));
    }
    for a in [1e-4f32, 1e-3, 0.01, 0.1, 0.3, 0.6, 1.0] {
        v.push((
            format!("conductor-a{a}"),
            Bsdf::rough_conductor_reflectance(a, Vec3::splat(0.9999)),
        ));
        for eta in [1.5f32, 1.05, 1.0 / 1.5] {
            v.push((
                format!("rough-dielectric-eta{eta}-a{a}"),
                Bsdf::rough_dielectric(eta, a),
            ));
        }
    }
    v
}

#[test]
fn albedo_is_at_most_one() {
    let n = 100_000;
    let mut report = Vec::new();
    for (name, b) in lossy_cases() {
        for c in COSINES {
            for wo in [dir(c), -dir(c)] {
                // Importance transport is the physical energy balance for refraction (no
                // 1/η² radiance compression).
                let (a, se) = albedo(&b, wo, TransportMode::Importance, n);
                let worst = a.max_element();
                if worst > 1.01 + 5.0 * se.max_element() {
                    report.push(format!("{name} cos {}: albedo {a:?} ± {se:?}", wo.z));
                }
            }
        }
    }
    assert!(report.is_empty(), "albedo above 1:\n{}", report.join("\n"));
}

#[test]
fn lossless_cases_are_one() {
    let n = 50_000;
    for c in COSINES {
        for wo in [dir(c), -dir(c)] {
            for mode in [TransportMode::Radiance, TransportMode::Importance] {
                let (a, _) = albedo(&Bsdf::lambertian(Vec3::ONE), wo, mode, n);
                assert!(
                    (a - Vec3::ONE).abs().max_element() < 1e-5,
                    "lambertian {a:?}"
                );
                let (a, _) = albedo(&Bsdf::mirror(Vec3::ONE), wo, mode, n);
                assert!((a - Vec3::ONE).abs().max_element() < 1e-5, "mirror {a:?}");
                for eta in [1.5f32, 1.33, 1.0 / 1.5, 1.0] {
                    let (a, se) = albedo(&Bsdf::dielectric(eta), wo, mode, n);
                    let f = fresnel_dielectric(wo.z, eta);
                    let eta_p = if wo.z > 0.0 { eta } else { 1.0 / eta };
                    // Importance: R + T = 1. Radiance: R + T / η'², exactly.
                    let expect = match mode {
                        TransportMode::Importance => 1.0,
                        TransportMode::Radiance => f + (1.0 - f) / (eta_p * eta_p),
                    };
                    assert!(
                        (a.x - expect).abs() < 5.0 * se.x + 1e-5,
                        "dielectric η {eta} cos {}: {a:?} vs {expect}",
                        wo.z
                    );
                }
            }
        }
    }
}

#[test]
fn sampler_albedo_matches_quadrature_for_broad_lobes() {
    let cases = [
        Bsdf::lambertian(Vec3::new(0.9, 0.5, 0.1)),
        Bsdf::blinn_phong(Vec3::splat(0.3), Vec3::splat(0.6), 1.0),
        Bsdf::blinn_phong(Vec3::ZERO, Vec3::ONE, 10.0),
        Bsdf::rough_conductor_reflectance(0.5, Vec3::new(0.9, 0.6, 0.3)),
        Bsdf::rough_conductor(1.0, Vec3::new(0.2, 0.9, 1.1), Vec3::new(3.9, 2.4, 2.2)),
        Bsdf::rough_dielectric(1.5, 0.6),
        Bsdf::rough_dielectric(1.5, 1.0),
    ];
    for b in cases {
        for c in [1.0f32, 0.6, 0.2] {
            for wo in [dir(c), -dir(c)] {
                let mode = TransportMode::Radiance;
                let (a, se) = albedo(&b, wo, mode, 200_000);
                let q = albedo_quadrature(&b, wo, mode, 700);
                let d = (a - q).abs().max_element();
                assert!(
                    d < 5.0 * se.max_element() + 5e-3,
                    "{b:?} cos {}: sampler {a:?} ± {se:?}, quadrature {q:?}",
                    wo.z
                );
            }
        }
    }
}
