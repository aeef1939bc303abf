//! The sums of eq. (3), one axis at a time:
//! X = Σ_i B_i(s) [Σ_j B_j(t) [Σ_k B_k(u) Q_ijk]], innermost first.
//!
//! `Q_ijk` has `COORDS` components: the displacement P_ijk − P_rest (3) or the
//! homogeneous point (w·P, w) of a rational lattice (4). With `DERIVS`, the three partial
//! derivatives ∂/∂s, ∂/∂t, ∂/∂u come along, from the basis derivatives of each axis.

use super::plan::AxisLanes;
use super::simd::{Halves, Simd, SumLanes};
use super::{Lane, MAX_TERMS};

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
#[inline(always)]
pub(super) fn sums<S: Simd, const COORDS: usize, const DERIVS: bool>(
    axes: &[AxisLanes; 3],
    q: &[[f32; COORDS]],
    strides: [usize; 2],
) -> Eq3Sums<S, COORDS> {
    if !(DERIVS && <S::Halves as Halves<S>>::SPLIT) {
        return sums_of::<S, COORDS, DERIVS>(axes, q, strides);
    }
    let lower = sums_of::<Lower<S>, COORDS, DERIVS>(axes, q, strides);
    let upper = sums_of::<Upper<S>, COORDS, DERIVS>(axes, q, strides);
    join_halves(lower, upper)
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
fn sums_of<S: SumLanes, const COORDS: usize, const DERIVS: bool>(
    axes: &[AxisLanes; 3],
    q: &[[f32; COORDS]],
    strides: [usize; 2],
) -> Eq3Sums<S, COORDS> {
    // A constant for each `S`, so only one arm is compiled. Where the u-derivative is
    // summed apart, only the values need registers at a time.
    let together = DERIVS && !split_du::<S>(COORDS);
    match S::interleaved_sums(COORDS, together) {
        4 => sum_eq3::<S, COORDS, DERIVS, 4>(axes, q, strides),
        3 => sum_eq3::<S, COORDS, DERIVS, 3>(axes, q, strides),
        2 => sum_eq3::<S, COORDS, DERIVS, 2>(axes, q, strides),
        _ => sum_eq3::<S, COORDS, DERIVS, 1>(axes, q, strides),
    }
}

/// Eq. (3) summed one axis at a time: over k (innermost), then j, then i. `strides` are
/// those of the flat index i·stride_i + j·stride_j + k.
///
/// `ROWS` values of j are summed over k together: each sum is a chain of dependent
/// multiply-adds, and interleaving several keeps the FMA units busy instead of waiting
/// out each one's latency.
#[inline(always)]
fn sum_eq3<S: SumLanes, const COORDS: usize, const DERIVS: bool, const ROWS: usize>(
    axes: &[AxisLanes; 3],
    q: &[[f32; COORDS]],
    [stride_i, stride_j]: [usize; 2],
) -> Eq3Sums<S, COORDS> {
    let zero = [S::splat(0.0); COORDS];
    let mut out = Eq3Sums::<S, COORDS> {
        value: zero,
        partials: [zero; 3],
    };
    let (along_s, along_t, along_u) = (&axes[0], &axes[1], &axes[2]);
    for i in 0..along_s.count {
        // [Σ_j B_j Σ_k B_k Q, its ∂/∂t, its ∂/∂u] for this i.
        let mut over_jk = [zero; 3];
        let first = (along_s.first + i) * stride_i + along_t.first * stride_j + along_u.first;
        let mut j = 0;
        while j + ROWS <= along_t.count {
            let (over_k, over_k_du) =
                rows_over_k::<S, COORDS, DERIVS, ROWS>(along_u, q, first + j * stride_j, stride_j);
            add_over_j::<S, COORDS, DERIVS>(along_t, j, &over_k, &over_k_du, &mut over_jk);
            j += ROWS;
        }
        while j < along_t.count {
            let (over_k, over_k_du) =
                rows_over_k::<S, COORDS, DERIVS, 1>(along_u, q, first + j * stride_j, stride_j);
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
#[allow(clippy::type_complexity)]
#[inline(always)]
fn rows_over_k<S: SumLanes, const COORDS: usize, const DERIVS: bool, const ROWS: usize>(
    along_u: &AxisLanes,
    q: &[[f32; COORDS]],
    start: usize,
    stride_j: usize,
) -> ([[S::V; COORDS]; ROWS], [[S::V; COORDS]; ROWS]) {
    let count = along_u.count;
    if DERIVS && split_du::<S>(COORDS) {
        let val = sum_over_k::<S, COORDS, false, ROWS>(
            &along_u.val,
            &along_u.val,
            count,
            q,
            start,
            stride_j,
        );
        let der = sum_over_k::<S, COORDS, false, ROWS>(
            &along_u.der,
            &along_u.der,
            count,
            q,
            start,
            stride_j,
        );
        (val.0, der.0)
    } else {
        sum_over_k::<S, COORDS, DERIVS, ROWS>(&along_u.val, &along_u.der, count, q, start, stride_j)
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

/// Σ_k B_k(u) Q_ijk for `ROWS` consecutive rows j starting at flat index `start` (the
/// innermost sum of eq. 3), with B_k(u) from `basis`, and with `DERIVS` the same sum with
/// B_k'(u) from `deriv`.
#[allow(clippy::type_complexity)]
#[inline(always)]
fn sum_over_k<S: SumLanes, const COORDS: usize, const DERIVS: bool, const ROWS: usize>(
    basis: &[Lane; MAX_TERMS],
    deriv: &[Lane; MAX_TERMS],
    count: usize,
    q: &[[f32; COORDS]],
    start: usize,
    stride_j: usize,
) -> ([[S::V; COORDS]; ROWS], [[S::V; COORDS]; ROWS]) {
    let zero = [[S::splat(0.0); COORDS]; ROWS];
    let (mut over_k, mut over_k_du) = (zero, zero);
    let count = count.min(MAX_TERMS);
    // One bounds check for the whole block, none in the loop.
    let rows = &q[start..start + (ROWS - 1) * stride_j + count];
    for k in 0..count {
        let b = S::load(&basis[k]);
        let db = if DERIVS { S::load(&deriv[k]) } else { b };
        for r in 0..ROWS {
            let qk = rows[r * stride_j + k];
            for c in 0..COORDS {
                let qc = S::splat(qk[c]);
                over_k[r][c] = S::fma(b, qc, over_k[r][c]);
                if DERIVS {
                    over_k_du[r][c] = S::fma(db, qc, over_k_du[r][c]);
                }
            }
        }
    }
    (over_k, over_k_du)
}
