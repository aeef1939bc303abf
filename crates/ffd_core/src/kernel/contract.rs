//! The sums of eq. (3), one axis at a time:
//! X = Σ_i B_i(s) [Σ_j B_j(t) [Σ_k B_k(u) Q_ijk]], innermost first.
//!
//! `Q_ijk` has `COORDS` components: the displacement P_ijk − P_rest (3) or the
//! homogeneous point (w·P, w) of a rational lattice (4). With `DERIVS`, the three partial
//! derivatives ∂/∂s, ∂/∂t, ∂/∂u come along, from the basis derivatives of each axis.
//!
//! The innermost sum reads Q_ijk along u through [`AlongU`]: the same control point for
//! every lane where a chunk's points share a cell ([`SharedCell`]), or each lane's own
//! where they share only the cell's row along u ([`CellPerLane`]).

use super::plan::AxisLanes;
use super::simd::{Halves, Simd, SumLanes};
use super::span_poly::P1;
use super::{CacheAligned, Lane, MAX_TERMS};

/// The lower half of a chunk of `S` (lanes 0..8), where it halves chunks for the sums.
pub(super) type Lower<S> = <<S as Simd>::Halves as Halves<S>>::Lower;
/// The upper half (lanes 8..16).
pub(super) type Upper<S> = <<S as Simd>::Halves as Halves<S>>::Upper;

/// Σ_ijk B_i(s) B_j(t) B_k(u) Q_ijk for a chunk and, with `DERIVS`, its partial
/// derivatives along s, t and u.
pub(super) struct Eq3Sums<S: SumLanes, const COORDS: usize> {
    pub(super) value: [S::V; COORDS],
    pub(super) partials: [[S::V; COORDS]; 3],
}

/// [`sum_eq3`] with as many rows summed side by side as `S` has registers for; with
/// derivatives, on each half of the chunk in turn where `S` says so ([`Simd::Halves`]).
///
/// `rows_per_i` is the number of rows (i, j) along u for each i: divisions along t + 1.
#[inline(always)]
pub(super) fn sums<S: Simd, const COORDS: usize, const DERIVS: bool, U: AlongU<COORDS>>(
    axes: &[AxisLanes; 3],
    along_u: &U,
    rows_per_i: usize,
) -> Eq3Sums<S, COORDS> {
    if !(DERIVS && <S::Halves as Halves<S>>::SPLIT) {
        return sums_of::<S, COORDS, DERIVS, U>(axes, along_u, rows_per_i);
    }
    let lower = sums_of::<Lower<S>, COORDS, DERIVS, U>(axes, along_u, rows_per_i);
    let upper = sums_of::<Upper<S>, COORDS, DERIVS, U>(axes, along_u, rows_per_i);
    join_halves(lower, upper)
}

/// Where the innermost sum of eq. (3) reads Q_ijk along u, row (i, j) by row.
pub(super) trait AlongU<const COORDS: usize> {
    /// At most this many rows summed side by side, without and with derivatives.
    const MAX_ROWS: [usize; 2] = [4, 4];
    /// What one row gives lanes `L`.
    type Row<'r, L: SumLanes>: RowAlongU<L, COORDS>
    where
        Self: 'r;
    /// What the rows need for lanes `L`, prepared once per chunk.
    type Prepared<L: SumLanes>;
    fn prepare<L: SumLanes>(&self) -> Self::Prepared<L>;
    /// Rows `first..first + ROWS` (row i·rows_per_i + j is row (i, j)), for `count`
    /// terms along u.
    fn rows<'r, L: SumLanes, const ROWS: usize>(
        &'r self,
        prepared: &'r Self::Prepared<L>,
        first: usize,
        count: usize,
    ) -> [Self::Row<'r, L>; ROWS];
}

/// One row (i, j) of Q along u.
pub(super) trait RowAlongU<L: SumLanes, const COORDS: usize> {
    /// Component `c` of Q_ij(first + k), for every lane.
    fn q(&self, k: usize, c: usize) -> L::V;
}

/// Every point of the chunk in the same cell: control point (i, j, first + k) is the
/// same for every lane, broadcast from the flat control net.
pub(super) struct SharedCell<'a, const COORDS: usize> {
    pub(super) q: &'a [[f32; COORDS]],
    /// Flat index of (i, j, 0) is row · stride_j.
    pub(super) stride_j: usize,
    /// The cell's first control index along u.
    pub(super) first: usize,
}

impl<const COORDS: usize> AlongU<COORDS> for SharedCell<'_, COORDS> {
    type Row<'r, L: SumLanes>
        = &'r [[f32; COORDS]]
    where
        Self: 'r;
    type Prepared<L: SumLanes> = ();
    #[inline(always)]
    fn prepare<L: SumLanes>(&self) {}
    #[inline(always)]
    fn rows<'r, L: SumLanes, const ROWS: usize>(
        &'r self,
        _: &'r (),
        first: usize,
        count: usize,
    ) -> [&'r [[f32; COORDS]]; ROWS] {
        // One bounds check for the block of rows, none per row or in the loop over k
        // (one per row made the mesh-order chunks 4-6 % slower).
        let start = first * self.stride_j + self.first;
        let block = &self.q[start..start + (ROWS - 1) * self.stride_j + count];
        std::array::from_fn(|r| {
            let row = r * self.stride_j;
            // SAFETY: r < ROWS, so row + count <= (ROWS - 1)·stride_j + count = block.len().
            unsafe { block.get_unchecked(row..row + count) }
        })
    }
}

impl<L: SumLanes, const COORDS: usize> RowAlongU<L, COORDS> for &[[f32; COORDS]] {
    #[inline(always)]
    fn q(&self, k: usize, c: usize) -> L::V {
        L::splat(self[k][c])
    }
}

/// The chunk's points share their cell along s and t but not along u: each row's
/// control points along u as one [`Lane`] per component (at most sixteen of them), and
/// each lane picks its own, control index `span[l] + k`.
pub(super) struct CellPerLane<'a, const COORDS: usize> {
    /// Row (i, j): component c of Q_ijk in lane k.
    pub(super) rows: &'a [CacheAligned<[Lane; COORDS]>],
    /// Each lane's knot span along u (a whole number), which is its first control index.
    pub(super) span: &'a Lane,
}

impl<const COORDS: usize> AlongU<COORDS> for CellPerLane<'_, COORDS> {
    // The lookups hold an index register per k: fewer rows side by side keep the
    // accumulators in registers (measured, 16³ random: with derivatives one row is
    // 1.07-1.10× faster than four, positions two rows 1.03-1.08×).
    const MAX_ROWS: [usize; 2] = [2, 1];
    type Row<'r, L: SumLanes>
        = (&'r [Lane; COORDS], &'r [L::Index; P1])
    where
        Self: 'r;
    type Prepared<L: SumLanes> = [L::Index; P1];
    #[inline(always)]
    fn prepare<L: SumLanes>(&self) -> [L::Index; P1] {
        let span = L::load(self.span);
        // Written out: see `arr3!` on closures and intrinsics.
        [
            L::index(span, 0),
            L::index(span, 1),
            L::index(span, 2),
            L::index(span, 3),
            L::index(span, 4),
            L::index(span, 5),
        ]
    }
    #[inline(always)]
    fn rows<'r, L: SumLanes, const ROWS: usize>(
        &'r self,
        prepared: &'r [L::Index; P1],
        first: usize,
        _: usize,
    ) -> [(&'r [Lane; COORDS], &'r [L::Index; P1]); ROWS] {
        std::array::from_fn(|r| (&self.rows[first + r].0, prepared))
    }
}

impl<L: SumLanes, const COORDS: usize> RowAlongU<L, COORDS> for (&[Lane; COORDS], &[L::Index; P1]) {
    #[inline(always)]
    fn q(&self, k: usize, c: usize) -> L::V {
        L::lookup(&self.0[c], self.1[k])
    }
}

/// A chunk's sums from those of its two halves ([`Simd::Halves`]).
#[inline(always)]
pub(super) fn join_halves<S: Simd, const COORDS: usize>(
    lower: Eq3Sums<Lower<S>, COORDS>,
    upper: Eq3Sums<Upper<S>, COORDS>,
) -> Eq3Sums<S, COORDS> {
    let join = <S::Halves as Halves<S>>::join;
    let mut out = Eq3Sums::<S, COORDS> {
        value: [S::splat(0.0); COORDS],
        partials: [[S::splat(0.0); COORDS]; 3],
    };
    for c in 0..COORDS {
        out.value[c] = join(lower.value[c], upper.value[c]);
        for a in 0..3 {
            out.partials[a][c] = join(lower.partials[a][c], upper.partials[a][c]);
        }
    }
    out
}

/// [`sum_eq3`] on the lanes of `S`, with as many rows side by side as it has registers for.
#[inline(always)]
fn sums_of<S: SumLanes, const COORDS: usize, const DERIVS: bool, U: AlongU<COORDS>>(
    axes: &[AxisLanes; 3],
    along_u: &U,
    rows_per_i: usize,
) -> Eq3Sums<S, COORDS> {
    // A constant for each `S`, so only one arm is compiled. Where the u-derivative is
    // summed apart, only the values need registers at a time.
    let together = DERIVS && !split_du::<S>(COORDS);
    match S::interleaved_sums(COORDS, together).min(U::MAX_ROWS[DERIVS as usize]) {
        4 => sum_eq3::<S, COORDS, DERIVS, 4, U>(axes, along_u, rows_per_i),
        3 => sum_eq3::<S, COORDS, DERIVS, 3, U>(axes, along_u, rows_per_i),
        2 => sum_eq3::<S, COORDS, DERIVS, 2, U>(axes, along_u, rows_per_i),
        _ => sum_eq3::<S, COORDS, DERIVS, 1, U>(axes, along_u, rows_per_i),
    }
}

/// Eq. (3) summed one axis at a time: over k (innermost), then j, then i. Row (i, j)
/// along u is `along_u`'s row i·rows_per_i + j.
///
/// `ROWS` values of j are summed over k together: each sum is a chain of dependent
/// multiply-adds, and interleaving several keeps the FMA units busy instead of waiting
/// out each one's latency.
#[inline(always)]
fn sum_eq3<
    S: SumLanes,
    const COORDS: usize,
    const DERIVS: bool,
    const ROWS: usize,
    U: AlongU<COORDS>,
>(
    axes: &[AxisLanes; 3],
    along_u: &U,
    rows_per_i: usize,
) -> Eq3Sums<S, COORDS> {
    let zero = [S::splat(0.0); COORDS];
    let mut out = Eq3Sums::<S, COORDS> {
        value: zero,
        partials: [zero; 3],
    };
    let (along_s, along_t, u_lanes) = (&axes[0], &axes[1], &axes[2]);
    let prepared = along_u.prepare::<S>();
    for i in 0..along_s.count {
        // [Σ_j B_j Σ_k B_k Q, its ∂/∂t, its ∂/∂u] for this i.
        let mut over_jk = [zero; 3];
        let first = (along_s.first + i) * rows_per_i + along_t.first;
        let mut j = 0;
        while j + ROWS <= along_t.count {
            let rows = along_u.rows::<S, ROWS>(&prepared, first + j, u_lanes.count);
            let (over_k, over_k_du) = rows_over_k::<S, COORDS, DERIVS, ROWS, _>(u_lanes, &rows);
            add_over_j::<S, COORDS, DERIVS>(along_t, j, &over_k, &over_k_du, &mut over_jk);
            j += ROWS;
        }
        while j < along_t.count {
            let rows = along_u.rows::<S, 1>(&prepared, first + j, u_lanes.count);
            let (over_k, over_k_du) = rows_over_k::<S, COORDS, DERIVS, 1, _>(u_lanes, &rows);
            add_over_j::<S, COORDS, DERIVS>(along_t, j, &over_k, &over_k_du, &mut over_jk);
            j += 1;
        }
        let [over_jk, over_jk_dt, over_jk_du] = over_jk;
        // Σ_i B_i(s) (…), and all three derivatives.
        let b = S::load(&along_s.val[i]);
        let db = if DERIVS { S::load(&along_s.der[i]) } else { b };
        for c in 0..COORDS {
            out.value[c] = S::fma(b, over_jk[c], out.value[c]);
            if DERIVS {
                out.partials[0][c] = S::fma(db, over_jk[c], out.partials[0][c]);
                out.partials[1][c] = S::fma(b, over_jk_dt[c], out.partials[1][c]);
                out.partials[2][c] = S::fma(b, over_jk_du[c], out.partials[2][c]);
            }
        }
    }
    out
}

/// True if `S` has registers for more rows of the innermost sum without its
/// u-derivative than with it, down to one: then the two are summed one after the other,
/// each with more rows side by side (a rational lattice on half an AVX2 chunk).
#[inline(always)]
fn split_du<S: SumLanes>(coords: usize) -> bool {
    S::interleaved_sums(coords, true) == 1 && S::interleaved_sums(coords, false) > 1
}

/// The innermost sums of `ROWS` rows and, with `DERIVS`, their u-derivatives: together,
/// or one after the other where [`split_du`] says so.
#[inline(always)]
fn rows_over_k<
    S: SumLanes,
    const COORDS: usize,
    const DERIVS: bool,
    const ROWS: usize,
    R: RowAlongU<S, COORDS>,
>(
    along_u: &AxisLanes,
    rows: &[R; ROWS],
) -> ([[S::V; COORDS]; ROWS], [[S::V; COORDS]; ROWS]) {
    let count = along_u.count;
    if DERIVS && split_du::<S>(COORDS) {
        let val = sum_over_k::<S, COORDS, false, ROWS, R>(&along_u.val, &along_u.val, count, rows);
        let der = sum_over_k::<S, COORDS, false, ROWS, R>(&along_u.der, &along_u.der, count, rows);
        (val.0, der.0)
    } else {
        sum_over_k::<S, COORDS, DERIVS, ROWS, R>(&along_u.val, &along_u.der, count, rows)
    }
}

/// Adds rows j.. of Σ_j B_j(t) (Σ_k B_k(u) Q_ijk) into `over_jk` = [sum, ∂/∂t, ∂/∂u].
#[inline(always)]
fn add_over_j<S: SumLanes, const COORDS: usize, const DERIVS: bool>(
    along_t: &AxisLanes,
    j: usize,
    over_k: &[[S::V; COORDS]],
    over_k_du: &[[S::V; COORDS]],
    over_jk: &mut [[S::V; COORDS]; 3],
) {
    for (r, (row, row_du)) in over_k.iter().zip(over_k_du).enumerate() {
        let b = S::load(&along_t.val[j + r]);
        let db = if DERIVS {
            S::load(&along_t.der[j + r])
        } else {
            b
        };
        for c in 0..COORDS {
            over_jk[0][c] = S::fma(b, row[c], over_jk[0][c]);
            if DERIVS {
                over_jk[1][c] = S::fma(db, row[c], over_jk[1][c]);
                over_jk[2][c] = S::fma(b, row_du[c], over_jk[2][c]);
            }
        }
    }
}

/// Σ_k B_k(u) Q_ijk for `ROWS` rows (i, j) (the innermost sum of eq. 3), with B_k(u)
/// from `basis`, and with `DERIVS` the same sum with B_k'(u) from `deriv`.
#[inline(always)]
fn sum_over_k<
    S: SumLanes,
    const COORDS: usize,
    const DERIVS: bool,
    const ROWS: usize,
    R: RowAlongU<S, COORDS>,
>(
    basis: &[Lane; MAX_TERMS],
    deriv: &[Lane; MAX_TERMS],
    count: usize,
    rows: &[R; ROWS],
) -> ([[S::V; COORDS]; ROWS], [[S::V; COORDS]; ROWS]) {
    let zero = [[S::splat(0.0); COORDS]; ROWS];
    let (mut over_k, mut over_k_du) = (zero, zero);
    for k in 0..count.min(MAX_TERMS) {
        let b = S::load(&basis[k]);
        let db = if DERIVS { S::load(&deriv[k]) } else { b };
        for r in 0..ROWS {
            for c in 0..COORDS {
                let qc = rows[r].q(k, c);
                over_k[r][c] = S::fma(b, qc, over_k[r][c]);
                if DERIVS {
                    over_k_du[r][c] = S::fma(db, qc, over_k_du[r][c]);
                }
            }
        }
    }
    (over_k, over_k_du)
}
