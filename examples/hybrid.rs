//! The hybrid mode: CPU threads shade, a GPU traces (any adapter `wgpu` finds, a software one
//! such as lavapipe included). Where no adapter exists it says so and skips.
//!
//! ```text
//! cargo run --release -p tandem-examples --example hybrid
//! ```

use std::sync::Arc;

use tandem::accel::{Bvh, BvhKind};
use tandem::Renderer;
use tandem_gpu::{GpuError, GpuOptions, GpuTracer};

/// Renders the Cornell box on the GPU; `Ok(false)` when there is no adapter to render on.
fn run(size: u32, spp: u32) -> Result<bool, Box<dyn std::error::Error>> {
    let renderer = Renderer::from_path(tandem_examples::cornell_box())?
        .spp(spp)
        .size(size, size);
    let bvh = Arc::new(Bvh::build(
        &renderer.scene().mesh.positions,
        BvhKind::default(),
    ));
    let options = GpuOptions {
        allow_software: true,
        ..GpuOptions::default()
    };
    let gpu = match GpuTracer::new(bvh, options) {
        Ok(g) => g,
        Err(e @ (GpuError::NoAdapter { .. } | GpuError::SoftwareOnly { .. })) => {
            println!("skipped: no GPU adapter to trace on ({e})");
            return Ok(false);
        }
        Err(e) => return Err(e.into()),
    };
    let adapter = gpu.adapter_info().name.clone();
    let image = renderer.tracer(gpu).render()?;
    let out = tandem_examples::out_dir()?.join("hybrid.exr");
    image.write_exr(&out)?;
    println!(
        "traced on {adapter}: {} samples in {:.2} s, wrote {}",
        image.samples(),
        image.stats()[0].wall.as_secs_f64(),
        out.display()
    );
    Ok(true)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    run(256, 16)?;
    Ok(())
}

#[test]
fn renders_tiny() {
    let rendered = run(16, 1).unwrap();
    if !rendered && std::env::var("TANDEM_REQUIRE_GPU").is_ok_and(|v| v == "1") {
        panic!("no GPU adapter; TANDEM_REQUIRE_GPU=1 makes this a failure");
    }
}
