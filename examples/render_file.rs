//! Render a scene file in one call and write the image.
//!
//! ```text
//! cargo run --release -p tandem-examples --example render_file -- [SCENE] [SPP]
//! ```

use std::path::{Path, PathBuf};

use tandem::{RenderError, Renderer};

/// Renders `scene` at `spp` samples per pixel (and `size`, when given) into `out`.
fn render(scene: &Path, spp: u32, size: Option<(u32, u32)>, out: &Path) -> Result<(), RenderError> {
    let mut renderer = Renderer::from_path(scene)?.spp(spp);
    if let Some((w, h)) = size {
        renderer = renderer.size(w, h);
    }
    let image = renderer.render()?;
    image.write_exr(out)?;
    image.write_png(out.with_extension("png"), 0.0)?;
    let s = &image.stats()[0];
    println!(
        "{}: {}×{} at {spp} spp in {:.2} s ({:.2} M samples/s), wrote {}",
        scene.display(),
        image.width(),
        image.height(),
        s.wall.as_secs_f64(),
        s.samples_per_second() / 1e6,
        out.display()
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let scene = args
        .next()
        .map_or_else(tandem_examples::cornell_box, PathBuf::from);
    let spp = args.next().map_or(Ok(16), |s| s.parse())?;
    let out = tandem_examples::out_dir()?.join("render_file.exr");
    render(&scene, spp, None, &out)?;
    Ok(())
}

#[test]
fn renders_tiny() {
    let out = std::env::temp_dir().join(format!("render_file-{}.exr", std::process::id()));
    render(&tandem_examples::cornell_box(), 2, Some((16, 16)), &out).unwrap();
    assert!(out.exists());
    // And a bad setting is an error, not a black image.
    assert!(render(&tandem_examples::cornell_box(), 0, Some((16, 16)), &out).is_err());
}
