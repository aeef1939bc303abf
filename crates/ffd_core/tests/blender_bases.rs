//! Blender's four lattice interpolations as `ffd_core` axes ([`AxisBasis::Blender`]),
//! checked against `blender_basis` in `ffd_core::reference::literal` (Blender's grid
//! coordinate, cell and clamped indices written as they read, in f64): the batch kernel,
//! single points, Jacobians, one point's incremental update, bounds, points beyond the
//! box, and mixed with Bernstein and B-spline axes. (The comparison with Blender itself
//! is `tests/blender_scenes.rs`.)

use ffd_core::blender::Interpolation;
use ffd_core::{AxisBasis, Binding, Lattice};
use glam::{DVec3, UVec3, Vec3};

mod support;
use support::{
    Rng, blender_basis, deform_batch, literal_jacobian, literal_map_stu, relative_error, skewed,
};

fn bl(kind: Interpolation) -> AxisBasis {
    AxisBasis::Blender(kind)
}

/// Every kind with 1..=8 points along s, the other axes other kinds; mixed with the
/// crate's own bases.
fn cases() -> Vec<(UVec3, [AxisBasis; 3])> {
    use Interpolation::*;
    let mut out = Vec::new();
    for (n, kind) in Interpolation::ALL.iter().enumerate() {
        let other = Interpolation::ALL[(n + 1) % 4];
        let third = Interpolation::ALL[(n + 2) % 4];
        for points in 1..=8u32 {
            out.push((
                UVec3::new(points - 1, (points + n as u32) % 4, 2),
                [bl(*kind), bl(other), bl(third)],
            ));
        }
    }
    out.push((
        UVec3::new(3, 2, 4),
        [bl(Cardinal), AxisBasis::Bernstein, AxisBasis::CUBIC_BSPLINE],
    ));
    out.push((
        UVec3::new(0, 5, 1),
        [bl(Linear), AxisBasis::BSpline { degree: 2 }, bl(BSpline)],
    ));
    // Sixteen entries along u or fewer: chunks may mix cells along u.
    out.push((
        UVec3::new(10, 9, 11),
        [bl(BSpline), bl(CatmullRom), bl(Cardinal)],
    ));
    out
}

fn lattice(rng: &mut Rng, divisions: UVec3, bases: [AxisBasis; 3]) -> Lattice {
    let mut l = Lattice::with_bases(skewed(), divisions, bases).unwrap();
    for p in l.points_mut() {
        *p += rng.vec(-0.3, 0.3);
    }
    l
}

/// Blender's map at lattice parameters `stu`, unclamped on Blender axes (beyond the box
/// the literal indices clamp by themselves), clamped on the others (`FollowBoundary`).
fn blender_map(l: &Lattice, stu: Vec3) -> DVec3 {
    let raw = stu.as_dvec3();
    let mut stu = raw;
    for a in 0..3 {
        if !matches!(l.bases()[a], AxisBasis::Blender(_)) {
            stu[a] = stu[a].clamp(0.0, 1.0);
        }
    }
    // The displacement there, added to the point itself.
    let world = |p: DVec3| l.frame().world(p.as_vec3()).as_dvec3();
    world(raw) + literal_map_stu(l, stu) - world(stu)
}

/// The per-axis weights sum to 1 and are the literal's, every kind, 1..=8 points, at cell
/// borders and beyond the box (where each is constant).
#[test]
fn axis_weights_are_blenders_clamped_cells() {
    for kind in Interpolation::ALL {
        for points in 1..=8u32 {
            let d = points - 1;
            let mut v = [0.0f32; 65];
            let mut dv = [0.0f32; 65];
            for step in 0..=80 {
                let s = step as f32 / 80.0;
                AxisBasis::Blender(kind).evaluate(d, s, &mut v, Some(&mut dv));
                let want = blender_basis(kind, points as usize, s as f64);
                let sum: f32 = v[..points as usize].iter().sum();
                assert!((sum - 1.0).abs() < 1e-6, "{kind:?} {points}: sum {sum}");
                for i in 0..points as usize {
                    assert!(
                        (v[i] as f64 - want[i]).abs() < 1e-6,
                        "{kind:?} {points} s={s} i={i}"
                    );
                    // d/ds by central differences of the literal.
                    let h = 1e-6;
                    let fd = (blender_basis(kind, points as usize, s as f64 + h)[i]
                        - blender_basis(kind, points as usize, s as f64 - h)[i])
                        / (2.0 * h);
                    let on_border = ((s as f64) * (points as f64 + 1.0)).fract() < 1e-3
                        || ((s as f64) * (points as f64 + 1.0)).fract() > 1.0 - 1e-3;
                    if !(on_border && kind == Interpolation::Linear) {
                        assert!(
                            (dv[i] as f64 - fd).abs() < 1e-3 * (points as f64 + 1.0),
                            "{kind:?} {points} s={s} i={i}: {} vs {fd}",
                            dv[i]
                        );
                    }
                }
            }
            // Beyond the box the literal clamps every index to the end points.
            for s in [-0.7f64, 1.9] {
                let w = blender_basis(kind, points as usize, s);
                let end = if s < 0.0 { 0 } else { points as usize - 1 };
                assert!((w[end] - 1.0).abs() < 1e-12, "{kind:?} {points} {s}");
            }
        }
    }
}

/// Kernel (batch and single point) against the literal map, Jacobians against its
/// finite differences, inside the box and on its faces.
#[test]
fn kernel_matches_blenders_map() {
    let mut rng = Rng(0xb1e4_de42_0001);
    let mut worst = [0.0f64; 2];
    for (divisions, bases) in cases() {
        let l = lattice(&mut rng, divisions, bases);
        let case = format!("{divisions} {bases:?}");
        let mut stu: Vec<Vec3> = (0..400).map(|_| rng.vec(0.0, 1.0)).collect();
        stu.extend([Vec3::ZERO, Vec3::ONE, Vec3::new(0.0, 1.0, 0.5)]);
        let points: Vec<Vec3> = stu.iter().map(|p| l.frame().world(*p)).collect();
        let (batch, jac) = deform_batch(&l, &points);
        for (i, x) in points.iter().enumerate() {
            let want = blender_map(&l, stu[i]);
            let one = (l.deform_point(*x).as_dvec3() - want).length();
            let many = (batch[i].as_dvec3() - want).length();
            assert!(one.max(many) < 1e-5, "{case}: point {i} {one:e} {many:e}");
            worst[0] = worst[0].max(one.max(many));
            // Linear rows have kinks at the cell borders: skip points near one there.
            let near_kink = (0..3).any(|a| {
                let AxisBasis::Blender(Interpolation::Linear) = bases[a] else {
                    return false;
                };
                let u = stu[i][a] as f64 * (divisions[a] as f64 + 2.0);
                (u - u.round()).abs() < 1e-3
            });
            if !near_kink && i % 3 == 0 {
                let e = relative_error(jac[i], literal_jacobian(&l, *x));
                assert!(e < 1e-4, "{case}: Jacobian {i} {e:e}");
                worst[1] = worst[1].max(e);
            }
        }
    }
    println!(
        "worst position {:.1e}, relative Jacobian {:.1e}",
        worst[0], worst[1]
    );
}

/// At rest every kind is the identity, bit for bit: the displacement form.
#[test]
fn rest_lattices_move_nothing() {
    let mut rng = Rng(7);
    for (divisions, bases) in cases() {
        let l = Lattice::with_bases(skewed(), divisions, bases).unwrap();
        let points: Vec<Vec3> = (0..100)
            .map(|_| l.frame().world(rng.vec(-0.5, 1.5)))
            .collect();
        let (out, _) = deform_batch(&l, &points);
        assert_eq!(out, points, "{divisions} {bases:?}");
    }
}

/// Beyond the box (`FollowBoundary`, the default) the kernel gives what Blender's
/// clamped indices give.
#[test]
fn points_beyond_the_box_follow_blenders_clamping() {
    let mut rng = Rng(0x0007_51de);
    for (divisions, bases) in cases() {
        let l = lattice(&mut rng, divisions, bases);
        let stu: Vec<Vec3> = (0..200).map(|_| rng.vec(-1.0, 2.0)).collect();
        let points: Vec<Vec3> = stu.iter().map(|p| l.frame().world(*p)).collect();
        let (out, _) = deform_batch(&l, &points);
        for (i, x) in out.iter().enumerate() {
            let want = blender_map(&l, stu[i]);
            assert!(
                (x.as_dvec3() - want).length() < 1e-5,
                "{divisions} {bases:?} {}",
                stu[i]
            );
        }
    }
}

/// Moving an end point (which Blender's clamping reads in several places) or an inner
/// one: the incremental update matches the literal map, and the deformed bounds hold
/// every point (Cardinal rows overshoot their points).
#[test]
fn one_point_moved_and_bounds() {
    let mut rng = Rng(0x1_2345);
    for (divisions, bases) in cases() {
        let mut l = lattice(&mut rng, divisions, bases);
        let stu: Vec<Vec3> = (0..300).map(|_| rng.vec(-0.2, 1.2)).collect();
        let points: Vec<Vec3> = stu.iter().map(|p| l.frame().world(*p)).collect();
        let binding = Binding::new(&l, &points).unwrap();
        let mut out = vec![Vec3::ZERO; points.len()];
        binding.deform_positions(&l, &mut out).unwrap();
        for ijk in [UVec3::ZERO, divisions, divisions / 2] {
            let delta = rng.vec(-0.5, 0.5);
            l.set_point(ijk, l.point(ijk) + delta);
            binding
                .add_point_influence(&l, ijk, delta, &mut out)
                .unwrap();
            for (i, x) in out.iter().enumerate() {
                let want = blender_map(&l, stu[i]);
                assert!(
                    (x.as_dvec3() - want).length() < 2e-5,
                    "{divisions} {bases:?} {ijk}"
                );
            }
        }
        let (lo, hi) = (
            points.iter().fold(Vec3::INFINITY, |a, p| a.min(*p)),
            points.iter().fold(Vec3::NEG_INFINITY, |a, p| a.max(*p)),
        );
        let (blo, bhi) = l.deformed_bounds(lo, hi);
        for x in &out {
            assert!(
                x.cmpge(blo - 1e-4).all() && x.cmple(bhi + 1e-4).all(),
                "{divisions} {bases:?}"
            );
        }
    }
}

/// Weights and resampling refuse Blender axes with the typed error; a 0-division axis
/// is Blender's alone.
#[test]
fn what_blender_axes_refuse() {
    let mut l = Lattice::with_bases(
        skewed(),
        UVec3::new(2, 0, 3),
        [bl(Interpolation::Linear); 3],
    )
    .unwrap();
    let err = l.set_weight(UVec3::ZERO, 2.0).unwrap_err();
    assert_eq!(
        err,
        ffd_core::FfdError::BlenderAxis {
            axis: 0,
            operation: "NURBS weights"
        }
    );
    assert!(l.weights().is_none());
    let err = l
        .resampled(UVec3::splat(3), [AxisBasis::Bernstein; 3])
        .unwrap_err();
    assert!(matches!(
        err,
        ffd_core::FfdError::BlenderAxis {
            operation: "resampling",
            ..
        }
    ));
    let err =
        Lattice::with_bases(skewed(), UVec3::new(2, 0, 3), [AxisBasis::Bernstein; 3]).unwrap_err();
    assert!(matches!(err, ffd_core::FfdError::InvalidDivisions { .. }));
}

/// The benchmarks' direct baselines sum Blender lattices by displacements too.
#[test]
fn direct_references_take_blender_axes() {
    let mut rng = Rng(99);
    let l = lattice(
        &mut rng,
        UVec3::new(4, 2, 3),
        [
            bl(Interpolation::Cardinal),
            bl(Interpolation::BSpline),
            bl(Interpolation::Linear),
        ],
    );
    for _ in 0..50 {
        let x = l.frame().world(rng.vec(0.05, 0.95));
        let (p, n) = ffd_core::reference::deform_with_normal_direct(&l, x, Vec3::Z);
        assert!((p - l.deform_point(x)).length() < 1e-5);
        assert!((ffd_core::reference::deform_point_direct(&l, x) - p).length() < 1e-5);
        let want = ffd_core::transform_normal(l.jacobian(x), Vec3::Z);
        assert!((n - want).length() < 1e-4, "{n} {want}");
    }
}

/// The theory guide's claim (§10): a Blender B-spline row gives its first point weight
/// 5/6 at that point, so a moved corner moves the corner of the box by (5/6)³ of its
/// displacement; a cardinal row passes through its points and moves it fully.
#[test]
fn a_moved_corner_moves_the_corner_by_five_sixths_cubed_or_fully() {
    for (kind, share) in [
        (Interpolation::BSpline, (5.0f32 / 6.0).powi(3)),
        (Interpolation::Cardinal, 1.0),
        (Interpolation::CatmullRom, 1.0),
        (Interpolation::Linear, 1.0),
    ] {
        let mut l = Lattice::with_bases(skewed(), UVec3::splat(3), [bl(kind); 3]).unwrap();
        let corner = l.rest_point(UVec3::ZERO);
        let d = Vec3::new(0.3, -0.2, 0.1);
        l.set_point(UVec3::ZERO, corner + d);
        let moved = l.deform_point(corner) - corner;
        assert!(
            (moved - d * share).length() < 1e-6,
            "{kind:?}: {moved} vs {}",
            d * share
        );
    }
}
