//! Eq. (3) of a low-degree Bernstein lattice in power form, evaluated by Horner's rule.
//!
//! Eq. (3) is a polynomial of degree (l, m, n) in (s, t, u). Written in powers of the
//! centred parameters x = s − ½, y = t − ½, z = u − ½,
//!
//!   Σ_ijk B_i(s) B_j(t) B_k(u) Q_ijk = Σ_abc A_abc x^a y^b z^c,
//!
//! with A_abc = Σ_ijk M^l_ia M^m_jb M^n_kc Q_ijk, where M^n_ke is the coefficient of z^e
//! in B_k^n(z + ½) = C(n, k) (½ + z)^k (½ − z)^(n−k). The coefficients are computed once
//! per plan (in f64), so a chunk needs no basis functions at all, and Horner's rule
//! contracts each axis with n multiply-adds instead of n + 1: for a 4×4×4 lattice,
//! 48 + 12 + 3 per component instead of 64 + 16 + 4, and derivatives come from the same
//! chains. Centring halves |x|, which keeps the rounding of the power form within a
//! few ulps of the Bernstein sum's for the degrees it is used at ([`MAX_POWER_DEGREE`]);
//! higher degrees use the Bernstein basis (the power basis is ill-conditioned there).
//! An undeformed lattice has Q = 0, so A = 0 and nothing moves, bit for bit.

use super::arr3;
use super::contract::Eq3Sums;
use super::simd::Simd;

/// The highest degree per axis evaluated in power form.
pub(crate) const MAX_POWER_DEGREE: usize = 5;

/// The power-form coefficients A_abc of eq. (3) for a Bernstein lattice of degrees
/// `degrees`, each `COORDS` wide (3: displacements, 4: homogeneous points).
pub(crate) struct PowerForm<const COORDS: usize> {
    degrees: [usize; 3],
    /// A_abc at a·stride_a + b·stride_b + c, as the control points are laid out.
    coefficients: Vec<[f32; COORDS]>,
}

/// M^n_ke: the coefficients of z^0..=z^n in B_k^n(z + ½), for k = 0..=n.
fn bernstein_in_powers(n: usize) -> Vec<Vec<f64>> {
    let binomial =
        |n: usize, k: usize| (0..k).fold(1.0f64, |c, r| c * (n - r) as f64 / (r + 1) as f64);
    (0..=n)
        .map(|k| {
            // C(n, k) (½ + z)^k (½ − z)^(n−k), multiplied out one factor at a time.
            let mut poly = vec![binomial(n, k)];
            for f in 0..n {
                let sign = if f < k { 1.0 } else { -1.0 };
                let mut next = vec![0.0; poly.len() + 1];
                for (e, c) in poly.iter().enumerate() {
                    next[e] += 0.5 * c;
                    next[e + 1] += sign * c;
                }
                poly = next;
            }
            poly
        })
        .collect()
}

impl<const COORDS: usize> PowerForm<COORDS> {
    /// A_abc from the control net `q` (flat index i·stride_i + j·stride_j + k) of a
    /// Bernstein lattice of `degrees`, one axis at a time: A = M^l ×_s M^m ×_t M^n ×_u Q.
    pub(crate) fn new(degrees: [usize; 3], q: &[[f32; COORDS]]) -> Self {
        let len = [degrees[0] + 1, degrees[1] + 1, degrees[2] + 1];
        let strides = [len[1] * len[2], len[2], 1];
        let mut a: Vec<[f64; COORDS]> = q.iter().map(|p| p.map(f64::from)).collect();
        for axis in 0..3 {
            let m = bernstein_in_powers(degrees[axis]);
            let mut next = vec![[0.0; COORDS]; a.len()];
            for (flat, out) in next.iter_mut().enumerate() {
                // Entry `flat` holds power e along `axis`: Σ_k M_ke · a[.. k ..].
                let e = flat / strides[axis] % len[axis];
                let base = flat - e * strides[axis];
                for (k, row) in m.iter().enumerate() {
                    let src = a[base + k * strides[axis]];
                    for c in 0..COORDS {
                        out[c] += row[e] * src[c];
                    }
                }
            }
            a = next;
        }
        Self {
            degrees,
            coefficients: a.iter().map(|p| p.map(|c| c as f32)).collect(),
        }
    }

    /// Eq. (3) and, with `DERIVS`, its partial derivatives along s, t and u, at the
    /// clamped local coordinates `stu` of a chunk.
    #[inline(always)]
    pub(crate) fn sums<S: Simd, const DERIVS: bool>(&self, stu: [S::V; 3]) -> Eq3Sums<S, COORDS> {
        let half = S::splat(0.5);
        let [x, y, z] = arr3!(|a| S::sub(stu[a], half));
        let [l, m, n] = self.degrees;
        let (stride_a, stride_b) = ((m + 1) * (n + 1), n + 1);
        let zero = [S::splat(0.0); COORDS];
        // Horner's rule along s over a, from the top power down: [value, ∂s, ∂t, ∂u].
        let mut over_a = [zero; 4];
        for a in (0..=l).rev() {
            // Along t over b, for this a: [value, ∂t, ∂u].
            let mut over_b = [zero; 3];
            for b in (0..=m).rev() {
                let row = &self.coefficients[a * stride_a + b * stride_b..][..n + 1];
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
        let [value, ds, dt, du] = over_a;
        Eq3Sums {
            value,
            partials: [ds, dt, du],
        }
    }
}

/// Σ_c A_c z^c by Horner's rule and, with `DERIVS`, its z-derivative from the same chain.
#[inline(always)]
fn horner_z<S: Simd, const COORDS: usize, const DERIVS: bool>(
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
            let m = bernstein_in_powers(n);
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
}
