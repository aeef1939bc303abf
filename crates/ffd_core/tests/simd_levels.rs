//! Every SIMD path of the batch kernel (portable, AVX2, AVX-512) on the same inputs: the
//! same positions, normals, tangents and Jacobians to rounding, and each against the
//! literal f64 map. One test in this binary: the level is a process-wide setting.

use ffd_core::{AxisBasis, Binding, DeformTargets, Frame, Lattice, SimdLevel};
use glam::{Mat3, UVec3, Vec3, Vec4};

mod support;
use support::{Rng, literal_map};

struct Output {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    tangents: Vec<Vec4>,
    jacobians: Vec<Mat3>,
}

fn run(l: &Lattice, binding: &Binding, normals: &[Vec3], tangents: &[Vec4]) -> Output {
    let n = binding.len();
    let mut out = Output {
        positions: vec![Vec3::ZERO; n],
        normals: vec![Vec3::ZERO; n],
        tangents: vec![Vec4::ZERO; n],
        jacobians: vec![Mat3::ZERO; n],
    };
    binding
        .deform(
            l,
            DeformTargets {
                positions: &mut out.positions,
                normals: Some((normals, &mut out.normals)),
                tangents: Some((tangents, &mut out.tangents)),
                volume_ratios: None,
                jacobians: Some(&mut out.jacobians),
            },
        )
        .unwrap();
    out
}

#[test]
fn every_simd_level_gives_the_same_results() {
    let best = ffd_core::simd_level();
    let levels: Vec<SimdLevel> = [SimdLevel::Portable, SimdLevel::Avx2, SimdLevel::Avx512]
        .into_iter()
        .filter(|l| *l <= best)
        .collect();
    println!("levels on this CPU: {levels:?}");
    let mut rng = Rng(99);
    let frame = Frame::new(
        Vec3::new(-2.0, 1.0, 0.5),
        Vec3::new(2.0, 0.2, 0.0),
        Vec3::new(0.3, 1.6, -0.2),
        Vec3::new(0.1, 0.0, 1.9),
    )
    .unwrap();
    // Bernstein and the B-spline lattices with few cells sum in power form, the others by
    // their basis functions (too few points per cell).
    let cases = [
        (UVec3::splat(3), [AxisBasis::Bernstein; 3], false),
        (UVec3::new(7, 5, 6), [AxisBasis::CUBIC_BSPLINE; 3], false),
        (UVec3::new(4, 3, 4), [AxisBasis::CUBIC_BSPLINE; 3], false),
        (
            UVec3::new(3, 3, 2),
            [AxisBasis::BSpline { degree: 2 }; 3],
            true,
        ),
        (UVec3::new(12, 2, 3), [AxisBasis::Bernstein; 3], true),
        (
            UVec3::new(5, 4, 4),
            [AxisBasis::BSpline { degree: 2 }; 3],
            true,
        ),
        // Many cells, sixteen control points along u: bound with AVX-512, chunks mix the
        // cells of a row along u (bound with AVX2 or portable, they do not).
        (UVec3::new(15, 14, 15), [AxisBasis::CUBIC_BSPLINE; 3], false),
        (
            UVec3::new(16, 15, 13),
            [
                AxisBasis::BSpline { degree: 2 },
                AxisBasis::CUBIC_BSPLINE,
                AxisBasis::BSpline { degree: 4 },
            ],
            true,
        ),
    ];
    for (divisions, bases, rational) in cases {
        let mut l = Lattice::with_bases(frame, divisions, bases).unwrap();
        for p in l.points_mut() {
            *p += rng.vec(-0.2, 0.2);
        }
        if rational {
            let w = (0..l.point_count()).map(|_| rng.range(0.5, 2.0)).collect();
            l.set_weights(Some(w)).unwrap();
        }
        // Enough points for several chunks and partial ones, some outside the box (and on
        // many-cell lattices enough that chunks mix cells).
        let count = if l.divisions().z >= 13 { 6003 } else { 1003 };
        let stu: Vec<Vec3> = (0..count).map(|_| rng.vec(-0.1, 1.1)).collect();
        let points: Vec<Vec3> = stu.iter().map(|p| frame.world(*p)).collect();
        let normals: Vec<Vec3> = (0..points.len())
            .map(|_| rng.vec(-1.0, 1.0).normalize())
            .collect();
        let tangents: Vec<Vec4> = normals
            .iter()
            .map(|n| n.any_orthonormal_vector().extend(1.0))
            .collect();
        // Each level on a binding made with it, and on one made with the best level
        // (whose layout may differ).
        let bound_best = Binding::new(&l, &points).unwrap();
        let mut results = Vec::new();
        let mut runs = Vec::new();
        for level in &levels {
            ffd_core::set_simd_limit(*level);
            assert_eq!(ffd_core::simd_level(), *level);
            let bound_here = Binding::new(&l, &points).unwrap();
            results.push(run(&l, &bound_here, &normals, &tangents));
            // Rebound in place (`Binding::rebind`'s SIMD pass at this level) from points
            // a little off: bit for bit the binding made anew.
            let off: Vec<Vec3> = points.iter().map(|p| *p + Vec3::splat(1e-6)).collect();
            let mut rebound = Binding::new(&l, &off).unwrap();
            rebound.rebind(&l, &points).unwrap();
            let bits = |o: &Output| {
                let p = o.positions.iter().flat_map(|p| p.to_array());
                let j = o.jacobians.iter().flat_map(|j| j.to_cols_array());
                p.chain(j).map(f32::to_bits).collect::<Vec<_>>()
            };
            let again = run(&l, &rebound, &normals, &tangents);
            let here = results.last().expect("pushed above");
            assert!(
                bits(&again) == bits(here),
                "{divisions} {bases:?} rational={rational} {level:?}: rebound differs"
            );
            results.push(run(&l, &bound_best, &normals, &tangents));
            runs.extend([(level, "bound with it"), (level, "bound with the best")]);
        }
        let first = &results[0];
        for ((level, bound), r) in runs.iter().zip(&results) {
            let level = format!("{level:?} {bound}");
            for i in 0..points.len() {
                let case = format!("{divisions} {bases:?} rational={rational} {level} point {i}");
                assert!(r.positions[i].distance(first.positions[i]) < 1e-5, "{case}");
                assert!(r.normals[i].distance(first.normals[i]) < 1e-4, "{case}");
                assert!(r.tangents[i].distance(first.tangents[i]) < 1e-4, "{case}");
                let d = r.jacobians[i] - first.jacobians[i];
                assert!(
                    d.x_axis.length() + d.y_axis.length() + d.z_axis.length() < 1e-4,
                    "{case}"
                );
                // Inside the box, each level against the literal map too.
                if stu[i].cmpge(Vec3::ZERO).all() && stu[i].cmple(Vec3::ONE).all() {
                    let want = literal_map(&l, points[i]);
                    assert!((r.positions[i].as_dvec3() - want).length() < 3e-5, "{case}");
                }
            }
        }
    }
    ffd_core::set_simd_limit(SimdLevel::Avx512);
}
