//! Image error against a reference, as the accuracy studies measure it.
//!
//! The relative mean squared error is the mean over pixels and channels of
//! `(a − b)² / (b² + ε)` with `ε = 10⁻²` (the convention of the denoising and rendering
//! literature, e.g. Rousselle et al. 2011; the `ε` keeps dark pixels from dominating), where
//! `b` is the reference. It is what `tandem compare` prints and what the error-against-time
//! tables of `docs/performance.md` report.

use glam::Vec3;

/// The `ε` of [`relative_mse`].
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
}
