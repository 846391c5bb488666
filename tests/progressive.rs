//! Progressive rendering into two halves: the merged image is exactly the image of one render
//! of as many samples, and the error the halves estimate (no reference) tracks the true error.

mod common;

use glam::Vec3;
use tandem::accel::{Bvh, BvhKind};
use tandem::film::{peak_radiance, Film};
use tandem::integrator::progressive::{render_to_error, ErrorTarget, Progressive, TargetStop};
use tandem::integrator::{render, RenderControl, RenderOptions};
use tandem::interaction::ShadingScene;
use tandem::scene::{IntegratorKind, Scene};
use tandem::tracer::CpuTracer;

/// The shipped Cornell box at `size`², with roulette off so that the image is a plain mean.
fn cornell(size: u32, integrator: IntegratorKind) -> Scene {
    let path = tandem::testdata::repo_root().join("scenes/cornell-box.toml");
    let mut scene = tandem::scene::load(&path).unwrap();
    scene.settings.width = size;
    scene.settings.height = size;
    scene.settings.integrator = integrator;
    scene.settings.rr_depth = None;
    scene.settings.max_depth = 6;
    scene
}

fn options() -> RenderOptions {
    RenderOptions {
        threads: 2,
        ..RenderOptions::default()
    }
}

fn relative_mse(image: &[Vec3], reference: &[Vec3]) -> f64 {
    tandem::metric::image_error(image, reference)
        .unwrap()
        .relative_mse
}

#[test]
fn a_progressive_render_is_the_render_of_as_many_samples() {
    for integrator in [
        IntegratorKind::Path,
        IntegratorKind::Bidirectional,
        IntegratorKind::LightTracing,
    ] {
        let mut scene = cornell(20, integrator);
        scene.settings.spp = 9;
        let shading = ShadingScene::new(&scene);
        let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
        let film = Film::with_peak(20, 20, peak_radiance(&scene));
        render(
            &shading,
            &scene.settings,
            &tracer,
            &film,
            &options(),
            &RenderControl::default(),
        );

        let mut p = Progressive::new(&shading, &scene.settings, &tracer, &options());
        let control = RenderControl::default();
        for step in [[1, 1], [2, 1], [0, 3], [1, 0]] {
            assert!(p.step(step, &control, None));
        }
        assert_eq!(p.samples_per_pixel(), 9);
        let merged = p.film().merged().image();
        let one = film.image();
        // Bit for bit: the sums are exact and the halves took disjoint sample indices.
        assert!(
            merged
                .iter()
                .zip(&one)
                .all(|(a, b)| a.to_array().map(f32::to_bits) == b.to_array().map(f32::to_bits)),
            "{integrator:?}: the progressive image differs from one render of 9 samples"
        );
        assert_eq!(
            p.stats().unwrap().totals.samples,
            film.total_samples().max(9 * 400)
        );
    }
}

#[test]
fn the_estimated_error_tracks_the_true_error_within_a_factor_of_two() {
    let size = 40;
    let mut scene = cornell(size, IntegratorKind::Path);
    scene.settings.spp = 2048;
    let shading = ShadingScene::new(&scene);
    let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    // The reference: 2048 samples of another seed (its own relMSE is a 32nd of the 64-sample
    // image's, so it adds ~3 % to the measured error).
    let reference = {
        let mut settings = scene.settings.clone();
        settings.seed ^= 0x5eed;
        let film = Film::with_peak(size, size, peak_radiance(&scene));
        render(
            &shading,
            &settings,
            &tracer,
            &film,
            &options(),
            &RenderControl::default(),
        );
        film.image()
    };
    let control = RenderControl::default();
    let mut p = Progressive::new(&shading, &scene.settings, &tracer, &options());
    let mut spp = 0;
    for target in [16, 64, 256] {
        let add = target - spp;
        assert!(p.step([add / 2, add / 2], &control, None));
        spp = target;
        let truth = relative_mse(&p.film().merged().image(), &reference);
        let estimate = p.film().estimated_relative_mse().unwrap();
        let split = p.film().error_against(&reference).unwrap();
        eprintln!("{spp} spp: true relMSE {truth:.4e}, estimated {estimate:.4e}, split {split:?}");
        let ratio = estimate / truth;
        assert!(
            (0.5..=2.0).contains(&ratio),
            "{spp} spp: estimate/truth = {ratio}"
        );
        // Path tracing is unbiased: what the variance does not explain is the reference's noise.
        assert!(
            split.bias < 0.2 * split.relative_mse,
            "{spp} spp: {split:?}"
        );
    }
    // A broken estimate is caught: the halves' difference without its ¼ is 4× too large.
    let (a, b, w) = p.film().half_images();
    let w4: Vec<(f64, f64)> = w.iter().map(|&(x, s)| (4.0 * x, s)).collect();
    let wrong = tandem::metric::estimated_relative_mse(&a, &b, &w4, size as usize).unwrap();
    let truth = relative_mse(&p.film().merged().image(), &reference);
    assert!(wrong / truth > 2.0, "{wrong} vs {truth}");

    // A render to a target stops near it: its true error is within a factor 2 of the target.
    for target in [2e-3, 5e-4] {
        let mut p = Progressive::new(&shading, &scene.settings, &tracer, &options());
        let goal = ErrorTarget {
            relative_mse: target,
            min_spp: 8,
            max_spp: 4096,
            deadline: None,
        };
        let outcome = render_to_error(&mut p, &goal, &control, |_, _| {});
        assert_eq!(outcome.stop, TargetStop::Reached, "{outcome:?}");
        let truth = relative_mse(&p.film().merged().image(), &reference);
        eprintln!(
            "target {target:e}: {} spp in {} steps, true {truth:.3e}",
            p.samples_per_pixel(),
            outcome.steps
        );
        assert!(
            truth < 2.0 * target && truth > target / 4.0,
            "target {target}: true relMSE {truth}"
        );
        // No more than needed: at most ~2.2× the samples that 1/N predicts from the end.
        assert!(outcome.steps <= 12, "{outcome:?}");
    }
}

#[test]
fn a_render_to_an_error_stops_at_its_sample_cap_and_its_deadline() {
    let scene = cornell(16, IntegratorKind::Path);
    let shading = ShadingScene::new(&scene);
    let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    let control = RenderControl::default();
    let mut p = Progressive::new(&shading, &scene.settings, &tracer, &options());
    let goal = ErrorTarget {
        relative_mse: 1e-9,
        min_spp: 8,
        max_spp: 37,
        deadline: None,
    };
    let outcome = render_to_error(&mut p, &goal, &control, |_, _| {});
    assert_eq!(outcome.stop, TargetStop::Samples);
    assert_eq!(p.samples_per_pixel(), 37);
    assert_eq!(p.film().merged().total_samples(), 37 * 256);

    let mut p = Progressive::new(&shading, &scene.settings, &tracer, &options());
    let goal = ErrorTarget {
        relative_mse: 1e-12,
        min_spp: 8,
        max_spp: tandem::scene::RenderSettings::MAX_SPP,
        deadline: Some(std::time::Instant::now() + std::time::Duration::from_millis(300)),
    };
    let t = std::time::Instant::now();
    let outcome = render_to_error(&mut p, &goal, &control, |_, _| {});
    assert_eq!(outcome.stop, TargetStop::Time);
    assert!(t.elapsed().as_secs_f64() < 3.0, "{:?}", t.elapsed());
    assert!(outcome.estimate.is_some());
}
