//! The eight-lane build of the packet kernel (`kernel.rs`): AVX2 where the build enables it,
//! plain arrays otherwise; comparisons give all-ones lanes.

use super::f8::F8;

type F = F8;
type M = F8;
const L: usize = 8;

// The same kernel file is the body of `x16` too, with its own `F`, `M` and `L`.
#[allow(clippy::duplicate_mod)]
#[path = "kernel.rs"]
mod kernel;
pub(super) use kernel::{closest_batch_in, occlusion_batch_in};
