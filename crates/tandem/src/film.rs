//! The film: accumulated samples per pixel, light-path splats, and image output.
//!
//! # Exact accumulation
//!
//! Samples are summed as 128-bit fixed-point integers, so the image is bit for bit the same
//! whatever the order in which threads add their samples: a render is identical at any thread
//! count. A sample's f32 components are converted exactly, by shifting the f32's 24-bit
//! mantissa by its exponent (no float arithmetic): the resolution is `2^(e - 54)`, where `e` is
//! the film's exponent ([`Film::with_peak`] takes it from the scene's brightest emitter,
//! `floor(log2 peak)`; [`Film::new`] uses 0). Bits below the resolution are rounded half away
//! from zero. A component of magnitude `2^(41 + e)` or more is clamped to the largest f32 below
//! that, so that 2³² samples of it still fit in the sum (`2^(41 + e) · 2^(54 - e) · 2³² = 2¹²⁷`);
//! clamped samples (and, should a caller pass one, non-finite ones, whose NaN components add
//! zero) are counted ([`Film::clamped_samples`]), never wrapped. At `e = 0` a sample may range
//! from 2⁻⁵⁴ ≈ 5.6·10⁻¹⁷ (and 10⁻¹² keeps 14 significant bits) to 2.2·10¹², 2³² times per pixel;
//! with `e = floor(log2 peak)` the same range holds relative to the peak, in any units.
//!
//! The shared film adds each 128-bit sum as two 64-bit atomic limbs ([`Film::add_sample`]); a
//! [`FilmWriter::own`] keeps plain per-worker sums merged by [`FilmWriter::flush`]. Both add the
//! same integers, so their images are identical. The box filter gives each sample to the pixel it
//! falls in. Sample counts are per pixel, so an interrupted render is an unbiased image of the
//! samples that finished.
//!
//! # Splats
//!
//! Splats (light paths reaching the camera, for light tracing and BDPT) go to a separate buffer
//! of the same fixed point, allocated on the first splat, and are normalised **per light path**:
//!
//! ```text
//! pixel = (sum of its samples) / (its sample count)
//!       + (sum of its splats) · (width · height) / (light paths)
//! ```
//!
//! The camera's importance `W_e` is normalised (as in pbrt-v4) to integrate to one over the whole
//! film, so one light path estimates the whole image, each pixel `1 / (width · height)` of it: a
//! light path that splats `L` at one uniformly chosen film position (or `L / (width · height)` in
//! every pixel) gives every pixel the value `L`. Dividing by the light paths traced
//! ([`Film::add_light_paths`]) rather than by the samples per pixel keeps time-limited and
//! interrupted renders, and pools of light paths whose count is not spp × pixels, unbiased.
//!
//! # Reading
//!
//! [`Film::image`] converts each sum to f64 (rounded to 53 bits, exact below 2⁵³ units), scales
//! it by the resolution (exact), divides by the count in f64 and rounds to f32: at most about
//! 2⁻⁵² relative error before the final rounding, so the f32 is the correctly rounded mean except
//! within that distance of a rounding tie, and always the same for the same sums. Read the film
//! when no writer is adding: a pixel read between the two limb adds of a shared add can be off by
//! one high limb (`2^(10 + e)` summed radiance) until the add finishes.

use std::io::BufWriter;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

use glam::Vec3;

use crate::scene::{Environment, Scene};

/// Errors of image output.
#[derive(Debug, thiserror::Error)]
pub enum FilmError {
    /// The EXR encoder failed.
    #[error("cannot write EXR image {path}: {message}")]
    Exr {
        /// Output path.
        path: String,
        /// The encoder's message.
        message: String,
    },
    /// Writing a file failed.
    #[error("cannot write image {path}: {source}")]
    Io {
        /// Output path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The PNG encoder failed.
    #[error("cannot write PNG image {path}: {message}")]
    Png {
        /// Output path.
        path: String,
        /// The encoder's message.
        message: String,
    },
}

/// Fractional bits of the fixed point at film exponent 0: the resolution is `2^(e - 54)`.
pub const FRACTION_BITS: i32 = 54;
/// Smallest film exponent: at `-96` the resolution is 2⁻¹⁵⁰, below the smallest subnormal f32,
/// so that every f32 converts exactly.
pub const MIN_EXPONENT: i32 = -96;
/// Largest film exponent: at `86` only magnitudes of 2¹²⁷ and more (and infinities) clamp.
pub const MAX_EXPONENT: i32 = 86;
/// Samples per pixel whose sum cannot overflow, whatever their (clamped) values.
pub const HEADROOM_SAMPLES: u64 = 1 << 32;

/// Largest left shift of an f32's 24-bit integer mantissa: `(2²⁴ - 1) · 2⁷¹ < 2⁹⁵ = 2¹²⁷ / 2³²`.
const MAX_SHIFT: i32 = 71;
/// Largest magnitude of one converted component, in units of the resolution: the largest f32
/// below `2^(41 + e)`.
const MAX_FIXED: i128 = ((1 << 24) - 1) << MAX_SHIFT;

/// The exact f32 → fixed-point conversion of one film.
///
/// An f32 of biased exponent `E` and mantissa field `m` is `M · 2^(max(E, 1) - 150)` with
/// `M = m + 2²³` (`E > 0`) or `M = m` (subnormal); in units of `2^(e - 54)` it is
/// `M · 2^(max(E, 1) - bias)` with `bias = 96 + e`.
#[derive(Clone, Copy, Debug)]
struct Fixed {
    bias: i32,
    /// Exponent field (in place, `E << 23`) from which a component is clamped: `bias + 72`.
    /// Infinities and NaN (`E = 255`) are always at or above it.
    limit_bits: u32,
    /// The fast path's range of magnitudes (bits without the sign): a component whose
    /// exponent field `E` lies in `[bias, bias + FAST_SHIFTS)` is `M · 2^(max(E, 1) - bias)`, an
    /// integer below 2⁶³ (`M < 2²⁴`, shift at most 39) with nothing to round (subnormals only
    /// where `bias` is 0: shift 1); `fast_lo = bias << 23`.
    fast_lo: u32,
    /// `2^(FRACTION_BITS - exponent)`: an f32 in the fast range (or zero) times this, in f64,
    /// is exactly its fixed-point value (24 significant bits times a power of two).
    scale: f64,
}

/// Exponent fields above the bias that [`Fixed`]'s fast path takes: `2²⁴ · 2³⁹ = 2⁶³`.
const FAST_SHIFTS: u32 = 40;

impl Fixed {
    fn new(exponent: i32) -> Fixed {
        let bias = 150 - FRACTION_BITS + exponent;
        Fixed {
            bias,
            limit_bits: ((bias + MAX_SHIFT + 1) as u32) << 23,
            fast_lo: (bias as u32) << 23,
            scale: pow2(FRACTION_BITS - exponent),
        }
    }

    /// The three components in fixed point, and whether any was clamped (or not finite).
    #[inline(always)]
    fn rgb(self, l: Vec3) -> ([i128; 3], bool) {
        const EXP: u32 = 0x7f80_0000;
        let b = [l.x.to_bits(), l.y.to_bits(), l.z.to_bits()];
        // The common case (`in_fast_range`): one f64 product and conversion per component
        // instead of 128-bit shifts and negation.
        if self.in_fast_range(b[0]) & self.in_fast_range(b[1]) & self.in_fast_range(b[2]) {
            let fixed = |v: f32| {
                let f = v as f64 * self.scale;
                // SAFETY: `f` is an integer of magnitude below 2⁶³ (the fast range above),
                // which an i64 holds exactly.
                unsafe { f.to_int_unchecked::<i64>() as i128 }
            };
            return ([fixed(l.x), fixed(l.y), fixed(l.z)], false);
        }
        if (b[0] & EXP).max(b[1] & EXP).max(b[2] & EXP) >= self.limit_bits {
            return self.rgb_clamped(b);
        }
        // Not `b.map(…)`: that goes through `core::array::try_map`, which the compiler left out
        // of line (1.5 % of a Cornell box render's time, `perf`).
        let [r, g, bl] = b;
        (
            [self.unclamped(r), self.unclamped(g), self.unclamped(bl)],
            false,
        )
    }

    /// Whether the component of bits `b` is zero or in the fast path's range (`fast_lo`): an
    /// integer number of resolutions, nothing to round, below 2⁶³ of them.
    #[inline(always)]
    fn in_fast_range(self, b: u32) -> bool {
        let a = b & 0x7fff_ffff;
        a == 0 || a.wrapping_sub(self.fast_lo) < FAST_SHIFTS << 23
    }

    /// One component whose exponent is below the clamping limit, exactly (rounded half away
    /// from zero below the resolution).
    #[inline(always)]
    fn unclamped(self, b: u32) -> i128 {
        let e = ((b >> 23) & 0xff) as i32;
        let m = (b & 0x7f_ffff) as u64 | if e == 0 { 0 } else { 1 << 23 };
        let shift = e.max(1) - self.bias;
        let magnitude = if shift >= 0 {
            // shift ≤ MAX_SHIFT: at most 95 bits.
            (m as i128) << shift
        } else {
            // Shifting by 63 already gives 0 for any 24-bit m (m + 2⁶² < 2⁶³).
            let k = (-shift).min(63) as u32;
            ((m + (1 << (k - 1))) >> k) as i128
        };
        let negative = (b >> 31) as i128;
        (magnitude ^ -negative) + negative
    }

    #[cold]
    #[inline(never)]
    fn rgb_clamped(self, b: [u32; 3]) -> ([i128; 3], bool) {
        let v = b.map(|b| {
            let f = f32::from_bits(b);
            if f.is_nan() {
                0
            } else if b & 0x7f80_0000 >= self.limit_bits {
                if f < 0.0 {
                    -MAX_FIXED
                } else {
                    MAX_FIXED
                }
            } else {
                self.unclamped(b)
            }
        });
        (v, true)
    }
}

/// One pixel of the shared film: RGB sums as two 64-bit limbs each (low, high) and a count, in
/// one cache line.
#[derive(Debug, Default)]
#[repr(C, align(64))]
struct AtomicBlock {
    lo: [AtomicU64; 3],
    hi: [AtomicU64; 3],
    count: AtomicU64,
}

impl AtomicBlock {
    /// Adds `v` to the sums and `n` to the count.
    #[inline]
    fn add(&self, v: [i128; 3], n: u64) {
        for (k, v) in v.into_iter().enumerate() {
            atomic_add(&self.lo[k], &self.hi[k], v);
        }
        self.count.fetch_add(n, Ordering::Relaxed);
    }

    fn sums(&self) -> [i128; 3] {
        std::array::from_fn(|k| {
            let lo = self.lo[k].load(Ordering::Relaxed) as u128;
            let hi = self.hi[k].load(Ordering::Relaxed) as u128;
            ((hi << 64) | lo) as i128
        })
    }

    fn count(&self) -> u64 {
        self.count.load(Ordering::Relaxed)
    }
}

/// Adds `v` to the 128-bit integer held as `hi · 2⁶⁴ + lo` (both limbs unsigned, modulo 2¹²⁸).
///
/// Why the result is exact and independent of the order of concurrent adds: all read-modify-
/// writes of `lo` happen one after another in a single modification order, and each
/// `fetch_add` returns the value just before it in that order, so the carry computed from it is
/// exactly the carry of performing the low additions one by one in that order. However the
/// order falls, the number of carries out of the low limb is `floor((lo₀ + Σ low parts) / 2⁶⁴)`
/// and each is added to `hi` exactly once, by the add that produced it. So once every add has
/// finished, `hi` holds the sum of the high parts plus all carries, and `hi:lo` is the exact sum
/// modulo 2¹²⁸ (which the clamping keeps from wrapping). Only a reader that loads the limbs while
/// an add is between its two steps can see a value off by one high limb.
#[inline(always)]
fn atomic_add(lo: &AtomicU64, hi: &AtomicU64, v: i128) {
    let (low, high) = (v as u64, (v >> 64) as u64);
    if low != 0 {
        let old = lo.fetch_add(low, Ordering::Relaxed);
        let carry = old.overflowing_add(low).1;
        let high = high.wrapping_add(carry as u64);
        // Most samples are small and positive (high part 0, rarely a carry) or small and
        // negative (high part -1 and usually a carry): nothing to add.
        if high != 0 {
            hi.fetch_add(high, Ordering::Relaxed);
        }
    } else if high != 0 {
        hi.fetch_add(high, Ordering::Relaxed);
    }
}

/// One pixel of a writer's own sums: fixed-point RGB and a count, one cache line.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
struct Block {
    sum: [i128; 3],
    count: u64,
}

/// `n` zeroed blocks, straight from zeroed pages (which the system maps only when written).
fn zeroed_blocks(n: usize) -> Vec<Block> {
    if n == 0 {
        return Vec::new();
    }
    let Ok(layout) = std::alloc::Layout::array::<Block>(n) else {
        panic!("a film of {n} pixels does not fit in memory");
    };
    // SAFETY: `layout` has a non-zero size (Block is 64 bytes, n > 0).
    let raw = unsafe { std::alloc::alloc_zeroed(layout) } as *mut Block;
    if raw.is_null() {
        std::alloc::handle_alloc_error(layout);
    }
    // SAFETY: `raw` was allocated by the global allocator with the layout of `n` Blocks (the
    // layout Vec<Block> uses for capacity n), and all-zero bits are a valid Block (integers
    // only), so its `n` elements are initialised.
    unsafe { Vec::from_raw_parts(raw, n, n) }
}

fn atomic_blocks(n: usize) -> Box<[AtomicBlock]> {
    (0..n).map(|_| AtomicBlock::default()).collect()
}

/// `2^k` as an f64 (`k` in the normal range).
fn pow2(k: i32) -> f64 {
    debug_assert!((-1022..=1023).contains(&k));
    f64::from_bits(((1023 + k) as u64) << 52)
}

/// A film of `width × height` pixels accumulating RGB radiance.
pub struct Film {
    width: u32,
    height: u32,
    exponent: i32,
    fixed: Fixed,
    /// Per pixel: the sums and the count in one aligned 64-byte block, so that a sample touches
    /// one cache line.
    pixels: Box<[AtomicBlock]>,
    /// Per pixel: the splat sums and the number of splats, allocated on the first splat.
    splats: OnceLock<Box<[AtomicBlock]>>,
    light_paths: AtomicU64,
    clamped: AtomicU64,
}

impl Film {
    /// An empty film of exponent 0 (resolution 2⁻⁵⁴, samples up to 2.2·10¹²): as
    /// [`Film::with_peak`] with peak 1.
    pub fn new(width: u32, height: u32) -> Film {
        Film::with_exponent(width, height, 0)
    }

    /// An empty film whose range follows the scene's brightest emitted radiance `peak_radiance`
    /// (any units): exponent `floor(log2 peak)`, clamped to
    /// [`MIN_EXPONENT`]`..=`[`MAX_EXPONENT`] (0 when the peak is not positive and finite), so
    /// that samples keep 54 fractional bits below the peak and 41 bits of headroom above it.
    pub fn with_peak(width: u32, height: u32, peak_radiance: f32) -> Film {
        Film::with_exponent(width, height, exponent_of_peak(peak_radiance))
    }

    fn with_exponent(width: u32, height: u32, exponent: i32) -> Film {
        let exponent = exponent.clamp(MIN_EXPONENT, MAX_EXPONENT);
        let n = width as usize * height as usize;
        Film {
            width,
            height,
            exponent,
            fixed: Fixed::new(exponent),
            pixels: atomic_blocks(n),
            splats: OnceLock::new(),
            light_paths: AtomicU64::new(0),
            clamped: AtomicU64::new(0),
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The film's exponent `e`: sums are held in units of `2^(e - 54)`.
    pub fn exponent(&self) -> i32 {
        self.exponent
    }

    /// The resolution `2^(e - 54)` to which each sample component is rounded.
    pub fn resolution(&self) -> f64 {
        pow2(self.exponent - FRACTION_BITS)
    }

    /// The largest sample component magnitude accumulated unclamped: the largest f32 below
    /// `2^(41 + e)`.
    pub fn max_sample_value(&self) -> f32 {
        (MAX_FIXED as f64 * self.resolution()) as f32
    }

    /// Adds one finite sample of radiance `l` to pixel `pixel` (row-major index), with atomic
    /// adds.
    #[inline]
    pub fn add_sample(&self, pixel: u32, l: Vec3) {
        let (v, clamped) = self.fixed.rgb(l);
        if clamped {
            self.clamped.fetch_add(1, Ordering::Relaxed);
        }
        self.pixels[pixel as usize].add(v, 1);
    }

    /// Adds `n` samples of radiance `l` to pixel `pixel` at once (an integer multiply), for tests
    /// of the headroom: the same sums as `n` calls of [`Film::add_sample`].
    #[doc(hidden)]
    pub fn add_sample_repeated(&self, pixel: u32, l: Vec3, n: u64) {
        let (v, clamped) = self.fixed.rgb(l);
        if clamped {
            self.clamped.fetch_add(n, Ordering::Relaxed);
        }
        let v = v.map(|v| v.wrapping_mul(n as i128));
        self.pixels[pixel as usize].add(v, n);
    }

    /// The raw fixed-point sums of pixel `pixel`, in units of [`Film::resolution`].
    #[doc(hidden)]
    pub fn raw_sums(&self, pixel: u32) -> [i128; 3] {
        self.pixels[pixel as usize].sums()
    }

    /// The pixel (row-major index) that film position `(x, y)` falls in, if inside the film.
    #[inline]
    fn splat_pixel(&self, x: f32, y: f32) -> Option<usize> {
        if !(x >= 0.0 && y >= 0.0 && x < self.width as f32 && y < self.height as f32) {
            return None;
        }
        Some(y as usize * self.width as usize + x as usize)
    }

    fn splat_blocks(&self) -> &[AtomicBlock] {
        self.splats.get_or_init(|| atomic_blocks(self.pixels.len()))
    }

    /// Adds a light-path contribution `l` (finite) at continuous film position `(x, y)` in pixels,
    /// with atomic adds; `false` (and nothing added) when the position is outside the film. For
    /// many splats use a [`FilmWriter`].
    #[inline]
    pub fn add_splat(&self, x: f32, y: f32, l: Vec3) -> bool {
        let Some(i) = self.splat_pixel(x, y) else {
            return false;
        };
        let (v, clamped) = self.fixed.rgb(l);
        if clamped {
            self.clamped.fetch_add(1, Ordering::Relaxed);
        }
        self.splat_blocks()[i].add(v, 1);
        true
    }

    /// Counts `n` light paths traced; splats are normalised by this count (see the module docs).
    pub fn add_light_paths(&self, n: u64) {
        self.light_paths.fetch_add(n, Ordering::Relaxed);
    }

    /// Light paths counted so far.
    pub fn light_paths(&self) -> u64 {
        self.light_paths.load(Ordering::Relaxed)
    }

    /// Samples accumulated in pixel `pixel`.
    pub fn sample_count(&self, pixel: u32) -> u64 {
        self.pixels[pixel as usize].count()
    }

    /// Total samples accumulated over all pixels.
    pub fn total_samples(&self) -> u64 {
        self.pixels.iter().map(AtomicBlock::count).sum()
    }

    /// Splats accumulated over all pixels (those outside the film are not counted).
    pub fn splat_count(&self) -> u64 {
        self.splats
            .get()
            .map_or(0, |s| s.iter().map(AtomicBlock::count).sum())
    }

    /// Samples and splats with a component clamped to [`Film::max_sample_value`] or not finite
    /// (a NaN component adds zero).
    pub fn clamped_samples(&self) -> u64 {
        self.clamped.load(Ordering::Relaxed)
    }

    /// The current estimate of every pixel, row-major from the top-left: the mean of its samples
    /// plus its splats times `width · height / light paths` (see the module docs for the
    /// normalisation and the rounding). Pixels with no sample have only their splats; splats
    /// count only once light paths are counted.
    pub fn image(&self) -> Vec<Vec3> {
        let unit = self.resolution();
        let lp = self.light_paths();
        let splats = self.splats.get().filter(|_| lp > 0);
        let splat_scale = self.pixels.len() as f64 / lp as f64;
        let rgb = |s: [i128; 3], scale: f64, div: f64| {
            let c = |k: usize| (s[k] as f64 * scale / div) as f32;
            Vec3::new(c(0), c(1), c(2))
        };
        (0..self.pixels.len())
            .map(|i| {
                let p = &self.pixels[i];
                let c = p.count();
                let mut v = if c > 0 {
                    rgb(p.sums(), unit, c as f64)
                } else {
                    Vec3::ZERO
                };
                if let Some(s) = splats {
                    if s[i].count() > 0 {
                        v += rgb(s[i].sums(), unit * splat_scale, 1.0);
                    }
                }
                v
            })
            .collect()
    }

    /// Writes the image as linear-light RGB 32-bit float OpenEXR.
    pub fn write_exr(&self, path: &Path) -> Result<(), FilmError> {
        write_exr(path, self.width, self.height, &self.image())
    }

    /// Writes a tone-mapped 8-bit sRGB PNG preview (exposure `2^stops`, clamped, sRGB curve).
    pub fn write_png(&self, path: &Path, stops: f32) -> Result<(), FilmError> {
        write_png(path, self.width, self.height, &self.image(), stops)
    }
}

/// One pixel's exact accumulation: fixed-point RGB sums (units of [`Film::resolution`]) and
/// how many samples (or splats) they hold.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PixelSums {
    /// RGB sums in units of the film's resolution.
    pub sum: [i128; 3],
    /// Samples (or splats) summed.
    pub count: u64,
}

/// Everything a film has accumulated, exactly: what a shard of a distributed render stores and
/// what merging adds ([`Film::sums`], [`Film::from_sums`], [`Film::add_sums`]). A film made
/// from the sums of several films of the same size and exponent gives the image one film
/// holding all their samples would, bit for bit, because the sums are integers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FilmSums {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The film exponent ([`Film::exponent`]).
    pub exponent: i32,
    /// Per pixel, row-major from the top-left: the samples' sums and counts.
    pub pixels: Vec<PixelSums>,
    /// Per pixel: the splats' sums and counts, or `None` when nothing splatted.
    pub splats: Option<Vec<PixelSums>>,
    /// Light paths counted ([`Film::light_paths`]).
    pub light_paths: u64,
    /// Clamped samples and splats ([`Film::clamped_samples`]).
    pub clamped: u64,
}

/// Why [`Film::from_sums`] or [`Film::add_sums`] refused sums.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SumsMismatch {
    /// The sums are of another image size, or hold the wrong number of pixels.
    #[error("the sums are of a {got_w}×{got_h} film ({got_pixels} pixels), not {want_w}×{want_h}")]
    Size {
        /// Width of the sums.
        got_w: u32,
        /// Height of the sums.
        got_h: u32,
        /// Pixels held.
        got_pixels: usize,
        /// Width of the film.
        want_w: u32,
        /// Height of the film.
        want_h: u32,
    },
    /// The sums are in other units.
    #[error("the sums are at film exponent {got}, not {want}")]
    Exponent {
        /// Exponent of the sums.
        got: i32,
        /// Exponent of the film.
        want: i32,
    },
}

impl Film {
    /// A copy of everything the film has accumulated (read it when no writer is adding).
    pub fn sums(&self) -> FilmSums {
        let read = |b: &[AtomicBlock]| {
            b.iter()
                .map(|p| PixelSums {
                    sum: p.sums(),
                    count: p.count(),
                })
                .collect()
        };
        FilmSums {
            width: self.width,
            height: self.height,
            exponent: self.exponent,
            pixels: read(&self.pixels),
            splats: self.splats.get().map(|s| read(s)),
            light_paths: self.light_paths(),
            clamped: self.clamped_samples(),
        }
    }

    /// A film holding exactly `sums`: its size, exponent (which must be in
    /// [`MIN_EXPONENT`]`..=`[`MAX_EXPONENT`]), sums and counts.
    pub fn from_sums(sums: &FilmSums) -> Result<Film, SumsMismatch> {
        let clamped = sums.exponent.clamp(MIN_EXPONENT, MAX_EXPONENT);
        if clamped != sums.exponent {
            return Err(SumsMismatch::Exponent {
                got: sums.exponent,
                want: clamped,
            });
        }
        let film = Film::with_exponent(sums.width, sums.height, sums.exponent);
        film.add_sums(sums)?;
        Ok(film)
    }

    /// Adds `sums` (of a film of the same size and exponent) to this film: afterwards it holds
    /// the samples of both, exactly (sums modulo 2¹²⁸, which the clamping keeps from wrapping
    /// while the counts stay within [`HEADROOM_SAMPLES`] per pixel).
    pub fn add_sums(&self, sums: &FilmSums) -> Result<(), SumsMismatch> {
        let size_ok = (sums.width, sums.height) == (self.width, self.height)
            && sums.pixels.len() == self.pixels.len()
            && sums
                .splats
                .as_ref()
                .is_none_or(|s| s.len() == self.pixels.len());
        if !size_ok {
            return Err(SumsMismatch::Size {
                got_w: sums.width,
                got_h: sums.height,
                got_pixels: sums.pixels.len(),
                want_w: self.width,
                want_h: self.height,
            });
        }
        if sums.exponent != self.exponent {
            return Err(SumsMismatch::Exponent {
                got: sums.exponent,
                want: self.exponent,
            });
        }
        let add = |to: &[AtomicBlock], from: &[PixelSums]| {
            for (p, s) in to.iter().zip(from) {
                if s.count != 0 || s.sum != [0; 3] {
                    p.add(s.sum, s.count);
                }
            }
        };
        add(&self.pixels, &sums.pixels);
        if let Some(s) = &sums.splats {
            add(self.splat_blocks(), s);
        }
        self.add_light_paths(sums.light_paths);
        self.clamped.fetch_add(sums.clamped, Ordering::Relaxed);
        Ok(())
    }
}

/// The film exponent for a scene whose brightest emitted radiance is `peak`: `floor(log2 peak)`
/// (read from the f32's exponent), clamped to [`MIN_EXPONENT`]`..=`[`MAX_EXPONENT`]; 0 for a
/// peak that is not positive and finite.
fn exponent_of_peak(peak: f32) -> i32 {
    if !(peak > 0.0 && peak.is_finite()) {
        return 0;
    }
    let e = ((peak.to_bits() >> 23) & 0xff) as i32;
    let e = if e == 0 { -127 } else { e - 127 };
    e.clamp(MIN_EXPONENT, MAX_EXPONENT)
}

/// The brightest radiance the scene emits (largest RGB component of the emission of the
/// materials its triangles use, and of the environment), for [`Film::with_peak`]. 0 in a dark
/// scene.
pub fn peak_radiance(scene: &Scene) -> f32 {
    let mut used = vec![false; scene.materials.len()];
    for &m in &scene.mesh.material {
        if let Some(u) = used.get_mut(m as usize) {
            *u = true;
        }
    }
    let emitted = scene
        .materials
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .map(|(m, _)| m.emission.max_element());
    let environment = scene.environments.iter().map(|e| match e {
        Environment::Uniform { radiance } => radiance.max_element(),
        Environment::Map { image, scale, .. } => {
            let mut m = 0.0f32;
            for y in 0..image.height() {
                for x in 0..image.width() {
                    m = m.max(image.texel(x, y).max_element());
                }
            }
            m * scale
        }
        Environment::Sky(settings) => {
            crate::light::SunSky::new(settings).map_or(0.0, |sky| sky.peak_radiance().max_element())
        }
    });
    emitted
        .chain(environment)
        .filter(|v| v.is_finite())
        .fold(0.0, f32::max)
}

/// Where one worker adds its samples and splats: straight into the shared [`Film`] with atomic
/// adds, or into the worker's own copy of the sums with plain adds, merged into the film by
/// [`FilmWriter::flush`] (and when dropped).
///
/// Both add the same integers, so the image is bit for bit the same; the own copy avoids seven
/// locked read-modify-writes per sample (two limbs per channel and the count; fewer when a high
/// limb has nothing to add), each of which stalls the core, at the price of 64 bytes per pixel per
/// worker, and as much again for splats once the worker splats.
// One writer per worker, made once and kept where it is: the own variant's ring of held adds
// (about 1 KiB) is cheaper in place than behind a pointer on every add.
#[allow(clippy::large_enum_variant)]
pub enum FilmWriter<'a> {
    /// Atomic adds into the film.
    Shared(&'a Film),
    /// Plain adds into the worker's own sums.
    Own(OwnSums<'a>),
}

/// A worker's own sums of a film: per pixel fixed-point RGB and a sample count, the same for
/// splats (allocated on the first splat), and the worker's light-path and clamped-sample counts.
pub struct OwnSums<'a> {
    film: &'a Film,
    fixed: Fixed,
    sums: Vec<Block>,
    splats: Vec<Block>,
    /// Adds whose block was prefetched and that wait for it to arrive ([`Delayed`]).
    delayed: Delayed,
    light_paths: u64,
    clamped: u64,
}

/// How many adds a writer's own sums hold back after prefetching their blocks. A pixel's
/// block is usually not in cache when its sample ends (a pass visits a tile again only after
/// the whole image: 64 bytes per pixel, 4 MiB at 256²), and splats land anywhere on the film:
/// the read-modify-write of the block was three quarters of `add_sample` and nine tenths of
/// `record_splat` in `perf` profiles (path tracing the diffuse Cornell box, two-way path
/// tracing the sphere box). Adding each value `DELAY` adds later, after a prefetch, hides that
/// latency; the adds are integer (wrapping) additions, so their order does not change a bit.
const DELAY: usize = 16;

/// An add waiting in [`Delayed`]: the fixed-point value, the pixel, and whether it is a splat.
#[derive(Clone, Copy, Debug, Default)]
struct PendingAdd {
    v: [i128; 3],
    pixel: u32,
    splat: bool,
}

/// A ring of the last [`DELAY`] adds: `len` entries, the oldest at `next` once it is full.
#[derive(Debug)]
struct Delayed {
    entries: [PendingAdd; DELAY],
    next: usize,
    len: usize,
}

impl Default for Delayed {
    fn default() -> Self {
        Delayed {
            entries: [PendingAdd::default(); DELAY],
            next: 0,
            len: 0,
        }
    }
}

/// Asks the processor to bring `block`'s cache line in (a hint: it never faults and changes
/// nothing else).
#[inline(always)]
fn prefetch(block: &Block) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch of any address is only a hint; this one is a valid reference.
    unsafe {
        std::arch::x86_64::_mm_prefetch(
            (block as *const Block).cast::<i8>(),
            std::arch::x86_64::_MM_HINT_T0,
        );
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = block;
}

/// Adds `v` to `block`'s sums and one to its count.
#[inline(always)]
fn add_to(block: &mut Block, v: [i128; 3]) {
    for (acc, v) in block.sum.iter_mut().zip(v) {
        *acc = acc.wrapping_add(v);
    }
    block.count += 1;
}

impl OwnSums<'_> {
    /// Prefetches the block of `add` and holds it back, adding the oldest held add when
    /// [`DELAY`] are waiting.
    #[inline(always)]
    fn push(&mut self, add: PendingAdd) {
        let blocks = if add.splat { &self.splats } else { &self.sums };
        prefetch(&blocks[add.pixel as usize]);
        let slot = self.delayed.next;
        if self.delayed.len == DELAY {
            let old = self.delayed.entries[slot];
            self.apply(old);
        } else {
            self.delayed.len += 1;
        }
        self.delayed.entries[slot] = add;
        self.delayed.next = (slot + 1) % DELAY;
    }

    #[inline(always)]
    fn apply(&mut self, add: PendingAdd) {
        let blocks = if add.splat {
            &mut self.splats
        } else {
            &mut self.sums
        };
        add_to(&mut blocks[add.pixel as usize], add.v);
    }

    /// Adds every held add.
    fn drain(&mut self) {
        let len = std::mem::take(&mut self.delayed.len);
        let first = (self.delayed.next + DELAY - len) % DELAY;
        for k in 0..len {
            let add = self.delayed.entries[(first + k) % DELAY];
            self.apply(add);
        }
        self.delayed.next = 0;
    }
}

impl<'a> FilmWriter<'a> {
    /// Bytes of an own copy of the sums of `film` (without splats, which take as much again
    /// once the worker splats).
    pub fn own_bytes(film: &Film) -> u64 {
        (film.pixels.len() * std::mem::size_of::<Block>()) as u64
    }

    /// A writer with its own copy of the sums of `film` (zero pages until written).
    pub fn own(film: &'a Film) -> FilmWriter<'a> {
        FilmWriter::Own(OwnSums {
            film,
            fixed: film.fixed,
            sums: zeroed_blocks(film.pixels.len()),
            splats: Vec::new(),
            delayed: Delayed::default(),
            light_paths: 0,
            clamped: 0,
        })
    }

    /// Adds one finite sample of radiance `l` to pixel `pixel`, as [`Film::add_sample`] does.
    #[inline]
    pub fn add_sample(&mut self, pixel: u32, l: Vec3) {
        match self {
            FilmWriter::Shared(film) => film.add_sample(pixel, l),
            FilmWriter::Own(own) => {
                let (v, clamped) = own.fixed.rgb(l);
                own.clamped += clamped as u64;
                own.push(PendingAdd {
                    v,
                    pixel,
                    splat: false,
                });
            }
        }
    }

    /// Adds a light-path contribution `l` (finite) at continuous film position `(x, y)` in pixels,
    /// as [`Film::add_splat`] does; `false` (and nothing added) when the position is outside the
    /// film.
    #[inline]
    pub fn add_splat(&mut self, x: f32, y: f32, l: Vec3) -> bool {
        match self {
            FilmWriter::Shared(film) => film.add_splat(x, y, l),
            FilmWriter::Own(own) => {
                let Some(i) = own.film.splat_pixel(x, y) else {
                    return false;
                };
                if own.splats.is_empty() {
                    own.splats = zeroed_blocks(own.film.pixels.len());
                }
                let (v, clamped) = own.fixed.rgb(l);
                own.clamped += clamped as u64;
                own.push(PendingAdd {
                    v,
                    pixel: i as u32,
                    splat: true,
                });
                true
            }
        }
    }

    /// Counts `n` light paths traced, as [`Film::add_light_paths`] does.
    #[inline]
    pub fn add_light_paths(&mut self, n: u64) {
        match self {
            FilmWriter::Shared(film) => film.add_light_paths(n),
            FilmWriter::Own(own) => own.light_paths += n,
        }
    }

    /// Adds what the own copy holds to the film and clears it (nothing to do when shared).
    pub fn flush(&mut self) {
        let FilmWriter::Own(own) = self else {
            return;
        };
        own.drain();
        let film = own.film;
        let merge = |to: &[AtomicBlock], from: &mut [Block]| {
            for (p, s) in to.iter().zip(from.iter_mut()) {
                if s.count != 0 {
                    p.add(s.sum, s.count);
                    *s = Block::default();
                }
            }
        };
        merge(&film.pixels, &mut own.sums);
        if !own.splats.is_empty() {
            merge(film.splat_blocks(), &mut own.splats);
        }
        film.light_paths
            .fetch_add(std::mem::take(&mut own.light_paths), Ordering::Relaxed);
        film.clamped
            .fetch_add(std::mem::take(&mut own.clamped), Ordering::Relaxed);
    }
}

impl Drop for FilmWriter<'_> {
    fn drop(&mut self) {
        self.flush();
    }
}

/// Writes linear RGB pixels (row-major from the top-left) as a 32-bit float EXR.
///
/// Blocks are stored in increasing order (RLE-compressed 64×64 tiles), so the same pixels give
/// the same file bytes whatever the number of threads compressing them.
pub fn write_exr(path: &Path, width: u32, height: u32, pixels: &[Vec3]) -> Result<(), FilmError> {
    use exr::prelude::*;
    let w = width as usize;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let p = pixels[y * w + x];
        (p.x, p.y, p.z)
    });
    let encoding = Encoding {
        line_order: LineOrder::Increasing,
        ..Encoding::FAST_LOSSLESS
    };
    let image = Image::from_encoded_channels((w, height as usize), encoding, channels);
    let result = image.write().to_file(path);
    result.map_err(|e| FilmError::Exr {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// The sRGB transfer curve applied to a linear value in `[0, 1]`.
#[inline]
pub fn srgb_encode(v: f32) -> f32 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Writes a tone-mapped sRGB PNG of linear RGB pixels.
pub fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[Vec3],
    stops: f32,
) -> Result<(), FilmError> {
    let io_err = |source| FilmError::Io {
        path: path.display().to_string(),
        source,
    };
    let png_err = |e: png::EncodingError| FilmError::Png {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let file = std::fs::File::create(path).map_err(io_err)?;
    let mut enc = png::Encoder::new(BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    let mut writer = enc.write_header().map_err(png_err)?;
    let gain = 2f32.powf(stops);
    let data: Vec<u8> = pixels
        .iter()
        .flat_map(|p| {
            let q = (*p * gain).to_array();
            q.map(|c| {
                let c = if c.is_finite() {
                    c.clamp(0.0, 1.0)
                } else {
                    0.0
                };
                (srgb_encode(c) * 255.0 + 0.5) as u8
            })
        })
        .collect();
    writer.write_image_data(&data).map_err(png_err)?;
    writer.finish().map_err(png_err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exr_bytes_do_not_depend_on_the_thread_count() {
        // 300×200 pixels are 5×4 tiles: enough blocks for the compressing threads to finish
        // out of order.
        let (w, h) = (300u32, 200u32);
        let pixels: Vec<Vec3> = (0..w * h)
            .map(|i| Vec3::new(i as f32 * 1e-3, (i % 7) as f32, ((i * 31) % 1000) as f32))
            .collect();
        let dir = std::env::temp_dir().join(format!("tandem-exr-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |threads: usize| {
            let path = dir.join(format!("t{threads}.exr"));
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| write_exr(&path, w, h, &pixels)).unwrap();
            std::fs::read(&path).unwrap()
        };
        let one = write(1);
        for threads in [2, 4, 8] {
            assert!(one == write(threads), "{threads} threads wrote other bytes");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn accumulation_is_exact_and_order_independent() {
        let f1 = Film::new(2, 1);
        let f2 = Film::new(2, 1);
        let vals = [0.1f32, 3.7, 1e-3, 42.0, 0.333];
        for v in vals {
            f1.add_sample(0, Vec3::splat(v));
        }
        for v in vals.iter().rev() {
            f2.add_sample(0, Vec3::splat(*v));
        }
        assert_eq!(f1.image(), f2.image());
        let mean = vals.iter().sum::<f32>() / vals.len() as f32;
        assert!((f1.image()[0].x - mean).abs() < 1e-6);
        assert_eq!(f1.image()[1], Vec3::ZERO);
        assert_eq!(f1.total_samples(), 5);
    }

    #[test]
    fn own_sums_merge_to_the_shared_image() {
        let (w, h) = (37u32, 23u32);
        let direct = Film::new(w, h);
        let merged = Film::new(w, h);
        {
            let mut own = FilmWriter::own(&merged);
            let mut x = 12345u32;
            for s in 0..5000u32 {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let l = Vec3::new((x >> 8) as f32 * 1e-6, 0.5, s as f32 * 0.01);
                direct.add_sample(x % (w * h), l);
                own.add_sample(x % (w * h), l);
                // Splats, light paths and an occasional clamped sample go the same way.
                let (sx, sy) = ((x % 4000) as f32 * 0.01, (x % 2500) as f32 * 0.01);
                let sl = if s.is_multiple_of(97) {
                    Vec3::splat(1e13)
                } else {
                    -l
                };
                assert_eq!(direct.add_splat(sx, sy, sl), own.add_splat(sx, sy, sl));
                direct.add_light_paths(3);
                own.add_light_paths(3);
            }
            assert_eq!(
                merged.total_samples(),
                0,
                "nothing reaches the film before a flush"
            );
            own.flush();
            assert_eq!(direct.image(), merged.image());
            own.add_sample(3, Vec3::ONE);
            direct.add_sample(3, Vec3::ONE);
            // Dropping the writer flushes it.
        }
        assert_eq!(direct.image(), merged.image());
        assert_eq!(direct.total_samples(), merged.total_samples());
        assert_eq!(direct.splat_count(), merged.splat_count());
        assert!(merged.splat_count() > 1000 && merged.splat_count() < 5000);
        assert_eq!(merged.light_paths(), 15_000);
        assert_eq!(direct.clamped_samples(), merged.clamped_samples());
        assert!(merged.clamped_samples() > 0);
    }

    /// The exact fixed-point value of `v` at exponent `e`, through f64 (exact: 24 significant
    /// bits times a power of two), rounded half away from zero.
    fn reference(v: f32, e: i32) -> i128 {
        (v as f64 * pow2(FRACTION_BITS - e)).round() as i128
    }

    fn lcg(x: &mut u64) -> u64 {
        *x = x
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        *x >> 16
    }

    #[test]
    fn fast_and_slow_conversions_agree_component_by_component() {
        // Components drawn near the fast path's edges (exponent fields bias - 2 … bias + 41,
        // zeros, subnormals) and mixed in one colour, so that every combination of fast and
        // slow components goes through `rgb`; each must be the exact reference.
        let mut x = 11u64;
        for e in [MIN_EXPONENT, -40, 0, 7, MAX_EXPONENT] {
            let fixed = Fixed::new(e);
            let limit = pow2(41 + e);
            let mut fast = 0;
            for _ in 0..100_000 {
                let c = [0, 1, 2].map(|_| {
                    let r = lcg(&mut x);
                    let field = (fixed.bias - 2 + (r % 44) as i32).clamp(0, 254) as u32;
                    let bits = match r % 11 {
                        0 => 0,
                        1 => (r >> 8) as u32 & 0x7f_ffff,
                        _ => (field << 23) | ((r >> 8) as u32 & 0x7f_ffff),
                    };
                    f32::from_bits(bits | (((r >> 40) as u32 & 1) << 31))
                });
                if c.iter().any(|v| (v.abs() as f64) >= limit) {
                    continue;
                }
                let all_fast = c.iter().all(|v| fixed.in_fast_range(v.to_bits()));
                fast += all_fast as u32;
                let (got, clamped) = fixed.rgb(Vec3::from_array(c));
                assert!(!clamped);
                assert_eq!(got, c.map(|v| reference(v, e)), "{c:?} at e = {e}");
                assert_eq!(
                    got,
                    c.map(|v| fixed.unclamped(v.to_bits())),
                    "{c:?} at e = {e}"
                );
            }
            assert!(
                fast > 10_000 && fast < 90_000,
                "{fast} fast colours at e = {e}"
            );
        }
    }

    #[test]
    fn conversion_is_exact_to_the_resolution_at_every_exponent() {
        let mut x = 7u64;
        for e in [MIN_EXPONENT, -30, -1, 0, 4, 34, MAX_EXPONENT] {
            let fixed = Fixed::new(e);
            let limit = pow2(41 + e);
            let mut tested = 0;
            for _ in 0..200_000 {
                let v = f32::from_bits(lcg(&mut x) as u32);
                if !v.is_finite() || (v.abs() as f64) >= limit {
                    continue;
                }
                tested += 1;
                let (got, clamped) = fixed.rgb(Vec3::splat(v));
                assert!(!clamped, "{v:e} at e = {e}");
                assert_eq!(got, [reference(v, e); 3], "{v:e} at e = {e}");
            }
            assert!(tested > 1000);
            // Ties round away from zero: half the resolution is one unit, just below is zero.
            let half = (pow2(e - FRACTION_BITS - 1)) as f32;
            if half > 0.0 && half.is_normal() {
                assert_eq!(fixed.unclamped(half.to_bits()), 1);
                assert_eq!(fixed.unclamped((-half).to_bits()), -1);
                let below = f32::from_bits(half.to_bits() - 1);
                assert_eq!(fixed.unclamped(below.to_bits()), 0);
            }
        }
    }

    #[test]
    fn holds_1e_minus_12_and_1e12_exactly_alone_and_mixed() {
        let f = Film::new(3, 1);
        let (tiny, huge) = (1e-12f32, 1e12f32);
        f.add_sample(0, Vec3::splat(tiny));
        f.add_sample(1, Vec3::splat(huge));
        f.add_sample(2, Vec3::new(tiny, huge, -tiny));
        f.add_sample(2, Vec3::new(huge, tiny, huge));
        let (t, h) = (reference(tiny, 0), reference(huge, 0));
        // 1e-12 keeps 14 significant bits (2¹⁴ ≤ 1e-12 / 2⁻⁵⁴ < 2¹⁵); 1e12 is exact.
        assert!((1 << 14..1 << 15).contains(&t), "{t}");
        assert_eq!(h as f64, huge as f64 * pow2(54));
        assert_eq!(f.raw_sums(0), [t; 3]);
        assert_eq!(f.raw_sums(1), [h; 3]);
        assert_eq!(f.raw_sums(2), [t + h, h + t, h - t]);
        let img = f.image();
        let rel = |a: f32, b: f32| ((a as f64 - b as f64) / b as f64).abs();
        assert!(rel(img[0].x, tiny) < pow2(-14), "{}", img[0].x);
        assert_eq!(img[1], Vec3::splat(huge));
        assert_eq!(img[2].x, ((t + h) as f64 * pow2(-54) / 2.0) as f32);
        assert_eq!(f.clamped_samples(), 0);
        assert_eq!(f.sample_count(2), 2);
        // The same holds relative to the peak at any exponent: scaling by 2^k shifts e by k.
        for k in [-40, -3, 7, 30] {
            let g = Film::with_peak(1, 1, pow2(k) as f32);
            assert_eq!(g.exponent(), k);
            g.add_sample(0, Vec3::new(tiny, huge, tiny) * pow2(k) as f32);
            assert_eq!(g.raw_sums(0), [t, h, t]);
        }
    }

    #[test]
    fn two_to_the_32_samples_of_the_largest_value_do_not_overflow() {
        for e in [MIN_EXPONENT, 0, 4, MAX_EXPONENT] {
            let f = Film::with_exponent(2, 1, e);
            let max = f.max_sample_value();
            assert_eq!(reference(max, e), MAX_FIXED);
            // The next f32 up is 2^(41 + e): clamped.
            let next = f32::from_bits(max.to_bits() + 1);
            assert_eq!(next as f64, pow2(41 + e));
            f.add_sample_repeated(0, Vec3::new(max, -max, max), HEADROOM_SAMPLES);
            let n = HEADROOM_SAMPLES as i128;
            assert_eq!(
                f.raw_sums(0),
                [MAX_FIXED * n, -MAX_FIXED * n, MAX_FIXED * n]
            );
            assert!(MAX_FIXED.checked_mul(n).is_some());
            assert_eq!(f.image()[0], Vec3::new(max, -max, max), "e = {e}");
            assert_eq!(f.sample_count(0), HEADROOM_SAMPLES);
            assert_eq!(f.clamped_samples(), 0);
            // Larger values and infinities clamp to the largest and are counted; NaN adds zero.
            f.add_sample_repeated(
                1,
                Vec3::new(next, f32::NEG_INFINITY, f32::NAN),
                HEADROOM_SAMPLES,
            );
            assert_eq!(f.raw_sums(1), [MAX_FIXED * n, -MAX_FIXED * n, 0]);
            assert_eq!(f.image()[1], Vec3::new(max, -max, 0.0));
            assert_eq!(f.clamped_samples(), HEADROOM_SAMPLES);
        }
        // The repeated add is n single adds.
        let (a, b) = (Film::new(1, 1), Film::new(1, 1));
        let l = Vec3::new(0.3, 1e-11, 5e11);
        a.add_sample_repeated(0, l, 1000);
        for _ in 0..1000 {
            b.add_sample(0, l);
        }
        assert_eq!(a.raw_sums(0), b.raw_sums(0));
        assert_eq!(a.image(), b.image());
    }

    #[test]
    fn two_limb_atomic_sums_equal_the_plain_sum_under_many_threads() {
        // Values of 2⁵⁵..2⁶⁶ units (2..4096 at e = 0), both signs: the low limb carries or
        // borrows on a large fraction of the adds.
        let values: Vec<Vec3> = {
            let mut x = 99u64;
            (0..40_000)
                .map(|_| {
                    let mut c = || {
                        let m = (lcg(&mut x) % 4096) as f32 + (lcg(&mut x) % 1000) as f32 * 1e-3;
                        if lcg(&mut x).is_multiple_of(3) {
                            -m
                        } else {
                            m
                        }
                    };
                    Vec3::new(c(), c(), c())
                })
                .collect()
        };
        let fixed = Fixed::new(0);
        let mut plain = [[0i128; 3]; 4];
        for (i, v) in values.iter().enumerate() {
            let (f, _) = fixed.rgb(*v);
            for k in 0..3 {
                plain[i % 4][k] += f[k];
            }
        }
        let carries = {
            let (mut lo, mut n) = (0u64, 0);
            for v in values.iter().step_by(4) {
                let low = fixed.rgb(*v).0[0] as u64;
                let (s, c) = lo.overflowing_add(low);
                lo = s;
                n += c as u32;
            }
            n
        };
        assert!(carries > 1000, "only {carries} carries");
        let indexed: Vec<(u32, Vec3)> = values
            .iter()
            .enumerate()
            .map(|(i, v)| ((i % 4) as u32, *v))
            .collect();
        for threads in [1usize, 3, 8, 16] {
            for shared in [true, false] {
                let film = Film::new(2, 2);
                std::thread::scope(|s| {
                    for (t, chunk) in indexed.chunks(indexed.len().div_ceil(threads)).enumerate() {
                        let film = &film;
                        s.spawn(move || {
                            let mut w = if shared {
                                FilmWriter::Shared(film)
                            } else {
                                FilmWriter::own(film)
                            };
                            // Threads walk their chunks in different orders.
                            let n = chunk.len();
                            for j in 0..n {
                                let j = if t.is_multiple_of(2) {
                                    (j + t * 7919) % n
                                } else {
                                    n - 1 - j
                                };
                                w.add_sample(chunk[j].0, chunk[j].1);
                            }
                        });
                    }
                });
                for (p, want) in plain.iter().enumerate() {
                    assert_eq!(
                        film.raw_sums(p as u32),
                        *want,
                        "{threads} threads, shared {shared}"
                    );
                }
                assert_eq!(film.total_samples(), values.len() as u64);
            }
        }
    }

    #[test]
    fn splats_are_normalised_per_light_path_over_the_whole_film() {
        // One light path's splats estimate the whole image: each pixel of a w × h film gets
        // splat sum · w · h / light paths.
        let f = Film::new(2, 2);
        assert!(f.add_splat(1.5, 1.5, Vec3::splat(4.0)));
        assert!(!f.add_splat(-1.0, 0.0, Vec3::splat(100.0)));
        assert!(!f.add_splat(2.0, 0.0, Vec3::splat(100.0)));
        assert!(!f.add_splat(0.0, f32::NAN, Vec3::splat(100.0)));
        let img = f.image();
        assert_eq!(img[3], Vec3::ZERO, "no light paths counted yet");
        f.add_light_paths(2);
        let img = f.image();
        assert_eq!(img[3], Vec3::splat(4.0 * 4.0 / 2.0));
        assert_eq!(img[0], Vec3::ZERO);
        assert_eq!(f.splat_count(), 1);
        assert_eq!(f.total_samples(), 0);
        assert_eq!(f.light_paths(), 2);
    }

    #[test]
    fn uniform_splats_at_random_positions_give_their_value_per_pixel() {
        // N light paths, each splatting L once at a uniformly random film position: every pixel
        // expects L (N / (w h) splats of L, times w h / N), within the binomial noise.
        let (w, h, n) = (8u32, 6u32, 480_000u64);
        let l = Vec3::new(1.0, 0.25, 3.0);
        let f = Film::new(w, h);
        {
            let mut writer = FilmWriter::own(&f);
            let mut x = 5u64;
            for _ in 0..n {
                let u = (lcg(&mut x) >> 24) as f32 / (1u64 << 24) as f32;
                let v = (lcg(&mut x) >> 24) as f32 / (1u64 << 24) as f32;
                assert!(writer.add_splat(u * w as f32, v * h as f32, l));
                writer.add_light_paths(1);
            }
            assert!(!writer.add_splat(w as f32, 0.0, l));
            assert!(!writer.add_splat(0.0, -1e-3, l));
        }
        assert_eq!(f.splat_count(), n);
        assert_eq!(f.light_paths(), n);
        // Relative standard deviation of a pixel: sqrt((w h) / N) = 1 %.
        let sigma = ((w * h) as f64 / n as f64).sqrt();
        let img = f.image();
        let mut mean = 0.0;
        for p in &img {
            let r = p.x as f64 / l.x as f64;
            assert!((r - 1.0).abs() < 5.0 * sigma, "{p}");
            assert!((p.z as f64 / l.z as f64 - r).abs() < 1e-6);
            mean += p.y as f64 / img.len() as f64;
        }
        // Over all pixels the splats sum to exactly N L: the mean pixel is L.
        assert!((mean - l.y as f64).abs() < 1e-6, "{mean}");

        // The same with every light path splatting L / (w h) in every pixel: exactly L.
        let g = Film::new(w, h);
        let mut writer = FilmWriter::Shared(&g);
        for _ in 0..1000 {
            for p in 0..w * h {
                let (x, y) = ((p % w) as f32 + 0.5, (p / w) as f32 + 0.5);
                writer.add_splat(x, y, l / (w * h) as f32);
            }
            writer.add_light_paths(1);
        }
        for p in g.image() {
            assert!((p - l).abs().max_element() < 1e-6 * l.max_element(), "{p}");
        }
    }

    #[test]
    fn own_splats_are_allocated_only_when_splatting() {
        let f = Film::new(4, 4);
        let mut own = FilmWriter::own(&f);
        own.add_sample(1, Vec3::ONE);
        let FilmWriter::Own(o) = &own else {
            unreachable!()
        };
        assert!(o.splats.is_empty());
        own.flush();
        assert!(
            f.splats.get().is_none(),
            "a film without splats allocates none"
        );
        own.add_splat(0.5, 0.5, Vec3::ONE);
        let FilmWriter::Own(o) = &own else {
            unreachable!()
        };
        assert_eq!(o.splats.len(), 16);
        drop(own);
        assert_eq!(f.splat_count(), 1);
    }

    #[test]
    fn peak_chooses_the_exponent() {
        let e = |p: f32| Film::with_peak(1, 1, p).exponent();
        assert_eq!(Film::new(1, 1).exponent(), 0);
        assert_eq!(e(1.0), 0);
        assert_eq!(e(1.99), 0);
        assert_eq!(e(2.0), 1);
        assert_eq!(e(17.1969), 4);
        assert_eq!(e(0.5), -1);
        assert_eq!(e(17.1969 * 1.6e9), 34);
        assert_eq!(e(17.1969e-9), -26);
        assert_eq!(e(1e-40), MIN_EXPONENT);
        assert_eq!(e(f32::MAX), MAX_EXPONENT);
        for bad in [0.0, -3.0, f32::NAN, f32::INFINITY] {
            assert_eq!(e(bad), 0);
        }
        assert_eq!(Film::new(1, 1).resolution(), pow2(-54));
        assert!((Film::new(1, 1).max_sample_value() as f64 - 2.2e12).abs() < 1e10);
    }

    #[test]
    fn sums_copy_and_add_exactly() {
        let (a, b) = (Film::with_peak(3, 2, 5.0), Film::with_peak(3, 2, 5.0));
        a.add_sample(0, Vec3::new(0.1, 2.0, -3.0));
        a.add_sample(5, Vec3::splat(1e13));
        b.add_sample(0, Vec3::new(0.7, 1e-9, 4.0));
        assert!(b.add_splat(1.5, 0.5, Vec3::ONE));
        b.add_light_paths(4);
        let both = Film::from_sums(&a.sums()).unwrap();
        assert_eq!(both.sums(), a.sums());
        assert!(both.sums().splats.is_none());
        both.add_sums(&b.sums()).unwrap();
        let one = Film::with_peak(3, 2, 5.0);
        one.add_sample(0, Vec3::new(0.7, 1e-9, 4.0));
        one.add_sample(5, Vec3::splat(1e13));
        one.add_sample(0, Vec3::new(0.1, 2.0, -3.0));
        one.add_splat(1.5, 0.5, Vec3::ONE);
        one.add_light_paths(4);
        assert_eq!(both.sums(), one.sums());
        assert_eq!(both.image(), one.image());
        assert_eq!(both.clamped_samples(), 1);
        let other = Film::new(3, 2);
        assert!(matches!(
            other.add_sums(&a.sums()),
            Err(SumsMismatch::Exponent { got: 2, want: 0 })
        ));
        let small = Film::with_peak(2, 2, 5.0);
        assert!(matches!(
            small.add_sums(&a.sums()),
            Err(SumsMismatch::Size { .. })
        ));
        let mut bad = a.sums();
        bad.exponent = MAX_EXPONENT + 1;
        assert!(Film::from_sums(&bad).is_err());
    }

    #[test]
    fn own_blocks_are_zeroed_and_aligned() {
        assert_eq!(std::mem::size_of::<Block>(), 64);
        assert_eq!(std::mem::size_of::<AtomicBlock>(), 64);
        let b = zeroed_blocks(1000);
        assert_eq!(b.as_ptr() as usize % 64, 0);
        assert!(b.iter().all(|b| b.count == 0 && b.sum == [0; 3]));
        assert!(zeroed_blocks(0).is_empty());
        let f = Film::new(10, 10);
        assert_eq!(f.pixels.as_ptr() as usize % 64, 0);
        assert_eq!(FilmWriter::own_bytes(&f), 6400);
    }
}
