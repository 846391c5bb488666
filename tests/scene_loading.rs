//! Scene loading end to end: the shared Cornell box, the shipped scenes, and bad input that must
//! give an error naming the file and the problem (never a panic).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use glam::Vec3;
use tandem::scene::{self, Environment, SceneError, SurfaceModel};

/// A fresh, empty folder under the system temp dir, unique to this test process and call.
fn temp_dir(tag: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "tandem-scene-{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `files` (name, text) into a fresh temp folder and returns the folder.
fn write_files(tag: &str, files: &[(&str, &str)]) -> PathBuf {
    let dir = temp_dir(tag);
    for (name, text) in files {
        std::fs::write(dir.join(name), text).unwrap();
    }
    dir
}

/// Loads `name` from `dir`, expects an error, and checks its message holds every `needle`.
fn expect_error(dir: &Path, name: &str, needles: &[&str]) -> SceneError {
    let path = dir.join(name);
    let err = match scene::load(&path) {
        Ok(_) => panic!("{} loaded, but it should have failed", path.display()),
        Err(e) => e,
    };
    let msg = err.to_string();
    for needle in needles {
        assert!(msg.contains(needle), "message {msg:?} lacks {needle:?}");
    }
    err
}

const TRIANGLE: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

#[test]
fn shared_cornell_box_loads_unchanged() {
    let Some(path) = tandem::testdata::shared_data("cornell-box/CornellBox-Original.obj") else {
        return;
    };
    let scene = scene::load(&path).unwrap();
    // 32 quads and a hexagon-free file: every face is a quad, fanned into two triangles.
    assert_eq!(scene.mesh.len(), 36);
    assert_eq!(scene.materials.len(), 8);
    assert!(scene.mesh.normals.is_empty());
    let names: Vec<&str> = scene.materials.iter().map(|m| m.name.as_str()).collect();
    for n in [
        "leftWall",
        "rightWall",
        "floor",
        "ceiling",
        "backWall",
        "shortBox",
        "tallBox",
        "light",
    ] {
        assert!(names.contains(&n), "missing material {n} in {names:?}");
    }
    let light = scene
        .materials
        .iter()
        .position(|m| m.name == "light")
        .unwrap();
    assert_eq!(scene.materials[light].emission, Vec3::new(17.0, 12.0, 4.0));
    let SurfaceModel::Lambertian { albedo } = scene.materials[light].surface;
    assert_eq!(albedo, Vec3::splat(0.78));
    let left = &scene.materials[names.iter().position(|n| *n == "leftWall").unwrap()];
    assert_eq!(
        left.surface,
        SurfaceModel::Lambertian {
            albedo: Vec3::new(0.63, 0.065, 0.05)
        }
    );
    // The light's two triangles emit downward, into the box.
    let light_tris: Vec<usize> = (0..scene.mesh.len())
        .filter(|&i| scene.mesh.material[i] as usize == light)
        .collect();
    assert_eq!(light_tris.len(), 2);
    for i in light_tris {
        let n = scene.mesh.geometric_normal(i);
        assert!((n - Vec3::NEG_Y).length() < 1e-5, "light normal {n}");
    }
    // The box has an emitter, so no default light; the automatic camera sees it from +z.
    assert!(scene.environment.is_none());
    assert_eq!(scene.camera.forward, Vec3::NEG_Z);
    let (lo, hi) = scene.bounds().unwrap();
    assert!(scene.camera.position.z > hi.z && lo.y == 0.0);
    // The stray `v .1 0 0` inside the shortBox material is reported, not an error.
    assert!(scene
        .warnings
        .iter()
        .any(|w| w.contains("shortBox") && w.contains("unrecognised")));
}

#[test]
fn bare_obj_without_emitters_gets_the_default_light() {
    let dir = write_files("bare", &[("tri.obj", TRIANGLE)]);
    let scene = scene::load(&dir.join("tri.obj")).unwrap();
    assert_eq!(scene.mesh.len(), 1);
    assert_eq!(
        scene.environment,
        Some(Environment::Uniform {
            radiance: Vec3::ONE
        })
    );
    assert!(scene
        .warnings
        .iter()
        .any(|w| w.contains("uniform white environment")));
    assert!(scene.warnings.iter().any(|w| w.contains("no material")));
    assert_eq!(scene.materials.len(), 1);
    assert_eq!(
        scene.materials[0].surface,
        SurfaceModel::Lambertian {
            albedo: Vec3::splat(0.8)
        }
    );
}

#[test]
fn missing_obj_is_an_error() {
    let dir = temp_dir("missing-obj");
    expect_error(
        &dir,
        "nothing.obj",
        &["nothing.obj", "cannot read OBJ file"],
    );
}
