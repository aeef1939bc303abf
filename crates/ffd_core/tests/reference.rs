//! `deform_point`, `jacobian` and the batch binding against eq. (1)–(3) written as they
//! read, in f64 (`support`): Bernstein degrees 1..=64, B-spline degrees 1..=5, mixed axes,
//! with and without NURBS weights, on a skewed frame away from the origin, at interior
//! points and exactly on faces, edges and corners.

use ffd_core::{AxisBasis, Binding, Lattice, OutsidePolicy};
use glam::{Mat3, UVec3, Vec3};

mod support;
use support::{
    Rng, deform_batch, literal_deform, literal_deform_jacobian, literal_jacobian, literal_local,
    literal_map, relative_error, skewed,
};

/// The lattices under test: (divisions, bases).
fn cases() -> Vec<(UVec3, [AxisBasis; 3])> {
    let b = AxisBasis::Bernstein;
    let mut out = Vec::new();
    // Every Bernstein degree 1..=64 along s (the other axes small, so the sums stay cheap).
    for n in 1..=64 {
        out.push((UVec3::new(n, 1, 2), [b; 3]));
    }
    out.push((UVec3::new(3, 5, 2), [b; 3]));
    // B-spline degrees 1..=5, one to four spans, all axes.
    for p in 1..=5 {
        for extra in 0..4 {
            let s = AxisBasis::BSpline { degree: p };
            out.push((UVec3::new(p + extra, p + (extra + 1) % 4, p), [s; 3]));
        }
    }
    // Mixed axes.
    out.push((
        UVec3::new(6, 3, 4),
        [
            AxisBasis::BSpline { degree: 3 },
            b,
            AxisBasis::BSpline { degree: 2 },
        ],
    ));
    out.push((
        UVec3::new(16, 7, 1),
        [b, AxisBasis::BSpline { degree: 5 }, b],
    ));
    out
}

/// Interior points, and points exactly on faces, edges and corners, in (s, t, u).
fn samples(rng: &mut Rng) -> Vec<Vec3> {
    let mut out: Vec<Vec3> = (0..24).map(|_| rng.vec(0.0, 1.0)).collect();
    for n in 0..24 {
        let mut p = rng.vec(0.0, 1.0);
        // n % 3 + 1 coordinates pinned to 0 or 1: faces, edges, corners.
        for a in 0..(n % 3 + 1) {
            p[(a + n) % 3] = if rng.next() < 0.5 { 0.0 } else { 1.0 };
        }
        out.push(p);
    }
    out
}

fn lattice(rng: &mut Rng, divisions: UVec3, bases: [AxisBasis; 3], rational: bool) -> Lattice {
    let mut l = Lattice::with_bases(skewed(), divisions, bases).unwrap();
    for p in l.points_mut() {
        *p += rng.vec(-0.2, 0.2);
    }
    if rational {
        let w = (0..l.point_count()).map(|_| rng.range(0.5, 2.0)).collect();
        l.set_weights(Some(w)).unwrap();
    }
    l
}

/// Largest |a − b| over the lattice's cases, reported with the case that hit it.
fn check(what: &str, err: f64, tol: f64, case: &str) {
    assert!(err <= tol, "{what}: error {err:e} > {tol:e} for {case}");
}

#[test]
fn deform_point_and_batches_match_the_literal_map() {
    let mut rng = Rng(0x5eed_1234_abcd_0001);
    let mut worst = [0.0f64; 3];
    for (divisions, bases) in cases() {
        // f32 sums of n + 1 terms per axis: the error grows with the largest degree.
        let degree = (0..3).map(|a| bases[a].degree(divisions[a])).max().unwrap() as f64;
        let (pos_tol, jac_tol) = (2e-6 * (1.0 + degree), 1e-5 * (1.0 + degree));
        let mut case_worst = [0.0f64; 2];
        for rational in [false, true] {
            let l = lattice(&mut rng, divisions, bases, rational);
            let case = format!("{divisions} {bases:?} rational={rational}");
            let stu = samples(&mut rng);
            let points: Vec<Vec3> = stu.iter().map(|p| l.frame().world(*p)).collect();
            let (batch, jac) = deform_batch(&l, &points);
            for (i, x) in points.iter().enumerate() {
                // The world point really sits where the sample says (eq. 1).
                let local = literal_local(&l, *x);
                assert!(
                    (local - stu[i].as_dvec3()).abs().max_element() < 1e-5,
                    "{case}"
                );
                let want = literal_map(&l, *x);
                let one = (l.deform_point(*x).as_dvec3() - want).length();
                let many = (batch[i].as_dvec3() - want).length();
                check("deform_point", one, pos_tol, &case);
                check("batch", many, pos_tol, &case);
                worst[0] = worst[0].max(one.max(many));
                case_worst[0] = case_worst[0].max(one.max(many));
                // Jacobians, relative to their size.
                let jw = literal_jacobian(&l, *x);
                for j in [l.jacobian(*x), jac[i]] {
                    let e = relative_error(j, jw);
                    check("jacobian", e, jac_tol, &case);
                    worst[1] = worst[1].max(e);
                    case_worst[1] = case_worst[1].max(e);
                }
            }
        }
        println!(
            "{divisions} {bases:?}: position {:.1e}, Jacobian {:.1e}",
            case_worst[0], case_worst[1]
        );
    }
    println!(
        "worst position error {:e}, worst relative Jacobian error {:e}",
        worst[0], worst[1]
    );
}

/// The kernel sums low-degree Bernstein lattices in power form, which rounds worse than
/// the Bernstein sum where neighbouring control points move in opposite directions
/// (large, cancelling power coefficients). A checkerboard of unit displacements, the
/// worst case, on every degree 1..=5, still matches the literal map to f32 rounding.
#[test]
fn oscillating_lattices_match_the_literal_map() {
    let mut rng = Rng(0x0dd_ba11);
    for n in 1..=5u32 {
        for rational in [false, true] {
            let mut l = lattice(
                &mut rng,
                UVec3::splat(n),
                [AxisBasis::Bernstein; 3],
                rational,
            );
            let side = n as usize + 1;
            for (idx, p) in l.points_mut().iter_mut().enumerate() {
                let parity = idx / (side * side) + idx / side % side + idx % side;
                *p += Vec3::splat(if parity.is_multiple_of(2) { 1.0 } else { -1.0 });
            }
            let points: Vec<Vec3> = (0..2000)
                .map(|_| l.frame().world(rng.vec(0.0, 1.0)))
                .collect();
            let (batch, jac) = deform_batch(&l, &points);
            let case = format!("degree {n} rational={rational}");
            for (i, x) in points.iter().enumerate() {
                check(
                    "position",
                    (batch[i].as_dvec3() - literal_map(&l, *x)).length(),
                    1e-5,
                    &case,
                );
                let e = relative_error(jac[i], literal_jacobian(&l, *x));
                check("jacobian", e, 1e-5, &case);
            }
        }
    }
}

/// A binding sums the B-spline cells that many of its points share in power form (the
/// samples above are too few per cell for that): every degree 1..=5, with and without
/// weights, on the skewed frame, inside and on faces, edges and corners.
#[test]
fn busy_bspline_cells_match_the_literal_map() {
    let mut rng = Rng(0xb05_7ce11);
    for p in 1..=5u32 {
        let degree = p as f64;
        let (pos_tol, jac_tol) = (2e-6 * (1.0 + degree), 1e-5 * (1.0 + degree));
        for rational in [false, true] {
            // 2 × 3 × 2 spans, about 250 points each.
            let divisions = UVec3::new(p + 1, p + 2, p + 1);
            let l = lattice(
                &mut rng,
                divisions,
                [AxisBasis::BSpline { degree: p }; 3],
                rational,
            );
            let mut stu: Vec<Vec3> = (0..2500).map(|_| rng.vec(0.0, 1.0)).collect();
            stu.extend(samples(&mut rng));
            let points: Vec<Vec3> = stu.iter().map(|p| l.frame().world(*p)).collect();
            let (batch, jac) = deform_batch(&l, &points);
            let case = format!("degree {p} rational={rational}");
            for (i, x) in points.iter().enumerate() {
                check(
                    "position",
                    (batch[i].as_dvec3() - literal_map(&l, *x)).length(),
                    pos_tol,
                    &case,
                );
                // Degree 1 has kinks at the interior knots, where f32 and f64 local
                // coordinates may fall on different sides.
                let spans = divisions - UVec3::splat(p - 1);
                let at_kink = (0..3).any(|a| {
                    let k = stu[i][a] * spans[a] as f32;
                    p == 1
                        && (k - k.round()).abs() < 1e-3
                        && k.round() > 0.0
                        && k.round() < spans[a] as f32
                });
                if at_kink {
                    continue;
                }
                let e = relative_error(jac[i], literal_jacobian(&l, *x));
                check("jacobian", e, jac_tol, &case);
            }
        }
    }
}

/// On lattices of many cells with at most sixteen control points along u, a binding
/// puts points of different cells along u in one chunk (each lane reads its own control
/// points): B-spline degrees 1..=5 along u, with and without weights, on the skewed
/// frame, with enough points that chunks mix cells. Each point gives what it gives
/// alone (a chunk of its own cell), and adding one control point's influence to such
/// chunks matches the literal map.
#[test]
fn chunks_mixing_cells_along_u_match_the_literal_map() {
    let mut rng = Rng(0x0000_ce11_5a11);
    let bs = |degree| AxisBasis::BSpline { degree };
    for (divisions, bases) in [
        (UVec3::new(15, 15, 15), [bs(3); 3]),
        (UVec3::new(14, 14, 15), [bs(3), bs(3), bs(1)]),
        (UVec3::new(16, 15, 13), [bs(2), bs(3), bs(4)]),
        (UVec3::new(14, 13, 15), [bs(3), bs(2), bs(5)]),
        (UVec3::new(20, 18, 11), [bs(3), bs(3), bs(2)]),
    ] {
        let degree = (0..3).map(|a| bases[a].degree(divisions[a])).max().unwrap() as f64;
        // Derivatives grow with the spans per axis (up to 17 here), and their f32
        // rounding with them.
        let spans = (0..3)
            .map(|a| bases[a].span_count(divisions[a]))
            .max()
            .unwrap() as f64;
        let pos_tol = 2e-6 * (1.0 + degree);
        let jac_tol = 1e-5 * (1.0 + degree) * (spans / 4.0);
        for rational in [false, true] {
            let mut l = lattice(&mut rng, divisions, bases, rational);
            // About 12 points per row of cells along u: chunks mix cells.
            let mut stu: Vec<Vec3> = (0..2000).map(|_| rng.vec(0.0, 1.0)).collect();
            stu.extend(samples(&mut rng));
            let points: Vec<Vec3> = stu.iter().map(|p| l.frame().world(*p)).collect();
            let (batch, jac) = deform_batch(&l, &points);
            let case = format!("{divisions} {bases:?} rational={rational}");
            let mut worst = [0.0f64; 2];
            for (i, x) in points.iter().enumerate() {
                // A point evaluated alone is a chunk of its own cell: the same sums.
                let alone = l.deform_point_with_jacobian(*x);
                assert_eq!(alone, (batch[i], jac[i]), "{case}: point {i}");
                let e = (batch[i].as_dvec3() - literal_map(&l, *x)).length();
                check("position", e, pos_tol, &case);
                worst[0] = worst[0].max(e);
                // Degree 1 has kinks at the interior knots, which the reference's central
                // differences straddle near one.
                let at_kink = (0..3).any(|a| {
                    let spans = bases[a].span_count(divisions[a]) as f32;
                    let k = stu[i][a] * spans;
                    bases[a].degree(divisions[a]) == 1
                        && (k - k.round()).abs() < 3e-4 * spans
                        && k.round() > 0.0
                        && k.round() < spans
                });
                // The reference Jacobian costs six maps: every fourth point.
                if !at_kink && i % 4 == 0 {
                    let e = relative_error(jac[i], literal_jacobian(&l, *x));
                    check("jacobian", e, jac_tol, &case);
                    worst[1] = worst[1].max(e);
                }
            }
            println!(
                "{case}: position {:.1e}, Jacobian {:.1e}",
                worst[0], worst[1]
            );
            if rational {
                continue;
            }
            // One control point moved: the incremental update against the literal map.
            let binding = Binding::new(&l, &points).unwrap();
            let mut positions = batch.clone();
            let ijk = UVec3::new(divisions.x / 2, divisions.y / 3, divisions.z / 2);
            let delta = Vec3::new(0.3, -0.2, 0.25);
            l.set_point(ijk, l.point(ijk) + delta);
            binding
                .add_point_influence(&l, ijk, delta, &mut positions)
                .unwrap();
            let mut moved = 0;
            for (i, x) in points.iter().enumerate() {
                let e = (positions[i].as_dvec3() - literal_map(&l, *x)).length();
                check("incremental", e, 2.0 * pos_tol, &case);
                moved += usize::from(positions[i] != batch[i]);
            }
            // The point's support holds (p + 1)³ cells, and so some of the points.
            assert!(moved > 0, "{case}");
        }
    }
}

/// The literal reference itself: at rest (equal weights) the map is the identity, so the
/// references cannot be wrong in the same way as the kernel without this failing.
#[test]
fn the_literal_map_is_the_identity_at_rest() {
    let mut rng = Rng(77);
    for (divisions, bases) in cases() {
        let l = Lattice::with_bases(skewed(), divisions, bases).unwrap();
        for stu in samples(&mut rng) {
            let x = l.frame().world(stu);
            let e = (literal_map(&l, x) - x.as_dvec3()).length();
            assert!(e < 1e-5, "{divisions} {bases:?}: {e}");
        }
    }
    // And a literal Jacobian of the identity is I.
    let l = Lattice::with_bases(skewed(), UVec3::new(4, 3, 5), [AxisBasis::CUBIC_BSPLINE; 3]);
    let l = l.unwrap();
    let j = literal_jacobian(&l, l.frame().world(Vec3::new(0.3, 0.0, 1.0)));
    let d = j - glam::DMat3::IDENTITY;
    // Rest points are f32: the rest map is the identity to about 1e-7 per unit of knot
    // spacing.
    let e = d.x_axis.length() + d.y_axis.length() + d.z_axis.length();
    assert!(e < 1e-5, "{e}");
}

/// `deformed_bounds` holds every deformed point of the rest box, for every basis, with and
/// without weights, every outside policy, and a rest box sticking out of the lattice.
#[test]
fn deformed_bounds_contain_every_deformed_point() {
    let mut rng = Rng(4040);
    for (divisions, bases) in cases().into_iter().step_by(3) {
        for rational in [false, true] {
            for outside in [
                ffd_core::OutsidePolicy::FollowBoundary,
                ffd_core::OutsidePolicy::Unaffected,
                ffd_core::OutsidePolicy::Falloff { distance: 0.5 },
            ] {
                let l = lattice(&mut rng, divisions, bases, rational).with_outside_policy(outside);
                // A rest box around part of the lattice, sticking out of it.
                let (lo, hi) = (
                    l.frame().world(Vec3::splat(-0.2)),
                    l.frame().world(Vec3::splat(0.9)),
                );
                let (rest_min, rest_max) = (lo.min(hi), lo.max(hi));
                let (b_lo, b_hi) = l.deformed_bounds(rest_min, rest_max);
                let mut reached = Vec3::NEG_INFINITY;
                for _ in 0..400 {
                    let t = rng.vec(0.0, 1.0);
                    let x = rest_min + (rest_max - rest_min) * t;
                    let y = l.deform_point(x);
                    let slack = Vec3::splat(1e-4);
                    assert!(
                        y.cmpge(b_lo - slack).all() && y.cmple(b_hi + slack).all(),
                        "{divisions} {bases:?} rational={rational} {outside:?}: {y} outside {b_lo}..{b_hi}"
                    );
                    reached = reached.max(y);
                }
                if !rational {
                    // Exactly the rest box moved by the control points' per-axis
                    // displacement range (with zero, for Unaffected or faded points outside): a
                    // bound any looser would pass the containment check above too.
                    let (mut d_lo, mut d_hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
                    for (p, r) in l.points().iter().zip(l.rest_points()) {
                        (d_lo, d_hi) = (d_lo.min(*p - *r), d_hi.max(*p - *r));
                    }
                    if outside != ffd_core::OutsidePolicy::FollowBoundary {
                        (d_lo, d_hi) = (d_lo.min(Vec3::ZERO), d_hi.max(Vec3::ZERO));
                    }
                    assert!(b_lo.abs_diff_eq(rest_min + d_lo, 1e-6), "{b_lo}");
                    assert!(b_hi.abs_diff_eq(rest_max + d_hi, 1e-6), "{b_hi}");
                } else {
                    // Rational: a hull of the control points and the rest box (looser
                    // outside the lattice), within a few units of what points reach.
                    assert!((b_hi - reached).max_element() < 5.0, "{b_hi} vs {reached}");
                }
            }
        }
    }
}

/// Every outside policy against the policies as they read (`literal_deform`), at points
/// inside and up to a box's size outside: positions from `deform_point` and the batch,
/// Jacobians against central differences of the literal map (away from the faces and
/// from d = distance, where the map has kinks). `Falloff` is measured in the frame's
/// space, and in another space given by `set_distance_axes`.
#[test]
fn outside_policies_match_the_literal_map() {
    let mut rng = Rng(0x0ff5_1de0_0000_0027);
    let other_axes = Mat3::from_cols(
        Vec3::new(0.7, 0.2, 0.0),
        Vec3::new(-0.1, 2.5, 0.3),
        Vec3::new(0.0, 0.4, 1.1),
    );
    let policies: [(OutsidePolicy, Option<Mat3>); 5] = [
        (OutsidePolicy::FollowBoundary, None),
        (OutsidePolicy::Unaffected, None),
        (OutsidePolicy::Falloff { distance: 0.9 }, None),
        (OutsidePolicy::Falloff { distance: 2.5 }, Some(other_axes)),
        (OutsidePolicy::Falloff { distance: 0.0 }, None),
    ];
    let (mut worst_pos, mut worst_jac) = (0.0f64, 0.0f64);
    let mut faded = 0;
    for (divisions, bases) in cases().into_iter().step_by(5) {
        for rational in [false, true] {
            for (policy, axes) in policies {
                let mut l = lattice(&mut rng, divisions, bases, rational);
                l.set_outside_policy(policy);
                l.set_distance_axes(axes);
                let case = format!("{divisions} {bases:?} rational={rational} {policy:?} {axes:?}");
                let stu: Vec<Vec3> = (0..48).map(|_| rng.vec(-1.0, 2.0)).collect();
                let points: Vec<Vec3> = stu.iter().map(|p| l.frame().world(*p)).collect();
                let (batch, jac) = deform_batch(&l, &points);
                for (i, x) in points.iter().enumerate() {
                    let want = literal_deform(&l, *x);
                    let one = (l.deform_point(*x).as_dvec3() - want).length();
                    let many = (batch[i].as_dvec3() - want).length();
                    check("deform_point", one, 2e-5, &case);
                    check("batch", many, 2e-5, &case);
                    worst_pos = worst_pos.max(one.max(many));
                    let s = stu[i];
                    let near_face = (0..3).any(|a| s[a].abs() < 0.02 || (s[a] - 1.0).abs() < 0.02);
                    let off = s - s.clamp(Vec3::ZERO, Vec3::ONE);
                    let d = (l.distance_axes() * off).length();
                    let near_edge_of_fade = match policy {
                        OutsidePolicy::Falloff { distance } => (d - distance).abs() < 0.02,
                        _ => false,
                    };
                    if matches!(policy, OutsidePolicy::Falloff { distance } if d > 0.0 && d < distance)
                    {
                        faded += 1;
                    }
                    if near_face || near_edge_of_fade {
                        continue;
                    }
                    let jw = literal_deform_jacobian(&l, *x, 1e-5);
                    for j in [l.jacobian(*x), jac[i]] {
                        let e = relative_error(j, jw);
                        check("jacobian", e, 2e-4, &case);
                        worst_jac = worst_jac.max(e);
                    }
                }
                if rational {
                    continue;
                }
                // One boundary control point moved: the incremental update, outside too.
                let binding = Binding::new(&l, &points).unwrap();
                let mut positions = batch.clone();
                let ijk = UVec3::new(divisions.x, divisions.y / 2, 0);
                let delta = Vec3::new(0.3, -0.2, 0.25);
                l.set_point(ijk, l.point(ijk) + delta);
                binding
                    .add_point_influence(&l, ijk, delta, &mut positions)
                    .unwrap();
                for (i, x) in points.iter().enumerate() {
                    let e = (positions[i].as_dvec3() - literal_deform(&l, *x)).length();
                    check("incremental", e, 4e-5, &case);
                }
            }
        }
    }
    // Enough points really were in the fade for the test to mean something.
    assert!(faded > 200, "{faded}");
    println!("outside policies: worst position error {worst_pos:e}, Jacobian {worst_jac:e}");
}
