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
