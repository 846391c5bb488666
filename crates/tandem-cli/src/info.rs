//! `tandem info`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use glam::Vec3;
use tandem::interaction::ShadingScene;
use tandem::light::luminance;
use tandem::scene::SurfaceModel;

/// Arguments of `tandem info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// Scene file (.toml) or model (.obj).
    pub scene: PathBuf,
}

/// Runs `tandem info`.
pub fn run(args: InfoArgs) -> Result<()> {
    let scene = tandem::scene::load(&args.scene)?;
    let shading = ShadingScene::new(&scene);
    let mesh = &scene.mesh;
    let (lo, hi) = mesh.positions.iter().flatten().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    println!("scene {}", scene.source.display());
    println!("  triangles          {}", mesh.len());
    println!("  bounds             {lo} .. {hi} (size {})", hi - lo);
    println!(
        "  shading normals    {}",
        if mesh.normals.is_empty() { "no" } else { "yes" }
    );
    println!(
        "  texture coords     {}",
        if mesh.uvs.is_empty() { "no" } else { "yes" }
    );
    println!("  materials          {}", scene.materials.len());
    let mut used = vec![0usize; scene.materials.len()];
    for &m in &mesh.material {
        used[m as usize] += 1;
    }
    for (m, n) in scene.materials.iter().zip(&used) {
        let model = match m.surface {
            SurfaceModel::Lambertian { albedo } => format!("lambertian albedo {albedo}"),
            SurfaceModel::Mirror { reflectance } => format!("mirror reflectance {reflectance}"),
            SurfaceModel::Glass { ior } => format!("glass ior {ior}"),
            SurfaceModel::Glossy {
                diffuse,
                specular,
                exponent,
            } => {
                format!("glossy (Blinn) diffuse {diffuse} specular {specular} exponent {exponent}")
            }
            SurfaceModel::RoughConductor {
                reflectance,
                roughness,
            } => {
                format!("rough conductor (GGX) reflectance {reflectance} alpha {roughness}")
            }
            SurfaceModel::RoughGlass { ior, roughness } => {
                format!("rough glass (GGX) ior {ior} alpha {roughness}")
            }
        };
        let texture = match &m.albedo_texture {
            Some(_) => {
                let file = m.mtl.as_ref().and_then(|p| p.textures.get("map_Kd"));
                format!(
                    ", diffuse texture {}",
                    file.map_or("(map_Kd)", String::as_str)
                )
            }
            None => String::new(),
        };
        let e = if m.is_emissive() {
            format!(", emits {}", m.emission)
        } else {
            String::new()
        };
        println!("    {:<20} {model}{texture}{e} ({n} triangles)", m.name);
    }
    let lights = &shading.lights;
    let power: f32 = lights
        .area_lights()
        .iter()
        .map(|l| luminance(l.radiance) * l.area * std::f32::consts::PI)
        .sum();
    println!(
        "  lights             {} emissive triangles, total power {:.4} (luminance · area · π){}",
        lights.area_lights().len(),
        power,
        match lights.environment() {
            Some(e) => format!(", uniform environment {}", e.radiance),
            None => String::new(),
        }
    );
    let c = &scene.camera;
    println!(
        "  camera             at {} looking {} up {} ({:?})",
        c.position, c.forward, c.up, c.projection
    );
    let s = &scene.settings;
    println!(
        "  settings           {}×{}, {} spp, max depth {}, roulette {}, seed {}, integrator {}",
        s.width,
        s.height,
        s.spp,
        s.max_depth,
        s.rr_depth
            .map_or("off".to_string(), |d| format!("from depth {d}")),
        s.seed,
        s.integrator
    );
    for w in &scene.warnings {
        println!("  warning: {w}");
    }
    println!("{}", shading.plan);
    let materials = tandem::integrator::path::MaterialLanes::new(&shading);
    let mut used = vec![false; shading.materials.bsdfs.len()];
    for &m in &scene.mesh.material {
        used[m as usize] = true;
    }
    let (mut lane, mut generic) = (0, 0);
    for (m, _) in used.iter().enumerate().filter(|(_, &u)| u) {
        match materials.kernel(m as u32) {
            tandem::integrator::path::VertexKernel::Generic => generic += 1,
            _ => lane += 1,
        }
    }
    println!(
        "  shading            {}; used materials: {lane} by the Lambertian lane kernel, {generic} \
         by the generic per-lane code",
        crate::render::shading_note(
            tandem::integrator::path::lanes(tandem::isa::active()),
            true,
            None
        )
    );
    Ok(())
}
