//! The camera and light endpoints and the film's splat normalisation agree: light tracing an
//! emitter that fills the view, each light-path vertex connected to the pinhole
//! (`FilmRays::sample_incident`) and splatted through a `FilmWriter`, gives the emitter's
//! radiance in every pixel, as a camera ray would see it.

use glam::{Vec2, Vec3};
use tandem::film::{Film, FilmWriter};
use tandem::integrator::WorkerStats;
use tandem::light::AreaLight;
use tandem::rng::{LightDims, SampleKey};
use tandem::scene::Camera;

#[test]
fn light_tracing_a_wall_gives_its_radiance_in_every_pixel() {
    let (w, h) = (16u32, 12u32);
    let camera = Camera::look_at(
        Vec3::new(0.3, -0.2, 4.0),
        Vec3::new(0.3, -0.2, 0.0),
        Vec3::Y,
        50.0,
    )
    .unwrap();
    let film_rays = camera.film_rays(w, h);
    // A wall in z = 0 facing +z (towards the camera), larger than the view (which is about
    // 5 × 3.7 there).
    let radiance = Vec3::new(2.0, 0.5, 0.25);
    let (a, b, c, d) = (
        Vec3::new(-3.7, -4.2, 0.0),
        Vec3::new(4.3, -4.2, 0.0),
        Vec3::new(4.3, 3.8, 0.0),
        Vec3::new(-3.7, 3.8, 0.0),
    );
    let lights = [
        AreaLight::new(0, [a, b, c], radiance).unwrap(),
        AreaLight::new(1, [a, c, d], radiance).unwrap(),
    ];
    assert!(lights.iter().all(|l| l.n.z > 0.0));
    let film = Film::new(w, h);
    let mut writer = FilmWriter::own(&film);
    let mut stats = WorkerStats::default();
    let paths = 2000 * w * h;
    for i in 0..paths {
        let key = SampleKey::light(7, i, 0);
        let light = &lights[(key.uniform(LightDims::EMITTER_CHOICE) * 2.0) as usize % 2];
        let pick = 0.5;
        let e = light
            .sample_le(
                key.uniform2(LightDims::EMITTER_POINT),
                key.uniform2(LightDims::EMITTER_DIRECTION),
            )
            .unwrap();
        // The light-path vertex on the emitter, connected to the camera.
        let q = e.ray.o();
        let Some(cs) = film_rays.sample_incident(q, key.uniform2(LightDims::EMITTER_LENS)) else {
            continue;
        };
        let le = light.radiance_towards(cs.wi);
        let cos_l = cs.wi.dot(light.n).abs();
        let value = le * (cs.importance * cos_l / (cs.pdf_solid_angle * pick * e.pdf_position));
        stats.record_splat(&mut writer, cs.raster, value);
    }
    writer.add_light_paths(paths as u64);
    // Out-of-film and non-finite splats are counted, not added.
    assert!(!stats.record_splat(&mut writer, Vec2::new(-1.0, 3.0), Vec3::ONE));
    assert!(!stats.record_splat(&mut writer, Vec2::new(1.0, 3.0), Vec3::NAN));
    assert_eq!(stats.nonfinite_splats, 1);
    assert!(stats.splats_outside > 0 && stats.splats > 0);
    writer.flush();
    let image = film.image();
    let mean = image.iter().fold(Vec3::ZERO, |s, p| s + *p) / image.len() as f32;
    for k in 0..3 {
        let rel = (mean[k] - radiance[k]).abs() / radiance[k];
        assert!(
            rel < 0.01,
            "channel {k}: image mean {} vs radiance {}",
            mean[k],
            radiance[k]
        );
    }
    for (i, p) in image.iter().enumerate() {
        let rel = (p.x - radiance.x).abs() / radiance.x;
        assert!(rel < 0.25, "pixel {i}: {p} vs {radiance}");
    }
}
