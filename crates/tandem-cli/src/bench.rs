//! `tandem bench`: the same scene and seed rendered by several techniques in several modes,
//! one table.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Result};
use clap::Args;
use tandem::accel::{Bvh, BvhKind};
use tandem::film::{peak_radiance, Film};
use tandem::integrator::{render, RenderControl, RenderOptions, RenderStats};
use tandem::interaction::ShadingScene;

use crate::mode::{make_tracer, GpuArgs, Mode};

/// Arguments of `tandem bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Scene file (.toml) or model (.obj).
    pub scene: PathBuf,
    /// Modes to compare, comma-separated (cpu, hybrid); the first is each technique's baseline.
    #[arg(long, value_delimiter = ',', default_value = "cpu")]
    pub modes: Vec<String>,
    /// Techniques to compare, comma-separated (pt, lt, bdpt); default: the one --integrator or
    /// the scene file names.
    #[arg(long, value_delimiter = ',', value_parser = crate::render::parse_integrator)]
    pub integrators: Vec<tandem::scene::IntegratorKind>,
    /// Worker threads, 0 to 1024; 0 (the default) uses every core.
    #[arg(long, value_parser = crate::render::threads_parser())]
    pub threads: Option<usize>,
    /// Overrides of the scene's render settings (every mode gets the same).
    #[command(flatten)]
    pub settings: crate::render::Overrides,
    /// GPU settings for hybrid mode.
    #[command(flatten)]
    pub gpu: GpuArgs,
    /// Runs per mode; the table reports the median.
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Paths per wave (1 to 1048576; larger values are clamped).
    #[arg(long, default_value_t = 4096)]
    pub wave_size: usize,
    /// Shade every vertex with the generic per-lane code, also those a lane kernel would shade
    /// (the image is the same; for comparing the two).
    #[arg(long)]
    pub scalar_shading: bool,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

struct ModeResult {
    mode: String,
    /// Speed-up over the first mode of the same technique, and that mode's Amdahl bound.
    speedup: f64,
    amdahl: f64,
    stats: RenderStats,
    /// Median over the repeats of samples per second of process CPU time (all threads), which
    /// a busy machine disturbs much less than wall-clock rates; `None` without schedstat.
    samples_per_cpu_second: Option<f64>,
}

/// Share of worker time spent inside the tracer (CPU mode: traversal in the worker).
fn trace_share(s: &RenderStats) -> f64 {
    let worker = s.wall.as_secs_f64() * s.threads as f64;
    (s.totals.submit_time + s.totals.wait_time).as_secs_f64() / worker.max(1e-12)
}

fn shade_share(s: &RenderStats) -> f64 {
    let worker = s.wall.as_secs_f64() * s.threads as f64;
    s.totals.shade_time.as_secs_f64() / worker.max(1e-12)
}

/// Share of the rays that are shadow rays: light samples and, for the bidirectional
/// techniques, the connections between subpaths and to the lens.
fn connection_share(s: &RenderStats) -> f64 {
    let t = &s.totals;
    t.shadow_rays as f64 / (t.closest_rays + t.shadow_rays).max(1) as f64
}

/// Worker time per sample, microseconds: (shading, tracing).
fn per_sample_micros(s: &RenderStats) -> (f64, f64) {
    let t = &s.totals;
    let n = t.samples.max(1) as f64;
    (
        1e6 * t.shade_time.as_secs_f64() / n,
        1e6 * (t.submit_time + t.wait_time).as_secs_f64() / n,
    )
}

use crate::cpu_time::process_cpu_seconds;

/// Runs `tandem bench`.
pub fn run(args: BenchArgs) -> Result<()> {
    let scene = crate::render::load_scene(&args.scene, &args.settings)?;
    let settings = scene.settings.clone();
    let shading = ShadingScene::new(&scene);
    let bvh = std::sync::Arc::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    let options = RenderOptions {
        threads: crate::render::threads_or_all(args.threads),
        time_limit: args.settings.time.map(Duration::from_secs_f64),
        wave_size: args.wave_size.max(1),
        wide_shading: !args.scalar_shading,
        ..RenderOptions::default()
    };
    let techniques = if args.integrators.is_empty() {
        vec![settings.integrator]
    } else {
        args.integrators.clone()
    };
    let mut modes = Vec::new();
    for mode in &args.modes {
        let m = match mode.as_str() {
            "cpu" => Mode::Cpu,
            "hybrid" => Mode::Hybrid,
            "auto" => Mode::Auto,
            other => bail!("unknown mode '{other}' (known: cpu, hybrid, auto)"),
        };
        let (active, note) = make_tracer(m, &args.gpu, bvh.clone())?;
        eprintln!("{note}");
        modes.push((mode.clone(), active));
    }
    let mut results: Vec<ModeResult> = Vec::new();
    for &technique in &techniques {
        let mut settings = settings.clone();
        settings.integrator = technique;
        let first = results.len();
        for (mode, active) in &modes {
            let tracer = active.as_tracer();
            let mut per_cpu_second = Vec::new();
            let mut runs: Vec<RenderStats> = (0..args.repeat.max(1))
                .map(|_| {
                    let film =
                        Film::with_peak(settings.width, settings.height, peak_radiance(&scene));
                    let cpu0 = process_cpu_seconds();
                    let stats = render(
                        &shading,
                        &settings,
                        tracer,
                        &film,
                        &options,
                        &RenderControl::default(),
                    );
                    if let (Some(a), Some(b)) = (cpu0, process_cpu_seconds()) {
                        per_cpu_second.push(stats.totals.samples as f64 / (b - a).max(1e-9));
                    }
                    stats
                })
                .collect();
            runs.sort_by(|a, b| a.samples_per_second().total_cmp(&b.samples_per_second()));
            let median = runs.swap_remove(runs.len() / 2);
            per_cpu_second.sort_by(f64::total_cmp);
            let (speedup, amdahl) = match results.get(first) {
                Some(base) => (
                    median.samples_per_second() / base.stats.samples_per_second(),
                    base.amdahl,
                ),
                // Amdahl: a tracer of zero cost would remove the baseline's tracing share of
                // worker time.
                None => (1.0, 1.0 / (1.0 - trace_share(&median)).max(1e-9)),
            };
            results.push(ModeResult {
                mode: mode.clone(),
                speedup,
                amdahl,
                stats: median,
                samples_per_cpu_second: per_cpu_second.get(per_cpu_second.len() / 2).copied(),
            });
        }
    }
    let base = &results[0].stats;
    if args.json {
        let rows: Vec<serde_json::Value> = results
            .iter()
            .map(|r| {
                let s = &r.stats;
                let (shade_us, trace_us) = per_sample_micros(s);
                serde_json::json!({
                    "integrator": s.integrator.name(),
                    "mode": r.mode,
                    "tracer": s.tracer,
                    "wide_shading": s.wide_shading,
                    "lanes": s.lanes,
                    "isa": tandem::isa::active().name(),
                    "threads": s.threads,
                    "seconds": s.wall.as_secs_f64(),
                    "samples": s.totals.samples,
                    "samples_per_second": s.samples_per_second(),
                    "samples_per_cpu_second": r.samples_per_cpu_second,
                    "rays_per_second": s.rays_per_second(),
                    "batches": s.totals.batches,
                    "mean_batch_size": s.mean_batch_size(),
                    "shading_share": shade_share(s),
                    "tracing_share": trace_share(s),
                    "connection_ray_share": connection_share(s),
                    "shading_micros_per_sample": shade_us,
                    "tracing_micros_per_sample": trace_us,
                    "speedup": r.speedup,
                    "amdahl_bound": r.amdahl,
                    "share_of_amdahl_bound": r.speedup / r.amdahl,
                })
            })
            .collect();
        let doc = serde_json::json!({
            "scene": scene.source.display().to_string(),
            "width": settings.width, "height": settings.height,
            "spp": if args.settings.time.is_some() && args.settings.spp.is_none() { serde_json::Value::Null } else { settings.spp.into() },
            "max_depth": settings.max_depth,
            "rr_depth": settings.rr_depth,
            "seed": settings.seed,
            "repeat": args.repeat,
            "runs": rows,
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
        return Ok(());
    }
    println!(
        "bench {} at {}×{}, max depth {}, roulette {}, {} threads, median of {}",
        scene.source.display(),
        settings.width,
        settings.height,
        settings.max_depth,
        settings.rr_depth.map_or("off".into(), |d| d.to_string()),
        options.threads,
        args.repeat
    );
    println!(
        "shading: {}",
        crate::render::shading_note(base.lanes, base.wide_shading, Some(&base.totals))
    );
    println!(
        "{:<5} {:<8} {:>9} {:>11} {:>14} {:>9} {:>7} {:>13} {:>8} {:>8} {:>8} {:>9}",
        "tech",
        "mode",
        "seconds",
        "Msamples/s",
        "Msamples/CPU-s",
        "Mrays/s",
        "conn %",
        "µs/spl sh+tr",
        "speedup",
        "shade %",
        "trace %",
        "of bound"
    );
    for r in &results {
        let s = &r.stats;
        let (shade_us, trace_us) = per_sample_micros(s);
        println!(
            "{:<5} {:<8} {:>9.3} {:>11.3} {:>14} {:>9.3} {:>7.1} {:>13} {:>7.2}× {:>8.1} {:>8.1} {:>8.1}%",
            s.integrator.name(),
            r.mode,
            s.wall.as_secs_f64(),
            s.samples_per_second() / 1e6,
            r.samples_per_cpu_second
                .map_or("-".into(), |v| format!("{:.3}", v / 1e6)),
            s.rays_per_second() / 1e6,
            100.0 * connection_share(s),
            format!("{shade_us:.2}+{trace_us:.2}"),
            r.speedup,
            100.0 * shade_share(s),
            100.0 * trace_share(s),
            100.0 * r.speedup / r.amdahl
        );
    }
    println!(
        "Msamples/CPU-s: samples per second of the process's CPU time (all threads), less \
         disturbed by a busy machine than wall-clock rates"
    );
    println!(
        "conn %: shadow rays (light samples, subpath and lens connections) among all rays; \
         µs/spl: worker time per sample shading + tracing"
    );
    for r in results.iter().filter(|r| r.speedup == 1.0) {
        println!(
            "Amdahl bound of {} (zero-cost tracer, from the {} run): {:.2}×",
            r.stats.integrator.name(),
            r.mode,
            r.amdahl
        );
    }
    Ok(())
}
