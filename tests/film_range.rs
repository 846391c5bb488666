//! The film's range through the whole pipeline: the shipped Cornell box with its light scaled by
//! 1.6·10⁹ and by 10⁻⁹ renders that factor times the image at scale 1, with a film whose range
//! follows the scene's peak and with the default film alone; and the extremes of the per-sample
//! range through the public API.

mod common;

use glam::Vec3;
use tandem::accel::{Bvh, BvhKind};
use tandem::film::{peak_radiance, Film, FilmWriter, HEADROOM_SAMPLES};
use tandem::integrator::{render, RenderControl, RenderOptions};
use tandem::interaction::ShadingScene;
use tandem::scene::Scene;
use tandem::tracer::CpuTracer;

/// The shipped Cornell box, tiny (32 × 32, 16 spp), its emission scaled by `k`.
fn cornell(k: f32) -> Scene {
    let path = tandem::testdata::repo_root().join("scenes/cornell-box.toml");
    let mut scene = tandem::scene::load(&path).unwrap();
    scene.settings.width = 32;
    scene.settings.height = 32;
    scene.settings.spp = 16;
    for m in &mut scene.materials {
        m.emission *= k;
    }
    scene
}

/// Renders `scene` into `film`; returns the image.
fn render_into(scene: &Scene, film: &Film) -> Vec<Vec3> {
    let shading = ShadingScene::new(scene);
    let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    let stats = render(
        &shading,
        &scene.settings,
        &tracer,
        film,
        &RenderOptions::default(),
        &RenderControl::default(),
    );
    assert_eq!(stats.totals.nonfinite, 0);
    assert!(!stats.stopped_early);
    assert_eq!(film.total_samples(), 32 * 32 * 16);
    assert_eq!(film.clamped_samples(), 0, "no sample may be clamped");
    film.image()
}

/// Every pixel of `img` is `k ×` the pixel of `base` to relative `tol` plus absolute `abs`, and
/// nonzero exactly where the base is.
fn assert_scaled(img: &[Vec3], base: &[Vec3], k: f64, tol: f64, abs: f64, what: &str) {
    let mut worst = 0.0f64;
    for (i, (p, b)) in img.iter().zip(base).enumerate() {
        for c in 0..3 {
            let (p, b) = (p[c] as f64, b[c] as f64 * k);
            assert!(p.is_finite() && p >= 0.0, "{what}: pixel {i} is {p}");
            assert_eq!(p == 0.0, b == 0.0, "{what}: pixel {i}.{c}: {p:e} for {b:e}");
            if b != 0.0 {
                worst = worst.max(((p - b) / b).abs());
                let ok = (p - b).abs() <= tol * b + abs;
                assert!(ok, "{what}: pixel {i}.{c}: {p:e} for {b:e}");
            }
        }
    }
    eprintln!("{what}: worst relative difference {worst:e}");
}

#[test]
fn cornell_box_scaled_by_1_6e9_and_1e_minus_9_renders_scaled_images() {
    let scene = cornell(1.0);
    let peak = peak_radiance(&scene);
    assert!((peak - 17.1969).abs() < 1e-3, "{peak}");
    let base = render_into(&scene, &Film::with_peak(32, 32, peak));
    let lit = base.iter().filter(|p| p.min_element() > 0.0).count();
    eprintln!("{lit} of {} pixels lit in every channel", base.len());
    assert!(lit > base.len() * 9 / 10, "only {lit} pixels lit");
    assert_eq!(base, render_into(&scene, &Film::new(32, 32)));
    for k in [1.6e9f32, 1e-9] {
        let scene = cornell(k);
        let peak = peak_radiance(&scene);
        let film = Film::with_peak(32, 32, peak);
        assert_eq!(film.exponent(), peak.log2().floor() as i32);
        let img = render_into(&scene, &film);
        let what = format!("with_peak, scale {k:e}");
        assert_scaled(&img, &base, k as f64, 1e-5, 0.0, &what);
        // The default film alone neither wraps nor loses the dim scene: the bright one to the
        // same 1e-5, the dim one to 1e-5 plus half its resolution of 2⁻⁵⁴ (each sample's
        // rounding), which is more than 1e-5 of the dimmest channels of a few pixels.
        let film = Film::new(32, 32);
        let img = render_into(&scene, &film);
        let abs = if k < 1.0 {
            film.resolution() / 2.0
        } else {
            0.0
        };
        let what = format!("Film::new, scale {k:e}");
        assert_scaled(&img, &base, k as f64, 1e-5, abs, &what);
    }
}

#[test]
fn per_sample_extremes_and_headroom_through_the_public_api() {
    let film = Film::new(4, 1);
    let resolution = film.resolution();
    assert_eq!(resolution, 2f64.powi(-54));
    let exact = |v: f32| (v as f64 / resolution).round() * resolution;
    {
        let mut w = FilmWriter::own(&film);
        w.add_sample(0, Vec3::splat(1e-12));
        w.add_sample(1, Vec3::splat(1e12));
        w.add_sample(2, Vec3::new(1e-12, 1e12, 1e-12));
        w.add_sample(2, Vec3::new(1e12, 1e-12, 3.0));
    }
    let img = film.image();
    assert_eq!(img[0], Vec3::splat(exact(1e-12) as f32));
    assert!((img[0].x as f64 / 1e-12 - 1.0).abs() < 2f64.powi(-14));
    assert_eq!(img[1], Vec3::splat(1e12));
    let mixed = ((exact(1e-12) + 1e12f32 as f64) / 2.0) as f32;
    assert_eq!(
        img[2],
        Vec3::new(mixed, mixed, ((exact(1e-12) + 3.0) / 2.0) as f32)
    );
    // 2³² samples of the largest value that is not clamped, and of its negative: exact.
    let max = film.max_sample_value();
    assert!(max > 2e12);
    film.add_sample_repeated(3, Vec3::new(max, -max, 1e12), HEADROOM_SAMPLES);
    assert_eq!(film.image()[3], Vec3::new(max, -max, 1e12));
    assert_eq!(film.sample_count(3), HEADROOM_SAMPLES);
    assert_eq!(film.clamped_samples(), 0);
    // Beyond it a sample is clamped and counted, not wrapped.
    film.add_sample(0, Vec3::new(1e13, 0.0, 0.0));
    assert_eq!(film.clamped_samples(), 1);
    assert_eq!(
        film.image()[0].x,
        ((exact(1e-12) + max as f64) / 2.0) as f32
    );
}
