//! The Cornell box agrees with Mitsuba 3 on the same scene.
//!
//! `tests/reference/cornell-original-mitsuba.json` holds Mitsuba 3's `llvm_ad_rgb` render of
//! McGuire's CornellBox-Original.obj at 8192 spp (made by `scripts/mitsuba/cornell.py`): the
//! image mean and an 8×8 grid of 32×32-pixel block means, each with its standard error. Tandem
//! renders the same camera and settings with 8 independent seeds; the spread of each pixel across
//! seeds gives the standard error of every block mean, and each block and the image mean must
//! agree with the reference within a z bound Šidák-corrected for the number of comparisons.

mod common;

use common::z_critical;

use std::path::Path;

use glam::Vec3;
use tandem::accel::{Bvh, BvhKind};
use tandem::film::Film;
use tandem::integrator::{render, RenderControl, RenderOptions};
use tandem::interaction::ShadingScene;
use tandem::scene::Camera;
use tandem::tracer::CpuTracer;

fn vec3(v: &serde_json::Value) -> Vec3 {
    let a: Vec<f32> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect();
    Vec3::new(a[0], a[1], a[2])
}

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn cornell_box_agrees_with_mitsuba() {
    let Some(obj) = tandem::testdata::shared_data("cornell-box/CornellBox-Original.obj") else {
        return;
    };
    let ref_path =
        tandem::testdata::repo_root().join("tests/reference/cornell-original-mitsuba.json");
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&ref_path).expect("reference JSON")).unwrap();
    let cam = &reference["camera"];
    let settings_ref = &reference["settings"];
    assert_eq!(settings_ref["max_depth"].as_u64(), Some(8));

    let mut scene = tandem::scene::load(Path::new(&obj)).expect("Cornell box loads");
    scene.camera = Camera::look_at(
        vec3(&cam["position"]),
        vec3(&cam["target"]),
        vec3(&cam["up"]),
        cam["fov_y_degrees"].as_f64().unwrap() as f32,
    )
    .unwrap();
    let (w, h) = (
        cam["width"].as_u64().unwrap() as u32,
        cam["height"].as_u64().unwrap() as u32,
    );
    scene.settings.width = w;
    scene.settings.height = h;
    scene.settings.max_depth = 8;
    scene.settings.rr_depth = None;
    scene.settings.spp = 8;
    scene.environments.clear();

    let shading = ShadingScene::new(&scene);
    let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    let seeds = 8;
    let n = (w * h) as usize;
    let (mut sum, mut sum2) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
    for seed in 0..seeds {
        let mut settings = scene.settings.clone();
        settings.seed = 1000 + seed;
        let film = Film::new(w, h);
        let stats = render(
            &shading,
            &settings,
            &tracer,
            &film,
            &RenderOptions::default(),
            &RenderControl::default(),
        );
        assert_eq!(stats.totals.nonfinite, 0);
        for (i, p) in film.image().into_iter().enumerate() {
            sum[i] += p;
            sum2[i] += p * p;
        }
    }
    let k = seeds as f32;
    let mean: Vec<Vec3> = sum.iter().map(|s| *s / k).collect();
    // Variance of each pixel's mean over the seeds.
    let var_of_mean: Vec<Vec3> = sum2
        .iter()
        .zip(&mean)
        .map(|(s2, m)| ((*s2 / k - *m * *m) * (k / (k - 1.0))).max(Vec3::ZERO) / k)
        .collect();

    let blocks = &reference["blocks"];
    let grid = blocks["grid"].as_u64().unwrap() as usize;
    let bp = blocks["block_pixels"].as_u64().unwrap() as usize;
    assert_eq!(grid * bp, w as usize);
    let ref_means = blocks["mean_rgb"].as_array().unwrap();
    let ref_se = blocks["stderr_rgb"].as_array().unwrap();
    let tests = grid * grid * 3 + 3;
    let z_max = z_critical(1.0 - (1.0 - 0.01f64).powf(1.0 / tests as f64));
    let mut worst = (0.0f64, String::new());
    let mut check = |name: String, ours: f64, ours_se: f64, theirs: f64, theirs_se: f64| {
        let z = (ours - theirs)
            / (ours_se * ours_se + theirs_se * theirs_se)
                .sqrt()
                .max(1e-12);
        if z.abs() > worst.0 {
            worst = (z.abs(), format!("{name}: tandem {ours:.6} ± {ours_se:.6}, mitsuba {theirs:.6} ± {theirs_se:.6}, z = {z:.2}"));
        }
    };
    for by in 0..grid {
        for bx in 0..grid {
            let (mut m, mut v) = (Vec3::ZERO, Vec3::ZERO);
            for y in by * bp..(by + 1) * bp {
                for x in bx * bp..(bx + 1) * bp {
                    m += mean[y * w as usize + x];
                    v += var_of_mean[y * w as usize + x];
                }
            }
            let cnt = (bp * bp) as f32;
            let (m, se) = (m / cnt, Vec3::new(v.x.sqrt(), v.y.sqrt(), v.z.sqrt()) / cnt);
            let rm = vec3(&ref_means[by][bx]);
            let rs = vec3(&ref_se[by][bx]);
            for c in 0..3 {
                check(
                    format!("block ({bx}, {by}) channel {c}"),
                    m[c] as f64,
                    se[c] as f64,
                    rm[c] as f64,
                    rs[c] as f64,
                );
            }
        }
    }
    let img_mean = mean.iter().fold(Vec3::ZERO, |a, b| a + *b) / n as f32;
    let img_se = var_of_mean.iter().fold(Vec3::ZERO, |a, b| a + *b);
    let img_se = Vec3::new(img_se.x.sqrt(), img_se.y.sqrt(), img_se.z.sqrt()) / n as f32;
    let rm = vec3(&reference["image_mean_rgb"]);
    let rs = vec3(&reference["image_mean_rgb_stderr"]);
    for c in 0..3 {
        check(
            format!("image mean channel {c}"),
            img_mean[c] as f64,
            img_se[c] as f64,
            rm[c] as f64,
            rs[c] as f64,
        );
        // Beyond the statistics: the image means agree within 1 %.
        assert!(
            ((img_mean[c] / rm[c]) - 1.0).abs() < 0.01,
            "image mean {img_mean} vs {rm}"
        );
    }
    eprintln!("largest deviation: {} (bound {z_max:.2})", worst.1);
    assert!(
        worst.0 < z_max,
        "Tandem disagrees with Mitsuba: {} (bound {z_max:.2})",
        worst.1
    );
}
