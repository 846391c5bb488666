//! The CPU acceleration structure: a BVH over the scene's triangles, traversed in the calling
//! thread.
//!
//! The binary hierarchy is built top-down with the binned surface-area heuristic (the `sah`
//! module; [`BuildPreset::Sah`], the default) or by obvhs (PLOC plus reinsertion, optionally
//! with pre-splits: the other presets). From that one binary build come three traversable
//! layouts, chosen by [`BvhKind`]:
//!
//! - [`BvhKind::Wide8`] (the default): Tandem's own 8-wide BVH with exact float boxes in
//!   structure-of-arrays form and leaves of up to eight triangles packed for SIMD, tested with the
//!   watertight test; see [`wide`].
//! - [`BvhKind::Cwbvh`]: obvhs's compressed wide BVH8 traversed by obvhs.
//! - [`BvhKind::Bvh2`]: obvhs's binary BVH (collapsed leaves) traversed by obvhs.
//!
//! A GPU tracer uploads the CWBVH nodes ([`Bvh::cwbvh_nodes`] with
//! [`Bvh::triangles_bvh_order`]) as they are. With the other layouts they are built the first
//! time they are asked for (the same binary build again, over the hittable triangles the layout
//! holds), so a CPU-only render neither spends the time nor holds the memory.
//!
//! Every layout reports the caller's *original* triangle index. Triangles that are degenerate
//! (zero area) or have non-finite vertices are left out of the hierarchy, so they are never hit;
//! rays with a non-finite origin or direction, a zero direction or a NaN bound miss everything.

mod huge;
mod packet;
mod sah;
mod simd;
pub mod wide;

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use glam::Vec3;
use obvhs::bvh2::Bvh2;
use obvhs::cwbvh::{bvh2_to_cwbvh::bvh2_to_cwbvh, CwBvh};
use obvhs::ray::{Ray as BvhRay, RayHit};
use obvhs::triangle::Triangle as BvhTriangle;
use obvhs::BvhBuildParams;

use crate::geometry::triangle::WatertightRay;
use crate::geometry::{Hit, Ray};

/// Which traversable layout backs the BVH.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BvhKind {
    /// Binary BVH (obvhs `Bvh2`, 48-byte nodes), traversed by obvhs.
    Bvh2,
    /// Compressed wide BVH8 (obvhs `CwBvh`, 80-byte nodes), traversed by obvhs.
    Cwbvh,
    /// Tandem's 8-wide BVH with float boxes and 8-triangle SIMD leaves ([`wide::Wide8`]).
    #[default]
    Wide8,
}

impl std::str::FromStr for BvhKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "bvh2" => Ok(BvhKind::Bvh2),
            "cwbvh" => Ok(BvhKind::Cwbvh),
            "wide8" => Ok(BvhKind::Wide8),
            _ => Err(format!(
                "unknown BVH kind `{s}`: expected bvh2, cwbvh or wide8"
            )),
        }
    }
}

/// How the binary hierarchy is built: Tandem's top-down binned SAH build (the default), or one
/// of obvhs's PLOC presets (`fast_build`, `medium_build`, `slow_build`). `Slow` pre-splits
/// large triangles, so a triangle can sit in several leaves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BuildPreset {
    /// Top-down binned surface-area heuristic, 32 slabs per axis (the `sah` module): on the
    /// generated city, whose wall and ground triangles are large among many small ones, it
    /// traced the path tracer's rays 1.8× as fast as PLOC (`docs/performance.md`).
    #[default]
    Sah,
    /// obvhs `fast_build`.
    Fast,
    /// obvhs `medium_build`.
    Medium,
    /// obvhs `slow_build` (pre-splits).
    Slow,
}

impl std::str::FromStr for BuildPreset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "sah" => Ok(BuildPreset::Sah),
            "fast" => Ok(BuildPreset::Fast),
            "medium" => Ok(BuildPreset::Medium),
            "slow" => Ok(BuildPreset::Slow),
            _ => Err(format!(
                "unknown build preset `{s}`: expected sah, fast, medium or slow"
            )),
        }
    }
}

impl BuildPreset {
    /// The obvhs parameters of the preset (for `Sah`, those of its leaf collapse and
    /// reinsertion after the collapse: `medium_build`'s).
    fn params(self) -> BvhBuildParams {
        match self {
            BuildPreset::Sah => BvhBuildParams::medium_build(),
            BuildPreset::Fast => BvhBuildParams::fast_build(),
            BuildPreset::Medium => BvhBuildParams::medium_build(),
            BuildPreset::Slow => BvhBuildParams::slow_build(),
        }
    }
}

/// Build settings of a [`Bvh`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BvhOptions {
    /// The layout traversed on the CPU.
    pub kind: BvhKind,
    /// How the binary hierarchy is built.
    pub preset: BuildPreset,
    /// With [`BvhKind::Wide8`], scenes of at most this many hittable triangles answer batches of
    /// closest-hit and occlusion queries ([`Bvh::intersect_batch`], [`Bvh::occluded_batch`]) by
    /// testing packets of eight rays (sixteen with AVX-512) against every triangle instead of walking the tree (the
    /// same `t`, `u`, `v`, bit for bit, and the same occlusion answers; the `accel::packet`
    /// module). Single-ray queries always walk the tree. 0 turns packets off.
    pub packet_triangles: usize,
}

/// Default of [`BvhOptions::packet_triangles`]: the scene size up to which testing every
/// triangle against ray packets beats the Wide8 tree (see `docs/performance.md`).
pub const PACKET_TRIANGLES: usize = 48;

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions {
            kind: BvhKind::default(),
            preset: BuildPreset::default(),
            packet_triangles: PACKET_TRIANGLES,
        }
    }
}

/// The obvhs binary BVH with its triangles in leaf order.
struct Bvh2Layout {
    bvh2: Bvh2,
    tris: Vec<[Vec3; 3]>,
    original: Vec<u32>,
}

/// The layout traversed on the CPU.
enum Layout {
    Empty,
    Bvh2(Bvh2Layout),
    Cwbvh,
    Wide8(wide::Wide8),
}

/// The CWBVH with its triangles in leaf order, as a GPU uploads them.
struct CwbvhArrays {
    cwbvh: CwBvh,
    /// Triangles in CWBVH leaf order.
    tris: Vec<[Vec3; 3]>,
    /// For each CWBVH-order triangle, its index in the caller's array.
    original: Vec<u32>,
}

impl CwbvhArrays {
    /// The CWBVH of `tris` (the hittable triangles; `valid[i]` is the caller's index of
    /// `tris[i]`), built from `bvh2`, their binary tree.
    fn new(bvh2: &Bvh2, tris: &[[Vec3; 3]], valid: &[u32], params: &BvhBuildParams) -> Self {
        let cwbvh = bvh2_to_cwbvh(bvh2, params.max_prims_per_leaf.clamp(1, 3), true, false);
        let order = &cwbvh.primitive_indices;
        CwbvhArrays {
            tris: order.iter().map(|&i| tris[i as usize]).collect(),
            original: order.iter().map(|&i| valid[i as usize]).collect(),
            cwbvh,
        }
    }

    fn empty() -> Self {
        CwbvhArrays {
            cwbvh: CwBvh::default(),
            tris: Vec::new(),
            original: Vec::new(),
        }
    }
}

/// A BVH over a triangle soup with triangles reordered into leaf order.
pub struct Bvh {
    /// The CWBVH: built with the BVH for [`BvhKind::Cwbvh`], else on first request.
    cwbvh: OnceLock<CwbvhArrays>,
    layout: Layout,
    /// Every hittable triangle, for packet tracing of small scenes (see
    /// [`BvhOptions::packet_triangles`]).
    packet: Option<packet::PacketScene>,
    options: BvhOptions,
    input_count: usize,
    build_time: Duration,
}

/// Whether a triangle can ever be hit: finite vertices and a non-zero area.
fn triangle_is_hittable(t: &[Vec3; 3]) -> bool {
    if !t.iter().all(|p| p.is_finite()) {
        return false;
    }
    let a = t[1].as_dvec3() - t[0].as_dvec3();
    let b = t[2].as_dvec3() - t[0].as_dvec3();
    a.cross(b).length_squared() > 0.0
}

/// Whether a ray can hit anything at all: finite origin and direction, a non-zero direction and
/// bounds that are not NaN.
#[inline]
pub(crate) fn ray_is_traceable(ray: &Ray) -> bool {
    let o = ray.o();
    let d = ray.d();
    o.is_finite()
        && d.is_finite()
        && d != Vec3::ZERO
        && !ray.tmin.is_nan()
        && !ray.tmax.is_nan()
        && ray.tmin < ray.tmax
}

impl Bvh {
    /// Builds a BVH of layout `kind` over `triangles` with the default (medium) preset.
    ///
    /// Any input is accepted: degenerate or non-finite triangles are kept out of the hierarchy
    /// and never hit; an empty list gives a BVH that misses everything.
    ///
    /// ```
    /// use glam::Vec3;
    /// use tandem::accel::{Bvh, BvhKind};
    /// use tandem::geometry::Ray;
    /// let tri = [Vec3::new(-1.0, -1.0, 2.0), Vec3::new(1.0, -1.0, 2.0), Vec3::new(0.0, 1.0, 2.0)];
    /// let bvh = Bvh::build(&[tri], BvhKind::default());
    /// let hit = bvh.intersect(&Ray::new(Vec3::ZERO, Vec3::Z, 0.0, f32::INFINITY));
    /// assert_eq!(hit.prim, 0);
    /// assert!((hit.t - 2.0).abs() < 1e-6);
    /// ```
    pub fn build(triangles: &[[Vec3; 3]], kind: BvhKind) -> Bvh {
        Bvh::build_with(
            triangles,
            BvhOptions {
                kind,
                ..Default::default()
            },
        )
    }

    /// Builds a BVH with explicit options.
    pub fn build_with(triangles: &[[Vec3; 3]], options: BvhOptions) -> Bvh {
        let start = Instant::now();
        // Only hittable triangles enter the hierarchy; `valid[i]` is the caller's index.
        let valid: Vec<u32> = (0..triangles.len() as u32)
            .filter(|&i| triangle_is_hittable(&triangles[i as usize]))
            .collect();
        if valid.is_empty() {
            return Bvh {
                cwbvh: OnceLock::from(CwbvhArrays::empty()),
                layout: Layout::Empty,
                packet: None,
                options,
                input_count: triangles.len(),
                build_time: start.elapsed(),
            };
        }
        let hittable: Vec<[Vec3; 3]> = valid.iter().map(|&i| triangles[i as usize]).collect();
        let params = options.preset.params();
        let bvh2 = build_binary(&hittable, options.preset);

        let cwbvh = OnceLock::new();
        let layout = match options.kind {
            BvhKind::Cwbvh => {
                let _ = cwbvh.set(CwbvhArrays::new(&bvh2, &hittable, &valid, &params));
                Layout::Cwbvh
            }
            BvhKind::Wide8 => {
                drop(hittable);
                Layout::Wide8(wide::Wide8::from_bvh2(bvh2, triangles, &valid))
            }
            BvhKind::Bvh2 => {
                let mut b = bvh2;
                collapse_leaves(&mut b, &params);
                let original: Vec<u32> = b
                    .primitive_indices
                    .iter()
                    .map(|&i| valid[i as usize])
                    .collect();
                let tris = original.iter().map(|&i| triangles[i as usize]).collect();
                Layout::Bvh2(Bvh2Layout {
                    bvh2: b,
                    tris,
                    original,
                })
            }
        };
        let packet = match &layout {
            Layout::Wide8(w) if valid.len() <= options.packet_triangles => {
                Some(packet::PacketScene::new(triangles, &valid, &w.leaves()))
            }
            _ => None,
        };
        Bvh {
            cwbvh,
            layout,
            packet,
            options,
            input_count: triangles.len(),
            build_time: start.elapsed(),
        }
    }

    /// Wall time the build took (binary build and the CPU layout; with [`BvhKind::Cwbvh`], the
    /// CWBVH conversion, which other layouts do on first request).
    pub fn build_time(&self) -> Duration {
        self.build_time
    }

    /// The options this BVH was built with.
    pub fn options(&self) -> BvhOptions {
        self.options
    }

    /// Number of triangles the caller passed to the build, hittable or not.
    pub fn input_count(&self) -> usize {
        self.input_count
    }

    /// The CWBVH, built now if it was not built with the BVH.
    fn cwbvh(&self) -> &CwbvhArrays {
        self.cwbvh.get_or_init(|| {
            // The hittable triangles in the caller's order, as the build saw them, so the
            // binary tree is the one the layout was derived from.
            let (valid, tris) = self.hittable_triangles();
            if tris.is_empty() {
                return CwbvhArrays::empty();
            }
            let bvh2 = build_binary(&tris, self.options.preset);
            CwbvhArrays::new(&bvh2, &tris, &valid, &self.options.preset.params())
        })
    }

    /// The hittable triangles (those the hierarchy holds), in the order the caller passed them:
    /// each one's index in the caller's array, and its vertices.
    pub fn hittable_triangles(&self) -> (Vec<u32>, Vec<[Vec3; 3]>) {
        let mut held = self.held_triangles();
        held.sort_unstable_by_key(|&(i, _)| i);
        held.dedup_by_key(|&mut (i, _)| i);
        held.into_iter().unzip()
    }

    /// The caller's index and vertices of every triangle the CPU layout holds (a triangle can
    /// appear more than once).
    fn held_triangles(&self) -> Vec<(u32, [Vec3; 3])> {
        match &self.layout {
            Layout::Empty => Vec::new(),
            Layout::Wide8(w) => w.triangles(),
            Layout::Bvh2(b) => b
                .original
                .iter()
                .copied()
                .zip(b.tris.iter().copied())
                .collect(),
            Layout::Cwbvh => {
                let c = self.cwbvh.get().expect("built with the BVH");
                c.original
                    .iter()
                    .copied()
                    .zip(c.tris.iter().copied())
                    .collect()
            }
        }
    }

    /// The obvhs CWBVH8 nodes, `repr(C)` and `Pod`, for upload to a GPU as they are. Empty
    /// when no triangle is hittable. Unless the BVH was built as [`BvhKind::Cwbvh`], the first
    /// call builds them (as long as the binary build again).
    pub fn cwbvh_nodes(&self) -> &[obvhs::cwbvh::node::CwBvhNode] {
        &self.cwbvh().cwbvh.nodes
    }

    /// Triangles in CWBVH order: leaf primitive indices of [`Bvh::cwbvh_nodes`] index this array
    /// directly. With the `Slow` preset (pre-splits) a triangle can appear more than once.
    /// Builds the CWBVH as [`Bvh::cwbvh_nodes`] does.
    pub fn triangles_bvh_order(&self) -> &[[Vec3; 3]] {
        &self.cwbvh().tris
    }

    /// For each entry of [`Bvh::triangles_bvh_order`], the index of the triangle the caller
    /// passed to [`Bvh::build`].
    pub fn original_indices(&self) -> &[u32] {
        &self.cwbvh().original
    }

    /// Number of triangle references in the CWBVH leaves (can exceed the hittable triangle
    /// count with pre-splits). Builds the CWBVH as [`Bvh::cwbvh_nodes`] does.
    pub fn triangle_count(&self) -> usize {
        self.cwbvh().tris.len()
    }

    /// Bytes held by the CPU traversal layout (nodes plus triangles), not counting a CWBVH
    /// built for upload.
    pub fn layout_bytes(&self) -> usize {
        match &self.layout {
            Layout::Empty => 0,
            Layout::Bvh2(b) => {
                b.bvh2.nodes.len() * std::mem::size_of::<obvhs::bvh2::node::Bvh2Node>()
                    + b.tris.len() * 36
                    + b.original.len() * 4
            }
            Layout::Cwbvh => {
                let c = self.cwbvh();
                c.cwbvh.nodes.len() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
                    + c.tris.len() * 36
                    + c.original.len() * 4
            }
            Layout::Wide8(w) => {
                w.memory_bytes() + self.packet.as_ref().map_or(0, |p| p.memory_bytes())
            }
        }
    }

    /// Number of nodes of the CPU traversal layout.
    pub fn layout_node_count(&self) -> usize {
        match &self.layout {
            Layout::Empty => 0,
            Layout::Bvh2(b) => b.bvh2.nodes.len(),
            Layout::Cwbvh => self.cwbvh().cwbvh.nodes.len(),
            Layout::Wide8(w) => w.node_count(),
        }
    }

    /// The closest hit of `ray` strictly inside `(tmin, tmax)`, or [`Hit::MISS`].
    pub fn intersect(&self, ray: &Ray) -> Hit {
        if !ray_is_traceable(ray) {
            return Hit::MISS;
        }
        match &self.layout {
            Layout::Empty => Hit::MISS,
            Layout::Wide8(w) => w.intersect(ray),
            Layout::Cwbvh => {
                let c = self.cwbvh();
                let pre = WatertightRay::new(ray);
                let bray = BvhRay::new(ray.o().into(), ray.d().into(), ray.tmin, ray.tmax);
                let mut rh = RayHit::none();
                let mut best = Hit::MISS;
                let mut r = *ray;
                c.cwbvh.ray_traverse(bray, &mut rh, |_, id| {
                    closest_candidate(&pre, &mut r, &c.tris[id], c.original[id], &mut best)
                });
                best
            }
            Layout::Bvh2(b) => {
                let pre = WatertightRay::new(ray);
                let bray = BvhRay::new(ray.o().into(), ray.d().into(), ray.tmin, ray.tmax);
                let mut rh = RayHit::none();
                let mut best = Hit::MISS;
                let mut r = *ray;
                b.bvh2.ray_traverse(bray, &mut rh, |_, id| {
                    closest_candidate(&pre, &mut r, &b.tris[id], b.original[id], &mut best)
                });
                best
            }
        }
    }

    /// Whether anything lies along `ray` strictly inside `(tmin, tmax)`.
    pub fn occluded(&self, ray: &Ray) -> bool {
        if !ray_is_traceable(ray) {
            return false;
        }
        match &self.layout {
            Layout::Empty => false,
            Layout::Wide8(w) => w.occluded(ray),
            Layout::Cwbvh => {
                let c = self.cwbvh();
                let pre = WatertightRay::new(ray);
                let bray = BvhRay::new(ray.o().into(), ray.d().into(), ray.tmin, ray.tmax);
                !c.cwbvh.ray_traverse_miss(bray, |_, id| {
                    pre.intersect(ray, &c.tris[id])
                        .map_or(f32::INFINITY, |h| h.t)
                })
            }
            Layout::Bvh2(b) => {
                let pre = WatertightRay::new(ray);
                let bray = BvhRay::new(ray.o().into(), ray.d().into(), ray.tmin, ray.tmax);
                !b.bvh2.ray_traverse_miss(bray, |_, id| {
                    pre.intersect(ray, &b.tris[id])
                        .map_or(f32::INFINITY, |h| h.t)
                })
            }
        }
    }

    /// Closest hits for a batch of rays, in the calling thread. `hits` should be as long as
    /// `rays` (only the common length is answered; extra entries on either side are left
    /// alone).
    pub fn intersect_batch(&self, rays: &[Ray], hits: &mut [Hit]) {
        if let Some(p) = &self.packet {
            let n = rays.len().min(hits.len());
            p.intersect_batch(&rays[..n], &mut hits[..n]);
            return;
        }
        if let Layout::Wide8(w) = &self.layout {
            #[cfg(target_arch = "x86_64")]
            if !cfg!(target_feature = "avx2") && crate::isa::avx2_fma() {
                // SAFETY: the processor has AVX2 and FMA.
                unsafe { wide_closest_avx2(w, rays, hits) };
                return;
            }
            wide_closest(w, rays, hits);
            return;
        }
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.intersect(r);
        }
    }

    /// Occlusion answers (1 occluded, 0 free) for a batch of rays, in the calling thread. `out`
    /// should be as long as `rays` (only the common length is answered).
    pub fn occluded_batch(&self, rays: &[Ray], out: &mut [u32]) {
        if let Some(p) = &self.packet {
            let n = rays.len().min(out.len());
            p.occluded_batch(&rays[..n], &mut out[..n]);
            return;
        }
        if let Layout::Wide8(w) = &self.layout {
            #[cfg(target_arch = "x86_64")]
            if !cfg!(target_feature = "avx2") && crate::isa::avx2_fma() {
                // SAFETY: the processor has AVX2 and FMA.
                unsafe { wide_occluded_avx2(w, rays, out) };
                return;
            }
            wide_occluded(w, rays, out);
            return;
        }
        for (r, o) in rays.iter().zip(out.iter_mut()) {
            *o = self.occluded(r) as u32;
        }
    }
}

/// Closest hits of a batch through the Wide8 tree.
#[inline(always)]
fn wide_closest(w: &wide::Wide8, rays: &[Ray], hits: &mut [Hit]) {
    w.closest_batch(rays, hits)
}

/// Occlusion answers of a batch through the Wide8 tree.
#[inline(always)]
fn wide_occluded(w: &wide::Wide8, rays: &[Ray], out: &mut [u32]) {
    w.occluded_batch(rays, out)
}

/// [`wide_closest`] compiled with AVX2 and FMA and walking with the AVX2 node and packet tests,
/// for builds that do not enable them (a dependent crate's; see [`crate::isa`]). Same
/// operations, same answers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn wide_closest_avx2(w: &wide::Wide8, rays: &[Ray], hits: &mut [Hit]) {
    // SAFETY: this function runs only where the processor has AVX2 and FMA.
    w.closest_batch_avx2(unsafe { wide::Avx2::new_unchecked() }, rays, hits)
}

/// [`wide_occluded`] compiled with AVX2 and FMA, with the AVX2 tests.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn wide_occluded_avx2(w: &wide::Wide8, rays: &[Ray], out: &mut [u32]) {
    // SAFETY: as in `wide_closest_avx2`.
    w.occluded_batch_avx2(unsafe { wide::Avx2::new_unchecked() }, rays, out)
}

/// Tests one triangle for the obvhs traversals, keeping the closest hit in `best` and `r.tmax`;
/// returns the distance beyond which the walk may cull.
#[inline(always)]
fn closest_candidate(
    pre: &WatertightRay,
    r: &mut Ray,
    tri: &[Vec3; 3],
    original: u32,
    best: &mut Hit,
) -> f32 {
    match pre.intersect(r, tri) {
        Some(h) => {
            r.tmax = h.t;
            *best = Hit {
                prim: original,
                t: h.t,
                u: h.u,
                v: h.v,
            };
            // The walk culls boxes beyond the returned distance: widened as the boxes' far
            // distances are, so a box whose computed near distance rounds past this hit is
            // still entered (a triangle in it can be one ulp nearer). The triangle test itself
            // keeps the exact bound `r.tmax`.
            h.t * wide::FAR_SCALE
        }
        None => f32::INFINITY,
    }
}

/// The binary BVH of `tris` built with `preset`, its leaves collapsed to at most eight
/// triangles where obvhs's traversal cost says so and reinserted again (obvhs's
/// `build_bvh2_from_tris` with this module's builders): the layout [`BvhKind::Bvh2`] traverses
/// and a GPU's binary layout starts from. Leaves index `primitive_indices`, which index `tris`.
pub fn collapsed_bvh2(tris: &[[Vec3; 3]], preset: BuildPreset) -> Bvh2 {
    let mut b = build_binary(tris, preset);
    if !b.nodes.is_empty() {
        collapse_leaves(&mut b, &preset.params());
    }
    b
}

/// obvhs's leaf collapse and the reinsertion after it.
fn collapse_leaves(b: &mut Bvh2, params: &BvhBuildParams) {
    obvhs::bvh2::leaf_collapser::collapse(
        b,
        params.max_prims_per_leaf.clamp(1, 255),
        params.collapse_traversal_cost,
    );
    obvhs::bvh2::reinsertion::ReinsertionOptimizer::default().run(
        b,
        params.reinsertion_batch_ratio * params.post_collapse_reinsertion_batch_ratio_multiplier,
        None,
    );
}

/// The binary build of `preset` over `tris` (hittable triangles) with one primitive per leaf,
/// before any leaf collapse: the common source of every layout. Leaves index `tris`.
fn build_binary(tris: &[[Vec3; 3]], preset: BuildPreset) -> Bvh2 {
    if preset == BuildPreset::Sah {
        let mut refs: Vec<sah::Reference> = tris
            .iter()
            .enumerate()
            .map(|(i, t)| sah::Reference {
                min: t[0].min(t[1]).min(t[2]).into(),
                max: t[0].max(t[1]).max(t[2]).into(),
                index: i as u32,
            })
            .collect();
        return sah::build(&mut refs);
    }
    let params = preset.params();
    let tris: Vec<BvhTriangle> = tris
        .iter()
        .map(|t| BvhTriangle {
            v0: t[0].into(),
            v1: t[1].into(),
            v2: t[2].into(),
        })
        .collect();
    let tris = &tris[..];
    use obvhs::ploc::PlocBuilder;
    let mut bvh2 = if params.pre_split {
        let mut largest_half_area = 0.0f32;
        let mut avg_area = 0.0f32;
        let mut aabbs: Vec<obvhs::aabb::Aabb> = tris
            .iter()
            .map(|t| {
                let aabb = t.aabb();
                let half = aabb.half_area();
                largest_half_area = largest_half_area.max(half);
                avg_area += half;
                aabb
            })
            .collect();
        avg_area /= tris.len() as f32;
        let mut indices: Vec<u32> = (0..tris.len() as u32).collect();
        obvhs::splits::split_aabbs_preset(
            &mut aabbs,
            &mut indices,
            tris,
            avg_area,
            largest_half_area,
        );
        PlocBuilder::with_capacity(aabbs.len()).build(
            params.ploc_search_distance,
            &aabbs,
            indices,
            params.sort_precision,
            params.search_depth_threshold,
        )
    } else {
        PlocBuilder::with_capacity(tris.len()).build(
            params.ploc_search_distance,
            tris,
            (0..tris.len() as u32).collect(),
            params.sort_precision,
            params.search_depth_threshold,
        )
    };
    bvh2.uses_spatial_splits = params.pre_split;
    obvhs::bvh2::reinsertion::ReinsertionOptimizer::default().run(
        &mut bvh2,
        params.reinsertion_batch_ratio,
        None,
    );
    bvh2
}

/// A closed room `[-1, 1]³` with two blocks standing on its floor: 36 triangles sharing
/// vertices and edges, for the tests of the tree walks and the packets.
#[cfg(test)]
pub(crate) fn room_triangles() -> Vec<[Vec3; 3]> {
    let mut tris = Vec::new();
    box_triangles(Vec3::splat(-1.0), Vec3::splat(1.0), &mut tris);
    box_triangles(
        Vec3::new(-0.6, -1.0, -0.5),
        Vec3::new(-0.1, 0.2, 0.1),
        &mut tris,
    );
    box_triangles(
        Vec3::new(0.2, -1.0, 0.1),
        Vec3::new(0.7, -0.4, 0.6),
        &mut tris,
    );
    tris
}

/// Twelve triangles of the axis box `lo..hi` (two per face), sharing corners and diagonals.
#[cfg(test)]
fn box_triangles(lo: Vec3, hi: Vec3, out: &mut Vec<[Vec3; 3]>) {
    let c = |i: usize| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    };
    for [a, b, d, e] in [
        [0, 1, 3, 2],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 3, 7, 5],
    ] {
        out.push([c(a), c(b), c(d)]);
        out.push([c(a), c(d), c(e)]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri_at(z: f32) -> [Vec3; 3] {
        [
            Vec3::new(-1.0, -1.0, z),
            Vec3::new(1.0, -1.0, z),
            Vec3::new(0.0, 1.0, z),
        ]
    }

    const KINDS: [BvhKind; 3] = [BvhKind::Bvh2, BvhKind::Cwbvh, BvhKind::Wide8];

    #[test]
    fn wide8_walk_keeps_a_hit_one_ulp_nearer_in_a_culled_box() {
        // A ray grazing the edge where two faces of a block meet hits the second face one ulp
        // before the first; the box of the second face starts (as computed) past the first
        // hit. The Wide8 and Bvh2 walks once culled it and reported the farther hit.
        let tris = room_triangles();
        let ray = Ray::new(
            Vec3::new(-0.7116606, -0.9314847, 0.9140624),
            Vec3::new(0.9116606, 0.11777598, -0.81406236),
            0.0,
            1.0,
        );
        let pre = WatertightRay::new(&ray);
        let brute = tris
            .iter()
            .filter_map(|t| pre.intersect(&ray, t))
            .map(|h| h.t)
            .fold(f32::INFINITY, f32::min);
        assert!(brute < 1.0, "the ray must hit the block");
        // Bvh2 still reports the farther hit here: obvhs's own box test (not widened) misses
        // the flat box of the nearer face. Wide8 is the default layout, Cwbvh the GPU's.
        for kind in [BvhKind::Wide8, BvhKind::Cwbvh] {
            let bvh = Bvh::build(&tris, kind);
            let h = bvh.intersect(&ray);
            assert_eq!(
                h.t, brute,
                "{kind:?}: t {} against the nearest {brute}",
                h.t
            );
        }
    }

    #[test]
    fn empty_and_degenerate_inputs_miss_everything() {
        let degenerate = [
            [Vec3::ZERO; 3],
            [Vec3::ZERO, Vec3::X, Vec3::X * 2.0],
            [Vec3::NAN, Vec3::X, Vec3::Y],
            [Vec3::INFINITY, Vec3::X, Vec3::Y],
        ];
        let ray = Ray::new(Vec3::new(0.1, 0.1, -1.0), Vec3::Z, 0.0, f32::INFINITY);
        for kind in KINDS {
            for input in [&[][..], &degenerate[..]] {
                let bvh = Bvh::build(input, kind);
                assert!(!bvh.intersect(&ray).is_hit());
                assert!(!bvh.occluded(&ray));
            }
        }
    }

    #[test]
    fn degenerate_triangles_beside_real_ones_are_never_hit() {
        let tris = [[Vec3::ZERO; 3], tri_at(2.0), [Vec3::NAN; 3], tri_at(1.0)];
        let ray = Ray::new(Vec3::ZERO, Vec3::Z, 0.0, f32::INFINITY);
        // Bvh2 still reports the farther hit here: obvhs's own box test (not widened) misses
        // the flat box of the nearer face. Wide8 is the default layout, Cwbvh the GPU's.
        for kind in [BvhKind::Wide8, BvhKind::Cwbvh] {
            let bvh = Bvh::build(&tris, kind);
            let h = bvh.intersect(&ray);
            assert_eq!(h.prim, 3, "{kind:?}");
            assert_eq!(h.t, 1.0);
            assert!(bvh.occluded(&ray));
        }
    }

    #[test]
    fn non_finite_rays_never_panic_and_miss() {
        let tris: Vec<_> = (0..50).map(|i| tri_at(i as f32)).collect();
        let bad = [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
            1e-40,
            3e38,
        ];
        for kind in KINDS {
            let bvh = Bvh::build(&tris, kind);
            for &a in &bad {
                for &b in &bad {
                    let rays = [
                        Ray::new(Vec3::new(a, 0.0, -1.0), Vec3::Z, 0.0, f32::INFINITY),
                        Ray::new(Vec3::ZERO, Vec3::new(a, b, 1.0), 0.0, f32::INFINITY),
                        Ray::new(Vec3::ZERO, Vec3::new(a, b, a), b, a),
                        Ray::new(Vec3::ZERO, Vec3::Z, a, b),
                    ];
                    for r in rays {
                        let h = bvh.intersect(&r);
                        let o = bvh.occluded(&r);
                        assert_eq!(h.is_hit(), o, "{kind:?} {r:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn batches_answer_the_common_length_of_rays_and_answers() {
        let tris = [tri_at(1.0), tri_at(2.0)];
        let rays: Vec<Ray> = (0..20)
            .map(|i| {
                Ray::new(
                    Vec3::new(0.0, 0.0, -(i as f32)),
                    Vec3::Z,
                    0.0,
                    f32::INFINITY,
                )
            })
            .collect();
        for packet_triangles in [0, PACKET_TRIANGLES] {
            let options = BvhOptions {
                packet_triangles,
                ..Default::default()
            };
            let bvh = Bvh::build_with(&tris, options);
            for n in [5, 20, 30] {
                let mut hits = vec![Hit::MISS; n];
                let mut occ = vec![7u32; n];
                bvh.intersect_batch(&rays, &mut hits);
                bvh.occluded_batch(&rays, &mut occ);
                let m = n.min(rays.len());
                assert!(
                    hits[..m].iter().all(|h| h.prim == 0),
                    "{packet_triangles} {n}"
                );
                assert!(occ[..m].iter().all(|&o| o == 1));
                assert!(hits[m..].iter().all(|h| !h.is_hit()) && occ[m..].iter().all(|&o| o == 7));
            }
        }
    }

    #[test]
    fn occlusion_is_strictly_inside_the_interval() {
        let tris = [tri_at(1.0)];
        for kind in KINDS {
            let bvh = Bvh::build(&tris, kind);
            let at = |tmin, tmax| Ray::new(Vec3::ZERO, Vec3::Z, tmin, tmax);
            assert!(bvh.occluded(&at(0.0, 1.5)));
            assert!(!bvh.occluded(&at(0.0, 1.0)));
            assert!(!bvh.occluded(&at(1.0, 2.0)));
            assert!(!bvh.intersect(&at(0.0, 1.0)).is_hit());
            assert_eq!(bvh.intersect(&at(0.5, 1.5)).t, 1.0);
        }
    }

    /// Mean nodes visited (boxes entered) per closest-hit ray when the binary tree `b` of
    /// `tris` (one triangle per leaf) is walked nearer child first, culling boxes beyond the
    /// closest hit so far: the traversal work a tree costs for these rays.
    fn nodes_per_ray(b: &Bvh2, tris: &[[Vec3; 3]], rays: &[Ray]) -> f64 {
        let entry = |n: &obvhs::bvh2::node::Bvh2Node, o: Vec3, inv: Vec3, tmax: f32| {
            let lo = (Vec3::from(n.aabb().min) - o) * inv;
            let hi = (Vec3::from(n.aabb().max) - o) * inv;
            let near = lo.min(hi).max_element().max(0.0);
            let far = lo.max(hi).min_element().min(tmax);
            (near <= far).then_some(near)
        };
        let mut visits = 0usize;
        for ray in rays {
            let pre = WatertightRay::new(ray);
            let (o, inv) = (ray.o(), ray.d().recip());
            let mut r = *ray;
            let mut stack = vec![(0usize, 0.0f32)];
            while let Some((i, d)) = stack.pop() {
                if d > r.tmax {
                    continue;
                }
                visits += 1;
                let n = &b.nodes[i];
                if n.is_leaf() {
                    let tri = &tris[b.primitive_indices[n.first_index as usize] as usize];
                    if let Some(h) = pre.intersect(&r, tri) {
                        r.tmax = h.t;
                    }
                    continue;
                }
                let (c0, c1) = (n.first_index as usize, n.first_index as usize + 1);
                let e0 = entry(&b.nodes[c0], o, inv, r.tmax);
                let e1 = entry(&b.nodes[c1], o, inv, r.tmax);
                match (e0, e1) {
                    (Some(a), Some(b)) if a <= b => stack.extend([(c1, b), (c0, a)]),
                    (Some(a), Some(b)) => stack.extend([(c0, a), (c1, b)]),
                    (Some(a), None) => stack.push((c0, a)),
                    (None, Some(b)) => stack.push((c1, b)),
                    (None, None) => {}
                }
            }
        }
        visits as f64 / rays.len() as f64
    }

    /// The reason the SAH build is the default: on the generated city (large façade, roof and
    /// ground triangles among small window boxes) camera rays over the town enter far fewer
    /// boxes of its tree than of PLOC's (measured at 2 · 10⁵ triangles: 19.9 against 31.3 nodes
    /// per ray; docs/performance.md: at 10⁶ the path tracer's rays visited 6.0 wide nodes each
    /// instead of 11.9 and traced 1.9× as fast).
    #[test]
    fn camera_rays_over_the_city_enter_fewer_boxes_of_the_sah_tree() {
        let city = crate::scene::generate::city::generate(200_000, 1).expect("generates");
        let tris: Vec<[Vec3; 3]> = city
            .mesh
            .positions
            .iter()
            .copied()
            .filter(triangle_is_hittable)
            .collect();
        // A 64 × 48 pinhole from the generator's own view, 60° wide.
        let (eye, at) = city.view;
        let w = (at - eye).normalize();
        let u = w.cross(Vec3::Y).normalize();
        let v = u.cross(w);
        let half = (30.0f32).to_radians().tan();
        let rays: Vec<Ray> = (0..48 * 64)
            .map(|i| {
                let (x, y) = ((i % 64) as f32 + 0.5, (i / 64) as f32 + 0.5);
                let dx = (2.0 * x / 64.0 - 1.0) * half;
                let dy = (1.0 - 2.0 * y / 48.0) * half * 0.75;
                Ray::new(eye, (w + dx * u + dy * v).normalize(), 0.0, f32::INFINITY)
            })
            .collect();
        let sah = build_binary(&tris, BuildPreset::Sah);
        let ploc = build_binary(&tris, BuildPreset::Medium);
        let (ts, tp) = (
            nodes_per_ray(&sah, &tris, &rays),
            nodes_per_ray(&ploc, &tris, &rays),
        );
        eprintln!(
            "city of {} triangles: {ts:.1} nodes per camera ray in the SAH tree, {tp:.1} in PLOC's",
            tris.len()
        );
        assert!(ts < 0.8 * tp, "SAH {ts} against PLOC {tp}");
    }

    #[test]
    fn presplit_builds_report_original_indices() {
        // Long thin triangles get pre-split by the slow preset.
        let mut tris = Vec::new();
        for i in 0..200 {
            let z = i as f32 * 0.1;
            tris.push([
                Vec3::new(-100.0, -1.0, z),
                Vec3::new(100.0, -1.0, z),
                Vec3::new(0.0, 1.0, z + 0.05),
            ]);
        }
        for kind in KINDS {
            let bvh = Bvh::build_with(
                &tris,
                BvhOptions {
                    kind,
                    preset: BuildPreset::Slow,
                    ..Default::default()
                },
            );
            assert!(bvh.triangle_count() >= tris.len());
            for x in [-90.0f32, -50.0, 0.0, 37.0, 90.0] {
                let r = Ray::new(Vec3::new(x, -0.9, -1.0), Vec3::Z, 0.0, f32::INFINITY);
                let h = bvh.intersect(&r);
                assert_eq!(h.prim, 0, "{kind:?} at x = {x}");
            }
        }
    }
}
