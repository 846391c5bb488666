//! `tandem converge`: error against time and samples, for each technique, mode and setting
//! asked for, measured against a reference while the render progresses.
//!
//! Every configuration renders the same scene progressively into a split film
//! ([`tandem::integrator::progressive`]) at doubling sample counts; after each step the image is
//! measured against the reference (relative MSE, mean absolute error, and the split of the
//! relative MSE into the variance the halves show and the rest: bias plus the reference's own
//! noise). The rows go to a CSV, the curves to an SVG plot, and the table gives the time each
//! configuration took to each `--targets` error.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;
use glam::Vec3;
use tandem::accel::{BuildPreset, Bvh, BvhKind, BvhOptions};
use tandem::integrator::progressive::Progressive;
use tandem::integrator::{RenderControl, RenderOptions};
use tandem::interaction::ShadingScene;
use tandem::scene::{IntegratorKind, RenderSettings, Scene};

use crate::cpu_time::process_cpu_seconds;
use crate::mode::{make_tracer, GpuArgs, Mode};

/// Arguments of `tandem converge`.
#[derive(Args, Debug)]
pub struct ConvergeArgs {
    /// Scene files (.toml) or models (.obj); several are compared as configurations (a scene
    /// with a portal and one without, two sampling strategies), and must render at the
    /// reference's size.
    #[arg(required = true)]
    pub scenes: Vec<PathBuf>,
    /// Reference image (EXR); given several times, their mean, and their spread says how much
    /// of the measured error is the reference's own.
    #[arg(long = "reference", conflicts_with = "analytic")]
    pub references: Vec<PathBuf>,
    /// The exact radiance of every pixel (furnace scenes), instead of a reference image.
    #[arg(long)]
    pub analytic: Option<f32>,
    /// Techniques, comma-separated (pt, lt, twoway, bdpt, cbdpt, auto); default: the scene's.
    #[arg(long, value_delimiter = ',', value_parser = crate::render::parse_integrator)]
    pub integrators: Vec<IntegratorKind>,
    /// Modes, comma-separated (cpu, hybrid).
    #[arg(long, value_delimiter = ',', default_value = "cpu")]
    pub modes: Vec<String>,
    /// A setting to vary, `KEY=V1,V2,...` (repeatable; every combination runs): max_depth,
    /// rr_depth (0 = off), connections, pool, wave_size, waves, bvh (wide8, bvh2, cwbvh),
    /// bvh_build (sah, fast, medium, slow), threads.
    #[arg(long = "vary", value_name = "KEY=V1,V2")]
    pub vary: Vec<String>,
    /// The first step's samples per pixel (both halves); each further step doubles the count.
    #[arg(long, default_value_t = 2)]
    pub start_spp: u32,
    /// Relative MSE levels to report the time to, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1e-2,1e-3")]
    pub targets: Vec<f64>,
    /// Write every step of every configuration as CSV here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write the error-against-time and error-against-samples plot (SVG) here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Worker threads, 0 to 1024; 0 (the default) uses every core.
    #[arg(long, value_parser = crate::render::threads_parser())]
    pub threads: Option<usize>,
    /// The clock of the table, the plot and the targets: wall (seconds of the render) or cpu
    /// (CPU-seconds of the process, all threads: what a busy, shared machine disturbs least).
    #[arg(long, value_enum, default_value_t = Clock::Wall)]
    pub clock: Clock,
    /// Overrides of the scenes' settings; --spp is the largest sample count of a configuration
    /// (default 1024) and --time the seconds each configuration may render.
    #[command(flatten)]
    pub settings: crate::render::Overrides,
    /// GPU settings for hybrid mode.
    #[command(flatten)]
    pub gpu: GpuArgs,
}

/// Which seconds the results are given in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Clock {
    /// Wall-clock seconds of the render.
    Wall,
    /// CPU-seconds of the process (every thread) during the render.
    Cpu,
}

/// One setting's value in a configuration.
#[derive(Clone, Debug, PartialEq)]
enum Setting {
    MaxDepth(u32),
    RrDepth(u32),
    Connections(u32),
    Pool(u32),
    WaveSize(usize),
    Waves(usize),
    Bvh(BvhKind),
    BvhBuild(BuildPreset),
    Threads(usize),
}

impl Setting {
    const KEYS: &'static str =
        "max_depth, rr_depth, connections, pool, wave_size, waves, bvh, bvh_build, threads";

    fn parse(key: &str, value: &str) -> Result<Setting> {
        let int = |what: &str| -> Result<u64> {
            value
                .parse::<u64>()
                .with_context(|| format!("--vary {key}: `{value}` is not a whole number ({what})"))
        };
        Ok(match key {
            "max_depth" => Setting::MaxDepth(int("segments")? as u32),
            "rr_depth" => Setting::RrDepth(int("depth, 0 = off")? as u32),
            "connections" => Setting::Connections(int("light subpaths per eye vertex")? as u32),
            "pool" => Setting::Pool(int("light subpaths per sample index")? as u32),
            "wave_size" => Setting::WaveSize(int("paths per wave")?.max(1) as usize),
            "waves" => Setting::Waves(int("waves per worker")?.max(1) as usize),
            "threads" => Setting::Threads(int("worker threads")?.max(1) as usize),
            "bvh" => Setting::Bvh(
                value
                    .parse()
                    .map_err(|e: String| anyhow::anyhow!("--vary bvh: {e}"))?,
            ),
            "bvh_build" => Setting::BvhBuild(
                value
                    .parse()
                    .map_err(|e: String| anyhow::anyhow!("--vary bvh_build: {e}"))?,
            ),
            other => bail!("--vary: unknown setting `{other}` (known: {})", Self::KEYS),
        })
    }

    fn text(&self) -> String {
        match self {
            Setting::MaxDepth(v) => format!("max_depth={v}"),
            Setting::RrDepth(v) => format!("rr_depth={v}"),
            Setting::Connections(v) => format!("connections={v}"),
            Setting::Pool(v) => format!("pool={v}"),
            Setting::WaveSize(v) => format!("wave_size={v}"),
            Setting::Waves(v) => format!("waves={v}"),
            Setting::Bvh(v) => format!("bvh={}", format!("{v:?}").to_lowercase()),
            Setting::BvhBuild(v) => format!("bvh_build={}", format!("{v:?}").to_lowercase()),
            Setting::Threads(v) => format!("threads={v}"),
        }
    }
}

/// The `--vary` lists as the product of their values: one list of settings per combination.
fn combinations(vary: &[String]) -> Result<Vec<Vec<Setting>>> {
    let mut all = vec![Vec::new()];
    for v in vary {
        let Some((key, values)) = v.split_once('=') else {
            bail!(
                "--vary `{v}`: expected KEY=V1,V2,... (keys: {})",
                Setting::KEYS
            );
        };
        let values: Vec<Setting> = values
            .split(',')
            .filter(|s| !s.is_empty())
            .map(|x| Setting::parse(key.trim(), x.trim()))
            .collect::<Result<_>>()?;
        if values.is_empty() {
            bail!("--vary `{v}`: no values");
        }
        all = all
            .into_iter()
            .flat_map(|base| {
                values.iter().map(move |s| {
                    let mut c = base.clone();
                    c.push(s.clone());
                    c
                })
            })
            .collect();
    }
    Ok(all)
}

/// The reference: the mean of the reference images (or the analytic value), and the estimate
/// of its own relative MSE where it can be measured.
struct Reference {
    pixels: Vec<Vec3>,
    width: u32,
    height: u32,
    /// `Some(0)` for an analytic value; `None` for a single image.
    noise: Option<f64>,
    what: String,
}

fn load_reference(args: &ConvergeArgs, scene: &Scene) -> Result<Reference> {
    let (w, h) = (scene.settings.width, scene.settings.height);
    if let Some(v) = args.analytic {
        if !v.is_finite() {
            bail!("--analytic must be a finite radiance, got {v}");
        }
        return Ok(Reference {
            pixels: vec![Vec3::splat(v); (w * h) as usize],
            width: w,
            height: h,
            noise: Some(0.0),
            what: format!("the analytic value {v}"),
        });
    }
    if args.references.is_empty() {
        bail!("give --reference REF.exr (one or more) or --analytic VALUE");
    }
    let mut images = Vec::new();
    let mut size = None;
    for path in &args.references {
        let (p, rw, rh) = crate::compare::read(path)?;
        match size {
            None => size = Some((rw, rh)),
            Some(s) if s != (rw, rh) => bail!(
                "reference {} is {rw}×{rh}, but {} is {}×{}",
                path.display(),
                args.references[0].display(),
                s.0,
                s.1
            ),
            _ => {}
        }
        images.push(p);
    }
    let (rw, rh) = size.expect("at least one reference");
    let k = images.len() as f32;
    let mut pixels = vec![Vec3::ZERO; rw * rh];
    for img in &images {
        for (m, p) in pixels.iter_mut().zip(img) {
            *m += *p / k;
        }
    }
    Ok(Reference {
        noise: tandem::metric::reference_noise(&images),
        pixels,
        width: rw as u32,
        height: rh as u32,
        what: format!("the mean of {} image(s)", images.len()),
    })
}

/// Which BVH a configuration traces: (scene index, layout, build preset).
type BvhKey = (usize, BvhKind, BuildPreset);

/// One measured step of one configuration.
#[derive(Clone, Debug)]
struct Row {
    /// Samples per pixel in the film (mean over pixels).
    spp: f64,
    /// On the clock asked for (`--clock`).
    seconds: f64,
    wall_seconds: f64,
    cpu_seconds: Option<f64>,
    error: tandem::metric::ErrorSplit,
    estimated: Option<f64>,
}

/// A configuration and what it measured.
struct Run {
    label: String,
    scene: String,
    integrator: IntegratorKind,
    mode: String,
    settings: String,
    build_seconds: f64,
    rows: Vec<Row>,
}

/// The share of the relative MSE that neither the image's variance (from the halves) nor the
/// reference's known noise explains, where it is significant (above three standard errors):
/// bias, or the reference's noise where that is unknown. Heavy-tailed pixels (fireflies) make
/// the share itself noisy by ±10–20 % of the error; above 20 % a target is called out of reach.
fn bias_share(e: &tandem::metric::ErrorSplit, noise: Option<f64>) -> Option<f64> {
    let rest = e.bias - noise.unwrap_or(0.0);
    (rest > 3.0 * e.bias_standard_error && e.relative_mse > 0.0).then(|| rest / e.relative_mse)
}

/// The time at which the curve first reaches `target`, interpolated in log–log between the
/// steps that bracket it; `None` if it never does.
fn time_to(rows: &[Row], target: f64) -> Option<f64> {
    let mut prev: Option<&Row> = None;
    for r in rows {
        if r.error.relative_mse <= target {
            return Some(match prev {
                Some(p) if p.error.relative_mse > target && r.seconds > p.seconds => {
                    let (e0, e1) = (p.error.relative_mse.ln(), r.error.relative_mse.ln());
                    let f = (target.ln() - e0) / (e1 - e0);
                    (p.seconds.ln() + f * (r.seconds.ln() - p.seconds.ln())).exp()
                }
                _ => r.seconds,
            });
        }
        prev = Some(r);
    }
    None
}

/// Runs `tandem converge`.
pub fn run(args: ConvergeArgs) -> Result<()> {
    for &t in &args.targets {
        if !(t > 0.0 && t.is_finite()) {
            bail!("--targets: {t} is not a positive error");
        }
    }
    if args.start_spp == 0 {
        bail!("--start-spp must be at least 1");
    }
    let combos = combinations(&args.vary)?;
    let modes: Vec<(String, Mode)> = args
        .modes
        .iter()
        .map(|m| {
            Ok((
                m.clone(),
                match m.as_str() {
                    "cpu" => Mode::Cpu,
                    "hybrid" => Mode::Hybrid,
                    other => bail!("unknown mode '{other}' (known: cpu, hybrid)"),
                },
            ))
        })
        .collect::<Result<_>>()?;
    let max_spp = args.settings.spp.unwrap_or(1024);
    let budget = args.settings.time.map(Duration::from_secs_f64);
    let mut overrides = args.settings.clone();
    // The steps set the sample counts; the time is per configuration.
    overrides.spp = None;
    overrides.time = None;

    let mut scenes = Vec::new();
    for path in &args.scenes {
        let scene = crate::render::load_scene(path, &overrides)?;
        for w in &scene.warnings {
            eprintln!("warning: {w}");
        }
        scenes.push(scene);
    }
    let reference = load_reference(&args, &scenes[0])?;
    for s in &scenes {
        let (w, h) = (s.settings.width, s.settings.height);
        if (w, h) != (reference.width, reference.height) {
            bail!(
                "{} renders {w}×{h} but the reference is {}×{}: give --width {} --height {} \
                 (or a reference of the scene's size)",
                s.source.display(),
                reference.width,
                reference.height,
                reference.width,
                reference.height
            );
        }
    }
    match reference.noise {
        Some(0.0) => eprintln!("reference: {} (exact)", reference.what),
        Some(n) => eprintln!(
            "reference: {}; its own relative MSE, from their spread: {n:.3e} (errors near it \
             measure the reference, not the render)",
            reference.what
        ),
        None => eprintln!(
            "reference: {}; its own noise is unknown (give two or more independent references \
             to measure it); the bias column includes it",
            reference.what
        ),
    }

    // BVHs built so far, by (scene, layout, preset), with their build times.
    let mut bvhs: Vec<(BvhKey, (Arc<Bvh>, f64))> = Vec::new();
    let mut runs = Vec::new();
    for (si, scene) in scenes.iter().enumerate() {
        let shading = ShadingScene::new(scene);
        let techniques = if args.integrators.is_empty() {
            vec![scene.settings.integrator]
        } else {
            args.integrators.clone()
        };
        for &technique in &techniques {
            for (mode_name, mode) in &modes {
                for combo in &combos {
                    let mut settings = scene.settings.clone();
                    settings.integrator = technique;
                    let mut options = RenderOptions {
                        threads: crate::render::threads_or_all(args.threads),
                        ..RenderOptions::default()
                    };
                    let mut bvh_options = BvhOptions::default();
                    for s in combo {
                        match *s {
                            Setting::MaxDepth(v) => settings.max_depth = v,
                            Setting::RrDepth(v) => settings.rr_depth = (v > 0).then_some(v),
                            Setting::Connections(v) => settings.connections = v,
                            Setting::Pool(v) => settings.pool = v,
                            Setting::WaveSize(v) => options.wave_size = v,
                            Setting::Waves(v) => options.waves_per_worker = v,
                            Setting::Threads(v) => options.threads = v,
                            Setting::Bvh(k) => bvh_options.kind = k,
                            Setting::BvhBuild(p) => bvh_options.preset = p,
                        }
                    }
                    settings.spp = 1;
                    settings
                        .validate()
                        .map_err(|e| anyhow::anyhow!("{}: {e}", scene.source.display()))?;
                    let key = (si, bvh_options.kind, bvh_options.preset);
                    let (bvh, build_seconds) = match bvhs.iter().find(|(k, _)| *k == key) {
                        Some((_, b)) => b.clone(),
                        None => {
                            let t = Instant::now();
                            let bvh = Arc::new(Bvh::build_with(&scene.mesh.positions, bvh_options));
                            let b = (bvh, t.elapsed().as_secs_f64());
                            bvhs.push((key, b.clone()));
                            b
                        }
                    };
                    let (tracer, note) = make_tracer(*mode, &args.gpu, bvh)?;
                    let settings_text = combo
                        .iter()
                        .map(Setting::text)
                        .collect::<Vec<_>>()
                        .join(" ");
                    let scene_name = scene.source.file_name().map_or_else(
                        || scene.source.display().to_string(),
                        |n| n.to_string_lossy().into_owned(),
                    );
                    let technique_name =
                        tandem::plan::technique(&shading, &settings, tracer.as_tracer()).name();
                    eprintln!("{scene_name} {technique_name} {mode_name} {settings_text} ({note})");
                    let rows = measure(
                        &shading,
                        &settings,
                        tracer.as_tracer(),
                        &options,
                        (args.start_spp, max_spp, budget),
                        &reference.pixels,
                        args.clock,
                    );
                    runs.push(Run {
                        label: String::new(),
                        scene: scene_name,
                        integrator: technique,
                        mode: mode_name.clone(),
                        settings: settings_text,
                        build_seconds,
                        rows,
                    });
                }
            }
        }
    }
    label_runs(&mut runs);
    if args.clock == Clock::Cpu {
        println!("seconds are CPU-seconds of the process (all threads)");
    }
    print_table(&runs, &args.targets, reference.noise);
    if let Some(path) = &args.csv {
        write_csv(path, &runs, reference.noise)?;
        println!("wrote {}", path.display());
    }
    if let Some(path) = &args.plot {
        let clock = match args.clock {
            Clock::Wall => "seconds (render)",
            Clock::Cpu => "CPU-seconds (all threads)",
        };
        crate::plot::error_plot(
            path,
            &runs_for_plot(&runs),
            &args.targets,
            reference.noise,
            clock,
        )?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// Renders one configuration at doubling sample counts and measures every step.
fn measure(
    shading: &ShadingScene,
    settings: &RenderSettings,
    tracer: &dyn tandem::tracer::Tracer,
    options: &RenderOptions,
    (start, max, budget): (u32, u32, Option<Duration>),
    reference: &[Vec3],
    clock: Clock,
) -> Vec<Row> {
    let mut progressive = Progressive::new(shading, settings, tracer, options);
    let control = RenderControl::default();
    let deadline = budget.map(|b| Instant::now() + b);
    let pixels = (settings.width as u64 * settings.height as u64) as f64;
    let (mut seconds, mut cpu) = (0.0, Some(0.0));
    let mut rows = Vec::new();
    let mut target = start.min(max);
    loop {
        let done = progressive.samples_per_pixel();
        let add = target - done;
        let cpu0 = process_cpu_seconds();
        let t0 = Instant::now();
        let complete = progressive.step([add.div_ceil(2), add / 2], &control, deadline);
        seconds += t0.elapsed().as_secs_f64();
        cpu = match (cpu, cpu0, process_cpu_seconds()) {
            (Some(c), Some(a), Some(b)) => Some(c + (b - a)),
            _ => None,
        };
        let film = progressive.film();
        let samples: u64 = film.halves().iter().map(|f| f.total_samples()).sum();
        let light_paths: u64 = film.halves().iter().map(|f| f.light_paths()).sum();
        // Light tracing has no pixel samples: its light paths count (one per pixel sample).
        let spp = samples.max(light_paths) as f64 / pixels;
        if let Some(error) = film.error_against(reference) {
            rows.push(Row {
                spp,
                seconds: match (clock, cpu) {
                    (Clock::Cpu, Some(c)) => c,
                    _ => seconds,
                },
                wall_seconds: seconds,
                cpu_seconds: cpu,
                error,
                estimated: film.estimated_relative_mse(),
            });
            let last = &rows[rows.len() - 1];
            eprintln!(
                "  {:>9.1} spp {:>9.3} s  relMSE {:.4e}  (variance {:.3e}, rest {:.2e} ± {:.1e})",
                last.spp,
                last.seconds,
                last.error.relative_mse,
                last.error.variance,
                last.error.bias,
                last.error.bias_standard_error
            );
        }
        if !complete || target >= max {
            break;
        }
        target = target.saturating_mul(2).min(max);
    }
    rows
}

/// Labels from what differs between the runs.
fn label_runs(runs: &mut [Run]) {
    let differs = |f: &dyn Fn(&Run) -> String| runs.iter().any(|r| f(r) != f(&runs[0]));
    let scene = differs(&|r| r.scene.clone());
    let tech = differs(&|r| r.integrator.name().to_string());
    let mode = differs(&|r| r.mode.clone());
    let set = differs(&|r| r.settings.clone());
    for r in runs.iter_mut() {
        let mut parts = Vec::new();
        if scene {
            parts.push(r.scene.clone());
        }
        if tech || parts.is_empty() {
            parts.push(r.integrator.name().to_string());
        }
        if mode {
            parts.push(r.mode.clone());
        }
        if set {
            parts.push(r.settings.clone());
        }
        r.label = parts.join(" ");
    }
}

fn print_table(runs: &[Run], targets: &[f64], noise: Option<f64>) {
    let mut head = format!(
        "{:<28} {:>9} {:>9} {:>11} {:>10} {:>11} {:>9}",
        "configuration", "spp", "seconds", "relMSE", "×spp", "×seconds", "bias?"
    );
    for t in targets {
        let _ = write!(head, " {:>11}", format!("s to {t:.0e}"));
    }
    println!("{head}");
    for r in runs {
        let Some(last) = r.rows.last() else {
            println!("{:<28} (no step finished)", r.label);
            continue;
        };
        let e = &last.error;
        let share = bias_share(e, noise);
        let bias = match share {
            Some(b) => format!("{:.0} %", 100.0 * b),
            None => "–".into(),
        };
        let mut line = format!(
            "{:<28} {:>9.1} {:>9.3} {:>11.4e} {:>10.4} {:>11.4e} {:>9}",
            r.label,
            last.spp,
            last.seconds,
            e.relative_mse,
            e.relative_mse * last.spp,
            e.relative_mse * last.seconds,
            bias
        );
        for &t in targets {
            let cell = match time_to(&r.rows, t) {
                Some(s) => format!("{s:.3}"),
                None if noise.is_some_and(|n| n > t / 3.0) => "ref. noise".into(),
                None if share.is_some_and(|b| b > 0.2) => "biased".into(),
                // Not reached: where the error still falls as 1/t, extrapolated.
                None => format!("~{:.3}", last.seconds * e.relative_mse / t),
            };
            let _ = write!(line, " {cell:>11}");
        }
        println!("{line}");
    }
    println!(
        "relMSE: mean of (x − r)² / (r² + {}); ×spp and ×seconds: relMSE times samples per pixel \
         and seconds (constant where error falls as 1/N; lower is better)",
        tandem::metric::RELATIVE_MSE_EPSILON
    );
    println!(
        "bias?: the share of the last relMSE that neither the halves' variance nor the reference's \
         known noise explains (bias, or unknown reference noise), where above 3 standard errors \
         (fireflies make it noisy by 10–20 %); ~: extrapolated at 1/t from the last step"
    );
    for r in runs.iter().filter(|r| r.build_seconds > 0.0) {
        if runs.iter().any(|o| o.settings != r.settings) && r.settings.contains("bvh") {
            println!("  {}: BVH built in {:.3} s", r.label, r.build_seconds);
        }
    }
}

fn write_csv(path: &Path, runs: &[Run], noise: Option<f64>) -> Result<()> {
    let mut s = String::from(
        "configuration,scene,integrator,mode,settings,step,spp,wall_seconds,cpu_seconds,\
         build_seconds,relative_mse,mean_absolute_error,variance,bias,bias_standard_error,\
         estimated_relative_mse,reference_noise\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:e}"));
    for r in runs {
        for (i, row) in r.rows.iter().enumerate() {
            let e = &row.error;
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{:e},{:e},{:e},{:e},{:e},{},{}",
                r.label,
                r.scene,
                r.integrator.name(),
                r.mode,
                r.settings,
                i,
                row.spp,
                row.wall_seconds,
                opt(row.cpu_seconds),
                r.build_seconds,
                e.relative_mse,
                e.mean_absolute_error,
                e.variance,
                e.bias,
                e.bias_standard_error,
                opt(row.estimated),
                opt(noise)
            );
        }
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, s).with_context(|| format!("writing {}", path.display()))
}

fn runs_for_plot(runs: &[Run]) -> Vec<crate::plot::Curve> {
    runs.iter()
        .map(|r| crate::plot::Curve {
            label: r.label.clone(),
            points: r
                .rows
                .iter()
                .map(|row| (row.seconds, row.spp, row.error.relative_mse))
                .collect(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(seconds: f64, e: f64) -> Row {
        Row {
            spp: seconds,
            seconds,
            wall_seconds: seconds,
            cpu_seconds: None,
            error: tandem::metric::ErrorSplit {
                relative_mse: e,
                mean_absolute_error: 0.0,
                variance: e,
                bias: 0.0,
                bias_standard_error: 0.0,
            },
            estimated: None,
        }
    }

    #[test]
    fn time_to_a_target_interpolates_in_log_log() {
        let rows = [row(1.0, 1e-1), row(2.0, 5e-2), row(4.0, 2.5e-2)];
        // 1/t: 0.0707 is reached at √2 s.
        let t = time_to(&rows, 0.1 / 2f64.sqrt()).unwrap();
        assert!((t - 2f64.sqrt()).abs() < 1e-9, "{t}");
        assert_eq!(time_to(&rows, 0.2), Some(1.0));
        assert_eq!(time_to(&rows, 1e-3), None);
    }

    #[test]
    fn settings_vary_as_a_product_and_bad_keys_are_named() {
        let c = combinations(&["max_depth=4,8".into(), "bvh_build=fast,slow".into()]).unwrap();
        assert_eq!(c.len(), 4);
        assert_eq!(c[1][1], Setting::BvhBuild(BuildPreset::Slow));
        let e = combinations(&["depth=4".into()]).unwrap_err().to_string();
        assert!(
            e.contains("unknown setting `depth`") && e.contains("max_depth"),
            "{e}"
        );
        let e = combinations(&["max_depth=four".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("four"), "{e}");
        assert!(combinations(&["max_depth".into()]).is_err());
    }
}
