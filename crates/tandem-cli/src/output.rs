//! Where `tandem render` writes its image: the format chosen by the extension, the files checked
//! before the render starts, and a fallback when writing still fails afterwards.

use std::fs::OpenOptions;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use tandem::film::Film;

/// An image file format `--out` accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// OpenEXR (32-bit float radiance), with an 8-bit PNG preview beside it.
    Exr,
    /// An 8-bit sRGB PNG only (clipped at 1 after the exposure; no EXR is written).
    Png,
}

/// The image files of a render.
#[derive(Clone, Debug)]
pub struct Output {
    /// The path given (or the default).
    pub path: PathBuf,
    /// Its format, from the extension.
    pub format: Format,
}

impl Output {
    /// The output for `path`: `.exr` writes the EXR and a PNG preview beside it, `.png` the
    /// PNG only (the extension's case does not matter); anything else is refused.
    pub fn new(path: PathBuf) -> Result<Output> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let format = match ext.as_deref() {
            Some("exr") => Format::Exr,
            Some("png") => Format::Png,
            _ => bail!(
                "--out {}: the image format is chosen by the extension: .exr (radiance, with a \
                 PNG preview beside it) or .png (8-bit preview only)",
                path.display()
            ),
        };
        Ok(Output { path, format })
    }

    /// Every file the render writes, in order.
    pub fn files(&self) -> Vec<PathBuf> {
        match self.format {
            Format::Exr => vec![self.path.clone(), self.path.with_extension("png")],
            Format::Png => vec![self.path.clone()],
        }
    }

    /// Creates the output folder and checks that every file can be written, without changing
    /// an existing one: a file that exists is opened for writing (not truncated), one that does
    /// not is created and removed again. Run before the render, so that a long render is not
    /// lost to a typo.
    pub fn check_writable(&self) -> Result<()> {
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create output folder {}", dir.display()))?;
        }
        for f in self.files() {
            let cannot = || format!("cannot write {}", f.display());
            if f.is_dir() {
                bail!("cannot write {}: it is a folder", f.display());
            }
            if f.exists() {
                OpenOptions::new()
                    .write(true)
                    .open(&f)
                    .with_context(cannot)?;
            } else {
                OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .open(&f)
                    .with_context(cannot)?;
                std::fs::remove_file(&f).with_context(cannot)?;
            }
        }
        Ok(())
    }

    /// Writes `film` (the PNG at `exposure` stops). If a file cannot be written, the image is
    /// written to the system's temporary folder instead and the error names where; the caller
    /// prints what was written either way.
    pub fn write(&self, film: &Film, exposure: f32) -> Result<Vec<PathBuf>, WriteFailure> {
        match write_files(film, exposure, self.format, &self.files()) {
            Ok(()) => Ok(self.files()),
            Err(error) => {
                let stem = self
                    .path
                    .file_stem()
                    .map_or("render".into(), |s| s.to_string_lossy().into_owned());
                let base = std::env::temp_dir().join(format!(
                    "tandem-{stem}-{}.{}",
                    std::process::id(),
                    match self.format {
                        Format::Exr => "exr",
                        Format::Png => "png",
                    }
                ));
                let fallback = Output {
                    path: base,
                    format: self.format,
                };
                let saved = write_files(film, exposure, self.format, &fallback.files())
                    .map(|()| fallback.files());
                Err(WriteFailure { error, saved })
            }
        }
    }
}

/// Writing the image failed: why, and where it was written instead (or why that failed too).
#[derive(Debug)]
pub struct WriteFailure {
    /// The first error.
    pub error: anyhow::Error,
    /// The files written to the temporary folder instead, or the error that stopped that too.
    pub saved: Result<Vec<PathBuf>>,
}

impl WriteFailure {
    /// The failure as an error that says where the image went.
    pub fn into_error(self) -> anyhow::Error {
        let first = crate::error_text(&self.error);
        match self.saved {
            Ok(files) => {
                anyhow::anyhow!("{first}; the image was written to {} instead", list(&files))
            }
            Err(e) => anyhow::anyhow!(
                "{first}; writing it to the temporary folder failed too ({}): the image is lost",
                crate::error_text(&e)
            ),
        }
    }
}

fn write_files(film: &Film, exposure: f32, format: Format, files: &[PathBuf]) -> Result<()> {
    match format {
        Format::Exr => {
            film.write_exr(&files[0])?;
            film.write_png(&files[1], exposure)?;
        }
        Format::Png => film.write_png(&files[0], exposure)?,
    }
    Ok(())
}

/// `a`, `a and b`, `a, b and c`.
pub fn list(files: &[PathBuf]) -> String {
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    match names.split_last() {
        None => String::new(),
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} and {last}", rest.join(", ")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_follows_the_extension() {
        assert_eq!(Output::new("a/b.EXR".into()).unwrap().format, Format::Exr);
        assert_eq!(Output::new("b.png".into()).unwrap().format, Format::Png);
        assert!(Output::new("b.jpg".into()).is_err());
        assert!(Output::new("b".into()).is_err());
        let exr = Output::new("a/b.exr".into()).unwrap();
        assert_eq!(exr.files(), [PathBuf::from("a/b.exr"), "a/b.png".into()]);
    }

    #[test]
    fn lists_read_as_words() {
        let f = |v: &[&str]| list(&v.iter().map(PathBuf::from).collect::<Vec<_>>());
        assert_eq!(f(&["a"]), "a");
        assert_eq!(f(&["a", "b"]), "a and b");
        assert_eq!(f(&["a", "b", "c"]), "a, b and c");
    }
}
