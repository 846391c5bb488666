//! Errors of scene loading. Every message names the file, the line where it is known, and what
//! was wrong, in the form `FILE:LINE: what`.

use std::fmt;
use std::path::PathBuf;

/// A 1-based line number that may be unknown (formats as `:N` or as nothing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LineRef(pub Option<usize>);

impl fmt::Display for LineRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(line) => write!(f, ":{line}"),
            None => Ok(()),
        }
    }
}

/// Why a scene could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A file could not be read (missing, unreadable, not UTF-8).
    #[error("{}: cannot read {what}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What kind of file it was meant to be ("OBJ file", "MTL file named by ...").
        what: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The OBJ text is malformed or holds values that cannot be rendered.
    #[error("{}{line}: {message}", path.display())]
    Obj {
        /// The OBJ file.
        path: PathBuf,
        /// The line, where known.
        line: LineRef,
        /// What was wrong.
        message: String,
    },
    /// The MTL text is malformed.
    #[error("{}{line}: {message}", path.display())]
    Mtl {
        /// The MTL file.
        path: PathBuf,
        /// The line, where known.
        line: LineRef,
        /// What was wrong.
        message: String,
    },
    /// The scene file is not valid TOML or does not match the schema (unknown key, wrong type).
    /// The message comes from the TOML parser and holds the line and column.
    #[error("{}: {message}", path.display())]
    SceneFile {
        /// The scene file.
        path: PathBuf,
        /// The parser's message, with line, column and the offending text.
        message: String,
    },
    /// A value in a scene file is out of range or inconsistent (zero image size, `spp = 0`, a
    /// camera without a valid direction, an unknown material name, ...).
    #[error("{}{line}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The line of the offending key, where it could be found.
        line: LineRef,
        /// What was wrong, naming the key.
        message: String,
    },
    /// The file has no triangles that can be rendered.
    #[error("{}: the scene is empty: {message}", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
        /// Why (no faces at all, or all of them degenerate).
        message: String,
    },
    /// The path's extension is neither `.toml` nor `.obj`.
    #[error("{}: unsupported scene file type (expected a .toml scene file or a .obj model)", path.display())]
    UnsupportedFileType {
        /// The file.
        path: PathBuf,
    },
}
