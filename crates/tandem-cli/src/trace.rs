//! `tandem trace` (trace a ray file against a mesh and time it) and `tandem rays` (write the
//! benchmark ray files it reads).
//!
//! The clap argument structs live here so the final CLI can embed them as subcommands.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use glam::Vec3;
use rayon::prelude::*;
use tandem::accel::{BuildPreset, Bvh, BvhKind, BvhOptions};
use tandem::geometry::{Hit, Ray};
use tandem::rayfile;
use tandem::tracer::{RayBatch, Tracer};

use crate::cpu_time::process_cpu_seconds;
use crate::mode::{make_tracer, ActiveTracer, GpuArgs, Mode};

/// Rays per parallel work item.
const CHUNK: usize = 4096;

/// Arguments of `tandem trace`.
#[derive(clap::Args, Debug, Clone)]
pub struct TraceArgs {
    /// OBJ mesh (positions only; triangle order as in the file).
    pub mesh: PathBuf,
    /// Ray file: 8 little-endian f32 per ray (origin, direction, tmin, tmax).
    pub rays: PathBuf,
    /// Write hits here: per ray an i32 triangle index (-1 for a miss) and an f32 t. With
    /// `--occlusion`, index 0 for a blocked ray and -1 for a free one, t = 0.
    #[arg(long)]
    pub hits: Option<PathBuf>,
    /// Worker threads (a rayon pool of this size), 1 to 1024.
    #[arg(long, default_value_t = 2,
          value_parser = clap::builder::RangedI64ValueParser::<usize>::new()
              .range(1..=tandem::integrator::MAX_THREADS as i64))]
    pub threads: usize,
    /// CPU BVH layout: wide8 (default), cwbvh or bvh2.
    #[arg(long, default_value = "wide8")]
    pub bvh: BvhKind,
    /// How the binary BVH is built: sah (Tandem's binned SAH, the renderer's default) or obvhs's
    /// PLOC presets fast, medium or slow (pre-splits).
    #[arg(long, default_value = "sah")]
    pub preset: BuildPreset,
    /// With wide8: scenes of at most this many triangles are traced by packets of eight rays (sixteen with AVX-512)
    /// against every triangle instead of walking the tree (0: never).
    #[arg(long, default_value_t = tandem::accel::PACKET_TRIANGLES)]
    pub packet_triangles: usize,
    /// Trace the rays this many times and report the median.
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Answer occlusion (any hit) queries instead of closest hits.
    #[arg(long)]
    pub occlusion: bool,
    /// Where rays are traced: cpu (the BVH in `--threads` threads), hybrid (the GPU tracer, fed
    /// batches of `--gpu-batch` rays by one thread, several in flight), or auto (hybrid if a
    /// hardware GPU exists).
    #[arg(long, value_enum, default_value_t = Mode::Cpu)]
    pub mode: Mode,
    /// GPU settings for hybrid mode.
    #[command(flatten)]
    pub gpu: GpuArgs,
}

/// Which benchmark rays `tandem rays` writes.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum RayKind {
    /// Pinhole camera rays framing the mesh, in scanline order.
    Coherent,
    /// Random origins inside the mesh bounds, uniformly random directions.
    Incoherent,
    /// The closest-hit rays the path tracer traces (camera rays and the extension rays of every
    /// bounce) while rendering MESH, which may also be a scene file: its camera, image size
    /// and lights. Recorded as the workers submit them, so with several threads their order
    /// varies from run to run.
    Path,
}

/// Arguments of `tandem rays`.
#[derive(clap::Args, Debug, Clone)]
pub struct RaysArgs {
    /// OBJ mesh whose bounds the rays are made for (with `--kind path`, an OBJ or a scene
    /// file to render).
    pub mesh: PathBuf,
    /// coherent (camera), incoherent (random) or path (the path tracer's) rays.
    #[arg(long)]
    pub kind: RayKind,
    /// Number of rays.
    #[arg(long, default_value_t = 1 << 20)]
    pub count: usize,
    /// Output ray file.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the incoherent rays.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Runs `tandem trace`.
pub fn run_trace(args: &TraceArgs) -> Result<()> {
    if args.threads == 0 || args.repeat == 0 {
        bail!("--threads and --repeat must be at least 1");
    }
    let load_start = Instant::now();
    let tris = rayfile::read_obj_triangles(&args.mesh)?;
    let load = load_start.elapsed();
    let rss_loaded = resident_mib();
    let rays = rayfile::read_rays(&args.rays)?;
    let rss_rays = resident_mib();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("cannot start the thread pool")?;
    let options = BvhOptions {
        kind: args.bvh,
        preset: args.preset,
        packet_triangles: args.packet_triangles,
    };
    let bvh = Arc::new(pool.install(|| Bvh::build_with(&tris, options)));
    println!(
        "mesh {}: {} triangles; BVH {:?} ({:?}): built in {:.1} ms, {} nodes, {:.1} MiB",
        args.mesh.display(),
        tris.len(),
        args.bvh,
        args.preset,
        bvh.build_time().as_secs_f64() * 1e3,
        bvh.layout_node_count(),
        bvh.layout_bytes() as f64 / (1 << 20) as f64
    );
    println!("OBJ read in {:.2} s", load.as_secs_f64());
    if let (Some((loaded, _)), Some((with_rays, _)), Some((built, peak))) =
        (rss_loaded, rss_rays, resident_mib())
    {
        let n = tris.len().max(1) as f64;
        let bvh_mib = built - with_rays;
        println!(
            "resident set {built:.1} MiB after the build ({:.1} B per triangle; the triangles as read {loaded:.1} MiB), \
             the build added {bvh_mib:.1} MiB ({:.1} B per triangle: the BVH with its own copy of the triangles); peak {peak:.1} MiB",
            built * 1048576.0 / n,
            bvh_mib * 1048576.0 / n,
        );
    }
    let (tracer, note) = make_tracer(args.mode, &args.gpu, Arc::clone(&bvh))?;
    println!("{note}");
    let mut hits = vec![Hit::MISS; rays.len()];
    let mut occluded = vec![0u32; rays.len()];
    let mut rates = Vec::with_capacity(args.repeat);
    let mut cpu_rates = Vec::with_capacity(args.repeat);
    for _ in 0..args.repeat {
        let cpu0 = process_cpu_seconds();
        let start = Instant::now();
        match &tracer {
            ActiveTracer::Cpu(_) => pool.install(|| {
                if args.occlusion {
                    rays.par_chunks(CHUNK)
                        .zip(occluded.par_chunks_mut(CHUNK))
                        .for_each(|(r, o)| bvh.occluded_batch(r, o));
                } else {
                    rays.par_chunks(CHUNK)
                        .zip(hits.par_chunks_mut(CHUNK))
                        .for_each(|(r, h)| bvh.intersect_batch(r, h));
                }
            }),
            ActiveTracer::Gpu(gpu) => {
                let batch = args
                    .gpu
                    .batch_size
                    .unwrap_or(tandem_gpu::GpuOptions::default().batch_size);
                let in_flight = args
                    .gpu
                    .slots
                    .unwrap_or(tandem_gpu::GpuOptions::default().slots);
                trace_queued(
                    gpu.as_ref(),
                    &rays,
                    args.occlusion,
                    batch.max(1),
                    in_flight.max(1),
                    &mut hits,
                    &mut occluded,
                );
            }
        }
        let secs = start.elapsed().as_secs_f64();
        rates.push(rays.len() as f64 / secs);
        if let (Some(a), Some(b)) = (cpu0, process_cpu_seconds()) {
            cpu_rates.push(rays.len() as f64 / (b - a).max(1e-9));
        }
    }
    let mut sorted = rates.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    if let Some(g) = tracer.gpu_stats() {
        let wall: f64 = rates.iter().map(|r| rays.len() as f64 / r).sum();
        println!(
            "GPU: {} submissions, busy {:.1} % of the tracing time, {:.1} B up and {:.1} B back per ray",
            g.submissions,
            100.0 * g.busy.as_secs_f64() / wall.max(1e-12),
            g.bytes_up as f64 / (g.closest_rays + g.shadow_rays).max(1) as f64,
            g.bytes_down as f64 / (g.closest_rays + g.shadow_rays).max(1) as f64,
        );
    }
    if let Some(why) = tracer.failure() {
        println!("GPU failed, the CPU traced the rest: {why}");
    }
    let hit_count = if args.occlusion {
        occluded.iter().filter(|&&o| o != 0).count()
    } else {
        hits.iter().filter(|h| h.is_hit()).count()
    };
    println!(
        "rays {}: {} rays, {} hit ({:.1} %), {}, {}",
        args.rays.display(),
        rays.len(),
        hit_count,
        100.0 * hit_count as f64 / rays.len().max(1) as f64,
        match tracer {
            ActiveTracer::Cpu(_) => format!("{} threads", args.threads),
            ActiveTracer::Gpu(_) => "GPU".to_string(),
        },
        if args.occlusion {
            "occlusion"
        } else {
            "closest hit"
        }
    );
    println!(
        "median {:.2} Mrays/s over {} runs (runs: {})",
        median / 1e6,
        args.repeat,
        rates
            .iter()
            .map(|r| format!("{:.2}", r / 1e6))
            .collect::<Vec<_>>()
            .join(" ")
    );
    if cpu_rates.len() == rates.len() {
        let mut c = cpu_rates.clone();
        c.sort_by(f64::total_cmp);
        println!(
            "median {:.2} Mrays per CPU-second (all threads' CPU time; less sensitive to a busy machine)",
            c[c.len() / 2] / 1e6
        );
    }
    if let Some(path) = &args.hits {
        if args.occlusion {
            // Occlusion answers in the same format: triangle index 0 for a blocked ray, -1
            // for a free one, t = 0.
            let answers: Vec<Hit> = occluded
                .iter()
                .map(|&o| Hit {
                    prim: if o != 0 { 0 } else { u32::MAX },
                    t: 0.0,
                    u: 0.0,
                    v: 0.0,
                })
                .collect();
            rayfile::write_hits(path, &answers)?;
        } else {
            rayfile::write_hits(path, &hits)?;
        }
        println!("hits written to {}", path.display());
    }
    Ok(())
}

/// Traces `rays` through an asynchronous tracer's queue in batches of `batch` rays, keeping up
/// to `in_flight` batches submitted, and writes the answers in ray order.
fn trace_queued(
    tracer: &dyn Tracer,
    rays: &[Ray],
    occlusion: bool,
    batch: usize,
    in_flight: usize,
    hits: &mut [Hit],
    occluded: &mut [u32],
) {
    let mut queue = tracer.queue();
    let mut spare: Vec<RayBatch> = Vec::new();
    let mut store = |tag: usize, b: RayBatch, spare: &mut Vec<RayBatch>| {
        let at = tag * batch;
        if occlusion {
            occluded[at..at + b.occluded.len()].copy_from_slice(&b.occluded);
        } else {
            hits[at..at + b.hits.len()].copy_from_slice(&b.hits);
        }
        spare.push(b);
    };
    for (tag, chunk) in rays.chunks(batch).enumerate() {
        if queue.in_flight() >= in_flight {
            if let Some((t, b)) = queue.receive() {
                store(t, b, &mut spare);
            }
        }
        let mut b = spare.pop().unwrap_or_default();
        b.clear();
        if occlusion {
            b.shadow.extend_from_slice(chunk);
        } else {
            b.closest.extend_from_slice(chunk);
        }
        queue.submit(tag, b);
    }
    while let Some((t, b)) = queue.receive() {
        store(t, b, &mut spare);
    }
}

/// `(VmRSS, VmHWM)` of this process in MiB, from `/proc/self/status` (Linux); `None`
/// elsewhere.
fn resident_mib() -> Option<(f64, f64)> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let field = |name: &str| -> Option<f64> {
        let line = status.lines().find(|l| l.starts_with(name))?;
        let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kib / 1024.0)
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// SplitMix64, for reproducible benchmark rays.
struct Rng(u64);

impl Rng {
    fn next_f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Benchmark rays for a mesh with bounds `lo`..`hi`.
///
/// - `Coherent`: a pinhole camera with a 40° vertical field of view on a square image of
///   `ceil(sqrt(count))²` pixels (the first `count` in scanline order), placed on the diagonal
///   direction (0.3, 0.2, 1) from the centre, at the distance where the bounding sphere just
///   fills the frame, looking at the centre.
/// - `Incoherent`: origins uniform in the bounding box, directions uniform on the sphere
///   (secondary-ray-like: most start in empty space near the mesh; many miss).
///
/// All rays are unbounded (`tmin` 0, `tmax` +∞), directions unit length.
pub fn make_rays(kind: RayKind, lo: Vec3, hi: Vec3, count: usize, seed: u64) -> Vec<Ray> {
    let c = (lo + hi) * 0.5;
    let radius = ((hi - lo) * 0.5).length().max(1e-30);
    match kind {
        RayKind::Coherent => {
            let side = (count as f64).sqrt().ceil() as usize;
            let eye = c + Vec3::new(0.3, 0.2, 1.0).normalize() * radius / 20f32.to_radians().sin();
            let fwd = (c - eye).normalize();
            let right = fwd.cross(Vec3::Y).normalize();
            let up = right.cross(fwd);
            let half = (20f32).to_radians().tan();
            (0..count)
                .map(|i| {
                    let (x, y) = (i % side, i / side);
                    let sx = ((x as f32 + 0.5) / side as f32 * 2.0 - 1.0) * half;
                    let sy = (1.0 - (y as f32 + 0.5) / side as f32 * 2.0) * half;
                    let d = (fwd + right * sx + up * sy).normalize();
                    Ray::new(eye, d, 0.0, f32::INFINITY)
                })
                .collect()
        }
        // Path rays come from a render (`path_rays`); asked for here, they are the random ones.
        RayKind::Incoherent | RayKind::Path => {
            let mut rng = Rng(seed);
            (0..count)
                .map(|_| {
                    let u = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
                    let o = lo + (hi - lo) * u;
                    let z = 1.0 - 2.0 * rng.next_f32();
                    let phi = std::f32::consts::TAU * rng.next_f32();
                    let s = (1.0 - z * z).max(0.0).sqrt();
                    Ray::new(
                        o,
                        Vec3::new(s * phi.cos(), s * phi.sin(), z),
                        0.0,
                        f32::INFINITY,
                    )
                })
                .collect()
        }
    }
}

/// A CPU tracer that keeps a copy of the first `cap` closest-hit rays it is asked to trace.
struct Recorder {
    inner: tandem::tracer::CpuTracer,
    cap: usize,
    rays: Arc<std::sync::Mutex<Vec<Ray>>>,
}

impl Tracer for Recorder {
    fn name(&self) -> String {
        "cpu (recording rays)".into()
    }

    fn trace(&self, batch: &mut RayBatch) {
        {
            let mut rays = self.rays.lock().unwrap_or_else(|e| e.into_inner());
            let room = self.cap.saturating_sub(rays.len()).min(batch.closest.len());
            rays.extend_from_slice(&batch.closest[..room]);
        }
        self.inner.trace(batch);
    }
}

/// The path tracer's closest-hit rays while rendering `scene_path`, one sample per pixel at a
/// time until `count` are recorded (at most 4096 samples per pixel).
fn path_rays(scene_path: &std::path::Path, count: usize, seed: u64) -> Result<Vec<Ray>> {
    let scene = tandem::scene::load(scene_path)?;
    let bvh = Bvh::build(&scene.mesh.positions, BvhKind::Wide8);
    let rays = Arc::new(std::sync::Mutex::new(Vec::with_capacity(count)));
    let recorder = Recorder {
        inner: tandem::tracer::CpuTracer::new(bvh),
        cap: count,
        rays: Arc::clone(&rays),
    };
    let mut renderer = tandem::Renderer::new(scene)
        .tracer(recorder)
        .seed(seed)
        .spp(1);
    let recorded = || rays.lock().map(|r| r.len()).unwrap_or(count);
    let mut image = renderer.render()?;
    let mut spp = 1;
    while recorded() < count && spp < 4096 {
        renderer.resume(&mut image, 1)?;
        spp += 1;
    }
    let out = std::mem::take(&mut *rays.lock().unwrap_or_else(|e| e.into_inner()));
    Ok(out)
}

/// Runs `tandem rays`.
pub fn run_rays(args: &RaysArgs) -> Result<()> {
    if args.kind == RayKind::Path {
        let rays = path_rays(&args.mesh, args.count, args.seed)?;
        rayfile::write_rays(&args.out, &rays)?;
        println!(
            "{} path-tracer rays for {} written to {}",
            rays.len(),
            args.mesh.display(),
            args.out.display()
        );
        return Ok(());
    }
    let tris = rayfile::read_obj_triangles(&args.mesh)?;
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for p in tris.iter().flatten().filter(|p| p.is_finite()) {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    if !(lo.cmple(hi).all()) {
        bail!("{}: no finite vertex to frame", args.mesh.display());
    }
    let rays = make_rays(args.kind, lo, hi, args.count, args.seed);
    rayfile::write_rays(&args.out, &rays)?;
    println!(
        "{} {:?} rays for {} written to {}",
        rays.len(),
        args.kind,
        args.mesh.display(),
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem::tracer::CpuTracer;

    #[test]
    fn queued_tracing_puts_every_answer_in_ray_order() {
        let mut rng = Rng(5);
        let mut v = || Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 4.0;
        let tris: Vec<[Vec3; 3]> = (0..300)
            .map(|_| {
                let c = v();
                [c, c + v() * 0.3, c + v() * 0.3]
            })
            .collect();
        let rays = make_rays(RayKind::Incoherent, Vec3::ZERO, Vec3::splat(5.0), 1000, 9);
        let bvh = Bvh::build(&tris, BvhKind::Wide8);
        let mut want_hits = vec![Hit::MISS; rays.len()];
        let mut want_occ = vec![0u32; rays.len()];
        bvh.intersect_batch(&rays, &mut want_hits);
        bvh.occluded_batch(&rays, &mut want_occ);
        assert!(want_hits.iter().any(|h| h.is_hit()) && want_occ.contains(&0));
        let tracer = CpuTracer::new(bvh);
        // Batch sizes that do and do not divide the ray count, one and several in flight.
        for (batch, in_flight) in [(7, 1), (64, 3), (1000, 2), (5000, 4)] {
            let mut hits = vec![Hit::MISS; rays.len()];
            let mut occ = vec![7u32; rays.len()];
            trace_queued(&tracer, &rays, false, batch, in_flight, &mut hits, &mut occ);
            assert_eq!(
                hits, want_hits,
                "closest, batch {batch}, {in_flight} in flight"
            );
            trace_queued(&tracer, &rays, true, batch, in_flight, &mut hits, &mut occ);
            assert_eq!(
                occ, want_occ,
                "occlusion, batch {batch}, {in_flight} in flight"
            );
        }
    }
}
