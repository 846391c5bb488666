//! The exact film against f32 and f64 accumulation on long renders (`docs/accuracy.md`,
//! "f32 against the exact film on long renders").
//!
//! Real per-sample radiance of three pixels of the shipped Cornell box (the light, a dim wall
//! pixel, a noisy ceiling pixel beside the light: `replay_sample` of distinct sample indices)
//! is resampled with a fixed-seed generator to long streams, which are summed at once by
//! Tandem's film writer and by the accumulators other renderers use: one f32 sum, an f32
//! running mean, Kahan-compensated f32, pairwise f32, f32 sums per pass of 1024 samples added
//! into an f32 total, and one f64 sum. The truth is the exact mean of the drawn samples, from a
//! count of how often each recorded value was drawn (double-double products and sums: exact to
//! about 2⁻¹⁰⁰).
//!
//! `film_accumulation_keeps_long_renders_exact` (fast) asserts what must hold; the ignored
//! `film_precision_study` prints the tables of the document:
//!
//! ```text
//! cargo test --release -p tandem --test film_precision -- --ignored --nocapture
//! ```

mod common;

use std::hint::black_box;
use std::time::Instant;

use glam::{DVec3, Vec3};
use tandem::accel::{Bvh, BvhKind};
use tandem::film::{peak_radiance, Film, FilmWriter};
use tandem::integrator::{render, replay_sample, RenderControl, RenderOptions};
use tandem::interaction::ShadingScene;
use tandem::scene::Scene;
use tandem::tracer::CpuTracer;

/// The pixels studied, in the shipped Cornell box at its 256²: (name, x, y).
const PIXELS: [(&str, u32, u32); 3] = [
    ("light", 128, 36),
    ("dim red wall", 15, 200),
    ("ceiling by the light", 128, 12),
];

/// Samples a worker takes at a time in the two-worker split.
const CHUNK: u64 = 512;
/// Samples per pass of the per-pass accumulator.
const PASS: u64 = 1024;
/// Block of the pairwise accumulator (summed sequentially, then pairwise).
const BLOCK: u64 = 64;

use common::SplitMix64 as Rng;

fn cornell() -> Scene {
    let path = tandem::testdata::repo_root().join("scenes/cornell-box.toml");
    tandem::scene::load(&path).unwrap()
}

/// `n` samples (indices `0..n`) of each studied pixel, as the render computes them.
fn record(scene: &Scene, n: u32) -> Vec<Vec<Vec3>> {
    let shading = ShadingScene::new(scene);
    let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    let w = scene.settings.width;
    std::thread::scope(|s| {
        let jobs: Vec<_> = PIXELS
            .iter()
            .map(|&(_, x, y)| {
                let (shading, tracer, settings) = (&shading, &tracer, &scene.settings);
                s.spawn(move || {
                    (0..n)
                        .map(|k| replay_sample(shading, settings, tracer, y * w + x, k))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        jobs.into_iter().map(|j| j.join().unwrap()).collect()
    })
}

// ---------------------------------------------------------------------------------------------
// Exact reference: double-double sums of count × value.

#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// `Σ counts[i] · values[i]` per channel, exact to about 2⁻¹⁰⁰ relative, as (hi, lo).
fn exact_sums(values: &[Vec3], counts: &[u64]) -> [(f64, f64); 3] {
    std::array::from_fn(|c| {
        let (mut hi, mut lo) = (0.0f64, 0.0f64);
        for (v, &n) in values.iter().zip(counts) {
            let (a, b) = (n as f64, v[c] as f64);
            let p = a * b;
            let e = a.mul_add(b, -p);
            let (s, err) = two_sum(hi, p);
            hi = s;
            lo += err + e;
            let (s, err) = two_sum(hi, lo);
            hi = s;
            lo = err;
        }
        (hi, lo)
    })
}

/// The film's fixed-point value of one component, as `Film` documents it: rounded half away
/// from zero to the resolution.
fn fixed(v: f32, resolution: f64) -> i128 {
    (v as f64 / resolution).round() as i128
}

// ---------------------------------------------------------------------------------------------
// The accumulators.

/// Every accumulator of one pixel, fed the same stream; without `FULL` only the f32 sums (one
/// worker and two) and the f64 sum.
struct Accumulators<const FULL: bool> {
    n: u64,
    f32_sum: [f32; 3],
    /// The same samples split between two workers (alternate chunks of [`CHUNK`] samples),
    /// added at the end.
    f32_workers: [[f32; 3]; 2],
    f32_mean: [f32; 3],
    kahan: [f32; 3],
    kahan_c: [f32; 3],
    pass: [f32; 3],
    pass_total: [f32; 3],
    block: [f32; 3],
    /// Pairwise partial sums: (level, sum), levels decreasing towards the top.
    stack: Vec<(u32, [f32; 3])>,
    f64_sum: [f64; 3],
}

impl<const FULL: bool> Accumulators<FULL> {
    fn new() -> Self {
        Accumulators {
            n: 0,
            f32_sum: [0.0; 3],
            f32_workers: [[0.0; 3]; 2],
            f32_mean: [0.0; 3],
            kahan: [0.0; 3],
            kahan_c: [0.0; 3],
            pass: [0.0; 3],
            pass_total: [0.0; 3],
            block: [0.0; 3],
            stack: Vec::new(),
            f64_sum: [0.0; 3],
        }
    }

    /// Adds sample `v`, taken by worker `worker` (0 or 1) of the two-worker split.
    #[inline(always)]
    fn add(&mut self, v: Vec3, worker: usize) {
        self.n += 1;
        for c in 0..3 {
            self.f32_sum[c] += v[c];
            self.f32_workers[worker][c] += v[c];
            self.f64_sum[c] += v[c] as f64;
        }
        if !FULL {
            return;
        }
        let inv_n = 1.0 / self.n as f32;
        for c in 0..3 {
            let x = v[c];
            self.f32_mean[c] += (x - self.f32_mean[c]) * inv_n;
            let y = x - self.kahan_c[c];
            let t = self.kahan[c] + y;
            self.kahan_c[c] = (t - self.kahan[c]) - y;
            self.kahan[c] = t;
            self.pass[c] += x;
            self.block[c] += x;
        }
        if self.n & (PASS - 1) == 0 {
            for c in 0..3 {
                self.pass_total[c] += self.pass[c];
            }
            self.pass = [0.0; 3];
        }
        if self.n & (BLOCK - 1) == 0 {
            self.push_block();
        }
    }

    #[cold]
    fn push_block(&mut self) {
        let mut item = (0u32, self.block);
        self.block = [0.0; 3];
        while let Some(&(level, s)) = self.stack.last() {
            if level != item.0 {
                break;
            }
            self.stack.pop();
            item = (level + 1, std::array::from_fn(|c| s[c] + item.1[c]));
        }
        self.stack.push(item);
    }

    /// Each method's mean, in f64, per channel: (name, mean).
    fn means(&self) -> Vec<(&'static str, [f64; 3])> {
        let n = self.n as f64;
        let div = |s: [f32; 3]| s.map(|s| s as f64 / n);
        let pairwise = {
            let mut s = self.block;
            for &(_, p) in self.stack.iter().rev() {
                s = std::array::from_fn(|c| s[c] + p[c]);
            }
            s
        };
        let per_pass: [f32; 3] = std::array::from_fn(|c| self.pass_total[c] + self.pass[c]);
        let mut means = vec![("f32 sum", div(self.f32_sum))];
        if FULL {
            means.extend([
                ("f32 running mean", self.f32_mean.map(|m| m as f64)),
                ("f32 Kahan", div(self.kahan)),
                ("f32 pairwise", div(pairwise)),
                ("f32 per pass", div(per_pass)),
            ]);
        }
        means.push(("f64 sum", self.f64_sum.map(|s| s / n)));
        means
    }

    /// The two-worker split's f32 mean.
    fn split_mean(&self) -> [f64; 3] {
        let w = &self.f32_workers;
        std::array::from_fn(|c| (w[0][c] + w[1][c]) as f64 / self.n as f64)
    }
}

/// What one checkpoint of a stream measured.
#[derive(Clone, Debug)]
struct Checkpoint {
    n: u64,
    exact: [f64; 3],
    /// (method, largest relative error over the channels), Tandem's last.
    errors: Vec<(&'static str, f64)>,
    /// Growth of the f32 sum since the last checkpoint over the exact growth (smallest channel).
    f32_growth: f64,
    /// Largest relative difference of the f32 means of one worker and of two.
    f32_split: f64,
    /// Whether Tandem's raw sums equal the exact sum of the rounded samples, with one writer
    /// and with two (alternate chunks), and its images are bit-equal.
    tandem_exact: bool,
    /// Tandem's f32 image pixel against the exact mean rounded to f32, in f32 ulps.
    tandem_image_ulps: f64,
}

fn relative(m: [f64; 3], exact: [f64; 3]) -> f64 {
    (0..3)
        .filter(|&c| exact[c] != 0.0)
        .map(|c| ((m[c] - exact[c]) / exact[c]).abs())
        .fold(0.0, f64::max)
}

/// Resamples `values` to `2^max_log2` samples with seed `seed`, feeding the accumulators (all
/// of them with `FULL`) and Tandem's film (one writer, and two writers taking alternate chunks
/// of [`CHUNK`] samples), measuring at every power of two from 2¹⁰.
fn stream<const FULL: bool>(
    values: &[Vec3],
    peak: f32,
    seed: u64,
    max_log2: u32,
) -> Vec<Checkpoint> {
    let film = Film::with_peak(1, 1, peak);
    let film_split = Film::with_peak(1, 1, peak);
    let res = film.resolution();
    let q: Vec<[i128; 3]> = values
        .iter()
        .map(|v| v.to_array().map(|c| fixed(c, res)))
        .collect();
    let mut writer = FilmWriter::own(&film);
    let mut workers = [FilmWriter::own(&film_split), FilmWriter::own(&film_split)];
    let mut acc = Accumulators::<FULL>::new();
    let mut counts = vec![0u64; values.len()];
    let mut rng = Rng(seed);
    let mut out = Vec::new();
    let mut last = (0.0f64, [0.0f64; 3], [0.0f32; 3]);
    let mut done = 0u64;
    for k in 10..=max_log2 {
        let target = 1u64 << k;
        while done < target {
            let worker = ((done / CHUNK) & 1) as usize;
            let w = &mut workers[worker];
            for _ in 0..CHUNK {
                let j = rng.below(values.len());
                counts[j] += 1;
                let v = values[j];
                acc.add(v, worker);
                writer.add_sample(0, v);
                w.add_sample(0, v);
            }
            done += CHUNK;
        }
        writer.flush();
        workers.iter_mut().for_each(FilmWriter::flush);
        let dd = exact_sums(values, &counts);
        let exact = dd.map(|(hi, lo)| (hi + lo) / target as f64);
        let mut errors: Vec<_> = acc
            .means()
            .into_iter()
            .map(|(name, m)| (name, relative(m, exact)))
            .collect();
        let sums = film.sums().pixels[0];
        let tandem_mean = sums.sum.map(|s| s as f64 * res / sums.count as f64);
        errors.push(("Tandem film", relative(tandem_mean, exact)));
        let exact_fixed: [i128; 3] =
            std::array::from_fn(|c| q.iter().zip(&counts).map(|(q, &n)| q[c] * n as i128).sum());
        let tandem_exact = sums.sum == exact_fixed
            && sums.count == target
            && film_split.sums().pixels[0] == sums
            && film.image() == film_split.image();
        let image = film.image()[0];
        let tandem_image_ulps = (0..3)
            .map(|c| {
                let e = exact[c] as f32;
                ((image[c] - e) / (e.next_up() - e)).abs() as f64
            })
            .fold(0.0, f64::max);
        let growth = (0..3)
            .map(|c| {
                let de = dd[c].0 - last.1[c];
                (acc.f32_sum[c] - last.2[c]) as f64 / de
            })
            .fold(f64::INFINITY, f64::min);
        last = (target as f64, dd.map(|d| d.0), acc.f32_sum);
        out.push(Checkpoint {
            n: target,
            exact,
            errors,
            f32_growth: growth,
            f32_split: relative(acc.split_mean(), acc.means()[0].1),
            tandem_exact,
            tandem_image_ulps,
        });
    }
    out
}

/// Streams of all three pixels at once, one thread each.
fn streams<const FULL: bool>(
    samples: &[Vec<Vec3>],
    peak: f32,
    max_log2: u32,
) -> Vec<Vec<Checkpoint>> {
    std::thread::scope(|s| {
        let jobs: Vec<_> = samples
            .iter()
            .enumerate()
            .map(|(i, v)| s.spawn(move || stream::<FULL>(v, peak, 0x5eed + i as u64, max_log2)))
            .collect();
        jobs.into_iter().map(|j| j.join().unwrap()).collect()
    })
}

/// Tandem's film holding `count[i]` copies of `values[i]` (in two orders and two films), its
/// sums against the exact sum of the rounded samples, and its mean against the exact mean.
fn check_repeated(values: &[Vec3], counts: &[u64], peak: f32, what: &str) {
    let n: u64 = counts.iter().sum();
    let (forward, backward) = (Film::with_peak(1, 1, peak), Film::with_peak(1, 1, peak));
    for (v, &c) in values.iter().zip(counts) {
        forward.add_sample_repeated(0, *v, c);
    }
    for (v, &c) in values.iter().zip(counts).rev() {
        backward.add_sample_repeated(0, *v, c);
    }
    let res = forward.resolution();
    let sums = forward.sums().pixels[0];
    assert_eq!(sums.count, n);
    assert_eq!(forward.clamped_samples(), 0);
    for c in 0..3 {
        let exact_fixed: i128 = values
            .iter()
            .zip(counts)
            .map(|(v, &k)| fixed(v[c], res) * k as i128)
            .sum();
        assert_eq!(sums.sum[c], exact_fixed, "{what}: channel {c}");
    }
    assert_eq!(
        backward.sums(),
        forward.sums(),
        "{what}: order changed the sums"
    );
    let dd = exact_sums(values, counts);
    let image = forward.image()[0];
    for c in 0..3 {
        let exact = (dd[c].0 + dd[c].1) / n as f64;
        let mean = sums.sum[c] as f64 * res / n as f64;
        // The stated precision: each sample rounded to the resolution (the mean within half of
        // it), the sum read as f64 (2⁻⁵³ relative), then the image rounded to f32.
        let bound = res / 2.0 + exact.abs() * 2f64.powi(-52);
        assert!(
            (mean - exact).abs() <= bound,
            "{what}: channel {c}: mean {mean:e} for {exact:e}"
        );
        let e32 = exact as f32;
        assert!(
            (image[c] - e32).abs() <= e32.next_up() - e32,
            "{what}: channel {c}: image {} for {e32}",
            image[c]
        );
    }
}

#[test]
fn film_accumulation_keeps_long_renders_exact() {
    let start = Instant::now();
    let scene = cornell();
    let peak = peak_radiance(&scene);
    let samples = record(&scene, 512);
    // Per-sample streams to 2²⁵: f32 and f64 sums and Tandem's film, one writer and two.
    let max_log2 = 25;
    let runs = streams::<false>(&samples, peak, max_log2);
    for ((name, _, _), run) in PIXELS.iter().zip(&runs) {
        for cp in run {
            assert!(
                cp.tandem_exact,
                "{name} at {}: Tandem's sums not exact",
                cp.n
            );
            assert!(cp.tandem_image_ulps <= 1.0, "{name} at {}: {cp:?}", cp.n);
            let err = |m: &str| cp.errors.iter().find(|e| e.0 == m).unwrap().1;
            assert!(err("Tandem film") < 1e-14, "{name} at {}: {cp:?}", cp.n);
            assert!(err("f64 sum") < 1e-9, "{name} at {}: {cp:?}", cp.n);
            // Up to 2¹⁶ samples f32 is still fine; the point is what follows.
            if cp.n <= 1 << 16 {
                assert!(err("f32 sum") < 1e-3, "{name} at {}: {cp:?}", cp.n);
            }
        }
        let last = run.last().unwrap();
        eprintln!("{name}: {last:?}");
        let err = |m: &str| last.errors.iter().find(|e| e.0 == m).unwrap().1;
        // One f32 sum loses light once the sum is about 2²⁴ times the samples: at 2²⁵ samples
        // it is off by 4.5 % (the ceiling) to 35 % (the light) on these streams.
        assert!(
            err("f32 sum") > 3e-2,
            "{name}: f32 sum at 2^{max_log2} only {:e} off",
            err("f32 sum")
        );
        // Split between two workers, the f32 sums differ (by 1.3 % to 84 % at 2²⁵); Tandem's
        // are identical (checked above with `tandem_exact`).
        assert!(last.f32_split > 5e-3, "{name}: {last:?}");
    }
    // The light (samples of 17 ± 1 %) stagnates: from 2²⁴ to 2²⁵ samples its f32 sum grows by
    // a tenth of what it should (and not at all from 2²⁶, `film_precision_study`).
    let light = runs[0].last().unwrap();
    assert!(
        light.f32_growth < 0.25,
        "the light's f32 sum still grows: {light:?}"
    );
    // 2³² samples: the histogram of 2²⁰ draws, each drawn value repeated 4096 times (the film
    // adds the same integers as 4096 single adds: `add_sample_repeated`).
    for ((name, _, _), values) in PIXELS.iter().zip(&samples) {
        let mut rng = Rng(0xc0ffee);
        let mut counts = vec![0u64; values.len()];
        for _ in 0..1 << 20 {
            counts[rng.below(values.len())] += 4096;
        }
        check_repeated(values, &counts, peak, &format!("{name} at 2^32"));
    }
    eprintln!("film_precision: {:.1} s", start.elapsed().as_secs_f64());
}

// ---------------------------------------------------------------------------------------------
// The study.

/// Nanoseconds per sample added to a 256² image in pixel order by `add`, best of three.
fn ns_per_add(values: &[Vec3], mut add: impl FnMut(u32, Vec3)) -> f64 {
    let n = 1usize << 24;
    let mask = values.len() - 1;
    (0..3)
        .map(|_| {
            let t = Instant::now();
            for i in 0..n {
                add((i & 0xffff) as u32, black_box(values[i & mask]));
            }
            t.elapsed().as_secs_f64() * 1e9 / n as f64
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
#[ignore = "study: prints the tables of docs/accuracy.md (about 15 minutes on 2 shared cores)"]
fn film_precision_study() {
    let scene = cornell();
    let peak = peak_radiance(&scene);
    let k = 4096;
    let t = Instant::now();
    let samples = record(&scene, k);
    println!("film exponent {}", Film::with_peak(1, 1, peak).exponent());
    println!(
        "recorded {k} samples of each pixel in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    for ((name, x, y), v) in PIXELS.iter().zip(&samples) {
        let g: Vec<f64> = v.iter().map(|p| p.as_dvec3().element_sum() / 3.0).collect();
        let m = g.iter().sum::<f64>() / g.len() as f64;
        let sd = (g.iter().map(|x| (x - m).powi(2)).sum::<f64>() / g.len() as f64).sqrt();
        let zeros = g.iter().filter(|&&x| x == 0.0).count();
        let max = g.iter().copied().fold(0.0, f64::max);
        let mean: DVec3 = v.iter().map(|p| p.as_dvec3()).sum::<DVec3>() / v.len() as f64;
        println!(
            "{name} ({x}, {y}): mean {mean:.4}, cv {:.2}, max/mean {:.1}, {:.0} % zeros",
            sd / m,
            max / m,
            100.0 * zeros as f64 / g.len() as f64
        );
    }
    let t = Instant::now();
    let max_log2 = std::env::var("TANDEM_FILM_STUDY_LOG2").map_or(32, |v| v.parse().unwrap());
    let runs = streams::<true>(&samples, peak, max_log2);
    println!("streams to 2^32 in {:.0} s\n", t.elapsed().as_secs_f64());
    let methods: Vec<&str> = runs[0][0].errors.iter().map(|e| e.0).collect();
    for ((name, _, _), run) in PIXELS.iter().zip(&runs) {
        println!("{name}: relative error of the mean (largest channel)");
        println!(
            "| samples | {} | f32 growth | f32 1 vs 2 workers | Tandem exact |",
            methods.join(" | ")
        );
        println!("|---|{}---|---|---|", "---|".repeat(methods.len()));
        for cp in run.iter().filter(|c| c.n.trailing_zeros() & 1 == 0) {
            let errs: Vec<String> = cp.errors.iter().map(|e| format!("{:.1e}", e.1)).collect();
            println!(
                "| 2^{} | {} | {:.3} | {:.1e} | {} |",
                cp.n.trailing_zeros(),
                errs.join(" | "),
                cp.f32_growth,
                cp.f32_split,
                cp.tandem_exact
            );
        }
        let stagnant = run.iter().find(|c| c.f32_growth < 0.5);
        if let Some(c) = stagnant {
            let per_sample = c.exact.iter().copied().fold(0.0, f64::max);
            println!(
                "f32 sum grows < half as it should from 2^{} (mean {per_sample:.3e}, sum/mean {:.2e} = 2^{:.1})\n",
                c.n.trailing_zeros(),
                c.n as f64,
                (c.n as f64).log2()
            );
        }
    }
    // Worst over the three pixels, for the summary table.
    println!("worst over the pixels:");
    println!("| samples | {} |", methods.join(" | "));
    for i in 0..runs[0].len() {
        if runs[0][i].n.trailing_zeros() & 1 != 0 {
            continue;
        }
        let errs: Vec<String> = (0..methods.len())
            .map(|m| {
                let w = runs.iter().map(|r| r[i].errors[m].1).fold(0.0, f64::max);
                format!("{w:.1e}")
            })
            .collect();
        println!(
            "| 2^{} | {} |",
            runs[0][i].n.trailing_zeros(),
            errs.join(" | ")
        );
    }

    // Time per sample added.
    let values: Vec<Vec3> = samples.iter().flatten().copied().collect();
    let values = &values[..values.len().next_power_of_two() / 2];
    let mut f32_img = vec![Vec3::ZERO; 1 << 16];
    let f32_ns = ns_per_add(values, |p, v| f32_img[p as usize] += v);
    black_box(&f32_img);
    let mut f64_img = vec![DVec3::ZERO; 1 << 16];
    let f64_ns = ns_per_add(values, |p, v| f64_img[p as usize] += v.as_dvec3());
    black_box(&f64_img);
    let mut kahan = vec![(Vec3::ZERO, Vec3::ZERO); 1 << 16];
    let kahan_ns = ns_per_add(values, |p, v| {
        let (s, c) = &mut kahan[p as usize];
        let y = v - *c;
        let t = *s + y;
        *c = (t - *s) - y;
        *s = t;
    });
    black_box(&kahan);
    let film = Film::with_peak(256, 256, peak);
    let own_ns = {
        let mut w = FilmWriter::own(&film);
        ns_per_add(values, |p, v| w.add_sample(p, v))
    };
    let shared_ns = ns_per_add(values, |p, v| film.add_sample(p, v));
    // A real render, one thread, for the time of a sample.
    let shading = ShadingScene::new(&scene);
    let tracer = CpuTracer::new(Bvh::build(&scene.mesh.positions, BvhKind::default()));
    let mut settings = scene.settings.clone();
    settings.spp = 4;
    let render_ns = (0..2)
        .map(|_| {
            let film = Film::with_peak(256, 256, peak);
            let options = RenderOptions {
                threads: 1,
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
            1e9 / stats.samples_per_second()
        })
        .fold(f64::INFINITY, f64::min);
    println!("\ntime per sample added to a 256² image, one thread (best of 3 × 2^24):");
    println!("| accumulator | ns per sample | share of a pt sample ({render_ns:.0} ns) |");
    println!("|---|---|---|");
    for (name, ns) in [
        ("f32 sum", f32_ns),
        ("f32 Kahan", kahan_ns),
        ("f64 sum", f64_ns),
        ("Tandem, worker's own sums (renders)", own_ns),
        ("Tandem, shared atomic film", shared_ns),
    ] {
        println!("| {name} | {ns:.2} | {:.2} % |", 100.0 * ns / render_ns);
    }
}
