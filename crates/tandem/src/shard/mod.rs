//! Shards of a distributed render: one render's samples split into `N` disjoint parts that
//! separate processes (or machines) render, each writing a shard file of the film's exact sums,
//! which are then added into the one image.
//!
//! Shard `K` of `N` ([`ShardSpec`]) renders the sample indices `s` with `s mod N = K - 1` of
//! every pixel (the driver's [`RenderOptions::sample_stride`]): every shard costs about the same,
//! and every pixel's samples are spread over all of them. Every random number is keyed by
//! (seed, pixel, sample index, dimension) and the film sums fixed-point integers, so the
//! shards' sums added ([`crate::film::Film::add_sums`]) are exactly those of one render of all
//! the samples: the image is the same bit for bit. Light-path splats and light-path counts add
//! the same way. A time-limited shard records the samples it finished, per pixel, and the
//! merged image divides each pixel's sum by its own count.
//!
//! A [`ShardFile`] holds the sums, the shard's place, the render's identity ([`render_id`]: a
//! hash of the scene file, the scene as loaded, the settings and `N`) and statistics; its binary
//! form ([`format`](mod@format)) has a magic, a version, a length and an XXH64 checksum ([`hash`]), so a
//! truncated or damaged file is an error that names it. [`check_set`] checks that shards
//! belong to one render before they are added.

pub mod format;
pub mod hash;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::film::FilmSums;
use crate::integrator::RenderOptions;
use crate::scene::{Environment, Scene, SceneError};

pub use format::ShardError;

/// The most shards a render may be split into.
pub const MAX_SHARDS: u32 = 1 << 16;

/// Shard `index` (1-based) of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ShardSpec {
    /// Which shard, `1..=count`.
    pub index: u32,
    /// How many shards the render is split into, `1..=`[`MAX_SHARDS`].
    pub count: u32,
}

impl ShardSpec {
    /// Parses `K/N` (`1 <= K <= N <= MAX_SHARDS`).
    pub fn parse(text: &str) -> Result<ShardSpec, String> {
        let bad = || format!("\"{text}\" is not a shard K/N with 1 <= K <= N <= {MAX_SHARDS}");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let k: u32 = k.trim().parse().map_err(|_| bad())?;
        let n: u32 = n.trim().parse().map_err(|_| bad())?;
        if k == 0 || k > n || n > MAX_SHARDS {
            return Err(bad());
        }
        Ok(ShardSpec { index: k, count: n })
    }

    /// The sample index of the shard's first sample in every pixel: `K - 1`.
    pub fn first_sample(&self) -> u32 {
        self.index - 1
    }

    /// How many of a pixel's `spp` samples (indices `0 .. spp`) are the shard's.
    pub fn samples_of(&self, spp: u32) -> u32 {
        let first = self.first_sample();
        if spp <= first {
            0
        } else {
            (spp - first).div_ceil(self.count)
        }
    }

    /// `options` set to render this shard's samples: first sample `K - 1`, stride `N` (render
    /// [`ShardSpec::samples_of`] samples per pixel with them).
    pub fn options(&self, options: &RenderOptions) -> RenderOptions {
        RenderOptions {
            first_sample: self.first_sample(),
            sample_stride: self.count,
            ..options.clone()
        }
    }
}

impl std::fmt::Display for ShardSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The identity of a sharded render: a 128-bit hash of the Tandem version, the scene file's
/// bytes, the scene as loaded (every triangle, normal and texture coordinate, every material
/// with its textures, the camera and the environment: what the models and images it names
/// hold), the render settings (size, samples, depth, technique, seed) and the shard count.
/// Shards merge only with shards of the same identity. File paths are left out, so the same
/// scene in another folder (another machine's mount) is the same render.
pub fn render_id(scene: &Scene, shards: u32) -> Result<u128, SceneError> {
    let file = std::fs::read(&scene.source).map_err(|source| SceneError::Io {
        path: scene.source.clone(),
        what: "scene file".into(),
        source,
    })?;
    let mut h = hash::IdHasher::default();
    h.field("version", env!("CARGO_PKG_VERSION").as_bytes());
    h.field("scene file", &file);
    let m = &scene.mesh;
    h.field("positions", bytemuck::cast_slice(&m.positions));
    h.field("normals", bytemuck::cast_slice(&m.normals));
    h.field("uvs", bytemuck::cast_slice(&m.uvs));
    h.field("materials of triangles", bytemuck::cast_slice(&m.material));
    // The rest by its Debug form (exact for floats: Rust prints the shortest string that reads
    // back as the same value).
    let _ = write!(h, "{:?}{:?}", scene.materials, scene.camera);
    if scene.environments.is_empty() {
        h.bytes(b"no environment");
    }
    for e in &scene.environments {
        match e {
            Environment::Uniform { .. } | Environment::Sky(_) => {
                let _ = write!(h, "{e:?}");
            }
            Environment::Map {
                image,
                scale,
                up,
                rotation_degrees,
                ..
            } => {
                let _ = write!(h, "map {image:?} {scale:?} {up:?} {rotation_degrees:?}");
            }
        }
    }
    let _ = write!(h, "{:?}{:?}", scene.portals, scene.settings);
    h.field("shards", &shards.to_le_bytes());
    Ok(h.finish())
}

/// What a shard's render did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ShardStats {
    /// Samples finished.
    pub samples: u64,
    /// Wall time of the render, nanoseconds.
    pub wall_nanos: u64,
    /// Worker threads.
    pub threads: u32,
    /// The tracer's name.
    pub tracer: String,
    /// Closest-hit rays traced.
    pub closest_rays: u64,
    /// Shadow rays traced.
    pub shadow_rays: u64,
    /// Light-path splats on the film.
    pub splats: u64,
    /// Splats outside the film.
    pub splats_outside: u64,
    /// Samples that were not finite (kept out).
    pub nonfinite: u64,
    /// Splats that were not finite (kept out).
    pub nonfinite_splats: u64,
    /// Whether the shard stopped before its last sample (time limit or interrupt).
    pub stopped_early: bool,
}

impl ShardStats {
    /// The statistics of a render.
    pub fn of(stats: &crate::integrator::RenderStats) -> ShardStats {
        let t = &stats.totals;
        ShardStats {
            samples: t.samples,
            wall_nanos: stats.wall.as_nanos().min(u64::MAX as u128) as u64,
            threads: stats.threads as u32,
            tracer: stats.tracer.clone(),
            closest_rays: t.closest_rays,
            shadow_rays: t.shadow_rays,
            splats: t.splats,
            splats_outside: t.splats_outside,
            nonfinite: t.nonfinite,
            nonfinite_splats: t.nonfinite_splats,
            stopped_early: stats.stopped_early,
        }
    }
}

/// One shard of a render: its place, the render it belongs to, what it did, and its film's
/// exact sums.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ShardFile {
    /// The render's identity ([`render_id`]).
    pub render_id: u128,
    /// Which shard of how many.
    pub spec: ShardSpec,
    /// The Tandem version that rendered it.
    pub version: String,
    /// The scene file's name (for messages).
    pub scene: String,
    /// The technique's name.
    pub integrator: String,
    /// Samples per pixel of the whole render (all shards).
    pub spp: u32,
    /// Seed of the render.
    pub seed: u64,
    /// The time limit the shard ran under, milliseconds (0: none).
    pub time_limit_ms: u64,
    /// What the render did.
    pub stats: ShardStats,
    /// The film's sums.
    pub film: FilmSums,
}

impl ShardFile {
    /// Reads and checks a shard file (magic, version, length, checksum, consistency).
    pub fn read(path: &Path) -> Result<ShardFile, ShardError> {
        let bytes = std::fs::read(path).map_err(|source| ShardError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        format::decode(&bytes).map_err(|message| ShardError::Format {
            path: path.to_path_buf(),
            message,
        })
    }

    /// Writes the shard to `path` through a temporary file beside it that is renamed into
    /// place, so that `path` is either absent or complete.
    pub fn write(&self, path: &Path) -> Result<(), ShardError> {
        let io = |source| ShardError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".partial");
        let tmp = PathBuf::from(tmp);
        std::fs::write(&tmp, format::encode(self)).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }
}

/// Why shards cannot be merged.
#[derive(Debug, thiserror::Error)]
pub enum SetError {
    /// No shard was given.
    #[error("no shard files given")]
    Empty,
    /// A shard belongs to another render than the first.
    #[error(
        "{} is not a shard of the same render as {}: {why}",
        path.display(),
        first.display()
    )]
    Foreign {
        /// The shard that differs.
        path: PathBuf,
        /// The first shard.
        first: PathBuf,
        /// What differs.
        why: String,
    },
    /// Two files are the same shard.
    #[error("{} and {} are both shard {spec}", a.display(), b.display())]
    Duplicate {
        /// One file.
        a: PathBuf,
        /// The other.
        b: PathBuf,
        /// The shard.
        spec: ShardSpec,
    },
    /// Shards are missing and a partial merge was not asked for.
    #[error(
        "{} of {count} shards are missing: {} (merge what is there with --partial)",
        missing.len(),
        list_ranges(missing)
    )]
    Missing {
        /// The shards' count.
        count: u32,
        /// The missing shards' indices.
        missing: Vec<u32>,
    },
}

/// Shards checked to be parts of one render, ordered by index.
#[derive(Debug)]
pub struct ShardSet {
    /// The shards, by index, with their files.
    pub shards: Vec<(PathBuf, ShardFile)>,
    /// The indices of the shards of the render that are not there.
    pub missing: Vec<u32>,
}

/// Checks that `shards` are parts of one render (same identity, shard count, version, image
/// size and film exponent) with no shard twice; missing shards are an error unless `partial`.
pub fn check_set(shards: Vec<(PathBuf, ShardFile)>, partial: bool) -> Result<ShardSet, SetError> {
    let Some((first_path, first)) = shards.first() else {
        return Err(SetError::Empty);
    };
    let mut by_index: BTreeMap<u32, usize> = BTreeMap::new();
    for (i, (path, s)) in shards.iter().enumerate() {
        let why = if s.spec.count != first.spec.count {
            Some(format!(
                "it is one of {} shards, not {}",
                s.spec.count, first.spec.count
            ))
        } else if s.version != first.version {
            Some(format!(
                "it was rendered by Tandem {}, not {}",
                s.version, first.version
            ))
        } else if s.render_id != first.render_id {
            Some(describe_difference(s, first))
        } else if (s.film.width, s.film.height, s.film.exponent)
            != (first.film.width, first.film.height, first.film.exponent)
        {
            Some("its film differs in size or range".to_string())
        } else {
            None
        };
        if let Some(why) = why {
            return Err(SetError::Foreign {
                path: path.clone(),
                first: first_path.clone(),
                why,
            });
        }
        if let Some(&j) = by_index.get(&s.spec.index) {
            return Err(SetError::Duplicate {
                a: shards[j].0.clone(),
                b: path.clone(),
                spec: s.spec,
            });
        }
        by_index.insert(s.spec.index, i);
    }
    let count = first.spec.count;
    let missing: Vec<u32> = (1..=count).filter(|k| !by_index.contains_key(k)).collect();
    if !missing.is_empty() && !partial {
        return Err(SetError::Missing { count, missing });
    }
    let mut shards = shards;
    shards.sort_by_key(|(_, s)| s.spec.index);
    Ok(ShardSet { shards, missing })
}

/// Why two shards of different identity differ, as far as the file says.
fn describe_difference(s: &ShardFile, first: &ShardFile) -> String {
    let mut d = Vec::new();
    if s.scene != first.scene {
        d.push(format!("scene {} against {}", s.scene, first.scene));
    }
    if s.seed != first.seed {
        d.push(format!("seed {} against {}", s.seed, first.seed));
    }
    if s.spp != first.spp {
        d.push(format!("{} samples per pixel against {}", s.spp, first.spp));
    }
    if (s.film.width, s.film.height) != (first.film.width, first.film.height) {
        d.push(format!(
            "{}×{} pixels against {}×{}",
            s.film.width, s.film.height, first.film.width, first.film.height
        ));
    }
    if s.integrator != first.integrator {
        d.push(format!("{} against {}", s.integrator, first.integrator));
    }
    if d.is_empty() {
        "the render identities differ (the scene, its models or the settings changed)".into()
    } else {
        format!("the render identities differ ({})", d.join(", "))
    }
}

/// `1-3, 5, 7-8`.
pub fn list_ranges(indices: &[u32]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let mut j = i;
        while j + 1 < indices.len() && indices[j + 1] == indices[j] + 1 {
            j += 1;
        }
        parts.push(if j == i {
            indices[i].to_string()
        } else {
            format!("{}-{}", indices[i], indices[j])
        });
        i = j + 1;
    }
    parts.join(", ")
}

/// A render identity as 32 hexadecimal digits.
pub fn id_text(id: u128) -> String {
    format!("{id:032x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_split_the_samples_disjointly() {
        assert_eq!(
            ShardSpec::parse("3/7"),
            Ok(ShardSpec { index: 3, count: 7 })
        );
        for bad in ["0/3", "4/3", "1", "a/b", "1/0", "1/65537", "-1/2", ""] {
            assert!(ShardSpec::parse(bad).is_err(), "{bad}");
        }
        for n in [1u32, 2, 3, 7, 64] {
            for spp in [1u32, 5, 16, 63, 64, 100] {
                let total: u32 = (1..=n)
                    .map(|k| ShardSpec { index: k, count: n }.samples_of(spp))
                    .sum();
                assert_eq!(total, spp, "{n} shards of {spp}");
                for k in 1..=n {
                    let s = ShardSpec { index: k, count: n };
                    let want = (0..spp).filter(|i| i % n == k - 1).count() as u32;
                    assert_eq!(s.samples_of(spp), want);
                }
            }
        }
    }

    /// The Cornell box, small.
    fn cornell(integrator: crate::scene::IntegratorKind) -> Scene {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/cornell-box.toml");
        crate::scene::load_with(path.as_ref(), |s| {
            s.width = 12;
            s.height = 10;
            s.spp = 7;
            s.integrator = integrator;
        })
        .unwrap()
    }

    fn render_into(scene: &Scene, film: &crate::film::Film, spec: Option<ShardSpec>) -> u64 {
        use crate::integrator::{render, RenderControl};
        let bvh = crate::accel::Bvh::build(&scene.mesh.positions, Default::default());
        let tracer = crate::tracer::CpuTracer::new(bvh);
        let shading = crate::interaction::ShadingScene::new(scene);
        let base = RenderOptions {
            threads: 2,
            ..RenderOptions::default()
        };
        let mut settings = scene.settings.clone();
        let options = match spec {
            Some(s) => {
                settings.spp = s.samples_of(settings.spp);
                s.options(&base)
            }
            None => base,
        };
        let control = RenderControl::default();
        render(&shading, &settings, &tracer, film, &options, &control)
            .totals
            .samples
    }

    #[test]
    fn shards_add_up_to_the_single_render_exactly() {
        use crate::film::{peak_radiance, Film};
        use crate::scene::IntegratorKind;
        for kind in IntegratorKind::ALL {
            let scene = cornell(kind);
            let (w, h) = (scene.settings.width, scene.settings.height);
            let peak = peak_radiance(&scene);
            let single = Film::with_peak(w, h, peak);
            render_into(&scene, &single, None);
            for n in [1u32, 2, 3, 7] {
                let merged = Film::with_peak(w, h, peak);
                let mut samples = 0;
                for k in 1..=n {
                    let part = Film::with_peak(w, h, peak);
                    samples += render_into(&scene, &part, Some(ShardSpec { index: k, count: n }));
                    merged.add_sums(&part.sums()).unwrap();
                }
                assert_eq!(samples, (w * h * 7) as u64);
                assert_eq!(merged.sums(), single.sums(), "{kind:?}, {n} shards");
                assert_eq!(merged.image(), single.image());
            }
            assert!(single.image().iter().any(|p| p.x > 0.0));
            let id = |s: &Scene, n| render_id(s, n).unwrap();
            assert_eq!(id(&scene, 3), id(&cornell(kind), 3));
            assert_ne!(id(&scene, 3), id(&scene, 4));
            let mut other = cornell(kind);
            other.settings.seed = 1;
            assert_ne!(id(&scene, 3), id(&other, 3));
        }
    }

    #[test]
    fn ranges_read_as_ranges() {
        assert_eq!(list_ranges(&[1, 2, 3, 5, 7, 8]), "1-3, 5, 7-8");
        assert_eq!(list_ranges(&[4]), "4");
        assert_eq!(list_ranges(&[]), "");
    }
}
