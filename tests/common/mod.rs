//! Procedural scenes shared by the whole-render tests.
#![allow(dead_code)]

use std::path::PathBuf;

use glam::Vec3;
use tandem::accel::{Bvh, BvhKind};
use tandem::film::Film;
use tandem::integrator::{render, RenderControl, RenderOptions, RenderStats};
use tandem::interaction::ShadingScene;
use tandem::scene::{Camera, Environment, Material, Mesh, RenderSettings, Scene};
use tandem::tracer::{CpuTracer, Tracer};

/// McGuire's `CornellBox-Original.obj` from the shared data, seen by the camera of the Mitsuba
/// reference (`tests/scenes/cornell-original-mitsuba.toml`); `None` (skipping loudly) when the
/// data is absent.
pub fn cornell_box_original() -> Option<Scene> {
    let obj = tandem::testdata::shared_data("cornell-box/CornellBox-Original.obj")?;
    let mut scene = tandem::scene::load(std::path::Path::new(&obj)).unwrap();
    scene.camera = Camera::look_at(
        Vec3::new(0.0, 1.0, 3.9),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::Y,
        40.0,
    )
    .unwrap();
    Some(scene)
}

/// Renders `scene` through `tracer` with `options`; returns the image and the statistics.
pub fn render_with(
    scene: &Scene,
    tracer: &dyn Tracer,
    options: &RenderOptions,
) -> (Vec<Vec3>, RenderStats) {
    let shading = ShadingScene::new(scene);
    let film = Film::new(scene.settings.width, scene.settings.height);
    let stats = render(
        &shading,
        &scene.settings,
        tracer,
        &film,
        options,
        &RenderControl::default(),
    );
    (film.image(), stats)
}

/// Renders `scene` with the CPU tracer (default BVH) and `options`.
pub fn render_cpu(scene: &Scene, options: &RenderOptions) -> (Vec<Vec3>, RenderStats) {
    let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    render_with(scene, &tracer, options)
}

/// Triangles of an icosphere of radius `r` around `c`, subdivided `levels` times, wound so the
/// geometric normal points outward (or inward when `inward`).
pub fn icosphere(c: Vec3, r: f32, levels: u32, inward: bool) -> Vec<[Vec3; 3]> {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let v = [
        Vec3::new(-1.0, t, 0.0),
        Vec3::new(1.0, t, 0.0),
        Vec3::new(-1.0, -t, 0.0),
        Vec3::new(1.0, -t, 0.0),
        Vec3::new(0.0, -1.0, t),
        Vec3::new(0.0, 1.0, t),
        Vec3::new(0.0, -1.0, -t),
        Vec3::new(0.0, 1.0, -t),
        Vec3::new(t, 0.0, -1.0),
        Vec3::new(t, 0.0, 1.0),
        Vec3::new(-t, 0.0, -1.0),
        Vec3::new(-t, 0.0, 1.0),
    ];
    let f: [[usize; 3]; 20] = [
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let mut tris: Vec<[Vec3; 3]> = f
        .iter()
        .map(|i| [v[i[0]], v[i[1]], v[i[2]]].map(|p| p.normalize()))
        .collect();
    for _ in 0..levels {
        let mut next = Vec::with_capacity(tris.len() * 4);
        for [a, b, cc] in tris {
            let ab = ((a + b) * 0.5).normalize();
            let bc = ((b + cc) * 0.5).normalize();
            let ca = ((cc + a) * 0.5).normalize();
            next.extend([[a, ab, ca], [b, bc, ab], [cc, ca, bc], [ab, bc, ca]]);
        }
        tris = next;
    }
    tris.into_iter()
        .map(|[a, b, cc]| {
            let t = [c + r * a, c + r * b, c + r * cc];
            if inward {
                [t[0], t[2], t[1]]
            } else {
                t
            }
        })
        .collect()
}

/// A scene of one mesh with one material.
pub fn single_material_scene(
    tris: Vec<[Vec3; 3]>,
    material: Material,
    camera: Camera,
    environment: Option<Environment>,
    settings: RenderSettings,
) -> Scene {
    let n = tris.len();
    Scene {
        source: PathBuf::from("<procedural>"),
        mesh: Mesh {
            positions: tris,
            normals: Vec::new(),
            uvs: Vec::new(),
            material: vec![0; n],
        },
        materials: vec![material],
        camera,
        environment,
        settings,
        warnings: Vec::new(),
    }
}

/// Lambertian material.
pub fn diffuse(name: &str, albedo: f32, emission: f32) -> Material {
    Material::lambertian(name, Vec3::splat(albedo)).with_emission(Vec3::splat(emission))
}

/// Mean and standard error of the mean of per-pixel estimates (each pixel an independent
/// estimate with the same expectation).
pub fn mean_and_standard_error(values: &[f32]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = values
        .iter()
        .map(|&v| (v as f64 - mean).powi(2))
        .sum::<f64>()
        / (n - 1.0);
    (mean, (var / n).sqrt())
}
