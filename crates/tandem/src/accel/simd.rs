//! The eight-lane steps of the watertight triangle test shared by the Wide8 leaf packets (one
//! ray, eight triangles) and the ray packets of small scenes (eight rays, one triangle): both
//! have the sheared vertex coordinates of eight (ray, triangle) pairs in vectors and continue
//! identically from there, in the operation order of
//! [`WatertightRay::intersect`](crate::geometry::triangle::WatertightRay::intersect).

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// The edge functions `e0 = cx·by − cy·bx`, `e1 = ax·cy − ay·cx`, `e2 = bx·ay − by·ax` of eight
/// pairs, with two lane masks: lanes where an edge function is exactly zero (the scalar test
/// decides those, in double precision), and lanes outside the triangle (edge functions of both
/// signs).
///
/// # Safety
/// The processor has AVX2 (the callers hold `wide::Avx2` or run in an AVX2 build).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn edge_functions(
    (ax, ay): (__m256, __m256),
    (bx, by): (__m256, __m256),
    (cx, cy): (__m256, __m256),
) -> ([__m256; 3], u32, u32) {
    let e0 = _mm256_sub_ps(_mm256_mul_ps(cx, by), _mm256_mul_ps(cy, bx));
    let e1 = _mm256_sub_ps(_mm256_mul_ps(ax, cy), _mm256_mul_ps(ay, cx));
    let e2 = _mm256_sub_ps(_mm256_mul_ps(bx, ay), _mm256_mul_ps(by, ax));
    let zero = _mm256_setzero_ps();
    // A macro, not a closure: a closure lacks the caller's target features, so its
    // intrinsics would stay calls in a build without AVX2.
    macro_rules! any {
        ($c:expr) => {{
            let c: [__m256; 3] = $c;
            _mm256_or_ps(_mm256_or_ps(c[0], c[1]), c[2])
        }};
    }
    let is_zero = any!([
        _mm256_cmp_ps::<_CMP_EQ_OQ>(e0, zero),
        _mm256_cmp_ps::<_CMP_EQ_OQ>(e1, zero),
        _mm256_cmp_ps::<_CMP_EQ_OQ>(e2, zero),
    ]);
    let neg = any!([
        _mm256_cmp_ps::<_CMP_LT_OQ>(e0, zero),
        _mm256_cmp_ps::<_CMP_LT_OQ>(e1, zero),
        _mm256_cmp_ps::<_CMP_LT_OQ>(e2, zero),
    ]);
    let pos = any!([
        _mm256_cmp_ps::<_CMP_GT_OQ>(e0, zero),
        _mm256_cmp_ps::<_CMP_GT_OQ>(e1, zero),
        _mm256_cmp_ps::<_CMP_GT_OQ>(e2, zero),
    ]);
    let zero_mask = _mm256_movemask_ps(is_zero) as u32;
    let outside = _mm256_movemask_ps(_mm256_and_ps(neg, pos)) as u32;
    ([e0, e1, e2], zero_mask, outside)
}

/// Distances of eight pairs from the edge functions `e` and the scaled sheared depths
/// `z = Sz·(p_kz − o_kz)` of the three vertices: returns `t`, `1 / det` and the mask of lanes
/// whose determinant is non-zero and finite and whose `t` lies strictly inside `(tmin, tmax)`.
///
/// # Safety
/// The processor has AVX2 (the callers hold `wide::Avx2` or run in an AVX2 build).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn distances(
    e: [__m256; 3],
    z: [__m256; 3],
    tmin: __m256,
    tmax: __m256,
) -> (__m256, __m256, u32) {
    let [e0, e1, e2] = e;
    let det = _mm256_add_ps(_mm256_add_ps(e0, e1), e2);
    let ts = _mm256_add_ps(
        _mm256_add_ps(_mm256_mul_ps(e0, z[0]), _mm256_mul_ps(e1, z[1])),
        _mm256_mul_ps(e2, z[2]),
    );
    let inv_det = _mm256_div_ps(_mm256_set1_ps(1.0), det);
    let t = _mm256_mul_ps(ts, inv_det);
    let abs = _mm256_andnot_ps(_mm256_set1_ps(-0.0), det);
    let ok = _mm256_and_ps(
        _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_NEQ_OQ>(det, _mm256_setzero_ps()),
            _mm256_cmp_ps::<_CMP_LT_OQ>(abs, _mm256_set1_ps(f32::INFINITY)),
        ),
        _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GT_OQ>(t, tmin),
            _mm256_cmp_ps::<_CMP_LT_OQ>(t, tmax),
        ),
    );
    (t, inv_det, _mm256_movemask_ps(ok) as u32)
}
