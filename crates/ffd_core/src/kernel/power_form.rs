//! Eq. (3) in power form on each cell, evaluated by Horner's rule.
//!
//! On one cell (the whole box for Bernstein axes, one knot span per axis for B-splines)
//! eq. (3) is a polynomial of degree (l, m, n). Written in powers of the centred cell
//! parameters x, y, z ∈ [−½, ½] (x = s − ½ for Bernstein, s·spans − c − ½ on span c),
//!
//!   Σ_ijk B_i(s) B_j(t) B_k(u) Q_ijk = Σ_abc A_abc x^a y^b z^c,
//!
//! with A_abc = Σ_ijk M_ia M'_jb M''_kc Q_ijk, where M_ia is the coefficient of x^a in
//! the i-th basis function that is non-zero on the cell: B_i^l(x + ½) =
//! C(l, i) (½ + x)^i (½ − x)^(l−i) for Bernstein, the span's polynomial
//! ([`super::span_poly`]) for B-splines. The coefficients are computed per plan (in
//! f64), so a chunk evaluates no basis functions at all, and Horner's rule contracts
//! each axis with l multiply-adds instead of l + 1: for a cubic cell, 48 + 12 + 3 per
//! component instead of 64 + 16 + 4, and derivatives come from the same chains.
//! Centring halves |x|, which keeps the power form's rounding within a few ulps of the
//! Bernstein sum's at the degrees it is used at ([`MAX_POWER_DEGREE`]); higher
//! Bernstein degrees use the basis functions (the power basis is ill-conditioned there).
//! An undeformed lattice has Q = 0, so A = 0 and nothing moves, bit for bit.

use super::arr3;
use super::contract::Eq3Sums;
use super::simd::SumLanes;

/// The highest degree per axis evaluated in power form.
pub(crate) const MAX_POWER_DEGREE: usize = 5;

/// The coefficients of one axis's basis functions on each cell in powers of the centred
/// cell parameter: `[cell][r][e]` is the coefficient of x^e in the r-th function that
/// is non-zero there.
pub(crate) type AxisInPowers = Vec<[[f64; P1]; P1]>;

/// Entries per axis: degree 5, so six.
const P1: usize = MAX_POWER_DEGREE + 1;

/// Bernstein of degree `n`: one cell, B_k^n(x + ½) = C(n, k) (½ + x)^k (½ − x)^(n−k).
pub(crate) fn bernstein_in_powers(n: usize) -> AxisInPowers {
    let mut m = [[0.0; P1]; P1];
    for (k, row) in m.iter_mut().enumerate().take(n + 1) {
        // Multiplied out one factor at a time.
        row[0] = crate::recurrence::binomial(n, k);
        for f in 0..n {
            let sign = if f < k { 1.0 } else { -1.0 };
            for e in (0..=f).rev() {
                row[e + 1] += sign * row[e];
                row[e] *= 0.5;
            }
        }
    }
    vec![m]
}

/// B-spline spans: each span polynomial in x ∈ [0, 1] shifted to x − ½ (Taylor shift,
/// Σ_e c_e (y + ½)^e = Σ_f y^f Σ_(e≥f) C(e, f) 2^(f−e) c_e).
pub(crate) fn spans_in_powers(spans: Vec<[[f64; P1]; P1]>) -> AxisInPowers {
    spans
        .into_iter()
        .map(|span| {
            span.map(|c| {
                let mut out = [0.0; P1];
                for (e, ce) in c.iter().enumerate() {
                    let mut binom = 1.0; // C(e, f), f from 0 up
                    for (f, o) in out.iter_mut().enumerate().take(e + 1) {
                        *o += binom * 0.5f64.powi((e - f) as i32) * ce;
                        binom = binom * (e - f) as f64 / (f + 1) as f64;
                    }
                }
                out
            })
        })
        .collect()
}

/// The power-form coefficients A_abc of eq. (3) on some cells of a lattice of degrees
/// `degrees`, each `COORDS` wide (3: displacements, 4: homogeneous points).
pub(crate) struct PowerForm<const COORDS: usize> {
    degrees: [usize; 3],
    /// Spans per axis (1 for Bernstein): d/ds = spans · d/dx.
    spans: [f32; 3],
    /// Coefficients per cell, (l + 1)(m + 1)(n + 1).
    per_cell: usize,
    /// Cell by cell, in the order asked for (the cell's "slot"); within one, A_abc at
    /// a·(m + 1)(n + 1) + b·(n + 1) + c.
    coefficients: Vec<[f32; COORDS]>,
}

impl<const COORDS: usize> PowerForm<COORDS> {
    /// No cells yet, for a lattice of `degrees` with `spans` cells per axis.
    pub(crate) fn new(degrees: [usize; 3], spans: [u32; 3]) -> Self {
        Self {
            degrees,
            spans: spans.map(|s| s as f32),
            per_cell: degrees.iter().map(|d| d + 1).product(),
            coefficients: Vec::new(),
        }
    }

    /// Replaces the cells with `cells` (slot = index in `cells`): A = M ×_s M' ×_t M'' ×_u Q
    /// on each, from the control net `q` (flat index i·stride_i + j·stride_j + k), whose
    /// cell c starts at control point c on B-spline axes and 0 on Bernstein ones.
    pub(crate) fn set_cells(
        &mut self,
        axes: [&AxisInPowers; 3],
        bspline: [bool; 3],
        q: &[[f32; COORDS]],
        strides: [usize; 2],
        cells: &[[u32; 3]],
    ) {
        self.coefficients.clear();
        self.coefficients
            .resize(cells.len() * self.per_cell, [0.0; COORDS]);
        let len = self.degrees.map(|d| d + 1);
        let convert = |work: &mut Work<COORDS>, (out, cell): (&mut [[f32; COORDS]], &[u32; 3])| {
            let first = std::array::from_fn(|a| if bspline[a] { cell[a] as usize } else { 0 });
            let m = std::array::from_fn(|a| &axes[a][cell[a] as usize]);
            convert_cell(len, m, q, first, strides, out, work);
        };
        let per_cell = self.per_cell.max(1);
        #[cfg(feature = "parallel")]
        if cells.len() >= 64 {
            use rayon::prelude::*;
            let chunks = self.coefficients.par_chunks_mut(per_cell);
            chunks.zip(cells).for_each_init(Work::default, convert);
            return;
        }
        let mut work = Work::default();
        let chunks = self.coefficients.chunks_mut(per_cell);
        chunks.zip(cells).for_each(|c| convert(&mut work, c));
    }

    /// Control-net entry `ijk` changed by `delta` (ΔQ): the cells of `cells` (as given to
    /// [`PowerForm::set_cells`]) that it reaches are updated in place. A is linear in Q,
    /// so A_abc += M_ia M'_jb M''_kc ΔQ, with (i, j, k) the entry's index within the cell;
    /// each sum in f64, rounded to f32 once per update (a rebuilt form rounds once in
    /// all, so they differ by about an ulp of A per update).
    pub(crate) fn add_entry(
        &mut self,
        axes: [&AxisInPowers; 3],
        bspline: [bool; 3],
        cells: &[[u32; 3]],
        ijk: [usize; 3],
        delta: [f64; COORDS],
    ) {
        let len = self.degrees.map(|d| d + 1);
        let strides = [len[1] * len[2], len[2]];
        for (slot, cell) in cells.iter().enumerate() {
            // The entry's index within the cell along each axis (a cell starts at control
            // point c on B-spline axes, 0 on Bernstein ones), if it is in the cell.
            let mut r = [0; 3];
            let inside = (0..3).all(|a| {
                let first = if bspline[a] { cell[a] as usize } else { 0 };
                r[a] = ijk[a].wrapping_sub(first);
                r[a] < len[a]
            });
            if !inside {
                continue;
            }
            let [mi, mj, mk] = [0, 1, 2].map(|a| &axes[a][cell[a] as usize][r[a]]);
            let out = &mut self.coefficients[slot * self.per_cell..][..self.per_cell];
            for a in 0..len[0] {
                for b in 0..len[1] {
                    let ab = mi[a] * mj[b];
                    for c in 0..len[2] {
                        let w = ab * mk[c];
                        let o = &mut out[a * strides[0] + b * strides[1] + c];
                        for (o, d) in o.iter_mut().zip(delta) {
                            *o = (f64::from(*o) + w * d) as f32;
                        }
                    }
                }
            }
        }
    }

    /// Heap bytes held.
    pub(crate) fn heap_bytes(&self) -> usize {
        self.coefficients.capacity() * COORDS * 4
    }

    /// The coefficients of slot `slot`, if there is one.
    #[inline(always)]
    pub(crate) fn cell(&self, slot: u32) -> Option<&[[f32; COORDS]]> {
        let start = slot as usize * self.per_cell;
        self.coefficients.get(start..start + self.per_cell)
    }

    /// Eq. (3) and, with `DERIVS`, its partial derivatives along s, t and u, at the
    /// clamped local coordinates `stu` of a chunk in cell `cell`, from that cell's
    /// coefficients `coefficients` ([`PowerForm::cell`]).
    #[inline(always)]
    pub(crate) fn sums<S: SumLanes, const DERIVS: bool>(
        &self,
        coefficients: &[[f32; COORDS]],
        cell: [u32; 3],
        stu: [S::V; 3],
    ) -> Eq3Sums<S, COORDS> {
        // x = s·spans − c − ½ (eq. 3 on the cell, centred).
        let [x, y, z] = arr3!(|a| S::fma(
            stu[a],
            S::splat(self.spans[a]),
            S::splat(-(cell[a] as f32) - 0.5)
        ));
        let [l, m, n] = self.degrees;
        let (stride_a, stride_b) = ((m + 1) * (n + 1), n + 1);
        let zero = [S::splat(0.0); COORDS];
        // Horner's rule along s over a, from the top power down: [value, ∂s, ∂t, ∂u].
        let mut over_a = [zero; 4];
        for a in (0..=l).rev() {
            // Along t over b, for this a: [value, ∂t, ∂u].
            let mut over_b = [zero; 3];
            for b in (0..=m).rev() {
                let row = &coefficients[a * stride_a + b * stride_b..][..n + 1];
                let (v, dz) = horner_z::<S, COORDS, DERIVS>(row, z);
                if b == m {
                    over_b = [v, zero, dz];
                    continue;
                }
                for c in 0..COORDS {
                    if DERIVS {
                        over_b[1][c] = S::fma(over_b[1][c], y, over_b[0][c]);
                        over_b[2][c] = S::fma(over_b[2][c], y, dz[c]);
                    }
                    over_b[0][c] = S::fma(over_b[0][c], y, v[c]);
                }
            }
            if a == l {
                over_a = [over_b[0], zero, over_b[1], over_b[2]];
                continue;
            }
            for c in 0..COORDS {
                if DERIVS {
                    over_a[1][c] = S::fma(over_a[1][c], x, over_a[0][c]);
                    over_a[2][c] = S::fma(over_a[2][c], x, over_b[1][c]);
                    over_a[3][c] = S::fma(over_a[3][c], x, over_b[2][c]);
                }
                over_a[0][c] = S::fma(over_a[0][c], x, over_b[0][c]);
            }
        }
        let [value, mut ds, mut dt, mut du] = over_a;
        if DERIVS {
            // ∂/∂s = spans · ∂/∂x.
            let zero = S::splat(0.0);
            for c in 0..COORDS {
                ds[c] = S::fma(ds[c], S::splat(self.spans[0]), zero);
                dt[c] = S::fma(dt[c], S::splat(self.spans[1]), zero);
                du[c] = S::fma(du[c], S::splat(self.spans[2]), zero);
            }
        }
        Eq3Sums {
            value,
            partials: [ds, dt, du],
        }
    }
}

/// One cell's A_abc (`len` coefficients per axis), one axis at a time, in f64: `m` are
/// the cell's conversion matrices, `first` its first control index per axis.
/// The two buffers [`convert_cell`] passes its entries between, kept over the cells of
/// a lattice: made per cell at their largest size (P1³ entries, 12 KiB each), zeroing
/// them cost more than converting a cubic cell.
type Work<const COORDS: usize> = [Vec<[f64; COORDS]>; 2];

fn convert_cell<const COORDS: usize>(
    len: [usize; 3],
    m: [&[[f64; P1]; P1]; 3],
    q: &[[f32; COORDS]],
    first: [usize; 3],
    [stride_i, stride_j]: [usize; 2],
    out: &mut [[f32; COORDS]],
    [a, next]: &mut Work<COORDS>,
) {
    let per_cell = len[0] * len[1] * len[2];
    let strides = [len[1] * len[2], len[2], 1];
    // Entry (i, j, k) of a cell at flat index i·strides[0] + j·strides[1] + k.
    let entries = || {
        (0..len[0])
            .flat_map(move |i| (0..len[1]).flat_map(move |j| (0..len[2]).map(move |k| [i, j, k])))
    };
    a.clear();
    a.extend(entries().map(|[i, j, k]| {
        let src = (first[0] + i) * stride_i + (first[1] + j) * stride_j + first[2] + k;
        q[src].map(f64::from)
    }));
    for axis in 0..3 {
        next.clear();
        next.resize(per_cell, [0.0f64; COORDS]);
        for (o, ijk) in next.iter_mut().zip(entries()) {
            // Entry (i, j, k) holds power e = ijk[axis] along `axis`: Σ_r M_re · a[.. r ..].
            let e = ijk[axis];
            let base = ijk[0] * strides[0] + ijk[1] * strides[1] + ijk[2] - e * strides[axis];
            for (r, row) in m[axis].iter().enumerate().take(len[axis]) {
                let src = a[base + r * strides[axis]];
                for c in 0..COORDS {
                    o[c] += row[e] * src[c];
                }
            }
        }
        std::mem::swap(a, next);
    }
    for (o, v) in out.iter_mut().zip(a.iter()) {
        *o = v.map(|c| c as f32);
    }
}

/// Σ_c A_c z^c by Horner's rule and, with `DERIVS`, its z-derivative from the same chain.
#[inline(always)]
fn horner_z<S: SumLanes, const COORDS: usize, const DERIVS: bool>(
    row: &[[f32; COORDS]],
    z: S::V,
) -> ([S::V; COORDS], [S::V; COORDS]) {
    let top = row.len() - 1;
    let mut v = [S::splat(0.0); COORDS];
    for c in 0..COORDS {
        v[c] = S::splat(row[top][c]);
    }
    let mut d = [S::splat(0.0); COORDS];
    for e in (0..top).rev() {
        for c in 0..COORDS {
            if DERIVS {
                d[c] = if e + 1 == top {
                    v[c]
                } else {
                    S::fma(d[c], z, v[c])
                };
            }
            v[c] = S::fma(v[c], z, S::splat(row[e][c]));
        }
    }
    (v, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recurrence::bernstein_triangle;

    /// Σ_e M_ke z^e is B_k^n(z + ½) (de Casteljau), for every degree used.
    #[test]
    fn power_coefficients_are_the_bernstein_polynomials() {
        for n in 0..=MAX_POWER_DEGREE {
            let m = &bernstein_in_powers(n)[0];
            for step in 0..=20 {
                let t = step as f64 / 20.0;
                let mut want = vec![0.0; n + 1];
                bernstein_triangle(n, t, &mut want, None);
                for k in 0..=n {
                    let got: f64 = (0..=n).map(|e| m[k][e] * (t - 0.5).powi(e as i32)).sum();
                    assert!((got - want[k]).abs() < 1e-14, "n={n} k={k} t={t}");
                }
            }
        }
    }

    /// The shifted span polynomials are the B-spline functions (Cox–de Boor, f64) on
    /// each span, x − ½ for x ∈ [0, 1].
    #[test]
    fn shifted_span_polynomials_are_the_bspline_functions() {
        for p in 1..=MAX_POWER_DEGREE {
            for spans in [1u32, 2, 7] {
                let sp = spans as f64;
                let knot = |i: usize| ((i as f64 - p as f64) / sp).clamp(0.0, 1.0);
                let shifted = spans_in_powers(crate::kernel::span_poly::fit_f64(p, spans));
                for (c, m) in shifted.iter().enumerate() {
                    for step in 0..=10 {
                        let x = step as f64 / 10.0;
                        let mut want = [0.0; P1];
                        let s = (c as f64 + x) / sp;
                        crate::recurrence::cox_de_boor(p, c + p, knot, s, &mut want, None);
                        for r in 0..=p {
                            let got: f64 =
                                (0..=p).map(|e| m[r][e] * (x - 0.5).powi(e as i32)).sum();
                            assert!((got - want[r]).abs() < 1e-12, "p={p} c={c} r={r} x={x}");
                        }
                    }
                }
            }
        }
    }
}
