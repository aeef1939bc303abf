//! What a lattice is before any control point moves: the frame (eq. 1), the divisions and
//! bases, the rest grid (eq. 2), and what evaluation derives from them once (each axis's
//! basis as polynomials per knot span, binomial tables).
//!
//! A [`Layout`] is shared behind an [`Arc`]: every [`Lattice`](crate::Lattice) made from
//! it, its clones, and every [`Binding`](crate::Binding) made for it hold the same one,
//! so moving control points rebuilds nothing here, and "is this binding for this
//! lattice?" is one pointer comparison.

use std::sync::Arc;

use glam::{UVec3, Vec3};

use crate::basis::{AxisBasis, MAX_DIVISIONS};
use crate::kernel::AxisPlan;
use crate::{FfdError, Frame};

/// A lattice's frame, divisions (l, m, n), basis per axis and rest grid: everything that
/// does not depend on where the control points are.
pub struct Layout {
    frame: Frame,
    divisions: UVec3,
    bases: [AxisBasis; 3],
    /// Eq. (2), by flat index.
    rest: Vec<Vec3>,
    /// Per axis, what the kernel evaluates the basis from.
    axes: [AxisPlan; 3],
    /// The control point behind each entry of the net the kernel evaluates, where that
    /// is not the control points themselves (a Blender axis repeats its end points).
    net: Option<Vec<usize>>,
}

impl Layout {
    /// Checks the divisions and degrees and lays out the rest grid.
    ///
    /// # Errors
    /// [`FfdError::InvalidDivisions`] for a zero (except on an
    /// [`AxisBasis::Blender`] axis) or more than [`MAX_DIVISIONS`] along an axis; [`FfdError::InvalidDegree`] for a B-spline degree of 0, above
    /// [`MAX_BSPLINE_DEGREE`](crate::MAX_BSPLINE_DEGREE) or above its axis' divisions.
    pub fn new(
        frame: Frame,
        divisions: UVec3,
        bases: [AxisBasis; 3],
    ) -> Result<Arc<Self>, FfdError> {
        // One point along an axis (0 divisions) is a Blender lattice's, weight 1 throughout.
        let too_few =
            (0..3).any(|a| divisions[a] == 0 && !matches!(bases[a], AxisBasis::Blender(_)));
        if too_few || divisions.max_element() > MAX_DIVISIONS {
            return Err(FfdError::InvalidDivisions {
                divisions: divisions.to_array(),
            });
        }
        for (axis, basis) in bases.iter().enumerate() {
            basis.validate(axis, divisions[axis])?;
        }
        Ok(Arc::new(Self {
            rest: rest_grid(&frame, divisions, &bases),
            axes: [0, 1, 2].map(|a| AxisPlan::new(bases[a], divisions[a])),
            net: net_points(divisions, &bases),
            frame,
            divisions,
            bases,
        }))
    }

    /// The lattice frame (eq. 1).
    #[inline]
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// (l, m, n).
    #[inline]
    pub fn divisions(&self) -> UVec3 {
        self.divisions
    }

    /// The basis along s, t and u.
    #[inline]
    pub fn bases(&self) -> [AxisBasis; 3] {
        self.bases
    }

    /// The rest positions of the control points (eq. 2), by flat index.
    #[inline]
    pub fn rest_points(&self) -> &[Vec3] {
        &self.rest
    }

    /// The entries (i, j, k) of the net the kernel evaluates, `net_count` per axis
    /// ([`AxisBasis::net_count`]), in flat order (k fastest), and for each the flat index
    /// of the control point it holds; `None` where the net is the control points
    /// themselves (every axis but a Blender one). A shader that evaluates the spans the
    /// same way uploads the net in this order.
    #[inline]
    pub fn net_points(&self) -> Option<&[usize]> {
        self.net.as_deref()
    }

    /// What the kernel evaluates each axis's basis from.
    #[inline]
    pub(crate) fn axes(&self) -> &[AxisPlan; 3] {
        &self.axes
    }

    /// True if `a` and `b` are one layout, or two equal ones (same frame, divisions and
    /// bases): the pointer test first, so shared layouts never compare their contents.
    #[inline]
    pub fn same(a: &Arc<Self>, b: &Arc<Self>) -> bool {
        Arc::ptr_eq(a, b) || **a == **b
    }
}

/// Equal frames, divisions and bases (the rest grid and the tables follow from them).
impl PartialEq for Layout {
    fn eq(&self, other: &Self) -> bool {
        self.frame == other.frame && self.divisions == other.divisions && self.bases == other.bases
    }
}

impl std::fmt::Debug for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Layout")
            .field("frame", &self.frame)
            .field("divisions", &self.divisions)
            .field("bases", &self.bases)
            .finish_non_exhaustive()
    }
}

/// [`Layout::net_points`], laid out once per layout.
fn net_points(d: UVec3, bases: &[AxisBasis; 3]) -> Option<Vec<usize>> {
    if !bases.iter().any(|b| matches!(b, AxisBasis::Blender(_))) {
        return None;
    }
    let net = [0, 1, 2].map(|a| bases[a].net_count(d[a]) as usize);
    let point = |a: usize, v: usize| bases[a].point_of_entry(d[a], v as u32) as usize;
    let (pm, pn) = (d.y as usize + 1, d.z as usize + 1);
    let mut map = Vec::with_capacity(net[0] * net[1] * net[2]);
    for i in 0..net[0] {
        for j in 0..net[1] {
            for k in 0..net[2] {
                map.push((point(0, i) * pm + point(1, j)) * pn + point(2, k));
            }
        }
    }
    Some(map)
}

/// Eq. (2): P_ijk = X0 + (i/l)S + (j/m)T + (k/n)U, with i/l replaced by the Greville
/// abscissa on B-spline axes.
fn rest_grid(frame: &Frame, d: UVec3, bases: &[AxisBasis; 3]) -> Vec<Vec3> {
    let params = |a: usize| -> Vec<f32> {
        (0..=d[a])
            .map(|i| bases[a].rest_parameter(d[a], i))
            .collect()
    };
    let (ps, pt, pu) = (params(0), params(1), params(2));
    let mut out = Vec::with_capacity(ps.len() * pt.len() * pu.len());
    for &s in &ps {
        for &t in &pt {
            for &u in &pu {
                out.push(frame.world(Vec3::new(s, t, u)));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_layouts_are_the_same_and_others_are_not() {
        let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
        let a = Layout::new(f, UVec3::splat(3), [AxisBasis::CUBIC_BSPLINE; 3]).unwrap();
        let b = Layout::new(f, UVec3::splat(3), [AxisBasis::CUBIC_BSPLINE; 3]).unwrap();
        let c = Layout::new(f, UVec3::splat(3), [AxisBasis::Bernstein; 3]).unwrap();
        assert!(Layout::same(&a, &a.clone()));
        assert!(Layout::same(&a, &b), "equal contents, two allocations");
        assert!(!Layout::same(&a, &c), "other bases");
        let moved = Frame::from_aabb(Vec3::ZERO, Vec3::splat(2.0)).unwrap();
        let d = Layout::new(moved, UVec3::splat(3), [AxisBasis::CUBIC_BSPLINE; 3]).unwrap();
        assert!(!Layout::same(&a, &d), "another frame");
    }
}
