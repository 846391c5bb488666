//! `tandem compare`: the error of rendered images against a reference (the mean of one or
//! more reference renders), as the accuracy studies measure it ([`tandem::metric`]).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use glam::Vec3;
use tandem::texture::{ColorSpace, Texture};

/// Arguments of `tandem compare`.
#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Images to measure (EXR).
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Reference image (EXR); given several times, their mean (independent renders of the same
    /// scene make a less noisy reference together).
    #[arg(long = "reference", required = true)]
    pub references: Vec<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// The pixels of image `path` and its size.
pub(crate) fn read(path: &Path) -> Result<(Vec<Vec3>, usize, usize)> {
    let t = Texture::load(path, ColorSpace::Linear)
        .with_context(|| format!("reading image {}", path.display()))?;
    let (w, h) = (t.width(), t.height());
    let pixels = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| t.texel(x, y))
        .collect();
    Ok((pixels, w, h))
}

/// Runs `tandem compare`.
pub fn run(args: CompareArgs) -> Result<()> {
    let (mut reference, w, h) = read(&args.references[0])?;
    for r in &args.references[1..] {
        let (p, rw, rh) = read(r)?;
        if (rw, rh) != (w, h) {
            bail!(
                "reference {} is {rw}×{rh}, but {} is {w}×{h}",
                r.display(),
                args.references[0].display()
            );
        }
        for (a, b) in reference.iter_mut().zip(&p) {
            *a += *b;
        }
    }
    let n = args.references.len() as f32;
    for p in &mut reference {
        *p /= n;
    }
    let mut rows = Vec::new();
    for path in &args.images {
        let (img, iw, ih) = read(path)?;
        if (iw, ih) != (w, h) {
            bail!(
                "{} is {iw}×{ih}, but the reference is {w}×{h}",
                path.display()
            );
        }
        let e = tandem::metric::image_error(&img, &reference).expect("same size, not empty");
        rows.push((path.clone(), e));
    }
    if args.json {
        let v: Vec<serde_json::Value> = rows
            .iter()
            .map(|(p, e)| {
                serde_json::json!({
                    "image": p.display().to_string(),
                    "relative_mse": e.relative_mse,
                    "mse": e.mse,
                    "mean_ratio": e.mean_ratio,
                })
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!(
        "reference: mean of {} image(s), {w}×{h}; relMSE = mean of (a − b)² / (b² + {})",
        args.references.len(),
        tandem::metric::RELATIVE_MSE_EPSILON
    );
    println!("{:>12} {:>12} {:>10}  image", "relMSE", "MSE", "mean ratio");
    for (p, e) in &rows {
        println!(
            "{:>12.4e} {:>12.4e} {:>10.5}  {}",
            e.relative_mse,
            e.mse,
            e.mean_ratio,
            p.display()
        );
    }
    Ok(())
}
