//! Portals change the noise, never the image: a closed room with one opening in its roof, lit
//! by a uniform dome or by the sun and sky, renders the same with and without a portal over the
//! opening (per-block Welch tests over independent seeds, Šidák-corrected), by pt and by bdpt;
//! a portal that faces away changes nothing either, and two lights at infinity add up, with or
//! without a portal. The noise each one leaves at equal samples is printed.

mod common;

use common::*;
use glam::Vec3;
use tandem::integrator::RenderOptions;
use tandem::light::{Portal, SunSkySampling, SunSkySettings};
use tandem::scene::{Camera, Environment, IntegratorKind, RenderSettings, Scene};

const ALPHA: f64 = 1e-3;

fn options() -> RenderOptions {
    RenderOptions {
        threads: 2,
        wave_size: 1024,
        ..RenderOptions::default()
    }
}

/// Two triangles of the quad `a b c d` (counter-clockwise seen from the side its normal faces).
fn quad(out: &mut Vec<[Vec3; 3]>, a: Vec3, b: Vec3, c: Vec3, d: Vec3) {
    out.push([a, b, c]);
    out.push([a, c, d]);
}

/// The room `[-1, 1] × [0, 2] × [-1, 1]` with a square opening `[-h, h]²` in its roof (y = 2),
/// and the portal over the opening (its normal down, into the room).
fn room(h: f32) -> (Vec<[Vec3; 3]>, Portal) {
    let mut t = Vec::new();
    let v = Vec3::new;
    // Floor, walls (normals inward), and the roof around the opening.
    quad(
        &mut t,
        v(-1., 0., -1.),
        v(-1., 0., 1.),
        v(1., 0., 1.),
        v(1., 0., -1.),
    );
    quad(
        &mut t,
        v(-1., 0., -1.),
        v(1., 0., -1.),
        v(1., 2., -1.),
        v(-1., 2., -1.),
    );
    quad(
        &mut t,
        v(-1., 0., 1.),
        v(-1., 2., 1.),
        v(1., 2., 1.),
        v(1., 0., 1.),
    );
    quad(
        &mut t,
        v(-1., 0., -1.),
        v(-1., 2., -1.),
        v(-1., 2., 1.),
        v(-1., 0., 1.),
    );
    quad(
        &mut t,
        v(1., 0., -1.),
        v(1., 0., 1.),
        v(1., 2., 1.),
        v(1., 2., -1.),
    );
    let y = 2.0;
    quad(
        &mut t,
        v(-1., y, -1.),
        v(1., y, -1.),
        v(1., y, -h),
        v(-1., y, -h),
    );
    quad(
        &mut t,
        v(-1., y, h),
        v(1., y, h),
        v(1., y, 1.),
        v(-1., y, 1.),
    );
    quad(
        &mut t,
        v(-1., y, -h),
        v(-h, y, -h),
        v(-h, y, h),
        v(-1., y, h),
    );
    quad(&mut t, v(h, y, -h), v(1., y, -h), v(1., y, h), v(h, y, h));
    // Corners in order so that e1 × e2 points down (into the room).
    let portal = Portal::new([v(-h, y, -h), v(h, y, -h), v(h, y, h), v(-h, y, h)]).unwrap();
    assert!(portal.n.y < -0.99);
    (t, portal)
}

fn scene(environment: Environment, portals: Vec<Portal>, integrator: IntegratorKind) -> Scene {
    let (tris, _) = room(0.3);
    let camera = Camera::look_at(
        Vec3::new(0.0, 1.0, 0.95),
        Vec3::new(0.0, 0.6, -1.0),
        Vec3::Y,
        70.0,
    )
    .unwrap();
    let settings = RenderSettings {
        width: 24,
        height: 24,
        spp: 32,
        max_depth: 5,
        rr_depth: None,
        integrator,
        seed: 0,
        ..RenderSettings::default()
    };
    let mut s = single_material_scene(
        tris,
        diffuse("white", 0.7, 0.0),
        camera,
        Some(environment),
        settings,
    );
    s.portals = portals;
    s
}

fn sky() -> Environment {
    Environment::Sky(SunSkySettings {
        turbidity: 3.0,
        sun_elevation: 70.0,
        sun_azimuth: 20.0,
        intensity: 1e-4,
        sun_diameter: 4.0,
        sampling: SunSkySampling::Contribution,
        ..SunSkySettings::default()
    })
}

fn dome() -> Environment {
    Environment::Uniform {
        radiance: Vec3::splat(1.0),
    }
}

/// The mean over pixels of each pixel's variance across `images` (the noise of one image).
fn noise(images: &[Vec<Vec3>]) -> f64 {
    let n = images.len() as f64;
    let px = images[0].len();
    let mut total = 0.0;
    for i in 0..px {
        let mean = images.iter().map(|im| im[i].y as f64).sum::<f64>() / n;
        total += images
            .iter()
            .map(|im| (im[i].y as f64 - mean).powi(2))
            .sum::<f64>()
            / (n - 1.0);
    }
    total / px as f64
}

/// Checks that `a` and `b` agree per block and as a whole, and that the whole-image test would
/// reject `b` scaled by `1 + detectable` (so that it has power).
fn assert_same_image(a: &[Vec<Vec3>], b: &[Vec<Vec3>], detectable: f64, label: &str) {
    let blocks = compare_block_means(
        &block_means(a, 24, 24, 6),
        &block_means(b, 24, 24, 6),
        1.0,
        ALPHA,
    );
    eprintln!(
        "{label}: worst block {} (|t| / bound {:.2})",
        blocks.worst, blocks.worst_ratio
    );
    assert!(blocks.agrees, "{label}: {}", blocks.worst);
    let whole = (block_means(a, 24, 24, 24), block_means(b, 24, 24, 24));
    assert!(
        compare_block_means(&whole.0, &whole.1, 1.0, ALPHA).agrees,
        "{label}: whole image"
    );
    assert!(
        !compare_block_means(&whole.0, &whole.1, 1.0 + detectable, ALPHA).agrees,
        "{label}: the test cannot tell a {:.0} % bias",
        100.0 * detectable
    );
}

#[test]
fn a_portal_over_the_opening_changes_the_noise_not_the_image() {
    let (_, portal) = room(0.3);
    // (The sun's spot through the opening, sampled alike with and without the portal, makes the
    // sun and sky's image the noisier.)
    for (light, environment, detectable) in [("dome", dome(), 0.05), ("sun and sky", sky(), 0.1)] {
        for technique in [IntegratorKind::Path, IntegratorKind::Bidirectional] {
            let without = render_replicas(
                &scene(environment.clone(), vec![], technique),
                100..112,
                &options(),
            );
            let with = render_replicas(
                &scene(environment.clone(), vec![portal], technique),
                200..212,
                &options(),
            );
            let label = format!("{light}, {technique}");
            eprintln!(
                "{label}: noise without the portal {:.4e}, with it {:.4e} ({:.1}× less)",
                noise(&without),
                noise(&with),
                noise(&without) / noise(&with)
            );
            for im in with.iter().chain(&without) {
                assert!(im.iter().all(|p| p.is_finite()), "{label}: NaN or infinity");
            }
            assert_same_image(&without, &with, detectable, &label);
        }
    }
}

#[test]
fn two_portals_and_a_portal_facing_away_change_nothing_either() {
    let (_, portal) = room(0.3);
    // The opening split in two portals.
    let v = Vec3::new;
    let half_a = Portal::new([
        v(-0.3, 2., -0.3),
        v(0.0, 2., -0.3),
        v(0.0, 2., 0.3),
        v(-0.3, 2., 0.3),
    ])
    .unwrap();
    let half_b = Portal::new([
        v(0.0, 2., -0.3),
        v(0.3, 2., -0.3),
        v(0.3, 2., 0.3),
        v(0.0, 2., 0.3),
    ])
    .unwrap();
    // The same opening with the corners in the other order: its normal points up, away from the
    // room, so no point inside samples through it.
    let away = Portal::new([
        v(-0.3, 2., -0.3),
        v(-0.3, 2., 0.3),
        v(0.3, 2., 0.3),
        v(0.3, 2., -0.3),
    ])
    .unwrap();
    assert!(away.n.y > 0.99);
    let base = render_replicas(
        &scene(dome(), vec![portal], IntegratorKind::Path),
        300..312,
        &options(),
    );
    let two = render_replicas(
        &scene(dome(), vec![half_a, half_b], IntegratorKind::Path),
        400..412,
        &options(),
    );
    assert_same_image(&base, &two, 0.05, "two portals");
    let facing_away = render_replicas(
        &scene(dome(), vec![away], IntegratorKind::Path),
        500..512,
        &options(),
    );
    assert_same_image(&base, &facing_away, 0.05, "a portal facing away");
}

#[test]
fn two_lights_at_infinity_add_up_with_and_without_a_portal() {
    // A dome and the sun and sky together render as the sum of their images alone (the sum of
    // independent replicas of each is a replica of the sum), by pt and bdpt, whose light
    // subpaths choose between the two by power.
    let (_, portal) = room(0.3);
    for technique in [IntegratorKind::Path, IntegratorKind::Bidirectional] {
        for portals in [vec![], vec![portal]] {
            let lit = |environments: Vec<Environment>, seeds: std::ops::Range<u64>| {
                let mut s = scene(dome(), portals.clone(), technique);
                s.environments = environments;
                render_replicas(&s, seeds, &options())
            };
            let half_dome = Environment::Uniform {
                radiance: Vec3::new(0.5, 0.4, 0.3),
            };
            let dome_alone = lit(vec![half_dome.clone()], 600..612);
            let sky_alone = lit(vec![sky()], 700..712);
            let both = lit(vec![half_dome, sky()], 800..812);
            let sum: Vec<Vec<Vec3>> = dome_alone
                .iter()
                .zip(&sky_alone)
                .map(|(a, b)| a.iter().zip(b).map(|(x, y)| *x + *y).collect())
                .collect();
            for im in &both {
                assert!(im.iter().all(|p| p.is_finite()), "NaN or infinity");
            }
            let label = format!("dome + sun and sky, {technique}, {} portals", portals.len());
            assert_same_image(&sum, &both, 0.1, &label);
        }
    }
}
