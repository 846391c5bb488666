//! The eight-lane build of the packet kernel (`kernel.rs`): AVX2 where the build enables it,
//! plain arrays otherwise; comparisons give all-ones lanes.

use super::f8::F8;

type F = F8;
type M = F8;
const L: usize = 8;

// The same kernel file is the body of `x16` and `x8avx2` too, with their own `F`, `M` and `L`.
#[allow(clippy::duplicate_mod)]
#[path = "kernel.rs"]
mod kernel;
pub(super) use kernel::{closest_batch_in, occlusion_batch_in};

/// [`kernel::closest_batch_in`] compiled with AVX-512 (EVEX forms of the same eight-lane
/// operations, 32 registers).
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq")]
pub(super) fn closest_batch_evex(
    scene: &super::PacketScene,
    rays: &[crate::geometry::Ray],
    hits: &mut [crate::geometry::Hit],
) {
    kernel::closest_batch_in(scene, rays, hits)
}

/// [`kernel::occlusion_batch_in`] compiled with AVX-512.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq")]
pub(super) fn occlusion_batch_evex(
    scene: &super::PacketScene,
    rays: &[crate::geometry::Ray],
    out: &mut [u32],
) {
    kernel::occlusion_batch_in(scene, rays, out)
}
