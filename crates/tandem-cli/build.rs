// `tandem_no_shared_data`: `../shared/data` (beside the repository) is absent and
// `TANDEM_REQUIRE_DATA` is not `1`, so that the command's data tests are reported as ignored,
// with their reason, instead of passing after a message (as `crates/tandem/build.rs` does for
// the library's tests). With `TANDEM_REQUIRE_DATA=1` (CI) they run and a missing file fails.

use std::path::Path;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(tandem_no_shared_data)");
    println!("cargo::rerun-if-env-changed=TANDEM_REQUIRE_DATA");
    println!("cargo::rerun-if-changed=build.rs");
    let manifest = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into());
    let data = Path::new(&manifest).join("../../../shared/data");
    let required = std::env::var("TANDEM_REQUIRE_DATA").is_ok_and(|v| v == "1");
    if data.is_dir() {
        println!("cargo::rerun-if-changed={}", data.display());
    } else if !required {
        println!("cargo::rustc-cfg=tandem_no_shared_data");
    }
}
