//! The basis functions of one axis for a chunk: Bernstein (by powers and binomials) and
//! B-spline (by each span's polynomials) values and derivatives, one lane per point.

use super::plan::{AxisLanes, AxisPlan};
use super::simd::Simd;
use super::span_poly::{SpanPolynomials, SpanTables};
use super::{Lane, MAX_TERMS};
use crate::basis::AxisBasis;

/// Basis values (and derivatives, if `DERIVS`) along one axis at the clamped parameters `s`.
#[inline(always)]
pub(super) fn eval_axis<S: Simd, const DERIVS: bool>(
    plan: &AxisPlan,
    cell: u32,
    s: &Lane,
    pow: &mut [[Lane; MAX_TERMS]; 2],
    out: &mut AxisLanes,
) {
    let p = plan.degree;
    out.count = p + 1;
    match plan.basis {
        AxisBasis::Bernstein => {
            out.first = 0;
            // Low degrees (the common case) keep every power in registers.
            match p {
                1 => bernstein_fixed::<S, DERIVS, 2>(plan, s, &mut out.val, &mut out.der),
                2 => bernstein_fixed::<S, DERIVS, 3>(plan, s, &mut out.val, &mut out.der),
                3 => bernstein_fixed::<S, DERIVS, 4>(plan, s, &mut out.val, &mut out.der),
                4 => bernstein_fixed::<S, DERIVS, 5>(plan, s, &mut out.val, &mut out.der),
                5 => bernstein_fixed::<S, DERIVS, 6>(plan, s, &mut out.val, &mut out.der),
                _ => bernstein_lanes::<S, DERIVS>(plan, s, pow, &mut out.val, &mut out.der),
            }
        }
        AxisBasis::BSpline { .. } | AxisBasis::Blender(_) => {
            out.first = cell as usize;
            let (poly, spans) = (&plan.spans[cell as usize], plan.spans.len() as f32);
            let (val, der) = (&mut out.val, &mut out.der);
            match p {
                1 => bspline_lanes::<S, DERIVS, 2>(poly, spans, cell, s, val, der),
                2 => bspline_lanes::<S, DERIVS, 3>(poly, spans, cell, s, val, der),
                3 => bspline_lanes::<S, DERIVS, 4>(poly, spans, cell, s, val, der),
                4 => bspline_lanes::<S, DERIVS, 5>(poly, spans, cell, s, val, der),
                _ => bspline_lanes::<S, DERIVS, 6>(poly, spans, cell, s, val, der),
            }
        }
    }
}

/// B_i^n(t) = C(n, i) t^i (1−t)^(n−i) for sixteen points at a time, and, if `DERIVS`,
/// B_i^n'(t) = n·(B_(i−1)^(n−1)(t) − B_i^(n−1)(t)).
///
/// The products of powers have no cancellation, so this is as accurate as the
/// de Casteljau triangle of [`crate::basis::bernstein_all`] (relative error ~n·ε), and its
/// terms are independent, which pipelines far better than the triangle's chain.
#[inline(always)]
fn bernstein_lanes<S: Simd, const DERIVS: bool>(
    plan: &AxisPlan,
    t: &Lane,
    pow: &mut [[Lane; MAX_TERMS]; 2],
    b: &mut [Lane; MAX_TERMS],
    d: &mut [Lane; MAX_TERMS],
) {
    let n = plan.degree;
    let t = S::load(t);
    let t1 = S::sub(S::splat(1.0), t);
    let [pt, pu] = pow;
    // pt[i] = t^i, pu[i] = (1−t)^i.
    let (mut a, mut c) = (S::splat(1.0), S::splat(1.0));
    for i in 0..=n {
        pt[i] = S::store(a);
        pu[i] = S::store(c);
        a = S::mul(a, t);
        c = S::mul(c, t1);
    }
    for i in 0..=n {
        b[i] = S::store(term::<S>(plan.binomial[i], pt[i], pu[n - i]));
        if DERIVS {
            let left = if i > 0 {
                term::<S>(plan.binomial_lower[i - 1], pt[i - 1], pu[n - i])
            } else {
                S::splat(0.0)
            };
            let right = if i < n {
                term::<S>(plan.binomial_lower[i], pt[i], pu[n - 1 - i])
            } else {
                S::splat(0.0)
            };
            d[i] = S::store(S::mul(S::splat(n as f32), S::sub(left, right)));
        }
    }
}

/// coef · t^i · (1−t)^j from the stored powers.
#[inline(always)]
fn term<S: Simd>(coef: f32, t_pow: Lane, t1_pow: Lane) -> S::V {
    S::mul(S::splat(coef), S::mul(S::load(&t_pow), S::load(&t1_pow)))
}

/// [`bernstein_lanes`] for degree `N1 − 1`, known at compile time.
#[inline(always)]
fn bernstein_fixed<S: Simd, const DERIVS: bool, const N1: usize>(
    plan: &AxisPlan,
    t: &Lane,
    b: &mut [Lane; MAX_TERMS],
    d: &mut [Lane; MAX_TERMS],
) {
    let n = N1 - 1;
    let t = S::load(t);
    let t1 = S::sub(S::splat(1.0), t);
    let mut pt = [S::splat(1.0); N1];
    let mut pu = [S::splat(1.0); N1];
    for i in 1..N1 {
        pt[i] = S::mul(pt[i - 1], t);
        pu[i] = S::mul(pu[i - 1], t1);
    }
    for i in 0..N1 {
        // B_i^n = C(n, i) t^i (1−t)^(n−i).
        b[i] = S::store(S::mul(S::splat(plan.binomial[i]), S::mul(pt[i], pu[n - i])));
        if DERIVS {
            // B_i^n' = n·(B_(i−1)^(n−1) − B_i^(n−1)).
            let left = if i > 0 {
                S::mul(
                    S::splat(plan.binomial_lower[i - 1]),
                    S::mul(pt[i - 1], pu[n - i]),
                )
            } else {
                S::splat(0.0)
            };
            let right = if i < n {
                S::mul(
                    S::splat(plan.binomial_lower[i]),
                    S::mul(pt[i], pu[n - 1 - i]),
                )
            } else {
                S::splat(0.0)
            };
            d[i] = S::store(S::mul(S::splat(n as f32), S::sub(left, right)));
        }
    }
}

/// The B-spline functions of one knot span by Horner's rule on their polynomials (see
/// [`super::span_poly`]), x = s·spans − c; their s-derivatives from the derivative's.
#[inline(always)]
fn bspline_lanes<S: Simd, const DERIVS: bool, const P1: usize>(
    poly: &SpanPolynomials,
    spans: f32,
    cell: u32,
    s: &Lane,
    n: &mut [Lane; MAX_TERMS],
    d: &mut [Lane; MAX_TERMS],
) {
    let x = S::fma(S::load(s), S::splat(spans), S::splat(-(cell as f32)));
    for r in 0..P1 {
        let c = &poly.value[r];
        let mut v = S::splat(c[P1 - 1]);
        for e in (0..P1 - 1).rev() {
            v = S::fma(v, x, S::splat(c[e]));
        }
        n[r] = S::store(v);
        if DERIVS {
            let c = &poly.deriv[r];
            let mut v = S::splat(c[P1 - 2]);
            for e in (0..P1 - 2).rev() {
                v = S::fma(v, x, S::splat(c[e]));
            }
            d[r] = S::store(v);
        }
    }
}

/// The B-spline functions of one axis where each lane lies in its own knot span
/// (`spans` of them, at most sixteen): each lane's span c_l (its first control index)
/// into `span`, and N_(c_l+r),p and its derivative into `out`, by the same Horner's rule
/// as [`bspline_lanes`] with each lane's coefficients looked up in `tables`. `s` is
/// clamped into [0, 1].
#[inline(always)]
pub(super) fn bspline_per_lane<S: Simd, const DERIVS: bool>(
    tables: &SpanTables,
    degree: usize,
    spans: u32,
    s: &Lane,
    out: &mut AxisLanes,
    span: &mut Lane,
) {
    // The span as `AxisBasis::cell` finds it, and x = s·spans − c as `bspline_lanes`
    // computes it, so that each lane gets what a chunk of its own cell would.
    let scaled = S::mul(S::load(s), S::splat(spans as f32));
    let c = S::span_floor(scaled, (spans - 1) as f32);
    let x = S::fma(
        S::load(s),
        S::splat(spans as f32),
        S::mul(c, S::splat(-1.0)),
    );
    *span = S::store(c);
    let c = S::index(c, 0);
    out.first = 0;
    out.count = degree + 1;
    let (val, der) = (&mut out.val, &mut out.der);
    match degree {
        1 => per_lane_horner::<S, DERIVS, 2>(tables, x, c, val, der),
        2 => per_lane_horner::<S, DERIVS, 3>(tables, x, c, val, der),
        3 => per_lane_horner::<S, DERIVS, 4>(tables, x, c, val, der),
        4 => per_lane_horner::<S, DERIVS, 5>(tables, x, c, val, der),
        _ => per_lane_horner::<S, DERIVS, 6>(tables, x, c, val, der),
    }
}

/// [`bspline_lanes`]'s Horner's rule with each lane's span coefficients from `tables`.
#[inline(always)]
fn per_lane_horner<S: Simd, const DERIVS: bool, const P1: usize>(
    tables: &SpanTables,
    x: S::V,
    span: S::Index,
    n: &mut [Lane; MAX_TERMS],
    d: &mut [Lane; MAX_TERMS],
) {
    for r in 0..P1 {
        let c = &tables.value[r];
        let mut v = S::lookup(&c[P1 - 1], span);
        for e in (0..P1 - 1).rev() {
            v = S::fma(v, x, S::lookup(&c[e], span));
        }
        n[r] = S::store(v);
        if DERIVS {
            let c = &tables.deriv[r];
            let mut v = S::lookup(&c[P1 - 2], span);
            for e in (0..P1 - 2).rev() {
                v = S::fma(v, x, S::lookup(&c[e], span));
            }
            d[r] = S::store(v);
        }
    }
}
