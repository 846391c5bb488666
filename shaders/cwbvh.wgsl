// CWBVH8 traversal (GpuLayout::Cwbvh), appended to trace.wgsl by the host.
//
// A line-by-line port of obvhs 0.4 `traverse!` (src/cwbvh/traverse_macro.rs) and
// `CwBvhNode::intersect_ray` (src/cwbvh/node.rs, simd.rs), except for the child-box test, which
// follows Tandem's CPU tracer (accel/wide.rs) rather than obvhs: the interval starts at the ray's
// tmin (obvhs starts it at 1e-4, so hits nearer than that were lost), the near/far planes are
// chosen by the sign bit of the direction, as safe_inverse's sign is (obvhs uses d < 0, so a -0
// component swapped the planes and every axis-aligned ray with a -0 component missed), and the
// exit distance is scaled by ROBUST_EXIT so that rounding can only add boxes.

// obvhs::cwbvh::node::CwBvhNode (80 bytes). `e_imask` packs e[0], e[1], e[2] (low bytes) and
// imask (high byte); each vec2<u32> holds eight bytes, one per child.
struct CwNode {
    p: vec3<f32>,
    e_imask: u32,
    child_base_idx: u32,
    primitive_base_idx: u32,
    child_meta: vec2<u32>,
    child_min_x: vec2<u32>,
    child_max_x: vec2<u32>,
    child_min_y: vec2<u32>,
    child_max_y: vec2<u32>,
    child_min_z: vec2<u32>,
    child_max_z: vec2<u32>,
}

const STACK_SIZE: u32 = 32u;
// 1 + 2γ(6), rounded up: the child-box exit distance is scaled by this (Ize 2013; about six
// roundings enter each plane distance of a quantised box).
const ROBUST_EXIT: f32 = 1.0000008;

fn byte_of(v: vec2<u32>, child: u32) -> u32 {
    return (v[child >> 2u] >> ((child & 3u) * 8u)) & 0xffu;
}

// CwBvhNode::intersect_ray: the hit mask of the node's children (internal children in the high
// byte at their traversal priority, leaf primitives' unary counts in the low 24 bits).
fn intersect_node(node: CwNode, o: vec3<f32>, inv_d: vec3<f32>, neg: vec3<bool>, tmin: f32, tmax: f32, oct_inv4: u32) -> u32 {
    let ext = vec3<f32>(
        bitcast<f32>((node.e_imask & 0xffu) << 23u),
        bitcast<f32>(((node.e_imask >> 8u) & 0xffu) << 23u),
        bitcast<f32>(((node.e_imask >> 16u) & 0xffu) << 23u),
    );
    let adj_dir_inv = ext * inv_d;
    let adj_orig = (node.p - o) * inv_d;

    // get_child_and_index_bits, one 32-bit half (four children) at a time.
    var child_bits: vec2<u32>;
    var bit_index: vec2<u32>;
    for (var h = 0u; h < 2u; h++) {
        let m = node.child_meta[h];
        let is_inner = (m & (m << 1u)) & 0x10101010u;
        let inner_mask = (is_inner >> 4u) * 0xffu;
        bit_index[h] = (m ^ (oct_inv4 & inner_mask)) & 0x1f1f1f1fu;
        child_bits[h] = (m >> 5u) & 0x07070707u;
    }

    var hit_mask = 0u;
    for (var child = 0u; child < 8u; child++) {
        let lo = vec3<f32>(
            f32(byte_of(node.child_min_x, child)),
            f32(byte_of(node.child_min_y, child)),
            f32(byte_of(node.child_min_z, child)),
        );
        let hi = vec3<f32>(
            f32(byte_of(node.child_max_x, child)),
            f32(byte_of(node.child_max_y, child)),
            f32(byte_of(node.child_max_z, child)),
        );
        let qmin = select(lo, hi, neg);
        let qmax = select(hi, lo, neg);
        let tmin3 = qmin * adj_dir_inv + adj_orig;
        let tmax3 = qmax * adj_dir_inv + adj_orig;
        let tn = max(max(max(tmin3.x, tmin3.y), tmin3.z), tmin);
        let tf = min(min(min(tmax3.x, tmax3.y), tmax3.z) * ROBUST_EXIT, tmax);
        if tn <= tf {
            hit_mask |= byte_of(child_bits, child) << byte_of(bit_index, child);
        }
    }
    return hit_mask;
}

fn octant_inv4(d: vec3<f32>) -> u32 {
    return select(0x04040404u, 0u, d.x < 0.0) | select(0x02020202u, 0u, d.y < 0.0) | select(0x01010101u, 0u, d.z < 0.0);
}

// Traverses the BVH for `ray`. Closest hit: returns (prim, t, u, v) of the nearest hit, prim =
// MISS when none. Occlusion (`any_hit`): stops at the first hit, prim != MISS means occluded.
fn traverse(ray: Ray, any_hit: bool) -> vec4<u32> {
    var best = vec4<u32>(MISS, bitcast<u32>(ray.tmax), 0u, 0u);
    // An empty scene, or a ray the CPU would not trace (accel::ray_is_traceable).
    if params.node_count == 0u || !ray_is_traceable(ray) {
        return best;
    }
    let o = ray.origin;
    let d = ray.dir;
    let inv_d = vec3<f32>(safe_inverse(d.x), safe_inverse(d.y), safe_inverse(d.z));
    // The sign bit, as safe_inverse's sign: a -0 component counts as negative.
    let neg = (bitcast<vec3<u32>>(d) & vec3<u32>(0x80000000u)) != vec3<u32>(0u);
    let oct_inv4 = octant_inv4(d);
    let pre = watertight(d);
    var tmax = ray.tmax;

    var stack: array<vec2<u32>, STACK_SIZE>;
    var sp = 0u;
    var current_group = vec2<u32>(0u, 0x80000000u);
    var primitive_group = vec2<u32>(0u, 0u);
    loop {
        while primitive_group.y != 0u {
            let local = firstLeadingBit(primitive_group.y);
            primitive_group.y &= ~(1u << local);
            let id = primitive_group.x + local;
            let tri = load_tri(id);
            let h = intersect_triangle(o, ray.tmin, tmax, pre, tri);
            if h.w != 0.0 && h.x < tmax {
                tmax = h.x;
                best = vec4<u32>(tri.prim, bitcast<u32>(h.x), bitcast<u32>(h.y), bitcast<u32>(h.z));
                if any_hit {
                    return best;
                }
            }
        }
        primitive_group = vec2<u32>(0u, 0u);

        if (current_group.y & 0xff000000u) != 0u {
            let hits_imask = current_group.y;
            let child_index_offset = firstLeadingBit(hits_imask);
            let child_index_base = current_group.x;
            current_group.y &= ~(1u << child_index_offset);
            if (current_group.y & 0xff000000u) != 0u {
                // BVH8 depth is checked against STACK_SIZE on the host (GpuTracer::new).
                stack[sp] = current_group;
                sp += 1u;
            }
            let slot_index = (child_index_offset - 24u) ^ (oct_inv4 & 0xffu);
            let relative_index = countOneBits(hits_imask & ~(0xffffffffu << slot_index));
            let node = load_node(child_index_base + relative_index);
            let hitmask = intersect_node(node, o, inv_d, neg, ray.tmin, tmax, oct_inv4);
            current_group.x = node.child_base_idx;
            primitive_group.x = node.primitive_base_idx;
            current_group.y = (hitmask & 0xff000000u) | (node.e_imask >> 24u);
            primitive_group.y = hitmask & 0x00ffffffu;
        } else {
            current_group = vec2<u32>(0u, 0u);
        }

        if primitive_group.y == 0u && (current_group.y & 0xff000000u) == 0u {
            if sp == 0u {
                break;
            }
            sp -= 1u;
            current_group = stack[sp];
        }
    }
    return best;
}
