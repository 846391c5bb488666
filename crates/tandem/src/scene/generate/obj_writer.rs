//! Writes a generated model as Wavefront OBJ + MTL (for other renderers and for the Embree
//! comparison, which reads OBJ).
//!
//! Vertices are shared (deduplicated by their exact bits) and written with the shortest
//! decimal that reads back to the same `f32`, so loading the OBJ gives the generated
//! triangles bit for bit, in the same order. Shading normals, where the model has them, are
//! written as `vn` (also shared). Materials the MTL format cannot say (the GGX conductor and
//! rough glass) are written as their nearest MTL model and listed by [`write_obj`], so a scene
//! file can restore them with `[materials.NAME]` overrides.

use std::collections::HashMap;
use std::io::{BufWriter, Write};
use std::path::Path;

use glam::Vec3;

use super::GeneratedModel;
use crate::scene::material::SurfaceModel;

/// Writes `model` to `obj` and its materials to `mtl` (named by `mtllib` with its file name,
/// so both go in one folder). Returns, for each material that the MTL file can only
/// approximate, its name and the scene-file override lines that restore it.
pub fn write_obj(
    model: &GeneratedModel,
    obj: &Path,
    mtl: &Path,
) -> std::io::Result<Vec<(String, String)>> {
    let mut overrides = Vec::new();
    let mut m = BufWriter::new(std::fs::File::create(mtl)?);
    writeln!(m, "# Tandem generated materials")?;
    for mat in &model.materials {
        writeln!(m, "newmtl {}", mat.name)?;
        let v = |v: Vec3| format!("{} {} {}", v.x, v.y, v.z);
        match &mat.surface {
            SurfaceModel::Lambertian { albedo } => {
                writeln!(m, "illum 1\nKd {}", v(*albedo))?;
            }
            SurfaceModel::Glossy {
                diffuse,
                specular,
                exponent,
            } => {
                writeln!(
                    m,
                    "illum 2\nKd {}\nKs {}\nNs {exponent}",
                    v(*diffuse),
                    v(*specular)
                )?;
            }
            SurfaceModel::Mirror { reflectance } => {
                writeln!(m, "illum 3\nKs {}", v(*reflectance))?;
            }
            SurfaceModel::Glass { ior } => {
                writeln!(m, "illum 7\nNi {ior}")?;
            }
            SurfaceModel::RoughConductor {
                reflectance,
                roughness,
            } => {
                writeln!(m, "illum 3\nKs {}", v(*reflectance))?;
                overrides.push((
                    mat.name.clone(),
                    format!(
                        "kind = \"conductor\"\nreflectance = [{}, {}, {}]\nroughness = {roughness}",
                        reflectance.x, reflectance.y, reflectance.z
                    ),
                ));
            }
            SurfaceModel::RoughGlass { ior, roughness } => {
                writeln!(m, "illum 7\nNi {ior}")?;
                overrides.push((
                    mat.name.clone(),
                    format!("kind = \"rough_glass\"\nior = {ior}\nroughness = {roughness}"),
                ));
            }
        }
        if mat.is_emissive() {
            writeln!(m, "Ke {}", v(mat.emission))?;
        }
    }
    m.flush()?;

    let mut w = BufWriter::with_capacity(1 << 20, std::fs::File::create(obj)?);
    let lib = mtl
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    writeln!(
        w,
        "# Tandem generated model: {} triangles\nmtllib {lib}",
        model.mesh.len()
    )?;
    let mesh = &model.mesh;
    let key = |p: Vec3| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut faces = Vec::with_capacity(mesh.len());
    for tri in &mesh.positions {
        let mut f = [0u32; 3];
        for (k, p) in tri.iter().enumerate() {
            let next = index.len() as u32 + 1;
            f[k] = *index.entry(key(*p)).or_insert_with(|| {
                // Written on first sight, so OBJ indices follow the order of appearance.
                let _ = writeln!(w, "v {} {} {}", p.x, p.y, p.z);
                next
            });
        }
        faces.push(f);
    }
    let mut normal_faces = Vec::new();
    if !mesh.normals.is_empty() {
        let mut nindex: HashMap<[u32; 3], u32> = HashMap::new();
        for tri in &mesh.normals {
            let mut f = [0u32; 3];
            for (k, n) in tri.iter().enumerate() {
                let next = nindex.len() as u32 + 1;
                f[k] = *nindex.entry(key(*n)).or_insert_with(|| {
                    let _ = writeln!(w, "vn {} {} {}", n.x, n.y, n.z);
                    next
                });
            }
            normal_faces.push(f);
        }
    }
    let mut current = u32::MAX;
    for (i, f) in faces.iter().enumerate() {
        let mat = mesh.material[i];
        if mat != current {
            current = mat;
            writeln!(w, "usemtl {}", model.materials[mat as usize].name)?;
        }
        match normal_faces.get(i) {
            Some(n) => writeln!(
                w,
                "f {}//{} {}//{} {}//{}",
                f[0], n[0], f[1], n[1], f[2], n[2]
            )?,
            None => writeln!(w, "f {} {} {}", f[0], f[1], f[2])?,
        }
    }
    w.flush()?;
    Ok(overrides)
}

#[cfg(test)]
mod tests {
    use super::super::{generate, GeneratorParams};
    use super::*;

    #[test]
    fn the_obj_reads_back_to_the_same_triangles_and_materials() {
        let dir = std::env::temp_dir().join(format!("tandem-genobj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for params in [
            GeneratorParams::Courtyard { arches: 2 },
            GeneratorParams::Spheres { seed: 3 },
        ] {
            let model = generate(&params).unwrap();
            let (obj, mtl) = (dir.join("m.obj"), dir.join("m.mtl"));
            let overrides = write_obj(&model, &obj, &mtl).unwrap();
            let back = crate::scene::obj::read_obj(
                &obj,
                glam::Mat4::IDENTITY,
                crate::scene::obj::ObjOptions::default(),
            )
            .unwrap();
            assert_eq!(back.mesh.positions, model.mesh.positions, "{params:?}");
            assert_eq!(back.mesh.normals.len(), model.mesh.normals.len());
            for (a, b) in back.mesh.normals.iter().zip(&model.mesh.normals) {
                for (p, q) in a.iter().zip(b) {
                    assert!((*p - *q).length() < 1e-6);
                }
            }
            for (i, &m) in model.mesh.material.iter().enumerate() {
                let want = &model.materials[m as usize];
                let got = &back.materials[back.mesh.material[i] as usize];
                assert_eq!(got.name, want.name);
                if overrides.iter().all(|(n, _)| *n != want.name) {
                    assert_eq!(got.surface, want.surface, "{}", want.name);
                }
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
