//! The film: accumulated samples per pixel, light-path splats, and image output.
//!
//! Samples are accumulated as fixed-point integers (2⁻²⁸ resolution) with atomic adds. Integer
//! addition is associative, so the image is bit-for-bit the same whatever the order in which
//! threads finish their samples: a render is identical at any thread count. The box filter gives
//! each sample to the pixel it falls in. Splats (light paths hitting the camera, added by light
//! tracing and BDPT) go to a separate buffer that is scaled by the number of light paths.

use std::io::BufWriter;
use std::path::Path;
use std::sync::atomic::{AtomicI64, AtomicU32, AtomicU64, Ordering};

use glam::Vec3;

const SCALE: f64 = (1u64 << 28) as f64;
/// Largest sample value accumulated; larger values are clamped so the sums cannot overflow.
pub const MAX_SAMPLE_VALUE: f32 = 1.0e9;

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

/// A film of `width × height` pixels accumulating RGB radiance.
pub struct Film {
    width: u32,
    height: u32,
    /// Per pixel: the sums and the count in one aligned 32-byte block, so that a sample touches
    /// one cache line.
    pixels: Vec<PixelSum>,
    splat: Vec<AtomicI64>,
    light_paths: AtomicU64,
}

/// One pixel's accumulated samples: fixed-point RGB sums and the sample count.
#[derive(Debug, Default)]
#[repr(C, align(32))]
struct PixelSum {
    sum: [AtomicI64; 3],
    count: AtomicU32,
}

#[inline]
fn to_fixed(v: f32) -> i64 {
    (v.clamp(-MAX_SAMPLE_VALUE, MAX_SAMPLE_VALUE) as f64 * SCALE).round() as i64
}

impl Film {
    /// An empty film.
    pub fn new(width: u32, height: u32) -> Film {
        let n = width as usize * height as usize;
        Film {
            width,
            height,
            pixels: (0..n).map(|_| PixelSum::default()).collect(),
            splat: (0..3 * n).map(|_| AtomicI64::new(0)).collect(),
            light_paths: AtomicU64::new(0),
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

    /// Adds one finite sample of radiance `l` to pixel `pixel` (row-major index).
    #[inline]
    pub fn add_sample(&self, pixel: u32, l: Vec3) {
        let i = pixel as usize;
        let p = &self.pixels[i];
        p.sum[0].fetch_add(to_fixed(l.x), Ordering::Relaxed);
        p.sum[1].fetch_add(to_fixed(l.y), Ordering::Relaxed);
        p.sum[2].fetch_add(to_fixed(l.z), Ordering::Relaxed);
        p.count.fetch_add(1, Ordering::Relaxed);
    }

    /// Adds a light-path contribution at continuous film position `(x, y)` in pixels.
    #[inline]
    pub fn add_splat(&self, x: f32, y: f32, l: Vec3) {
        if !(x >= 0.0 && y >= 0.0 && x < self.width as f32 && y < self.height as f32) {
            return;
        }
        let i = y as usize * self.width as usize + x as usize;
        self.splat[3 * i].fetch_add(to_fixed(l.x), Ordering::Relaxed);
        self.splat[3 * i + 1].fetch_add(to_fixed(l.y), Ordering::Relaxed);
        self.splat[3 * i + 2].fetch_add(to_fixed(l.z), Ordering::Relaxed);
    }

    /// Counts `n` light paths traced; splats are divided by this count.
    pub fn add_light_paths(&self, n: u64) {
        self.light_paths.fetch_add(n, Ordering::Relaxed);
    }

    /// Samples accumulated in pixel `pixel`.
    pub fn sample_count(&self, pixel: u32) -> u32 {
        self.pixels[pixel as usize].count.load(Ordering::Relaxed)
    }

    /// Total samples accumulated over all pixels.
    pub fn total_samples(&self) -> u64 {
        self.pixels
            .iter()
            .map(|p| p.count.load(Ordering::Relaxed) as u64)
            .sum()
    }

    /// The current estimate of every pixel, row-major from the top-left: the mean of its samples
    /// plus splats divided by the light-path count. Pixels with no sample are zero.
    pub fn image(&self) -> Vec<Vec3> {
        let lp = self.light_paths.load(Ordering::Relaxed);
        let n = self.width as usize * self.height as usize;
        (0..n)
            .map(|i| {
                let c = self.pixels[i].count.load(Ordering::Relaxed);
                let sum = |k: usize| self.pixels[i].sum[k].load(Ordering::Relaxed) as f64 / SCALE;
                let get = |buf: &[AtomicI64], k: usize| {
                    buf[3 * i + k].load(Ordering::Relaxed) as f64 / SCALE
                };
                let mut v = Vec3::ZERO;
                if c > 0 {
                    v += Vec3::new(
                        (sum(0) / c as f64) as f32,
                        (sum(1) / c as f64) as f32,
                        (sum(2) / c as f64) as f32,
                    );
                }
                if lp > 0 {
                    v += Vec3::new(
                        (get(&self.splat, 0) / lp as f64) as f32,
                        (get(&self.splat, 1) / lp as f64) as f32,
                        (get(&self.splat, 2) / lp as f64) as f32,
                    );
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

/// Where one worker adds its samples: straight into the shared [`Film`] with atomic adds, or into
/// the worker's own copy of the sums with plain adds, merged into the film by
/// [`FilmWriter::flush`] (and when dropped).
///
/// Both add the same integers, so the image is bit for bit the same; the own copy avoids four
/// locked read-modify-writes per sample, each of which stalls the core, at the price of
/// 32 bytes per pixel per worker.
pub enum FilmWriter<'a> {
    /// Atomic adds into the film.
    Shared(&'a Film),
    /// Plain adds into `sums` (per pixel: fixed-point red, green, blue, sample count).
    Own {
        /// The film the sums go to.
        film: &'a Film,
        /// The worker's sums.
        sums: Vec<[i64; 4]>,
    },
}

impl<'a> FilmWriter<'a> {
    /// Bytes of an own copy of the sums of `film`.
    pub fn own_bytes(film: &Film) -> u64 {
        (film.pixels.len() * std::mem::size_of::<[i64; 4]>()) as u64
    }

    /// A writer with its own copy of the sums of `film` (zero pages until written).
    pub fn own(film: &'a Film) -> FilmWriter<'a> {
        FilmWriter::Own {
            film,
            sums: vec![[0; 4]; film.pixels.len()],
        }
    }

    /// Adds one finite sample of radiance `l` to pixel `pixel`, as [`Film::add_sample`] does.
    #[inline]
    pub fn add_sample(&mut self, pixel: u32, l: Vec3) {
        match self {
            FilmWriter::Shared(film) => film.add_sample(pixel, l),
            FilmWriter::Own { sums, .. } => {
                let s = &mut sums[pixel as usize];
                s[0] += to_fixed(l.x);
                s[1] += to_fixed(l.y);
                s[2] += to_fixed(l.z);
                s[3] += 1;
            }
        }
    }

    /// Adds what the own copy holds to the film and clears it (nothing to do when shared).
    pub fn flush(&mut self) {
        if let FilmWriter::Own { film, sums } = self {
            for (p, s) in film.pixels.iter().zip(sums.iter_mut()) {
                if s[3] != 0 {
                    for (acc, v) in p.sum.iter().zip(&s[..3]) {
                        acc.fetch_add(*v, Ordering::Relaxed);
                    }
                    p.count.fetch_add(s[3] as u32, Ordering::Relaxed);
                    *s = [0; 4];
                }
            }
        }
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
    }

    #[test]
    fn splats_scale_by_light_paths() {
        let f = Film::new(2, 2);
        f.add_splat(1.5, 1.5, Vec3::splat(4.0));
        f.add_splat(-1.0, 0.0, Vec3::splat(100.0));
        f.add_light_paths(2);
        let img = f.image();
        assert_eq!(img[3], Vec3::splat(2.0));
        assert_eq!(img[0], Vec3::ZERO);
    }
}
