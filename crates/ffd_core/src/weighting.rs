//! Taking a share of a deformation: masks, layer strengths, modifier vertex groups.
//!
//! A point X that takes the share w of a deformation F shows
//!
//! X' = X + w·(F(X) − X),
//!
//! and when w varies over space (a sphere or box mask that fades, w = w(X)), the product
//! rule gives its Jacobian
//!
//! J' = I + w·(J − I) + (F(X) − X) ⊗ ∇w,
//!
//! where J = dF/dX and a ⊗ b is the outer product (the matrix a·bᵀ, column k is a·b_k).
//! J' is what transforms the normals (by its cofactor), the tangents and the volume
//! (det J') of a weighted mesh, exactly as J does for an unweighted one. A painted weight
//! is constant per vertex to the plugin (∇w = 0), as every other tool takes it.
//!
//! A layer applied after others sees their output Y(X) instead of X, with dY/dX known;
//! its weight is still taken on the rest point X, so by the chain rule
//!
//! dY'/dX = (I + w·(J − I))·dY/dX + (F(Y) − Y) ⊗ ∇_X w.
//!
//! These functions are the only place the formula is written: bevy_ffd's masks, layers,
//! surface drags, sockets and picking images, and Blender's Lattice modifier
//! ([`blender`](crate::blender)) all call them; the GPU path's shader is tested against them.

use glam::{Mat3, Vec3};

/// The outer product a ⊗ b = a·bᵀ (column k is a·b_k).
#[inline]
pub fn outer(a: Vec3, b: Vec3) -> Mat3 {
    Mat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// X + w·(F − X): the point `x` taking the share `w` of its deformed position `f`.
#[inline]
pub fn weighted_point(x: Vec3, f: Vec3, w: f32) -> Vec3 {
    x + (f - x) * w
}

/// The share of the deformation alone: (w·(F − X), w·(J − I) + (F − X) ⊗ ∇w), what
/// [`weighted`] adds to X and to I. Layers that add up (an additive stack) sum these.
#[inline]
pub fn weighted_displacement(x: Vec3, f: Vec3, j: Mat3, w: f32, grad_w: Vec3) -> (Vec3, Mat3) {
    let d = f - x;
    (d * w, (j - Mat3::IDENTITY) * w + outer(d, grad_w))
}

/// (X', J') = (X + w·(F − X), I + w·(J − I) + (F − X) ⊗ ∇w): the point `x` with
/// deformed position `f` and Jacobian `j`, taking the share `w` (gradient `grad_w`,
/// zero for a constant weight) of the deformation.
#[inline]
pub fn weighted(x: Vec3, f: Vec3, j: Mat3, w: f32, grad_w: Vec3) -> (Vec3, Mat3) {
    let d = f - x;
    (
        x + d * w,
        Mat3::IDENTITY + (j - Mat3::IDENTITY) * w + outer(d, grad_w),
    )
}

/// [`weighted`] for a deformation applied to an earlier one's output: `y` = Y(X) with
/// dY/dX = `upstream`, `f` = F(Y), `j` = dF/dY, and `w`, `grad_w` = ∇_X w taken on the
/// rest point X. Returns (Y + w·(F − Y), (I + w·(J − I))·dY/dX + (F − Y) ⊗ ∇w): with
/// `upstream` = I, what [`weighted`] returns.
#[inline]
pub fn weighted_after(
    y: Vec3,
    f: Vec3,
    j: Mat3,
    upstream: Mat3,
    w: f32,
    grad_w: Vec3,
) -> (Vec3, Mat3) {
    let d = f - y;
    (
        y + d * w,
        (Mat3::IDENTITY + (j - Mat3::IDENTITY) * w) * upstream + outer(d, grad_w),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deformation with a known Jacobian, and a weight with a known gradient.
    fn f(x: Vec3) -> Vec3 {
        Vec3::new(
            x.x + 0.3 * x.y * x.y,
            x.y * (1.0 + 0.2 * x.z),
            x.z + 0.1 * x.x * x.y,
        )
    }
    fn w(x: Vec3) -> f32 {
        0.4 + 0.2 * x.x - 0.1 * x.y * x.z
    }

    fn finite_jacobian(g: impl Fn(Vec3) -> Vec3, x: Vec3) -> Mat3 {
        let h = 1e-3;
        let col = |e: Vec3| (g(x + e * h) - g(x - e * h)) / (2.0 * h);
        Mat3::from_cols(col(Vec3::X), col(Vec3::Y), col(Vec3::Z))
    }

    #[test]
    fn jacobian_is_the_derivative_of_the_weighted_map() {
        let x = Vec3::new(0.3, -0.7, 0.5);
        let j = finite_jacobian(f, x);
        let grad = Vec3::new(0.2, -0.1 * x.z, -0.1 * x.y);
        let (p, jw) = weighted(x, f(x), j, w(x), grad);
        let shown = |x: Vec3| x + (f(x) - x) * w(x);
        assert!((p - shown(x)).length() < 1e-6);
        let want = finite_jacobian(shown, x);
        assert!(
            (jw - want).abs().to_cols_array().iter().all(|e| *e < 2e-3),
            "{jw} {want}"
        );
    }

    #[test]
    fn chained_is_the_derivative_of_the_composition() {
        let x = Vec3::new(-0.2, 0.4, 0.9);
        // Upstream: Y(X) = 1.5·X + a shear.
        let up = Mat3::from_cols(
            Vec3::new(1.5, 0.0, 0.0),
            Vec3::new(0.3, 1.5, 0.0),
            Vec3::Z * 1.5,
        );
        let y = up * x;
        let grad = Vec3::new(0.2, -0.1 * x.z, -0.1 * x.y);
        let (p, jw) = weighted_after(y, f(y), finite_jacobian(f, y), up, w(x), grad);
        let shown = |x: Vec3| {
            let y = up * x;
            y + (f(y) - y) * w(x)
        };
        assert!((p - shown(x)).length() < 1e-6);
        let want = finite_jacobian(shown, x);
        assert!(
            (jw - want).abs().to_cols_array().iter().all(|e| *e < 3e-3),
            "{jw} {want}"
        );
    }

    #[test]
    fn the_forms_agree() {
        // Dyadic values: every step below is exact in f32.
        let (x, fx) = (Vec3::new(0.125, 0.25, 0.375), Vec3::new(0.5, -0.125, 0.75));
        let j = Mat3::from_cols(
            Vec3::new(1.0, 0.25, 0.0),
            Vec3::new(0.0, 0.75, 0.5),
            Vec3::Z,
        );
        let grad = Vec3::new(0.5, -0.25, 0.125);
        let (p, jw) = weighted(x, fx, j, 0.25, grad);
        assert_eq!(
            (p, jw),
            weighted_after(x, fx, j, Mat3::IDENTITY, 0.25, grad)
        );
        let (d, dj) = weighted_displacement(x, fx, j, 0.25, grad);
        assert!((x + d - p).length() < 1e-7);
        assert!(
            (Mat3::IDENTITY + dj - jw)
                .abs()
                .to_cols_array()
                .iter()
                .all(|e| *e < 1e-7)
        );
        assert_eq!(weighted_point(x, fx, 0.25), p);
        // Full share, constant weight: the deformation itself; no share: the identity.
        assert_eq!(weighted(x, fx, j, 1.0, Vec3::ZERO), (fx, j));
        assert_eq!(weighted(x, fx, j, 0.0, Vec3::ZERO), (x, Mat3::IDENTITY));
        // a ⊗ b: column k is a·b_k.
        let o = outer(Vec3::new(1.0, 2.0, 3.0), Vec3::new(4.0, 5.0, 6.0));
        assert_eq!(o.row(1), Vec3::new(8.0, 10.0, 12.0));
    }
}
