//! Enclosed volume and its preservation (after Hahmann et al., *Volume-preserving FFD*,
//! 2012).
//!
//! The signed volume of a closed triangle mesh is V = ⅙ Σ X_a·(X_b × X_c). Every term
//! has one x, one y and one z factor, so V is linear in all the x coordinates together
//! (y and z held fixed), and so on; the deformed vertices are linear in the control
//! points. Hence moving the free control points along x only changes V linearly, and one
//! step along ∂V/∂P_x meets a target exactly. [`Lattice::preserve_volume`] spreads the
//! correction over the three axes, a third each, each step exact.

use glam::{DVec3, UVec3, Vec3};

use crate::{Binding, FfdError, Lattice};

/// Checks a triangle list against a vertex count.
fn check_triangles(vertex_count: usize, triangles: &[u32]) -> Result<(), FfdError> {
    if !triangles.len().is_multiple_of(3) {
        return Err(FfdError::InvalidTriangles {
            index: triangles.len(),
        });
    }
    match triangles.iter().position(|&i| i as usize >= vertex_count) {
        Some(index) => Err(FfdError::InvalidTriangles { index }),
        None => Ok(()),
    }
}

/// ⅙ Σ X_a·(X_b × X_c) over the triangles (a, b, c), in f64.
fn volume_f64(positions: &[Vec3], triangles: &[u32]) -> f64 {
    triangles
        .chunks_exact(3)
        .map(|t| {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| positions[i as usize].as_dvec3());
            a.dot(b.cross(c))
        })
        .sum::<f64>()
        / 6.0
}

/// The signed volume enclosed by a closed triangle mesh (counter-clockwise faces seen
/// from outside give a positive volume): ⅙ Σ X_a·(X_b × X_c), summed in f64. Triangle
/// indices out of range count as no triangle; use [`Lattice::preserve_volume`]'s checks
/// where input is untrusted.
pub fn mesh_volume(positions: &[Vec3], triangles: &[u32]) -> f32 {
    let valid: Vec<u32> = triangles
        .chunks_exact(3)
        .filter(|t| t.iter().all(|&i| (i as usize) < positions.len()))
        .flatten()
        .copied()
        .collect();
    volume_f64(positions, &valid) as f32
}

impl Lattice {
    /// Moves the free control points (all but `pinned`) so that the mesh with rest
    /// vertices `rest_positions` and `triangles`, deformed by this lattice, encloses
    /// `target_volume` (to 1e-6 relative, a few steps at most). The change is spread over
    /// every free point, in proportion to how much it changes the volume, and over the
    /// three axes.
    ///
    /// Errors leave the lattice as it was: bad triangles, non-finite input, a pinned index
    /// out of range, or free points that cannot change the volume.
    ///
    /// # Errors
    /// [`FfdError::InvalidTriangles`] for an index list that is not whole triangles or names a
    /// vertex beyond `rest_positions`, [`FfdError::NonFinite`] for a non-finite position or
    /// target, [`FfdError::IndexOutOfRange`] for a pinned index outside the lattice, and
    /// [`FfdError::VolumeUnreachable`] when the free points cannot change the volume. The
    /// lattice is left as it was.
    pub fn preserve_volume(
        &mut self,
        rest_positions: &[Vec3],
        triangles: &[u32],
        target_volume: f32,
        pinned: &[UVec3],
    ) -> Result<(), FfdError> {
        self.preserve_volume_holding(rest_positions, triangles, target_volume, pinned, &[])
    }

    /// [`preserve_volume`](Self::preserve_volume) that also keeps the deformed positions
    /// of the rest-space points `held` where they are: the volume gradient is projected
    /// onto the changes that leave them fixed (per axis, Bᵀ(BBᵀ)⁻¹B removed, with B the
    /// handle matrix of [`drag_points`](Self::drag_points)), so each per-axis step stays
    /// exact. Used to drag the surface and keep the volume at once: `drag_points`, then
    /// this with the handles' points held.
    ///
    /// # Errors
    /// As [`preserve_volume`](Self::preserve_volume), and [`FfdError::NonFinite`] for a
    /// non-finite held point.
    pub fn preserve_volume_holding(
        &mut self,
        rest_positions: &[Vec3],
        triangles: &[u32],
        target_volume: f32,
        pinned: &[UVec3],
        held: &[Vec3],
    ) -> Result<(), FfdError> {
        let shown = Shown::plain(rest_positions);
        self.preserve_shown_volume(&shown, triangles, target_volume, pinned, held)
    }

    /// [`preserve_volume_holding`](Self::preserve_volume_holding) for a mesh that shows
    /// only part of this lattice's deformation F: vertex v at c_v + w_v·F(y_v)
    /// ([`Shown`]), as a mask, a layer's strength or the other layers of a stack make
    /// it. c and w do not depend on the control points, so the volume is still linear
    /// in each axis' coordinates, and each step still meets its share exactly:
    /// ∂V/∂P_a = Σ_v w_v·R_a(y_v)·∂V/∂x'_v.
    ///
    /// # Errors
    /// As [`preserve_volume_holding`](Self::preserve_volume_holding), and
    /// [`FfdError::LatticeMismatch`] when the weights or offsets are not one per point,
    /// [`FfdError::NonFinite`] for a non-finite weight or offset.
    pub fn preserve_shown_volume(
        &mut self,
        shown: &Shown,
        triangles: &[u32],
        target_volume: f32,
        pinned: &[UVec3],
        held: &[Vec3],
    ) -> Result<(), FfdError> {
        let rest_positions = shown.points;
        shown.check()?;
        if let Some(index) = held.iter().position(|p| !p.is_finite()) {
            return Err(FfdError::NonFinite {
                what: "held point",
                index,
            });
        }
        check_triangles(rest_positions.len(), triangles)?;
        if !target_volume.is_finite() {
            return Err(FfdError::NonFinite {
                what: "target volume",
                index: 0,
            });
        }
        let n = self.point_count();
        let free = self.free_mask(pinned)?;
        let free_list: Vec<usize> = (0..n).filter(|a| free[*a]).collect();
        let holding = self.handle_rows(held.iter().copied(), &free_list)?;
        let binding = Binding::new(self, rest_positions)?;
        // R_a(v) for every vertex, computed once: the layout does not change.
        let influence = Influence::new(self, rest_positions)?;
        let target = target_volume as f64;
        let mut work = self.clone();
        let mut deformed = vec![Vec3::ZERO; rest_positions.len()];
        let mut step = 0;
        let mut skipped = 0;
        loop {
            binding.deform_positions(&work, &mut deformed)?;
            shown.apply(&mut deformed);
            let volume = volume_f64(&deformed, triangles);
            let deficit = target - volume;
            if deficit.abs() <= 1e-6 * target.abs().max(f64::MIN_POSITIVE) {
                break;
            }
            if step == 12 {
                break; // rounding: as close as f32 control points get
            }
            // ∂V/∂X_v = ⅙ Σ over v's triangles of the cross product of the other two.
            let mut dv = vec![DVec3::ZERO; deformed.len()];
            for t in triangles.chunks_exact(3) {
                let [a, b, c] = [t[0], t[1], t[2]].map(|i| i as usize);
                let [xa, xb, xc] = [a, b, c].map(|i| deformed[i].as_dvec3());
                dv[a] += xb.cross(xc) / 6.0;
                dv[b] += xc.cross(xa) / 6.0;
                dv[c] += xa.cross(xb) / 6.0;
            }
            // One axis per step, a third of the deficit then half the rest then all of it.
            let axis = step % 3;
            step += 1;
            // ∂V/∂P_a (this axis) = Σ_v R_a(v) ∂V/∂X_v, for the free points.
            let dv_axis: Vec<f64> = dv
                .iter()
                .enumerate()
                .map(|(v, d)| d[axis] * shown.weight(v) as f64)
                .collect();
            let grad = influence.transpose_times(&dv_axis);
            // The direction to move in: the gradient, less what would move a held point.
            let mut dir: Vec<DVec3> = free_list
                .iter()
                .map(|&a| DVec3::ZERO.with_x(grad[a]))
                .collect();
            holding
                .project_out(&mut dir)
                .ok_or(FfdError::VolumeUnreachable)?;
            // V is linear in this axis' coordinates, so dV = α Σ ∂V/∂P·dir exactly.
            let share = deficit / (3 - axis) as f64;
            let rate: f64 = free_list
                .iter()
                .zip(&dir)
                .map(|(&a, d)| grad[a] * d.x)
                .sum();
            let unheld: f64 = free_list.iter().map(|&a| grad[a] * grad[a]).sum();
            // Nothing free moves the volume along this axis (or only what the held points
            // forbid): try the next axis; three in a row means it cannot be done.
            if rate.is_nan() || rate <= 1e-12 * unheld || unheld == 0.0 {
                skipped += 1;
                if skipped == 3 {
                    return Err(FfdError::VolumeUnreachable);
                }
                continue;
            }
            skipped = 0;
            let alpha = share / rate;
            for (&a, d) in free_list.iter().zip(&dir) {
                work.points_mut()[a][axis] += (alpha * d.x) as f32;
            }
            if work.points().iter().any(|p| !p.is_finite()) {
                return Err(FfdError::VolumeUnreachable);
            }
        }
        *self = work;
        Ok(())
    }
}

/// How a mesh shows a lattice's deformation F: vertex v at c_v + w_v·F(y_v), with y_v =
/// `points[v]`, w_v = `weights[v]` (1 without) and c_v = `offsets[v]` (0 without). A
/// plain mesh is its rest points alone. A mask m or a strength s gives w = s·m and c =
/// (1 − w)·y (the vertex shows y + w·(F(y) − y)); a layer of a stack that others add to
/// adds their displacements to c.
#[derive(Clone, Copy, Debug)]
pub struct Shown<'a> {
    /// y: the points the lattice deforms (its own space).
    pub points: &'a [Vec3],
    /// w per point.
    pub weights: Option<&'a [f32]>,
    /// c per point (the lattice's space).
    pub offsets: Option<&'a [Vec3]>,
}

impl<'a> Shown<'a> {
    /// The points deformed wholly: F(y).
    pub fn plain(points: &'a [Vec3]) -> Self {
        Self {
            points,
            weights: None,
            offsets: None,
        }
    }

    fn check(&self) -> Result<(), FfdError> {
        let n = self.points.len();
        if self.weights.is_some_and(|w| w.len() != n) || self.offsets.is_some_and(|c| c.len() != n)
        {
            return Err(FfdError::LatticeMismatch);
        }
        if let Some(index) = self
            .weights
            .and_then(|w| w.iter().position(|w| !w.is_finite()))
        {
            return Err(FfdError::NonFinite {
                what: "shown weight",
                index,
            });
        }
        if let Some(index) = self
            .offsets
            .and_then(|c| c.iter().position(|c| !c.is_finite()))
        {
            return Err(FfdError::NonFinite {
                what: "shown offset",
                index,
            });
        }
        Ok(())
    }

    fn weight(&self, v: usize) -> f32 {
        self.weights.map_or(1.0, |w| w[v])
    }

    /// F(y) → c + w·F(y), in place.
    fn apply(&self, deformed: &mut [Vec3]) {
        if self.weights.is_none() && self.offsets.is_none() {
            return;
        }
        for (v, x) in deformed.iter_mut().enumerate() {
            let c = self.offsets.map_or(Vec3::ZERO, |c| c[v]);
            *x = c + *x * self.weight(v);
        }
    }
}

/// R_a(v) for every rest vertex: per-axis basis values for a polynomial lattice
/// (R_a = B_i(s)·B_j(t)·B_k(u), l + m + n + 3 numbers a vertex), the full row for a
/// rational one.
enum Influence {
    Separable { dims: [usize; 3], rows: Vec<f64> },
    Dense { n: usize, rows: Vec<f64> },
}

impl Influence {
    fn new(lattice: &Lattice, rest: &[Vec3]) -> Result<Self, FfdError> {
        let d = lattice.divisions();
        let dims = [d.x as usize + 1, d.y as usize + 1, d.z as usize + 1];
        if lattice.weights().is_some() {
            let n = lattice.point_count();
            let mut rows = vec![0.0; rest.len() * n];
            for (row, p) in rows.chunks_exact_mut(n).zip(rest) {
                lattice.influence(*p, row)?;
            }
            return Ok(Self::Dense { n, rows });
        }
        let per = dims.iter().sum::<usize>();
        let mut rows = vec![0.0; rest.len() * per];
        for (row, p) in rows.chunks_exact_mut(per).zip(rest) {
            lattice.axis_weights(*p, row)?;
        }
        Ok(Self::Separable { dims, rows })
    }

    /// g_a = Σ_v R_a(v)·x_v for every control point a (Rᵀx), on all cores with the
    /// `parallel` feature.
    fn transpose_times(&self, x: &[f64]) -> Vec<f64> {
        let (per, n) = match self {
            Self::Separable { dims, .. } => (dims.iter().sum(), dims.iter().product()),
            Self::Dense { n, .. } => (*n, *n),
        };
        let rows = match self {
            Self::Separable { rows, .. } | Self::Dense { rows, .. } => rows,
        };
        let add = |mut g: Vec<f64>, (row, xv): (&[f64], &f64)| {
            self.add_row(&mut g, row, *xv);
            g
        };
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            rows.par_chunks_exact(per)
                .zip(x.par_iter())
                .fold(|| vec![0.0; n], add)
                .reduce(
                    || vec![0.0; n],
                    |mut a, b| {
                        a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
                        a
                    },
                )
        }
        #[cfg(not(feature = "parallel"))]
        {
            rows.chunks_exact(per).zip(x).fold(vec![0.0; n], add)
        }
    }

    /// g += R(v)·x for one vertex's row.
    fn add_row(&self, g: &mut [f64], row: &[f64], x: f64) {
        if x == 0.0 {
            return;
        }
        match self {
            Self::Separable {
                dims: [nx, ny, nz], ..
            } => {
                let (bs, rest) = row.split_at(*nx);
                let (bt, bu) = rest.split_at(*ny);
                for (i, bi) in bs.iter().enumerate() {
                    if *bi == 0.0 {
                        continue;
                    }
                    for (j, bj) in bt.iter().enumerate() {
                        let w = bi * bj * x;
                        if w == 0.0 {
                            continue;
                        }
                        let at = (i * ny + j) * nz;
                        for (gk, bk) in g[at..at + nz].iter_mut().zip(bu) {
                            *gk += w * bk;
                        }
                    }
                }
            }
            Self::Dense { .. } => {
                for (ga, r) in g.iter_mut().zip(row) {
                    *ga += r * x;
                }
            }
        }
    }
}
