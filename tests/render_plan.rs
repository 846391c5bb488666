//! The render plan of every shipped scene: which effects it calls for, why, and what `auto`
//! picks (the rule of `RenderPlan::choose_integrator`, from the measurements in
//! docs/accuracy.md).

use tandem::scene::IntegratorKind;

/// (scene file, effects on, auto's pick); the city is loaded only where its generated OBJ is.
const SHIPPED: &[(&str, &[&str], IntegratorKind)] = &[
    (
        "scenes/cornell-box.toml",
        &["area lights"],
        IntegratorKind::Path,
    ),
    (
        "scenes/cornell-box-dof.toml",
        &["area lights", "depth of field"],
        IntegratorKind::Path,
    ),
    (
        // A baffle under the light: the camera's surfaces see 4 % of it directly, so bdpt
        // (43x sooner than pt to 1e-3).
        "scenes/cornell-box-hidden-light.toml",
        &["area lights"],
        IntegratorKind::Bidirectional,
    ),
    (
        "scenes/courtyard.toml",
        &["lights at infinity", "glossy surfaces", "delta surfaces"],
        IntegratorKind::Path,
    ),
    (
        "scenes/courtyard-portal.toml",
        &[
            "lights at infinity",
            "portals",
            "glossy surfaces",
            "delta surfaces",
        ],
        IntegratorKind::Path,
    ),
    (
        "scenes/spheres-map.toml",
        &[
            "lights at infinity",
            "glossy surfaces",
            "delta surfaces",
            "shading normals",
        ],
        // 2.4 % of the area is mirror or glass: two-way path tracing, 3.7× ahead of pt.
        IntegratorKind::TwoWay,
    ),
];

fn check(path: &std::path::Path, on: &[&str], pick: IntegratorKind) {
    let scene = tandem::scene::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let plan = tandem::plan::RenderPlan::new(&scene);
    let effects = plan.effects(&scene);
    let names: Vec<&str> = effects.iter().filter(|e| e.on).map(|e| e.name).collect();
    assert_eq!(names, on, "{}", path.display());
    for e in &effects {
        assert!(!e.why.is_empty() && !e.cost.is_empty(), "{e:?}");
    }
    let reach = probe(&scene, path);
    assert_eq!(plan.choose_integrator(reach).0, pick, "{}", path.display());
    assert_eq!(IntegratorKind::Auto.resolve(&plan, reach), pick);
}

/// The light-reach probe through a CPU tracer, as a render makes it through its own; checks
/// that its two measures are far from their thresholds either way, so that a tracer's grazing
/// ray cannot flip the choice.
fn probe(scene: &tandem::scene::Scene, path: &std::path::Path) -> Option<tandem::plan::LightReach> {
    let shading = tandem::interaction::ShadingScene::new(scene);
    let tracer = tandem::tracer::CpuTracer::new(tandem::accel::Bvh::build(
        &scene.mesh.positions,
        tandem::accel::BvhKind::default(),
    ));
    let reach = tandem::plan::LightReach::measure(&shading, &scene.settings, &tracer);
    if let Some(r) = reach {
        eprintln!(
            "{}: light reach {:.3}, mirrors and glass seen {:.4}",
            path.display(),
            r.share,
            r.delta_seen
        );
        for (value, threshold, what) in [
            (r.share, tandem::plan::HIDDEN_LIGHT_REACH, "light reach"),
            (
                r.delta_seen,
                tandem::plan::CAUSTIC_DELTA_SEEN,
                "mirrors and glass seen",
            ),
        ] {
            assert!(
                value < 0.5 * threshold || value > 2.0 * threshold,
                "{}: {what} {value} near the threshold {threshold}",
                path.display()
            );
        }
    }
    reach
}

/// Mirrors and glass count for `auto` where the camera's surfaces see them: the box with five
/// spheres of glass, mirror and gloss behind its back wall (13 % of its area, met by no path)
/// is rendered by pt, like the same box without them; one small glass or mirror sphere in
/// view is enough for two-way path tracing (measured 1.7x and 3.2x sooner than pt,
/// docs/accuracy.md).
#[test]
fn mirrors_and_glass_count_where_the_camera_s_surfaces_see_them() {
    let root = tandem::testdata::repo_root().join("tests/scenes/effects");
    for (name, pick) in [
        ("hidden-all.toml", IntegratorKind::Path),
        ("hidden-plain.toml", IntegratorKind::Path),
        ("visible-glass.toml", IntegratorKind::TwoWay),
        ("visible-mirror.toml", IntegratorKind::TwoWay),
    ] {
        let path = root.join(name);
        let scene = tandem::scene::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let plan = tandem::plan::RenderPlan::new(&scene);
        let reach = probe(&scene, &path);
        assert_eq!(plan.choose_integrator(reach).0, pick, "{name}");
    }
    // By area alone (no probe), the hidden spheres would have picked two-way.
    let scene = tandem::scene::load(&root.join("hidden-all.toml")).unwrap();
    let plan = tandem::plan::RenderPlan::new(&scene);
    assert_eq!(plan.choose_integrator(None).0, IntegratorKind::TwoWay);
}

#[test]
fn shipped_scenes_have_the_plans_and_picks_they_call_for() {
    let root = tandem::testdata::repo_root();
    for (file, on, pick) in SHIPPED {
        check(&root.join(file), on, *pick);
    }
    // The materials that turn an effect on are named.
    let scene = tandem::scene::load(&root.join("scenes/courtyard.toml")).unwrap();
    let effects = tandem::plan::RenderPlan::new(&scene).effects(&scene);
    let delta = effects.iter().find(|e| e.name == "delta surfaces").unwrap();
    assert!(delta.why.contains("water"), "{delta:?}");
}

#[test]
fn caustics_among_diffuse_walls_pick_two_way_path_tracing() {
    if tandem::testdata::shared_data("cornell-box/CornellBox-Sphere.obj").is_none() {
        return;
    }
    let root = tandem::testdata::repo_root();
    check(
        &root.join("tests/scenes/cornell-sphere-mitsuba.toml"),
        &["area lights", "delta surfaces"],
        IntegratorKind::TwoWay,
    );
    check(
        &root.join("tests/scenes/cornell-original-mitsuba.toml"),
        &["area lights"],
        IntegratorKind::Path,
    );
}

/// An effect no path meets costs nothing: the Cornell box with five spheres behind its back
/// wall renders the same image, bit for bit, whether the spheres are plain and flat or carry
/// glass, a mirror, a glossy lobe, a texture and smooth normals, and in both shading modes.
/// (Before each triangle chose its own kernel copy, one smooth object sent every flat vertex
/// through the shading-normal copy of the Lambertian kernel: a different image, 4 % slower.)
/// `scripts/plan-bench.sh` measures the speed of the same scenes.
#[test]
fn effects_no_path_meets_leave_the_image_bit_identical() {
    let root = tandem::testdata::repo_root().join("tests/scenes/effects");
    let render = |name: &str, lanes: bool| {
        let mut r = tandem::Renderer::from_path(root.join(name))
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .spp(2)
            .size(48, 48)
            .threads(2);
        r = r.options(tandem::integrator::RenderOptions {
            threads: 2,
            wide_shading: lanes,
            ..Default::default()
        });
        r.render()
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .pixels()
    };
    let plain = render("hidden-plain.toml", true);
    assert!(plain.iter().any(|p| p.x > 0.0), "the box is lit");
    for (name, lanes) in [
        ("hidden-smooth.toml", true),
        ("hidden-all.toml", true),
        ("hidden-all.toml", false),
    ] {
        let image = render(name, lanes);
        let differ = image.iter().zip(&plain).filter(|(a, b)| a != b).count();
        assert_eq!(
            differ, 0,
            "{name} (lane kernels: {lanes}): {differ} pixels differ"
        );
    }
    // The plan sees the effects all the same.
    let scene = tandem::scene::load(&root.join("hidden-all.toml")).unwrap();
    let plan = tandem::plan::RenderPlan::new(&scene);
    assert!(plan.dielectric && plan.mirror && plan.glossy && plan.textures && plan.shading_normals);
    let scene = tandem::scene::load(&root.join("hidden-plain.toml")).unwrap();
    let plan = tandem::plan::RenderPlan::new(&scene);
    assert!(
        !(plan.dielectric || plan.mirror || plan.glossy || plan.textures || plan.shading_normals)
    );
}
