//! CPU/GPU agreement: the GPU kernels answer the same questions as the CPU tracer.
//!
//! A million random rays on the Stanford bunny and the dragon, plus hard cases (rays at shared
//! vertices and edges, grazing rays, axis-aligned rays, origins far from the scene, rays starting
//! on a surface), traced by `tandem::accel::Bvh` and by `GpuTracer`:
//!
//! * hit or miss agree for every ray;
//! * the closest primitive agrees, except in a floating-point tie: the two primitives differ but
//!   each tracer's `t` is within the bound of the other's (both surfaces are at the same distance
//!   to within rounding, so either answer is right);
//! * `t` agrees within `T_ULPS` ulps of the ray's distance scale;
//! * occlusion answers are identical;
//!
//! except where the deciding hit is ill-conditioned (on an edge, in the triangle's plane, at an
//! end of the segment: see `tandem_gpu::agreement`); those are counted and bounded (none at all
//! allowed beyond 1e-4 of the random rays, 2 % of the hard cases).
//!
//! Every check runs for both node layouts (`GpuLayout::Cwbvh` and `GpuLayout::Bvh2`), and again
//! with the scene arrays split over several storage bindings (`max_binding_bytes`). Each layout
//! is compared with the CPU layout that shares its box test (`agreement::reference_kind`): the
//! CWBVH kernel with obvhs's CWBVH traversal, the binary kernel with the default Wide8.
//!
//! Without an adapter the tests print `SKIPPED: no GPU adapter` and pass, unless
//! `TANDEM_REQUIRE_GPU=1`. `TANDEM_GPU_ADAPTER=name` picks an adapter by name substring.

use std::sync::Arc;

use glam::Vec3;
use tandem::accel::{Bvh, BvhKind};
use tandem::geometry::Hit;
use tandem::tracer::{RayBatch, Tracer};
use tandem_gpu::agreement::{
    agree, hard_rays, load_obj, random_rays, reference_kind, settle_disputes, small_scene,
    Agreement, Rng,
};
use tandem_gpu::{GpuError, GpuLayout, GpuOptions, GpuTracer};

/// Prints the comparison and fails the test on any failure or too many excused rays.
fn report(a: &Agreement, what: &str, max_excused: f64) {
    eprintln!("{}", a.summary(what));
    if let Err(e) = a.verdict(what, max_excused) {
        panic!("{e}");
    }
}

/// A GPU tracer over `bvh`, or `None` (after a loud message) when no adapter exists.
fn gpu(bvh: &Arc<Bvh>, options: GpuOptions) -> Option<GpuTracer> {
    let options = GpuOptions {
        adapter: std::env::var("TANDEM_GPU_ADAPTER").ok(),
        allow_software: true,
        ..options
    };
    match GpuTracer::new(bvh.clone(), options) {
        Ok(g) => {
            eprintln!("GPU adapter: {}", g.name());
            Some(g)
        }
        Err(e @ (GpuError::NoAdapter { .. } | GpuError::SoftwareOnly { .. })) => {
            let msg = format!("SKIPPED: no GPU adapter ({e})");
            if std::env::var("TANDEM_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("{msg}; TANDEM_REQUIRE_GPU=1 makes this a failure");
            }
            eprintln!("{msg}");
            None
        }
        Err(e) => panic!("GpuTracer::new failed: {e}"),
    }
}

fn with_layout(layout: GpuLayout) -> GpuOptions {
    GpuOptions {
        layout,
        ..Default::default()
    }
}

#[test]
fn small_scene_agrees() {
    let tris = small_scene();
    for layout in GpuLayout::ALL {
        let bvh = Arc::new(Bvh::build(&tris, reference_kind(layout)));
        let Some(g) = gpu(&bvh, with_layout(layout)) else {
            return;
        };
        let (c, s) = random_rays(&tris, 100_000, 1);
        let what = format!("small scene, {layout}, random");
        report(&agree(&bvh, &g, &tris, c, s), &what, 1e-4);
        let (c, s) = hard_rays(&bvh, &tris, 5_000, 2);
        let what = format!("small scene, {layout}, hard cases");
        report(&agree(&bvh, &g, &tris, c, s), &what, 0.02);
    }
}

/// A one-triangle scene (the binary layout's root is then a leaf) and a scene whose triangles
/// all sit in one plane, on both layouts.
#[test]
fn tiny_scenes_agree() {
    let one = vec![[Vec3::ZERO, Vec3::X, Vec3::Y]];
    let flat: Vec<[Vec3; 3]> = small_scene()[12..].to_vec();
    for (name, tris) in [("one triangle", one), ("flat grid", flat)] {
        for layout in GpuLayout::ALL {
            let bvh = Arc::new(Bvh::build(&tris, reference_kind(layout)));
            let Some(g) = gpu(&bvh, with_layout(layout)) else {
                return;
            };
            let (c, s) = random_rays(&tris, 20_000, 5);
            report(
                &agree(&bvh, &g, &tris, c, s),
                &format!("{name}, {layout}, random"),
                1e-4,
            );
            let (c, s) = hard_rays(&bvh, &tris, 2_000, 6);
            report(
                &agree(&bvh, &g, &tris, c, s),
                &format!("{name}, {layout}, hard cases"),
                0.02,
            );
        }
    }
}

/// A million random rays and the hard cases on one mesh, for each layout.
fn mesh_agrees(rel: &str, seed: u64) {
    let Some(path) = tandem::testdata::shared_data(rel) else {
        return;
    };
    let tris = load_obj(&path).expect("mesh loads");
    for layout in GpuLayout::ALL {
        let bvh = Arc::new(Bvh::build(&tris, reference_kind(layout)));
        let Some(g) = gpu(&bvh, with_layout(layout)) else {
            return;
        };
        let start = std::time::Instant::now();
        let (c, s) = random_rays(&tris, 1_000_000, seed);
        report(
            &agree(&bvh, &g, &tris, c, s),
            &format!("{rel}, {layout}, random"),
            1e-4,
        );
        let (c, s) = hard_rays(&bvh, &tris, 20_000, seed + 1);
        report(
            &agree(&bvh, &g, &tris, c, s),
            &format!("{rel}, {layout}, hard cases"),
            0.02,
        );
        eprintln!(
            "{rel}, {layout}: {:.2?} in all; {:?}; {:?}",
            start.elapsed(),
            g.scene(),
            g.stats()
        );
    }
}

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn bunny_agrees() {
    mesh_agrees("meshes/stanford-bunny.obj", 10);
}

#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn dragon_agrees() {
    mesh_agrees("meshes/stanford-dragon-200k.obj", 20);
}

/// The bunny with its node and triangle arrays split over several storage bindings (the limit
/// forced down with `max_binding_bytes`): the answers still agree with the CPU, and a limit too
/// small even for the most bindings is refused with the limit and the size named.
#[test]
#[cfg_attr(
    tandem_no_shared_data,
    ignore = "needs ../shared/data, absent when this was built (TANDEM_REQUIRE_DATA=1 runs it and fails)"
)]
fn split_bindings_agree() {
    let Some(path) = tandem::testdata::shared_data("meshes/stanford-bunny.obj") else {
        return;
    };
    let tris = load_obj(&path).expect("mesh loads");
    for layout in GpuLayout::ALL {
        let bvh = Arc::new(Bvh::build(&tris, reference_kind(layout)));
        let Some(whole) = gpu(&bvh, with_layout(layout)) else {
            return;
        };
        let info = whole.scene().clone();
        drop(whole);
        let tri_bytes = info.triangles * info.triangle_bytes;
        assert!(info.nodes * info.node_bytes < tri_bytes, "{info:?}");
        // The smallest cap that holds the triangles (the larger array) in the most bindings, 4;
        // the binary layout's nodes are larger than that cap on the bunny, so they are split too.
        let cap = (info.triangles.div_ceil(4) * info.triangle_bytes) as u64;
        let options = GpuOptions {
            max_binding_bytes: Some(cap),
            ..with_layout(layout)
        };
        let Some(g) = gpu(&bvh, options) else {
            return;
        };
        let s = g.scene();
        eprintln!("{layout}: split to {cap} B per binding: {s:?}");
        assert_eq!(s.triangle_bindings, 4, "{s:?}");
        let per_binding = cap as usize / info.node_bytes;
        assert_eq!(s.node_bindings, info.nodes.div_ceil(per_binding), "{s:?}");
        if layout == GpuLayout::Bvh2 {
            assert!(s.node_bindings >= 2, "the bvh2 nodes are split: {s:?}");
        }
        let (c, s) = random_rays(&tris, 200_000, 30);
        report(
            &agree(&bvh, &g, &tris, c, s),
            &format!("bunny, {layout}, split bindings, random"),
            1e-4,
        );
        let (c, s) = hard_rays(&bvh, &tris, 5_000, 31);
        report(
            &agree(&bvh, &g, &tris, c, s),
            &format!("bunny, {layout}, split bindings, hard cases"),
            0.02,
        );
        // A cap of a fifth of the triangle array does not hold it in four bindings.
        let too_small = (tri_bytes / 5) as u64;
        let refused = GpuTracer::new(
            bvh.clone(),
            GpuOptions {
                max_binding_bytes: Some(too_small),
                allow_software: true,
                adapter: std::env::var("TANDEM_GPU_ADAPTER").ok(),
                ..with_layout(layout)
            },
        );
        match refused {
            Err(e @ GpuError::TooLarge { .. }) => {
                let msg = e.to_string();
                assert!(msg.contains("max_binding_bytes"), "{msg}");
                assert!(msg.contains(&tri_bytes.to_string()), "{msg}");
                eprintln!("refused as expected: {msg}");
            }
            Err(e) => panic!("expected TooLarge, got {e}"),
            Ok(g) => panic!("a cap of {too_small} B was accepted: {:?}", g.scene()),
        }
    }
}

/// Several workers share one driver thread; batches of every size, empty and larger than a slot
/// (so they are split), come back to the queue that sent them, in order, each with its own answers.
#[test]
fn queues_share_the_driver_and_split_big_batches() {
    let tris = small_scene();
    let bvh = Arc::new(Bvh::build(&tris, BvhKind::Cwbvh));
    let options = GpuOptions {
        batch_size: 1000,
        slots: 2,
        ..Default::default()
    };
    let Some(g) = gpu(&bvh, options) else {
        return;
    };
    std::thread::scope(|scope| {
        for w in 0..4u64 {
            let (g, bvh, tris) = (&g, &*bvh, &tris);
            scope.spawn(move || {
                let mut q = g.queue();
                let mut rng = Rng(100 + w);
                let mut expected = std::collections::VecDeque::new();
                for tag in 0..40usize {
                    let n = [0, 1, 999, 1000, 1001, 2500][rng.below(6)];
                    let (c, mut s) = random_rays(tris, n, rng.next_u64());
                    s.truncate(rng.below(n + 1));
                    let batch = RayBatch {
                        closest: c,
                        shadow: s,
                        ..Default::default()
                    };
                    let mut cpu = batch.clone();
                    cpu.hits = vec![Hit::MISS; cpu.closest.len()];
                    bvh.intersect_batch(&cpu.closest, &mut cpu.hits);
                    cpu.occluded = vec![0; cpu.shadow.len()];
                    bvh.occluded_batch(&cpu.shadow, &mut cpu.occluded);
                    expected.push_back((tag, cpu));
                    q.submit(tag, batch);
                    while q.in_flight() > 3 {
                        check(&mut q, &mut expected, (bvh, g, tris));
                    }
                }
                while q.in_flight() > 0 {
                    check(&mut q, &mut expected, (bvh, g, tris));
                }
                assert!(q.receive().is_none());
            });
        }
    });
    let st = g.stats();
    // 160 batches from the workers, plus any second looks at disputed shadow rays.
    assert!(st.batches >= 160, "{st:?}");
    assert!(!g.fell_back());
}

fn check(
    q: &mut Box<dyn tandem::tracer::TraceQueue + '_>,
    expected: &mut std::collections::VecDeque<(usize, RayBatch)>,
    (bvh, gpu, tris): (&Bvh, &GpuTracer, &[[Vec3; 3]]),
) {
    let (tag, got) = q.receive().expect("a batch in flight");
    let (etag, cpu) = expected.pop_front().expect("expected batch");
    assert_eq!(tag, etag, "batches come back in order");
    assert_eq!(got.closest, cpu.closest);
    assert_eq!(got.shadow, cpu.shadow);
    let mut a = Agreement::default();
    for (i, r) in got.closest.iter().enumerate() {
        a.compare_hit(i, r, &cpu.hits[i], &got.hits[i], tris);
    }
    for i in 0..got.shadow.len() {
        a.compare_occlusion(i, cpu.occluded[i], got.occluded[i]);
    }
    settle_disputes(
        &mut a,
        bvh,
        gpu,
        tris,
        &got.shadow,
        &cpu.occluded,
        &got.occluded,
    );
    assert!(
        a.failures.is_empty(),
        "{:?}",
        &a.failures[..a.failures.len().min(5)]
    );
}

/// A device lost mid-render: the queue answers every batch, in flight or later, on the CPU.
#[test]
fn device_loss_falls_back_to_the_cpu() {
    let tris = small_scene();
    let bvh = Arc::new(Bvh::build(&tris, BvhKind::Cwbvh));
    let options = GpuOptions {
        batch_size: 4096,
        slots: 2,
        ..Default::default()
    };
    let Some(g) = gpu(&bvh, options) else {
        return;
    };
    let mut q = g.queue();
    let mut sent = Vec::new();
    for tag in 0..30usize {
        let (c, s) = random_rays(&tris, 5000, 500 + tag as u64);
        let batch = RayBatch {
            closest: c,
            shadow: s,
            ..Default::default()
        };
        sent.push(batch.clone());
        q.submit(tag, batch);
        if tag == 10 {
            g.simulate_device_loss();
        }
    }
    let mut n = 0;
    while let Some((tag, got)) = q.receive() {
        assert_eq!(tag, n);
        let mut cpu = sent[tag].clone();
        let mut hits = vec![Hit::MISS; cpu.closest.len()];
        bvh.intersect_batch(&cpu.closest, &mut hits);
        cpu.hits = hits;
        let mut a = Agreement::default();
        for (i, r) in got.closest.iter().enumerate() {
            a.compare_hit(i, r, &cpu.hits[i], &got.hits[i], &tris);
        }
        let mut occ = vec![0; cpu.shadow.len()];
        bvh.occluded_batch(&cpu.shadow, &mut occ);
        for (i, (&c, &g)) in occ.iter().zip(&got.occluded).enumerate() {
            a.compare_occlusion(i, c, g);
        }
        settle_disputes(&mut a, &bvh, &g, &tris, &got.shadow, &occ, &got.occluded);
        assert!(
            a.failures.is_empty(),
            "{:?}",
            &a.failures[..a.failures.len().min(5)]
        );
        n += 1;
    }
    assert_eq!(n, 30, "no batch lost");
    assert!(g.fell_back(), "the loss was noticed");
    eprintln!("fell back: {:?}; {:?}", g.failure(), g.stats());
    // After the loss, the synchronous path answers on the CPU too.
    let (c, s) = random_rays(&tris, 1000, 7);
    report(&agree(&bvh, &g, &tris, c, s), "after device loss", 1e-4);
}

/// A slot larger than the device's binding limit is refused with the limit named, not a panic.
#[test]
fn too_large_batch_is_refused() {
    let tris = small_scene();
    let bvh = Arc::new(Bvh::build(&tris, BvhKind::Cwbvh));
    // Probe for an adapter with a small slot first.
    let Some(g) = gpu(&bvh, GpuOptions::default()) else {
        return;
    };
    drop(g);
    let options = GpuOptions {
        adapter: std::env::var("TANDEM_GPU_ADAPTER").ok(),
        allow_software: true,
        // 2^40 rays: 32 TiB of rays, beyond any device's binding and buffer limits.
        batch_size: 1 << 40,
        ..Default::default()
    };
    match GpuTracer::new(bvh, options) {
        Err(e @ GpuError::TooLarge { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("max_storage_buffer_binding_size"), "{msg}");
            eprintln!("refused as expected: {msg}");
        }
        Err(e) => panic!("expected TooLarge, got {e}"),
        Ok(_) => panic!("a 2^40-ray slot was accepted"),
    }
}

/// An empty scene: every ray misses and nothing is occluded.
#[test]
fn empty_scene_misses() {
    let bvh = Arc::new(Bvh::build(&[], BvhKind::Cwbvh));
    let Some(g) = gpu(&bvh, GpuOptions::default()) else {
        return;
    };
    let (c, s) = random_rays(&small_scene(), 1000, 3);
    let mut b = RayBatch {
        closest: c,
        shadow: s,
        ..Default::default()
    };
    g.trace(&mut b);
    assert!(b.hits.iter().all(|h| *h == Hit::MISS));
    assert!(b.occluded.iter().all(|&o| o == 0));
}

/// Without `allow_software`, a machine with only lavapipe refuses rather than tracing slowly.
#[test]
fn software_adapter_needs_permission() {
    let all = tandem_gpu::adapters();
    if all.is_empty() || tandem_gpu::hardware_adapter_available() {
        eprintln!("SKIPPED: needs a machine with only software adapters");
        return;
    }
    let bvh = Arc::new(Bvh::build(&small_scene(), BvhKind::Cwbvh));
    match GpuTracer::new(bvh, GpuOptions::default()) {
        Err(GpuError::SoftwareOnly { name, .. }) => eprintln!("refused {name} as expected"),
        Err(e) => panic!("expected SoftwareOnly, got {e}"),
        Ok(g) => panic!(
            "software adapter accepted without allow_software: {}",
            g.name()
        ),
    }
    assert!(!tandem_gpu::Mode::Auto.uses_gpu(&GpuOptions::default()));
}
