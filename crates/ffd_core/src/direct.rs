//! Direct manipulation (Hsu, Hughes & Kaufman, *Direct Manipulation of Free-Form
//! Deformations*, SIGGRAPH 1992): move points *of the object* and solve for the smallest
//! change of the control points that puts them there.
//!
//! Eq. (3) is linear in the control points (with NURBS weights held fixed):
//! X(p) = X_rest(p) + Σ_a R_a(p)·ΔP_a, where R_a(p) = B_i(s)·B_j(t)·B_k(u) (times
//! w_a / Σ w·B for a rational lattice). For handles c = 1..m, B_ca = R_a(p_c), and the
//! minimum-norm ΔP with B·ΔP = q − X(p) is ΔP = Bᵀ (B Bᵀ)⁻¹ (q − X(p)), the same B for
//! x, y and z.

use glam::{DVec3, UVec3, Vec3};

use crate::{FfdError, Lattice, OutsidePolicy};

/// Relative Tikhonov term: (B Bᵀ + λ I) with λ = `REGULARISATION` × mean diagonal of B Bᵀ.
/// Small enough that well-posed handles land within ~1e-6 of their targets, large enough
/// that coincident or conflicting handles give their least-squares compromise instead of
/// a singular solve.
pub const REGULARISATION: f64 = 1e-9;

impl Lattice {
    /// By flat index: true for the control points not in `pinned`. Fails on a pinned
    /// index outside the lattice.
    pub(crate) fn free_mask(&self, pinned: &[UVec3]) -> Result<Vec<bool>, FfdError> {
        let mut free = vec![true; self.point_count()];
        for p in pinned {
            let i = self
                .index_of(*p)
                .ok_or(FfdError::IndexOutOfRange { ijk: p.to_array() })?;
            free[i] = false;
        }
        Ok(free)
    }

    /// The per-axis basis values at rest-space point `x`: `out` holds l+1 values for s,
    /// then m+1 for t, then n+1 for u, so that the polynomial R_a(x) = B_i(s)·B_j(t)·B_k(u).
    /// Outside the box they are those of the nearest boundary point (`FollowBoundary`),
    /// those faded by w(d) (`Falloff`, on the s values) or all zero (`Unaffected`).
    pub(crate) fn axis_weights(&self, x: Vec3, out: &mut [f64]) -> Result<(), FfdError> {
        let d = self.divisions();
        debug_assert_eq!(out.len(), (d.x + d.y + d.z + 3) as usize);
        out.fill(0.0);
        let stu = self.local(x);
        if !stu.is_finite() {
            return Err(FfdError::NonFinite {
                what: "point",
                index: 0,
            });
        }
        let tol = self.frame().inside_tolerance();
        let inside = stu.cmpge(Vec3::splat(-tol)).all() && stu.cmple(Vec3::splat(1.0 + tol)).all();
        if !inside && self.outside_policy() == OutsidePolicy::Unaffected {
            return Ok(());
        }
        let mut b = [0.0f32; crate::MAX_DIVISIONS as usize + 1];
        let mut at = 0;
        for a in 0..3 {
            let count = d[a] as usize + 1;
            self.bases()[a].evaluate(d[a], stu[a].clamp(0.0, 1.0), &mut b[..count], None);
            for (o, v) in out[at..at + count].iter_mut().zip(&b[..count]) {
                *o = *v as f64;
            }
            at += count;
        }
        let off = stu - stu.clamp(Vec3::ZERO, Vec3::ONE);
        if let (true, OutsidePolicy::Falloff { distance }) =
            (off != Vec3::ZERO, self.outside_policy())
        {
            // The coefficient is the product of the three axes' values: fade one of them.
            let (w, _) = crate::falloff((self.distance_axes() * off).length(), distance);
            for o in &mut out[..d.x as usize + 1] {
                *o *= w as f64;
            }
        }
        Ok(())
    }

    /// R_a(x) for every control point a (flat index): the coefficient of P_a in eq. (3) at
    /// rest-space point `x`, in f64. They sum to 1 inside the box. Outside it, they are
    /// those of the nearest boundary point (`FollowBoundary`), those times w(d)
    /// (`Falloff`) or all zero (`Unaffected`).
    ///
    /// # Errors
    /// [`FfdError::LengthMismatch`] when `out` does not have one entry per control point.
    pub fn influence(&self, x: Vec3, out: &mut [f64]) -> Result<(), FfdError> {
        let n = self.point_count();
        if out.len() != n {
            return Err(FfdError::LengthMismatch {
                what: "influence",
                expected: n,
                actual: out.len(),
            });
        }
        let d = self.divisions();
        let mut axes = [0.0f64; 3 * (crate::MAX_DIVISIONS as usize + 1)];
        let axes = &mut axes[..(d.x + d.y + d.z + 3) as usize];
        self.axis_weights(x, axes)?;
        let (nx, ny, nz) = (d.x as usize + 1, d.y as usize + 1, d.z as usize + 1);
        let (bs, rest) = axes.split_at(nx);
        let (bt, bu) = rest.split_at(ny);
        // R_a = B_i(s)·B_j(t)·B_k(u), a = (i·(m+1) + j)·(n+1) + k.
        for i in 0..nx {
            for j in 0..ny {
                let bij = bs[i] * bt[j];
                for k in 0..nz {
                    out[(i * ny + j) * nz + k] = bij * bu[k];
                }
            }
        }
        // Rational: R_a = w_a·B_a / Σ w·B.
        if let Some(w) = self.weights() {
            let total: f64 = out.iter().zip(w).map(|(r, w)| r * *w as f64).sum();
            if total > 0.0 {
                for (r, w) in out.iter_mut().zip(w) {
                    *r *= *w as f64 / total;
                }
            }
        }
        Ok(())
    }

    /// Moves the control points by the smallest change (least norm, pinned points
    /// excluded) that takes each handle's rest-space point `handles[c].0` to its target
    /// `handles[c].1`: afterwards `deform_point(p_c) == q_c` for well-posed handles.
    ///
    /// Coincident or conflicting handles get the regularised least-squares compromise
    /// (see [`REGULARISATION`]); never NaN. A handle that no free control point influences
    /// (outside the box with [`OutsidePolicy::Unaffected`]) is ignored. Errors, leaving the lattice as it was: more
    /// handles than free control points, a pinned index out of range, non-finite input.
    ///
    /// # Errors
    /// [`FfdError::TooManyHandles`] for more handles than free control points,
    /// [`FfdError::IndexOutOfRange`] for a pinned index outside the lattice, and
    /// [`FfdError::NonFinite`] for a non-finite handle or target (or a system that cannot be
    /// solved in f64). The lattice is left as it was.
    pub fn drag_points(
        &mut self,
        handles: &[(Vec3, Vec3)],
        pinned: &[UVec3],
    ) -> Result<(), FfdError> {
        let n = self.point_count();
        let free = self.free_mask(pinned)?;
        let free: Vec<usize> = (0..n).filter(|i| free[*i]).collect();
        if handles.len() > free.len() {
            return Err(FfdError::TooManyHandles {
                handles: handles.len(),
                free: free.len(),
            });
        }
        if let Some(index) = handles
            .iter()
            .position(|(p, q)| !(p.is_finite() && q.is_finite()))
        {
            return Err(FfdError::NonFinite {
                what: "handle",
                index,
            });
        }
        // B (m × free) and the residuals r = q − X(p). A handle no free point influences
        // (outside the box with `Unaffected`, or only near pinned points) cannot move and
        // is left out.
        let rows = self.handle_rows(handles.iter().map(|h| h.0), &free)?;
        if rows.m == 0 {
            return Ok(());
        }
        let r: Vec<DVec3> = rows
            .used
            .iter()
            .map(|&c| {
                let (p, q) = handles[c];
                q.as_dvec3() - self.deform_point(p).as_dvec3()
            })
            .collect();
        // (B Bᵀ + λ I) y = r, then ΔP = Bᵀ y.
        let y = rows.solve(&r).ok_or(FfdError::NonFinite {
            what: "handle system",
            index: 0,
        })?;
        let nf = free.len();
        let (b, m) = (&rows.b, rows.m);
        let mut points = self.points().to_vec();
        for (f, &a) in free.iter().enumerate() {
            let dp: DVec3 = (0..m).map(|c| y[c] * b[c * nf + f]).sum();
            points[a] += dp.as_vec3();
        }
        if points.iter().any(|p| !p.is_finite()) {
            return Err(FfdError::NonFinite {
                what: "control point",
                index: points.iter().position(|p| !p.is_finite()).unwrap_or(0),
            });
        }
        self.points_mut().copy_from_slice(&points);
        Ok(())
    }
}

/// The handle matrix B restricted to the free control points (Hsu et al.'s system).
pub(crate) struct HandleRows {
    /// B, m × free.len(), row-major: B_ca = R_a(p_c).
    pub(crate) b: Vec<f64>,
    /// Rows kept (handles some free point influences).
    pub(crate) m: usize,
    /// For each row, the index of its handle.
    pub(crate) used: Vec<usize>,
    /// Free control points (flat indices), the columns of B.
    pub(crate) free: Vec<usize>,
}

impl Lattice {
    /// B for rest-space points `points` over the `free` control points, leaving out points
    /// that no free control point influences.
    pub(crate) fn handle_rows(
        &self,
        points: impl Iterator<Item = Vec3>,
        free: &[usize],
    ) -> Result<HandleRows, FfdError> {
        let mut row = vec![0.0; self.point_count()];
        let mut rows = HandleRows {
            b: Vec::new(),
            m: 0,
            used: Vec::new(),
            free: free.to_vec(),
        };
        for (c, p) in points.enumerate() {
            self.influence(p, &mut row)?;
            if free.iter().all(|&a| row[a] == 0.0) {
                continue;
            }
            rows.b.extend(free.iter().map(|&a| row[a]));
            rows.m += 1;
            rows.used.push(c);
        }
        Ok(rows)
    }
}

impl HandleRows {
    /// y = (B Bᵀ + λ I)⁻¹ r, with λ = [`REGULARISATION`] × mean diagonal of B Bᵀ.
    pub(crate) fn solve(&self, r: &[DVec3]) -> Option<Vec<DVec3>> {
        let (m, nf, b) = (self.m, self.free.len(), &self.b);
        let mut g = vec![0.0f64; m * m];
        for c in 0..m {
            for e in 0..=c {
                let dot: f64 = (0..nf).map(|f| b[c * nf + f] * b[e * nf + f]).sum();
                g[c * m + e] = dot;
                g[e * m + c] = dot;
            }
        }
        let mean_diag = (0..m).map(|c| g[c * m + c]).sum::<f64>() / m.max(1) as f64;
        let lambda = REGULARISATION * mean_diag.max(f64::MIN_POSITIVE);
        for c in 0..m {
            g[c * m + c] += lambda;
        }
        cholesky_solve(&mut g, m, r)
    }

    /// Removes from `v` (one vector per free point) its part that moves the handle points:
    /// v − Bᵀ (B Bᵀ)⁻¹ B v, per axis. Moving the free points along the result leaves
    /// every handle point where it is (to the regularisation).
    pub(crate) fn project_out(&self, v: &mut [DVec3]) -> Option<()> {
        if self.m == 0 {
            return Some(());
        }
        let nf = self.free.len();
        let bv: Vec<DVec3> = (0..self.m)
            .map(|c| (0..nf).map(|f| v[f] * self.b[c * nf + f]).sum())
            .collect();
        let y = self.solve(&bv)?;
        for (f, vf) in v.iter_mut().enumerate() {
            *vf -= (0..self.m)
                .map(|c| y[c] * self.b[c * nf + f])
                .sum::<DVec3>();
        }
        Some(())
    }
}

/// Solves G·y = r for symmetric positive definite G (m × m, row-major, overwritten by its
/// Cholesky factor), three right-hand sides at once. `None` if G is not positive definite.
fn cholesky_solve(g: &mut [f64], m: usize, r: &[DVec3]) -> Option<Vec<DVec3>> {
    for j in 0..m {
        let mut d = g[j * m + j];
        for k in 0..j {
            d -= g[j * m + k] * g[j * m + k];
        }
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let d = d.sqrt();
        g[j * m + j] = d;
        for i in j + 1..m {
            let mut s = g[i * m + j];
            for k in 0..j {
                s -= g[i * m + k] * g[j * m + k];
            }
            g[i * m + j] = s / d;
        }
    }
    // L z = r, then Lᵀ y = z.
    let mut z = r.to_vec();
    for i in 0..m {
        for k in 0..i {
            z[i] = z[i] - z[k] * g[i * m + k];
        }
        z[i] /= g[i * m + i];
    }
    for i in (0..m).rev() {
        for k in i + 1..m {
            z[i] = z[i] - z[k] * g[k * m + i];
        }
        z[i] /= g[i * m + i];
    }
    z.iter().all(|v| v.is_finite()).then_some(z)
}
