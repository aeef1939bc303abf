//! Single points through the batch kernel: [`Lattice::deform_point`],
//! [`Lattice::jacobian`], and the lattice flattened into the kernel's [`Plan`].
//!
//! A single point is evaluated as a chunk whose lanes all hold it, so that one point
//! and a binding of many give identical results. The flattened net is kept in the
//! lattice until it changes, and the per-thread scratch is reused, so a call costs what
//! its sums cost. Students: the same map written as the paper's formula is
//! [`crate::reference::deform_point_eq3`].

use glam::{Mat3, Vec3};

use crate::Lattice;
use crate::kernel::{self, Plan, Scratch, Simd, WithSimd};

impl Lattice {
    /// The deformed position of `x` (eq. 3).
    pub fn deform_point(&self, x: Vec3) -> Vec3 {
        self.one_point::<false>(x).0
    }

    /// J = ∂X_ffd/∂X at `x`, from the basis derivatives (exact, not finite differences).
    pub fn jacobian(&self, x: Vec3) -> Mat3 {
        self.one_point::<true>(x).1
    }

    /// The deformed position and the Jacobian at `x` together.
    pub fn deform_point_with_jacobian(&self, x: Vec3) -> (Vec3, Mat3) {
        self.one_point::<true>(x)
    }

    /// The lattice as the kernel reads it.
    pub(crate) fn plan(&self) -> Plan {
        Plan::new(
            self.layout(),
            self.points(),
            self.weights(),
            self.outside_policy(),
            self.distance_axes(),
        )
    }

    fn one_point<const DERIVS: bool>(&self, x: Vec3) -> (Vec3, Mat3) {
        let mut scratch = Scratch::take();
        let out = kernel::dispatch(OnePoint::<DERIVS> {
            plan: self.single_point_plan(),
            stu: self.local(x),
            x,
            scratch: &mut scratch,
        });
        scratch.give_back();
        out
    }
}

/// Eq. (3) at one point, with the Jacobian if `DERIVS`.
struct OnePoint<'a, const DERIVS: bool> {
    plan: &'a Plan,
    /// `x` in local coordinates (eq. 1).
    stu: Vec3,
    x: Vec3,
    scratch: &'a mut Scratch,
}

impl<const DERIVS: bool> WithSimd for OnePoint<'_, DERIVS> {
    type Output = (Vec3, Mat3);

    #[inline(always)]
    fn run<S: Simd>(self) -> (Vec3, Mat3) {
        let cell = std::array::from_fn(|a| self.plan.axes()[a].cell(self.stu[a]));
        let stu = kernel::lanes_from_vec3(|_| self.stu, 1);
        let xl = kernel::lanes_from_vec3(|_| self.x, 1);
        // Slot 0 is the one cell's power form where the lattice has one cell.
        let r = self
            .plan
            .evaluate::<S, DERIVS>(self.scratch, cell, 0, false, &stu, &xl);
        let pos = kernel::arr3!(|i| S::store(r.pos[i]));
        let jac = kernel::arr33!(|c, i| S::store(r.jac[c][i]));
        (
            Vec3::new(pos[0][0], pos[1][0], pos[2][0]),
            kernel::jacobian_of_lane(&jac, 0),
        )
    }
}
