//! The plan a binding's last deformation used (the lattice flattened for the kernel, its
//! cells in power form), kept for the next one: a lattice that did not change is not
//! flattened again, and one whose single control point moved (a drag) is updated in
//! place, since eq. (3) is linear in the control points (`Plan::move_point`).
//!
//! Made anew, as a deformation without it would make it, whenever more than one point,
//! a weight, the layout or the outside policy changed; when the moved point is back at
//! rest (so that a lattice put back gives back the rest shape bit for bit); and after
//! [`MAX_IN_PLACE`] updates in place (each rounds the power form by about an ulp).

use std::sync::{Mutex, TryLockError};

use glam::{Mat3, Vec3};

use crate::kernel::Plan;
use crate::lattice::OutsidePolicy;
use crate::{Lattice, Layout};

/// Updates in place before the plan is made anew, bounding the rounding they add.
pub(super) const MAX_IN_PLACE: u32 = 32;

/// A binding's kept plan. Cloned empty; shared by the threads deforming one binding at
/// once (one keeps it, the others make their own as if there were none).
#[derive(Default)]
pub(super) struct KeptPlan(Mutex<Option<Box<Kept>>>);

struct Kept {
    plan: Plan,
    /// What the plan was made from.
    points: Vec<Vec3>,
    weights: Option<Vec<f32>>,
    outside: OutsidePolicy,
    distance_axes: Mat3,
    /// Updates in place since it was made.
    in_place: u32,
}

impl Clone for KeptPlan {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl std::fmt::Debug for KeptPlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("KeptPlan")
    }
}

impl KeptPlan {
    /// Runs `f` with the plan of `lattice` for these `cells` (the binding's power
    /// cells): the kept one, brought up to date, or one made by `make`.
    pub(super) fn with<R>(
        &self,
        lattice: &Lattice,
        cells: &[[u32; 3]],
        make: impl Fn() -> Plan,
        f: impl FnOnce(&Plan) -> R,
    ) -> R {
        let mut kept = match self.0.try_lock() {
            Ok(kept) => kept,
            // A panic while it was held (inside `f`): whatever it holds is made anew.
            Err(TryLockError::Poisoned(p)) => {
                self.0.clear_poison();
                let mut kept = p.into_inner();
                *kept = None;
                kept
            }
            // Another thread is deforming this binding now.
            Err(TryLockError::WouldBlock) => return f(&make()),
        };
        if !kept.as_mut().is_some_and(|k| k.follow(lattice, cells)) {
            let plan = make();
            let k = match kept.as_mut() {
                Some(k) => {
                    k.plan = plan;
                    k
                }
                None => kept.insert(Box::new(Kept {
                    plan,
                    points: Vec::new(),
                    weights: None,
                    outside: OutsidePolicy::default(),
                    distance_axes: Mat3::IDENTITY,
                    in_place: 0,
                })),
            };
            k.made_from(lattice);
        }
        f(&kept.as_ref().expect("kept above").plan)
    }

    /// Heap bytes held.
    pub(super) fn heap_bytes(&self) -> usize {
        let Ok(kept) = self.0.lock() else { return 0 };
        kept.as_ref().map_or(0, |k| {
            std::mem::size_of::<Kept>()
                + k.plan.heap_bytes()
                + k.points.capacity() * 12
                + k.weights.as_ref().map_or(0, |w| w.capacity() * 4)
        })
    }
}

impl Kept {
    /// Notes what a plan just made was made from (in the buffers it has: a lattice whose
    /// every point moves each frame allocates nothing more).
    fn made_from(&mut self, lattice: &Lattice) {
        self.points.clear();
        self.points.extend_from_slice(lattice.points());
        match (lattice.weights(), &mut self.weights) {
            (Some(w), Some(kept)) => {
                kept.clear();
                kept.extend_from_slice(w);
            }
            (w, kept) => *kept = w.map(<[f32]>::to_vec),
        }
        self.outside = lattice.outside_policy();
        self.distance_axes = lattice.distance_axes();
        self.in_place = 0;
    }

    /// Brings the plan up to `lattice` if it is the same lattice or has one point moved
    /// (false: make it anew).
    fn follow(&mut self, lattice: &Lattice, cells: &[[u32; 3]]) -> bool {
        if !Layout::same(self.plan.layout(), lattice.layout())
            || self.outside != lattice.outside_policy()
            || self.distance_axes != lattice.distance_axes()
            || self.weights.as_deref() != lattice.weights()
        {
            return false;
        }
        let mut moved = None;
        for (i, (now, then)) in lattice.points().iter().zip(&self.points).enumerate() {
            if now != then {
                if moved.is_some() {
                    return false;
                }
                moved = Some(i);
            }
        }
        let Some(i) = moved else {
            return true;
        };
        // Eq. (3) reads P − P_rest (`Plan::new`), so the moved entry is made exactly so.
        let displacement = (lattice.points()[i] - lattice.rest_points()[i]).to_array();
        if displacement == [0.0; 3]
            || self.in_place >= MAX_IN_PLACE
            || !self.plan.move_point(i, displacement, cells)
        {
            return false;
        }
        self.points[i] = lattice.points()[i];
        self.in_place += 1;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::MAX_IN_PLACE;
    use crate::{AxisBasis, Binding, Frame, Lattice};
    use glam::{UVec3, Vec3};

    /// Updates in place since the kept plan was made (`None`: none kept).
    fn in_place(b: &Binding) -> Option<u32> {
        b.kept.0.lock().unwrap().as_ref().map(|k| k.in_place)
    }

    /// Which moves the kept plan follows in place and which make it anew (the
    /// integration test `kept_plan.rs` checks the results).
    #[test]
    fn one_point_moves_are_followed_in_place_the_rest_made_anew() {
        let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
        let mut l = Lattice::with_bases(f, UVec3::splat(4), [AxisBasis::CUBIC_BSPLINE; 3]).unwrap();
        let points: Vec<Vec3> = (0..300).map(|i| Vec3::splat(i as f32 / 300.0)).collect();
        let b = Binding::new(&l, &points).unwrap();
        let mut out = vec![Vec3::ZERO; points.len()];
        let mut deform = |l: &Lattice| b.deform_positions(l, &mut out).unwrap();
        assert_eq!(in_place(&b), None);
        deform(&l);
        assert_eq!(in_place(&b), Some(0), "made by the first deformation");
        deform(&l);
        assert_eq!(in_place(&b), Some(0), "the same lattice: kept as it is");
        l.points_mut()[7] += Vec3::X * 0.1;
        deform(&l);
        assert_eq!(in_place(&b), Some(1), "one point moved: in place");
        l.points_mut()[9] += Vec3::Y * 0.1;
        deform(&l);
        assert_eq!(in_place(&b), Some(2), "another point: in place");
        l.points_mut()[7] = l.rest_points()[7];
        deform(&l);
        assert_eq!(in_place(&b), Some(0), "back at rest: made anew");
        l.points_mut()[1] += Vec3::X * 0.1;
        l.points_mut()[2] += Vec3::X * 0.1;
        deform(&l);
        assert_eq!(in_place(&b), Some(0), "two points: made anew");
        for k in 1..=MAX_IN_PLACE + 1 {
            l.points_mut()[4] += Vec3::Z * 0.01;
            deform(&l);
            assert_eq!(in_place(&b), Some(k % (MAX_IN_PLACE + 1)), "move {k}");
        }
        assert_eq!(in_place(&b.clone()), None, "a clone keeps nothing");
    }
}
