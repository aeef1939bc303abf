//! A box around a deformed shape, from the control points alone (for culling a mesh
//! deformed where its vertices are not seen, as on the GPU).

use glam::Vec3;

use crate::{Lattice, OutsidePolicy};

impl Lattice {
    /// A box that contains the deformed image of every point of the rest box
    /// `rest_min..rest_max`, in O(control points).
    ///
    /// Why it holds: the basis functions are non-negative and sum to 1 (Blender's
    /// Cardinal and Catmull-Rom rows, which dip below 0, widen the box by their Σ|w|). A non-rational
    /// lattice moves a point by Σ B·(P − P_rest), an average of the control points'
    /// displacements, so every point moves by at most their per-axis range (outside the
    /// box too: `FollowBoundary` moves it like its boundary point, `Unaffected` not at all).
    /// A rational lattice puts a point inside the box within the control points' own box;
    /// one outside keeps its offset from its boundary point, which is in that box too.
    pub fn deformed_bounds(&self, rest_min: Vec3, rest_max: Vec3) -> (Vec3, Vec3) {
        let rational = self.weights().is_some_and(|w| w.iter().any(|&x| x != w[0]));
        // A faded point moves by w·(what `FollowBoundary` moves it by), 0 ≤ w ≤ 1: it lies
        // between its rest place and that, so the box of both holds it.
        let fades = matches!(self.outside_policy(), OutsidePolicy::Falloff { .. });
        let unaffected = self.outside_policy() == OutsidePolicy::Unaffected;
        if !rational {
            let (mut lo, mut hi) = hull(
                self.points()
                    .iter()
                    .zip(self.rest_points())
                    .map(|(p, r)| *p - *r),
            );
            // Blender's cardinal rows have negative weights (Σ|w| = L ≥ 1 per axis, the
            // product over the axes): Σ w·D then lies within the range widened by
            // (L − 1)/2 of its width on each side, since Σw⁺ = (L + 1)/2, Σw⁻ = (L − 1)/2.
            let spill: f32 = self
                .bases()
                .iter()
                .map(|b| match b {
                    crate::AxisBasis::Blender(kind) => kind.max_abs_sum() as f32,
                    _ => 1.0,
                })
                .product();
            if spill > 1.0 {
                let widen = (hi - lo) * ((spill - 1.0) / 2.0);
                (lo, hi) = (lo - widen, hi + widen);
            }
            if unaffected || fades {
                // Points outside stay put (or fade): a displacement of zero is possible too.
                (lo, hi) = (lo.min(Vec3::ZERO), hi.max(Vec3::ZERO));
            }
            return (rest_min + lo, rest_max + hi);
        }
        let (p_lo, p_hi) = hull(self.points().iter().copied());
        // The lattice box's corners, seen from the world.
        let f = self.frame();
        let (b_lo, b_hi) = hull((0..8).map(|i| {
            f.world(Vec3::new(
                (i & 1) as f32,
                ((i >> 1) & 1) as f32,
                ((i >> 2) & 1) as f32,
            ))
        }));
        // Inside: within the control points' box. Outside: F(c) + (X − c), with F(c) in
        // that box and c on the lattice box; or X itself when unaffected.
        let mut lo = p_lo;
        let mut hi = p_hi;
        let sticks_out = rest_min.cmplt(b_lo).any() || rest_max.cmpgt(b_hi).any();
        if sticks_out {
            if unaffected {
                (lo, hi) = (lo.min(rest_min), hi.max(rest_max));
            } else {
                (lo, hi) = (
                    lo.min(rest_min + p_lo - b_hi),
                    hi.max(rest_max + p_hi - b_lo),
                );
                if fades {
                    (lo, hi) = (lo.min(rest_min), hi.max(rest_max));
                }
            }
        }
        (lo, hi)
    }
}

/// The box of `points`.
fn hull(points: impl Iterator<Item = Vec3>) -> (Vec3, Vec3) {
    points.fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
        (lo.min(p), hi.max(p))
    })
}
