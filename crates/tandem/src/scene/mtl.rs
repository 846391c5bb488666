//! The MTL mapping: one MTL material (as `tobj` read it) → a [`Material`] with its
//! [`SurfaceModel`], emission and diffuse texture.
//!
//! The `illum` model picks the surface model (the table in `docs/scene-format.md`, "MTL
//! mapping"); what the chosen model cannot represent is listed in one warning naming the
//! material. The raw statements are kept in [`MtlParams`]. Reading MTL files (and placing their
//! errors on lines) is [`super::obj`]'s part. The module is private because its input is
//! `tobj`'s type.

use std::collections::BTreeMap;
use std::path::Path;

use glam::Vec3;

use super::error::{LineRef, SceneError};
use super::material::{Material, MtlParams, SurfaceModel, DEFAULT_ALBEDO};

fn rgb(c: [f32; 3]) -> Vec3 {
    Vec3::from_array(c)
}

fn parse_rgb(s: &str) -> Option<[f32; 3]> {
    let v: Vec<f32> = s
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect();
    match v.as_slice() {
        [r] => Some([*r; 3]),
        [r, g, b] => Some([*r, *g, *b]),
        _ => None,
    }
}

/// Maps one MTL material to a [`Material`] (the table in `docs/scene-format.md`), with a warning
/// for each thing approximated.
pub(crate) fn convert_material(
    m: &tobj::Material,
    mtl_path: &Path,
) -> Result<(Material, Vec<String>), SceneError> {
    let mut warnings = Vec::new();
    let warn = |w: &mut Vec<String>, what: String| {
        w.push(format!(
            "{}: material '{}': {what}",
            mtl_path.display(),
            m.name
        ));
    };
    let invalid = |what: &str, v: [f32; 3]| SceneError::Mtl {
        path: mtl_path.to_path_buf(),
        line: LineRef(None),
        message: format!(
            "material '{}': {what} {} {} {} is not finite",
            m.name, v[0], v[1], v[2]
        ),
    };

    let mut params = MtlParams {
        ambient: m.ambient,
        diffuse: m.diffuse,
        specular: m.specular,
        emissive: m.emissive,
        shininess: m.shininess,
        optical_density: m.optical_density,
        dissolve: m.dissolve,
        transmission_filter: None,
        illum: m.illumination_model,
        textures: BTreeMap::new(),
        other: BTreeMap::new(),
    };
    for (key, tex) in [
        ("map_Ka", &m.ambient_texture),
        ("map_Kd", &m.diffuse_texture),
        ("map_Ks", &m.specular_texture),
        ("map_Bump", &m.normal_texture),
        ("map_Ns", &m.shininess_texture),
        ("map_d", &m.dissolve_texture),
    ] {
        if let Some(t) = tex {
            params.textures.insert(key.to_string(), t.clone());
        }
    }
    for (k, v) in &m.unknown_param {
        if k == "Tf" {
            params.transmission_filter = parse_rgb(v);
        }
        params.other.insert(k.clone(), v.clone());
    }

    let albedo = match m.diffuse {
        Some(kd) => {
            if !rgb(kd).is_finite() {
                return Err(invalid("Kd", kd));
            }
            let clamped = rgb(kd).clamp(Vec3::ZERO, Vec3::ONE);
            if clamped != rgb(kd) {
                warn(
                    &mut warnings,
                    format!(
                        "Kd {} {} {} is outside 0..1 (not energy conserving); clamped",
                        kd[0], kd[1], kd[2]
                    ),
                );
            }
            clamped
        }
        None => {
            warn(
                &mut warnings,
                format!("no Kd; using a grey Lambertian of albedo {DEFAULT_ALBEDO}"),
            );
            Vec3::splat(DEFAULT_ALBEDO)
        }
    };
    let emission = match m.emissive {
        Some(ke) => {
            if !rgb(ke).is_finite() {
                return Err(invalid("Ke", ke));
            }
            let e = rgb(ke);
            if e.min_element() < 0.0 {
                warn(
                    &mut warnings,
                    format!("negative Ke {} {} {}; clamped to 0", ke[0], ke[1], ke[2]),
                );
            }
            e.max(Vec3::ZERO)
        }
        None => Vec3::ZERO,
    };

    // The surface model (docs/scene-format.md, "MTL mapping"), and what it cannot represent.
    let ks = m
        .specular
        .map(rgb)
        .unwrap_or(Vec3::ZERO)
        .clamp(Vec3::ZERO, Vec3::ONE);
    let ior = match m.optical_density {
        Some(ni) if ni.is_finite() && ni > 0.0 => ni,
        Some(ni) => {
            warn(
                &mut warnings,
                format!("Ni {ni} is not a valid index of refraction; 1.5 used"),
            );
            1.5
        }
        None => 1.5,
    };
    let illum = m.illumination_model;
    let transmissive = matches!(illum, Some(4 | 6 | 7 | 9));
    let mut approximated = Vec::new();
    let surface = match illum {
        Some(4 | 6 | 7 | 9) => {
            if let Some(tf) = m.unknown_param.get("Tf") {
                approximated.push(format!("Tf {tf} (glass is clear)"));
            }
            SurfaceModel::Glass { ior }
        }
        Some(3 | 5 | 8) => SurfaceModel::Mirror {
            reflectance: if ks.max_element() > 0.0 {
                ks
            } else {
                Vec3::ONE
            },
        },
        Some(i) if i > 10 => {
            approximated.push(format!("illum {i} (an unknown illumination model)"));
            SurfaceModel::Lambertian { albedo }
        }
        Some(10) => {
            approximated.push("illum 10 (shadow matte)".to_string());
            SurfaceModel::Lambertian { albedo }
        }
        _ if ks.max_element() > 0.0 && !matches!(illum, Some(0 | 1)) => SurfaceModel::Glossy {
            diffuse: albedo,
            specular: ks,
            exponent: m
                .shininess
                .filter(|n| n.is_finite() && *n >= 0.0)
                .unwrap_or(1.0),
        },
        _ => SurfaceModel::Lambertian { albedo },
    };
    if let Some(d) = m.dissolve {
        if d < 1.0 && !transmissive {
            approximated.push(format!(
                "dissolve d {d} (transparency; the surface is opaque)"
            ));
        }
    }
    if !approximated.is_empty() {
        warn(
            &mut warnings,
            format!(
                "{} approximated by a {} surface",
                approximated.join(", "),
                surface.kind()
            ),
        );
    }
    // map_Kd is used, and loaded only where it colours something (`Material::albedo_texture`);
    // the other maps are not yet.
    let mut albedo_texture = None;
    if let Some(name) = params.textures.get("map_Kd") {
        if surface.uses_diffuse_colour() {
            let file = mtl_path.parent().unwrap_or(Path::new("")).join(name);
            match crate::texture::Texture::load(&file, crate::texture::ColorSpace::Srgb) {
                Ok(t) => albedo_texture = Some(std::sync::Arc::new(t)),
                Err(e) => warn(
                    &mut warnings,
                    format!("map_Kd {name}: {e}; using Kd instead"),
                ),
            }
        } else {
            warn(
                &mut warnings,
                format!("map_Kd {name} ignored on a {} surface", surface.kind()),
            );
        }
    }
    let unused: Vec<String> = params
        .textures
        .iter()
        .filter(|(k, _)| k.as_str() != "map_Kd")
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    if !unused.is_empty() {
        warn(
            &mut warnings,
            format!(
                "textures other than map_Kd are not supported yet; ignored {}",
                unused.join(", ")
            ),
        );
    }
    // `params.other` is sorted, so the warning is the same from run to run.
    let ignored: Vec<&str> = params
        .other
        .keys()
        .map(String::as_str)
        .filter(|k| *k != "Tf" || !transmissive)
        .filter(|k| *k != "Tf" || params.transmission_filter != Some([1.0; 3]))
        .collect();
    if !ignored.is_empty() {
        warn(
            &mut warnings,
            format!(
                "ignored unrecognised MTL statements: {}",
                ignored.join(", ")
            ),
        );
    }

    Ok((
        Material {
            name: m.name.clone(),
            surface,
            emission,
            mtl: Some(Box::new(params)),
            albedo_texture,
        },
        warnings,
    ))
}
