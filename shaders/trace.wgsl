// Tandem GPU tracer: closest-hit and occlusion traversal of the obvhs CWBVH8 and the triangles the
// CPU tracer uses (crates/tandem/src/accel), uploaded once per scene.
//
// The traversal is a line-by-line port of obvhs 0.4 `traverse!` (src/cwbvh/traverse_macro.rs) and
// `CwBvhNode::intersect_ray` (src/cwbvh/node.rs, simd.rs); the triangle test is the watertight test
// of Woop, Benthin and Wald (JCGT 2013) in the same arithmetic order as
// crates/tandem/src/geometry/triangle.rs. WGSL has no f64: where the CPU falls back to double
// precision (an edge function exactly 0), this uses Kahan's fma-based difference of products.
//
// Every struct here is mirrored by a `#[repr(C)]` Pod type in crates/tandem-gpu/src/layout.rs;
// the `wgsl_layout_matches_rust` test checks sizes and offsets with naga's reflection.

// tandem::geometry::Ray (32 bytes).
struct Ray {
    origin: vec3<f32>,
    tmin: f32,
    dir: vec3<f32>,
    tmax: f32,
}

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

// tandem_gpu::layout::GpuTriangle (48 bytes): a triangle in BVH order with its original index.
struct Tri {
    v0: vec3<f32>,
    prim: u32,
    v1: vec3<f32>,
    pad1: u32,
    v2: vec3<f32>,
    pad2: u32,
}

// tandem_gpu::layout::Params (16 bytes): what one slot's dispatch covers.
struct Params {
    // Closest-hit rays at the front of `rays`.
    closest_count: u32,
    // Occlusion rays after them.
    shadow_count: u32,
    // Number of BVH nodes (0: empty scene, every ray misses).
    node_count: u32,
    pad: u32,
}

@group(0) @binding(0) var<storage, read> nodes: array<CwNode>;
@group(0) @binding(1) var<storage, read> tris: array<Tri>;
@group(1) @binding(0) var<storage, read> rays: array<Ray>;
// Hits (prim, t, u, v as four words each) for the closest-hit rays, then one word per shadow ray.
@group(1) @binding(1) var<storage, read_write> results: array<u32>;
@group(1) @binding(2) var<uniform> params: Params;

const WORKGROUP: u32 = 64u;
const STACK_SIZE: u32 = 32u;
const MISS: u32 = 0xffffffffu;
// obvhs node.rs EPSILON: the child-box interval starts here, not at ray.tmin.
const BOX_EPSILON: f32 = 0.0001;
const F32_EPSILON: f32 = 1.1920929e-7;

// obvhs ray.rs safe_inverse: 1/x, or ±1/EPSILON where |x| <= EPSILON (signum keeps the sign of 0).
fn safe_inverse(x: f32) -> f32 {
    if abs(x) <= F32_EPSILON {
        let s = select(1.0, -1.0, (bitcast<u32>(x) & 0x80000000u) != 0u);
        return s / F32_EPSILON;
    }
    return 1.0 / x;
}

// Per-ray constants of the watertight test (triangle.rs WatertightRay::new).
struct Watertight {
    kx: u32,
    ky: u32,
    kz: u32,
    s: vec3<f32>,
}

fn watertight(d: vec3<f32>) -> Watertight {
    let ad = abs(d);
    var kz = 2u;
    if ad.x > ad.y {
        if ad.x > ad.z {
            kz = 0u;
        }
    } else if ad.y > ad.z {
        kz = 1u;
    }
    var kx = (kz + 1u) % 3u;
    var ky = (kx + 1u) % 3u;
    if d[kz] < 0.0 {
        let tmp = kx;
        kx = ky;
        ky = tmp;
    }
    let sz = 1.0 / d[kz];
    return Watertight(kx, ky, kz, vec3<f32>(d[kx] * sz, d[ky] * sz, sz));
}

// a*b - c*d with one rounding's worth of error (Kahan; Jeannerod, Louvet, Muller 2013): the
// stand-in for the CPU's f64 evaluation of an edge function that came out exactly 0 in f32.
fn diff_of_products(a: f32, b: f32, c: f32, d: f32) -> f32 {
    let w = c * d;
    let e = fma(-c, d, w);
    let f = fma(a, b, -w);
    return f + e;
}

// The hit of one triangle: x = t, y = u, z = v, w = 1 when hit, else 0.
fn intersect_triangle(o: vec3<f32>, tmin: f32, tmax: f32, pre: Watertight, tri: Tri) -> vec4<f32> {
    let a = tri.v0 - o;
    let b = tri.v1 - o;
    let c = tri.v2 - o;
    let ax = a[pre.kx] - pre.s.x * a[pre.kz];
    let ay = a[pre.ky] - pre.s.y * a[pre.kz];
    let bx = b[pre.kx] - pre.s.x * b[pre.kz];
    let by = b[pre.ky] - pre.s.y * b[pre.kz];
    let cx = c[pre.kx] - pre.s.x * c[pre.kz];
    let cy = c[pre.ky] - pre.s.y * c[pre.kz];
    var e0 = cx * by - cy * bx;
    var e1 = ax * cy - ay * cx;
    var e2 = bx * ay - by * ax;
    if e0 == 0.0 || e1 == 0.0 || e2 == 0.0 {
        e0 = diff_of_products(cx, by, cy, bx);
        e1 = diff_of_products(ax, cy, ay, cx);
        e2 = diff_of_products(bx, ay, by, ax);
    }
    if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
        return vec4<f32>(0.0);
    }
    let det = e0 + e1 + e2;
    // det == 0, or det not finite (tested on the bits: compilers may assume floats are finite).
    if det == 0.0 || !is_finite(det) {
        return vec4<f32>(0.0);
    }
    let az = pre.s.z * a[pre.kz];
    let bz = pre.s.z * b[pre.kz];
    let cz = pre.s.z * c[pre.kz];
    let t_scaled = e0 * az + e1 * bz + e2 * cz;
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
    if !is_finite(t) || !(t > tmin && t < tmax) {
        return vec4<f32>(0.0);
    }
    // The same conservative bound as the CPU (pbrt-v4's IntersectTriangle, geometry/triangle.rs
    // `t_error_bound`): a hit whose t is not provably positive is rejected.
    let max_zt = max(abs(az), max(abs(bz), abs(cz)));
    let max_xt = max(abs(ax), max(abs(bx), abs(cx)));
    let max_yt = max(abs(ay), max(abs(by), abs(cy)));
    let delta_z = gamma(3.0) * max_zt;
    let delta_x = gamma(5.0) * (max_xt + max_zt);
    let delta_y = gamma(5.0) * (max_yt + max_zt);
    let delta_e = 2.0 * (gamma(2.0) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
    let max_e = max(abs(e0), max(abs(e1), abs(e2)));
    let delta_t = 3.0 * (gamma(3.0) * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * abs(inv_det);
    if t <= delta_t {
        return vec4<f32>(0.0);
    }
    return vec4<f32>(t, e1 * inv_det, e2 * inv_det, 1.0);
}

// γ(n) = n ε / (1 − n ε) with ε = 2⁻²⁴, the bound on relative error after n roundings.
fn gamma(n: f32) -> f32 {
    let e = 5.9604645e-8;
    return (n * e) / (1.0 - n * e);
}

fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

fn byte_of(v: vec2<u32>, child: u32) -> u32 {
    return (v[child >> 2u] >> ((child & 3u) * 8u)) & 0xffu;
}

// CwBvhNode::intersect_ray: the hit mask of the node's children (internal children in the high
// byte at their traversal priority, leaf primitives' unary counts in the low 24 bits).
fn intersect_node(node: CwNode, o: vec3<f32>, inv_d: vec3<f32>, neg: vec3<bool>, tmax: f32, oct_inv4: u32) -> u32 {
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
        let tn = max(max(max(tmin3.x, tmin3.y), tmin3.z), BOX_EPSILON);
        let tf = min(min(min(tmax3.x, tmax3.y), tmax3.z), tmax);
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
    if params.node_count == 0u {
        return best;
    }
    let o = ray.origin;
    let d = ray.dir;
    let inv_d = vec3<f32>(safe_inverse(d.x), safe_inverse(d.y), safe_inverse(d.z));
    let neg = d < vec3<f32>(0.0);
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
            let tri = tris[id];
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
            let node = nodes[child_index_base + relative_index];
            let hitmask = intersect_node(node, o, inv_d, neg, tmax, oct_inv4);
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

@compute @workgroup_size(WORKGROUP)
fn closest_hit(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * WORKGROUP;
    if i >= params.closest_count {
        return;
    }
    var h = traverse(rays[i], false);
    if h.x == MISS {
        // Hit::MISS: t = +infinity, u = v = 0.
        h = vec4<u32>(MISS, 0x7f800000u, 0u, 0u);
    }
    let base = 4u * i;
    results[base] = h.x;
    results[base + 1u] = h.y;
    results[base + 2u] = h.z;
    results[base + 3u] = h.w;
}

@compute @workgroup_size(WORKGROUP)
fn occlusion(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let j = gid.x + gid.y * nwg.x * WORKGROUP;
    if j >= params.shadow_count {
        return;
    }
    let h = traverse(rays[params.closest_count + j], true);
    results[4u * params.closest_count + j] = select(0u, 1u, h.x != MISS);
}
