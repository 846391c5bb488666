//! The binary form of a [`ShardFile`], little-endian throughout:
//!
//! ```text
//! header (32 bytes)
//!   magic       8 bytes  "TANDSHRD"
//!   version     u32      1
//!   reserved    u32      0
//!   length      u64      bytes of the payload
//!   checksum    u64      XXH64 of the payload, seed = length
//! payload
//!   render id u128; shard index u32, count u32
//!   Tandem version, scene name, technique: strings (u32 length, UTF-8)
//!   spp u32, seed u64, time limit (ms) u64
//!   statistics: samples, wall ns u64; threads u32; tracer string; closest rays, shadow rays,
//!     splats, splats outside, non-finite samples, non-finite splats u64; stopped early u8
//!   film: width u32, height u32, exponent i32, light paths u64, clamped u64,
//!     width·height pixels of (r, g, b i128; count u64),
//!     splats present u8 (0 or 1), and if 1 width·height splat pixels of the same form
//! ```
//!
//! Reading checks the magic, the version, the length against the file's, the checksum, and
//! then every field's range, so that a truncated, damaged or foreign file is an error, never a
//! panic or a wrong image.

use std::path::PathBuf;

use super::hash::xxh64;
use super::{ShardFile, ShardSpec, ShardStats, MAX_SHARDS};
use crate::film::{FilmSums, PixelSums, MAX_EXPONENT, MIN_EXPONENT};
use crate::scene::RenderSettings;

/// The first bytes of every shard file.
pub const MAGIC: [u8; 8] = *b"TANDSHRD";
/// The format version this build writes and reads.
pub const VERSION: u32 = 1;
/// Bytes of the header.
pub const HEADER_BYTES: usize = 32;
/// Bytes of one pixel's sums.
const PIXEL_BYTES: usize = 3 * 16 + 8;

/// Why a shard file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    /// Reading or writing the file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a complete, intact shard file of this version.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
}

/// The file bytes of `shard`.
pub fn encode(shard: &ShardFile) -> Vec<u8> {
    let f = &shard.film;
    let pixels = f.pixels.len() * (1 + f.splats.is_some() as usize);
    let mut p = Vec::with_capacity(256 + pixels * PIXEL_BYTES);
    p.extend_from_slice(&shard.render_id.to_le_bytes());
    put_u32(&mut p, shard.spec.index);
    put_u32(&mut p, shard.spec.count);
    put_str(&mut p, &shard.version);
    put_str(&mut p, &shard.scene);
    put_str(&mut p, &shard.integrator);
    put_u32(&mut p, shard.spp);
    put_u64(&mut p, shard.seed);
    put_u64(&mut p, shard.time_limit_ms);
    let s = &shard.stats;
    put_u64(&mut p, s.samples);
    put_u64(&mut p, s.wall_nanos);
    put_u32(&mut p, s.threads);
    put_str(&mut p, &s.tracer);
    for v in [
        s.closest_rays,
        s.shadow_rays,
        s.splats,
        s.splats_outside,
        s.nonfinite,
        s.nonfinite_splats,
    ] {
        put_u64(&mut p, v);
    }
    p.push(s.stopped_early as u8);
    put_u32(&mut p, f.width);
    put_u32(&mut p, f.height);
    p.extend_from_slice(&f.exponent.to_le_bytes());
    put_u64(&mut p, f.light_paths);
    put_u64(&mut p, f.clamped);
    put_pixels(&mut p, &f.pixels);
    match &f.splats {
        Some(s) => {
            p.push(1);
            put_pixels(&mut p, s);
        }
        None => p.push(0),
    }
    let mut out = Vec::with_capacity(HEADER_BYTES + p.len());
    out.extend_from_slice(&MAGIC);
    put_u32(&mut out, VERSION);
    put_u32(&mut out, 0);
    put_u64(&mut out, p.len() as u64);
    put_u64(&mut out, xxh64(&p, p.len() as u64));
    out.extend_from_slice(&p);
    out
}

/// A shard from its file bytes, or what is wrong with them.
pub fn decode(bytes: &[u8]) -> Result<ShardFile, String> {
    if bytes.len() < HEADER_BYTES {
        if bytes.len() >= 8 && bytes[..8] != MAGIC {
            return Err("not a Tandem shard file (no TANDSHRD at its start)".into());
        }
        return Err(format!(
            "truncated: {} bytes, shorter than the {HEADER_BYTES}-byte header",
            bytes.len()
        ));
    }
    if bytes[..8] != MAGIC {
        return Err("not a Tandem shard file (no TANDSHRD at its start)".into());
    }
    let mut h = Reader {
        bytes: &bytes[8..HEADER_BYTES],
        at: 0,
    };
    let version = h.u32()?;
    if version != VERSION {
        return Err(format!(
            "shard format version {version}; this Tandem reads version {VERSION}"
        ));
    }
    if h.u32()? != 0 {
        return Err("damaged: the header's reserved field is not zero".into());
    }
    let length = h.u64()?;
    let checksum = h.u64()?;
    let payload = &bytes[HEADER_BYTES..];
    if (payload.len() as u64) < length {
        return Err(format!(
            "truncated: the header promises {length} bytes after it, the file has {}",
            payload.len()
        ));
    }
    if payload.len() as u64 > length {
        return Err(format!(
            "{} bytes of garbage after the {length} bytes the header promises",
            payload.len() as u64 - length
        ));
    }
    if xxh64(payload, length) != checksum {
        return Err("damaged: the checksum does not match the contents".into());
    }
    let mut r = Reader {
        bytes: payload,
        at: 0,
    };
    let render_id = r.u128()?;
    let spec = ShardSpec {
        index: r.u32()?,
        count: r.u32()?,
    };
    if spec.index == 0 || spec.index > spec.count || spec.count > MAX_SHARDS {
        return Err(format!("shard {spec} is out of range"));
    }
    let version = r.string()?;
    let scene = r.string()?;
    let integrator = r.string()?;
    let spp = r.u32()?;
    let seed = r.u64()?;
    let time_limit_ms = r.u64()?;
    let samples = r.u64()?;
    let wall_nanos = r.u64()?;
    let threads = r.u32()?;
    let tracer = r.string()?;
    let mut c = [0u64; 6];
    for v in &mut c {
        *v = r.u64()?;
    }
    let stopped_early = r.flag()?;
    let stats = ShardStats {
        samples,
        wall_nanos,
        threads,
        tracer,
        closest_rays: c[0],
        shadow_rays: c[1],
        splats: c[2],
        splats_outside: c[3],
        nonfinite: c[4],
        nonfinite_splats: c[5],
        stopped_early,
    };
    let width = r.u32()?;
    let height = r.u32()?;
    let exponent = r.u32()? as i32;
    let n = width as u64 * height as u64;
    if width == 0
        || height == 0
        || width > RenderSettings::MAX_DIMENSION
        || height > RenderSettings::MAX_DIMENSION
        || n > RenderSettings::MAX_PIXELS
    {
        return Err(format!("a film of {width}×{height} pixels is out of range"));
    }
    if !(MIN_EXPONENT..=MAX_EXPONENT).contains(&exponent) {
        return Err(format!("film exponent {exponent} is out of range"));
    }
    let light_paths = r.u64()?;
    let clamped = r.u64()?;
    let pixels = r.pixels(n as usize)?;
    let splats = if r.flag()? {
        Some(r.pixels(n as usize)?)
    } else {
        None
    };
    if r.at != payload.len() {
        return Err(format!(
            "{} unread bytes at the end of the contents",
            payload.len() - r.at
        ));
    }
    Ok(ShardFile {
        render_id,
        spec,
        version,
        scene,
        integrator,
        spp,
        seed,
        time_limit_ms,
        stats,
        film: FilmSums {
            width,
            height,
            exponent,
            pixels,
            splats,
            light_paths,
            clamped,
        },
    })
}

fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_u64(out: &mut Vec<u8>, v: u64) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    put_u32(out, s.len() as u32);
    out.extend_from_slice(s.as_bytes());
}

fn put_pixels(out: &mut Vec<u8>, pixels: &[PixelSums]) {
    for p in pixels {
        for v in p.sum {
            out.extend_from_slice(&v.to_le_bytes());
        }
        put_u64(out, p.count);
    }
}

/// Reads fields in order; running out of bytes is an error naming the offset.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if self.bytes.len() - self.at < n {
            return Err(format!(
                "the contents end at byte {} inside a field of {n} bytes",
                self.bytes.len()
            ));
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    fn u128(&mut self) -> Result<u128, String> {
        Ok(u128::from_le_bytes(self.array()?))
    }

    fn flag(&mut self) -> Result<bool, String> {
        match self.take(1)?[0] {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(format!("byte {} is {b}, not a flag (0 or 1)", self.at - 1)),
        }
    }

    fn string(&mut self) -> Result<String, String> {
        let n = self.u32()? as usize;
        let at = self.at;
        let b = self.take(n)?;
        String::from_utf8(b.to_vec()).map_err(|_| format!("the text at byte {at} is not UTF-8"))
    }

    fn pixels(&mut self, n: usize) -> Result<Vec<PixelSums>, String> {
        let raw = self.take(n.checked_mul(PIXEL_BYTES).ok_or("too many pixels")?)?;
        Ok(raw
            .chunks_exact(PIXEL_BYTES)
            .map(|c| {
                let i = |k: usize| {
                    let mut a = [0u8; 16];
                    a.copy_from_slice(&c[16 * k..16 * k + 16]);
                    i128::from_le_bytes(a)
                };
                let mut a = [0u8; 8];
                a.copy_from_slice(&c[48..56]);
                PixelSums {
                    sum: [i(0), i(1), i(2)],
                    count: u64::from_le_bytes(a),
                }
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shard() -> ShardFile {
        let (w, h) = (5u32, 3u32);
        let pixels: Vec<PixelSums> = (0..w * h)
            .map(|i| PixelSums {
                sum: [i as i128 * 1_000_000_007, -(i as i128) << 90, 7],
                count: 2,
            })
            .collect();
        ShardFile {
            render_id: 0x0123_4567_89ab_cdef_0011_2233_4455_6677,
            spec: ShardSpec { index: 2, count: 3 },
            version: "0.1.0".into(),
            scene: "box.toml".into(),
            integrator: "pt".into(),
            spp: 6,
            seed: 9,
            time_limit_ms: 0,
            stats: ShardStats {
                samples: 30,
                threads: 2,
                tracer: "cpu".into(),
                ..ShardStats::default()
            },
            film: FilmSums {
                width: w,
                height: h,
                exponent: 4,
                pixels: pixels.clone(),
                splats: Some(pixels),
                light_paths: 30,
                clamped: 1,
            },
        }
    }

    #[test]
    fn a_shard_reads_back_as_written() {
        let s = shard();
        let bytes = encode(&s);
        assert_eq!(decode(&bytes), Ok(s.clone()));
        let mut t = s;
        t.film.splats = None;
        assert_eq!(decode(&encode(&t)), Ok(t));
    }

    #[test]
    fn every_truncation_and_every_flipped_bit_is_an_error() {
        let bytes = encode(&shard());
        for n in 0..bytes.len() {
            assert!(decode(&bytes[..n]).is_err(), "{n} bytes");
        }
        for i in 0..bytes.len() {
            for bit in [0, 3, 7] {
                let mut b = bytes.clone();
                b[i] ^= 1 << bit;
                assert!(decode(&b).is_err(), "byte {i} bit {bit}");
            }
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(decode(&longer).unwrap_err().contains("garbage"));
        assert!(decode(b"P6 not a shard at all, really not")
            .unwrap_err()
            .contains("not a Tandem shard"));
        let mut v2 = bytes;
        v2[8] = 2;
        assert!(decode(&v2).unwrap_err().contains("version 2"));
    }
}
