//! RGB image textures: PNG or JPEG files decoded to linear RGB, looked up at a uv coordinate
//! with bilinear filtering and wrap (repeat) addressing.
//!
//! Conventions: uv `(0, 0)` is the bottom-left corner of the image and `(1, 1)` the top-right
//! (OBJ `vt`); texel centres sit at half-integer positions. 8-bit and 16-bit colour data are
//! decoded from sRGB to linear by default ([`ColorSpace::Srgb`], right for `map_Kd`); pass
//! [`ColorSpace::Linear`] for data maps. Grey images are expanded to RGB, alpha is dropped.
//!
//! Loading failures are values: [`TextureError`] names the file and what was wrong.
//! [`Texture::load_or`] turns a failure into a fallback texture plus a [`TextureWarning`] the
//! caller can report, for scenes that should still render when an image is missing.
//!
//! ```
//! use glam::{Vec2, Vec3};
//! use tandem::texture::Texture;
//! let t = Texture::from_linear(2, 1, vec![Vec3::ZERO, Vec3::ONE]).unwrap();
//! // Halfway between the two texel centres.
//! assert!((t.sample(Vec2::new(0.5, 0.5)) - Vec3::splat(0.5)).abs().max_element() < 1e-6);
//! ```

use glam::{Vec2, Vec3};
use std::path::{Path, PathBuf};

/// How stored values map to linear RGB.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorSpace {
    /// Stored values are sRGB-encoded (colour images): decode with the sRGB curve.
    Srgb,
    /// Stored values are linear (data maps).
    Linear,
}

/// Why a texture could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum TextureError {
    /// The file could not be opened or read (missing, permissions).
    #[error("{path}: cannot read texture: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The PNG decoder rejected the file.
    #[error("{path}: invalid PNG: {message}")]
    Png {
        /// The file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// The OpenEXR decoder rejected the file.
    #[error("{path}: invalid OpenEXR: {message}")]
    Exr {
        /// The file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// The JPEG decoder rejected the file.
    #[error("{path}: invalid JPEG: {message}")]
    Jpeg {
        /// The file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// The file is neither PNG nor JPEG, or uses a pixel layout that is not supported.
    #[error("{path}: unsupported image: {what}")]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What was found instead of what was expected.
        what: String,
    },
    /// Width or height zero, or the texel count does not match them.
    #[error("{path}: bad dimensions {width} x {height} for {texels} texels")]
    Dimensions {
        /// The file (empty for in-memory textures).
        path: PathBuf,
        /// Width in texels.
        width: usize,
        /// Height in texels.
        height: usize,
        /// Texels supplied.
        texels: usize,
    },
}

/// A problem that did not stop loading: the scene renders with a fallback.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureWarning {
    /// The texture file.
    pub path: PathBuf,
    /// What went wrong and what was used instead.
    pub message: String,
}

/// A linear-RGB image with bilinear, wrapping lookups.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    width: usize,
    height: usize,
    /// Row-major, top row first.
    texels: Vec<Vec3>,
}

/// sRGB decoding curve (IEC 61966-2-1).
#[inline]
pub fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.040_45 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

impl Texture {
    /// The most texels a texture file may have (16384 × 8192, 1.5 GiB of linear RGB): a larger
    /// size in a file's header is refused before anything of that size is allocated, so a
    /// damaged or hostile header cannot exhaust memory.
    pub const MAX_TEXELS: usize = 1 << 27;

    /// A texture from linear texels, row-major with the top row first.
    pub fn from_linear(
        width: usize,
        height: usize,
        texels: Vec<Vec3>,
    ) -> Result<Texture, TextureError> {
        if width == 0 || height == 0 || texels.len() != width * height {
            return Err(TextureError::Dimensions {
                path: PathBuf::new(),
                width,
                height,
                texels: texels.len(),
            });
        }
        Ok(Texture {
            width,
            height,
            texels,
        })
    }

    /// A 1 × 1 texture of one colour.
    pub fn constant(c: Vec3) -> Texture {
        Texture {
            width: 1,
            height: 1,
            texels: vec![c],
        }
    }

    /// Width in texels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in texels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The texel at column `x`, row `y` (row 0 at the top).
    pub fn texel(&self, x: usize, y: usize) -> Vec3 {
        self.texels[y * self.width + x]
    }

    /// Loads a PNG, JPEG or OpenEXR file (chosen by its first bytes, not its extension). EXR
    /// values are linear whatever `space` says; PNG and JPEG follow `space`.
    pub fn load(path: &Path, space: ColorSpace) -> Result<Texture, TextureError> {
        let io = |source| TextureError::Io {
            path: path.to_path_buf(),
            source,
        };
        let bytes = crate::input::read_regular_file(path).map_err(io)?;
        Texture::decode(&bytes, path, space)
    }

    /// Loads a texture, or returns `fallback` with a warning when it cannot be loaded.
    pub fn load_or(
        path: &Path,
        space: ColorSpace,
        fallback: Vec3,
    ) -> (Texture, Option<TextureWarning>) {
        match Texture::load(path, space) {
            Ok(t) => (t, None),
            Err(e) => (
                Texture::constant(fallback),
                Some(TextureWarning {
                    path: path.to_path_buf(),
                    message: format!("{e}; using constant {fallback:?}"),
                }),
            ),
        }
    }

    /// Decodes PNG, JPEG or OpenEXR bytes; `path` only names the source in errors.
    pub fn decode(bytes: &[u8], path: &Path, space: ColorSpace) -> Result<Texture, TextureError> {
        const PNG_MAGIC: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
        const EXR_MAGIC: [u8; 4] = [0x76, 0x2F, 0x31, 0x01];
        if bytes.starts_with(&PNG_MAGIC) {
            decode_png(bytes, path, space)
        } else if bytes.starts_with(&[0xFF, 0xD8]) {
            decode_jpeg(bytes, path, space)
        } else if bytes.starts_with(&EXR_MAGIC) {
            decode_exr(bytes, path)
        } else {
            Err(TextureError::Unsupported {
                path: path.to_path_buf(),
                what: format!(
                    "first bytes {:02X?}, expected a PNG, JPEG or OpenEXR signature",
                    &bytes[..bytes.len().min(8)]
                ),
            })
        }
    }

    /// Bilinear lookup at `uv` with wrap addressing (any finite uv; non-finite → texel 0).
    #[inline]
    pub fn sample(&self, uv: Vec2) -> Vec3 {
        if !uv.is_finite() {
            return self.texels[0];
        }
        let (w, h) = (self.width, self.height);
        // Continuous texel coordinates; the top row is v = 1.
        let x = uv.x.rem_euclid(1.0) * w as f32 - 0.5;
        let y = (1.0 - uv.y.rem_euclid(1.0)) * h as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let wrap = |i: f32, n: usize| (i as i64).rem_euclid(n as i64) as usize;
        let (xa, xb) = (wrap(x0, w), wrap(x0 + 1.0, w));
        let (ya, yb) = (wrap(y0, h), wrap(y0 + 1.0, h));
        let top = self.texel(xa, ya).lerp(self.texel(xb, ya), fx);
        let bottom = self.texel(xa, yb).lerp(self.texel(xb, yb), fx);
        top.lerp(bottom, fy)
    }
}

/// Refuses a size read from a file's header that is zero or larger than
/// [`Texture::MAX_TEXELS`].
fn check_size(width: u64, height: u64, path: &Path) -> Result<(), TextureError> {
    let texels = width.saturating_mul(height);
    if texels == 0 || texels > Texture::MAX_TEXELS as u64 {
        return Err(TextureError::Unsupported {
            path: path.to_path_buf(),
            what: format!(
                "the header gives a size of {width} x {height} texels; at least 1 and at most \
                 {} texels are supported",
                Texture::MAX_TEXELS
            ),
        });
    }
    Ok(())
}

fn to_linear(v: f32, space: ColorSpace) -> f32 {
    match space {
        ColorSpace::Srgb => srgb_to_linear(v),
        ColorSpace::Linear => v,
    }
}

/// Expands decoded samples (`channels` per texel, values already in [0, 1]) to RGB.
fn build(
    width: usize,
    height: usize,
    channels: usize,
    values: impl Fn(usize) -> f32,
    path: &Path,
    space: ColorSpace,
) -> Result<Texture, TextureError> {
    let n = width * height;
    // A 256-entry table would be faster for 8 bits; loading is not on the hot path.
    let texels = (0..n)
        .map(|i| {
            let b = i * channels;
            let (r, g, bl) = match channels {
                1 | 2 => (values(b), values(b), values(b)),
                _ => (values(b), values(b + 1), values(b + 2)),
            };
            Vec3::new(
                to_linear(r, space),
                to_linear(g, space),
                to_linear(bl, space),
            )
        })
        .collect();
    Texture::from_linear(width, height, texels).map_err(|_| TextureError::Dimensions {
        path: path.to_path_buf(),
        width,
        height,
        texels: n,
    })
}

fn decode_png(bytes: &[u8], path: &Path, space: ColorSpace) -> Result<Texture, TextureError> {
    let err = |e: png::DecodingError| TextureError::Png {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(err)?;
    let (w, h) = (reader.info().width, reader.info().height);
    check_size(w.into(), h.into(), path)?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| TextureError::Unsupported {
            path: path.to_path_buf(),
            what: "image too large to decode".into(),
        })?;
    let mut buf = vec![0u8; size];
    let info = reader.next_frame(&mut buf).map_err(err)?;
    let channels = info.color_type.samples();
    let (w, h) = (info.width as usize, info.height as usize);
    match info.bit_depth {
        png::BitDepth::Eight => build(w, h, channels, |i| buf[i] as f32 / 255.0, path, space),
        png::BitDepth::Sixteen => build(
            w,
            h,
            channels,
            |i| u16::from_be_bytes([buf[2 * i], buf[2 * i + 1]]) as f32 / 65535.0,
            path,
            space,
        ),
        d => Err(TextureError::Unsupported {
            path: path.to_path_buf(),
            what: format!("PNG bit depth {d:?} after expansion, expected 8 or 16"),
        }),
    }
}

fn decode_jpeg(bytes: &[u8], path: &Path, space: ColorSpace) -> Result<Texture, TextureError> {
    let err = |e: jpeg_decoder::Error| TextureError::Jpeg {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut decoder = jpeg_decoder::Decoder::new(bytes);
    decoder.read_info().map_err(err)?;
    if let Some(info) = decoder.info() {
        check_size(info.width.into(), info.height.into(), path)?;
    }
    // Two bytes per sample at most (16-bit grey), three samples at most per texel.
    decoder.set_max_decoding_buffer_size(Texture::MAX_TEXELS * 6);
    let pixels = decoder.decode().map_err(err)?;
    let info = decoder.info().ok_or_else(|| TextureError::Jpeg {
        path: path.to_path_buf(),
        message: "no frame header".into(),
    })?;
    let (w, h) = (info.width as usize, info.height as usize);
    match info.pixel_format {
        jpeg_decoder::PixelFormat::L8 => build(w, h, 1, |i| pixels[i] as f32 / 255.0, path, space),
        jpeg_decoder::PixelFormat::RGB24 => {
            build(w, h, 3, |i| pixels[i] as f32 / 255.0, path, space)
        }
        jpeg_decoder::PixelFormat::L16 => build(
            w,
            h,
            1,
            |i| u16::from_be_bytes([pixels[2 * i], pixels[2 * i + 1]]) as f32 / 65535.0,
            path,
            space,
        ),
        f => Err(TextureError::Unsupported {
            path: path.to_path_buf(),
            what: format!("JPEG pixel format {f:?}, expected grey or RGB"),
        }),
    }
}

/// Decodes the first RGB(A) layer of an OpenEXR file at its largest resolution (alpha ignored);
/// values stay linear.
fn decode_exr(bytes: &[u8], path: &Path) -> Result<Texture, TextureError> {
    use exr::prelude::*;
    let err = |message: String| TextureError::Exr {
        path: path.to_path_buf(),
        message,
    };
    // The sizes in the headers, checked before the pixels are allocated.
    let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(bytes), false)
        .map_err(|e| err(e.to_string()))?;
    for header in meta.headers.iter() {
        check_size(
            header.layer_size.width() as u64,
            header.layer_size.height() as u64,
            path,
        )?;
    }
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |size: Vec2<usize>, _: &RgbaChannels| {
                (size.width(), vec![Vec3::ZERO; size.width() * size.height()])
            },
            |(w, texels): &mut (usize, Vec<Vec3>),
             pos: Vec2<usize>,
             (r, g, b, _a): (f32, f32, f32, f32)| {
                texels[pos.y() * *w + pos.x()] = Vec3::new(r, g, b);
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| err(e.to_string()))?;
    let size = image.layer_data.size;
    let (_, texels) = image.layer_data.channel_data.pixels;
    Texture::from_linear(size.width(), size.height(), texels).map_err(|_| {
        err(format!(
            "bad dimensions {} x {}",
            size.width(),
            size.height()
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::File;

    fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) {
        let f = File::create(path).unwrap();
        let mut e = png::Encoder::new(std::io::BufWriter::new(f), w, h);
        e.set_color(png::ColorType::Rgb);
        e.set_depth(png::BitDepth::Eight);
        e.write_header().unwrap().write_image_data(rgb).unwrap();
    }

    #[test]
    fn bilinear_and_wrap() {
        // 2 x 2: top row red, green; bottom row blue, white.
        let t = Texture::from_linear(2, 2, vec![Vec3::X, Vec3::Y, Vec3::Z, Vec3::ONE]).unwrap();
        let near = |a: Vec3, b: Vec3| (a - b).abs().max_element() < 1e-5;
        // Texel centres: top-left texel at uv (0.25, 0.75).
        assert!(near(t.sample(Vec2::new(0.25, 0.75)), Vec3::X));
        assert!(near(t.sample(Vec2::new(0.75, 0.25)), Vec3::ONE));
        // Wrapping: uv + integers gives the same value, negative too.
        for uv in [Vec2::new(0.1, 0.3), Vec2::new(0.9, 0.95)] {
            let a = t.sample(uv);
            assert!(near(a, t.sample(uv + Vec2::new(3.0, -2.0))));
        }
        // At a corner (0, 0) the four texels wrap around and mix equally.
        assert!(near(
            t.sample(Vec2::ZERO),
            Vec3::splat(0.25) * (Vec3::X + Vec3::Y + Vec3::Z + Vec3::ONE)
        ));
        assert!(t.sample(Vec2::NAN).is_finite());
    }

    #[test]
    fn png_round_trip_and_srgb() {
        let dir = std::env::temp_dir().join(format!("tandem-tex-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.png");
        write_png(&p, 2, 1, &[255, 0, 128, 0, 255, 10]);
        let lin = Texture::load(&p, ColorSpace::Linear).unwrap();
        assert_eq!((lin.width(), lin.height()), (2, 1));
        assert!(
            (lin.texel(0, 0) - Vec3::new(1.0, 0.0, 128.0 / 255.0))
                .abs()
                .max_element()
                < 1e-6
        );
        let s = Texture::load(&p, ColorSpace::Srgb).unwrap();
        assert!((s.texel(0, 0).z - srgb_to_linear(128.0 / 255.0)).abs() < 1e-6);
        assert!((srgb_to_linear(128.0 / 255.0) - 0.2158605).abs() < 1e-5);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn jpeg_and_png_of_one_picture_agree() {
        let jpg = include_bytes!("../../../tests/data/python.jpg");
        let png = include_bytes!("../../../tests/data/python.png");
        let a = Texture::decode(jpg, Path::new("python.jpg"), ColorSpace::Srgb).unwrap();
        let b = Texture::decode(png, Path::new("python.png"), ColorSpace::Srgb).unwrap();
        assert_eq!((a.width(), a.height()), (b.width(), b.height()));
        let n = (a.width() * a.height()) as f32;
        let mut diff = 0.0;
        for y in 0..a.height() {
            for x in 0..a.width() {
                diff += (a.texel(x, y) - b.texel(x, y)).abs().element_sum() / 3.0;
            }
        }
        // JPEG is lossy: the mean difference is small but not zero.
        assert!(diff / n < 0.05, "mean difference {}", diff / n);
    }

    #[test]
    fn missing_and_bad_files_are_errors() {
        let missing = Path::new("/nonexistent/tandem/tex.png");
        let e = Texture::load(missing, ColorSpace::Srgb).unwrap_err();
        assert!(matches!(e, TextureError::Io { .. }));
        assert!(e.to_string().contains("/nonexistent/tandem/tex.png"));
        let (t, w) = Texture::load_or(missing, ColorSpace::Srgb, Vec3::splat(0.5));
        assert_eq!(t.sample(Vec2::new(0.3, 0.3)), Vec3::splat(0.5));
        assert!(w.unwrap().message.contains("cannot read"));
        let e = Texture::decode(b"GIF89a....", Path::new("x.gif"), ColorSpace::Srgb).unwrap_err();
        assert!(matches!(e, TextureError::Unsupported { .. }), "{e}");
        let e = Texture::decode(&[0xFF, 0xD8, 0, 1, 2], Path::new("x.jpg"), ColorSpace::Srgb)
            .unwrap_err();
        assert!(matches!(e, TextureError::Jpeg { .. }), "{e}");
        assert!(Texture::from_linear(2, 2, vec![Vec3::ONE]).is_err());
    }
}
