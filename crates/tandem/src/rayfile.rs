//! Binary ray and hit files, for benchmarks and for comparing tracers (Tandem, Embree, a GPU)
//! on exactly the same rays.
//!
//! - A **ray file** holds 32 bytes per ray, eight little-endian `f32`: origin x y z,
//!   direction x y z, `tmin`, `tmax`. No header; the ray count is the file size / 32.
//! - A **hit file** holds 8 bytes per ray, little-endian: an `i32` triangle index (in the mesh
//!   file's own triangle order, `-1` for a miss) and an `f32` `t` (`+∞` for a miss).

use std::path::{Path, PathBuf};

use crate::geometry::{Hit, Ray};

/// Bytes per ray in a ray file.
pub const RAY_BYTES: usize = 32;
/// Bytes per hit in a hit file.
pub const HIT_BYTES: usize = 8;

/// What went wrong reading or writing a ray or hit file.
#[derive(Debug, thiserror::Error)]
pub enum RayFileError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The OBJ file could not be loaded.
    #[error("{path}: cannot load OBJ: {message}")]
    Obj {
        /// The file.
        path: PathBuf,
        /// What tobj reported.
        message: String,
    },
    /// The size is not a whole number of records.
    #[error("{path}: size {size} bytes is not a multiple of {record} bytes per {what}")]
    BadSize {
        /// The file.
        path: PathBuf,
        /// Its size in bytes.
        size: usize,
        /// Bytes per record.
        record: usize,
        /// "ray" or "hit".
        what: &'static str,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RayFileError + '_ {
    move |source| RayFileError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn f32_at(b: &[u8], i: usize) -> f32 {
    f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
}

/// Decodes ray-file bytes; `path` only names the source in errors.
pub fn decode_rays(bytes: &[u8], path: &Path) -> Result<Vec<Ray>, RayFileError> {
    if !bytes.len().is_multiple_of(RAY_BYTES) {
        return Err(RayFileError::BadSize {
            path: path.to_path_buf(),
            size: bytes.len(),
            record: RAY_BYTES,
            what: "ray",
        });
    }
    Ok(bytes
        .chunks_exact(RAY_BYTES)
        .map(|c| Ray {
            origin: [f32_at(c, 0), f32_at(c, 4), f32_at(c, 8)],
            dir: [f32_at(c, 12), f32_at(c, 16), f32_at(c, 20)],
            tmin: f32_at(c, 24),
            tmax: f32_at(c, 28),
        })
        .collect())
}

/// Encodes rays in the ray-file layout.
pub fn encode_rays(rays: &[Ray]) -> Vec<u8> {
    let mut out = Vec::with_capacity(rays.len() * RAY_BYTES);
    for r in rays {
        for v in r.origin.iter().chain(&r.dir).chain([&r.tmin, &r.tmax]) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Reads a ray file.
pub fn read_rays(path: &Path) -> Result<Vec<Ray>, RayFileError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    decode_rays(&bytes, path)
}

/// Writes a ray file.
pub fn write_rays(path: &Path, rays: &[Ray]) -> Result<(), RayFileError> {
    std::fs::write(path, encode_rays(rays)).map_err(io_err(path))
}

/// Encodes hits in the hit-file layout (a miss is `-1`, `+∞`).
pub fn encode_hits(hits: &[Hit]) -> Vec<u8> {
    let mut out = Vec::with_capacity(hits.len() * HIT_BYTES);
    for h in hits {
        let (prim, t) = if h.is_hit() {
            (h.prim as i32, h.t)
        } else {
            (-1, f32::INFINITY)
        };
        out.extend_from_slice(&prim.to_le_bytes());
        out.extend_from_slice(&t.to_le_bytes());
    }
    out
}

/// Decodes hit-file bytes into `(triangle index or -1, t)` pairs.
pub fn decode_hits(bytes: &[u8], path: &Path) -> Result<Vec<(i32, f32)>, RayFileError> {
    if !bytes.len().is_multiple_of(HIT_BYTES) {
        return Err(RayFileError::BadSize {
            path: path.to_path_buf(),
            size: bytes.len(),
            record: HIT_BYTES,
            what: "hit",
        });
    }
    Ok(bytes
        .chunks_exact(HIT_BYTES)
        .map(|c| (i32::from_le_bytes([c[0], c[1], c[2], c[3]]), f32_at(c, 4)))
        .collect())
}

/// Writes a hit file.
pub fn write_hits(path: &Path, hits: &[Hit]) -> Result<(), RayFileError> {
    std::fs::write(path, encode_hits(hits)).map_err(io_err(path))
}

/// Reads a hit file.
pub fn read_hits(path: &Path) -> Result<Vec<(i32, f32)>, RayFileError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    decode_hits(&bytes, path)
}

/// Loads the triangle positions of an OBJ file for benchmarks and tests: every model's faces,
/// triangulated, in the file's own order, nothing skipped (degenerate triangles stay in the list;
/// the BVH never hits them). Materials, normals and texture coordinates are ignored; the scene
/// loader is the renderer's real OBJ reader.
pub fn read_obj_triangles(path: &Path) -> Result<Vec<[glam::Vec3; 3]>, RayFileError> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(path, &opts).map_err(|e| RayFileError::Obj {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut tris = Vec::new();
    for m in &models {
        let pos = &m.mesh.positions;
        let vertex = |i: u32| -> Result<glam::Vec3, RayFileError> {
            let i = i as usize * 3;
            match pos.get(i..i + 3) {
                Some(p) => Ok(glam::Vec3::new(p[0], p[1], p[2])),
                None => Err(RayFileError::Obj {
                    path: path.to_path_buf(),
                    message: format!("model `{}`: vertex index {} out of range", m.name, i / 3),
                }),
            }
        };
        for f in m.mesh.indices.chunks_exact(3) {
            tris.push([vertex(f[0])?, vertex(f[1])?, vertex(f[2])?]);
        }
    }
    Ok(tris)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn rays_round_trip_bit_exactly() {
        let rays = vec![
            Ray::new(
                Vec3::new(1.0, -2.0, 3.5),
                Vec3::new(0.0, -0.0, 1e-30),
                0.0,
                f32::INFINITY,
            ),
            Ray::new(Vec3::splat(f32::NAN), Vec3::ONE, -1.0, 7.0),
        ];
        let bytes = encode_rays(&rays);
        assert_eq!(bytes.len(), 64);
        // origin.x = 1.0 little-endian first.
        assert_eq!(&bytes[0..4], &1.0f32.to_le_bytes());
        let back = decode_rays(&bytes, Path::new("x")).unwrap();
        assert_eq!(
            bytemuck::cast_slice::<Ray, u32>(&rays),
            bytemuck::cast_slice::<Ray, u32>(&back)
        );
    }

    #[test]
    fn bad_sizes_and_missing_files_are_errors_naming_the_file() {
        let e = decode_rays(&[0u8; 33], Path::new("rays.bin")).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("rays.bin") && msg.contains("33") && msg.contains("32"),
            "{msg}"
        );
        let e = decode_hits(&[0u8; 9], Path::new("hits.bin")).unwrap_err();
        assert!(e.to_string().contains("hits.bin"));
        let e = read_rays(Path::new("/nonexistent/rays.bin")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/rays.bin"));
    }

    #[test]
    fn hits_encode_misses_as_minus_one() {
        let hits = [
            Hit::MISS,
            Hit {
                prim: 7,
                t: 2.5,
                u: 0.1,
                v: 0.2,
            },
        ];
        let back = decode_hits(&encode_hits(&hits), Path::new("h")).unwrap();
        assert_eq!(back[0].0, -1);
        assert_eq!(back[0].1, f32::INFINITY);
        assert_eq!(back[1], (7, 2.5));
    }
}
