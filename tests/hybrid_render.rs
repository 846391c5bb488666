//! A hybrid render (GPU traversal) of the Cornell box equals the CPU-only render of the same
//! seed, except in pixels whose paths were traced differently, which are counted.

mod common;

use std::sync::Arc;

use common::*;
use glam::Vec3;
use tandem::accel::{Bvh, BvhKind};
use tandem::integrator::RenderOptions;
use tandem::scene::{IntegratorKind, Scene};
use tandem::tracer::{CpuTracer, Tracer};
use tandem_gpu::{GpuError, GpuOptions, GpuTracer};

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn hybrid_cornell_box_equals_cpu_render() {
    let Some(mut scene) = cornell_box_original() else {
        return;
    };
    scene.settings.width = 96;
    scene.settings.height = 96;
    scene.settings.spp = 8;
    scene.settings.max_depth = 8;
    scene.settings.rr_depth = None;
    let bvh = Arc::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    let Some(gpu) = gpu_tracer(&bvh) else {
        return;
    };
    let cpu = CpuTracer::shared(Arc::clone(&bvh));
    for integrator in IntegratorKind::ALL {
        scene.settings.integrator = integrator;
        compare(&scene, &cpu, &gpu, &options());
    }
}

/// `auto` probes the scene through the render's own tracer (the light-reach probe of the
/// render plan): on the box with a hidden light both tracers lead it to bdpt, and the images
/// agree as for bdpt.
#[test]
fn hybrid_auto_picks_what_the_cpu_render_picks() {
    let path = tandem::testdata::repo_root().join("scenes/cornell-box-hidden-light.toml");
    let mut scene = tandem::scene::load(&path).expect("the shipped hidden-light box loads");
    (scene.settings.width, scene.settings.height) = (48, 48);
    scene.settings.spp = 4;
    scene.settings.integrator = IntegratorKind::Auto;
    let bvh = Arc::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    let Some(gpu) = gpu_tracer(&bvh) else {
        return;
    };
    let cpu = CpuTracer::shared(Arc::clone(&bvh));
    for tracer in [&cpu as &dyn Tracer, &gpu] {
        let (_, stats) = render_with(&scene, tracer, &options());
        assert_eq!(
            stats.integrator,
            IntegratorKind::Bidirectional,
            "{}",
            tracer.name()
        );
    }
    compare(&scene, &cpu, &gpu, &options());
}

/// The GPU tracer over `bvh` (lavapipe allowed), or `None` after a loud skip where no adapter
/// exists (a failure under `TANDEM_REQUIRE_GPU=1`).
fn gpu_tracer(bvh: &Arc<Bvh>) -> Option<GpuTracer> {
    match GpuTracer::new(
        Arc::clone(bvh),
        GpuOptions {
            allow_software: true,
            ..GpuOptions::default()
        },
    ) {
        Ok(g) => Some(g),
        Err(e @ (GpuError::NoAdapter { .. } | GpuError::SoftwareOnly { .. })) => {
            let msg = format!("SKIPPED: no GPU adapter ({e})");
            if std::env::var("TANDEM_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("{msg}; TANDEM_REQUIRE_GPU=1 makes this a failure");
            }
            eprintln!("{msg}");
            None
        }
        Err(e) => panic!("GpuTracer::new failed: {e}"),
    }
}

fn options() -> RenderOptions {
    RenderOptions {
        threads: 2,
        wave_size: 2048,
        ..RenderOptions::default()
    }
}

/// Renders `scene` through both tracers and compares the images.
fn compare(scene: &Scene, cpu: &CpuTracer, gpu: &GpuTracer, options: &RenderOptions) {
    let label = scene.settings.integrator;
    let run = |t: &dyn Tracer| render_with(scene, t, options);
    let (a, sa) = run(cpu);
    let (b, sb) = run(gpu);
    assert!(
        !gpu.fell_back(),
        "the GPU tracer fell back to the CPU: {:?}",
        gpu.failure()
    );
    assert_eq!(sa.totals.samples, sb.totals.samples);
    assert_eq!(
        sa.totals.splats + sa.totals.splats_outside > 0,
        label != IntegratorKind::Path
    );
    let differing = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    let mean = |img: &[Vec3]| img.iter().fold(Vec3::ZERO, |s, p| s + *p) / img.len() as f32;
    eprintln!(
        "{label}: {} of {} pixels differ between CPU-only and hybrid ({} vs {} closest-hit rays); image means {} vs {}",
        differing,
        a.len(),
        sa.totals.closest_rays,
        sb.totals.closest_rays,
        mean(&a),
        mean(&b)
    );
    // Same samples, same traversal answers: a pixel can differ only where a ray's answer
    // differed (ties at shared edges), and those are rare.
    assert!(
        differing * 200 <= a.len(),
        "{label}: {differing} pixels differ"
    );
    let rel = ((mean(&a) - mean(&b)) / mean(&a)).abs().max_element();
    assert!(rel < 2e-3, "{label}: image means differ by {rel}");
}
