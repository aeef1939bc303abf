//! The univariate bases along one lattice axis: Bernstein polynomials (the paper's eq. 3),
//! clamped uniform B-splines, and Blender's lattice interpolations.
//!
//! These scalar functions are the readable reference (the recurrences themselves live in
//! `recurrence.rs`, shared with the f64 refitting); the batch kernel in `kernel/`
//! evaluates the same recurrences for sixteen points at a time.

use crate::blender::interp::axis as blender_axis;

/// The most divisions (l, m or n) one axis may have. Blender caps its lattice at 64
/// points per axis; 64 divisions (65 points) is a degree-64 polynomial, still accurate
/// with the recurrences used here, while the control grid is already 274 625 points.
pub const MAX_DIVISIONS: u32 = 64;

/// The highest B-spline degree offered per axis.
pub const MAX_BSPLINE_DEGREE: u32 = 5;

/// The basis used along one lattice axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum AxisBasis {
    /// Bernstein polynomials of degree l (the paper's eq. 3): every control point on the
    /// axis influences every point in the lattice (global control). Rest points sit at
    /// i/l (eq. 2).
    #[default]
    Bernstein,
    /// A clamped B-spline of the given degree with uniform interior knots: local control,
    /// C^(degree−1) smooth. Rest points sit at the Greville abscissae of the knot vector,
    /// which makes an undeformed lattice the exact identity (linear precision), keeps the
    /// boundary control points on the lattice faces, and makes `degree == l` coincide with
    /// Bernstein exactly. The price is that rest points near the ends are closer together
    /// than i/l; Blender's alternative (a uniform grid with phantom end points) keeps
    /// spacing regular but lets no control point sit on the boundary.
    BSpline {
        /// Polynomial degree, 1..=[`MAX_BSPLINE_DEGREE`] and at most the axis' divisions.
        degree: u32,
    },
    /// Blender's lattice along this axis (see [`crate::blender`]): `divisions + 1` points
    /// on a regular grid, each cell a blend of the points around it with the indices
    /// clamped at the ends, applied as displacements from the rest grid. The frame spans
    /// one cell beyond the first and last point on each side (rest point i sits at
    /// (i + 1)/(divisions + 2)), where Blender's weights stop changing. The only basis that
    /// allows 0 divisions (one point: weight 1 everywhere).
    Blender(crate::blender::Interpolation),
}

impl AxisBasis {
    /// A cubic B-spline, the usual choice for local control.
    pub const CUBIC_BSPLINE: Self = Self::BSpline { degree: 3 };

    /// Polynomial degree along an axis with `divisions` segments.
    #[inline]
    pub fn degree(self, divisions: u32) -> u32 {
        match self {
            Self::Bernstein => divisions,
            Self::BSpline { degree } => degree,
            Self::Blender(kind) => kind.degree(),
        }
    }

    /// Number of polynomial pieces (knot spans) along the axis: 1 for Bernstein. A degree
    /// above the divisions (which [`AxisBasis::validate`] refuses) counts as one span
    /// rather than underflowing.
    #[inline]
    pub fn span_count(self, divisions: u32) -> u32 {
        if let Self::Blender(_) = self {
            return blender_axis::spans(divisions + 1);
        }
        (divisions + 1)
            .saturating_sub(self.degree(divisions))
            .max(1)
    }

    /// Entries along the axis in the control net the kernel evaluates: the
    /// `divisions + 1` control points, except on a Blender axis, whose row is laid out
    /// with its end points repeated as Blender's clamped indices read them (span c reads
    /// entries c ..= c + degree). A shader that evaluates spans this way (bevy_ffd's)
    /// uploads this net.
    #[inline]
    pub fn net_count(self, divisions: u32) -> u32 {
        match self {
            Self::Blender(kind) => blender_axis::net_count(kind, divisions + 1),
            _ => divisions + 1,
        }
    }

    /// The control point behind entry `v` of the kernel's net ([`AxisBasis::net_count`]).
    #[inline]
    pub fn point_of_entry(self, divisions: u32, v: u32) -> u32 {
        match self {
            Self::Blender(kind) => blender_axis::point_of(kind, divisions + 1, v),
            _ => v,
        }
    }

    /// The entries of the kernel's net behind control point `i`, consecutive.
    #[inline]
    pub(crate) fn entries_of_point(self, divisions: u32, i: u32) -> std::ops::RangeInclusive<u32> {
        match self {
            Self::Blender(kind) => blender_axis::entries_of(kind, divisions + 1, i),
            _ => i..=i,
        }
    }

    /// Checks the degree against the divisions.
    ///
    /// # Errors
    /// [`FfdError::InvalidDegree`](crate::FfdError::InvalidDegree) for a B-spline degree of
    /// 0, above [`MAX_BSPLINE_DEGREE`](crate::MAX_BSPLINE_DEGREE) or above `divisions`.
    pub fn validate(self, axis: usize, divisions: u32) -> Result<(), crate::FfdError> {
        match self {
            Self::Bernstein | Self::Blender(_) => Ok(()),
            Self::BSpline { degree } => {
                if degree == 0 || degree > MAX_BSPLINE_DEGREE || degree > divisions {
                    Err(crate::FfdError::InvalidDegree {
                        axis,
                        degree,
                        divisions,
                    })
                } else {
                    Ok(())
                }
            }
        }
    }

    /// Knot `index` of the clamped uniform knot vector (degree + 1 zeros, evenly spaced
    /// interior knots, degree + 1 ones; divisions + degree + 2 knots in all).
    #[inline]
    pub fn knot(self, divisions: u32, index: u32) -> f32 {
        let p = self.degree(divisions) as f32;
        let spans = self.span_count(divisions) as f32;
        ((index as f32 - p) / spans).clamp(0.0, 1.0)
    }

    /// The parameter of rest control point `i`: i/l for Bernstein (eq. 2), the Greville
    /// abscissa (t_{i+1} + … + t_{i+p}) / p for B-splines. With these, Σ_i ξ_i N_i(s) = s,
    /// so the rest lattice maps every point to itself.
    pub fn rest_parameter(self, divisions: u32, i: u32) -> f32 {
        match self {
            Self::Bernstein => i as f32 / divisions as f32,
            // One cell of margin on each side: the grid coordinate u = s·(l + 2) − 1.
            Self::Blender(_) => (i + 1) as f32 / (divisions + 2) as f32,
            Self::BSpline { degree } => {
                let sum: f32 = (1..=degree).map(|r| self.knot(divisions, i + r)).sum();
                sum / degree as f32
            }
        }
    }

    /// The knot span (cell) that contains `s`, clamped into [0, 1]: 0 for Bernstein.
    #[inline]
    pub fn cell(self, divisions: u32, s: f32) -> u32 {
        let spans = self.span_count(divisions);
        // s = 1 belongs to the last span, not one past it.
        ((s.clamp(0.0, 1.0) * spans as f32) as u32).min(spans - 1)
    }

    /// All `divisions + 1` basis values at `s` (zeros outside the support) and, if asked,
    /// their derivatives d/ds. `s` is clamped into [0, 1].
    ///
    /// # Panics
    /// If `values` (or `derivs`) holds fewer than `divisions + 1` numbers, if `divisions`
    /// exceeds [`MAX_DIVISIONS`], or if the basis is not valid for `divisions` (see
    /// [`AxisBasis::validate`]; a [`Lattice`](crate::Lattice) never holds such a basis).
    pub fn evaluate(self, divisions: u32, s: f32, values: &mut [f32], derivs: Option<&mut [f32]>) {
        let count = divisions as usize + 1;
        let values = &mut values[..count];
        values.fill(0.0);
        let s = s.clamp(0.0, 1.0);
        let p = self.degree(divisions) as usize;
        let first = self.cell(divisions, s) as usize;
        let mut v = [0.0f32; MAX_DIVISIONS as usize + 1];
        let mut d = [0.0f32; MAX_DIVISIONS as usize + 1];
        match self {
            Self::Bernstein => bernstein_all(divisions, s, &mut v, Some(&mut d)),
            Self::BSpline { .. } => bspline_nonzero(self, divisions, s, &mut v, Some(&mut d)),
            Self::Blender(kind) => {
                return blender_evaluate(kind, divisions, s, values, derivs);
            }
        }
        values[first..first + p + 1].copy_from_slice(&v[..p + 1]);
        if let Some(derivs) = derivs {
            let derivs = &mut derivs[..count];
            derivs.fill(0.0);
            derivs[first..first + p + 1].copy_from_slice(&d[..p + 1]);
        }
    }
}

/// [`AxisBasis::evaluate`] on a Blender axis: the cell's weights, each added to the
/// point its clamped index names (`values` already zeroed).
fn blender_evaluate(
    kind: crate::blender::Interpolation,
    divisions: u32,
    s: f32,
    values: &mut [f32],
    derivs: Option<&mut [f32]>,
) {
    let spans = blender_axis::spans(divisions + 1);
    let c = AxisBasis::Blender(kind).cell(divisions, s);
    let t = s as f64 * spans as f64 - c as f64;
    let (w, dw) = kind.cell_weights(t);
    let p = kind.degree() as usize;
    let mut derivs = derivs.map(|d| {
        let d = &mut d[..divisions as usize + 1];
        d.fill(0.0);
        d
    });
    for r in 0..=p {
        // Span c reads virtual entries c + r.
        let i = blender_axis::point_of(kind, divisions + 1, c + r as u32) as usize;
        values[i] += w[r] as f32;
        if let Some(d) = derivs.as_deref_mut() {
            d[i] += (dw[r] * spans as f64) as f32;
        }
    }
}

/// All Bernstein polynomials B_i^n(t), i = 0..=n, by the de Casteljau triangle
/// B_i^k = (1−t)·B_i^(k−1) + t·B_(i−1)^(k−1). No factorials, so degree 64 is as accurate
/// as degree 3. Derivatives use B_i^n' = n·(B_(i−1)^(n−1) − B_i^(n−1)).
///
/// # Panics
/// If `values` (or `derivs`) holds fewer than `n + 1` numbers.
pub fn bernstein_all(n: u32, t: f32, values: &mut [f32], derivs: Option<&mut [f32]>) {
    crate::recurrence::bernstein_triangle(n as usize, t, values, derivs);
}

/// One Bernstein polynomial B_i^n(t) = C(n, i) t^i (1−t)^(n−i), through the same stable
/// triangle as [`bernstein_all`]; 0 for i > n.
///
/// # Panics
/// If `n` exceeds [`MAX_DIVISIONS`] (64).
pub fn bernstein(n: u32, i: u32, t: f32) -> f32 {
    assert!(
        n <= MAX_DIVISIONS,
        "bernstein: degree {n} exceeds MAX_DIVISIONS ({MAX_DIVISIONS})"
    );
    if i > n {
        return 0.0;
    }
    let mut v = [0.0f32; MAX_DIVISIONS as usize + 1];
    bernstein_all(n, t, &mut v, None);
    v[i as usize]
}

/// The degree + 1 B-spline basis functions that are non-zero at `s` (Cox–de Boor, in the
/// triangular form of Piegl & Tiller's *The NURBS Book*, A2.2), first one = the cell
/// index, and their derivatives from the degree − 1 row.
///
/// # Panics
/// If `values` (or `derivs`) holds fewer than degree + 1 numbers, or if the degree
/// exceeds [`MAX_BSPLINE_DEGREE`]. A degree above `divisions`, which
/// [`AxisBasis::validate`] refuses, gives meaningless values.
pub fn bspline_nonzero(
    basis: AxisBasis,
    divisions: u32,
    s: f32,
    values: &mut [f32],
    derivs: Option<&mut [f32]>,
) {
    let p = basis.degree(divisions) as usize;
    assert!(
        p <= MAX_BSPLINE_DEGREE as usize,
        "bspline_nonzero: degree {p} exceeds MAX_BSPLINE_DEGREE ({MAX_BSPLINE_DEGREE})"
    );
    let s = s.clamp(0.0, 1.0);
    let span = basis.cell(divisions, s) as usize + p;
    let knot = |i: usize| basis.knot(divisions, i as u32);
    crate::recurrence::cox_de_boor(p, span, knot, s, values, derivs);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn binomial(n: u32, k: u32) -> f64 {
        (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
    }

    #[test]
    fn bernstein_matches_closed_form_up_to_degree_64() {
        for n in [1u32, 3, 7, 20, 64] {
            for &t in &[0.0f32, 0.1, 0.37, 0.5, 0.9, 1.0] {
                for i in 0..=n {
                    let exact = binomial(n, i)
                        * (t as f64).powi(i as i32)
                        * (1.0 - t as f64).powi((n - i) as i32);
                    let got = bernstein(n, i, t) as f64;
                    assert!(
                        (got - exact).abs() < 2e-6,
                        "n={n} i={i} t={t}: {got} vs {exact}"
                    );
                }
            }
        }
    }

    #[test]
    fn bspline_of_full_degree_is_bernstein() {
        for l in 1..=5u32 {
            let b = AxisBasis::BSpline { degree: l };
            for &s in &[0.0f32, 0.2, 0.5, 0.77, 1.0] {
                let (mut v1, mut d1) = ([0.0; 65], [0.0; 65]);
                let (mut v2, mut d2) = ([0.0; 65], [0.0; 65]);
                b.evaluate(l, s, &mut v1, Some(&mut d1));
                AxisBasis::Bernstein.evaluate(l, s, &mut v2, Some(&mut d2));
                for i in 0..=l as usize {
                    assert!((v1[i] - v2[i]).abs() < 1e-6);
                    assert!((d1[i] - d2[i]).abs() < 1e-4, "l={l} s={s} i={i}");
                }
            }
        }
    }

    #[test]
    fn greville_points_of_cubic_on_seven_divisions() {
        let b = AxisBasis::CUBIC_BSPLINE;
        let xi: Vec<f32> = (0..=7).map(|i| b.rest_parameter(7, i)).collect();
        let expect = [0.0, 1.0 / 15.0, 0.2, 0.4, 0.6, 0.8, 14.0 / 15.0, 1.0];
        for (a, e) in xi.iter().zip(expect) {
            assert!((a - e).abs() < 1e-6, "{xi:?}");
        }
    }

    #[test]
    fn degree_validation() {
        let refused = |degree, axis, divisions| {
            assert_eq!(
                AxisBasis::BSpline { degree }.validate(axis, divisions),
                Err(crate::FfdError::InvalidDegree {
                    axis,
                    degree,
                    divisions
                })
            );
        };
        refused(4, 0, 3); // above the divisions
        refused(0, 1, 3); // zero
        refused(6, 2, 9); // above MAX_BSPLINE_DEGREE
        assert_eq!(AxisBasis::BSpline { degree: 3 }.validate(0, 3), Ok(()));
        assert_eq!(AxisBasis::Bernstein.validate(0, 64), Ok(()));
    }

    #[test]
    fn a_degree_above_the_divisions_does_not_underflow() {
        let b = AxisBasis::BSpline { degree: 4 };
        assert_eq!(
            b.validate(0, 2),
            Err(crate::FfdError::InvalidDegree {
                axis: 0,
                degree: 4,
                divisions: 2
            })
        );
        assert_eq!(b.span_count(2), 1);
        assert_eq!(b.cell(2, 0.7), 0);
        assert_eq!(b.knot(2, 0), 0.0);
        assert_eq!(b.knot(2, 8), 1.0);
    }
}
