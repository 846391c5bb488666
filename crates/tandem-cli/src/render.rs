//! `tandem render`.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use tandem::accel::{Bvh, BvhKind};
use tandem::film::{peak_radiance, Film};
use tandem::integrator::{render, RenderControl, RenderOptions, RenderStats, WorkerStats};
use tandem::interaction::ShadingScene;

use crate::mode::{make_tracer, ActiveTracer, GpuArgs, Mode};

/// Arguments of `tandem render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Scene file (.toml) or model (.obj).
    pub scene: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output EXR path; a PNG preview is written beside it (default: out/SCENE.exr).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overrides of the scene's render settings.
    #[command(flatten)]
    pub settings: Overrides,
    /// GPU settings for hybrid mode.
    #[command(flatten)]
    pub gpu: GpuArgs,
    /// Paths per wave (1 to 1048576; larger values are clamped).
    #[arg(long, default_value_t = 4096)]
    pub wave_size: usize,
    /// Waves per worker thread.
    #[arg(long, default_value_t = 2)]
    pub waves: usize,
    /// Shade every vertex with the generic per-lane code, also those a lane kernel would shade
    /// (the image is the same; for comparing the two).
    #[arg(long)]
    pub scalar_shading: bool,
    /// Exposure of the PNG preview in stops.
    #[arg(long, default_value_t = 0.0)]
    pub exposure: f32,
    /// Print no progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Where rays are traced: cpu, hybrid (GPU), or auto (hybrid if a hardware GPU exists).
    #[arg(long, value_enum, default_value_t = Mode::Auto)]
    pub mode: Mode,
}

fn default_out(scene: &Path) -> PathBuf {
    let stem = scene
        .file_stem()
        .map_or("render".into(), |s| s.to_string_lossy().into_owned());
    PathBuf::from("out").join(format!("{stem}.exr"))
}

/// How paths were shaded, in words: `lanes` paths per group with the instruction set of the hot
/// loops, and which kernels shaded the vertices (from a render's totals, when there is one).
pub fn shading_note(lanes: usize, lane_kernels: bool, totals: Option<&WorkerStats>) -> String {
    let isa = tandem::isa::active().name();
    let head = format!("{lanes} paths per group ({isa})");
    if !lane_kernels {
        return format!("{head}, every vertex by the generic per-lane code (--scalar-shading)");
    }
    match totals {
        Some(t) if t.lane_vertices + t.generic_vertices > 0 => {
            let all = (t.lane_vertices + t.generic_vertices) as f64;
            format!(
                "{head}: {:.1} % of vertices by the Lambertian lane kernel, the rest by the \
                 generic per-lane code",
                100.0 * t.lane_vertices as f64 / all
            )
        }
        _ => format!("{head}, Lambertian lane kernel and generic per-lane code"),
    }
}

/// Runs `tandem render`.
pub fn run(args: RenderArgs) -> Result<()> {
    let t_load = Instant::now();
    let scene = load_scene(&args.scene, &args.settings)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let load_time = t_load.elapsed();

    let out = args.out.clone().unwrap_or_else(|| default_out(&args.scene));
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output folder {}", dir.display()))?;
    }

    let t_bvh = Instant::now();
    let bvh = Bvh::build(&scene.mesh.positions, BvhKind::default());
    let bvh_time = t_bvh.elapsed();
    let (tracer, mode_note) = make_tracer(args.mode, &args.gpu, Arc::new(bvh))?;
    eprintln!("{mode_note}");
    let shading = ShadingScene::new(&scene);
    let settings = scene.settings.clone();
    let film = Film::with_peak(settings.width, settings.height, peak_radiance(&scene));
    let options = RenderOptions {
        threads: args
            .threads
            .unwrap_or(RenderOptions::default().threads)
            .max(1),
        time_limit: args.settings.time.map(Duration::from_secs_f64),
        wave_size: args.wave_size.max(1),
        wide_shading: !args.scalar_shading,
        waves_per_worker: args.waves.max(1),
        ..RenderOptions::default()
    };

    let control = Arc::new(RenderControl::default());
    {
        let c = Arc::clone(&control);
        let mut presses = 0;
        ctrlc::set_handler(move || {
            presses += 1;
            if presses > 1 {
                eprintln!("\ninterrupted twice: exiting without writing the image");
                std::process::exit(130);
            }
            eprintln!("\ninterrupted: finishing the samples in flight, then writing the image (Ctrl-C again to abort)");
            c.cancel.store(true, Ordering::Relaxed);
        })
        .context("cannot install the Ctrl-C handler")?;
    }

    let total = settings.width as u64 * settings.height as u64 * settings.spp as u64;
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else if args.settings.time.is_some() && args.settings.spp.is_none() {
        ProgressBar::new_spinner().with_message("rendering until the time is up")
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {percent:>3}% {per_sec} samples {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let done = std::sync::atomic::AtomicBool::new(false);
    let stats = std::thread::scope(|sc| {
        let watcher = sc.spawn(|| {
            while !done.load(Ordering::Relaxed) {
                bar.set_position(control.samples_done.load(Ordering::Relaxed));
                std::thread::sleep(Duration::from_millis(100));
            }
        });
        let stats = render(
            &shading,
            &settings,
            tracer.as_tracer(),
            &film,
            &options,
            &control,
        );
        done.store(true, Ordering::Relaxed);
        let _ = watcher.join();
        stats
    });
    bar.finish_and_clear();

    let t_out = Instant::now();
    film.write_exr(&out)?;
    let png = out.with_extension("png");
    film.write_png(&png, args.exposure)?;
    let out_time = t_out.elapsed();

    print_summary(
        &scene, &stats, &tracer, load_time, bvh_time, out_time, &out, &png,
    );
    Ok(())
}

/// Command-line overrides of the scene's render settings (shared by `render` and `bench`).
#[derive(Args, Clone, Debug, Default)]
pub struct Overrides {
    /// Samples per pixel (overrides the scene file).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Stop after this many seconds (with --spp: whichever comes first; without: render until
    /// the time is up).
    #[arg(long)]
    pub time: Option<f64>,
    /// Seed of the random numbers (overrides the scene file).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Image width in pixels (overrides the scene file).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (overrides the scene file).
    #[arg(long)]
    pub height: Option<u32>,
    /// Maximum path length in segments (overrides the scene file).
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Russian roulette start depth, or 0 to disable it (overrides the scene file).
    #[arg(long)]
    pub rr_depth: Option<u32>,
    /// The light-transport technique: pt (path tracing) or lt (light tracing); overrides the
    /// scene file's render.integrator.
    #[arg(long, value_parser = parse_integrator)]
    pub integrator: Option<tandem::scene::IntegratorKind>,
}

/// Parses a technique's name for `--integrator`.
pub fn parse_integrator(name: &str) -> Result<tandem::scene::IntegratorKind, String> {
    tandem::scene::IntegratorKind::from_name(name).ok_or_else(|| {
        format!(
            "no technique named \"{name}\" (there are {})",
            tandem::scene::IntegratorKind::names()
        )
    })
}

/// Loads a scene with command-line overrides applied before the automatic camera is placed,
/// and validated like the scene file's own settings.
pub fn load_scene(path: &Path, o: &Overrides) -> Result<tandem::scene::Scene> {
    if let Some(t) = o.time {
        if !(t > 0.0 && t.is_finite()) {
            bail!("--time must be a positive number of seconds, got {t}");
        }
    }
    let scene = tandem::scene::load_with(path, |s| {
        if let Some(v) = o.spp {
            s.spp = v;
        } else if o.time.is_some() {
            // Time-limited: as many samples as the time allows.
            s.spp = tandem::scene::RenderSettings::MAX_SPP;
        }
        if let Some(v) = o.seed {
            s.seed = v;
        }
        if let Some(v) = o.width {
            s.width = v;
        }
        if let Some(v) = o.height {
            s.height = v;
        }
        if let Some(v) = o.max_depth {
            s.max_depth = v;
        }
        if let Some(v) = o.rr_depth {
            s.rr_depth = (v > 0).then_some(v);
        }
        if let Some(k) = o.integrator {
            s.integrator = k;
        }
    })?;
    Ok(scene)
}

#[allow(clippy::too_many_arguments)]
fn print_summary(
    scene: &tandem::scene::Scene,
    stats: &RenderStats,
    tracer: &ActiveTracer,
    load: Duration,
    bvh: Duration,
    output: Duration,
    exr: &Path,
    png: &Path,
) {
    let t = &stats.totals;
    let wall = stats.wall.as_secs_f64();
    let worker_time = wall * stats.threads as f64;
    let pct = |d: Duration| 100.0 * d.as_secs_f64() / worker_time.max(1e-12);
    let shade = pct(t.shade_time);
    let trace = pct(t.submit_time);
    let wait = pct(t.wait_time);
    println!(
        "rendered {} ({} triangles) by {} with {} on {} threads",
        scene.source.display(),
        scene.mesh.len(),
        scene.settings.integrator,
        stats.tracer,
        stats.threads
    );
    match stats.integrator {
        tandem::scene::IntegratorKind::Path => println!(
            "  shading: {}",
            shading_note(stats.lanes, stats.wide_shading, Some(&stats.totals))
        ),
        tandem::scene::IntegratorKind::LightTracing => println!(
            "  light paths: {} splats on the film ({} outside it, {} not finite), shaded a path at a time",
            t.splats, t.splats_outside, t.nonfinite_splats
        ),
    }
    if stats.stopped_early {
        println!(
            "  stopped early: the image holds the {} samples finished",
            t.samples
        );
    }
    println!(
        "  {:.3} s render, {} samples, {:.3} M samples/s",
        wall,
        t.samples,
        stats.samples_per_second() / 1e6
    );
    println!(
        "  {:.3} M rays/s ({} closest-hit, {} shadow), {} batches of {:.0} rays on average",
        stats.rays_per_second() / 1e6,
        t.closest_rays,
        t.shadow_rays,
        t.batches,
        stats.mean_batch_size()
    );
    println!(
        "  worker time: {shade:.1} % shading, {trace:.1} % tracing (in the worker), {wait:.1} % waiting for hits, {:.1} % other",
        (100.0 - shade - trace - wait).max(0.0)
    );
    println!(
        "  wall time: {:.3} s loading, {:.3} s BVH build, {:.3} s rendering, {:.3} s writing images",
        load.as_secs_f64(),
        bvh.as_secs_f64(),
        wall,
        output.as_secs_f64()
    );
    if let Some(g) = tracer.gpu_stats() {
        println!(
            "  GPU: {} batches in {} submissions, busy {:.1} % of the render, {:.1} MB/s up, {:.1} MB/s back ({:.1} bytes per ray both ways)",
            g.batches,
            g.submissions,
            100.0 * g.busy.as_secs_f64() / wall.max(1e-12),
            g.bytes_up as f64 / wall.max(1e-12) / 1e6,
            g.bytes_down as f64 / wall.max(1e-12) / 1e6,
            (g.bytes_up + g.bytes_down) as f64 / (g.closest_rays + g.shadow_rays).max(1) as f64
        );
        if let Some(why) = tracer.failure() {
            println!(
                "  the GPU failed mid-render ({why}); {} batches were traced on the CPU instead, no sample was lost",
                g.fell_back_batches
            );
        }
    }
    if t.nonfinite > 0 {
        let (p, s) = t.first_nonfinite.unwrap_or((0, 0));
        println!(
            "  {} samples were NaN or infinite and were kept out of the image; the first: pixel ({}, {}) sample {}",
            t.nonfinite,
            p % scene.settings.width,
            p / scene.settings.width,
            s
        );
    }
    println!("  wrote {} and {}", exr.display(), png.display());
}
