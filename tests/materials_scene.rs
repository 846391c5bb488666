//! Materials through the whole pipeline: the MTL mapping of the sphere Cornell box, scene-file
//! overrides, and an analytic furnace made of a delta BSDF.

mod common;

use std::path::Path;

use common::*;
use glam::Vec3;
use tandem::integrator::RenderOptions;
use tandem::interaction::ShadingScene;
use tandem::scene::{Camera, Material, RenderSettings, SurfaceModel};

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn sphere_cornell_box_has_a_mirror_and_a_glass_sphere_and_renders_finite() {
    let Some(obj) = tandem::testdata::shared_data("cornell-box/CornellBox-Sphere.obj") else {
        return;
    };
    let mut scene = tandem::scene::load(Path::new(&obj)).unwrap();
    let by_name = |n: &str| {
        scene
            .materials
            .iter()
            .find(|m| m.name == n)
            .unwrap()
            .surface
            .clone()
    };
    assert_eq!(
        by_name("leftSphere"),
        SurfaceModel::Mirror {
            reflectance: Vec3::splat(0.95)
        }
    );
    assert_eq!(by_name("rightSphere"), SurfaceModel::Glass { ior: 2.5 });
    assert!(matches!(by_name("floor"), SurfaceModel::Lambertian { .. }));
    scene.settings.width = 48;
    scene.settings.height = 48;
    scene.settings.spp = 8;
    let shading = ShadingScene::new(&scene);
    assert!(shading.plan.mirror && shading.plan.dielectric);
    let (img, stats) = render_cpu(&scene, &RenderOptions::default());
    assert_eq!(
        stats.totals.nonfinite, 0,
        "first non-finite sample: {:?}",
        stats.totals.first_nonfinite
    );
    assert!(img.iter().all(|p| p.is_finite() && p.min_element() >= 0.0));
    assert!(img.iter().fold(Vec3::ZERO, |a, p| a + *p).max_element() > 0.0);
}

#[test]
fn a_closed_emitting_mirror_is_a_furnace_too() {
    // Inside a closed sphere whose surface is a mirror of reflectance 0.5 emitting 0.5:
    // L = Le + ρ L = 1 along every ray. Every vertex is delta, so only BSDF sampling finds the
    // emission, with MIS weight 1.
    let tris = icosphere(Vec3::ZERO, 1.0, 3, true);
    let camera = Camera::look_at(
        Vec3::new(0.1, 0.0, 0.0),
        Vec3::new(0.3, 0.2, 1.0),
        Vec3::Y,
        60.0,
    )
    .unwrap();
    let mirror = Material {
        surface: SurfaceModel::Mirror {
            reflectance: Vec3::splat(0.5),
        },
        ..Material::lambertian("mirror", Vec3::ZERO).with_emission(Vec3::splat(0.5))
    };
    let scene = single_material_scene(
        tris,
        mirror,
        camera,
        None,
        RenderSettings {
            width: 16,
            height: 16,
            spp: 4,
            max_depth: 64,
            rr_depth: None,
            ..RenderSettings::default()
        },
    );
    let (img, _) = render_cpu(&scene, &RenderOptions::default());
    // Deterministic: Σ_{k<64} 0.5^k · 0.5 = 1 − 2⁻⁶⁴, no variance at all.
    for p in img {
        assert!((p - Vec3::ONE).abs().max_element() < 1e-5, "pixel {p}");
    }
}

#[test]
fn scene_file_overrides_choose_bsdfs_and_reject_bad_values() {
    let dir = std::env::temp_dir().join(format!("tandem-materials-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("m.obj"),
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("m.mtl"),
        "newmtl a\nKd 0.5 0.5 0.5\nKs 0.2 0.2 0.2\nNs 50\n",
    )
    .unwrap();
    let write = |body: &str| {
        let p = dir.join("s.toml");
        std::fs::write(
            &p,
            format!("[[model]]\npath = \"m.obj\"\n[environment]\nradiance = 1\n{body}"),
        )
        .unwrap();
        p
    };
    let s = tandem::scene::load(&write("")).unwrap();
    assert_eq!(
        s.materials[0].surface,
        SurfaceModel::Glossy {
            diffuse: Vec3::splat(0.5),
            specular: Vec3::splat(0.2),
            exponent: 50.0
        }
    );
    let s = tandem::scene::load(&write(
        "[materials.a]\nkind = \"conductor\"\nroughness = 0.2\n",
    ))
    .unwrap();
    assert_eq!(
        s.materials[0].surface,
        SurfaceModel::RoughConductor {
            reflectance: Vec3::splat(0.2),
            roughness: 0.2
        }
    );
    let s = tandem::scene::load(&write("[materials.a]\nkind = \"glass\"\nior = 1.33\n")).unwrap();
    assert_eq!(s.materials[0].surface, SurfaceModel::Glass { ior: 1.33 });
    let e = tandem::scene::load(&write("[materials.a]\nkind = \"velvet\"\n"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("velvet") && e.contains("rough_glass") && e.contains("s.toml"),
        "{e}"
    );
    let e = tandem::scene::load(&write(
        "[materials.a]\nkind = \"conductor\"\nroughness = 2\n",
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("roughness") && e.contains("1e-4"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn map_kd_textures_give_the_albedo_and_a_missing_image_is_a_warning() {
    use tandem::bsdf::Bsdf;
    use tandem::geometry::Hit;
    let dir = std::env::temp_dir().join(format!("tandem-texture-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A 2×1 sRGB image: a red texel and a blue texel.
    {
        let f = std::fs::File::create(dir.join("rb.png")).unwrap();
        let mut enc = png::Encoder::new(std::io::BufWriter::new(f), 2, 1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&[255, 0, 0, 0, 0, 128]).unwrap();
    }
    let obj = "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl tex\nf 1/1 2/2 3/3\n";
    std::fs::write(dir.join("t.obj"), obj).unwrap();
    std::fs::write(
        dir.join("t.mtl"),
        "newmtl tex\nKd 0.5 0.5 0.5\nmap_Kd rb.png\n",
    )
    .unwrap();
    let scene = tandem::scene::load(&dir.join("t.obj")).unwrap();
    let shading = ShadingScene::new(&scene);
    assert!(shading.plan.textures);
    let albedo_at = |u: f32, v: f32| match shading
        .surface(&Hit {
            prim: 0,
            t: 1.0,
            u,
            v,
        })
        .scatter
        .bsdf
    {
        Bsdf::Lambertian(l) => l.albedo,
        other => panic!("expected a Lambertian, got {other:?}"),
    };
    // uv = (u, v) on this triangle; u = 0.25 is the centre of texel 0, u = 0.75 of texel 1.
    let red = albedo_at(0.25, 0.5);
    let blue = albedo_at(0.75, 0.1);
    assert!(
        (red - Vec3::new(1.0, 0.0, 0.0)).abs().max_element() < 1e-6,
        "{red}"
    );
    let b = tandem::texture::srgb_to_linear(128.0 / 255.0);
    assert!(
        (blue - Vec3::new(0.0, 0.0, b)).abs().max_element() < 1e-6,
        "{blue}"
    );

    // A missing image: a warning naming it, and the material falls back to Kd.
    std::fs::write(
        dir.join("t.mtl"),
        "newmtl tex\nKd 0.5 0.5 0.5\nmap_Kd missing.png\n",
    )
    .unwrap();
    let scene = tandem::scene::load(&dir.join("t.obj")).unwrap();
    assert!(
        scene.warnings.iter().any(|w| w.contains("missing.png")),
        "{:?}",
        scene.warnings
    );
    assert!(scene.materials[0].albedo_texture.is_none());
    assert_eq!(
        scene.materials[0].surface,
        SurfaceModel::Lambertian {
            albedo: Vec3::splat(0.5)
        }
    );
    let _ = std::fs::remove_dir_all(&dir);
}
