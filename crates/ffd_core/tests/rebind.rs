//! `Binding::rebind`: in place or anew, the same binding as `Binding::new` on the new
//! points, bit for bit (the deformation compared, positions and Jacobians), whether the
//! points stay in their cells (in place) or cross cells (bound anew); a bad point is
//! refused and leaves the binding as it was.

use ffd_core::{AxisBasis, Binding, Lattice};
use glam::{Mat3, UVec3, Vec3};

mod support;
use support::{Rng, binding_cases, cloud, outputs, skewed};

fn deformed(bases: [AxisBasis; 3], divisions: UVec3) -> Lattice {
    let frame = skewed();
    let mut l = Lattice::with_bases(frame, divisions, bases).unwrap();
    let mut rng = Rng(7);
    for p in l.points_mut() {
        *p += rng.vec(-0.2, 0.2);
    }
    l
}

/// The points of the unit cloud in the lattice's frame.
fn points(l: &Lattice, n: usize) -> Vec<Vec3> {
    cloud(n).iter().map(|u| l.frame().world(*u)).collect()
}

fn same(a: &(Vec<Vec3>, Vec<Mat3>), b: &(Vec<Vec3>, Vec<Mat3>), what: &str) {
    let bits = |v: &[Vec3]| {
        v.iter()
            .flat_map(|p| p.to_array())
            .map(f32::to_bits)
            .collect::<Vec<_>>()
    };
    let mbits = |v: &[Mat3]| {
        v.iter()
            .flat_map(|m| m.to_cols_array())
            .map(f32::to_bits)
            .collect::<Vec<_>>()
    };
    assert!(bits(&a.0) == bits(&b.0), "{what}: positions differ");
    assert!(mbits(&a.1) == mbits(&b.1), "{what}: Jacobians differ");
}

#[test]
fn rebinding_equals_binding_anew_in_and_across_cells() {
    let lattices = binding_cases().map(|(name, bases, d)| (name, deformed(bases, d)));
    for (name, l) in &lattices {
        for n in [1, 15, 16, 17, 1000] {
            let before = points(l, n);
            let mut rng = Rng(11);
            // A tiny move (every point keeps its cell) and a big one (many cross cells).
            for (step, size) in [("small", 1e-4), ("big", 0.3)] {
                let after: Vec<Vec3> = before.iter().map(|p| *p + rng.vec(-size, size)).collect();
                let mut b = Binding::new(l, &before).unwrap();
                b.rebind(l, &after).unwrap();
                let fresh = Binding::new(l, &after).unwrap();
                same(
                    &outputs(&b, l),
                    &outputs(&fresh, l),
                    &format!("{name}, {n} points, {step}"),
                );
            }
        }
    }
}

#[test]
fn a_rebind_with_another_count_or_layout_binds_anew() {
    let l = deformed([AxisBasis::BSpline { degree: 2 }; 3], UVec3::splat(4));
    let other = deformed([AxisBasis::Bernstein; 3], UVec3::splat(2));
    let mut b = Binding::new(&l, &points(&l, 100)).unwrap();
    let more = points(&l, 140);
    b.rebind(&l, &more).unwrap();
    same(
        &outputs(&b, &l),
        &outputs(&Binding::new(&l, &more).unwrap(), &l),
        "count",
    );
    let there = points(&other, 140);
    b.rebind(&other, &there).unwrap();
    assert!(b.fits(&other));
    same(
        &outputs(&b, &other),
        &outputs(&Binding::new(&other, &there).unwrap(), &other),
        "layout",
    );
}

#[test]
fn a_bad_point_is_refused_and_the_binding_kept() {
    let l = deformed([AxisBasis::BSpline { degree: 3 }; 3], UVec3::splat(5));
    let good = points(&l, 64);
    let mut b = Binding::new(&l, &good).unwrap();
    let was = outputs(&b, &l);
    for bad in [f32::NAN, f32::INFINITY] {
        let mut moved: Vec<Vec3> = good.iter().map(|p| *p + Vec3::splat(1e-4)).collect();
        moved[40].y = bad;
        let err = b.rebind(&l, &moved).unwrap_err();
        assert!(
            matches!(err, ffd_core::FfdError::NonFinite { index: 40, .. }),
            "{err:?}"
        );
        same(&outputs(&b, &l), &was, "kept");
    }
}
