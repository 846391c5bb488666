//! A chi-square goodness-of-fit harness for every routine that samples directions (BSDFs,
//! lights, environment maps), after Mitsuba's `ChiSquareTest` and pbrt's sampling tests.
//!
//! The test draws `samples` directions from the routine, histograms them on the sphere in a
//! [`Chart`](crate::chi2::Chart) (cells in `(cos θ, φ)`, or log-polar cells around a lobe axis for sharp lobes),
//! integrates the routine's own density over each cell numerically (adaptive Gauss–Legendre)
//! to get the expected counts, pools the cells that expect fewer than 5 samples, and runs
//! Pearson's chi-square. It fails when the p-value is below the Šidák-corrected significance
//! `1 − (1 − α)^(1/n_tests)`, and also on: samples that are not finite unit vectors, pdfs or
//! weights that are negative or not finite, per-sample consistency errors reported by the
//! routine (e.g. `sample`'s pdf differing from `pdf`), a density integrating to more than
//! [`Chi2Config::max_integral`](crate::chi2::Chi2Config::max_integral), and samples in cells whose integrated density is zero.
//! On failure both histograms are written as a TSV file (one row per cell: chart coordinates,
//! observed, expected) under `$TANDEM_CHI2_DIR` or the system temp dir, for plotting.
//!
//! ```
//! use glam::Vec3;
//! use tandem::chi2::{chi2_test, Chi2Config, DirSample};
//! use tandem::sampling::{cosine_hemisphere, cosine_hemisphere_pdf};
//! let cfg = Chi2Config { samples: 100_000, ..Chi2Config::new("cosine") };
//! let report = chi2_test(
//!     &cfg,
//!     |u| {
//!         let d = cosine_hemisphere(glam::Vec2::new(u[0], u[1]));
//!         Ok(Some(DirSample { dir: d, pdf: cosine_hemisphere_pdf(d.z), weight: Vec3::ONE }))
//!     },
//!     |d| cosine_hemisphere_pdf(d.z),
//! );
//! assert!(report.passed(), "{report}");
//! ```

use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::f64::consts::PI;
use std::fmt;
use std::path::PathBuf;

use crate::bsdf::{Bsdf, TransportMode};
use crate::rng::SampleKey;
use crate::sampling::Frame;

/// How directions are mapped to histogram cells. Both charts cover the whole sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Chart {
    /// Cells uniform in `cos θ ∈ [−1, 1]` and `φ ∈ [0, 2π)` about the local z axis
    /// (cell area is uniform in solid angle).
    Sphere,
    /// Log-polar cells about `axis`: the polar angle θ' from the axis is mapped as
    /// `s = ln(1 + θ'/θ₀) / ln(1 + π/θ₀)`, so cells near the axis are about θ₀ wide. For
    /// near-delta lobes (roughness 1e-4, Blinn exponent 10⁴) that no `(cos θ, φ)` cell could
    /// resolve.
    Focused {
        /// Unit axis (the lobe's centre).
        axis: Vec3,
        /// Angular scale near the axis, radians.
        theta0: f32,
    },
}

/// Settings of one chi-square test.
#[derive(Clone, Debug)]
pub struct Chi2Config {
    /// Name, used in reports and the histogram file name.
    pub name: String,
    /// Number of samples drawn.
    pub samples: usize,
    /// Cells along `cos θ` (or the log-polar radius); odd so no border lies on the horizon.
    pub n_theta: usize,
    /// Cells along φ.
    pub n_phi: usize,
    /// Significance level before the Šidák correction.
    pub significance: f64,
    /// Number of tests in the suite, for the Šidák correction.
    pub n_tests: usize,
    /// Seed of the sample stream.
    pub seed: u64,
    /// How cells are laid out.
    pub chart: Chart,
    /// Largest accepted integral of the density over the sphere.
    pub max_integral: f64,
    /// Minimum expected count of a cell before it is pooled.
    pub min_expected: f64,
}

impl Chi2Config {
    /// Defaults: 1M samples, 51 × 101 cells on the sphere, α = 0.01, one test, seed 1.
    pub fn new(name: &str) -> Chi2Config {
        Chi2Config {
            name: name.to_string(),
            samples: 1_000_000,
            n_theta: 51,
            n_phi: 101,
            significance: 0.01,
            n_tests: 1,
            seed: 1,
            chart: Chart::Sphere,
            max_integral: 1.01,
            min_expected: 5.0,
        }
    }
}

/// One sample drawn by the routine under test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DirSample {
    /// Unit direction.
    pub dir: Vec3,
    /// Density per unit solid angle the routine claims for `dir`.
    pub pdf: f32,
    /// Monte Carlo weight (must be finite and non-negative).
    pub weight: Vec3,
}

/// The outcome of [`chi2_test`].
#[derive(Clone, Debug)]
pub struct Chi2Report {
    /// Test name.
    pub name: String,
    /// Pearson statistic.
    pub statistic: f64,
    /// Degrees of freedom.
    pub dof: usize,
    /// p-value of the statistic.
    pub p_value: f64,
    /// Significance the p-value must reach (after the Šidák correction).
    pub threshold: f64,
    /// Integral of the density over the sphere (expected fraction of samples returned).
    pub integral: f64,
    /// Fraction of the samples actually returned.
    pub returned: f64,
    /// Reasons for failure, empty when the test passed.
    pub failures: Vec<String>,
    /// Where the histograms were written (only on failure).
    pub histogram_file: Option<PathBuf>,
}

impl Chi2Report {
    /// Whether every check passed.
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }
}

impl fmt::Display for Chi2Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: chi2 = {:.1}, dof = {}, p = {:.3e} (threshold {:.3e}), ∫pdf = {:.5}, returned = {:.5}",
            self.name,
            self.statistic,
            self.dof,
            self.p_value,
            self.threshold,
            self.integral,
            self.returned
        )?;
        for r in &self.failures {
            write!(f, "\n  FAIL: {r}")?;
        }
        if let Some(p) = &self.histogram_file {
            write!(f, "\n  histograms: {}", p.display())?;
        }
        Ok(())
    }
}

/// Maps between directions and chart coordinates `(x, y) ∈ [0, 1]²`.
struct ChartMap {
    chart: Chart,
    frame: Frame,
    log_scale: f64,
}

impl ChartMap {
    fn new(chart: Chart) -> ChartMap {
        match chart {
            Chart::Sphere => ChartMap {
                chart,
                frame: Frame::from_normal(Vec3::Z),
                log_scale: 1.0,
            },
            Chart::Focused { axis, theta0 } => ChartMap {
                chart,
                frame: Frame::from_normal(axis.normalize()),
                log_scale: (1.0 + PI / theta0 as f64).ln(),
            },
        }
    }

    /// Chart coordinates of a unit direction.
    fn coords(&self, d: Vec3) -> (f64, f64) {
        match self.chart {
            Chart::Sphere => {
                let z = (d.z as f64).clamp(-1.0, 1.0);
                let phi = (d.y as f64).atan2(d.x as f64);
                let phi = if phi < 0.0 { phi + 2.0 * PI } else { phi };
                (0.5 * (z + 1.0), phi / (2.0 * PI))
            }
            Chart::Focused { theta0, .. } => {
                let l = self.frame.to_local(d);
                let (x, y, z) = (l.x as f64, l.y as f64, l.z as f64);
                let theta = (x * x + y * y).sqrt().atan2(z);
                let phi = y.atan2(x);
                let phi = if phi < 0.0 { phi + 2.0 * PI } else { phi };
                (
                    (1.0 + theta / theta0 as f64).ln() / self.log_scale,
                    phi / (2.0 * PI),
                )
            }
        }
    }

    /// Direction at chart coordinates, with the Jacobian dω / (dx dy).
    fn direction(&self, x: f64, y: f64) -> (Vec3, f64) {
        let phi = 2.0 * PI * y;
        match self.chart {
            Chart::Sphere => {
                let z = 2.0 * x - 1.0;
                let r = (1.0 - z * z).max(0.0).sqrt();
                let d = Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32);
                (d, 4.0 * PI)
            }
            Chart::Focused { theta0, .. } => {
                let t0 = theta0 as f64;
                let e = (x * self.log_scale).exp();
                let theta = t0 * (e - 1.0);
                let jac = theta.sin().abs() * t0 * self.log_scale * e * 2.0 * PI;
                let (st, ct) = theta.sin_cos();
                let l = Vec3::new((st * phi.cos()) as f32, (st * phi.sin()) as f32, ct as f32);
                (self.frame.to_world(l), jac)
            }
        }
    }
}

/// Gauss–Legendre nodes and weights on [0, 1], 4 points.
const GL4: [(f64, f64); 4] = [
    (0.069_431_844_202_973_71, 0.173_927_422_568_726_93),
    (0.330_009_478_207_571_87, 0.326_072_577_431_273_07),
    (0.669_990_521_792_428_1, 0.326_072_577_431_273_07),
    (0.930_568_155_797_026_3, 0.173_927_422_568_726_93),
];

fn gl_rect(f: &dyn Fn(f64, f64) -> f64, x0: f64, x1: f64, y0: f64, y1: f64) -> f64 {
    let (dx, dy) = (x1 - x0, y1 - y0);
    let mut s = 0.0;
    for &(a, wa) in &GL4 {
        for &(b, wb) in &GL4 {
            s += wa * wb * f(x0 + a * dx, y0 + b * dy);
        }
    }
    s * dx * dy
}

/// Adaptive 2D integration: split into quarters until they agree with the whole.
#[allow(clippy::too_many_arguments)]
fn adaptive(
    f: &dyn Fn(f64, f64) -> f64,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    whole: f64,
    tol: f64,
    depth: u32,
) -> f64 {
    let (xm, ym) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let q = [
        gl_rect(f, x0, xm, y0, ym),
        gl_rect(f, xm, x1, y0, ym),
        gl_rect(f, x0, xm, ym, y1),
        gl_rect(f, xm, x1, ym, y1),
    ];
    let sum: f64 = q.iter().sum();
    if depth == 0 || (sum - whole).abs() <= tol {
        return sum;
    }
    let t = 0.5 * tol;
    adaptive(f, x0, xm, y0, ym, q[0], t, depth - 1)
        + adaptive(f, xm, x1, y0, ym, q[1], t, depth - 1)
        + adaptive(f, x0, xm, ym, y1, q[2], t, depth - 1)
        + adaptive(f, xm, x1, ym, y1, q[3], t, depth - 1)
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7).
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + 7.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised upper incomplete gamma function Q(a, x) (Numerical Recipes §6.2).
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let (mut ap, mut sum) = (a, 1.0 / a);
        let mut del = sum;
        for _ in 0..10_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        (1.0 - sum * (-x + a * x.ln() - gln).exp()).clamp(0.0, 1.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        ((-x + a * x.ln() - gln).exp() * h).clamp(0.0, 1.0)
    }
}

/// p-value of a chi-square statistic with `dof` degrees of freedom.
pub fn chi2_p_value(statistic: f64, dof: usize) -> f64 {
    if dof == 0 {
        return 1.0;
    }
    gamma_q(0.5 * dof as f64, 0.5 * statistic)
}

/// Runs the test. `sample` maps three uniform numbers to a sample, `Ok(None)` for a lost
/// sample, or `Err(reason)` when the routine's own consistency checks fail; `pdf` is the
/// density per unit solid angle of `sample`'s directions (0 where it never samples).
pub fn chi2_test<S, P>(cfg: &Chi2Config, sample: S, pdf: P) -> Chi2Report
where
    S: Fn([f32; 3]) -> Result<Option<DirSample>, String> + Sync,
    P: Fn(Vec3) -> f32 + Sync,
{
    let map = ChartMap::new(cfg.chart);
    let (nt, np) = (cfg.n_theta.max(1), cfg.n_phi.max(1));
    let cells = nt * np;
    let chunk = 1 << 14;
    let n_chunks = cfg.samples.div_ceil(chunk);

    struct Acc {
        hist: Vec<u64>,
        returned: u64,
        errors: u64,
        first_errors: Vec<String>,
    }
    let merge = |mut a: Acc, b: Acc| {
        for (x, y) in a.hist.iter_mut().zip(&b.hist) {
            *x += y;
        }
        a.returned += b.returned;
        a.errors += b.errors;
        for e in b.first_errors {
            if a.first_errors.len() < 5 {
                a.first_errors.push(e);
            }
        }
        a
    };
    let empty = || Acc {
        hist: vec![0; cells],
        returned: 0,
        errors: 0,
        first_errors: Vec::new(),
    };
    let acc = (0..n_chunks)
        .into_par_iter()
        .map(|c| {
            let mut a = empty();
            let start = c * chunk;
            let end = (start + chunk).min(cfg.samples);
            for i in start..end {
                let key = SampleKey::new(cfg.seed, (i >> 20) as u32, i as u32);
                let u = [key.uniform(0), key.uniform(1), key.uniform(2)];
                let mut fail = |msg: String| {
                    a.errors += 1;
                    if a.first_errors.len() < 5 {
                        a.first_errors
                            .push(format!("sample {i} (u = {u:?}): {msg}"));
                    }
                };
                match sample(u) {
                    Err(e) => fail(e),
                    Ok(None) => {}
                    Ok(Some(s)) => {
                        if !s.dir.is_finite() || (s.dir.length() - 1.0).abs() > 1e-3 {
                            fail(format!("direction {:?} is not a finite unit vector", s.dir));
                            continue;
                        }
                        if !(s.pdf.is_finite() && s.pdf > 0.0) {
                            fail(format!("pdf {} is not finite and positive", s.pdf));
                            continue;
                        }
                        if !(s.weight.is_finite() && s.weight.min_element() >= 0.0) {
                            fail(format!("weight {:?} is negative or not finite", s.weight));
                            continue;
                        }
                        let (x, y) = map.coords(s.dir);
                        let ix = ((x * nt as f64) as usize).min(nt - 1);
                        let iy = ((y * np as f64) as usize).min(np - 1);
                        a.hist[ix * np + iy] += 1;
                        a.returned += 1;
                    }
                }
            }
            a
        })
        .reduce(empty, merge);

    // Expected counts: N ∫_cell pdf dω.
    let n = cfg.samples as f64;
    let integrand = |x: f64, y: f64| {
        let (d, jac) = map.direction(x, y);
        let p = pdf(d) as f64;
        if p.is_finite() && p > 0.0 {
            p * jac
        } else {
            0.0
        }
    };
    let expected: Vec<f64> = (0..cells)
        .into_par_iter()
        .map(|cell| {
            let (ix, iy) = (cell / np, cell % np);
            let (x0, x1) = (ix as f64 / nt as f64, (ix + 1) as f64 / nt as f64);
            let (y0, y1) = (iy as f64 / np as f64, (iy + 1) as f64 / np as f64);
            // Start from 3 × 3 pieces per cell, so that narrow features (a lobe squeezed
            // against the horizon) are seen by some node before adaptivity decides.
            let k = 3;
            let mut e = 0.0;
            for a in 0..k {
                for b in 0..k {
                    let (u0, u1) = (
                        x0 + (x1 - x0) * a as f64 / k as f64,
                        x0 + (x1 - x0) * (a + 1) as f64 / k as f64,
                    );
                    let (v0, v1) = (
                        y0 + (y1 - y0) * b as f64 / k as f64,
                        y0 + (y1 - y0) * (b + 1) as f64 / k as f64,
                    );
                    let whole = gl_rect(&integrand, u0, u1, v0, v1);
                    let tol = (1e-4 * whole).max(1e-4 / n);
                    e += n * adaptive(&integrand, u0, u1, v0, v1, whole, tol, 6);
                }
            }
            if e <= n * 1e-12 && acc.hist[cell] > 0 {
                // Samples where the quadrature saw no density: look again on a dense grid, so
                // a sliver of support narrower than the quadrature's nodes is not missed.
                let m = 64;
                let mut sum = 0.0;
                for a in 0..m {
                    for b in 0..m {
                        let (u0, u1) = (
                            x0 + (x1 - x0) * a as f64 / m as f64,
                            x0 + (x1 - x0) * (a + 1) as f64 / m as f64,
                        );
                        let (v0, v1) = (
                            y0 + (y1 - y0) * b as f64 / m as f64,
                            y0 + (y1 - y0) * (b + 1) as f64 / m as f64,
                        );
                        sum += gl_rect(&integrand, u0, u1, v0, v1);
                    }
                }
                e = n * sum;
            }
            e
        })
        .collect();

    let mut failures = Vec::new();
    if acc.errors > 0 {
        failures.push(format!(
            "{} samples failed the per-sample checks, e.g.:\n    {}",
            acc.errors,
            acc.first_errors.join("\n    ")
        ));
    }
    let integral = expected.iter().sum::<f64>() / n;
    if integral > cfg.max_integral {
        failures.push(format!(
            "pdf integrates to {integral:.5} > {}",
            cfg.max_integral
        ));
    }
    let mut zero_cells = 0u64;
    let mut stat = 0.0;
    let mut dof = 0usize;
    let (mut pool_o, mut pool_e) = (0.0, 0.0);
    for (o, &e) in acc.hist.iter().zip(&expected) {
        let o = *o as f64;
        if e <= n * 1e-12 {
            if o > 0.0 {
                zero_cells += o as u64;
            }
            continue;
        }
        if e < cfg.min_expected {
            pool_o += o;
            pool_e += e;
        } else {
            stat += (o - e) * (o - e) / e;
            dof += 1;
        }
    }
    if pool_e > 0.0 {
        stat += (pool_o - pool_e) * (pool_o - pool_e) / pool_e;
        dof += 1;
    }
    if zero_cells > 0 {
        failures.push(format!(
            "{zero_cells} samples fell in cells whose integrated pdf is zero"
        ));
    }
    let dof = dof.saturating_sub(1);
    let p_value = chi2_p_value(stat, dof);
    let threshold = 1.0 - (1.0 - cfg.significance).powf(1.0 / cfg.n_tests.max(1) as f64);
    if p_value < threshold {
        failures.push(format!(
            "p-value {p_value:.3e} below {threshold:.3e} (chi2 {stat:.1}, dof {dof})"
        ));
    }
    let mut report = Chi2Report {
        name: cfg.name.clone(),
        statistic: stat,
        dof,
        p_value,
        threshold,
        integral,
        returned: acc.returned as f64 / n,
        failures,
        histogram_file: None,
    };
    if !report.passed() {
        report.histogram_file = write_histograms(cfg, &acc.hist, &expected);
    }
    report
}

/// Relative difference `|a − b| / max(|a|, |b|)`, 0 when both are tiny.
fn rel_diff(a: f32, b: f32) -> f32 {
    let m = a.abs().max(b.abs());
    if m < 1e-12 {
        0.0
    } else {
        (a - b).abs() / m
    }
}

/// Which side of the surface a BSDF test histograms, relative to `wo`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lobes {
    /// Every direction.
    Both,
    /// Only directions on the side of `wo` (reflection); others count as lost samples.
    Reflection,
    /// Only directions on the other side (transmission).
    Transmission,
}

impl Lobes {
    fn keeps(self, wo: Vec3, wi: Vec3) -> bool {
        match self {
            Lobes::Both => true,
            Lobes::Reflection => wo.z * wi.z > 0.0,
            Lobes::Transmission => wo.z * wi.z < 0.0,
        }
    }
}

/// [`chi2_test`] on a BSDF's [`Bsdf::sample`] for the local direction `wo`, with the
/// per-sample checks every BSDF must pass: no delta samples (test those by their choice
/// frequencies instead), `sample`'s pdf equal to [`Bsdf::pdf`] and its value equal to
/// [`Bsdf::eval`] for the same direction (within the relative tolerance `tol`), and the weight
/// equal to `eval · |cos θi| / pdf`. `lobes` restricts the histogram to one side (for two
/// narrow lobes that one focused chart cannot resolve at once).
pub fn bsdf_chi2(
    cfg: &Chi2Config,
    bsdf: &Bsdf,
    wo: Vec3,
    mode: TransportMode,
    lobes: Lobes,
    tol: f32,
) -> Chi2Report {
    chi2_test(
        cfg,
        |u| {
            let Some(s) = bsdf.sample(wo, u[2], Vec2::new(u[0], u[1]), mode) else {
                return Ok(None);
            };
            if s.is_delta {
                return Err("delta sample in a histogram test".into());
            }
            if !lobes.keeps(wo, s.wi) {
                return Ok(None);
            }
            let pdf = bsdf.pdf(wo, s.wi, mode);
            if rel_diff(pdf, s.pdf) > tol {
                return Err(format!(
                    "sample pdf {} but pdf() = {pdf} at wi = {:?}",
                    s.pdf, s.wi
                ));
            }
            let f = bsdf.eval(wo, s.wi, mode);
            for c in 0..3 {
                if rel_diff(f[c], s.f[c]) > tol {
                    return Err(format!(
                        "sample value {:?} but eval() = {f:?} at wi = {:?}",
                        s.f, s.wi
                    ));
                }
            }
            let w = s.weight();
            let w_eval = f * s.wi.z.abs() / pdf;
            for c in 0..3 {
                if rel_diff(w[c], w_eval[c]) > 2.0 * tol {
                    return Err(format!("weight {w:?} but eval·cos/pdf = {w_eval:?}"));
                }
            }
            Ok(Some(DirSample {
                dir: s.wi,
                pdf: s.pdf,
                weight: w,
            }))
        },
        |wi| {
            if lobes.keeps(wo, wi) {
                bsdf.pdf(wo, wi, mode)
            } else {
                0.0
            }
        },
    )
}

/// Writes `x_lo x_hi y_lo y_hi observed expected` rows; returns the path on success.
fn write_histograms(cfg: &Chi2Config, observed: &[u64], expected: &[f64]) -> Option<PathBuf> {
    use std::fmt::Write as _;
    let dir = std::env::var_os("TANDEM_CHI2_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("tandem-chi2"));
    std::fs::create_dir_all(&dir).ok()?;
    let safe: String = cfg
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let path = dir.join(format!("{safe}.tsv"));
    let (nt, np) = (cfg.n_theta, cfg.n_phi);
    let mut s = format!(
        "# chi-square histograms for {}; chart {:?}; columns: x_lo x_hi y_lo y_hi observed expected\n",
        cfg.name, cfg.chart
    );
    for (k, (o, e)) in observed.iter().zip(expected).enumerate() {
        let (ix, iy) = (k / np, k % np);
        let _ = writeln!(
            s,
            "{:.6}\t{:.6}\t{:.6}\t{:.6}\t{o}\t{e:.3}",
            ix as f64 / nt as f64,
            (ix + 1) as f64 / nt as f64,
            iy as f64 / np as f64,
            (iy + 1) as f64 / np as f64
        );
    }
    std::fs::write(&path, s).ok()?;
    Some(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::{cosine_hemisphere, cosine_hemisphere_pdf, uniform_sphere};

    #[test]
    fn p_values_match_tables() {
        // chi2 quantiles: P(X > 3.841 | 1) = 0.05, P(X > 18.307 | 10) = 0.05,
        // P(X > 124.342 | 100) = 0.05.
        assert!((chi2_p_value(3.841, 1) - 0.05).abs() < 1e-3);
        assert!((chi2_p_value(18.307, 10) - 0.05).abs() < 1e-3);
        assert!((chi2_p_value(124.342, 100) - 0.05).abs() < 1e-3);
        assert!((chi2_p_value(1.0, 2) - (-0.5f64).exp()).abs() < 1e-9);
    }

    fn cosine(u: [f32; 3]) -> Result<Option<DirSample>, String> {
        let d = cosine_hemisphere(Vec2::new(u[0], u[1]));
        Ok(Some(DirSample {
            dir: d,
            pdf: cosine_hemisphere_pdf(d.z),
            weight: Vec3::ONE,
        }))
    }

    #[test]
    fn accepts_correct_and_rejects_wrong_sampler() {
        let cfg = Chi2Config {
            samples: 200_000,
            n_theta: 21,
            n_phi: 41,
            ..Chi2Config::new("cosine")
        };
        let ok = chi2_test(&cfg, cosine, |d| cosine_hemisphere_pdf(d.z));
        assert!(ok.passed(), "{ok}");
        assert!((ok.integral - 1.0).abs() < 1e-3, "{ok}");
        // Claims uniform-sphere density but samples cosine-weighted.
        let bad = chi2_test(
            &Chi2Config {
                name: "cosine-vs-uniform".into(),
                ..cfg.clone()
            },
            cosine,
            |_| 0.5 / std::f32::consts::PI,
        );
        assert!(!bad.passed());
        // Samples a full sphere where the pdf is zero below the horizon.
        let leak = chi2_test(
            &Chi2Config {
                name: "sphere-vs-cosine".into(),
                ..cfg.clone()
            },
            |u| {
                Ok(Some(DirSample {
                    dir: uniform_sphere(Vec2::new(u[0], u[1])),
                    pdf: 1.0,
                    weight: Vec3::ONE,
                }))
            },
            |d| cosine_hemisphere_pdf(d.z),
        );
        assert!(!leak.passed());
        assert!(leak.failures.iter().any(|f| f.contains("zero")), "{leak}");
        let _ = std::fs::remove_file(leak.histogram_file.unwrap());
    }

    #[test]
    fn focused_chart_integrates_a_narrow_lobe() {
        // A narrow cone of half-angle 1e-3 around a tilted axis, uniform in solid angle.
        let axis = Vec3::new(0.6, 0.0, 0.8);
        let frame = Frame::from_normal(axis);
        let cos_max = (1e-3f64).cos();
        let area = 2.0 * PI * (1.0 - cos_max);
        let cfg = Chi2Config {
            samples: 200_000,
            n_theta: 21,
            n_phi: 21,
            chart: Chart::Focused { axis, theta0: 2e-4 },
            ..Chi2Config::new("cone")
        };
        let r = chi2_test(
            &cfg,
            |u| {
                let z = 1.0 - u[0] as f64 * (1.0 - cos_max);
                let s = (1.0 - z * z).max(0.0).sqrt();
                let phi = 2.0 * PI * u[1] as f64;
                let l = Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, z as f32);
                Ok(Some(DirSample {
                    dir: frame.to_world(l),
                    pdf: (1.0 / area) as f32,
                    weight: Vec3::ONE,
                }))
            },
            |d| {
                let l = frame.to_local(d);
                let th = ((l.x * l.x + l.y * l.y).sqrt() as f64).atan2(l.z as f64);
                if th < 1e-3 {
                    (1.0 / area) as f32
                } else {
                    0.0
                }
            },
        );
        assert!(r.passed(), "{r}");
        assert!((r.integral - 1.0).abs() < 5e-3, "{r}");
    }
}
