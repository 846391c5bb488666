//! BSDF micro-benchmark: nanoseconds per `sample` and per `eval` + `pdf` for each BSDF, over
//! random incident directions. Plain `Instant` loops with `black_box`; each figure is the
//! median of several runs.
//!
//! Run: `cargo bench -p tandem --bench bsdf` (add `-- N` to set the runs, default 7).
//!
//! On a shared, oversubscribed machine wall-clock time includes the time the thread was
//! descheduled; where Linux offers `/proc/thread-self/schedstat` (nanoseconds this thread
//! actually ran) the table reports that instead, and says which clock it used.

use glam::{Vec2, Vec3};
use std::hint::black_box;
use std::time::Instant;
use tandem::bsdf::{Bsdf, TransportMode};
use tandem::rng::SampleKey;
use tandem::sampling::uniform_sphere;

/// Distinct inputs (kept small so they stay in L1/L2: this measures the BSDF, not memory).
const INPUTS: usize = 4096;
/// Passes over the inputs per timed run.
const PASSES: usize = 128;
const N: usize = INPUTS * PASSES;

/// Nanoseconds this thread has run on a CPU, if the kernel reports it.
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// A clock: thread CPU time where available, else wall time.
struct Clock {
    wall: Instant,
    cpu: Option<u64>,
}

impl Clock {
    fn start() -> Clock {
        Clock {
            cpu: thread_cpu_ns(),
            wall: Instant::now(),
        }
    }
    /// Elapsed nanoseconds.
    fn ns(&self) -> f64 {
        match (self.cpu, thread_cpu_ns()) {
            (Some(a), Some(b)) => (b - a) as f64,
            _ => self.wall.elapsed().as_secs_f64() * 1e9,
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn main() {
    let runs: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(7);
    let cases: Vec<(&str, Bsdf)> = vec![
        ("lambertian", Bsdf::lambertian(Vec3::splat(0.5))),
        ("mirror", Bsdf::mirror(Vec3::ONE)),
        ("dielectric", Bsdf::dielectric(1.5)),
        (
            "blinn_phong (Kd+Ks, Ns=100)",
            Bsdf::blinn_phong(Vec3::splat(0.4), Vec3::splat(0.4), 100.0),
        ),
        (
            "rough_conductor (α=0.2)",
            Bsdf::rough_conductor(0.2, Vec3::new(0.2, 0.9, 1.1), Vec3::new(3.9, 2.4, 2.2)),
        ),
        (
            "rough_dielectric (η=1.5, α=0.2)",
            Bsdf::rough_dielectric(1.5, 0.2),
        ),
    ];
    // Inputs drawn once: upper-hemisphere wo (the common case), random wi, random numbers.
    let inputs: Vec<(Vec3, Vec3, f32, Vec2)> = (0..INPUTS)
        .map(|i| {
            let k = SampleKey::new(1, i as u32, 0);
            let mut wo = uniform_sphere(k.uniform2(0));
            wo.z = wo.z.abs();
            let wi = uniform_sphere(k.uniform2(2));
            (wo, wi, k.uniform(4), k.uniform2(5))
        })
        .collect();
    let mode = TransportMode::Radiance;
    let clock = if thread_cpu_ns().is_some() {
        "thread CPU time (schedstat)"
    } else {
        "wall time"
    };
    println!("{runs} runs of {N} calls each, median, {clock}");
    println!("| BSDF | sample (ns) | eval + pdf (ns) |");
    println!("|---|---:|---:|");
    for (name, b) in cases {
        let mut ts = Vec::new();
        let mut te = Vec::new();
        for _ in 0..runs {
            let t = Clock::start();
            let mut acc = 0.0f32;
            for _ in 0..PASSES {
                for &(wo, _, ul, u) in &inputs {
                    if let Some(s) = black_box(&b).sample(black_box(wo), ul, u, mode) {
                        acc += s.pdf;
                    }
                }
            }
            black_box(acc);
            ts.push(t.ns() / N as f64);
            let t = Clock::start();
            let mut acc = 0.0f32;
            for _ in 0..PASSES {
                for &(wo, wi, _, _) in &inputs {
                    let bb = black_box(&b);
                    acc += bb.eval(black_box(wo), wi, mode).x + bb.pdf(wo, wi, mode);
                }
            }
            black_box(acc);
            te.push(t.ns() / N as f64);
        }
        println!("| {name} | {:.1} | {:.1} |", median(ts), median(te));
    }
}
