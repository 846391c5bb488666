//! The batch pipeline overlaps shading and tracing: with a deliberately slow asynchronous tracer
//! behind the same interface, a worker with two waves shades one while the other is traced, so
//! the wall time is well under the sum of shading time and tracer time. With one wave there is
//! nothing to overlap, and the wall time is about the sum (which shows the test can fail).

mod common;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::*;
use crossbeam_channel::{unbounded, Receiver, Sender};
use glam::Vec3;
use tandem::accel::{Bvh, BvhKind};
use tandem::integrator::{RenderOptions, RenderStats};
use tandem::scene::{Camera, RenderSettings};
use tandem::tracer::{CpuTracer, RayBatch, TraceQueue, Tracer};

/// A tracer that answers on its own thread after a fixed delay per batch.
struct SlowTracer {
    cpu: Arc<CpuTracer>,
    delay: Duration,
    busy_ns: Arc<AtomicU64>,
}

struct SlowQueue {
    jobs: Option<Sender<(usize, RayBatch)>>,
    done: Receiver<(usize, RayBatch)>,
    in_flight: usize,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Tracer for SlowTracer {
    fn name(&self) -> String {
        "slow".into()
    }

    fn trace(&self, batch: &mut RayBatch) {
        std::thread::sleep(self.delay);
        self.cpu.trace(batch);
    }

    fn queue(&self) -> Box<dyn TraceQueue + '_> {
        let (jobs, rx) = unbounded::<(usize, RayBatch)>();
        let (tx, done) = unbounded();
        let (cpu, delay, busy) = (Arc::clone(&self.cpu), self.delay, Arc::clone(&self.busy_ns));
        let thread = std::thread::spawn(move || {
            for (tag, mut b) in rx {
                let t = Instant::now();
                std::thread::sleep(delay);
                cpu.trace(&mut b);
                busy.fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
                if tx.send((tag, b)).is_err() {
                    break;
                }
            }
        });
        Box::new(SlowQueue {
            jobs: Some(jobs),
            done,
            in_flight: 0,
            thread: Some(thread),
        })
    }
}

impl TraceQueue for SlowQueue {
    fn submit(&mut self, tag: usize, batch: RayBatch) {
        self.in_flight += 1;
        self.jobs.as_ref().unwrap().send((tag, batch)).unwrap();
    }

    fn receive(&mut self) -> Option<(usize, RayBatch)> {
        if self.in_flight == 0 {
            return None;
        }
        self.in_flight -= 1;
        self.done.recv().ok()
    }

    fn in_flight(&self) -> usize {
        self.in_flight
    }
}

impl Drop for SlowQueue {
    fn drop(&mut self) {
        self.jobs.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run(waves: usize) -> (RenderStats, Duration, Vec<Vec3>) {
    let tris = icosphere(Vec3::ZERO, 1.0, 3, true);
    let camera = Camera::look_at(Vec3::ZERO, Vec3::Z, Vec3::Y, 90.0).unwrap();
    let scene = single_material_scene(
        tris,
        diffuse("furnace", 0.5, 0.5),
        camera,
        None,
        RenderSettings {
            width: 64,
            height: 64,
            spp: 16,
            max_depth: 6,
            rr_depth: None,
            seed: 5,
            ..RenderSettings::default()
        },
    );
    let busy = Arc::new(AtomicU64::new(0));
    let tracer = SlowTracer {
        cpu: Arc::new(CpuTracer::new(Bvh::build(
            &scene.mesh.positions,
            BvhKind::default(),
        ))),
        delay: Duration::from_millis(1),
        busy_ns: Arc::clone(&busy),
    };
    let options = RenderOptions {
        threads: 1,
        wave_size: 8192,
        waves_per_worker: waves,
        ..RenderOptions::default()
    };
    let (image, stats) = render_with(&scene, &tracer, &options);
    (
        stats,
        Duration::from_nanos(busy.load(Ordering::Relaxed)),
        image,
    )
}

#[test]
fn two_waves_overlap_shading_with_tracing() {
    let (one, busy1, img1) = run(1);
    let (two, busy2, img2) = run(2);
    // The same samples, whatever the pipelining.
    assert_eq!(img1, img2);
    // The share of the smaller of (shading, tracing) hidden behind the other:
    // (shading + tracing − wall) / min(shading, tracing); 0 when serial, 1 when fully hidden.
    let hidden = |s: &RenderStats, busy: Duration| {
        let (a, b) = (s.totals.shade_time.as_secs_f64(), busy.as_secs_f64());
        (a + b - s.wall.as_secs_f64()) / a.min(b)
    };
    let (h1, h2) = (hidden(&one, busy1), hidden(&two, busy2));
    eprintln!(
        "one wave: wall {:.3} s, shading {:.3} s, tracer {:.3} s (hidden {h1:.2}); two waves: wall {:.3} s, shading {:.3} s, tracer {:.3} s (hidden {h2:.2})",
        one.wall.as_secs_f64(),
        one.totals.shade_time.as_secs_f64(),
        busy1.as_secs_f64(),
        two.wall.as_secs_f64(),
        two.totals.shade_time.as_secs_f64(),
        busy2.as_secs_f64()
    );
    // One wave cannot overlap: wall ≈ shading + tracing.
    assert!(
        h1 < 0.3,
        "one wave overlapped ({h1:.2}), the measurement is broken"
    );
    // Two waves: the worker shades while the tracer works; most of the shading is hidden and
    // the wall time is well under the sum.
    assert!(
        h2 > 0.5,
        "two waves did not overlap: only {h2:.2} of the shorter part was hidden"
    );
    assert!(
        two.totals.wait_time < busy2,
        "the worker waited as long as the tracer worked"
    );
}
