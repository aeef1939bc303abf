//! The two basis recurrences, written once for any float ([`Real`]: `f32` for the
//! scalar API, `f64` for refitting lattices in `resample.rs`). The batch kernel runs the
//! same recurrences on SIMD lanes (`kernel/basis_lanes.rs`), tested against these.

use core::ops::{Add, Div, Mul, Sub};

/// The arithmetic the recurrences need: `f32` or `f64`.
pub(crate) trait Real:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
{
    const ZERO: Self;
    const ONE: Self;
    fn from_usize(n: usize) -> Self;
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn from_usize(n: usize) -> Self {
        n as f32
    }
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn from_usize(n: usize) -> Self {
        n as f64
    }
}

/// All Bernstein polynomials B_i^n(t), i = 0..=n, by the de Casteljau triangle
/// B_i^k = (1−t)·B_i^(k−1) + t·B_(i−1)^(k−1), and, if asked,
/// B_i^n' = n·(B_(i−1)^(n−1) − B_i^(n−1)) from the row before the last.
pub(crate) fn bernstein_triangle<T: Real>(
    n: usize,
    t: T,
    values: &mut [T],
    mut derivs: Option<&mut [T]>,
) {
    let (t1, b) = (T::ONE - t, &mut values[..n + 1]);
    b[0] = T::ONE;
    for j in 1..=n {
        if j == n
            && let Some(d) = derivs.as_deref_mut()
        {
            let nf = T::from_usize(n);
            for i in 0..=n {
                let left = if i > 0 { b[i - 1] } else { T::ZERO };
                let right = if i < n { b[i] } else { T::ZERO };
                d[i] = nf * (left - right);
            }
        }
        let mut saved = T::ZERO;
        for k in 0..j {
            let tmp = b[k];
            b[k] = saved + t1 * tmp;
            saved = t * tmp;
        }
        b[j] = saved;
    }
    if n == 0
        && let Some(d) = derivs
    {
        d[0] = T::ZERO;
    }
}

/// The p + 1 B-spline functions N_(span−p..=span),p non-zero at `s` in knot span `span`
/// (Cox–de Boor in the triangular form of Piegl & Tiller's *The NURBS Book*, A2.2), and,
/// if asked, their derivatives
/// N_i,p' = p/(t_(i+p) − t_i)·N_i,(p−1) − p/(t_(i+p+1) − t_(i+1))·N_(i+1),(p−1), with
/// 0/0 := 0. `knot(i)` is t_i.
pub(crate) fn cox_de_boor<T: Real>(
    p: usize,
    span: usize,
    knot: impl Fn(usize) -> T,
    s: T,
    values: &mut [T],
    mut derivs: Option<&mut [T]>,
) {
    const MAX: usize = crate::MAX_BSPLINE_DEGREE as usize + 1;
    let mut left = [T::ZERO; MAX];
    let mut right = [T::ZERO; MAX];
    let n = &mut values[..p + 1];
    n[0] = T::ONE;
    for j in 1..=p {
        if j == p
            && let Some(d) = derivs.as_deref_mut()
        {
            let pf = T::from_usize(p);
            for r in 0..=p {
                let mut v = T::ZERO;
                if r > 0 {
                    let den = knot(span + r) - knot(span + r - p);
                    if den > T::ZERO {
                        v = v + pf * n[r - 1] / den;
                    }
                }
                if r < p {
                    let den = knot(span + r + 1) - knot(span + r + 1 - p);
                    if den > T::ZERO {
                        v = v - pf * n[r] / den;
                    }
                }
                d[r] = v;
            }
        }
        left[j] = s - knot(span + 1 - j);
        right[j] = knot(span + j) - s;
        let mut saved = T::ZERO;
        for r in 0..j {
            let tmp = n[r] / (right[r + 1] + left[j - r]);
            n[r] = saved + right[r + 1] * tmp;
            saved = left[j - r] * tmp;
        }
        n[j] = saved;
    }
}

/// C(n, k) as a running product in f64 (exact to rounding up to C(64, 32) ≈ 1.8·10¹⁸).
pub(crate) fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |c, r| c * (n - r) as f64 / (r + 1) as f64)
}
