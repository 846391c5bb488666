//! Triangles and the watertight ray/triangle test of Woop, Benthin and Wald (JCGT 2013).

use glam::Vec3;

use super::spawn::gamma;
use super::Ray;

/// A triangle by its three vertices, world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// The vertices in winding order; the geometric normal is `(p1 - p0) × (p2 - p0)`.
    pub p: [Vec3; 3],
}

/// Where a ray met a triangle: parameter `t` and barycentric weights of vertices 1 and 2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    /// Ray parameter.
    pub t: f32,
    /// Weight of vertex 1.
    pub u: f32,
    /// Weight of vertex 2.
    pub v: f32,
}

impl Triangle {
    /// A triangle from its vertices.
    pub fn new(p0: Vec3, p1: Vec3, p2: Vec3) -> Self {
        Triangle { p: [p0, p1, p2] }
    }

    /// Unnormalised geometric normal, length twice the area.
    #[inline]
    pub fn normal_unnormalised(&self) -> Vec3 {
        (self.p[1] - self.p[0]).cross(self.p[2] - self.p[0])
    }

    /// Surface area.
    #[inline]
    pub fn area(&self) -> f32 {
        0.5 * self.normal_unnormalised().length()
    }

    /// Whether the triangle has finite vertices and a non-zero, finite area
    /// ([`triangle_area`]).
    pub fn is_valid(&self) -> bool {
        self.p.iter().all(|p| p.is_finite()) && triangle_area(&self.p).is_some()
    }

    /// Watertight intersection (Woop, Benthin, Wald 2013): rays through shared edges and vertices
    /// of a closed mesh hit at least one of the triangles that share them.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<TriangleHit> {
        let pre = WatertightRay::new(ray);
        pre.intersect(ray, &self.p)
    }
}

/// The unit normal along `(p1 − p0) × (p2 − p0)`: computed in f32, and in f64 where the f32
/// length over- or underflows (edges beyond about 10⁹ or below 10⁻¹⁹), so that the Cornell box
/// scaled by 10⁸ keeps its normals (`tests/ray_offset.rs`); `None` for a degenerate triangle.
/// Where the f32 length is finite and nonzero the result is `normalize` of the f32 cross
/// product, bit for bit.
#[inline]
pub fn unit_normal(p: &[Vec3; 3]) -> Option<Vec3> {
    (p[1] - p[0])
        .cross(p[2] - p[0])
        .try_normalize()
        .or_else(|| {
            let [a, b, c] = p.map(|v| v.as_dvec3());
            (b - a).cross(c - a).try_normalize().map(|n| n.as_vec3())
        })
}

/// The area `a = 0.5 |(p1 − p0) × (p2 − p0)|` of the triangle `p`, or `None` when it is
/// degenerate: unless `a > 0` and `a` is finite in f32 (zero area, an area that underflows or
/// overflows f32, a non-finite vertex; the squares of the cross product are taken in f64 where
/// they would over- or underflow f32). The one rule for which triangles count: the scene loader
/// skips the others, the light set does not sample them, the render plan does not count them.
///
/// ```
/// use glam::Vec3;
/// use tandem::geometry::triangle_area;
/// assert_eq!(triangle_area(&[Vec3::ZERO, Vec3::X, Vec3::Y]), Some(0.5));
/// assert_eq!(triangle_area(&[Vec3::ZERO, Vec3::X, 2.0 * Vec3::X]), None);
/// assert_eq!(triangle_area(&[Vec3::ZERO, Vec3::X * 1e30, Vec3::Y * 1e30]), None);
/// // Squares that overflow f32 where the area does not:
/// assert_eq!(triangle_area(&[Vec3::ZERO, Vec3::X * 4e19, Vec3::Y * 1e19]), Some(2e38));
/// assert_eq!(triangle_area(&[Vec3::ZERO, Vec3::X * 1e-22, Vec3::Y * 2e-22]), Some(1e-44_f64 as f32));
/// ```
#[inline]
pub fn triangle_area(p: &[Vec3; 3]) -> Option<f32> {
    let mut a = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
    if !(a > 0.0 && a.is_finite()) && p.iter().all(|v| v.is_finite()) {
        // The squares of the cross product over- or underflow f32 long before the area does
        // (edges of 10¹⁰, a box scaled by 10⁸): the same in f64.
        let [a0, b, c] = p.map(|v| v.as_dvec3());
        a = (0.5 * (b - a0).cross(c - a0).length()) as f32;
    }
    (a > 0.0 && a.is_finite()).then_some(a)
}

/// Per-ray constants of the watertight test: the axis permutation and shear that map the ray to
/// the +z axis.
#[derive(Clone, Copy, Debug)]
pub struct WatertightRay {
    /// Permuted axes: `kz` is the largest direction component.
    pub k: [usize; 3],
    /// Shear constants `(Sx, Sy, Sz)`.
    pub s: Vec3,
}

impl WatertightRay {
    /// Precomputes the shear for `ray`.
    #[inline]
    pub fn new(ray: &Ray) -> Self {
        // On the direction as an array, with the permutation from tables: indexing a `Vec3`
        // by a run-time axis is a `match` with a panic arm, three of them per ray in the
        // tracer's setup (`cachegrind`).
        let d = ray.dir;
        let ad = d.map(f32::abs);
        let kz = if ad[0] > ad[1] {
            if ad[0] > ad[2] {
                0
            } else {
                2
            }
        } else if ad[1] > ad[2] {
            1
        } else {
            2
        };
        // `kx = (kz + 1) % 3`, `ky = (kx + 1) % 3`, swapped where the ray goes down `kz`.
        const NEXT: [usize; 3] = [1, 2, 0];
        let (mut kx, mut ky) = (NEXT[kz], NEXT[NEXT[kz]]);
        let dz = d[kz];
        if dz < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let sz = 1.0 / dz;
        WatertightRay {
            k: [kx, ky, kz],
            s: Vec3::new(d[kx] * sz, d[ky] * sz, sz),
        }
    }

    /// Tests the triangle `p` against the ray this was made for, within `[tmin, tmax]`.
    #[inline]
    pub fn intersect(&self, ray: &Ray, p: &[Vec3; 3]) -> Option<TriangleHit> {
        let [kx, ky, kz] = self.k;
        let o = ray.o();
        let a = p[0] - o;
        let b = p[1] - o;
        let c = p[2] - o;
        let ax = a[kx] - self.s.x * a[kz];
        let ay = a[ky] - self.s.y * a[kz];
        let bx = b[kx] - self.s.x * b[kz];
        let by = b[ky] - self.s.y * b[kz];
        let cx = c[kx] - self.s.x * c[kz];
        let cy = c[ky] - self.s.y * c[kz];
        let mut e0 = cx * by - cy * bx;
        let mut e1 = ax * cy - ay * cx;
        let mut e2 = bx * ay - by * ax;
        if e0 == 0.0 || e1 == 0.0 || e2 == 0.0 {
            // Fall back to double precision on edges, as the paper prescribes.
            e0 = (cx as f64 * by as f64 - cy as f64 * bx as f64) as f32;
            e1 = (ax as f64 * cy as f64 - ay as f64 * cx as f64) as f32;
            e2 = (bx as f64 * ay as f64 - by as f64 * ax as f64) as f32;
        }
        if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
            return None;
        }
        let det = e0 + e1 + e2;
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let az = self.s.z * a[kz];
        let bz = self.s.z * b[kz];
        let cz = self.s.z * c[kz];
        let t_scaled = e0 * az + e1 * bz + e2 * cz;
        let inv_det = 1.0 / det;
        let t = t_scaled * inv_det;
        if !(t > ray.tmin && t < ray.tmax) {
            return None;
        }
        // pbrt-v4 (`IntersectTriangle`): reject hits whose `t` is not provably positive given
        // the rounding error of the sheared coordinates, so a ray spawned just off a surface
        // cannot re-hit it at a tiny positive `t` that is really zero or negative.
        if t <= t_error_bound(
            [ax, bx, cx],
            [ay, by, cy],
            [az, bz, cz],
            [e0, e1, e2],
            inv_det,
        ) {
            return None;
        }
        Some(TriangleHit {
            t,
            u: e1 * inv_det,
            v: e2 * inv_det,
        })
    }
}

/// Conservative bound on the absolute error of the `t` computed by the watertight test from the
/// sheared vertex coordinates `x`, `y`, `z`, the edge functions `e` and `1 / det` (pbrt-v4,
/// *Physically Based Rendering* 4th ed., section 6.8.7).
#[inline]
pub fn t_error_bound(x: [f32; 3], y: [f32; 3], z: [f32; 3], e: [f32; 3], inv_det: f32) -> f32 {
    let max_zt = z[0].abs().max(z[1].abs()).max(z[2].abs());
    let max_xt = x[0].abs().max(x[1].abs()).max(x[2].abs());
    let max_yt = y[0].abs().max(y[1].abs()).max(y[2].abs());
    let delta_z = gamma(3) * max_zt;
    let delta_x = gamma(5) * (max_xt + max_zt);
    let delta_y = gamma(5) * (max_yt + max_zt);
    let delta_e = 2.0 * (gamma(2) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
    let max_e = e[0].abs().max(e[1].abs()).max(e[2].abs());
    3.0 * (gamma(3) * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * inv_det.abs()
}
