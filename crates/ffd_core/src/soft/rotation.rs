//! The rotation that best aligns a region's rest shape with its deformed shape, for every
//! matrix A = Σ m p qᵀ a region can produce: also a flat one (all points in a plane), a
//! singular one, and an inverted one (det A < 0, the region squashed through itself),
//! where the polar decomposition has no rotation factor (`crate::polar_rotation` says
//! `None`) but shape matching still needs a rotation to pull the points back.
//!
//! M. Müller, J. Bender, N. Chentanez, M. Macklin, *A Robust Method to Extract the
//! Rotational Part of Deformations*, MIG 2016: R maximises Σₖ rₖ·aₖ (the columns of R and
//! A) by turning R about ω = Σₖ rₖ × aₖ / (|Σₖ rₖ·aₖ| + ε), one small rotation at a time,
//! started at the previous frame's answer (so it usually takes one or two turns).

use glam::{Mat3, Quat, Vec3};

/// What a soft step takes as aligned (radians): a search that stops there leaves its
/// region's goals off by that angle times the region's size (a ten-thousandth of it),
/// which the next step's search, started from this answer, takes up. A wobbling 4×4×4
/// body steps 25 % faster than at 10⁻⁶ (measured with 200 bodies hit every frame).
pub(crate) const ALIGNED: f32 = 1e-4;

/// The rotation R nearest to `a` (the rotation factor of its polar decomposition where
/// det a > 0), improved from `start` by at most `iterations` turns, stopping once a turn
/// would be smaller than `aligned` radians.
pub(crate) fn extract_rotation(a: Mat3, start: Quat, iterations: u32, aligned: f32) -> Quat {
    let mut q = start;
    for _ in 0..iterations {
        let r = Mat3::from_quat(q);
        let torque = r.x_axis.cross(a.x_axis) + r.y_axis.cross(a.y_axis) + r.z_axis.cross(a.z_axis);
        let alignment = r.x_axis.dot(a.x_axis) + r.y_axis.dot(a.y_axis) + r.z_axis.dot(a.z_axis);
        let omega: Vec3 = torque / (alignment.abs() + 1e-9);
        let angle = omega.length();
        if angle.is_nan() || angle <= aligned {
            // Aligned (or a matrix that is not finite: keep the last rotation).
            break;
        }
        q = (Quat::from_axis_angle(omega / angle, angle) * q).normalize();
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Where the polar decomposition has a rotation factor, this is it (against Higham's
    /// iteration in f64, an independent method).
    #[test]
    fn it_is_the_polar_rotation_where_there_is_one() {
        let turns = [
            Quat::IDENTITY,
            Quat::from_rotation_y(0.7),
            Quat::from_euler(glam::EulerRot::XYZ, 1.1, -0.4, 2.9),
            Quat::from_rotation_z(3.0),
        ];
        let stretches = [
            Mat3::IDENTITY,
            Mat3::from_diagonal(Vec3::new(0.5, 1.0, 1.2)),
            Mat3::from_cols(
                Vec3::new(1.3, 0.2, 0.1),
                Vec3::new(0.2, 0.8, -0.3),
                Vec3::new(0.1, -0.3, 1.1),
            ),
        ];
        for turn in turns {
            for s in stretches {
                let a = Mat3::from_quat(turn) * s;
                let want = crate::polar_rotation(a).unwrap();
                let got = extract_rotation(a, Quat::IDENTITY, 100, 1e-6);
                assert!(got.angle_between(want) < 1e-4, "{turn:?} {s:?}");
            }
        }
    }

    /// A flat region (rank 2) and an inverted one still give a rotation, and a warm start
    /// at the answer stays there.
    #[test]
    fn flat_and_inverted_regions_give_a_rotation() {
        let turn = Quat::from_rotation_x(0.4);
        let flat = Mat3::from_quat(turn) * Mat3::from_diagonal(Vec3::new(1.0, 1.0, 0.0));
        let q = extract_rotation(flat, Quat::IDENTITY, 100, 1e-6);
        assert!(q.angle_between(turn) < 1e-4, "{q:?}");
        let inverted = Mat3::from_diagonal(Vec3::new(1.0, 1.0, -0.2));
        let q = extract_rotation(inverted, Quat::IDENTITY, 100, 1e-6);
        assert!(q.is_normalized());
        assert_eq!(
            extract_rotation(Mat3::IDENTITY * 2.0, Quat::IDENTITY, 5, 1e-6),
            Quat::IDENTITY
        );
    }
}
