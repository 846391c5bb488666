//! Chi-square tests of every non-delta BSDF sampler, at normal, oblique and grazing incidence
//! (cos θo down to 1e-3), from both sides, over the roughness and exponent ranges the renderer
//! accepts. All cases form one suite for the Šidák correction. Delta lobes are tested in
//! `bsdf_exact.rs` by their choice frequencies and exact directions.

use glam::Vec3;
use tandem::bsdf::{reflect_z, refract, Bsdf, TransportMode};
use tandem::chi2::{bsdf_chi2, Chart, Chi2Config, Lobes};

/// One chi-square case.
struct Case {
    name: String,
    bsdf: Bsdf,
    wo: Vec3,
    mode: TransportMode,
    chart: Chart,
    lobes: Lobes,
    samples: usize,
    tol: f32,
}

/// A unit direction with the given cos θ, slightly off the x axis so no symmetry of the
/// chart hides an error.
fn dir(cos_theta: f32) -> Vec3 {
    let s = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    Vec3::new(s * 0.3f32.cos(), s * 0.3f32.sin(), cos_theta)
}

const INCIDENCE: [f32; 4] = [1.0, 0.5, 0.05, 1e-3];

fn case(name: String, bsdf: Bsdf, wo: Vec3) -> Case {
    Case {
        name,
        bsdf,
        wo,
        mode: TransportMode::Radiance,
        chart: Chart::Sphere,
        lobes: Lobes::Both,
        samples: 500_000,
        tol: 1e-3,
    }
}

fn all_cases() -> Vec<Case> {
    let mut v = Vec::new();
    let lam = Bsdf::lambertian(Vec3::new(0.8, 0.5, 0.2));
    for c in INCIDENCE {
        v.push(case(format!("lambertian-cos{c}"), lam, dir(c)));
    }
    v.push(Case {
        mode: TransportMode::Importance,
        samples: 1_000_000,
        ..case("lambertian-below-cos0.7".into(), lam, -dir(0.7))
    });

    // Blinn: glossy alone over exponents 1 … 10^4, and over a diffuse base.
    for e in [1.0f32, 10.0, 100.0, 1e3, 1e4] {
        // Same f32 limit as for GGX (see `incidence`): lobe width ~ 1/√e.
        let cosines = if e >= 1e3 {
            vec![1.0, 0.5, 0.05, 0.01]
        } else {
            INCIDENCE.to_vec()
        };
        for c in cosines {
            let wo = dir(c);
            let b = Bsdf::blinn_phong(Vec3::ZERO, Vec3::new(0.9, 0.7, 0.5), e);
            v.push(Case {
                chart: blinn_chart(e, wo),
                ..case(format!("blinn-e{e}-cos{c}"), b, wo)
            });
        }
    }
    for e in [10.0f32, 1e3] {
        for c in [0.7f32, 0.05] {
            let wo = -dir(c); // from below: two-sided
            let b = Bsdf::blinn_phong(Vec3::splat(0.5), Vec3::splat(0.3), e);
            v.push(Case {
                chart: blinn_chart(e, wo),
                mode: TransportMode::Importance,
                ..case(format!("blinn-mix-e{e}-below-cos{c}"), b, wo)
            });
        }
    }

    // GGX conductor, α from 1e-4 to 1.
    for a in ALPHAS {
        for c in incidence(a) {
            let wo = dir(c);
            let b = Bsdf::rough_conductor(a, Vec3::new(0.2, 0.9, 1.1), Vec3::new(3.9, 2.4, 2.2));
            v.push(Case {
                chart: ggx_chart(a, reflect_z(wo), 0.5),
                tol: ggx_tol(a),
                ..case(format!("conductor-a{a}-cos{c}"), b, wo)
            });
        }
    }
    v.push(Case {
        chart: ggx_chart(0.1, reflect_z(-dir(0.5)), 0.5),
        ..case(
            "conductor-a0.1-below-cos0.5".into(),
            Bsdf::rough_conductor_reflectance(0.1, Vec3::splat(0.9)),
            -dir(0.5),
        )
    });

    // GGX dielectric, from both sides (inside at cos 0.5 and 0.05 is beyond the critical
    // angle of 41.8°), for glass and for η close to 1.
    for (eta, alphas) in [(1.5f32, &ALPHAS[..]), (1.05, &[0.01f32, 0.3][..])] {
        for &a in alphas {
            for c in incidence(a) {
                for side in [1.0f32, -1.0] {
                    let wo = side * dir(c);
                    let name = format!(
                        "dielectric-eta{eta}-a{a}-{}-cos{c}",
                        if side > 0.0 { "out" } else { "in" }
                    );
                    let b = Bsdf::rough_dielectric(eta, a);
                    let mode = if side > 0.0 {
                        TransportMode::Radiance
                    } else {
                        TransportMode::Importance
                    };
                    if a >= 0.3 && eta == 1.5 {
                        v.push(Case {
                            mode,
                            tol: ggx_tol(a),
                            ..case(name, b, wo)
                        });
                        continue;
                    }
                    v.push(Case {
                        mode,
                        chart: ggx_chart(a, reflect_z(wo), 0.5),
                        lobes: Lobes::Reflection,
                        tol: ggx_tol(a),
                        ..case(format!("{name}-R"), b, wo)
                    });
                    let etap = if side > 0.0 { eta } else { 1.0 / eta };
                    let n = Vec3::Z * side;
                    if let Some(t) = refract(wo, n, etap) {
                        v.push(Case {
                            mode,
                            chart: ggx_chart(a, t, 0.5 * (1.0 - 1.0 / etap).abs()),
                            lobes: Lobes::Transmission,
                            tol: ggx_tol(a),
                            ..case(format!("{name}-T"), b, wo)
                        });
                    }
                }
            }
        }
    }
    v
}

/// Incidences tested at roughness `a`. A sampled `wi` is stored in `f32`, so the half vector
/// recovered from it by `pdf`/`eval` carries an error of about 1e-7 / cos θo in slope; that
/// must stay well below α for the lobe to be resolvable at all, which rules out grazing
/// incidence at α ≤ 1e-3 (see docs/bsdf.md).
fn incidence(a: f32) -> Vec<f32> {
    if a <= 1e-3 {
        vec![1.0, 0.5, 0.2]
    } else {
        INCIDENCE.to_vec()
    }
}

const ALPHAS: [f32; 6] = [1e-4, 1e-3, 0.01, 0.1, 0.3, 1.0];

/// Cells for a Blinn lobe: (cos θ, φ) for broad lobes, focused on the mirror direction for
/// exponents of 100 and more (lobe width about 2/√e).
fn blinn_chart(e: f32, wo: Vec3) -> Chart {
    if e < 100.0 {
        Chart::Sphere
    } else {
        Chart::Focused {
            axis: reflect_z(wo),
            theta0: 0.5 / e.sqrt(),
        }
    }
}

/// Cells for a GGX lobe of roughness `a` whose width scales by `spread`.
fn ggx_chart(a: f32, axis: Vec3, spread: f32) -> Chart {
    if a * spread >= 0.15 {
        Chart::Sphere
    } else {
        Chart::Focused {
            axis,
            theta0: (a * spread).max(1e-6),
        }
    }
}

/// Relative tolerance of sample/pdf/eval agreement: `sample` derives `wi` from the sampled
/// microfacet normal, and `pdf`/`eval` recover the normal from `wi`; at α ≤ 1e-3 that round
/// trip loses about 1e-7 / α of relative precision in the slope.
fn ggx_tol(a: f32) -> f32 {
    if a <= 1e-3 {
        3e-2
    } else {
        1e-3
    }
}

/// A seed fixed by the case name (FNV-1a), so adding cases does not reshuffle the others.
fn seed_of(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

fn run(family: &str) {
    let cases = all_cases();
    let n_tests = cases.len();
    let mut failed = Vec::new();
    let mut ran = 0;
    for c in cases.iter().filter(|c| c.name.starts_with(family)) {
        let cfg = Chi2Config {
            samples: c.samples,
            n_theta: 31,
            n_phi: 61,
            n_tests,
            chart: c.chart,
            seed: seed_of(&c.name),
            ..Chi2Config::new(&c.name)
        };
        let r = bsdf_chi2(&cfg, &c.bsdf, c.wo, c.mode, c.lobes, c.tol);
        println!("{r}");
        ran += 1;
        if !r.passed() {
            failed.push(r.to_string());
        }
    }
    assert!(ran > 0, "no cases for {family}");
    assert!(
        failed.is_empty(),
        "{} failed:\n{}",
        failed.len(),
        failed.join("\n")
    );
}

#[test]
fn chi2_lambertian() {
    run("lambertian");
}

#[test]
fn chi2_blinn() {
    run("blinn");
}

#[test]
fn chi2_rough_conductor() {
    run("conductor");
}

#[test]
fn chi2_rough_dielectric() {
    run("dielectric");
}
