//! Direct manipulation and volume preservation against plain, independent computations:
//! basis values by the binomial formula and the Cox–de Boor recurrence as they read, the
//! minimum-norm solution by Gauss–Jordan elimination in f64, volumes summed by hand.

use ffd_core::{AxisBasis, FfdError, Frame, Lattice, OutsidePolicy, Shown, mesh_volume};
use glam::{DVec3, UVec3, Vec3};

mod support;
use support::{Rng, literal_influence, sphere};

/// Inverts a small dense matrix by Gauss–Jordan elimination with partial pivoting.
fn inverse(mut a: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let m = a.len();
    let mut inv: Vec<Vec<f64>> = (0..m)
        .map(|i| (0..m).map(|j| f64::from(u8::from(i == j))).collect())
        .collect();
    for col in 0..m {
        let pivot = (col..m)
            .max_by(|x, y| a[*x][col].abs().total_cmp(&a[*y][col].abs()))
            .unwrap();
        a.swap(col, pivot);
        inv.swap(col, pivot);
        let d = a[col][col];
        for j in 0..m {
            a[col][j] /= d;
            inv[col][j] /= d;
        }
        for i in (0..m).filter(|i| *i != col) {
            let f = a[i][col];
            for j in 0..m {
                a[i][j] -= f * a[col][j];
                inv[i][j] -= f * inv[col][j];
            }
        }
    }
    inv
}

/// A random lattice on a skewed frame: basis, divisions, moved points, maybe weights.
fn random_lattice(rng: &mut Rng, case: usize) -> Lattice {
    let frame = Frame::new(
        Vec3::new(-1.0, -0.5, 0.3),
        Vec3::new(2.0, 0.2, 0.0),
        Vec3::new(0.3, 1.5, 0.1),
        Vec3::new(0.0, -0.2, 1.8),
    )
    .unwrap();
    let (divisions, basis) = match case % 4 {
        0 => (UVec3::new(1, 2, 3), AxisBasis::Bernstein),
        1 => (UVec3::splat(3), AxisBasis::Bernstein),
        2 => (UVec3::new(4, 5, 3), AxisBasis::BSpline { degree: 2 }),
        _ => (UVec3::splat(5), AxisBasis::BSpline { degree: 3 }),
    };
    let mut l = Lattice::with_bases(frame, divisions, [basis; 3]).unwrap();
    for p in l.points_mut() {
        *p += rng.vec(-0.15, 0.15);
    }
    if case.is_multiple_of(3) {
        let w: Vec<f32> = (0..l.point_count()).map(|_| rng.range(0.5, 2.0)).collect();
        l.set_weights(Some(w)).unwrap();
    }
    l
}

fn rest_point_inside(l: &Lattice, rng: &mut Rng) -> Vec3 {
    l.frame().world(rng.vec(0.05, 0.95))
}

#[test]
fn drag_points_is_the_minimum_norm_solution_and_lands_on_the_targets() {
    let mut rng = Rng(0x9e3779b97f4a7c15);
    for case in 0..48 {
        let mut l = random_lattice(&mut rng, case);
        let m = 1 + case % 8;
        let handles: Vec<(Vec3, Vec3)> = (0..m)
            .map(|_| {
                let p = rest_point_inside(&l, &mut rng);
                (p, l.deform_point(p) + rng.vec(-0.3, 0.3))
            })
            .collect();
        let pinned: Vec<UVec3> = if case % 2 == 0 {
            vec![UVec3::ZERO, l.divisions()]
        } else {
            vec![]
        };
        let before = l.clone();
        l.drag_points(&handles, &pinned).unwrap();
        // The plain solve: B over the free points, ΔP = Bᵀ (B Bᵀ)⁻¹ r.
        let n = before.point_count();
        let free: Vec<usize> = (0..n)
            .filter(|a| !pinned.iter().any(|p| before.index_of(*p) == Some(*a)))
            .collect();
        let b: Vec<Vec<f64>> = handles
            .iter()
            .map(|(p, _)| {
                let r = literal_influence(&before, *p);
                free.iter().map(|a| r[*a]).collect()
            })
            .collect();
        let r: Vec<DVec3> = handles
            .iter()
            .map(|(p, q)| q.as_dvec3() - before.deform_point(*p).as_dvec3())
            .collect();
        let g: Vec<Vec<f64>> = (0..m)
            .map(|c| {
                (0..m)
                    .map(|e| (0..free.len()).map(|f| b[c][f] * b[e][f]).sum())
                    .collect()
            })
            .collect();
        let gi = inverse(g);
        let y: Vec<DVec3> = (0..m)
            .map(|c| (0..m).map(|e| r[e] * gi[c][e]).sum())
            .collect();
        for (f, &a) in free.iter().enumerate() {
            let expected: DVec3 = (0..m).map(|c| y[c] * b[c][f]).sum();
            let got = (l.points()[a] - before.points()[a]).as_dvec3();
            assert!(
                (got - expected).length() < 2e-4 * (1.0 + expected.length()),
                "case {case}, point {a}: {got} vs {expected}"
            );
        }
        for p in &pinned {
            assert_eq!(
                l.point(*p),
                before.point(*p),
                "case {case}: pinned point moved"
            );
        }
        for (c, (p, q)) in handles.iter().enumerate() {
            let d = l.deform_point(*p).distance(*q);
            assert!(d < 1e-3, "case {case}, handle {c}: {d} from its target");
        }
    }
}

#[test]
fn two_drags_equal_one_to_the_final_targets() {
    let mut rng = Rng(12345);
    for case in 0..8 {
        let start = random_lattice(&mut rng, case);
        let points: Vec<Vec3> = (0..3)
            .map(|_| rest_point_inside(&start, &mut rng))
            .collect();
        let first: Vec<(Vec3, Vec3)> = points
            .iter()
            .map(|p| (*p, *p + rng.vec(-0.2, 0.2)))
            .collect();
        let last: Vec<(Vec3, Vec3)> = points
            .iter()
            .map(|p| (*p, *p + rng.vec(-0.2, 0.2)))
            .collect();
        let mut twice = start.clone();
        twice.drag_points(&first, &[]).unwrap();
        twice.drag_points(&last, &[]).unwrap();
        let mut once = start.clone();
        once.drag_points(&last, &[]).unwrap();
        for (a, b) in twice.points().iter().zip(once.points()) {
            assert!(a.distance(*b) < 1e-4, "case {case}: {a} vs {b}");
        }
    }
}

#[test]
fn influence_matches_the_literal_bases() {
    let mut rng = Rng(777);
    for case in 0..16 {
        let l = random_lattice(&mut rng, case);
        let p = rest_point_inside(&l, &mut rng);
        let mut got = vec![0.0; l.point_count()];
        l.influence(p, &mut got).unwrap();
        for (a, (g, e)) in got.iter().zip(literal_influence(&l, p)).enumerate() {
            assert!((g - e).abs() < 1e-6, "case {case}, point {a}: {g} vs {e}");
        }
    }
}

/// Outside the box, `influence` is the boundary point's (`FollowBoundary`), faded by
/// w(d) (`Falloff`: ½ at half the distance, 0 beyond it), or nothing (`Unaffected`); and
/// a drag there moves the lattice only as far as the faded influence lets it.
#[test]
fn influence_outside_follows_the_policy() {
    let l = Lattice::from_aabb(Vec3::ZERO, Vec3::new(2.0, 1.0, 1.0), UVec3::new(2, 3, 1)).unwrap();
    // 0.5 beyond the face x = 2, in the frame's units.
    let p = Vec3::new(2.5, 0.3, 0.6);
    let boundary = literal_influence(&l, p);
    let at = |policy| {
        let mut got = vec![0.0; l.point_count()];
        l.clone()
            .with_outside_policy(policy)
            .influence(p, &mut got)
            .unwrap();
        got
    };
    let follow = at(OutsidePolicy::FollowBoundary);
    let half = at(OutsidePolicy::Falloff { distance: 1.0 });
    let beyond = at(OutsidePolicy::Falloff { distance: 0.5 });
    let none = at(OutsidePolicy::Unaffected);
    for a in 0..l.point_count() {
        assert!((follow[a] - boundary[a]).abs() < 1e-6, "{a}");
        assert!((half[a] - 0.5 * boundary[a]).abs() < 1e-6, "{a}");
        assert_eq!((beyond[a], none[a]), (0.0, 0.0), "{a}");
    }
    // A drag at p by 0.2 with half the influence: the minimum-norm solution lands p's
    // image on the target, which takes moving the control points twice as far.
    let mut faded = l
        .clone()
        .with_outside_policy(OutsidePolicy::Falloff { distance: 1.0 });
    let target = p + Vec3::Y * 0.2;
    faded.drag_points(&[(p, target)], &[]).unwrap();
    assert!(faded.deform_point(p).distance(target) < 1e-5);
}

#[test]
fn bad_handles_are_errors_and_leave_the_lattice() {
    let mut l = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::splat(1)).unwrap();
    let before = l.clone();
    let h = (Vec3::splat(0.5), Vec3::splat(0.6));
    let all: Vec<UVec3> = (0..8).map(|i| l.ijk_of(i)).collect();
    assert_eq!(
        l.drag_points(&[h], &all),
        Err(FfdError::TooManyHandles {
            handles: 1,
            free: 0
        })
    );
    assert_eq!(
        l.drag_points(&[h], &[UVec3::new(2, 0, 0)]),
        Err(FfdError::IndexOutOfRange { ijk: [2, 0, 0] })
    );
    assert!(matches!(
        l.drag_points(&[(Vec3::NAN, Vec3::ONE)], &[]),
        Err(FfdError::NonFinite {
            what: "handle",
            index: 0
        })
    ));
    assert_eq!(l, before);
    // One point pulled two ways: the compromise, halfway, and nothing NaN.
    let p = Vec3::splat(0.5);
    l.drag_points(&[(p, p + Vec3::X * 0.2), (p, p - Vec3::X * 0.2)], &[])
        .unwrap();
    assert!(l.points().iter().all(|q| q.is_finite()));
    assert!(l.deform_point(p).distance(p) < 1e-4);
    // Unaffected and outside: the handle cannot move anything.
    let mut u = before.clone();
    u.set_outside_policy(OutsidePolicy::Unaffected);
    u.drag_points(&[(Vec3::splat(2.0), Vec3::splat(3.0))], &[])
        .unwrap();
    assert_eq!(u.points(), before.points());
}

/// The unit cube [0, 1]³, twelve outward triangles.
fn cube() -> (Vec<Vec3>, Vec<u32>) {
    let p: Vec<Vec3> = (0..8)
        .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
        .collect();
    let t = vec![
        0, 2, 3, 0, 3, 1, // z = 0
        4, 5, 7, 4, 7, 6, // z = 1
        0, 1, 5, 0, 5, 4, // y = 0
        2, 6, 7, 2, 7, 3, // y = 1
        0, 4, 6, 0, 6, 2, // x = 0
        1, 3, 7, 1, 7, 5, // x = 1
    ];
    (p, t)
}

#[test]
fn mesh_volume_of_a_cube_and_a_sphere() {
    let (p, t) = cube();
    assert!((mesh_volume(&p, &t) - 1.0).abs() < 1e-6);
    let (p, t) = sphere(1.0, 64, 128);
    let exact = 4.0 / 3.0 * std::f32::consts::PI;
    assert!((mesh_volume(&p, &t) - exact).abs() / exact < 2e-3);
}

#[test]
fn preserve_volume_restores_the_rest_volume_with_pins_fixed() {
    let mut rng = Rng(4242);
    for (name, (p, t)) in [("sphere", sphere(0.9, 24, 48)), ("cube", cube())] {
        for case in 0..6 {
            let mut l = Lattice::with_bases(
                Frame::from_aabb(Vec3::splat(-1.0), Vec3::splat(1.2)).unwrap(),
                UVec3::splat(3),
                [if case % 2 == 0 {
                    AxisBasis::Bernstein
                } else {
                    AxisBasis::BSpline { degree: 2 }
                }; 3],
            )
            .unwrap();
            let rest = mesh_volume(&p, &t);
            for q in l.points_mut() {
                *q += rng.vec(-0.25, 0.25);
            }
            if case >= 4 {
                // Rational lattices too (the dense influence path).
                l.set_weight(UVec3::new(1, 1, 1), 3.0).unwrap();
                l.set_weight(UVec3::new(2, 0, 1), 0.5).unwrap();
            }
            let pinned = [UVec3::new(3, 3, 3), UVec3::new(1, 2, 0)];
            let before = l.clone();
            l.preserve_volume(&p, &t, rest, &pinned).unwrap();
            let binding = ffd_core::Binding::new(&l, &p).unwrap();
            let mut out = vec![Vec3::ZERO; p.len()];
            binding.deform_positions(&l, &mut out).unwrap();
            let v = mesh_volume(&out, &t);
            assert!(
                (v - rest).abs() / rest < 1e-4,
                "{name} {case}: {v} vs {rest}"
            );
            for pin in pinned {
                assert_eq!(l.point(pin), before.point(pin));
            }
            // Spread over the lattice: more than one point moved.
            let moved = l
                .points()
                .iter()
                .zip(before.points())
                .filter(|(a, b)| a.distance(**b) > 1e-6)
                .count();
            assert!(moved > 8, "{name} {case}: only {moved} points moved");
        }
    }
    // Bad input: an error, and the lattice as it was.
    let (p, t) = cube();
    let mut l = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::splat(1)).unwrap();
    let before = l.clone();
    assert_eq!(
        l.preserve_volume(&p, &t[..5], 1.0, &[]),
        Err(FfdError::InvalidTriangles { index: 5 })
    );
    assert_eq!(
        l.preserve_volume(&p, &[0, 1, 99], 1.0, &[]),
        Err(FfdError::InvalidTriangles { index: 2 })
    );
    let all: Vec<UVec3> = (0..8).map(|i| l.ijk_of(i)).collect();
    assert_eq!(
        l.preserve_volume(&p, &t, 2.0, &all),
        Err(FfdError::VolumeUnreachable)
    );
    assert_eq!(l, before);
}

/// Dragging the surface and keeping the volume at once: the handles stay exactly on their
/// targets while the volume returns to its rest value, pinned points fixed.
#[test]
fn preserve_volume_holding_keeps_the_dragged_points_on_their_targets() {
    let mut rng = Rng(77);
    let (p, t) = sphere(0.9, 24, 48);
    let rest = mesh_volume(&p, &t);
    for case in 0..6 {
        let basis = if case % 2 == 0 {
            AxisBasis::Bernstein
        } else {
            AxisBasis::BSpline { degree: 3 }
        };
        let divisions = UVec3::splat(if case % 2 == 0 { 3 } else { 5 });
        let mut l = Lattice::with_bases(
            Frame::from_aabb(Vec3::splat(-1.0), Vec3::splat(1.0)).unwrap(),
            divisions,
            [basis; 3],
        )
        .unwrap();
        // 1–3 handles on the sphere, each pulled outwards by up to 0.3.
        let handles: Vec<(Vec3, Vec3)> = (0..1 + case % 3)
            .map(|c| {
                let x = p[(c * 397 + case * 61) % p.len()];
                (x, x + x.normalize() * rng.range(0.1, 0.3))
            })
            .collect();
        let pinned = [UVec3::ZERO];
        l.drag_points(&handles, &pinned).unwrap();
        let held: Vec<Vec3> = handles.iter().map(|h| h.0).collect();
        let before = l.clone();
        l.preserve_volume_holding(&p, &t, rest, &pinned, &held)
            .unwrap();
        let binding = ffd_core::Binding::new(&l, &p).unwrap();
        let mut out = vec![Vec3::ZERO; p.len()];
        binding.deform_positions(&l, &mut out).unwrap();
        let v = mesh_volume(&out, &t);
        assert!((v - rest).abs() / rest < 1e-4, "case {case}: {v} vs {rest}");
        for (x, q) in &handles {
            let d = l.deform_point(*x).distance(*q);
            assert!(d < 1e-4, "case {case}: handle {x} is {d} from its target");
        }
        assert_eq!(l.point(UVec3::ZERO), before.point(UVec3::ZERO));
        // The volume really had to change: the drag inflated the sphere.
        let mut dragged = vec![Vec3::ZERO; p.len()];
        binding.deform_positions(&before, &mut dragged).unwrap();
        assert!(mesh_volume(&dragged, &t) > rest * 1.001, "case {case}");
    }
    // Bad held points: an error, the lattice as it was.
    let mut l = Lattice::from_aabb(Vec3::splat(-1.0), Vec3::ONE, UVec3::splat(2)).unwrap();
    let before = l.clone();
    assert_eq!(
        l.preserve_volume_holding(&p, &t, rest, &[], &[Vec3::NAN]),
        Err(FfdError::NonFinite {
            what: "held point",
            index: 0
        })
    );
    assert_eq!(l, before);
}

/// A sheared lattice far from the origin: points exactly on its faces, edges and corners
/// are inside, so with `Unaffected` they follow a translation of the whole lattice.
#[test]
fn faces_of_a_far_sheared_lattice_are_inside() {
    let frame = Frame::new(
        Vec3::new(1000.0, -700.0, 400.0),
        Vec3::new(2.0, 0.3, 0.0),
        Vec3::new(0.4, 1.9, 0.2),
        Vec3::new(0.1, -0.3, 2.1),
    )
    .unwrap();
    let mut l = Lattice::with_bases(frame, UVec3::new(2, 3, 2), [AxisBasis::Bernstein; 3])
        .unwrap()
        .with_outside_policy(OutsidePolicy::Unaffected);
    let d = Vec3::new(0.3, -0.2, 0.5);
    for p in l.points_mut() {
        *p += d;
    }
    let mut on_boundary = Vec::new();
    for &s in &[0.0f32, 0.5, 1.0] {
        for &t in &[0.0f32, 0.3, 1.0] {
            for &u in &[0.0f32, 1.0] {
                on_boundary.push(frame.world(Vec3::new(s, t, u)));
            }
        }
    }
    for x in &on_boundary {
        let moved = l.deform_point(*x) - *x;
        assert!(
            (moved - d).length() < 2e-3,
            "{x}: moved by {moved}, expected {d}"
        );
    }
    let binding = ffd_core::Binding::new(&l, &on_boundary).unwrap();
    let mut out = vec![Vec3::ZERO; on_boundary.len()];
    binding.deform_positions(&l, &mut out).unwrap();
    for (x, o) in on_boundary.iter().zip(&out) {
        assert!(
            (*o - *x - d).length() < 2e-3,
            "{x}: batch moved by {}",
            *o - *x
        );
    }
    // Clearly outside (a tenth of the box away) stays exactly put.
    let outside = frame.world(Vec3::new(1.1, 0.5, 0.5));
    assert_eq!(l.deform_point(outside), outside);
}

/// A mesh that shows part of the lattice's deformation (c + w·F(y): a mask, a strength,
/// other layers) keeps the volume it shows: summed here by hand from the solved lattice.
#[test]
fn preserve_shown_volume_keeps_what_the_mesh_shows() {
    let mut rng = Rng(77);
    let (p, t) = sphere(0.9, 24, 48);
    for case in 0..4 {
        let mut l =
            Lattice::from_aabb(Vec3::splat(-1.0), Vec3::splat(1.2), UVec3::splat(2)).unwrap();
        for q in l.points_mut() {
            *q += rng.vec(-0.2, 0.2);
        }
        // A fading weight (a mask over the top), and an offset another layer would add.
        let w: Vec<f32> = p
            .iter()
            .map(|x| (0.5 + 0.5 * x.y).clamp(0.0, 1.0))
            .collect();
        let other: Vec<Vec3> = p
            .iter()
            .map(|x| Vec3::new(0.1 * x.y * x.y, 0.0, 0.05))
            .collect();
        let c: Vec<Vec3> = p
            .iter()
            .zip(&w)
            .zip(&other)
            .map(|((y, w), o)| *y * (1.0 - w) + if case % 2 == 1 { *o } else { Vec3::ZERO })
            .collect();
        let shown = |l: &Lattice| -> Vec<Vec3> {
            p.iter()
                .zip(&w)
                .zip(&c)
                .map(|((y, w), c)| *c + l.deform_point(*y) * *w)
                .collect()
        };
        let rest = mesh_volume(&p, &t);
        let before = mesh_volume(&shown(&l), &t);
        assert!(
            (before - rest).abs() / rest > 1e-2,
            "{case}: the pose changes the volume"
        );
        let view = Shown {
            points: &p,
            weights: Some(&w),
            offsets: Some(&c),
        };
        let pinned = if case >= 2 {
            vec![UVec3::splat(2)]
        } else {
            vec![]
        };
        l.preserve_shown_volume(&view, &t, rest, &pinned, &[])
            .unwrap();
        let v = mesh_volume(&shown(&l), &t);
        assert!((v - rest).abs() / rest < 1e-4, "{case}: {v} vs {rest}");
    }
    // Without weights and offsets it is preserve_volume, bit for bit.
    let mut a = Lattice::from_aabb(Vec3::splat(-1.0), Vec3::splat(1.2), UVec3::splat(2)).unwrap();
    a.points_mut()[5] += Vec3::new(0.3, -0.2, 0.1);
    let mut b = a.clone();
    a.preserve_volume(&p, &t, 3.0, &[]).unwrap();
    b.preserve_shown_volume(&Shown::plain(&p), &t, 3.0, &[], &[])
        .unwrap();
    assert_eq!(a, b);
    // One weight too few: refused, the lattice unchanged.
    let before = b.clone();
    let short = Shown {
        points: &p,
        weights: Some(&[1.0; 3]),
        offsets: None,
    };
    assert_eq!(
        b.preserve_shown_volume(&short, &t, 3.0, &[], &[]),
        Err(FfdError::LatticeMismatch)
    );
    assert_eq!(b, before);
}
