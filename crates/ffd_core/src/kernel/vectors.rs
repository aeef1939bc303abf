//! Normals (cofactor of J), tangents (J·t) and conversions between lanes and glam types.

use glam::{Mat3, Vec3};

use super::simd::Simd;
use super::{LANES, Lane, arr3};

#[inline(always)]
fn cross<S: Simd>(a: &[S::V; 3], b: &[S::V; 3]) -> [S::V; 3] {
    [
        S::sub(S::mul(a[1], b[2]), S::mul(a[2], b[1])),
        S::sub(S::mul(a[2], b[0]), S::mul(a[0], b[2])),
        S::sub(S::mul(a[0], b[1]), S::mul(a[1], b[0])),
    ]
}

/// n' ∝ cof(J)·n = (J₁×J₂)·n_x + (J₂×J₀)·n_y + (J₀×J₁)·n_z, normalized; the rest normal
/// where J is singular. Correct under non-uniform stretch, unlike J·n.
#[inline(always)]
pub(crate) fn transform_normals<S: Simd>(jac: &[[S::V; 3]; 3], n: &[Lane; 3]) -> [Lane; 3] {
    let out = transform_normals_v::<S>(jac, arr3!(|a| S::load(&n[a])));
    arr3!(|a| S::store(out[a]))
}

/// [`transform_normals`] on registers.
#[inline(always)]
pub(crate) fn transform_normals_v<S: Simd>(jac: &[[S::V; 3]; 3], nv: [S::V; 3]) -> [S::V; 3] {
    let (c0, c1, c2) = (
        cross::<S>(&jac[1], &jac[2]),
        cross::<S>(&jac[2], &jac[0]),
        cross::<S>(&jac[0], &jac[1]),
    );
    let v = arr3!(|r| S::fma(c0[r], nv[0], S::fma(c1[r], nv[1], S::mul(c2[r], nv[2]))));
    normalize_v::<S>(v, nv)
}

/// t' ∝ J·t, normalized; the rest tangent where J·t vanishes.
#[inline(always)]
pub(crate) fn transform_tangents<S: Simd>(jac: &[[S::V; 3]; 3], t: &[Lane; 3]) -> [Lane; 3] {
    let tv = arr3!(|a| S::load(&t[a]));
    let v = arr3!(|r| {
        S::fma(
            jac[0][r],
            tv[0],
            S::fma(jac[1][r], tv[1], S::mul(jac[2][r], tv[2])),
        )
    });
    normalize::<S>(v, t)
}

#[inline(always)]
fn normalize<S: Simd>(v: [S::V; 3], fallback: &[Lane; 3]) -> [Lane; 3] {
    let out = normalize_v::<S>(v, arr3!(|a| S::load(&fallback[a])));
    arr3!(|a| S::store(out[a]))
}

/// v / |v|, or `fallback` in lanes where |v| is zero or not finite (a fold of the
/// lattice: keep the rest direction rather than write NaN).
#[inline(always)]
fn normalize_v<S: Simd>(v: [S::V; 3], fallback: [S::V; 3]) -> [S::V; 3] {
    let len2 = S::fma(v[0], v[0], S::fma(v[1], v[1], S::mul(v[2], v[2])));
    let inv = S::div(S::splat(1.0), S::sqrt(len2));
    let out = arr3!(|r| S::mul(v[r], inv));
    let bad = S::not_normalizable(len2);
    arr3!(|r| S::select(bad, fallback[r], out[r]))
}

/// Loads up to sixteen `Vec3`s into lanes, repeating the last one to fill the chunk.
#[inline(always)]
pub(crate) fn lanes_from_vec3(v: impl Fn(usize) -> Vec3, count: usize) -> [Lane; 3] {
    let mut out = [[0.0; LANES]; 3];
    for l in 0..LANES {
        let p = v(l.min(count - 1));
        out[0][l] = p.x;
        out[1][l] = p.y;
        out[2][l] = p.z;
    }
    out
}

/// Lane `l` of a chunk's Jacobian (columns of lanes), as a `Mat3`.
#[inline(always)]
pub(crate) fn jacobian_of_lane(jac: &[[Lane; 3]; 3], l: usize) -> Mat3 {
    let col = |c: usize| Vec3::new(jac[c][0][l], jac[c][1][l], jac[c][2][l]);
    Mat3::from_cols(col(0), col(1), col(2))
}
