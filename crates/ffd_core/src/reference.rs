//! Eq. (3) written exactly as the paper prints it, one term at a time.
//!
//! This is deliberately naive: binomial coefficients, powers, and (l+1)(m+1)(n+1)
//! independent triple products per point. It is the yardstick that the tests compare
//! [`Lattice::deform_point`](crate::Lattice::deform_point) and
//! [`Binding`](crate::Binding) against, and the baseline of the benchmarks.

use glam::Vec3;

use crate::{AxisBasis, Lattice};

/// The binomial coefficient C(n, i) = n! / (i! (n−i)!), as a running product.
fn binomial(n: u32, i: u32) -> f32 {
    (0..i).fold(1.0, |c, r| c * (n - r) as f32 / (r + 1) as f32)
}

/// B_i^n(t) = C(n, i) (1 − t)^(n−i) t^i.
fn bernstein(n: u32, i: u32, t: f32) -> f32 {
    binomial(n, i) * (1.0 - t).powi((n - i) as i32) * t.powi(i as i32)
}

/// X_ffd = Σ_i C(l,i)(1−s)^(l−i)s^i [Σ_j C(m,j)(1−t)^(m−j)t^j [Σ_k C(n,k)(1−u)^(n−k)u^k P_ijk]]
/// for a point inside a Bernstein lattice.
///
/// # Panics
/// If an axis of `lattice` is not [`AxisBasis::Bernstein`].
pub fn deform_point_eq3(lattice: &Lattice, x: Vec3) -> Vec3 {
    assert!(
        lattice.bases() == [AxisBasis::Bernstein; 3],
        "eq. (3) is the Bernstein form"
    );
    let f = lattice.frame();
    let (x0, s_axis, t_axis, u_axis) = (
        f.origin(),
        f.axes().x_axis,
        f.axes().y_axis,
        f.axes().z_axis,
    );
    // Eq. (1): s = T×U·(X−X0) / T×U·S, t = S×U·(X−X0) / S×U·T, u = S×T·(X−X0) / S×T·U.
    let s = t_axis.cross(u_axis).dot(x - x0) / t_axis.cross(u_axis).dot(s_axis);
    let t = s_axis.cross(u_axis).dot(x - x0) / s_axis.cross(u_axis).dot(t_axis);
    let u = s_axis.cross(t_axis).dot(x - x0) / s_axis.cross(t_axis).dot(u_axis);
    let d = lattice.divisions();
    let (l, m, n) = (d.x, d.y, d.z);
    let mut sum = Vec3::ZERO;
    for i in 0..=l {
        for j in 0..=m {
            for k in 0..=n {
                let p = lattice.point(glam::UVec3::new(i, j, k));
                sum += bernstein(l, i, s) * bernstein(m, j, t) * bernstein(n, k, u) * p;
            }
        }
    }
    sum
}

/// [`deform_point_eq3`] for every point of `points`, on this thread.
pub fn deform_points_eq3(lattice: &Lattice, points: &[Vec3], out: &mut [Vec3]) {
    for (o, p) in out.iter_mut().zip(points) {
        *o = deform_point_eq3(lattice, *p);
    }
}
