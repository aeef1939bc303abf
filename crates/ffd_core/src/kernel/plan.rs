//! A lattice flattened for evaluation: per-axis basis data, the control net as the sums
//! read it, and per-thread scratch. Eq. (3) for a chunk is in [`super::chunk`].

use glam::{Mat3, Vec3};

use super::power_form::{
    AxisInPowers, MAX_POWER_DEGREE, PowerForm, bernstein_in_powers, spans_in_powers,
};
use super::span_poly::{self, SpanPolynomials, SpanTables};
use super::{CacheAligned, LANES, Lane, MAX_TERMS};
use std::sync::Arc;

use crate::Layout;
use crate::basis::AxisBasis;
use crate::lattice::OutsidePolicy;

/// What one axis needs to evaluate its basis.
pub(crate) struct AxisPlan {
    pub(super) basis: AxisBasis,
    pub(super) divisions: u32,
    pub(super) degree: usize,
    /// The basis on each knot span as polynomials (B-splines only).
    pub(super) spans: Vec<SpanPolynomials>,
    /// The basis on each cell in powers of the centred cell parameter (empty for
    /// Bernstein degrees above [`MAX_POWER_DEGREE`]).
    in_powers: AxisInPowers,
    /// C(n, i) and C(n−1, i) for the Bernstein basis of degree n.
    pub(super) binomial: [f32; MAX_TERMS],
    pub(super) binomial_lower: [f32; MAX_TERMS],
}

impl AxisPlan {
    pub(crate) fn new(basis: AxisBasis, divisions: u32) -> Self {
        let degree = basis.degree(divisions) as usize;
        let (spans, in_powers) = match basis {
            AxisBasis::Bernstein if degree <= MAX_POWER_DEGREE => {
                (Vec::new(), bernstein_in_powers(degree))
            }
            AxisBasis::Bernstein => (Vec::new(), Vec::new()),
            AxisBasis::BSpline { .. } => {
                let count = basis.span_count(divisions);
                let fitted = span_poly::fit_f64(degree, count);
                let lanes = span_poly::in_f32(degree, count, &fitted);
                (lanes, spans_in_powers(fitted))
            }
            AxisBasis::Blender(kind) => {
                // Every cell has the same weights, exact (no fitting): in the cell's
                // parameter x = t, as the B-spline spans are written.
                let count = basis.span_count(divisions);
                let cell = kind.cell_polynomials();
                let one: [[f64; span_poly::P1]; span_poly::P1] = std::array::from_fn(|r| {
                    std::array::from_fn(|e| if r < 4 && e < 4 { cell[r][e] } else { 0.0 })
                });
                let fitted = vec![one; count as usize];
                let lanes = span_poly::in_f32(degree, count, &fitted);
                (lanes, spans_in_powers(fitted))
            }
        };
        // Computed in f64: C(64, 32) ≈ 1.8·10¹⁸ is exact enough there and fits an f32.
        let binom = |n: usize, i: usize| crate::recurrence::binomial(n, i) as f32;
        let mut binomial = [0.0; MAX_TERMS];
        let mut binomial_lower = [0.0; MAX_TERMS];
        for i in 0..=degree {
            binomial[i] = binom(degree, i);
            if i < degree {
                binomial_lower[i] = binom(degree - 1, i);
            }
        }
        Self {
            basis,
            divisions,
            degree,
            spans,
            in_powers,
            binomial,
            binomial_lower,
        }
    }

    #[inline(always)]
    pub(crate) fn cell(&self, s: f32) -> u32 {
        self.basis.cell(self.divisions, s)
    }

    /// The net entries along this axis behind control index `i` (just `i` except on a
    /// Blender axis, whose end points fill several).
    #[inline(always)]
    pub(super) fn entries(&self, i: usize) -> std::ops::RangeInclusive<usize> {
        let e = self.basis.entries_of_point(self.divisions, i as u32);
        *e.start() as usize..=*e.end() as usize
    }
}

/// Basis values and derivatives along one axis for a chunk: entry `r` belongs to control
/// index `first + r`.
///
/// Aligned to a cache line, with the lanes first, so that no lane's load or store
/// straddles two lines.
#[repr(C, align(64))]
pub(crate) struct AxisLanes {
    pub(super) val: [Lane; MAX_TERMS],
    pub(super) der: [Lane; MAX_TERMS],
    pub(super) first: usize,
    pub(super) count: usize,
}

/// Reusable per-thread buffers (about 33 KiB, too big to rebuild per chunk), every lane
/// aligned to a cache line.
#[repr(C, align(64))]
pub(crate) struct Scratch {
    pub(super) axes: [AxisLanes; 3],
    /// Powers t^i and (1−t)^i for the Bernstein basis.
    pub(super) pow: [[Lane; MAX_TERMS]; 2],
    /// Each lane's knot span along u, where lanes differ in cell ([`Plan::evaluate`]
    /// with `u_per_lane`).
    pub(super) u_span: Lane,
}

thread_local! {
    /// One thread's scratch (33 KiB: zeroing one per call would cost a small batch more
    /// than its sums).
    static SCRATCH: std::cell::Cell<Option<Box<Scratch>>> = const { std::cell::Cell::new(None) };
}

impl Scratch {
    /// This thread's scratch, taken for the length of a call (and given back with
    /// [`Scratch::give_back`]), so that the kernel runs outside any closure (see
    /// `kernel::arr3`). A nested call, such as a rayon task stolen while waiting, finds
    /// none and makes its own. Nothing is read from it before it is written.
    pub(crate) fn take() -> Box<Self> {
        SCRATCH.take().unwrap_or_else(Self::new)
    }

    /// Returns the scratch taken by [`Scratch::take`] to this thread.
    pub(crate) fn give_back(self: Box<Self>) {
        SCRATCH.set(Some(self));
    }

    pub(crate) fn new() -> Box<Self> {
        let axis = || AxisLanes {
            first: 0,
            count: 0,
            val: [[0.0; LANES]; MAX_TERMS],
            der: [[0.0; LANES]; MAX_TERMS],
        };
        Box::new(Self {
            axes: [axis(), axis(), axis()],
            pow: [[[0.0; LANES]; MAX_TERMS]; 2],
            u_span: [0.0; LANES],
        })
    }
}

/// A lattice flattened for evaluation: the control net as displacements from the rest
/// grid (non-rational) or as homogeneous points (w·P, w) (NURBS), on its shared layout.
pub(crate) struct Plan {
    /// The per-axis basis data, computed once per layout.
    layout: Arc<Layout>,
    /// Flat index of control point (i, j, k) is i·stride_i + j·stride_j + k.
    pub(super) stride_i: usize,
    pub(super) stride_j: usize,
    /// Rows (i, j) along u for each i: stride_i / stride_j.
    pub(super) rows_per_i: usize,
    /// P_ijk − rest_ijk. Σ B·P_rest = X exactly (linear precision), so
    /// X_ffd = X + Σ B·(P − P_rest): an undeformed lattice moves nothing, bit for bit.
    pub(super) displacements: Vec<[f32; 3]>,
    /// (w·P, w) for rational lattices, empty otherwise.
    pub(super) homogeneous: Vec<[f32; 4]>,
    /// Eq. (3) in power form on the cells asked for ([`Plan::set_power_cells`]): of the
    /// displacements, or of the homogeneous points; `None` where an axis has no power
    /// form (high Bernstein degrees).
    pub(super) power: (Option<PowerForm<3>>, Option<PowerForm<4>>),
    /// The control net row by row along u, for chunks whose points differ in cell along
    /// u ([`Plan::set_cells_per_lane`]).
    pub(super) per_lane: Option<RowsAlongU>,
    pub(super) axes_matrix: Mat3,
    pub(super) gradients: Mat3,
    pub(super) outside: OutsidePolicy,
    /// The frame's axes in the space [`OutsidePolicy::Falloff`] measures distances in.
    pub(super) distance_axes: Mat3,
    /// Local coordinates this far outside [0, 1] still count as inside
    /// ([`Frame::inside_tolerance`](crate::Frame::inside_tolerance)).
    pub(super) inside_tolerance: f32,
}

/// The control net row (i, j) by row along u, control index k in lane k, and the u
/// axis's span polynomials span by span: what chunks whose points lie in different cells
/// along u read per lane ([`CellPerLane`](super::contract::CellPerLane)).
pub(super) struct RowsAlongU {
    pub(super) displacements: Vec<CacheAligned<[Lane; 3]>>,
    pub(super) homogeneous: Vec<CacheAligned<[Lane; 4]>>,
    pub(super) spans: SpanTables,
}

impl Plan {
    /// Flattens a lattice: its control points, weights and outside policy on `layout`
    /// (whose rest grid `points` are displaced from). On Blender axes the net has more
    /// entries than the lattice has points ([`AxisBasis::net_count`]): each entry holds
    /// the point Blender's clamped index reads there.
    pub(crate) fn new(
        layout: &Arc<Layout>,
        points: &[Vec3],
        weights: Option<&[f32]>,
        outside: OutsidePolicy,
        distance_axes: Mat3,
    ) -> Self {
        let d = layout.divisions();
        let rest = layout.rest_points();
        let frame = layout.frame();
        let bases = layout.bases();
        let net = [0, 1, 2].map(|a| bases[a].net_count(d[a]) as usize);
        let (m1, n1) = (net[1], net[2]);
        // Equal weights cancel in Σ w·B·P / Σ w·B, so such a lattice takes the
        // non-rational path and gives exactly the non-rational result.
        let weights = weights.filter(|w| w.iter().any(|&x| x != w[0]));
        let (mut displacements, mut homogeneous): (Vec<[f32; 3]>, Vec<[f32; 4]>) = match weights {
            None => (
                points
                    .iter()
                    .zip(rest)
                    .map(|(p, r)| (*p - *r).to_array())
                    .collect(),
                Vec::new(),
            ),
            Some(w) => {
                // Only ratios matter: divide by the largest weight so w·P cannot overflow
                // and tiny weights (1e-39) are not subnormal.
                let max = w.iter().fold(0.0f32, |m, w| m.max(*w));
                (
                    Vec::new(),
                    points
                        .iter()
                        .zip(w)
                        .map(|(p, w)| {
                            let w = w / max;
                            [p.x * w, p.y * w, p.z * w, w]
                        })
                        .collect(),
                )
            }
        };
        if let Some(map) = layout.net_points() {
            if !displacements.is_empty() {
                displacements = map.iter().map(|&p| displacements[p]).collect();
            }
            if !homogeneous.is_empty() {
                homogeneous = map.iter().map(|&p| homogeneous[p]).collect();
            }
        }
        let axes = layout.axes();
        let degrees = [axes[0].degree, axes[1].degree, axes[2].degree];
        let spans = [0, 1, 2].map(|a| axes[a].in_powers.len() as u32);
        let power = if axes.iter().any(|a| a.in_powers.is_empty()) {
            (None, None)
        } else if homogeneous.is_empty() {
            (Some(PowerForm::new(degrees, spans)), None)
        } else {
            (None, Some(PowerForm::new(degrees, spans)))
        };
        Self {
            layout: layout.clone(),
            stride_i: m1 * n1,
            stride_j: n1,
            rows_per_i: m1,
            displacements,
            homogeneous,
            power,
            per_lane: None,
            axes_matrix: frame.axes(),
            gradients: frame.inverse_axes(),
            outside,
            distance_axes,
            inside_tolerance: frame.inside_tolerance(),
        }
    }

    /// The layout it was made on.
    #[inline]
    pub(crate) fn layout(&self) -> &Arc<Layout> {
        &self.layout
    }

    #[inline]
    pub(crate) fn axes(&self) -> &[AxisPlan; 3] {
        self.layout.axes()
    }

    #[inline]
    pub(crate) fn is_rational(&self) -> bool {
        !self.homogeneous.is_empty()
    }

    /// Cells of the lattice: B-spline spans per axis multiplied (1 for Bernstein).
    pub(crate) fn cell_count(&self) -> usize {
        self.axes().iter().map(|a| a.spans.len().max(1)).product()
    }

    /// Puts eq. (3) into power form on `cells`: [`Plan::evaluate`] with slot `n` then
    /// sums cell `cells[n]` by Horner's rule. Worth it for cells that many points share
    /// (the conversion costs about as much as a few chunks).
    pub(crate) fn set_power_cells(&mut self, cells: &[[u32; 3]]) {
        let axes = [0, 1, 2].map(|a| &self.layout.axes()[a].in_powers);
        let bspline = [0, 1, 2].map(|a| self.layout.axes()[a].basis != AxisBasis::Bernstein);
        let strides = self.strides();
        if let Some(p) = &mut self.power.0 {
            p.set_cells(axes, bspline, &self.displacements, strides, cells);
        }
        if let Some(p) = &mut self.power.1 {
            p.set_cells(axes, bspline, &self.homogeneous, strides, cells);
        }
    }

    /// Control point `index` (flat, i·stride_i + j·stride_j + k) now has displacement
    /// `displacement` from its rest point: the net, its rows along u and the power form
    /// on `cells` (the cells [`Plan::set_power_cells`] was given) updated in place, as
    /// eq. (3) is linear in the control points. The net's entry is exactly what
    /// [`Plan::new`] makes; the power form is within about an ulp per update of a rebuilt
    /// one ([`PowerForm::add_entry`]). False, with nothing changed, for a plan that
    /// cannot be updated so (rational, or a Blender axis's net, where one point fills
    /// several entries): make it anew.
    pub(crate) fn move_point(
        &mut self,
        index: usize,
        displacement: [f32; 3],
        cells: &[[u32; 3]],
    ) -> bool {
        if self.is_rational() || self.layout.net_points().is_some() {
            return false;
        }
        let old = std::mem::replace(&mut self.displacements[index], displacement);
        let n1 = self.stride_j;
        if let Some(rows) = &mut self.per_lane {
            let row = &mut rows.displacements[index / n1].0;
            for (c, d) in displacement.iter().enumerate() {
                row[c][index % n1] = *d;
            }
        }
        if let Some(p) = &mut self.power.0 {
            let axes = [0, 1, 2].map(|a| &self.layout.axes()[a].in_powers);
            let bspline = [0, 1, 2].map(|a| self.layout.axes()[a].basis != AxisBasis::Bernstein);
            let ijk = [
                index / self.stride_i,
                (index % self.stride_i) / n1,
                index % n1,
            ];
            let delta = std::array::from_fn(|c| f64::from(displacement[c]) - f64::from(old[c]));
            p.add_entry(axes, bspline, cells, ijk, delta);
        }
        true
    }

    /// Heap bytes held (the layout, shared, not counted).
    pub(crate) fn heap_bytes(&self) -> usize {
        let rows = self.per_lane.as_ref().map_or(0, |r| {
            r.displacements.capacity() * std::mem::size_of::<CacheAligned<[Lane; 3]>>()
                + r.homogeneous.capacity() * std::mem::size_of::<CacheAligned<[Lane; 4]>>()
        });
        self.displacements.capacity() * 12
            + self.homogeneous.capacity() * 16
            + self.power.0.as_ref().map_or(0, PowerForm::heap_bytes)
            + self.power.1.as_ref().map_or(0, PowerForm::heap_bytes)
            + rows
    }

    /// True if chunks may hold points of different cells along u: a B-spline axis of at
    /// most sixteen control points (one register per row of them), more than one span.
    pub(crate) fn cells_per_lane_possible(bases: [AxisBasis; 3], d: glam::UVec3) -> bool {
        matches!(bases[2], AxisBasis::BSpline { .. } | AxisBasis::Blender(_))
            && (bases[2].net_count(d.z) as usize) <= LANES
            && bases[2].span_count(d.z) > 1
    }

    /// Lays the control net out row by row along u, so that [`Plan::evaluate`] can take
    /// chunks whose points differ in cell along u (`u_per_lane`). Does nothing where
    /// [`Plan::cells_per_lane_possible`] is false.
    pub(crate) fn set_cells_per_lane(&mut self) {
        let u = &self.axes()[2];
        let Some(spans) = SpanTables::new(&u.spans) else {
            return;
        };
        if self.stride_j > LANES {
            return;
        }
        let n1 = self.stride_j;
        fn rows<const C: usize>(q: &[[f32; C]], n1: usize) -> Vec<CacheAligned<[Lane; C]>> {
            q.chunks(n1)
                .map(|row| {
                    let mut r = [[0.0; LANES]; C];
                    for (k, p) in row.iter().enumerate() {
                        for c in 0..C {
                            r[c][k] = p[c];
                        }
                    }
                    CacheAligned(r)
                })
                .collect()
        }
        self.per_lane = Some(RowsAlongU {
            displacements: rows(&self.displacements, n1),
            homogeneous: rows(&self.homogeneous, n1),
            spans,
        });
    }

    #[inline(always)]
    fn strides(&self) -> [usize; 2] {
        [self.stride_i, self.stride_j]
    }
}
