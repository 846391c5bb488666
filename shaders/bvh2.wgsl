// Binary BVH traversal (GpuLayout::Bvh2), appended to trace.wgsl by the host.
//
// The hierarchy is obvhs's Bvh2 (PLOC, reinsertion, leaves collapsed to at most 8 triangles), as
// crates/tandem/src/accel builds it for BvhKind::Bvh2, re-laid out by
// crates/tandem-gpu/src/bvh2.rs so that each 64-byte node holds both children's exact float boxes
// (one load decides both children) and leaves live in their parent: only inner nodes are stored,
// and a leaf's triangles are contiguous in BVH order.
//
// The traversal is ordered (nearer child first, the farther pushed with its entry distance) and
// conservative: the box test is the slab test with the exit distance scaled by 1 + 2γ(3)
// (Ize 2013, pbrt-v4 Bounds3::IntersectP), so rounding can only add boxes, never drop one, and
// the closest hit is the one the watertight triangle test decides, as on the CPU.

// tandem_gpu::layout::Bvh2Node (64 bytes). A child reference packs a count in the high four bits
// and an index in the low 28: count 0 is an inner node (index into the nodes), count 1..8 a leaf
// (index of its first triangle).
struct B2Node {
    left_min: vec3<f32>,
    left: u32,
    left_max: vec3<f32>,
    right: u32,
    right_min: vec3<f32>,
    pad0: u32,
    right_max: vec3<f32>,
    pad1: u32,
}

const STACK_SIZE: u32 = 64u;
const REF_SHIFT: u32 = 28u;
const REF_INDEX: u32 = 0x0fffffffu;
// The entry distance of a box the ray misses (the largest finite f32).
const NO_BOX: f32 = 3.40282347e38;
// 1 + 2γ(3), rounded up: the slab test's exit distance is scaled by this.
const ROBUST_EXIT: f32 = 1.0000004;

// The entry distance of the box [lo, hi] on (tmin, tmax), or NO_BOX where the ray misses it.
// `neg` is the sign bit of the direction, as safe_inverse's sign, so the near plane's distance
// never exceeds the far plane's, zero components included.
fn box_entry(lo: vec3<f32>, hi: vec3<f32>, o: vec3<f32>, inv_d: vec3<f32>, neg: vec3<bool>, tmin: f32, tmax: f32) -> f32 {
    let near = (select(lo, hi, neg) - o) * inv_d;
    let far = (select(hi, lo, neg) - o) * inv_d;
    let tn = max(max(max(near.x, near.y), near.z), tmin);
    let tf = min(min(min(far.x, far.y), far.z) * ROBUST_EXIT, tmax);
    return select(NO_BOX, tn, tn <= tf);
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
    let neg = (bitcast<vec3<u32>>(d) & vec3<u32>(0x80000000u)) != vec3<u32>(0u);
    let pre = watertight(d);
    var tmax = ray.tmax;

    // (child reference, entry distance) of the farther children still to visit.
    var stack: array<vec2<u32>, STACK_SIZE>;
    var sp = 0u;
    // The root is always an inner node (a one-leaf scene gets a root whose two children are it).
    var cur = 0u;
    loop {
        let count = cur >> REF_SHIFT;
        let index = cur & REF_INDEX;
        if count == 0u {
            let node = load_node(index);
            let ta = box_entry(node.left_min, node.left_max, o, inv_d, neg, ray.tmin, tmax);
            let tb = box_entry(node.right_min, node.right_max, o, inv_d, neg, ray.tmin, tmax);
            if ta < NO_BOX && tb < NO_BOX {
                // Both: go to the nearer, keep the farther (BVH depth is checked against
                // STACK_SIZE on the host, GpuTracer::new).
                if tb < ta {
                    stack[sp] = vec2<u32>(node.left, bitcast<u32>(ta));
                    cur = node.right;
                } else {
                    stack[sp] = vec2<u32>(node.right, bitcast<u32>(tb));
                    cur = node.left;
                }
                sp += 1u;
                continue;
            }
            if ta < NO_BOX {
                cur = node.left;
                continue;
            }
            if tb < NO_BOX {
                cur = node.right;
                continue;
            }
        } else {
            for (var k = 0u; k < count; k++) {
                let tri = load_tri(index + k);
                let h = intersect_triangle(o, ray.tmin, tmax, pre, tri);
                if h.w != 0.0 && h.x < tmax {
                    tmax = h.x;
                    best = vec4<u32>(tri.prim, bitcast<u32>(h.x), bitcast<u32>(h.y), bitcast<u32>(h.z));
                    if any_hit {
                        return best;
                    }
                }
            }
        }
        // Pop the next child that may still hold a nearer hit.
        var found = false;
        while sp > 0u {
            sp -= 1u;
            let e = stack[sp];
            if bitcast<f32>(e.y) <= tmax {
                cur = e.x;
                found = true;
                break;
            }
        }
        if !found {
            break;
        }
    }
    return best;
}
