//! Locating the project's shared test data (`../shared/data` beside the repository).
//!
//! Tests that need it call [`shared_data`](crate::testdata::shared_data); when the data is absent they skip with a message
//! naming the missing path, unless `TANDEM_REQUIRE_DATA=1` is set (as `.ci/run` does), in
//! which case the absence is a failure. So that the skip shows in the test summary, such tests
//! also carry `#[cfg_attr(tandem_no_shared_data, ignore = "...")]`: the build script
//! (`build.rs`) sets that cfg when the folder is absent and `TANDEM_REQUIRE_DATA` is not `1`.

use std::path::{Path, PathBuf};

/// The repository root (two levels above this crate's manifest).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap_or_else(|_| Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
}

/// The path of `rel` inside `../shared/data`, or `None` (after printing why) when it is missing.
///
/// # Panics
/// When the file is missing and `TANDEM_REQUIRE_DATA=1`: CI must run every data test.
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let path = repo_root().join("../shared/data").join(rel);
    if path.exists() {
        return Some(path);
    }
    let msg = format!(
        "SKIPPED: test data {} is missing (it lives in ../shared/data beside the repository)",
        path.display()
    );
    if std::env::var("TANDEM_REQUIRE_DATA").is_ok_and(|v| v == "1") {
        panic!("{msg}; TANDEM_REQUIRE_DATA=1 makes this a failure");
    }
    eprintln!("{msg}");
    None
}
