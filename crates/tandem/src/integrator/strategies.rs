//! The images of the bidirectional techniques' strategies, one pair per `(s, t)`: what each
//! strategy adds to the image with its MIS weight (`weighted`), and what it alone would
//! estimate (`unweighted`: the same contributions divided by their weights), for inspection
//! (pbrt's "visualize strategies").
//!
//! `s` counts the light subpath's vertices, `t` the eye subpath's (the lens is one), so a
//! strategy joins paths of `s + t − 1` segments: `s = 0` is an eye subpath that finds an
//! emitter (or escapes to a light at infinity), `s = 1` light sampling, `t = 1` a light vertex
//! joined to the lens, the others a vertex connection ([`super::bdpt`]).
//!
//! The weighted images of every strategy sum to the technique's image (to the rounding of
//! their sums, which are kept in `f64` here, and of the film's pixel sum, kept in `f32` while
//! a sample is traced). An unweighted image estimates the light of its path length that its
//! strategy can sample: the same as every other strategy of that length where each can sample
//! every path (diffuse scenes), less where a path has a vertex on a delta surface that the
//! strategy would have to join at. A contribution whose weight is 0 (the other strategies'
//! densities overflow) is lost from the unweighted image.
//!
//! The images assume every pixel got the same number of samples (a complete render): the
//! contributions to a pixel's own sample are divided by the mean sample count per pixel, the
//! lens connections (`t = 1`) by the light subpaths per pixel, as the film normalises its
//! splats.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

use glam::{Vec2, Vec3};

use crate::film::Film;

/// Sums per pixel and channel, `f64` added by compare-and-swap (the order of the additions,
/// and so the last bits, depend on the schedule).
struct Sums(Box<[[AtomicU64; 3]]>);

impl Sums {
    fn new(pixels: usize) -> Sums {
        Sums(
            (0..pixels)
                .map(|_| std::array::from_fn(|_| AtomicU64::new(0f64.to_bits())))
                .collect(),
        )
    }

    fn add(&self, pixel: usize, l: Vec3) {
        for (c, v) in self.0[pixel].iter().zip(l.to_array()) {
            if v == 0.0 {
                continue;
            }
            let _ = c.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |bits| {
                Some((f64::from_bits(bits) + v as f64).to_bits())
            });
        }
    }

    fn image(&self, scale: f64) -> Vec<Vec3> {
        self.0
            .iter()
            .map(|p| {
                let c = |k: usize| (f64::from_bits(p[k].load(Ordering::Relaxed)) * scale) as f32;
                Vec3::new(c(0), c(1), c(2))
            })
            .collect()
    }
}

/// The weighted and unweighted images of one strategy, as [`StrategyImages::images`] gives
/// them (row-major from the top-left, like [`Film::image`]).
#[derive(Clone, Debug)]
pub struct StrategyImage {
    /// Light subpath vertices.
    pub s: u32,
    /// Eye subpath vertices (the lens included).
    pub t: u32,
    /// The strategy's contributions with their MIS weights.
    pub weighted: Vec<Vec3>,
    /// The same contributions without their weights.
    pub unweighted: Vec<Vec3>,
}

impl StrategyImage {
    /// Segments of the paths the strategy joins.
    pub fn length(&self) -> u32 {
        self.s + self.t - 1
    }
}

/// Collects the contributions of every strategy of paths up to `max_length` segments during a
/// render (`RenderOptions::strategies`); strategies that contribute nothing take no memory.
/// Memory: 48 bytes per pixel for each strategy that contributes.
pub struct StrategyImages {
    width: u32,
    height: u32,
    max_length: u32,
    /// Per strategy (see [`StrategyImages::index`]): the weighted and unweighted sums.
    sums: Vec<OnceLock<[Sums; 2]>>,
}

impl std::fmt::Debug for StrategyImages {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StrategyImages")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("max_length", &self.max_length)
            .finish_non_exhaustive()
    }
}

impl StrategyImages {
    /// The most segments a path of a recorded strategy may have: the strategies of every length
    /// up to `max_length` are `(max_length² + 3 max_length) / 2` image pairs at most.
    pub const MAX_LENGTH: u32 = 16;

    /// An empty collection for a `width × height` render, recording paths of 1 to
    /// `max_length` segments (clamped to 1..=[`StrategyImages::MAX_LENGTH`]).
    pub fn new(width: u32, height: u32, max_length: u32) -> StrategyImages {
        let max_length = max_length.clamp(1, Self::MAX_LENGTH);
        let count = Self::offset(max_length + 1);
        StrategyImages {
            width,
            height,
            max_length,
            sums: (0..count).map(|_| OnceLock::new()).collect(),
        }
    }

    /// The longest path recorded, in segments.
    pub fn max_length(&self) -> u32 {
        self.max_length
    }

    /// Index of the first strategy of paths of `length` segments: those of length `k` are
    /// `s = 0 ..= k` (`t = k + 1 − s ≥ 1`), `k + 1` of them.
    fn offset(length: u32) -> usize {
        (1..length).map(|k| k as usize + 1).sum()
    }

    fn index(&self, s: u32, t: u32) -> Option<usize> {
        let length = (s + t).checked_sub(1)?;
        (t >= 1 && (1..=self.max_length).contains(&length))
            .then(|| Self::offset(length) + s as usize)
    }

    /// Records a contribution `weighted` of strategy `(s, t)` with MIS weight `w`, at film
    /// position `raster` (pixels); ignored outside the film, for a path longer than recorded,
    /// or where it is not finite.
    pub(crate) fn add(&self, s: u32, t: u32, raster: Vec2, weighted: Vec3, w: f32) {
        let Some(i) = self.index(s, t) else {
            return;
        };
        if !(raster.x >= 0.0 && raster.y >= 0.0 && weighted.is_finite()) {
            return;
        }
        let (x, y) = (raster.x as u32, raster.y as u32);
        if x >= self.width || y >= self.height {
            return;
        }
        let pixel = (y * self.width + x) as usize;
        let n = (self.width * self.height) as usize;
        let [wsum, usum] = self.sums[i].get_or_init(|| [Sums::new(n), Sums::new(n)]);
        wsum.add(pixel, weighted);
        let unweighted = weighted / w;
        if w > 0.0 && unweighted.is_finite() {
            usum.add(pixel, unweighted);
        }
    }

    /// Records a contribution to the sample of `pixel` (row-major index).
    pub(crate) fn add_at_pixel(&self, s: u32, t: u32, pixel: u32, weighted: Vec3, w: f32) {
        let raster = Vec2::new(
            (pixel % self.width) as f32 + 0.5,
            (pixel / self.width) as f32 + 0.5,
        );
        self.add(s, t, raster, weighted, w);
    }

    /// The images of every strategy that contributed, by length and then `s`, normalised as
    /// `film` (the render's) normalises its samples and its splats.
    pub fn images(&self, film: &Film) -> Vec<StrategyImage> {
        let pixels = (self.width * self.height) as f64;
        let per_pixel = |n: u64| if n > 0 { pixels / n as f64 } else { 0.0 };
        let eye = per_pixel(film.total_samples());
        let lens = per_pixel(film.light_paths());
        let mut out = Vec::new();
        for length in 1..=self.max_length {
            for s in 0..=length {
                let t = length + 1 - s;
                let Some(i) = self.index(s, t) else { continue };
                let Some([w, u]) = self.sums[i].get() else {
                    continue;
                };
                let scale = if t == 1 { lens } else { eye };
                out.push(StrategyImage {
                    s,
                    t,
                    weighted: w.image(scale),
                    unweighted: u.image(scale),
                });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_strategy_up_to_the_length_has_its_own_index() {
        let si = StrategyImages::new(4, 4, 5);
        let mut seen = std::collections::HashSet::new();
        for length in 1..=5 {
            for s in 0..=length {
                let i = si.index(s, length + 1 - s).unwrap();
                assert!(
                    i < si.sums.len() && seen.insert(i),
                    "({s}, {})",
                    length + 1 - s
                );
            }
        }
        assert_eq!(seen.len(), si.sums.len());
        assert_eq!(si.index(0, 7), None, "length 6");
        assert_eq!(si.index(3, 0), None, "t = 0");
    }

    #[test]
    fn contributions_are_normalised_per_sample_and_per_light_path() {
        let si = StrategyImages::new(2, 1, 3);
        let film = Film::new(2, 1);
        // Four samples per pixel, one light path per sample.
        for p in 0..2 {
            for _ in 0..4 {
                film.add_sample(p, Vec3::ZERO);
            }
        }
        film.add_light_paths(8);
        si.add_at_pixel(1, 2, 1, Vec3::splat(2.0), 0.5);
        si.add(2, 1, Vec2::new(0.2, 0.7), Vec3::splat(1.0), 0.25);
        si.add(2, 1, Vec2::new(5.0, 0.5), Vec3::splat(1.0), 0.25); // outside
        si.add(0, 5, Vec2::new(0.5, 0.5), Vec3::ONE, 1.0); // too long
        let images = si.images(&film);
        assert_eq!(images.len(), 2);
        let (a, b) = (&images[0], &images[1]);
        assert_eq!((a.s, a.t, b.s, b.t), (1, 2, 2, 1));
        assert_eq!(a.weighted, [Vec3::ZERO, Vec3::splat(0.5)]);
        assert_eq!(a.unweighted, [Vec3::ZERO, Vec3::splat(1.0)]);
        assert_eq!(b.weighted, [Vec3::splat(0.25), Vec3::ZERO]);
        assert_eq!(b.unweighted, [Vec3::splat(1.0), Vec3::ZERO]);
    }
}
