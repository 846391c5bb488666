//! Cameras: where primary rays come from.

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use glam::{Vec2, Vec3};

use crate::lanes::{Fx, Vx};
use crate::sampling::concentric_disk;

use crate::geometry::Ray;

/// The camera model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// An ideal pinhole with the given vertical field of view in degrees.
    Pinhole {
        /// Vertical field of view, degrees.
        fov_y_degrees: f32,
    },
    /// A thin lens (depth of field): rays leave a disk of radius `lens_radius` around the
    /// camera position, perpendicular to the view direction, and those through one film point
    /// meet in the plane `focus_distance` in front of the lens, where the image is sharp.
    ThinLens {
        /// Vertical field of view, degrees.
        fov_y_degrees: f32,
        /// Radius of the lens, scene units (positive).
        lens_radius: f32,
        /// Distance from the lens to the plane in focus along the view direction, scene units
        /// (positive).
        focus_distance: f32,
    },
}

impl Projection {
    /// Vertical field of view, degrees.
    pub fn fov_y_degrees(&self) -> f32 {
        match *self {
            Projection::Pinhole { fov_y_degrees } | Projection::ThinLens { fov_y_degrees, .. } => {
                fov_y_degrees
            }
        }
    }
}

/// A camera placed in the scene, with an orthonormal frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position.
    pub position: Vec3,
    /// Unit viewing direction.
    pub forward: Vec3,
    /// Unit up vector, orthogonal to `forward`.
    pub up: Vec3,
    /// Unit right vector (`forward × up`), orthogonal to both.
    pub right: Vec3,
    /// The projection.
    pub projection: Projection,
}

impl Camera {
    /// A pinhole camera at `position` looking at `target` with `up` as the rough up direction.
    ///
    /// Returns `None` when the view direction is zero, not finite, or parallel to `up`.
    pub fn look_at(position: Vec3, target: Vec3, up: Vec3, fov_y_degrees: f32) -> Option<Camera> {
        let forward = (target - position).try_normalize()?;
        let right = forward.cross(up).try_normalize()?;
        let up = right.cross(forward);
        let fov_ok = fov_y_degrees > 0.0 && fov_y_degrees < 180.0;
        if !fov_ok || !position.is_finite() {
            return None;
        }
        Some(Camera {
            position,
            forward,
            up,
            right,
            projection: Projection::Pinhole { fov_y_degrees },
        })
    }

    /// This camera with a thin lens of radius `lens_radius` focused at `focus_distance` (both
    /// positive and finite; `None` otherwise). The field of view is kept.
    pub fn with_thin_lens(self, lens_radius: f32, focus_distance: f32) -> Option<Camera> {
        let ok = |v: f32| v > 0.0 && v.is_finite();
        if !ok(lens_radius) || !ok(focus_distance) {
            return None;
        }
        Some(Camera {
            projection: Projection::ThinLens {
                fov_y_degrees: self.projection.fov_y_degrees(),
                lens_radius,
                focus_distance,
            },
            ..self
        })
    }

    /// Whether the camera has a lens of non-zero size (depth of field).
    pub fn has_lens(&self) -> bool {
        matches!(self.projection, Projection::ThinLens { .. })
    }

    /// The vertical field of view of the automatic camera, degrees.
    pub const AUTO_FOV_Y_DEGREES: f32 = 40.0;

    /// The camera that frames the box `min..max` for an image of aspect `width / height`: it
    /// looks along −z at the box centre, with +y up, from outside the box, at the distance where
    /// the box's bounding sphere just fits the narrower of the vertical and horizontal fields of
    /// view ([`Camera::AUTO_FOV_Y_DEGREES`] vertically).
    ///
    /// ```
    /// use glam::Vec3;
    /// use tandem::scene::Camera;
    /// let cam = Camera::framing(Vec3::splat(-1.0), Vec3::splat(1.0), 1.0).unwrap();
    /// assert_eq!(cam.forward, Vec3::NEG_Z);
    /// assert!(cam.position.z > 1.0);
    /// ```
    ///
    /// Returns `None` when the box is not finite or is empty.
    pub fn framing(min: Vec3, max: Vec3, aspect: f32) -> Option<Camera> {
        if !(min.is_finite() && max.is_finite() && min.cmple(max).all()) {
            return None;
        }
        let centre = 0.5 * (min + max);
        let radius = (0.5 * (max - min).length()).max(f32::MIN_POSITIVE);
        let half_y = (0.5 * Self::AUTO_FOV_Y_DEGREES).to_radians();
        let half_x = (half_y.tan() * aspect.max(1e-3)).atan();
        let half = half_y.min(half_x);
        let distance = radius / half.sin();
        let position = centre + Vec3::new(0.0, 0.0, distance);
        Camera::look_at(position, centre, Vec3::Y, Self::AUTO_FOV_Y_DEGREES)
    }

    /// The primary ray through film position `(x, y)` in pixels (origin at the top-left corner)
    /// of an image `width × height`.
    #[inline]
    pub fn generate_ray(&self, x: f32, y: f32, width: u32, height: u32) -> Ray {
        self.film_rays(width, height).generate(x, y)
    }

    /// This camera prepared for many rays into an image `width × height` (the field-of-view
    /// tangent and the aspect ratio computed once).
    pub fn film_rays(&self, width: u32, height: u32) -> FilmRays {
        let (lens_radius, focus_distance) = match self.projection {
            Projection::Pinhole { .. } => (0.0, 1.0),
            Projection::ThinLens {
                lens_radius,
                focus_distance,
                ..
            } => (lens_radius, focus_distance),
        };
        FilmRays {
            camera: *self,
            tan_half: (0.5 * self.projection.fov_y_degrees().to_radians()).tan(),
            aspect: width as f32 / height as f32,
            width: width as f32,
            height: height as f32,
            lens_radius,
            focus_distance,
        }
    }
}

/// A [`Camera`] prepared for the primary rays of one image size ([`Camera::film_rays`]); its
/// rays are exactly those of [`Camera::generate_ray`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilmRays {
    camera: Camera,
    tan_half: f32,
    aspect: f32,
    width: f32,
    height: f32,
    /// Lens radius (0 for the pinhole).
    lens_radius: f32,
    /// Distance of the plane in focus (1 for the pinhole, where it does not matter).
    focus_distance: f32,
}

impl FilmRays {
    /// Whether rays leave a lens of non-zero size ([`FilmRays::generate_through_lens`]).
    #[inline]
    pub fn has_lens(&self) -> bool {
        self.lens_radius > 0.0
    }

    /// The primary ray through film position `(x, y)` in pixels (origin at the top-left corner)
    /// and the lens point chosen by `u_lens` (uniform by area on the lens; ignored by the
    /// pinhole, for which this is [`FilmRays::generate`], bit for bit).
    #[inline]
    pub fn generate_through_lens(&self, x: f32, y: f32, u_lens: Vec2) -> Ray {
        if !self.has_lens() {
            return self.generate(x, y);
        }
        let c = &self.camera;
        let sx = (2.0 * x / self.width - 1.0) * self.tan_half * self.aspect;
        let sy = (1.0 - 2.0 * y / self.height) * self.tan_half;
        // The point of the plane in focus that the film point images (the forward component of
        // the pinhole direction is 1).
        let focus = c.position + self.focus_distance * (c.forward + sx * c.right + sy * c.up);
        let d = self.lens_radius * concentric_disk(u_lens);
        let lens = c.position + d.x * c.right + d.y * c.up;
        Ray::new(lens, (focus - lens).normalize(), 0.0, f32::INFINITY)
    }

    /// The primary ray through film position `(x, y)` in pixels (origin at the top-left corner)
    /// and the centre of the lens: the pinhole's ray.
    #[inline]
    pub fn generate(&self, x: f32, y: f32) -> Ray {
        let c = &self.camera;
        let sx = (2.0 * x / self.width - 1.0) * self.tan_half * self.aspect;
        let sy = (1.0 - 2.0 * y / self.height) * self.tan_half;
        let dir = (c.forward + sx * c.right + sy * c.up).normalize();
        Ray::new(c.position, dir, 0.0, f32::INFINITY)
    }

    /// Where every primary ray starts.
    #[inline]
    pub fn origin(&self) -> Vec3 {
        self.camera.position
    }

    /// The directions of [`FilmRays::generate`] at `N` film positions at once: lane by lane
    /// the same floating-point operations, so the same bits. The rays start at
    /// [`FilmRays::origin`].
    #[inline(always)]
    pub fn directions<const N: usize>(&self, x: Fx<N>, y: Fx<N>) -> Vx<N> {
        let c = &self.camera;
        let sx = (2.0 * x / self.width - 1.0) * self.tan_half * self.aspect;
        let sy = (1.0 - 2.0 * y / self.height) * self.tan_half;
        let v = Vx::splat(c.forward) + Vx::splat(c.right).scale(sx) + Vx::splat(c.up).scale(sy);
        // glam's `normalize`: `v * (1 / sqrt(v·v))`.
        v.scale(1.0 / v.dot(v).sqrt())
    }
}

/// The camera seen from a scene point, for light paths connecting to it
/// ([`FilmRays::sample_incident`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraSample {
    /// Unit direction from the scene point towards the lens point.
    pub wi: Vec3,
    /// The lens point (the pinhole, or a point on the thin lens).
    pub lens: Vec3,
    /// Distance from the scene point to `lens`.
    pub distance: f32,
    /// Importance `W_e` of the ray leaving `lens` towards the scene point.
    pub importance: f32,
    /// Density of choosing `lens`, per unit solid angle at the scene point.
    pub pdf_solid_angle: f32,
    /// Density per unit solid angle with which the camera emits the ray from `lens` towards
    /// the scene point (the directional part of [`FilmRays::pdf_importance`]).
    pub pdf_direction: f32,
    /// Where on the film the ray from `lens` lands, in pixels (origin at the top-left corner).
    pub raster: Vec2,
}

/// The camera as an endpoint of light transport: its importance `W_e`, the densities with
/// which [`FilmRays::generate`] emits rays, and sampling the lens from a scene point.
///
/// Importance is normalised as pbrt-v4 normalises it: for the pinhole,
/// `W_e(ω) = 1 / (A cos⁴θ)` on the film and zero elsewhere, where `A` is the area of the image
/// rectangle at unit distance and `θ` the angle to the viewing direction, so that
/// `∫ W_e cos θ dω = 1` over the whole film. A light path therefore estimates the whole image:
/// the film divides splats by the number of light paths and multiplies by the pixel count
/// (`film`).
impl FilmRays {
    /// Area of the image rectangle at unit distance from the pinhole.
    #[inline]
    fn plane_area(&self) -> f32 {
        (2.0 * self.tan_half * self.aspect) * (2.0 * self.tan_half)
    }

    /// Area of the lens: `π r²`, or 1 for the pinhole (pbrt's convention for a delta position).
    #[inline]
    fn lens_area(&self) -> f32 {
        if self.has_lens() {
            std::f32::consts::PI * self.lens_radius * self.lens_radius
        } else {
            1.0
        }
    }

    /// Where a ray leaving lens point `lens` along direction `dir` meets the film, in pixels:
    /// the film point whose rays meet this one in the plane in focus; `None` behind the camera
    /// or outside the film. For the pinhole, [`FilmRays::raster`].
    #[inline]
    pub fn raster_from(&self, lens: Vec3, dir: Vec3) -> Option<Vec2> {
        if !self.has_lens() {
            return self.raster(dir);
        }
        let c = &self.camera;
        let cos = dir.dot(c.forward);
        if !(cos > 0.0) {
            return None;
        }
        let focus = lens + dir * (self.focus_distance / cos);
        self.raster(focus - c.position)
    }

    /// Where a ray leaving the pinhole (or the lens centre) along direction `dir` meets the
    /// film, in pixels; `None` behind the camera or outside the film. `dir` need not be unit.
    #[inline]
    pub fn raster(&self, dir: Vec3) -> Option<Vec2> {
        let c = &self.camera;
        let cos = dir.dot(c.forward);
        if !(cos > 0.0) {
            return None;
        }
        let q = dir / cos;
        let sx = q.dot(c.right) / (self.tan_half * self.aspect);
        let sy = q.dot(c.up) / self.tan_half;
        let x = 0.5 * (sx + 1.0) * self.width;
        let y = 0.5 * (1.0 - sy) * self.height;
        (x >= 0.0 && x < self.width && y >= 0.0 && y < self.height).then_some(Vec2::new(x, y))
    }

    /// Importance `W_e` of a ray leaving lens point `lens` along unit direction `dir` (zero off
    /// the film): `1 / (A · A_lens · cos⁴θ)`, with `A_lens = 1` for the pinhole.
    #[inline]
    pub fn importance(&self, lens: Vec3, dir: Vec3) -> f32 {
        if self.raster_from(lens, dir).is_none() {
            return 0.0;
        }
        // Written as `sample_incident` computes it (the directional density over
        // `A_lens cos θ`), so the two agree to the bit.
        let cos = dir.dot(self.camera.forward);
        let pdf_direction = 1.0 / (self.plane_area() * cos * cos * cos);
        pdf_direction / (self.lens_area() * cos)
    }

    /// The densities with which the camera emits a ray from lens point `lens` along unit
    /// direction `dir`: per unit area of the lens (`1 / A_lens`; 1 for the pinhole's single
    /// point, pbrt's convention for a delta position) and per unit solid angle (`1 / (A cos³θ)`
    /// on the film, zero elsewhere).
    #[inline]
    pub fn pdf_importance(&self, lens: Vec3, dir: Vec3) -> (f32, f32) {
        if self.raster_from(lens, dir).is_none() {
            return (0.0, 0.0);
        }
        let cos = dir.dot(self.camera.forward);
        (
            1.0 / self.lens_area(),
            1.0 / (self.plane_area() * cos * cos * cos),
        )
    }

    /// The directional density of [`FilmRays::pdf_importance`] for a ray known to land on the
    /// film (a ray [`FilmRays::generate_through_lens`] made): `1 / (A cos³θ)`.
    #[inline]
    pub fn pdf_direction_on_film(&self, dir: Vec3) -> f32 {
        let cos = dir.dot(self.camera.forward);
        1.0 / (self.plane_area() * cos * cos * cos)
    }

    /// A lens point seen from scene point `p`, chosen uniformly by area with `u_lens` (the
    /// pinhole has one point and ignores it), with the importance of the ray from it to `p` and
    /// where that ray lands on the film; `None` when `p` is behind the lens, off the film, or on
    /// the lens.
    #[inline]
    pub fn sample_incident(&self, p: Vec3, u_lens: Vec2) -> Option<CameraSample> {
        let c = &self.camera;
        let lens = if self.has_lens() {
            let d = self.lens_radius * concentric_disk(u_lens);
            c.position + d.x * c.right + d.y * c.up
        } else {
            c.position
        };
        let d = lens - p;
        let dist2 = d.length_squared();
        if !(dist2 > 0.0) || !dist2.is_finite() {
            return None;
        }
        let distance = dist2.sqrt();
        let wi = d / distance;
        let raster = self.raster_from(lens, -wi)?;
        let cos = (-wi).dot(c.forward);
        // `importance` and `pdf_importance` for a ray known to land on the film.
        let pdf_direction = 1.0 / (self.plane_area() * cos * cos * cos);
        Some(CameraSample {
            wi,
            lens,
            distance,
            importance: pdf_direction / (self.lens_area() * cos),
            pdf_direction,
            // The lens point has density 1 / A_lens per unit area (`pdf_importance`), which
            // per unit solid angle at `p` is dist² / (|cos| A_lens) (the lens faces along
            // `forward`).
            pdf_solid_angle: dist2 / (cos.abs() * self.lens_area()),
            raster,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cornell_camera() -> Camera {
        Camera::look_at(
            Vec3::new(278.0, 273.0, -800.0),
            Vec3::new(278.0, 273.0, 0.0),
            Vec3::new(0.3, 1.0, 0.1),
            39.3077,
        )
        .unwrap()
    }

    #[test]
    fn raster_positions_invert_the_primary_rays() {
        let film = cornell_camera().film_rays(300, 200);
        for i in 0..500 {
            let (x, y) = ((i * 37 % 300) as f32 + 0.37, (i * 11 % 200) as f32 + 0.81);
            let r = film.generate(x, y);
            let p = film.raster(r.d()).expect("a primary ray lands on the film");
            assert!(
                (p.x - x).abs() < 2e-3 && (p.y - y).abs() < 2e-3,
                "{x} {y} -> {p}"
            );
            let s = film
                .sample_incident(r.o() + 123.0 * r.d(), Vec2::new(0.3, 0.7))
                .unwrap();
            assert!((s.raster - p).length() < 2e-3);
            assert!((s.wi + r.d()).length() < 1e-5);
            assert!((s.distance - 123.0).abs() < 1e-2);
            assert_eq!(s.importance, film.importance(s.lens, -s.wi));
            assert_eq!(
                film.generate_through_lens(x, y, Vec2::new(0.9, 0.1)),
                r,
                "the pinhole ignores the lens sample"
            );
        }
        let o = cornell_camera().position;
        assert!(film.raster(-cornell_camera().forward).is_none(), "behind");
        assert!(film.raster(cornell_camera().right).is_none(), "beside");
        assert_eq!(film.importance(o, cornell_camera().right), 0.0);
    }

    fn thin_lens_camera() -> Camera {
        cornell_camera().with_thin_lens(25.0, 700.0).unwrap()
    }

    #[test]
    fn thin_lens_rays_meet_in_the_plane_in_focus() {
        let cam = thin_lens_camera();
        let pin = cornell_camera().film_rays(300, 200);
        let film = cam.film_rays(300, 200);
        assert!(film.has_lens() && !pin.has_lens());
        for i in 0..500 {
            let (x, y) = ((i * 37 % 300) as f32 + 0.37, (i * 11 % 200) as f32 + 0.81);
            let u = Vec2::new((i as f32 * 0.618).fract(), (i as f32 * 0.377).fract());
            let r = film.generate_through_lens(x, y, u);
            // The lens point lies on the lens disk, in the plane through the position.
            let off = r.o() - cam.position;
            assert!(off.dot(cam.forward).abs() < 1e-3 && off.length() <= 25.0 + 1e-3);
            // Every lens point's ray through (x, y) meets the pinhole's in the plane in focus.
            let p = pin.generate(x, y);
            let t_pin = 700.0 / p.d().dot(cam.forward);
            let t = 700.0 / r.d().dot(cam.forward);
            assert!((r.at(t) - p.at(t_pin)).length() < 0.05, "{x} {y}");
            // The film position comes back from the ray, and from a point on it.
            let q = film.raster_from(r.o(), r.d()).unwrap();
            assert!((q - Vec2::new(x, y)).length() < 2e-3, "{x} {y} -> {q}");
            let s = film.sample_incident(r.at(321.0), u).unwrap();
            assert!((s.lens - r.o()).length() < 1e-3);
            assert!((s.raster - q).length() < 2e-3, "{q} vs {}", s.raster);
            assert_eq!(s.importance, film.importance(s.lens, -s.wi));
        }
    }

    #[test]
    fn thin_lens_importance_integrates_to_one_over_lens_and_film() {
        // Lens points uniform on the disk (density 1 / A_lens) and directions uniform in a cone
        // containing the film: E[W_e cos θ / (p_A p_σ)] = ∫∫ W_e cos θ dω dA = 1.
        let cam = thin_lens_camera();
        let film = cam.film_rays(320, 180);
        let cos_max = 0.8f64;
        let frame = crate::sampling::Frame::from_normal(cam.forward);
        let lens_area = std::f64::consts::PI * 25.0 * 25.0;
        let n = 400_000;
        let (mut we, mut pdf_pos) = (0.0f64, 0.0f64);
        for i in 0..n {
            let u1 = (i as f64 + 0.5) / n as f64;
            let u2 = (i as f64 * 0.618_033_988_75).fract();
            let d = concentric_disk(Vec2::new(
                (i as f64 * 0.754_877_666).fract() as f32,
                (i as f64 * 0.569_840_290).fract() as f32,
            )) * 25.0;
            let lens = cam.position + d.x * cam.right + d.y * cam.up;
            let z = 1.0 - u1 * (1.0 - cos_max);
            let r = (1.0 - z * z).sqrt();
            let phi = 2.0 * std::f64::consts::PI * u2;
            let local = Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32);
            let dir = frame.to_world(local).normalize();
            let inv_pdf = 2.0 * std::f64::consts::PI * (1.0 - cos_max) * lens_area;
            we += film.importance(lens, dir) as f64 * dir.dot(cam.forward) as f64 * inv_pdf;
            pdf_pos += film.pdf_importance(lens, dir).0 as f64;
        }
        let we = we / n as f64;
        assert!((we - 1.0).abs() < 1e-2, "∫∫ W_e cos dω dA = {we}");
        // The positional density is 1 / A_lens where the ray reaches the film.
        assert!(pdf_pos > 0.0);
    }

    #[test]
    fn importance_integrates_to_one_over_the_film() {
        // Directions uniform in a cone around the view direction that contains the film;
        // E[W_e cos θ / pdf] = ∫ W_e cos θ dω = 1, and the directional density integrates to
        // one as well.
        let cam = cornell_camera();
        let film = cam.film_rays(320, 180);
        let cos_max = 0.8f64; // 36.9°: beyond the corners (the diagonal half-angle is ~30°)
        let frame = crate::sampling::Frame::from_normal(cam.forward);
        let n = 400_000;
        let (mut we, mut pdf) = (0.0f64, 0.0f64);
        for i in 0..n {
            let u1 = (i as f64 + 0.5) / n as f64;
            let u2 = (i as f64 * 0.618_033_988_75).fract();
            let z = 1.0 - u1 * (1.0 - cos_max);
            let r = (1.0 - z * z).sqrt();
            let phi = 2.0 * std::f64::consts::PI * u2;
            let local = Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32);
            let dir = frame.to_world(local).normalize();
            let inv_pdf = 2.0 * std::f64::consts::PI * (1.0 - cos_max);
            let o = cam.position;
            we += film.importance(o, dir) as f64 * dir.dot(cam.forward) as f64 * inv_pdf;
            pdf += film.pdf_importance(o, dir).1 as f64 * inv_pdf;
        }
        let (we, pdf) = (we / n as f64, pdf / n as f64);
        assert!((we - 1.0).abs() < 5e-3, "∫ W_e cos dω = {we}");
        assert!((pdf - 1.0).abs() < 5e-3, "∫ pdf dω = {pdf}");
    }

    #[test]
    fn lane_directions_are_the_rays_directions() {
        let cam = Camera::look_at(
            Vec3::new(278.0, 273.0, -800.0),
            Vec3::new(278.0, 273.0, 0.0),
            Vec3::Y,
            39.3077,
        )
        .unwrap();
        let film = cam.film_rays(300, 200);
        let x = Fx::<16>::from_fn(|i| i as f32 * 18.7 + 0.013);
        let y = Fx::<16>::from_fn(|i| 199.99 - i as f32 * 12.3);
        let d = film.directions(x, y);
        for i in 0..16 {
            let r = film.generate(x.0[i], y.0[i]);
            assert_eq!(r.o(), film.origin());
            assert_eq!(r.d().to_array(), d.get(i).to_array(), "lane {i}");
        }
    }
}
