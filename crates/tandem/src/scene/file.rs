//! Scene files: TOML naming OBJ models with transforms, the camera, image size, samples,
//! integrator settings, the environment and material overrides. Every key, unit and default is
//! documented in `docs/scene-format.md`.
//!
//! ```toml
//! [[model]]
//! path = "cornell-box.obj"             # relative to this file
//! transform = [{ rotate_y = 30 }, { translate = [0, 1, 0] }]
//!
//! [camera]
//! position = [278, 273, -800]
//! look_at = [278, 273, 0]
//! fov_y = 39.3077                      # degrees
//!
//! [image]
//! width = 256
//! height = 256
//!
//! [render]
//! spp = 64
//! ```
//!
//! The schema is strict: an unknown key, a wrong type or a value out of range is an error that
//! names the file and the key (the TOML parser adds the line and column).

use std::collections::BTreeMap;
use std::path::Path;

use glam::Vec3;
use serde::Deserialize;

use super::error::{LineRef, SceneError};
use super::material::SurfaceModel;
use super::obj::{read_obj, read_text, ObjOptions};
use super::transform::{compose, TransformOp};
use super::{Camera, Environment, IntegratorKind, Mesh, RenderSettings, Scene};

/// A colour: one number for all channels or `[r, g, b]`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Rgb {
    /// The same value on every channel.
    Grey(f32),
    /// Red, green, blue.
    Rgb([f32; 3]),
}

impl Rgb {
    /// As a vector.
    pub fn to_vec3(self) -> Vec3 {
        match self {
            Rgb::Grey(v) => Vec3::splat(v),
            Rgb::Rgb(c) => Vec3::from_array(c),
        }
    }
}

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    #[serde(default)]
    model: Vec<ModelEntry>,
    camera: Option<CameraEntry>,
    #[serde(default)]
    image: ImageEntry,
    #[serde(default)]
    render: RenderEntry,
    /// `[environment]` (one table) or `[[environment]]` (several, summed); read by
    /// [`environment_entries`] so that errors name the entry.
    environment: Option<toml::Value>,
    #[serde(default)]
    portal: Vec<PortalEntry>,
    #[serde(default)]
    materials: BTreeMap<String, MaterialOverride>,
}

/// `[[portal]]`: a parallelogram opening, its normal (by the corners' order) into the interior:
/// its corners, or a group of a model's OBJ file (two triangles, taken out of the scene).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PortalEntry {
    corners: Option<[[f32; 3]; 4]>,
    group: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelEntry {
    /// An OBJ file, relative to the scene file; or `generator` instead.
    path: Option<String>,
    /// A generated model (`super::generate`): `"city"`, `"courtyard"` or `"spheres"`.
    generator: Option<String>,
    /// `city`: the triangle count to approach.
    triangles: Option<i64>,
    /// `city`, `spheres`: the layout's seed.
    seed: Option<i64>,
    /// `courtyard`: arches per short side of the yard.
    arches: Option<i64>,
    #[serde(default)]
    transform: Vec<TransformOp>,
    /// Mitsuba's OBJ option: ignore the file's vertex normals and shade with the geometric one.
    #[serde(default)]
    face_normals: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraEntry {
    model: Option<String>,
    position: [f32; 3],
    look_at: [f32; 3],
    up: Option<[f32; 3]>,
    fov_y: Option<f32>,
    /// Lens radius of `model = "thin_lens"`, scene units.
    lens_radius: Option<f32>,
    /// Distance in focus of `model = "thin_lens"`, scene units.
    focus_distance: Option<f32>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ImageEntry {
    width: Option<i64>,
    height: Option<i64>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RrDepth {
    Depth(i64),
    Word(String),
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RenderEntry {
    spp: Option<i64>,
    integrator: Option<String>,
    max_depth: Option<i64>,
    rr_depth: Option<RrDepth>,
    seed: Option<i64>,
    connections: Option<i64>,
    pool: Option<i64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EnvironmentEntry {
    #[serde(rename = "type")]
    kind: Option<String>,
    /// `uniform`: the radiance.
    radiance: Option<Rgb>,
    /// `map`: the image file, relative to the scene file.
    path: Option<String>,
    /// `map`: radiance multiplier.
    intensity: Option<f32>,
    /// `map`: the direction the map's top row looks along.
    up: Option<[f32; 3]>,
    /// `map`: turn about `up`, degrees.
    rotation: Option<f32>,
    /// `sky`: atmospheric turbidity.
    turbidity: Option<f32>,
    /// `sky`: the sun's elevation above the horizon, degrees.
    sun_elevation: Option<f32>,
    /// `sky`: the sun's azimuth about `up`, degrees from −z towards +x.
    sun_azimuth: Option<f32>,
    /// `sky`: whether the sun's disk is there.
    sun: Option<bool>,
    /// `sky`: the sun's angular diameter, degrees.
    sun_diameter: Option<f32>,
    /// `sky`: how light samples choose between the sun and the sky.
    sampling: Option<String>,
    /// `sky`: the date (`YYYY-MM-DD`) that places the sun, with `time` and `latitude`.
    date: Option<String>,
    /// `sky`: local clock time, `HH:MM` or `HH:MM:SS`.
    time: Option<String>,
    /// `sky`: degrees, north positive.
    latitude: Option<f64>,
    /// `sky`: degrees, east positive.
    longitude: Option<f64>,
    /// `sky`: hours ahead of UTC of the clock `time` reads.
    timezone: Option<f64>,
    /// `sky`: where geographic north lies, degrees about `up` from −z towards +x.
    north: Option<f32>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialOverride {
    kind: Option<String>,
    albedo: Option<Rgb>,
    emission: Option<Rgb>,
    reflectance: Option<Rgb>,
    specular: Option<Rgb>,
    exponent: Option<f32>,
    ior: Option<f32>,
    roughness: Option<f32>,
}

/// Loads a scene file (see the module documentation and `docs/scene-format.md`).
///
/// `adjust` changes the settings after the file's are read and validated (command-line
/// overrides); see [`super::load_with`].
pub fn load_scene_file(
    path: &Path,
    adjust: impl FnOnce(&mut RenderSettings),
) -> Result<Scene, SceneError> {
    let mut warnings = Vec::new();
    let text = read_text(path, "scene file", &mut warnings)?;
    let file: SceneFile = toml::from_str(&text).map_err(|e| SceneError::SceneFile {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let invalid = |message: String| SceneError::Invalid {
        path: path.to_path_buf(),
        line: LineRef(line_of_message_key(&text, &message)),
        message,
    };

    let mut settings = settings(&file).map_err(&invalid)?;
    settings.validate().map_err(|e| invalid(e.to_string()))?;
    let before = settings.clone();
    adjust(&mut settings);
    if settings != before {
        super::check_adjusted(path, &settings)?;
    }

    if file.model.is_empty() {
        return Err(invalid(
            "no models: add at least one `[[model]]` table with `path = \"....obj\"`".into(),
        ));
    }
    let dir = path.parent().unwrap_or(Path::new(""));
    let mut mesh = Mesh::default();
    let mut materials = Vec::new();
    // The OBJ files' groups: (model, name, triangles of `mesh`).
    let mut groups: Vec<(usize, String, std::ops::Range<usize>)> = Vec::new();
    for (i, entry) in file.model.iter().enumerate() {
        let path_key = match (&entry.path, &entry.generator) {
            (Some(p), None) => p,
            (None, Some(_)) => {
                let matrix = compose(&entry.transform)
                    .map_err(|e| invalid(format!("model[{i}] (generator): {e}")))?;
                let mut part = generated(entry, i).map_err(&invalid)?;
                super::generate::transform_mesh(&mut part.mesh, matrix);
                if entry.face_normals {
                    part.mesh.normals.clear();
                }
                mesh.append(part.mesh, materials.len() as u32);
                materials.extend(part.materials);
                continue;
            }
            (Some(_), Some(_)) => {
                return Err(invalid(format!(
                    "model[{i}] has both path and generator: give one (an OBJ file, or a generated model)"
                )))
            }
            (None, None) => {
                return Err(invalid(format!(
                    "model[{i}] needs path = \"....obj\" or generator = {}",
                    super::generate::GeneratorParams::NAMES
                )))
            }
        };
        for (key, given) in [
            ("triangles", entry.triangles.is_some()),
            ("seed", entry.seed.is_some()),
            ("arches", entry.arches.is_some()),
        ] {
            if given {
                return Err(invalid(format!(
                    "model[{i}].{key} only applies to a generated model (generator = ...), not to path = \"{path_key}\""
                )));
            }
        }
        let entry_path = path_key;
        let model_path = dir.join(entry_path);
        let is_obj = model_path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
        if !is_obj {
            return Err(invalid(format!(
                "model[{i}].path = \"{}\": only .obj models are supported",
                entry_path
            )));
        }
        let matrix = compose(&entry.transform)
            .map_err(|e| invalid(format!("model[{i}] (\"{}\"): {e}", entry_path)))?;
        let options = ObjOptions {
            face_normals: entry.face_normals,
        };
        let part = read_obj(&model_path, matrix, options).map_err(|e| match e {
            SceneError::Io {
                path: p,
                what,
                source,
            } => SceneError::Io {
                path: p,
                what: format!("{what} (model[{i}].path in {})", path.display()),
                source,
            },
            other => other,
        })?;
        let offset = mesh.len();
        groups.extend(
            part.groups
                .into_iter()
                .map(|(name, r)| (i, name, r.start + offset..r.end + offset)),
        );
        mesh.append(part.mesh, materials.len() as u32);
        materials.extend(part.materials);
        warnings.extend(part.warnings);
    }

    for (name, o) in &file.materials {
        let targets: Vec<usize> = (0..materials.len())
            .filter(|&m| materials[m].name == *name)
            .collect();
        if targets.is_empty() {
            let mut names: Vec<&str> = materials.iter().map(|m| m.name.as_str()).collect();
            names.sort_unstable();
            names.dedup();
            return Err(invalid(format!(
                "materials.{name}: no material named '{name}'; the models define: {}",
                names.join(", ")
            )));
        }
        const KINDS: &str =
            "\"lambertian\", \"mirror\", \"glass\", \"glossy\", \"conductor\", \"rough_glass\"";
        if let Some(kind) = &o.kind {
            if ![
                "lambertian",
                "mirror",
                "glass",
                "glossy",
                "conductor",
                "rough_glass",
            ]
            .contains(&kind.as_str())
            {
                return Err(invalid(format!(
                    "materials.{name}.kind = \"{kind}\" is not supported (supported: {KINDS})"
                )));
            }
        }
        let unit_rgb = |key: &str, v: Option<Rgb>| -> Result<Option<Vec3>, SceneError> {
            match v.map(Rgb::to_vec3) {
                Some(a)
                    if !(a.is_finite()
                        && a.cmpge(Vec3::ZERO).all()
                        && a.cmple(Vec3::ONE).all()) =>
                {
                    Err(invalid(format!(
                        "materials.{name}.{key} = {:?} must be in 0..=1 per channel",
                        a.to_array()
                    )))
                }
                a => Ok(a),
            }
        };
        let reflectance = unit_rgb("reflectance", o.reflectance)?;
        let specular = unit_rgb("specular", o.specular)?;
        if let Some(ior) = o.ior {
            if !(ior.is_finite() && ior > 0.0 && ior <= 10.0) {
                return Err(invalid(format!(
                    "materials.{name}.ior = {ior} must be in (0, 10]"
                )));
            }
        }
        if let Some(r) = o.roughness {
            if !(r.is_finite() && (1e-4..=1.0).contains(&r)) {
                return Err(invalid(format!(
                    "materials.{name}.roughness = {r} must be in 1e-4..=1 (GGX alpha)"
                )));
            }
        }
        if let Some(e) = o.exponent {
            if !(e.is_finite() && (0.0..=1e6).contains(&e)) {
                return Err(invalid(format!(
                    "materials.{name}.exponent = {e} must be in 0..=1e6"
                )));
            }
        }
        let albedo = match o.albedo.map(Rgb::to_vec3) {
            Some(a)
                if !(a.is_finite() && a.cmpge(Vec3::ZERO).all() && a.cmple(Vec3::ONE).all()) =>
            {
                return Err(invalid(format!(
                    "materials.{name}.albedo = {:?} must be in 0..=1 per channel",
                    a.to_array()
                )))
            }
            a => a,
        };
        let emission = match o.emission.map(Rgb::to_vec3) {
            Some(e) if !(e.is_finite() && e.cmpge(Vec3::ZERO).all()) => {
                return Err(invalid(format!(
                    "materials.{name}.emission = {:?} must be finite and non-negative",
                    e.to_array()
                )))
            }
            e => e,
        };
        for m in targets {
            let mat = &mut materials[m];
            // Parameters the override leaves out keep the material's own (from its MTL).
            let (old_diffuse, old_specular, old_exponent, old_ior) = match mat.surface {
                SurfaceModel::Lambertian { albedo } => (albedo, Vec3::ZERO, 1.0, 1.5),
                SurfaceModel::Glossy {
                    diffuse,
                    specular,
                    exponent,
                } => (diffuse, specular, exponent, 1.5),
                SurfaceModel::Mirror { reflectance } => (
                    Vec3::splat(super::material::DEFAULT_ALBEDO),
                    reflectance,
                    1.0,
                    1.5,
                ),
                SurfaceModel::Glass { ior } | SurfaceModel::RoughGlass { ior, .. } => (
                    Vec3::splat(super::material::DEFAULT_ALBEDO),
                    Vec3::ZERO,
                    1.0,
                    ior,
                ),
                SurfaceModel::RoughConductor { reflectance, .. } => (
                    Vec3::splat(super::material::DEFAULT_ALBEDO),
                    reflectance,
                    1.0,
                    1.5,
                ),
            };
            let kind = o.kind.as_deref().unwrap_or(mat.surface.kind());
            let roughness = o.roughness.unwrap_or(0.1);
            let ior = o.ior.unwrap_or(old_ior);
            let surface = match kind {
                "lambertian" => SurfaceModel::Lambertian {
                    albedo: albedo.unwrap_or(old_diffuse),
                },
                "mirror" => SurfaceModel::Mirror {
                    reflectance: reflectance.unwrap_or(if old_specular.max_element() > 0.0 {
                        old_specular
                    } else {
                        Vec3::ONE
                    }),
                },
                "glass" => SurfaceModel::Glass { ior },
                "glossy" => SurfaceModel::Glossy {
                    diffuse: albedo.unwrap_or(old_diffuse),
                    specular: specular.unwrap_or(if old_specular.max_element() > 0.0 {
                        old_specular
                    } else {
                        Vec3::splat(0.04)
                    }),
                    exponent: o.exponent.unwrap_or(old_exponent),
                },
                "conductor" => SurfaceModel::RoughConductor {
                    reflectance: reflectance.unwrap_or(if old_specular.max_element() > 0.0 {
                        old_specular
                    } else {
                        Vec3::splat(0.9)
                    }),
                    roughness,
                },
                _ => SurfaceModel::RoughGlass { ior, roughness },
            };
            if mat.set_surface(surface).is_some() {
                let file = mat
                    .mtl
                    .as_ref()
                    .and_then(|p| p.textures.get("map_Kd"))
                    .map(|f| format!(" {f}"))
                    .unwrap_or_default();
                let message = format!(
                    "materials.{name}.kind = \"{kind}\": a {kind} surface has no diffuse colour; \
                     its diffuse texture (map_Kd{file}) is not used"
                );
                let line = line_of_message_key(&text, &message)
                    .map(|l| format!(":{l}"))
                    .unwrap_or_default();
                warnings.push(format!("{}{line}: {message}", path.display()));
            }
            if let Some(e) = emission {
                mat.emission = e;
            }
        }
    }

    let mut environments = Vec::new();
    let mut explicit_dark = false;
    for (key, entry) in environment_entries(file.environment.as_ref()).map_err(&invalid)? {
        let env = environment(&key, &entry, dir, &mut warnings).map_err(&invalid)?;
        // An explicit black dome means "no light from it"; where every entry is one, "no
        // environment, and no default light either".
        if matches!(env, Environment::Uniform { radiance } if radiance == Vec3::ZERO) {
            explicit_dark = true;
        } else {
            environments.push(env);
        }
    }
    let explicit_dark = explicit_dark && environments.is_empty();

    let camera = match &file.camera {
        Some(c) => camera(c).map_err(&invalid)?,
        None => Camera::look_at(Vec3::Z, Vec3::ZERO, Vec3::Y, Camera::AUTO_FOV_Y_DEGREES)
            .expect("a fixed valid camera"),
    };
    let mut portals = Vec::new();
    let mut portal_triangles = Vec::new();
    for (i, p) in file.portal.iter().enumerate() {
        let portal = match (&p.corners, &p.group) {
            (Some(corners), None) => {
                crate::light::Portal::new(corners.map(Vec3::from_array))
                    .map_err(|e| invalid(format!("portal[{i}].corners: {e}")))?
            }
            (None, Some(name)) => {
                let (portal, triangles) = portal_from_group(&mesh, &groups, name)
                    .map_err(|e| invalid(format!("portal[{i}].group = \"{name}\": {e}")))?;
                portal_triangles.extend(triangles);
                portal
            }
            (Some(_), Some(_)) => {
                return Err(invalid(format!(
                    "portal[{i}] has both corners and group: give one"
                )))
            }
            (None, None) => {
                return Err(invalid(format!(
                    "portal[{i}] needs corners = [[x, y, z], ...] (four, in order) or group = \"NAME\" \
                     (a group of a model's OBJ file)"
                )))
            }
        };
        if !portal.faces(camera.position) {
            warnings.push(format!(
                "{}: portal[{i}] faces away from the camera (its normal, by the corners' order, \
                 points to the other side); points on the camera's side sample no light through \
                 it",
                path.display()
            ));
        }
        portals.push(portal);
    }
    // A portal from a group is an opening, not a surface: its triangles leave the scene.
    if !portal_triangles.is_empty() {
        portal_triangles.sort_unstable();
        portal_triangles.dedup();
        mesh.retain(|t| portal_triangles.binary_search(&t).is_err());
        if mesh.is_empty() {
            return Err(invalid(
                "the portals' groups were the scene's only triangles: nothing is left to render"
                    .into(),
            ));
        }
    }
    if !portals.is_empty() && environments.is_empty() {
        warnings.push(format!(
            "{}: portals without an [environment]: they have no light to let in",
            path.display()
        ));
    }
    let mut scene = Scene {
        source: path.to_path_buf(),
        mesh,
        materials,
        camera,
        environments,
        portals,
        settings,
        warnings,
    };
    if file.camera.is_none() {
        scene.camera = scene
            .auto_camera()
            .ok_or_else(|| invalid("cannot place a camera: the bounds are not finite".into()))?;
    }
    if !explicit_dark {
        scene.add_default_light_if_dark();
    }
    Ok(scene)
}

/// The model of a `[[model]]` table with `generator = ...`, its keys checked.
fn generated(entry: &ModelEntry, i: usize) -> Result<super::generate::GeneratedModel, String> {
    use super::generate::{city, courtyard, generate, GeneratorParams};
    let name = entry.generator.as_deref().unwrap_or_default();
    let not_for = |key: &str, given: bool| {
        if given {
            Err(format!(
                "model[{i}].{key} does not apply to generator = \"{name}\""
            ))
        } else {
            Ok(())
        }
    };
    let seed = match entry.seed {
        None => 1,
        Some(s) => u64::try_from(s)
            .map_err(|_| format!("model[{i}].seed = {s} is invalid: must be non-negative"))?,
    };
    let params = match name {
        "city" => {
            not_for("arches", entry.arches.is_some())?;
            let n = entry.triangles.unwrap_or(100_000);
            let triangles = u64::try_from(n)
                .ok()
                .filter(|n| (city::MIN_TRIANGLES..=city::MAX_TRIANGLES).contains(n))
                .ok_or_else(|| {
                    format!(
                        "model[{i}].triangles = {n} is invalid: must be in {}..={}",
                        city::MIN_TRIANGLES,
                        city::MAX_TRIANGLES
                    )
                })?;
            GeneratorParams::City { triangles, seed }
        }
        "courtyard" => {
            not_for("triangles", entry.triangles.is_some())?;
            not_for("seed", entry.seed.is_some())?;
            let n = entry.arches.unwrap_or(5);
            let arches = u32::try_from(n)
                .ok()
                .filter(|n| (courtyard::MIN_ARCHES..=courtyard::MAX_ARCHES).contains(n))
                .ok_or_else(|| {
                    format!(
                        "model[{i}].arches = {n} is invalid: must be in {}..={}",
                        courtyard::MIN_ARCHES,
                        courtyard::MAX_ARCHES
                    )
                })?;
            GeneratorParams::Courtyard { arches }
        }
        "spheres" => {
            not_for("triangles", entry.triangles.is_some())?;
            not_for("arches", entry.arches.is_some())?;
            GeneratorParams::Spheres { seed }
        }
        other => {
            return Err(format!(
                "model[{i}].generator = \"{other}\" is unknown (generators: {})",
                GeneratorParams::NAMES
            ))
        }
    };
    generate(&params).map_err(|e| format!("model[{i}].{e}"))
}

/// The line of the key that an error message starts with (`image.width = 0 ...`,
/// `materials.red.albedo ...`, `model[1] ...`), found by a light scan of the text: tables
/// `[a.b]` and `[[model]]`, keys at the start of a line. `None` where the key is written some
/// other way (dotted keys, inline tables) or is absent (a default).
fn line_of_message_key(text: &str, message: &str) -> Option<usize> {
    let key: String = message
        .chars()
        .take_while(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '[' | ']'))
        .collect();
    let header = |line: &str| -> Option<String> {
        let t = line.trim();
        let inner = t.strip_prefix("[[").and_then(|r| r.strip_suffix("]]"));
        let inner = inner.or_else(|| t.strip_prefix('[').and_then(|r| r.strip_suffix(']')));
        inner.map(|s| s.split('.').map(str::trim).collect::<Vec<_>>().join("."))
    };
    // `model[i]...` and `environment[i].name`: the i-th `[[table]]`, then the key in it.
    for table in ["model", "environment"] {
        let Some((index, rest)) = key
            .strip_prefix(table)
            .and_then(|r| r.strip_prefix('['))
            .and_then(|r| r.split_once(']'))
        else {
            continue;
        };
        let Ok(index) = index.parse::<usize>() else {
            continue;
        };
        let lines: Vec<&str> = text.lines().collect();
        let start = lines
            .iter()
            .enumerate()
            .filter(|(_, l)| header(l).as_deref() == Some(table) && l.contains("[["))
            .nth(index)
            .map(|(i, _)| i)?;
        let name = rest.strip_prefix('.').unwrap_or("");
        let name = name.split(['.', '[']).next().unwrap_or("");
        if table == "environment" && !name.is_empty() {
            let found = lines[start + 1..]
                .iter()
                .take_while(|l| header(l).is_none())
                .position(|l| {
                    l.trim_start()
                        .strip_prefix(name)
                        .is_some_and(|r| r.trim_start().starts_with('='))
                });
            if let Some(offset) = found {
                return Some(start + 2 + offset);
            }
        }
        return Some(start + 1);
    }
    let key = key.trim_end_matches('.');
    let find_in = |table: &str, name: &str| -> Option<usize> {
        let mut current = String::new();
        for (i, line) in text.lines().enumerate() {
            if let Some(h) = header(line) {
                current = h;
                continue;
            }
            if current != table {
                continue;
            }
            if let Some(rest) = line.trim_start().strip_prefix(name) {
                if rest.trim_start().starts_with('=') {
                    return Some(i + 1);
                }
            }
        }
        None
    };
    if let Some((table, name)) = key.rsplit_once('.') {
        if let Some(line) = find_in(table, name) {
            return Some(line);
        }
    }
    text.lines()
        .position(|l| header(l).as_deref() == Some(key))
        .map(|i| i + 1)
}

fn settings(file: &SceneFile) -> Result<RenderSettings, String> {
    let mut s = RenderSettings::default();
    let to_u32 = |key: &str, v: i64| -> Result<u32, String> {
        u32::try_from(v).map_err(|_| format!("{key} = {v} is invalid: must be a positive integer"))
    };
    if let Some(w) = file.image.width {
        s.width = to_u32("image.width", w)?;
    }
    if let Some(h) = file.image.height {
        s.height = to_u32("image.height", h)?;
    }
    let r = &file.render;
    if let Some(spp) = r.spp {
        s.spp = to_u32("render.spp", spp)?;
    }
    if let Some(d) = r.max_depth {
        s.max_depth = to_u32("render.max_depth", d)?;
    }
    match &r.rr_depth {
        None => {}
        Some(RrDepth::Depth(d)) => s.rr_depth = Some(to_u32("render.rr_depth", *d)?),
        Some(RrDepth::Word(w)) if w == "off" => s.rr_depth = None,
        Some(RrDepth::Word(w)) => {
            return Err(format!(
                "render.rr_depth = \"{w}\" is invalid: give a depth (integer) or \"off\""
            ))
        }
    }
    if let Some(seed) = r.seed {
        s.seed = u64::try_from(seed)
            .map_err(|_| format!("render.seed = {seed} is invalid: must be non-negative"))?;
    }
    if let Some(c) = r.connections {
        s.connections = to_u32("render.connections", c)?;
    }
    if let Some(c) = r.pool {
        s.pool = to_u32("render.pool", c)?;
    }
    if let Some(name) = &r.integrator {
        s.integrator = IntegratorKind::from_name(name).ok_or_else(|| {
            format!(
                "render.integrator = \"{name}\" is not a technique Tandem has (it has {}; \"path\" is the older name of \"pt\")",
                IntegratorKind::names()
            )
        })?;
    }
    Ok(s)
}

/// The portal a group of the OBJ files makes (all its triangles, in every model that has it):
/// two triangles of a parallelogram, whose front side (counter-clockwise winding) faces the
/// interior; and those triangles.
fn portal_from_group(
    mesh: &Mesh,
    groups: &[(usize, String, std::ops::Range<usize>)],
    name: &str,
) -> Result<(crate::light::Portal, Vec<usize>), String> {
    let triangles: Vec<usize> = groups
        .iter()
        .filter(|(_, n, _)| n == name)
        .flat_map(|(_, _, r)| r.clone())
        .collect();
    if triangles.is_empty() {
        let mut names: Vec<&str> = groups.iter().map(|(_, n, _)| n.as_str()).collect();
        names.sort_unstable();
        names.dedup();
        let shown = names
            .iter()
            .take(12)
            .copied()
            .collect::<Vec<_>>()
            .join(", ");
        let more = if names.len() > 12 { ", ..." } else { "" };
        return Err(format!(
            "no OBJ group or object of that name has triangles (the models have: {shown}{more})"
        ));
    }
    let &[t0, t1] = triangles.as_slice() else {
        return Err(format!(
            "{} triangles; a portal's group is one parallelogram: two triangles (one quad)",
            triangles.len()
        ));
    };
    let [a, b, c] = mesh.positions[t0];
    let other = mesh.positions[t1];
    let size = (b - a).length().max((c - a).length()).max((c - b).length());
    let near = |p: Vec3, q: Vec3| (p - q).length() <= 1e-4 * size;
    // The second triangle's corner that the first does not have.
    let fresh: Vec<Vec3> = other
        .into_iter()
        .filter(|&p| !(near(p, a) || near(p, b) || near(p, c)))
        .collect();
    let &[d] = fresh.as_slice() else {
        return Err("its two triangles do not share an edge (a portal's group is one quad)".into());
    };
    // `d` is opposite the first triangle's corner `v` (d = u + w − v); order the corners v, u, d,
    // w with (v, u, w) in the first triangle's winding, so that (u − v) × (w − v) is its normal.
    let corners = [(a, b, c), (b, c, a), (c, a, b)]
        .into_iter()
        .find(|&(v, u, w)| near(d, u + w - v))
        .map(|(v, u, w)| [v, u, d, w])
        .ok_or("its two triangles do not make a parallelogram")?;
    let portal = crate::light::Portal::new(corners)?;
    if portal.n.dot(mesh.geometric_normal(t1)) < 0.0 {
        return Err(
            "its two triangles face opposite ways (wind both counter-clockwise seen from the \
             interior)"
                .into(),
        );
    }
    Ok((portal, triangles))
}

/// The `[environment]` table, or the entries of `[[environment]]` (`environment[0]`, ...), each
/// with its key for messages.
fn environment_entries(
    value: Option<&toml::Value>,
) -> Result<Vec<(String, EnvironmentEntry)>, String> {
    let entry = |key: String, v: &toml::Value| {
        v.clone()
            .try_into::<EnvironmentEntry>()
            .map(|e| (key.clone(), e))
            .map_err(|e| format!("{key}: {}", e.to_string().trim_end()))
    };
    match value {
        None => Ok(Vec::new()),
        Some(v @ toml::Value::Table(_)) => Ok(vec![entry("environment".into(), v)?]),
        Some(toml::Value::Array(items)) => items
            .iter()
            .enumerate()
            .map(|(i, v)| match v {
                toml::Value::Table(_) => entry(format!("environment[{i}]"), v),
                other => Err(format!(
                    "environment[{i}] must be a table, not {}",
                    other.type_str()
                )),
            })
            .collect(),
        Some(other) => Err(format!(
            "environment must be a table ([environment]) or an array of tables \
             ([[environment]]), not {}",
            other.type_str()
        )),
    }
}

/// One environment table (`key` is `environment` or `environment[i]`), with the map's file
/// resolved against `dir`.
fn environment(
    key: &str,
    env: &EnvironmentEntry,
    dir: &Path,
    warnings: &mut Vec<String>,
) -> Result<Environment, String> {
    let kind = env.kind.as_deref().unwrap_or("uniform");
    let only = |name: &str, given: bool| {
        if given {
            Err(format!("{key}.{name} does not apply to type = \"{kind}\""))
        } else {
            Ok(())
        }
    };
    if kind != "sky" {
        for (name, given) in [
            ("turbidity", env.turbidity.is_some()),
            ("sun_elevation", env.sun_elevation.is_some()),
            ("sun_azimuth", env.sun_azimuth.is_some()),
            ("sun", env.sun.is_some()),
            ("sun_diameter", env.sun_diameter.is_some()),
            ("sampling", env.sampling.is_some()),
            ("date", env.date.is_some()),
            ("time", env.time.is_some()),
            ("latitude", env.latitude.is_some()),
            ("longitude", env.longitude.is_some()),
            ("timezone", env.timezone.is_some()),
            ("north", env.north.is_some()),
        ] {
            only(name, given)?;
        }
    }
    match kind {
        "uniform" => {
            only("path", env.path.is_some())?;
            only("intensity", env.intensity.is_some())?;
            only("up", env.up.is_some())?;
            only("rotation", env.rotation.is_some())?;
            let Some(radiance) = env.radiance else {
                return Err(format!("{key}.radiance is required for type = \"uniform\""));
            };
            let radiance = radiance.to_vec3();
            if !(radiance.is_finite() && radiance.cmpge(Vec3::ZERO).all()) {
                return Err(format!(
                    "{key}.radiance = {:?} must be finite and non-negative",
                    radiance.to_array()
                ));
            }
            Ok(Environment::Uniform { radiance })
        }
        "map" => {
            only("radiance", env.radiance.is_some())?;
            let Some(rel) = &env.path else {
                return Err(format!(
                    "{key}.path is required for type = \"map\" (an EXR, PNG or JPEG file)"
                ));
            };
            let path = dir.join(rel);
            let image = crate::texture::Texture::load(&path, crate::texture::ColorSpace::Srgb)
                .map_err(|e| format!("{key}.path = \"{rel}\": {e}"))?;
            let scale = env.intensity.unwrap_or(1.0);
            if !(scale >= 0.0 && scale.is_finite()) {
                return Err(format!(
                    "{key}.intensity = {scale} must be finite and non-negative"
                ));
            }
            let up = Vec3::from_array(env.up.unwrap_or([0.0, 1.0, 0.0]));
            if !(up.is_finite() && up.length_squared() > 0.0) {
                return Err(format!(
                    "{key}.up = {:?} must be a finite non-zero vector",
                    up.to_array()
                ));
            }
            let rotation_degrees = env.rotation.unwrap_or(0.0);
            if !rotation_degrees.is_finite() {
                return Err(format!(
                    "{key}.rotation = {rotation_degrees} must be finite (degrees)"
                ));
            }
            for y in 0..image.height() {
                for x in 0..image.width() {
                    let t = image.texel(x, y);
                    if !(t.is_finite() && t.cmpge(Vec3::ZERO).all()) {
                        return Err(format!(
                            "{key}.path = \"{rel}\": texel ({x}, {y}) = {:?} is negative or not finite",
                            t.to_array()
                        ));
                    }
                }
            }
            let dark = (0..image.height())
                .all(|y| (0..image.width()).all(|x| image.texel(x, y) == Vec3::ZERO));
            if dark || scale == 0.0 {
                warnings.push(format!(
                    "{key}.path = \"{rel}\": the map is black (or intensity = 0): no light from it"
                ));
            }
            Ok(Environment::Map {
                path,
                image: std::sync::Arc::new(image),
                scale,
                up: up.normalize(),
                rotation_degrees,
            })
        }
        "sky" => {
            only("radiance", env.radiance.is_some())?;
            only("path", env.path.is_some())?;
            only("rotation", env.rotation.is_some())?;
            let defaults = crate::light::SunSkySettings::default();
            let (sun_elevation, sun_azimuth) = sun_direction(key, env)?;
            let sampling = match env.sampling.as_deref() {
                None => defaults.sampling,
                Some(name) => crate::light::SunSkySampling::from_name(name).ok_or_else(|| {
                    format!(
                        "{key}.sampling = \"{name}\" is not supported (supported: \
                         \"contribution\", \"power\")"
                    )
                })?,
            };
            let settings = crate::light::SunSkySettings {
                turbidity: env.turbidity.unwrap_or(defaults.turbidity),
                sun_elevation,
                sun_azimuth: sun_azimuth.unwrap_or(defaults.sun_azimuth),
                up: env.up.map_or(defaults.up, Vec3::from_array),
                intensity: env.intensity.unwrap_or(defaults.intensity),
                sun: env.sun.unwrap_or(defaults.sun),
                sun_diameter: env.sun_diameter.unwrap_or(defaults.sun_diameter),
                sampling,
            };
            // The model checks every value; its message names the key.
            crate::light::SunSky::new(&settings).map_err(|e| format!("{key}.{e}"))?;
            if sun_elevation < 0.0 {
                warnings.push(format!(
                    "{key}.sun_elevation = {sun_elevation}: the sun is below the horizon; \
                     the sky is that of a sun on the horizon (the model's range)"
                ));
            }
            Ok(Environment::Sky(settings))
        }
        other => Err(format!(
            "{key}.type = \"{other}\" is not supported (supported: \"uniform\", \"map\", \
             \"sky\")"
        )),
    }
}

/// The sun's elevation and azimuth (degrees, the scene's convention) of a `sky` table: given as
/// `sun_elevation` and `sun_azimuth`, or placed by `date`, `time` and `latitude` (with
/// `longitude`, `timezone` and `north`; [`crate::light::solar`]).
fn sun_direction(key: &str, env: &EnvironmentEntry) -> Result<(f32, Option<f32>), String> {
    let by_date = env.date.is_some()
        || env.time.is_some()
        || env.latitude.is_some()
        || env.longitude.is_some()
        || env.timezone.is_some()
        || env.north.is_some();
    if !by_date {
        let Some(elevation) = env.sun_elevation else {
            return Err(format!(
                "{key}.sun_elevation is required for type = \"sky\" (degrees above the \
                 horizon), or date, time and latitude"
            ));
        };
        return Ok((elevation, env.sun_azimuth));
    }
    for (name, given) in [
        ("sun_elevation", env.sun_elevation.is_some()),
        ("sun_azimuth", env.sun_azimuth.is_some()),
    ] {
        if given {
            return Err(format!(
                "{key}.{name} cannot be given with date, time and latitude (they place the sun)"
            ));
        }
    }
    let (Some(date), Some(time), Some(latitude)) = (&env.date, &env.time, env.latitude) else {
        let missing: Vec<&str> = [
            ("date", env.date.is_none()),
            ("time", env.time.is_none()),
            ("latitude", env.latitude.is_none()),
        ]
        .into_iter()
        .filter_map(|(n, m)| m.then_some(n))
        .collect();
        return Err(format!(
            "{key}.{} is required to place the sun by date (date, time and latitude go together)",
            missing.join(", ")
        ));
    };
    let date =
        crate::light::solar::CivilDate::parse(date).map_err(|e| format!("{key}.date = {e}"))?;
    let hours = crate::light::solar::parse_time(time).map_err(|e| format!("{key}.time = {e}"))?;
    if !(-90.0..=90.0).contains(&latitude) {
        return Err(format!(
            "{key}.latitude = {latitude} must be between -90 and 90 degrees (north positive)"
        ));
    }
    let longitude = env.longitude.unwrap_or(0.0);
    if !(-180.0..=180.0).contains(&longitude) {
        return Err(format!(
            "{key}.longitude = {longitude} must be between -180 and 180 degrees (east positive)"
        ));
    }
    let timezone = env.timezone.unwrap_or(0.0);
    if !(-12.0..=14.0).contains(&timezone) {
        return Err(format!(
            "{key}.timezone = {timezone} must be between -12 and 14 hours ahead of UTC"
        ));
    }
    let north = env.north.unwrap_or(0.0);
    if !north.is_finite() {
        return Err(format!("{key}.north = {north} must be finite (degrees)"));
    }
    let p = crate::light::solar::sun_position(date, hours, timezone, latitude, longitude);
    Ok((
        p.elevation as f32,
        Some((f64::from(north) + p.azimuth).rem_euclid(360.0) as f32),
    ))
}

fn camera(c: &CameraEntry) -> Result<Camera, String> {
    let thin_lens = match c.model.as_deref().unwrap_or("pinhole") {
        "pinhole" => {
            for (key, v) in [
                ("camera.lens_radius", c.lens_radius),
                ("camera.focus_distance", c.focus_distance),
            ] {
                if v.is_some() {
                    return Err(format!(
                        "{key} only applies to model = \"thin_lens\" (this camera is a pinhole)"
                    ));
                }
            }
            None
        }
        "thin_lens" => {
            let (Some(r), Some(f)) = (c.lens_radius, c.focus_distance) else {
                return Err(
                    "camera.model = \"thin_lens\" needs lens_radius and focus_distance".into(),
                );
            };
            for (key, v) in [("camera.lens_radius", r), ("camera.focus_distance", f)] {
                if !(v > 0.0 && v.is_finite()) {
                    return Err(format!(
                        "{key} = {v} is invalid: must be a positive distance in scene units"
                    ));
                }
            }
            Some((r, f))
        }
        other => {
            return Err(format!(
                "camera.model = \"{other}\" is unknown (supported: \"pinhole\", \"thin_lens\")"
            ))
        }
    };
    let position = Vec3::from_array(c.position);
    let target = Vec3::from_array(c.look_at);
    let up = Vec3::from_array(c.up.unwrap_or([0.0, 1.0, 0.0]));
    let fov = c.fov_y.unwrap_or(Camera::AUTO_FOV_Y_DEGREES);
    for (key, v) in [
        ("camera.position", position),
        ("camera.look_at", target),
        ("camera.up", up),
    ] {
        if !v.is_finite() {
            return Err(format!("{key} = {:?} is not finite", v.to_array()));
        }
    }
    let Some(forward) = (target - position).try_normalize() else {
        return Err(format!(
            "camera.position and camera.look_at are the same point {:?}: no view direction",
            position.to_array()
        ));
    };
    let Some(up_dir) = up.try_normalize() else {
        return Err("camera.up is the zero vector".into());
    };
    if forward.cross(up_dir).length() < 1e-6 {
        return Err(format!(
            "camera.up = {:?} is parallel to the view direction {:?} (look_at − position)",
            up.to_array(),
            forward.to_array()
        ));
    }
    if !(fov > 0.0 && fov < 180.0) {
        return Err(format!(
            "camera.fov_y = {fov} is invalid: must be in (0, 180) degrees"
        ));
    }
    let camera = Camera::look_at(position, target, up_dir, fov)
        .ok_or_else(|| "camera: cannot build an orthonormal frame".to_string())?;
    match thin_lens {
        None => Ok(camera),
        Some((r, f)) => camera
            .with_thin_lens(r, f)
            .ok_or_else(|| "camera: invalid thin lens".to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam(position: [f32; 3], look_at: [f32; 3], up: [f32; 3]) -> CameraEntry {
        CameraEntry {
            model: None,
            position,
            look_at,
            up: Some(up),
            fov_y: Some(40.0),
            lens_radius: None,
            focus_distance: None,
        }
    }

    #[test]
    fn camera_checks_name_the_key() {
        let e = camera(&cam([1.0; 3], [1.0; 3], [0.0, 1.0, 0.0])).unwrap_err();
        assert!(e.contains("same point"), "{e}");
        let e = camera(&cam([0.0; 3], [0.0, 5.0, 0.0], [0.0, 1.0, 0.0])).unwrap_err();
        assert!(e.contains("parallel"), "{e}");
        let e = camera(&cam([f32::NAN, 0.0, 0.0], [0.0; 3], [0.0, 1.0, 0.0])).unwrap_err();
        assert!(
            e.contains("camera.position") && e.contains("not finite"),
            "{e}"
        );
        let mut c = cam([0.0, 0.0, 1.0], [0.0; 3], [0.0, 1.0, 0.0]);
        c.model = Some("thin_lens".into());
        assert!(camera(&c).unwrap_err().contains("needs lens_radius"));
        c.lens_radius = Some(-1.0);
        c.focus_distance = Some(2.0);
        assert!(camera(&c).unwrap_err().contains("camera.lens_radius = -1"));
        c.lens_radius = Some(0.1);
        let lens = camera(&c).unwrap();
        assert!(lens.has_lens());
        assert_eq!(
            lens.projection,
            crate::scene::Projection::ThinLens {
                fov_y_degrees: 40.0,
                lens_radius: 0.1,
                focus_distance: 2.0
            }
        );
    }

    #[test]
    fn camera_right_is_forward_cross_up() {
        // The Cornell box camera: looking +z with +y up puts +x on the left of the image.
        let c = camera(&cam(
            [278.0, 273.0, -800.0],
            [278.0, 273.0, 0.0],
            [0.0, 1.0, 0.0],
        ))
        .unwrap();
        assert_eq!(c.forward, Vec3::Z);
        assert_eq!(c.right, Vec3::NEG_X);
        let left = c.generate_ray(0.0, 128.0, 256, 256);
        assert!(left.d().x > 0.0);
    }
}
