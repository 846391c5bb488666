//! `tandem generate`: writes a generated scene (`tandem::scene::generate`) as OBJ + MTL + a
//! scene file, or the spheres scene's sky map as an EXR.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use tandem::scene::generate::{self, obj_writer, spheres, GeneratorParams};

/// Which generator `tandem generate` runs.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum What {
    /// The walled city (`--triangles`, `--seed`).
    City,
    /// The courtyard with an open roof (`--arches`).
    Courtyard,
    /// Spheres on a ground for an environment map (`--seed`).
    Spheres,
    /// The spheres scene's latitude–longitude sky map, to `--out FILE.exr`.
    SkyMap,
}

/// Arguments of `tandem generate`.
#[derive(clap::Args, Debug, Clone)]
pub struct GenerateArgs {
    /// What to generate.
    pub what: What,
    /// City: the triangle count to approach (10000 to 200000000).
    #[arg(long, default_value_t = 100_000)]
    pub triangles: u64,
    /// City, spheres: the layout's seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Courtyard: arches per short side of the yard (2 to 64).
    #[arg(long, default_value_t = 5)]
    pub arches: u32,
    /// Output folder (it gets NAME.obj, NAME.mtl and NAME.toml); for sky-map, the EXR file.
    #[arg(long)]
    pub out: PathBuf,
    /// Sky map: width in texels (the height is half of it).
    #[arg(long, default_value_t = 128)]
    pub width: u32,
}

/// Runs `tandem generate`.
pub fn run(args: &GenerateArgs) -> Result<()> {
    let params = match args.what {
        What::SkyMap => {
            if !(4..=16384).contains(&args.width) || !args.width.is_multiple_of(2) {
                bail!("--width {} must be even and in 4..=16384", args.width);
            }
            let (w, h) = (args.width as usize, args.width as usize / 2);
            let pixels = spheres::sky_map(w, h);
            tandem::film::write_exr(&args.out, w as u32, h as u32, &pixels)?;
            println!("sky map {w} × {h} written to {}", args.out.display());
            return Ok(());
        }
        What::City => GeneratorParams::City {
            triangles: args.triangles,
            seed: args.seed,
        },
        What::Courtyard => GeneratorParams::Courtyard {
            arches: args.arches,
        },
        What::Spheres => GeneratorParams::Spheres { seed: args.seed },
    };
    let start = Instant::now();
    let model = generate::generate(&params)?;
    let generated = start.elapsed();
    let name = params.name();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let (obj, mtl, toml) = (
        args.out.join(format!("{name}.obj")),
        args.out.join(format!("{name}.mtl")),
        args.out.join(format!("{name}.toml")),
    );
    let start = Instant::now();
    let overrides = obj_writer::write_obj(&model, &obj, &mtl)
        .with_context(|| format!("cannot write {}", obj.display()))?;
    let written = start.elapsed();
    let (eye, at) = model.view;
    let mut text = format!(
        "# Written by `tandem generate` ({params:?}). Lit by a uniform environment here; the\n\
         # shipped scenes/{name}*.toml use the sun and sky (docs/scene-format.md).\n\
         [[model]]\npath = \"{name}.obj\"\n\n\
         [camera]\nposition = [{}, {}, {}]\nlook_at = [{}, {}, {}]\nfov_y = {}\n\n\
         [image]\nwidth = 512\nheight = 384\n\n[render]\nspp = 16\n\n\
         [environment]\ntype = \"uniform\"\nradiance = 1\n",
        eye.x,
        eye.y,
        eye.z,
        at.x,
        at.y,
        at.z,
        if name == "courtyard" { 70 } else { 40 }
    );
    for (material, lines) in overrides {
        text.push_str(&format!("\n[materials.{material}]\n{lines}\n"));
    }
    std::fs::write(&toml, text).with_context(|| format!("cannot write {}", toml.display()))?;
    println!(
        "{name}: {} triangles, {} materials; generated in {:.2} s, OBJ written in {:.2} s: {}, {}, {}",
        model.mesh.len(),
        model.materials.len(),
        generated.as_secs_f64(),
        written.as_secs_f64(),
        obj.display(),
        mtl.display(),
        toml.display()
    );
    Ok(())
}
