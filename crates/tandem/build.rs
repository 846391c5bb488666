// Facts about the build machine for the tests, so that a test which cannot run here is
// reported as ignored, with its reason, in the ordinary `cargo test` summary instead of passing
// after a message the harness captures:
//
// - `tandem_no_shared_data`: `../shared/data` (beside the repository) is absent and
//   `TANDEM_REQUIRE_DATA` is not `1`. With `TANDEM_REQUIRE_DATA=1` (CI) the tests run and a
//   missing file fails them.
// - `tandem_no_avx512`: the processor has no AVX-512 (F, VL, BW, DQ), so the sixteen-lane
//   kernels cannot be compared with the eight-lane ones here.
//
// Decided when the crate is built: after adding the data, `touch crates/tandem/build.rs` (or
// set `TANDEM_REQUIRE_DATA=1`) to have its tests run.

use std::path::Path;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(tandem_no_shared_data)");
    println!("cargo::rustc-check-cfg=cfg(tandem_no_avx512)");
    println!("cargo::rerun-if-env-changed=TANDEM_REQUIRE_DATA");
    println!("cargo::rerun-if-changed=build.rs");
    let manifest = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into());
    let data = Path::new(&manifest).join("../../../shared/data");
    let required = std::env::var("TANDEM_REQUIRE_DATA").is_ok_and(|v| v == "1");
    if data.is_dir() {
        // Its files changing (data added or removed) reruns this.
        println!("cargo::rerun-if-changed={}", data.display());
    } else if !required {
        println!("cargo::rustc-cfg=tandem_no_shared_data");
    }
    let x86_64 = std::env::var("CARGO_CFG_TARGET_ARCH").is_ok_and(|a| a == "x86_64");
    if !(x86_64 && host_has_avx512()) {
        println!("cargo::rustc-cfg=tandem_no_avx512");
    }
}

#[cfg(target_arch = "x86_64")]
fn host_has_avx512() -> bool {
    std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx512vl")
        && std::is_x86_feature_detected!("avx512bw")
        && std::is_x86_feature_detected!("avx512dq")
}

#[cfg(not(target_arch = "x86_64"))]
fn host_has_avx512() -> bool {
    false
}
