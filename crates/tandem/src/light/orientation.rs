//! The frame of a light at infinity: its `y` axis along the scene's `up`, turned about it by a
//! rotation. Environment maps and the sun and sky share it, so both read `up` and azimuths the
//! same way: with `up = +y` and no rotation the frame is the world's, azimuth 0 looks along `−z`
//! and azimuth 90° along `+x`.

use glam::{Mat3, Vec3};

use crate::sampling::Frame;

/// World ↔ the light's own frame (orthonormal).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkyFrame {
    to_local: Mat3,
    to_world: Mat3,
}

impl SkyFrame {
    /// The frame whose `y` is `up` (any length but zero), turned by `rotation_degrees` about it;
    /// `None` for a zero or non-finite `up` or rotation.
    pub fn new(up: Vec3, rotation_degrees: f32) -> Option<SkyFrame> {
        let up = up.try_normalize()?;
        if !rotation_degrees.is_finite() {
            return None;
        }
        // y = up, x and z completing it (the identity for up = +y), then turned about up.
        let f = Frame::from_normal(up);
        let base = Mat3::from_cols(f.s, f.n, -f.t);
        let to_world = base * Mat3::from_rotation_y(rotation_degrees.to_radians());
        Some(SkyFrame {
            to_local: to_world.transpose(),
            to_world,
        })
    }

    /// A world direction in the light's frame.
    #[inline]
    pub fn local(&self, dir: Vec3) -> Vec3 {
        self.to_local * dir
    }

    /// A direction of the light's frame in the world.
    #[inline]
    pub fn world(&self, local: Vec3) -> Vec3 {
        self.to_world * local
    }

    /// The unit direction at polar angle `theta` from `up` and azimuth `phi` (radians; 0 along
    /// local `−z`, π/2 along local `+x`), with `sin θ`: the latitude–longitude parametrisation of
    /// maps and of the sky's grid.
    #[inline]
    pub fn polar(&self, theta: f32, phi: f32) -> (Vec3, f32) {
        let (sin_t, cos_t) = theta.sin_cos();
        let (sin_p, cos_p) = phi.sin_cos();
        let local = Vec3::new(sin_t * sin_p, cos_t, -sin_t * cos_p);
        (self.world(local).normalize(), sin_t)
    }

    /// The unit direction of elevation `elevation` and azimuth `azimuth` (radians) in this
    /// frame: azimuth 0 along local `−z`, π/2 along local `+x`.
    pub fn direction(&self, elevation: f32, azimuth: f32) -> Vec3 {
        let (se, ce) = elevation.sin_cos();
        let (sa, ca) = azimuth.sin_cos();
        self.world(Vec3::new(sa * ce, se, -ca * ce)).normalize()
    }
}
