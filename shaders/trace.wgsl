// Tandem GPU tracer: closest-hit and occlusion kernels over the triangles the CPU tracer uses
// (crates/tandem/src/accel), uploaded once per scene. This file holds what every node layout
// shares: the structs of a slot, the watertight triangle test and the two entry points. The host
// (crates/tandem-gpu/src/layout.rs, `shader_source`) appends one traversal, cwbvh.wgsl or
// bvh2.wgsl, each defining `traverse(ray, any_hit)`, and prepends the scene's bindings with
// `load_node(i)` and `load_tri(i)`.
//
// The triangle test is the watertight test of Woop, Benthin and Wald (JCGT 2013) in the same
// arithmetic order as crates/tandem/src/geometry/triangle.rs. WGSL has no f64: where the CPU falls
// back to double precision (an edge function exactly 0), this uses Kahan's fma-based difference
// of products.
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

// The scene (group 0) is declared by the host, which prepends `load_node(i)` and `load_tri(i)`
// over one or more storage bindings per array (crates/tandem-gpu/src/layout.rs, scene_bindings).
@group(1) @binding(0) var<storage, read> rays: array<Ray>;
// Hits (prim, t, u, v as four words each) for the closest-hit rays, then one word per shadow ray.
@group(1) @binding(1) var<storage, read_write> results: array<u32>;
@group(1) @binding(2) var<uniform> params: Params;

const WORKGROUP: u32 = 64u;
const MISS: u32 = 0xffffffffu;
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

fn is_nan(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7fffffffu) > 0x7f800000u;
}

// crates/tandem/src/accel ray_is_traceable: finite origin and direction, a non-zero direction,
// bounds that are not NaN and tmin < tmax; any other ray misses everything.
fn ray_is_traceable(r: Ray) -> bool {
    let o = r.origin;
    let d = r.dir;
    let finite = is_finite(o.x) && is_finite(o.y) && is_finite(o.z) && is_finite(d.x) && is_finite(d.y) && is_finite(d.z);
    return finite && any(d != vec3<f32>(0.0)) && !is_nan(r.tmin) && !is_nan(r.tmax) && r.tmin < r.tmax;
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
