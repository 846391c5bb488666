//! Cameras: where primary rays come from.

// `!(x > 0.0)` is meant: it is also true for NaN, which must take the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use glam::{Vec2, Vec3};

use crate::lanes::{Fx, Vx};

use crate::geometry::Ray;

/// The camera model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// An ideal pinhole with the given vertical field of view in degrees.
    Pinhole {
        /// Vertical field of view, degrees.
        fov_y_degrees: f32,
    },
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
        let Projection::Pinhole { fov_y_degrees } = self.projection;
        FilmRays {
            camera: *self,
            tan_half: (0.5 * fov_y_degrees.to_radians()).tan(),
            aspect: width as f32 / height as f32,
            width: width as f32,
            height: height as f32,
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
}

impl FilmRays {
    /// The primary ray through film position `(x, y)` in pixels (origin at the top-left corner).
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
    /// The lens point (the pinhole).
    pub lens: Vec3,
    /// Distance from the scene point to `lens`.
    pub distance: f32,
    /// Importance `W_e` of the ray leaving `lens` towards the scene point.
    pub importance: f32,
    /// Density of choosing `lens`, per unit solid angle at the scene point.
    pub pdf_solid_angle: f32,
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

    /// Where a ray leaving the pinhole along unit direction `dir` meets the film, in pixels;
    /// `None` behind the camera or outside the film.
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

    /// Importance `W_e` of a ray leaving the pinhole along unit direction `dir` (zero off the
    /// film).
    #[inline]
    pub fn importance(&self, dir: Vec3) -> f32 {
        if self.raster(dir).is_none() {
            return 0.0;
        }
        let cos = dir.dot(self.camera.forward);
        let cos2 = cos * cos;
        1.0 / (self.plane_area() * cos2 * cos2)
    }

    /// The densities with which the camera emits a ray along unit direction `dir`: per unit
    /// area of the lens (1 for the pinhole's single point, pbrt's convention for a delta
    /// position) and per unit solid angle (`1 / (A cos³θ)` on the film, zero elsewhere).
    #[inline]
    pub fn pdf_importance(&self, dir: Vec3) -> (f32, f32) {
        if self.raster(dir).is_none() {
            return (0.0, 0.0);
        }
        let cos = dir.dot(self.camera.forward);
        (1.0, 1.0 / (self.plane_area() * cos * cos * cos))
    }

    /// The lens point seen from scene point `p`, with the importance of the ray from it to `p`
    /// and where that ray lands on the film; `None` when `p` is behind the camera, off the
    /// film, or at the pinhole. (The pinhole has one lens point, so nothing is drawn.)
    #[inline]
    pub fn sample_incident(&self, p: Vec3) -> Option<CameraSample> {
        let lens = self.camera.position;
        let d = lens - p;
        let dist2 = d.length_squared();
        if !(dist2 > 0.0) || !dist2.is_finite() {
            return None;
        }
        let distance = dist2.sqrt();
        let wi = d / distance;
        let raster = self.raster(-wi)?;
        let cos = (-wi).dot(self.camera.forward);
        Some(CameraSample {
            wi,
            lens,
            distance,
            importance: self.importance(-wi),
            // The single lens point has density 1 per unit area (`pdf_importance`), which per
            // unit solid angle at `p` is dist² / |cos| (the lens faces along `forward`).
            pdf_solid_angle: dist2 / cos.abs(),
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
            let s = film.sample_incident(r.o() + 123.0 * r.d()).unwrap();
            assert!((s.raster - p).length() < 2e-3);
            assert!((s.wi + r.d()).length() < 1e-5);
            assert!((s.distance - 123.0).abs() < 1e-2);
            assert_eq!(s.importance, film.importance(-s.wi));
        }
        assert!(film.raster(-cornell_camera().forward).is_none(), "behind");
        assert!(film.raster(cornell_camera().right).is_none(), "beside");
        assert_eq!(film.importance(cornell_camera().right), 0.0);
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
            we += film.importance(dir) as f64 * dir.dot(cam.forward) as f64 * inv_pdf;
            pdf += film.pdf_importance(dir).1 as f64 * inv_pdf;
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
