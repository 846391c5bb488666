//! Every technique converges to the path tracer's image: light tracing (`lt`) and bidirectional
//! path tracing (`bdpt`) against `pt` by per-block Welch tests over independent seeds,
//! Šidák-corrected, on the shipped Cornell box, McGuire's CornellBox-Original (and, for `twoway`,
//! `bdpt` and `cbdpt`, CornellBox-Sphere with its mirror and glass), through a thin lens, a scene whose interpolated
//! normals make Veach's adjoint correction matter, at depth limits 1 and 2 and under an
//! environment map and under the Preetham sun and sky (whose two ways of choosing between sun
//! and sky give the same image); analytic furnaces; the environment seen directly; hard cases without NaN.

mod common;

use common::*;
use glam::Vec3;
use tandem::integrator::RenderOptions;
use tandem::scene::{Camera, Environment, IntegratorKind, Material, Mesh, RenderSettings, Scene};

/// Family-wise significance of each agreement test.
const ALPHA: f64 = 1e-3;

fn options() -> RenderOptions {
    RenderOptions {
        threads: 2,
        wave_size: 1024,
        ..RenderOptions::default()
    }
}

/// The techniques checked against the path tracer.
const OTHERS: [IntegratorKind; 4] = [
    IntegratorKind::LightTracing,
    IntegratorKind::TwoWay,
    IntegratorKind::Bidirectional,
    IntegratorKind::Combinatorial,
];

fn with(scene: &Scene, integrator: IntegratorKind) -> Scene {
    let mut s = scene.clone();
    s.settings.integrator = integrator;
    s
}

/// Renders `scene` by `pt` (at eight times the samples: its samples are cheaper, and its image
/// of a small light seen directly is the noisier) and by each of [`OTHERS`] over `seeds` and
/// checks that blocks of `block` pixels and the whole image agree; also checks that the
/// whole-image test rejects the path tracer's image scaled by `1 + detectable`, so that the test
/// has the power it claims.
fn assert_others_agree_with_pt(
    scene: &Scene,
    seeds: u64,
    block: u32,
    detectable: f64,
    label: &str,
) {
    for technique in OTHERS {
        // The whole-image mean of these scenes varies with the pixels on the edge of the light
        // seen directly, which bdpt samples as pt does (the same eye subpaths) and light tracing
        // by splats, far less noisily: the bias bdpt's test can tell is twice as large.
        let detectable = match technique {
            IntegratorKind::Bidirectional
            | IntegratorKind::TwoWay
            | IntegratorKind::Combinatorial => 2.0 * detectable,
            _ => detectable,
        };
        assert_agrees_with_pt_at(scene, technique, 8, seeds, block, detectable, label)
    }
}

/// Checks `technique` against `pt` at `pt_factor` times the samples (see
/// [`assert_others_agree_with_pt`]).
fn assert_agrees_with_pt_at(
    scene: &Scene,
    technique: IntegratorKind,
    pt_factor: u32,
    seeds: u64,
    block: u32,
    detectable: f64,
    label: &str,
) {
    let (w, h) = (scene.settings.width, scene.settings.height);
    let mut pt_scene = with(scene, IntegratorKind::Path);
    pt_scene.settings.spp *= pt_factor;
    let pt = render_replicas(&pt_scene, 100..100 + seeds, &options());
    let other = render_replicas(&with(scene, technique), 200..200 + seeds, &options());
    let blocks = compare_block_means(
        &block_means(&other, w, h, block),
        &block_means(&pt, w, h, block),
        1.0,
        ALPHA,
    );
    eprintln!(
        "{label}, {technique}: blocks of {block} px: worst {} (|t| / bound {:.2})",
        blocks.worst, blocks.worst_ratio
    );
    assert!(
        blocks.agrees,
        "{label}: {technique} disagrees with pt: {}",
        blocks.worst
    );
    let (other_all, pt_all) = (
        block_means(&other, w, h, w.min(h)),
        block_means(&pt, w, h, w.min(h)),
    );
    let whole = compare_block_means(&other_all, &pt_all, 1.0, ALPHA);
    eprintln!(
        "{label}, {technique}: whole image: {} (|t| / bound {:.2})",
        whole.worst, whole.worst_ratio
    );
    assert!(
        whole.agrees,
        "{label}: {technique} disagrees with pt: {}",
        whole.worst
    );
    let biased = compare_block_means(&other_all, &pt_all, 1.0 + detectable, ALPHA);
    assert!(
        !biased.agrees,
        "{label}, {technique}: the test cannot tell a {:.1} % bias: {}",
        100.0 * detectable,
        biased.worst
    );
}

fn shipped_cornell_box(size: u32, spp: u32, max_depth: u32) -> Scene {
    let path = tandem::testdata::repo_root().join("scenes/cornell-box.toml");
    let mut scene = tandem::scene::load(&path).expect("the shipped Cornell box loads");
    scene.settings.width = size;
    scene.settings.height = size;
    scene.settings.spp = spp;
    scene.settings.max_depth = max_depth;
    scene.settings.rr_depth = None;
    scene
}

#[test]
fn others_agree_with_pt_on_the_shipped_cornell_box() {
    let scene = shipped_cornell_box(48, 16, 8);
    assert_others_agree_with_pt(&scene, 12, 8, 0.02, "scenes/cornell-box.toml");
}

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn others_agree_with_pt_on_cornell_box_original() {
    let Some(mut scene) = cornell_box_original() else {
        return;
    };
    scene.settings.width = 48;
    scene.settings.height = 48;
    scene.settings.spp = 16;
    scene.settings.max_depth = 8;
    scene.settings.rr_depth = Some(4);
    assert_others_agree_with_pt(&scene, 12, 8, 0.02, "CornellBox-Original");
}

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn bidirectional_techniques_agree_with_pt_on_cornell_box_sphere() {
    // A mirror and a glass sphere: caustics on the floor (which the light subpaths sample far
    // better) and specular surfaces seen directly (which light tracing cannot render, so lt is
    // left out).
    let Some(mut scene) = cornell_box_sphere() else {
        return;
    };
    scene.settings.width = 48;
    scene.settings.height = 48;
    scene.settings.spp = 16;
    let label = "CornellBox-Sphere";
    for technique in [
        IntegratorKind::TwoWay,
        IntegratorKind::Bidirectional,
        IntegratorKind::Combinatorial,
    ] {
        assert_agrees_with_pt_at(&scene, technique, 8, 12, 8, 0.04, label);
    }
}

#[test]
fn others_agree_with_pt_through_a_thin_lens() {
    // Depth of field: a lens of 25 mm radius focused 900 mm away, near the box's middle; the
    // light and the back wall are out of focus.
    let mut scene = shipped_cornell_box(40, 16, 8);
    scene.camera = scene.camera.with_thin_lens(25.0, 900.0).unwrap();
    assert!(
        tandem::interaction::ShadingScene::new(&scene)
            .plan
            .thin_lens
    );
    assert_others_agree_with_pt(&scene, 12, 8, 0.02, "thin lens");
}

#[test]
fn others_agree_with_pt_at_depth_one_and_two() {
    for depth in [1, 2] {
        let scene = shipped_cornell_box(32, 16, depth);
        assert_others_agree_with_pt(&scene, 12, 8, 0.04, &format!("max_depth {depth}"));
    }
}

/// A grey floor whose shading normals lean 35° away from its geometric normal, lit from the
/// side by a one-sided square light and seen from above: where the two normals differ this
/// much, light tracing without Veach's adjoint correction is off by tens of percent.
fn tilted_normals_floor() -> Scene {
    let (f, y) = (2.0, 0.0);
    let floor = [
        [
            Vec3::new(-f, y, -f),
            Vec3::new(-f, y, f),
            Vec3::new(f, y, f),
        ],
        [
            Vec3::new(-f, y, -f),
            Vec3::new(f, y, f),
            Vec3::new(f, y, -f),
        ],
    ];
    // The light: a square at x = -1.5 facing +x and down.
    let c = Vec3::new(-1.5, 1.0, 0.0);
    let (u, v) = (Vec3::new(0.3, 0.3, 0.0), Vec3::new(0.0, 0.0, 0.4));
    let light = [
        [c - u - v, c + u - v, c + u + v],
        [c - u - v, c + u + v, c - u + v],
    ];
    let tilt = 35f32.to_radians();
    let ns = Vec3::new(tilt.sin(), tilt.cos(), 0.0);
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut material = Vec::new();
    for t in floor {
        positions.push(t);
        normals.push([ns; 3]);
        material.push(0);
    }
    for t in light {
        let ng = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
        positions.push(t);
        normals.push([ng; 3]);
        material.push(1);
    }
    let camera = Camera::look_at(
        Vec3::new(0.8, 2.5, 1.5),
        Vec3::new(0.3, 0.0, 0.0),
        Vec3::Y,
        50.0,
    )
    .unwrap();
    Scene {
        source: "<tilted normals floor>".into(),
        mesh: Mesh {
            positions,
            normals,
            uvs: Vec::new(),
            material,
        },
        materials: vec![
            Material::lambertian("floor", Vec3::splat(0.8)),
            Material::lambertian("light", Vec3::ZERO).with_emission(Vec3::splat(5.0)),
        ],
        camera,
        environments: Vec::new(),
        portals: Vec::new(),
        settings: RenderSettings {
            width: 32,
            height: 32,
            spp: 64,
            max_depth: 3,
            rr_depth: None,
            seed: 0,
            ..RenderSettings::default()
        },
        warnings: Vec::new(),
    }
}

#[test]
fn others_agree_with_pt_with_interpolated_normals() {
    let scene = tilted_normals_floor();
    assert!(
        tandem::interaction::ShadingScene::new(&scene)
            .plan
            .shading_normals
    );
    assert_others_agree_with_pt(&scene, 12, 8, 0.02, "tilted shading normals");
}

/// Mean over the image of each replica, for analytic answers.
fn image_means(images: &[Vec<Vec3>]) -> Vec<f32> {
    images
        .iter()
        .map(|img| img.iter().map(|p| p.x).sum::<f32>() / img.len() as f32)
        .collect()
}

#[test]
fn furnace_matches_the_analytic_answer() {
    // Inside a closed sphere of albedo 0.5 emitting 0.5: with at most 4 segments
    // L = Σ_{k<4} ρ^k Le; with Russian roulette and no practical depth limit, L = 1.
    for (technique, max_depth, rr, expected) in OTHERS.into_iter().flat_map(|t| {
        [
            (t, 4, None, 0.5 * (1.0 + 0.5 + 0.25 + 0.125)),
            (t, 64, Some(3), 1.0),
        ]
    }) {
        let settings = RenderSettings {
            width: 16,
            height: 16,
            spp: 16,
            max_depth,
            rr_depth: rr,
            integrator: technique,
            seed: 0,
            ..RenderSettings::default()
        };
        let camera = Camera::look_at(
            Vec3::new(0.1, -0.05, 0.02),
            Vec3::new(0.3, 0.2, 1.0),
            Vec3::Y,
            90.0,
        )
        .unwrap();
        let scene = single_material_scene(
            icosphere(Vec3::ZERO, 1.0, 3, true),
            diffuse("furnace", 0.5, 0.5),
            camera,
            None,
            settings,
        );
        let means = image_means(&render_replicas(&scene, 0..10, &options()));
        let (mean, se) = mean_and_standard_error(&means);
        eprintln!("furnace, {technique}, max_depth {max_depth}: {mean:.5} ± {se:.5} (expected {expected})");
        assert!(
            (mean - expected).abs() < 5.0 * se + 1e-5,
            "{technique}, max_depth {max_depth}: {mean} ± {se}, expected {expected}"
        );
        assert!(
            se < 0.01 * expected,
            "standard error {se} too large for a meaningful test"
        );
    }
}

#[test]
fn the_environment_is_seen_directly_and_a_diffuse_sphere_under_it_has_its_albedo() {
    // A convex diffuse object under a uniform environment of radiance 1 reflects exactly ρ;
    // the background is the environment, seen by the camera rays.
    let rho = 0.6;
    for technique in OTHERS {
        let camera = Camera::look_at(Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO, Vec3::Y, 30.0).unwrap();
        let settings = RenderSettings {
            width: 32,
            height: 32,
            spp: 128,
            max_depth: 64,
            rr_depth: Some(4),
            integrator: technique,
            seed: 0,
            ..RenderSettings::default()
        };
        let scene = single_material_scene(
            icosphere(Vec3::ZERO, 1.0, 4, false),
            diffuse("sphere", rho, 0.0),
            camera,
            Some(Environment::Uniform {
                radiance: Vec3::ONE,
            }),
            settings,
        );
        let images = render_replicas(&scene, 0..10, &options());
        // The centre 8×8 pixels see only the sphere, the corners only the background.
        let mut inside = Vec::new();
        for img in &images {
            let mut s = 0.0;
            for y in 12..20 {
                for x in 12..20 {
                    s += img[y * 32 + x].x;
                }
            }
            inside.push(s / 64.0);
            for (x, y) in [(0, 0), (31, 0), (0, 31), (31, 31)] {
                let p = img[y * 32 + x];
                assert!(
                    (p - Vec3::ONE).abs().max_element() < 1e-6,
                    "{technique}: background {p}"
                );
            }
        }
        let (mean, se) = mean_and_standard_error(&inside);
        eprintln!("{technique}, sphere under the environment: {mean:.5} ± {se:.5} (albedo {rho})");
        assert!(
            (mean - rho as f64).abs() < 5.0 * se,
            "{technique}: {mean} ± {se} vs {rho}"
        );
        assert!(
            se < 0.01,
            "standard error {se} too large for a meaningful test"
        );
    }
}

/// Hard cases in one scene: the camera inside a glass sphere, a light inside another, and a
/// light seen exactly edge-on (its plane contains the camera), in a closed grey room.
fn hard_cases_scene(max_depth: u32, integrator: IntegratorKind) -> Scene {
    let cam_pos = Vec3::new(1.0, 0.2, 1.5);
    let a = Vec3::new(-1.0, 0.0, 0.0);
    let mut positions = Vec::new();
    let mut material = Vec::new();
    let mut add = |tris: Vec<[Vec3; 3]>, m: u32| {
        for t in tris {
            positions.push(t);
            material.push(m);
        }
    };
    add(icosphere(Vec3::ZERO, 3.0, 2, true), 0);
    add(icosphere(a, 0.6, 2, false), 1);
    add(icosphere(cam_pos, 0.4, 2, false), 1);
    // A light inside sphere A, facing up.
    add(
        vec![[
            a + Vec3::new(-0.2, 0.0, -0.2),
            a + Vec3::new(0.0, 0.0, 0.2),
            a + Vec3::new(0.2, 0.0, -0.2),
        ]],
        2,
    );
    // A light edge-on to the camera: its plane y = 0.2 contains the camera position.
    add(
        vec![[
            Vec3::new(0.5, 0.2, -1.0),
            Vec3::new(1.0, 0.2, -2.0),
            Vec3::new(1.5, 0.2, -1.0),
        ]],
        2,
    );
    let camera = Camera::look_at(cam_pos, a, Vec3::Y, 60.0).unwrap();
    Scene {
        source: "<hard cases>".into(),
        mesh: Mesh {
            normals: Vec::new(),
            uvs: Vec::new(),
            material,
            positions,
        },
        materials: vec![
            Material::lambertian("room", Vec3::splat(0.5)),
            {
                let mut glass = Material::lambertian("glass", Vec3::ZERO);
                glass.set_surface(tandem::scene::SurfaceModel::Glass { ior: 1.5 });
                glass
            },
            Material::lambertian("light", Vec3::ZERO).with_emission(Vec3::splat(50.0)),
        ],
        camera,
        environments: Vec::new(),
        portals: Vec::new(),
        settings: RenderSettings {
            width: 24,
            height: 24,
            spp: 8,
            max_depth,
            rr_depth: Some(3),
            integrator,
            seed: 0,
            ..RenderSettings::default()
        },
        warnings: Vec::new(),
    }
}

#[test]
fn hard_cases_give_no_nan_or_infinity() {
    // `render_replicas` fails on any non-finite sample or splat.
    for integrator in IntegratorKind::ALL {
        for max_depth in [1, 2, 3, 12] {
            let scene = hard_cases_scene(max_depth, integrator);
            let images = render_replicas(&scene, 0..2, &options());
            for img in &images {
                assert!(img.iter().all(|p| p.is_finite() && p.min_element() >= 0.0));
            }
            let mean = images[0].iter().map(|p| p.x as f64).sum::<f64>() / images[0].len() as f64;
            eprintln!("{integrator}, max_depth {max_depth}: image mean {mean:.5}");
            if integrator == IntegratorKind::Path && max_depth >= 3 {
                // Light reaches the camera through its own glass sphere.
                assert!(
                    mean > 0.0,
                    "{integrator}, max_depth {max_depth}: black image"
                );
            }
        }
    }
}

/// A latitude–longitude map: a dim blue-grey sky with a small bright warm patch (a "sun" of
/// 2 × 1 texels) above the horizon, a dark ground.
fn sky_map() -> std::sync::Arc<tandem::texture::Texture> {
    let (w, h) = (64usize, 32usize);
    let texels = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            if (40..42).contains(&x) && y == 9 {
                Vec3::new(400.0, 300.0, 200.0)
            } else if y < h / 2 {
                Vec3::new(0.3, 0.4, 0.6) * (1.0 - y as f32 / h as f32)
            } else {
                Vec3::splat(0.05)
            }
        })
        .collect();
    std::sync::Arc::new(tandem::texture::Texture::from_linear(w, h, texels).unwrap())
}

/// A diffuse sphere on a diffuse floor under `environment`.
fn outdoor_scene(environment: Environment) -> Scene {
    let mut positions = icosphere(Vec3::new(0.0, 1.0, 0.0), 1.0, 3, false);
    let n = positions.len();
    let f = 6.0;
    positions.push([
        Vec3::new(-f, 0.0, -f),
        Vec3::new(-f, 0.0, f),
        Vec3::new(f, 0.0, f),
    ]);
    positions.push([
        Vec3::new(-f, 0.0, -f),
        Vec3::new(f, 0.0, f),
        Vec3::new(f, 0.0, -f),
    ]);
    let mut material = vec![0; n];
    material.extend([1, 1]);
    Scene {
        source: "<outdoor>".into(),
        mesh: Mesh {
            positions,
            normals: Vec::new(),
            uvs: Vec::new(),
            material,
        },
        materials: vec![
            Material::lambertian("sphere", Vec3::new(0.7, 0.5, 0.3)),
            Material::lambertian("floor", Vec3::splat(0.5)),
        ],
        camera: Camera::look_at(
            Vec3::new(0.0, 2.5, 6.0),
            Vec3::new(0.0, 0.8, 0.0),
            Vec3::Y,
            40.0,
        )
        .unwrap(),
        environments: vec![environment],
        portals: Vec::new(),
        settings: RenderSettings {
            width: 32,
            height: 32,
            spp: 16,
            max_depth: 6,
            rr_depth: None,
            seed: 0,
            ..RenderSettings::default()
        },
        warnings: Vec::new(),
    }
}

#[test]
fn others_agree_with_pt_under_an_environment_map() {
    let mut scene = outdoor_scene(Environment::Map {
        path: "<sky>".into(),
        image: sky_map(),
        scale: 1.0,
        up: Vec3::Y,
        rotation_degrees: 30.0,
    });
    // Light paths from a sky mostly miss the view: lt needs the samples here.
    scene.settings.spp = 96;
    for technique in OTHERS {
        assert_agrees_with_pt_at(&scene, technique, 1, 12, 8, 0.03, "environment map");
    }
}

/// A low sun and its sky (so that the sun lights the sphere's side and casts a long shadow),
/// at about unit radiance.
fn sun_and_sky(sampling: tandem::light::SunSkySampling) -> Environment {
    Environment::Sky(tandem::light::SunSkySettings {
        turbidity: 4.0,
        sun_elevation: 25.0,
        sun_azimuth: 60.0,
        intensity: 2e-4,
        // A larger sun (same illuminance), so that BSDF-sampled paths find it too.
        sun_diameter: 3.0,
        sampling,
        ..Default::default()
    })
}

#[test]
fn others_agree_with_pt_under_the_sun_and_sky() {
    let mut scene = outdoor_scene(sun_and_sky(tandem::light::SunSkySampling::Contribution));
    scene.settings.spp = 96;
    for technique in OTHERS {
        assert_agrees_with_pt_at(&scene, technique, 1, 12, 8, 0.03, "sun and sky");
    }
}

#[test]
fn choosing_the_sun_by_power_or_by_contribution_gives_the_same_image() {
    // The two ways of sharing light samples between the sun and the sky (two densities of one
    // mixture) change the noise, never the expected image; pt and bdpt both weigh them by MIS.
    use tandem::light::SunSkySampling;
    let (w, h) = (32, 32);
    for technique in [IntegratorKind::Path, IntegratorKind::Bidirectional] {
        let mut by_power = outdoor_scene(sun_and_sky(SunSkySampling::Power));
        let mut by_contribution = outdoor_scene(sun_and_sky(SunSkySampling::Contribution));
        by_power.settings.integrator = technique;
        by_contribution.settings.integrator = technique;
        by_power.settings.spp = 64;
        by_contribution.settings.spp = 64;
        let a = render_replicas(&by_power, 300..310, &options());
        let b = render_replicas(&by_contribution, 400..410, &options());
        let blocks = compare_block_means(
            &block_means(&a, w, h, 8),
            &block_means(&b, w, h, 8),
            1.0,
            ALPHA,
        );
        eprintln!(
            "{technique}: power vs contribution: worst {} (|t| / bound {:.2})",
            blocks.worst, blocks.worst_ratio
        );
        assert!(blocks.agrees, "{technique}: {}", blocks.worst);
        let whole = compare_block_means(
            &block_means(&a, w, h, 32),
            &block_means(&b, w, h, 32),
            1.0,
            ALPHA,
        );
        assert!(whole.agrees, "{technique}: {}", whole.worst);
        let biased = compare_block_means(
            &block_means(&a, w, h, 32),
            &block_means(&b, w, h, 32),
            1.03,
            ALPHA,
        );
        assert!(
            !biased.agrees,
            "{technique}: the test cannot tell 3 %: {}",
            biased.worst
        );
    }
}

#[test]
fn a_constant_environment_map_renders_as_the_uniform_dome() {
    // The same radiance from every direction, as a 16 × 8 map: a diffuse sphere reflects its
    // albedo, the background is the radiance, in pt and lt alike.
    let image = std::sync::Arc::new(
        tandem::texture::Texture::from_linear(16, 8, vec![Vec3::ONE; 128]).unwrap(),
    );
    let rho = 0.6;
    for integrator in IntegratorKind::ALL {
        let camera = Camera::look_at(Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO, Vec3::Y, 30.0).unwrap();
        let settings = RenderSettings {
            width: 32,
            height: 32,
            spp: 64,
            max_depth: 64,
            rr_depth: Some(4),
            integrator,
            seed: 0,
            ..RenderSettings::default()
        };
        let scene = single_material_scene(
            icosphere(Vec3::ZERO, 1.0, 4, false),
            diffuse("sphere", rho, 0.0),
            camera,
            Some(Environment::Map {
                path: "<constant>".into(),
                image: image.clone(),
                scale: 1.0,
                up: Vec3::new(0.2, 1.0, 0.1).normalize(),
                rotation_degrees: 10.0,
            }),
            settings,
        );
        let images = render_replicas(&scene, 0..10, &options());
        let mut inside = Vec::new();
        for img in &images {
            inside.push(
                (12..20)
                    .flat_map(|y| (12..20).map(move |x| (x, y)))
                    .map(|(x, y)| img[y * 32 + x].x)
                    .sum::<f32>()
                    / 64.0,
            );
            for (x, y) in [(0, 0), (31, 0), (0, 31), (31, 31)] {
                let p = img[y * 32 + x];
                assert!(
                    (p - Vec3::ONE).abs().max_element() < 1e-6,
                    "{integrator}: background {p}"
                );
            }
        }
        let (mean, se) = mean_and_standard_error(&inside);
        eprintln!("{integrator}: sphere under a constant map {mean:.5} ± {se:.5}");
        assert!(
            (mean - rho as f64).abs() < 5.0 * se + 1e-5,
            "{integrator}: {mean} ± {se}"
        );
        assert!(se < 0.01, "{integrator}: standard error {se} too large");
    }
}

#[test]
fn auto_runs_the_technique_the_plan_picks() {
    // The diffuse box has no caustic path: the path tracer. The hard-case room has glass among
    // diffuse walls lit by area lights: two-way path tracing, the very same image.
    // (The light-reach probe's grid is laid in fractions of the image, so the small render
    // probes the directions of the full-size one.)
    let boxed = with(&shipped_cornell_box(16, 2, 8), IntegratorKind::Auto);
    let (_, stats) = render_cpu(&boxed, &options());
    assert_eq!(stats.integrator, IntegratorKind::Path);
    let room = hard_cases_scene(6, IntegratorKind::Auto);
    let plan = tandem::interaction::ShadingScene::new(&room).plan;
    assert_eq!(plan.choose_integrator(None).0, IntegratorKind::TwoWay);
    // Its camera sits inside a glass sphere: the light-reach probe follows the glass to the
    // room's walls, which see their lights.
    let tracer = tandem::tracer::CpuTracer::new(tandem::accel::Bvh::build(
        &room.mesh.positions,
        tandem::accel::BvhKind::default(),
    ));
    let shading = tandem::interaction::ShadingScene::new(&room);
    let reach = tandem::plan::LightReach::measure(&shading, &room.settings, &tracer).unwrap();
    assert!(reach.share > 0.2 && reach.samples > 1000, "{reach:?}");
    let (auto, stats) = render_cpu(&room, &options());
    assert_eq!(stats.integrator, IntegratorKind::TwoWay);
    let (twoway, _) = render_cpu(&with(&room, IntegratorKind::TwoWay), &options());
    assert_eq!(auto, twoway);
    // The box with a baffle under its light: the render's own light-reach probe sees the light
    // hidden from what the camera sees, so bdpt, the very same image.
    let path = tandem::testdata::repo_root().join("scenes/cornell-box-hidden-light.toml");
    let mut hidden = tandem::scene::load(&path).expect("the shipped hidden-light box loads");
    (hidden.settings.width, hidden.settings.height) = (24, 24);
    hidden.settings.spp = 2;
    let hidden = with(&hidden, IntegratorKind::Auto);
    let (auto, stats) = render_cpu(&hidden, &options());
    assert_eq!(stats.integrator, IntegratorKind::Bidirectional);
    let (bdpt, _) = render_cpu(&with(&hidden, IntegratorKind::Bidirectional), &options());
    assert_eq!(auto, bdpt);
    // ... and the plan alone, without the probe, would have picked pt.
    let plan = tandem::interaction::ShadingScene::new(&hidden).plan;
    assert_eq!(plan.choose_integrator(None).0, IntegratorKind::Path);
    assert_eq!(
        IntegratorKind::from_name("auto"),
        Some(IntegratorKind::Auto)
    );
    assert!(IntegratorKind::names().contains("\"auto\""));
}

#[test]
fn cbdpt_with_a_small_pool_and_three_connections_agrees_with_pt() {
    // A pool of about a quarter of a light subpath per pixel (an odd size): the lens
    // connections then have a quarter of the eye samples' count, which their weights must
    // account for, and every light subpath is shared by many eye vertices.
    let mut scene = shipped_cornell_box(48, 16, 8);
    scene.settings.pool = 48 * 48 / 4 + 7;
    scene.settings.connections = 3;
    assert_agrees_with_pt_at(
        &scene,
        IntegratorKind::Combinatorial,
        8,
        12,
        8,
        0.04,
        "scenes/cornell-box.toml, pool 583, 3 connections",
    );
}

#[test]
fn twoway_with_one_light_path_per_pixel_or_an_odd_share_agrees_with_pt() {
    // The default traces a light subpath for a quarter of the pixels (the other tests run it);
    // one per pixel has the lens connections' count at 1, and an odd share (583 of 2304) a
    // count the weights must carry exactly, or the caustic-free box would show the bias.
    for (pool, label) in [
        (
            48 * 48,
            "scenes/cornell-box.toml, twoway, one light path per pixel",
        ),
        (
            48 * 48 / 4 + 7,
            "scenes/cornell-box.toml, twoway, 583 light paths per sample index",
        ),
    ] {
        let mut scene = shipped_cornell_box(48, 16, 8);
        scene.settings.pool = pool;
        assert_agrees_with_pt_at(&scene, IntegratorKind::TwoWay, 8, 12, 8, 0.04, label);
    }
}

#[test]
fn twoway_counts_only_the_light_paths_it_traces() {
    // Splats are normalised by the light paths traced: a quarter of the work items' (rounded
    // up per sample index), all of them with one per pixel.
    let light_paths = |scene: &Scene| {
        let shading = tandem::interaction::ShadingScene::new(scene);
        let film = tandem::film::Film::new(scene.settings.width, scene.settings.height);
        let bvh = tandem::accel::Bvh::build(&scene.mesh.positions, Default::default());
        let tracer = tandem::tracer::CpuTracer::new(bvh);
        let control = tandem::integrator::RenderControl::default();
        let settings = &scene.settings;
        tandem::integrator::render(&shading, settings, &tracer, &film, &options(), &control);
        film.light_paths()
    };
    let mut scene = with(&shipped_cornell_box(10, 3, 4), IntegratorKind::TwoWay);
    assert_eq!(
        light_paths(&scene),
        3 * 25,
        "a quarter of 100 pixels, 3 samples each"
    );
    scene.settings.pool = 1000;
    assert_eq!(light_paths(&scene), 3 * 100, "at most one per pixel");
}

#[test]
fn cbdpt_image_does_not_depend_on_threads_tiles_or_waves() {
    // The pool is a function of the sample index, so the stages' split over workers, waves and
    // tiles changes no bit.
    let scene = with(
        &shipped_cornell_box(24, 6, 6),
        IntegratorKind::Combinatorial,
    );
    let (a, sa) = render_cpu(
        &scene,
        &RenderOptions {
            threads: 1,
            wave_size: 64,
            tile_size: 5,
            samples_per_pass: 1,
            ..RenderOptions::default()
        },
    );
    let (b, sb) = render_cpu(
        &scene,
        &RenderOptions {
            threads: 3,
            wave_size: 1000,
            waves_per_worker: 3,
            tile_size: 16,
            samples_per_pass: 4,
            ..RenderOptions::default()
        },
    );
    assert_eq!(sa.totals.samples, 24 * 24 * 6);
    assert_eq!(sa.totals.samples, sb.totals.samples);
    assert!(sa.totals.splats > 0 && sa.totals.shadow_rays > 0);
    assert!(a.iter().any(|p| p.max_element() > 0.0), "a black image");
    let differing = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    assert_eq!(differing, 0, "{differing} pixels differ");
}
