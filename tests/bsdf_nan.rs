//! No NaN or infinity from any BSDF for any input: millions of random and degenerate
//! direction pairs (tangent plane, poles, subnormal and zero components, zero vectors),
//! directly and through `SurfaceScatter` with degenerate frames (zero, NaN and tangent
//! shading normals, zero geometric normals).

use glam::{Vec2, Vec3};
use rayon::prelude::*;
use tandem::bsdf::{Bsdf, SurfaceScatter, TransportMode};
use tandem::rng::SampleKey;
use tandem::sampling::uniform_sphere;

fn bsdfs() -> Vec<Bsdf> {
    let mut v = vec![
        Bsdf::lambertian(Vec3::new(1.0, 0.5, 0.0)),
        Bsdf::mirror(Vec3::ONE),
        Bsdf::dielectric(1.5),
        Bsdf::dielectric(1.0 / 1.5),
        Bsdf::dielectric(1.0),
        Bsdf::dielectric(1.0001),
        Bsdf::dielectric(100.0),
    ];
    for e in [0.0f32, 1.0, 1e4, 1e6] {
        v.push(Bsdf::blinn_phong(Vec3::splat(0.5), Vec3::splat(0.5), e));
    }
    for a in [1e-4f32, 1e-2, 1.0] {
        v.push(Bsdf::rough_conductor(
            a,
            Vec3::new(0.2, 0.9, 1.1),
            Vec3::new(3.9, 2.4, 2.2),
        ));
        v.push(Bsdf::rough_conductor_reflectance(a, Vec3::ONE));
        for eta in [1.5f32, 1.0 / 1.5, 1.0001, 100.0] {
            v.push(Bsdf::rough_dielectric(eta, a));
        }
    }
    v
}

/// Direction number `i`: mostly random unit vectors, with a share of degenerate ones.
fn direction(i: u32, salt: u32) -> Vec3 {
    let k = SampleKey::new(salt as u64, i, 0);
    let d = uniform_sphere(k.uniform2(0));
    match k.bits(5) % 16 {
        0 => Vec3::new(d.x, d.y, 0.0).normalize_or(Vec3::X), // tangent plane
        1 => Vec3::new(d.x, d.y, 0.0),                       // tangent, not normalised
        2 => Vec3::Z * if d.z > 0.0 { 1.0 } else { -1.0 },   // poles
        3 => Vec3::new(d.x, d.y, 1e-30).normalize(),
        4 => Vec3::new(d.x, d.y, -1e-38),
        5 => Vec3::ZERO,
        6 => Vec3::new(1e-30, 0.0, 1e-30),
        7 => Vec3::new(d.x, d.y, 1e-7 * d.z).normalize(),
        _ => d,
    }
}

fn check_bsdf(b: &Bsdf, wo: Vec3, wi: Vec3, u: [f32; 3]) -> Result<(), String> {
    for mode in [TransportMode::Radiance, TransportMode::Importance] {
        let f = b.eval(wo, wi, mode);
        if !(f.is_finite() && f.min_element() >= 0.0) {
            return Err(format!("eval {f:?} for wo {wo:?} wi {wi:?}"));
        }
        let p = b.pdf(wo, wi, mode);
        if !(p.is_finite() && p >= 0.0) {
            return Err(format!("pdf {p} for wo {wo:?} wi {wi:?}"));
        }
        if let Some(s) = b.sample(wo, u[2], Vec2::new(u[0], u[1]), mode) {
            let w = s.weight();
            // Unit output is only promised for unit input (the degenerate inputs include
            // vectors of other lengths, for which only finiteness is required).
            let unit_in = (wo.length() - 1.0).abs() < 1e-3;
            if !(s.wi.is_finite()
                && (!unit_in || (s.wi.length() - 1.0).abs() < 1e-3)
                && s.f.is_finite()
                && s.f.min_element() >= 0.0
                && s.pdf.is_finite()
                && s.pdf > 0.0
                && w.is_finite()
                && w.min_element() >= 0.0)
            {
                return Err(format!("sample {s:?} (weight {w:?}) for wo {wo:?} u {u:?}"));
            }
        }
    }
    Ok(())
}

fn uniforms(i: u32) -> [f32; 3] {
    let k = SampleKey::new(99, i, 1);
    match k.bits(9) % 8 {
        0 => [0.0, 0.0, 0.0],
        1 => [1.0 - f32::EPSILON / 2.0; 3],
        _ => [k.uniform(0), k.uniform(1), k.uniform(2)],
    }
}

#[test]
fn bsdfs_never_produce_nan_or_infinity() {
    let per_bsdf = 200_000u32;
    let bs = bsdfs();
    let errors: Vec<String> = bs
        .par_iter()
        .enumerate()
        .flat_map_iter(|(j, b)| {
            (0..per_bsdf).filter_map(move |i| {
                let wo = direction(i, 2 * j as u32);
                let wi = match i % 4 {
                    0 => -wo,
                    1 => Vec3::new(-wo.x, -wo.y, wo.z),
                    _ => direction(i, 2 * j as u32 + 1),
                };
                check_bsdf(b, wo, wi, uniforms(i))
                    .err()
                    .map(|e| format!("{b:?}: {e}"))
            })
        })
        .take_any(10)
        .collect();
    assert!(errors.is_empty(), "{}", errors.join("\n"));
    assert!(bs.len() as u32 * per_bsdf >= 5_000_000);
}

#[test]
fn surface_scatter_never_produces_nan_or_infinity() {
    let bs = bsdfs();
    let n = 2_000_000u32;
    let errors: Vec<String> = (0..n)
        .into_par_iter()
        .filter_map(|i| {
            let b = bs[i as usize % bs.len()];
            let ng = direction(i, 1000);
            let ns = match i % 8 {
                0 => Vec3::ZERO,
                1 => Vec3::NAN,
                2 => ng.any_orthonormal_vector(),
                3 => -ng,
                _ => (ng + 0.5 * direction(i, 1001)).normalize_or_zero(),
            };
            let sc = SurfaceScatter::new(b, ns, ng);
            let wo = direction(i, 1002);
            let wi = direction(i, 1003);
            let u = uniforms(i);
            for mode in [TransportMode::Radiance, TransportMode::Importance] {
                let f = sc.eval_cos(wo, wi, mode);
                let p = sc.pdf(wo, wi, mode);
                // The combined query gives exactly the two separate answers.
                let (fc, pc) = sc.eval_cos_pdf(wo, wi, mode);
                if fc != f || pc.to_bits() != p.to_bits() {
                    return Some(format!(
                        "{b:?} ns {ns:?} ng {ng:?}: eval_cos_pdf {fc:?} {pc} vs {f:?} {p}"
                    ));
                }
                if !(f.is_finite() && f.min_element() >= 0.0 && p.is_finite() && p >= 0.0) {
                    return Some(format!("{b:?} ns {ns:?} ng {ng:?}: eval_cos {f:?} pdf {p}"));
                }
                if let Some((d, w, s)) = sc.sample(wo, u[2], Vec2::new(u[0], u[1]), mode) {
                    if !(d.is_finite() && w.is_finite() && w.min_element() >= 0.0 && s.pdf > 0.0) {
                        return Some(format!("{b:?} ns {ns:?} ng {ng:?}: sample {d:?} {w:?}"));
                    }
                }
            }
            None
        })
        .take_any(10)
        .collect();
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}
