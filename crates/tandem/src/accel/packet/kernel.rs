//! The packet kernel of `accel::packet` (its module docs), compiled once per lane width: the
//! module that declares it (`x8`, `x8avx2`, `x16`) provides the lane vector `F`, its comparison mask `M`
//! and the lane count `L`.

use std::cell::RefCell;

use super::{F, L, M};
use crate::accel::packet::{
    permutation, sort_by_class, PacketScene, Query, SortBuffers, FAR_SCALE, UNTRACEABLE,
};
use crate::accel::wide::slab_inverse;
use crate::geometry::spawn::gamma;
use crate::geometry::triangle::WatertightRay;
use crate::geometry::{Hit, Ray};
use crate::lanes::gather_column;

/// Lane row `i` of `rows`, unchecked.
///
/// # Safety
/// `i < rows.len()`.
#[inline(always)]
unsafe fn ld(rows: &[[f32; L]], i: usize) -> F {
    debug_assert!(i < rows.len());
    F::load(rows.get_unchecked(i))
}

/// Lanes where `t` is closer than the closest hit so far (`tmax`, triangle `best`), or ties
/// it with a lower caller index `id`: exact ties go to the lowest index whatever the order of
/// the tests. `best` is `u32::MAX` (−1 as `i32`) before any hit, so `t == tmax` (the ray's own
/// bound) never passes; indices are below 2³¹.
#[inline(always)]
fn closer(t: F, tmax: F, id: F, best: F) -> M {
    t.lt(tmax).or(t.eq(tmax).and(id.lt_i32(best)))
}

/// The per-lane constants of one packet: origin in permuted axes, shear, bounds.
struct Lanes {
    ox: [f32; L],
    oy: [f32; L],
    oz: [f32; L],
    sx: [f32; L],
    sy: [f32; L],
    sz: [f32; L],
    /// Inverse permuted directions for the box tests, zero components made tiny (±10⁻³⁵) as
    /// in the Wide8 traversal.
    ix: [f32; L],
    iy: [f32; L],
    iz: [f32; L],
    tmin: [f32; L],
    tmax: [f32; L],
    /// Lanes that hold a ray.
    active: u32,
}

impl Lanes {
    /// The lanes of rays `idx` (at most `L`) of one class with permutation `k`. The fields are
    /// gathered from the rays (`vgatherdps` where the build has AVX2 or AVX-512: storing them
    /// lane by lane and loading the arrays back as vectors waited on the stores). Lanes past
    /// `idx.len()` repeat its first ray with `tmax = −∞`, and are not active.
    #[inline(always)]
    fn new(rays: &[Ray], idx: &[u32], k: [usize; 3]) -> Lanes {
        debug_assert!(!idx.is_empty() && idx.len() <= L);
        let rows: &[[f32; 8]] = bytemuck::cast_slice(rays);
        // A full packet's indices are one vector load (a copy of a variable length was built
        // lane by lane).
        let ids: [u32; L] = match idx.try_into() {
            Ok(full) => full,
            Err(_) => {
                let mut ids = [idx[0]; L];
                ids[..idx.len()].copy_from_slice(idx);
                ids
            }
        };
        // `Ray` is `origin, tmin, dir, tmax`.
        let col = |c: usize| gather_column(rows, &ids, c);
        let (ox, oy, oz) = (col(k[0]), col(k[1]), col(k[2]));
        let (dx, dy, dz) = (col(4 + k[0]), col(4 + k[1]), col(4 + k[2]));
        let (tmin, mut tmax) = (col(3), col(7));
        // Only the last packet of a class is partial.
        if idx.len() < L {
            tmax[idx.len()..].fill(f32::NEG_INFINITY);
        }
        let mut l = Lanes {
            ox,
            oy,
            oz,
            sx: [0.0; L],
            sy: [0.0; L],
            sz: [0.0; L],
            ix: [0.0; L],
            iy: [0.0; L],
            iz: [0.0; L],
            tmin,
            tmax,
            active: ((1u64 << idx.len()) - 1) as u32,
        };
        // The shear of `WatertightRay::new`, lane by lane (vectorised by the compiler).
        for i in 0..L {
            let sz = 1.0 / dz[i];
            l.sx[i] = dx[i] * sz;
            l.sy[i] = dy[i] * sz;
            l.sz[i] = sz;
            l.ix[i] = slab_inverse(dx[i]);
            l.iy[i] = slab_inverse(dy[i]);
            l.iz[i] = slab_inverse(dz[i]);
        }
        l
    }
}

/// Per-packet working arrays, reused across the packets of a batch.
#[derive(Default)]
struct Scratch {
    /// Sheared vertices `x`, `y` and scaled depth `z = Sz·(p_kz − o_kz)`, per vertex.
    x: Vec<[f32; L]>,
    y: Vec<[f32; L]>,
    z: Vec<[f32; L]>,
    /// Edge functions, two slots per edge (see [`PacketScene::edges`]).
    e: Vec<[f32; L]>,
    /// Triangles with candidate or scalar lanes, in scene order, with those lane masks.
    list: Vec<u32>,
    cand: Vec<u32>,
    scalar: Vec<u32>,
}

/// The answers of one packet.
struct Answers {
    /// Closest `t` so far (the ray's `tmax` until something is hit).
    t: [f32; L],
    u: [f32; L],
    v: [f32; L],
    /// The caller's index of the triangle hit, as `f32` bit patterns (`u32::MAX`: none).
    tri: [f32; L],
    /// Occlusion: lanes found blocked.
    blocked: u32,
}

impl Answers {
    /// The answers held in registers: closest `t`, barycentrics, triangle bits, blocked lanes.
    #[inline(always)]
    fn from_lanes(t: F, u: F, v: F, tri: F, blocked: u32) -> Answers {
        let mut a = Answers {
            t: [0.0; L],
            u: [0.0; L],
            v: [0.0; L],
            tri: [0.0; L],
            blocked,
        };
        t.store(&mut a.t);
        u.store(&mut a.u);
        v.store(&mut a.v);
        tri.store(&mut a.tri);
        a
    }
}

impl Scratch {
    /// Sizes the arrays for `scene`. Their contents need no reset: each packet writes every
    /// element it reads (vertices and edges of the groups it overlaps, list entries below `n`).
    fn fit(&mut self, scene: &PacketScene) {
        let nv = scene.verts[0].len();
        let nt = scene.tris.len();
        self.x.resize(nv, [0.0; L]);
        self.y.resize(nv, [0.0; L]);
        self.z.resize(nv, [0.0; L]);
        self.e.resize(2 * scene.edges.len(), [0.0; L]);
        self.list.resize(nt, 0);
        self.cand.resize(nt, 0);
        self.scalar.resize(nt, 0);
    }
}

/// The buffers of the batches of one thread, kept between calls so that a batch allocates
/// (and faults in) nothing: the class sort's arrays and the packets' scratch.
#[derive(Default)]
struct Buffers {
    sort: SortBuffers,
    s: Scratch,
}

thread_local! {
    static BUFFERS: RefCell<Buffers> = RefCell::new(Buffers::default());
}

/// Phases 1–3 of the module docs for one packet: fills `s` and returns the length of the
/// triangle list.
#[inline(always)]
fn candidates(scene: &PacketScene, c: usize, l: &Lanes, s: &mut Scratch) -> usize {
    // The unchecked accesses below stay inside these arrays: every index stored in the
    // scene is smaller than the counts `Scratch::fit` sized them with.
    assert!(
        s.x.len() == scene.verts[c].len()
            && s.e.len() == 2 * scene.edges.len()
            && s.list.len() == scene.tris.len()
    );
    let (ox, oy, oz) = (F::load(&l.ox), F::load(&l.oy), F::load(&l.oz));
    let (sx, sy, sz) = (F::load(&l.sx), F::load(&l.sy), F::load(&l.sz));
    let (ix, iy, iz) = (F::load(&l.ix), F::load(&l.iy), F::load(&l.iz));
    let (tmin, tmax) = (F::load(&l.tmin), F::load(&l.tmax));
    let far_scale = F::splat(FAR_SCALE);
    let zero = F::splat(0.0);
    let mut n = 0;
    let (mut v0, mut k0, mut j0) = (0usize, 0usize, 0usize);
    for (g, b) in scene.groups.iter().zip(&scene.boxes[c]) {
        let (v1, k1, j1) = (g.verts as usize, g.edges as usize, g.tris as usize);
        // The group's box against every lane's segment: the slab test of the Wide8 nodes
        // (far distance widened by 1 + 2γ(3)), so no lane is culled that could hit.
        //
        // `a.min(b)` and `a.max(b)` return `b` where either is NaN. A NaN distance (a lane
        // with a zero direction component whose origin lies in one of the box's planes:
        // `slab_inverse`, which makes that lane's `inv` +∞) leaves the axis unbounded: with
        // `inv` = +∞, `t0` is NaN or −∞ exactly where `t1` is NaN or +∞, so `min(t1, t0)`
        // and `max(t0, t1)` are NaN or unbounded there, and NaN drops out of `near` and `far`
        // against the operands that are never NaN (`tmin`, ∞). (A NaN `nz` or `fz` drops `ny`
        // or `fy` too: a wider slab, conservative.) Elsewhere the plain min and max.
        let slab = |lo: f32, hi: f32, o: F, inv: F| {
            let t0 = F::splat(lo).sub(o).mul(inv);
            let t1 = F::splat(hi).sub(o).mul(inv);
            (t1.min(t0), t0.max(t1))
        };
        let (nx, fx) = slab(b[0], b[3], ox, ix);
        let (ny, fy) = slab(b[1], b[4], oy, iy);
        let (nz, fz) = slab(b[2], b[5], oz, iz);
        let near = ny.max(nz).max(nx.max(tmin));
        let far = fy
            .min(fz)
            .min(fx.min(F::splat(f32::INFINITY)))
            .mul(far_scale)
            .min(tmax);
        let overlap = near.le(far).bits() & l.active;
        if overlap != 0 {
            for i in v0..v1 {
                let p = &scene.verts[c][i];
                let az = F::splat(p[2]).sub(oz);
                // SAFETY: see the assertion above.
                unsafe {
                    F::splat(p[0])
                        .sub(ox)
                        .sub(sx.mul(az))
                        .store(s.x.get_unchecked_mut(i));
                    F::splat(p[1])
                        .sub(oy)
                        .sub(sy.mul(az))
                        .store(s.y.get_unchecked_mut(i));
                    sz.mul(az).store(s.z.get_unchecked_mut(i));
                }
            }
            for k in k0..k1 {
                let [p, q] = scene.edges[k];
                let (p, q) = (p as usize, q as usize);
                // SAFETY: see the assertion above.
                unsafe {
                    let e = ld(&s.x, q)
                        .mul(ld(&s.y, p))
                        .sub(ld(&s.y, q).mul(ld(&s.x, p)));
                    e.store(s.e.get_unchecked_mut(2 * k));
                    e.neg().store(s.e.get_unchecked_mut(2 * k + 1));
                }
            }
            for j in j0..j1 {
                let te = &scene.tri_edges[j];
                // SAFETY: see the assertion above.
                let (e0, e1, e2) = unsafe {
                    (
                        ld(&s.e, te[0] as usize),
                        ld(&s.e, te[1] as usize),
                        ld(&s.e, te[2] as usize),
                    )
                };
                // Edge functions of both signs: outside (exact for lanes without a zero).
                let outside = e0.xor(e1).or(e0.xor(e2)).signs();
                // A zero (or an underflow, or NaN) in the product: the scalar test decides.
                let scalar = e0.mul(e1).mul(e2).eq_or_nan(zero).bits() & overlap;
                let cand = overlap & !outside & !scalar;
                // SAFETY: `n <= j` < the list's length (see the assertion above).
                unsafe {
                    *s.list.get_unchecked_mut(n) = j as u32;
                    *s.cand.get_unchecked_mut(n) = cand;
                    *s.scalar.get_unchecked_mut(n) = scalar;
                }
                n += ((cand | scalar) != 0) as usize;
            }
        }
        (v0, k0, j0) = (v1, k1, j1);
    }
    n
}

/// Phase 4 of the module docs: distances, error bounds and the answers of one packet.
#[inline(always)]
fn resolve(
    scene: &PacketScene,
    q: Query,
    rays: &[Ray],
    chunk: &[u32],
    l: &Lanes,
    s: &Scratch,
    n: usize,
) -> Answers {
    assert!(
        s.x.len() == scene.verts[0].len()
            && s.e.len() == 2 * scene.edges.len()
            && n <= s.list.len()
    );
    let zero = F::splat(0.0);
    let tmin = F::load(&l.tmin);
    let mut tmax = F::load(&l.tmax);
    let mut bu = zero;
    let mut bv = zero;
    let mut btri = F::splat(f32::from_bits(u32::MAX));
    let mut blocked = 0u32;
    let (g2, g3, g5) = (F::splat(gamma(2)), F::splat(gamma(3)), F::splat(gamma(5)));
    for at in 0..n {
        let j = s.list[at] as usize;
        let cand = s.cand[at] & !blocked;
        let scalar = s.scalar[at] & !blocked;
        let te = &scene.tri_edges[j];
        let tv = &scene.tri_verts[j];
        if cand != 0 {
            let id = F::splat(f32::from_bits(scene.ids[j]));
            let [a, b, c] = tv.map(|v| v as usize);
            // SAFETY: the indices stored in the scene are below the scratch sizes
            // (asserted above).
            let (e0, e1, e2, az, bz, cz, x, y) = unsafe {
                (
                    ld(&s.e, te[0] as usize),
                    ld(&s.e, te[1] as usize),
                    ld(&s.e, te[2] as usize),
                    ld(&s.z, a),
                    ld(&s.z, b),
                    ld(&s.z, c),
                    [ld(&s.x, a), ld(&s.x, b), ld(&s.x, c)],
                    [ld(&s.y, a), ld(&s.y, b), ld(&s.y, c)],
                )
            };
            let det = e0.add(e1).add(e2);
            let ts = e0.mul(az).add(e1.mul(bz)).add(e2.mul(cz));
            let inv_det = F::splat(1.0).div(det);
            let t = ts.mul(inv_det);
            let ok = det
                .ne(zero)
                .and(det.abs().lt(F::splat(f32::INFINITY)))
                .and(t.gt(tmin))
                .and(closer(t, tmax, id, btri));
            // Lanes still in the running; the error bound only where there are any (most
            // listed triangles are behind a hit already found, or outside `[tmin, tmax]`).
            let live = ok.bits() & cand;
            if live != 0 {
                // The error bound of `triangle::t_error_bound`, operation for operation.
                let max3 = |a: F, b: F, c: F| a.abs().max(b.abs()).max(c.abs());
                let max_zt = max3(az, bz, cz);
                let max_xt = max3(x[0], x[1], x[2]);
                let max_yt = max3(y[0], y[1], y[2]);
                let delta_z = g3.mul(max_zt);
                let delta_x = g5.mul(max_xt.add(max_zt));
                let delta_y = g5.mul(max_yt.add(max_zt));
                let delta_e = F::splat(2.0).mul(
                    g2.mul(max_xt)
                        .mul(max_yt)
                        .add(delta_y.mul(max_xt))
                        .add(delta_x.mul(max_yt)),
                );
                let max_e = max3(e0, e1, e2);
                let bound = F::splat(3.0)
                    .mul(
                        g3.mul(max_e)
                            .mul(max_zt)
                            .add(delta_e.mul(max_zt))
                            .add(delta_z.mul(max_e)),
                    )
                    .mul(inv_det.abs());
                let hit = t.gt(bound).and(M::from_bits(live));
                let hit_bits = hit.bits();
                if q == Query::Closest {
                    tmax = tmax.select(t, hit);
                    bu = bu.select(e1.mul(inv_det), hit);
                    bv = bv.select(e2.mul(inv_det), hit);
                    btri = btri.select(id, hit);
                } else {
                    blocked |= hit_bits;
                }
            }
        }
        if scalar != 0 {
            // Exact zeros (rare): the scalar test, with its double-precision fallback.
            let mut a = Answers::from_lanes(tmax, bu, bv, btri, blocked);
            let mut m = scalar;
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                let mut ray = rays[chunk[i] as usize];
                let (best_t, best_id) = (a.t[i], a.tri[i].to_bits());
                let has = best_id != u32::MAX;
                if q == Query::Closest {
                    // A tie with the closest hit so far counts too (`t <= best`): the
                    // lower caller index wins it, as in the vector lanes.
                    ray.tmax = if has { best_t.next_up() } else { best_t };
                }
                if let Some(h) = WatertightRay::new(&ray).intersect(&ray, &scene.tris[j]) {
                    if !has || h.t < best_t || scene.ids[j] < best_id {
                        a.t[i] = h.t;
                        a.u[i] = h.u;
                        a.v[i] = h.v;
                        a.tri[i] = f32::from_bits(scene.ids[j]);
                    }
                    a.blocked |= 1 << i;
                }
            }
            tmax = F::load(&a.t);
            bu = F::load(&a.u);
            bv = F::load(&a.v);
            btri = F::load(&a.tri);
            if q == Query::Occlusion {
                blocked = a.blocked;
            }
        }
        if q == Query::Occlusion && blocked == l.active {
            break;
        }
    }
    Answers::from_lanes(tmax, bu, bv, btri, blocked)
}

/// Where [`trace_packets`] writes its answers, one per ray.
enum Answered<'a> {
    /// Closest hits ([`Query::Closest`]).
    Hits(&'a mut [Hit]),
    /// Occlusion answers, 1 blocked, 0 free ([`Query::Occlusion`]).
    Blocked(&'a mut [u32]),
}

/// Sorts `rays` into packets of one permutation class, answers each packet's query and writes
/// the answers to `out` (rays that cannot hit anything miss).
#[inline(always)]
fn trace_packets(scene: &PacketScene, rays: &[Ray], mut out: Answered) {
    let q = match out {
        Answered::Hits(_) => Query::Closest,
        Answered::Blocked(_) => Query::Occlusion,
    };
    // `take` and `set` rather than `with`: a closure here would be compiled without the
    // caller's target features, and the kernel with them.
    let mut b = BUFFERS.take();
    let starts = sort_by_class::<L>(rays, &scene.grid, &mut b.sort);
    b.s.fit(scene);
    let (order, s) = (&b.sort.order, &mut b.s);
    for c in 0..UNTRACEABLE {
        let k = permutation(c);
        for chunk in order[starts[c]..starts[c + 1]].chunks(L) {
            let l = Lanes::new(rays, chunk, k);
            let n = candidates(scene, c, &l, s);
            let a = resolve(scene, q, rays, chunk, &l, s, n);
            for (i, &r) in chunk.iter().enumerate() {
                match &mut out {
                    Answered::Hits(hits) => {
                        let prim = a.tri[i].to_bits();
                        hits[r as usize] = if prim == u32::MAX {
                            Hit::MISS
                        } else {
                            Hit {
                                prim,
                                t: a.t[i],
                                u: a.u[i],
                                v: a.v[i],
                            }
                        };
                    }
                    Answered::Blocked(blocked) => blocked[r as usize] = (a.blocked >> i) & 1,
                }
            }
        }
    }
    for &r in &order[starts[UNTRACEABLE]..] {
        match &mut out {
            Answered::Hits(hits) => hits[r as usize] = Hit::MISS,
            Answered::Blocked(blocked) => blocked[r as usize] = 0,
        }
    }
    BUFFERS.set(b);
}

/// Closest hits of `rays` into `hits` (as long as `rays`): [`PacketScene::intersect_batch`].
#[inline(always)]
pub(in crate::accel::packet) fn closest_batch_in(
    scene: &PacketScene,
    rays: &[Ray],
    hits: &mut [Hit],
) {
    trace_packets(scene, rays, Answered::Hits(hits));
}

/// Occlusion answers of `rays` into `out`: [`PacketScene::occluded_batch`].
#[inline(always)]
pub(in crate::accel::packet) fn occlusion_batch_in(
    scene: &PacketScene,
    rays: &[Ray],
    out: &mut [u32],
) {
    trace_packets(scene, rays, Answered::Blocked(out));
}
