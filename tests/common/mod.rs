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

/// McGuire's `CornellBox-Sphere.obj` (a mirror sphere and a glass sphere among diffuse walls)
/// with flat normals, seen as [`cornell_box_original`] is; `None` (skipping loudly) when the
/// data is absent.
pub fn cornell_box_sphere() -> Option<Scene> {
    tandem::testdata::shared_data("cornell-box/CornellBox-Sphere.obj")?;
    let toml = tandem::testdata::repo_root().join("tests/scenes/cornell-sphere-mitsuba.toml");
    Some(tandem::scene::load(&toml).unwrap())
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
        environments: environment.into_iter().collect(),
        portals: Vec::new(),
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

/// Two-sided normal quantile for a per-test significance `alpha`, by bisection on erfc.
pub fn z_critical(alpha: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if erfc(mid / std::f64::consts::SQRT_2) > alpha {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// Complementary error function (Numerical Recipes' erfcc, relative error < 1.2e-7).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    // Horner's rule from the highest coefficient (written as a fold: rustfmt takes minutes
    // over the nested form).
    let inner = [
        1.000_023_68,
        0.374_091_96,
        0.096_784_18,
        -0.186_288_06,
        0.278_868_07,
        -1.135_203_98,
        1.488_515_87,
        -0.822_152_23,
        0.170_872_77,
    ]
    .iter()
    .rev()
    .fold(0.0, |acc, &c| c + t * acc);
    let r = t * (-z * z - 1.265_512_23 + t * inner).exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

/// Two-sided Student-t quantile with `dof` degrees of freedom for significance `alpha`: the
/// normal quantile corrected by the Cornish–Fisher expansion (Abramowitz & Stegun 26.7.5),
/// within 1 % of the exact value from about 8 degrees of freedom up.
pub fn t_critical(alpha: f64, dof: f64) -> f64 {
    let z = z_critical(alpha);
    let (z3, z5, z7) = (z.powi(3), z.powi(5), z.powi(7));
    z + (z3 + z) / (4.0 * dof)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * dof * dof)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * dof.powi(3))
}

/// The means of square blocks of pixels over independent renders (replicas: other seeds) of
/// one image, with the variance of each mean estimated from the spread over the replicas.
pub struct BlockMeans {
    /// Blocks across and down.
    pub grid: (usize, usize),
    /// Per block (row-major) and channel: mean over replicas of the block's mean.
    pub mean: Vec<[f64; 3]>,
    /// Per block and channel: estimated variance of `mean`.
    pub var: Vec<[f64; 3]>,
    /// Number of replicas.
    pub replicas: usize,
}

/// [`BlockMeans`] of `images` (each `width × height`, row-major) in blocks of `block` pixels.
pub fn block_means(images: &[Vec<Vec3>], width: u32, height: u32, block: u32) -> BlockMeans {
    let (gw, gh) = ((width / block) as usize, (height / block) as usize);
    let k = images.len();
    assert!(k >= 2, "need at least two replicas");
    let mut per = vec![vec![[0.0f64; 3]; k]; gw * gh];
    for (r, img) in images.iter().enumerate() {
        assert_eq!(img.len(), (width * height) as usize);
        for by in 0..gh {
            for bx in 0..gw {
                let mut s = [0.0f64; 3];
                for y in by * block as usize..(by + 1) * block as usize {
                    for x in bx * block as usize..(bx + 1) * block as usize {
                        let p = img[y * width as usize + x];
                        for c in 0..3 {
                            s[c] += p[c] as f64;
                        }
                    }
                }
                let n = (block * block) as f64;
                per[by * gw + bx][r] = s.map(|v| v / n);
            }
        }
    }
    let mut mean = Vec::with_capacity(gw * gh);
    let mut var = Vec::with_capacity(gw * gh);
    for b in &per {
        let mut m = [0.0f64; 3];
        let mut v = [0.0f64; 3];
        for c in 0..3 {
            m[c] = b.iter().map(|x| x[c]).sum::<f64>() / k as f64;
            v[c] =
                b.iter().map(|x| (x[c] - m[c]).powi(2)).sum::<f64>() / (k as f64 - 1.0) / k as f64;
        }
        mean.push(m);
        var.push(v);
    }
    BlockMeans {
        grid: (gw, gh),
        mean,
        var,
        replicas: k,
    }
}

/// The outcome of [`compare_block_means`].
#[derive(Debug)]
pub struct Agreement {
    /// Whether every block and channel agreed.
    pub agrees: bool,
    /// The largest |t| over blocks and channels, over its own critical value.
    pub worst_ratio: f64,
    /// What the worst comparison was.
    pub worst: String,
}

/// Welch's t-test of every block and channel of `a` against `b` (`b` scaled by `scale_b`, 1
/// for the real comparison; other values show the test's power), Šidák-corrected so that the
/// whole family rejects agreeing images with probability `alpha`. Blocks where both sides
/// have no variance must agree to `1e-6` relative.
pub fn compare_block_means(a: &BlockMeans, b: &BlockMeans, scale_b: f64, alpha: f64) -> Agreement {
    assert_eq!(a.grid, b.grid);
    let tests = (a.mean.len() * 3) as f64;
    let per_test = 1.0 - (1.0 - alpha).powf(1.0 / tests);
    let (na, nb) = ((a.replicas - 1) as f64, (b.replicas - 1) as f64);
    let mut worst = (0.0f64, String::new());
    for i in 0..a.mean.len() {
        for c in 0..3 {
            let (ma, mb) = (a.mean[i][c], b.mean[i][c] * scale_b);
            let (va, vb) = (a.var[i][c], b.var[i][c] * scale_b * scale_b);
            let ratio = if va + vb > 0.0 {
                let t = (ma - mb) / (va + vb).sqrt();
                let dof = (va + vb).powi(2) / (va * va / na + vb * vb / nb).max(1e-300);
                t.abs() / t_critical(per_test, dof.max(2.0))
            } else if (ma - mb).abs() <= 1e-6 * ma.abs().max(mb.abs()).max(1e-30) {
                0.0
            } else {
                f64::INFINITY
            };
            if ratio > worst.0 || worst.1.is_empty() {
                worst = (
                    ratio,
                    format!(
                        "block ({}, {}) channel {c}: {ma:.6} ± {:.6} vs {mb:.6} ± {:.6}",
                        i % a.grid.0,
                        i / a.grid.0,
                        va.sqrt(),
                        vb.sqrt()
                    ),
                );
            }
        }
    }
    Agreement {
        agrees: worst.0 < 1.0,
        worst_ratio: worst.0,
        worst: worst.1,
    }
}

/// Renders `scene` once per seed of `seeds` with `options` on the CPU tracer; the images.
pub fn render_replicas(
    scene: &Scene,
    seeds: std::ops::Range<u64>,
    options: &RenderOptions,
) -> Vec<Vec<Vec3>> {
    let shading = ShadingScene::new(scene);
    let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    seeds
        .map(|seed| {
            let mut settings = scene.settings.clone();
            settings.seed = seed;
            let film = Film::new(settings.width, settings.height);
            let stats = render(
                &shading,
                &settings,
                &tracer,
                &film,
                options,
                &RenderControl::default(),
            );
            assert_eq!(stats.totals.nonfinite, 0, "non-finite samples");
            assert_eq!(stats.totals.nonfinite_splats, 0, "non-finite splats");
            film.image()
        })
        .collect()
}

/// SplitMix64: a small deterministic generator for the tests that resample or draw directions.
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next 64 random bits.
    #[inline(always)]
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`, 53 bits.
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `0..n`.
    #[inline(always)]
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }
}
