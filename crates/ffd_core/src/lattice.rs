//! The control lattice: the rest grid of eq. (2), the moved control points, and the
//! single-point evaluation of eq. (3) with its Jacobian.

use std::sync::{Arc, OnceLock};

use glam::{Mat3, UVec3, Vec3};

use crate::basis::AxisBasis;
use crate::kernel::Plan;
use crate::{FfdError, Frame, Layout};

/// What happens to points outside the lattice's parallelepiped.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum OutsidePolicy {
    /// Points outside stay exactly where they are. A mesh that sticks out of the box tears
    /// at the boundary once a boundary control point moves.
    Unaffected,
    /// A point outside moves with the displacement of the nearest boundary point in
    /// lattice coordinates (s, t, u clamped to [0, 1]), so the deformation is continuous
    /// across the boundary and a protruding mesh never tears. Inside the box both policies
    /// are the same.
    #[default]
    FollowBoundary,
    /// As `FollowBoundary`, faded out with the distance d from the boundary point:
    /// X' = X + w(d)·(F(c) − X(c)), with c the clamped (s, t, u), X(c) the boundary point
    /// at rest and w = 1 − smoothstep(min(d / distance, 1)) ([`crate::falloff()`]). At d = 0
    /// it is `FollowBoundary` in value and derivative; from d = `distance` on the point
    /// stays at rest. d is measured along [`Lattice::distance_axes`] (the frame's own
    /// space unless set), and the Jacobian includes the (F(c) − X(c)) ⊗ ∇w term.
    Falloff {
        /// How far outside the box the deformation fades to nothing, in the units of the
        /// space d is measured in. Not positive: a step (at rest as soon as outside).
        distance: f32,
    },
}

/// A free-form deformation lattice: a [`Layout`] (frame, divisions, a basis per axis,
/// the rest grid), (l+1)(m+1)(n+1) control points, optional NURBS weights and an
/// [`OutsidePolicy`].
///
/// Control point (i, j, k) has flat index (i·(m+1) + j)·(n+1) + k.
///
/// Clones share the layout. The first [`Lattice::deform_point`] after a change flattens
/// the control net for the kernel once and keeps it, so evaluating many single points on
/// an unchanged lattice costs only their sums.
pub struct Lattice {
    layout: Arc<Layout>,
    outside: OutsidePolicy,
    /// The frame's axes as seen in the space falloff distances are measured in, if not
    /// the frame's own ([`Lattice::set_distance_axes`]).
    distance_axes: Option<Mat3>,
    points: Vec<Vec3>,
    weights: Option<Vec<f32>>,
    /// The control net as the kernel reads it, for single points; emptied by every
    /// change (each `&mut self` method).
    single: OnceLock<Plan>,
}

impl Clone for Lattice {
    fn clone(&self) -> Self {
        Self {
            layout: self.layout.clone(),
            outside: self.outside,
            distance_axes: self.distance_axes,
            points: self.points.clone(),
            weights: self.weights.clone(),
            single: OnceLock::new(),
        }
    }
}

/// Same layout (see [`Layout::same`]), policy, control points and weights.
impl PartialEq for Lattice {
    fn eq(&self, other: &Self) -> bool {
        Layout::same(&self.layout, &other.layout)
            && self.outside == other.outside
            && self.distance_axes == other.distance_axes
            && self.points == other.points
            && self.weights == other.weights
    }
}

impl std::fmt::Debug for Lattice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lattice")
            .field("layout", &self.layout)
            .field("outside", &self.outside)
            .field("distance_axes", &self.distance_axes)
            .field("points", &self.points)
            .field("weights", &self.weights)
            .finish()
    }
}

impl Lattice {
    /// A Bernstein lattice over `frame` with `divisions` = (l, m, n), every control point
    /// at its rest position (eq. 2).
    ///
    /// # Errors
    /// As [`Layout::new`].
    pub fn new(frame: Frame, divisions: UVec3) -> Result<Self, FfdError> {
        Self::with_bases(frame, divisions, [AxisBasis::Bernstein; 3])
    }

    /// A lattice with a basis per axis (s, t, u).
    ///
    /// # Errors
    /// As [`Layout::new`].
    pub fn with_bases(
        frame: Frame,
        divisions: UVec3,
        bases: [AxisBasis; 3],
    ) -> Result<Self, FfdError> {
        Ok(Self::at_rest(Layout::new(frame, divisions, bases)?))
    }

    /// A lattice on `layout` with every control point at rest.
    pub fn at_rest(layout: Arc<Layout>) -> Self {
        Self {
            points: layout.rest_points().to_vec(),
            layout,
            outside: OutsidePolicy::default(),
            distance_axes: None,
            weights: None,
            single: OnceLock::new(),
        }
    }

    /// The frame, divisions, bases and rest grid, shared with clones and bindings.
    #[inline]
    pub fn layout(&self) -> &Arc<Layout> {
        &self.layout
    }

    /// The flattened net for single points, built on first use after a change.
    pub(crate) fn single_point_plan(&self) -> &Plan {
        self.single.get_or_init(|| {
            let mut plan = self.plan();
            // As a binding does: a single-cell lattice (Bernstein) in power form.
            if plan.cell_count() == 1 {
                plan.set_power_cells(&[[0, 0, 0]]);
            }
            plan
        })
    }

    /// Forgets the flattened net: the control net or policy is about to change.
    #[inline]
    fn changed(&mut self) {
        if self.single.get().is_some() {
            self.single = OnceLock::new();
        }
    }

    /// A Bernstein lattice on the axis-aligned box `min..max`.
    ///
    /// # Errors
    /// [`FfdError::DegenerateFrame`] for an empty box; else as [`Layout::new`].
    pub fn from_aabb(min: Vec3, max: Vec3, divisions: UVec3) -> Result<Self, FfdError> {
        Self::new(Frame::from_aabb(min, max)?, divisions)
    }

    /// Sets the policy for points outside the box (builder form).
    pub fn with_outside_policy(mut self, policy: OutsidePolicy) -> Self {
        self.changed();
        self.outside = policy;
        self
    }

    /// Sets the policy for points outside the box.
    pub fn set_outside_policy(&mut self, policy: OutsidePolicy) {
        self.changed();
        self.outside = policy;
    }

    /// The policy for points outside the box.
    #[inline]
    pub fn outside_policy(&self) -> OutsidePolicy {
        self.outside
    }

    /// Measures [`OutsidePolicy::Falloff`]'s distances in another space: `axes` are the
    /// frame's S, T, U as seen there (`None`: the frame's own space). A lattice mapped
    /// into another space by an affine map A (as bevy_ffd maps a lattice into each
    /// mesh's space) keeps measuring where it was made by setting the original frame's
    /// axes, since the outside offset in (s, t, u) is the same in both spaces.
    pub fn set_distance_axes(&mut self, axes: Option<Mat3>) {
        self.changed();
        self.distance_axes = axes;
    }

    /// The axes falloff distances are measured with: d = |axes · (stu − clamp(stu))|.
    #[inline]
    pub fn distance_axes(&self) -> Mat3 {
        self.distance_axes.unwrap_or_else(|| self.frame().axes())
    }

    /// The lattice frame (eq. 1).
    #[inline]
    pub fn frame(&self) -> &Frame {
        self.layout.frame()
    }

    /// (l, m, n).
    #[inline]
    pub fn divisions(&self) -> UVec3 {
        self.layout.divisions()
    }

    /// The basis along s, t and u.
    #[inline]
    pub fn bases(&self) -> [AxisBasis; 3] {
        self.layout.bases()
    }

    /// (l+1)(m+1)(n+1).
    #[inline]
    pub fn point_count(&self) -> usize {
        self.points.len()
    }

    /// Control points per axis, (l+1, m+1, n+1).
    #[inline]
    pub fn point_dims(&self) -> UVec3 {
        self.divisions() + UVec3::ONE
    }

    /// The flat index of control point `ijk`, or `None` if it is out of range.
    #[inline]
    pub fn index_of(&self, ijk: UVec3) -> Option<usize> {
        let d = self.point_dims();
        (ijk.x < d.x && ijk.y < d.y && ijk.z < d.z)
            .then(|| ((ijk.x * d.y + ijk.y) * d.z + ijk.z) as usize)
    }

    /// The (i, j, k) of a flat index.
    #[inline]
    pub fn ijk_of(&self, index: usize) -> UVec3 {
        let d = self.point_dims();
        let index = index as u32;
        UVec3::new(index / (d.y * d.z), (index / d.z) % d.y, index % d.z)
    }

    fn expect_index(&self, ijk: UVec3) -> usize {
        self.index_of(ijk).unwrap_or_else(|| {
            panic!(
                "control point {ijk} is outside a lattice of {} points",
                self.point_dims()
            )
        })
    }

    /// Current position of control point `ijk`.
    ///
    /// # Panics
    /// If `ijk` is out of range, like slice indexing; see [`Lattice::index_of`].
    #[inline]
    pub fn point(&self, ijk: UVec3) -> Vec3 {
        self.points[self.expect_index(ijk)]
    }

    /// Moves control point `ijk` to `p`.
    ///
    /// # Panics
    /// If `ijk` is out of range, like slice indexing; see [`Lattice::index_of`].
    #[inline]
    pub fn set_point(&mut self, ijk: UVec3, p: Vec3) {
        let i = self.expect_index(ijk);
        self.changed();
        self.points[i] = p;
    }

    /// Rest position of control point `ijk`: eq. (2), P_ijk = X0 + (i/l)S + (j/m)T + (k/n)U
    /// for Bernstein axes, the Greville abscissae for B-spline axes.
    ///
    /// # Panics
    /// If `ijk` is out of range.
    #[inline]
    pub fn rest_point(&self, ijk: UVec3) -> Vec3 {
        self.rest_points()[self.expect_index(ijk)]
    }

    /// All control points, by flat index.
    #[inline]
    pub fn points(&self) -> &[Vec3] {
        &self.points
    }

    /// All control points, mutable, by flat index.
    #[inline]
    pub fn points_mut(&mut self) -> &mut [Vec3] {
        self.changed();
        &mut self.points
    }

    /// All rest positions, by flat index.
    #[inline]
    pub fn rest_points(&self) -> &[Vec3] {
        self.layout.rest_points()
    }

    /// Puts every control point back at its rest position.
    pub fn reset(&mut self) {
        self.changed();
        self.points.copy_from_slice(self.layout.rest_points());
    }

    /// True when every control point is at rest and no weight differs from 1.
    pub fn is_undeformed(&self) -> bool {
        self.points == self.layout.rest_points()
            && self
                .weights
                .as_ref()
                .is_none_or(|w| w.iter().all(|&w| w == 1.0))
    }

    /// NURBS weights by flat index, or `None` for a non-rational lattice.
    #[inline]
    pub fn weights(&self) -> Option<&[f32]> {
        self.weights.as_deref()
    }

    /// Weight of control point `ijk` (1 for a non-rational lattice).
    ///
    /// # Panics
    /// If `ijk` is out of range.
    pub fn weight(&self, ijk: UVec3) -> f32 {
        let i = self.expect_index(ijk);
        self.weights.as_ref().map_or(1.0, |w| w[i])
    }

    /// Sets one NURBS weight, making the lattice rational. Weights must be finite and
    /// positive, and the largest at most [`MAX_WEIGHT_RATIO`]
    /// times the smallest (their overall scale does not matter: 1e-39 everywhere works). X = Σ w·B·P / Σ w·B (rational eq. 3): a larger weight pulls the volume
    /// towards its control point, even with every point at rest. An index out of range is
    /// an error, like a bad weight, and changes nothing.
    ///
    /// # Errors
    /// [`FfdError::IndexOutOfRange`] for `ijk`, [`FfdError::InvalidWeight`] for a weight that
    /// is not finite and positive, and [`FfdError::WeightRange`] when the weights would span
    /// more than [`MAX_WEIGHT_RATIO`]; [`FfdError::BlenderAxis`] on a lattice with an
    /// [`AxisBasis::Blender`] axis (Blender's lattices are applied as displacements, which
    /// weights have no meaning for). The lattice is left as it was.
    pub fn set_weight(&mut self, ijk: UVec3, weight: f32) -> Result<(), FfdError> {
        self.check_rational_allowed()?;
        let i = self.index_of(ijk).ok_or(FfdError::IndexOutOfRange {
            ijk: ijk.to_array(),
        })?;
        check_weight(i, weight)?;
        let n = self.points.len();
        let mut weights = self.weights.clone().unwrap_or_else(|| vec![1.0; n]);
        weights[i] = weight;
        check_range(&weights)?;
        self.changed();
        self.weights = Some(weights);
        Ok(())
    }

    /// Replaces all weights; `None` makes the lattice non-rational again.
    ///
    /// # Errors
    /// [`FfdError::LengthMismatch`] for a count other than one per control point, and as
    /// [`Lattice::set_weight`] for a bad weight or range or a Blender axis. The lattice is
    /// left as it was.
    pub fn set_weights(&mut self, weights: Option<Vec<f32>>) -> Result<(), FfdError> {
        if let Some(w) = &weights {
            self.check_rational_allowed()?;
            if w.len() != self.points.len() {
                return Err(FfdError::LengthMismatch {
                    what: "weights",
                    expected: self.points.len(),
                    actual: w.len(),
                });
            }
            for (i, &wi) in w.iter().enumerate() {
                check_weight(i, wi)?;
            }
            check_range(w)?;
        }
        self.changed();
        self.weights = weights;
        Ok(())
    }

    /// False for a lattice with an [`AxisBasis::Blender`] axis, which refuses NURBS
    /// weights ([`Lattice::set_weights`]).
    pub fn takes_weights(&self) -> bool {
        self.check_rational_allowed().is_ok()
    }

    /// Weights are for Bernstein and B-spline axes only.
    fn check_rational_allowed(&self) -> Result<(), FfdError> {
        match self
            .bases()
            .iter()
            .position(|b| matches!(b, AxisBasis::Blender(_)))
        {
            Some(axis) => Err(FfdError::BlenderAxis {
                axis,
                operation: "NURBS weights",
            }),
            None => Ok(()),
        }
    }

    /// Checks that every control point is finite (a NaN would spread to every point).
    ///
    /// # Errors
    /// [`FfdError::NonFinite`] naming the first control point that is NaN or infinite.
    pub fn validate(&self) -> Result<(), FfdError> {
        match self.points.iter().position(|p| !p.is_finite()) {
            Some(index) => Err(FfdError::NonFinite {
                what: "control point",
                index,
            }),
            None => Ok(()),
        }
    }

    /// True if `other` has the same frame, divisions and bases, so that a
    /// [`Binding`](crate::Binding) made for one serves the other.
    pub fn same_layout(&self, other: &Lattice) -> bool {
        Layout::same(&self.layout, &other.layout)
    }

    /// Local coordinates (s, t, u) of a point (eq. 1 inverted).
    #[inline]
    pub fn local(&self, x: Vec3) -> Vec3 {
        self.frame().local(x)
    }
}

/// The largest ratio between a lattice's largest and smallest NURBS weight. Beyond it the
/// light points' terms would vanish in single precision (their sum stays above ~1e-26
/// after the weights are divided by the largest).
pub const MAX_WEIGHT_RATIO: f32 = 1e20;

/// Refuses weights whose ratio max/min exceeds [`MAX_WEIGHT_RATIO`]. Any scale
/// below that works: evaluation divides the weights by the largest first.
fn check_range(weights: &[f32]) -> Result<(), FfdError> {
    let (min, max) = weights
        .iter()
        .fold((f32::MAX, 0.0f32), |(lo, hi), w| (lo.min(*w), hi.max(*w)));
    if max > min * MAX_WEIGHT_RATIO {
        Err(FfdError::WeightRange { min, max })
    } else {
        Ok(())
    }
}

fn check_weight(index: usize, weight: f32) -> Result<(), FfdError> {
    if weight.is_finite() && weight > 0.0 {
        Ok(())
    } else {
        Err(FfdError::InvalidWeight { index, weight })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_checked() {
        let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
        for divisions in [UVec3::new(0, 1, 1), UVec3::new(1, 65, 1)] {
            assert_eq!(
                Lattice::new(f, divisions).err(),
                Some(FfdError::InvalidDivisions {
                    divisions: divisions.to_array()
                })
            );
        }
        assert!(Lattice::new(f, UVec3::new(64, 1, 1)).is_ok());
        let bad = [AxisBasis::BSpline { degree: 3 }; 3];
        assert!(matches!(
            Lattice::with_bases(f, UVec3::new(2, 3, 3), bad),
            Err(FfdError::InvalidDegree { axis: 0, .. })
        ));
    }

    #[test]
    fn rest_grid_is_eq2() {
        let l =
            Lattice::from_aabb(Vec3::ZERO, Vec3::new(1.0, 2.0, 3.0), UVec3::new(1, 2, 3)).unwrap();
        assert_eq!(l.point_count(), 2 * 3 * 4);
        assert_eq!(l.point(UVec3::new(1, 1, 2)), Vec3::new(1.0, 1.0, 2.0));
        assert_eq!(
            l.ijk_of(l.index_of(UVec3::new(1, 2, 3)).unwrap()),
            UVec3::new(1, 2, 3)
        );
        assert_eq!(l.index_of(UVec3::new(2, 0, 0)), None);
    }

    #[test]
    fn weights_are_checked() {
        let mut l = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::ONE).unwrap();
        assert_eq!(
            l.set_weight(UVec3::ZERO, 0.0),
            Err(FfdError::InvalidWeight {
                index: 0,
                weight: 0.0
            })
        );
        assert_eq!(
            l.set_weight(UVec3::new(9, 0, 0), 2.0),
            Err(FfdError::IndexOutOfRange { ijk: [9, 0, 0] })
        );
        assert!(l.weights().is_none(), "a refused weight changes nothing");
        assert!(matches!(
            l.set_weight(UVec3::ZERO, f32::NAN),
            Err(FfdError::InvalidWeight { index: 0, weight }) if weight.is_nan()
        ));
        assert!(l.weights().is_none());
        l.set_weight(UVec3::ZERO, 2.0).unwrap();
        assert_eq!(l.weight(UVec3::ZERO), 2.0);
        assert_eq!(l.weight(UVec3::ONE), 1.0);
    }

    #[test]
    fn nan_control_point_is_reported() {
        let mut l = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::ONE).unwrap();
        l.set_point(UVec3::ONE, Vec3::NAN);
        assert!(matches!(
            l.validate(),
            Err(FfdError::NonFinite { index: 7, .. })
        ));
    }
}
