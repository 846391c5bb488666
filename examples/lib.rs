//! Shared by Tandem's examples: where the shipped scene is.
//!
//! Run an example with `cargo run --release -p tandem-examples --example NAME`; `cargo test`
//! runs each at a tiny size.

use std::path::PathBuf;

/// The Cornell box shipped in the repository's `scenes/`.
pub fn cornell_box() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenes/cornell-box.toml"
    ))
}

/// A folder for the examples' images (`out/examples`), created if needed.
pub fn out_dir() -> std::io::Result<PathBuf> {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../out/examples"));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}
