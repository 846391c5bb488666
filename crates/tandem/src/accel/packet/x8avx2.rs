//! The eight-lane packet kernel (`kernel.rs`) with `__m256` lanes in a build that does not
//! enable AVX2 (a crate that depends on `tandem` does not get the workspace's `x86-64-v3`
//! flag). Its lanes are the intrinsics of the AVX2 build, not the plain arrays such a build
//! would otherwise use (which the compiler vectorised poorly: the closest-hit kernel took
//! 1.8 times as long), compiled only into the `#[target_feature]` functions below, which run
//! where the processor has the features. The same operations as every other copy, so the
//! same bits.

use super::f8::avx2::F8;
use super::{Hit, PacketScene, Ray};

type F = F8;
type M = F8;
const L: usize = 8;

#[allow(clippy::duplicate_mod)]
#[path = "kernel.rs"]
mod kernel;

/// [`kernel::closest_batch_in`] with AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) fn closest_batch_avx2(scene: &PacketScene, rays: &[Ray], hits: &mut [Hit]) {
    kernel::closest_batch_in(scene, rays, hits)
}

/// [`kernel::occlusion_batch_in`] with AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) fn occlusion_batch_avx2(scene: &PacketScene, rays: &[Ray], out: &mut [u32]) {
    kernel::occlusion_batch_in(scene, rays, out)
}

/// [`kernel::closest_batch_in`] with AVX-512 (EVEX forms of the eight-lane operations).
#[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq")]
pub(super) fn closest_batch_evex(scene: &PacketScene, rays: &[Ray], hits: &mut [Hit]) {
    kernel::closest_batch_in(scene, rays, hits)
}

/// [`kernel::occlusion_batch_in`] with AVX-512.
#[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq")]
pub(super) fn occlusion_batch_evex(scene: &PacketScene, rays: &[Ray], out: &mut [u32]) {
    kernel::occlusion_batch_in(scene, rays, out)
}
