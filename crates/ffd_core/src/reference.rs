//! Eq. (3) written exactly as the paper prints it, one term at a time.
//!
//! This is deliberately naive: binomial coefficients, powers, and (l+1)(m+1)(n+1)
//! independent triple products per point. It is the yardstick that the tests compare
//! [`Lattice::deform_point`](crate::Lattice::deform_point) and
//! [`Binding`](crate::Binding) against, and the baseline of the benchmarks.

use glam::Vec3;

pub mod literal;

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

/// [`deform_point_eq3`] for every point of `points`, on this thread (pairs them up to the
/// shorter slice).
///
/// # Panics
/// If an axis of `lattice` is not [`AxisBasis::Bernstein`].
pub fn deform_points_eq3(lattice: &Lattice, points: &[Vec3], out: &mut [Vec3]) {
    for (o, p) in out.iter_mut().zip(points) {
        *o = deform_point_eq3(lattice, *p);
    }
}

/// True for a lattice applied by displacements, X + Σ B·(P − P_rest): one with a Blender
/// axis (whose rows do not reproduce straight lines, so Σ B·P would not be the identity).
fn by_displacements(lattice: &Lattice) -> bool {
    lattice
        .bases()
        .iter()
        .any(|b| matches!(b, AxisBasis::Blender(_)))
}

/// Control point `ijk` as eq. (3) sums it: P, or P − P_rest for [`by_displacements`].
fn summed_point(lattice: &Lattice, ijk: glam::UVec3, displaced: bool) -> Vec3 {
    let p = lattice.point(ijk);
    if displaced {
        p - lattice.rest_point(ijk)
    } else {
        p
    }
}

/// Eq. (3) for any bases, as a plain triple sum over every control point with the full
/// basis vectors (zeros included): the direct baseline for B-spline lattices (and for
/// Blender's, summed as X + Σ B·(P − P_rest)).
pub fn deform_point_direct(lattice: &Lattice, x: Vec3) -> Vec3 {
    let stu = lattice.local(x);
    let d = lattice.divisions();
    let bases = lattice.bases();
    let mut b = [[0.0f32; crate::MAX_DIVISIONS as usize + 1]; 3];
    for a in 0..3 {
        bases[a].evaluate(d[a], stu[a], &mut b[a], None);
    }
    let displaced = by_displacements(lattice);
    let mut sum = if displaced { x } else { Vec3::ZERO };
    for i in 0..=d.x {
        for j in 0..=d.y {
            for k in 0..=d.z {
                let p = summed_point(lattice, glam::UVec3::new(i, j, k), displaced);
                sum += b[0][i as usize] * b[1][j as usize] * b[2][k as usize] * p;
            }
        }
    }
    sum
}

/// The deformed position and unit normal of `x`, evaluated literally: eq. (3) and its
/// three partial derivatives as plain triple sums, the Jacobian J = [∂X/∂s ∂X/∂t ∂X/∂u]·∇(s,t,u),
/// and n' ∝ cof(J)·n. The baseline for normal-transforming benchmarks.
pub fn deform_with_normal_direct(lattice: &Lattice, x: Vec3, n: Vec3) -> (Vec3, Vec3) {
    let stu = lattice.local(x);
    let d = lattice.divisions();
    let bases = lattice.bases();
    let mut b = [[0.0f32; crate::MAX_DIVISIONS as usize + 1]; 3];
    let mut db = [[0.0f32; crate::MAX_DIVISIONS as usize + 1]; 3];
    for a in 0..3 {
        bases[a].evaluate(d[a], stu[a], &mut b[a], Some(&mut db[a]));
    }
    let displaced = by_displacements(lattice);
    let (mut sum, mut ds, mut dt, mut du) = (Vec3::ZERO, Vec3::ZERO, Vec3::ZERO, Vec3::ZERO);
    for i in 0..=d.x as usize {
        for j in 0..=d.y as usize {
            for k in 0..=d.z as usize {
                let p = summed_point(
                    lattice,
                    glam::UVec3::new(i as u32, j as u32, k as u32),
                    displaced,
                );
                sum += b[0][i] * b[1][j] * b[2][k] * p;
                ds += db[0][i] * b[1][j] * b[2][k] * p;
                dt += b[0][i] * db[1][j] * b[2][k] * p;
                du += b[0][i] * b[1][j] * db[2][k] * p;
            }
        }
    }
    let mut j = glam::Mat3::from_cols(ds, dt, du) * lattice.frame().inverse_axes();
    if displaced {
        // X + Σ B·D: the identity plus the displacements' derivative.
        (sum, j) = (sum + x, j + glam::Mat3::IDENTITY);
    }
    (sum, crate::transform_normal(j, n))
}
