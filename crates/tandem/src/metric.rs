//! Image error against a reference, as the accuracy studies measure it.
//!
//! The relative mean squared error is the mean over pixels and channels of
//! `(a − b)² / (b² + ε)` with `ε = 10⁻²` (the convention of the denoising and rendering
//! literature, e.g. Rousselle et al. 2011; the `ε` keeps dark pixels from dominating), where
//! `b` is the reference. It is what `tandem compare` prints and what the error-against-time
//! tables of `docs/performance.md` report.

use glam::Vec3;

/// The `ε` of [`ImageError::relative_mse`].
pub const RELATIVE_MSE_EPSILON: f64 = 1e-2;

/// Errors of an image against a reference of the same size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageError {
    /// Mean over pixels and channels of `(a − b)² / (b² + ε)`.
    pub relative_mse: f64,
    /// Mean over pixels and channels of `(a − b)²`.
    pub mse: f64,
    /// Mean of the image over the mean of the reference (all channels).
    pub mean_ratio: f64,
}

/// The errors of `image` against `reference` (pixel for pixel, the same length); `None` when
/// the lengths differ or the images are empty. Non-finite pixels make the errors infinite
/// rather than being skipped.
pub fn image_error(image: &[Vec3], reference: &[Vec3]) -> Option<ImageError> {
    if image.len() != reference.len() || image.is_empty() {
        return None;
    }
    let (mut rel, mut sq, mut sum_a, mut sum_b) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (a, b) in image.iter().zip(reference) {
        for c in 0..3 {
            let (x, y) = (a[c] as f64, b[c] as f64);
            let d2 = if x.is_finite() {
                (x - y) * (x - y)
            } else {
                f64::INFINITY
            };
            rel += d2 / (y * y + RELATIVE_MSE_EPSILON);
            sq += d2;
            sum_a += x;
            sum_b += y;
        }
    }
    let n = 3.0 * image.len() as f64;
    Some(ImageError {
        relative_mse: rel / n,
        mse: sq / n,
        mean_ratio: sum_a / sum_b,
    })
}

/// The error of an image that is the mean of two independent half-images `a` and `b` (each of
/// half the samples), against a reference, split into the part that falls with samples and the
/// part that does not.
///
/// For independent halves of equal sample counts, `E[(a − b)²] / 4` is the variance of their
/// mean `x = (a + b) / 2`, so `E[(x − r)²] − E[(a − b)²] / 4` is the squared bias of `x` plus the
/// reference's own error: what no number of further samples removes. Where the halves' counts
/// differ (`n_a`, `n_b` samples), the variance of the mean is `(a − b)² · n_a n_b / (n_a + n_b)²`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorSplit {
    /// The relative MSE of the mean image against the reference (as [`ImageError`]).
    pub relative_mse: f64,
    /// Mean over pixels and channels of `|x − r|`.
    pub mean_absolute_error: f64,
    /// The part of `relative_mse` that is the image's variance, estimated from the halves.
    pub variance: f64,
    /// `relative_mse − variance`: squared bias plus the reference's own noise (an estimate,
    /// which may come out below zero where there is none).
    pub bias: f64,
    /// The standard error of `bias` (from the spread of its per-pixel terms): a bias smaller
    /// than about twice this is not distinguishable from zero.
    pub bias_standard_error: f64,
}

/// How much of the variance of the mean of the halves one pixel's squared difference `(a − b)²`
/// is: `n_a n_b / (n_a + n_b)²` (¼ for equal counts); 0 where a half has no sample.
pub fn half_weight(n_a: u64, n_b: u64) -> f64 {
    if n_a == 0 || n_b == 0 {
        return 0.0;
    }
    let (a, b) = (n_a as f64, n_b as f64);
    a * b / ((a + b) * (a + b))
}

/// The relative MSE of the mean of two half-images (rows of `width` pixels) estimated from the
/// halves alone, with no reference: the mean over pixels and channels of
/// `w (a − b)² / (min(x², x̄²) + ε)`, `w` the pixel's [`half_weight`] (`weights[i].0`), `x` the
/// halves' mean (weighted by their shares of the samples, `weights[i].1`) and `x̄` the mean of
/// `x` over the pixel's 5 × 5 neighbourhood. This is the estimate `tandem render
/// --target-error` stops on; `None` for mismatched or empty inputs.
///
/// The denominator stands in for the reference's `r² + ε`. The pixel's own `x²` alone hides a
/// firefly: one bright sample makes it as large as the difference it causes (measured: on
/// `scenes/spheres-map.toml` the estimate of path tracing stayed near 10⁻² while the true
/// relMSE fell from 25 to 0.16). Its neighbourhood dilutes the firefly ninefold, while the
/// pixel's own value keeps a dark pixel beside a bright one from borrowing the bright one's
/// denominator; the smaller of the two errs towards rendering longer. It does not see far
/// enough: on scenes whose error is a few very bright fireflies (caustics sampled by path
/// tracing) it still underestimates, 5–100× on spheres-map (`docs/accuracy.md`), where the
/// median of a 5 × 5 neighbourhood overestimated 10–60× and 16× on the Cornell box.
pub fn estimated_relative_mse(
    a: &[Vec3],
    b: &[Vec3],
    weights: &[(f64, f64)],
    width: usize,
) -> Option<f64> {
    let n = a.len();
    if n != b.len() || n != weights.len() || n == 0 || width == 0 || n / width * width != n {
        return None;
    }
    let height = n / width;
    let mean: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let s = weights[i].1;
            [0, 1, 2].map(|c| s * a[i][c] as f64 + (1.0 - s) * b[i][c] as f64)
        })
        .collect();
    let mut sum = 0.0f64;
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let mut around = [0.0f64; 3];
            let mut k = 0.0;
            for yy in y.saturating_sub(1)..(y + 2).min(height) {
                for xx in x.saturating_sub(1)..(x + 2).min(width) {
                    let m = &mean[yy * width + xx];
                    for c in 0..3 {
                        around[c] += m[c];
                    }
                    k += 1.0;
                }
            }
            for c in 0..3 {
                let own = mean[i][c] * mean[i][c];
                let local = (around[c] / k) * (around[c] / k);
                let d = a[i][c] as f64 - b[i][c] as f64;
                let term = weights[i].0 * d * d / (own.min(local) + RELATIVE_MSE_EPSILON);
                sum += if term.is_finite() {
                    term
                } else {
                    f64::INFINITY
                };
            }
        }
    }
    Some(sum / (3.0 * n as f64))
}

/// The [`ErrorSplit`] of `image` (the mean of halves `a` and `b`, per-pixel [`half_weight`]s
/// `weights[i].0`) against `reference`; `None` for mismatched or empty inputs.
pub fn error_split(
    image: &[Vec3],
    a: &[Vec3],
    b: &[Vec3],
    weights: &[(f64, f64)],
    reference: &[Vec3],
) -> Option<ErrorSplit> {
    let n = image.len();
    if n == 0 || [a.len(), b.len(), weights.len(), reference.len()] != [n; 4] {
        return None;
    }
    let (mut rel, mut abs, mut var) = (0.0f64, 0.0f64, 0.0f64);
    let (mut bias_sum, mut bias_sq) = (0.0f64, 0.0f64);
    for i in 0..n {
        for c in 0..3 {
            let (x, r) = (image[i][c] as f64, reference[i][c] as f64);
            let denominator = r * r + RELATIVE_MSE_EPSILON;
            let e = if x.is_finite() {
                (x - r) * (x - r) / denominator
            } else {
                f64::INFINITY
            };
            let d = a[i][c] as f64 - b[i][c] as f64;
            let v = weights[i].0 * d * d / denominator;
            rel += e;
            abs += (x - r).abs();
            var += v;
            bias_sum += e - v;
            bias_sq += (e - v) * (e - v);
        }
    }
    let m = 3.0 * n as f64;
    let bias = bias_sum / m;
    let spread = (bias_sq / m - bias * bias).max(0.0);
    Some(ErrorSplit {
        relative_mse: rel / m,
        mean_absolute_error: abs / m,
        variance: var / m,
        bias,
        bias_standard_error: (spread / m).sqrt(),
    })
}

/// The relative MSE of the mean of several independent reference images against the (unknown)
/// converged image, estimated from their spread: the mean over pixels and channels of
/// `s² / K / (r̄² + ε)`, `s²` the sample variance of the `K` references and `r̄` their mean.
/// `None` with fewer than two references or mismatched sizes.
pub fn reference_noise(references: &[Vec<Vec3>]) -> Option<f64> {
    let k = references.len();
    let n = references.first()?.len();
    if k < 2 || n == 0 || references.iter().any(|r| r.len() != n) {
        return None;
    }
    let mut sum = 0.0f64;
    for i in 0..n {
        for c in 0..3 {
            let values = references.iter().map(|r| r[i][c] as f64);
            let mean = values.clone().sum::<f64>() / k as f64;
            let s2 = values.map(|v| (v - mean) * (v - mean)).sum::<f64>() / (k - 1) as f64;
            sum += s2 / k as f64 / (mean * mean + RELATIVE_MSE_EPSILON);
        }
    }
    Some(sum / (3.0 * n as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_mse_follows_its_definition() {
        let reference = vec![Vec3::new(1.0, 0.0, 0.5), Vec3::splat(2.0)];
        let image = vec![Vec3::new(1.1, 0.1, 0.5), Vec3::splat(2.0)];
        let e = image_error(&image, &reference).unwrap();
        let expected = (0.01 / (1.0 + 0.01) + 0.01 / 0.01) / 6.0;
        // (The f32 inputs are not the decimals: 1.1f32 is 1.10000002….)
        assert!((e.relative_mse - expected).abs() < 1e-6, "{e:?}");
        assert!((e.mse - 0.02 / 6.0).abs() < 1e-6);
        assert!((e.mean_ratio - 7.7 / 7.5).abs() < 1e-6);
        assert_eq!(
            image_error(&reference, &reference).unwrap().relative_mse,
            0.0
        );
    }

    #[test]
    fn mismatched_or_broken_images_are_not_hidden() {
        assert!(image_error(&[Vec3::ONE], &[]).is_none());
        let e = image_error(&[Vec3::new(f32::NAN, 0.0, 0.0)], &[Vec3::ONE]).unwrap();
        assert!(e.relative_mse.is_infinite());
    }

    /// Halves of `n` pixels: truth 1 + `bias` everywhere, each half the mean of its own
    /// Gaussian-ish noise of standard deviation `sigma` (sum of uniforms), from `seed`.
    fn halves(n: usize, sigma: f64, bias: f64, seed: u64) -> (Vec<Vec3>, Vec<Vec3>) {
        let mut state = 0x9e37_79b9_7f4a_7c15u64 ^ seed;
        let mut noise = || {
            // Sum of 12 uniforms minus 6: mean 0, variance 1.
            (0..12)
                .map(|_| {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    (state >> 11) as f64 / (1u64 << 53) as f64
                })
                .sum::<f64>()
                - 6.0
        };
        let mut half = || {
            (0..n)
                .map(|_| {
                    Vec3::new(
                        (1.0 + bias + sigma * noise()) as f32,
                        (1.0 + bias + sigma * noise()) as f32,
                        (1.0 + bias + sigma * noise()) as f32,
                    )
                })
                .collect::<Vec<_>>()
        };
        (half(), half())
    }

    #[test]
    fn halves_split_error_into_variance_and_bias() {
        let n = 40_000;
        let reference = vec![Vec3::ONE; n];
        let weights = vec![(half_weight(8, 8), 0.5); n];
        for (sigma, bias) in [(0.2, 0.0), (0.2, 0.05), (0.05, 0.1)] {
            let (a, b) = halves(n, sigma, bias, 1);
            let mean: Vec<Vec3> = a.iter().zip(&b).map(|(x, y)| (*x + *y) * 0.5).collect();
            let e = error_split(&mean, &a, &b, &weights, &reference).unwrap();
            let d = 1.0 + RELATIVE_MSE_EPSILON;
            // The mean of two halves of standard deviation sigma has variance sigma²/2.
            let variance = sigma * sigma / 2.0 / d;
            let bias2 = bias * bias / d;
            assert!((e.variance / variance - 1.0).abs() < 0.03, "{e:?}");
            assert!(
                (e.relative_mse / (variance + bias2) - 1.0).abs() < 0.03,
                "{e:?}"
            );
            assert!(
                (e.bias - bias2).abs() < 4.0 * e.bias_standard_error + 1e-9,
                "{e:?}"
            );
            // The estimate without a reference sees the variance only; its denominator is the
            // noisy image's (E[1/x²] ≈ (1 + 3σ²)/μ² for relative noise σ of the mean, and the
            // smaller of the pixel's and its neighbourhood's square a little more): it errs high
            // by a few σ².
            let est = estimated_relative_mse(&a, &b, &weights, 200).unwrap();
            let mu2 = (1.0 + bias) * (1.0 + bias);
            let var = sigma * sigma / 2.0 / (mu2 + RELATIVE_MSE_EPSILON);
            let high = 1.03 + 8.0 * sigma * sigma / mu2;
            assert!(est > 0.97 * var && est < high * var, "{est} {var} {e:?}");
        }
        // A bias of 0.1 is told apart from none.
        let (a, b) = halves(n, 0.05, 0.1, 2);
        let mean: Vec<Vec3> = a.iter().zip(&b).map(|(x, y)| (*x + *y) * 0.5).collect();
        let e = error_split(&mean, &a, &b, &weights, &reference).unwrap();
        assert!(e.bias > 10.0 * e.bias_standard_error, "{e:?}");
    }

    #[test]
    fn half_weights_and_reference_noise() {
        assert_eq!(half_weight(4, 4), 0.25);
        assert_eq!(half_weight(0, 4), 0.0);
        assert!((half_weight(1, 3) - 3.0 / 16.0).abs() < 1e-12);
        let n = 20_000;
        // Four references each with standard deviation 0.1: their mean has variance 0.0025.
        let refs: Vec<Vec<Vec3>> = (0..2)
            .flat_map(|seed| {
                let (a, b) = halves(n, 0.1, 0.0, 10 + seed);
                [a, b]
            })
            .collect();
        let noise = reference_noise(&refs).unwrap();
        let expected = 0.01 / 4.0 / (1.0 + RELATIVE_MSE_EPSILON);
        assert!(
            (noise / expected - 1.0).abs() < 0.05,
            "{noise} vs {expected}"
        );
        assert!(reference_noise(&refs[..1]).is_none());
    }
}
