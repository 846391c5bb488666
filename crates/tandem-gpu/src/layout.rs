//! The structs the kernels read and write, mirrored on the Rust side.
//!
//! Each WGSL struct in `shaders/` has exactly one `#[repr(C)]` Pod counterpart:
//! `Ray` ↔ [`tandem::geometry::Ray`], `CwNode` ↔ [`obvhs::cwbvh::node::CwBvhNode`],
//! `B2Node` ↔ [`Bvh2Node`], `Tri` ↔ [`GpuTriangle`], `Params` ↔ [`Params`]. A hit comes back as
//! four `u32` words laid out as [`tandem::geometry::Hit`]. The test `wgsl_layout_matches_rust`
//! parses the assembled shaders with naga and checks every size and offset.
//!
//! The kernel the device compiles is assembled by [`shader_source`]: the scene's bindings (one or
//! more per array, see [`Split`]), the shared part (`trace.wgsl`) and one traversal
//! (`cwbvh.wgsl` or `bvh2.wgsl`).

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

/// The WGSL every layout shares: slot structs, the watertight triangle test, the entry points.
pub const TRACE_WGSL: &str = include_str!("../../../shaders/trace.wgsl");

/// The CWBVH8 traversal ([`crate::GpuLayout::Cwbvh`]).
pub const CWBVH_WGSL: &str = include_str!("../../../shaders/cwbvh.wgsl");

/// The binary BVH traversal ([`crate::GpuLayout::Bvh2`]).
pub const BVH2_WGSL: &str = include_str!("../../../shaders/bvh2.wgsl");

/// Most storage bindings one scene array (nodes or triangles) is split over.
pub const MAX_SCENE_BINDINGS: usize = 4;

/// Threads per workgroup of both kernels (`WORKGROUP` in the shader).
pub const WORKGROUP_SIZE: u32 = 64;

/// Depth of the per-thread traversal stack of the CWBVH kernel (`STACK_SIZE` in cwbvh.wgsl).
pub const STACK_SIZE: usize = 32;

/// Depth of the per-thread traversal stack of the binary BVH kernel (`STACK_SIZE` in bvh2.wgsl).
pub const BVH2_STACK_SIZE: usize = 64;

/// In a [`Bvh2Node`] child reference, the triangle count sits above this bit (0: inner node).
pub const BVH2_REF_SHIFT: u32 = 28;

/// In a [`Bvh2Node`] child reference, the mask of the index (node or first triangle).
pub const BVH2_REF_INDEX: u32 = (1 << BVH2_REF_SHIFT) - 1;

/// Most triangles one binary BVH leaf reference can hold (the four bits above the index).
pub const BVH2_MAX_LEAF: u32 = 15;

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

/// An inner node of the binary BVH layout, 64 bytes: both children's exact boxes and references.
///
/// A reference is `count << BVH2_REF_SHIFT | index`: count 0 is an inner node at `index`, count
/// 1..=15 a leaf of that many triangles starting at triangle `index` (leaves are not nodes of
/// their own, so one load decides both children and a leaf costs no extra fetch).
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct Bvh2Node {
    /// Lower corner of the left child's box.
    pub left_min: [f32; 3],
    /// Reference to the left child.
    pub left: u32,
    /// Upper corner of the left child's box.
    pub left_max: [f32; 3],
    /// Reference to the right child.
    pub right: u32,
    /// Lower corner of the right child's box.
    pub right_min: [f32; 3],
    /// Unused (keeps the node at 64 bytes and its boxes 16-byte aligned).
    pub pad0: u32,
    /// Upper corner of the right child's box.
    pub right_max: [f32; 3],
    /// Unused.
    pub pad1: u32,
}

/// How one scene array is spread over storage bindings: `bindings` buffers, each holding
/// `per_binding` elements except the last, which holds the rest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Split {
    /// Number of bindings (1..=[`MAX_SCENE_BINDINGS`]).
    pub bindings: usize,
    /// Elements in each binding but the last.
    pub per_binding: usize,
}

impl Split {
    /// Everything in one binding.
    pub const ONE: Split = Split {
        bindings: 1,
        per_binding: usize::MAX,
    };

    /// The element ranges of the bindings of an array of `len` elements.
    pub fn ranges(&self, len: usize) -> Vec<std::ops::Range<usize>> {
        (0..self.bindings)
            .map(|k| {
                let start = (k * self.per_binding).min(len);
                let end = if k + 1 == self.bindings {
                    len
                } else {
                    ((k + 1) * self.per_binding).min(len)
                };
                start..end
            })
            .collect()
    }
}

/// WGSL declaring one array over `split.bindings` storage bindings from `first_binding` on in
/// group 0 (`{name}0`, `{name}1`, ...) and `fn {load}(i: u32) -> {ty}` that picks the binding by
/// index range. WGSL cannot index an array of bindings without extra features, so the choice is
/// a chain of branches on constants; with one binding it is a plain load.
fn split_array(name: &str, ty: &str, load: &str, first_binding: usize, split: Split) -> String {
    let mut s = String::new();
    for k in 0..split.bindings {
        s += &format!(
            "@group(0) @binding({}) var<storage, read> {name}{k}: array<{ty}>;\n",
            first_binding + k
        );
    }
    s += &format!("fn {load}(i: u32) -> {ty} {{\n");
    for k in 0..split.bindings - 1 {
        let end = (k + 1) * split.per_binding;
        let start = k * split.per_binding;
        s += &format!("    if i < {end}u {{\n        return {name}{k}[i - {start}u];\n    }}\n");
    }
    let last = split.bindings - 1;
    if last == 0 {
        s += &format!("    return {name}0[i];\n}}\n");
    } else {
        let start = last * split.per_binding;
        s += &format!("    return {name}{last}[i - {start}u];\n}}\n");
    }
    s
}

/// The complete WGSL of the kernels for `layout`, with the node array over `nodes` bindings
/// (group 0, bindings `0..nodes.bindings`) and the triangles over `tris` bindings (the next ones).
pub fn shader_source(layout: crate::GpuLayout, nodes: Split, tris: Split) -> String {
    let (node_ty, traversal) = match layout {
        crate::GpuLayout::Cwbvh => ("CwNode", CWBVH_WGSL),
        crate::GpuLayout::Bvh2 => ("B2Node", BVH2_WGSL),
    };
    let mut s = String::from("// Scene bindings, written by crates/tandem-gpu/src/layout.rs.\n");
    s += &split_array("nodes", node_ty, "load_node", 0, nodes);
    s += &split_array("tris", "Tri", "load_tri", nodes.bindings, tris);
    s += "\n";
    s += TRACE_WGSL;
    s += "\n";
    s += traversal;
    s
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

    /// Every assembled kernel: both layouts, one binding per array and the most bindings.
    fn sources() -> Vec<(String, String)> {
        let split = Split {
            bindings: MAX_SCENE_BINDINGS,
            per_binding: 1000,
        };
        let mut out = Vec::new();
        for layout in [crate::GpuLayout::Cwbvh, crate::GpuLayout::Bvh2] {
            for (nodes, tris) in [
                (Split::ONE, Split::ONE),
                (split, split),
                (Split::ONE, split),
            ] {
                out.push((
                    format!("{layout:?} {nodes:?} {tris:?}"),
                    shader_source(layout, nodes, tris),
                ));
            }
        }
        out
    }

    /// Every assembled kernel parses and passes naga's validation (what wgpu runs on it).
    #[test]
    fn assembled_shaders_validate() {
        for (what, src) in sources() {
            let module = naga::front::wgsl::parse_str(&src)
                .unwrap_or_else(|e| panic!("{what}: {}", e.emit_to_string(&src)));
            naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::empty(),
            )
            .validate(&module)
            .unwrap_or_else(|e| panic!("{what}: {}", e.emit_to_string(&src)));
        }
    }

    #[test]
    fn split_ranges_cover_the_array() {
        let s = Split {
            bindings: 3,
            per_binding: 4,
        };
        assert_eq!(s.ranges(10), vec![0..4, 4..8, 8..10]);
        assert_eq!(Split::ONE.ranges(7), vec![0..7]);
    }

    #[test]
    fn wgsl_layout_matches_rust() {
        let cw = shader_source(crate::GpuLayout::Cwbvh, Split::ONE, Split::ONE);
        let module = naga::front::wgsl::parse_str(&cw).expect("the CWBVH kernel parses");
        let b2 = shader_source(crate::GpuLayout::Bvh2, Split::ONE, Split::ONE);
        let module2 = naga::front::wgsl::parse_str(&b2).expect("the BVH2 kernel parses");
        check(
            &module2,
            "B2Node",
            size_of::<Bvh2Node>(),
            &[
                ("left_min", offset_of!(Bvh2Node, left_min)),
                ("left", offset_of!(Bvh2Node, left)),
                ("left_max", offset_of!(Bvh2Node, left_max)),
                ("right", offset_of!(Bvh2Node, right)),
                ("right_min", offset_of!(Bvh2Node, right_min)),
                ("pad0", offset_of!(Bvh2Node, pad0)),
                ("right_max", offset_of!(Bvh2Node, right_max)),
                ("pad1", offset_of!(Bvh2Node, pad1)),
            ],
        );
        assert_eq!(size_of::<Bvh2Node>(), 64);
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
        assert!(CWBVH_WGSL.contains(&format!("const STACK_SIZE: u32 = {STACK_SIZE}u;")));
        assert!(BVH2_WGSL.contains(&format!("const STACK_SIZE: u32 = {BVH2_STACK_SIZE}u;")));
        assert!(BVH2_WGSL.contains(&format!("const REF_SHIFT: u32 = {BVH2_REF_SHIFT}u;")));
        assert!(BVH2_WGSL.contains(&format!("const REF_INDEX: u32 = 0x{BVH2_REF_INDEX:08x}u;")));
    }
}
