//! Instruction-set dispatch: whether the hot loops run their AVX-512 build.
//!
//! The crate is compiled for x86-64-v3 (AVX2 and FMA, see `.cargo/config.toml`), which every
//! machine the project targets has. The hot loops are compiled a second time with AVX-512
//! (`avx512f`, `vl`, `bw`, `dq`) and that copy runs when the processor has it: the wide wave
//! with sixteen lanes per group (`integrator::path`) and the small-scene ray packets with
//! sixteen rays (`accel::packet`). Both copies perform the same IEEE operations in the same
//! order, so images are bit for bit the same whichever runs (`tests/wide_shading.rs` and the
//! packet tests check both widths).
//!
//! `TANDEM_ISA=avx2` in the environment (read once) keeps the AVX2 build, for comparisons.
//!
//! A crate that depends on `tandem` is built without the workspace's `x86-64-v3` flag, so its
//! copy of the baseline code is SSE2 only. The same hot loops are therefore also compiled with
//! AVX2 and FMA enabled and chosen at run time where the processor has both ([`avx2_fma`]): the
//! eight-lane wave (`integrator::path`), the Wide8 batch traversal (`accel`) and the eight-ray
//! packets (`accel::packet`). Inside them the packets and the walk use the same `__m256`
//! intrinsics as the AVX2 build (the walk through an `accel::wide::Avx2` token), not the
//! portable loops such a build otherwise has. They perform the same IEEE operations in the same
//! order (Rust never contracts `a * b + c` into an FMA by itself), so the image does not depend
//! on the build either.

use std::sync::OnceLock;

/// The instruction sets the hot loops can be run with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// The build's own target: AVX2 and FMA on x86-64, plain code elsewhere.
    Baseline,
    /// AVX-512 F, VL, BW and DQ (Skylake-SP, Ice Lake, Sapphire Rapids, Zen 4 and later).
    Avx512,
}

impl Isa {
    /// A short name for logs and benchmark reports.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Baseline if cfg!(target_feature = "avx2") || avx2_fma() => "avx2",
            Isa::Baseline => "baseline",
            Isa::Avx512 => "avx512",
        }
    }
}

/// What the processor supports, regardless of `TANDEM_ISA`.
pub fn detected() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512vl")
            && std::is_x86_feature_detected!("avx512bw")
            && std::is_x86_feature_detected!("avx512dq")
        {
            return Isa::Avx512;
        }
    }
    Isa::Baseline
}

/// Whether the processor has AVX2 and FMA, for the run-time AVX2 copies of the hot loops
/// (always true in a build that enables both). Decided once per process.
pub fn avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static HAS: OnceLock<bool> = OnceLock::new();
        *HAS.get_or_init(|| {
            std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The instruction set the hot loops run with: [`detected`], unless `TANDEM_ISA=avx2` (or
/// `baseline`) asks for the baseline build. Decided once per process.
pub fn active() -> Isa {
    static ACTIVE: OnceLock<Isa> = OnceLock::new();
    *ACTIVE.get_or_init(|| match std::env::var("TANDEM_ISA").as_deref() {
        Ok("avx2") | Ok("baseline") => Isa::Baseline,
        _ => detected(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn active_is_supported() {
        let a = active();
        assert!(a == Isa::Baseline || a == detected());
        assert!(!a.name().is_empty());
    }
}
