//! `tandem bench`: the same scene and seed rendered in several modes, one table.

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
    /// Modes to compare, comma-separated (cpu, hybrid); the first is the baseline.
    #[arg(long, value_delimiter = ',', default_value = "cpu")]
    pub modes: Vec<String>,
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
    let mut results = Vec::new();
    for mode in &args.modes {
        let m = match mode.as_str() {
            "cpu" => Mode::Cpu,
            "hybrid" => Mode::Hybrid,
            "auto" => Mode::Auto,
            other => bail!("unknown mode '{other}' (known: cpu, hybrid, auto)"),
        };
        let (active, note) = make_tracer(m, &args.gpu, bvh.clone())?;
        eprintln!("{note}");
        let tracer = active.as_tracer();
        let mut per_cpu_second = Vec::new();
        let mut runs: Vec<RenderStats> = (0..args.repeat.max(1))
            .map(|_| {
                let film = Film::with_peak(settings.width, settings.height, peak_radiance(&scene));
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
        results.push(ModeResult {
            mode: mode.clone(),
            stats: median,
            samples_per_cpu_second: per_cpu_second.get(per_cpu_second.len() / 2).copied(),
        });
    }
    let base = &results[0].stats;
    let base_sps = base.samples_per_second();
    // Amdahl: a tracer of zero cost would remove the baseline's tracing share of worker time.
    let amdahl = 1.0 / (1.0 - trace_share(base)).max(1e-9);
    if args.json {
        let rows: Vec<serde_json::Value> = results
            .iter()
            .map(|r| {
                let s = &r.stats;
                let speedup = s.samples_per_second() / base_sps;
                serde_json::json!({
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
                    "speedup": speedup,
                    "amdahl_bound": amdahl,
                    "share_of_amdahl_bound": speedup / amdahl,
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
        "{:<8} {:>10} {:>12} {:>14} {:>12} {:>9} {:>8} {:>8} {:>9}",
        "mode",
        "seconds",
        "Msamples/s",
        "Msamples/CPU-s",
        "Mrays/s",
        "speedup",
        "shade %",
        "trace %",
        "of bound"
    );
    for r in &results {
        let s = &r.stats;
        let speedup = s.samples_per_second() / base_sps;
        println!(
            "{:<8} {:>10.3} {:>12.3} {:>14} {:>12.3} {:>8.2}× {:>8.1} {:>8.1} {:>8.1}%",
            r.mode,
            s.wall.as_secs_f64(),
            s.samples_per_second() / 1e6,
            r.samples_per_cpu_second
                .map_or("-".into(), |v| format!("{:.3}", v / 1e6)),
            s.rays_per_second() / 1e6,
            speedup,
            100.0 * shade_share(s),
            100.0 * trace_share(s),
            100.0 * speedup / amdahl
        );
    }
    println!(
        "Msamples/CPU-s: samples per second of the process's CPU time (all threads), less \
         disturbed by a busy machine than wall-clock rates"
    );
    println!(
        "Amdahl bound (zero-cost tracer, from the {} run): {:.2}×",
        results[0].mode, amdahl
    );
    Ok(())
}
