//! Scene loading end to end: the shared Cornell box, the shipped scenes, and bad input that must
//! give an error naming the file and the problem (never a panic).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use glam::Vec3;
use tandem::plan::RenderPlan;
use tandem::scene::{self, Environment, SceneError, SurfaceModel};

/// A fresh, empty folder under the system temp dir, unique to this test process and call, and
/// removed again when dropped.
struct TempDir(PathBuf);

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn temp_dir(tag: &str) -> TempDir {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "tandem-scene-{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    TempDir(dir)
}

/// Writes `files` (name, text) into a fresh temp folder and returns the folder.
fn write_files(tag: &str, files: &[(&str, &str)]) -> TempDir {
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
    // Shown with --nocapture, to read the messages as a user would.
    eprintln!("[{name}] {msg}");
    for needle in needles {
        assert!(msg.contains(needle), "message {msg:?} lacks {needle:?}");
    }
    err
}

const TRIANGLE: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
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
    assert_eq!(
        scene.materials[light].surface,
        SurfaceModel::Lambertian {
            albedo: Vec3::splat(0.78)
        }
    );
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
    assert!(scene.environments.is_empty());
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
        scene.environments,
        vec![Environment::Uniform {
            radiance: Vec3::ONE
        }]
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

/// Every scene shipped in `scenes/` loads without a warning.
#[test]
fn every_shipped_scene_loads_cleanly() {
    let dir = tandem::testdata::repo_root().join("scenes");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let scene = scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(
                scene.warnings.is_empty(),
                "{}: {:?}",
                path.display(),
                scene.warnings
            );
            n += 1;
        }
    }
    assert!(n >= 2, "only {n} scenes in {}", dir.display());
    // The depth-of-field scene is the Cornell box through a lens.
    let dof = scene::load(&dir.join("cornell-box-dof.toml")).unwrap();
    assert!(dof.camera.has_lens());
}

/// The shipped Cornell box: our own OBJ/MTL from the published measurements.
#[test]
fn shipped_cornell_box_loads() {
    let path = tandem::testdata::repo_root().join("scenes/cornell-box.toml");
    let scene = scene::load(&path).unwrap();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    // floor 2, ceiling frame 16, light 2, three walls 6, two blocks 5 quads each.
    assert_eq!(scene.mesh.len(), 46);
    let names: Vec<&str> = scene.materials.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["white", "red", "green", "light"]);
    assert_eq!(scene.settings.width, 256);
    assert_eq!(scene.settings.height, 256);
    assert_eq!(scene.settings.spp, 64);
    assert!(scene.environments.is_empty());
    assert_eq!(scene.camera.position, Vec3::new(278.0, 273.0, -800.0));
    assert_eq!(scene.camera.forward, Vec3::Z);
    assert_eq!(scene.camera.right, Vec3::NEG_X);

    let light = 3u32;
    let mut light_area = 0.0;
    let centre = Vec3::new(278.0, 274.4, 279.6);
    for i in 0..scene.mesh.len() {
        let [p0, p1, p2] = scene.mesh.positions[i];
        let n = scene.mesh.geometric_normal(i);
        if scene.mesh.material[i] == light {
            assert!((n - Vec3::NEG_Y).length() < 1e-6, "light normal {n}");
            assert_eq!(p0.y, 548.8);
            light_area += 0.5 * (p1 - p0).cross(p2 - p0).length();
        }
        // Walls, floor and ceiling (the triangles on the box's boundary) face into the box.
        let on_boundary = [p0, p1, p2].iter().all(|p| p.y == 0.0)
            || [p0, p1, p2].iter().all(|p| p.y == 548.8)
            || [p0, p1, p2].iter().all(|p| p.z == 559.2)
            || [p0, p1, p2].iter().all(|p| p.x == 0.0)
            || scene.mesh.material[i] == 1;
        if on_boundary {
            assert!(
                n.dot(centre - p0) > 0.0,
                "triangle {i} faces out of the box"
            );
        }
    }
    assert!(
        (light_area - 130.0 * 105.0).abs() < 1e-2,
        "light area {light_area}"
    );

    // The left edge of the image sees the red wall, the right edge the green one.
    let first_hit = |x: f32| {
        let ray = scene.camera.generate_ray(x, 128.0, 256, 256);
        (0..scene.mesh.len())
            .filter_map(|i| {
                let [a, b, c] = scene.mesh.positions[i];
                tandem::geometry::Triangle::new(a, b, c)
                    .intersect(&ray)
                    .map(|h| (h.t, i))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, i)| {
                scene.materials[scene.mesh.material[i] as usize]
                    .name
                    .clone()
            })
    };
    assert_eq!(first_hit(10.0).as_deref(), Some("red"));
    assert_eq!(first_hit(246.0).as_deref(), Some("green"));
}

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn shared_sphere_box_maps_mirror_and_glass() {
    let Some(path) = tandem::testdata::shared_data("cornell-box/CornellBox-Sphere.obj") else {
        return;
    };
    let scene = scene::load(&path).unwrap();
    assert_eq!(scene.mesh.len(), 2188);
    assert!(
        scene
            .materials
            .iter()
            .any(|m| matches!(m.surface, SurfaceModel::Mirror { .. })),
        "illum 5 maps to a mirror"
    );
    assert!(
        scene
            .materials
            .iter()
            .any(|m| m.surface == SurfaceModel::Glass { ior: 2.5 }),
        "illum 7 with Ni 2.5 maps to glass"
    );
    // Tf cannot be represented (glass is clear): said in a warning naming the material.
    assert!(
        scene
            .warnings
            .iter()
            .any(|w| w.contains("rightSphere") && w.contains("Tf")),
        "{:?}",
        scene.warnings
    );
    // The raw MTL values stay available for the BSDFs that come later.
    let glass = scene
        .materials
        .iter()
        .find(|m| m.mtl.as_ref().is_some_and(|p| p.illum == Some(7)))
        .expect("a glass material");
    assert!(glass.mtl.as_ref().unwrap().optical_density.is_some());
}

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn bunny_loads_without_normals() {
    let Some(path) = tandem::testdata::shared_data("meshes/stanford-bunny.obj") else {
        return;
    };
    let scene = scene::load(&path).unwrap();
    // The README counts 69,451 triangles: none is degenerate.
    assert_eq!(scene.mesh.len(), 69_451);
    assert!(scene.mesh.normals.is_empty() && scene.mesh.uvs.is_empty());
    assert!(!scene.environments.is_empty());
    let (lo, hi) = scene.bounds().unwrap();
    let c = 0.5 * (lo + hi);
    assert!(scene.camera.position.z > hi.z);
    assert!((scene.camera.forward - (c - scene.camera.position).normalize()).length() < 1e-5);
}

#[test]
fn missing_obj_is_an_error() {
    let dir = temp_dir("missing-obj");
    let e = expect_error(
        &dir,
        "nothing.obj",
        &["nothing.obj", "cannot read OBJ file"],
    );
    assert!(matches!(e, SceneError::Io { .. }));
    // ... and named by a scene file, too.
    let dir = write_files(
        "missing-obj-toml",
        &[("s.toml", "[[model]]\npath = \"gone.obj\"\n")],
    );
    expect_error(
        &dir,
        "s.toml",
        &[
            "gone.obj",
            "cannot read OBJ file",
            "model[0].path in",
            "s.toml",
        ],
    );
}

#[test]
fn missing_mtl_is_an_error_naming_both_files() {
    let obj = format!("mtllib absent.mtl\nusemtl red\n{TRIANGLE}");
    let dir = write_files("missing-mtl", &[("m.obj", &obj)]);
    expect_error(
        &dir,
        "m.obj",
        &["absent.mtl", "cannot read MTL file", "m.obj:1"],
    );
}

#[test]
fn malformed_obj_names_the_line() {
    let cases = [
        (
            "v 0 0 0\nv 1 0 zero\nv 0 1 0\nf 1 2 3\n",
            "bad.obj:2:",
            "vertex position",
        ),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 x 3\n", "bad.obj:4:", "face"),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0\nf 1 2 3\n",
            "bad.obj:4:",
            "normal",
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n",
            "bad.obj:5:",
            "out of range",
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n",
            "bad.obj:4:",
            "out of range",
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/1\n",
            "bad.obj:5:",
            "texture",
        ),
    ];
    for (text, place, what) in cases {
        let dir = write_files("bad-obj", &[("bad.obj", text)]);
        expect_error(&dir, "bad.obj", &[place, what]);
    }
}

#[test]
fn malformed_mtl_names_the_line() {
    let obj = format!("mtllib m.mtl\nusemtl a\n{TRIANGLE}");
    for (mtl, what) in [
        ("newmtl a\nKd 0.5 0.5\n", "needs 3 numbers"),
        ("newmtl a\nNs high\n", "malformed material statement"),
        ("newmtl a\nKd 1 0 0\nKe spectral lamp.spd\n", "spectral"),
    ] {
        let dir = write_files("bad-mtl", &[("o.obj", &obj), ("m.mtl", mtl)]);
        expect_error(&dir, "o.obj", &["m.mtl:", what]);
    }
}

#[test]
fn non_finite_coordinates_are_errors_naming_face_and_vertex() {
    for bad in ["nan", "inf", "-inf", "NaN"] {
        let text = format!("v 0 0 0\nv 1 {bad} 0\nv 0 1 0\nv 1 1 0\nf 1 3 4\nf 1 2 3\n");
        let dir = write_files("nan", &[("nan.obj", &text)]);
        expect_error(&dir, "nan.obj", &["nan.obj:6:", "non-finite", "line 2"]);
    }
}

#[test]
fn zero_area_triangles_are_skipped_with_one_warning() {
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\n\
                f 1 2 3\nf 1 1 2\nf 1 2 4\nf 3 3 3\n";
    let dir = write_files("degenerate", &[("d.obj", text)]);
    let scene = scene::load(&dir.join("d.obj")).unwrap();
    assert_eq!(scene.mesh.len(), 1);
    let w: Vec<&String> = scene
        .warnings
        .iter()
        .filter(|w| w.contains("zero-area"))
        .collect();
    assert_eq!(w.len(), 1, "{:?}", scene.warnings);
    assert!(
        w[0].contains("skipped 3") && w[0].contains("d.obj:6:"),
        "{}",
        w[0]
    );
}

#[test]
fn empty_scenes_are_errors() {
    let dir = write_files(
        "empty",
        &[
            ("none.obj", "# nothing here\nv 0 0 0\n"),
            ("flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"),
        ],
    );
    let e = expect_error(&dir, "none.obj", &["none.obj", "empty", "no faces"]);
    assert!(matches!(e, SceneError::Empty { .. }));
    expect_error(&dir, "flat.obj", &["flat.obj", "empty", "zero area"]);
}

#[test]
fn normals_are_normalised_and_zero_ones_fall_back() {
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 2\nvn 0 0 0\n\
                f 1//1 2//1 3//1\nf 1//2 2//1 3//1\nf 1 3 2\n";
    let dir = write_files("normals", &[("n.obj", text)]);
    let scene = scene::load(&dir.join("n.obj")).unwrap();
    assert_eq!(scene.mesh.len(), 3);
    assert_eq!(scene.mesh.normals[0], [Vec3::Z; 3]);
    // The zero normal falls back to the geometric normal, with one warning.
    assert_eq!(scene.mesh.normals[1], [Vec3::Z; 3]);
    assert!(scene
        .warnings
        .iter()
        .any(|w| w.contains("zero length") && w.contains("n.obj:7:")));
    // A face without normals gets its geometric normal (it is wound the other way).
    assert_eq!(scene.mesh.normals[2], [Vec3::NEG_Z; 3]);
    assert!(scene.mesh.uvs.is_empty());
}

#[test]
fn texture_coordinates_are_kept() {
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.25 0.5\nvt 1 0\nf 1/1 2/2 3/1\nf 1 3 2\n";
    let dir = write_files("uvs", &[("t.obj", text)]);
    let scene = scene::load(&dir.join("t.obj")).unwrap();
    assert_eq!(scene.mesh.uvs.len(), 2);
    assert_eq!(scene.mesh.uvs[0][1], glam::Vec2::new(1.0, 0.0));
    assert_eq!(scene.mesh.uvs[0][2], glam::Vec2::new(0.25, 0.5));
    assert_eq!(scene.mesh.uvs[1], scene::obj::DEFAULT_UVS);
}

#[test]
fn unknown_usemtl_warns_and_uses_the_default() {
    let obj = format!("mtllib m.mtl\nusemtl nosuch\n{TRIANGLE}");
    let dir = write_files(
        "usemtl",
        &[("o.obj", &obj), ("m.mtl", "newmtl a\nKd 1 0 0\n")],
    );
    let scene = scene::load(&dir.join("o.obj")).unwrap();
    assert!(scene
        .warnings
        .iter()
        .any(|w| w.contains("o.obj:2:") && w.contains("nosuch")));
    let m = &scene.materials[scene.mesh.material[0] as usize];
    assert_eq!(m.name, "default");
}

/// A scene file around a one-triangle OBJ, with `extra` appended.
fn scene_with(tag: &str, extra: &str) -> TempDir {
    let toml = format!("[[model]]\npath = \"tri.obj\"\n{extra}");
    write_files(tag, &[("tri.obj", TRIANGLE), ("s.toml", &toml)])
}

const CAMERA: &str = "[camera]\nposition = [0, 0, 5]\nlook_at = [0, 0, 0]\n";

#[test]
fn scene_file_errors_name_the_file_and_the_key() {
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "malformed",
            "[camera\nposition = [0, 0, 1]\n",
            &["s.toml", "line 3"],
        ),
        (
            "unknown-top",
            "spp = 4\n",
            &["s.toml", "unknown field `spp`"],
        ),
        (
            "unknown-camera",
            "[camera]\nposition = [0,0,1]\nlook_at = [0,0,0]\nfov = 30\n",
            &["unknown field `fov`", "fov_y"],
        ),
        (
            "unknown-render",
            "[render]\nsamples = 4\n",
            &["unknown field `samples`"],
        ),
        (
            "wrong-type",
            "[image]\nwidth = \"wide\"\n",
            &["s.toml", "width"],
        ),
        (
            "same-point",
            "[camera]\nposition = [1, 1, 1]\nlook_at = [1, 1, 1]\n",
            &[
                "s.toml:4: camera.position",
                "same point",
                "no view direction",
            ],
        ),
        (
            "parallel",
            "[camera]\nposition = [0, 0, 0]\nlook_at = [0, 3, 0]\n",
            &["camera.up", "parallel"],
        ),
        (
            "nan-camera",
            "[camera]\nposition = [nan, 0, 0]\nlook_at = [0, 3, 0]\n",
            &["camera.position", "not finite"],
        ),
        (
            "fov",
            &format!("{CAMERA}fov_y = 180\n"),
            &["camera.fov_y", "(0, 180)"],
        ),
        (
            "thin-lens",
            &format!("{CAMERA}model = \"thin_lens\"\n"),
            &[
                "s.toml:6: camera.model",
                "thin_lens",
                "needs lens_radius and focus_distance",
            ],
        ),
        // The thin lens's keys belong to its model.
        (
            "lens-radius",
            &format!("{CAMERA}lens_radius = 0.1\n"),
            &["s.toml:6: camera.lens_radius", "thin_lens", "pinhole"],
        ),
        (
            "focus-distance",
            &format!("{CAMERA}fov_y = 30\nfocus_distance = 5\n"),
            &["s.toml:7: camera.focus_distance", "thin_lens", "pinhole"],
        ),
        (
            "thin-lens-negative-radius",
            &format!("{CAMERA}model = \"thin_lens\"\nlens_radius = -0.1\nfocus_distance = 5\n"),
            &["s.toml:7: camera.lens_radius = -0.1", "positive"],
        ),
        (
            "zero-width",
            "[image]\nwidth = 0\n",
            &["s.toml:4: image.width = 0", "1..=16384"],
        ),
        (
            "negative-height",
            "[image]\nheight = -3\n",
            &["image.height = -3"],
        ),
        (
            "absurd-width",
            "[image]\nwidth = 100000\n",
            &["image.width = 100000", "1..=16384"],
        ),
        (
            "too-many-pixels",
            "[image]\nwidth = 16384\nheight = 16384\n",
            &["pixels"],
        ),
        (
            "spp-zero",
            "[render]\nspp = 0\n",
            &["s.toml:4: render.spp = 0"],
        ),
        (
            "depth-zero",
            "[render]\nmax_depth = 0\n",
            &["render.max_depth = 0"],
        ),
        (
            "depth-too-deep",
            "[render]\nmax_depth = 10000\n",
            &["s.toml:4: render.max_depth = 10000", "1..=1024"],
        ),
        (
            "rr-word",
            "[render]\nrr_depth = \"never\"\n",
            &["render.rr_depth", "off"],
        ),
        (
            "integrator",
            "[render]\nintegrator = \"mlt\"\n",
            &["render.integrator", "mlt", "\"pt\", \"lt\""],
        ),
        ("seed", "[render]\nseed = -1\n", &["render.seed"]),
        (
            "override",
            "[materials.marble]\nalbedo = 0.5\n",
            &[
                "s.toml:3: materials.marble",
                "no material named 'marble'",
                "default",
            ],
        ),
        (
            "override-range",
            "[materials.default]\nalbedo = 1.5\n",
            &["materials.default.albedo", "0..=1"],
        ),
        (
            "override-kind",
            "[materials.default]\nkind = \"velvet\"\n",
            &[
                "materials.default.kind",
                "velvet",
                "lambertian",
                "rough_glass",
            ],
        ),
        (
            "env",
            "[environment]\ntype = \"cloud\"\nradiance = 1\n",
            &[
                "environment.type = \"cloud\"",
                "\"uniform\", \"map\", \"sky\"",
            ],
        ),
        (
            "env-negative",
            "[environment]\nradiance = [1, -1, 1]\n",
            &["environment.radiance"],
        ),
        ("scale-zero", "", &[]),
    ];
    for (tag, extra, needles) in cases {
        if needles.is_empty() {
            continue;
        }
        let dir = scene_with(tag, extra);
        expect_error(&dir, "s.toml", needles);
    }
    // Transforms are checked per model.
    let toml = "[[model]]\npath = \"tri.obj\"\ntransform = [{ scale = 0 }]\n";
    let dir = write_files("scale-zero", &[("tri.obj", TRIANGLE), ("s.toml", toml)]);
    expect_error(
        &dir,
        "s.toml",
        &["s.toml:1: model[0]", "tri.obj", "transform[0]", "scale"],
    );
    let toml = "[[model]]\npath = \"tri.obj\"\ntransform = [{ spin = 3 }]\n";
    let dir = write_files("bad-op", &[("tri.obj", TRIANGLE), ("s.toml", toml)]);
    expect_error(&dir, "s.toml", &["s.toml", "spin"]);
    let dir = write_files("no-models", &[("s.toml", CAMERA)]);
    expect_error(&dir, "s.toml", &["s.toml", "no models"]);
    let dir = write_files("ext", &[("s.json", "{}")]);
    expect_error(&dir, "s.json", &["s.json", "unsupported"]);
}

#[test]
fn scene_file_settings_overrides_and_transforms_apply() {
    let extra = format!(
        "{CAMERA}fov_y = 30\n[image]\nwidth = 64\nheight = 32\n[render]\nspp = 3\nmax_depth = 7\n\
         rr_depth = \"off\"\nseed = 42\n[materials.default]\nalbedo = [0.1, 0.2, 0.3]\nemission = 2\n"
    );
    let dir = scene_with("settings", &extra);
    let scene = scene::load(&dir.join("s.toml")).unwrap();
    let s = &scene.settings;
    assert_eq!(
        (s.width, s.height, s.spp, s.max_depth, s.rr_depth, s.seed),
        (64, 32, 3, 7, None, 42)
    );
    assert_eq!(
        scene.camera.projection,
        tandem::scene::Projection::Pinhole {
            fov_y_degrees: 30.0
        }
    );
    let m = &scene.materials[0];
    assert_eq!(
        m.surface,
        SurfaceModel::Lambertian {
            albedo: Vec3::new(0.1, 0.2, 0.3)
        }
    );
    assert_eq!(m.emission, Vec3::splat(2.0));
    // An emitter now exists: no default light.
    assert!(scene.environments.is_empty());

    // Two instances of the model: one moved, one mirrored. The mirror keeps the emitting side.
    let toml = "[[model]]\npath = \"tri.obj\"\ntransform = [{ rotate_z = 90 }, { translate = [10, 0, 0] }]\n\
                [[model]]\npath = \"tri.obj\"\ntransform = [{ scale = [-1, 1, 1] }]\n\
                [environment]\nradiance = 0.5\n";
    let dir = write_files("transforms", &[("tri.obj", TRIANGLE), ("s.toml", toml)]);
    let scene = scene::load(&dir.join("s.toml")).unwrap();
    assert_eq!(scene.mesh.len(), 2);
    assert_eq!(scene.materials.len(), 2);
    assert_eq!(scene.mesh.material, [0, 1]);
    let [p0, p1, _] = scene.mesh.positions[0];
    assert!((p0 - Vec3::new(10.0, 0.0, 0.0)).length() < 1e-5);
    assert!((p1 - Vec3::new(10.0, 1.0, 0.0)).length() < 1e-5);
    assert!((scene.mesh.geometric_normal(0) - Vec3::Z).length() < 1e-6);
    assert!((scene.mesh.geometric_normal(1) - Vec3::Z).length() < 1e-6);
    assert_eq!(
        scene.environments,
        vec![Environment::Uniform {
            radiance: Vec3::splat(0.5)
        }]
    );
    // No camera given: the automatic one, from +z.
    assert_eq!(scene.camera.forward, Vec3::NEG_Z);
}

#[test]
fn load_with_adjusts_settings_before_the_automatic_camera() {
    let dir = write_files("adjust", &[("tri.obj", TRIANGLE)]);
    let path = dir.join("tri.obj");
    let square = scene::load(&path).unwrap();
    let wide = scene::load_with(&path, |s| {
        s.width = 400;
        s.height = 100;
    })
    .unwrap();
    assert_eq!((wide.settings.width, wide.settings.height), (400, 100));
    // A wide image fits the bounding sphere vertically: the camera comes no closer than for a
    // square image (for which the horizontal fit is the same as the vertical one).
    assert!((wide.camera.position - square.camera.position).length() < 1e-4);
    let tall = scene::load_with(&path, |s| s.height = 2048).unwrap();
    assert!(tall.camera.position.z > square.camera.position.z);
    // Overrides are validated too.
    let e = scene::load_with(&path, |s| s.spp = 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("render.spp = 0") && e.contains("tri.obj"), "{e}");
    let toml = "[[model]]\npath = \"tri.obj\"\n";
    std::fs::write(dir.join("s.toml"), toml).unwrap();
    let e = scene::load_with(&dir.join("s.toml"), |s| s.width = 0)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("image.width = 0") && e.contains("overrides"),
        "{e}"
    );
}

#[test]
fn crlf_line_endings_and_trailing_comments_are_read() {
    let obj = "mtllib m.mtl\r\nv 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nusemtl lamp\r\nf 1 2 3\r\n";
    let mtl = "newmtl lamp\r\nKd 0.5 # grey\r\nKe 1 2 3\r\n";
    let dir = write_files("crlf", &[("c.obj", obj), ("m.mtl", mtl)]);
    let scene = scene::load(&dir.join("c.obj")).unwrap();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    assert_eq!(scene.materials[0].name, "lamp");
    assert_eq!(scene.materials[0].emission, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(
        scene.materials[0].surface,
        SurfaceModel::Lambertian {
            albedo: Vec3::splat(0.5)
        }
    );
    // An emitter: no default light.
    assert!(scene.environments.is_empty());
}

#[test]
fn triangles_keep_the_file_order_across_groups_and_materials() {
    let obj = "mtllib m.mtl\n\
               v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv -1 0.5 0\n\
               g first\nusemtl b\nf 1 2 3\n\
               g second\nusemtl a\nf 1 3 4\n\
               usemtl b\nf 1 2 3 4 5\n";
    let mtl = "newmtl a\nKd 1 0 0\nnewmtl b\nKd 0 1 0\n";
    let dir = write_files("order", &[("o.obj", obj), ("m.mtl", mtl)]);
    let scene = scene::load(&dir.join("o.obj")).unwrap();
    let v = |x: f32, y: f32| Vec3::new(x, y, 0.0);
    let (p1, p2, p3, p4, p5) = (v(0., 0.), v(1., 0.), v(1., 1.), v(0., 1.), v(-1., 0.5));
    // The pentagon is fanned from its first vertex.
    let expected = [
        [p1, p2, p3],
        [p1, p3, p4],
        [p1, p2, p3],
        [p1, p3, p4],
        [p1, p4, p5],
    ];
    assert_eq!(scene.mesh.positions, expected);
    let names: Vec<&str> = scene
        .mesh
        .material
        .iter()
        .map(|&m| scene.materials[m as usize].name.as_str())
        .collect();
    assert_eq!(names, ["b", "a", "b", "b", "b"]);
}

/// One triangle in the plane z = 0 (geometric normal +z) whose vertex normals lean towards +x.
const LEANING: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 1 0 1\nf 1//1 2//1 3//1\n";

#[test]
fn face_normals_ignore_the_vertex_normals_of_one_model() {
    let lean = Vec3::new(1.0, 0.0, 1.0).normalize();
    let dir = write_files(
        "face-normals",
        &[
            ("lean.obj", LEANING),
            ("flat.obj", TRIANGLE),
            ("plain.toml", "[[model]]\npath = \"lean.obj\"\n"),
            (
                "faceted.toml",
                "[[model]]\npath = \"lean.obj\"\nface_normals = true\n",
            ),
            (
                "both-faceted.toml",
                "[[model]]\npath = \"lean.obj\"\nface_normals = true\n\
                 [[model]]\npath = \"lean.obj\"\nface_normals = true\n\
                 [[model]]\npath = \"flat.obj\"\n",
            ),
            (
                "mixed.toml",
                "[[model]]\npath = \"lean.obj\"\nface_normals = true\n\
                 [[model]]\npath = \"lean.obj\"\ntransform = [{ translate = [0, 0, 1] }]\n",
            ),
            (
                "bad.toml",
                "[[model]]\npath = \"lean.obj\"\nface_normals = 1\n",
            ),
            (
                "zero.obj",
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 0\nf 1//1 2//1 3//1\n",
            ),
            (
                "zero.toml",
                "[[model]]\npath = \"zero.obj\"\nface_normals = true\n",
            ),
        ],
    );
    let load = |name: &str| scene::load(&dir.join(name)).unwrap();
    let plan_text = |s: &scene::Scene| RenderPlan::new(s).to_string();

    // Without the option, the file's normals shade.
    let plain = load("plain.toml");
    assert_eq!(plain.mesh.normals.len(), 1);
    assert!((plain.mesh.normals[0][0] - lean).length() < 1e-6);
    assert!(RenderPlan::new(&plain).shading_normals);
    assert!(plan_text(&plain).contains("interpolated vertex normals"));

    // With it, the model brings no normals: the plan shades with the geometric normal.
    let faceted = load("faceted.toml");
    assert_eq!(faceted.mesh.len(), 1);
    assert!(faceted.mesh.normals.is_empty());
    assert!(!RenderPlan::new(&faceted).shading_normals);
    assert!(
        plan_text(&faceted).contains("shading normals    geometric only"),
        "{}",
        plan_text(&faceted)
    );
    // The normals are not looked at: a zero one is no longer worth a warning.
    let zero = load("zero.toml");
    assert!(zero.mesh.normals.is_empty());
    assert!(
        zero.warnings.iter().all(|w| !w.contains("zero length")),
        "{:?}",
        zero.warnings
    );
    assert!(load("zero.obj")
        .warnings
        .iter()
        .any(|w| w.contains("zero length")));
    // Every model faceted, or without normals: still geometric only.
    let both = load("both-faceted.toml");
    assert_eq!(both.mesh.len(), 3);
    assert!(both.mesh.normals.is_empty());
    assert!(!RenderPlan::new(&both).shading_normals);

    // Mixed with a model that keeps its normals: the mesh has normals, the faceted model's
    // triangles carry their geometric normal, the other model's the file's.
    let mixed = load("mixed.toml");
    assert_eq!(mixed.mesh.len(), 2);
    assert!(RenderPlan::new(&mixed).shading_normals);
    assert_eq!(mixed.mesh.normals[0], [Vec3::Z; 3]);
    assert_eq!(mixed.mesh.normals[0], [mixed.mesh.geometric_normal(0); 3]);
    for n in mixed.mesh.normals[1] {
        assert!((n - lean).length() < 1e-6, "{n}");
    }

    expect_error(&dir, "bad.toml", &["bad.toml", "face_normals"]);
}

/// An OBJ with texture coordinates whose material `tex` has `map_Kd` (Lambertian), and `shiny`
/// (illum 5, a mirror) with the same map, plus the image.
fn textured_model(tag: &str, scene_toml: &str) -> TempDir {
    let obj = "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n\
               usemtl tex\nf 1/1 2/2 3/3\nusemtl shiny\nf 2/2 4/1 3/3\n";
    let mtl = "newmtl tex\nKd 0.5 0.5 0.5\nmap_Kd python.png\n\
               newmtl shiny\nillum 5\nKs 0.9 0.9 0.9\nmap_Kd python.png\n";
    let dir = write_files(
        tag,
        &[("t.obj", obj), ("t.mtl", mtl), ("s.toml", scene_toml)],
    );
    std::fs::copy(
        tandem::testdata::repo_root().join("tests/data/python.png"),
        dir.join("python.png"),
    )
    .unwrap();
    dir
}

#[test]
fn surfaces_without_a_diffuse_colour_carry_no_texture() {
    // The MTL mapping: map_Kd colours the Lambertian; on the illum 5 mirror it is not loaded.
    let dir = textured_model("tex-mtl", "[[model]]\npath = \"t.obj\"\n");
    let s = scene::load(&dir.join("s.toml")).unwrap();
    let find =
        |s: &scene::Scene, name: &str| s.materials.iter().find(|m| m.name == name).unwrap().clone();
    assert!(find(&s, "tex").albedo_texture.is_some());
    let shiny = find(&s, "shiny");
    assert!(matches!(shiny.surface, SurfaceModel::Mirror { .. }));
    assert!(shiny.albedo_texture.is_none());
    assert!(
        s.warnings
            .iter()
            .any(|w| w.contains("shiny") && w.contains("map_Kd python.png ignored")),
        "{:?}",
        s.warnings
    );
    assert!(RenderPlan::new(&s).textures);

    // Overridden to a surface without a diffuse colour: the texture goes, with a warning, and
    // the plan uses no texture (the mirror stays a mirror).
    for (kind, expect) in [
        ("mirror", "mirror"),
        ("glass", "glass"),
        ("conductor", "conductor"),
        ("rough_glass", "rough_glass"),
    ] {
        let toml = format!("[[model]]\npath = \"t.obj\"\n[materials.tex]\nkind = \"{kind}\"\n");
        let dir = textured_model("tex-override", &toml);
        let s = scene::load(&dir.join("s.toml")).unwrap();
        let tex = find(&s, "tex");
        assert_eq!(tex.surface.kind(), expect);
        assert!(tex.albedo_texture.is_none(), "{kind} kept its texture");
        assert!(s.materials.iter().all(|m| m.albedo_texture.is_none()));
        let plan = RenderPlan::new(&s);
        assert!(!plan.textures, "{kind}");
        assert!(plan.texture_coordinates);
        assert!(
            plan.to_string()
                .contains("coordinates present, no texture used"),
            "{plan}"
        );
        assert!(
            s.warnings
                .iter()
                .any(|w| w.contains("s.toml:4: materials.tex.kind")
                    && w.contains("map_Kd python.png")
                    && w.contains("not used")),
            "{:?}",
            s.warnings
        );
    }

    // Overridden to surfaces with a diffuse colour: the texture stays.
    for kind in ["lambertian", "glossy"] {
        let toml = format!("[[model]]\npath = \"t.obj\"\n[materials.tex]\nkind = \"{kind}\"\n");
        let dir = textured_model("tex-keep", &toml);
        let s = scene::load(&dir.join("s.toml")).unwrap();
        let tex = find(&s, "tex");
        assert_eq!(tex.surface.kind(), kind);
        assert!(tex.albedo_texture.is_some(), "{kind} lost its texture");
        assert!(RenderPlan::new(&s).textures);
        assert!(
            s.warnings.iter().all(|w| !w.contains("not used")),
            "{:?}",
            s.warnings
        );
    }
}

/// `[environment] type = "map"`: an EXR (written here) or PNG resolved against the scene file,
/// with its intensity, up axis and rotation; every mistake is named.
#[test]
fn environment_maps_load_from_the_scene_file() {
    let dir = write_files("envmap", &[("t.obj", TRIANGLE)]);
    let (w, h) = (8u32, 4u32);
    let texels: Vec<Vec3> = (0..w * h).map(|i| Vec3::new(i as f32, 1.0, 0.5)).collect();
    tandem::film::write_exr(&dir.0.join("sky.exr"), w, h, &texels).unwrap();
    let model = "[[model]]\npath = \"t.obj\"\n";
    std::fs::write(
        dir.0.join("ok.toml"),
        format!(
            "{model}[environment]\ntype = \"map\"\npath = \"sky.exr\"\nintensity = 2\nup = [0, 0, 3]\nrotation = 90\n"
        ),
    )
    .unwrap();
    let scene = scene::load(&dir.0.join("ok.toml")).unwrap();
    assert!(
        scene.warnings.iter().all(|w| w.contains("no material")),
        "{:?}",
        scene.warnings
    );
    match scene.environments.as_slice() {
        [scene::Environment::Map {
            image,
            scale,
            up,
            rotation_degrees,
            path,
        }] => {
            assert_eq!((image.width(), image.height()), (8, 4));
            assert_eq!(
                image.texel(5, 2),
                texels[2 * 8 + 5],
                "EXR values stay linear"
            );
            assert_eq!(*scale, 2.0);
            assert_eq!(*up, Vec3::Z);
            assert_eq!(*rotation_degrees, 90.0);
            assert!(path.ends_with("sky.exr"));
        }
        other => panic!("expected a map, got {other:?}"),
    }
    let shading = tandem::interaction::ShadingScene::new(&scene);
    assert_eq!(
        shading.plan.environments,
        vec![tandem::plan::EnvironmentKind::Map]
    );
    assert_eq!(shading.lights.infinite_lights().count(), 1);

    let cases: &[(&str, &str, &[&str])] = &[
        (
            "no-path",
            "[environment]\ntype = \"map\"\n",
            &["environment.path is required", "EXR"],
        ),
        (
            "missing",
            "[environment]\ntype = \"map\"\npath = \"nowhere.exr\"\n",
            &[
                "environment.path = \"nowhere.exr\"",
                "nowhere.exr",
                "cannot read",
            ],
        ),
        (
            "not-an-image",
            "[environment]\ntype = \"map\"\npath = \"t.obj\"\n",
            &["environment.path = \"t.obj\"", "unsupported image"],
        ),
        (
            "radiance-on-map",
            "[environment]\ntype = \"map\"\npath = \"sky.exr\"\nradiance = 1\n",
            &["environment.radiance", "does not apply", "map"],
        ),
        (
            "path-on-uniform",
            "[environment]\nradiance = 1\npath = \"sky.exr\"\n",
            &["environment.path", "does not apply", "uniform"],
        ),
        (
            "uniform-without-radiance",
            "[environment]\ntype = \"uniform\"\n",
            &["environment.radiance is required"],
        ),
        (
            "negative-intensity",
            "[environment]\ntype = \"map\"\npath = \"sky.exr\"\nintensity = -1\n",
            &["environment.intensity = -1"],
        ),
        (
            "zero-up",
            "[environment]\ntype = \"map\"\npath = \"sky.exr\"\nup = [0, 0, 0]\n",
            &["environment.up"],
        ),
        (
            "unknown-type",
            "[environment]\ntype = \"sky\"\n",
            &["environment.sun_elevation is required", "type = \"sky\""],
        ),
        (
            "sky-radiance",
            "[environment]\ntype = \"sky\"\nsun_elevation = 30\nradiance = 1\n",
            &["environment.radiance does not apply to type = \"sky\""],
        ),
        (
            "second-of-several",
            "[[environment]]\nradiance = 0.5\n\n[[environment]]\ntype = \"sky\"\nsun_elevation = 30\nturbidity = 20\n",
            &["environment[1].turbidity = 20", ":9:"],
        ),
        (
            "unknown-key-of-several",
            "[[environment]]\nradiance = 0.5\ncolour = 1\n",
            &["environment[0]", "unknown field `colour`"],
        ),
    ];
    for (tag, body, needles) in cases {
        let name = format!("{tag}.toml");
        std::fs::write(dir.0.join(&name), format!("{model}{body}")).unwrap();
        expect_error(&dir.0, &name, needles);
    }
}

#[test]
fn several_lights_at_infinity_load_as_an_array_of_tables() {
    let dir = write_files("envs", &[("t.obj", TRIANGLE)]);
    let model = "[[model]]\npath = \"t.obj\"\n";
    let two = "[[environment]]\nradiance = [0.5, 0.4, 0.3]\n\n[[environment]]\ntype = \"sky\"\nsun_elevation = 30\nsun = false\n";
    std::fs::write(dir.0.join("two.toml"), format!("{model}{two}")).unwrap();
    let scene = scene::load(&dir.0.join("two.toml")).unwrap();
    assert_eq!(scene.environments.len(), 2);
    assert_eq!(
        scene.environments[0],
        Environment::Uniform {
            radiance: Vec3::new(0.5, 0.4, 0.3)
        }
    );
    assert!(
        matches!(&scene.environments[1], Environment::Sky(s) if !s.sun && s.sun_elevation == 30.0)
    );
    let shading = tandem::interaction::ShadingScene::new(&scene);
    assert_eq!(
        shading.plan.environments,
        vec![
            tandem::plan::EnvironmentKind::Uniform,
            tandem::plan::EnvironmentKind::Sky
        ]
    );
    assert_eq!(shading.lights.infinite_lights().count(), 2);
    // A black dome among them is no light; black domes alone are "no environment", and no
    // default light either.
    let dark =
        "[[environment]]\nradiance = 0\n\n[[environment]]\ntype = \"sky\"\nsun_elevation = 30\n";
    std::fs::write(dir.0.join("dark.toml"), format!("{model}{dark}")).unwrap();
    let scene = scene::load(&dir.0.join("dark.toml")).unwrap();
    assert!(matches!(
        scene.environments.as_slice(),
        [Environment::Sky(_)]
    ));
    let black = "[[environment]]\nradiance = 0\n\n[[environment]]\nradiance = 0\n";
    std::fs::write(dir.0.join("black.toml"), format!("{model}{black}")).unwrap();
    let scene = scene::load(&dir.0.join("black.toml")).unwrap();
    assert!(scene.environments.is_empty());
    assert!(!scene.warnings.iter().any(|w| w.contains("added a uniform")));
    // Neither a table nor an array of tables.
    std::fs::write(
        dir.0.join("number.toml"),
        format!("environment = 3\n{model}"),
    )
    .unwrap();
    expect_error(
        &dir.0,
        "number.toml",
        &["environment must be a table", "integer"],
    );
}

#[test]
fn a_portal_can_be_an_obj_group_that_leaves_the_scene() {
    // A floor, and the quad of a skylight above it in group `Skylight` (wound counter-clockwise
    // seen from below, so its front faces down, into the room), in two materials' worth of
    // triangles elsewhere.
    let obj = "\
mtllib room.mtl
o Floor
usemtl grey
v -1 0 -1
v 1 0 -1
v 1 0 1
v -1 0 1
f 1 4 3
f 1 3 2
g Skylight
v -0.3 2 -0.3
v 0.3 2 -0.3
v 0.3 2 0.3
v -0.3 2 0.3
f 5 6 7
f 5 7 8
g Bent
v 0 3 0
v 1 3 0
v 1 4 0
v 0 4 1
f 9 10 11
f 9 11 12
g Lone
f 9 10 12
";
    let dir = write_files(
        "portal-group",
        &[
            ("room.obj", obj),
            ("room.mtl", "newmtl grey\nKd 0.5 0.5 0.5\n"),
        ],
    );
    let head = "[[model]]\npath = \"room.obj\"\n\n[environment]\nradiance = 1\n\n[camera]\nposition = [0, 1, 0.5]\nlook_at = [0, 0, 0]\n\n";
    std::fs::write(
        dir.0.join("ok.toml"),
        format!("{head}[[portal]]\ngroup = \"Skylight\"\n"),
    )
    .unwrap();
    let scene = scene::load(&dir.0.join("ok.toml")).unwrap();
    assert_eq!(scene.portals.len(), 1);
    let p = scene.portals[0];
    assert!(p.n.y < -0.999, "normal {:?} should point down", p.n);
    assert!(p.faces(Vec3::new(0.0, 1.0, 0.0)) && !p.faces(Vec3::new(0.0, 3.0, 0.0)));
    assert!((p.e1.cross(p.e2).length() - 0.36).abs() < 1e-5, "area");
    // The skylight's two triangles are gone; the floor and the other groups stay.
    assert_eq!(scene.mesh.len(), 2 + 2 + 1);
    assert!(scene
        .mesh
        .positions
        .iter()
        .all(|t| t.iter().all(|v| v.y != 2.0)));

    for (tag, portal, needles) in [
        (
            "unknown",
            "group = \"Window\"",
            &["portal[0].group = \"Window\"", "Skylight", "Floor"][..],
        ),
        (
            "one",
            "group = \"Lone\"",
            &["1 triangles", "two triangles"][..],
        ),
        ("bent", "group = \"Bent\"", &["parallelogram"][..]),
        (
            "both",
            "group = \"Skylight\"\ncorners = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]",
            &["portal[0] has both corners and group"][..],
        ),
        ("neither", "", &["portal[0] needs corners", "group"][..]),
    ] {
        let name = format!("{tag}.toml");
        std::fs::write(dir.0.join(&name), format!("{head}[[portal]]\n{portal}\n")).unwrap();
        expect_error(&dir.0, &name, needles);
    }
}

// Regressions found by the loader fuzzer (tests/fuzz_loaders.rs; docs/accuracy.md, "Loader
// fuzzing"). Each is also an entry of tests/fuzz-corpus/.

/// A PNG whose header claims 100000 × 100000 pixels once made the decoder allocate 30 GB (the
/// process aborted); now the header's size is refused before anything is allocated.
#[test]
fn a_texture_header_claiming_a_huge_size_is_an_error_not_an_allocation() {
    let png = huge_png_header();
    let dir = write_files("huge-png", &[("t.obj", TRIANGLE)]);
    std::fs::write(dir.join("huge.png"), &png).unwrap();
    let e =
        tandem::texture::Texture::load(&dir.join("huge.png"), tandem::texture::ColorSpace::Srgb)
            .unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("huge.png") && msg.contains("100000 x 100000"),
        "{msg}"
    );
    // As an environment map of a scene file, the error names the scene file and the key.
    std::fs::write(
        dir.join("s.toml"),
        "[[model]]\npath = \"t.obj\"\n[environment]\ntype = \"map\"\npath = \"huge.png\"\n",
    )
    .unwrap();
    expect_error(
        &dir,
        "s.toml",
        &["s.toml:5", "environment.path = \"huge.png\"", "at most"],
    );
}

/// A 1 × 1 8-bit RGB PNG whose IHDR then says 100000 × 100000 (with a valid CRC, so decoders
/// believe it).
fn huge_png_header() -> Vec<u8> {
    #[rustfmt::skip]
    let mut png = vec![
        0x89, 0x50, 0x4E, 0x47, 0x0D, 0x0A, 0x1A, 0x0A, 0x00, 0x00, 0x00, 0x0D,
        0x49, 0x48, 0x44, 0x52, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01,
        0x08, 0x02, 0x00, 0x00, 0x00, 0x90, 0x77, 0x53, 0xDE, 0x00, 0x00, 0x00,
        0x0C, 0x49, 0x44, 0x41, 0x54, 0x78, 0x9C, 0x63, 0x68, 0x70, 0x50, 0x00,
        0x00, 0x02, 0x24, 0x00, 0xE1, 0xAB, 0x59, 0x62, 0x27, 0x00, 0x00, 0x00,
        0x00, 0x49, 0x45, 0x4E, 0x44, 0xAE, 0x42, 0x60, 0x82,
    ];
    png[16..20].copy_from_slice(&100_000u32.to_be_bytes());
    png[20..24].copy_from_slice(&100_000u32.to_be_bytes());
    let mut crc = 0xFFFF_FFFFu32;
    for &b in &png[12..29] {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    png[29..33].copy_from_slice(&(!crc).to_be_bytes());
    png
}

/// `path = "/dev/zero"` for an environment map (or `map_Kd /dev/zero`) once read until memory
/// ran out; a path that is not a regular file is now an error before it is opened.
#[test]
fn a_device_named_as_a_file_is_refused_not_read_forever() {
    if !Path::new("/dev/zero").exists() {
        eprintln!("SKIPPED: no /dev/zero on this system");
        return;
    }
    let dir = write_files(
        "dev-zero",
        &[
            ("t.obj", "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n"),
            ("t.mtl", "newmtl a\nKd 0.5 0.5 0.5\nmap_Kd /dev/zero\n"),
            (
                "s.toml",
                "[[model]]\npath = \"t.obj\"\n[environment]\ntype = \"map\"\npath = \"/dev/zero\"\n",
            ),
        ],
    );
    expect_error(
        &dir,
        "s.toml",
        &["s.toml:5", "/dev/zero", "not a regular file"],
    );
    // A texture of an MTL file falls back to Kd, with a warning naming it.
    let scene = scene::load(&dir.join("t.obj")).unwrap();
    assert!(
        scene
            .warnings
            .iter()
            .any(|w| w.contains("map_Kd /dev/zero") && w.contains("not a regular file")),
        "{:?}",
        scene.warnings
    );
    // A folder named as a model is refused the same way.
    std::fs::create_dir_all(dir.join("folder.obj")).unwrap();
    std::fs::write(dir.join("f.toml"), "[[model]]\npath = \"folder.obj\"\n").unwrap();
    expect_error(
        &dir,
        "f.toml",
        &["folder.obj", "not a regular file", "f.toml"],
    );
}

/// Indented OBJ statements and tabs after the keyword are whitespace like any other: `tobj`
/// once took `  g Window` as a group named "g Window" and `mtllib<TAB>x.mtl` as naming no file.
#[test]
fn indented_and_tab_separated_obj_statements_load_like_plain_ones() {
    let plain = "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nv 0 1 0\nv 1 1 0\nv 0 1 1\n\
                 g Window\nusemtl a\nf 1 2 3 4\ng floor\nusemtl b\nf 5 6 7\n";
    let spaced: String = plain
        .lines()
        .map(|l| match l.split_once(' ') {
            Some((k, rest)) => format!("  \t{k}\t {rest}\r\n"),
            None => format!(" {l}\r\n"),
        })
        .collect();
    let mtl = "newmtl a\nKd 0.5 0.5 0.5\nnewmtl b\nKd 0.1 0.2 0.3\n";
    let toml = |obj: &str| {
        format!(
            "[[model]]\npath = \"{obj}\"\n[environment]\ntype = \"uniform\"\nradiance = 1\n\
             [[portal]]\ngroup = \"Window\"\n"
        )
    };
    let dir = write_files(
        "respaced",
        &[
            ("plain.obj", plain),
            ("spaced.obj", &spaced),
            ("t.mtl", mtl),
            ("plain.toml", &toml("plain.obj")),
            ("spaced.toml", &toml("spaced.obj")),
        ],
    );
    let a = scene::load(&dir.join("plain.toml")).unwrap();
    let b = scene::load(&dir.join("spaced.toml")).unwrap();
    assert_eq!(a.portals.len(), 1);
    assert_eq!(b.portals.len(), 1, "the indented `g Window` is the portal");
    assert_eq!(a.mesh.positions, b.mesh.positions);
    assert_eq!(a.mesh.material, b.mesh.material);
    let names = |s: &scene::Scene| {
        s.materials
            .iter()
            .map(|m| m.name.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(names(&a), ["a", "b"]);
    assert_eq!(names(&a), names(&b));
}

/// A texture-coordinate or normal index of 0 is out of range like a vertex index of 0 (`tobj`
/// read it as "no index"), and a negative one far out of range is an error naming the line (in
/// builds with overflow checks, `tobj` panicked on it).
#[test]
fn zero_and_far_negative_uv_and_normal_indices_are_errors() {
    let head = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n";
    for (tag, face, needles) in [
        (
            "vt0",
            "f 1/0 2/1 3/1",
            &["z.obj:6", "face index 0", "texture coordinates"][..],
        ),
        (
            "vn0",
            "f 1//0 2//1 3//1",
            &["z.obj:6", "face index 0", "normals"][..],
        ),
        (
            "vtneg",
            "f 1/-9223372036854775807 2/1 3/1",
            &["z.obj:6", "-9223372036854775807", "texture coordinates"][..],
        ),
        (
            "vnneg",
            "f 1//-4000000000 2//1 3//1",
            &["z.obj:6", "-4000000000", "normals"][..],
        ),
    ] {
        let dir = write_files(tag, &[("z.obj", &format!("{head}{face}\n"))]);
        expect_error(&dir, "z.obj", needles);
    }
}
