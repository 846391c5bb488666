//! The walled city: a square grid of blocks, each of 3 × 3 lots with one building per lot,
//! streets between the blocks, a ring street inside a wall with merlons and round towers with
//! conical roofs, on a grass plain. Metres, `+y` up.
//!
//! Parameters:
//!
//! - `triangles`: the triangle count to approach, [`MIN_TRIANGLES`]..=[`MAX_TRIANGLES`]. The
//!   number of blocks per side is `round(√(triangles / 5100))` (at least 1); then the spacing of
//!   the windows (the one continuous parameter) is chosen by bisection so that the count comes
//!   closest to `triangles`. Windows are most of the triangles (10 each), so the count lands
//!   within a few windows of the target: within 0.1 % from 10⁵ triangles up, within 1 % at 10⁴
//!   (tested).
//! - `seed`: the layout (each building's footprint, floors, roof kind and colour).
//!
//! Each building is a box (walls; no floor), with either a flat roof and a parapet, a gable
//! roof (ridge along the longer side) or a hip roof, and windows: shallow boxes (no back face)
//! standing 12 cm out of the walls, in rows (one per floor) and columns at the window spacing.
//! Materials: Lambertian plaster (five colours), terracotta and slate roofs, stone for the wall
//! and towers, grass, asphalt and pavement; the windows are glossy (Blinn–Phong, a dark base
//! with a sharp lobe).

use glam::Vec3;

use super::{
    diffuse, quad_facing, ring, surface, tri_facing, GenerateError, GeneratedModel, MeshBuilder,
    Rng, SKIP_NEG_X, SKIP_NEG_Y, SKIP_NEG_Z, SKIP_POS_X, SKIP_POS_Y, SKIP_POS_Z,
};
use crate::scene::material::SurfaceModel;

/// The smallest `triangles` accepted.
pub const MIN_TRIANGLES: u64 = 10_000;
/// The largest `triangles` accepted (about 8 GB of mesh).
pub const MAX_TRIANGLES: u64 = 200_000_000;

/// Side of a lot, metres; a block is 3 × 3 lots.
const LOT: f32 = 14.0;
/// Width of a street.
const STREET: f32 = 8.0;
/// Distance between the corners of neighbouring blocks.
const PITCH: f32 = 3.0 * LOT + STREET;
/// Height of a storey.
const FLOOR: f32 = 3.2;
/// Height of the pavement of a block above the street.
const KERB: f32 = 0.15;
/// Triangles per block at the nominal window spacing, to pick the number of blocks.
const PER_BLOCK: f64 = 5100.0;
/// Window spacing bounds, metres.
const SPACING: (f32, f32) = (0.35, 40.0);
/// How far windows stand out of the wall.
const WINDOW_DEPTH: f32 = 0.12;
/// Triangles per window (a box without its back face).
const WINDOW_TRIANGLES: u64 = 10;
/// The wall: thickness, height, and the gap between the ring street and the wall.
const WALL: (f32, f32, f32) = (3.0, 9.0, 6.0);
/// Towers: radius, height of the cylinder, height of the cone, sides, greatest spacing.
const TOWER: (f32, f32, f32, usize, f32) = (4.5, 14.0, 7.0, 12, 60.0);

// Material indices.
const GRASS: u32 = 0;
const ASPHALT: u32 = 1;
const PAVEMENT: u32 = 2;
const PLASTER: u32 = 3; // five: 3..=7
const TERRACOTTA: u32 = 8;
const SLATE: u32 = 9;
const WINDOW: u32 = 10;
const STONE: u32 = 11;

#[derive(Clone, Copy, Debug)]
enum Roof {
    Flat,
    Gable,
    Hip,
}

/// One building: footprint `lo..hi` in x and z, storeys, roof, plaster colour.
#[derive(Clone, Copy, Debug)]
struct Building {
    x: (f32, f32),
    z: (f32, f32),
    floors: u32,
    roof: Roof,
    plaster: u32,
    roof_material: u32,
}

/// The layout, independent of the window spacing.
struct Layout {
    blocks: u32,
    buildings: Vec<Building>,
    /// The inner edge of the wall: the city spans `inner.0..inner.1` in x and in z.
    inner: (f32, f32),
}

fn layout(blocks: u32, seed: u64) -> Layout {
    let mut rng = Rng::new(seed);
    let mut buildings = Vec::with_capacity((blocks * blocks * 9) as usize);
    let extent = blocks as f32 * PITCH - STREET;
    let centre = extent * 0.5;
    for bi in 0..blocks {
        for bj in 0..blocks {
            for li in 0..3 {
                for lj in 0..3 {
                    let lx = bi as f32 * PITCH + li as f32 * LOT;
                    let lz = bj as f32 * PITCH + lj as f32 * LOT;
                    let w = rng.range(9.0, 13.0);
                    let d = rng.range(9.0, 13.0);
                    let cx = lx + LOT * 0.5 + rng.range(-0.4, 0.4);
                    let cz = lz + LOT * 0.5 + rng.range(-0.4, 0.4);
                    // Taller towards the centre of the city.
                    let r =
                        ((cx - centre).abs().max((cz - centre).abs()) / centre.max(1.0)).min(1.0);
                    let floors = 2 + rng.int(0, 3) + (3.0 * (1.0 - r)).round() as u32;
                    let roof = match rng.int(0, 3) {
                        0 => Roof::Flat,
                        1 | 2 => Roof::Gable,
                        _ => Roof::Hip,
                    };
                    let plaster = PLASTER + rng.int(0, 4);
                    let roof_material = if rng.unit() < 0.7 { TERRACOTTA } else { SLATE };
                    buildings.push(Building {
                        x: (cx - w * 0.5, cx + w * 0.5),
                        z: (cz - d * 0.5, cz + d * 0.5),
                        floors,
                        roof,
                        plaster,
                        roof_material,
                    });
                }
            }
        }
    }
    Layout {
        blocks,
        buildings,
        inner: (-STREET - WALL.2, extent + STREET + WALL.2),
    }
}

/// Window columns on a facade `width` wide at spacing `s`.
fn columns(width: f32, s: f32) -> u32 {
    ((width - 1.0) / s).floor().max(0.0) as u32
}

fn windows(b: &Building, s: f32) -> u64 {
    let per_floor = 2 * (columns(b.x.1 - b.x.0, s) + columns(b.z.1 - b.z.0, s));
    u64::from(per_floor) * u64::from(b.floors)
}

/// Emits a building with windows at spacing `s` (none for `s` = ∞).
fn building(mb: &mut MeshBuilder, b: &Building, s: f32) {
    let (x0, x1, z0, z1) = (b.x.0, b.x.1, b.z.0, b.z.1);
    let base = KERB;
    let top = base + b.floors as f32 * FLOOR;
    let pitched = !matches!(b.roof, Roof::Flat);
    let skip = SKIP_NEG_Y | if pitched { SKIP_POS_Y } else { 0 };
    mb.cuboid(
        Vec3::new(x0, base, z0),
        Vec3::new(x1, top, z1),
        skip,
        b.plaster,
    );
    let (w, d) = (x1 - x0, z1 - z0);
    let (cx, cz) = ((x0 + x1) * 0.5, (z0 + z1) * 0.5);
    match b.roof {
        Roof::Flat => {
            let (t, h) = (0.3, 0.8);
            let (y0, y1) = (top, top + h);
            mb.cuboid(
                Vec3::new(x0, y0, z0),
                Vec3::new(x1, y1, z0 + t),
                SKIP_NEG_Y,
                b.plaster,
            );
            mb.cuboid(
                Vec3::new(x0, y0, z1 - t),
                Vec3::new(x1, y1, z1),
                SKIP_NEG_Y,
                b.plaster,
            );
            mb.cuboid(
                Vec3::new(x0, y0, z0 + t),
                Vec3::new(x0 + t, y1, z1 - t),
                SKIP_NEG_Y,
                b.plaster,
            );
            mb.cuboid(
                Vec3::new(x1 - t, y0, z0 + t),
                Vec3::new(x1, y1, z1 - t),
                SKIP_NEG_Y,
                b.plaster,
            );
        }
        Roof::Gable => {
            let m = b.roof_material;
            if w >= d {
                let ridge = top + 0.45 * d;
                let (r0, r1) = (Vec3::new(x0, ridge, cz), Vec3::new(x1, ridge, cz));
                let (a, bb) = (Vec3::new(x0, top, z0), Vec3::new(x1, top, z0));
                let (c, dd) = (Vec3::new(x0, top, z1), Vec3::new(x1, top, z1));
                quad_facing(mb, [a, bb, r1, r0], Vec3::new(0.0, 1.0, -1.0), m);
                quad_facing(mb, [c, dd, r1, r0], Vec3::new(0.0, 1.0, 1.0), m);
                tri_facing(mb, [a, c, r0], Vec3::NEG_X, b.plaster);
                tri_facing(mb, [bb, dd, r1], Vec3::X, b.plaster);
            } else {
                let ridge = top + 0.45 * w;
                let (r0, r1) = (Vec3::new(cx, ridge, z0), Vec3::new(cx, ridge, z1));
                let (a, bb) = (Vec3::new(x0, top, z0), Vec3::new(x0, top, z1));
                let (c, dd) = (Vec3::new(x1, top, z0), Vec3::new(x1, top, z1));
                quad_facing(mb, [a, bb, r1, r0], Vec3::new(-1.0, 1.0, 0.0), m);
                quad_facing(mb, [c, dd, r1, r0], Vec3::new(1.0, 1.0, 0.0), m);
                tri_facing(mb, [a, c, r0], Vec3::NEG_Z, b.plaster);
                tri_facing(mb, [bb, dd, r1], Vec3::Z, b.plaster);
            }
        }
        Roof::Hip => {
            let apex = Vec3::new(cx, top + 0.4 * w.min(d), cz);
            let c = [
                Vec3::new(x0, top, z0),
                Vec3::new(x1, top, z0),
                Vec3::new(x1, top, z1),
                Vec3::new(x0, top, z1),
            ];
            for i in 0..4 {
                let (p, q) = (c[i], c[(i + 1) % 4]);
                let out = ((p + q) * 0.5 - Vec3::new(cx, top, cz)).normalize_or_zero() + Vec3::Y;
                tri_facing(mb, [p, q, apex], out, b.roof_material);
            }
        }
    }
    if !s.is_finite() {
        return;
    }
    let ww = (0.55 * s).min(1.1);
    let wh = 1.5;
    let sill = 0.9;
    for f in 0..b.floors {
        let y0 = base + f as f32 * FLOOR + sill;
        let y1 = y0 + wh;
        // Facades along x (at z0 and z1), then along z (at x0 and x1).
        let n = columns(w, s);
        let first = x0 + (w - n as f32 * s) * 0.5 + s * 0.5;
        for i in 0..n {
            let xc = first + i as f32 * s;
            let (a, bx) = (xc - ww * 0.5, xc + ww * 0.5);
            mb.cuboid(
                Vec3::new(a, y0, z0 - WINDOW_DEPTH),
                Vec3::new(bx, y1, z0),
                SKIP_POS_Z,
                WINDOW,
            );
            mb.cuboid(
                Vec3::new(a, y0, z1),
                Vec3::new(bx, y1, z1 + WINDOW_DEPTH),
                SKIP_NEG_Z,
                WINDOW,
            );
        }
        let n = columns(d, s);
        let first = z0 + (d - n as f32 * s) * 0.5 + s * 0.5;
        for i in 0..n {
            let zc = first + i as f32 * s;
            let (a, bz) = (zc - ww * 0.5, zc + ww * 0.5);
            mb.cuboid(
                Vec3::new(x0 - WINDOW_DEPTH, y0, a),
                Vec3::new(x0, y1, bz),
                SKIP_POS_X,
                WINDOW,
            );
            mb.cuboid(
                Vec3::new(x1, y0, a),
                Vec3::new(x1 + WINDOW_DEPTH, y1, bz),
                SKIP_NEG_X,
                WINDOW,
            );
        }
    }
}

/// Ground, streets, pavements, the wall and its towers: everything but the buildings.
fn town(mb: &mut MeshBuilder, l: &Layout) {
    let (e0, e1) = l.inner;
    let far = 4.0 * (e1 - e0).max(100.0);
    let quad_up = |mb: &mut MeshBuilder, a: f32, b: f32, y: f32, m: u32| {
        mb.quad(
            Vec3::new(a, y, a),
            Vec3::new(a, y, b),
            Vec3::new(b, y, b),
            Vec3::new(b, y, a),
            m,
        );
    };
    quad_up(mb, e0 - far, e1 + far, 0.0, GRASS);
    quad_up(mb, e0, e1, 0.01, ASPHALT);
    for bi in 0..l.blocks {
        for bj in 0..l.blocks {
            let (x, z) = (bi as f32 * PITCH, bj as f32 * PITCH);
            mb.cuboid(
                Vec3::new(x, 0.0, z),
                Vec3::new(x + 3.0 * LOT, KERB, z + 3.0 * LOT),
                SKIP_NEG_Y,
                PAVEMENT,
            );
        }
    }
    let (t, h, _) = WALL;
    let (o0, o1) = (e0 - t, e1 + t);
    // The wall: the sides along x run the full length, the sides along z fit between them.
    mb.cuboid(
        Vec3::new(o0, 0.0, o0),
        Vec3::new(o1, h, e0),
        SKIP_NEG_Y,
        STONE,
    );
    mb.cuboid(
        Vec3::new(o0, 0.0, e1),
        Vec3::new(o1, h, o1),
        SKIP_NEG_Y,
        STONE,
    );
    mb.cuboid(
        Vec3::new(o0, 0.0, e0),
        Vec3::new(e0, h, e1),
        SKIP_NEG_Y,
        STONE,
    );
    mb.cuboid(
        Vec3::new(e1, 0.0, e0),
        Vec3::new(o1, h, e1),
        SKIP_NEG_Y,
        STONE,
    );
    // Merlons along the outer edge of the wall's top.
    let side = o1 - o0;
    let merlons = (side / 2.5).floor() as u32;
    let step = side / merlons.max(1) as f32;
    let (mt, mh, ml) = (0.9, 1.0, 1.2);
    for k in 0..merlons {
        let a = o0 + k as f32 * step + (step - ml) * 0.5;
        let b = a + ml;
        let (y0, y1) = (h, h + mh);
        mb.cuboid(
            Vec3::new(a, y0, o0),
            Vec3::new(b, y1, o0 + mt),
            SKIP_NEG_Y,
            STONE,
        );
        mb.cuboid(
            Vec3::new(a, y0, o1 - mt),
            Vec3::new(b, y1, o1),
            SKIP_NEG_Y,
            STONE,
        );
        mb.cuboid(
            Vec3::new(o0, y0, a),
            Vec3::new(o0 + mt, y1, b),
            SKIP_NEG_Y,
            STONE,
        );
        mb.cuboid(
            Vec3::new(o1 - mt, y0, a),
            Vec3::new(o1, y1, b),
            SKIP_NEG_Y,
            STONE,
        );
    }
    // Towers on the wall's centre line: at the corners and evenly between them.
    let (radius, body, cone, sides, spacing) = TOWER;
    let (c0, c1) = (e0 - t * 0.5, e1 + t * 0.5);
    let segments = ((c1 - c0) / spacing).ceil().max(1.0) as u32;
    let mut tower = |x: f32, z: f32| {
        let r = ring(x, z, radius, sides, 0.1);
        mb.prism(&r, 0.0, body, false, STONE);
        mb.cone(&r, body, Vec3::new(x, body + cone, z), SLATE);
    };
    for k in 0..segments {
        let a = c0 + (c1 - c0) * k as f32 / segments as f32;
        let b = c1 - (c1 - c0) * k as f32 / segments as f32;
        tower(a, c0); // along the −z side, from the −x corner
        tower(c1, a); // along the +x side
        tower(b, c1); // along the +z side, from the +x corner
        tower(c0, b); // along the −x side
    }
}

/// The materials, by the indices above.
fn materials() -> Vec<crate::scene::Material> {
    vec![
        diffuse("grass", [0.12, 0.2, 0.06]),
        diffuse("asphalt", [0.08, 0.08, 0.08]),
        diffuse("pavement", [0.35, 0.33, 0.3]),
        diffuse("plaster_ochre", [0.75, 0.62, 0.42]),
        diffuse("plaster_white", [0.8, 0.78, 0.74]),
        diffuse("plaster_terracotta", [0.7, 0.45, 0.32]),
        diffuse("plaster_rose", [0.72, 0.58, 0.56]),
        diffuse("plaster_grey", [0.6, 0.62, 0.6]),
        diffuse("roof_terracotta", [0.5, 0.2, 0.1]),
        diffuse("roof_slate", [0.12, 0.13, 0.15]),
        surface(
            "window",
            SurfaceModel::Glossy {
                diffuse: Vec3::splat(0.03),
                specular: Vec3::splat(0.3),
                exponent: 300.0,
            },
        ),
        diffuse("stone", [0.5, 0.46, 0.4]),
    ]
}

/// The number of triangles of `layout` with windows at spacing `s`, without building them.
fn count(l: &Layout, fixed: u64, s: f32) -> u64 {
    fixed + WINDOW_TRIANGLES * l.buildings.iter().map(|b| windows(b, s)).sum::<u64>()
}

/// The window spacing whose triangle count comes closest to `target`.
fn spacing_for(l: &Layout, fixed: u64, target: u64) -> f32 {
    let (mut lo, mut hi) = SPACING;
    if count(l, fixed, hi) >= target {
        return hi;
    }
    if count(l, fixed, lo) <= target {
        return lo;
    }
    // count(lo) > target ≥ count(hi); the count falls as the spacing grows.
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if count(l, fixed, mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (a, b) = (count(l, fixed, lo), count(l, fixed, hi));
    if a.abs_diff(target) < b.abs_diff(target) {
        lo
    } else {
        hi
    }
}

/// Builds the city (see the module documentation).
pub fn generate(triangles: u64, seed: u64) -> Result<GeneratedModel, GenerateError> {
    if !(MIN_TRIANGLES..=MAX_TRIANGLES).contains(&triangles) {
        return Err(GenerateError {
            generator: "city",
            key: "triangles",
            value: triangles.to_string(),
            expected: format!("must be in {MIN_TRIANGLES}..={MAX_TRIANGLES}"),
        });
    }
    let blocks = ((triangles as f64 / PER_BLOCK).sqrt().round() as u32).max(1);
    let l = layout(blocks, seed);
    let mut counter = MeshBuilder::counter();
    town(&mut counter, &l);
    for b in &l.buildings {
        building(&mut counter, b, f32::INFINITY);
    }
    let fixed = counter.count();
    let s = spacing_for(&l, fixed, triangles);
    let mut mb = MeshBuilder::new(false);
    mb.reserve(count(&l, fixed, s) as usize);
    town(&mut mb, &l);
    for b in &l.buildings {
        building(&mut mb, b, s);
    }
    let (e0, e1) = l.inner;
    let c = (e0 + e1) * 0.5;
    let size = e1 - e0;
    let centre = Vec3::new(c, 0.0, c);
    Ok(GeneratedModel {
        mesh: mb.mesh,
        materials: materials(),
        view: (centre + Vec3::new(-0.55, 0.42, 0.75) * size, centre),
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::worst_triangle_shape;
    use super::super::{generate as run, mesh_hash, GeneratorParams};
    use super::*;

    fn city(triangles: u64, seed: u64) -> GeneratedModel {
        run(&GeneratorParams::City { triangles, seed }).unwrap()
    }

    #[test]
    fn the_count_is_close_to_the_parameter() {
        for (n, tolerance) in [(10_000u64, 0.01), (30_000, 0.003), (100_000, 0.001)] {
            let got = city(n, 1).mesh.len() as f64;
            let err = (got / n as f64 - 1.0).abs();
            assert!(err < tolerance, "{n}: {got} triangles ({err:.4})");
        }
        // Larger sizes through the same counting the generator sizes itself with (building
        // 10⁷ triangles is a benchmark, not a test); the count is the generated length, as
        // the sizes above check.
        for n in [1_000_000u64, 3_000_000, 10_000_000] {
            let blocks = ((n as f64 / PER_BLOCK).sqrt().round() as u32).max(1);
            let l = layout(blocks, 1);
            let mut counter = MeshBuilder::counter();
            town(&mut counter, &l);
            for b in &l.buildings {
                building(&mut counter, b, f32::INFINITY);
            }
            let fixed = counter.count();
            let s = spacing_for(&l, fixed, n);
            let got = count(&l, fixed, s) as f64;
            assert!((got / n as f64 - 1.0).abs() < 1e-4, "{n}: {got}");
            assert!((1.5..5.0).contains(&s), "{n}: window spacing {s}");
        }
        let small = city(20_000, 4);
        let l = layout(2, 4);
        let mut counter = MeshBuilder::counter();
        town(&mut counter, &l);
        for b in &l.buildings {
            building(&mut counter, b, f32::INFINITY);
        }
        let fixed = counter.count();
        let s = spacing_for(&l, fixed, 20_000);
        assert_eq!(small.mesh.len() as u64, count(&l, fixed, s));
    }

    #[test]
    fn the_same_parameters_give_the_same_mesh() {
        let a = city(15_000, 7);
        let b = city(15_000, 7);
        assert_eq!(mesh_hash(&a), mesh_hash(&b));
        assert_ne!(mesh_hash(&a), mesh_hash(&city(15_000, 8)));
        assert_ne!(mesh_hash(&a), mesh_hash(&city(16_000, 7)));
    }

    #[test]
    fn no_triangle_is_degenerate_and_materials_are_in_range() {
        let c = city(40_000, 2);
        let worst = worst_triangle_shape(&c.mesh);
        assert!(worst > 1e-3, "worst area / edge² = {worst}");
        assert!(c.mesh.positions.iter().flatten().all(|p| p.is_finite()));
        assert!(c
            .mesh
            .material
            .iter()
            .all(|&m| (m as usize) < c.materials.len()));
        // Every material is used.
        for m in 0..c.materials.len() as u32 {
            assert!(
                c.mesh.material.contains(&m),
                "{} unused",
                c.materials[m as usize].name
            );
        }
    }

    #[test]
    fn out_of_range_sizes_are_errors() {
        for n in [0, MIN_TRIANGLES - 1, MAX_TRIANGLES + 1] {
            let e = generate(n, 1).unwrap_err();
            assert_eq!(e.key, "triangles");
            assert!(e.to_string().contains("city"), "{e}");
        }
    }
}
