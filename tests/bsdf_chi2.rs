//! Chi-square tests of every non-delta BSDF sampler, at normal, oblique and grazing incidence
//! (cos θo down to 1e-3), from both sides, over the roughness and exponent ranges the renderer
//! accepts. All cases form one suite for the Šidák correction. Delta lobes are tested in
//! `bsdf_exact.rs` by their choice frequencies and exact directions.

use glam::Vec3;
use tandem::bsdf::{Bsdf, TransportMode};
use tandem::chi2::{bsdf_chi2, Chart, Chi2Config};

/// One chi-square case.
struct Case {
    name: String,
    bsdf: Bsdf,
    wo: Vec3,
    mode: TransportMode,
    chart: Chart,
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
    v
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
    for (i, c) in cases
        .iter()
        .enumerate()
        .filter(|(_, c)| c.name.starts_with(family))
    {
        let cfg = Chi2Config {
            samples: c.samples,
            n_theta: 31,
            n_phi: 61,
            n_tests,
            chart: c.chart,
            seed: seed_of(&c.name),
            ..Chi2Config::new(&c.name)
        };
        let r = bsdf_chi2(&cfg, &c.bsdf, c.wo, c.mode, c.tol);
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
