//! `tandem-gpu-bench`: measures and checks the GPU tracer without the renderer.
//!
//! ```text
//! tandem-gpu-bench adapters
//! tandem-gpu-bench agree  [opts] SCENE...    CPU/GPU agreement on a million rays + hard cases
//! tandem-gpu-bench kernel [opts] SCENE...    rays/s: closest & occlusion, coherent & incoherent
//! tandem-gpu-bench latency [opts] SCENE      round trip of one small batch
//! tandem-gpu-bench sweep  [opts] SCENE       pipeline throughput over batch size × slots
//! ```
//!
//! SCENE is an OBJ path, `sphere:N` (a UV sphere of about N triangles with a bumpy radius) or
//! `soup:N` (N random small triangles in a unit cube). Options: `--adapter NAME`, `--software`
//! (allow lavapipe), `--rays N`, `--batch N`, `--slots N`, `--reps N`, `--workers N`,
//! `--batches A,B,..`, `--slot-list A,B,..`, `--wave N`, `--layout cwbvh|bvh2|both` (node layouts
//! `agree`, `kernel` and `sweep` run, one after the other; default cwbvh),
//! `--max-binding-bytes N` (split scene arrays over bindings of at most N bytes), `--reference
//! bvh2|cwbvh|wide8` (the CPU layout `agree` compares with; default the one sharing the kernel's
//! box test, `agreement::reference_kind`). Exit status 1 when `agree` finds a disagreement or a
//! required adapter is missing.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::Vec3;
use tandem::accel::{Bvh, BvhKind};
use tandem::geometry::{Hit, Ray};
use tandem::tracer::{RayBatch, Tracer};
use tandem_gpu::agreement::{self, bounds, Rng};
use tandem_gpu::{GpuLayout, GpuOptions, GpuTracer};

struct Args {
    cmd: String,
    scenes: Vec<String>,
    options: GpuOptions,
    rays: usize,
    reps: usize,
    workers: usize,
    batches: Vec<usize>,
    slot_list: Vec<usize>,
    /// Rays per worker batch in `sweep` (default: the slot size).
    wave: Option<usize>,
    /// Node layouts to run.
    layouts: Vec<GpuLayout>,
    /// CPU layout `agree` compares with (default: `agreement::reference_kind`).
    reference: Option<BvhKind>,
}

fn parse() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let cmd = it
        .next()
        .ok_or("usage: tandem-gpu-bench adapters|agree|kernel|latency|sweep")?;
    let mut a = Args {
        cmd,
        scenes: Vec::new(),
        options: GpuOptions::default(),
        rays: 1 << 20,
        reps: 3,
        workers: 1,
        batches: vec![1 << 12, 1 << 14, 1 << 16, 1 << 18, 1 << 20],
        slot_list: vec![1, 2, 3, 4],
        wave: None,
        layouts: vec![GpuLayout::default()],
        reference: None,
    };
    let list = |s: String| -> Result<Vec<usize>, String> {
        s.split(',')
            .map(|x| x.parse().map_err(|e| format!("{x}: {e}")))
            .collect()
    };
    while let Some(arg) = it.next() {
        let mut val = || it.next().ok_or(format!("{arg} needs a value"));
        let num = |v: String| v.parse::<usize>().map_err(|e| format!("{v}: {e}"));
        match arg.as_str() {
            "--adapter" => a.options.adapter = Some(val()?),
            "--software" => a.options.allow_software = true,
            "--rays" => a.rays = num(val()?)?,
            "--batch" => a.options.batch_size = num(val()?)?,
            "--slots" => a.options.slots = num(val()?)?,
            "--reps" => a.reps = num(val()?)?,
            "--workers" => a.workers = num(val()?)?,
            "--batches" => a.batches = list(val()?)?,
            "--slot-list" => a.slot_list = list(val()?)?,
            "--wave" => a.wave = Some(num(val()?)?),
            "--layout" => {
                let v = val()?;
                a.layouts = if v == "both" {
                    GpuLayout::ALL.to_vec()
                } else {
                    vec![v.parse()?]
                };
            }
            "--reference" => a.reference = Some(val()?.parse()?),
            "--max-binding-bytes" => a.options.max_binding_bytes = Some(num(val()?)? as u64),
            s if s.starts_with("--") => return Err(format!("unknown option {s}")),
            s => a.scenes.push(s.to_string()),
        }
    }
    Ok(a)
}

/// Triangles of a scene argument.
fn load(scene: &str) -> Result<Vec<[Vec3; 3]>, String> {
    if let Some(n) = scene.strip_prefix("sphere:") {
        let n: usize = n.parse().map_err(|e| format!("{scene}: {e}"))?;
        // rings × segments × 2 ≈ n, with segments = 2 rings.
        let rings = ((n as f64 / 4.0).sqrt().ceil() as usize).max(2);
        let segs = 2 * rings;
        let p = |i: usize, j: usize| {
            let th = std::f32::consts::PI * i as f32 / rings as f32;
            let ph = std::f32::consts::TAU * j as f32 / segs as f32;
            let r = 1.0 + 0.05 * (7.0 * th).sin() * (5.0 * ph).cos();
            Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()) * r
        };
        let mut tris = Vec::new();
        for i in 0..rings {
            for j in 0..segs {
                let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
                for t in [[a, b, c], [a, c, d]] {
                    let tri = tandem::geometry::triangle::Triangle::new(t[0], t[1], t[2]);
                    if tri.is_valid() {
                        tris.push(t);
                    }
                }
            }
        }
        return Ok(tris);
    }
    if let Some(n) = scene.strip_prefix("soup:") {
        let n: usize = n.parse().map_err(|e| format!("{scene}: {e}"))?;
        let mut rng = Rng(42);
        let size = 2.0 / (n as f32).cbrt();
        return Ok((0..n)
            .map(|_| {
                let c = rng.in_box(Vec3::ZERO, Vec3::ONE);
                [c, c + rng.unit() * size, c + rng.unit() * size]
            })
            .collect());
    }
    agreement::load_obj(Path::new(scene))
}

fn tracer(bvh: &Arc<Bvh>, options: &GpuOptions) -> Result<GpuTracer, String> {
    GpuTracer::new(bvh.clone(), options.clone()).map_err(|e| e.to_string())
}

/// A tracer with `layout`, after printing what it uploaded (to stderr).
fn tracer_with(
    scene: &str,
    bvh: &Arc<Bvh>,
    options: &GpuOptions,
    layout: GpuLayout,
) -> Result<GpuTracer, String> {
    let g = tracer(
        bvh,
        &GpuOptions {
            layout,
            ..options.clone()
        },
    )?;
    let s = g.scene();
    eprintln!(
        "{scene}: layout {layout}: {} nodes × {} B + {} triangles × {} B = {:.2} MiB \
         ({:.1} B per input triangle), depth {}, {} + {} bindings, built in {:.0} ms; adapter {}",
        s.nodes,
        s.node_bytes,
        s.triangles,
        s.triangle_bytes,
        s.bytes() as f64 / (1 << 20) as f64,
        s.bytes() as f64 / bvh.input_count().max(1) as f64,
        s.depth,
        s.node_bindings,
        s.triangle_bindings,
        s.build.as_secs_f64() * 1e3,
        g.name()
    );
    Ok(g)
}

/// Coherent camera rays: a pinhole looking at the scene from outside, pixels in 8×8 tiles.
fn camera_rays(tris: &[[Vec3; 3]], n: usize) -> Vec<Ray> {
    let (lo, hi) = bounds(tris);
    let c = (lo + hi) * 0.5;
    let r = (hi - lo).length();
    let eye = c + Vec3::new(0.3, 0.4, 1.0).normalize() * r * 1.2;
    let fwd = (c - eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let side = ((n as f64).sqrt().ceil() as usize).div_ceil(8) * 8;
    let mut rays = Vec::with_capacity(n);
    'outer: for ty in (0..side).step_by(8) {
        for tx in (0..side).step_by(8) {
            for y in ty..ty + 8 {
                for x in tx..tx + 8 {
                    if rays.len() == n {
                        break 'outer;
                    }
                    let u = (x as f32 + 0.5) / side as f32 * 2.0 - 1.0;
                    let v = (y as f32 + 0.5) / side as f32 * 2.0 - 1.0;
                    let d = (fwd + right * u * 0.45 + up * v * 0.45).normalize();
                    rays.push(Ray::new(eye, d, 0.0, f32::INFINITY));
                }
            }
        }
    }
    rays
}

/// Incoherent rays: random origins in the scene's box, random directions.
fn random_rays(tris: &[[Vec3; 3]], n: usize, seed: u64) -> Vec<Ray> {
    let (lo, hi) = bounds(tris);
    let mut rng = Rng(seed);
    (0..n)
        .map(|_| Ray::new(rng.in_box(lo, hi), rng.unit(), 0.0, f32::INFINITY))
        .collect()
}

/// Shadow rays: the same rays bounded at half the scene's diagonal (coherent: camera rays).
fn bounded(rays: &[Ray], tris: &[[Vec3; 3]]) -> Vec<Ray> {
    let (lo, hi) = bounds(tris);
    let half = (hi - lo).length() * 0.5;
    rays.iter()
        .map(|r| Ray {
            tmin: 1e-4,
            tmax: half,
            ..*r
        })
        .collect()
}

/// Rays/s of `reps` synchronous traces of `batch` (after one warm-up), by wall time and by the
/// kernels' timestamps.
fn time_trace(g: &GpuTracer, batch: &RayBatch, reps: usize) -> (f64, Option<f64>) {
    let mut b = batch.clone();
    g.trace(&mut b);
    let before = g.stats();
    let start = Instant::now();
    for _ in 0..reps {
        b.hits.clear();
        b.occluded.clear();
        g.trace(&mut b);
    }
    let wall = start.elapsed().as_secs_f64();
    let after = g.stats();
    let n = (batch.len() * reps) as f64;
    let kernel = match (before.kernel, after.kernel) {
        (Some(a), Some(b)) if b > a => Some(n / (b - a).as_secs_f64()),
        _ => None,
    };
    (n / wall, kernel)
}

fn cpu_rays_per_s(bvh: &Bvh, batch: &RayBatch) -> f64 {
    let n = batch.len().min(200_000);
    let nc = batch.closest.len().min(n);
    let ns = batch.shadow.len().min(n - nc);
    let mut hits = vec![Hit::MISS; nc];
    let mut occ = vec![0; ns];
    let start = Instant::now();
    bvh.intersect_batch(&batch.closest[..nc], &mut hits);
    bvh.occluded_batch(&batch.shadow[..ns], &mut occ);
    (nc + ns) as f64 / start.elapsed().as_secs_f64()
}

fn kernel(a: &Args) -> Result<(), String> {
    println!(
        "| scene | triangles | layout | rays | kind | GPU wall Mrays/s | GPU kernel Mrays/s | CPU 1-thread Mrays/s |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    // A scene or layout that fails (too deep, too large) is reported and skipped, so that one
    // device run still measures the rest.
    let mut failed = Vec::new();
    for scene in &a.scenes {
        let tris = load(scene)?;
        let bvh = Arc::new(Bvh::build(&tris, BvhKind::Cwbvh));
        for &layout in &a.layouts {
            if let Err(e) = kernel_layout(a, scene, &tris, &bvh, layout) {
                eprintln!("FAILED: {scene}, layout {layout}: {e}");
                failed.push(format!("{scene} ({layout}): {e}"));
            }
        }
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(failed.join("; "))
    }
}

fn kernel_layout(
    a: &Args,
    scene: &str,
    tris: &[[Vec3; 3]],
    bvh: &Arc<Bvh>,
    layout: GpuLayout,
) -> Result<(), String> {
    {
        let g = tracer_with(scene, bvh, &a.options, layout)?;
        let si = g.scene();
        // The layout column says when the arrays are split over several bindings.
        let layout_col = if si.node_bindings + si.triangle_bindings > 2 {
            format!(
                "{layout}, split {}+{} bindings",
                si.node_bindings, si.triangle_bindings
            )
        } else {
            layout.to_string()
        };
        let cam = camera_rays(tris, a.rays);
        let rnd = random_rays(tris, a.rays, 7);
        for (kind, batch) in [
            (
                "closest coherent",
                RayBatch {
                    closest: cam.clone(),
                    ..Default::default()
                },
            ),
            (
                "closest incoherent",
                RayBatch {
                    closest: rnd.clone(),
                    ..Default::default()
                },
            ),
            (
                "occlusion coherent",
                RayBatch {
                    shadow: bounded(&cam, tris),
                    ..Default::default()
                },
            ),
            (
                "occlusion incoherent",
                RayBatch {
                    shadow: bounded(&rnd, tris),
                    ..Default::default()
                },
            ),
        ] {
            let (wall, kern) = time_trace(&g, &batch, a.reps);
            let cpu = cpu_rays_per_s(bvh, &batch);
            println!(
                "| {scene} | {} | {layout_col} | {} | {kind} | {:.2} | {} | {:.2} |",
                tris.len(),
                batch.len(),
                wall / 1e6,
                kern.map_or("n/a".into(), |k| format!("{:.2}", k / 1e6)),
                cpu / 1e6
            );
        }
        if g.fell_back() {
            return Err(format!("the GPU failed: {:?}", g.failure()));
        }
    }
    Ok(())
}

fn latency(a: &Args) -> Result<(), String> {
    let scene = a.scenes.first().ok_or("latency needs a scene")?;
    let tris = load(scene)?;
    let bvh = Arc::new(Bvh::build(&tris, BvhKind::Cwbvh));
    let g = tracer_with(scene, &bvh, &a.options, a.layouts[0])?;
    println!("| rays per batch | median round trip µs | min µs | max µs |");
    println!("|---|---|---|---|");
    for n in [1usize, 1024, 16384, 65536] {
        let batch = RayBatch {
            closest: random_rays(&tris, n, 3),
            ..Default::default()
        };
        let mut times: Vec<Duration> = (0..a.reps.max(5) + 1)
            .map(|_| {
                let mut b = batch.clone();
                let start = Instant::now();
                g.trace(&mut b);
                start.elapsed()
            })
            .skip(1)
            .collect();
        times.sort();
        println!(
            "| {n} | {:.0} | {:.0} | {:.0} |",
            times[times.len() / 2].as_secs_f64() * 1e6,
            times[0].as_secs_f64() * 1e6,
            times[times.len() - 1].as_secs_f64() * 1e6
        );
    }
    Ok(())
}

/// Pipeline throughput: `workers` threads each keep two batches of `wave` rays (default: the slot
/// size) in flight through their own queue until `rays` rays are traced.
fn sweep(a: &Args) -> Result<(), String> {
    let scene = a.scenes.first().ok_or("sweep needs a scene")?;
    let tris = load(scene)?;
    let bvh = Arc::new(Bvh::build(&tris, BvhKind::Cwbvh));
    let rays = random_rays(&tris, a.rays, 11);
    println!(
        "| layout | slot rays | slots | workers | wave rays | Mrays/s | busy % | driver wait % | copy-out ms | bytes up/ray | bytes down/ray | rays/submission |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for &layout in &a.layouts {
        for &batch in &a.batches {
            for &slots in &a.slot_list {
                let options = GpuOptions {
                    batch_size: batch,
                    slots,
                    layout,
                    ..a.options.clone()
                };
                let g = tracer(&bvh, &options)?;
                // Warm up (pipeline compilation, first-touch of buffers).
                let mut w = RayBatch {
                    closest: rays[..batch.min(rays.len())].to_vec(),
                    ..Default::default()
                };
                g.trace(&mut w);
                let before = g.stats();
                let start = Instant::now();
                std::thread::scope(|s| {
                    for k in 0..a.workers {
                        let (g, rays) = (&g, &rays);
                        s.spawn(move || {
                            let mut q = g.queue();
                            let per = rays.len() / a.workers;
                            let mine = &rays[k * per..(k + 1) * per];
                            let mut spare: Vec<RayBatch> = Vec::new();
                            for (tag, chunk) in mine.chunks(a.wave.unwrap_or(batch)).enumerate() {
                                let mut b = spare.pop().unwrap_or_default();
                                b.clear();
                                b.closest.extend_from_slice(chunk);
                                q.submit(tag, b);
                                while q.in_flight() >= 2 {
                                    if let Some((_, b)) = q.receive() {
                                        spare.push(b);
                                    }
                                }
                            }
                            while q.receive().is_some() {}
                        });
                    }
                });
                let wall = start.elapsed();
                let st = g.stats();
                let n = (st.closest_rays + st.shadow_rays
                    - before.closest_rays
                    - before.shadow_rays) as f64;
                println!(
                "| {layout} | {batch} | {slots} | {} | {} | {:.2} | {:.0} | {:.0} | {:.1} | {:.1} | {:.1} | {:.0} |",
                a.workers,
                a.wave.unwrap_or(batch),
                n / wall.as_secs_f64() / 1e6,
                100.0 * (st.busy - before.busy).as_secs_f64() / wall.as_secs_f64(),
                100.0 * (st.wait - before.wait).as_secs_f64() / wall.as_secs_f64(),
                (st.copy_out - before.copy_out).as_secs_f64() * 1e3,
                (st.bytes_up - before.bytes_up) as f64 / n,
                (st.bytes_down - before.bytes_down) as f64 / n,
                n / (st.submissions - before.submissions).max(1) as f64,
            );
            }
        }
    }
    Ok(())
}

fn agree(a: &Args) -> Result<(), String> {
    let mut failed = false;
    for scene in &a.scenes {
        let tris = load(scene)?;
        for &layout in &a.layouts {
            // The CPU layout that shares this kernel's box test (agreement::reference_kind).
            let kind = a
                .reference
                .unwrap_or_else(|| agreement::reference_kind(layout));
            let bvh = Arc::new(Bvh::build(&tris, kind));
            let g = match tracer_with(scene, &bvh, &a.options, layout) {
                Ok(g) => g,
                Err(e) => {
                    println!("FAILED: {scene}, layout {layout}: {e}");
                    failed = true;
                    continue;
                }
            };
            println!(
                "{scene}: {} triangles, layout {layout} against the CPU's {kind:?}, adapter {}",
                tris.len(),
                g.name()
            );
            let start = Instant::now();
            let (c, s) = agreement::random_rays(&tris, a.rays, 10);
            let r = agreement::agree(&bvh, &g, &tris, c, s);
            println!("{}", r.summary(&format!("{scene}, {layout}, random")));
            if let Err(e) = r.verdict("random", 1e-4) {
                println!("FAILED: {e}");
                failed = true;
            }
            let (c, s) = agreement::hard_rays(&bvh, &tris, 20_000, 11);
            let r = agreement::agree(&bvh, &g, &tris, c, s);
            println!("{}", r.summary(&format!("{scene}, {layout}, hard cases")));
            if let Err(e) = r.verdict("hard cases", 0.02) {
                println!("FAILED: {e}");
                failed = true;
            }
            println!("  {:.2?}; {:?}", start.elapsed(), g.stats());
        }
    }
    if failed {
        return Err("CPU and GPU disagree".into());
    }
    println!("AGREEMENT OK");
    Ok(())
}

fn main() {
    let result = parse().and_then(|a| match a.cmd.as_str() {
        "adapters" => {
            for i in tandem_gpu::adapters() {
                println!(
                    "{} | {:?} | {:?} | driver {} {} | software: {}",
                    i.name,
                    i.device_type,
                    i.backend,
                    i.driver,
                    i.driver_info,
                    tandem_gpu::is_software(&i)
                );
            }
            println!(
                "hardware adapter available: {}",
                tandem_gpu::hardware_adapter_available()
            );
            Ok(())
        }
        "agree" => agree(&a),
        "kernel" => kernel(&a),
        "latency" => latency(&a),
        "sweep" => sweep(&a),
        c => Err(format!("unknown command {c}")),
    });
    if let Err(e) = result {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
