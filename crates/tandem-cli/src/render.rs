//! `tandem render`.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::builder::RangedI64ValueParser;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use tandem::accel::{Bvh, BvhKind};
use tandem::film::{peak_radiance, Film};
use tandem::integrator::progressive::{
    render_to_error, ErrorTarget, Progressive, TargetOutcome, TargetStop,
};
use tandem::integrator::{
    render, RenderControl, RenderOptions, RenderStats, WorkerStats, MAX_THREADS,
};
use tandem::interaction::ShadingScene;
use tandem::scene::RenderSettings;
use tandem::shard::{ShardFile, ShardSpec, ShardStats};

use crate::mode::{make_tracer, ActiveTracer, GpuArgs, Mode};
use crate::output::Output;
use crate::shard;

/// Arguments of `tandem render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Scene file (.toml) or model (.obj).
    pub scene: PathBuf,
    /// Worker threads, 0 to 1024; 0 (the default) uses every core.
    #[arg(long, value_parser = threads_parser())]
    pub threads: Option<usize>,
    /// Output image: FILE.exr writes the radiance and a PNG preview beside it, FILE.png only
    /// the 8-bit preview (default: out/SCENE.exr). Checked before the render starts.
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
    /// Render only shard K of N (1 <= K <= N): the sample indices s with s mod N = K - 1 of
    /// every pixel, written with the film's exact sums to a shard file (--out FILE.shard;
    /// default out/SCENE-K-of-N.shard) that `tandem merge` adds to the others.
    #[arg(long, value_name = "K/N", value_parser = ShardSpec::parse)]
    pub shard: Option<ShardSpec>,
    /// Stop when the image's relative MSE, estimated from two halves of its samples (no
    /// reference needed), falls to this (1e-3 is about 3 % RMS error), or at --time or --spp,
    /// whichever comes first. The image is the one a render of as many samples gives.
    #[arg(long, value_name = "RELMSE")]
    pub target_error: Option<f64>,
    /// Instead of rendering, replay one sample of pixel X,Y (column, row from the top left)
    /// alone, on the CPU tracer, and print its path vertex by vertex: positions, normals,
    /// materials, sampled directions, BSDF values, densities, MIS weights, contributions and
    /// the radiance it gives the film. Path tracer (pt) only.
    #[arg(long, value_name = "X,Y", value_parser = parse_pixel, conflicts_with = "shard")]
    pub debug_pixel: Option<(u32, u32)>,
    /// The sample index that --debug-pixel replays, 0 to spp − 1 (default 0).
    #[arg(long, value_name = "N", requires = "debug_pixel")]
    pub debug_sample: Option<u32>,
    /// Also write, into folder DIR, each (s, t) strategy's image with its MIS weights and
    /// without (`s{S}-t{T}-weighted.exr`, `s{S}-t{T}-unweighted.exr`; s light and t eye subpath
    /// vertices, the lens included) and `strategies.csv` with their means: bdpt, twoway and
    /// cbdpt only; a strategy that contributed nothing is left out. The weighted images sum
    /// to the image.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["shard", "target_error"])]
    pub strategies: Option<PathBuf>,
    /// The longest paths, in segments, whose strategies --strategies writes (default: the
    /// depth limit, at most 16). Each strategy that contributes holds 48 bytes per pixel while
    /// rendering.
    #[arg(long, value_name = "N", requires = "strategies")]
    pub strategies_length: Option<u32>,
}

/// Parses `X,Y` for `--debug-pixel`.
fn parse_pixel(text: &str) -> Result<(u32, u32), String> {
    let bad = || format!("\"{text}\" is not a pixel: give its column and row as X,Y (e.g. 12,40)");
    let (x, y) = text.split_once(',').ok_or_else(bad)?;
    let x = x.trim().parse().map_err(|_| bad())?;
    let y = y.trim().parse().map_err(|_| bad())?;
    Ok((x, y))
}

/// `--debug-pixel X,Y --debug-sample N`: replays that sample alone and prints its path.
fn debug_sample(args: &RenderArgs, (x, y): (u32, u32)) -> Result<Finished> {
    let scene = load_scene(&args.scene, &args.settings)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let s = &scene.settings;
    if x >= s.width || y >= s.height {
        bail!(
            "--debug-pixel {x},{y} is outside the image: it is {} × {} pixels, so X is 0 to {} \
             and Y is 0 to {}",
            s.width,
            s.height,
            s.width - 1,
            s.height - 1
        );
    }
    let n = args.debug_sample.unwrap_or(0);
    if n >= s.spp {
        bail!(
            "--debug-sample {n}: the render takes {} samples per pixel, so N is 0 to {}",
            s.spp,
            s.spp - 1
        );
    }
    let tracer =
        tandem::tracer::CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    let shading = ShadingScene::new(&scene);
    let log = tandem::integrator::replay_path(&shading, s, &tracer, (x, y), n)?;
    println!(
        "{}: pixel ({x}, {y}) sample {n} of {}, seed {}, max depth {}, path tracer (pt), CPU tracer",
        scene_name(&scene),
        s.spp,
        s.seed,
        s.max_depth
    );
    print!("{log}");
    Ok(Finished::Complete)
}

/// Samples per pixel a render to a target error takes at least before its estimate may stop
/// it: fewer see too little of the scene's rare paths for the estimate to mean much.
const MIN_TARGET_SPP: u32 = 8;

/// Where a render goes: an image, or a shard file.
enum Target {
    Image(Output),
    Shard(ShardSpec, PathBuf),
}

/// `--threads`: 0 ("every core") to [`MAX_THREADS`].
pub fn threads_parser() -> RangedI64ValueParser<usize> {
    RangedI64ValueParser::new().range(0..=MAX_THREADS as i64)
}

/// Worker threads for `--threads` (absent or 0: every core).
pub fn threads_or_all(threads: Option<usize>) -> usize {
    match threads {
        None | Some(0) => RenderOptions::default().threads,
        Some(n) => n,
    }
}

/// How a render ended, for the exit status.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Finished {
    /// Every sample, or the time limit: exit 0.
    Complete,
    /// Ctrl-C: the image of the samples finished was written; exit 130.
    Interrupted,
}

fn default_out(scene: &Path) -> PathBuf {
    let stem = scene
        .file_stem()
        .map_or("render".into(), |s| s.to_string_lossy().into_owned());
    PathBuf::from("out").join(format!("{stem}.exr"))
}

/// How paths were shaded, in words: `lanes` paths per group with the instruction set of the hot
/// loops, and which kernels shaded the vertices (from a render's totals, when there is one).
/// For the bidirectional techniques a group holds light or eye vertices.
pub fn shading_note(
    lanes: usize,
    lane_kernels: bool,
    totals: Option<&WorkerStats>,
    integrator: tandem::scene::IntegratorKind,
) -> String {
    use tandem::scene::IntegratorKind;
    let isa = tandem::isa::active().name();
    let unit = match integrator {
        IntegratorKind::Path | IntegratorKind::Auto => "paths",
        _ => "vertices",
    };
    let head = format!("{lanes} {unit} per group ({isa})");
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
pub fn run(args: RenderArgs) -> Result<Finished> {
    if let Some(pixel) = args.debug_pixel {
        return debug_sample(&args, pixel);
    }
    if let Some(e) = args.target_error {
        if !(e > 0.0 && e.is_finite()) {
            bail!("--target-error must be a positive relative MSE (such as 1e-3), got {e}");
        }
        if args.shard.is_some() {
            bail!(
                "--target-error cannot be combined with --shard: a shard cannot know the error \
                 of the merged image"
            );
        }
    }
    let target = match args.shard {
        Some(spec) => {
            let path = args
                .out
                .clone()
                .unwrap_or_else(|| shard::default_path(&args.scene, spec));
            shard::check_out(&path)?;
            Target::Shard(spec, path)
        }
        None => {
            let out = Output::new(args.out.clone().unwrap_or_else(|| default_out(&args.scene)))?;
            out.check_writable()?;
            Target::Image(out)
        }
    };

    let t_load = Instant::now();
    let scene = load_scene(&args.scene, &args.settings)?;
    for w in &scene.warnings {
        eprintln!("warning: {w}");
    }
    let load_time = t_load.elapsed();

    let t_bvh = Instant::now();
    let bvh = Bvh::build(&scene.mesh.positions, BvhKind::default());
    let bvh_time = t_bvh.elapsed();
    let (tracer, mode_note) = make_tracer(args.mode, &args.gpu, Arc::new(bvh))?;
    eprintln!("{mode_note}");
    let shading = ShadingScene::new(&scene);
    let mut settings = scene.settings.clone();
    let film = Film::with_peak(settings.width, settings.height, peak_radiance(&scene));
    let strategies = match &args.strategies {
        Some(dir) => Some(strategy_images(
            dir,
            &args,
            &shading,
            &settings,
            tracer.as_tracer(),
        )?),
        None => None,
    };
    let time_limit = args.settings.time.map(Duration::from_secs_f64);
    let mut options = RenderOptions {
        threads: threads_or_all(args.threads),
        time_limit,
        wave_size: args.wave_size.max(1),
        wide_shading: !args.scalar_shading,
        waves_per_worker: args.waves.max(1),
        strategies: strategies.clone(),
        ..RenderOptions::default()
    };
    // A shard renders its share of the samples with the stride of the shard count, and says
    // so while it runs.
    let mut running = None;
    let mut render_id = 0;
    if let Target::Shard(spec, path) = &target {
        render_id = tandem::shard::render_id(&scene, spec.count)?;
        let n = spec.samples_of(settings.spp);
        if n == 0 {
            bail!(
                "--shard {spec}: the render has {} samples per pixel, so shard {} would have \
                 none; split it into at most {} shards",
                settings.spp,
                spec.index,
                settings.spp
            );
        }
        settings.spp = n;
        options = spec.options(&options);
        running = Some(shard::Running::start(
            path,
            render_id,
            *spec,
            &scene_name(&scene),
        )?);
    }

    let control = Arc::new(RenderControl::default());
    {
        let c = Arc::clone(&control);
        let mut presses = 0;
        ctrlc::set_handler(move || {
            presses += 1;
            if presses > 1 {
                eprintln!("\ninterrupted twice: exiting without writing the image");
                std::process::exit(i32::from(crate::EXIT_INTERRUPTED));
            }
            eprintln!("\ninterrupted: finishing the samples in flight, then writing the image (Ctrl-C again to abort)");
            c.cancel.store(true, Ordering::Relaxed);
        })
        .context("cannot install the Ctrl-C handler")?;
    }

    // With a target error only --spp on the command line caps the samples, not the scene file.
    let spp_given =
        args.settings.spp.is_some() || (time_limit.is_none() && args.target_error.is_none());
    let total = settings.width as u64 * settings.height as u64 * settings.spp as u64;
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else if !spp_given && time_limit.is_none() {
        ProgressBar::new_spinner()
    } else if spp_given {
        ProgressBar::new(total)
    } else {
        // Until the time is up: the bar follows the time.
        ProgressBar::new(time_limit.map_or(0, |t| t.as_millis() as u64))
    };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {percent:>3}% {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let done = std::sync::atomic::AtomicBool::new(false);
    let estimate = std::sync::atomic::AtomicU64::new(f64::NAN.to_bits());
    let started = Instant::now();
    let (stats, reached) = std::thread::scope(|sc| {
        let watcher = sc.spawn(|| {
            while !done.load(Ordering::Relaxed) {
                let samples = control.samples_done.load(Ordering::Relaxed);
                let elapsed = started.elapsed();
                bar.set_position(if spp_given {
                    samples
                } else {
                    elapsed.as_millis() as u64
                });
                let mut note =
                    progress_note(samples, spp_given.then_some(total), elapsed, time_limit);
                if let Some(target) = args.target_error {
                    let e = f64::from_bits(estimate.load(Ordering::Relaxed));
                    if e.is_finite() {
                        note.push_str(&format!(", relMSE ~{e:.2e} → {target:.0e}"));
                    }
                }
                bar.set_message(note);
                std::thread::sleep(Duration::from_millis(100));
            }
        });
        let result = match args.target_error {
            None => Ok((
                render(
                    &shading,
                    &settings,
                    tracer.as_tracer(),
                    &film,
                    &options,
                    &control,
                ),
                None,
            )),
            Some(e) => {
                let mut progressive =
                    Progressive::new(&shading, &settings, tracer.as_tracer(), &options);
                let target = ErrorTarget {
                    relative_mse: e,
                    min_spp: MIN_TARGET_SPP,
                    max_spp: if spp_given {
                        settings.spp
                    } else {
                        RenderSettings::MAX_SPP
                    },
                    deadline: time_limit.map(|t| started + t),
                };
                let outcome = render_to_error(&mut progressive, &target, &control, |_, est| {
                    estimate.store(est.unwrap_or(f64::NAN).to_bits(), Ordering::Relaxed)
                });
                match progressive.stats() {
                    Some(stats) => {
                        // The film to write holds both halves.
                        film.add_sums(&progressive.film().merged().sums())
                            .expect("the halves are of the film's size and range");
                        Ok((stats.clone(), Some((e, outcome))))
                    }
                    None => Err(anyhow::anyhow!(
                        "interrupted before any sample finished: no image to write"
                    )),
                }
            }
        };
        done.store(true, Ordering::Relaxed);
        let _ = watcher.join();
        result
    })?;
    bar.finish_and_clear();
    let finished = if control.cancel.load(Ordering::Relaxed) && stats.stopped_early {
        Finished::Interrupted
    } else {
        Finished::Complete
    };

    let t_out = Instant::now();
    let written = match &target {
        Target::Image(out) => out
            .write(&film, args.exposure)
            .map_err(|failure| failure.into_error()),
        Target::Shard(spec, path) => {
            let file = ShardFile {
                render_id,
                spec: *spec,
                version: env!("CARGO_PKG_VERSION").into(),
                scene: scene_name(&scene),
                integrator: scene.settings.integrator.to_string(),
                spp: scene.settings.spp,
                seed: scene.settings.seed,
                time_limit_ms: time_limit.map_or(0, |t| t.as_millis().min(u64::MAX as u128) as u64),
                stats: ShardStats::of(&stats),
                film: film.sums(),
            };
            let w = file.write(path).map(|()| vec![path.clone()]);
            drop(running);
            w.map_err(anyhow::Error::from)
        }
    };
    if let (Some(dir), Some(si)) = (&args.strategies, &strategies) {
        write_strategies(dir, si, &film)?;
    }
    let out_time = t_out.elapsed();

    let stop = StopReason {
        finished,
        time_limit,
        spp_asked: spp_given.then_some(settings.spp),
        target: reached,
    };
    print_summary(
        &scene, &stats, &tracer, load_time, bvh_time, out_time, &stop,
    );
    if let Target::Shard(spec, _) = &target {
        println!(
            "  shard {spec} of render {}: sample indices {} + {}·k of {} per pixel",
            tandem::shard::id_text(render_id),
            spec.first_sample(),
            spec.count,
            scene.settings.spp
        );
    }
    println!("  wrote {}", crate::output::list(&written?));
    Ok(finished)
}

/// The scene file's name, for shard files and messages.
fn scene_name(scene: &tandem::scene::Scene) -> String {
    scene.source.file_name().map_or_else(
        || scene.source.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// What the summary says stopped the render.
struct StopReason {
    finished: Finished,
    time_limit: Option<Duration>,
    /// Samples per pixel asked for (by `--spp` or the scene file), if any.
    spp_asked: Option<u32>,
    /// `--target-error` and how the render to it ended.
    target: Option<(f64, TargetOutcome)>,
}

/// The sentence that says why the render ended and what the image holds.
fn stop_sentence(stop: &StopReason, stats: &RenderStats, pixels: u64) -> String {
    let n = stats.totals.samples;
    let per_pixel = n as f64 / pixels.max(1) as f64;
    let about = |x: f64| {
        if x >= 10.0 {
            format!("about {x:.0}")
        } else {
            format!("about {}", significant(x, 2))
        }
    };
    if stop.finished == Finished::Interrupted {
        return format!(
            "interrupted (Ctrl-C): the image holds the {n} samples finished ({} per pixel)",
            about(per_pixel)
        );
    }
    if let Some((target, outcome)) = stop.target {
        let est = outcome.estimate.map_or("unknown".into(), |e| {
            format!("{e:.2e} (about {:.1} % RMS)", 100.0 * e.sqrt())
        });
        let held = format!("{n} samples ({} per pixel)", about(per_pixel));
        return match outcome.stop {
            TargetStop::Reached => format!(
                "finished: the estimated relative MSE {est} reached the target {target:e} after {held}"
            ),
            TargetStop::Samples => format!(
                "finished: the {} samples per pixel of --spp came before the target error \
                 {target:e}; estimated relative MSE {est} with {held}",
                stop.spp_asked.unwrap_or(RenderSettings::MAX_SPP)
            ),
            TargetStop::Time => format!(
                "finished: the time limit of {} s came before the target error {target:e}; \
                 estimated relative MSE {est} with {held}",
                stop.time_limit.map_or(0.0, |t| t.as_secs_f64())
            ),
            TargetStop::Cancelled => format!(
                "interrupted (Ctrl-C) before the target error {target:e}: estimated relative \
                 MSE {est} with {held}"
            ),
        };
    }
    if !stats.stopped_early {
        let spp = n / pixels.max(1);
        return format!("finished: all {n} samples ({spp} per pixel)");
    }
    let limit = stop.time_limit.map_or(0.0, |t| t.as_secs_f64());
    match stop.spp_asked {
        Some(spp) => format!(
            "finished: the time limit of {limit} s came before the {spp} samples per pixel              asked; the image holds {n} samples ({} per pixel)",
            about(per_pixel)
        ),
        None => format!(
            "finished: the time limit of {limit} s was reached after {n} samples ({} per pixel)",
            about(per_pixel)
        ),
    }
}

/// `x` with `digits` significant digits (at least), without exponent.
fn significant(x: f64, digits: i32) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let magnitude = x.abs().log10().floor() as i32;
    let decimals = (digits - 1 - magnitude).max(0) as usize;
    format!("{x:.decimals$}")
}

/// A rate with an SI prefix and three significant digits: `1.58 M samples/s`.
pub fn rate_text(per_second: f64, unit: &str) -> String {
    let (v, prefix) = match per_second {
        r if r >= 1e9 => (r / 1e9, "G"),
        r if r >= 1e6 => (r / 1e6, "M"),
        r if r >= 1e3 => (r / 1e3, "k"),
        r => (r, ""),
    };
    let decimals = if v < 10.0 {
        2
    } else if v < 100.0 {
        1
    } else {
        0
    };
    let prefix = if prefix.is_empty() {
        String::new()
    } else {
        format!("{prefix} ")
    };
    format!("{v:.decimals$} {prefix}{unit}/s")
}

/// A duration to the second for people: `42 s`, `3 min 20 s`, `2 h 5 min`.
pub fn duration_text(d: Duration) -> String {
    let s = d.as_secs_f64().round() as u64;
    if s < 60 {
        format!("{s} s")
    } else if s < 3600 {
        format!("{} min {} s", s / 60, s % 60)
    } else {
        format!("{} h {} min", s / 3600, (s % 3600) / 60)
    }
}

/// The progress bar's message: the sample rate so far and the time left (to the last sample,
/// or to the time limit, whichever is sooner).
pub fn progress_note(
    samples: u64,
    total: Option<u64>,
    elapsed: Duration,
    time_limit: Option<Duration>,
) -> String {
    let secs = elapsed.as_secs_f64();
    let rate = samples as f64 / secs.max(1e-9);
    let by_samples = total
        .filter(|_| samples > 0 && secs > 0.0)
        .map(|t| Duration::from_secs_f64(t.saturating_sub(samples) as f64 / rate));
    let by_time = time_limit.map(|t| t.saturating_sub(elapsed));
    let left = match (by_samples, by_time) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    };
    let rate = if samples == 0 {
        "starting".to_string()
    } else {
        rate_text(rate, "samples")
    };
    match left {
        Some(l) => format!("{rate}, {} left", duration_text(l)),
        None => rate,
    }
}

/// Command-line overrides of the scene's render settings (shared by `render` and `bench`).
#[derive(Args, Clone, Debug, Default)]
pub struct Overrides {
    /// Samples per pixel, 1 to 16777216 (overrides the scene file).
    #[arg(long, value_parser = RangedI64ValueParser::<u32>::new().range(1..=RenderSettings::MAX_SPP as i64))]
    pub spp: Option<u32>,
    /// Stop after this many seconds (with --spp: whichever comes first; without: render until
    /// the time is up).
    #[arg(long)]
    pub time: Option<f64>,
    /// Seed of the random numbers (overrides the scene file).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Image width in pixels, 1 to 16384 (overrides the scene file).
    #[arg(long, value_parser = RangedI64ValueParser::<u32>::new().range(1..=RenderSettings::MAX_DIMENSION as i64))]
    pub width: Option<u32>,
    /// Image height in pixels, 1 to 16384 (overrides the scene file).
    #[arg(long, value_parser = RangedI64ValueParser::<u32>::new().range(1..=RenderSettings::MAX_DIMENSION as i64))]
    pub height: Option<u32>,
    /// Maximum path length in segments, 1 to 1024 (overrides the scene file).
    #[arg(long, value_parser = RangedI64ValueParser::<u32>::new().range(1..=RenderSettings::MAX_DEPTH as i64))]
    pub max_depth: Option<u32>,
    /// Russian roulette start depth, 1 to 1024, or 0 to disable it (overrides the scene file).
    #[arg(long, value_parser = RangedI64ValueParser::<u32>::new().range(0..=RenderSettings::MAX_DEPTH as i64))]
    pub rr_depth: Option<u32>,
    /// The light-transport technique: pt (path tracing), lt (light tracing), twoway (two-way path
    /// tracing), bdpt (bidirectional path tracing), cbdpt (combinatorial BDPT) or auto (the
    /// render plan's pick); overrides the scene file's render.integrator.
    #[arg(long, value_parser = parse_integrator)]
    pub integrator: Option<tandem::scene::IntegratorKind>,
    /// cbdpt: light subpaths of the pool joined to each eye vertex, 1 to 64, default 1
    /// (overrides the scene file's render.connections).
    #[arg(long, value_parser = RangedI64ValueParser::<u32>::new().range(1..=RenderSettings::MAX_CONNECTIONS as i64))]
    pub connections: Option<u32>,
    /// cbdpt: light subpaths in the pool of each sample index, 0 to 1048576; 0 (the default)
    /// takes one per four pixels, at most 65536. twoway: light subpaths traced per sample
    /// index, at most one per pixel; 0 (the default) takes one per four pixels (overrides the
    /// scene file's render.pool).
    #[arg(long, value_parser = RangedI64ValueParser::<u32>::new().range(0..=RenderSettings::MAX_POOL as i64))]
    pub pool: Option<u32>,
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
            s.spp = RenderSettings::MAX_SPP;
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
        if let Some(c) = o.connections {
            s.connections = c;
        }
        if let Some(c) = o.pool {
            s.pool = c;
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
    stop: &StopReason,
) {
    let t = &stats.totals;
    let wall = stats.wall.as_secs_f64();
    let worker_time = wall * stats.threads as f64;
    let pct = |d: Duration| 100.0 * d.as_secs_f64() / worker_time.max(1e-12);
    let shade = pct(t.shade_time);
    let trace = pct(t.submit_time);
    let wait = pct(t.wait_time);
    println!(
        "rendered {} ({} triangles) by {} with {} on {} {}",
        scene.source.display(),
        scene.mesh.len(),
        if scene.settings.integrator == stats.integrator {
            stats.integrator.to_string()
        } else {
            format!("{} (auto)", stats.integrator)
        },
        stats.tracer,
        stats.threads,
        if stats.threads == 1 {
            "thread"
        } else {
            "threads"
        }
    );
    use tandem::scene::IntegratorKind;
    match stats.integrator {
        IntegratorKind::Path | IntegratorKind::Auto => {}
        IntegratorKind::LightTracing => println!(
            "  light paths: {} splats on the film ({} outside it, {} not finite), shaded a path at a time",
            t.splats, t.splats_outside, t.nonfinite_splats
        ),
        IntegratorKind::Bidirectional | IntegratorKind::TwoWay | IntegratorKind::Combinatorial => {
            println!(
                "  bidirectional: {:.1} connection rays per sample, {} splats on the film ({} outside it, {} not finite)",
                t.shadow_rays as f64 / t.samples.max(1) as f64,
                t.splats, t.splats_outside, t.nonfinite_splats
            )
        }
    }
    // (Light tracing has no lane kernel.)
    if stats.integrator != IntegratorKind::LightTracing {
        println!(
            "  shading: {}",
            shading_note(
                stats.lanes,
                stats.wide_shading,
                Some(&stats.totals),
                stats.integrator
            )
        );
    }
    let pixels = scene.settings.width as u64 * scene.settings.height as u64;
    println!("  {}", stop_sentence(stop, stats, pixels));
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
}

/// Checks that `--strategies DIR` can be honoured (a bidirectional technique, a folder that can
/// be written) and makes the collection for the render.
fn strategy_images(
    dir: &Path,
    args: &RenderArgs,
    shading: &ShadingScene,
    settings: &RenderSettings,
    tracer: &dyn tandem::tracer::Tracer,
) -> Result<Arc<tandem::integrator::strategies::StrategyImages>> {
    use tandem::integrator::strategies::StrategyImages;
    use tandem::scene::IntegratorKind;
    let kind = tandem::plan::technique(shading, settings, tracer);
    if !matches!(
        kind,
        IntegratorKind::Bidirectional | IntegratorKind::TwoWay | IntegratorKind::Combinatorial
    ) {
        bail!(
            "--strategies: {kind} has no strategies to show; use --integrator bdpt, twoway or \
             cbdpt"
        );
    }
    let length = args.strategies_length.unwrap_or(settings.max_depth);
    if !(1..=StrategyImages::MAX_LENGTH).contains(&length) {
        bail!(
            "--strategies-length must be 1 to {} segments, got {length}",
            StrategyImages::MAX_LENGTH
        );
    }
    std::fs::create_dir_all(dir)
        .with_context(|| format!("--strategies: cannot create the folder {}", dir.display()))?;
    let probe = dir.join(".tandem-write-check");
    std::fs::write(&probe, b"")
        .with_context(|| format!("--strategies: cannot write into {}", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(Arc::new(StrategyImages::new(
        settings.width,
        settings.height,
        length.min(settings.max_depth),
    )))
}

/// Writes the strategy images and `strategies.csv` (s, t, length, the mean luminance of the
/// weighted and of the unweighted image) into `dir`.
fn write_strategies(
    dir: &Path,
    si: &tandem::integrator::strategies::StrategyImages,
    film: &Film,
) -> Result<()> {
    let (w, h) = (film.width(), film.height());
    let counts: Vec<u64> = (0..w * h).map(|p| film.sample_count(p)).collect();
    if counts.iter().min() != counts.iter().max() {
        eprintln!(
            "warning: --strategies: the pixels got different sample counts (the render stopped \
             early), so the strategy images are normalised by the mean count and do not sum \
             exactly to the image"
        );
    }
    let luminance = |img: &[glam::Vec3]| {
        img.iter()
            .map(|p| (0.2126 * p.x + 0.7152 * p.y + 0.0722 * p.z) as f64)
            .sum::<f64>()
            / img.len().max(1) as f64
    };
    let mut csv = String::from("s,t,length,weighted_mean_luminance,unweighted_mean_luminance\n");
    let images = si.images(film);
    for img in &images {
        for (kind, pixels) in [("weighted", &img.weighted), ("unweighted", &img.unweighted)] {
            let path = dir.join(format!("s{}-t{}-{kind}.exr", img.s, img.t));
            tandem::film::write_exr(&path, w, h, pixels)
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        csv += &format!(
            "{},{},{},{:.6e},{:.6e}\n",
            img.s,
            img.t,
            img.length(),
            luminance(&img.weighted),
            luminance(&img.unweighted)
        );
    }
    let path = dir.join("strategies.csv");
    std::fs::write(&path, csv).with_context(|| format!("cannot write {}", path.display()))?;
    eprintln!(
        "  wrote {} strategy images (paths of 1 to {} segments) and strategies.csv to {}",
        2 * images.len(),
        si.max_length(),
        dir.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_have_units_and_three_digits() {
        assert_eq!(rate_text(1_582_805.680_8, "samples"), "1.58 M samples/s");
        assert_eq!(rate_text(15_828_056.0, "samples"), "15.8 M samples/s");
        assert_eq!(rate_text(158_280_560.0, "samples"), "158 M samples/s");
        assert_eq!(rate_text(2_500.0, "samples"), "2.50 k samples/s");
        assert_eq!(rate_text(12.0, "samples"), "12.0 samples/s");
    }

    #[test]
    fn durations_read_as_words() {
        assert_eq!(duration_text(Duration::from_secs_f64(41.6)), "42 s");
        assert_eq!(duration_text(Duration::from_secs(200)), "3 min 20 s");
        assert_eq!(duration_text(Duration::from_secs(7500)), "2 h 5 min");
    }

    #[test]
    fn progress_shows_rate_and_time_left() {
        let s = Duration::from_secs;
        // 1 M samples in 2 s of 3 M: 500 k/s, 4 s left.
        let n = progress_note(1_000_000, Some(3_000_000), s(2), None);
        assert_eq!(n, "500 k samples/s, 4 s left");
        // A time limit that comes sooner wins.
        let n = progress_note(1_000_000, Some(3_000_000), s(2), Some(s(3)));
        assert_eq!(n, "500 k samples/s, 1 s left");
        // Time only.
        let n = progress_note(1_000_000, None, s(2), Some(s(62)));
        assert_eq!(n, "500 k samples/s, 1 min 0 s left");
        assert_eq!(progress_note(0, Some(10), s(0), None), "starting");
    }

    #[test]
    fn significant_digits() {
        assert_eq!(significant(0.4321, 2), "0.43");
        assert_eq!(significant(4.16, 2), "4.2");
        assert_eq!(significant(123.4, 2), "123");
    }
}
