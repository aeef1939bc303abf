//! The textbook formulas written as plainly as they read, in f64, independent of the
//! crate's kernels: Bernstein by binomials and powers, B-splines by Cox–de Boor over the
//! knot vector, eq. (1) by the paper's cross products, eq. (3) as a sum over every
//! control point, and the Jacobian by finite differences of that sum. Slow by design:
//! the yardstick that this crate's tests, and the plugin's, compare against.

use glam::{DVec3, Vec3};

use crate::{AxisBasis, Lattice, OutsidePolicy};

/// C(n, k), as a running product.
pub fn binomial(n: u32, k: u32) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// N_{i,p}(s) by Cox–de Boor, 0/0 := 0, the last interval closed at s = 1.
pub fn cox_de_boor(knots: &[f64], i: usize, p: usize, s: f64) -> f64 {
    if p == 0 {
        let last = knots[i + 1] == 1.0 && s == 1.0 && knots[i] < 1.0;
        return if (knots[i] <= s && s < knots[i + 1]) || last {
            1.0
        } else {
            0.0
        };
    }
    let left = knots[i + p] - knots[i];
    let right = knots[i + p + 1] - knots[i + 1];
    let a = if left > 0.0 {
        (s - knots[i]) / left * cox_de_boor(knots, i, p - 1, s)
    } else {
        0.0
    };
    let b = if right > 0.0 {
        (knots[i + p + 1] - s) / right * cox_de_boor(knots, i + 1, p - 1, s)
    } else {
        0.0
    };
    a + b
}

/// All basis values of one axis at s, written as the textbook formulas read.
pub fn literal_basis(basis: AxisBasis, divisions: u32, s: f64) -> Vec<f64> {
    let n = divisions;
    match basis {
        AxisBasis::Bernstein => (0..=n)
            .map(|i| binomial(n, i) * s.powi(i as i32) * (1.0 - s).powi((n - i) as i32))
            .collect(),
        AxisBasis::Blender(kind) => blender_basis(kind, n as usize + 1, s),
        AxisBasis::BSpline { degree } => {
            let p = degree as usize;
            let spans = (n as usize + 1 - p) as f64;
            // Clamped uniform: p + 1 zeros, interior knots k/spans, p + 1 ones.
            let knots: Vec<f64> = (0..n as usize + p + 2)
                .map(|k| ((k as f64 - p as f64) / spans).clamp(0.0, 1.0))
                .collect();
            (0..=n as usize)
                .map(|i| cox_de_boor(&knots, i, p, s))
                .collect()
        }
    }
}

/// Blender's weights along an axis of `points` points at lattice parameter `s`, as its
/// manual describes them: grid coordinate u = s·(points + 1) − 1 (the frame has one cell
/// of margin each side), cell i = ⌊u⌋, t = u − i; points i−1, i, i+1, i+2, each index
/// clamped into the row, get the curve's four weights (Linear: i and i+1).
pub fn blender_basis(kind: crate::blender::Interpolation, points: usize, s: f64) -> Vec<f64> {
    use crate::blender::Interpolation as I;
    let u = s * (points as f64 + 1.0) - 1.0;
    let i = u.floor();
    let t = u - i;
    let cardinal = |c: f64| {
        // Hermite with tangents c·(P(i+1) − P(i−1)) at P(i) and c·(P(i+2) − P(i)) at P(i+1).
        let (h00, h10) = (
            2.0 * t.powi(3) - 3.0 * t * t + 1.0,
            t.powi(3) - 2.0 * t * t + t,
        );
        let (h01, h11) = (-2.0 * t.powi(3) + 3.0 * t * t, t.powi(3) - t * t);
        [-c * h10, h00 - c * h11, h01 + c * h10, c * h11]
    };
    let w = match kind {
        I::Linear => [0.0, 1.0 - t, t, 0.0],
        I::Cardinal => cardinal(0.71),
        I::CatmullRom => cardinal(0.5),
        I::BSpline => [
            (1.0 - t).powi(3) / 6.0,
            (3.0 * t.powi(3) - 6.0 * t * t + 4.0) / 6.0,
            (-3.0 * t.powi(3) + 3.0 * t * t + 3.0 * t + 1.0) / 6.0,
            t.powi(3) / 6.0,
        ],
    };
    let mut out = vec![0.0; points];
    for (r, w) in w.iter().enumerate() {
        let index = (i as i64 - 1 + r as i64).clamp(0, points as i64 - 1);
        out[index as usize] += w;
    }
    out
}

/// R_a at local coordinates `stu` for every control point (flat index), from the literal
/// bases and the textbook rational map.
pub fn literal_weights(l: &Lattice, stu: DVec3) -> Vec<f64> {
    let d = l.divisions();
    let b: Vec<Vec<f64>> = (0..3)
        .map(|a| literal_basis(l.bases()[a], d[a], stu[a]))
        .collect();
    let mut r = Vec::new();
    for i in 0..=d.x as usize {
        for j in 0..=d.y as usize {
            for k in 0..=d.z as usize {
                r.push(b[0][i] * b[1][j] * b[2][k]);
            }
        }
    }
    if let Some(w) = l.weights() {
        let total: f64 = r.iter().zip(w).map(|(r, w)| r * *w as f64).sum();
        for (r, w) in r.iter_mut().zip(w) {
            *r *= *w as f64 / total;
        }
    }
    r
}

/// R_a(x) for every control point, at the nearest point of the box.
pub fn literal_influence(l: &Lattice, x: Vec3) -> Vec<f64> {
    literal_weights(l, literal_local(l, x).clamp(DVec3::ZERO, DVec3::ONE))
}

/// (s, t, u) of eq. (1) by the paper's formula: s = (T × U)·(X − X0) / ((T × U)·S), and
/// cyclically, in f64.
pub fn literal_local(l: &Lattice, x: Vec3) -> DVec3 {
    local_f64(l, x.as_dvec3())
}

fn local_f64(l: &Lattice, x: DVec3) -> DVec3 {
    let f = l.frame();
    let axes = f.axes();
    let (s, t, u) = (
        axes.x_axis.as_dvec3(),
        axes.y_axis.as_dvec3(),
        axes.z_axis.as_dvec3(),
    );
    let d = x - f.origin().as_dvec3();
    DVec3::new(
        t.cross(u).dot(d) / t.cross(u).dot(s),
        u.cross(s).dot(d) / u.cross(s).dot(t),
        s.cross(t).dot(d) / s.cross(t).dot(u),
    )
}

/// Eq. (3) as it reads, in f64, at local coordinates in the box: Σ_ijk R_ijk(s, t, u) P_ijk.
/// A lattice with a Blender axis is applied as Blender applies it, by displacements:
/// X(s, t, u) + Σ_ijk R_ijk (P_ijk − P_rest,ijk).
pub fn literal_map_stu(l: &Lattice, stu: DVec3) -> DVec3 {
    let r = literal_weights(l, stu);
    if l.bases().iter().any(|b| matches!(b, AxisBasis::Blender(_))) {
        let f = l.frame();
        let a = f.axes();
        let x = f.origin().as_dvec3()
            + a.x_axis.as_dvec3() * stu.x
            + a.y_axis.as_dvec3() * stu.y
            + a.z_axis.as_dvec3() * stu.z;
        return r
            .iter()
            .zip(l.points().iter().zip(l.rest_points()))
            .fold(x, |x, (r, (p, q))| x + (p.as_dvec3() - q.as_dvec3()) * *r);
    }
    r.iter()
        .zip(l.points())
        .map(|(r, p)| p.as_dvec3() * *r)
        .sum()
}

/// [`literal_map_stu`] at a point of the box.
pub fn literal_map(l: &Lattice, x: Vec3) -> DVec3 {
    // A point built on a face may land a rounding error outside it.
    literal_map_stu(l, literal_local(l, x).clamp(DVec3::ZERO, DVec3::ONE))
}

/// J = ∂X_ffd/∂X: second-order finite differences of [`literal_map_stu`] in (s, t, u),
/// stepping inwards at the faces so every sample stays in the box, times [S T U]⁻¹.
pub fn literal_jacobian(l: &Lattice, x: Vec3) -> glam::DMat3 {
    let stu = literal_local(l, x).clamp(DVec3::ZERO, DVec3::ONE);
    // Small enough that truncation (h² f''', or h f'' where a C¹ basis has a knot within
    // h) stays far below f32 rounding, large enough that f64 rounding (ε/h) does too.
    let h = 1e-6;
    let mut cols = [DVec3::ZERO; 3];
    for (a, col) in cols.iter_mut().enumerate() {
        let at = |d: f64| {
            let mut q = stu;
            q[a] += d;
            literal_map_stu(l, q)
        };
        *col = if stu[a] < 2.0 * h {
            (-3.0 * at(0.0) + 4.0 * at(h) - at(2.0 * h)) / (2.0 * h)
        } else if stu[a] > 1.0 - 2.0 * h {
            (3.0 * at(0.0) - 4.0 * at(-h) + at(-2.0 * h)) / (2.0 * h)
        } else {
            (at(h) - at(-h)) / (2.0 * h)
        };
    }
    let axes = l.frame().axes();
    glam::DMat3::from_cols(cols[0], cols[1], cols[2])
        * glam::DMat3::from_cols(
            axes.x_axis.as_dvec3(),
            axes.y_axis.as_dvec3(),
            axes.z_axis.as_dvec3(),
        )
        .inverse()
}

/// The whole map at any point, outside policies included, as the policies read: inside
/// the box eq. (3); outside, the displacement F(c) − X(c) of the boundary point at the
/// clamped c (`FollowBoundary`), that times w(d) = 1 − (3x² − 2x³), x = min(d/distance, 1),
/// d = |A_d·(stu − c)| (`Falloff`), or nothing (`Unaffected`).
pub fn literal_deform(l: &Lattice, x: Vec3) -> DVec3 {
    deform_f64(l, x.as_dvec3())
}

fn deform_f64(l: &Lattice, x: DVec3) -> DVec3 {
    let stu = local_f64(l, x);
    let c = stu.clamp(DVec3::ZERO, DVec3::ONE);
    let f = l.frame();
    let a = f.axes();
    let boundary = f.origin().as_dvec3()
        + a.x_axis.as_dvec3() * c.x
        + a.y_axis.as_dvec3() * c.y
        + a.z_axis.as_dvec3() * c.z;
    let moved = literal_map_stu(l, c) - boundary;
    let off = stu - c;
    let w = match l.outside_policy() {
        _ if off == DVec3::ZERO => 1.0,
        OutsidePolicy::FollowBoundary => 1.0,
        OutsidePolicy::Unaffected => 0.0,
        OutsidePolicy::Falloff { distance } => {
            let m = l.distance_axes();
            let v = m.x_axis.as_dvec3() * off.x
                + m.y_axis.as_dvec3() * off.y
                + m.z_axis.as_dvec3() * off.z;
            let distance = distance as f64;
            let s = if distance > 0.0 {
                (v.length() / distance).min(1.0)
            } else {
                1.0
            };
            1.0 - (3.0 * s * s - 2.0 * s * s * s)
        }
    };
    x + moved * w
}

/// J of [`literal_deform`] by central differences in X (step `h`, in X's units): for
/// points away from the box's faces, where the map is smooth.
pub fn literal_deform_jacobian(l: &Lattice, x: Vec3, h: f64) -> glam::DMat3 {
    let x = x.as_dvec3();
    let col = |a: usize| {
        let mut e = DVec3::ZERO;
        e[a] = h;
        (deform_f64(l, x + e) - deform_f64(l, x - e)) / (2.0 * h)
    };
    glam::DMat3::from_cols(col(0), col(1), col(2))
}
