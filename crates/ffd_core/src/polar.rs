//! The polar decomposition J = R·S of a Jacobian: R the rotation nearest to J, S
//! symmetric positive definite (the stretch). What an attachment riding a deformation
//! turns by: a hat on a squashed head keeps its shape and takes R.
//!
//! R is found by Higham's scaled Newton iteration, R ← ½(γR + (γR)^(−T)) with
//! γ = (‖R^(−1)‖_F / ‖R‖_F)^½, started at J (N. J. Higham, *Computing the polar
//! decomposition, with applications*, SIAM J. Sci. Stat. Comput. 7, 1986). It converges
//! quadratically to the orthogonal factor for every non-singular J, in f64 here so that
//! the f32 result is exact to rounding.

use glam::{DMat3, Mat3, Quat};

/// The rotation R of J = R·S (S symmetric positive definite), as a unit quaternion.
///
/// `None` where J is singular or not finite, or where det J < 0 (a reflection: J turned
/// the space inside out there, and no rotation is nearest to it).
///
/// ```
/// use ffd_core::polar_rotation;
/// use glam::{Mat3, Quat, Vec3};
///
/// let turn = Quat::from_rotation_y(0.7);
/// // A squash along x after the turn: the rotation part is the turn.
/// let j = Mat3::from_quat(turn) * Mat3::from_diagonal(Vec3::new(0.5, 1.0, 1.2));
/// let r = polar_rotation(j).unwrap();
/// assert!(r.angle_between(turn) < 1e-5);
/// ```
pub fn polar_rotation(j: Mat3) -> Option<Quat> {
    let mut r = j.as_dmat3();
    let det = r.determinant();
    if !det.is_finite() || det <= 0.0 {
        return None;
    }
    for _ in 0..32 {
        let inv_t = r.inverse().transpose();
        // (‖R^(−T)‖_F = ‖R^(−1)‖_F.)
        let gamma = (frobenius(inv_t) / frobenius(r)).sqrt();
        let next = (r * gamma + inv_t * (1.0 / gamma)) * 0.5;
        let step = frobenius(next - r);
        r = next;
        if step <= 1e-15 * frobenius(r) {
            break;
        }
    }
    let q = Quat::from_mat3(&r.as_mat3()).normalize();
    q.is_finite().then_some(q)
}

fn frobenius(m: DMat3) -> f64 {
    (m.x_axis.length_squared() + m.y_axis.length_squared() + m.z_axis.length_squared()).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// R·S = J with S = R^T·J symmetric positive definite, checked on the result.
    fn assert_polar(j: Mat3, r: Quat) {
        let rm = Mat3::from_quat(r);
        let s = rm.transpose() * j;
        for (a, b) in [(0, 1), (0, 2), (1, 2)] {
            let (sab, sba) = (s.col(b)[a], s.col(a)[b]);
            assert!(
                (sab - sba).abs()
                    < 1e-5
                        * (1.0
                            + s.abs()
                                .to_cols_array()
                                .iter()
                                .fold(0.0_f32, |a, b| a.max(*b))),
                "{s:?}"
            );
        }
        // Positive definite: its diagonal and determinant are positive (symmetric 3×3
        // with positive leading minors).
        assert!(s.x_axis.x > 0.0 && s.determinant() > 0.0, "{s:?}");
        let minor = s.x_axis.x * s.y_axis.y - s.y_axis.x * s.x_axis.y;
        assert!(minor > 0.0);
    }

    #[test]
    fn a_rotation_is_its_own_rotation_part() {
        let q = Quat::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 2.0);
        let r = polar_rotation(Mat3::from_quat(q)).unwrap();
        assert!(r.angle_between(q) < 1e-6);
        assert_eq!(polar_rotation(Mat3::IDENTITY), Some(Quat::IDENTITY));
    }

    #[test]
    fn rotation_times_stretch_gives_the_rotation_back() {
        // S symmetric positive definite but not diagonal: a stretch along a tilted axis.
        let tilt = Mat3::from_quat(Quat::from_rotation_z(0.4));
        let s = tilt * Mat3::from_diagonal(Vec3::new(2.5, 0.3, 1.0)) * tilt.transpose();
        let q = Quat::from_axis_angle(Vec3::new(1.0, 2.0, -0.5).normalize(), 2.2);
        let j = Mat3::from_quat(q) * s;
        let r = polar_rotation(j).unwrap();
        assert!(r.angle_between(q) < 1e-5, "{}", r.angle_between(q));
        assert_polar(j, r);
    }

    #[test]
    fn a_shear_turns_by_the_known_angle() {
        // [[1, k], [0, 1]] in 2D has rotation angle atan(k/2) (clockwise for k > 0).
        let k = 1.5_f32;
        let j = Mat3::from_cols(Vec3::X, Vec3::new(k, 1.0, 0.0), Vec3::Z);
        let r = polar_rotation(j).unwrap();
        let expected = Quat::from_rotation_z(-(k / 2.0).atan());
        assert!(r.angle_between(expected) < 1e-6);
        assert_polar(j, r);
    }

    #[test]
    fn reflections_and_singular_maps_have_none() {
        assert_eq!(
            polar_rotation(Mat3::from_diagonal(Vec3::new(1.0, 1.0, -1.0))),
            None
        );
        assert_eq!(
            polar_rotation(Mat3::from_diagonal(Vec3::new(1.0, 0.0, 1.0))),
            None
        );
        assert_eq!(
            polar_rotation(Mat3::from_diagonal(Vec3::splat(f32::NAN))),
            None
        );
    }
}
