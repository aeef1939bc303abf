//! Every public function either refuses bad input with an `FfdError` or documents its
//! panics under `# Panics`: each bad input is tried here, with the exact outcome.

use std::panic::catch_unwind;

use ffd_core::{
    AxisBasis, Binding, DeformTargets, FfdError, Frame, Lattice, MAX_WEIGHT_RATIO, bernstein,
    bernstein_all, bspline_nonzero, reference,
};
use glam::{UVec3, Vec3};

fn cube(d: u32) -> Lattice {
    Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::splat(d)).unwrap()
}

/// The documented panics: each call panics, and a good call next to it does not.
#[test]
fn documented_panics_happen() {
    let panics = |f: fn()| catch_unwind(f).is_err();
    assert!(panics(|| {
        bernstein(65, 0, 0.5);
    }));
    assert_eq!(bernstein(64, 65, 0.5), 0.0, "i > n is simply 0");
    assert!(panics(|| bernstein_all(5, 0.5, &mut [0.0; 5], None)));
    assert!(panics(|| bernstein_all(
        5,
        0.5,
        &mut [0.0; 6],
        Some(&mut [0.0; 3])
    )));
    bernstein_all(5, 0.5, &mut [0.0; 6], Some(&mut [0.0; 6]));
    assert!(panics(|| AxisBasis::Bernstein.evaluate(
        4,
        0.5,
        &mut [0.0; 4],
        None
    )));
    assert!(panics(|| AxisBasis::Bernstein.evaluate(
        65,
        0.5,
        &mut [0.0; 80],
        None
    )));
    assert!(panics(|| {
        AxisBasis::BSpline { degree: 6 }.evaluate(8, 0.5, &mut [0.0; 9], None)
    }));
    AxisBasis::BSpline { degree: 5 }.evaluate(8, 0.5, &mut [0.0; 9], Some(&mut [0.0; 9]));
    assert!(panics(|| {
        bspline_nonzero(
            AxisBasis::BSpline { degree: 3 },
            5,
            0.5,
            &mut [0.0; 3],
            None,
        )
    }));
    assert!(panics(|| {
        cube(2).point(UVec3::new(3, 0, 0));
    }));
    assert!(panics(|| cube(2).set_point(UVec3::new(0, 3, 0), Vec3::ZERO)));
    assert!(panics(|| {
        cube(2).rest_point(UVec3::new(0, 0, 3));
    }));
    assert!(panics(|| {
        let l = Lattice::with_bases(
            Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap(),
            UVec3::splat(3),
            [AxisBasis::CUBIC_BSPLINE; 3],
        )
        .unwrap();
        reference::deform_point_eq3(&l, Vec3::splat(0.5));
    }));
}

#[test]
fn bad_lattices_and_frames_are_errors() {
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    assert_eq!(
        Lattice::new(f, UVec3::new(0, 1, 1)),
        Err(FfdError::InvalidDivisions {
            divisions: [0, 1, 1]
        })
    );
    assert_eq!(
        Lattice::new(f, UVec3::new(1, 65, 1)),
        Err(FfdError::InvalidDivisions {
            divisions: [1, 65, 1]
        })
    );
    assert_eq!(
        Lattice::with_bases(f, UVec3::splat(2), [AxisBasis::CUBIC_BSPLINE; 3]),
        Err(FfdError::InvalidDegree {
            axis: 0,
            degree: 3,
            divisions: 2
        })
    );
    assert!(matches!(
        Frame::new(Vec3::ZERO, Vec3::X, Vec3::X, Vec3::Z),
        Err(FfdError::DegenerateFrame { .. })
    ));
    assert_eq!(
        Frame::new(Vec3::NAN, Vec3::X, Vec3::Y, Vec3::Z),
        Err(FfdError::NonFiniteFrame)
    );
}

#[test]
fn bad_weights_are_errors_and_change_nothing() {
    let mut l = cube(2);
    for w in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        assert_eq!(
            l.set_weight(UVec3::ONE, w)
                .map_err(|e| matches!(e, FfdError::InvalidWeight { .. })),
            Err(true)
        );
    }
    assert_eq!(
        l.set_weight(UVec3::splat(3), 2.0),
        Err(FfdError::IndexOutOfRange { ijk: [3, 3, 3] })
    );
    assert_eq!(
        l.set_weights(Some(vec![1.0; 5])),
        Err(FfdError::LengthMismatch {
            what: "weights",
            expected: 27,
            actual: 5
        })
    );
    // 1e37 on one corner of a 100-unit box: refused, not a silent inf.
    let mut big = Lattice::from_aabb(Vec3::ZERO, Vec3::splat(100.0), UVec3::splat(3)).unwrap();
    assert_eq!(
        big.set_weight(UVec3::splat(3), 1e37),
        Err(FfdError::WeightRange {
            min: 1.0,
            max: 1e37
        })
    );
    assert!(big.weights().is_none(), "a refused weight changes nothing");
    big.set_weight(UVec3::splat(3), MAX_WEIGHT_RATIO).unwrap();
    let mid = big.deform_point(Vec3::splat(50.0));
    assert!(mid.is_finite(), "{mid}");
    assert_eq!(l.weights(), None);
}

/// Only the ratios of the weights matter: the same ratios at 1e-39 (subnormal), at 1 and at
/// 1e30 give the same map, in `deform_point` and in batches, for a 100-unit box.
#[test]
fn any_scale_of_weights_gives_the_same_map() {
    let make = |scale: f32| {
        let mut l = Lattice::from_aabb(Vec3::ZERO, Vec3::splat(100.0), UVec3::splat(3)).unwrap();
        for i in 0..l.point_count() {
            l.points_mut()[i] += Vec3::new((i % 5) as f32, (i % 3) as f32, (i % 7) as f32);
        }
        let w: Vec<f32> = (0..l.point_count())
            .map(|i| scale * (1.0 + (i % 4) as f32))
            .collect();
        l.set_weights(Some(w)).unwrap();
        l
    };
    let points: Vec<Vec3> = (0..50)
        .map(|i| Vec3::new(i as f32 * 2.0, 100.0 - i as f32, (i * 7 % 100) as f32))
        .collect();
    let one = make(1.0);
    let binding = Binding::new(&one, &points).unwrap();
    let mut want = vec![Vec3::ZERO; points.len()];
    binding.deform_positions(&one, &mut want).unwrap();
    for scale in [1e-39f32, 1e-20, 1e30] {
        let l = make(scale);
        let mut got = vec![Vec3::ZERO; points.len()];
        binding.deform_positions(&l, &mut got).unwrap();
        for (i, x) in points.iter().enumerate() {
            let single = l.deform_point(*x);
            assert!(
                got[i].distance(want[i]) < 1e-3,
                "scale {scale}: {} vs {}",
                got[i],
                want[i]
            );
            assert!(
                single.distance(want[i]) < 1e-3,
                "scale {scale}: {single} vs {}",
                want[i]
            );
        }
    }
}

#[test]
fn bad_batches_are_errors() {
    let l = cube(2);
    assert_eq!(
        Binding::new(&l, &[Vec3::ZERO, Vec3::NAN]).err(),
        Some(FfdError::NonFinite {
            what: "point",
            index: 1
        })
    );
    let b = Binding::new(&l, &[Vec3::ZERO, Vec3::ONE]).unwrap();
    let mut short = [Vec3::ZERO; 1];
    assert!(matches!(
        b.deform(&l, DeformTargets::positions(&mut short)),
        Err(FfdError::LengthMismatch { .. })
    ));
    let mut out = [Vec3::ZERO; 2];
    assert_eq!(
        b.deform_positions(&cube(3), &mut out),
        Err(FfdError::LatticeMismatch)
    );
    let mut infl = vec![0.0; 3];
    assert!(matches!(
        l.influence(Vec3::ZERO, &mut infl),
        Err(FfdError::LengthMismatch { .. })
    ));
}
