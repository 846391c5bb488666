//! Build a scene in code, without any file: a floor, a box and a square light, seen by a
//! pinhole camera. Then read the pixels and continue the render.
//!
//! ```text
//! cargo run --release -p tandem-examples --example scene_in_code
//! ```

use glam::Vec3;
use tandem::scene::{Camera, Material, Mesh, RenderSettings, Scene};
use tandem::{RenderError, Renderer};

/// The two triangles of the quad `a b c d` (counter-clockwise seen from the side it faces).
fn quad(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> [[Vec3; 3]; 2] {
    [[a, b, c], [a, c, d]]
}

/// A floor (material 0), an axis-aligned box on it (material 1) and a light above (material 2).
fn scene(width: u32, height: u32) -> Scene {
    let v = Vec3::new;
    let mut mesh = Mesh::default();
    let mut add = |tris: [[Vec3; 3]; 2], material: u32| {
        mesh.positions.extend(tris);
        mesh.material.extend([material; 2]);
    };
    // Floor at y = 0, facing up.
    add(
        quad(
            v(-3., 0., 3.),
            v(3., 0., 3.),
            v(3., 0., -3.),
            v(-3., 0., -3.),
        ),
        0,
    );
    // A unit box: five faces (the bottom is never seen), each facing out.
    let (lo, hi) = (v(-0.5, 0.0, -0.5), v(0.5, 1.0, 0.5));
    add(
        quad(
            v(lo.x, hi.y, hi.z),
            v(hi.x, hi.y, hi.z),
            v(hi.x, hi.y, lo.z),
            v(lo.x, hi.y, lo.z),
        ),
        1,
    );
    add(
        quad(
            v(lo.x, lo.y, hi.z),
            v(hi.x, lo.y, hi.z),
            v(hi.x, hi.y, hi.z),
            v(lo.x, hi.y, hi.z),
        ),
        1,
    );
    add(
        quad(
            v(hi.x, lo.y, lo.z),
            v(lo.x, lo.y, lo.z),
            v(lo.x, hi.y, lo.z),
            v(hi.x, hi.y, lo.z),
        ),
        1,
    );
    add(
        quad(
            v(hi.x, lo.y, hi.z),
            v(hi.x, lo.y, lo.z),
            v(hi.x, hi.y, lo.z),
            v(hi.x, hi.y, hi.z),
        ),
        1,
    );
    add(
        quad(
            v(lo.x, lo.y, lo.z),
            v(lo.x, lo.y, hi.z),
            v(lo.x, hi.y, hi.z),
            v(lo.x, hi.y, lo.z),
        ),
        1,
    );
    // A square light at y = 3, facing down.
    add(
        quad(
            v(-0.5, 3., -0.5),
            v(0.5, 3., -0.5),
            v(0.5, 3., 0.5),
            v(-0.5, 3., 0.5),
        ),
        2,
    );

    let settings = RenderSettings {
        width,
        height,
        spp: 16,
        ..RenderSettings::default()
    };
    let camera = Camera::look_at(v(2.5, 2.0, 4.0), v(0.0, 0.5, 0.0), Vec3::Y, 40.0)
        .expect("a valid view direction");
    Scene {
        source: "(built in code)".into(),
        mesh,
        materials: vec![
            Material::lambertian("floor", Vec3::splat(0.6)),
            Material::lambertian("box", v(0.7, 0.3, 0.2)),
            Material::lambertian("light", Vec3::ZERO).with_emission(Vec3::splat(20.0)),
        ],
        camera,
        environments: Vec::new(),
        portals: Vec::new(),
        settings,
        warnings: Vec::new(),
    }
}

/// Renders the scene, then as many samples again, and returns the mean radiance of the image.
fn run(width: u32, height: u32, spp: u32) -> Result<Vec3, RenderError> {
    let mut renderer = Renderer::new(scene(width, height)).spp(spp);
    let mut image = renderer.render()?;
    // Continue: the image is now the one a render of 2 · spp samples would give.
    renderer.resume(&mut image, spp)?;
    let pixels = image.pixels();
    let mean = pixels.iter().sum::<Vec3>() / pixels.len() as f32;
    let out = tandem_examples::out_dir()
        .map_err(|e| RenderError::Invalid(e.to_string()))?
        .join("scene_in_code.exr");
    image.write_exr(&out)?;
    image.write_png(out.with_extension("png"), 0.0)?;
    println!(
        "{}×{}, {} samples per pixel, mean radiance {mean}, wrote {} and a PNG beside it",
        image.width(),
        image.height(),
        2 * spp,
        out.display()
    );
    Ok(mean)
}

fn main() -> Result<(), RenderError> {
    run(320, 240, 32)?;
    Ok(())
}

#[test]
fn renders_tiny() {
    let mean = run(24, 16, 2).unwrap();
    assert!(mean.min_element() > 0.0 && mean.is_finite(), "{mean}");
}
