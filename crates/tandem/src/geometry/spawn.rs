//! Spawning rays from surfaces without self-intersection (after pbrt-v4's `OffsetRayOrigin`).
//!
//! A hit point computed from barycentrics carries a rounding error bounded per axis by
//! [`barycentric_point_error`]. Offsetting the origin along the geometric normal by that bound
//! (projected onto the normal) puts it strictly on the chosen side of the triangle's plane, and
//! rounding away from the surface keeps it there.

use glam::Vec3;

use super::Ray;
use crate::lanes::{Fx, Vx};

/// `γ(n) = n ε / (1 − n ε)`, the bound on relative error after `n` rounded operations.
#[inline]
pub const fn gamma(n: i32) -> f32 {
    let e = f32::EPSILON * 0.5;
    (n as f32 * e) / (1.0 - n as f32 * e)
}

/// The point `b0 p0 + b1 p1 + b2 p2` and its absolute error bound per axis.
#[inline]
pub fn barycentric_point(p: &[Vec3; 3], b1: f32, b2: f32) -> (Vec3, Vec3) {
    let b0 = 1.0 - b1 - b2;
    let point = b0 * p[0] + b1 * p[1] + b2 * p[2];
    let error = barycentric_point_error(p, b0, b1, b2);
    (point, error)
}

/// Error bound of a barycentric interpolation of the triangle `p`.
#[inline]
pub fn barycentric_point_error(p: &[Vec3; 3], b0: f32, b1: f32, b2: f32) -> Vec3 {
    ((b0 * p[0]).abs() + (b1 * p[1]).abs() + (b2 * p[2]).abs()) * gamma(7)
}

#[inline]
fn next_float_up(v: f32) -> f32 {
    if v.is_infinite() && v > 0.0 {
        return v;
    }
    let v = if v == -0.0 { 0.0 } else { v };
    let bits = v.to_bits();
    let bits = if v >= 0.0 { bits + 1 } else { bits - 1 };
    f32::from_bits(bits)
}

#[inline]
fn next_float_down(v: f32) -> f32 {
    if v.is_infinite() && v < 0.0 {
        return v;
    }
    let v = if v == 0.0 { -0.0 } else { v };
    let bits = v.to_bits();
    let bits = if v > 0.0 { bits - 1 } else { bits + 1 };
    f32::from_bits(bits)
}

/// Moves `p` (with error bound `p_error`) off the surface with geometric normal `n` to the side
/// that `w` points to.
#[inline(always)]
pub fn offset_ray_origin(p: Vec3, p_error: Vec3, n: Vec3, w: Vec3) -> Vec3 {
    let d = n.abs().dot(p_error);
    let mut offset = d * n;
    if w.dot(n) < 0.0 {
        offset = -offset;
    }
    let mut po = p + offset;
    for i in 0..3 {
        if offset[i] > 0.0 {
            po[i] = next_float_up(po[i]);
        } else if offset[i] < 0.0 {
            po[i] = next_float_down(po[i]);
        }
    }
    po
}

/// A ray leaving the surface point `p` along `dir`, unbounded.
#[inline]
pub fn spawn_ray(p: Vec3, p_error: Vec3, n: Vec3, dir: Vec3) -> Ray {
    let o = offset_ray_origin(p, p_error, n, dir);
    Ray::new(o, dir, 0.0, f32::INFINITY)
}

/// A shadow ray from the surface point `p` to the surface point `q`, stopping just short of `q`.
///
/// `dir` is `q' - p'` between the offset points, so `t` runs from 0 to 1; `tmax = 1 − ε` keeps the
/// far surface itself out of the query.
#[inline]
pub fn spawn_ray_to(p: Vec3, p_error: Vec3, n: Vec3, q: Vec3, q_error: Vec3, nq: Vec3) -> Ray {
    let o = offset_ray_origin(p, p_error, n, q - p);
    let target = offset_ray_origin(q, q_error, nq, o - q);
    Ray::new(o, target - o, 0.0, 1.0 - 1e-4)
}

/// [`barycentric_point`] for `N` points at once: lane by lane the same operations in the same
/// order, so the same bits (written out: a lane loop over the scalar function does not
/// vectorise).
#[inline(always)]
pub fn barycentric_point_lanes<const N: usize>(
    p: &[Vx<N>; 3],
    b1: Fx<N>,
    b2: Fx<N>,
) -> (Vx<N>, Vx<N>) {
    let b0 = 1.0 - b1 - b2;
    let (a, b, c) = (p[0].scale(b0), p[1].scale(b1), p[2].scale(b2));
    let point = a + b + c;
    let error = (a.abs() + b.abs() + c.abs()).scale(Fx::<N>::splat(gamma(7)));
    (point, error)
}

/// [`offset_ray_origin`] for `N` points at once (the same bits lane by lane).
#[inline(always)]
pub fn offset_ray_origin_lanes<const N: usize>(
    p: Vx<N>,
    p_error: Vx<N>,
    n: Vx<N>,
    w: Vx<N>,
) -> Vx<N> {
    let d = n.abs().dot(p_error);
    let offset = n.scale(d);
    let offset = Vx::<N>::select(w.dot(n).lt(Fx::<N>::splat(0.0)), -offset, offset);
    let po = p + offset;
    let zero = Fx::<N>::splat(0.0);
    Vx {
        x: po.x.step(offset.x.gt(zero), offset.x.lt(zero)),
        y: po.y.step(offset.y.gt(zero), offset.y.lt(zero)),
        z: po.z.step(offset.z.gt(zero), offset.z.lt(zero)),
    }
}
