//! Counter-based random numbers keyed by (seed, pixel, sample index, dimension).
//!
//! Every random number of a render is a pure function of its key, so a render is the same at
//! any thread count, from run to run, and in CPU-only and hybrid mode: no generator state is
//! shared or carried between samples. The mixing function is SplitMix64's finaliser applied to
//! a Weyl sequence over the dimension, which passes BigCrush as a counter-based generator.

use crate::lanes::Fx;

/// The key of one sample: seed, pixel and sample index folded into 64 bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SampleKey(pub u64);

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

#[inline]
fn splitmix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl SampleKey {
    /// The key of sample `sample` of pixel `pixel` under `seed`.
    ///
    /// ```
    /// use tandem::rng::SampleKey;
    /// let k = SampleKey::new(7, 1234, 5);
    /// assert_eq!(k.uniform(3), SampleKey::new(7, 1234, 5).uniform(3));
    /// assert_ne!(k.uniform(3), k.uniform(4));
    /// ```
    #[inline]
    pub fn new(seed: u64, pixel: u32, sample: u32) -> Self {
        SampleSeed::new(seed).key(pixel, sample)
    }

    /// 32 random bits for dimension `dim`.
    #[inline]
    pub fn bits(self, dim: u32) -> u32 {
        (splitmix64(self.0.wrapping_add((dim as u64 + 1).wrapping_mul(GOLDEN))) >> 32) as u32
    }

    /// A uniform number in `[0, 1)` for dimension `dim` (24 bits of resolution, never 1).
    #[inline]
    pub fn uniform(self, dim: u32) -> f32 {
        (self.bits(dim) >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }

    /// Two uniform numbers for dimensions `dim` and `dim + 1`.
    #[inline]
    pub fn uniform2(self, dim: u32) -> glam::Vec2 {
        glam::Vec2::new(self.uniform(dim), self.uniform(dim + 1))
    }
}

impl SampleKey {
    /// The key of the light subpath of sample `sample` of pixel `pixel` under `seed`: a stream
    /// of its own, so that no dimension of a light subpath is ever a dimension of the eye
    /// subpath of the same sample, whatever the two layouts.
    #[inline]
    pub fn light(seed: u64, pixel: u32, sample: u32) -> Self {
        SampleKey::new(seed ^ LIGHT_STREAM, pixel, sample)
    }
}

/// The part of every [`SampleKey`] of a render that depends on its seed alone, mixed once:
/// `SampleSeed::new(seed).key(pixel, sample) == SampleKey::new(seed, pixel, sample)`, for loops
/// that start many samples under one seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SampleSeed(u64);

impl SampleSeed {
    /// The mixed seed `seed`.
    #[inline]
    pub fn new(seed: u64) -> Self {
        SampleSeed(splitmix64(
            seed.wrapping_mul(GOLDEN) ^ 0x5851_F42D_4C95_7F2D,
        ))
    }

    /// The key of sample `sample` of pixel `pixel`.
    #[inline]
    pub fn key(self, pixel: u32, sample: u32) -> SampleKey {
        SampleKey(splitmix64(
            self.0 ^ (((pixel as u64) << 32) | sample as u64),
        ))
    }
}

/// Mixed into the seed of the light stream ([`SampleKey::light`]).
const LIGHT_STREAM: u64 = 0x6C69_6768_7470_6174;

impl SampleKey {
    /// The key of the lens sample of the camera ray of sample `sample` of pixel `pixel` under
    /// `seed` ([`EyeDims::LENS`]): a stream of its own, so that a camera with a lens uses the
    /// same dimensions for everything else as the pinhole, whose images stay bit-identical.
    #[inline]
    pub fn lens(seed: u64, pixel: u32, sample: u32) -> Self {
        SampleKey::new(seed ^ LENS_STREAM, pixel, sample)
    }
}

/// Mixed into the seed of the lens stream ([`SampleKey::lens`]).
const LENS_STREAM: u64 = 0x6C65_6E73_7374_726D;

impl SampleKey {
    /// The key of combinatorial BDPT's choices of pooled light subpaths for the eye subpath of
    /// sample `sample` of pixel `pixel` under `seed`: a stream of its own (dimension
    /// `(depth − 1) · connections + c` picks the `c`-th light subpath joined to the vertex
    /// ending segment `depth`), so the eye subpath's other dimensions are the path tracer's.
    #[inline]
    pub fn pool(seed: u64, pixel: u32, sample: u32) -> Self {
        SampleKey::new(seed ^ POOL_STREAM, pixel, sample)
    }
}

/// Mixed into the seed of the pool-choice stream ([`SampleKey::pool`]).
const POOL_STREAM: u64 = 0x706F_6F6C_7069_636B;

/// The layout of an eye subpath's random dimensions: the camera's first
/// ([`EyeDims::PIXEL_JITTER`]), then one block of [`VertexDims::COUNT`] per vertex.
pub struct EyeDims;

impl EyeDims {
    /// The pixel jitter: two dimensions (x, y).
    pub const PIXEL_JITTER: u32 = 0;
    /// Dimensions the camera uses before the first vertex.
    pub const CAMERA: u32 = 2;
    /// The point on the lens of a thin-lens camera: two dimensions of the lens stream
    /// ([`SampleKey::lens`]), not of the eye subpath's.
    pub const LENS: u32 = 0;

    /// The block of the vertex that ends segment `depth` (the camera ray is segment 1).
    #[inline(always)]
    pub const fn vertex(depth: u32) -> VertexDims {
        VertexDims(Self::CAMERA.wrapping_add(depth.wrapping_sub(1).wrapping_mul(VertexDims::COUNT)))
    }
}

/// The layout of a light subpath's random dimensions (its own stream, [`SampleKey::light`]):
/// the emitter's first, then one block of [`VertexDims::COUNT`] per vertex.
pub struct LightDims;

impl LightDims {
    /// The choice of emitter.
    pub const EMITTER_CHOICE: u32 = 0;
    /// The point on the emitter: two dimensions.
    pub const EMITTER_POINT: u32 = 1;
    /// The emitted direction: two dimensions.
    pub const EMITTER_DIRECTION: u32 = 3;
    /// The lens point the point on the emitter is joined to: two dimensions.
    pub const EMITTER_LENS: u32 = 5;
    /// Dimensions the emitter uses before the first vertex.
    pub const EMITTER: u32 = 7;

    /// The block of the vertex that ends segment `depth` (the emitted ray is segment 1).
    #[inline(always)]
    pub const fn vertex(depth: u32) -> VertexDims {
        VertexDims(
            Self::EMITTER.wrapping_add(depth.wrapping_sub(1).wrapping_mul(VertexDims::COUNT)),
        )
    }
}

/// The random dimensions of one path vertex, named by what they drive.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VertexDims(u32);

impl VertexDims {
    /// Dimensions per vertex: light choice, light point (2), BSDF lobe, BSDF direction (2),
    /// Russian roulette, and one spare.
    pub const COUNT: u32 = 8;
    /// Offset of [`VertexDims::light_choice`] in the block.
    pub const LIGHT_CHOICE: u32 = 0;
    /// Offset of [`VertexDims::light_point`] in the block.
    pub const LIGHT_POINT: u32 = 1;
    /// Offset of [`VertexDims::bsdf_lobe`] in the block.
    pub const BSDF_LOBE: u32 = 3;
    /// Offset of [`VertexDims::bsdf_direction`] in the block.
    pub const BSDF_DIRECTION: u32 = 4;
    /// Offset of [`VertexDims::roulette`] in the block.
    pub const ROULETTE: u32 = 6;

    /// The choice of light for next-event estimation.
    #[inline(always)]
    pub const fn light_choice(self) -> u32 {
        self.0.wrapping_add(Self::LIGHT_CHOICE)
    }
    /// The point on the chosen light: two dimensions.
    #[inline(always)]
    pub const fn light_point(self) -> u32 {
        self.0.wrapping_add(Self::LIGHT_POINT)
    }
    /// The lens point a light-subpath vertex is joined to: two dimensions, the same as
    /// [`VertexDims::light_point`], which light subpaths do not use (they never sample a
    /// light).
    #[inline(always)]
    pub const fn lens_point(self) -> u32 {
        self.0.wrapping_add(Self::LIGHT_POINT)
    }
    /// The BSDF lobe choice.
    #[inline(always)]
    pub const fn bsdf_lobe(self) -> u32 {
        self.0.wrapping_add(Self::BSDF_LOBE)
    }
    /// The BSDF direction: two dimensions.
    #[inline(always)]
    pub const fn bsdf_direction(self) -> u32 {
        self.0.wrapping_add(Self::BSDF_DIRECTION)
    }
    /// Russian roulette.
    #[inline(always)]
    pub const fn roulette(self) -> u32 {
        self.0.wrapping_add(Self::ROULETTE)
    }
}

/// [`SampleKey::uniform`] for `N` keys at once, lane `i` for key `keys[i]` and dimension
/// `dims[i]`: the same numbers, computed as one vectorisable loop.
#[inline(always)]
pub fn uniform_lanes<const N: usize>(keys: &[u64; N], dims: [u32; N]) -> Fx<N> {
    let mut u = [0.0; N];
    for i in 0..N {
        u[i] = SampleKey(keys[i]).uniform(dims[i]);
    }
    Fx(u)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_moments_and_range() {
        let n = 200_000u32;
        let mut sum = 0.0f64;
        let mut sum2 = 0.0f64;
        for i in 0..n {
            let u = SampleKey::new(1, i, i / 7).uniform(i % 13) as f64;
            assert!((0.0..1.0).contains(&u));
            sum += u;
            sum2 += u * u;
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64 - mean * mean;
        // Standard error of the mean is sqrt(1/12 / n) ≈ 6.5e-4; allow 5 sigma.
        assert!(
            (mean - 0.5).abs() < 5.0 * (1.0 / 12.0 / n as f64).sqrt(),
            "mean {mean}"
        );
        assert!((var - 1.0 / 12.0).abs() < 2e-3, "variance {var}");
    }

    #[test]
    fn lanes_equal_scalar_draws() {
        let keys: [u64; 16] = std::array::from_fn(|i| SampleKey::new(3, i as u32 * 77, 5).0);
        let dims = std::array::from_fn(|i| i as u32 * 9 + 2);
        let u = uniform_lanes(&keys, dims);
        for i in 0..16 {
            assert_eq!(u.0[i], SampleKey(keys[i]).uniform(dims[i]));
        }
    }

    #[test]
    fn vertex_blocks_do_not_overlap_and_streams_differ() {
        let mut seen = std::collections::HashSet::new();
        for depth in 1..64 {
            let v = EyeDims::vertex(depth);
            for d in [
                v.light_choice(),
                v.light_point(),
                v.light_point() + 1,
                v.bsdf_lobe(),
                v.bsdf_direction(),
                v.bsdf_direction() + 1,
                v.roulette(),
            ] {
                assert!(
                    d >= EyeDims::CAMERA,
                    "vertex {depth} uses a camera dimension"
                );
                assert!(seen.insert(d), "dimension {d} used twice (vertex {depth})");
            }
        }
        assert_eq!(LightDims::vertex(1).light_choice(), LightDims::EMITTER);
        let (eye, light) = (SampleKey::new(3, 17, 2), SampleKey::light(3, 17, 2));
        assert_ne!(eye, light);
        let same = (0..1000).filter(|&d| eye.bits(d) == light.bits(d)).count();
        assert!(
            same < 3,
            "{same} of 1000 numbers shared between the streams"
        );
    }

    #[test]
    fn neighbouring_keys_are_uncorrelated() {
        // Correlation between dimension 0 of adjacent pixels.
        let n = 100_000u32;
        let (mut sxy, mut sx, mut sy) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..n {
            let x = SampleKey::new(0, i, 0).uniform(0) as f64 - 0.5;
            let y = SampleKey::new(0, i + 1, 0).uniform(0) as f64 - 0.5;
            sxy += x * y;
            sx += x * x;
            sy += y * y;
        }
        let r = sxy / (sx * sy).sqrt();
        assert!(r.abs() < 5.0 / (n as f64).sqrt(), "correlation {r}");
    }
}
