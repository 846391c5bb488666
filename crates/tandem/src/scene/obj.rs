//! Wavefront OBJ and MTL files, read through `tobj` and turned into flat triangles.
//!
//! `tobj` parses; this module adds what a renderer needs on top: line numbers in errors (the
//! text is handed to `tobj` through a cursor whose position tells the failing line, and a cheap
//! second pass over the text finds which line each triangle came from), checks for non-finite and
//! degenerate input, and object transforms. Each MTL material is then mapped to a [`Material`]
//! by the `scene::mtl` module (documented in `docs/scene-format.md`).
//!
//! Triangles keep the file's order: faces in the order written, polygons fanned from their first
//! vertex (`a b c d` → `a b c`, `a c d`).

use std::cell::RefCell;
use std::collections::HashMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use glam::{Mat3, Mat4, Vec2, Vec3};

use super::error::{LineRef, SceneError};
use super::material::{Material, DEFAULT_ALBEDO};
use super::mtl::convert_material;
use super::Mesh;
use crate::geometry::Triangle;

/// The texture coordinates given to the vertices of a triangle without any (pbrt's default).
pub const DEFAULT_UVS: [Vec2; 3] = [
    Vec2::new(0.0, 0.0),
    Vec2::new(1.0, 0.0),
    Vec2::new(1.0, 1.0),
];

/// The triangles and materials read from one OBJ file (and its MTL files).
#[derive(Clone, Debug, Default)]
pub struct ObjModel {
    /// The triangles; `mesh.material` indexes `materials`.
    pub mesh: Mesh,
    /// All materials of the MTL files (used or not), then the default material if some face
    /// had none.
    pub materials: Vec<Material>,
    /// What was approximated, skipped or defaulted, each naming the file (and line).
    pub warnings: Vec<String>,
    /// The file's groups and objects (`g`, `o`; split further by `usemtl`), in file order.
    pub groups: Vec<ObjGroup>,
}

/// A group or object of an OBJ file: its name and the range of the model's triangles it gave.
pub type ObjGroup = (String, std::ops::Range<usize>);

/// How to read an OBJ file, beyond its transform: the options of a scene file's `[[model]]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ObjOptions {
    /// Ignore the file's vertex normals (`vn`): every triangle shades with its geometric normal,
    /// for a faceted look (Mitsuba's OBJ option of the same name). The model then adds no
    /// shading normals to the mesh.
    pub face_normals: bool,
}

/// Reads an OBJ file (and the MTL files it names) and applies `transform` (object to world,
/// acting on column vectors) to every triangle.
///
/// Errors name the file, the line and the problem: unreadable or missing OBJ or MTL files,
/// malformed statements, face indices out of range, non-finite coordinates, or no renderable
/// triangle at all. Zero-area triangles are skipped with one warning.
pub fn read_obj(path: &Path, transform: Mat4, options: ObjOptions) -> Result<ObjModel, SceneError> {
    let mut warnings = Vec::new();
    let text = read_text(path, "OBJ file", &mut warnings)?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();

    let mtl_state = RefCell::new(MtlState::default());
    let load_options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // Face indices are checked first: `tobj` reads an index 0 of texture coordinates or normals
    // as "none" and, in builds with overflow checks, panics on a negative one out of range.
    if let Some((line, message)) = find_bad_index(&text) {
        return Err(SceneError::Obj {
            path: path.to_path_buf(),
            line: LineRef(Some(line)),
            message: format!("{message}: `{}`", line_text(&text, line)),
        });
    }
    let fed = single_spaced_keywords(&text);
    let mut cursor = Cursor::new(fed.as_bytes());
    let result = tobj::load_obj_buf(&mut cursor, &load_options, |mtl_name: &Path| {
        let mut state = mtl_state.borrow_mut();
        match load_mtl_file(&dir, mtl_name, &mut state) {
            Ok(loaded) => loaded,
            Err(e) => {
                if state.error.is_none() {
                    state.error = Some(e);
                }
                Err(tobj::LoadError::GenericFailure)
            }
        }
    });
    let mtl_state = mtl_state.into_inner();
    let (models, tobj_materials) = match result {
        Ok(loaded) => loaded,
        Err(e) => {
            let line = line_ending_at(&fed, cursor.position() as usize);
            return Err(tobj_obj_error(path, &text, line, e));
        }
    };
    if let Some(MtlFailure { mtl_name, error }) = mtl_state.error.map(|e| *e) {
        return Err(mtl_failure_in_obj(path, &text, &mtl_name, error));
    }
    warnings.extend(mtl_state.warnings);
    // Errors of MTL files were taken above; an `Err` here can only repeat one of them.
    let tobj_materials = tobj_materials.unwrap_or_default();

    let scan = scan_obj(&text);
    let mut materials = Vec::with_capacity(tobj_materials.len() + 1);
    for m in &tobj_materials {
        let source = mtl_state
            .material_files
            .get(&m.name)
            .cloned()
            .unwrap_or_else(|| path.to_path_buf());
        let (material, mut w) = convert_material(m, &source)?;
        materials.push(material);
        warnings.append(&mut w);
    }
    let known: std::collections::HashSet<&str> =
        tobj_materials.iter().map(|m| m.name.as_str()).collect();
    for (line, name) in &scan.usemtl {
        if !known.contains(name.as_str()) {
            warnings.push(format!(
                "{}:{line}: `usemtl {name}` names a material that no MTL file defines; its faces \
                 get the default grey Lambertian (albedo {DEFAULT_ALBEDO})",
                path.display()
            ));
        }
    }

    let build = Builder::new(path, &text, &scan, transform, options);
    let (mesh, groups) = build.run(&models, &mut materials, &mut warnings)?;
    Ok(ObjModel {
        mesh,
        materials,
        warnings,
        groups,
    })
}

/// Reads a text file; invalid UTF-8 is replaced (with a warning naming the first bad line), since
/// it only ever matters in names and comments.
pub(crate) fn read_text(
    path: &Path,
    what: &str,
    warnings: &mut Vec<String>,
) -> Result<String, SceneError> {
    let bytes = crate::input::read_regular_file(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        what: what.to_string(),
        source,
    })?;
    match String::from_utf8(bytes) {
        Ok(text) => Ok(text),
        Err(e) => {
            let bad = e.utf8_error().valid_up_to();
            let bytes = e.into_bytes();
            let line = bytes[..bad].iter().filter(|&&b| b == b'\n').count() + 1;
            warnings.push(format!(
                "{}:{line}: not valid UTF-8; invalid bytes replaced by U+FFFD",
                path.display()
            ));
            Ok(String::from_utf8_lossy(&bytes).into_owned())
        }
    }
}

/// The 1-based line of the line that ends at byte `end` (the cursor position after `tobj` read
/// the line it failed on).
fn line_ending_at(text: &str, end: usize) -> usize {
    let end = end.min(text.len());
    let before = &text.as_bytes()[..end];
    let newlines = before.iter().filter(|&&b| b == b'\n').count();
    if before.ends_with(b"\n") {
        newlines.max(1)
    } else {
        newlines + 1
    }
}

/// Line `line` (1-based) of `text`, trimmed and shortened for an error message.
fn line_text(text: &str, line: usize) -> String {
    let s = text
        .lines()
        .nth(line.saturating_sub(1))
        .unwrap_or("")
        .trim();
    if s.chars().count() > 80 {
        let short: String = s.chars().take(77).collect();
        format!("{short}...")
    } else {
        s.to_string()
    }
}

fn tobj_error_text(e: &tobj::LoadError) -> &'static str {
    use tobj::LoadError as E;
    match e {
        E::PositionParseError => "expected a vertex position `v x y z [w]` with numbers",
        E::ScalingByZeroError => "vertex weight w is 0",
        E::ColorParseError => "expected `v x y z`, `v x y z w` or `v x y z r g b`",
        E::NormalParseError => "expected a vertex normal `vn x y z` with numbers",
        E::TexcoordParseError => "expected texture coordinates `vt u v` with numbers",
        E::FaceParseError => "expected a face `f v1[/vt1][/vn1] v2... v3...` with integer indices",
        E::MaterialParseError => "malformed material statement",
        E::InvalidObjectName => "invalid object or material name",
        E::InvalidPolygon => "invalid polygon",
        E::FaceVertexOutOfBounds => "a face refers to a vertex that does not exist",
        E::FaceTexCoordOutOfBounds => "a face refers to texture coordinates that do not exist",
        E::FaceNormalOutOfBounds => "a face refers to a normal that does not exist",
        E::FaceColorOutOfBounds => "a face refers to a vertex colour that does not exist",
        E::ReadError => "read error",
        E::OpenFileFailed => "cannot open the file",
        E::UnrecognizedCharacter => "unrecognised character",
        E::InvalidLoadOptionConfig => "invalid load options",
        E::GenericFailure => "cannot load",
    }
}

/// An OBJ error from `tobj`, placed on its line. Index errors are found only when a group ends,
/// so for those the offending face is searched for in the text.
fn tobj_obj_error(path: &Path, text: &str, line: usize, e: tobj::LoadError) -> SceneError {
    use tobj::LoadError as E;
    if matches!(
        e,
        E::FaceVertexOutOfBounds | E::FaceTexCoordOutOfBounds | E::FaceNormalOutOfBounds
    ) {
        if let Some((line, message)) = find_bad_index(text) {
            return SceneError::Obj {
                path: path.to_path_buf(),
                line: LineRef(Some(line)),
                message: format!("{message}: `{}`", line_text(text, line)),
            };
        }
        return SceneError::Obj {
            path: path.to_path_buf(),
            line: LineRef(Some(line)),
            message: format!(
                "{} (found when the group ending here was closed)",
                tobj_error_text(&e)
            ),
        };
    }
    SceneError::Obj {
        path: path.to_path_buf(),
        line: LineRef(Some(line)),
        message: format!("{}: `{}`", tobj_error_text(&e), line_text(text, line)),
    }
}

/// The text as `tobj` should see it: each line without indentation and with one space after
/// its keyword. `tobj` takes the names of `g`, `o`, `mtllib` and `usemtl` from the raw line (an
/// indented `g Window` would be named `g Window`, a tab after `mtllib` would name no file),
/// while OBJ separates words by any whitespace. Lines keep their numbers.
fn single_spaced_keywords(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for (i, line) in text.split('\n').enumerate() {
        if i > 0 {
            out.push('\n');
        }
        let line = line.trim_start();
        match line.split_once(char::is_whitespace) {
            Some((keyword, rest)) if !rest.trim().is_empty() => {
                out.push_str(keyword);
                out.push(' ');
                out.push_str(rest.trim_start());
            }
            Some((keyword, rest)) => {
                // A keyword alone (`g`); a trailing `\r` stays.
                out.push_str(keyword);
                if rest.ends_with('\r') {
                    out.push('\r');
                }
            }
            None => out.push_str(line),
        }
    }
    out
}

/// The first face whose indices fall outside the vertices, texture coordinates or normals the
/// file defines, or are 0 (`l` statements of fewer than three vertices are skipped, and not
/// checked).
fn find_bad_index(text: &str) -> Option<(usize, String)> {
    let (mut nv, mut nvt, mut nvn) = (0usize, 0usize, 0usize);
    for line in text.lines() {
        match line.split_whitespace().next() {
            Some("v") => nv += 1,
            Some("vt") => nvt += 1,
            Some("vn") => nvn += 1,
            _ => {}
        }
    }
    let (mut cv, mut cvt, mut cvn) = (0usize, 0usize, 0usize);
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => cv += 1,
            Some("vt") => cvt += 1,
            Some("vn") => cvn += 1,
            Some(keyword @ ("f" | "l")) => {
                if keyword == "l" && words.clone().count() < 3 {
                    continue;
                }
                for word in words {
                    for (k, part) in word.split('/').enumerate().take(3) {
                        if part.is_empty() {
                            continue;
                        }
                        let Ok(x) = part.parse::<i64>() else { continue };
                        let (count_now, total, what) = match k {
                            0 => (cv, nv, "vertices"),
                            1 => (cvt, nvt, "texture coordinates"),
                            _ => (cvn, nvn, "normals"),
                        };
                        let resolved = if x < 0 { count_now as i64 + x } else { x - 1 };
                        if x == 0 || resolved < 0 || resolved >= total as i64 {
                            return Some((
                                i + 1,
                                format!(
                                    "face index {x} is out of range: the file defines {total} \
                                     {what} (OBJ indices start at 1; negative ones count back)"
                                ),
                            ));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    None
}

/// Where one triangle came from in the OBJ text.
#[derive(Clone, Copy, Debug)]
struct TriSource {
    /// 1-based line of its face statement.
    line: u32,
    /// Bit i: vertex i has a normal index.
    has_normal: u8,
    /// Bit i: vertex i has a texture-coordinate index.
    has_uv: u8,
    /// From an `l` statement with three or more vertices (tobj reads it as a polygon).
    from_line_element: bool,
}

/// What a second pass over the OBJ text finds: the source of every triangle in `tobj`'s order,
/// and statements worth a warning.
#[derive(Debug, Default)]
struct ObjScan {
    tris: Vec<TriSource>,
    /// `f`/`l` statements with fewer than three vertices (skipped): count and first line.
    short_faces: (usize, usize),
    /// `usemtl` statements: line and name.
    usemtl: Vec<(usize, String)>,
}

fn scan_obj(text: &str) -> ObjScan {
    let mut scan = ObjScan::default();
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let keyword = words.next();
        match keyword {
            Some("f") | Some("l") => {
                let mut normal_bits = Vec::new();
                let mut uv_bits = Vec::new();
                for word in words {
                    let mut parts = word.split('/');
                    parts.next();
                    uv_bits.push(parts.next().is_some_and(|p| !p.is_empty()));
                    normal_bits.push(parts.next().is_some_and(|p| !p.is_empty()));
                }
                let n = normal_bits.len();
                if n < 3 {
                    if scan.short_faces.0 == 0 {
                        scan.short_faces.1 = i + 1;
                    }
                    scan.short_faces.0 += 1;
                    continue;
                }
                let bits = |b: &[bool], c: usize| -> u8 {
                    u8::from(b[0]) | (u8::from(b[c - 1]) << 1) | (u8::from(b[c]) << 2)
                };
                for c in 2..n {
                    scan.tris.push(TriSource {
                        line: (i + 1) as u32,
                        has_normal: bits(&normal_bits, c),
                        has_uv: bits(&uv_bits, c),
                        from_line_element: keyword == Some("l"),
                    });
                }
            }
            Some("usemtl") => {
                let name = line
                    .trim()
                    .split_once(char::is_whitespace)
                    .map(|x| x.1.trim());
                if let Some(name) = name.filter(|n| !n.is_empty()) {
                    scan.usemtl.push((i + 1, name.to_string()));
                }
            }
            _ => {}
        }
    }
    scan
}

/// Boxed so that the `Result` of the MTL loader stays small.
type MtlError = Box<MtlFailure>;

#[derive(Debug)]
struct MtlFailure {
    /// The file name as written after `mtllib`.
    mtl_name: PathBuf,
    error: SceneError,
}

#[derive(Debug, Default)]
struct MtlState {
    error: Option<MtlError>,
    warnings: Vec<String>,
    /// Which MTL file defined each material.
    material_files: HashMap<String, PathBuf>,
}

/// Reads one MTL file named by `mtllib` (relative to the OBJ's folder).
fn load_mtl_file(
    dir: &Path,
    mtl_name: &Path,
    state: &mut MtlState,
) -> Result<tobj::MTLLoadResult, MtlError> {
    let fail = |error| {
        Box::new(MtlFailure {
            mtl_name: mtl_name.to_path_buf(),
            error,
        })
    };
    let mtl_path = dir.join(mtl_name);
    if mtl_name.as_os_str().is_empty() {
        return Err(fail(SceneError::Mtl {
            path: mtl_path,
            line: LineRef(None),
            message: "`mtllib` names no file".into(),
        }));
    }
    let text = read_text(&mtl_path, "MTL file", &mut state.warnings).map_err(fail)?;
    let text = normalise_mtl_colours(&mtl_path, &text).map_err(fail)?;
    let mut cursor = Cursor::new(text.as_bytes());
    match tobj::load_mtl_buf(&mut cursor) {
        Ok(loaded) => {
            for m in &loaded.0 {
                state
                    .material_files
                    .insert(m.name.clone(), mtl_path.clone());
            }
            Ok(Ok(loaded))
        }
        Err(e) => {
            let line = line_ending_at(&text, cursor.position() as usize);
            Err(fail(SceneError::Mtl {
                path: mtl_path,
                line: LineRef(Some(line)),
                message: format!("{}: `{}`", tobj_error_text(&e), line_text(&text, line)),
            }))
        }
    }
}

/// Checks the colour statements (`Ka`, `Kd`, `Ks`, `Ke`, `Tf`) that `tobj` would mis-read, and
/// expands the one-number form `Kd r` to `Kd r r r` as the MTL specification allows. Lines keep
/// their numbers.
fn normalise_mtl_colours(path: &Path, text: &str) -> Result<String, SceneError> {
    let mut out = String::with_capacity(text.len() + 16);
    for (i, line) in text.lines().enumerate() {
        // A trailing comment (`Kd 1 0 0 # red`) is not part of the statement.
        let statement = line.split('#').next().unwrap_or("");
        let mut words = statement.split_whitespace();
        let keyword = words.next().unwrap_or("");
        if matches!(keyword, "Ka" | "Kd" | "Ks" | "Ke" | "Tf") {
            let rest: Vec<&str> = words.collect();
            let numbers: Vec<f32> = rest.iter().filter_map(|w| w.parse().ok()).collect();
            let error = |message: String| SceneError::Mtl {
                path: path.to_path_buf(),
                line: LineRef(Some(i + 1)),
                message: format!("{message}: `{}`", line.trim()),
            };
            if numbers.len() != rest.len() {
                return Err(error(format!(
                    "`{keyword}` needs numbers `r g b` (the `spectral` and `xyz` forms are not \
                     supported)"
                )));
            }
            if numbers.iter().any(|v| !v.is_finite()) {
                return Err(error(format!("`{keyword}` values must be finite")));
            }
            match numbers.len() {
                1 => {
                    let v = numbers[0];
                    out.push_str(&format!("{keyword} {v} {v} {v}"));
                }
                3 => out.push_str(line),
                n => {
                    return Err(error(format!(
                        "`{keyword}` needs 3 numbers `r g b` (or 1), found {n}"
                    )))
                }
            }
        } else {
            out.push_str(line);
        }
        out.push('\n');
    }
    Ok(out)
}

/// Places an MTL failure: a missing or unreadable MTL also names the `mtllib` line of the OBJ.
fn mtl_failure_in_obj(obj: &Path, text: &str, mtl_name: &Path, error: SceneError) -> SceneError {
    let name = mtl_name.to_string_lossy();
    let line = text.lines().position(|l| {
        let mut w = l.split_whitespace();
        w.next() == Some("mtllib") && l.contains(name.as_ref())
    });
    match error {
        SceneError::Io { path, what, source } => SceneError::Io {
            path,
            what: match line {
                Some(l) => format!("{what} named by `mtllib` at {}:{}", obj.display(), l + 1),
                None => format!("{what} named by {}", obj.display()),
            },
            source,
        },
        SceneError::Mtl {
            path,
            line: LineRef(None),
            message,
        } => SceneError::Obj {
            path: obj.to_path_buf(),
            line: LineRef(line.map(|l| l + 1)),
            message: format!("{message} (resolved to {})", path.display()),
        },
        other => other,
    }
}

/// Turns `tobj`'s models into flat triangles.
struct Builder<'a> {
    path: &'a Path,
    text: &'a str,
    scan: &'a ObjScan,
    transform: Mat4,
    normal_matrix: Mat3,
    flip_winding: bool,
    /// Vertex normals are ignored ([`ObjOptions::face_normals`]).
    face_normals: bool,
}

impl<'a> Builder<'a> {
    fn new(
        path: &'a Path,
        text: &'a str,
        scan: &'a ObjScan,
        transform: Mat4,
        options: ObjOptions,
    ) -> Self {
        let linear = Mat3::from_mat4(transform);
        Builder {
            path,
            text,
            scan,
            transform,
            normal_matrix: linear.inverse().transpose(),
            flip_winding: linear.determinant() < 0.0,
            face_normals: options.face_normals,
        }
    }

    fn error(&self, line: Option<u32>, message: String) -> SceneError {
        SceneError::Obj {
            path: self.path.to_path_buf(),
            line: LineRef(line.map(|l| l as usize)),
            message,
        }
    }

    /// The line of the first `v` statement whose coordinates are bitwise `p`.
    fn vertex_line(&self, p: Vec3) -> Option<usize> {
        self.text.lines().position(|l| {
            let mut w = l.split_whitespace();
            if w.next() != Some("v") {
                return false;
            }
            let c: Vec<f32> = w.take(3).filter_map(|x| x.parse().ok()).collect();
            c.len() == 3 && (0..3).all(|k| c[k].to_bits() == p[k].to_bits())
        })
    }

    fn run(
        &self,
        models: &[tobj::Model],
        materials: &mut Vec<Material>,
        warnings: &mut Vec<String>,
    ) -> Result<(Mesh, Vec<ObjGroup>), SceneError> {
        let total: usize = models.iter().map(|m| m.mesh.indices.len() / 3).sum();
        let mut groups = Vec::with_capacity(models.len());
        // The scan mirrors tobj's triangulation; if they ever disagree, trust tobj and give up
        // line numbers rather than misplace them.
        let scan_ok = self.scan.tris.len() == total;
        if !scan_ok {
            warnings.push(format!(
                "{}: could not match faces to lines ({} triangles from tobj, {} from the text); \
                 line numbers and missing-normal detection are unavailable",
                self.path.display(),
                total,
                self.scan.tris.len()
            ));
        }
        let any_normals = if self.face_normals {
            false
        } else if scan_ok {
            self.scan.tris.iter().any(|t| t.has_normal != 0)
        } else {
            models.iter().any(|m| !m.mesh.normals.is_empty())
        };
        let any_uvs = if scan_ok {
            self.scan.tris.iter().any(|t| t.has_uv != 0)
        } else {
            models.iter().any(|m| !m.mesh.texcoords.is_empty())
        };

        let mut mesh = Mesh::default();
        mesh.positions.reserve(total);
        if any_normals {
            mesh.normals.reserve(total);
        }
        if any_uvs {
            mesh.uvs.reserve(total);
        }
        let mut default_material: Option<u32> = None;
        let mut no_material_faces = 0usize;
        let mut degenerate = (0usize, None::<u32>);
        let mut zero_normals = (0usize, None::<u32>);
        let mut line_elements = (0usize, None::<u32>);
        let mut k = 0usize;

        for model in models {
            let first = mesh.positions.len();
            let m = &model.mesh;
            let has_n =
                any_normals && !m.normals.is_empty() && m.normal_indices.len() == m.indices.len();
            let has_t = !m.texcoords.is_empty() && m.texcoord_indices.len() == m.indices.len();
            let material = match m.material_id {
                Some(id) if id < materials.len() => id as u32,
                _ => {
                    no_material_faces += m.indices.len() / 3;
                    *default_material.get_or_insert_with(|| {
                        materials.push(Material::default());
                        (materials.len() - 1) as u32
                    })
                }
            };
            for t in 0..m.indices.len() / 3 {
                let src = if scan_ok {
                    Some(self.scan.tris[k])
                } else {
                    None
                };
                k += 1;
                let line = src.map(|s| s.line);
                if src.is_some_and(|s| s.from_line_element) {
                    line_elements.0 += 1;
                    line_elements.1 = line_elements.1.or(line);
                    continue;
                }
                let corner = |j: usize| 3 * t + j;
                let mut p = [Vec3::ZERO; 3];
                for (j, pj) in p.iter_mut().enumerate() {
                    let i = m.indices[corner(j)] as usize;
                    *pj = Vec3::from_slice(&m.positions[3 * i..3 * i + 3]);
                }
                if let Some(bad) = p.iter().find(|q| !q.is_finite()) {
                    let at = self
                        .vertex_line(*bad)
                        .map(|l| format!(" (the `v` at line {})", l + 1))
                        .unwrap_or_default();
                    return Err(self.error(
                        line,
                        format!(
                            "face uses a vertex with a non-finite coordinate ({}, {}, {}){at}",
                            bad.x, bad.y, bad.z
                        ),
                    ));
                }
                let mut p = p.map(|q| self.transform.transform_point3(q));
                if p.iter().any(|q| !q.is_finite()) {
                    return Err(self.error(
                        line,
                        "face has a vertex that the transform takes to a non-finite position"
                            .into(),
                    ));
                }
                let mut n = [None::<Vec3>; 3];
                if has_n {
                    for (j, nj) in n.iter_mut().enumerate() {
                        if src.is_none_or(|s| s.has_normal & (1 << j) != 0) {
                            let i = m.normal_indices[corner(j)] as usize;
                            let raw = Vec3::from_slice(&m.normals[3 * i..3 * i + 3]);
                            *nj = Some(self.normal_matrix * raw);
                        }
                    }
                }
                let mut uv = DEFAULT_UVS;
                if has_t {
                    for (j, uvj) in uv.iter_mut().enumerate() {
                        if src.is_none_or(|s| s.has_uv & (1 << j) != 0) {
                            let i = m.texcoord_indices[corner(j)] as usize;
                            *uvj = Vec2::from_slice(&m.texcoords[2 * i..2 * i + 2]);
                            if !uvj.is_finite() {
                                return Err(self.error(
                                    line,
                                    format!(
                                        "face has non-finite texture coordinates ({}, {})",
                                        uvj.x, uvj.y
                                    ),
                                ));
                            }
                        }
                    }
                }
                if self.flip_winding {
                    // A mirroring transform reverses the winding; swap two vertices so the
                    // geometric normal (and the emitting side) stays on the object's side.
                    p.swap(1, 2);
                    n.swap(1, 2);
                    uv.swap(1, 2);
                }
                // The same validity rule as the geometry module: finite, non-zero area.
                let ng = (p[1] - p[0]).cross(p[2] - p[0]).try_normalize();
                let Some(ng) = ng.filter(|_| Triangle::new(p[0], p[1], p[2]).is_valid()) else {
                    degenerate.0 += 1;
                    degenerate.1 = degenerate.1.or(line);
                    continue;
                };
                mesh.positions.push(p);
                mesh.material.push(material);
                if any_normals {
                    mesh.normals.push(n.map(|nj| match nj {
                        None => ng,
                        Some(v) => v.try_normalize().unwrap_or_else(|| {
                            zero_normals.0 += 1;
                            zero_normals.1 = zero_normals.1.or(line);
                            ng
                        }),
                    }));
                }
                if any_uvs {
                    mesh.uvs.push(uv);
                }
            }
            groups.push((model.name.clone(), first..mesh.positions.len()));
        }

        let at = |l: Option<u32>| l.map(|l| format!(":{l}")).unwrap_or_default();
        let file = self.path.display();
        if no_material_faces > 0 {
            warnings.push(format!(
                "{file}: {no_material_faces} triangles have no material; they get the default \
                 grey Lambertian (albedo {DEFAULT_ALBEDO})"
            ));
        }
        if self.scan.short_faces.0 > 0 {
            warnings.push(format!(
                "{file}:{}: skipped {} face/line statements with fewer than 3 vertices",
                self.scan.short_faces.1, self.scan.short_faces.0
            ));
        }
        if line_elements.0 > 0 {
            warnings.push(format!(
                "{file}{}: skipped {} triangles made from `l` (line) statements",
                at(line_elements.1),
                line_elements.0
            ));
        }
        if degenerate.0 > 0 {
            warnings.push(format!(
                "{file}{}: skipped {} zero-area triangles (repeated or collinear vertices); this \
                 is the first",
                at(degenerate.1),
                degenerate.0
            ));
        }
        if zero_normals.0 > 0 {
            warnings.push(format!(
                "{file}{}: {} vertex normals have zero length or are not finite; the geometric \
                 normal is used instead; this is the first",
                at(zero_normals.1),
                zero_normals.0
            ));
        }
        if mesh.is_empty() {
            let message = if degenerate.0 > 0 {
                format!("all {} triangles have zero area", degenerate.0)
            } else {
                "no faces (`f` statements with 3 or more vertices)".to_string()
            };
            return Err(SceneError::Empty {
                path: self.path.to_path_buf(),
                message,
            });
        }
        Ok((mesh, groups))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_ending_at_counts_lines() {
        let text = "a\nbb\nccc";
        assert_eq!(line_ending_at(text, 2), 1);
        assert_eq!(line_ending_at(text, 5), 2);
        assert_eq!(line_ending_at(text, 8), 3);
        assert_eq!(line_ending_at(text, 0), 1);
    }

    #[test]
    fn scan_fans_polygons_like_tobj() {
        let scan = scan_obj("v 0 0 0\nf 1/1/1 2//2 3 4\nf 1 2\nusemtl red\nl 1 2 3\n");
        assert_eq!(scan.tris.len(), 3);
        assert_eq!(scan.tris[0].line, 2);
        assert_eq!(scan.tris[0].has_normal, 0b011);
        assert_eq!(scan.tris[0].has_uv, 0b001);
        assert_eq!(scan.tris[1].has_normal, 0b001);
        assert!(scan.tris[2].from_line_element);
        assert_eq!(scan.short_faces, (1, 3));
        assert_eq!(scan.usemtl, vec![(4, "red".to_string())]);
    }

    #[test]
    fn bad_index_is_found_with_its_line() {
        let (line, msg) = find_bad_index("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 7\n").unwrap();
        assert_eq!(line, 5);
        assert!(
            msg.contains("index 7") && msg.contains("3 vertices"),
            "{msg}"
        );
        let (line, _) = find_bad_index("v 0 0 0\nf -1 -2 -3\n").unwrap();
        assert_eq!(line, 2);
        assert!(find_bad_index("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n").is_none());
    }

    #[test]
    fn single_number_colours_are_expanded_and_bad_ones_rejected() {
        let p = Path::new("x.mtl");
        let out = normalise_mtl_colours(p, "newmtl a\nKd 0.5\nKs 0 0 0\n").unwrap();
        assert!(out.contains("Kd 0.5 0.5 0.5"));
        let e = normalise_mtl_colours(p, "newmtl a\nKd 0.5 0.5\n").unwrap_err();
        assert!(e.to_string().contains("x.mtl:2:"), "{e}");
        let e = normalise_mtl_colours(p, "newmtl a\nKd spectral f.spd\n").unwrap_err();
        assert!(e.to_string().contains("spectral"), "{e}");
        let e = normalise_mtl_colours(p, "newmtl a\nKe\n").unwrap_err();
        assert!(e.to_string().contains("found 0"), "{e}");
        let e = normalise_mtl_colours(p, "newmtl a\n\nKd 1 nan 0 # x\n").unwrap_err();
        assert!(
            e.to_string().contains("x.mtl:3:") && e.to_string().contains("finite"),
            "{e}"
        );
    }
}
