//! The structs the kernels read and write, mirrored on the Rust side.
//!
//! Each WGSL struct in `shaders/trace.wgsl` has exactly one `#[repr(C)]` Pod counterpart:
//! `Ray` ↔ [`tandem::geometry::Ray`], `CwNode` ↔ [`obvhs::cwbvh::node::CwBvhNode`],
//! `Tri` ↔ [`GpuTriangle`], `Params` ↔ [`Params`]. A hit comes back as four `u32` words laid out as
//! [`tandem::geometry::Hit`]. The test `wgsl_layout_matches_rust` parses the shader with naga and
//! checks every size and offset.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

/// The WGSL source of both kernels.
pub const TRACE_WGSL: &str = include_str!("../../../shaders/trace.wgsl");

/// Threads per workgroup of both kernels (`WORKGROUP` in the shader).
pub const WORKGROUP_SIZE: u32 = 64;

/// Depth of the per-thread traversal stack (`STACK_SIZE` in the shader).
pub const STACK_SIZE: usize = 32;

/// Bytes a closest-hit query moves: a 32-byte ray up, a 16-byte hit back.
pub const CLOSEST_BYTES: (usize, usize) = (32, 16);

/// Bytes an occlusion query moves: a 32-byte ray up, a 4-byte answer back.
pub const SHADOW_BYTES: (usize, usize) = (32, 4);

/// A triangle in BVH order with the index the caller gave it, 48 bytes.
///
/// The original index rides in the first vertex's padding word, so a hit needs no second lookup.
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct GpuTriangle {
    /// Vertex 0.
    pub v0: [f32; 3],
    /// Index of the triangle in the caller's (file) order.
    pub prim: u32,
    /// Vertex 1.
    pub v1: [f32; 3],
    /// Padding to 16 bytes.
    pub pad1: u32,
    /// Vertex 2.
    pub v2: [f32; 3],
    /// Padding to 16 bytes.
    pub pad2: u32,
}

impl GpuTriangle {
    /// A triangle from its vertices and original index.
    pub fn new(p: &[Vec3; 3], prim: u32) -> Self {
        GpuTriangle {
            v0: p[0].to_array(),
            prim,
            v1: p[1].to_array(),
            pad1: 0,
            v2: p[2].to_array(),
            pad2: 0,
        }
    }
}

/// What one slot's dispatch covers, 16 bytes (a uniform).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
#[repr(C)]
pub struct Params {
    /// Closest-hit rays at the front of the slot's ray buffer.
    pub closest_count: u32,
    /// Occlusion rays after them.
    pub shadow_count: u32,
    /// Number of BVH nodes (0: the scene is empty and every ray misses).
    pub node_count: u32,
    /// Padding.
    pub pad: u32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};
    use tandem::geometry::{Hit, Ray};

    /// (field name, byte offset) of every member of the WGSL struct `name`, and its size.
    fn wgsl_struct(module: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
        for (_, ty) in module.types.iter() {
            if ty.name.as_deref() != Some(name) {
                continue;
            }
            if let naga::TypeInner::Struct { members, span } = &ty.inner {
                let fields = members
                    .iter()
                    .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
                    .collect();
                return (*span, fields);
            }
        }
        panic!("struct {name} not found in shaders/trace.wgsl");
    }

    fn check(module: &naga::Module, name: &str, size: usize, rust: &[(&str, usize)]) {
        let (span, fields) = wgsl_struct(module, name);
        assert_eq!(span as usize, size, "size of WGSL {name} vs Rust");
        assert_eq!(fields.len(), rust.len(), "field count of WGSL {name}");
        for ((wname, woff), (rname, roff)) in fields.iter().zip(rust) {
            assert_eq!(wname, rname, "field order of {name}");
            assert_eq!(*woff as usize, *roff, "offset of {name}.{wname}");
        }
    }

    #[test]
    fn wgsl_layout_matches_rust() {
        let module = naga::front::wgsl::parse_str(TRACE_WGSL).expect("trace.wgsl parses");
        check(
            &module,
            "Ray",
            size_of::<Ray>(),
            &[
                ("origin", offset_of!(Ray, origin)),
                ("tmin", offset_of!(Ray, tmin)),
                ("dir", offset_of!(Ray, dir)),
                ("tmax", offset_of!(Ray, tmax)),
            ],
        );
        use obvhs::cwbvh::node::CwBvhNode as N;
        check(
            &module,
            "CwNode",
            size_of::<N>(),
            &[
                ("p", offset_of!(N, p)),
                ("e_imask", offset_of!(N, e)),
                ("child_base_idx", offset_of!(N, child_base_idx)),
                ("primitive_base_idx", offset_of!(N, primitive_base_idx)),
                ("child_meta", offset_of!(N, child_meta)),
                ("child_min_x", offset_of!(N, child_min_x)),
                ("child_max_x", offset_of!(N, child_max_x)),
                ("child_min_y", offset_of!(N, child_min_y)),
                ("child_max_y", offset_of!(N, child_max_y)),
                ("child_min_z", offset_of!(N, child_min_z)),
                ("child_max_z", offset_of!(N, child_max_z)),
            ],
        );
        // `e_imask` packs e[0..3] and imask: imask must be the word's high byte.
        assert_eq!(offset_of!(N, imask), offset_of!(N, e) + 3);
        check(
            &module,
            "Tri",
            size_of::<GpuTriangle>(),
            &[
                ("v0", offset_of!(GpuTriangle, v0)),
                ("prim", offset_of!(GpuTriangle, prim)),
                ("v1", offset_of!(GpuTriangle, v1)),
                ("pad1", offset_of!(GpuTriangle, pad1)),
                ("v2", offset_of!(GpuTriangle, v2)),
                ("pad2", offset_of!(GpuTriangle, pad2)),
            ],
        );
        check(
            &module,
            "Params",
            size_of::<Params>(),
            &[
                ("closest_count", offset_of!(Params, closest_count)),
                ("shadow_count", offset_of!(Params, shadow_count)),
                ("node_count", offset_of!(Params, node_count)),
                ("pad", offset_of!(Params, pad)),
            ],
        );
        // Hits are written as words 0..4 of each 16-byte record: prim, t, u, v.
        assert_eq!(size_of::<Hit>(), 16);
        assert_eq!(
            [
                offset_of!(Hit, prim),
                offset_of!(Hit, t),
                offset_of!(Hit, u),
                offset_of!(Hit, v)
            ],
            [0, 4, 8, 12]
        );
        assert_eq!(CLOSEST_BYTES.0 + CLOSEST_BYTES.1, 48);
    }

    #[test]
    fn shader_constants_match() {
        assert!(TRACE_WGSL.contains(&format!("const WORKGROUP: u32 = {WORKGROUP_SIZE}u;")));
        assert!(TRACE_WGSL.contains(&format!("const STACK_SIZE: u32 = {STACK_SIZE}u;")));
    }
}
