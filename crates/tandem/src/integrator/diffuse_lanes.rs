//! The Lambertian vertex, `N` lanes at a time: what the lane kernels of the path tracer's wave
//! ([`super::path`]) and of the bidirectional wave ([`super::bdpt`]) share.
//!
//! Each function performs, lane by lane, the floating-point operations of the scalar code it
//! names in the same order (see [`crate::lanes`]), so a lane computes bit for bit what the
//! generic per-lane code computes for a Lambertian surface: the shading frame
//! (`ShadingScene::surface`, `SurfaceScatter::new`), the light sample of next-event estimation
//! (`LightSet::choose`, `AreaLight::sample_li`, `LightSample::shadow_ray`), the BSDF's value and
//! densities (`SurfaceScatter::eval_cos_pdf`, `SurfaceScatter::pdf`) and a cosine-weighted
//! direction (`SurfaceScatter::sample`).

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Lane loops index several lane arrays at once; iterators would hide that.
#![allow(clippy::needless_range_loop)]

use glam::{Vec2, Vec3};
use std::f32::consts::FRAC_1_PI;

use super::path::{MaterialLanes, VertexKernel};
use crate::bsdf::clamp_unit;
use crate::geometry::spawn::{barycentric_point_lanes, offset_ray_origin_lanes};
use crate::geometry::Hit;
use crate::interaction::ShadingScene;
use crate::lanes::{gather3, Fx, Mx, Vx};
use crate::light::{LightContext, LightSet};
use crate::sampling::{cosine_hemisphere, Frame};

/// The albedo of textured material `material` at barycentrics `(b1, b2)` of triangle `prim`,
/// as `ShadingScene::surface` builds it (`Bsdf::lambertian` of the texture's colour).
pub(super) fn texture_albedo(
    scene: &ShadingScene,
    prim: u32,
    material: u32,
    b1: f32,
    b2: f32,
) -> Vec3 {
    let h = Hit {
        prim,
        t: 0.0,
        u: b1,
        v: b2,
    };
    scene
        .materials
        .texture_colour(scene.scene, &h, material)
        .map_or(Vec3::ZERO, clamp_unit)
}

/// The Lambertian albedo of the lanes `on` (their materials `material`, whose kernels are
/// `kernel`): the material's own, or its texture's at barycentrics `(b1, b2)` of triangle
/// `prim` where it is textured (lane by lane).
#[inline(always)]
pub(super) fn albedo_lanes<const N: usize>(
    scene: &ShadingScene,
    tables: &MaterialLanes,
    on: Mx<N>,
    (material, kernel): (&[u32; N], &[u32; N]),
    prim: &[u32; N],
    (b1, b2): (Fx<N>, Fx<N>),
) -> Vx<N> {
    let mut albedo = gather3(&tables.albedo, material, 0);
    let textured = on & Mx::from_fn(|l| kernel[l] == VertexKernel::TexturedLambertian as u32);
    for l in textured.bits() {
        albedo.set(
            l,
            texture_albedo(scene, prim[l], material[l], b1.0[l], b2.0[l]),
        );
    }
    albedo
}

/// The shading frames of the lanes `on` (on triangles `t`, at barycentrics `(b1, b2)`, unit
/// geometric normals `ng`) where one of them lies on a smooth triangle
/// (`ShadingScene::smooth`), else `None`: the kernels then take their copy without shading
/// normals (half the dot products, the frame `ShadingLanes { n: ng, ng }` of
/// `SurfaceScatter::geometric`). In a group with shading normals the flat lanes get the
/// geometric normal as both normals: their arithmetic is then the flat copy's, bit for bit, so a
/// lane's result never depends on the other lanes of its group.
#[inline(always)]
pub(super) fn smooth_frames<const N: usize>(
    scene: &ShadingScene,
    on: Mx<N>,
    t: &[u32; N],
    (b1, b2): (Fx<N>, Fx<N>),
    ng: Vx<N>,
) -> Option<ShadingLanes<N>> {
    if scene.smooth.is_empty() {
        return None;
    }
    let smooth = on & Mx::from_fn(|l| scene.smooth[t[l] as usize]);
    if !smooth.any() {
        return None;
    }
    let vertex_normals: &[[f32; 9]] = bytemuck::cast_slice(&scene.scene.mesh.normals);
    let n = [
        gather3(vertex_normals, t, 0),
        gather3(vertex_normals, t, 3),
        gather3(vertex_normals, t, 6),
    ];
    let frame = shading_frame(&n, b1, b2, ng);
    Some(ShadingLanes {
        n: Vx::select(smooth, frame.n, ng),
        ng: Vx::select(smooth, frame.ng, ng),
    })
}

/// The lanes' surface points, as the Lambertian kernels read them (passed by value: a reference
/// to it was copied field by field through the stack).
#[derive(Clone, Copy)]
pub(super) struct SurfaceLanes<const N: usize> {
    pub p: Vx<N>,
    pub p_error: Vx<N>,
    /// The unit geometric normal that rays are spawned along (`SurfacePoint::ng`).
    pub ng: Vx<N>,
    pub wo: Vx<N>,
    pub albedo: Vx<N>,
}

/// What `SurfaceScatter` holds of its frame, per lane: the shading normal `n` (the frame's z)
/// and the geometric normal `ng` its side tests use.
#[derive(Clone, Copy)]
pub(super) struct ShadingLanes<const N: usize> {
    pub n: Vx<N>,
    pub ng: Vx<N>,
}

impl<const N: usize> ShadingLanes<N> {
    /// The cosines of unit direction `w` against the shading normal (`Frame::to_local(w).z`)
    /// and against the geometric normal of the side tests; `NORMALS = false` (no shading
    /// normals: both normals are `ng`) computes the one product once.
    #[inline(always)]
    pub fn cosines<const NORMALS: bool>(&self, w: Vx<N>) -> (Fx<N>, Fx<N>) {
        if NORMALS {
            (w.dot(self.n), w.dot(self.ng))
        } else {
            let c = w.dot(self.n);
            (c, c)
        }
    }
}

/// glam's `Vec3::normalize_or` per lane: `v · (1 / |v|)` where that reciprocal is finite and
/// positive, else `fallback`.
#[inline(always)]
fn normalize_or<const N: usize>(v: Vx<N>, fallback: Vx<N>) -> Vx<N> {
    let rcp = 1.0 / v.dot(v).sqrt();
    Vx::select(
        rcp.is_finite() & rcp.gt(Fx::splat(0.0)),
        v.scale(rcp),
        fallback,
    )
}

/// The shading frames of `ShadingScene::surface` and `SurfaceScatter::new` per lane, from the
/// vertex normals `n` at barycentrics `(b1, b2)` and the unit geometric normal `ng`.
#[inline(always)]
fn shading_frame<const N: usize>(
    n: &[Vx<N>; 3],
    b1: Fx<N>,
    b2: Fx<N>,
    ng: Vx<N>,
) -> ShadingLanes<N> {
    // `ShadingScene::surface`: the interpolated normal, or `ng` where it cannot be normalised.
    let b0 = 1.0 - b1 - b2;
    let ns = n[0].scale(b0) + n[1].scale(b1) + n[2].scale(b2);
    let ns = normalize_or(ns, ng);
    let ns = Vx::select(ns.is_finite(), ns, ng);
    // `SurfaceScatter::new`: both normalised again; a shading normal that is zero, not finite
    // or perpendicular to the geometric one falls back to it.
    let ng = normalize_or(ng, Vx::ZERO);
    let n = normalize_or(ns, Vx::ZERO);
    let bad = !n.is_finite() | n.is_zero() | n.dot(ng).abs().lt(Fx::splat(1e-6));
    let n = Vx::select(bad, ng, n);
    // ... and the geometric normal of the side tests turns to the shading normal's side.
    let against = n.dot(ng).lt(Fx::splat(0.0));
    ShadingLanes {
        n,
        ng: Vx::select(against, -ng, ng),
    }
}

/// The light sample of next-event estimation per lane: `LightSet::choose` and the light's
/// `sample_li` (area lights in lanes, lights at infinity lane by lane).
#[derive(Clone, Copy)]
pub(super) struct LightLanes<const N: usize> {
    /// Lanes whose light sample exists (a point on an area light facing the receiver, or a
    /// direction of a light at infinity).
    pub ok: Mx<N>,
    /// Lanes whose sample of a light at infinity exists.
    pub infinite_ok: Mx<N>,
    /// The light chosen (index into `LightSet::lights`) and the probability of that choice.
    pub choice: [u32; N],
    pub pick: Fx<N>,
    /// Unit direction to the light, the radiance it sends, and the density per unit solid
    /// angle: the light's own (`LightSample::pdf_solid_angle`) and times the choice.
    pub wi: Vx<N>,
    pub radiance: Vx<N>,
    pub pdf_solid_angle: Fx<N>,
    pub pdf: Fx<N>,
    /// For area lights: the cosine at the light (`−wi · n`), the light's area.
    pub cos_light: Fx<N>,
    pub area: Fx<N>,
    /// The shadow ray: origin, direction, and whether it runs to infinity (else `t < 1 − 1e-4`).
    pub shadow_o: Vx<N>,
    pub shadow_d: Vx<N>,
}

/// Samples a light for each lane of `on` at the surface points `s` (shading normal `n`) with
/// numbers `u_choice` (the light) and `u_point` (the point or direction on it), as
/// `LightSet::choose` and `Light::sample_li` do, and builds the shadow rays as
/// `LightSample::shadow_ray` does. Lanes that are off compute garbage, masked by `ok`.
#[inline(always)]
pub(super) fn sample_lights<const N: usize>(
    on: Mx<N>,
    s: &SurfaceLanes<N>,
    n: Vx<N>,
    lights: &LightSet,
    u_choice: Fx<N>,
    u_point: [Fx<N>; 2],
) -> LightLanes<N> {
    let zero = Fx::<N>::splat(0.0);
    let (p, p_error, ng) = (s.p, s.p_error, s.ng);
    let mut area_ok = Mx::<N>::NONE;
    let mut infinite = Mx::<N>::NONE;
    let mut choice = [0u32; N];
    let mut lp = [Vx::<N>::ZERO; 3];
    let (mut ln, mut le) = (Vx::<N>::ZERO, Vx::<N>::ZERO);
    let (mut l_area, mut l_pick) = (zero, zero);
    let all_lights = lights.lights();
    let area_lights = lights.area_lights();
    for l in 0..N {
        // Every lane picks (a pure function of its number); lanes that are off are masked.
        // (Copied lane by lane: sixteen-column gathers of the light rows measured slower.)
        // The area lights are the first entries of `lights()`.
        if let Some((k, pick)) = lights.choose(u_choice.0[l]) {
            l_pick.0[l] = pick;
            choice[l] = k as u32;
            if let Some(light) = area_lights.get(k) {
                area_ok.set(l, true);
                for j in 0..3 {
                    lp[j].set(l, light.p[j]);
                }
                ln.set(l, light.n);
                le.set(l, light.radiance);
                l_area.0[l] = light.area;
            } else {
                infinite.set(l, true);
            }
        }
    }
    infinite = infinite & on;

    // `AreaLight::sample_li`: a point uniform by area (`uniform_triangle`).
    let [u_l1, u_l2] = u_point;
    let su = u_l1.sqrt();
    let (q, q_error) = barycentric_point_lanes(&lp, su * (1.0 - u_l2), su * u_l2);
    let to_light = q - p;
    let dist2 = to_light.dot(to_light);
    let mut wi = to_light.div_scalar(dist2.sqrt());
    let cos_l = -wi.dot(ln);
    let mut pdf_solid_angle = dist2 / (l_area * cos_l);
    // Lanes that chose a light at infinity: its own sampling, lane by lane (as rare as those
    // lights' share of the power).
    let mut infinite_ok = Mx::<N>::NONE;
    for l in infinite.bits() {
        let ctx_l = LightContext {
            p: p.get(l),
            p_error: p_error.get(l),
            n: n.get(l),
            ng: ng.get(l),
        };
        let u = Vec2::new(u_l1.0[l], u_l2.0[l]);
        if let Some(s) = all_lights[choice[l] as usize].sample_li(&ctx_l, u) {
            infinite_ok.set(l, true);
            wi.set(l, s.wi);
            le.set(l, s.radiance);
            pdf_solid_angle.0[l] = s.pdf_solid_angle;
        }
    }
    let pdf = pdf_solid_angle * l_pick;
    let ok = infinite_ok | (area_ok & dist2.gt(zero) & !cos_l.le(zero));
    // `LightSample::shadow_ray`: `spawn_ray_to` the point on an area light, `spawn_ray` along
    // the direction of a light at infinity.
    let shadow_o = offset_ray_origin_lanes(p, p_error, ng, Vx::select(infinite_ok, wi, q - p));
    let shadow_to = offset_ray_origin_lanes(q, q_error, ln, shadow_o - q);
    let shadow_d = Vx::select(infinite_ok, wi, shadow_to - shadow_o);
    LightLanes {
        ok,
        infinite_ok,
        choice,
        pick: l_pick,
        wi,
        radiance: le,
        pdf_solid_angle,
        pdf,
        cos_light: cos_l,
        area: l_area,
        shadow_o,
        shadow_d,
    }
}

/// Lanes where `v` is finite keep it; the others become zero (`bsdf::finite_or_zero`).
#[inline(always)]
fn finite_or_zero<const N: usize>(v: Vx<N>) -> Vx<N> {
    Vx::<N>::select(v.is_finite(), v, Vx::<N>::ZERO)
}

/// `SurfaceScatter::eval_cos_pdf` for a Lambertian surface of `albedo`: `f·|cos θi|` (times
/// Veach's adjoint correction in importance mode, `IMPORTANCE`) and the density per unit solid
/// angle of sampling `wi` given `wo`, from the cosines of `wo` (`so` against the shading normal,
/// `go` against the side tests' geometric normal) and of `wi` (`si`, `gi`).
#[inline(always)]
pub(super) fn lambertian_eval<const N: usize, const IMPORTANCE: bool>(
    albedo: Vx<N>,
    (so, go): (Fx<N>, Fx<N>),
    (si, gi): (Fx<N>, Fx<N>),
) -> (Vx<N>, Fx<N>) {
    let zero = Fx::<N>::splat(0.0);
    let same_side = (so * si).gt(zero);
    let f = finite_or_zero(Vx::<N>::select(
        same_side,
        albedo.scale(Fx::<N>::splat(FRAC_1_PI)),
        Vx::<N>::ZERO,
    ));
    let f_cos = f.scale(si.abs());
    // (Radiance mode multiplies by 1, which changes no bit: left out.)
    let f_cos = if IMPORTANCE {
        f_cos.scale(adjoint_correction((so, go), (si, gi)))
    } else {
        f_cos
    };
    let both_sides_ok = (go * so).gt(zero) & (gi * si).gt(zero);
    let f = Vx::<N>::select(both_sides_ok, finite_or_zero(f_cos), Vx::<N>::ZERO);
    (f, lambertian_pdf(so, si))
}

/// Veach's adjoint correction `|wo·ns| |wi·ng| / (|wo·ng| |wi·ns|)` from the cosines of `wo`
/// (`so` shading, `go` geometric) and `wi` (`si`, `gi`), zero where not finite
/// (`SurfaceScatter::adjoint_correction` in importance mode).
#[inline(always)]
pub(super) fn adjoint_correction<const N: usize>(
    (so, go): (Fx<N>, Fx<N>),
    (si, gi): (Fx<N>, Fx<N>),
) -> Fx<N> {
    let zero = Fx::<N>::splat(0.0);
    let den = go.abs() * si.abs();
    let c = (so.abs() * gi.abs()) / den;
    Fx::select(den.gt(zero) & c.is_finite(), c, zero)
}

/// `SurfaceScatter::pdf` for a Lambertian surface: the density of sampling the direction whose
/// shading cosine is `si` given the one whose cosine is `so` (`Bsdf::pdf`: zero where not finite
/// and positive).
#[inline(always)]
pub(super) fn lambertian_pdf<const N: usize>(so: Fx<N>, si: Fx<N>) -> Fx<N> {
    let zero = Fx::<N>::splat(0.0);
    let pdf = Fx::<N>::select((so * si).gt(zero), si.abs().max(zero) * FRAC_1_PI, zero);
    Fx::<N>::select(pdf.is_finite() & pdf.gt(zero), pdf, zero)
}

/// A cosine-weighted direction per lane, as `SurfaceScatter::sample` draws it for a Lambertian
/// surface.
#[derive(Clone, Copy)]
pub(super) struct DiffuseSample<const N: usize> {
    /// Lanes whose sample exists (every check of `Lambertian::sample`, `Bsdf::sample` and
    /// `SurfaceScatter::sample` passed).
    pub ok: Mx<N>,
    /// The world-space direction, its cosine in the local frame, the side tests' cosine.
    pub wi: Vx<N>,
    pub local_z: Fx<N>,
    pub gi: Fx<N>,
    /// Density per unit solid angle, the BSDF value, and the weight `f·|cos| / pdf`.
    pub pdf: Fx<N>,
    pub f: Vx<N>,
    pub weight: Vx<N>,
}

/// Draws the next direction of each lane with numbers `u`: cosine-weighted on the side of `wo`
/// (cosines `so`, `go`) in the shading frame (`Frame::from_normal`, `Lambertian::sample`,
/// `SurfaceScatter::sample`).
#[inline(always)]
pub(super) fn sample_lambertian<const N: usize, const NORMALS: bool>(
    frame: &ShadingLanes<N>,
    albedo: Vx<N>,
    (so, go): (Fx<N>, Fx<N>),
    u: [Fx<N>; 2],
) -> DiffuseSample<N> {
    let zero = Fx::<N>::splat(0.0);
    // A lane loop over the scalar frame: the compiler vectorises it (branch-free).
    let (mut fs, mut ft) = (Vx::<N>::ZERO, Vx::<N>::ZERO);
    for l in 0..N {
        let f = Frame::from_normal(frame.n.get(l));
        fs.set(l, f.s);
        ft.set(l, f.t);
    }
    let mut local = Vx::<N>::ZERO;
    for l in 0..N {
        local.set(l, cosine_hemisphere(Vec2::new(u[0].0[l], u[1].0[l])));
    }
    local.z = Fx::<N>::select(so.lt(zero), -local.z, local.z);
    let pdf = local.z.abs().max(zero) * FRAC_1_PI;
    let f = albedo.scale(Fx::<N>::splat(FRAC_1_PI));
    let dir = fs.scale(local.x) + ft.scale(local.y) + frame.n.scale(local.z);
    let gi = if NORMALS {
        dir.dot(frame.ng)
    } else {
        dir.dot(frame.n)
    };
    let weight = f.scale(local.z.abs()).div_scalar(pdf);
    let ok = so.abs().gt(zero)
        & pdf.is_finite()
        & local.is_finite()
        & f.is_finite()
        & (go * so).gt(zero)
        & (gi * local.z).gt(zero)
        & pdf.gt(zero)
        & dir.is_finite()
        & weight.is_finite();
    DiffuseSample {
        ok,
        wi: dir,
        local_z: local.z,
        gi,
        pdf,
        f,
        weight,
    }
}
