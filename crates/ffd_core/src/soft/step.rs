//! One time step of a soft lattice: steps 1–7 of the module docs, in that order.
//!
//! Reads the particles, the rest shape and each region's last rotation; writes the
//! particles, the rotations and (with plasticity) the rest shape.

use glam::{Mat3, Vec3};

use super::boxsum::box_sums;
use super::rotation::{ALIGNED, extract_rotation};
use super::{SoftError, SoftLattice};

/// Turns of the rotation search per region and step: started at the last step's answer,
/// a few are usually enough (the search stops once aligned).
pub(super) const ROTATION_TURNS: u32 = 4;
/// Numbers per particle in the first box sums: m̃ x′ (3), m̃ x̄′ (3), m̃ x′ x̄′ᵀ (9).
const POINT_SUMS: usize = 15;
/// Numbers per region in the second: R_r (9), R_r c̄′_r (3), c′_r (3).
const REGION_SUMS: usize = 15;
/// With plasticity also R_rᵀ c′_r (3) and c̄′_r (3).
const PLASTIC_REGION_SUMS: usize = 21;

impl SoftLattice {
    /// Advances the body by `h` seconds under the acceleration `a` (gravity, say), then
    /// lets `contact(i, &mut xᵢ, &mut vᵢ)` push each particle out of whatever it touches.
    ///
    /// # Errors
    /// [`SoftError::BadStep`] for an `h` that is not finite and positive (nothing moves).
    pub fn step(
        &mut self,
        h: f32,
        a: Vec3,
        mut contact: impl FnMut(usize, &mut Vec3, &mut Vec3),
    ) -> Result<(), SoftError> {
        if !(h > 0.0 && h.is_finite()) {
            return Err(SoftError::BadStep(h));
        }
        let (centre, inverse_inertia) = self.centre_and_inverse_inertia();
        self.match_regions(ALIGNED, centre);
        // 4. Toward the goals: Δvᵢ = k (gᵢ − xᵢ)/h, whose net momentum is 0 (module
        // docs): what f32 rounding leaves of it is taken out, so that far from the origin
        // too a free body keeps its momentum. Then the acceleration.
        let k = self.settings.stiffness;
        let (mut net, mut torque) = (Vec3::ZERO, Vec3::ZERO);
        for i in 0..self.positions.len() {
            let dv = (self.goals[i] - self.positions[i]) * (k / h);
            self.goals[i] = dv;
            net += dv * self.masses[i];
            torque += (self.positions[i] - centre).cross(dv) * self.masses[i];
        }
        let (dv_net, dw_net) = (net / self.mass(), inverse_inertia * torque);
        for i in 0..self.positions.len() {
            let r = self.positions[i] - centre;
            self.velocities[i] += self.goals[i] - dv_net - dw_net.cross(r) + a * h;
        }
        // 5. Damping of what is not the body's rigid motion.
        let fraction = (self.settings.damping * h).min(1.0);
        if fraction > 0.0 {
            // (The positions have not moved since C and I⁻¹ were found.)
            let (velocity, omega) = self.rigid_velocities(centre, inverse_inertia);
            for (x, v) in self.positions.iter().zip(self.velocities.iter_mut()) {
                let rigid = velocity + omega.cross(*x - centre);
                *v -= (*v - rigid) * fraction;
            }
        }
        // 7. Plasticity, on the elastic displacements of the step's start.
        if let Some(p) = self.settings.plasticity {
            let s = self.spacing;
            let (limit, max, rate) = (p.yield_strain * s, p.max * s, (p.creep * h).min(1.0));
            for i in 0..self.rest.len() {
                let d = self.unrotated[i] - self.rest[i];
                let len = d.length();
                if len > limit && rate > 0.0 {
                    let moved = self.rest[i] + d * (rate * (1.0 - limit / len));
                    let from = moved - self.original[i];
                    self.rest[i] = self.original[i] + from.clamp_length_max(max);
                }
            }
        }
        // 6. Move, then the contacts.
        for (i, (x, v)) in self
            .positions
            .iter_mut()
            .zip(self.velocities.iter_mut())
            .enumerate()
        {
            *x += *v * h;
            contact(i, x, v);
        }
        Ok(())
    }

    /// Steps 1–3 (and 7's sums): each particle's goal gᵢ into `goals` and, with
    /// plasticity, where its regions see it at rest into `unrotated`; rotations searched
    /// until a turn is below `aligned` radians. `centre` is the body's centre of mass C.
    ///
    /// Every sum over a region is a box sum (`boxsum.rs`, FastLSM's separable sums): the
    /// region's centres from Σ m̃ x and Σ m̃ x̄, and A_r = Σ m̃ (x − c)(x̄ − c̄)ᵀ as
    /// Σ m̃ x x̄ᵀ − M_r c c̄ᵀ; then the sums over the regions that hold a particle, of R_r,
    /// R_r c̄_r and c_r, give its goal (1/Nᵢ)[(Σ R_r) x̄ᵢ − Σ R_r c̄_r + Σ c_r], and likewise
    /// its unrotated place. Positions are taken about C and the rest shape about its own
    /// centre C̄ (the primes below), so that the difference in A_r loses nothing to a body
    /// far from the origin. `literal.rs` is the same step region by region, as the module
    /// docs write it; the tests compare the two.
    pub(super) fn match_regions(&mut self, aligned: f32, centre: Vec3) {
        let n = self.positions.len();
        let w = self.settings.region;
        let rest_centre = super::centre_of(&self.rest, &self.masses);
        // 1.–2., the sums: m̃ x′, m̃ x̄′ and m̃ x′ x̄′ᵀ (by columns) per particle, summed
        // over each region.
        let sums = &mut self.point_sums;
        sums.resize(n * POINT_SUMS, 0.0);
        for i in 0..n {
            let m = self.shares[i];
            let (x, q) = ((self.positions[i] - centre) * m, self.rest[i] - rest_centre);
            let row = &mut sums[i * POINT_SUMS..(i + 1) * POINT_SUMS];
            x.write_to_slice(&mut row[0..3]);
            (q * m).write_to_slice(&mut row[3..6]);
            Mat3::from_cols(x * q.x, x * q.y, x * q.z).write_cols_to_slice(&mut row[6..15]);
        }
        box_sums(self.dims, w, POINT_SUMS, sums, &mut self.scratch);
        // 1.–2., each region: c′_r, c̄′_r, A_r and its rotation; then what its members
        // need of it: R_r, R_r c̄′_r, c′_r (and for plasticity R_rᵀ c′_r, c̄′_r).
        let plastic = self.settings.plasticity.is_some();
        let stride = if plastic {
            PLASTIC_REGION_SUMS
        } else {
            REGION_SUMS
        };
        let regions = &mut self.region_sums;
        regions.resize(n * stride, 0.0);
        for r in 0..n {
            let row = &sums[r * POINT_SUMS..(r + 1) * POINT_SUMS];
            let mass = self.region_masses[r];
            let (c, c_rest) = (Vec3::from_slice(&row[0..3]), Vec3::from_slice(&row[3..6]));
            let (c, c_rest) = (c / mass, c_rest / mass);
            let s = c * mass;
            let a_pq = Mat3::from_cols_slice(&row[6..15])
                - Mat3::from_cols(s * c_rest.x, s * c_rest.y, s * c_rest.z);
            let q = extract_rotation(a_pq, self.rotations[r], ROTATION_TURNS, aligned);
            self.rotations[r] = q;
            let rot = Mat3::from_quat(q);
            let out = &mut regions[r * stride..(r + 1) * stride];
            rot.write_cols_to_slice(&mut out[0..9]);
            (rot * c_rest).write_to_slice(&mut out[9..12]);
            c.write_to_slice(&mut out[12..15]);
            if plastic {
                (rot.transpose() * c).write_to_slice(&mut out[15..18]);
                c_rest.write_to_slice(&mut out[18..21]);
            }
        }
        box_sums(self.dims, w, stride, regions, &mut self.scratch);
        // 3. (and 7.) Each particle's goal, the mean over its Nᵢ regions, and where they
        // see it at rest.
        for i in 0..n {
            let row = &regions[i * stride..(i + 1) * stride];
            let turn = Mat3::from_cols_slice(&row[0..9]);
            let share = 1.0 / self.counts[i] as f32;
            let q = self.rest[i] - rest_centre;
            let sum = turn * q - Vec3::from_slice(&row[9..12]) + Vec3::from_slice(&row[12..15]);
            self.goals[i] = sum * share + centre;
            if plastic {
                let x = self.positions[i] - centre;
                let sum = turn.transpose() * x - Vec3::from_slice(&row[15..18])
                    + Vec3::from_slice(&row[18..21]);
                self.unrotated[i] = sum * share + rest_centre;
            }
        }
    }

    /// The body's rigid motion: centre of mass C, its velocity V and the angular velocity
    /// ω = I⁻¹L about C (0 where the inertia tensor is singular: points on a line).
    pub fn rigid_motion(&self) -> (Vec3, Vec3, Vec3) {
        let (centre, inverse_inertia) = self.centre_and_inverse_inertia();
        let (velocity, omega) = self.rigid_velocities(centre, inverse_inertia);
        (centre, velocity, omega)
    }

    /// V and ω = I⁻¹L about `centre` (C), given I⁻¹ about it.
    fn rigid_velocities(&self, centre: Vec3, inverse_inertia: Mat3) -> (Vec3, Vec3) {
        let velocity = self.linear_momentum() / self.mass();
        let mut l = Vec3::ZERO;
        for ((x, v), m) in self
            .positions
            .iter()
            .zip(&self.velocities)
            .zip(&self.masses)
        {
            l += (*x - centre).cross(*v - velocity) * *m;
        }
        (velocity, inverse_inertia * l)
    }

    /// Holds the body in the frame it is stepped in: takes its rigid motion out of its
    /// velocities, vᵢ −= V + ω × (xᵢ − C), so that its linear momentum and its angular
    /// momentum about C become 0 (to rounding), and puts it back where its rest shape is as
    /// a whole: xᵢ ← C̄ + Rᵀ(xᵢ − C) (vᵢ ← Rᵀvᵢ), with C̄ the rest shape's centre of mass and
    /// R the rotation that best aligns the rest shape with the points (the whole body as
    /// one region of steps 1–2).
    ///
    /// For a body stepped in the frame of a rigid body that another simulation moves (a
    /// physics engine's): that one carries the motion as a whole, this one only the
    /// deformation. An impulse that [`SoftLattice::apply_impulse`] gave the side that was
    /// hit then squashes the body instead of pushing it twice, and points pushed out of a
    /// floor deform the body instead of lifting or tilting it off its rigid body.
    pub fn remove_rigid_motion(&mut self) {
        let (centre, velocity, omega) = self.rigid_motion();
        for (x, v) in self.positions.iter().zip(self.velocities.iter_mut()) {
            *v -= velocity + omega.cross(*x - centre);
        }
        let rest = super::centre_of(&self.rest, &self.masses);
        let mut a = Mat3::ZERO;
        for ((x, r), m) in self.positions.iter().zip(&self.rest).zip(&self.masses) {
            let p = (*x - centre) * *m;
            let q = *r - rest;
            a += Mat3::from_cols(p * q.x, p * q.y, p * q.z);
        }
        // Held every step, the body has turned by at most one step's worth: the search
        // starts at no turn.
        let turn = extract_rotation(a, glam::Quat::IDENTITY, ROTATION_TURNS, ALIGNED);
        let back = Mat3::from_quat(turn.inverse());
        for (x, v) in self.positions.iter_mut().zip(self.velocities.iter_mut()) {
            *x = rest + back * (*x - centre);
            *v = back * *v;
        }
    }

    /// C and I⁻¹ about it, I = Σ m (|r|² 1 − r rᵀ) (the zero matrix where I is singular).
    fn centre_and_inverse_inertia(&self) -> (Vec3, Mat3) {
        let centre = self.centre_of_mass();
        let mut inertia = Mat3::ZERO;
        for (x, m) in self.positions.iter().zip(&self.masses) {
            let r = *x - centre;
            inertia += (Mat3::IDENTITY * r.length_squared()
                - Mat3::from_cols(r * r.x, r * r.y, r * r.z))
                * *m;
        }
        let det = inertia.determinant();
        let scale = inertia.x_axis.x + inertia.y_axis.y + inertia.z_axis.z;
        if det.abs() > 1e-9 * scale * scale * scale {
            (centre, inertia.inverse())
        } else {
            (centre, Mat3::ZERO)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::soft::SoftSettings;
    use glam::UVec3;

    /// The goals alone (before the clean-up of step 4) carry no net momentum or torque on
    /// a deformed body: what the mass shares m̃ᵢ = mᵢ/Nᵢ are for.
    #[test]
    fn the_goals_have_no_net_momentum() {
        let rest: Vec<Vec3> = (0..27)
            .map(|i| Vec3::new((i % 3) as f32, (i / 3 % 3) as f32, (i / 9) as f32))
            .collect();
        let masses: Vec<f32> = (0..27).map(|i| 1.0 + (i % 4) as f32).collect();
        let mut b =
            SoftLattice::new(UVec3::splat(3), rest, masses, SoftSettings::default()).unwrap();
        for (i, p) in b.positions_mut().iter_mut().enumerate() {
            *p += Vec3::new((i % 5) as f32, (i % 3) as f32, (i % 7) as f32) * 0.05;
        }
        // (The rotations, searched a few turns a step from the last answer, converged.)
        for _ in 0..50 {
            let centre = b.centre_of_mass();
            b.match_regions(1e-6, centre);
        }
        let (net, torque, scale) = (0..27).fold((Vec3::ZERO, Vec3::ZERO, 0.0), |(n, t, s), i| {
            let d = (b.goals[i] - b.positions[i]) * b.masses[i];
            (n + d, t + b.positions[i].cross(d), s + d.length())
        });
        assert!(scale > 1.0, "{scale}");
        assert!(
            net.length() < 1e-5 * scale && torque.length() < 1e-4 * scale,
            "{net} {torque}"
        );
    }
}
