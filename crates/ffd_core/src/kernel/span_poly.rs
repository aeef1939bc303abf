//! B-spline basis functions as polynomials on each knot span, so that the kernel
//! evaluates them by Horner's rule (multiply-adds) instead of Cox–de Boor's divisions.
//!
//! On span c of a clamped uniform knot vector with `spans` spans, the p + 1 functions
//! N_(c..=c+p),p that are non-zero there are polynomials of degree p in
//! x = s·spans − c ∈ [0, 1]. Their coefficients are fitted in f64 to Cox–de Boor
//! ([`crate::recurrence::cox_de_boor`]) at p + 1 points of the span: exact up to
//! rounding, since p + 1 values fix a polynomial of degree p.

use super::{LANES, Lane};
use crate::basis::MAX_BSPLINE_DEGREE;

/// Coefficients per function: at most degree 5, so six.
pub(super) const P1: usize = MAX_BSPLINE_DEGREE as usize + 1;

/// The basis on one knot span: for function r (N_(c+r),p), the coefficients of
/// x^0..=x^p.
#[derive(Clone, Copy, Debug)]
pub(super) struct SpanPolynomials {
    pub(super) value: [[f32; P1]; P1],
    /// Of dN/ds = spans · dN/dx (degree p − 1).
    pub(super) deriv: [[f32; P1]; P1],
}

/// The polynomials of every span side by side, span c in lane c (at most sixteen spans),
/// for chunks whose points lie in different spans: `value[r][e]` holds, in lane c, the
/// coefficient of x^e in N_(c+r),p on span c; `deriv` likewise. Aligned as
/// [`CacheAligned`](super::CacheAligned).
#[repr(C, align(64))]
pub(super) struct SpanTables {
    pub(super) value: [[Lane; P1]; P1],
    pub(super) deriv: [[Lane; P1]; P1],
}

impl SpanTables {
    /// `None` where there are more spans than lanes.
    pub(super) fn new(spans: &[SpanPolynomials]) -> Option<Self> {
        if spans.len() > LANES {
            return None;
        }
        let mut t = Self {
            value: [[[0.0; LANES]; P1]; P1],
            deriv: [[[0.0; LANES]; P1]; P1],
        };
        for (c, poly) in spans.iter().enumerate() {
            for r in 0..P1 {
                for e in 0..P1 {
                    t.value[r][e][c] = poly.value[r][e];
                    t.deriv[r][e][c] = poly.deriv[r][e];
                }
            }
        }
        Some(t)
    }
}

/// The polynomials of every span of a degree-`p` basis with `spans` spans.
#[cfg(test)]
pub(super) fn fit(p: usize, spans: u32) -> Vec<SpanPolynomials> {
    in_f32(p, spans, &fit_f64(p, spans))
}

/// [`fit_f64`]'s coefficients as the kernel reads them, derivatives included.
pub(super) fn in_f32(p: usize, spans: u32, fitted: &[[[f64; P1]; P1]]) -> Vec<SpanPolynomials> {
    let sp = spans as f64;
    fitted
        .iter()
        .map(|coef| {
            let mut out = SpanPolynomials {
                value: [[0.0; P1]; P1],
                deriv: [[0.0; P1]; P1],
            };
            for r in 0..=p {
                for e in 0..=p {
                    out.value[r][e] = coef[r][e] as f32;
                    if e > 0 {
                        out.deriv[r][e - 1] = (coef[r][e] * e as f64 * sp) as f32;
                    }
                }
            }
            out
        })
        .collect()
}

/// `fit` in f64, values only: for each span, `[r][e]` is the coefficient of x^e in
/// N_(c+r),p.
pub(super) fn fit_f64(p: usize, spans: u32) -> Vec<[[f64; P1]; P1]> {
    let sp = spans as f64;
    let knot = |i: usize| ((i as f64 - p as f64) / sp).clamp(0.0, 1.0);
    // Chebyshev points of [0, 1]: the best-conditioned small Vandermonde systems.
    let nodes: [f64; P1] = std::array::from_fn(|m| {
        0.5 - 0.5 * (std::f64::consts::PI * (m as f64 + 0.5) / (p + 1) as f64).cos()
    });
    (0..spans as usize)
        .map(|c| {
            // vandermonde[m] = [1, x_m, x_m², …], samples[m][r] = N_(c+r)(s_m).
            let mut vandermonde = [[0.0f64; P1]; P1];
            let mut samples = [[0.0f64; P1]; P1];
            for m in 0..=p {
                let x = nodes[m];
                for e in 0..=p {
                    vandermonde[m][e] = x.powi(e as i32);
                }
                let s = (c as f64 + x) / sp;
                crate::recurrence::cox_de_boor(p, c + p, knot, s, &mut samples[m], None);
            }
            // solve gives [e][r]; callers want [r][e].
            let coef = solve(p + 1, vandermonde, samples);
            std::array::from_fn(|r| std::array::from_fn(|e| coef[e][r]))
        })
        .collect()
}

/// Solves A·X = B for the leading n×n block (Gaussian elimination, partial pivoting).
fn solve(n: usize, mut a: [[f64; P1]; P1], mut b: [[f64; P1]; P1]) -> [[f64; P1]; P1] {
    for col in 0..n {
        let pivot = (col..n)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap_or(col);
        a.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..n {
            let f = a[row][col] / a[col][col];
            for k in col..n {
                a[row][k] -= f * a[col][k];
            }
            for k in 0..n {
                b[row][k] -= f * b[col][k];
            }
        }
    }
    for col in (0..n).rev() {
        for k in 0..n {
            let mut v = b[col][k];
            for j in col + 1..n {
                v -= a[col][j] * b[j][k];
            }
            b[col][k] = v / a[col][col];
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The polynomials reproduce Cox–de Boor (f64) across each span, its ends included,
    /// for every degree: values to 1e-6, derivatives to 1e-6 relative to `spans`.
    #[test]
    fn span_polynomials_match_cox_de_boor() {
        for p in 1..=MAX_BSPLINE_DEGREE as usize {
            for spans in [1u32, 2, 5, 13, 60] {
                let sp = spans as f64;
                let knot = |i: usize| ((i as f64 - p as f64) / sp).clamp(0.0, 1.0);
                for (c, poly) in fit(p, spans).iter().enumerate() {
                    for step in 0..=16 {
                        let x = step as f64 / 16.0;
                        let s = (c as f64 + x) / sp;
                        let (mut n, mut d) = ([0.0f64; P1], [0.0f64; P1]);
                        crate::recurrence::cox_de_boor(p, c + p, knot, s, &mut n, Some(&mut d));
                        for r in 0..=p {
                            let horner = |k: &[f32; P1]| {
                                k[..=p].iter().rev().fold(0.0f64, |v, &k| v * x + k as f64)
                            };
                            let (v, dv) = (horner(&poly.value[r]), horner(&poly.deriv[r]));
                            assert!((v - n[r]).abs() < 1e-6, "p {p} spans {spans} c {c} r {r}");
                            assert!((dv - d[r]).abs() < 1e-6 * sp, "p {p} spans {spans} d {r}");
                        }
                    }
                }
            }
        }
    }
}
