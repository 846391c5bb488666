//! Exact-value tests of the BSDFs: Fresnel and Snell values, η = 1, total internal
//! reflection, the 1/η² radiance scaling, delta-lobe choice frequencies and directions,
//! reciprocity, and sample / pdf / eval consistency.

use glam::{Vec2, Vec3};
use tandem::bsdf::{fresnel_dielectric, Bsdf, TransportMode};
use tandem::rng::SampleKey;

const R: TransportMode = TransportMode::Radiance;
const I: TransportMode = TransportMode::Importance;

fn dir_deg(theta_deg: f32) -> Vec3 {
    let t = theta_deg.to_radians();
    Vec3::new(t.sin(), 0.0, t.cos())
}

fn close(a: Vec3, b: Vec3, tol: f32) -> bool {
    (a - b).abs().max_element() <= tol
}

#[test]
fn fresnel_at_normal_incidence_is_four_percent() {
    assert!((fresnel_dielectric(1.0, 1.5) - 0.04).abs() < 1e-6);
    // From the inside the same.
    assert!((fresnel_dielectric(-1.0, 1.5) - 0.04).abs() < 1e-6);
}

#[test]
fn mirror_reflects_exactly() {
    let m = Bsdf::mirror(Vec3::new(0.9, 0.5, 1.0));
    assert!(m.is_delta());
    for th in [0.0f32, 30.0, 80.0, 89.9] {
        for wo in [dir_deg(th), -dir_deg(th)] {
            let s = m.sample(wo, 0.3, Vec2::new(0.1, 0.9), R).unwrap();
            assert!(s.is_delta);
            assert!(close(s.wi, Vec3::new(-wo.x, -wo.y, wo.z), 0.0));
            assert!(close(s.weight(), Vec3::new(0.9, 0.5, 1.0), 1e-6));
            assert_eq!(m.eval(wo, s.wi, R), Vec3::ZERO);
            assert_eq!(m.pdf(wo, s.wi, R), 0.0);
        }
    }
    assert!(m.sample(Vec3::X, 0.5, Vec2::splat(0.5), R).is_none());
}

/// Runs `n` samples of a delta BSDF; returns the fraction that reflected, checking every
/// direction and weight against the exact answer.
fn dielectric_choices(eta: f32, wo: Vec3, mode: TransportMode, n: u32) -> f64 {
    let b = Bsdf::dielectric(eta);
    let f = fresnel_dielectric(wo.z, eta);
    let eta_p = if wo.z > 0.0 { eta } else { 1.0 / eta };
    let mut reflected = 0u32;
    for i in 0..n {
        let k = SampleKey::new(3, i, 0);
        let s = b.sample(wo, k.uniform(0), k.uniform2(1), mode).unwrap();
        assert!(s.is_delta);
        if s.wi.z * wo.z > 0.0 {
            reflected += 1;
            assert!(close(s.wi, Vec3::new(-wo.x, -wo.y, wo.z), 0.0));
            assert!((s.pdf - f).abs() < 1e-6);
            assert!(close(s.weight(), Vec3::ONE, 1e-5), "{:?}", s.weight());
            assert_eq!(s.eta, 1.0);
        } else {
            // Snell: η_o sin θo = η_i sin θi, tangential direction reversed.
            let sin_o = (wo.x * wo.x + wo.y * wo.y).sqrt();
            let sin_i = (s.wi.x * s.wi.x + s.wi.y * s.wi.y).sqrt();
            assert!((sin_i * eta_p - sin_o).abs() < 1e-5, "{sin_i} {sin_o}");
            assert!((s.wi.length() - 1.0).abs() < 1e-5);
            assert!(s.wi.x * wo.x <= 0.0 && s.wi.y * wo.y <= 0.0);
            assert!((s.pdf - (1.0 - f)).abs() < 1e-6);
            assert_eq!(s.eta, eta_p);
            let expect = if mode == R {
                1.0 / (eta_p * eta_p)
            } else {
                1.0
            };
            assert!(
                close(s.weight(), Vec3::splat(expect), 1e-5),
                "{:?}",
                s.weight()
            );
        }
    }
    reflected as f64 / n as f64
}

#[test]
fn dielectric_chooses_lobes_by_fresnel() {
    let n = 200_000;
    for eta in [1.5f32, 1.0 / 1.33, 1.01] {
        for th in [0.0f32, 30.0, 60.0, 80.0, 89.0] {
            for wo in [dir_deg(th), -dir_deg(th)] {
                for mode in [R, I] {
                    let f = fresnel_dielectric(wo.z, eta) as f64;
                    let got = dielectric_choices(eta, wo, mode, n);
                    let sigma = (f * (1.0 - f) / n as f64).sqrt();
                    assert!(
                        (got - f).abs() <= 5.0 * sigma + 1e-9,
                        "eta {eta} θ {th} wo.z {}: reflected {got}, Fresnel {f}",
                        wo.z
                    );
                }
            }
        }
    }
}

#[test]
fn snell_angle_at_80_degrees() {
    let b = Bsdf::dielectric(1.5);
    let wo = dir_deg(80.0);
    // u_lobe = 0.999 is above F(80°) ≈ 0.39, so refraction.
    let s = b.sample(wo, 0.999, Vec2::ZERO, R).unwrap();
    assert!(s.wi.z < 0.0);
    let theta_t = (s.wi.x.hypot(s.wi.y)).atan2(-s.wi.z);
    let expect = (80f32.to_radians().sin() / 1.5).asin();
    assert!((theta_t - expect).abs() < 1e-5, "{theta_t} vs {expect}");
    assert!((expect.to_degrees() - 41.0364).abs() < 1e-3);
}

#[test]
fn eta_one_passes_straight_through() {
    let b = Bsdf::dielectric(1.0);
    for th in [0.0f32, 45.0, 89.0] {
        for wo in [dir_deg(th), -dir_deg(th)] {
            for u in [0.0f32, 0.5, 0.999_999] {
                for mode in [R, I] {
                    let s = b.sample(wo, u, Vec2::splat(0.5), mode).unwrap();
                    assert!(close(s.wi, -wo, 1e-6), "{:?} vs {:?}", s.wi, -wo);
                    assert!(close(s.weight(), Vec3::ONE, 1e-6));
                }
            }
        }
    }
}

#[test]
fn total_internal_reflection_beyond_critical_angle() {
    let b = Bsdf::dielectric(1.5);
    let critical = (1.0f32 / 1.5).asin().to_degrees(); // 41.81°
    for th in [critical + 0.05, 50.0, 70.0, 89.9] {
        let wo = -dir_deg(th); // inside the glass
        assert_eq!(fresnel_dielectric(wo.z, 1.5), 1.0);
        for i in 0..1000 {
            let u = i as f32 / 1000.0;
            let s = b.sample(wo, u, Vec2::splat(0.5), R).unwrap();
            assert!(s.wi.z < 0.0, "θ {th}: transmitted under TIR");
            assert!(close(s.weight(), Vec3::ONE, 1e-6));
        }
    }
    // Just below the critical angle, some light escapes.
    assert!(fresnel_dielectric(-dir_deg(critical - 0.5).z, 1.5) < 1.0);
}

fn random_dir(k: SampleKey, dim: u32) -> Vec3 {
    tandem::sampling::uniform_sphere(k.uniform2(dim))
}

fn rel(a: f32, b: f32) -> f32 {
    let m = a.abs().max(b.abs());
    if m < 1e-20 {
        0.0
    } else {
        (a - b).abs() / m
    }
}

#[test]
fn reciprocity() {
    let reflectors = [
        Bsdf::lambertian(Vec3::splat(0.7)),
        Bsdf::blinn_phong(Vec3::splat(0.3), Vec3::splat(0.6), 50.0),
        Bsdf::blinn_phong(Vec3::ZERO, Vec3::ONE, 1e4),
        Bsdf::rough_conductor(0.2, Vec3::new(0.2, 0.9, 1.1), Vec3::new(3.9, 2.4, 2.2)),
        Bsdf::rough_dielectric(1.5, 0.3),
    ];
    let dielectric = Bsdf::rough_dielectric(1.5, 0.3);
    let mut checked_t = 0;
    for i in 0..200_000 {
        let k = SampleKey::new(21, i, 0);
        let (wo, wi) = (random_dir(k, 0), random_dir(k, 2));
        if wo.z * wi.z > 0.0 {
            // Reflection is symmetric, in both modes.
            for b in &reflectors {
                for mode in [R, I] {
                    let (a, c) = (b.eval(wo, wi, mode), b.eval(wi, wo, mode));
                    for ch in 0..3 {
                        assert!(rel(a[ch], c[ch]) < 1e-3, "{b:?}: {a:?} vs {c:?}");
                    }
                }
            }
        } else {
            // Refraction: the radiance BSDF is the adjoint of the importance BSDF,
            // f_rad(wo, wi) = f_imp(wi, wo), and f_rad = f_imp / η'².
            let a = dielectric.eval(wo, wi, R).x;
            let c = dielectric.eval(wi, wo, I).x;
            // Near the critical angle 1 − F is tiny and both sides round differently: an
            // absolute floor well below typical values (≈ 0.1 … 10) keeps the check tight.
            assert!(
                (a - c).abs() <= 2e-3 * a.max(c) + 1e-5,
                "wo {wo:?} wi {wi:?}: {a} vs {c}"
            );
            let etap = if wo.z > 0.0 { 1.5f32 } else { 1.0 / 1.5 };
            let imp = dielectric.eval(wo, wi, I).x;
            assert!(rel(a * etap * etap, imp) < 1e-5);
            if a > 0.0 {
                checked_t += 1;
            }
        }
    }
    assert!(checked_t > 10_000);
}

#[test]
fn rough_conductor_converges_to_mirror() {
    let eta = Vec3::new(0.2, 0.9, 1.1);
    let k = Vec3::new(3.9, 2.4, 2.2);
    let b = Bsdf::rough_conductor(1e-4, eta, k);
    for th in [0.0f32, 30.0, 60.0, 80.0] {
        let wo = dir_deg(th);
        let mirror = Vec3::new(-wo.x, -wo.y, wo.z);
        let fr = tandem::bsdf::fresnel_conductor_rgb(wo.z, eta, k);
        let n = 20_000;
        let (mut sum, mut near) = (Vec3::ZERO, 0);
        for i in 0..n {
            let key = SampleKey::new(8, i, 0);
            if let Some(s) = b.sample(wo, key.uniform(0), key.uniform2(1), R) {
                sum += s.weight();
                // GGX tails: P(θm > t) = 1 / (1 + tan² t / α²), 4e-4 at t = 5e-3.
                if s.wi.angle_between(mirror) < 1e-2 {
                    near += 1;
                }
            }
        }
        let mean = sum / n as f32;
        // Albedo → F(θo) (shadowing → 1 as α → 0) and directions → the mirror direction.
        assert!(
            (mean - fr).abs().max_element() < 2e-3,
            "θ {th}: {mean:?} vs {fr:?}"
        );
        assert!(
            near as f32 > 0.99 * n as f32,
            "θ {th}: only {near} near the mirror"
        );
    }
}

#[test]
fn rough_dielectric_converges_to_smooth() {
    let eta = 1.5;
    let b = Bsdf::rough_dielectric(eta, 1e-4);
    for th in [0.0f32, 30.0, 60.0, 80.0] {
        for wo in [dir_deg(th), -dir_deg(th)] {
            let f = fresnel_dielectric(wo.z, eta);
            let eta_p = if wo.z > 0.0 { eta } else { 1.0 / eta };
            let n_side = if wo.z > 0.0 { Vec3::Z } else { -Vec3::Z };
            let refracted = tandem::bsdf::refract(wo, n_side, eta_p);
            let n = 50_000u32;
            let (mut refl, mut near, mut w_sum) = (0u32, 0u32, 0.0f64);
            for i in 0..n {
                let key = SampleKey::new(9, i, 0);
                let Some(s) = b.sample(wo, key.uniform(0), key.uniform2(1), R) else {
                    continue;
                };
                w_sum += s.weight().x as f64;
                let target = if s.wi.z * wo.z > 0.0 {
                    refl += 1;
                    Vec3::new(-wo.x, -wo.y, wo.z)
                } else {
                    refracted.expect("transmission under total internal reflection")
                };
                if s.wi.angle_between(target) < 2e-3 {
                    near += 1;
                }
            }
            let frac = refl as f64 / n as f64;
            let sigma = (f as f64 * (1.0 - f as f64) / n as f64).sqrt();
            assert!(
                (frac - f as f64).abs() < 5.0 * sigma + 2e-3,
                "θ {th} cos {}: reflected {frac}, F {f}",
                wo.z
            );
            assert!(
                near as f64 > 0.99 * n as f64,
                "θ {th}: {near} near the delta directions"
            );
            // Mean weight → F + (1 − F)/η'² (radiance), as for the smooth dielectric.
            let expect = f as f64 + (1.0 - f as f64) / (eta_p * eta_p) as f64;
            assert!(
                (w_sum / n as f64 - expect).abs() < 5e-3,
                "θ {th} cos {}: mean weight {} vs {expect}",
                wo.z,
                w_sum / n as f64
            );
        }
    }
}

#[test]
fn rough_dielectric_total_internal_reflection() {
    // From inside at 70°, 28.2° beyond the critical angle: only microfacets tilted by more
    // than that can transmit, a fraction below 1 / (1 + tan² 28.2° / α²) of the normals
    // (GGX; 3.5e-4 at α = 0.01, 3.5e-6 at α = 1e-3).
    for (alpha, n) in [(0.01f32, 200_000u32), (1e-3, 200_000)] {
        let b = Bsdf::rough_dielectric(1.5, alpha);
        let wo = -dir_deg(70.0);
        let delta = 70f32.to_radians() - (1.0f32 / 1.5).asin();
        let bound = 1.0 / (1.0 + (delta.tan() / alpha).powi(2));
        let mut transmitted = 0;
        for i in 0..n {
            let key = SampleKey::new(10, i, 0);
            if let Some(s) = b.sample(wo, key.uniform(0), key.uniform2(1), R) {
                if s.wi.z > 0.0 {
                    transmitted += 1;
                }
            }
        }
        let frac = transmitted as f32 / n as f32;
        assert!(
            frac <= 3.0 * bound + 5.0 / n as f32,
            "α {alpha}: transmitted {frac} > bound {bound}"
        );
    }
}

#[test]
fn sample_pdf_eval_agree_for_random_directions() {
    let bs = [
        Bsdf::lambertian(Vec3::splat(0.7)),
        Bsdf::blinn_phong(Vec3::splat(0.3), Vec3::splat(0.6), 300.0),
        Bsdf::rough_conductor_reflectance(0.05, Vec3::splat(0.8)),
        Bsdf::rough_dielectric(1.5, 0.05),
        Bsdf::rough_dielectric(1.0 / 1.33, 0.5),
    ];
    for b in bs {
        for i in 0..50_000 {
            let k = SampleKey::new(31, i, 0);
            let wo = random_dir(k, 0);
            for mode in [R, I] {
                let Some(s) = b.sample(wo, k.uniform(2), k.uniform2(3), mode) else {
                    continue;
                };
                let p = b.pdf(wo, s.wi, mode);
                let f = b.eval(wo, s.wi, mode);
                assert!(rel(p, s.pdf) < 1e-3, "{b:?}: pdf {p} vs {}", s.pdf);
                assert!(rel(f.x, s.f.x) < 1e-3, "{b:?}: f {f:?} vs {:?}", s.f);
                let w = f * s.wi.z.abs() / p;
                assert!(rel(w.x, s.weight().x) < 2e-3);
            }
        }
    }
}

#[test]
fn shading_normal_adjoint_makes_light_and_eye_paths_agree() {
    // Veach 1997, §5.3: with shading normals, the importance-mode scattering seen by a light
    // tracer must be the adjoint of the radiance-mode one seen by a path tracer, so that both
    // estimate the same measurement: eval_cos(wo, wi, Importance) |wo·ng| equals
    // eval_cos(wi, wo, Radiance) |wi·ng| (the geometric cosines are those of the area measure).
    use tandem::bsdf::SurfaceScatter;
    let bs = [
        Bsdf::lambertian(Vec3::splat(0.7)),
        Bsdf::blinn_phong(Vec3::splat(0.3), Vec3::splat(0.6), 20.0),
        Bsdf::rough_conductor_reflectance(0.3, Vec3::splat(0.8)),
        Bsdf::rough_dielectric(1.5, 0.3),
    ];
    let mut nonzero = 0;
    for i in 0..100_000 {
        let k = SampleKey::new(41, i, 0);
        let ng = random_dir(k, 0);
        let ns = (ng + 0.6 * random_dir(k, 2)).normalize();
        if ns.dot(ng) < 0.2 {
            continue;
        }
        let (wo, wi) = (random_dir(k, 4), random_dir(k, 6));
        let b = bs[i as usize % bs.len()];
        let sc = SurfaceScatter::new(b, ns, ng);
        let light = sc.eval_cos(wo, wi, I) * wo.dot(ng).abs();
        let eye = sc.eval_cos(wi, wo, R) * wi.dot(ng).abs();
        let m = light.x.max(eye.x);
        assert!(
            (light.x - eye.x).abs() <= 2e-3 * m + 1e-6,
            "{b:?} ns {ns:?} ng {ng:?} wo {wo:?} wi {wi:?}: {light:?} vs {eye:?}"
        );
        if m > 0.0 {
            nonzero += 1;
        }
    }
    assert!(nonzero > 10_000);
}
