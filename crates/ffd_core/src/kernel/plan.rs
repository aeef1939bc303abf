//! A lattice flattened for evaluation, and eq. (3) for one chunk of sixteen points.

use glam::{Mat3, Vec3};

use super::basis_lanes::eval_axis;
use super::contract::{Eq3Sums, Lower, Upper, join_halves, sums};
use super::power_form::{
    AxisInPowers, MAX_POWER_DEGREE, PowerForm, bernstein_in_powers, spans_in_powers,
};
use super::simd::{Halves, Simd};
use super::span_poly::{self, SpanPolynomials};
use super::{LANES, Lane, MAX_TERMS, arr3, arr33};
use crate::Frame;
use crate::basis::AxisBasis;
use crate::lattice::OutsidePolicy;

/// What one axis needs to evaluate its basis.
pub(crate) struct AxisPlan {
    pub(super) basis: AxisBasis,
    pub(super) divisions: u32,
    pub(super) degree: usize,
    /// The basis on each knot span as polynomials (B-splines only).
    pub(super) spans: Vec<SpanPolynomials>,
    /// The basis on each cell in powers of the centred cell parameter (empty for
    /// Bernstein degrees above [`MAX_POWER_DEGREE`]).
    in_powers: AxisInPowers,
    /// C(n, i) and C(n−1, i) for the Bernstein basis of degree n.
    pub(super) binomial: [f32; MAX_TERMS],
    pub(super) binomial_lower: [f32; MAX_TERMS],
}

impl AxisPlan {
    fn new(basis: AxisBasis, divisions: u32) -> Self {
        let degree = basis.degree(divisions) as usize;
        let (spans, in_powers) = match basis {
            AxisBasis::Bernstein if degree <= MAX_POWER_DEGREE => {
                (Vec::new(), bernstein_in_powers(degree))
            }
            AxisBasis::Bernstein => (Vec::new(), Vec::new()),
            AxisBasis::BSpline { .. } => {
                let count = basis.span_count(divisions);
                let fitted = span_poly::fit_f64(degree, count);
                let lanes = span_poly::in_f32(degree, count, &fitted);
                (lanes, spans_in_powers(fitted))
            }
        };
        // Computed in f64: C(64, 32) ≈ 1.8·10¹⁸ is exact enough there and fits an f32.
        let binom = |n: usize, i: usize| crate::recurrence::binomial(n, i) as f32;
        let mut binomial = [0.0; MAX_TERMS];
        let mut binomial_lower = [0.0; MAX_TERMS];
        for i in 0..=degree {
            binomial[i] = binom(degree, i);
            if i < degree {
                binomial_lower[i] = binom(degree - 1, i);
            }
        }
        Self {
            basis,
            divisions,
            degree,
            spans,
            in_powers,
            binomial,
            binomial_lower,
        }
    }

    #[inline(always)]
    pub(crate) fn cell(&self, s: f32) -> u32 {
        self.basis.cell(self.divisions, s)
    }
}

/// Basis values and derivatives along one axis for a chunk: entry `r` belongs to control
/// index `first + r`.
pub(crate) struct AxisLanes {
    pub(super) first: usize,
    pub(super) count: usize,
    pub(super) val: [Lane; MAX_TERMS],
    pub(super) der: [Lane; MAX_TERMS],
}

/// Reusable per-thread buffers (about 33 KiB, too big to rebuild per chunk).
pub(crate) struct Scratch {
    axes: [AxisLanes; 3],
    /// Powers t^i and (1−t)^i for the Bernstein basis.
    pow: [[Lane; MAX_TERMS]; 2],
}

impl Scratch {
    pub(crate) fn new() -> Box<Self> {
        let axis = || AxisLanes {
            first: 0,
            count: 0,
            val: [[0.0; LANES]; MAX_TERMS],
            der: [[0.0; LANES]; MAX_TERMS],
        };
        Box::new(Self {
            axes: [axis(), axis(), axis()],
            pow: [[[0.0; LANES]; MAX_TERMS]; 2],
        })
    }
}

/// A lattice flattened for evaluation: the control net as displacements from the rest
/// grid (non-rational) or as homogeneous points (w·P, w) (NURBS).
pub(crate) struct Plan {
    axes: [AxisPlan; 3],
    /// Flat index of control point (i, j, k) is i·stride_i + j·stride_j + k.
    stride_i: usize,
    stride_j: usize,
    /// P_ijk − rest_ijk. Σ B·P_rest = X exactly (linear precision), so
    /// X_ffd = X + Σ B·(P − P_rest): an undeformed lattice moves nothing, bit for bit.
    displacements: Vec<[f32; 3]>,
    /// (w·P, w) for rational lattices, empty otherwise.
    homogeneous: Vec<[f32; 4]>,
    /// Eq. (3) in power form on the cells asked for ([`Plan::set_power_cells`]): of the
    /// displacements, or of the homogeneous points; `None` where an axis has no power
    /// form (high Bernstein degrees).
    power: (Option<PowerForm<3>>, Option<PowerForm<4>>),
    axes_matrix: Mat3,
    gradients: Mat3,
    outside: OutsidePolicy,
    /// Local coordinates this far outside [0, 1] still count as inside
    /// ([`Frame::inside_tolerance`](crate::Frame::inside_tolerance)).
    inside_tolerance: f32,
}

/// Positions and Jacobian columns of a chunk.
pub(crate) struct ChunkResult<S: Simd> {
    pub(crate) pos: [S::V; 3],
    /// Columns of J = dX_ffd/dX (only computed when derivatives were asked for).
    pub(crate) jac: [[S::V; 3]; 3],
}

impl Plan {
    /// Flattens a lattice: its frame, divisions, bases, control and rest points, weights
    /// and outside policy.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        frame: &Frame,
        d: glam::UVec3,
        bases: [AxisBasis; 3],
        points: &[Vec3],
        rest: &[Vec3],
        weights: Option<&[f32]>,
        outside: OutsidePolicy,
    ) -> Self {
        let (m1, n1) = (d.y as usize + 1, d.z as usize + 1);
        // Equal weights cancel in Σ w·B·P / Σ w·B, so such a lattice takes the
        // non-rational path and gives exactly the non-rational result.
        let weights = weights.filter(|w| w.iter().any(|&x| x != w[0]));
        let (displacements, homogeneous) = match weights {
            None => (
                points
                    .iter()
                    .zip(rest)
                    .map(|(p, r)| (*p - *r).to_array())
                    .collect(),
                Vec::new(),
            ),
            Some(w) => {
                // Only ratios matter: divide by the largest weight so w·P cannot overflow
                // and tiny weights (1e-39) are not subnormal.
                let max = w.iter().fold(0.0f32, |m, w| m.max(*w));
                (
                    Vec::new(),
                    points
                        .iter()
                        .zip(w)
                        .map(|(p, w)| {
                            let w = w / max;
                            [p.x * w, p.y * w, p.z * w, w]
                        })
                        .collect(),
                )
            }
        };
        let axes = [
            AxisPlan::new(bases[0], d.x),
            AxisPlan::new(bases[1], d.y),
            AxisPlan::new(bases[2], d.z),
        ];
        let degrees = [axes[0].degree, axes[1].degree, axes[2].degree];
        let spans = [0, 1, 2].map(|a| axes[a].in_powers.len() as u32);
        let power = if axes.iter().any(|a| a.in_powers.is_empty()) {
            (None, None)
        } else if homogeneous.is_empty() {
            (Some(PowerForm::new(degrees, spans)), None)
        } else {
            (None, Some(PowerForm::new(degrees, spans)))
        };
        Self {
            axes,
            stride_i: m1 * n1,
            stride_j: n1,
            displacements,
            homogeneous,
            power,
            axes_matrix: frame.axes(),
            gradients: frame.inverse_axes(),
            outside,
            inside_tolerance: frame.inside_tolerance(),
        }
    }

    #[inline]
    pub(crate) fn axes(&self) -> &[AxisPlan; 3] {
        &self.axes
    }

    #[inline]
    pub(crate) fn is_rational(&self) -> bool {
        !self.homogeneous.is_empty()
    }

    /// Cells of the lattice: B-spline spans per axis multiplied (1 for Bernstein).
    pub(crate) fn cell_count(&self) -> usize {
        self.axes.iter().map(|a| a.spans.len().max(1)).product()
    }

    /// Puts eq. (3) into power form on `cells`: [`Plan::evaluate`] with slot `n` then
    /// sums cell `cells[n]` by Horner's rule. Worth it for cells that many points share
    /// (the conversion costs about as much as a few chunks).
    pub(crate) fn set_power_cells(&mut self, cells: &[[u32; 3]]) {
        let axes = [0, 1, 2].map(|a| &self.axes[a].in_powers);
        let bspline = [0, 1, 2].map(|a| self.axes[a].basis != AxisBasis::Bernstein);
        let strides = self.strides();
        if let Some(p) = &mut self.power.0 {
            p.set_cells(axes, bspline, &self.displacements, strides, cells);
        }
        if let Some(p) = &mut self.power.1 {
            p.set_cells(axes, bspline, &self.homogeneous, strides, cells);
        }
    }

    /// Evaluates eq. (3) for one chunk whose points all lie in B-spline cell `cell`, in
    /// power form if that cell has power slot `slot` ([`Plan::set_power_cells`]).
    /// `stu` are the raw local coordinates (eq. 1), `x` the rest positions.
    #[inline(always)]
    pub(crate) fn evaluate<S: Simd, const DERIVS: bool>(
        &self,
        scratch: &mut Scratch,
        cell: [u32; 3],
        slot: u32,
        stu: &[Lane; 3],
        x: &[Lane; 3],
    ) -> ChunkResult<S> {
        // Points outside [0,1]³ are evaluated at the nearest parameter on the boundary.
        let stu_v = arr3!(|a| S::load(&stu[a]));
        let c = arr3!(|a| S::clamp01(stu_v[a]));
        let off_v = arr3!(|a| S::sub(stu_v[a], c[a]));
        let any_outside =
            S::any_nonzero(off_v[0]) || S::any_nonzero(off_v[1]) || S::any_nonzero(off_v[2]);
        let offset = if any_outside {
            arr3!(|a| S::store(off_v[a]))
        } else {
            [[0.0; LANES]; 3]
        };
        let power3 = self.power.0.as_ref().and_then(|p| Some((p, p.cell(slot)?)));
        let power4 = self.power.1.as_ref().and_then(|p| Some((p, p.cell(slot)?)));
        if power3.is_none() && power4.is_none() {
            for a in 0..3 {
                let c = S::store(c[a]);
                eval_axis::<S, DERIVS>(
                    &self.axes[a],
                    cell[a],
                    &c,
                    &mut scratch.pow,
                    &mut scratch.axes[a],
                );
            }
        }

        // Eq. (3), then the columns M_a = ∂(X_ffd − X)/∂a for a = s, t, u.
        let zero = S::splat(0.0);
        let mut pos;
        let mut m = [[zero; 3]; 3];
        if self.is_rational() {
            let sums = match power4 {
                Some((power, a)) => power_sums::<S, 4, DERIVS>(power, a, cell, c),
                None => sums::<S, 4, DERIVS>(&scratch.axes, &self.homogeneous, self.strides()),
            };
            // Rational eq. (3): X = Σ w·B·P / Σ w·B.
            let inv_w = S::div(S::splat(1.0), sums.value[3]);
            let f = arr3!(|r| S::mul(sums.value[r], inv_w));
            pos = f;
            if any_outside {
                // Points outside keep their offset from the boundary: X' = F(c) + A·(stu − c).
                for (a, off) in offset.iter().enumerate() {
                    let col = self.axes_matrix.col(a);
                    let off = S::load(off);
                    for r in 0..3 {
                        pos[r] = S::fma(S::splat(col[r]), off, pos[r]);
                    }
                }
            }
            if DERIVS {
                for (a, ds) in sums.partials.iter().enumerate() {
                    let col = self.axes_matrix.col(a);
                    for r in 0..3 {
                        // Quotient rule: ∂F/∂a = (∂N/∂a − F·∂W/∂a) / W, minus the rest map's A.
                        let df = S::mul(S::sub(ds[r], S::mul(f[r], ds[3])), inv_w);
                        m[a][r] = S::sub(df, S::splat(col[r]));
                    }
                }
            }
        } else {
            let sums = match power3 {
                Some((power, a)) => power_sums::<S, 3, DERIVS>(power, a, cell, c),
                None => sums::<S, 3, DERIVS>(&scratch.axes, &self.displacements, self.strides()),
            };
            // X_ffd = X + Σ B·(P − P_rest); outside, the boundary point's displacement.
            pos = arr3!(|r| S::add(S::load(&x[r]), sums.value[r]));
            if DERIVS {
                m = sums.partials;
            }
        }

        let unaffected = self.outside == OutsidePolicy::Unaffected;
        if any_outside {
            // Per-lane fix-ups, rare enough to do on arrays.
            let mut p = arr3!(|r| S::store(pos[r]));
            let mut mm = arr33!(|a, r| S::store(m[a][r]));
            for l in 0..LANES {
                let out = offset.iter().any(|o| o[l].abs() > self.inside_tolerance);
                for a in 0..3 {
                    // A clamped axis does not vary with X, so its column drops out; within
                    // the inside tolerance the point is on the (closed) box and keeps it.
                    if offset[a][l].abs() > self.inside_tolerance || (unaffected && out) {
                        for r in 0..3 {
                            mm[a][r][l] = 0.0;
                        }
                    }
                }
                if unaffected && out {
                    for r in 0..3 {
                        p[r][l] = x[r][l];
                    }
                }
            }
            pos = arr3!(|r| S::load(&p[r]));
            m = arr33!(|a, r| S::load(&mm[a][r]));
        }
        let mut jac = [[zero; 3]; 3];
        if DERIVS {
            // J = I + Σ_a M_a ⊗ ∇a, with ∇s = (T×U)/((T×U)·S) etc. (rows of the inverse frame).
            for (col, jc) in jac.iter_mut().enumerate() {
                for r in 0..3 {
                    let mut v = S::splat(if r == col { 1.0 } else { 0.0 });
                    for (a, ma) in m.iter().enumerate() {
                        v = S::fma(ma[r], S::splat(self.gradients.row(a)[col]), v);
                    }
                    jc[r] = v;
                }
            }
        }
        ChunkResult { pos, jac }
    }

    /// The weight B_i(s)·B_j(t)·B_k(u) of control point `ijk` for one chunk (eq. 3's
    /// coefficient of P_ijk), zero where the point lies outside its support or is left
    /// alone by [`OutsidePolicy::Unaffected`].
    #[inline(always)]
    pub(crate) fn weight<S: Simd>(
        &self,
        scratch: &mut Scratch,
        cell: [u32; 3],
        stu: &[Lane; 3],
        ijk: [usize; 3],
    ) -> S::V {
        let mut w = S::splat(1.0);
        let mut any_outside = false;
        let mut offset = [[0.0; LANES]; 3];
        for a in 0..3 {
            let s = S::load(&stu[a]);
            let c = S::clamp01(s);
            let off = S::sub(s, c);
            if S::any_nonzero(off) {
                any_outside = true;
                offset[a] = S::store(off);
            }
            let c = S::store(c);
            let axis = &mut scratch.axes[a];
            eval_axis::<S, false>(&self.axes[a], cell[a], &c, &mut scratch.pow, axis);
            let Some(r) = ijk[a].checked_sub(axis.first).filter(|r| *r < axis.count) else {
                return S::splat(0.0);
            };
            w = S::mul(w, S::load(&axis.val[r]));
        }
        if any_outside && self.outside == OutsidePolicy::Unaffected {
            let mut wl = S::store(w);
            for l in 0..LANES {
                if offset.iter().any(|o| o[l].abs() > self.inside_tolerance) {
                    wl[l] = 0.0;
                }
            }
            w = S::load(&wl);
        }
        w
    }

    /// True if control point `ijk` can influence B-spline cell `cell` (its support is
    /// the cells i−p..=i on each axis).
    #[inline]
    pub(crate) fn influences(&self, cell: [u32; 3], ijk: [usize; 3]) -> bool {
        (0..3).all(|a| {
            let p = self.axes[a].degree;
            let c = cell[a] as usize;
            c <= ijk[a] && ijk[a] <= c + p
        })
    }

    #[inline(always)]
    fn strides(&self) -> [usize; 2] {
        [self.stride_i, self.stride_j]
    }
}

/// [`PowerForm::sums`] on a chunk, or with derivatives on each of its halves in turn
/// where `S` says so ([`Simd::Halves`]).
#[inline(always)]
fn power_sums<S: Simd, const COORDS: usize, const DERIVS: bool>(
    power: &PowerForm<COORDS>,
    coefficients: &[[f32; COORDS]],
    cell: [u32; 3],
    stu: [S::V; 3],
) -> Eq3Sums<S, COORDS> {
    if !(DERIVS && <S::Halves as Halves<S>>::SPLIT) {
        return power.sums::<S, DERIVS>(coefficients, cell, stu);
    }
    let halves = arr3!(|a| <S::Halves as Halves<S>>::split(stu[a]));
    let lower = power.sums::<Lower<S>, DERIVS>(coefficients, cell, arr3!(|a| halves[a][0]));
    let upper = power.sums::<Upper<S>, DERIVS>(coefficients, cell, arr3!(|a| halves[a][1]));
    join_halves(lower, upper)
}
