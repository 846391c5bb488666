//! What `tandem render --shard K/N` writes: the shard file (through a temporary file renamed
//! into place) and, while it renders, a marker beside it (`FILE.running`) that says which shard
//! of which render runs where, for `tandem merge --status`.

use std::fs::OpenOptions;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use tandem::shard::{id_text, ShardSpec};

/// The extension of shard files.
pub const EXTENSION: &str = "shard";
/// What is appended to a shard file's name for its marker while it renders.
pub const RUNNING_SUFFIX: &str = ".running";

/// The default shard file: `out/SCENE-K-of-N.shard`, K padded to the digits of N so that the
/// files sort in order.
pub fn default_path(scene: &Path, spec: ShardSpec) -> PathBuf {
    let stem = scene
        .file_stem()
        .map_or("render".into(), |s| s.to_string_lossy().into_owned());
    let digits = spec.count.to_string().len();
    PathBuf::from("out").join(format!(
        "{stem}-{:0digits$}-of-{}.{EXTENSION}",
        spec.index, spec.count
    ))
}

/// Checks `--out` for a shard: the `.shard` extension, and that the folder can be made and the
/// file written (without changing an existing one), before the render starts.
pub fn check_out(path: &Path) -> Result<()> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if ext.as_deref() != Some(EXTENSION) {
        bail!(
            "--out {}: a shard is written to a .{EXTENSION} file (merge shards into an image \
             with tandem merge)",
            path.display()
        );
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output folder {}", dir.display()))?;
    }
    let cannot = || format!("cannot write {}", path.display());
    if path.is_dir() {
        bail!("cannot write {}: it is a folder", path.display());
    }
    if path.exists() {
        OpenOptions::new()
            .write(true)
            .open(path)
            .with_context(cannot)?;
    } else {
        OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .with_context(cannot)?;
        std::fs::remove_file(path).with_context(cannot)?;
    }
    Ok(())
}

/// The marker of a shard file that is being rendered.
pub fn running_path(shard: &Path) -> PathBuf {
    let mut p = shard.as_os_str().to_owned();
    p.push(RUNNING_SUFFIX);
    PathBuf::from(p)
}

/// A running shard's marker, removed when dropped (after the shard file is written, or when the
/// render fails); a process that is killed leaves it behind, and the next run of the shard
/// replaces it.
pub struct Running {
    path: PathBuf,
}

impl Running {
    /// Writes the marker of shard `spec` of render `id` (of `scene`) beside `shard`.
    pub fn start(shard: &Path, id: u128, spec: ShardSpec, scene: &str) -> Result<Running> {
        let path = running_path(shard);
        let since = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let text = format!(
            "render {}\nshard {spec}\nscene {scene}\npid {}\nhost {}\nstarted {since}\n",
            id_text(id),
            std::process::id(),
            hostname()
        );
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
        Ok(Running { path })
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// What a marker says.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Marker {
    /// The render's identity, as hexadecimal.
    pub render: String,
    /// The shard.
    pub spec: ShardSpec,
    /// The scene's name.
    pub scene: String,
    /// The process rendering it.
    pub pid: u32,
    /// The machine it runs on.
    pub host: String,
    /// When it started, seconds since 1970.
    pub started: u64,
}

/// Reads a marker; `None` when it is not one (half written, or another file).
pub fn read_marker(path: &Path) -> Option<Marker> {
    let text = std::fs::read_to_string(path).ok()?;
    let field = |key: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(key)?.strip_prefix(' '))
            .map(str::to_string)
    };
    Some(Marker {
        render: field("render")?,
        spec: ShardSpec::parse(&field("shard")?).ok()?,
        scene: field("scene")?,
        pid: field("pid")?.parse().ok()?,
        host: field("host")?,
        started: field("started")?.parse().ok()?,
    })
}

/// This machine's name (`?` when the system does not say).
pub fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname writes at most that many bytes.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if rc != 0 {
        return "?".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_names_sort_and_markers_read_back() {
        let s = |k, n| ShardSpec { index: k, count: n };
        let p = default_path(Path::new("scenes/box.toml"), s(3, 12));
        assert_eq!(p, PathBuf::from("out/box-03-of-12.shard"));
        let dir = std::env::temp_dir().join(format!("tandem-marker-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let shard = dir.join("a.shard");
        {
            let _r = Running::start(&shard, 0xabc, s(2, 5), "box.toml").unwrap();
            let m = read_marker(&running_path(&shard)).unwrap();
            assert_eq!(m.spec, s(2, 5));
            assert_eq!(m.render, id_text(0xabc));
            assert_eq!(m.pid, std::process::id());
        }
        assert!(!running_path(&shard).exists());
        assert!(check_out(&dir.join("a.exr")).is_err());
        check_out(&shard).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
