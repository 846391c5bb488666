//! Unidirectional path tracing with next-event estimation and MIS: one wave that advances its
//! paths in stages, with lane-wide kernels per BSDF kind.
//!
//! Estimator (Veach 1997, ch. 9): at each vertex, one light sample weighted by the power
//! heuristic against BSDF sampling, and the emission found by the BSDF-sampled ray weighted by
//! the power heuristic against light sampling. Path length counts segments, as Mitsuba's
//! `max_depth` does: `max_depth = 1` sees emitters directly and nothing else.
//!
//! # The wave
//!
//! A [`PathWave`] is a fixed array of path slots in groups of `N` lanes (sixteen where the
//! processor has AVX-512 and the render asks for it, see [`crate::isa`]; eight otherwise), each
//! group's state stored by lane ([`Fx`], [`Mx`], [`Vx`]). Each step receives the batch the wave
//! submitted last time (one extension ray per path, plus the shadow ray of the light sample
//! taken at its last vertex) and advances every group through the same stages, in the manner of
//! pbrt-v4's wavefront integrator, each stage a pass over the lanes of its mask:
//!
//! 1. **shadow answers**: visible light samples add their pending contribution;
//! 2. **escaped rays**: the environment's radiance, MIS-weighted against light sampling;
//! 3. **surface hits**: the hit point, its error bound, the geometric normal and the material,
//!    gathered for every lane without branches;
//! 4. **emitter hits**: emitted radiance, MIS-weighted (rare: lane by lane);
//! 5. **scattering by BSDF kind**: the lanes whose material the Lambertian lane kernel shades
//!    (a Lambertian BSDF, textured or not, with or without shading normals) run it all at
//!    once: light choice and sample, the BSDF value and both densities, the MIS weight, the
//!    shadow ray, a cosine-weighted direction, Russian roulette, the extension ray. Every other
//!    lane (mirror, glass, gloss, rough metal and glass) runs the generic
//!    per-lane code of the same stage: the scalar [`SurfaceScatter`](crate::bsdf::SurfaceScatter)
//!    and [`LightSet::sample`](crate::light::LightSet::sample). A scene with two glass spheres
//!    shades its diffuse walls as fast as an all-diffuse box;
//! 6. **finishing and starting**: ended paths go to the film and their lanes take the next
//!    camera samples, whose rays are computed for all new lanes at once.
//!
//! The Lambertian kernel performs, lane by lane, the floating-point operations of the generic
//! code in the same order (see [`crate::lanes`]), so the image is the same bit for bit whichever
//! kernel shades a vertex: [`RenderOptions::wide_shading`](super::RenderOptions) = false sends
//! every vertex through the generic code (`--scalar-shading`), and `tests/wide_shading.rs`
//! compares the two. Lookups (hits, shadow answers, triangles, materials) are branch-free
//! gathers over all lanes, masked afterwards; rare or scalar events visit only the set bits of
//! their mask ([`crate::lanes::Bits`]), so no branch is taken per lane on random data.
//!
//! A path that ends is splatted and its slot immediately takes the next camera sample, so the
//! wave stays full until the work runs out. A path whose last light sample is still in flight
//! waits one more step for the answer. Per-path state is fixed (no vertex storage).

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Lane loops index several lane arrays at once; iterators would hide that.
#![allow(clippy::needless_range_loop)]

use glam::Vec3;

use super::context::RenderContext;
use super::diffuse_lanes::{
    albedo_lanes, lambertian_eval, sample_lambertian, sample_lights, smooth_frames, ShadingLanes,
    SurfaceLanes,
};
use super::driver::{record_sample, SampleSource, WorkerStats};
use super::path_log::{
    bsdf_kind, EmitterHit, LightSampleLog, NoLog, PathEnd, Recorder, ScatterLog, SurfaceLog,
};
use crate::bsdf::{Bsdf, TransportMode};
use crate::film::FilmWriter;
use crate::geometry::spawn::{barycentric_point_lanes, offset_ray_origin_lanes, spawn_ray};
use crate::geometry::{Hit, Ray};
use crate::interaction::ShadingScene;
use crate::isa::{self, Isa};
use crate::lanes::{array, gather3, gather_column, Fx, Mx, Vx, MAX_GATHER_ELEMENTS};
use crate::light::LightContext;
use crate::rng::{uniform_lanes, EyeDims, SampleKey, SampleSeed, VertexDims};
use crate::sampling::{power_heuristic, power_heuristic_lanes};
use crate::tracer::RayBatch;

const NONE: u32 = u32::MAX;

/// Which kernel of the scattering stage shades a material's vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VertexKernel {
    /// The Lambertian lane kernel, with the material's own albedo.
    Lambertian,
    /// The Lambertian lane kernel, with the albedo looked up in the material's texture.
    TexturedLambertian,
    /// The generic per-lane code (every other BSDF).
    Generic,
}

/// What the wave's gathers read per material: the kernel that shades it, its albedo (for the
/// Lambertian kernel) and its emission.
#[derive(Clone, Debug)]
pub struct MaterialLanes {
    /// Per material: the [`VertexKernel`] as its discriminant.
    pub(super) kernel: Vec<[u32; 1]>,
    /// Lambertian albedo per material (zero for the others).
    pub(super) albedo: Vec<[f32; 3]>,
    /// Emitted radiance per material (`ShadingScene::emission`).
    pub(super) emission: Vec<[f32; 3]>,
}

impl MaterialLanes {
    /// The tables of `scene`. Materials that no triangle uses are never gathered.
    ///
    /// # Panics
    /// If the scene has more than `MAX_GATHER_ELEMENTS / 9` triangles (the render plan refuses
    /// such scenes before they reach a render).
    pub fn new(scene: &ShadingScene) -> MaterialLanes {
        assert!(
            scene.scene.mesh.positions.len() <= MAX_GATHER_ELEMENTS / 9,
            "the wave's gathers address at most 2^31 / 9 triangles"
        );
        let kernel = scene
            .materials
            .bsdfs
            .iter()
            .enumerate()
            .map(|(i, b)| Self::kernel_of(scene, i, b) as u32)
            .map(|k| [k])
            .collect();
        let albedo = scene
            .materials
            .bsdfs
            .iter()
            .map(|b| match b {
                Bsdf::Lambertian(l) => l.albedo.to_array(),
                _ => [0.0; 3],
            })
            .collect();
        let emission = scene
            .materials
            .emission
            .iter()
            .map(|e| e.to_array())
            .collect();
        MaterialLanes {
            kernel,
            albedo,
            emission,
        }
    }

    fn kernel_of(scene: &ShadingScene, material: usize, bsdf: &Bsdf) -> VertexKernel {
        let textured = scene.materials.is_textured(material as u32);
        match bsdf {
            Bsdf::Lambertian(_) if textured => VertexKernel::TexturedLambertian,
            Bsdf::Lambertian(_) => VertexKernel::Lambertian,
            _ => VertexKernel::Generic,
        }
    }

    /// The kernel that shades material `material`.
    pub fn kernel(&self, material: u32) -> VertexKernel {
        match self.kernel[material as usize][0] {
            0 => VertexKernel::Lambertian,
            1 => VertexKernel::TexturedLambertian,
            _ => VertexKernel::Generic,
        }
    }
}

/// `N` paths, stored by lane.
#[derive(Clone, Copy, Debug)]
struct Group<const N: usize> {
    /// Lanes that hold a path (the rest are empty: the render has no sample left for them).
    live: [bool; N],
    pixel: [u32; N],
    sample: [u32; N],
    key: [u64; N],
    /// Segments traced so far, including the one in flight (camera ray = 1).
    depth: [u32; N],
    /// Index of the extension ray in the batch, or `NONE`.
    ray: [u32; N],
    /// Index of the shadow ray in the batch, or `NONE`.
    shadow: [u32; N],
    throughput: Vx<N>,
    radiance: Vx<N>,
    /// Light-sample contribution waiting for its shadow ray's answer.
    pending: Vx<N>,
    /// Solid-angle density of the BSDF sample that produced the ray in flight.
    prev_pdf: Fx<N>,
    /// Whether that sample came from a delta lobe (its emission hit takes no MIS weight).
    prev_delta: Mx<N>,
    /// The surface point that sample left from (where light sampling would have been done).
    prev_p: Vx<N>,
    /// The shading normal there (lights at infinity may sample by it).
    prev_n: Vx<N>,
}

impl<const N: usize> Group<N> {
    const EMPTY: Self = Group {
        live: [false; N],
        pixel: [0; N],
        sample: [0; N],
        key: [0; N],
        depth: [0; N],
        ray: [NONE; N],
        shadow: [NONE; N],
        throughput: Vx::<N>::ZERO,
        radiance: Vx::<N>::ZERO,
        pending: Vx::<N>::ZERO,
        prev_pdf: Fx([0.0; N]),
        prev_delta: Mx::<N>::NONE,
        prev_p: Vx::<N>::ZERO,
        prev_n: Vx::<N>::ZERO,
    };
}

/// Lanes per group of a wave for the instruction set `isa`: 16 for [`Isa::Avx512`] where the
/// processor has it, else 8.
pub fn lanes(isa: Isa) -> usize {
    if isa == Isa::Avx512 && isa::detected() == Isa::Avx512 {
        16
    } else {
        8
    }
}

/// The wave's groups, at the width of the instruction set it runs with.
enum Groups {
    /// Eight lanes: 256-bit vectors (the AVX2 build).
    Eight(Vec<Group<8>>),
    /// Sixteen lanes: 512-bit vectors, only built when the processor has AVX-512.
    Sixteen(Vec<Group<16>>),
}

/// How a wave shades: the scene's material tables and whether the lane kernels run.
#[derive(Clone, Copy)]
pub struct Shading<'a> {
    /// The material tables.
    pub materials: &'a MaterialLanes,
    /// Whether the Lambertian lane kernel shades its materials (else every vertex runs the
    /// generic per-lane code; the image is the same).
    pub lane_kernels: bool,
}

/// A wave of paths shaded a group of lanes at a time: sixteen with AVX-512, eight otherwise.
pub struct PathWave {
    groups: Groups,
    spare: RayBatch,
}

impl PathWave {
    /// An empty wave of `capacity` paths for the instruction set `isa` (sixteen lanes per group
    /// for [`Isa::Avx512`] when the processor has it, eight otherwise), rounded up to a whole
    /// number of groups.
    pub fn new(capacity: usize, isa: Isa) -> Self {
        let capacity = capacity.max(1);
        let groups = match lanes(isa) {
            16 => Groups::Sixteen(vec![Group::EMPTY; capacity.div_ceil(16)]),
            _ => Groups::Eight(vec![Group::EMPTY; capacity.div_ceil(8)]),
        };
        PathWave {
            groups,
            spare: RayBatch::default(),
        }
    }

    /// Lanes per group.
    pub fn lanes(&self) -> usize {
        match self.groups {
            Groups::Eight(_) => 8,
            Groups::Sixteen(_) => 16,
        }
    }

    /// Fills the wave with camera paths and returns the first batch (empty when the source is
    /// exhausted).
    pub fn start(&mut self, ctx: &RenderContext, source: &mut SampleSource) -> RayBatch {
        fn fill<const N: usize>(
            groups: &mut [Group<N>],
            ctx: &RenderContext,
            source: &mut SampleSource,
            batch: &mut RayBatch,
        ) {
            for g in groups {
                *g = Group::EMPTY;
                start_lanes(g, Mx::ALL, ctx, source, batch);
            }
        }
        let mut batch = std::mem::take(&mut self.spare);
        batch.clear();
        match &mut self.groups {
            Groups::Eight(g) => fill(g, ctx, source, &mut batch),
            Groups::Sixteen(g) => fill(g, ctx, source, &mut batch),
        }
        batch
    }

    /// Whether the wave has no path left.
    pub fn is_empty(&self) -> bool {
        match &self.groups {
            Groups::Eight(g) => g.iter().all(|g| !g.live.iter().any(|&b| b)),
            Groups::Sixteen(g) => g.iter().all(|g| !g.live.iter().any(|&b| b)),
        }
    }

    /// Shades the traced `batch`, ends and regenerates paths, and returns the next batch.
    pub fn advance(
        &mut self,
        ctx: &RenderContext,
        shading: Shading,
        batch: RayBatch,
        source: &mut SampleSource,
        film: &mut FilmWriter,
        stats: &mut WorkerStats,
    ) -> RayBatch {
        self.advance_with(ctx, shading, batch, source, film, stats, &mut NoLog)
    }

    /// [`PathWave::advance`] with a recorder of what the stages compute
    /// ([`super::path_log`]); with [`NoLog`] it is `advance`, hook for hook removed.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn advance_with<R: Recorder>(
        &mut self,
        ctx: &RenderContext,
        shading: Shading,
        batch: RayBatch,
        source: &mut SampleSource,
        film: &mut FilmWriter,
        stats: &mut WorkerStats,
        rec: &mut R,
    ) -> RayBatch {
        let mut out = std::mem::take(&mut self.spare);
        out.clear();
        let mut sink = Sink {
            source,
            out: &mut out,
            film,
            stats,
        };
        match &mut self.groups {
            // SAFETY: the AVX2 copy runs only where the processor has AVX2 and FMA.
            #[cfg(target_arch = "x86_64")]
            Groups::Eight(g) if !cfg!(target_feature = "avx2") && isa::avx2_fma() => unsafe {
                shade_groups_avx2(g, ctx, shading, &batch, &mut sink, rec)
            },
            Groups::Eight(g) => shade_groups(g, ctx, shading, &batch, &mut sink, rec),
            // SAFETY: sixteen-lane groups are built only when the processor has AVX-512
            // (`lanes`).
            Groups::Sixteen(g) => unsafe {
                shade_groups_avx512(g, ctx, shading, &batch, &mut sink, rec)
            },
        }
        self.spare = batch;
        out
    }
}

/// Where a step's results go: new samples come from `source`, rays go to `out`, finished
/// samples to `film` and `stats`.
struct Sink<'s, 'a, 'f> {
    source: &'s mut SampleSource<'a>,
    out: &'s mut RayBatch,
    film: &'s mut FilmWriter<'f>,
    stats: &'s mut WorkerStats,
}

/// `f32` lanes from their bit patterns.
#[inline(always)]
fn bits_to_f32<const N: usize>(b: [u32; N]) -> [f32; N] {
    array(|l| f32::from_bits(b[l]))
}

/// Shades every group of a wave.
#[inline(always)]
fn shade_groups<const N: usize, R: Recorder>(
    groups: &mut [Group<N>],
    ctx: &RenderContext,
    shading: Shading,
    batch: &RayBatch,
    sink: &mut Sink,
    rec: &mut R,
) {
    for g in groups {
        let ending = shade_hits(g, ctx, shading, batch, sink.out, sink.stats, rec);
        finish(g, ending, ctx, sink, rec);
    }
}

/// [`shade_groups`] compiled with AVX-512, so that each sixteen-lane loop is one 512-bit
/// instruction. Elsewhere than on x86-64 it is the portable code (no sixteen-lane group is
/// built there).
///
/// # Safety
/// On x86-64 the processor must have AVX-512 F, VL, BW and DQ ([`isa::detected`]).
#[cfg_attr(
    target_arch = "x86_64",
    target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq")
)]
unsafe fn shade_groups_avx512<const N: usize, R: Recorder>(
    groups: &mut [Group<N>],
    ctx: &RenderContext,
    shading: Shading,
    batch: &RayBatch,
    sink: &mut Sink,
    rec: &mut R,
) {
    shade_groups(groups, ctx, shading, batch, sink, rec)
}

/// [`shade_groups`] compiled with AVX2 and FMA, for builds that do not enable them (a
/// dependent crate's, see [`crate::isa`]): each eight-lane loop is one 256-bit instruction, as
/// in the `x86-64-v3` build. Same operations, same image.
///
/// # Safety
/// The processor must have AVX2 and FMA ([`isa::avx2_fma`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn shade_groups_avx2<const N: usize, R: Recorder>(
    groups: &mut [Group<N>],
    ctx: &RenderContext,
    shading: Shading,
    batch: &RayBatch,
    sink: &mut Sink,
    rec: &mut R,
) {
    shade_groups(groups, ctx, shading, batch, sink, rec)
}

/// One step of the group `g` up to its ends: the answers to its rays in `batch` through every
/// stage, and its next rays onto `out`. Returns the lanes whose paths end (missed, reached the
/// depth limit, or did not continue).
#[inline(always)]
fn shade_hits<const N: usize, R: Recorder>(
    g: &mut Group<N>,
    ctx: &RenderContext,
    shading: Shading,
    batch: &RayBatch,
    out: &mut RayBatch,
    stats: &mut WorkerStats,
    rec: &mut R,
) -> Mx<N> {
    let scene = ctx.scene;
    let settings = ctx.settings;
    let mesh = &scene.scene.mesh;
    let lights = &scene.lights;
    let tables = shading.materials;
    let zero = Fx::<N>::splat(0.0);

    // Stage 1, shadow answers, gathered for every lane without branches on the answers (an
    // empty lane or one without a ray reads entry 0, or a miss, and is masked).
    let live = Mx::<N>::from_fn(|l| g.live[l]);
    if !batch.occluded.is_empty() {
        let occluded: &[[u32; 1]] = bytemuck::cast_slice(&batch.occluded);
        let answer = gather_column(occluded, &g.shadow, 0);
        let visible = Mx::from_fn(|l| g.shadow[l] != NONE && answer[l] == 0);
        g.radiance = Vx::select(visible, g.radiance + g.pending, g.radiance);
        if R::ON {
            for l in live.bits() {
                if g.shadow[l] != NONE {
                    rec.shadow_answer(visible.get(l));
                }
            }
        }
    }
    g.shadow = [NONE; N];
    if batch.hits.is_empty() || batch.hits.len() != batch.closest.len() {
        return live;
    }
    // The closest hits. Lanes without a ray read the last entry and are masked.
    let hits: &[[u32; 4]] = bytemuck::cast_slice(&batch.hits);
    let rays: &[[f32; 8]] = bytemuck::cast_slice(&batch.closest);
    let hit_prim = gather_column(hits, &g.ray, 0);
    let has_ray = Mx::<N>::from_fn(|l| g.ray[l] != NONE);
    let prim: [u32; N] = array(|l| {
        if g.ray[l] == NONE {
            u32::MAX
        } else {
            hit_prim[l]
        }
    });
    let b1 = Fx(bits_to_f32(gather_column(hits, &g.ray, 2)));
    let b2 = Fx(bits_to_f32(gather_column(hits, &g.ray, 3)));
    let d = gather3(rays, &g.ray, 4);
    let mut hit = live & Mx::from_fn(|l| prim[l] != u32::MAX);
    // Misses and paths that only waited for their shadow ray end.
    let mut ending = live & !hit;
    if R::ON {
        for l in (live & has_ray).bits() {
            rec.segment(batch.closest[g.ray[l] as usize], g.throughput.get(l));
            if !hit.get(l) {
                rec.escaped();
            }
        }
    }

    // Stage 2, escaped rays: the environment (lane by lane: a lookup per direction).
    if !scene.plan.environments.is_empty() {
        for l in (ending & has_ray).bits() {
            let unweighted = g.depth[l] == 1 || g.prev_delta.get(l);
            let mut r = g.radiance.get(l);
            if unweighted && !R::ON {
                // No MIS weight (`w = 1`, so `throughput · le · w` is `throughput · le`, bit
                // for bit): the lights' densities are not needed.
                for le in lights.escaped_radiance(d.get(l)) {
                    r += g.throughput.get(l) * le;
                }
                g.radiance.set(l, r);
                continue;
            }
            let from = LightContext {
                p: g.prev_p.get(l),
                p_error: Vec3::ZERO,
                n: g.prev_n.get(l),
                ng: Vec3::ZERO,
            };
            for (le, pdf_light) in lights.escaped(Some(&from), d.get(l)) {
                let w = if unweighted {
                    1.0
                } else {
                    power_heuristic(g.prev_pdf.0[l], pdf_light)
                };
                r += g.throughput.get(l) * le * w;
                if R::ON {
                    rec.environment(EmitterHit {
                        radiance: le,
                        pdf_bsdf: g.prev_pdf.0[l],
                        pdf_light,
                        weight: w,
                        contribution: g.throughput.get(l) * le * w,
                    });
                }
            }
            g.radiance.set(l, r);
        }
    }
    if !hit.any() {
        return ending;
    }

    // Stage 3, the surface points. Lanes that did not hit read triangle 0 (there is one: some
    // lane hit) and are masked.
    let t: [u32; N] = array(|l| if hit.get(l) { prim[l] } else { 0 });
    let positions: &[[f32; 9]] = bytemuck::cast_slice(&mesh.positions);
    let normals: &[[f32; 3]] = bytemuck::cast_slice(&scene.geometric_normals);
    // (Written out: `[0, 3, 6].map(…)` was compiled as a closure out of line, without the
    // AVX-512 build's target features.)
    let tri = [
        gather3(positions, &t, 0),
        gather3(positions, &t, 3),
        gather3(positions, &t, 6),
    ];
    let ng = gather3(normals, &t, 0);
    let materials: &[[u32; 1]] = bytemuck::cast_slice(&mesh.material);
    let material = gather_column(materials, &t, 0);
    let emission = gather3(&tables.emission, &material, 0);
    let (p, p_error) = barycentric_point_lanes(&tri, b1, b2);
    let wo = -d;
    let cos_o = wo.dot(ng);
    if R::ON {
        for l in hit.bits() {
            record_surface(rec, ctx, shading, prim[l], b1.0[l], b2.0[l], p.get(l));
        }
    }

    // Stage 4, emission found by the ray just traced (rare: lane by lane), then the depth limit.
    for l in (hit & cos_o.gt(zero) & !emission.is_zero()).bits() {
        let le = emission.get(l);
        let mut pdf_light = 0.0;
        let w = if g.depth[l] == 1 || g.prev_delta.get(l) {
            1.0
        } else {
            // The density light sampling would have given this point from the previous
            // vertex (the surface point, as next-event estimation used, not the ray's offset
            // origin).
            let from = LightContext {
                p: g.prev_p.get(l),
                p_error: Vec3::ZERO,
                n: Vec3::ZERO,
                ng: Vec3::ZERO,
            };
            pdf_light = lights.pdf_area_light(prim[l], &from, p.get(l));
            power_heuristic(g.prev_pdf.0[l], pdf_light)
        };
        let r = g.radiance.get(l) + g.throughput.get(l) * le * w;
        g.radiance.set(l, r);
        if R::ON {
            rec.emitter(EmitterHit {
                radiance: le,
                pdf_bsdf: g.prev_pdf.0[l],
                pdf_light,
                weight: w,
                contribution: g.throughput.get(l) * le * w,
            });
        }
    }
    let last = hit & Mx::from_fn(|l| g.depth[l] >= settings.max_depth);
    if R::ON {
        for _ in last.bits() {
            rec.end(PathEnd::MaxDepth);
        }
    }
    hit = hit & !last;
    ending = ending | last;
    if !hit.any() {
        return ending;
    }

    // Stage 5, scattering by BSDF kind.
    let kernel = gather_column(&tables.kernel, &material, 0);
    let lambertian = if shading.lane_kernels {
        hit & Mx::from_fn(|l| kernel[l] != VertexKernel::Generic as u32)
    } else {
        Mx::NONE
    };
    let generic = hit & !lambertian;
    let mut cont = Mx::<N>::NONE;
    if lambertian.any() {
        let albedo = albedo_lanes(
            scene,
            tables,
            lambertian,
            (&material, &kernel),
            &prim,
            (b1, b2),
        );
        let surface = SurfaceLanes {
            p,
            p_error,
            ng,
            wo,
            albedo,
        };
        // Two copies of the kernel, without shading normals and with them (`smooth_frames`).
        cont = match smooth_frames(scene, lambertian, &t, (b1, b2), ng) {
            Some(frame) => {
                lambertian_lanes::<N, true, R>(g, lambertian, surface, frame, ctx, out, rec)
            }
            None => {
                // `SurfaceScatter::geometric`: the geometric normal is the shading normal.
                let frame = ShadingLanes { n: ng, ng };
                lambertian_lanes::<N, false, R>(g, lambertian, surface, frame, ctx, out, rec)
            }
        };
        stats.lane_vertices += lambertian.bits().count() as u64;
    }
    for l in generic.bits() {
        let h = Hit {
            prim: prim[l],
            t: 0.0,
            u: b1.0[l],
            v: b2.0[l],
        };
        if generic_lane(g, l, &h, d.get(l), ctx, out, rec) {
            cont.set(l, true);
        }
        stats.generic_vertices += 1;
    }
    ending | (hit & !cont)
}

/// Records the surface hit of triangle `prim` at barycentrics `(b1, b2)`, point `p`, as the
/// shading stage sees it (only for a recorder that is on: it builds the scalar surface point).
#[inline(never)]
fn record_surface<R: Recorder>(
    rec: &mut R,
    ctx: &RenderContext,
    shading: Shading,
    prim: u32,
    b1: f32,
    b2: f32,
    p: Vec3,
) {
    let scene = ctx.scene;
    let h = Hit {
        prim,
        t: 0.0,
        u: b1,
        v: b2,
    };
    let sp = scene.surface(&h);
    let material = scene.scene.mesh.material[prim as usize];
    rec.surface(SurfaceLog {
        prim,
        p,
        ng: scene.geometric_normals[prim as usize],
        n: sp.scatter.frame.n,
        material,
        material_name: scene.scene.materials[material as usize].name.clone(),
        bsdf: bsdf_kind(&sp.scatter.bsdf),
        lane_kernel: shading.lane_kernels
            && shading.materials.kernel(material) != VertexKernel::Generic,
    });
}

/// The Lambertian lane kernel on the lanes `on` of `g`: next-event estimation and BSDF sampling
/// as [`generic_lane`] does them for a Lambertian surface, lane by lane
/// the same operations. Pushes the lanes' shadow and extension rays; returns the lanes that
/// continue.
#[inline(always)]
fn lambertian_lanes<const N: usize, const NORMALS: bool, R: Recorder>(
    g: &mut Group<N>,
    on: Mx<N>,
    s: SurfaceLanes<N>,
    frame: ShadingLanes<N>,
    ctx: &RenderContext,
    out: &mut RayBatch,
    rec: &mut R,
) -> Mx<N> {
    let settings = ctx.settings;
    let lights = &ctx.scene.lights;
    let zero = Fx::<N>::splat(0.0);
    let SurfaceLanes {
        p,
        p_error,
        ng,
        wo,
        albedo,
    } = s;
    // The cosines against the shading normal (`Frame::to_local(..).z`) and the geometric one
    // of the side tests: `so`, `go` for `wo`; `si`, `gi` for each sampled direction.
    // (Without shading normals both are the same product, computed once.)
    let cosines = |w: Vx<N>| frame.cosines::<NORMALS>(w);
    let (so, go) = cosines(wo);

    // Random numbers (every lane: a branch-free loop the compiler vectorises), then the light
    // each lane samples.
    let base: [u32; N] = array(|l| EyeDims::vertex(g.depth[l]).light_choice());
    let draw = |k: u32| uniform_lanes(&g.key, base.map(|b| b.wrapping_add(k)));
    let u_light = draw(VertexDims::LIGHT_CHOICE);
    let u_l1 = draw(VertexDims::LIGHT_POINT);
    let u_l2 = draw(VertexDims::LIGHT_POINT + 1);
    let u_d1 = draw(VertexDims::BSDF_DIRECTION);
    let u_d2 = draw(VertexDims::BSDF_DIRECTION + 1);
    let u_rr = if settings.rr_depth.is_some() {
        draw(VertexDims::ROULETTE)
    } else {
        zero
    };

    // Next-event estimation: the point on the light, f·cos and the BSDF density, the MIS
    // weight.
    let ls = sample_lights(on, &s, frame.n, lights, u_light, [u_l1, u_l2]);
    let (wi, le, pdf_light) = (ls.wi, ls.radiance, ls.pdf);
    let (si, gi) = cosines(wi);
    let (f, pdf_bsdf) = lambertian_eval::<N, false>(albedo, (so, go), (si, gi));
    let weight = power_heuristic_lanes(pdf_light, pdf_bsdf);
    let contribution = (g.throughput * f * le).scale(weight / pdf_light);
    let infinite_ok = ls.infinite_ok;
    let nee = on & ls.ok & !f.is_zero() & pdf_light.gt(zero) & !contribution.is_zero();
    let (shadow_o, shadow_d) = (ls.shadow_o, ls.shadow_d);

    // The next direction.
    let next = sample_lambertian::<N, NORMALS>(&frame, albedo, (so, go), [u_d1, u_d2]);
    let (dir, pdf, f_sample, sample_weight) = (next.wi, next.pdf, next.f, next.weight);
    let mut cont = on & next.ok;
    let mut throughput = g.throughput * sample_weight;
    // (Only the recorder reads these two; a render drops them.)
    let sampled = cont;
    let (mut rr_lanes, mut rr_q) = (Mx::<N>::NONE, zero);
    if let Some(rr) = settings.rr_depth {
        let roulette = cont & Mx::from_fn(|l| g.depth[l] >= rr);
        if roulette.any() {
            let q = throughput.max_element().min(Fx::<N>::splat(0.95));
            let survive = u_rr.lt(q);
            cont = cont & (!roulette | survive);
            throughput = Vx::<N>::select(roulette, throughput.div_scalar(q), throughput);
            (rr_lanes, rr_q) = (roulette, q);
        }
    }
    if R::ON {
        for l in on.bits() {
            if ls.ok.get(l) {
                rec.light_sample(LightSampleLog {
                    wi: wi.get(l),
                    radiance: le.get(l),
                    pdf_light: pdf_light.0[l],
                    pdf_bsdf: pdf_bsdf.0[l],
                    f_cos: f.get(l),
                    cos: si.0[l].abs(),
                    weight: weight.0[l],
                    contribution: if nee.get(l) {
                        contribution.get(l)
                    } else {
                        Vec3::ZERO
                    },
                    cast: nee.get(l),
                    visible: None,
                });
            }
            rec.scatter(ScatterLog {
                wi: dir.get(l),
                f: f_sample.get(l),
                cos: next.local_z.0[l].abs(),
                pdf: pdf.0[l],
                delta: false,
                weight: sample_weight.get(l),
                roulette: rr_lanes.get(l).then_some(rr_q.0[l]),
                throughput: throughput.get(l),
            });
            if !sampled.get(l) || throughput.get(l) == Vec3::ZERO {
                rec.end(PathEnd::Absorbed);
            } else if !cont.get(l) {
                rec.end(PathEnd::Roulette);
            }
        }
    }
    cont = cont & !throughput.is_zero();
    let next_o = offset_ray_origin_lanes(p, p_error, ng, dir);
    g.throughput = Vx::<N>::select(on, throughput, g.throughput);
    g.prev_pdf = Fx::<N>::select(on, pdf, g.prev_pdf);
    g.prev_delta = g.prev_delta & !on;
    g.prev_p = Vx::<N>::select(on, p, g.prev_p);
    g.prev_n = Vx::<N>::select(on, frame.n, g.prev_n);

    // The rays, lane by lane over the lanes that spawn them.
    g.pending = Vx::select(nee, contribution, g.pending);
    for l in nee.bits() {
        g.shadow[l] = out.shadow.len() as u32;
        let tmax = if infinite_ok.get(l) {
            f32::INFINITY
        } else {
            1.0 - 1e-4
        };
        out.shadow
            .push(Ray::new(shadow_o.get(l), shadow_d.get(l), 0.0, tmax));
    }
    for l in cont.bits() {
        g.depth[l] += 1;
        g.ray[l] = out.closest.len() as u32;
        out.closest
            .push(Ray::new(next_o.get(l), dir.get(l), 0.0, f32::INFINITY));
    }
    cont
}

/// The generic per-lane code of the scattering stage for lane `l` of `g`, whose ray along `dir`
/// hit `hit` (an emitter's contribution and the depth limit are already handled): next-event
/// estimation and BSDF sampling through the scalar [`SurfaceScatter`](crate::bsdf::SurfaceScatter)
/// for any BSDF. Pushes the lane's shadow and extension rays; returns whether the path goes on.
#[inline(never)]
fn generic_lane<const N: usize, R: Recorder>(
    g: &mut Group<N>,
    l: usize,
    hit: &Hit,
    dir: Vec3,
    ctx: &RenderContext,
    out: &mut RayBatch,
    rec: &mut R,
) -> bool {
    let scene = ctx.scene;
    let settings = ctx.settings;
    let lights = &scene.lights;
    let sp = scene.surface(hit);
    let wo = -dir;
    let key = SampleKey(g.key[l]);
    let dims = EyeDims::vertex(g.depth[l]);
    let mut throughput = g.throughput.get(l);

    let here = LightContext {
        p: sp.p,
        p_error: sp.p_error,
        n: sp.scatter.frame.n,
        ng: sp.ng,
    };

    // Next-event estimation.
    if scene.plan.has_lights() && !sp.scatter.bsdf.is_delta() {
        if let Some(ls) = lights.sample(
            &here,
            key.uniform(dims.light_choice()),
            key.uniform2(dims.light_point()),
        ) {
            let (f, pdf_bsdf) = sp.scatter.eval_cos_pdf(wo, ls.wi, TransportMode::Radiance);
            let mut log = LightSampleLog {
                wi: ls.wi,
                radiance: ls.radiance,
                pdf_light: ls.pdf_solid_angle,
                pdf_bsdf,
                f_cos: f,
                cos: ls.wi.dot(sp.scatter.frame.n).abs(),
                weight: 0.0,
                contribution: Vec3::ZERO,
                cast: false,
                visible: None,
            };
            if f != Vec3::ZERO && ls.pdf_solid_angle > 0.0 {
                let w = power_heuristic(ls.pdf_solid_angle, pdf_bsdf);
                let c = throughput * f * ls.radiance * (w / ls.pdf_solid_angle);
                log.weight = w;
                if c != Vec3::ZERO {
                    g.pending.set(l, c);
                    g.shadow[l] = out.shadow.len() as u32;
                    out.shadow.push(ls.shadow_ray(&here));
                    (log.contribution, log.cast) = (c, true);
                }
            }
            if R::ON {
                rec.light_sample(log);
            }
        }
    }

    // BSDF sampling for the next segment.
    let Some((wi, weight, s)) = sp.scatter.sample(
        wo,
        key.uniform(dims.bsdf_lobe()),
        key.uniform2(dims.bsdf_direction()),
        TransportMode::Radiance,
    ) else {
        if R::ON {
            rec.end(PathEnd::Absorbed);
        }
        return false;
    };
    throughput *= weight;
    g.prev_pdf.0[l] = s.pdf;
    g.prev_delta.set(l, s.is_delta);
    g.prev_p.set(l, sp.p);
    g.prev_n.set(l, sp.scatter.frame.n);
    let mut log = ScatterLog {
        wi,
        f: s.f,
        cos: s.wi.z.abs(),
        pdf: s.pdf,
        delta: s.is_delta,
        weight,
        roulette: None,
        throughput,
    };
    if let Some(rr) = settings.rr_depth {
        if g.depth[l] >= rr {
            let q = throughput.max_element().min(0.95);
            log.roulette = Some(q);
            if !(key.uniform(dims.roulette()) < q) {
                if R::ON {
                    rec.scatter(log);
                    rec.end(PathEnd::Roulette);
                }
                return false;
            }
            throughput /= q;
        }
    }
    g.throughput.set(l, throughput);
    if R::ON {
        log.throughput = throughput;
        rec.scatter(log);
    }
    if throughput == Vec3::ZERO {
        if R::ON {
            rec.end(PathEnd::Absorbed);
        }
        return false;
    }
    g.depth[l] += 1;
    g.ray[l] = out.closest.len() as u32;
    out.closest.push(spawn_ray(sp.p, sp.p_error, sp.ng, wi));
    true
}

/// Ends the paths of the lanes `ending`: a lane whose shadow ray is in flight waits one more
/// batch; the others go to the film and take the next camera samples, whose keys and rays are
/// computed for all lanes at once.
#[inline(always)]
fn finish<const N: usize, R: Recorder>(
    g: &mut Group<N>,
    ending: Mx<N>,
    ctx: &RenderContext,
    sink: &mut Sink,
    rec: &mut R,
) {
    let mut free = Mx::<N>::NONE;
    for l in ending.bits() {
        g.ray[l] = NONE;
        if g.shadow[l] != NONE {
            continue;
        }
        if R::ON {
            rec.finish(g.radiance.get(l));
        }
        record_sample(
            sink.film,
            sink.source,
            sink.stats,
            g.pixel[l],
            g.sample[l],
            g.radiance.get(l),
        );
        free.set(l, true);
    }
    start_lanes(g, free, ctx, sink.source, sink.out);
}

/// Starts the source's next samples in the lanes `free`, lowest lane first, and pushes their
/// camera rays onto `out`; a lane the source has no sample for is left empty. The camera rays
/// are computed for all lanes at once and kept where a sample started.
#[inline(always)]
fn start_lanes<const N: usize>(
    g: &mut Group<N>,
    free: Mx<N>,
    ctx: &RenderContext,
    source: &mut SampleSource,
    out: &mut RayBatch,
) {
    let mut fresh = Mx::<N>::NONE;
    let (mut px, mut py) = ([0u32; N], [0u32; N]);
    let (width, seed) = (ctx.settings.width, ctx.settings.seed);
    let seeded = SampleSeed::new(seed);
    for l in free.bits() {
        match source.next_sample() {
            Some((pixel, sample)) => {
                fresh.set(l, true);
                g.live[l] = true;
                g.pixel[l] = pixel;
                g.sample[l] = sample;
                // Lane by lane: a few lanes start per step, and the 64-bit products do not
                // vectorise well.
                g.key[l] = seeded.key(pixel, sample).0;
                (px[l], py[l]) = (pixel % width, pixel / width);
            }
            None => g.live[l] = false,
        }
    }
    if !fresh.any() {
        return;
    }
    let jitter = EyeDims::PIXEL_JITTER;
    let x = Fx::from_fn(|l| px[l] as f32) + uniform_lanes(&g.key, [jitter; N]);
    let y = Fx::from_fn(|l| py[l] as f32) + uniform_lanes(&g.key, [jitter + 1; N]);
    let dir = ctx.camera.directions(x, y);
    let origin = ctx.camera.origin();
    g.throughput = Vx::select(fresh, Vx::splat(Vec3::ONE), g.throughput);
    g.radiance = Vx::select(fresh, Vx::ZERO, g.radiance);
    g.pending = Vx::select(fresh, Vx::ZERO, g.pending);
    g.prev_pdf = Fx::select(fresh, Fx::splat(0.0), g.prev_pdf);
    g.prev_delta = g.prev_delta & !fresh;
    if ctx.camera.has_lens() {
        // Depth of field: each ray from its own lens point, lane by lane.
        for l in fresh.bits() {
            g.depth[l] = 1;
            g.ray[l] = out.closest.len() as u32;
            let u_lens = SampleKey::lens(seed, g.pixel[l], g.sample[l]).uniform2(EyeDims::LENS);
            out.closest
                .push(ctx.camera.generate_through_lens(x.0[l], y.0[l], u_lens));
        }
        return;
    }
    for l in fresh.bits() {
        g.depth[l] = 1;
        g.ray[l] = out.closest.len() as u32;
        out.closest
            .push(Ray::new(origin, dir.get(l), 0.0, f32::INFINITY));
    }
}
