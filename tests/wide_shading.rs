//! The staged wave's lane kernels (`integrator::path`, eight lanes and, where the processor has
//! AVX-512, sixteen) compute the generic per-lane code's image bit for bit, with the same rays
//! traced, on every scene: all-diffuse ones and scenes that mix diffuse vertices with mirrors,
//! glass, shading normals and an environment, whose diffuse vertices still run in lanes. The
//! bidirectional wave's eye-vertex kernel (`integrator::bdpt`) does the same for `twoway`,
//! `bdpt` and `cbdpt`.

mod common;

use std::path::PathBuf;

use common::*;
use glam::Vec3;
use tandem::integrator::{RenderOptions, RenderStats};
use tandem::isa::{self, Isa};
use tandem::scene::{
    Camera, Environment, IntegratorKind, Material, Mesh, RenderSettings, Scene, SurfaceModel,
};

fn run(
    scene: &Scene,
    lane_kernels: bool,
    isa: Isa,
    wave_size: usize,
    threads: usize,
) -> (Vec<Vec3>, RenderStats) {
    let options = RenderOptions {
        threads,
        wave_size,
        wide_shading: lane_kernels,
        isa,
        ..RenderOptions::default()
    };
    render_cpu(scene, &options)
}

/// Renders `scene` with every vertex through the generic per-lane code and with the lane
/// kernels at both widths (eight lanes, and sixteen where the processor has AVX-512), and
/// requires identical images, sample counts and ray counts. Returns the lane-kernel render's
/// statistics.
fn assert_kernels_agree(scene: &Scene, wave_size: usize, threads: usize) -> RenderStats {
    let (a, sa) = run(scene, false, Isa::Baseline, wave_size, threads);
    assert!(!sa.wide_shading);
    assert_eq!(
        sa.totals.lane_vertices, 0,
        "a lane kernel ran when told not to"
    );
    let mut widths = vec![(Isa::Baseline, 8)];
    if isa::detected() == Isa::Avx512 {
        widths.push((Isa::Avx512, 16));
    } else {
        eprintln!("NOTE: no AVX-512 on this processor; the sixteen-lane wave is not tested");
    }
    let mut last = None;
    for (isa, lanes) in widths {
        let (b, sb) = run(scene, true, isa, wave_size, threads);
        assert!(sb.wide_shading);
        assert_eq!(sb.lanes, lanes, "lanes for {isa:?}");
        assert_eq!(sa.totals.samples, sb.totals.samples);
        assert_eq!(sa.totals.nonfinite, sb.totals.nonfinite);
        assert_eq!(
            sa.totals.closest_rays, sb.totals.closest_rays,
            "closest rays ({lanes} lanes)"
        );
        assert_eq!(
            sa.totals.shadow_rays, sb.totals.shadow_rays,
            "shadow rays ({lanes} lanes)"
        );
        assert_eq!(
            sa.totals.generic_vertices,
            sb.totals.lane_vertices + sb.totals.generic_vertices,
            "vertices shaded ({lanes} lanes)"
        );
        let differing: Vec<usize> = (0..a.len()).filter(|&i| a[i] != b[i]).collect();
        assert!(
            differing.is_empty(),
            "{} of {} pixels differ with {lanes} lanes; first {}: generic {} lanes {}",
            differing.len(),
            a.len(),
            differing[0],
            a[differing[0]],
            b[differing[0]]
        );
        last = Some(sb);
    }
    let sum: f32 = a.iter().map(|p| p.x + p.y + p.z).sum();
    assert!(
        sum > 0.0,
        "the image is black: the test would prove nothing"
    );
    last.unwrap()
}

fn quad(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> [[Vec3; 3]; 2] {
    [[a, b, c], [a, c, d]]
}

/// An open box (no front wall, so paths escape) with a sphere, two coloured walls and two
/// one-sided emitters: a quad facing down under the ceiling and a tilted triangle facing away
/// from half the room.
fn procedural_room(settings: RenderSettings) -> Scene {
    let mut positions = Vec::new();
    let mut material = Vec::new();
    let mut add = |tris: &[[Vec3; 3]], m: u32| {
        positions.extend_from_slice(tris);
        material.extend(std::iter::repeat_n(m, tris.len()));
    };
    let v = Vec3::new;
    // Floor, ceiling and back wall (white); left (red) and right (green), all facing inwards.
    add(
        &quad(
            v(-1.0, 0.0, -1.0),
            v(-1.0, 0.0, 1.0),
            v(1.0, 0.0, 1.0),
            v(1.0, 0.0, -1.0),
        ),
        0,
    );
    add(
        &quad(
            v(-1.0, 2.0, -1.0),
            v(1.0, 2.0, -1.0),
            v(1.0, 2.0, 1.0),
            v(-1.0, 2.0, 1.0),
        ),
        0,
    );
    add(
        &quad(
            v(-1.0, 0.0, -1.0),
            v(1.0, 0.0, -1.0),
            v(1.0, 2.0, -1.0),
            v(-1.0, 2.0, -1.0),
        ),
        0,
    );
    add(
        &quad(
            v(-1.0, 0.0, -1.0),
            v(-1.0, 2.0, -1.0),
            v(-1.0, 2.0, 1.0),
            v(-1.0, 0.0, 1.0),
        ),
        1,
    );
    add(
        &quad(
            v(1.0, 0.0, -1.0),
            v(1.0, 0.0, 1.0),
            v(1.0, 2.0, 1.0),
            v(1.0, 2.0, -1.0),
        ),
        2,
    );
    add(&icosphere(v(0.3, 0.45, -0.2), 0.45, 2, false), 0);
    // Ceiling light, facing down.
    add(
        &quad(
            v(-0.3, 1.99, -0.3),
            v(0.3, 1.99, -0.3),
            v(0.3, 1.99, 0.3),
            v(-0.3, 1.99, 0.3),
        ),
        3,
    );
    // A small tilted emitter near the left wall.
    add(
        &[[v(-0.9, 0.3, -0.5), v(-0.6, 0.9, -0.6), v(-0.9, 0.8, 0.1)]],
        4,
    );
    Scene {
        source: PathBuf::from("<procedural room>"),
        mesh: Mesh {
            positions,
            normals: Vec::new(),
            uvs: Vec::new(),
            material,
        },
        materials: vec![
            Material::lambertian("white", Vec3::new(0.75, 0.73, 0.7)),
            Material::lambertian("red", Vec3::new(0.63, 0.06, 0.05)),
            Material::lambertian("green", Vec3::new(0.14, 0.45, 0.09)),
            Material::lambertian("light", Vec3::splat(0.78))
                .with_emission(Vec3::new(17.0, 12.0, 4.0)),
            Material::lambertian("lamp", Vec3::splat(0.2)).with_emission(Vec3::new(1.0, 3.0, 6.0)),
        ],
        camera: Camera::look_at(v(0.0, 1.0, 3.5), v(0.0, 1.0, 0.0), Vec3::Y, 40.0).unwrap(),
        environments: Vec::new(),
        portals: Vec::new(),
        settings,
        warnings: Vec::new(),
    }
}

fn settings(max_depth: u32, rr_depth: Option<u32>) -> RenderSettings {
    RenderSettings {
        width: 40,
        height: 32,
        spp: 8,
        max_depth,
        rr_depth,
        ..RenderSettings::default()
    }
}

#[test]
fn procedural_room_lanes_equal_generic() {
    for (max_depth, rr) in [(8, None), (5, Some(2)), (2, None), (1, None)] {
        let scene = procedural_room(settings(max_depth, rr));
        assert_kernels_agree(&scene, 256, 2);
    }
}

#[test]
fn partial_groups_and_tiny_waves_equal_generic() {
    // Waves of 1, 13 and 20 paths leave lanes of the last group empty from the start.
    let scene = procedural_room(settings(6, Some(3)));
    for wave in [1, 13, 20] {
        assert_kernels_agree(&scene, wave, 1);
    }
}

#[test]
fn furnace_lanes_equal_generic() {
    // Every vertex hits an emitter: the lane-by-lane emission code runs at every step.
    let camera = Camera::look_at(
        Vec3::new(0.1, -0.05, 0.02),
        Vec3::new(0.3, 0.2, 1.0),
        Vec3::Y,
        90.0,
    )
    .unwrap();
    let scene = single_material_scene(
        icosphere(Vec3::ZERO, 1.0, 2, true),
        diffuse("furnace", 0.5, 0.5),
        camera,
        None,
        settings(6, Some(3)),
    );
    assert_kernels_agree(&scene, 64, 2);
}

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn cornell_box_lanes_equal_generic() {
    let Some(mut scene) = cornell_box_original() else {
        return;
    };
    for rr in [None, Some(3)] {
        scene.settings = RenderSettings {
            width: 64,
            height: 64,
            ..settings(8, rr)
        };
        assert_kernels_agree(&scene, 1024, 2);
    }
}

fn mirror_material(name: &str) -> Material {
    Material {
        surface: SurfaceModel::Mirror {
            reflectance: Vec3::splat(0.9),
        },
        ..Material::lambertian(name, Vec3::ONE)
    }
}

fn glass_material(name: &str) -> Material {
    Material {
        surface: SurfaceModel::Glass { ior: 1.5 },
        ..Material::lambertian(name, Vec3::ONE)
    }
}

/// Per-vertex normals tilted away from the geometric normal by a smooth function of position,
/// so that the shading frame differs from the geometric one (and sometimes falls on the other
/// side of a direction).
fn tilted_normals(positions: &[[Vec3; 3]]) -> Vec<[Vec3; 3]> {
    positions
        .iter()
        .map(|p| {
            let ng = (p[1] - p[0]).cross(p[2] - p[0]).normalize();
            p.map(|v| {
                (ng + 0.35 * Vec3::new((7.0 * v.y).sin(), (5.0 * v.z).cos(), (3.0 * v.x).sin()))
                    .normalize()
            })
        })
        .collect()
}

#[test]
fn mixed_scenes_shade_their_diffuse_vertices_in_lanes() {
    let base = procedural_room(settings(6, Some(3)));
    // The sphere shares material 0 with the walls: give it its own, after the five walls' ten
    // triangles.
    let mut mirror = base.clone();
    mirror.materials.push(mirror_material("mirror"));
    let mut glass = base.clone();
    glass.materials.push(glass_material("glass"));
    let sphere_tris = icosphere(Vec3::new(0.3, 0.45, -0.2), 0.45, 2, false).len();
    let first_sphere = 10;
    for scene in [&mut mirror, &mut glass] {
        let m = scene.materials.len() as u32 - 1;
        for t in first_sphere..first_sphere + sphere_tris {
            scene.mesh.material[t] = m;
        }
    }
    let mut dome = base.clone();
    dome.environments = vec![Environment::Uniform {
        radiance: Vec3::new(0.5, 0.6, 0.9),
    }];
    let mut map = base.clone();
    let texels = (0..32 * 16)
        .map(|i| Vec3::new((i % 32) as f32 / 8.0, 0.5, (i / 32) as f32 / 4.0))
        .collect();
    map.environments = vec![Environment::Map {
        path: "<gradient>".into(),
        image: std::sync::Arc::new(tandem::texture::Texture::from_linear(32, 16, texels).unwrap()),
        scale: 1.5,
        up: Vec3::Y,
        rotation_degrees: 20.0,
    }];
    let mut normals = base.clone();
    normals.mesh.normals = tilted_normals(&normals.mesh.positions);
    // Smooth normals on the sphere only: the walls store their geometric normal (as a model
    // without normals does beside one with them) and shade flat, groups mix both kinds.
    let mut partly = base.clone();
    let tilted = tilted_normals(&partly.mesh.positions);
    partly.mesh.normals = (0..partly.mesh.len())
        .map(|t| {
            if (first_sphere..first_sphere + sphere_tris).contains(&t) {
                tilted[t]
            } else {
                [partly.mesh.geometric_normal(t); 3]
            }
        })
        .collect();
    let mut everything = glass.clone();
    everything.environments = dome.environments.clone();
    everything.mesh.normals = tilted_normals(&everything.mesh.positions);
    for (name, scene, generic) in [
        ("mirror", mirror, true),
        ("glass", glass, true),
        ("environment", dome, false),
        ("environment map", map, false),
        ("normals", normals, false),
        ("normals on the sphere only", partly, false),
        ("glass, environment and normals", everything, true),
    ] {
        let stats = assert_kernels_agree(&scene, 256, 2);
        assert!(
            stats.totals.lane_vertices > 0,
            "{name}: no diffuse vertex was shaded in lanes"
        );
        assert_eq!(
            stats.totals.generic_vertices > 0,
            generic,
            "{name}: generic vertices {}",
            stats.totals.generic_vertices
        );
    }
}

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn cornell_box_sphere_lanes_equal_generic() {
    let Some(obj) = tandem::testdata::shared_data("cornell-box/CornellBox-Sphere.obj") else {
        return;
    };
    let mut scene = tandem::scene::load(std::path::Path::new(&obj)).unwrap();
    scene.settings = RenderSettings {
        width: 48,
        height: 48,
        ..settings(8, Some(4))
    };
    let stats = assert_kernels_agree(&scene, 512, 2);
    assert!(stats.totals.lane_vertices > 0 && stats.totals.generic_vertices > 0);
}

/// The bidirectional techniques' eye vertices on Lambertian surfaces run in lanes; the image,
/// the rays and the vertex counts are the generic code's, on all-diffuse and mixed scenes
/// (glass, an environment, shading normals on some triangles), at every depth limit, with
/// roulette, and in waves that leave lanes empty.
#[test]
fn bidirectional_lanes_equal_generic() {
    let techniques = [
        IntegratorKind::TwoWay,
        IntegratorKind::Bidirectional,
        IntegratorKind::Combinatorial,
    ];
    for integrator in techniques {
        for (max_depth, rr, wave) in [
            (8, None, 256),
            (5, Some(2), 13),
            (2, None, 64),
            (1, None, 64),
        ] {
            let scene = procedural_room(RenderSettings {
                integrator,
                ..settings(max_depth, rr)
            });
            let stats = assert_kernels_agree(&scene, wave, 2);
            if max_depth > 1 {
                assert!(
                    stats.totals.lane_vertices > 0,
                    "{integrator:?}, depth {max_depth}: no eye vertex in lanes"
                );
            }
        }
        let mut mixed = procedural_room(RenderSettings {
            integrator,
            ..settings(6, Some(3))
        });
        mixed.materials.push(glass_material("glass"));
        let glass = mixed.materials.len() as u32 - 1;
        let sphere = 10..10 + icosphere(Vec3::new(0.3, 0.45, -0.2), 0.45, 2, false).len();
        for t in sphere.clone() {
            mixed.mesh.material[t] = glass;
        }
        mixed.environments = vec![Environment::Uniform {
            radiance: Vec3::new(0.5, 0.6, 0.9),
        }];
        // Tilted normals on the back wall and the floor only: groups mix smooth and flat lanes.
        let tilted = tilted_normals(&mixed.mesh.positions);
        mixed.mesh.normals = (0..mixed.mesh.len())
            .map(|t| {
                if t < 4 {
                    tilted[t]
                } else {
                    [mixed.mesh.geometric_normal(t); 3]
                }
            })
            .collect();
        let stats = assert_kernels_agree(&mixed, 256, 2);
        assert!(stats.totals.lane_vertices > 0 && stats.totals.generic_vertices > 0);
    }
}
