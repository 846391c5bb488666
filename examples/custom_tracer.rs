//! Render with a tracer of your own: anything that implements [`Tracer`] answers the
//! integrator's batches of rays. This one wraps the CPU BVH and counts what it is asked.
//!
//! ```text
//! cargo run --release -p tandem-examples --example custom_tracer
//! ```

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use tandem::accel::{Bvh, BvhKind};
use tandem::tracer::{CpuTracer, RayBatch, Tracer};
use tandem::{RenderError, Renderer};

/// What the tracer was asked.
#[derive(Default)]
struct Counts {
    batches: AtomicU64,
    rays: AtomicU64,
}

/// The CPU tracer, counting batches and rays (called from every worker thread at once).
struct CountingTracer {
    inner: CpuTracer,
    counts: Arc<Counts>,
}

impl Tracer for CountingTracer {
    fn name(&self) -> String {
        "counting cpu".into()
    }

    fn trace(&self, batch: &mut RayBatch) {
        self.counts.batches.fetch_add(1, Ordering::Relaxed);
        self.counts
            .rays
            .fetch_add(batch.len() as u64, Ordering::Relaxed);
        self.inner.trace(batch);
    }
}

/// Renders the Cornell box through a [`CountingTracer`]; returns (batches, rays).
fn run(size: u32, spp: u32) -> Result<(u64, u64), RenderError> {
    let renderer = Renderer::from_path(tandem_examples::cornell_box())?
        .spp(spp)
        .size(size, size);
    // The tracer answers for the scene's triangles, in the scene's order.
    let bvh = Bvh::build(&renderer.scene().mesh.positions, BvhKind::default());
    let counts = Arc::new(Counts::default());
    let tracer = CountingTracer {
        inner: CpuTracer::new(bvh),
        counts: Arc::clone(&counts),
    };
    let image = renderer.tracer(tracer).render()?;
    let batches = counts.batches.load(Ordering::Relaxed);
    let rays = counts.rays.load(Ordering::Relaxed);
    println!(
        "{} samples through the {} tracer: {batches} batches, {rays} rays ({:.0} per batch)",
        image.samples(),
        image.stats()[0].tracer,
        rays as f64 / batches.max(1) as f64
    );
    Ok((batches, rays))
}

fn main() -> Result<(), RenderError> {
    run(256, 16)?;
    Ok(())
}

#[test]
fn renders_tiny() {
    let (batches, rays) = run(16, 2).unwrap();
    // Every camera ray at least: 16 × 16 pixels × 2 samples.
    assert!(batches > 0 && rays >= 16 * 16 * 2, "{batches} {rays}");
}
