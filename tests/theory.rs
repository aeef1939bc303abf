//! Every number quoted in docs/theory.md, computed here from ffd_core, and checked to be
//! the one the guide prints: the guide cannot drift from the code.

use bevy::math::{UVec3, Vec3};
use ffd_core::{AxisBasis, Frame, Lattice};

const GUIDE: &str = include_str!("../docs/theory.md");

fn quoted(value: f32, decimals: usize) {
    let s = format!("{value:.decimals$}");
    assert!(GUIDE.contains(&s), "docs/theory.md should quote {s}");
}

fn cube(divisions: u32, basis: AxisBasis) -> Lattice {
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    Lattice::with_bases(f, UVec3::splat(divisions), [basis; 3]).unwrap()
}

/// Moving the corner P_333 of a 4×4×4 Bernstein cube up by 1.
#[test]
fn corner_influence_bernstein() {
    let mut l = cube(3, AxisBasis::Bernstein);
    let corner = UVec3::splat(3);
    l.set_point(corner, l.point(corner) + Vec3::Z);
    let centre = l.deform_point(Vec3::splat(0.5)) - Vec3::splat(0.5);
    let near = l.deform_point(Vec3::splat(0.9)) - Vec3::splat(0.9);
    quoted(centre.z, 6); // (1/8)³
    quoted(near.z, 4); // 0.729³
}

/// The same move on an 8×8×8 cubic B-spline cube: local control.
#[test]
fn corner_influence_bspline() {
    let mut l = cube(7, AxisBasis::CUBIC_BSPLINE);
    let corner = UVec3::splat(7);
    l.set_point(corner, l.point(corner) + Vec3::Z);
    let centre = l.deform_point(Vec3::splat(0.5)) - Vec3::splat(0.5);
    let near = l.deform_point(Vec3::splat(0.9)) - Vec3::splat(0.9);
    assert_eq!(centre.z, 0.0);
    quoted(near.z, 4);
}

/// Raising the weight of the pulled point pulls harder (NURBS).
#[test]
fn weight_pulls() {
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    let make = |w: f32| {
        let mut l = Lattice::new(f, UVec3::new(3, 3, 1)).unwrap();
        for k in 0..2 {
            let ijk = UVec3::new(2, 1, k);
            l.set_point(ijk, l.point(ijk) + Vec3::new(0.25, 0.35, 0.0));
            if w != 1.0 {
                l.set_weight(ijk, w).unwrap();
            }
        }
        l
    };
    let x = Vec3::new(0.5, 0.5, 0.5);
    let d1 = (make(1.0).deform_point(x) - x).length();
    let d4 = (make(4.0).deform_point(x) - x).length();
    quoted(d1, 4);
    quoted(d4, 4);
}

/// The range of det(J) in the heat-map example.
#[test]
fn volume_change_range() {
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    let mut l = Lattice::new(f, UVec3::new(3, 3, 1)).unwrap();
    for k in 0..2 {
        let ijk = UVec3::new(2, 1, k);
        l.set_point(ijk, l.point(ijk) + Vec3::new(0.25, 0.35, 0.0));
    }
    let (mut lo, mut hi) = (f32::MAX, f32::MIN);
    for y in 0..=50 {
        for x in 0..=50 {
            let d = l
                .jacobian(Vec3::new(x as f32 / 50.0, y as f32 / 50.0, 0.5))
                .determinant();
            lo = lo.min(d);
            hi = hi.max(d);
        }
    }
    quoted(lo, 2);
    quoted(hi, 2);
}

/// Section 5: weights 1, √2/2, 1 on a quadratic make an exact quarter circle.
#[test]
fn a_rational_quadratic_is_a_quarter_circle() {
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    let mut l = Lattice::new(f, UVec3::new(2, 1, 1)).unwrap();
    let arc = [
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];
    for i in 0..3 {
        for j in 0..2 {
            for k in 0..2 {
                let ijk = UVec3::new(i, j, k);
                // Every (j, k) copy of the arc, offset in z so the lattice keeps its volume.
                l.set_point(ijk, arc[i as usize] + Vec3::new(0.0, 0.0, k as f32));
                let w = if i == 1 {
                    std::f32::consts::FRAC_1_SQRT_2
                } else {
                    1.0
                };
                l.set_weight(ijk, w).unwrap();
            }
        }
    }
    for n in 0..=20 {
        let p = l.deform_point(Vec3::new(n as f32 / 20.0, 0.5, 0.5));
        let r = (p.x * p.x + p.y * p.y).sqrt();
        assert!(
            (r - 1.0).abs() < 1e-6,
            "radius {r} at s = {}",
            n as f32 / 20.0
        );
    }
}
