//! The courtyard (atrium) with an open roof, after Sponza's plan: a closed two-storey building
//! around a rectangular yard. The ground floor has arcades (columns with plinths and capitals,
//! semicircular arches) on all four sides of the yard, the first floor a gallery (a floor slab
//! with a balustrade and a colonnade carrying a beam), and the roof over the galleries has one
//! opening: the rectangle over the yard. A fountain stands in the middle of the yard. Metres,
//! `+y` up.
//!
//! Parameters: `arches`, the arches along each short side of the yard
//! ([`MIN_ARCHES`]..=[`MAX_ARCHES`], 4 m bays); the long sides get `round(1.6 × arches)`. The
//! galleries are 4 m deep, the building 11 m high; [`Courtyard`] gives the dimensions.
//!
//! **The envelope is closed except for the opening.** Floor, four outer walls and the roof
//! frame around the opening are one surface of 18 triangles whose edges are all shared, vertex
//! for vertex (no T-junctions), so with a watertight triangle test no ray from inside can leave
//! except through the opening (tested with rays aimed at every edge and corner). A portal over
//! the opening ([`Courtyard::portal`]) therefore sees all the light that enters. Everything
//! else (arcades, galleries, fountain) stands inside the envelope.
//!
//! Materials: Lambertian plaster walls, stone (columns, arches, beams), wood (the underside of
//! the roof), a glossy marble floor (Blinn–Phong) and a mirror-like water surface in the
//! fountain.

use glam::Vec3;

use super::{
    diffuse, quad_facing, ring, surface, tri_facing, GenerateError, GeneratedModel, MeshBuilder,
    SKIP_NEG_Y, SKIP_POS_Y,
};
use crate::scene::material::SurfaceModel;

/// The fewest arches per short side.
pub const MIN_ARCHES: u32 = 2;
/// The most arches per short side.
pub const MAX_ARCHES: u32 = 64;
/// Width of a bay (column centre to column centre).
const BAY: f32 = 4.0;
/// Depth of the galleries (outer wall to the arcade's centre line).
const GALLERY: f32 = 4.0;
/// Height of the roof.
const HEIGHT: f32 = 11.0;
/// Height of the arches' springing line.
const SPRING: f32 = 3.8;
/// Half the width of a capital (and plinth).
const CAPITAL: f32 = 0.45;
/// Thickness of the arches across the arcade.
const ARCH_DEPTH: f32 = 0.6;
/// Arch segments per quarter circle.
const QUARTER: usize = 8;
/// Sides of a column.
const COLUMN_SIDES: usize = 16;

const MARBLE: u32 = 0;
const PLASTER: u32 = 1;
const WOOD: u32 = 2;
const STONE: u32 = 3;
const WATER: u32 = 4;

/// The dimensions of a courtyard of a given number of arches.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Courtyard {
    /// Outer size of the building along x, metres (it spans `0..size_x`).
    pub size_x: f32,
    /// Outer size along z (`0..size_z`).
    pub size_z: f32,
    /// Height of the roof (the opening's plane), metres.
    pub height: f32,
    /// The opening, `(x0, x1, z0, z1)`: the rectangle over the yard, in the plane
    /// `y = height`.
    pub opening: (f32, f32, f32, f32),
}

impl Courtyard {
    /// The dimensions for `arches` per short side (see the module documentation).
    pub fn new(arches: u32) -> Courtyard {
        let yard_x = arches as f32 * BAY;
        let yard_z = (1.6 * arches as f32).round() * BAY;
        let (sx, sz) = (yard_x + 2.0 * GALLERY, yard_z + 2.0 * GALLERY);
        Courtyard {
            size_x: sx,
            size_z: sz,
            height: HEIGHT,
            opening: (GALLERY, sx - GALLERY, GALLERY, sz - GALLERY),
        }
    }

    /// The portal over the opening, as a scene file's `[[portal]] corners`: a parallelogram
    /// whose normal by the right-hand rule on this order, `(c1 − c0) × (c3 − c0)`, points down,
    /// into the building.
    pub fn portal(&self) -> [Vec3; 4] {
        let (x0, x1, z0, z1) = self.opening;
        let y = self.height;
        [
            Vec3::new(x0, y, z0),
            Vec3::new(x1, y, z0),
            Vec3::new(x1, y, z1),
            Vec3::new(x0, y, z1),
        ]
    }

    /// Whether a point of the plane `y = height` lies in the opening.
    pub fn in_opening(&self, x: f32, z: f32) -> bool {
        let (x0, x1, z0, z1) = self.opening;
        (x0..=x1).contains(&x) && (z0..=z1).contains(&z)
    }
}

/// The 18 triangles of the envelope, all facing inward.
fn envelope(mb: &mut MeshBuilder, c: &Courtyard) {
    let (sx, sz, h) = (c.size_x, c.size_z, c.height);
    let (x0, x1, z0, z1) = c.opening;
    let f = [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(sx, 0.0, 0.0),
        Vec3::new(sx, 0.0, sz),
        Vec3::new(0.0, 0.0, sz),
    ];
    let r = f.map(|p| Vec3::new(p.x, h, p.z));
    let o = [
        Vec3::new(x0, h, z0),
        Vec3::new(x1, h, z0),
        Vec3::new(x1, h, z1),
        Vec3::new(x0, h, z1),
    ];
    let centre = Vec3::new(sx * 0.5, h * 0.5, sz * 0.5);
    quad_facing(mb, [f[0], f[1], f[2], f[3]], Vec3::Y, MARBLE);
    for i in 0..4 {
        let j = (i + 1) % 4;
        let inward = centre - (f[i] + f[j]) * 0.5;
        let inward = Vec3::new(inward.x, 0.0, inward.z);
        quad_facing(mb, [f[i], f[j], r[j], r[i]], inward, PLASTER);
        quad_facing(mb, [r[i], r[j], o[j], o[i]], Vec3::NEG_Y, WOOD);
    }
}

/// Maps arcade-local coordinates (`s` along the arcade from its origin, `y` up, `t` across
/// towards the yard) to world space.
#[derive(Clone, Copy)]
struct Frame {
    origin: Vec3,
    along: Vec3,
    across: Vec3,
}

impl Frame {
    fn at(&self, s: f32, y: f32, t: f32) -> Vec3 {
        self.origin + self.along * s + Vec3::Y * y + self.across * t
    }
}

/// One arch between column centres `s0` and `s0 + BAY`: front and back faces (the spandrels)
/// and the intrados, from the springing line up to `top`.
fn arch(mb: &mut MeshBuilder, fr: &Frame, s0: f32, top: f32) {
    let r = BAY * 0.5 - CAPITAL;
    let mid = s0 + BAY * 0.5;
    let arc: Vec<(f32, f32)> = (0..=2 * QUARTER)
        .map(|k| {
            let a = std::f32::consts::PI * (1.0 - k as f32 / (2 * QUARTER) as f32);
            (mid + r * a.cos(), SPRING + r * a.sin())
        })
        .collect();
    let d = ARCH_DEPTH * 0.5;
    for (t, out) in [(d, fr.across), (-d, -fr.across)] {
        let p = |s: f32, y: f32| fr.at(s, y, t);
        let (tl, tr) = (p(s0, top), p(s0 + BAY, top));
        tri_facing(mb, [tl, p(s0, SPRING), p(arc[0].0, arc[0].1)], out, STONE);
        for k in 0..QUARTER {
            let (a, b) = (arc[k], arc[k + 1]);
            tri_facing(mb, [tl, p(a.0, a.1), p(b.0, b.1)], out, STONE);
        }
        let apex = arc[QUARTER];
        tri_facing(mb, [tl, p(apex.0, apex.1), tr], out, STONE);
        for k in QUARTER..2 * QUARTER {
            let (a, b) = (arc[k], arc[k + 1]);
            tri_facing(mb, [tr, p(a.0, a.1), p(b.0, b.1)], out, STONE);
        }
        let last = arc[2 * QUARTER];
        tri_facing(mb, [tr, p(last.0, last.1), p(s0 + BAY, SPRING)], out, STONE);
    }
    for k in 0..2 * QUARTER {
        let (a, b) = (arc[k], arc[k + 1]);
        let centre = fr.at(mid, SPRING, 0.0);
        let m = fr.at((a.0 + b.0) * 0.5, (a.1 + b.1) * 0.5, 0.0);
        quad_facing(
            mb,
            [
                fr.at(a.0, a.1, -d),
                fr.at(b.0, b.1, -d),
                fr.at(b.0, b.1, d),
                fr.at(a.0, a.1, d),
            ],
            centre - m,
            STONE,
        );
    }
}

/// A column at `p` (on the floor) from `y0` to `y1`: plinth, shaft, capital.
fn column(mb: &mut MeshBuilder, p: Vec3, y0: f32, y1: f32, radius: f32) {
    let c = CAPITAL * radius / 0.35;
    mb.cuboid(
        Vec3::new(p.x - c, y0, p.z - c),
        Vec3::new(p.x + c, y0 + 0.3, p.z + c),
        SKIP_NEG_Y,
        STONE,
    );
    let shaft = ring(p.x, p.z, radius, COLUMN_SIDES, 0.0);
    mb.prism(&shaft, y0 + 0.3, y1 - 0.3, false, STONE);
    mb.cuboid(
        Vec3::new(p.x - c, y1 - 0.3, p.z - c),
        Vec3::new(p.x + c, y1, p.z + c),
        0,
        STONE,
    );
}

/// A closed box from `a` to `b` (any corner order).
fn block(mb: &mut MeshBuilder, a: Vec3, b: Vec3, m: u32) {
    mb.cuboid(a.min(b), a.max(b), 0, m);
}

/// Builds the courtyard (see the module documentation).
pub fn generate(arches: u32) -> Result<GeneratedModel, GenerateError> {
    if !(MIN_ARCHES..=MAX_ARCHES).contains(&arches) {
        return Err(GenerateError {
            generator: "courtyard",
            key: "arches",
            value: arches.to_string(),
            expected: format!("must be in {MIN_ARCHES}..={MAX_ARCHES}"),
        });
    }
    let c = Courtyard::new(arches);
    let mut mb = MeshBuilder::new(false);
    envelope(&mut mb, &c);
    let (x0, x1, z0, z1) = c.opening;
    let (sx, sz, h) = (c.size_x, c.size_z, c.height);
    let arch_top = SPRING + (BAY * 0.5 - CAPITAL) + 0.7;
    let slab = (arch_top, arch_top + 0.3);
    // The four arcades, each from one yard corner to the next, facing the yard.
    let yard_centre = Vec3::new(sx * 0.5, 0.0, sz * 0.5);
    let sides = [
        (Vec3::new(x0, 0.0, z0), Vec3::X, x1 - x0),
        (Vec3::new(x1, 0.0, z0), Vec3::Z, z1 - z0),
        (Vec3::new(x1, 0.0, z1), Vec3::NEG_X, x1 - x0),
        (Vec3::new(x0, 0.0, z1), Vec3::NEG_Z, z1 - z0),
    ];
    for (origin, along, length) in sides {
        let mut across = Vec3::Y.cross(along);
        if across.dot(yard_centre - origin) < 0.0 {
            across = -across;
        }
        let fr = Frame {
            origin,
            along,
            across,
        };
        let bays = (length / BAY).round() as u32;
        for k in 0..bays {
            let s = k as f32 * BAY;
            column(&mut mb, fr.at(s, 0.0, 0.0), 0.0, SPRING, 0.35);
            arch(&mut mb, &fr, s, arch_top);
            // The first floor's colonnade: thinner columns on the slab, under the beam.
            column(&mut mb, fr.at(s, 0.0, 0.0), slab.1, h - 0.6, 0.25);
        }
        // The balustrade along the slab's yard edge, and the beam under the roof.
        let half = ARCH_DEPTH * 0.5;
        block(
            &mut mb,
            fr.at(0.0, slab.1, half - 0.25),
            fr.at(length, slab.1 + 1.0, half),
            STONE,
        );
        block(
            &mut mb,
            fr.at(0.0, h - 0.6, -half),
            fr.at(length, h - 0.002, half),
            STONE,
        );
    }
    // Piers at the yard's corners, where two arcades meet.
    let half = ARCH_DEPTH * 0.5;
    for (x, z) in [(x0, z0), (x1, z0), (x1, z1), (x0, z1)] {
        block(
            &mut mb,
            Vec3::new(x - half, SPRING, z - half),
            Vec3::new(x + half, arch_top, z + half),
            STONE,
        );
    }
    // The gallery floor: a ring of four slabs from the walls (1 cm off) to the arcades' yard
    // face.
    let (e, t) = (0.01, half);
    let (y0, y1) = slab;
    block(
        &mut mb,
        Vec3::new(e, y0, e),
        Vec3::new(sx - e, y1, z0 + t),
        PLASTER,
    );
    block(
        &mut mb,
        Vec3::new(e, y0, z1 - t),
        Vec3::new(sx - e, y1, sz - e),
        PLASTER,
    );
    block(
        &mut mb,
        Vec3::new(e, y0, z0 + t),
        Vec3::new(x0 + t, y1, z1 - t),
        PLASTER,
    );
    block(
        &mut mb,
        Vec3::new(x1 - t, y0, z0 + t),
        Vec3::new(sx - e, y1, z1 - t),
        PLASTER,
    );
    // The fountain: a sixteen-sided basin with water, a pedestal and a bowl.
    let (fx, fz) = (sx * 0.5, sz * 0.5);
    let basin = ring(fx, fz, 2.2, 16, 0.0);
    mb.prism(&basin, 0.0, 0.6, false, STONE);
    for i in 1..basin.len() - 1 {
        let p = |v: Vec3| Vec3::new(v.x, 0.55, v.z);
        tri_facing(
            &mut mb,
            [p(basin[0]), p(basin[i]), p(basin[i + 1])],
            Vec3::Y,
            WATER,
        );
    }
    let rim: Vec<Vec3> = ring(fx, fz, 2.2, 16, 0.0);
    let inner = ring(fx, fz, 1.95, 16, 0.0);
    for i in 0..16 {
        let j = (i + 1) % 16;
        let y = 0.6;
        let q = [rim[i], rim[j], inner[j], inner[i]].map(|v| Vec3::new(v.x, y, v.z));
        quad_facing(&mut mb, q, Vec3::Y, STONE);
    }
    column(&mut mb, Vec3::new(fx, 0.0, fz), 0.55, 2.0, 0.3);
    let bowl = ring(fx, fz, 0.9, 16, 0.0);
    mb.prism(&bowl, 2.0, 2.3, true, STONE);
    mb.cuboid(
        Vec3::new(fx - 0.15, 2.3, fz - 0.15),
        Vec3::new(fx + 0.15, 2.9, fz + 0.15),
        SKIP_NEG_Y | SKIP_POS_Y,
        STONE,
    );
    let materials = vec![
        surface(
            "marble",
            SurfaceModel::Glossy {
                diffuse: Vec3::new(0.55, 0.52, 0.48),
                specular: Vec3::splat(0.08),
                exponent: 80.0,
            },
        ),
        diffuse("plaster", [0.7, 0.62, 0.5]),
        diffuse("wood", [0.35, 0.22, 0.12]),
        diffuse("stone", [0.6, 0.57, 0.5]),
        surface(
            "water",
            SurfaceModel::Mirror {
                reflectance: Vec3::new(0.35, 0.4, 0.42),
            },
        ),
    ];
    Ok(GeneratedModel {
        mesh: mb.mesh,
        materials,
        // In the south gallery between two columns, looking north across the yard.
        view: {
            let x = x0 + ((arches / 2) as f32 + 0.5) * BAY;
            (Vec3::new(x, 1.7, 1.5), Vec3::new(x, 4.2, z1))
        },
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::worst_triangle_shape;
    use super::super::{generate as run, mesh_hash, GeneratorParams};
    use super::*;
    use crate::accel::{Bvh, BvhKind};
    use crate::geometry::Ray;

    fn courtyard(arches: u32) -> GeneratedModel {
        run(&GeneratorParams::Courtyard { arches }).unwrap()
    }

    /// Rays from inside the envelope that escape the bounds without a hit: how many, and how
    /// many of them did not pass through the opening.
    fn leaks(mesh: &crate::scene::Mesh, c: &Courtyard) -> (usize, usize) {
        let bvh = Bvh::build(&mesh.positions, BvhKind::Wide8);
        let mut rng = super::super::Rng::new(11);
        let inside = |rng: &mut super::super::Rng| {
            Vec3::new(
                rng.range(0.05, c.size_x - 0.05),
                rng.range(0.05, c.height - 0.05),
                rng.range(0.05, c.size_z - 0.05),
            )
        };
        let mut rays = Vec::new();
        // Random directions, and rays aimed exactly at the envelope's vertices and at points
        // on its edges (where a non-watertight test lets rays slip between two triangles).
        for _ in 0..20_000 {
            let o = inside(&mut rng);
            let z = rng.range(-1.0, 1.0);
            let phi = rng.range(0.0, std::f32::consts::TAU);
            let s = (1.0 - z * z).max(0.0).sqrt();
            rays.push(Ray::new(
                o,
                Vec3::new(s * phi.cos(), z, s * phi.sin()),
                0.0,
                f32::INFINITY,
            ));
        }
        for tri in &mesh.positions[..18] {
            for i in 0..3 {
                let (a, b) = (tri[i], tri[(i + 1) % 3]);
                for k in 0..=64 {
                    let target = a + (b - a) * (k as f32 / 64.0);
                    let o = inside(&mut rng);
                    if let Some(d) = (target - o).try_normalize() {
                        rays.push(Ray::new(o, d, 0.0, f32::INFINITY));
                    }
                }
            }
        }
        let mut escaped = 0;
        let mut wrong = 0;
        for ray in &rays {
            if bvh.intersect(ray).is_hit() {
                continue;
            }
            escaped += 1;
            let (o, d) = (ray.o(), ray.d());
            let through = d.y > 0.0 && {
                let t = (c.height - o.y) / d.y;
                let p = o + d * t;
                // A ray aimed exactly at the opening's rim may pass it by a rounding error.
                let (x0, x1, z0, z1) = c.opening;
                let m = 1e-3;
                (x0 - m..=x1 + m).contains(&p.x) && (z0 - m..=z1 + m).contains(&p.z)
            };
            if !through {
                wrong += 1;
            }
        }
        (escaped, wrong)
    }

    #[test]
    fn light_enters_only_through_the_opening() {
        let c = Courtyard::new(3);
        let model = courtyard(3);
        let (escaped, wrong) = leaks(&model.mesh, &c);
        assert!(escaped > 500, "only {escaped} rays escaped");
        assert_eq!(
            wrong, 0,
            "{wrong} of {escaped} escaping rays missed the opening"
        );
        // The test can fail: take one roof triangle away and rays leak.
        let mut open = model.mesh.clone();
        let roof = (0..18)
            .find(|&i| model.materials[open.material[i] as usize].name == "wood")
            .unwrap();
        open.positions[roof] = [Vec3::splat(-1e3); 3];
        let (_, wrong) = leaks(&open, &c);
        assert!(wrong > 0);
    }

    #[test]
    fn portal_faces_into_the_building_and_covers_the_opening() {
        let c = Courtyard::new(4);
        let [a, b, _, d] = c.portal();
        let n = (b - a).cross(d - a);
        assert!(n.y < 0.0 && n.x == 0.0 && n.z == 0.0);
        let (x0, x1, z0, z1) = c.opening;
        assert_eq!(n.length(), (x1 - x0) * (z1 - z0));
        assert!(c.portal().iter().all(|p| p.y == c.height));
    }

    #[test]
    fn deterministic_no_degenerate_triangles_and_everything_inside() {
        let a = courtyard(5);
        assert_eq!(mesh_hash(&a), mesh_hash(&courtyard(5)));
        assert_ne!(mesh_hash(&a), mesh_hash(&courtyard(6)));
        let worst = worst_triangle_shape(&a.mesh);
        assert!(worst > 1e-3, "worst area / edge² = {worst}");
        let c = Courtyard::new(5);
        let (lo, hi) = a.mesh.bounds().unwrap();
        assert_eq!(lo, Vec3::ZERO);
        assert_eq!(hi, Vec3::new(c.size_x, c.height, c.size_z));
        // The envelope faces inward: its normals point to the building's centre.
        let centre = Vec3::new(c.size_x, c.height, c.size_z) * 0.5;
        for i in 0..18 {
            let [p, q, r] = a.mesh.positions[i];
            let mid = (p + q + r) / 3.0;
            assert!(
                a.mesh.geometric_normal(i).dot(centre - mid) > 0.0,
                "triangle {i}"
            );
        }
        assert!(matches!(
            generate(1),
            Err(GenerateError { key: "arches", .. })
        ));
        assert!(generate(MAX_ARCHES + 1).is_err());
    }
}
