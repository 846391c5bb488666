//! `tandem bench`: the same seed rendered by several techniques, modes and shading
//! variants, for one scene or several compared side by side, in one table.
//!
//! Every configuration runs once per round and the rounds repeat (`--repeat`), so a machine
//! that slows down for a while slows every configuration alike; the table reports each one's
//! median.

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
    /// Scene files (.toml) or models (.obj); several are compared side by side, each with the
    /// same techniques, modes and shading (for example a scene with and without one effect).
    #[arg(required = true, num_args = 1..)]
    pub scenes: Vec<PathBuf>,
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
    /// Rounds: every configuration runs once per round; the table reports the median.
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Paths per wave (1 to 1048576; larger values are clamped).
    #[arg(long, default_value_t = 4096)]
    pub wave_size: usize,
    /// Shade every vertex with the generic per-lane code, also those a lane kernel would shade
    /// (the image is the same; for comparing the two). The same as `--shading generic`.
    #[arg(long)]
    pub scalar_shading: bool,
    /// Shading variants to compare, comma-separated: `lanes` (lane kernels where a vertex's
    /// BSDF has one, the rest by the generic per-lane code) and `generic` (every vertex by the
    /// generic code); the images are the same.
    #[arg(long, value_delimiter = ',', default_value = "lanes", value_parser = ["lanes", "generic"])]
    pub shading: Vec<String>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

struct ModeResult {
    /// The scene's file name, shown where several scenes are compared.
    scene: String,
    mode: String,
    shading: String,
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

/// Rays traced per sample (closest hits and shadow rays).
fn rays_per_sample(s: &RenderStats) -> f64 {
    let t = &s.totals;
    (t.closest_rays + t.shadow_rays) as f64 / t.samples.max(1) as f64
}

/// Vertices shaded per sample, and the share of them a lane kernel shaded.
fn vertices(s: &RenderStats) -> (f64, f64) {
    let t = &s.totals;
    let all = t.lane_vertices + t.generic_vertices;
    (
        all as f64 / t.samples.max(1) as f64,
        t.lane_vertices as f64 / all.max(1) as f64,
    )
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

/// One scene loaded and prepared for rendering.
struct Prepared<'a> {
    name: String,
    scene: &'a tandem::scene::Scene,
    shading: ShadingScene<'a>,
    /// One tracer per mode, in `--modes` order.
    tracers: Vec<(String, crate::mode::ActiveTracer)>,
}

/// One configuration: a scene, a technique, a mode and a shading variant.
struct Config {
    scene: usize,
    technique: tandem::scene::IntegratorKind,
    mode: usize,
    generic: bool,
    runs: Vec<RenderStats>,
    per_cpu_second: Vec<f64>,
}

/// Runs `tandem bench`.
pub fn run(args: BenchArgs) -> Result<()> {
    let mut modes = Vec::new();
    for mode in &args.modes {
        modes.push(match mode.as_str() {
            "cpu" => Mode::Cpu,
            "hybrid" => Mode::Hybrid,
            "auto" => Mode::Auto,
            other => bail!("unknown mode '{other}' (known: cpu, hybrid, auto)"),
        });
    }
    let shading_variants: Vec<bool> = if args.scalar_shading {
        vec![true]
    } else {
        let mut v: Vec<bool> = args.shading.iter().map(|s| s == "generic").collect();
        v.dedup();
        v
    };
    let scenes = args
        .scenes
        .iter()
        .map(|path| crate::render::load_scene(path, &args.settings))
        .collect::<Result<Vec<_>>>()?;
    let mut prepared = Vec::new();
    for (path, scene) in args.scenes.iter().zip(&scenes) {
        let shading = ShadingScene::new(scene);
        let bvh = std::sync::Arc::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
        let mut tracers = Vec::new();
        for (name, &m) in args.modes.iter().zip(&modes) {
            let (active, note) = make_tracer(m, &args.gpu, bvh.clone())?;
            if prepared.is_empty() {
                eprintln!("{note}");
            }
            tracers.push((name.clone(), active));
        }
        let name = path.file_stem().map_or_else(
            || path.display().to_string(),
            |s| s.to_string_lossy().into(),
        );
        prepared.push(Prepared {
            name,
            scene,
            shading,
            tracers,
        });
    }
    let threads = crate::render::threads_or_all(args.threads);
    let options = |generic: bool| RenderOptions {
        threads,
        time_limit: args.settings.time.map(Duration::from_secs_f64),
        wave_size: args.wave_size.max(1),
        wide_shading: !generic,
        ..RenderOptions::default()
    };
    let mut configs = Vec::new();
    for (i, p) in prepared.iter().enumerate() {
        let techniques = if args.integrators.is_empty() {
            vec![p.scene.settings.integrator]
        } else {
            args.integrators.clone()
        };
        for &technique in &techniques {
            for mode in 0..p.tracers.len() {
                for &generic in &shading_variants {
                    configs.push(Config {
                        scene: i,
                        technique,
                        mode,
                        generic,
                        runs: Vec::new(),
                        per_cpu_second: Vec::new(),
                    });
                }
            }
        }
    }
    // Rounds: every configuration once per round, so that a slow spell of a shared machine
    // slows every configuration alike.
    for _ in 0..args.repeat.max(1) {
        for c in &mut configs {
            let p = &prepared[c.scene];
            let mut settings = p.scene.settings.clone();
            settings.integrator = c.technique;
            let film = Film::with_peak(settings.width, settings.height, peak_radiance(p.scene));
            let cpu0 = process_cpu_seconds();
            let stats = render(
                &p.shading,
                &settings,
                p.tracers[c.mode].1.as_tracer(),
                &film,
                &options(c.generic),
                &RenderControl::default(),
            );
            if let (Some(a), Some(b)) = (cpu0, process_cpu_seconds()) {
                c.per_cpu_second
                    .push(stats.totals.samples as f64 / (b - a).max(1e-9));
            }
            c.runs.push(stats);
        }
    }
    let mut results: Vec<ModeResult> = Vec::new();
    // The baseline of each configuration: the first one of the same scene and technique.
    let mut baseline: Option<(usize, tandem::scene::IntegratorKind, usize)> = None;
    for c in &mut configs {
        c.runs
            .sort_by(|a, b| a.samples_per_second().total_cmp(&b.samples_per_second()));
        let median = c.runs.swap_remove(c.runs.len() / 2);
        c.per_cpu_second.sort_by(f64::total_cmp);
        let (speedup, amdahl) = match baseline {
            Some((scene, technique, first)) if scene == c.scene && technique == c.technique => {
                let base: &ModeResult = &results[first];
                (
                    median.samples_per_second() / base.stats.samples_per_second(),
                    base.amdahl,
                )
            }
            // Amdahl: a tracer of zero cost would remove the baseline's tracing share of
            // worker time.
            _ => {
                baseline = Some((c.scene, c.technique, results.len()));
                (1.0, 1.0 / (1.0 - trace_share(&median)).max(1e-9))
            }
        };
        results.push(ModeResult {
            scene: prepared[c.scene].name.clone(),
            mode: prepared[c.scene].tracers[c.mode].0.clone(),
            shading: if c.generic { "generic" } else { "lanes" }.into(),
            speedup,
            amdahl,
            stats: median,
            samples_per_cpu_second: c.per_cpu_second.get(c.per_cpu_second.len() / 2).copied(),
        });
    }
    // Cost relative to the first row, per CPU-second where the system gives it.
    let relative =
        |r: &ModeResult| match (r.samples_per_cpu_second, results[0].samples_per_cpu_second) {
            (Some(a), Some(b)) => b / a,
            _ => results[0].stats.samples_per_second() / r.stats.samples_per_second(),
        };
    let first = &prepared[0].scene;
    let settings = &first.settings;
    if args.json {
        let rows: Vec<serde_json::Value> = results
            .iter()
            .map(|r| {
                let s = &r.stats;
                let (shade_us, trace_us) = per_sample_micros(s);
                let (verts, lane) = vertices(s);
                serde_json::json!({
                    "scene": r.scene,
                    "integrator": s.integrator.name(),
                    "mode": r.mode,
                    "shading": r.shading,
                    "tracer": s.tracer,
                    "wide_shading": s.wide_shading,
                    "lanes": s.lanes,
                    "isa": tandem::isa::active().name(),
                    "threads": s.threads,
                    "seconds": s.wall.as_secs_f64(),
                    "samples": s.totals.samples,
                    "samples_per_second": s.samples_per_second(),
                    "samples_per_cpu_second": r.samples_per_cpu_second,
                    "cost_relative_to_first": relative(r),
                    "rays_per_second": s.rays_per_second(),
                    "rays_per_sample": rays_per_sample(s),
                    "closest_rays": s.totals.closest_rays,
                    "shadow_rays": s.totals.shadow_rays,
                    "vertices_per_sample": verts,
                    "lane_vertex_share": lane,
                    "lane_vertices": s.totals.lane_vertices,
                    "generic_vertices": s.totals.generic_vertices,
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
            "scenes": prepared.iter().map(|p| p.scene.source.display().to_string()).collect::<Vec<_>>(),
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
    let names: Vec<String> = prepared
        .iter()
        .map(|p| p.scene.source.display().to_string())
        .collect();
    println!(
        "bench {} at {}×{}, max depth {}, roulette {}, {} threads, median of {} rounds",
        names.join(", "),
        settings.width,
        settings.height,
        settings.max_depth,
        settings.rr_depth.map_or("off".into(), |d| d.to_string()),
        threads,
        args.repeat
    );
    let base = &results[0].stats;
    println!(
        "shading: {}",
        crate::render::shading_note(
            base.lanes,
            base.wide_shading,
            Some(&base.totals),
            base.integrator
        )
    );
    let several_scenes = prepared.len() > 1;
    let several_shadings = shading_variants.len() > 1;
    let scene_width = results
        .iter()
        .map(|r| r.scene.chars().count())
        .max()
        .unwrap_or(5)
        .max(5);
    let lead = |scene: &str, shading: &str| {
        let mut s = String::new();
        if several_scenes {
            s += &format!("{scene:<scene_width$} ");
        }
        if several_shadings {
            s += &format!("{shading:<7} ");
        }
        s
    };
    println!(
        "{}{:<5} {:<8} {:>9} {:>11} {:>14} {:>7} {:>9} {:>8} {:>6} {:>7} {:>13} {:>8} {:>8} {:>8} {:>9}",
        lead("scene", "shading"),
        "tech",
        "mode",
        "seconds",
        "Msamples/s",
        "Msamples/CPU-s",
        "cost",
        "Mrays/s",
        "rays/spl",
        "lane %",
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
        let (_, lane) = vertices(s);
        println!(
            "{}{:<5} {:<8} {:>9.3} {:>11.3} {:>14} {:>6.2}× {:>9.3} {:>8.2} {:>6.1} {:>7.1} {:>13} {:>7.2}× {:>8.1} {:>8.1} {:>8.1}%",
            lead(&r.scene, &r.shading),
            s.integrator.name(),
            r.mode,
            s.wall.as_secs_f64(),
            s.samples_per_second() / 1e6,
            r.samples_per_cpu_second
                .map_or("-".into(), |v| format!("{:.3}", v / 1e6)),
            relative(r),
            s.rays_per_second() / 1e6,
            rays_per_sample(s),
            100.0 * lane,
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
         disturbed by a busy machine than wall-clock rates; cost: time per sample relative to \
         the first row (per CPU-second where known)"
    );
    println!(
        "rays/spl: rays traced per sample; lane %: vertices a lane kernel shaded; conn %: shadow \
         rays (light samples, subpath and lens connections) among all rays; µs/spl: worker time \
         per sample shading + tracing; speedup and of bound: against the first mode of the same \
         scene and technique"
    );
    for r in results.iter().filter(|r| r.speedup == 1.0) {
        println!(
            "Amdahl bound of {}{} (zero-cost tracer, from the {} run): {:.2}×",
            r.stats.integrator.name(),
            if several_scenes {
                format!(" on {}", r.scene)
            } else {
                String::new()
            },
            r.mode,
            r.amdahl
        );
    }
    Ok(())
}
