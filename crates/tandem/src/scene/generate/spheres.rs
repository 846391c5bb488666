//! Spheres under an environment map: five spheres of radius 1 in a row — diffuse, glossy
//! (Blinn–Phong), mirror, rough gold (GGX conductor) and glass (index 1.5) — and twelve small
//! spheres of random materials around them (`seed`), on a checkered ground of 2 m tiles.
//! Spheres carry smooth shading normals (48 × 24 segments); metres, `+y` up.
//!
//! [`sky_map`] makes the latitude–longitude map the shipped scene (`scenes/spheres-map.toml`)
//! lights it with: a sky that brightens from a blue zenith to a pale horizon, a warm sun-like
//! disk of 4° radius at [`SUN_ELEVATION_DEGREES`] and [`SUN_AZIMUTH_DEGREES`], and a dim brown
//! ground below the horizon. It is written by `tandem generate sky-map` and, being computed
//! by this code, carries no third-party licence: it is part of Tandem, under the repository's
//! licence (MIT OR Apache-2.0).

use glam::Vec3;

use super::{diffuse, surface, tri_facing, GeneratedModel, MeshBuilder, Rng};
use crate::scene::material::SurfaceModel;

/// Elevation of the map's sun above the horizon, degrees.
pub const SUN_ELEVATION_DEGREES: f32 = 30.0;
/// Azimuth of the map's sun, degrees about `+y` from `−z` towards `+x` (the map's `u` =
/// ½ + azimuth / 360°).
pub const SUN_AZIMUTH_DEGREES: f32 = 60.0;
/// Angular radius of the sun disk, degrees.
pub const SUN_RADIUS_DEGREES: f32 = 4.0;
/// Radiance of the sun disk (linear RGB).
pub const SUN_RADIANCE: [f32; 3] = [600.0, 540.0, 450.0];

/// The direction of the map's texel centre `(i, j)` of a `width × height` map, in the layout of
/// `docs/scene-format.md`: the top row looks along `+y`, `u = ½ + atan2(x, −z) / 2π`.
fn texel_direction(i: usize, j: usize, width: usize, height: usize) -> Vec3 {
    let theta = std::f32::consts::PI * (j as f32 + 0.5) / height as f32;
    let phi = std::f32::consts::TAU * ((i as f32 + 0.5) / width as f32 - 0.5);
    Vec3::new(
        theta.sin() * phi.sin(),
        theta.cos(),
        -theta.sin() * phi.cos(),
    )
}

/// The direction towards the map's sun.
pub fn sun_direction() -> Vec3 {
    let (e, a) = (
        SUN_ELEVATION_DEGREES.to_radians(),
        SUN_AZIMUTH_DEGREES.to_radians(),
    );
    Vec3::new(e.cos() * a.sin(), e.sin(), -e.cos() * a.cos())
}

/// The sky map, `width × height` texels of linear RGB radiance, rows from the top (see the
/// module documentation).
pub fn sky_map(width: usize, height: usize) -> Vec<Vec3> {
    let sun = sun_direction();
    let cos_sun = SUN_RADIUS_DEGREES.to_radians().cos();
    let mut out = Vec::with_capacity(width * height);
    for j in 0..height {
        for i in 0..width {
            let d = texel_direction(i, j, width, height);
            let radiance = if d.dot(sun) >= cos_sun {
                Vec3::from_array(SUN_RADIANCE)
            } else if d.y >= 0.0 {
                let zenith = Vec3::new(0.15, 0.3, 0.75);
                let horizon = Vec3::new(0.85, 0.88, 0.95);
                let glow = 0.6 * d.dot(sun).max(0.0).powi(8);
                horizon.lerp(zenith, d.y.sqrt()) + Vec3::new(1.0, 0.8, 0.5) * glow
            } else {
                Vec3::new(0.12, 0.1, 0.08)
            };
            out.push(radiance);
        }
    }
    out
}

/// A UV sphere with smooth normals, 48 × 24 segments.
fn sphere(mb: &mut MeshBuilder, centre: Vec3, radius: f32, m: u32) {
    const LON: usize = 48;
    const LAT: usize = 24;
    let dir = |k: usize, j: usize| {
        let theta = std::f32::consts::PI * k as f32 / LAT as f32;
        let phi = std::f32::consts::TAU * j as f32 / LON as f32;
        Vec3::new(
            theta.sin() * phi.cos(),
            theta.cos(),
            theta.sin() * phi.sin(),
        )
    };
    let tri = |mb: &mut MeshBuilder, n: [Vec3; 3]| {
        let p = n.map(|v| centre + v * radius);
        let g = (p[1] - p[0]).cross(p[2] - p[0]);
        let out = (n[0] + n[1] + n[2]).normalize();
        if g.dot(out) >= 0.0 {
            mb.tri_n(p, n, m);
        } else {
            mb.tri_n([p[0], p[2], p[1]], [n[0], n[2], n[1]], m);
        }
    };
    for k in 0..LAT {
        for j in 0..LON {
            let (a, b) = (dir(k, j), dir(k, j + 1));
            let (c, d) = (dir(k + 1, j), dir(k + 1, j + 1));
            // At the poles one of each pair coincides: one triangle there, two elsewhere.
            if k > 0 {
                tri(mb, [a, b, d]);
            }
            if k + 1 < LAT {
                tri(mb, [a, d, c]);
            }
        }
    }
}

/// Builds the scene (see the module documentation).
pub fn generate(seed: u64) -> GeneratedModel {
    let mut mb = MeshBuilder::new(true);
    const TILE: f32 = 2.0;
    const TILES: i32 = 10;
    for i in -TILES..TILES {
        for j in -TILES..TILES {
            let (x0, z0) = (i as f32 * TILE, j as f32 * TILE);
            let m = ((i + j).rem_euclid(2)) as u32;
            let q = [
                Vec3::new(x0, 0.0, z0),
                Vec3::new(x0 + TILE, 0.0, z0),
                Vec3::new(x0 + TILE, 0.0, z0 + TILE),
                Vec3::new(x0, 0.0, z0 + TILE),
            ];
            tri_facing(&mut mb, [q[0], q[1], q[2]], Vec3::Y, m);
            tri_facing(&mut mb, [q[0], q[2], q[3]], Vec3::Y, m);
        }
    }
    for k in 0..5 {
        sphere(
            &mut mb,
            Vec3::new(-5.0 + 2.5 * k as f32, 1.0, 0.0),
            1.0,
            2 + k,
        );
    }
    let mut rng = Rng::new(seed);
    let mut placed: Vec<(Vec3, f32)> = (0..5)
        .map(|k| (Vec3::new(-5.0 + 2.5 * k as f32, 1.0, 0.0), 1.0))
        .collect();
    let mut small = 0;
    let mut tries = 0;
    while small < 12 && tries < 10_000 {
        tries += 1;
        let r = rng.range(0.3, 0.5);
        let c = Vec3::new(rng.range(-7.0, 7.0), r, rng.range(-4.0, 4.0));
        let m = 2 + rng.int(0, 4);
        if placed.iter().any(|(p, q)| (*p - c).length() < r + q + 0.1) {
            continue;
        }
        placed.push((c, r));
        sphere(&mut mb, c, r, m);
        small += 1;
    }
    let materials = vec![
        diffuse("tile_light", [0.7, 0.7, 0.68]),
        diffuse("tile_dark", [0.15, 0.15, 0.16]),
        diffuse("diffuse", [0.75, 0.75, 0.75]),
        surface(
            "glossy",
            SurfaceModel::Glossy {
                diffuse: Vec3::new(0.6, 0.08, 0.05),
                specular: Vec3::splat(0.2),
                exponent: 200.0,
            },
        ),
        surface(
            "mirror",
            SurfaceModel::Mirror {
                reflectance: Vec3::splat(0.95),
            },
        ),
        surface(
            "gold",
            SurfaceModel::RoughConductor {
                reflectance: Vec3::new(1.0, 0.78, 0.34),
                roughness: 0.15,
            },
        ),
        surface("glass", SurfaceModel::Glass { ior: 1.5 }),
    ];
    GeneratedModel {
        mesh: mb.mesh,
        materials,
        view: (Vec3::new(0.0, 2.6, 10.0), Vec3::new(0.0, 0.8, 0.0)),
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::worst_triangle_shape;
    use super::super::{generate as run, mesh_hash, GeneratorParams};
    use super::*;

    #[test]
    fn spheres_are_deterministic_smooth_and_outward() {
        let a = run(&GeneratorParams::Spheres { seed: 1 }).unwrap();
        assert_eq!(mesh_hash(&a), mesh_hash(&generate(1)));
        assert_ne!(mesh_hash(&a), mesh_hash(&generate(2)));
        assert!(worst_triangle_shape(&a.mesh) > 1e-3);
        assert_eq!(a.mesh.normals.len(), a.mesh.len());
        // Shading normals agree with the geometric ones (outward) and are unit length.
        for (i, n) in a.mesh.normals.iter().enumerate() {
            let g = a.mesh.geometric_normal(i);
            for v in n {
                assert!((v.length() - 1.0).abs() < 1e-4);
                assert!(v.dot(g) > 0.5, "triangle {i}");
            }
        }
        // 17 spheres of 48 × 23 × 2 triangles, and 400 ground tiles.
        assert_eq!(a.mesh.len(), 17 * 48 * 46 + 800);
    }

    #[test]
    fn the_map_has_its_sun_where_the_layout_says() {
        let (w, h) = (128, 64);
        let map = sky_map(w, h);
        assert_eq!(map.len(), w * h);
        assert!(map
            .iter()
            .all(|t| t.is_finite() && t.cmpge(Vec3::ZERO).all()));
        let brightest = (0..map.len())
            .max_by(|&a, &b| map[a].x.total_cmp(&map[b].x))
            .unwrap();
        let d = texel_direction(brightest % w, brightest / w, w, h);
        assert!(d.dot(sun_direction()) > SUN_RADIUS_DEGREES.to_radians().cos());
        // u = ½ + atan2(x, −z) / 2π, the environment map's convention.
        let u = 0.5 + d.x.atan2(-d.z) / std::f32::consts::TAU;
        assert!((u - (brightest % w) as f32 / w as f32).abs() < 2.0 / w as f32);
        // The top row is the zenith: blue; the bottom row is the ground.
        assert!(map[0].z > map[0].x);
        assert!(map[(h - 1) * w].x < 0.2);
    }
}
