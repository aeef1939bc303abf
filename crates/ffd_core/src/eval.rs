//! Single points through the batch kernel: [`Lattice::deform_point`],
//! [`Lattice::jacobian`], and the lattice flattened into the kernel's [`Plan`].
//!
//! A single point is evaluated as a chunk whose lanes all hold it, so that one point
//! and a binding of many give identical results. Students: the same map written as the
//! paper's formula is [`crate::reference::deform_point_eq3`].

use glam::{Mat3, Vec3};

use crate::Lattice;
use crate::kernel::{self, Plan, Scratch, Simd, WithSimd};

impl Lattice {
    /// The deformed position of `x` (eq. 3).
    pub fn deform_point(&self, x: Vec3) -> Vec3 {
        kernel::dispatch(OnePoint::<false> { lattice: self, x }).0
    }

    /// J = ∂X_ffd/∂X at `x`, from the basis derivatives (exact, not finite differences).
    pub fn jacobian(&self, x: Vec3) -> Mat3 {
        kernel::dispatch(OnePoint::<true> { lattice: self, x }).1
    }

    /// The deformed position and the Jacobian at `x` together.
    pub fn deform_point_with_jacobian(&self, x: Vec3) -> (Vec3, Mat3) {
        kernel::dispatch(OnePoint::<true> { lattice: self, x })
    }

    /// The lattice as the kernel reads it.
    pub(crate) fn plan(&self) -> Plan {
        Plan::new(
            self.frame(),
            self.divisions(),
            self.bases(),
            self.points(),
            self.rest_points(),
            self.weights(),
            self.outside_policy(),
        )
    }
}

/// Eq. (3) at one point, with the Jacobian if `DERIVS`.
struct OnePoint<'a, const DERIVS: bool> {
    lattice: &'a Lattice,
    x: Vec3,
}

impl<const DERIVS: bool> WithSimd for OnePoint<'_, DERIVS> {
    type Output = (Vec3, Mat3);

    #[inline(always)]
    fn run<S: Simd>(self) -> (Vec3, Mat3) {
        let mut plan = self.lattice.plan();
        let mut scratch = Scratch::new();
        let stu = self.lattice.local(self.x);
        let cell = std::array::from_fn(|a| plan.axes()[a].cell(stu[a]));
        // As a binding does: a single-cell lattice (Bernstein) in power form.
        if plan.cell_count() == 1 {
            plan.set_power_cells(&[cell]);
        }
        let stu = kernel::lanes_from_vec3(|_| stu, 1);
        let xl = kernel::lanes_from_vec3(|_| self.x, 1);
        let r = plan.evaluate::<S, DERIVS>(&mut scratch, cell, 0, false, &stu, &xl);
        let pos = kernel::arr3!(|i| S::store(r.pos[i]));
        let jac = kernel::arr33!(|c, i| S::store(r.jac[c][i]));
        (
            Vec3::new(pos[0][0], pos[1][0], pos[2][0]),
            kernel::jacobian_of_lane(&jac, 0),
        )
    }
}
