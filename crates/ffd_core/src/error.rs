//! The one error type of this crate.

use core::fmt;

/// Why a lattice, a binding or a batch deformation was refused.
///
/// Every fallible entry point returns this instead of panicking, so that a game can log
/// the problem once and keep the mesh as it was.
#[derive(Debug, Clone, PartialEq)]
pub enum FfdError {
    /// The frame's axes are zero-length, parallel or coplanar (for example the bounding box
    /// of a flat mesh). [`Frame::from_aabb_padded`](crate::Frame::from_aabb_padded) pads such boxes.
    DegenerateFrame {
        /// (T×U)·S, the signed volume of the parallelepiped.
        volume: f32,
    },
    /// A frame origin, axis or box corner is NaN or infinite.
    NonFiniteFrame,
    /// A division count is 0 or above [`MAX_DIVISIONS`](crate::MAX_DIVISIONS).
    InvalidDivisions {
        /// The divisions that were asked for, (l, m, n).
        divisions: [u32; 3],
    },
    /// A B-spline degree is 0, above [`MAX_BSPLINE_DEGREE`](crate::MAX_BSPLINE_DEGREE),
    /// or above that axis' division count.
    InvalidDegree {
        /// Axis 0 = s, 1 = t, 2 = u.
        axis: usize,
        /// The degree that was asked for.
        degree: u32,
        /// That axis' division count.
        divisions: u32,
    },
    /// A point to bind, a control point or a weight is NaN or infinite.
    NonFinite {
        /// What was not finite.
        what: &'static str,
        /// Its index in the slice it came from.
        index: usize,
    },
    /// A NURBS weight is zero or negative.
    InvalidWeight {
        /// The control point's flat index.
        index: usize,
        /// The weight given.
        weight: f32,
    },
    /// Two slices that must have one entry per bound point differ in length.
    LengthMismatch {
        /// What slice.
        what: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        actual: usize,
    },
    /// A binding was used with a lattice of another layout (frame, divisions or bases)
    /// than the one it was made for. Moving control points is fine; re-bind after
    /// changing anything else.
    LatticeMismatch,
    /// A control-point index beyond the lattice's (l+1, m+1, n+1) points.
    IndexOutOfRange {
        /// The index given.
        ijk: [u32; 3],
    },
    /// An incremental update was asked of a rational (NURBS) lattice, whose map is not
    /// linear in the control points; deform it fully instead.
    RationalLattice,
    /// More points than a binding can index (2³² − 1).
    TooManyPoints {
        /// The number of points given.
        count: usize,
    },
    /// More direct-manipulation handles than free (unpinned) control points: the handles
    /// cannot all be met.
    TooManyHandles {
        /// Handles given.
        handles: usize,
        /// Control points free to move.
        free: usize,
    },
    /// A triangle names a vertex beyond the positions, or the index list is not a whole
    /// number of triangles.
    InvalidTriangles {
        /// The first bad entry of the index list.
        index: usize,
    },
    /// The free control points cannot change the enclosed volume (all pinned, or the mesh
    /// encloses nothing they influence).
    VolumeUnreachable,
    /// The largest NURBS weight is more than [`MAX_WEIGHT_RATIO`](crate::MAX_WEIGHT_RATIO)
    /// times the smallest: in f32, the light points' terms would vanish next to the heavy
    /// one's.
    WeightRange {
        /// The smallest weight.
        min: f32,
        /// The largest weight.
        max: f32,
    },
    /// An operation that assumes the lattice reproduces straight lines (resampling) was
    /// asked of a Blender axis, whose Cardinal and B-Spline rows do not.
    BlenderAxis {
        /// Axis 0 = s, 1 = t, 2 = u.
        axis: usize,
        /// What was asked.
        operation: &'static str,
    },
    /// A Blender lattice or modifier description does not fit together (point counts,
    /// vertex weights per vertex, a non-invertible object matrix).
    BlenderScene {
        /// What does not fit.
        problem: String,
    },
}

impl fmt::Display for FfdError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BlenderAxis { axis, operation } => write!(
                f,
                "{operation} does not take Blender lattice axes (axis {axis} is one): \
                 their rest grid is not reproduced by the sum of its points"
            ),
            Self::BlenderScene { problem } => write!(f, "Blender lattice scene: {problem}"),
            Self::DegenerateFrame { volume } => write!(
                f,
                "degenerate lattice frame: the axes span no volume ((T×U)·S = {volume}); \
                 pad a flat bounding box with Frame::from_aabb_padded"
            ),
            Self::NonFiniteFrame => write!(f, "lattice frame has a NaN or infinite component"),
            Self::InvalidDivisions { divisions } => write!(
                f,
                "lattice divisions {divisions:?} are out of range: each must be 1..={}",
                crate::MAX_DIVISIONS
            ),
            Self::InvalidDegree {
                axis,
                degree,
                divisions,
            } => write!(
                f,
                "B-spline degree {degree} on axis {axis} is out of range: it must be \
                 1..={} and at most that axis' divisions ({divisions})",
                crate::MAX_BSPLINE_DEGREE
            ),
            Self::NonFinite { what, index } => write!(f, "{what} {index} is NaN or infinite"),
            Self::WeightRange { min, max } => write!(
                f,
                "NURBS weights from {min} to {max} span more than {:e}: the light points would \
                 vanish in single precision; keep max/min below that",
                crate::MAX_WEIGHT_RATIO
            ),
            Self::InvalidWeight { index, weight } => write!(
                f,
                "NURBS weight {weight} of control point {index} must be finite and positive"
            ),
            Self::LengthMismatch {
                what,
                expected,
                actual,
            } => write!(f, "{what} has {actual} entries, expected {expected}"),
            Self::LatticeMismatch => write!(
                f,
                "binding was made for a lattice with another frame, divisions or bases; re-bind"
            ),
            Self::IndexOutOfRange { ijk } => {
                write!(f, "control point {ijk:?} is outside the lattice")
            }
            Self::RationalLattice => write!(
                f,
                "incremental updates need a non-rational lattice (unequal NURBS weights make \
                 the map non-linear in the control points)"
            ),
            Self::TooManyPoints { count } => {
                write!(f, "{count} points are more than a binding can index")
            }
            Self::TooManyHandles { handles, free } => write!(
                f,
                "{handles} handles are more than the {free} free control points can meet"
            ),
            Self::InvalidTriangles { index } => write!(
                f,
                "triangle index list entry {index} is out of range (or the list is not a \
                 whole number of triangles)"
            ),
            Self::VolumeUnreachable => write!(
                f,
                "the free control points cannot change the enclosed volume"
            ),
        }
    }
}

impl std::error::Error for FfdError {}

/// Refuses points of which one is NaN or infinite, naming it as `what` with its index:
/// first a fold over every coordinate with no early exit, which the compiler vectorises
/// (|x| < ∞ is false for NaN and ±∞; rayon's hand-off would cost more than the scan for a
/// crowd's small meshes), the bad point looked for only when there is one. A sequential
/// layer's input is checked so every frame it moves.
///
/// # Errors
/// [`FfdError::NonFinite`] for the first point that is not finite.
pub fn all_finite(points: &[glam::Vec3], what: &'static str) -> Result<(), FfdError> {
    if coordinates(points)
        .iter()
        .fold(true, |ok, x| ok & (x.abs() < f32::INFINITY))
    {
        return Ok(());
    }
    match points.iter().position(|p| !p.is_finite()) {
        None => Ok(()),
        Some(index) => Err(FfdError::NonFinite { what, index }),
    }
}

/// The points' coordinates as one slice of floats, x0 y0 z0 x1 …
pub(crate) fn coordinates(points: &[glam::Vec3]) -> &[f32] {
    // SAFETY: Vec3 is three packed f32s (`#[repr(C)]`, align 4), so `n` of them are 3·n
    // initialised floats.
    unsafe { std::slice::from_raw_parts(points.as_ptr().cast(), 3 * points.len()) }
}
