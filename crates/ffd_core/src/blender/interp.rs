//! Blender's lattice interpolation along one axis: a regular row of points with cells
//! between them, each cell's value a blend of the four points around it (two for
//! Linear), the indices clamped at the ends.
//!
//! Per axis, a point at grid coordinate u (0 at the first point, 1 at the next, …) lies in
//! cell i = ⌊u⌋ at t = u − i, and takes the points i−1, i, i+1, i+2, each index clamped
//! into 0..n, with the weights below. The deformation is applied as displacements from
//! the rest grid, X' = X + Σ w·(P − P_rest), so the rest lattice is the identity whatever
//! the weights (Cardinal does not reproduce straight lines, so the sum of w·P would not).
//!
//! These are the standard curve bases (observed against Blender's output, not taken
//! from its source):
//! - Linear: (1 − t, t) on points i, i+1.
//! - Cardinal with tension τ: the cubic Hermite blend with tangents τ·(P_(i+1) − P_(i−1)):
//!   w_(i−1) = −τ·t(1−t)², w_i = 1 − (3−τ)t² + (2−τ)t³, w_(i+1) = τt + (3−2τ)t² + (τ−2)t³,
//!   w_(i+2) = −τ·t²(1−t). Blender's Cardinal has τ = 0.71, its Catmull-Rom τ = ½.
//! - B-Spline: the uniform cubic B-spline, ((1−t)³, 3t³−6t²+4, −3t³+3t²+3t+1, t³)/6. It
//!   does not pass through its points.
//!
//! In `ffd_core` such an axis is [`AxisBasis::Blender`](crate::AxisBasis::Blender). Its
//! frame spans one cell beyond the first and the last point on each side, which is where
//! Blender's weights stop changing (beyond it every index clamps to the end point), so
//! the lattice's [`OutsidePolicy::FollowBoundary`](crate::OutsidePolicy) holds the value
//! there, as Blender does.

/// How Blender interpolates a lattice along one axis (the Lattice object's
/// "Interpolation Type" U, V, W).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Interpolation {
    /// Piecewise linear between neighbouring points.
    Linear,
    /// The cardinal spline with tension [`Interpolation::CARDINAL_TENSION`]: through its
    /// points, slightly overshooting.
    Cardinal,
    /// The Catmull-Rom spline (cardinal with tension ½): through its points.
    CatmullRom,
    /// The uniform cubic B-spline: smoothest (C²), does not pass through its points.
    /// Blender's default.
    #[default]
    BSpline,
}

impl Interpolation {
    /// The tension of Blender's Cardinal interpolation (fitted to its output to 6e-8).
    pub const CARDINAL_TENSION: f64 = 0.71;

    /// All four, in Blender's menu order.
    pub const ALL: [Self; 4] = [
        Self::Linear,
        Self::Cardinal,
        Self::CatmullRom,
        Self::BSpline,
    ];

    /// The type from the name `.ffd.json` files use: "LINEAR", "CARDINAL", "CATMULL_ROM",
    /// "BSPLINE" (Blender's `KEY_` prefix accepted too).
    pub fn from_blender_name(name: &str) -> Option<Self> {
        match name.strip_prefix("KEY_").unwrap_or(name) {
            "LINEAR" => Some(Self::Linear),
            "CARDINAL" => Some(Self::Cardinal),
            "CATMULL_ROM" => Some(Self::CatmullRom),
            "BSPLINE" => Some(Self::BSpline),
            _ => None,
        }
    }

    /// Polynomial degree of a cell's weights: 1 for Linear, 3 otherwise. A cell blends
    /// degree + 1 points.
    #[inline]
    pub fn degree(self) -> u32 {
        match self {
            Self::Linear => 1,
            _ => 3,
        }
    }

    /// Points before the cell's own that its weights reach: 0 for Linear (points i, i+1),
    /// 1 for the cubics (i−1 … i+2).
    #[inline]
    pub fn lead(self) -> u32 {
        self.degree().div_ceil(2) - 1
    }

    /// The weights of a cell as polynomials in t ∈ [0, 1]: `[r][e]` is the coefficient of
    /// t^e in the weight of the cell's r-th point (point i − lead + r). The same in every
    /// cell: the grid is uniform.
    pub fn cell_polynomials(self) -> [[f64; 4]; 4] {
        let cardinal = |c: f64| {
            [
                [0.0, -c, 2.0 * c, -c],
                [1.0, 0.0, c - 3.0, 2.0 - c],
                [0.0, c, 3.0 - 2.0 * c, c - 2.0],
                [0.0, 0.0, -c, c],
            ]
        };
        match self {
            Self::Linear => [
                [1.0, -1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0; 4],
                [0.0; 4],
            ],
            Self::Cardinal => cardinal(Self::CARDINAL_TENSION),
            Self::CatmullRom => cardinal(0.5),
            Self::BSpline => {
                let s = 1.0 / 6.0;
                [
                    [s, -3.0 * s, 3.0 * s, -s],
                    [4.0 * s, 0.0, -6.0 * s, 3.0 * s],
                    [s, 3.0 * s, 3.0 * s, -3.0 * s],
                    [0.0, 0.0, 0.0, s],
                ]
            }
        }
    }

    /// The weights of the cell's points at t and their derivatives d/dt (entries past
    /// degree + 1 are zero).
    pub fn cell_weights(self, t: f64) -> ([f64; 4], [f64; 4]) {
        let poly = self.cell_polynomials();
        let mut w = [0.0; 4];
        let mut dw = [0.0; 4];
        for r in 0..4 {
            let c = poly[r];
            w[r] = c[0] + t * (c[1] + t * (c[2] + t * c[3]));
            dw[r] = c[1] + t * (2.0 * c[2] + t * 3.0 * c[3]);
        }
        (w, dw)
    }

    /// The largest Σ|w| of a cell's weights over t: 1 where they are never negative,
    /// 1 + τ/2 for the cardinal splines (whose outer weights dip to −τ/8 at t = ½). It
    /// bounds how far a blend of displacements can reach beyond their range.
    pub fn max_abs_sum(self) -> f64 {
        match self {
            Self::Linear | Self::BSpline => 1.0,
            Self::Cardinal => 1.0 + Self::CARDINAL_TENSION / 2.0,
            Self::CatmullRom => 1.25,
        }
    }
}

/// A Blender axis of `points` points (1 ..= 65) in `ffd_core`'s terms: the cells from one
/// before the first point to one after the last, each of unit width in the grid
/// coordinate.
///
/// The kernel evaluates it as a uniform piecewise polynomial over a *virtual* row of
/// `points + 1 + degree` entries, span c reading entries c ..= c + degree, entry v being
/// point clamp(v − lead − 1, 0, points − 1). This is Blender's index clamping laid out
/// once, so that every cell reads consecutive entries.
pub(crate) mod axis {
    use super::Interpolation;

    /// Cells (knot spans) along the axis: one beyond each end point.
    #[inline]
    pub(crate) fn spans(points: u32) -> u32 {
        points + 1
    }

    /// Entries of the virtual row.
    #[inline]
    pub(crate) fn net_count(kind: Interpolation, points: u32) -> u32 {
        spans(points) + kind.degree()
    }

    /// The point behind virtual entry `v`.
    #[inline]
    pub(crate) fn point_of(kind: Interpolation, points: u32, v: u32) -> u32 {
        v.saturating_sub(kind.lead() + 1).min(points - 1)
    }

    /// The virtual entries behind point `i`: a run of consecutive entries.
    #[inline]
    pub(crate) fn entries_of(
        kind: Interpolation,
        points: u32,
        i: u32,
    ) -> std::ops::RangeInclusive<u32> {
        let shift = kind.lead() + 1;
        let first = if i == 0 { 0 } else { i + shift };
        let last = if i + 1 == points {
            net_count(kind, points) - 1
        } else {
            i + shift
        };
        first..=last
    }
}
