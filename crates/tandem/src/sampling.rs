//! Warps from the unit square to the domains the renderer samples, and discrete distributions.
//!
//! Each warp names the measure of its density: `*_pdf` returns density per unit solid angle for
//! directions and per unit area for points.

use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, PI};

use crate::lanes::Fx;

/// Cosine-weighted direction on the +z hemisphere (Malley's method on a concentric disk).
#[inline]
pub fn cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = concentric_disk(u);
    let z = (1.0 - d.x * d.x - d.y * d.y).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

/// Density of [`cosine_hemisphere`] per unit solid angle: `cos θ / π` on the +z side.
#[inline]
pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) * FRAC_1_PI
}

/// Shirley–Chiu concentric map from the square to the unit disk.
///
/// Written without branches (the octant of a random point mispredicts half the time) and with
/// polynomial sine and cosine on `[−π/4, π/4]`, which is all the map needs.
#[inline]
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    // In the octants around ±x, r = o.x and θ = π/4 · o.y/o.x; around ±y, r = o.y and
    // θ = π/2 − π/4 · o.x/o.y, whose cosine and sine are the sine and cosine of the latter.
    let x_major = o.x.abs() > o.y.abs();
    let (r, b) = if x_major { (o.x, o.y) } else { (o.y, o.x) };
    let ratio = if r != 0.0 { b / r } else { 0.0 };
    let (sin, cos) = sin_cos_quarter(0.25 * PI * ratio);
    let (c, s) = if x_major { (cos, sin) } else { (sin, cos) };
    r * Vec2::new(c, s)
}

/// `(sin x, cos x)` for `|x| ≤ π/4` by their Taylor series to the `x⁹` and `x⁸` terms (errors
/// below 2·10⁻⁹ and 3·10⁻⁸ there, under an ulp of the results).
#[inline]
fn sin_cos_quarter(x: f32) -> (f32, f32) {
    let x2 = x * x;
    let sin = x
        * (1.0
            + x2 * (-1.0 / 6.0
                + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362_880.0)))));
    let cos = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40_320.0))));
    (sin, cos)
}

/// Uniform direction on the unit sphere.
#[inline]
pub fn uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Density of [`uniform_sphere`] per unit solid angle.
pub const UNIFORM_SPHERE_PDF: f32 = 1.0 / (4.0 * PI);

/// Uniform barycentrics `(b1, b2)` on a triangle (weights of vertices 1 and 2); the density is
/// `1 / area` per unit area.
#[inline]
pub fn uniform_triangle(u: Vec2) -> (f32, f32) {
    let su = u.x.sqrt();
    let b1 = su * (1.0 - u.y);
    let b2 = su * u.y;
    (b1, b2)
}

/// Veach's power heuristic with β = 2 for a sample of density `pdf_a` competing with `pdf_b`.
#[inline]
pub fn power_heuristic(pdf_a: f32, pdf_b: f32) -> f32 {
    let a = pdf_a * pdf_a;
    let b = pdf_b * pdf_b;
    if a == 0.0 {
        return 0.0;
    }
    if !b.is_finite() {
        return 0.0;
    }
    if !a.is_finite() {
        return 1.0;
    }
    a / (a + b)
}

/// [`power_heuristic`] for `N` pairs of densities at once (the same bits lane by lane).
#[inline(always)]
pub fn power_heuristic_lanes<const N: usize>(pdf_a: Fx<N>, pdf_b: Fx<N>) -> Fx<N> {
    let a = pdf_a * pdf_a;
    let b = pdf_b * pdf_b;
    let w = a / (a + b);
    let w = Fx::<N>::select(a.is_finite(), w, Fx::<N>::splat(1.0));
    let w = Fx::<N>::select(b.is_finite(), w, Fx::<N>::splat(0.0));
    Fx::<N>::select(a.eq(Fx::<N>::splat(0.0)), Fx::<N>::splat(0.0), w)
}

/// A discrete distribution over `n` items by weight, sampled in O(1) with Walker's alias method.
#[derive(Clone, Debug, Default)]
pub struct AliasTable {
    /// Per bucket: probability of keeping the bucket, and its alias.
    buckets: Vec<(f32, u32)>,
    /// Normalised probability of each item.
    pmf: Vec<f32>,
}

impl AliasTable {
    /// Builds a table from non-negative weights. Returns `None` when no weight is positive
    /// or any weight is negative or not finite.
    pub fn new(weights: &[f32]) -> Option<AliasTable> {
        let total: f64 = weights.iter().map(|&w| w as f64).sum();
        if weights.iter().any(|w| !(w.is_finite() && *w >= 0.0))
            || total.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
        {
            return None;
        }
        let n = weights.len();
        let pmf: Vec<f32> = weights.iter().map(|&w| (w as f64 / total) as f32).collect();
        let mut scaled: Vec<f64> = weights
            .iter()
            .map(|&w| w as f64 / total * n as f64)
            .collect();
        let mut buckets = vec![(1.0f32, 0u32); n];
        let (mut small, mut large): (Vec<usize>, Vec<usize>) =
            (0..n).partition(|&i| scaled[i] < 1.0);
        while let (Some(s), Some(&l)) = (small.pop(), large.last()) {
            buckets[s] = (scaled[s] as f32, l as u32);
            scaled[l] -= 1.0 - scaled[s];
            if scaled[l] < 1.0 {
                large.pop();
                small.push(l);
            }
        }
        for i in large.into_iter().chain(small) {
            buckets[i] = (1.0, i as u32);
        }
        Some(AliasTable { buckets, pmf })
    }

    /// Samples an item from `u ∈ [0, 1)`; returns it with its probability.
    #[inline]
    pub fn sample(&self, u: f32) -> (usize, f32) {
        let n = self.buckets.len();
        let x = u * n as f32;
        let i = (x as usize).min(n - 1);
        let frac = x - i as f32;
        let (keep, alias) = self.buckets[i];
        let item = if frac < keep { i } else { alias as usize };
        (item, self.pmf[item])
    }

    /// Probability of item `i`.
    #[inline]
    pub fn pmf(&self, i: usize) -> f32 {
        self.pmf[i]
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.pmf.len()
    }

    /// Whether the table is empty (never, once built).
    pub fn is_empty(&self) -> bool {
        self.pmf.is_empty()
    }
}

/// A piecewise-constant density on `[0, 1)` with `n` equal cells of the given non-negative
/// weights (pbrt's `PiecewiseConstant1D`), sampled by inverting its CDF.
#[derive(Clone, Debug)]
pub struct PiecewiseConstant1D {
    /// Cell weights.
    func: Vec<f32>,
    /// CDF at the cell boundaries (`n + 1` values, 0 to 1).
    cdf: Vec<f32>,
    /// `∫ func` over `[0, 1)`: the mean weight.
    integral: f32,
}

impl PiecewiseConstant1D {
    /// The density of `weights` (non-negative, finite, at least one); all-zero weights give the
    /// uniform density, so every cell can still be sampled. `None` for an empty, negative or
    /// non-finite weight.
    pub fn new(weights: &[f32]) -> Option<PiecewiseConstant1D> {
        if weights.is_empty() || weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) {
            return None;
        }
        let n = weights.len();
        let total: f64 = weights.iter().map(|&w| w as f64).sum();
        let (func, total) = if total > 0.0 {
            (weights.to_vec(), total)
        } else {
            (vec![1.0; n], n as f64)
        };
        let mut cdf = Vec::with_capacity(n + 1);
        let mut acc = 0.0f64;
        cdf.push(0.0);
        for &w in &func {
            acc += w as f64;
            cdf.push((acc / total) as f32);
        }
        cdf[n] = 1.0;
        Some(PiecewiseConstant1D {
            func,
            cdf,
            integral: (total / n as f64) as f32,
        })
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.func.len()
    }

    /// Whether there are no cells (never, once built).
    pub fn is_empty(&self) -> bool {
        self.func.is_empty()
    }

    /// `∫ f` over `[0, 1)` of the weights as a step function.
    pub fn integral(&self) -> f32 {
        self.integral
    }

    /// A point `x ∈ [0, 1)` from `u ∈ [0, 1)`, its density and its cell.
    #[inline]
    pub fn sample(&self, u: f32) -> (f32, f32, usize) {
        let n = self.func.len();
        // The last boundary with cdf ≤ u, skipping empty cells.
        let i = self
            .cdf
            .partition_point(|&c| c <= u)
            .saturating_sub(1)
            .min(n - 1);
        let width = self.cdf[i + 1] - self.cdf[i];
        let du = if width > 0.0 {
            (u - self.cdf[i]) / width
        } else {
            0.0
        };
        let x = ((i as f32 + du.clamp(0.0, 1.0)) / n as f32).min(1.0 - f32::EPSILON / 2.0);
        (x, self.func[i] / self.integral, i)
    }

    /// The density at `x ∈ [0, 1)`.
    #[inline]
    pub fn pdf(&self, x: f32) -> f32 {
        let n = self.func.len();
        let i = ((x * n as f32) as usize).min(n - 1);
        self.func[i] / self.integral
    }
}

/// A piecewise-constant density on `[0, 1)²` over a grid of cells (pbrt's
/// `PiecewiseConstant2D`): rows chosen by their marginal, then a column in the row.
#[derive(Clone, Debug)]
pub struct PiecewiseConstant2D {
    /// One distribution per row, over its columns.
    rows: Vec<PiecewiseConstant1D>,
    /// Over rows, by each row's integral.
    marginal: PiecewiseConstant1D,
}

impl PiecewiseConstant2D {
    /// The density of `weights` (`width × height`, row-major, non-negative, finite); `None`
    /// when the sizes disagree or a weight is invalid.
    pub fn new(weights: &[f32], width: usize, height: usize) -> Option<PiecewiseConstant2D> {
        if width == 0 || height == 0 || weights.len() != width * height {
            return None;
        }
        let rows: Option<Vec<_>> = weights
            .chunks_exact(width)
            .map(PiecewiseConstant1D::new)
            .collect();
        let rows = rows?;
        let integrals: Vec<f32> = rows
            .iter()
            .zip(weights.chunks_exact(width))
            .map(|(r, w)| {
                if w.iter().any(|&x| x > 0.0) {
                    r.integral()
                } else {
                    0.0
                }
            })
            .collect();
        let marginal = PiecewiseConstant1D::new(&integrals)?;
        Some(PiecewiseConstant2D { rows, marginal })
    }

    /// A point `(x, y) ∈ [0, 1)²` from `u`, with its density.
    #[inline]
    pub fn sample(&self, u: Vec2) -> (Vec2, f32) {
        let (y, pdf_y, row) = self.marginal.sample(u.y);
        let (x, pdf_x, _) = self.rows[row].sample(u.x);
        (Vec2::new(x, y), pdf_x * pdf_y)
    }

    /// The density at `(x, y) ∈ [0, 1)²`.
    #[inline]
    pub fn pdf(&self, p: Vec2) -> f32 {
        let h = self.rows.len();
        let row = ((p.y * h as f32) as usize).min(h - 1);
        self.marginal.pdf(p.y) * self.rows[row].pdf(p.x)
    }
}

/// An orthonormal basis with `n` as its z axis (Duff et al. 2017, branchless).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Tangent (x axis).
    pub s: Vec3,
    /// Bitangent (y axis).
    pub t: Vec3,
    /// Normal (z axis).
    pub n: Vec3,
}

impl Frame {
    /// A frame around the unit vector `n`.
    #[inline]
    pub fn from_normal(n: Vec3) -> Frame {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let s = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let t = Vec3::new(b, sign + n.y * n.y * a, -n.y);
        Frame { s, t, n }
    }

    /// World → local.
    #[inline]
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.s), v.dot(self.t), v.dot(self.n))
    }

    /// Local → world.
    #[inline]
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        v.x * self.s + v.y * self.t + v.z * self.n
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn piecewise_constant_densities_match_their_samples() {
        use super::{PiecewiseConstant1D, PiecewiseConstant2D};
        let d = PiecewiseConstant1D::new(&[0.0, 1.0, 3.0, 0.0, 4.0]).unwrap();
        let n = 100_000;
        let mut counts = [0u32; 5];
        for i in 0..n {
            let u = (i as f32 + 0.5) / n as f32;
            let (x, pdf, cell) = d.sample(u);
            assert!((0.0..1.0).contains(&x));
            assert_eq!(cell, (x * 5.0) as usize);
            assert_eq!(pdf, d.pdf(x));
            counts[cell] += 1;
        }
        let expect = [0.0, 0.125, 0.375, 0.0, 0.5];
        for c in 0..5 {
            assert!(
                (counts[c] as f64 / n as f64 - expect[c]).abs() < 1e-3,
                "{counts:?}"
            );
        }
        // The density integrates to one.
        let integral: f32 = (0..5).map(|c| d.pdf((c as f32 + 0.5) / 5.0) / 5.0).sum();
        assert!((integral - 1.0).abs() < 1e-6);
        assert!(PiecewiseConstant1D::new(&[]).is_none());
        assert!(PiecewiseConstant1D::new(&[1.0, f32::NAN]).is_none());
        // All zero: uniform.
        assert_eq!(PiecewiseConstant1D::new(&[0.0, 0.0]).unwrap().pdf(0.7), 1.0);

        let w = [1.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.5, 0.5, 4.0];
        let d2 = PiecewiseConstant2D::new(&w, 3, 3).unwrap();
        let total: f32 = w.iter().sum();
        for i in 0..2000 {
            let u = super::Vec2::new((i as f32 * 0.618_034).fract(), (i as f32 + 0.5) / 2000.0);
            let (p, pdf) = d2.sample(u);
            let cell = (p.y * 3.0) as usize * 3 + (p.x * 3.0) as usize;
            assert!(w[cell] > 0.0, "sampled an empty cell {cell}");
            assert!((pdf - w[cell] * 9.0 / total).abs() < 1e-4, "{pdf}");
            assert!((d2.pdf(p) - pdf).abs() < 1e-5);
        }
    }

    use super::*;

    #[test]
    fn alias_table_matches_weights() {
        let w = [1.0, 0.0, 3.0, 6.0];
        let t = AliasTable::new(&w).unwrap();
        let mut counts = [0u32; 4];
        let n = 100_000;
        for i in 0..n {
            let (k, p) = t.sample((i as f32 + 0.5) / n as f32);
            assert!((p - w[k] / 10.0).abs() < 1e-6);
            counts[k] += 1;
        }
        assert_eq!(counts[1], 0);
        for k in [0, 2, 3] {
            let f = counts[k] as f32 / n as f32;
            assert!((f - w[k] / 10.0).abs() < 2e-3, "item {k}: {f}");
        }
        assert!(AliasTable::new(&[0.0, 0.0]).is_none());
        assert!(AliasTable::new(&[1.0, f32::NAN]).is_none());
    }

    #[test]
    fn frame_is_orthonormal() {
        for i in 0..1000 {
            let n = uniform_sphere(Vec2::new(
                (i as f32 + 0.5) / 1000.0,
                (i * 7 % 1000) as f32 / 1000.0,
            ));
            let f = Frame::from_normal(n);
            assert!((f.s.length() - 1.0).abs() < 1e-5);
            assert!(
                f.s.dot(f.t).abs() < 1e-5 && f.s.dot(n).abs() < 1e-5 && f.t.dot(n).abs() < 1e-5
            );
            assert!((f.s.cross(f.t) - n).length() < 1e-4);
        }
    }

    #[test]
    fn quarter_sine_and_cosine_are_accurate() {
        for i in -1000..=1000 {
            let x = i as f32 / 1000.0 * std::f32::consts::FRAC_PI_4;
            let (s, c) = sin_cos_quarter(x);
            let (ws, wc) = (x as f64).sin_cos();
            assert!((s as f64 - ws).abs() < 1.2e-7, "sin {x}: {s} vs {ws}");
            assert!((c as f64 - wc).abs() < 1.2e-7, "cos {x}: {c} vs {wc}");
        }
    }

    #[test]
    fn concentric_disk_matches_the_polar_form() {
        // The map written with branches and libm's sine and cosine, as reference.
        let reference = |u: Vec2| {
            let o = 2.0 * u - Vec2::ONE;
            if o.x == 0.0 && o.y == 0.0 {
                return Vec2::ZERO;
            }
            let (r, theta) = if o.x.abs() > o.y.abs() {
                (o.x, 0.25 * PI * (o.y / o.x))
            } else {
                (o.y, 0.5 * PI - 0.25 * PI * (o.x / o.y))
            };
            r * Vec2::new(theta.cos(), theta.sin())
        };
        for i in 0..=256 {
            for j in 0..=256 {
                let u = Vec2::new(i as f32 / 256.0, j as f32 / 256.0);
                let (a, b) = (concentric_disk(u), reference(u));
                assert!((a - b).length() < 4e-7, "{u}: {a} vs {b}");
                assert!(a.length() <= 1.0 + 1e-6, "{u}: {a}");
            }
        }
        assert_eq!(concentric_disk(Vec2::splat(0.5)), Vec2::ZERO);
    }

    #[test]
    fn cosine_hemisphere_is_on_hemisphere() {
        for i in 0..64 {
            for j in 0..64 {
                let d = cosine_hemisphere(Vec2::new(i as f32 / 64.0, j as f32 / 64.0));
                assert!((d.length() - 1.0).abs() < 1e-5 && d.z >= 0.0);
            }
        }
    }
}
