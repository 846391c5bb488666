//! Whole-integrator furnace tests with analytic answers (pbrt's analytic scenes).

mod common;

use common::*;
use glam::Vec3;
use tandem::accel::{Bvh, BvhKind};
use tandem::integrator::RenderOptions;
use tandem::interaction::ShadingScene;
use tandem::scene::{Camera, Environment, RenderSettings, Scene};
use tandem::tracer::CpuTracer;

fn render_scene(scene: &Scene, threads: usize) -> Vec<Vec3> {
    let options = RenderOptions {
        threads,
        wave_size: 256,
        ..RenderOptions::default()
    };
    let (image, stats) = render_cpu(scene, &options);
    assert_eq!(stats.totals.nonfinite, 0);
    assert_eq!(
        stats.totals.samples,
        (scene.settings.width * scene.settings.height * scene.settings.spp) as u64
    );
    image
}

fn furnace_scene(spp: u32, rr_depth: Option<u32>, max_depth: u32) -> Scene {
    // Camera at the centre of a closed sphere whose inside has albedo 0.5 and emits 0.5:
    // L = Le + ρ L  ⇒  L = 0.5 / (1 − 0.5) = 1 everywhere, for any closed surface.
    let settings = RenderSettings {
        width: 24,
        height: 16,
        spp,
        max_depth,
        rr_depth,
        seed: 11,
        ..RenderSettings::default()
    };
    // The scene file's rules apply: no depth beyond `MAX_DEPTH`.
    settings.validate().expect("valid furnace settings");
    let tris = icosphere(Vec3::ZERO, 1.0, 3, true);
    let camera = Camera::look_at(
        Vec3::new(0.1, -0.05, 0.02),
        Vec3::new(0.3, 0.2, 1.0),
        Vec3::Y,
        90.0,
    )
    .unwrap();
    single_material_scene(tris, diffuse("furnace", 0.5, 0.5), camera, None, settings)
}

#[test]
fn analytic_furnace_is_one() {
    // The deepest valid path. Truncating at `MAX_DEPTH` segments drops
    // Σ_{k ≥ MAX_DEPTH} ρ^k Le = 0.5^1024, far below the film's resolution (2⁻²⁸): the answer
    // is still 1.
    let scene = furnace_scene(64, Some(3), RenderSettings::MAX_DEPTH);
    let img = render_scene(&scene, 2);
    for c in 0..3 {
        let v: Vec<f32> = img.iter().map(|p| p[c]).collect();
        let (mean, se) = mean_and_standard_error(&v);
        // The bound comes from the estimated standard error of the mean over independent pixel
        // estimates: 4.5 σ, plus the fixed-point film resolution.
        assert!(
            (mean - 1.0).abs() < 4.5 * se + 1e-6,
            "channel {c}: mean {mean} differs from 1 by more than 4.5 standard errors ({se})"
        );
        assert!(
            se < 0.02,
            "standard error {se} too large for a meaningful test"
        );
    }
}

#[test]
fn furnace_without_roulette_truncates_as_expected() {
    // No Russian roulette, at most 4 segments: L = Σ_{k<4} ρ^k Le = 0.5 (1 + 0.5 + 0.25 + 0.125).
    let scene = furnace_scene(64, None, 4);
    let img = render_scene(&scene, 1);
    let expected = 0.5 * (1.0 + 0.5 + 0.25 + 0.125);
    let v: Vec<f32> = img.iter().map(|p| p.x).collect();
    let (mean, se) = mean_and_standard_error(&v);
    assert!(
        (mean - expected).abs() < 4.5 * se + 1e-6,
        "mean {mean}, expected {expected}, se {se}"
    );
}

#[test]
fn image_is_identical_at_any_thread_count() {
    let scene = furnace_scene(8, Some(3), 64);
    let a = render_scene(&scene, 1);
    let b = render_scene(&scene, 2);
    let c = render_scene(&scene, 3);
    assert_eq!(a, b);
    assert_eq!(a, c);
}

#[test]
fn diffuse_sphere_under_uniform_environment_has_its_albedo() {
    // A convex diffuse object under a uniform environment of radiance 1 reflects exactly ρ.
    let rho = 0.6;
    let tris = icosphere(Vec3::ZERO, 1.0, 4, false);
    let camera = Camera::look_at(Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO, Vec3::Y, 30.0).unwrap();
    let settings = RenderSettings {
        width: 32,
        height: 32,
        spp: 64,
        max_depth: 64,
        rr_depth: Some(4),
        seed: 3,
        ..RenderSettings::default()
    };
    let scene = single_material_scene(
        tris,
        diffuse("sphere", rho, 0.0),
        camera,
        Some(Environment::Uniform {
            radiance: Vec3::ONE,
        }),
        settings.clone(),
    );
    let img = render_scene(&scene, 2);
    // Classify pixels by tracing their four corners: all hit → interior, none hit → background.
    let bvh = Bvh::build(&scene.mesh.positions, BvhKind::default());
    let corner_hits = |x: u32, y: u32| {
        [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
            .iter()
            .filter(|(dx, dy)| {
                let r = scene.camera.generate_ray(
                    x as f32 + dx,
                    y as f32 + dy,
                    settings.width,
                    settings.height,
                );
                bvh.intersect(&r).is_hit()
            })
            .count()
    };
    let (mut inside, mut outside) = (Vec::new(), Vec::new());
    for y in 0..settings.height {
        for x in 0..settings.width {
            let v = img[(y * settings.width + x) as usize];
            match corner_hits(x, y) {
                4 => inside.push(v),
                0 => outside.push(v),
                _ => {}
            }
        }
    }
    assert!(inside.len() > 100 && outside.len() > 100);
    for p in &outside {
        assert!(
            (*p - Vec3::ONE).abs().max_element() < 1e-6,
            "background {p}"
        );
    }
    for c in 0..3 {
        let v: Vec<f32> = inside.iter().map(|p| p[c]).collect();
        let (mean, se) = mean_and_standard_error(&v);
        assert!(
            (mean - rho as f64).abs() < 4.5 * se + 1e-6,
            "channel {c}: {mean} vs {rho}, se {se}"
        );
    }
}

#[test]
fn a_sample_replayed_alone_equals_its_contribution_to_the_render() {
    let scene = furnace_scene(1, Some(3), 64);
    let img = render_scene(&scene, 2);
    let shading = ShadingScene::new(&scene);
    let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    for pixel in [0u32, 17, 200, 383] {
        let v = tandem::integrator::replay_sample(&shading, &scene.settings, &tracer, pixel, 0);
        let diff = (v - img[pixel as usize]).abs().max_element();
        assert!(
            diff < 1e-6,
            "pixel {pixel}: replay {v} vs render {}",
            img[pixel as usize]
        );
    }
}
