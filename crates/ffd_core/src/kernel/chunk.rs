//! Eq. (3) for one chunk of sixteen points from a [`Plan`]: basis functions, the sums
//! (or the power form), the outside policy and the Jacobian; and one control point's
//! weight, for incremental updates.

use super::basis_lanes::{bspline_per_lane, eval_axis};
use super::contract::{CellPerLane, Eq3Sums, Lower, SharedCell, Upper, join_halves, sums};
use super::plan::{Plan, RowsAlongU, Scratch};
use super::power_form::PowerForm;
use super::simd::{Halves, Simd};
use super::{CacheAligned, LANES, Lane, arr3, arr33};
use crate::lattice::OutsidePolicy;
use glam::Vec3;

/// Positions and Jacobian columns of a chunk.
pub(crate) struct ChunkResult<S: Simd> {
    pub(crate) pos: [S::V; 3],
    /// Columns of J = dX_ffd/dX (only computed when derivatives were asked for).
    pub(crate) jac: [[S::V; 3]; 3],
}

impl Plan {
    /// Evaluates eq. (3) for one chunk whose points all lie in B-spline cell `cell`, in
    /// power form if that cell has power slot `slot` ([`Plan::set_power_cells`]). With
    /// `u_per_lane`, the points share the cell along s and t only, each in its own cell
    /// along u (`cell[2]` is ignored; needs [`Plan::set_cells_per_lane`]).
    /// `stu` are the raw local coordinates (eq. 1), `x` the rest positions.
    #[inline(always)]
    pub(crate) fn evaluate<S: Simd, const DERIVS: bool>(
        &self,
        scratch: &mut Scratch,
        cell: [u32; 3],
        slot: u32,
        u_per_lane: bool,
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
        let per_lane = self.rows_along_u(u_per_lane);
        if power3.is_none() && power4.is_none() {
            let shared_axes = if per_lane.is_some() { 2 } else { 3 };
            for a in 0..shared_axes {
                let c = S::store(c[a]);
                eval_axis::<S, DERIVS>(
                    &self.axes()[a],
                    cell[a],
                    &c,
                    &mut scratch.pow,
                    &mut scratch.axes[a],
                );
            }
            if let Some(rows) = per_lane {
                let u = &self.axes()[2];
                let c = S::store(c[2]);
                bspline_per_lane::<S, DERIVS>(
                    &rows.spans,
                    u.degree,
                    u.spans.len() as u32,
                    &c,
                    &mut scratch.axes[2],
                    &mut scratch.u_span,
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
                None => {
                    let rows = per_lane.map(|r| &r.homogeneous[..]);
                    self.basis_sums::<S, 4, DERIVS>(scratch, &self.homogeneous, rows)
                }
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
                None => {
                    let rows = per_lane.map(|r| &r.displacements[..]);
                    self.basis_sums::<S, 3, DERIVS>(scratch, &self.displacements, rows)
                }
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
        if let (true, OutsidePolicy::Falloff { distance }) = (any_outside, self.outside) {
            self.fade_outside::<S, DERIVS>(distance, &offset, x, &mut pos, &mut jac);
        }
        ChunkResult { pos, jac }
    }

    /// [`OutsidePolicy::Falloff`] on the lanes outside the box: X' = X + w·(X_f − X) and
    /// J' = I + w·(J_f − I) + (X_f − X) ⊗ ∇w, from `FollowBoundary`'s X_f and J_f, with
    /// w(d) of the distance d = |A_d·(stu − c)| to the boundary point (A_d: the distance
    /// axes), so ∇d = Σ_a (A_d,a · v / d) ∇a over the axes the point is outside on.
    #[inline(always)]
    fn fade_outside<S: Simd, const DERIVS: bool>(
        &self,
        distance: f32,
        offset: &[Lane; 3],
        x: &[Lane; 3],
        pos: &mut [S::V; 3],
        jac: &mut [[S::V; 3]; 3],
    ) {
        let mut p = arr3!(|r| S::store(pos[r]));
        let mut jj = arr33!(|c, r| S::store(jac[c][r]));
        for l in 0..LANES {
            let off = Vec3::new(offset[0][l], offset[1][l], offset[2][l]);
            if off == Vec3::ZERO {
                continue;
            }
            let v = self.distance_axes * off;
            let d = v.length();
            let (w, dw) = crate::falloff(d, distance);
            let moved = Vec3::new(p[0][l] - x[0][l], p[1][l] - x[1][l], p[2][l] - x[2][l]);
            for r in 0..3 {
                p[r][l] = x[r][l] + w * moved[r];
            }
            if DERIVS {
                let mut grad_d = Vec3::ZERO;
                if d > 0.0 {
                    for a in 0..3 {
                        if off[a] != 0.0 {
                            let along = self.distance_axes.col(a).dot(v) / d;
                            grad_d += self.gradients.row(a) * along;
                        }
                    }
                }
                let grad_w = grad_d * dw;
                for c in 0..3 {
                    for r in 0..3 {
                        let id = if r == c { 1.0 } else { 0.0 };
                        jj[c][r][l] = id + w * (jj[c][r][l] - id) + moved[r] * grad_w[c];
                    }
                }
            }
        }
        *pos = arr3!(|r| S::load(&p[r]));
        if DERIVS {
            *jac = arr33!(|c, r| S::load(&jj[c][r]));
        }
    }

    /// w(d) per lane for [`OutsidePolicy::Falloff`] (1 on lanes inside the box).
    #[inline(always)]
    fn fade_weights(&self, distance: f32, offset: &[Lane; 3]) -> Lane {
        let mut out = [1.0; LANES];
        for (l, o) in out.iter_mut().enumerate() {
            let off = Vec3::new(offset[0][l], offset[1][l], offset[2][l]);
            if off != Vec3::ZERO {
                *o = crate::falloff((self.distance_axes * off).length(), distance).0;
            }
        }
        out
    }

    /// The net row by row along u where a chunk's points differ in cell along u.
    #[inline(always)]
    fn rows_along_u(&self, u_per_lane: bool) -> Option<&RowsAlongU> {
        debug_assert!(
            !u_per_lane || self.per_lane.is_some(),
            "no set_cells_per_lane"
        );
        if u_per_lane {
            self.per_lane.as_ref()
        } else {
            None
        }
    }

    /// Eq. (3)'s sums by basis functions (in `scratch`): of `q` broadcast to every lane
    /// for a chunk in one cell, or each lane's own control points along u from `rows`
    /// ([`RowsAlongU`]) where the chunk's points differ in cell
    /// along u.
    #[inline(always)]
    fn basis_sums<S: Simd, const C: usize, const DERIVS: bool>(
        &self,
        scratch: &Scratch,
        q: &[[f32; C]],
        rows: Option<&[CacheAligned<[Lane; C]>]>,
    ) -> Eq3Sums<S, C> {
        let axes = &scratch.axes;
        match rows {
            Some(rows) => {
                let span = &scratch.u_span;
                sums::<S, C, DERIVS, _>(axes, &CellPerLane { rows, span }, self.rows_per_i)
            }
            None => {
                let along_u = SharedCell {
                    q,
                    stride_j: self.stride_j,
                    first: axes[2].first,
                };
                sums::<S, C, DERIVS, _>(axes, &along_u, self.rows_per_i)
            }
        }
    }

    /// The weight B_i(s)·B_j(t)·B_k(u) of control point `ijk` for one chunk (eq. 3's
    /// coefficient of P_ijk), zero where the point lies outside its support or is left
    /// alone by [`OutsidePolicy::Unaffected`].
    /// With `u_per_lane`, as in [`Plan::evaluate`].
    #[inline(always)]
    pub(crate) fn weight<S: Simd>(
        &self,
        scratch: &mut Scratch,
        cell: [u32; 3],
        u_per_lane: bool,
        stu: &[Lane; 3],
        ijk: [usize; 3],
    ) -> S::V {
        let mut w = S::splat(1.0);
        let mut any_outside = false;
        let mut offset = [[0.0; LANES]; 3];
        let per_lane = self.rows_along_u(u_per_lane);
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
            if let (2, Some(rows)) = (a, per_lane) {
                // Each lane's B_k(u) for k = ijk[2], zero where k is not among its cell's.
                let u = &self.axes()[2];
                let spans = u.spans.len() as u32;
                let span = &mut scratch.u_span;
                bspline_per_lane::<S, false>(&rows.spans, u.degree, spans, &c, axis, span);
                let mut b = [0.0; LANES];
                for (l, b) in b.iter_mut().enumerate() {
                    for e in u.entries(ijk[2]) {
                        let r = e.wrapping_sub(span[l] as usize);
                        if r < axis.count {
                            *b += axis.val[r][l];
                        }
                    }
                }
                w = S::mul(w, S::load(&b));
                continue;
            }
            eval_axis::<S, false>(&self.axes()[a], cell[a], &c, &mut scratch.pow, axis);
            // The point's weight along this axis: its net entries' (one, except for a
            // Blender axis's end points) that the chunk's cell reaches.
            let entries = self.axes()[a].entries(ijk[a]);
            let reached = |e: &usize| e.checked_sub(axis.first).filter(|r| *r < axis.count);
            let mut rs = entries.filter_map(|e| reached(&e));
            let Some(r) = rs.next() else {
                return S::splat(0.0);
            };
            let mut along = S::load(&axis.val[r]);
            for r in rs {
                along = S::add(along, S::load(&axis.val[r]));
            }
            w = S::mul(w, along);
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
        if let (true, OutsidePolicy::Falloff { distance }) = (any_outside, self.outside) {
            w = S::mul(w, S::load(&self.fade_weights(distance, &offset)));
        }
        w
    }

    /// True if control point `ijk` can influence B-spline cell `cell`, or any of the
    /// `more_along_u` cells after it along u (its support is the cells i−p..=i on each
    /// axis, for each net entry i it fills).
    #[inline]
    pub(crate) fn influences(&self, cell: [u32; 3], more_along_u: usize, ijk: [usize; 3]) -> bool {
        (0..3).all(|a| {
            let p = self.axes()[a].degree;
            let c = cell[a] as usize;
            let more = if a == 2 { more_along_u } else { 0 };
            // Span c reads net entries c ..= c + p; the point fills a run of entries.
            let e = self.axes()[a].entries(ijk[a]);
            c <= *e.end() && *e.start() <= c + more + p
        })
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
