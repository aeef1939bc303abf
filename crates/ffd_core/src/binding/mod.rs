//! Precomputed per-point data, so that re-deforming after a control point moves does only
//! the sum of eq. (3).

use std::sync::Arc;

use glam::{Mat3, Vec3, Vec4};

use crate::kernel::{LANES, Plan};
use crate::{FfdError, Lattice, Layout};

mod kept;
mod layout;
mod rebind;
mod run;
use kept::KeptPlan;
use layout::{Cells, mixes_cells};
use run::Io;

/// Batches smaller than this run on the calling thread; rayon's hand-off costs more than
/// it saves below it.
#[cfg(feature = "parallel")]
const PARALLEL_THRESHOLD: usize = 32 * 1024;
/// Points per parallel task.
#[cfg(feature = "parallel")]
const TASK_POINTS: usize = 16 * 1024;

/// What a set of points needs for fast re-deformation: local coordinates (eq. 1), rest
/// positions, and the points grouped by B-spline cell within blocks of consecutive
/// points, chunked sixteen at a time.
///
/// The grouping is a layout for speed and depends on the CPU: where AVX-512 is there, a
/// lattice of many cells with at most sixteen control points along u groups points by
/// row of cells along u instead of by cell. Results are the same either way (each point
/// gives exactly what [`Lattice::deform_point`] gives, up to the power form's rounding on
/// busy cells).
///
/// A binding depends on the lattice's frame, divisions and bases, not on where its
/// control points are: moving control points needs no re-bind. It costs 24 bytes per
/// point, plus 4 for the sort order when points were reordered by cell, plus 12 per chunk
/// of up to sixteen points and 12 per cell summed in power form, plus one chunk of
/// padding ([`Binding::heap_bytes`]); and, once it has deformed, the lattice as its last
/// deformation flattened it (its control net, and the cells its points use in power form:
/// 12 bytes per control point and per coefficient, 64 coefficients per cubic cell), kept
/// so that the next deformation of the same lattice, or of the lattice with one control
/// point moved, does not flatten it again (a one-point move updates it in place:
/// eq. (3) is linear in the control points).
#[derive(Debug, Clone)]
pub struct Binding {
    /// The layout the points were bound to (shared with the lattice).
    layout: Arc<Layout>,
    len: usize,
    /// Local coordinates, in sorted order, one array per axis (SIMD-friendly).
    stu: [Vec<f32>; 3],
    /// Rest positions, in sorted order, one array per axis.
    rest: [Vec<f32>; 3],
    /// Sorted position → caller's index; `None` when that is the identity.
    order: Option<Vec<u32>>,
    /// Start of each chunk in sorted order, plus `len` at the end.
    chunk_starts: Vec<u32>,
    /// The B-spline cell shared by every point of each chunk, `[i, j, k, 0]`; or
    /// `[i, j, k, n]` for a chunk whose points share only the row (i, j) along u, in cells
    /// k..=k+n (see `layout.rs`).
    chunk_cells: Vec<[u8; 4]>,
    /// Some chunk mixes the cells of a row along u.
    cells_per_lane: bool,
    /// The cells summed in power form (`layout::power_slots`).
    power_cells: Vec<[u32; 3]>,
    /// Each chunk's index in `power_cells`, or `u32::MAX`.
    chunk_slots: Vec<u32>,
    /// The plan of the last deformation, for the next one (`kept.rs`).
    kept: KeptPlan,
}

/// Where [`Binding::deform`] reads rest attributes and writes deformed ones. Every slice
/// has one entry per bound point, in the order the points were bound.
pub struct DeformTargets<'a> {
    /// Deformed positions (required).
    pub positions: &'a mut [Vec3],
    /// Rest normals in, deformed unit normals out (cofactor transform, n' ∝ cof(J)·n).
    pub normals: Option<(&'a [Vec3], &'a mut [Vec3])>,
    /// Rest tangents in, deformed unit tangents out (t' ∝ J·t); w, the handedness sign,
    /// is kept.
    pub tangents: Option<(&'a [Vec4], &'a mut [Vec4])>,
    /// det(J), the local volume ratio (1: volume kept, below 0: turned inside out).
    pub volume_ratios: Option<&'a mut [f32]>,
    /// The full Jacobian J = ∂X_ffd/∂X.
    pub jacobians: Option<&'a mut [Mat3]>,
}

impl<'a> DeformTargets<'a> {
    /// Positions only.
    pub fn positions(positions: &'a mut [Vec3]) -> Self {
        Self {
            positions,
            normals: None,
            tangents: None,
            volume_ratios: None,
            jacobians: None,
        }
    }

    /// Positions and normals.
    pub fn with_normals(
        positions: &'a mut [Vec3],
        rest_normals: &'a [Vec3],
        normals: &'a mut [Vec3],
    ) -> Self {
        Self {
            normals: Some((rest_normals, normals)),
            ..Self::positions(positions)
        }
    }

    fn needs_jacobian(&self) -> bool {
        self.normals.is_some()
            || self.tangents.is_some()
            || self.volume_ratios.is_some()
            || self.jacobians.is_some()
    }
}

impl Binding {
    /// Binds `points` to `lattice`'s layout. Fails on a non-finite point.
    ///
    /// # Errors
    /// [`FfdError::NonFinite`] for a NaN or infinite point (its index), and
    /// [`FfdError::TooManyPoints`] beyond 2³² − 1 points.
    pub fn new(lattice: &Lattice, points: &[Vec3]) -> Result<Self, FfdError> {
        if points.len() >= u32::MAX as usize {
            return Err(FfdError::TooManyPoints {
                count: points.len(),
            });
        }
        let frame = *lattice.frame();
        let bases = lattice.bases();
        let d = lattice.divisions();
        let spans = [0, 1, 2].map(|a| bases[a].span_count(d[a]));
        let cell_count = spans.iter().product::<u32>() as usize;

        // Eq. (1) inverted for every point, and its cell (flat index).
        let mut local = Vec::with_capacity(points.len());
        let mut cells = Vec::with_capacity(if cell_count > 1 { points.len() } else { 0 });
        for (index, p) in points.iter().enumerate() {
            if !p.is_finite() {
                return Err(FfdError::NonFinite {
                    what: "point",
                    index,
                });
            }
            let stu = frame.local(*p);
            if cell_count > 1 {
                let c = [0, 1, 2].map(|a| bases[a].cell(d[a], stu[a]));
                cells.push((c[0] * spans[1] + c[1]) * spans[2] + c[2]);
            }
            local.push(stu);
        }

        // Mixing cells along u costs a lookup per control point: one permute with
        // AVX-512, three instructions with AVX2, where it is slower than sparse chunks.
        let mix = crate::simd_level() == crate::SimdLevel::Avx512
            && Plan::cells_per_lane_possible(bases, d);
        let layout = Cells::new(spans, mix, &cells);
        let block = layout.sort_block();
        let order = layout::sort(&cells, &layout, block);
        let source = |k: usize| order.as_ref().map_or(k, |o| o[k] as usize);
        let cell_of = |k: usize| if cell_count > 1 { cells[source(k)] } else { 0 };
        let n = points.len();
        let (chunk_starts, chunk_cells) = layout::chunks(n, cell_of, &layout, block);
        let cells_per_lane = chunk_cells.iter().any(|c| mixes_cells(*c));
        let (power_cells, chunk_slots) = layout::power_slots(&chunk_cells, cell_count);

        let mut stu: [Vec<f32>; 3] = std::array::from_fn(|_| Vec::with_capacity(n + LANES));
        let mut rest: [Vec<f32>; 3] = std::array::from_fn(|_| Vec::with_capacity(n + LANES));
        for k in 0..n {
            let src = source(k);
            for a in 0..3 {
                stu[a].push(local[src][a]);
                rest[a].push(points[src][a]);
            }
        }
        // Pad with copies of the last point, so that every chunk, short or not, loads
        // sixteen lanes straight from the arrays.
        for v in stu.iter_mut().chain(&mut rest) {
            let last = v.last().copied().unwrap_or(0.0);
            v.resize(n + LANES, last);
        }
        Ok(Self {
            layout: lattice.layout().clone(),
            len: n,
            stu,
            rest,
            order,
            chunk_starts,
            chunk_cells,
            cells_per_lane,
            power_cells,
            chunk_slots,
            kept: KeptPlan::default(),
        })
    }

    /// Number of bound points.
    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if no points are bound.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Heap memory held, in bytes (what its buffers have allocated, spare capacity
    /// included, and the plan kept from its last deformation; `tests/allocation.rs`
    /// checks it against a counting allocator).
    pub fn heap_bytes(&self) -> usize {
        let f = std::mem::size_of::<f32>();
        let axes: usize = self.stu.iter().chain(&self.rest).map(Vec::capacity).sum();
        axes * f
            + self.order.as_ref().map_or(0, |o| o.capacity() * 4)
            + self.chunk_starts.capacity() * 4
            + self.chunk_cells.capacity() * 4
            + self.power_cells.capacity() * 12
            + self.chunk_slots.capacity() * 4
            + self.kept.heap_bytes()
    }

    /// True if this binding was made for `lattice`'s frame, divisions and bases: its
    /// [`Layout`], or an equal one ([`Layout::same`]).
    pub fn fits(&self, lattice: &Lattice) -> bool {
        Layout::same(&self.layout, lattice.layout())
    }

    /// The layout the points were bound to.
    #[inline]
    pub fn layout(&self) -> &Arc<Layout> {
        &self.layout
    }

    /// Writes the deformed position of every bound point into `out` (eq. 3).
    ///
    /// # Errors
    /// As [`Binding::deform`].
    pub fn deform_positions(&self, lattice: &Lattice, out: &mut [Vec3]) -> Result<(), FfdError> {
        self.deform(lattice, DeformTargets::positions(out))
    }

    /// Deformed positions and, where asked, normals, tangents and volume ratios.
    ///
    /// Large batches run on all cores (feature `parallel`), small ones on this thread.
    ///
    /// # Errors
    /// [`FfdError::LatticeMismatch`] when `lattice` has another layout than the one bound
    /// (frame, divisions or bases; moved points and new weights are fine), and
    /// [`FfdError::LengthMismatch`] when a slice of `targets` is not one entry per bound point.
    /// Nothing is written then.
    pub fn deform(&self, lattice: &Lattice, targets: DeformTargets<'_>) -> Result<(), FfdError> {
        if !self.fits(lattice) {
            return Err(FfdError::LatticeMismatch);
        }
        lattice.validate()?;
        let check = |what, actual| {
            if actual == self.len {
                Ok(())
            } else {
                Err(FfdError::LengthMismatch {
                    what,
                    expected: self.len,
                    actual,
                })
            }
        };
        check("positions", targets.positions.len())?;
        if let Some((rest, out)) = &targets.normals {
            check("rest normals", rest.len())?;
            check("normals", out.len())?;
        }
        if let Some((rest, out)) = &targets.tangents {
            check("rest tangents", rest.len())?;
            check("tangents", out.len())?;
        }
        if let Some(out) = &targets.volume_ratios {
            check("volume ratios", out.len())?;
        }
        if let Some(out) = &targets.jacobians {
            check("jacobians", out.len())?;
        }
        let derivs = targets.needs_jacobian();
        let io = Io::new(targets);
        self.with_plan(lattice, |plan| {
            self.for_each_task(|range| self.run(plan, &io, range, derivs));
        });
        Ok(())
    }

    /// Adds control point `ijk`'s influence, B_i(s)·B_j(t)·B_k(u)·`delta`, to `positions`.
    ///
    /// Eq. (3) is linear in the control points, so after moving one point by `delta`
    /// this updates positions from the previous result at a fraction of the cost of
    /// [`Binding::deform_positions`] (one weight per point instead of the whole sum, and
    /// for B-splines only the points in that control point's support). Rounding
    /// accumulates over many updates: re-deform fully now and then (for example when a
    /// drag ends). Normals are not updated. Fails on a rational lattice.
    ///
    /// # Errors
    /// [`FfdError::LatticeMismatch`] for another layout, [`FfdError::LengthMismatch`] for
    /// `positions` of another length, [`FfdError::NonFinite`] for a non-finite `delta`,
    /// [`FfdError::IndexOutOfRange`] for `ijk`, and [`FfdError::RationalLattice`] for a
    /// rational lattice (deform it fully). Nothing is written then.
    pub fn add_point_influence(
        &self,
        lattice: &Lattice,
        ijk: glam::UVec3,
        delta: Vec3,
        positions: &mut [Vec3],
    ) -> Result<(), FfdError> {
        if !self.fits(lattice) {
            return Err(FfdError::LatticeMismatch);
        }
        if positions.len() != self.len {
            return Err(FfdError::LengthMismatch {
                what: "positions",
                expected: self.len,
                actual: positions.len(),
            });
        }
        if !delta.is_finite() {
            return Err(FfdError::NonFinite {
                what: "delta",
                index: 0,
            });
        }
        if lattice.index_of(ijk).is_none() {
            return Err(FfdError::IndexOutOfRange {
                ijk: ijk.to_array(),
            });
        }
        let ijk = [ijk.x as usize, ijk.y as usize, ijk.z as usize];
        let io = Io::new(DeformTargets::positions(positions));
        self.with_plan(lattice, |plan| {
            if plan.is_rational() {
                return Err(FfdError::RationalLattice);
            }
            self.for_each_task(|range| self.add_influence(plan, &io, range, ijk, delta));
            Ok(())
        })
    }

    /// Runs `f` with `lattice` as the kernel reads it: with the rows along u this
    /// binding's chunks need where they mix cells, and its cells in power form; the plan
    /// of the last deformation, brought up to date in place where `lattice` is the same
    /// or one point moved (`kept.rs`), else made anew.
    fn with_plan<R>(&self, lattice: &Lattice, f: impl FnOnce(&Plan) -> R) -> R {
        let make = || {
            let mut plan = lattice.plan();
            if self.cells_per_lane {
                plan.set_cells_per_lane();
            }
            plan.set_power_cells(&self.power_cells);
            plan
        };
        self.kept.with(lattice, &self.power_cells, make, f)
    }

    /// Runs `f` over ranges of chunks: on all cores for large bindings.
    fn for_each_task(&self, f: impl Fn(std::ops::Range<usize>) + Sync) {
        let chunks = self.chunk_starts.len() - 1;
        #[cfg(feature = "parallel")]
        if self.len >= PARALLEL_THRESHOLD {
            use rayon::prelude::*;
            let per_task = TASK_POINTS / LANES;
            let tasks = chunks.div_ceil(per_task);
            (0..tasks).into_par_iter().for_each(|t| {
                f(t * per_task..((t + 1) * per_task).min(chunks));
            });
            return;
        }
        f(0..chunks)
    }

    /// The Jacobian J = ∂X_ffd/∂X at every bound point, for callers that transform
    /// attributes of their own.
    ///
    /// # Errors
    /// As [`Binding::deform`].
    pub fn jacobians(&self, lattice: &Lattice, out: &mut [Mat3]) -> Result<(), FfdError> {
        let mut positions = vec![Vec3::ZERO; self.len];
        let mut targets = DeformTargets::positions(&mut positions);
        targets.jacobians = Some(out);
        self.deform(lattice, targets)
    }
}
