//! Reading the files a scene names (scene files, OBJ, MTL, textures): regular files only.
//!
//! A scene file may name any path, and `/dev/zero`, `/dev/stdin`, a FIFO or a folder is not an
//! input: reading one never ends, blocks, or fails late with a confusing message. Such a path
//! is refused before it is opened.

use std::io::Read;
use std::path::Path;

/// The bytes of the regular file at `path` (symbolic links followed), or an error for a device,
/// FIFO, socket or folder, or one that cannot be read.
pub(crate) fn read_regular_file(path: &Path) -> std::io::Result<Vec<u8>> {
    let not_regular = || {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file (a folder, device, FIFO or socket)",
        )
    };
    // Checked before opening: opening a FIFO for reading blocks until a writer comes.
    if !std::fs::metadata(path)?.is_file() {
        return Err(not_regular());
    }
    let mut file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(not_regular());
    }
    let mut bytes = Vec::with_capacity(usize::try_from(meta.len()).unwrap_or(0).min(1 << 30));
    file.read_to_end(&mut bytes)?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_and_folders_are_refused() {
        for p in ["/dev/zero", "/dev/null", "/"] {
            if Path::new(p).exists() {
                let e = read_regular_file(Path::new(p)).unwrap_err();
                assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput, "{p}: {e}");
                assert!(e.to_string().contains("not a regular file"), "{p}: {e}");
            }
        }
        let e = read_regular_file(Path::new("/nonexistent/tandem/x.obj")).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::NotFound);
        let own = Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml");
        assert!(read_regular_file(&own).unwrap().starts_with(b"[package]"));
    }
}
