//! `tandem trace` (trace a ray file against a mesh and time it) and `tandem rays` (write the
//! benchmark ray files it reads).
//!
//! The clap argument structs live here so the final CLI can embed them as subcommands.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use glam::Vec3;
use rayon::prelude::*;
use tandem::accel::{BuildPreset, Bvh, BvhKind, BvhOptions};
use tandem::geometry::{Hit, Ray};
use tandem::rayfile;

/// Rays per parallel work item.
const CHUNK: usize = 4096;

/// Arguments of `tandem trace`.
#[derive(clap::Args, Debug, Clone)]
pub struct TraceArgs {
    /// OBJ mesh (positions only; triangle order as in the file).
    pub mesh: PathBuf,
    /// Ray file: 8 little-endian f32 per ray (origin, direction, tmin, tmax).
    pub rays: PathBuf,
    /// Write hits here: per ray an i32 triangle index (-1 for a miss) and an f32 t.
    #[arg(long)]
    pub hits: Option<PathBuf>,
    /// Worker threads (a rayon pool of this size).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// CPU BVH layout: wide8 (default), cwbvh or bvh2.
    #[arg(long, default_value = "wide8")]
    pub bvh: BvhKind,
    /// obvhs build preset: fast, medium or slow.
    #[arg(long, default_value = "medium")]
    pub preset: BuildPreset,
    /// With wide8: scenes of at most this many triangles are traced by packets of eight rays
    /// against every triangle instead of walking the tree (0: never).
    #[arg(long, default_value_t = tandem::accel::PACKET_TRIANGLES)]
    pub packet_triangles: usize,
    /// Trace the rays this many times and report the median.
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Answer occlusion (any hit) queries instead of closest hits.
    #[arg(long)]
    pub occlusion: bool,
}

/// Which benchmark rays `tandem rays` writes.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum RayKind {
    /// Pinhole camera rays framing the mesh, in scanline order.
    Coherent,
    /// Random origins inside the mesh bounds, uniformly random directions.
    Incoherent,
}

/// Arguments of `tandem rays`.
#[derive(clap::Args, Debug, Clone)]
pub struct RaysArgs {
    /// OBJ mesh whose bounds the rays are made for.
    pub mesh: PathBuf,
    /// coherent (camera) or incoherent (random) rays.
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
    let tris = rayfile::read_obj_triangles(&args.mesh)?;
    let rays = rayfile::read_rays(&args.rays)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("cannot start the thread pool")?;
    let options = BvhOptions {
        kind: args.bvh,
        preset: args.preset,
        packet_triangles: args.packet_triangles,
    };
    let bvh = pool.install(|| Bvh::build_with(&tris, options));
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
    let mut hits = vec![Hit::MISS; rays.len()];
    let mut occluded = vec![0u32; rays.len()];
    let mut rates = Vec::with_capacity(args.repeat);
    let mut cpu_rates = Vec::with_capacity(args.repeat);
    for _ in 0..args.repeat {
        let cpu0 = process_cpu_seconds();
        let start = Instant::now();
        pool.install(|| {
            if args.occlusion {
                rays.par_chunks(CHUNK)
                    .zip(occluded.par_chunks_mut(CHUNK))
                    .for_each(|(r, o)| bvh.occluded_batch(r, o));
            } else {
                rays.par_chunks(CHUNK)
                    .zip(hits.par_chunks_mut(CHUNK))
                    .for_each(|(r, h)| bvh.intersect_batch(r, h));
            }
        });
        let secs = start.elapsed().as_secs_f64();
        rates.push(rays.len() as f64 / secs);
        if let (Some(a), Some(b)) = (cpu0, process_cpu_seconds()) {
            cpu_rates.push(rays.len() as f64 / (b - a).max(1e-9));
        }
    }
    let mut sorted = rates.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let hit_count = if args.occlusion {
        occluded.iter().filter(|&&o| o != 0).count()
    } else {
        hits.iter().filter(|h| h.is_hit()).count()
    };
    println!(
        "rays {}: {} rays, {} hit ({:.1} %), {} threads, {}",
        args.rays.display(),
        rays.len(),
        hit_count,
        100.0 * hit_count as f64 / rays.len().max(1) as f64,
        args.threads,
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
            bail!("--hits is written for closest-hit queries only");
        }
        rayfile::write_hits(path, &hits)?;
        println!("hits written to {}", path.display());
    }
    Ok(())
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
        RayKind::Incoherent => {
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

/// Runs `tandem rays`.
pub fn run_rays(args: &RaysArgs) -> Result<()> {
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

/// CPU time used so far by all threads of this process, in seconds (Linux: the sum of
/// `/proc/self/task/*/schedstat`, nanoseconds); `None` where that is not available.
fn process_cpu_seconds() -> Option<f64> {
    let mut total = 0u64;
    for entry in std::fs::read_dir("/proc/self/task").ok()? {
        let path = entry.ok()?.path().join("schedstat");
        let text = std::fs::read_to_string(path).ok()?;
        total += text.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(total as f64 * 1e-9)
}
