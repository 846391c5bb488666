//! The record of one eye path as the path tracer computed it, for a person to read
//! (`tandem render --debug-pixel X,Y --debug-sample N`).
//!
//! [`replay_path`](super::driver::replay_path) renders a single sample through the same wave
//! and kernels as a render (so its radiance is that sample's contribution to the film, bit for
//! bit) with a [`PathLog`] as its recorder. The wave's stages call the [`Recorder`] hooks only
//! where `R::ON` is true: in a render the recorder is [`NoLog`], whose hooks the compiler
//! removes with the `if R::ON` blocks around them, so the hot path is unchanged.
//!
//! Only the path tracer (`pt`) is recorded; light tracing and the bidirectional techniques
//! are not.

use std::fmt;

use glam::Vec3;

use crate::geometry::Ray;

/// The hooks the path tracer's stages call while they shade (only where `ON` is true).
pub trait Recorder {
    /// Whether the hooks are called at all: false removes them from the compiled wave.
    const ON: bool;
    /// A segment arrived: the ray traced and the throughput it carries.
    fn segment(&mut self, _ray: Ray, _throughput: Vec3) {}
    /// The segment escaped the scene.
    fn escaped(&mut self) {}
    /// A light at infinity seen by the escaped segment.
    fn environment(&mut self, _emitter: EmitterHit) {}
    /// The segment hit a surface.
    fn surface(&mut self, _surface: SurfaceLog) {}
    /// The surface hit emits towards the segment.
    fn emitter(&mut self, _emitter: EmitterHit) {}
    /// The light sample (next-event estimation) taken at the surface.
    fn light_sample(&mut self, _sample: LightSampleLog) {}
    /// The answer to the last light sample's shadow ray.
    fn shadow_answer(&mut self, _visible: bool) {}
    /// The BSDF sample that continues (or would continue) the path.
    fn scatter(&mut self, _scatter: ScatterLog) {}
    /// The path ends, for `reason`.
    fn end(&mut self, _reason: PathEnd) {}
    /// The path's radiance as it goes to the film.
    fn finish(&mut self, _radiance: Vec3) {}
}

/// The recorder of a render: records nothing, costs nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoLog;

impl Recorder for NoLog {
    const ON: bool = false;
}

/// Emission found by a BSDF-sampled segment (an emitting surface, or a light at infinity),
/// with its multiple-importance weight against light sampling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmitterHit {
    /// Emitted radiance along the segment.
    pub radiance: Vec3,
    /// Solid-angle density of the BSDF sample that produced the segment (0 for the camera ray).
    pub pdf_bsdf: f32,
    /// Solid-angle density light sampling gives the same direction (not used when unweighted).
    pub pdf_light: f32,
    /// The power-heuristic weight (1 for the camera ray and after a delta lobe).
    pub weight: f32,
    /// What it adds to the path's radiance: throughput × radiance × weight.
    pub contribution: Vec3,
}

/// A surface hit.
#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceLog {
    /// The triangle hit.
    pub prim: u32,
    /// The hit point.
    pub p: Vec3,
    /// Unit geometric normal (winding order).
    pub ng: Vec3,
    /// Unit shading normal (the BSDF frame's z).
    pub n: Vec3,
    /// Material index.
    pub material: u32,
    /// Material name.
    pub material_name: String,
    /// The BSDF's kind (`lambertian`, `mirror`, …).
    pub bsdf: &'static str,
    /// Which kernel shaded the vertex: the Lambertian lane kernel or the generic per-lane code.
    pub lane_kernel: bool,
}

/// The light sample of next-event estimation at a vertex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSampleLog {
    /// Unit direction towards the light.
    pub wi: Vec3,
    /// Radiance arriving from the light.
    pub radiance: Vec3,
    /// Solid-angle density of the light sample, the choice of the light included.
    pub pdf_light: f32,
    /// Solid-angle density BSDF sampling gives the same direction.
    pub pdf_bsdf: f32,
    /// `f(wo, wi) |cos θi|`.
    pub f_cos: Vec3,
    /// `|cos θi|` against the shading normal.
    pub cos: f32,
    /// The power-heuristic weight against BSDF sampling.
    pub weight: f32,
    /// What it adds if the shadow ray is unblocked: throughput × f cos × radiance × weight /
    /// pdf_light (zero when no shadow ray was cast).
    pub contribution: Vec3,
    /// Whether a shadow ray was cast (the light sample is usable and contributes).
    pub cast: bool,
    /// The shadow ray's answer, once known.
    pub visible: Option<bool>,
}

/// The BSDF sample at a vertex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScatterLog {
    /// Sampled unit direction (world space).
    pub wi: Vec3,
    /// BSDF value `f(wo, wi)` (for a delta lobe, with the delta factored out).
    pub f: Vec3,
    /// `|cos θi|` against the shading normal.
    pub cos: f32,
    /// Solid-angle density (for a delta lobe, the lobe's probability).
    pub pdf: f32,
    /// Whether a delta lobe was sampled.
    pub delta: bool,
    /// The sample's weight `f |cos| / pdf`.
    pub weight: Vec3,
    /// Russian roulette: the survival probability, when it played.
    pub roulette: Option<f32>,
    /// The throughput after this vertex (roulette's division included).
    pub throughput: Vec3,
}

/// Why a path ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathEnd {
    /// The last segment left the scene.
    Escaped,
    /// The last segment reached the maximum depth.
    MaxDepth,
    /// The BSDF gave no usable sample (or a zero weight).
    Absorbed,
    /// Russian roulette ended it.
    Roulette,
}

/// One vertex of the path: the segment that reached it and what happened there.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VertexLog {
    /// The segment traced to reach it.
    pub ray: Option<Ray>,
    /// The throughput the segment carries.
    pub throughput: Vec3,
    /// The surface hit (`None`: the segment escaped).
    pub surface: Option<SurfaceLog>,
    /// Emission found by the segment: the surface's, or each light at infinity's.
    pub emitted: Vec<EmitterHit>,
    /// The light sample taken there.
    pub light_sample: Option<LightSampleLog>,
    /// The BSDF sample taken there.
    pub scatter: Option<ScatterLog>,
}

/// The record of one sample's eye path (see the module documentation).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PathLog {
    /// Pixel index (row-major).
    pub pixel: u32,
    /// Sample index.
    pub sample: u32,
    /// The vertices in order, the camera ray's first.
    pub vertices: Vec<VertexLog>,
    /// Why the path ended.
    pub end: Option<PathEnd>,
    /// The radiance the path gave (its sum of contributions), as the film received it.
    pub radiance: Vec3,
    /// The sample's value on the film: `radiance` when finite, else NaN (the render keeps such
    /// a sample out of the image and counts it).
    pub film_value: Vec3,
}

impl PathLog {
    fn last(&mut self) -> &mut VertexLog {
        if self.vertices.is_empty() {
            self.vertices.push(VertexLog::default());
        }
        let n = self.vertices.len();
        &mut self.vertices[n - 1]
    }
}

impl Recorder for PathLog {
    const ON: bool = true;
    fn segment(&mut self, ray: Ray, throughput: Vec3) {
        self.vertices.push(VertexLog {
            ray: Some(ray),
            throughput,
            ..VertexLog::default()
        });
    }
    fn escaped(&mut self) {
        self.end = Some(PathEnd::Escaped);
    }
    fn environment(&mut self, emitter: EmitterHit) {
        self.last().emitted.push(emitter);
    }
    fn surface(&mut self, surface: SurfaceLog) {
        self.last().surface = Some(surface);
    }
    fn emitter(&mut self, emitter: EmitterHit) {
        self.last().emitted.push(emitter);
    }
    fn light_sample(&mut self, sample: LightSampleLog) {
        self.last().light_sample = Some(sample);
    }
    fn shadow_answer(&mut self, visible: bool) {
        // The answer belongs to the last vertex that cast a shadow ray.
        if let Some(ls) = self
            .vertices
            .iter_mut()
            .rev()
            .filter_map(|v| v.light_sample.as_mut())
            .find(|ls| ls.cast && ls.visible.is_none())
        {
            ls.visible = Some(visible);
        }
    }
    fn scatter(&mut self, scatter: ScatterLog) {
        self.last().scatter = Some(scatter);
    }
    fn end(&mut self, reason: PathEnd) {
        self.end = Some(reason);
    }
    fn finish(&mut self, radiance: Vec3) {
        self.radiance = radiance;
    }
}

/// The name of a BSDF's kind, as the log prints it.
pub fn bsdf_kind(b: &crate::bsdf::Bsdf) -> &'static str {
    use crate::bsdf::Bsdf;
    match b {
        Bsdf::Lambertian(_) => "lambertian",
        Bsdf::Mirror(_) => "mirror",
        Bsdf::Dielectric(_) => "dielectric",
        Bsdf::BlinnPhong(_) => "blinn-phong",
        Bsdf::RoughConductor(_) => "rough conductor (GGX)",
        Bsdf::RoughDielectric(_) => "rough dielectric (GGX)",
    }
}

struct V(Vec3);

impl fmt::Display for V {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({:.6e}, {:.6e}, {:.6e})", self.0.x, self.0.y, self.0.z)
    }
}

impl fmt::Display for PathLog {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.vertices.iter().enumerate() {
            let what = if i == 0 { "camera ray" } else { "segment" };
            writeln!(f, "vertex {i}")?;
            if let Some(r) = &v.ray {
                writeln!(
                    f,
                    "  {what}: origin {} direction {}",
                    V(Vec3::from(r.origin)),
                    V(Vec3::from(r.dir))
                )?;
            }
            writeln!(f, "  throughput in {}", V(v.throughput))?;
            match &v.surface {
                None => writeln!(f, "  escaped the scene")?,
                Some(s) => {
                    writeln!(f, "  hit triangle {} at {}", s.prim, V(s.p))?;
                    writeln!(
                        f,
                        "  geometric normal {} shading normal {}",
                        V(s.ng),
                        V(s.n)
                    )?;
                    writeln!(
                        f,
                        "  material {} \"{}\": {} ({})",
                        s.material,
                        s.material_name,
                        s.bsdf,
                        if s.lane_kernel {
                            "Lambertian lane kernel"
                        } else {
                            "generic per-lane code"
                        }
                    )?;
                }
            }
            for e in &v.emitted {
                let source = if v.surface.is_some() {
                    "emitter hit"
                } else {
                    "light at infinity"
                };
                writeln!(
                    f,
                    "  {source}: radiance {} pdf bsdf {:.6e} pdf light {:.6e} MIS weight {:.6} \
                     contribution {}",
                    V(e.radiance),
                    e.pdf_bsdf,
                    e.pdf_light,
                    e.weight,
                    V(e.contribution)
                )?;
            }
            if let Some(l) = &v.light_sample {
                writeln!(
                    f,
                    "  light sample: direction {} radiance {} pdf light {:.6e} pdf bsdf {:.6e}",
                    V(l.wi),
                    V(l.radiance),
                    l.pdf_light,
                    l.pdf_bsdf
                )?;
                let answer = match (l.cast, l.visible) {
                    (false, _) => "no shadow ray (contributes nothing)",
                    (true, Some(true)) => "visible",
                    (true, Some(false)) => "occluded",
                    (true, None) => "shadow ray unanswered",
                };
                writeln!(
                    f,
                    "    f·cos {} cos {:.6} MIS weight {:.6} contribution {}: {answer}",
                    V(l.f_cos),
                    l.cos,
                    l.weight,
                    V(l.contribution)
                )?;
            }
            if let Some(s) = &v.scatter {
                writeln!(
                    f,
                    "  BSDF sample: direction {} f {} cos {:.6} pdf {:.6e}{}",
                    V(s.wi),
                    V(s.f),
                    s.cos,
                    s.pdf,
                    if s.delta { " (delta lobe)" } else { "" }
                )?;
                let rr = s
                    .roulette
                    .map_or(String::new(), |q| format!(" roulette survival {q:.6}"));
                writeln!(
                    f,
                    "    weight {}{rr} throughput out {}",
                    V(s.weight),
                    V(s.throughput)
                )?;
            }
        }
        let end = match self.end {
            Some(PathEnd::Escaped) => "the path escaped",
            Some(PathEnd::MaxDepth) => "the path reached the maximum depth",
            Some(PathEnd::Absorbed) => "the BSDF gave no usable sample",
            Some(PathEnd::Roulette) => "Russian roulette ended the path",
            None => "the path did not end",
        };
        writeln!(f, "end: {end}")?;
        writeln!(f, "radiance {}", V(self.radiance))?;
        writeln!(
            f,
            "on the film {} (the sample's contribution to its pixel)",
            V(self.film_value)
        )?;
        if !self.film_value.is_finite() {
            writeln!(
                f,
                "the radiance is not finite: the render keeps this sample out of the image"
            )?;
        }
        Ok(())
    }
}
