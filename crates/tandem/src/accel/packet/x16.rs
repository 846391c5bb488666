//! The sixteen-lane build of the packet kernel (`kernel.rs`): `__m512` lanes and `__mmask16`
//! comparison masks, compiled only into the `#[target_feature]` functions below, where the
//! intrinsics inline.

use super::f16::{F16, M16};
use super::{Hit, PacketScene, Ray};
type F = F16;
type M = M16;
const L: usize = 16;

#[allow(clippy::duplicate_mod)]
#[path = "kernel.rs"]
mod kernel;

/// [`kernel::closest_batch_in`] with AVX-512.
#[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq")]
pub(super) fn closest_batch(scene: &PacketScene, rays: &[Ray], hits: &mut [Hit]) {
    kernel::closest_batch_in(scene, rays, hits)
}

/// [`kernel::occlusion_batch_in`] with AVX-512.
#[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq")]
pub(super) fn occlusion_batch(scene: &PacketScene, rays: &[Ray], out: &mut [u32]) {
    kernel::occlusion_batch_in(scene, rays, out)
}
