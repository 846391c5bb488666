//! `tandem info`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use glam::Vec3;
use tandem::interaction::ShadingScene;
use tandem::light::luminance;
use tandem::scene::{IntegratorKind, Projection, SurfaceModel};

/// A number for people: no `-0`, at most four significant digits after the point.
fn num(x: f32) -> String {
    let x = if x == 0.0 { 0.0 } else { x };
    if x.fract() == 0.0 && x.abs() < 1e9 {
        return format!("{x}");
    }
    let magnitude = x.abs().log10().floor() as i32;
    let decimals = (3 - magnitude).clamp(0, 6) as usize;
    let s = format!("{x:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

/// A vector for people: `(278, 273, -800)`.
fn vec3(v: Vec3) -> String {
    format!("({}, {}, {})", num(v.x), num(v.y), num(v.z))
}

/// A camera projection in words.
fn projection(p: &Projection) -> String {
    match p {
        Projection::Pinhole { fov_y_degrees } => {
            format!("pinhole, {}° vertical field of view", num(*fov_y_degrees))
        }
        Projection::ThinLens {
            fov_y_degrees,
            lens_radius,
            focus_distance,
        } => format!(
            "thin lens of radius {} focused at {}, {}° vertical field of view",
            num(*lens_radius),
            num(*focus_distance),
            num(*fov_y_degrees)
        ),
    }
}

/// A light-transport technique in words.
fn integrator(k: IntegratorKind) -> &'static str {
    match k {
        IntegratorKind::Path => "pt: path tracing (next-event estimation, MIS)",
        IntegratorKind::LightTracing => "lt: light tracing (light paths joined to the camera)",
        IntegratorKind::TwoWay => {
            "twoway: two-way path tracing (light sampling, emitter hits, lens connections)"
        }
        IntegratorKind::Bidirectional => {
            "bdpt: bidirectional path tracing (every (s, t) strategy, power heuristic)"
        }
        IntegratorKind::Combinatorial => {
            "cbdpt: combinatorial bidirectional path tracing (a pool of light subpaths per sample index, shared)"
        }
        IntegratorKind::Auto => "auto: the technique the render plan picks",
    }
}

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
    println!(
        "  bounds             {} to {} (size {})",
        vec3(lo),
        vec3(hi),
        vec3(hi - lo)
    );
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
            SurfaceModel::Lambertian { albedo } => format!("lambertian albedo {}", vec3(albedo)),
            SurfaceModel::Mirror { reflectance } => {
                format!("mirror reflectance {}", vec3(reflectance))
            }
            SurfaceModel::Glass { ior } => format!("glass ior {}", num(ior)),
            SurfaceModel::Glossy {
                diffuse,
                specular,
                exponent,
            } => {
                format!(
                    "glossy (Blinn) diffuse {} specular {} exponent {}",
                    vec3(diffuse),
                    vec3(specular),
                    num(exponent)
                )
            }
            SurfaceModel::RoughConductor {
                reflectance,
                roughness,
            } => {
                format!(
                    "rough conductor (GGX) reflectance {} alpha {}",
                    vec3(reflectance),
                    num(roughness)
                )
            }
            SurfaceModel::RoughGlass { ior, roughness } => {
                format!(
                    "rough glass (GGX) ior {} alpha {}",
                    num(ior),
                    num(roughness)
                )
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
            format!(", emits {}", vec3(m.emission))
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
        "  lights             {} emissive triangles, total power {} (luminance · area · π)",
        lights.area_lights().len(),
        num(power),
    );
    for e in &scene.environments {
        let what = match e {
            tandem::scene::Environment::Uniform { radiance } => {
                format!("uniform dome of radiance {}", vec3(*radiance))
            }
            tandem::scene::Environment::Map {
                path, image, scale, ..
            } => format!(
                "map {} ({}×{}), intensity {}",
                path.display(),
                image.width(),
                image.height(),
                num(*scale)
            ),
            tandem::scene::Environment::Sky(s) => format!(
                "Preetham sky, turbidity {}, sun at {}° elevation and {}° azimuth{}, intensity {}",
                num(s.turbidity),
                num(s.sun_elevation),
                num(s.sun_azimuth),
                if s.sun { "" } else { " (no disk)" },
                num(s.intensity)
            ),
        };
        println!("    at infinity      {what}");
    }
    let c = &scene.camera;
    println!(
        "  camera             at {} looking {} up {} ({})",
        vec3(c.position),
        vec3(c.forward),
        vec3(c.up),
        projection(&c.projection)
    );
    let s = &scene.settings;
    println!(
        "  settings           {}×{}, {} spp, max depth {}, roulette {}, seed {}, {}",
        s.width,
        s.height,
        s.spp,
        s.max_depth,
        s.rr_depth
            .map_or("off".to_string(), |d| format!("from depth {d}")),
        s.seed,
        integrator(s.integrator)
    );
    // What `auto` runs (or would run) for this scene, and why: the plan and the light-reach
    // probe through a CPU tracer (the render's own tracer in a render).
    let tracer = tandem::tracer::CpuTracer::new(tandem::accel::Bvh::build(
        &scene.mesh.positions,
        tandem::accel::BvhKind::default(),
    ));
    let reach = tandem::plan::LightReach::measure(&shading, s, &tracer);
    if let Some(r) = reach {
        println!(
            "  light reach        {:.1} % of {} light samples from the first surfaces the camera \
             sees reach the light unoccluded",
            100.0 * r.share,
            r.samples
        );
        println!(
            "  mirrors, glass     {:.1} % of the directions those surfaces scatter to meet a \
             mirror or glass first",
            100.0 * r.delta_seen
        );
    }
    let (k, why) = shading.plan.choose_integrator(reach);
    println!("  auto picks         {}: {why}", integrator(k));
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
            None,
            tandem::scene::IntegratorKind::Path
        )
    );
    println!("effects (on or off, why, and what runs for them):");
    for e in shading.plan.effects(&scene) {
        println!(
            "  {} {:<19} {}: {}",
            if e.on { "on " } else { "off" },
            e.name,
            e.why,
            e.cost
        );
    }
    println!("  auto picks {}: {why}", integrator(k));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_for_people() {
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(556.0), "556");
        assert_eq!(num(548.8), "548.8");
        assert_eq!(num(39.307_7), "39.31");
        assert_eq!(num(0.737_7), "0.7377");
        assert_eq!(num(-1e-9), "0");
        assert_eq!(vec3(Vec3::new(0.0, 1.0, -0.0)), "(0, 1, 0)");
    }
}
