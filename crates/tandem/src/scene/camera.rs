//! Cameras: where primary rays come from.

use glam::Vec3;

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

#[cfg(test)]
mod tests {
    use super::*;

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
