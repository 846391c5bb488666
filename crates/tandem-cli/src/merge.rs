//! `tandem merge`: shard files of one render added into its image, and `--status` of a folder
//! of shards.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;
use tandem::film::Film;
use tandem::shard::{check_set, id_text, list_ranges, ShardFile};

use crate::output::Output;
use crate::render::duration_text;
use crate::shard::{read_marker, EXTENSION, RUNNING_SUFFIX};

/// Arguments of `tandem merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Shard files written by `tandem render --shard K/N`, in any order.
    #[arg(required_unless_present = "status")]
    pub shards: Vec<PathBuf>,
    /// Output image: FILE.exr writes the radiance and a PNG preview beside it, FILE.png only
    /// the 8-bit preview. Checked before the shards are read.
    #[arg(long, required_unless_present = "status")]
    pub out: Option<PathBuf>,
    /// Merge although shards are missing: the image of the samples that are there (unbiased,
    /// noisier), with a note of how many.
    #[arg(long)]
    pub partial: bool,
    /// Exposure of the PNG preview in stops.
    #[arg(long, default_value_t = 0.0)]
    pub exposure: f32,
    /// Print which shards of the renders in DIR are done, running or missing; merge nothing.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["shards", "out", "partial"])]
    pub status: Option<PathBuf>,
}

/// Runs `tandem merge`.
pub fn run(args: MergeArgs) -> Result<()> {
    if let Some(dir) = &args.status {
        return status(dir);
    }
    let Some(out) = args.out.clone() else {
        bail!("--out is needed: the image to write");
    };
    let out = Output::new(out)?;
    out.check_writable()?;

    // Each shard is added as it is read and its sums then dropped, so that merging needs the
    // memory of one shard and the image; the set is checked (same render, no duplicate, none
    // missing) before anything is written.
    let t_read = Instant::now();
    let mut film: Option<Film> = None;
    let mut shards = Vec::with_capacity(args.shards.len());
    let mut bytes = 0u64;
    for path in &args.shards {
        let mut shard = ShardFile::read(path)?;
        bytes += std::fs::metadata(path).map_or(0, |m| m.len());
        match &film {
            None => {
                film =
                    Some(Film::from_sums(&shard.film).with_context(|| path.display().to_string())?)
            }
            // The only failure is a film of another size or range, which the set check below
            // reports with both files' names; nothing is written then.
            Some(f) => {
                let _ = f.add_sums(&shard.film);
            }
        }
        shard.film.pixels = Vec::new();
        shard.film.splats = None;
        shards.push((path.clone(), shard));
    }
    let read_time = t_read.elapsed();
    let set = check_set(shards, args.partial)?;
    let Some(film) = film else {
        bail!("no shard files given");
    };

    let t_out = Instant::now();
    let written = out.write(&film, args.exposure);
    let out_time = t_out.elapsed();

    let first = &set.shards[0].1;
    let count = first.spec.count;
    let present = set.shards.len();
    let samples: u64 = set.shards.iter().map(|(_, s)| s.stats.samples).sum();
    let pixels = film.width() as u64 * film.height() as u64;
    println!(
        "merged {present} of {count} shards of {} (render {}, {}×{}, {} samples per pixel asked, by {})",
        first.scene,
        id_text(first.render_id),
        film.width(),
        film.height(),
        first.spp,
        first.integrator
    );
    println!(
        "  {samples} samples ({:.3} per pixel){}",
        samples as f64 / pixels.max(1) as f64,
        if film.light_paths() > 0 {
            format!(", {} light paths", film.light_paths())
        } else {
            String::new()
        }
    );
    if !set.missing.is_empty() {
        println!(
            "  partial: {} missing; the image is the unbiased estimate of the samples of the \
             {present} present ({:.1} % of the render's)",
            shards_are(&set.missing),
            100.0 * present as f64 / count as f64
        );
    }
    let early: Vec<u32> = set
        .shards
        .iter()
        .filter(|(_, s)| s.stats.stopped_early)
        .map(|(_, s)| s.spec.index)
        .collect();
    if !early.is_empty() {
        let (lo, hi) = (0..film.width() * film.height())
            .map(|p| film.sample_count(p))
            .fold((u64::MAX, 0), |(lo, hi), c| (lo.min(c), hi.max(c)));
        println!(
            "  {} stopped before the last sample (time limit or interrupt): each pixel is the \
             mean of the samples it got, {lo} to {hi}",
            shards_named(&early)
        );
    }
    let render: Duration = set
        .shards
        .iter()
        .map(|(_, s)| Duration::from_nanos(s.stats.wall_nanos))
        .sum();
    let longest = set
        .shards
        .iter()
        .map(|(_, s)| Duration::from_nanos(s.stats.wall_nanos))
        .max()
        .unwrap_or_default();
    println!(
        "  shards rendered for {:.3} s in all, the longest {:.3} s",
        render.as_secs_f64(),
        longest.as_secs_f64()
    );
    println!(
        "  wall time: {:.3} s reading and adding {present} shard files ({:.1} MB), {:.3} s writing images",
        read_time.as_secs_f64(),
        bytes as f64 / 1e6,
        out_time.as_secs_f64()
    );
    match written {
        Ok(files) => println!("  wrote {}", crate::output::list(&files)),
        Err(failure) => return Err(failure.into_error()),
    }
    Ok(())
}

/// `shard 2` or `shards 1-3, 5`.
fn shards_named(indices: &[u32]) -> String {
    match indices {
        [one] => format!("shard {one}"),
        _ => format!("shards {}", list_ranges(indices)),
    }
}

/// `shard 2 is` or `shards 1-3, 5 are`.
fn shards_are(indices: &[u32]) -> String {
    let verb = if indices.len() == 1 { "is" } else { "are" };
    format!("{} {verb}", shards_named(indices))
}

/// One render's shards in a folder.
#[derive(Default)]
struct RenderState {
    scene: String,
    count: u32,
    done: BTreeMap<u32, PathBuf>,
    running: BTreeMap<u32, crate::shard::Marker>,
}

/// `tandem merge --status DIR`.
fn status(dir: &Path) -> Result<()> {
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("cannot read folder {}", dir.display()))?;
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    let mut renders: BTreeMap<String, RenderState> = BTreeMap::new();
    let mut damaged = Vec::new();
    let suffix = format!(".{EXTENSION}{RUNNING_SUFFIX}");
    for p in &paths {
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
        let Some(name) = name else { continue };
        if name.ends_with(&suffix) {
            if let Some(m) = read_marker(p) {
                let r = renders.entry(m.render.clone()).or_default();
                r.scene = m.scene.clone();
                r.count = m.spec.count;
                r.running.insert(m.spec.index, m);
            }
        } else if p.extension().and_then(|e| e.to_str()) == Some(EXTENSION) {
            match ShardFile::read(p) {
                Ok(s) => {
                    let r = renders.entry(id_text(s.render_id)).or_default();
                    r.scene = s.scene;
                    r.count = s.spec.count;
                    r.done.insert(s.spec.index, p.clone());
                }
                Err(e) => damaged.push(e.to_string()),
            }
        }
    }
    if renders.is_empty() && damaged.is_empty() {
        println!("no shards in {}", dir.display());
        return Ok(());
    }
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    for (id, r) in &renders {
        println!("render {id} of {} in {} shards:", r.scene, r.count);
        let done: Vec<u32> = r.done.keys().copied().collect();
        let running: Vec<u32> = r
            .running
            .keys()
            .copied()
            .filter(|k| !r.done.contains_key(k))
            .collect();
        let missing: Vec<u32> = (1..=r.count)
            .filter(|k| !r.done.contains_key(k) && !running.contains(k))
            .collect();
        let or_none = |v: &[u32]| {
            if v.is_empty() {
                "none".to_string()
            } else {
                list_ranges(v)
            }
        };
        println!("  done: {} ({} of {})", or_none(&done), done.len(), r.count);
        println!("  running: {}", or_none(&running));
        for k in &running {
            let m = &r.running[k];
            println!(
                "    shard {} by process {} on {}, for {}",
                m.spec,
                m.pid,
                m.host,
                duration_text(Duration::from_secs(now.saturating_sub(m.started)))
            );
        }
        println!("  missing: {}", or_none(&missing));
    }
    for d in &damaged {
        println!("damaged: {d}");
    }
    Ok(())
}
