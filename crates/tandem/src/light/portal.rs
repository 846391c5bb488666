//! Portals: parallelograms in the openings through which light from infinity enters an
//! interior (Bitterli et al. 2015, "Portal-Masked Environment Map Sampling", and the seed's
//! "Now You're Lighting With Portals"). A receiver on the inner side of a portal samples a
//! light at infinity through it: a point uniform on the portal's area, the direction towards it,
//! the density per unit solid angle `P_σ = P_A ‖v‖³ / |v·n|` with `P_A = 1 / area`. Portals are
//! not geometry: the shadow ray goes through the opening to infinity and the scene decides what
//! blocks it.
//!
//! Portals change the noise, never the image: light sampling through them is one strategy,
//! weighed by MIS against BSDF sampling, which still finds light that enters anywhere else (a
//! direction that passes through no portal has light-sampling density zero there, so its
//! escaped ray takes the whole weight). A receiver on the outer side of every portal samples the
//! light as it would without them.
//!
//! What goes through the portals depends on the light: a uniform dome entirely; an environment
//! map half (the other half by its own density, which finds a bright sun in the map); the sun
//! and sky splits as it does without portals, the sun by its own disk, the sky's share through
//! the portals.

use glam::{Vec2, Vec3};

use super::{EmittedRay, Light, LightContext, LightPoint, LightSample};

/// A parallelogram opening: the corner `p0`, its edges `e1`, `e2` from it, and the unit normal
/// `n = e1 × e2 / |e1 × e2|`, which points into the interior.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Portal {
    /// A corner.
    pub p0: Vec3,
    /// The edge from `p0` to the next corner.
    pub e1: Vec3,
    /// The edge from `p0` to the last corner.
    pub e2: Vec3,
    /// Unit normal, towards the interior.
    pub n: Vec3,
    /// Area.
    pub area: f32,
}

impl Portal {
    /// The portal of corners `c` in order (a planar parallelogram: `c[2] = c[1] + c[3] − c[0]`
    /// within a thousandth of its size), its normal by the right-hand rule on that order. An
    /// error says what is wrong.
    pub fn new(c: [Vec3; 4]) -> Result<Portal, String> {
        if !c.iter().all(|p| p.is_finite()) {
            return Err("corners must be finite".into());
        }
        let (e1, e2) = (c[1] - c[0], c[3] - c[0]);
        let cross = e1.cross(e2);
        let area = cross.length();
        let size = e1.length().max(e2.length());
        if !(area > 1e-12 * size * size) || !(area > 0.0) || !area.is_finite() {
            return Err("the corners span no area (a portal needs a parallelogram)".into());
        }
        let off = (c[2] - (c[1] + c[3] - c[0])).length();
        if off > 1e-3 * size {
            return Err(format!(
                "the corners are not a planar parallelogram in order (the third corner is {off} \
                 from c1 + c3 − c0)"
            ));
        }
        Ok(Portal {
            p0: c[0],
            e1,
            e2,
            n: cross / area,
            area,
        })
    }

    /// Whether `p` lies on the inner side (strictly).
    #[inline]
    pub fn faces(&self, p: Vec3) -> bool {
        (p - self.p0).dot(self.n) > 0.0
    }

    /// Where the ray from `o` along `d` crosses the portal, if it does: the distance along `d`.
    #[inline]
    fn crossing(&self, o: Vec3, d: Vec3) -> Option<f32> {
        let denom = d.dot(self.n);
        if denom == 0.0 || !denom.is_finite() {
            return None;
        }
        let t = (self.p0 - o).dot(self.n) / denom;
        if !(t > 0.0 && t.is_finite()) {
            return None;
        }
        let q = o + t * d - self.p0;
        // Coordinates of q in (e1, e2), through the dual basis.
        let (e11, e12, e22) = (
            self.e1.dot(self.e1),
            self.e1.dot(self.e2),
            self.e2.dot(self.e2),
        );
        let det = e11 * e22 - e12 * e12;
        let (q1, q2) = (q.dot(self.e1), q.dot(self.e2));
        let a = (q1 * e22 - q2 * e12) / det;
        let b = (q2 * e11 - q1 * e12) / det;
        ((0.0..=1.0).contains(&a) && (0.0..=1.0).contains(&b)).then_some(t)
    }

    /// Density per unit solid angle at `o` of the direction `d` (unit) through a point uniform
    /// on the portal; zero where `d` misses it.
    #[inline]
    fn pdf(&self, o: Vec3, d: Vec3) -> f32 {
        let Some(t) = self.crossing(o, d) else {
            return 0.0;
        };
        let cos = d.dot(self.n).abs();
        let pdf = t * t / (self.area * cos);
        if pdf.is_finite() {
            pdf
        } else {
            0.0
        }
    }
}

/// The portals of a scene.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Portals {
    portals: Vec<Portal>,
}

impl Portals {
    /// The set of `portals`.
    pub fn new(portals: Vec<Portal>) -> Portals {
        Portals { portals }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.portals.is_empty()
    }

    /// Every portal.
    pub fn all(&self) -> &[Portal] {
        &self.portals
    }

    /// The total area of the portals `p` faces (zero: it is outside them all).
    #[inline]
    fn facing_area(&self, p: Vec3) -> f32 {
        self.portals
            .iter()
            .filter(|q| q.faces(p))
            .map(|q| q.area)
            .sum()
    }

    /// A direction from `p` through a point uniform on the portals it faces (each chosen by its
    /// area), from `u`, with its density; `None` outside every portal.
    #[inline]
    pub fn sample(&self, p: Vec3, u: Vec2) -> Option<(Vec3, f32)> {
        let total = self.facing_area(p);
        if !(total > 0.0) {
            return None;
        }
        let mut pick = u.x * total;
        let mut chosen = None;
        let mut remap = 0.0;
        for q in self.portals.iter().filter(|q| q.faces(p)) {
            chosen = Some(q);
            if pick < q.area {
                remap = (pick / q.area).clamp(0.0, 1.0);
                break;
            }
            pick -= q.area;
            remap = 1.0;
        }
        let q = chosen?;
        let y = q.p0 + remap * q.e1 + u.y * q.e2;
        let d = (y - p).try_normalize()?;
        let pdf = self.pdf(p, d);
        (pdf > 0.0).then_some((d, pdf))
    }

    /// Density per unit solid angle with which [`Portals::sample`] gives `d` at `p`.
    #[inline]
    pub fn pdf(&self, p: Vec3, d: Vec3) -> f32 {
        let total = self.facing_area(p);
        if !(total > 0.0) {
            return 0.0;
        }
        self.portals
            .iter()
            .filter(|q| q.faces(p))
            .map(|q| (q.area / total) * q.pdf(p, d))
            .sum()
    }

    /// Whether `p` faces any portal.
    #[inline]
    pub fn inside(&self, p: Vec3) -> bool {
        self.portals.iter().any(|q| q.faces(p))
    }
}

/// A light at infinity sampled through portals (see the module documentation).
#[derive(Clone, Debug)]
pub struct PortalLight {
    /// The light itself.
    pub light: Light,
    /// Its portals.
    pub portals: Portals,
}

impl PortalLight {
    /// The light's own strategy and its share of the samples at a receiver inside: `(q, own)`,
    /// `own(d)` its density there.
    #[inline]
    fn own_share(&self, ctx: &LightContext) -> f32 {
        match &self.light {
            Light::Uniform(_) => 0.0,
            Light::Map(_) => 0.5,
            Light::Sky(s) => s.sun_share(Some(ctx)),
            Light::Area(_) | Light::Portal(_) => 1.0,
        }
    }

    /// The light's own density of `d` for the share it keeps: for the sun and sky the sun's
    /// alone (the sky's share goes through the portals), for the others their whole density.
    #[inline]
    fn own_pdf(&self, ctx: &LightContext, d: Vec3) -> f32 {
        match &self.light {
            Light::Sky(s) => s.pdf_sun(d),
            l => l.pdf_along(Some(ctx), d),
        }
    }

    /// Density per unit solid angle with which [`PortalLight::sample_li`] chooses `d` at the
    /// receiver of `from` (the light's own without a receiver or outside the portals).
    #[inline]
    pub fn pdf_li(&self, from: Option<&LightContext>, d: Vec3) -> f32 {
        match from {
            Some(ctx) if self.portals.inside(ctx.p) => self.pdf_inside(ctx, self.own_share(ctx), d),
            _ => self.light.pdf_along(from, d),
        }
    }

    /// [`PortalLight::pdf_li`] at a receiver inside, the light's own share `q` known.
    #[inline]
    fn pdf_inside(&self, ctx: &LightContext, q: f32, d: Vec3) -> f32 {
        let own = if q > 0.0 {
            q * self.own_pdf(ctx, d)
        } else {
            0.0
        };
        own + (1.0 - q) * self.portals.pdf(ctx.p, d)
    }

    /// Radiance arriving looking along `d`.
    #[inline]
    pub fn radiance_along(&self, d: Vec3) -> Vec3 {
        self.light.radiance_along(d)
    }

    /// A direction towards the light through the portals the receiver faces, or by the light's
    /// own density for its share (see the module documentation).
    #[inline]
    pub fn sample_li(&self, ctx: &LightContext, u: Vec2) -> Option<LightSample> {
        if !self.portals.inside(ctx.p) {
            return self.light.sample_li(ctx, u);
        }
        let q = self.own_share(ctx);
        let wi = if u.x < q {
            let u = Vec2::new(u.x / q, u.y);
            match &self.light {
                Light::Sky(s) => s.sample_sun(u)?,
                l => l.sample_li(ctx, u)?.wi,
            }
        } else {
            let ux = ((u.x - q) / (1.0 - q)).clamp(0.0, 1.0 - f32::EPSILON / 2.0);
            self.portals.sample(ctx.p, Vec2::new(ux, u.y))?.0
        };
        let pdf = self.pdf_inside(ctx, q, wi);
        let radiance = self.radiance_along(wi);
        (pdf > 0.0 && pdf.is_finite() && radiance != Vec3::ZERO).then_some(LightSample {
            wi,
            radiance,
            pdf_solid_angle: pdf,
            point: LightPoint::Infinite,
        })
    }

    /// An emitted ray: the light's own (light paths are not sampled through portals).
    #[inline]
    pub fn sample_le(&self, u_pos: Vec2, u_dir: Vec2) -> Option<EmittedRay> {
        self.light.sample_le(u_pos, u_dir)
    }
}
