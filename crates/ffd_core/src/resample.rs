//! Changing a lattice's divisions or bases without losing its shape.
//!
//! Each axis gets a matrix R that maps old control coefficients to new ones; the tensor
//! product of the three maps the control net. Where the new basis spans the old one
//! (Bernstein degree elevation, a B-spline of at least the Bernstein degree) the result is
//! exact; otherwise R is the L²-orthogonal projection, the least-squares best fit of the
//! old deformation over the whole lattice.

use glam::{UVec3, Vec3};

use crate::{AxisBasis, FfdError, Lattice};

impl Lattice {
    /// A lattice over the same frame with new `divisions` and `bases` whose deformation
    /// matches this one: exactly when the new space contains the old (for example more
    /// Bernstein divisions: degree elevation), else as the least-squares fit. Weights are
    /// refitted in homogeneous form; the outside policy is kept.
    ///
    /// # Errors
    /// As [`Lattice::with_bases`] for the new divisions and bases (the frame is this one's);
    /// [`FfdError::BlenderAxis`] where either lattice has an [`AxisBasis::Blender`] axis.
    pub fn resampled(&self, divisions: UVec3, bases: [AxisBasis; 3]) -> Result<Lattice, FfdError> {
        let blender =
            |b: &[AxisBasis; 3]| b.iter().position(|b| matches!(b, AxisBasis::Blender(_)));
        if let Some(axis) = blender(&self.bases()).or(blender(&bases)) {
            return Err(FfdError::BlenderAxis {
                axis,
                operation: "resampling",
            });
        }
        let mut out = Lattice::with_bases(*self.frame(), divisions, bases)?;
        out.set_outside_policy(self.outside_policy());
        let old_dims = self.point_dims();
        let maps: [Vec<Vec<f64>>; 3] = std::array::from_fn(|a| {
            axis_map(self.bases()[a], self.divisions()[a], bases[a], divisions[a])
        });
        let weights = self.weights().filter(|w| w.iter().any(|&x| x != w[0]));
        // Homogeneous coordinates (w·P, w); w = 1 for a non-rational lattice.
        let old: Vec<[f64; 4]> = self
            .points()
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let w = weights.map_or(1.0, |w| w[i] as f64);
                [p.x as f64 * w, p.y as f64 * w, p.z as f64 * w, w]
            })
            .collect();
        let new = apply_tensor(&old, old_dims, out.point_dims(), &maps);
        // A least-squares fit can push a weight to ≤ 0 (or near it): clamp the weight
        // first, to a thousandth of the largest, then divide by the clamped weight, so that
        // each point and its weight stay one homogeneous pair (w·P = the fitted numerator).
        let floor = new.iter().map(|h| h[3]).fold(0.0f64, f64::max) * 1e-3;
        let mut new_weights = Vec::with_capacity(new.len());
        for (p, h) in out.points_mut().iter_mut().zip(&new) {
            let w = if weights.is_some() {
                h[3].max(floor)
            } else {
                h[3]
            };
            *p = Vec3::new((h[0] / w) as f32, (h[1] / w) as f32, (h[2] / w) as f32);
            new_weights.push(w as f32);
        }
        if weights.is_some() {
            out.set_weights(Some(new_weights))?;
        }
        Ok(out)
    }
}

/// Applies R_s ⊗ R_t ⊗ R_u to a control net, one axis at a time.
fn apply_tensor(
    old: &[[f64; 4]],
    old_dims: UVec3,
    new_dims: UVec3,
    maps: &[Vec<Vec<f64>>; 3],
) -> Vec<[f64; 4]> {
    let mut dims = [old_dims.x, old_dims.y, old_dims.z].map(|d| d as usize);
    let mut data = old.to_vec();
    for axis in 0..3 {
        let new_len = new_dims[axis] as usize;
        let mut next_dims = dims;
        next_dims[axis] = new_len;
        let mut next = vec![[0.0; 4]; next_dims.iter().product()];
        let index = |d: &[usize; 3], i: usize, j: usize, k: usize| (i * d[1] + j) * d[2] + k;
        for i in 0..next_dims[0] {
            for j in 0..next_dims[1] {
                for k in 0..next_dims[2] {
                    let target = [i, j, k][axis];
                    let mut acc = [0.0; 4];
                    for (src, &r) in maps[axis][target].iter().enumerate() {
                        if r == 0.0 {
                            continue;
                        }
                        let mut ijk = [i, j, k];
                        ijk[axis] = src;
                        let v = data[index(&dims, ijk[0], ijk[1], ijk[2])];
                        for c in 0..4 {
                            acc[c] += r * v[c];
                        }
                    }
                    next[index(&next_dims, i, j, k)] = acc;
                }
            }
        }
        data = next;
        dims = next_dims;
    }
    data
}

/// The (new + 1) × (old + 1) matrix taking one axis' old coefficients to new ones.
fn axis_map(old: AxisBasis, old_div: u32, new: AxisBasis, new_div: u32) -> Vec<Vec<f64>> {
    if old == AxisBasis::Bernstein && new == AxisBasis::Bernstein && new_div >= old_div {
        return degree_elevation(old_div as usize, new_div as usize);
    }
    l2_projection(old, old_div, new, new_div)
}

/// Degree elevation n → n' of a Bézier curve, one degree at a time:
/// Q_i = (i/(n+1))·P_(i−1) + (1 − i/(n+1))·P_i. Exact.
fn degree_elevation(from: usize, to: usize) -> Vec<Vec<f64>> {
    // Start from the identity and elevate its rows.
    let mut m: Vec<Vec<f64>> = (0..=from)
        .map(|i| (0..=from).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
        .collect();
    for n in from..to {
        let mut next = vec![vec![0.0; from + 1]; n + 2];
        for (i, row) in next.iter_mut().enumerate() {
            let a = i as f64 / (n + 1) as f64;
            for c in 0..=from {
                let lo = if i > 0 { m[i - 1][c] } else { 0.0 };
                let hi = if i <= n { m[i][c] } else { 0.0 };
                row[c] = a * lo + (1.0 - a) * hi;
            }
        }
        m = next;
    }
    m
}

/// R = G⁻¹·M with G_ab = ∫ N_a N_b (new basis) and M_ab = ∫ N_a^new N_b^old over [0, 1],
/// integrated exactly by Gauss–Legendre on every polynomial piece.
fn l2_projection(old: AxisBasis, old_div: u32, new: AxisBasis, new_div: u32) -> Vec<Vec<f64>> {
    let (no, nn) = (old_div as usize + 1, new_div as usize + 1);
    let degree = (old.degree(old_div) + new.degree(new_div)) as usize;
    let (nodes, weights) = gauss_legendre(degree / 2 + 1);
    let mut breaks: Vec<f64> = (0..=old.span_count(old_div))
        .map(|i| i as f64 / old.span_count(old_div) as f64)
        .chain((0..=new.span_count(new_div)).map(|i| i as f64 / new.span_count(new_div) as f64))
        .collect();
    breaks.sort_by(f64::total_cmp);
    breaks.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    let mut g = vec![vec![0.0; nn]; nn];
    let mut m = vec![vec![0.0; no]; nn];
    for piece in breaks.windows(2) {
        let (a, b) = (piece[0], piece[1]);
        for (x, w) in nodes.iter().zip(&weights) {
            // Map the node from [−1, 1] to [a, b].
            let s = 0.5 * (a + b) + 0.5 * (b - a) * x;
            let w = 0.5 * (b - a) * w;
            let vn = basis_f64(new, new_div, s);
            let vo = basis_f64(old, old_div, s);
            for i in 0..nn {
                for j in 0..nn {
                    g[i][j] += w * vn[i] * vn[j];
                }
                for j in 0..no {
                    m[i][j] += w * vn[i] * vo[j];
                }
            }
        }
    }
    solve(g, m)
}

/// Solves G·X = M for symmetric positive definite G (Cholesky).
fn solve(mut g: Vec<Vec<f64>>, mut m: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let n = g.len();
    for j in 0..n {
        for k in 0..j {
            let f = g[j][k];
            for i in j..n {
                g[i][j] -= g[i][k] * f;
            }
        }
        let d = g[j][j].max(1e-300).sqrt();
        for row in g.iter_mut().skip(j) {
            row[j] /= d;
        }
    }
    let cols = m[0].len();
    for c in 0..cols {
        // Forward then backward substitution, column by column.
        for i in 0..n {
            let mut v = m[i][c];
            for k in 0..i {
                v -= g[i][k] * m[k][c];
            }
            m[i][c] = v / g[i][i];
        }
        for i in (0..n).rev() {
            let mut v = m[i][c];
            for k in i + 1..n {
                v -= g[k][i] * m[k][c];
            }
            m[i][c] = v / g[i][i];
        }
    }
    m
}

/// All basis values of an axis at `s`, in double precision.
fn basis_f64(basis: AxisBasis, divisions: u32, s: f64) -> Vec<f64> {
    let count = divisions as usize + 1;
    let p = basis.degree(divisions) as usize;
    let spans = basis.span_count(divisions) as usize;
    let knot = |i: usize| ((i as f64 - p as f64) / spans as f64).clamp(0.0, 1.0);
    let cell = ((s.clamp(0.0, 1.0) * spans as f64) as usize).min(spans - 1);
    let span = cell + p;
    // Cox–de Boor (Bernstein is the B-spline without interior knots).
    let mut n = vec![0.0; p + 1];
    if p <= crate::MAX_BSPLINE_DEGREE as usize {
        crate::recurrence::cox_de_boor(p, span, knot, s, &mut n, None);
    } else {
        crate::recurrence::bernstein_triangle(p, s.clamp(0.0, 1.0), &mut n, None);
    }
    let mut out = vec![0.0; count];
    out[cell..cell + p + 1].copy_from_slice(&n);
    out
}

/// `count`-point Gauss–Legendre nodes and weights on [−1, 1] (Newton on P_count).
fn gauss_legendre(count: usize) -> (Vec<f64>, Vec<f64>) {
    let mut nodes = vec![0.0; count];
    let mut weights = vec![0.0; count];
    for i in 0..count {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (count as f64 + 0.5)).cos();
        for _ in 0..100 {
            let (p, dp) = legendre(count, x);
            let dx = p / dp;
            x -= dx;
            if dx.abs() < 1e-15 {
                break;
            }
        }
        let (_, dp) = legendre(count, x);
        nodes[i] = x;
        weights[i] = 2.0 / ((1.0 - x * x) * dp * dp);
    }
    (nodes, weights)
}

/// P_n(x) and P_n'(x) by the three-term recurrence.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    if n == 0 {
        return (1.0, 0.0);
    }
    for k in 2..=n {
        let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
        p0 = p1;
        p1 = p2;
    }
    let dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
    (p1, dp)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Frame;

    fn bent() -> Lattice {
        let f = Frame::from_aabb(Vec3::new(-1.0, 0.0, 2.0), Vec3::new(1.0, 3.0, 4.0)).unwrap();
        let mut l = Lattice::new(f, UVec3::new(1, 2, 3)).unwrap();
        for (i, p) in l.points_mut().iter_mut().enumerate() {
            let f = i as f32;
            *p += Vec3::new((f * 0.7).sin(), (f * 1.3).cos(), (f * 0.4).sin()) * 0.4;
        }
        l
    }

    fn max_difference(a: &Lattice, b: &Lattice) -> f32 {
        let mut worst = 0.0f32;
        for i in 0..=10 {
            for j in 0..=10 {
                for k in 0..=10 {
                    let stu = Vec3::new(i as f32, j as f32, k as f32) / 10.0;
                    let x = a.frame().world(stu);
                    worst = worst.max((a.deform_point(x) - b.deform_point(x)).length());
                }
            }
        }
        worst
    }

    #[test]
    fn bernstein_degree_elevation_keeps_the_shape() {
        let l = bent();
        let up = l
            .resampled(UVec3::new(3, 4, 5), [AxisBasis::Bernstein; 3])
            .unwrap();
        assert!(max_difference(&l, &up) < 1e-5);
        // A rest lattice stays at rest.
        let rest = Lattice::new(*l.frame(), UVec3::ONE).unwrap();
        let r = rest
            .resampled(UVec3::splat(4), [AxisBasis::Bernstein; 3])
            .unwrap();
        for (p, q) in r.points().iter().zip(r.rest_points()) {
            assert!((*p - *q).length() < 1e-5);
        }
    }

    #[test]
    fn a_bspline_containing_the_polynomials_is_exact() {
        let l = bent();
        let b = AxisBasis::CUBIC_BSPLINE;
        let up = l.resampled(UVec3::new(4, 5, 6), [b; 3]).unwrap();
        assert!(max_difference(&l, &up) < 1e-4);
    }

    #[test]
    fn reducing_divisions_is_a_close_fit() {
        let l = bent();
        let down = l
            .resampled(UVec3::new(1, 1, 2), [AxisBasis::Bernstein; 3])
            .unwrap();
        let err = max_difference(&l, &down);
        assert!(err > 1e-4, "{err}: a real fit, not an exact one");
        // The L² projection: the residual F − G is orthogonal to every basis function of
        // the new space over the box, ∫ (F − G)·B_a = 0 (Gauss–Legendre, 4 nodes per axis:
        // exact here, the integrands are of degree ≤ 5 per axis), by the literal f64 map.
        use crate::reference::literal::{literal_basis, literal_map_stu};
        let nodes = [
            (0.5 - 0.430_568_155_797_026_3, 0.173_927_422_568_726_9),
            (0.5 - 0.169_990_521_792_428_1, 0.326_072_577_431_273_1),
            (0.5 + 0.169_990_521_792_428_1, 0.326_072_577_431_273_1),
            (0.5 + 0.430_568_155_797_026_3, 0.173_927_422_568_726_9),
        ];
        let d = down.divisions();
        let mut inner = vec![glam::DVec3::ZERO; down.point_count()];
        let mut scale = 0.0f64;
        for (s, ws) in nodes {
            for (t, wt) in nodes {
                for (u, wu) in nodes {
                    let stu = glam::DVec3::new(s, t, u);
                    let r = literal_map_stu(&l, stu) - literal_map_stu(&down, stu);
                    scale = scale.max(r.length());
                    let b: Vec<Vec<f64>> = (0..3)
                        .map(|a| literal_basis(AxisBasis::Bernstein, d[a], stu[a]))
                        .collect();
                    for (n, acc) in inner.iter_mut().enumerate() {
                        let ijk = down.ijk_of(n);
                        let basis =
                            b[0][ijk.x as usize] * b[1][ijk.y as usize] * b[2][ijk.z as usize];
                        *acc += r * basis * ws * wt * wu;
                    }
                }
            }
        }
        let worst = inner.iter().map(|v| v.length()).fold(0.0, f64::max);
        assert!(
            worst < 1e-6 * scale,
            "∫ residual·B = {worst} (residual up to {scale})"
        );
    }

    /// A weight bump fitted by fewer points: some fitted weights come out ≤ 0 and are
    /// clamped, and each point is the fitted numerator over its own clamped weight (not
    /// over the weight before clamping), so point and weight stay one homogeneous pair.
    #[test]
    fn clamped_weights_keep_their_points_consistent() {
        let mut l = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::new(7, 1, 1)).unwrap();
        let w: Vec<f32> = (0..l.point_count())
            .map(|i| {
                if (3..=4).contains(&(i / 4)) {
                    100.0
                } else {
                    0.01
                }
            })
            .collect();
        l.set_weights(Some(w)).unwrap();
        for (i, p) in l.points_mut().iter_mut().enumerate() {
            p.y += if (i / 4) % 2 == 0 { 0.3 } else { -0.3 };
        }
        let r = l
            .resampled(UVec3::new(2, 1, 1), [AxisBasis::Bernstein; 3])
            .unwrap();
        let w = r.weights().unwrap();
        let max = w.iter().cloned().fold(0.0, f32::max);
        let clamped = w.iter().filter(|x| **x <= max * 1.001e-3).count();
        assert!(clamped > 0, "the example must clamp a weight: {w:?}");
        // Each point with its weight is exactly the fitted homogeneous numerator.
        let maps: [Vec<Vec<f64>>; 3] = std::array::from_fn(|a| {
            axis_map(
                l.bases()[a],
                l.divisions()[a],
                r.bases()[a],
                r.divisions()[a],
            )
        });
        let old: Vec<[f64; 4]> = l
            .points()
            .iter()
            .zip(l.weights().unwrap())
            .map(|(p, w)| {
                let w = *w as f64;
                [p.x as f64 * w, p.y as f64 * w, p.z as f64 * w, w]
            })
            .collect();
        let fitted = apply_tensor(&old, l.point_dims(), r.point_dims(), &maps);
        for ((p, w), h) in r.points().iter().zip(w).zip(&fitted) {
            assert!(p.is_finite());
            for c in 0..3 {
                let got = p[c] as f64 * *w as f64;
                assert!(
                    (got - h[c]).abs() <= 1e-5 * h[c].abs().max(1.0),
                    "{got} vs {}",
                    h[c]
                );
            }
        }
        for k in 0..=10 {
            let x = Vec3::new(k as f32 / 10.0, 0.5, 0.5);
            assert!(r.deform_point(x).is_finite());
        }
    }

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        let (x, w) = gauss_legendre(5);
        // ∫_{−1}^{1} t^8 dt = 2/9, degree 8 ≤ 2·5 − 1.
        let v: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(8)).sum();
        assert!((v - 2.0 / 9.0).abs() < 1e-14);
    }
}
