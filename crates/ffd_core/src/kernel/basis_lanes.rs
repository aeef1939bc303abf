//! The basis functions of one axis for a chunk: Bernstein (by powers and binomials) and
//! B-spline (Cox–de Boor) values and derivatives, one lane per point.

use super::plan::{AxisLanes, AxisPlan};
use super::simd::Simd;
use super::{LANES, Lane, MAX_KNOTS, MAX_TERMS};
use crate::basis::{AxisBasis, MAX_BSPLINE_DEGREE};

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
        AxisBasis::BSpline { .. } => {
            out.first = cell as usize;
            bspline_lanes::<S, DERIVS>(
                p,
                cell as usize + p,
                &plan.knots,
                s,
                &mut out.val,
                &mut out.der,
            );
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

/// Cox–de Boor (see [`crate::basis::bspline_nonzero`]) at knot span `span`, shared by all
/// lanes.
#[inline(always)]
fn bspline_lanes<S: Simd, const DERIVS: bool>(
    p: usize,
    span: usize,
    knots: &[f32; MAX_KNOTS],
    s: &Lane,
    n: &mut [Lane; MAX_TERMS],
    d: &mut [Lane; MAX_TERMS],
) {
    const P1: usize = MAX_BSPLINE_DEGREE as usize + 1;
    let s = S::load(s);
    let zero = S::splat(0.0);
    let mut left = [zero; P1];
    let mut right = [zero; P1];
    n[0] = [1.0; LANES];
    for j in 1..=p {
        if DERIVS && j == p {
            // N_i,p' = p/(t_(i+p) − t_i)·N_i,(p−1) − p/(t_(i+p+1) − t_(i+1))·N_(i+1),(p−1).
            let pf = p as f32;
            for r in 0..=p {
                let den_l = if r > 0 {
                    knots[span + r] - knots[span + r - p]
                } else {
                    0.0
                };
                let den_r = if r < p {
                    knots[span + r + 1] - knots[span + r + 1 - p]
                } else {
                    0.0
                };
                let cl = if den_l > 0.0 { pf / den_l } else { 0.0 };
                let cr = if den_r > 0.0 { pf / den_r } else { 0.0 };
                let lo = if r > 0 { S::load(&n[r - 1]) } else { zero };
                let hi = if r < p { S::load(&n[r]) } else { zero };
                d[r] = S::store(S::sub(S::mul(S::splat(cl), lo), S::mul(S::splat(cr), hi)));
            }
        }
        left[j] = S::sub(s, S::splat(knots[span + 1 - j]));
        right[j] = S::sub(S::splat(knots[span + j]), s);
        let mut saved = zero;
        for r in 0..j {
            let tmp = S::div(S::load(&n[r]), S::add(right[r + 1], left[j - r]));
            n[r] = S::store(S::fma(right[r + 1], tmp, saved));
            saved = S::mul(left[j - r], tmp);
        }
        n[j] = S::store(saved);
    }
}
