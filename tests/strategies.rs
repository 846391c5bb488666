//! The strategy images of the bidirectional techniques (`--strategies`,
//! `integrator::strategies`): the weighted images sum to the technique's image, recording them
//! changes no bit of it, and on the diffuse Cornell box, where every strategy can sample every
//! path, each unweighted image of a path length agrees with the path tracer's light of that
//! length (its image at that depth limit less its image at one segment fewer), by per-block
//! Welch tests over independent seeds (`tests/common`), with the power to see a 5 % bias (25 %
//! where only BSDF sampling finds the light).

mod common;

use std::sync::Arc;

use common::*;
use glam::Vec3;
use tandem::accel::{Bvh, BvhKind};
use tandem::film::Film;
use tandem::integrator::strategies::{StrategyImage, StrategyImages};
use tandem::integrator::{render, RenderControl, RenderOptions};
use tandem::interaction::ShadingScene;
use tandem::scene::{IntegratorKind, Scene};
use tandem::tracer::CpuTracer;

const ALPHA: f64 = 1e-3;

fn cornell(size: u32, spp: u32, max_depth: u32, integrator: IntegratorKind) -> Scene {
    let path = tandem::testdata::repo_root().join("scenes/cornell-box.toml");
    let mut scene = tandem::scene::load(&path).unwrap();
    scene.settings.width = size;
    scene.settings.height = size;
    scene.settings.spp = spp;
    scene.settings.max_depth = max_depth;
    scene.settings.rr_depth = None;
    scene.settings.integrator = integrator;
    scene
}

/// Renders `scene` with seed `seed`, recording strategies when `record`: the image, and the
/// strategy images.
fn render_recorded(scene: &Scene, seed: u64, record: bool) -> (Vec<Vec3>, Vec<StrategyImage>) {
    let shading = ShadingScene::new(scene);
    let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    let mut settings = scene.settings.clone();
    settings.seed = seed;
    let film = Film::new(settings.width, settings.height);
    let si = record.then(|| {
        Arc::new(StrategyImages::new(
            settings.width,
            settings.height,
            settings.max_depth,
        ))
    });
    let options = RenderOptions {
        threads: 2,
        wave_size: 1024,
        strategies: si.clone(),
        ..RenderOptions::default()
    };
    let stats = render(
        &shading,
        &settings,
        &tracer,
        &film,
        &options,
        &RenderControl::default(),
    );
    assert_eq!(stats.totals.nonfinite, 0);
    let images = si.map_or_else(Vec::new, |si| si.images(&film));
    (film.image(), images)
}

#[test]
fn weighted_strategies_sum_to_the_image_and_recording_changes_nothing() {
    for technique in [
        IntegratorKind::Bidirectional,
        IntegratorKind::TwoWay,
        IntegratorKind::Combinatorial,
    ] {
        let scene = cornell(24, 8, 5, technique);
        let (plain, none) = render_recorded(&scene, 7, false);
        assert!(none.is_empty());
        let (image, strategies) = render_recorded(&scene, 7, true);
        assert_eq!(
            plain, image,
            "{technique}: recording the strategies changed the image"
        );
        let lengths: std::collections::BTreeSet<u32> =
            strategies.iter().map(StrategyImage::length).collect();
        assert_eq!(lengths.into_iter().collect::<Vec<_>>(), [1, 2, 3, 4, 5]);
        if technique == IntegratorKind::TwoWay {
            assert!(
                strategies.iter().all(|s| s.s <= 1 || s.t == 1),
                "{technique}: a strategy two-way path tracing does not have"
            );
        }
        let mut worst = 0.0f32;
        for (i, &p) in image.iter().enumerate() {
            let sum: Vec3 = strategies.iter().map(|s| s.weighted[i]).sum();
            let err = (sum - p).abs().max_element() / p.max_element().max(1e-3);
            worst = worst.max(err);
        }
        eprintln!("{technique}: weighted strategies against the image: worst relative {worst:.2e}");
        assert!(
            worst < 1e-5,
            "{technique}: the strategies sum {worst} away from the image"
        );
    }
}

#[test]
fn each_unweighted_strategy_estimates_the_light_of_its_length() {
    let (size, block) = (32, 16);
    let seeds = 0..12u64;
    // The path tracer's light of exactly `k` segments, per seed.
    let pt = |k: u32| -> Vec<Vec<Vec3>> {
        seeds
            .clone()
            .map(|seed| {
                let long =
                    render_recorded(&cornell(size, 64, k, IntegratorKind::Path), seed, false).0;
                let short =
                    render_recorded(&cornell(size, 64, k - 1, IntegratorKind::Path), seed, false).0;
                long.iter().zip(&short).map(|(a, b)| *a - *b).collect()
            })
            .collect()
    };
    let bdpt: Vec<Vec<StrategyImage>> = seeds
        .clone()
        .map(|seed| {
            render_recorded(
                &cornell(size, 16, 3, IntegratorKind::Bidirectional),
                100 + seed,
                true,
            )
            .1
        })
        .collect();
    for k in 2..=3 {
        let reference = block_means(&pt(k), size, size, block);
        let whole_reference = block_means(&pt(k), size, size, size);
        for s in 0..=k {
            let t = k + 1 - s;
            let images: Vec<Vec<Vec3>> = bdpt
                .iter()
                .map(|strategies| {
                    strategies
                        .iter()
                        .find(|x| (x.s, x.t) == (s, t))
                        .unwrap_or_else(|| panic!("no strategy ({s}, {t})"))
                        .unweighted
                        .clone()
                })
                .collect();
            let blocks = compare_block_means(
                &block_means(&images, size, size, block),
                &reference,
                1.0,
                ALPHA,
            );
            eprintln!(
                "length {k}, (s, t) = ({s}, {t}): worst {} (|t| / bound {:.2})",
                blocks.worst, blocks.worst_ratio
            );
            assert!(
                blocks.agrees,
                "({s}, {t}) disagrees with pt: {}",
                blocks.worst
            );
            // Power: the whole image tells a 5 % bias, but where only BSDF sampling finds the
            // light (s = 0: a small light, rarely hit) a 25 % one.
            let whole = block_means(&images, size, size, size);
            let agrees = compare_block_means(&whole, &whole_reference, 1.0, ALPHA);
            assert!(agrees.agrees, "({s}, {t}), whole image: {}", agrees.worst);
            let detectable = if s == 0 { 0.25 } else { 0.05 };
            let biased = compare_block_means(&whole, &whole_reference, 1.0 + detectable, ALPHA);
            eprintln!(
                "  whole image: {}; scaled by {:.2}: {}",
                agrees.worst,
                1.0 + detectable,
                biased.worst
            );
            assert!(
                !biased.agrees,
                "({s}, {t}): the test cannot tell a {:.0} % bias: {}",
                100.0 * detectable,
                biased.worst
            );
        }
    }
}
