//! A benchmark, not a test: the speed a program that depends on `tandem` gets. Renders the
//! Cornell box at 64 samples per pixel through [`Renderer`] several times and prints the
//! median samples per second, to compare with `tandem render scenes/cornell-box.toml --spp 64
//! --mode cpu` on the same machine.
//!
//! A dependent crate does not get the workspace's `.cargo/config.toml` (`target-cpu=x86-64-v3`);
//! to build this the way it would be built, override the flags:
//!
//! ```text
//! RUSTFLAGS="" cargo run --release -p tandem-examples --example embed_bench \
//!     --target-dir target/plain -- [RUNS] [OUT.exr] [SCENE] [SPP]
//! ```
//!
//! `OUT.exr` receives the last run's image, to compare byte for byte with the command's
//! (`tandem render scenes/cornell-box.toml --spp 64 --out CLI.exr`): the image must not depend
//! on how the crate was built. `SCENE` (default the shipped Cornell box, whose 46 triangles
//! take the ray-packet path) and `SPP` (default 64) measure other scenes, for example one large
//! enough for the BVH walk (`tests/scenes/cornell-sphere-mitsuba.toml`).

use tandem::Renderer;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let runs: usize = std::env::args().nth(1).map_or(Ok(5), |s| s.parse())?;
    let out = std::env::args()
        .nth(2)
        .filter(|s| !s.is_empty() && s != "-");
    let scene = std::env::args()
        .nth(3)
        .map_or_else(tandem_examples::cornell_box, std::path::PathBuf::from);
    let spp: u32 = std::env::args().nth(4).map_or(Ok(64), |s| s.parse())?;
    let built_for_avx2 = cfg!(target_feature = "avx2");
    let mut rates = Vec::new();
    for run in 0..runs.max(1) {
        let image = Renderer::from_path(&scene)?.spp(spp).render()?;
        let s = &image.stats()[0];
        println!(
            "run {run}: {:.3} s, {:.3} M samples/s",
            s.wall.as_secs_f64(),
            s.samples_per_second() / 1e6
        );
        rates.push(s.samples_per_second());
        if let Some(out) = &out {
            image.write_exr(out)?;
        }
    }
    rates.sort_by(f64::total_cmp);
    println!(
        "median {:.3} M samples/s over {} runs (hot loops: {}; crate built with AVX2 enabled: {})",
        rates[rates.len() / 2] / 1e6,
        rates.len(),
        tandem::isa::active().name(),
        built_for_avx2
    );
    Ok(())
}
