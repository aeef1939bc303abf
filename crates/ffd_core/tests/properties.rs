//! Properties of the deformation that would catch real bugs: identity, affine invariance,
//! partition of unity, agreement with the literal eq. (3), exact derivatives, normals.

use ffd_core::{
    AxisBasis, Binding, DeformTargets, FfdError, Frame, Lattice, OutsidePolicy, bernstein_all,
    reference, transform_normal,
};
use glam::{Affine3A, Mat3, UVec3, Vec3, Vec4};
use proptest::prelude::*;

mod support;
use support::{literal_basis, literal_local, literal_map_stu};

fn vec3(range: f32) -> impl Strategy<Value = Vec3> {
    (-range..range, -range..range, -range..range).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn unit() -> impl Strategy<Value = Vec3> {
    (0.0f32..=1.0, 0.0f32..=1.0, 0.0f32..=1.0).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// A well-conditioned, possibly skewed, frame.
fn frame() -> impl Strategy<Value = Frame> {
    (
        vec3(5.0),
        0.5f32..4.0,
        0.5f32..4.0,
        0.5f32..4.0,
        vec3(0.3),
        vec3(0.3),
        vec3(0.3),
    )
        .prop_map(|(o, a, b, c, ds, dt, du)| {
            Frame::new(
                o,
                (Vec3::X + ds) * a,
                (Vec3::Y + dt) * b,
                (Vec3::Z + du) * c,
            )
            .unwrap()
        })
}

fn basis(divisions: u32) -> impl Strategy<Value = AxisBasis> {
    prop_oneof![
        Just(AxisBasis::Bernstein),
        (1..=divisions.min(5)).prop_map(|degree| AxisBasis::BSpline { degree }),
    ]
}

/// A lattice of any basis per axis with 1..=6 divisions.
fn lattice() -> impl Strategy<Value = Lattice> {
    (frame(), 1u32..=6, 1u32..=6, 1u32..=6)
        .prop_flat_map(|(f, l, m, n)| {
            (
                Just(f),
                Just(UVec3::new(l, m, n)),
                basis(l),
                basis(m),
                basis(n),
            )
        })
        .prop_map(|(f, d, a, b, c)| Lattice::with_bases(f, d, [a, b, c]).unwrap())
}

fn bernstein_lattice() -> impl Strategy<Value = Lattice> {
    (frame(), 1u32..=5, 1u32..=5, 1u32..=5)
        .prop_map(|(f, l, m, n)| Lattice::new(f, UVec3::new(l, m, n)).unwrap())
}

/// Moves every control point by a random displacement of up to `amount` lattice sizes.
fn displace(lattice: &mut Lattice, seed: u64, amount: f32) {
    let size = lattice.frame().size();
    let mut state = seed | 1;
    let mut next = move || {
        // xorshift: deterministic per seed, good enough to scatter points.
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    for p in lattice.points_mut() {
        *p += Vec3::new(next(), next(), next()) * amount * size;
    }
}

fn inside(lattice: &Lattice, stu: Vec3) -> Vec3 {
    lattice.frame().world(stu)
}

/// True if every point of a finite-difference stencil of radius `h` around `x` lies in
/// the B-spline cell of `x`: across a knot a degree-1 (C⁰) basis has no derivative, and
/// central differences average the two sides.
fn stencil_in_one_cell(lat: &Lattice, x: Vec3, h: f32, dirs: &[Vec3]) -> bool {
    let d = lat.divisions();
    let cells = |p: Vec3| {
        let stu = lat.local(p);
        [0, 1, 2].map(|a| lat.bases()[a].cell(d[a], stu[a]))
    };
    let c = cells(x);
    [-1.0f32, 1.0]
        .iter()
        .all(|sign| dirs.iter().all(|e| cells(x + *e * h * *sign) == c))
}

fn close(a: Vec3, b: Vec3, tol: f32) -> bool {
    (a - b).abs().max_element() <= tol
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn undeformed_lattice_is_identity(lat in lattice(), stu in unit(), far in vec3(3.0)) {
        let tol = 1e-5 * lat.frame().size();
        let x = inside(&lat, stu);
        prop_assert!(close(lat.deform_point(x), x, tol));
        prop_assert!((lat.jacobian(x) - Mat3::IDENTITY).abs().to_cols_array().iter().all(|v| *v < 1e-3));
        // Outside points too, under both policies.
        let y = inside(&lat, stu + far);
        prop_assert!(close(lat.deform_point(y), y, tol));
        let lat = lat.with_outside_policy(OutsidePolicy::Unaffected);
        prop_assert!(close(lat.deform_point(y), y, tol));
    }

    #[test]
    fn affine_map_of_control_points_maps_the_volume(
        mut lat in lattice(), stu in unit(), m in prop::array::uniform9(-2.0f32..2.0), t in vec3(3.0),
        rational in any::<bool>(), seed in any::<u64>(),
    ) {
        let a = Affine3A::from_mat3_translation(Mat3::from_cols_array(&m) + Mat3::IDENTITY * 2.5, t);
        if rational {
            let mut s = seed;
            for i in 0..lat.point_count() {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let w = 0.25 + (s >> 40) as f32 / (1u64 << 24) as f32 * 3.0;
                lat.set_weight(lat.ijk_of(i), w).unwrap();
            }
        }
        let x = inside(&lat, stu);
        let before = lat.deform_point(x);
        for p in lat.points_mut() {
            *p = a.transform_point3(*p);
        }
        let after = lat.deform_point(x);
        let scale = 1.0 + a.matrix3.to_cols_array().iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let tol = 2e-5 * scale * (lat.frame().size() + lat.frame().origin().length() + t.length());
        prop_assert!(close(after, a.transform_point3(before), tol), "{after} vs {}", a.transform_point3(before));
    }

    #[test]
    fn bases_are_a_partition_of_unity_and_non_negative(l in 1u32..=64, s in 0.0f32..=1.0, deg in 1u32..=5) {
        let mut v = [0.0f32; 65];
        bernstein_all(l, s, &mut v, None);
        prop_assert!((v[..=l as usize].iter().sum::<f32>() - 1.0).abs() < 1e-5);
        prop_assert!(v[..=l as usize].iter().all(|b| *b >= 0.0));
        if deg <= l {
            let b = AxisBasis::BSpline { degree: deg };
            let mut d = [0.0f32; 65];
            b.evaluate(l, s, &mut v, Some(&mut d));
            prop_assert!((v[..=l as usize].iter().sum::<f32>() - 1.0).abs() < 1e-5);
            prop_assert!(v[..=l as usize].iter().all(|b| *b >= 0.0));
            // The derivatives of a partition of unity sum to zero.
            prop_assert!(d[..=l as usize].iter().sum::<f32>().abs() < 1e-2 * l as f32);
            // Each value and derivative is the literal one (Cox–de Boor in f64, the
            // derivative by central differences), away from the knots (k/spans), where a
            // degree-1 derivative jumps.
            let spans = (l + 1 - deg) as f64;
            let h = 1e-7;
            let s64 = s as f64;
            let near_knot = ((s64 * spans).round() - s64 * spans).abs() < 1e-4 * spans;
            if !near_knot && s64 > 2.0 * h && s64 < 1.0 - 2.0 * h {
                let lit = literal_basis(b, l, s64);
                let (up, down) = (literal_basis(b, l, s64 + h), literal_basis(b, l, s64 - h));
                for i in 0..=l as usize {
                    prop_assert!((v[i] as f64 - lit[i]).abs() < 1e-5, "N_{i}({s}) {} vs {}", v[i], lit[i]);
                    let fd = (up[i] - down[i]) / (2.0 * h);
                    prop_assert!(
                        (d[i] as f64 - fd).abs() < 1e-4 * (1.0 + fd.abs()) * spans,
                        "N'_{i}({s}) {} vs {fd}", d[i]
                    );
                }
            }
        }
        // Bernstein derivatives against the closed form n·(B_{i−1}^{n−1} − B_i^{n−1}).
        let mut d = [0.0f32; 65];
        bernstein_all(l, s, &mut v, Some(&mut d));
        let lower = literal_basis(AxisBasis::Bernstein, l - 1, s as f64);
        for i in 0..=l as usize {
            let below = if i > 0 { lower[i - 1] } else { 0.0 };
            let here = if i < l as usize { lower[i] } else { 0.0 };
            let want = l as f64 * (below - here);
            prop_assert!((d[i] as f64 - want).abs() < 1e-4 * (1.0 + want.abs()), "B'_{i} {} vs {want}", d[i]);
        }
    }

    #[test]
    fn matches_literal_eq3(mut lat in bernstein_lattice(), stu in unit(), seed in any::<u64>()) {
        displace(&mut lat, seed, 0.5);
        let x = inside(&lat, stu);
        let tol = 2e-5 * (lat.frame().size() + lat.frame().origin().length());
        prop_assert!(close(lat.deform_point(x), reference::deform_point_eq3(&lat, x), tol));
    }

    #[test]
    fn jacobian_matches_central_differences(mut lat in lattice(), stu in unit(), seed in any::<u64>()) {
        displace(&mut lat, seed, 0.3);
        // Stay off the faces, where one-sided and central differences disagree.
        let stu = stu * 0.9 + Vec3::splat(0.05);
        let x = inside(&lat, stu);
        let h = 1e-3 * lat.frame().size();
        prop_assume!(stencil_in_one_cell(&lat, x, h, &[Vec3::X, Vec3::Y, Vec3::Z]));
        let j = lat.jacobian(x);
        let fd = Mat3::from_cols(
            (lat.deform_point(x + Vec3::X * h) - lat.deform_point(x - Vec3::X * h)) / (2.0 * h),
            (lat.deform_point(x + Vec3::Y * h) - lat.deform_point(x - Vec3::Y * h)) / (2.0 * h),
            (lat.deform_point(x + Vec3::Z * h) - lat.deform_point(x - Vec3::Z * h)) / (2.0 * h),
        );
        let scale = 1.0 + j.to_cols_array().iter().fold(0.0f32, |m, v| m.max(v.abs()));
        // B-spline knots make the third derivative jump, so allow the h² truncation there.
        let err = (j - fd).to_cols_array().iter().fold(0.0f32, |m, v| m.max(v.abs()));
        prop_assert!(err < 2e-2 * scale, "J = {j}\nFD = {fd}");
    }

    #[test]
    fn cofactor_normals_are_normals_of_the_deformed_surface(
        mut lat in lattice(), stu in unit(), seed in any::<u64>(), dir in vec3(1.0),
    ) {
        prop_assume!(dir.length() > 0.1);
        displace(&mut lat, seed, 0.15);
        let stu = stu * 0.9 + Vec3::splat(0.05);
        let x = inside(&lat, stu);
        let n = dir.normalize();
        let (a, b) = n.any_orthonormal_pair();
        let h = 1e-5 * lat.frame().size();
        prop_assume!(stencil_in_one_cell(&lat, x, h, &[a, b]));
        // The deformed surface's tangents by central differences of the literal map in
        // f64 (an f32 difference loses digits where the map squeezes a tangent).
        let stu0 = literal_local(&lat, x);
        let to_stu = lat.frame().axes().as_dmat3().inverse();
        let at = |d: Vec3| literal_map_stu(&lat, stu0 + to_stu * (d * h).as_dvec3());
        let (da, db) = (at(a) - at(-a), at(b) - at(-b));
        let fd = da.cross(db);
        prop_assume!(fd.length() > 1e-6 * (h * h) as f64);
        let j = lat.jacobian(x);
        // Near a fold (det J → 0) the normal itself is ill-conditioned.
        prop_assume!(j.determinant().abs() > 0.1);
        let n2 = transform_normal(j, n);
        prop_assert!((n2.length() - 1.0).abs() < 1e-5);
        // a×b = n, so the FD normal has the orientation cof(J) gives.
        let fd = fd.normalize();
        // Signed and within 1e-3 rad (was 2.6°: a normal a degree off passed).
        let angle = n2.as_dvec3().angle_between(fd);
        prop_assert!(angle < 1e-3, "{n2} vs {fd}: {angle} rad, det {} J {j}", j.determinant());
    }

    #[test]
    fn binding_equals_deform_point(
        mut lat in lattice(), pts in prop::collection::vec(vec3(1.5), 1..200), seed in any::<u64>(),
        unaffected in any::<bool>(),
    ) {
        displace(&mut lat, seed, 0.4);
        if unaffected {
            lat.set_outside_policy(OutsidePolicy::Unaffected);
        }
        // Points from well outside to well inside the box.
        let pts: Vec<Vec3> = pts.iter().map(|p| inside(&lat, *p * 0.5 + Vec3::splat(0.5))).collect();
        let binding = Binding::new(&lat, &pts).unwrap();
        let mut out = vec![Vec3::ZERO; pts.len()];
        let rest_n: Vec<Vec3> = pts.iter().map(|p| (*p + Vec3::ONE).normalize()).collect();
        let rest_t: Vec<Vec4> = rest_n.iter().map(|n| n.any_orthonormal_vector().extend(-1.0)).collect();
        let mut normals = vec![Vec3::ZERO; pts.len()];
        let mut tangents = vec![Vec4::ZERO; pts.len()];
        let mut dets = vec![0.0; pts.len()];
        binding.deform(&lat, DeformTargets {
            positions: &mut out,
            normals: Some((&rest_n, &mut normals)),
            tangents: Some((&rest_t, &mut tangents)),
            volume_ratios: Some(&mut dets),
            jacobians: None,
        }).unwrap();
        let mut only = vec![Vec3::ZERO; pts.len()];
        binding.deform_positions(&lat, &mut only).unwrap();
        // One cell: both sum the same power form, bit for bit. Several: the binding sums
        // the cells its points fill in power form, `deform_point` basis functions, which
        // round differently (a few ulps of the coordinates).
        let one_cell = (0..3).all(|a| lat.bases()[a].span_count(lat.divisions()[a]) == 1);
        let ulps = 1e-6 * (lat.frame().size() + lat.frame().origin().abs().max_element());
        for i in 0..pts.len() {
            let (p, j) = lat.deform_point_with_jacobian(pts[i]);
            if one_cell {
                prop_assert_eq!(out[i], p);
                prop_assert_eq!(only[i], p);
            } else {
                prop_assert!(close(out[i], p, ulps), "{} vs {p}", out[i]);
                prop_assert!(close(only[i], p, ulps), "{} vs {p}", only[i]);
            }
            let n = transform_normal(j, rest_n[i]);
            // Two implementations of the cofactor (SIMD with FMA, and glam): rounding
            // differs, and is amplified where J is nearly singular.
            prop_assert!(close(normals[i], n, 1e-4), "{} vs {n}", normals[i]);
            prop_assert!((normals[i].length() - 1.0).abs() < 1e-5);
            prop_assert!((tangents[i].truncate().length() - 1.0).abs() < 1e-5);
            prop_assert_eq!(tangents[i].w, -1.0);
            prop_assert!((dets[i] - j.determinant()).abs() <= 1e-4 * (1.0 + j.determinant().abs()));
        }
    }

    #[test]
    fn bspline_control_is_local(stu in unit(), i in 0u32..8, dx in vec3(1.0)) {
        let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
        let b = AxisBasis::CUBIC_BSPLINE;
        let mut lat = Lattice::with_bases(f, UVec3::splat(7), [b; 3]).unwrap();
        let x = f.world(stu);
        let before = lat.deform_point(x);
        let ijk = UVec3::new(i, 3, 3);
        lat.set_point(ijk, lat.point(ijk) + dx);
        let after = lat.deform_point(x);
        // Control point i influences only the cells i−3..=i of the 5 cells (knots at k/5).
        let cell = b.cell(7, stu.x) as i32;
        let in_support = (i as i32 - 3..=i as i32).contains(&cell)
            && (0..=3).contains(&(b.cell(7, stu.y) as i32))
            && (0..=3).contains(&(b.cell(7, stu.z) as i32));
        if !in_support {
            prop_assert_eq!(before, after);
        } else {
            // Inside it, the change is that point's basis product times the move (eq. 3 is
            // linear in the points), by the literal bases.
            let n = |a: usize, k: u32| literal_basis(b, 7, stu[a] as f64)[k as usize];
            let want = dx.as_dvec3() * n(0, i) * n(1, 3) * n(2, 3);
            let got = (after - before).as_dvec3();
            prop_assert!((got - want).length() < 1e-5, "{got} vs {want}");
        }
    }
}

#[test]
fn degree_twenty_matches_a_double_precision_eq3() {
    let mut lat = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::new(20, 20, 2)).unwrap();
    displace(&mut lat, 7, 0.2);
    fn b(n: u32, i: u32, t: f64) -> f64 {
        let c = (0..i).fold(1.0, |c, r| c * (n - r) as f64 / (r + 1) as f64);
        c * (1.0 - t).powi((n - i) as i32) * t.powi(i as i32)
    }
    for stu in [
        Vec3::new(0.3, 0.6, 0.5),
        Vec3::new(0.01, 0.99, 0.2),
        Vec3::splat(0.5),
    ] {
        let mut exact = [0.0f64; 3];
        for i in 0..=20 {
            for j in 0..=20 {
                for k in 0..=2 {
                    let w = b(20, i, stu.x as f64) * b(20, j, stu.y as f64) * b(2, k, stu.z as f64);
                    let p = lat.point(UVec3::new(i, j, k));
                    for c in 0..3 {
                        exact[c] += w * p[c] as f64;
                    }
                }
            }
        }
        let got = lat.deform_point(stu);
        for c in 0..3 {
            assert!(
                (got[c] as f64 - exact[c]).abs() < 1e-5,
                "{got} vs {exact:?}"
            );
        }
    }
}

#[test]
fn points_on_faces_edges_and_corners_are_inside() {
    let mut lat = Lattice::from_aabb(
        Vec3::splat(-1.3),
        Vec3::new(2.1, 0.7, 5.9),
        UVec3::new(2, 3, 1),
    )
    .unwrap()
    .with_outside_policy(OutsidePolicy::Unaffected);
    displace(&mut lat, 3, 0.5);
    let f = *lat.frame();
    for stu in [
        Vec3::ZERO,
        Vec3::ONE,
        Vec3::new(1.0, 0.5, 0.0),
        Vec3::new(0.3, 1.0, 0.7),
        Vec3::new(1.0, 1.0, 0.4),
    ] {
        let x = f.world(stu);
        let expect = reference::deform_point_eq3(&lat, x);
        assert!(close(lat.deform_point(x), expect, 1e-4), "{stu}");
    }
    // Corners interpolate their control points.
    assert!(close(
        lat.deform_point(f.world(Vec3::ONE)),
        lat.point(UVec3::new(2, 3, 1)),
        1e-5
    ));
}

#[test]
fn unaffected_points_outside_stay_bit_for_bit() {
    let mut lat = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::splat(2))
        .unwrap()
        .with_outside_policy(OutsidePolicy::Unaffected);
    displace(&mut lat, 11, 0.3);
    let p = Vec3::new(1.5, 0.5, 0.5);
    assert_eq!(lat.deform_point(p), p);
    assert_eq!(lat.jacobian(p), Mat3::IDENTITY);
}

#[test]
fn follow_boundary_is_continuous_across_the_face() {
    let mut lat = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::splat(3)).unwrap();
    lat.set_point(
        UVec3::new(3, 1, 1),
        lat.point(UVec3::new(3, 1, 1)) + Vec3::new(0.5, 0.2, 0.0),
    );
    let x = Vec3::new(1.0, 0.4, 0.4);
    let (a, b) = (
        lat.deform_point(x - Vec3::X * 1e-4),
        lat.deform_point(x + Vec3::X * 1e-4),
    );
    assert!((a - b).length() < 1e-3);
    // Far outside, the point keeps its offset from the face: it moves like the face.
    let far = Vec3::new(3.0, 0.4, 0.4);
    let d_face = lat.deform_point(x) - x;
    // On the face s = 1 only i = 3 counts: B₃³(1)·B₁³(0.4)² = 0.432² of the move.
    let want = Vec3::new(0.5, 0.2, 0.0) * 0.432 * 0.432;
    assert!(close(d_face, want, 1e-6), "{d_face} vs {want}");
    assert!(close(lat.deform_point(far) - far, d_face, 1e-5));
}

#[test]
fn equal_weights_give_the_non_rational_result_exactly() {
    let mut lat = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::new(2, 3, 2)).unwrap();
    displace(&mut lat, 5, 0.3);
    let plain = lat.clone();
    for i in 0..lat.point_count() {
        lat.set_weight(lat.ijk_of(i), 1.0).unwrap();
    }
    let x = Vec3::new(0.3, 0.6, 0.2);
    assert_eq!(lat.deform_point(x), plain.deform_point(x));
    assert_eq!(lat.jacobian(x), plain.jacobian(x));
    // …and that shared result is the rational formula's, Σ w·B·P / Σ w·B in f64.
    let want = literal_map_stu(&lat, literal_local(&lat, x));
    assert!(lat.deform_point(x).as_dvec3().distance(want) < 1e-6);
    // A heavier weight pulls towards its point, even at rest: at the centre of a 2×2×2
    // unit lattice, B = ¼, ½, ¼ per axis, so corner (2,2,2) has (¼)³ = 1/64 and weight 4:
    // X = (½ + 3/64) / (1 + 3/64) = 35/67 on every axis.
    let mut heavy = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::splat(2)).unwrap();
    heavy.set_weight(UVec3::splat(2), 4.0).unwrap();
    let moved = heavy.deform_point(Vec3::splat(0.5));
    assert!(close(moved, Vec3::splat(35.0 / 67.0), 1e-6), "{moved}");
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let lat = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::splat(2)).unwrap();
    assert!(matches!(
        Binding::new(&lat, &[Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0)]),
        Err(FfdError::NonFinite { index: 1, .. })
    ));
    let b = Binding::new(&lat, &[Vec3::ZERO; 3]).unwrap();
    let mut short = vec![Vec3::ZERO; 2];
    assert!(matches!(
        b.deform_positions(&lat, &mut short),
        Err(FfdError::LengthMismatch {
            expected: 3,
            actual: 2,
            ..
        })
    ));
    let other = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::splat(3)).unwrap();
    let mut out = vec![Vec3::ZERO; 3];
    assert_eq!(
        b.deform_positions(&other, &mut out),
        Err(FfdError::LatticeMismatch)
    );
    let mut nan = lat.clone();
    nan.set_point(UVec3::ZERO, Vec3::NAN);
    assert!(matches!(
        b.deform_positions(&nan, &mut out),
        Err(FfdError::NonFinite { .. })
    ));
    assert!(matches!(
        Lattice::from_aabb(Vec3::ZERO, Vec3::new(1.0, 0.0, 1.0), UVec3::ONE),
        Err(FfdError::DegenerateFrame { .. })
    ));
    assert!(matches!(
        Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::new(1, 1000, 1)),
        Err(FfdError::InvalidDivisions { .. })
    ));
}

#[test]
fn large_batches_match_small_ones() {
    // Above the parallel threshold, the result must not depend on the task split.
    let mut lat = Lattice::with_bases(
        Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap(),
        UVec3::new(4, 5, 6),
        [
            AxisBasis::CUBIC_BSPLINE,
            AxisBasis::Bernstein,
            AxisBasis::BSpline { degree: 2 },
        ],
    )
    .unwrap();
    displace(&mut lat, 9, 0.2);
    // Some points outside the box too.
    let pts: Vec<Vec3> = support::cloud(100_000)
        .into_iter()
        .map(|p| p * 1.2 - Vec3::splat(0.1))
        .collect();
    let b = Binding::new(&lat, &pts).unwrap();
    let mut out = vec![Vec3::ZERO; pts.len()];
    b.deform_positions(&lat, &mut out).unwrap();
    let mut serial = vec![Vec3::ZERO; pts.len()];
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    one_thread.install(|| b.deform_positions(&lat, &mut serial).unwrap());
    assert_eq!(out, serial);
    // Cells this full are summed in power form, a single point by its basis functions:
    // the same map, rounded differently.
    for i in (0..pts.len()).step_by(97) {
        let d = out[i].distance(lat.deform_point(pts[i]));
        assert!(d < 1e-6, "{i}: {d}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(100))]

    #[test]
    fn adding_one_points_influence_equals_a_full_re_deform(
        mut lat in lattice(), pts in prop::collection::vec(vec3(1.5), 1..300), seed in any::<u64>(),
        pick in any::<prop::sample::Index>(), delta in vec3(1.0), unaffected in any::<bool>(),
    ) {
        displace(&mut lat, seed, 0.3);
        if unaffected {
            lat.set_outside_policy(OutsidePolicy::Unaffected);
        }
        let pts: Vec<Vec3> = pts.iter().map(|p| inside(&lat, *p * 0.5 + Vec3::splat(0.5))).collect();
        let binding = Binding::new(&lat, &pts).unwrap();
        let mut incremental = vec![Vec3::ZERO; pts.len()];
        binding.deform_positions(&lat, &mut incremental).unwrap();
        let ijk = lat.ijk_of(pick.index(lat.point_count()));
        lat.set_point(ijk, lat.point(ijk) + delta);
        binding.add_point_influence(&lat, ijk, delta, &mut incremental).unwrap();
        let mut full = vec![Vec3::ZERO; pts.len()];
        binding.deform_positions(&lat, &mut full).unwrap();
        let tol = 1e-5 * (1.0 + lat.frame().size() + lat.frame().origin().length());
        for (a, b) in incremental.iter().zip(&full) {
            prop_assert!(close(*a, *b, tol), "{a} vs {b}");
        }
    }
}

#[test]
fn incremental_updates_refuse_rational_lattices() {
    let mut lat = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::splat(2)).unwrap();
    lat.set_weight(UVec3::ONE, 2.0).unwrap();
    let b = Binding::new(&lat, &[Vec3::splat(0.5)]).unwrap();
    let mut out = vec![Vec3::ZERO];
    assert_eq!(
        b.add_point_influence(&lat, UVec3::ONE, Vec3::X, &mut out),
        Err(FfdError::RationalLattice)
    );
}

#[test]
fn incremental_updates_check_the_index() {
    let lat = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::splat(2)).unwrap();
    let b = Binding::new(&lat, &[Vec3::splat(0.5)]).unwrap();
    let mut out = vec![Vec3::ZERO];
    assert_eq!(
        b.add_point_influence(&lat, UVec3::new(3, 0, 0), Vec3::X, &mut out),
        Err(FfdError::IndexOutOfRange { ijk: [3, 0, 0] })
    );
}
