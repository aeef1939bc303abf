//! Every number docs/theory.md quotes, computed here from ffd_core and checked **at its
//! place**: the guide writes `<!--#name-->` right before each number, and
//! `every_marked_number_is_the_codes` compares the text after each marker with the value
//! computed under that name. A marker without a computation, or a computation without a
//! marker, fails too. The worked examples are the figures' (`tools/figures/src/scenes.rs`).

use std::collections::BTreeMap;

use bevy::math::{UVec3, Vec3};
use bevy_ffd_examples::demo::startup;
use ffd_core::{AxisBasis, Frame, Lattice, bernstein};
use ffd_figures::{curves, scenes};

const GUIDE: &str = include_str!("../docs/theory.md");

/// How far (s, s, s) rises when the corner of a unit cube lattice is lifted by 1.
fn corner_lift(divisions: u32, basis: AxisBasis, s: f32) -> f32 {
    let mut l = scenes::cube(divisions, basis);
    let corner = UVec3::splat(divisions);
    l.set_point(corner, l.point(corner) + Vec3::Z);
    (l.deform_point(Vec3::splat(s)) - Vec3::splat(s)).z
}

/// The peak of the middle basis function of degree n, B_{⌊n/2⌋}(⌊n/2⌋/n): the most a
/// middle control point ever weighs along one axis.
fn bernstein_peak(n: u32) -> f32 {
    let i = n / 2;
    bernstein(n, i, i as f32 / n as f32)
}

/// The full circle's speed |C'(t)| at its doubled knot t = ¼, from the left and from the
/// right (one-sided differences of the literal curve in f64): the same vector from both
/// sides, although the knot only guarantees C⁰ of the homogeneous curve.
fn circle_speed_at_a_doubled_knot() -> f64 {
    let h = 1e-7;
    let (x0, y0) = full_circle_at(0.25);
    let (xl, yl) = full_circle_at(0.25 - h);
    let (xr, yr) = full_circle_at(0.25 + h);
    let left = ((x0 - xl) / h, (y0 - yl) / h);
    let right = ((xr - x0) / h, (yr - y0) / h);
    assert!(
        (left.0 - right.0).abs() < 1e-5 && (left.1 - right.1).abs() < 1e-5,
        "left {left:?}, right {right:?}"
    );
    let speed = left.0.hypot(left.1);
    assert!(
        (speed - 4.0 * std::f64::consts::SQRT_2).abs() < 1e-5,
        "{speed}"
    );
    speed
}

/// The guide's quadratic NURBS full circle (nine points, weights 1 and √2/2, knots
/// {0,0,0,¼,¼,½,½,¾,¾,1,1,1}) at `t`, by the literal Cox–de Boor recursion in f64.
fn full_circle_at(t: f64) -> (f64, f64) {
    use ffd_core::reference::literal::cox_de_boor;
    let knots = [
        0.0, 0.0, 0.0, 0.25, 0.25, 0.5, 0.5, 0.75, 0.75, 1.0, 1.0, 1.0,
    ];
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let points = [
        (1.0, 0.0),
        (1.0, 1.0),
        (0.0, 1.0),
        (-1.0, 1.0),
        (-1.0, 0.0),
        (-1.0, -1.0),
        (0.0, -1.0),
        (1.0, -1.0),
        (1.0, 0.0),
    ];
    let weights = [1.0, h, 1.0, h, 1.0, h, 1.0, h, 1.0];
    let (mut x, mut y, mut w) = (0.0, 0.0, 0.0);
    for (i, ((px, py), wi)) in points.iter().zip(weights).enumerate() {
        let b = wi * cox_de_boor(&knots, i, 2, t);
        (x, y, w) = (x + b * px, y + b * py, w + b);
    }
    (x / w, y / w)
}

/// The full circle's largest |radius − 1| over 1001 parameters, after checking it passes
/// through its four quarter points.
fn full_circle_error() -> f64 {
    let at = full_circle_at;
    for (t, want) in [
        (0.25, (0.0, 1.0)),
        (0.5, (-1.0, 0.0)),
        (0.75, (0.0, -1.0)),
        (1.0, (1.0, 0.0)),
    ] {
        let (x, y) = at(t);
        assert!(
            (x - want.0).abs() < 1e-15 && (y - want.1).abs() < 1e-15,
            "t = {t}: ({x}, {y})"
        );
    }
    (0..=1000)
        .map(|n| {
            let (x, y) = at(n as f64 / 1000.0);
            ((x * x + y * y).sqrt() - 1.0).abs()
        })
        .fold(0.0, f64::max)
}

/// §12: the unit cube with l = m = n = 1, P111 moved by (0.2, 0.4, 0): the weight of P111
/// at (0.5, 0.25, 0.75) (its displacement over Δ) and where that vertex goes.
fn worked_trilinear() -> (f32, Vec3) {
    let mut l = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::ONE).unwrap();
    let x = Vec3::new(0.5, 0.25, 0.75);
    let delta = Vec3::new(0.2, 0.4, 0.0);
    l.set_point(UVec3::ONE, l.point(UVec3::ONE) + delta);
    let moved = l.deform_point(x);
    assert_eq!(moved.z, 0.75, "Δ has no z");
    ((moved - x).x / delta.x, moved)
}

/// §12: the B-spline example: the unit cube, a quadratic clamped B-spline with 4 points
/// along s (knots {0,0,0,½,1,1,1}), linear along t and u; the three basis functions
/// non-zero at s = 0.3, and where (0.3, 0.5, 0.75) goes when P211 moves by (0, 0, 0.4).
fn worked_bspline() -> ([f32; 3], Vec3) {
    let basis = AxisBasis::BSpline { degree: 2 };
    let mut n = [0.0; 4];
    basis.evaluate(3, 0.3, &mut n, None);
    assert_eq!(n[3], 0.0, "N3 vanishes on the first span");
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    let mut l = Lattice::with_bases(
        f,
        UVec3::new(3, 1, 1),
        [basis, AxisBasis::Bernstein, AxisBasis::Bernstein],
    )
    .unwrap();
    let p = UVec3::new(2, 1, 1);
    l.set_point(p, l.point(p) + Vec3::new(0.0, 0.0, 0.4));
    (
        [n[0], n[1], n[2]],
        l.deform_point(Vec3::new(0.3, 0.5, 0.75)),
    )
}

fn angle_deg(a: Vec3, b: Vec3) -> f32 {
    a.angle_between(b).to_degrees()
}

/// Max |ΔP| between two lattices of the same layout.
fn max_move(a: &Lattice, b: &Lattice) -> f32 {
    a.points()
        .iter()
        .zip(b.points())
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f32::max)
}

/// The demo's `bend` preset on a lattice around the ball (as the demo fits it, with the
/// demo's own preset and, for `--basis nurbs`, the demo's weight on the top layer): the
/// largest distance between a control point and the image of its rest position, i.e. how
/// far the deformed object lags behind its control net.
fn bend_gap(divisions: u32, basis: AxisBasis, top_weight: Option<f32>) -> f32 {
    let l = demo_bend(divisions, basis, top_weight);
    (0..l.point_count())
        .map(|i| l.deform_point(l.rest_points()[i]).distance(l.points()[i]))
        .fold(0.0, f32::max)
}

/// The demo's bend, from the demo's own code (`Preset::Bend`).
fn demo_bend(divisions: u32, basis: AxisBasis, top_weight: Option<f32>) -> Lattice {
    let f = Frame::from_aabb_padded(Vec3::splat(-1.0), Vec3::splat(1.0), 0.08).unwrap();
    let mut l = Lattice::with_bases(f, UVec3::splat(divisions), [basis; 3]).unwrap();
    let targets = bevy_ffd_examples::demo::presets::Preset::Bend.targets(&l);
    l.points_mut().copy_from_slice(&targets);
    if let Some(w) = top_weight {
        for a in 0..l.point_count() {
            let ijk = l.ijk_of(a);
            if ijk.y == divisions {
                l.set_weight(ijk, w).unwrap();
            }
        }
    }
    l
}

/// Every quoted number, by marker name, formatted as the guide prints it.
fn numbers() -> BTreeMap<&'static str, String> {
    let mut n = BTreeMap::new();
    let mut put = |name: &'static str, text: String| {
        assert!(n.insert(name, text).is_none(), "{name} twice");
    };
    // §6: one control point's weight is its influence field.
    put(
        "lift_centre",
        format!("{:.6}", corner_lift(3, AxisBasis::Bernstein, 0.5)),
    );
    put(
        "lift_near",
        format!("{:.4}", corner_lift(3, AxisBasis::Bernstein, 0.9)),
    );
    // §1: peak influence per axis.
    put("peak_3", format!("{:.2}", bernstein_peak(3)));
    put("peak_20", format!("{:.2}", bernstein_peak(20)));
    // §7: locality at equal divisions (l = m = n = 7).
    put(
        "lift7_bern_centre",
        format!("{:.1e}", corner_lift(7, AxisBasis::Bernstein, 0.5)),
    );
    put(
        "lift7_bern_near",
        format!("{:.3}", corner_lift(7, AxisBasis::Bernstein, 0.9)),
    );
    put(
        "lift7_spline_centre",
        format!("{}", corner_lift(7, AxisBasis::CUBIC_BSPLINE, 0.5)),
    );
    put(
        "lift7_spline_near",
        format!("{:.4}", corner_lift(7, AxisBasis::CUBIC_BSPLINE, 0.9)),
    );
    let far = Vec3::new(0.65, 0.65, 0.5);
    let local = |b| {
        let l = scenes::local_lattice(b);
        (l.deform_point(far) - far).length()
    };
    put(
        "local_bern_far",
        format!("{:.1e}", local(AxisBasis::Bernstein)),
    );
    put(
        "local_spline_far",
        format!("{}", local(AxisBasis::CUBIC_BSPLINE)),
    );
    // §7: weights.
    let x = Vec3::splat(0.5);
    let shift = |bases, w, pulled| scenes::slice_lattice(bases, w, pulled).deform_point(x) - x;
    // The heavy point's two copies (k = 0, 1) weigh the same at u = ½: their midpoint.
    let at_rest = scenes::slice_lattice(scenes::BERNSTEIN, None, false);
    let heavy_rest =
        (at_rest.rest_point(scenes::PULLED) + at_rest.rest_point(scenes::PULLED + UVec3::Z)) / 2.0;
    let w_rest = shift(scenes::BERNSTEIN, Some(scenes::SLICE_WEIGHT), false);
    put("weight_rest_shift", format!("{:.3}", w_rest.length()));
    put(
        "weight_rest_angle",
        format!("{:.1}", angle_deg(w_rest, heavy_rest - x)),
    );
    put(
        "shift_w1",
        format!("{:.4}", shift(scenes::BERNSTEIN, None, true).length()),
    );
    let w4 = shift(scenes::BERNSTEIN, Some(scenes::SLICE_WEIGHT), true);
    put("shift_w4", format!("{:.4}", w4.length()));
    put(
        "shift_w4_angle",
        format!("{:.1}", angle_deg(w4, scenes::PULL)),
    );
    put(
        "spline_weight_rest_shift",
        format!(
            "{:.3}",
            shift(scenes::QUADRATIC, Some(scenes::SLICE_WEIGHT), false).length()
        ),
    );
    // §7: the demo's bend: how far the deformed rest grid stays from its control net.
    put(
        "bend_gap_bernstein",
        format!(
            "{:.3}",
            bend_gap(startup::BERNSTEIN_DIVISIONS, AxisBasis::Bernstein, None)
        ),
    );
    put(
        "bend_gap_bspline",
        format!(
            "{:.3}",
            bend_gap(startup::BSPLINE_DIVISIONS, AxisBasis::CUBIC_BSPLINE, None)
        ),
    );
    // The same count of points (6 × 6 × 6) with Bernstein: one thing changed at a time.
    put(
        "bend_gap_bernstein6",
        format!(
            "{:.3}",
            bend_gap(startup::BSPLINE_DIVISIONS, AxisBasis::Bernstein, None)
        ),
    );
    put(
        "bend_gap_nurbs",
        format!(
            "{:.3}",
            bend_gap(
                startup::BERNSTEIN_DIVISIONS,
                AxisBasis::Bernstein,
                Some(startup::NURBS_TOP_WEIGHT)
            )
        ),
    );
    // §2: the de Casteljau figure's point C(0.4).
    let c = casteljau_point();
    put("casteljau_x", format!("{:.4}", c.x));
    put("casteljau_y", format!("{:.4}", c.y));
    // The scene inputs the prose quotes, from the code that uses them.
    put("pull_x", format!("{}", scenes::PULL.x));
    put("pull_y", format!("{}", scenes::PULL.y));
    put("local_pull_x", format!("{}", scenes::LOCAL_PULL.x));
    put("local_pull_y", format!("{}", scenes::LOCAL_PULL.y));
    put("slice_weight", format!("{}", scenes::SLICE_WEIGHT));
    put("nurbs_top_weight", format!("{}", startup::NURBS_TOP_WEIGHT));
    put(
        "bend_bern_points",
        format!("{}", startup::BERNSTEIN_DIVISIONS + 1),
    );
    put(
        "bend_spline_points",
        format!("{}", startup::BSPLINE_DIVISIONS + 1),
    );
    put("sphere_rings", format!("{}", scenes::SPHERE_RINGS));
    put("sphere_segments", format!("{}", scenes::SPHERE_SEGMENTS));
    put("bulge_factor", format!("{}", scenes::BULGE_FACTOR));
    put(
        "regularisation",
        format!("{:e}", ffd_core::direct::REGULARISATION),
    );
    put("max_degree", format!("{}", ffd_core::MAX_BSPLINE_DEGREE));
    // The degree lists the guide cites, read from the test that runs them.
    let tested = |pattern: &str| -> String {
        let src = include_str!("../crates/ffd_core/tests/reference.rs");
        let at = src
            .find(pattern)
            .unwrap_or_else(|| panic!("no `{pattern}` in the test"));
        src[at + pattern.len()..]
            .chars()
            .take_while(char::is_ascii_digit)
            .collect()
    };
    put("tested_bernstein_degrees", tested("for n in 1..="));
    put("tested_bspline_degrees", tested("for p in 1..="));
    // §12: the trilinear example worked by hand.
    let (weight, moved) = worked_trilinear();
    put("worked_weight", format!("{weight:.5}"));
    put("worked_x", format!("{:.5}", moved.x));
    put("worked_y", format!("{:.5}", moved.y));
    // §8: how far a cubic B-spline axis on 6 points moves at rest if its rest points
    // stay at i/l: max |Σ (i/l) N_i(s) − s| over s (the demo's B-spline lattice).
    let jump = {
        let (basis, l) = (AxisBasis::CUBIC_BSPLINE, startup::BSPLINE_DIVISIONS);
        let mut n = vec![0.0; l as usize + 1];
        (0..=2000)
            .map(|k| {
                let s = k as f32 / 2000.0;
                basis.evaluate(l, s, &mut n, None);
                let at: f32 = n
                    .iter()
                    .enumerate()
                    .map(|(i, b)| i as f32 / l as f32 * b)
                    .sum();
                (at - s).abs()
            })
            .fold(0.0, f32::max)
    };
    put("greville_jump", format!("{jump:.3}"));
    // §12: the quadratic B-spline example worked by hand.
    let ([n0, n1, n2], moved) = worked_bspline();
    put("bspline_n0", format!("{n0:.2}"));
    put("bspline_n1", format!("{n1:.2}"));
    put("bspline_n2", format!("{n2:.2}"));
    put("bspline_worked_z", format!("{:.4}", moved.z));
    // §4: the nine-point full circle on doubled interior knots.
    put("full_circle_error", format!("{:.0e}", full_circle_error()));
    put(
        "circle_speed_quarter",
        format!("{:.3}", circle_speed_at_a_doubled_knot()),
    );
    // §9: det J over the slice.
    let l = scenes::slice_lattice(scenes::BERNSTEIN, None, true);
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
    put("det_lo", format!("{lo:.2}"));
    put("det_hi", format!("{hi:.2}"));
    // §10: direct manipulation.
    let rest = scenes::slice_lattice(scenes::BERNSTEIN, None, false);
    let mut r = vec![0.0f64; rest.point_count()];
    rest.influence(scenes::GRAB, &mut r).unwrap();
    let sum_r2: f64 = r.iter().map(|v| v * v).sum();
    let r_max = r.iter().cloned().fold(0.0, f64::max);
    let delta = scenes::GRAB_TARGET.distance(scenes::GRAB);
    put("grab_delta", format!("{delta:.4}"));
    put("grab_sum_r2", format!("{sum_r2:.4}"));
    put("grab_r_max", format!("{r_max:.4}"));
    put(
        "grab_max_move",
        format!("{:.5}", max_move(&rest, &scenes::dragged(false))),
    );
    put(
        "grab_pinned_max_move",
        format!("{:.5}", max_move(&rest, &scenes::dragged(true))),
    );
    // §9: the det(J) heat map's colour scale, from the data.
    let (lo, hi) = scenes::det_range(&scenes::slice_lattice(scenes::BERNSTEIN, None, true));
    put("det_slice_min", format!("{lo:.2}"));
    put("det_slice_max", format!("{hi:.2}"));
    // The same drag with the left column pinned instead (pins far from the handle).
    let mut left_pinned = rest.clone();
    let left_column: Vec<UVec3> = (0..4)
        .flat_map(|j| (0..2).map(move |k| UVec3::new(0, j, k)))
        .collect();
    left_pinned
        .drag_points(&[(scenes::GRAB, scenes::GRAB_TARGET)], &left_column)
        .unwrap();
    put(
        "grab_left_pinned_max_move",
        format!("{:.5}", max_move(&rest, &left_pinned)),
    );
    // §11: volume.
    let (p, t) = scenes::sphere(scenes::SPHERE_RINGS, scenes::SPHERE_SEGMENTS);
    let v0 = ffd_core::mesh_volume(&p, &t);
    put("sphere_volume", format!("{v0:.4}"));
    let mut bulged = scenes::sphere_lattice(scenes::BULGE_FACTOR - 1.0);
    put(
        "bulge_volume",
        format!(
            "{:.2}",
            scenes::deformed_volume(&bulged, &p, &t) / v0 * 100.0
        ),
    );
    let before = bulged.clone();
    bulged
        .preserve_volume(&p, &t, v0, &scenes::bulged())
        .unwrap();
    put(
        "kept_volume",
        format!(
            "{:.4}",
            scenes::deformed_volume(&bulged, &p, &t) / v0 * 100.0
        ),
    );
    put(
        "kept_max_move",
        format!("{:.4}", max_move(&before, &bulged)),
    );
    n
}

/// The de Casteljau figure's C(0.4), checked against the Bernstein sum Σ Bᵢ³(t) Pᵢ.
fn casteljau_point() -> bevy::math::Vec2 {
    let t = curves::CASTELJAU_T;
    let levels = curves::casteljau(&curves::BEZIER_POLYGON, t);
    let point = levels[levels.len() - 1][0];
    let sum: bevy::math::Vec2 = (0..4)
        .map(|i| curves::BEZIER_POLYGON[i] * bernstein(3, i as u32, t))
        .sum();
    assert!(point.distance(sum) < 1e-6, "{point} vs {sum}");
    assert_eq!(
        levels.iter().map(Vec::len).collect::<Vec<_>>(),
        [4, 3, 2, 1]
    );
    point
}

/// The markers in the guide with the text that follows each (up to a space or a
/// character that cannot be part of a number).
fn marked() -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut rest = GUIDE;
    while let Some(at) = rest.find("<!--#") {
        rest = &rest[at + 5..];
        let end = rest.find("-->").expect("unclosed marker");
        let name = rest[..end].to_string();
        rest = &rest[end + 3..];
        let value: String = rest
            .chars()
            .take_while(|c| c.is_ascii_digit() || matches!(c, '.' | '-' | 'e'))
            .collect();
        out.push((name, value.trim_end_matches('.').to_string()));
    }
    out
}

#[test]
fn every_marked_number_is_the_codes() {
    let numbers = numbers();
    let marked = marked();
    for (name, text) in &marked {
        let want = numbers
            .get(name.as_str())
            .unwrap_or_else(|| panic!("docs/theory.md marks {name}, which nothing computes"));
        assert_eq!(
            text, want,
            "docs/theory.md quotes {name} as {text}; the code gives {want}"
        );
    }
    for name in numbers.keys() {
        assert!(
            marked.iter().any(|(m, _)| m == name),
            "{name} = {} is computed but not quoted (marked) in docs/theory.md",
            numbers[name]
        );
    }
}

/// Prints the numbers, for writing the guide: `cargo test --test theory -- --nocapture`.
#[test]
fn print_numbers() {
    for (k, v) in numbers() {
        println!("{k} = {v}");
    }
}

/// §6: the undeformed lattice is the identity to the bit (the plugin computes
/// X + Σ w (P − P_rest)), with equal weights; unequal weights move space by themselves.
#[test]
fn rest_is_the_identity_only_with_equal_weights() {
    let l = scenes::slice_lattice(scenes::BERNSTEIN, None, false);
    for x in [Vec3::new(0.3, 0.7, 0.2), Vec3::splat(0.5), Vec3::ONE] {
        assert_eq!(l.deform_point(x), x);
    }
    let w = scenes::slice_lattice(scenes::BERNSTEIN, Some(scenes::SLICE_WEIGHT), false);
    assert!(w.deform_point(Vec3::splat(0.5)).distance(Vec3::splat(0.5)) > 0.05);
}

/// §7: with B-splines the pulled point of the locality example moves nothing far away,
/// exactly.
#[test]
fn cubic_bspline_support_is_local() {
    let l = scenes::local_lattice(AxisBasis::CUBIC_BSPLINE);
    for x in [
        Vec3::new(0.8, 0.8, 0.5),
        Vec3::new(0.9, 0.1, 0.3),
        Vec3::new(0.1, 0.9, 0.9),
    ] {
        assert_eq!(l.deform_point(x), x);
    }
}

/// §4: weights 1, cos(θ/2), 1 on a quadratic make an exact circular arc of angle θ.
#[test]
fn a_rational_quadratic_is_a_circular_arc() {
    // P0 = (1, 0), P2 at angle θ, P1 where the end tangents meet; weights 1, cos θ/2, 1.
    let arc = |theta: f32| {
        let half = theta / 2.0;
        let points = [
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, half.tan(), 0.0),
            Vec3::new(theta.cos(), theta.sin(), 0.0),
        ];
        (points, half.cos())
    };
    // The guide's quarter circle is this construction at θ = π/2: P1 = (1, 1), weight √2/2.
    let (quarter, w) = arc(std::f32::consts::FRAC_PI_2);
    assert!(
        quarter[1].abs_diff_eq(Vec3::new(1.0, 1.0, 0.0), 1e-6),
        "{}",
        quarter[1]
    );
    assert!(
        quarter[2].abs_diff_eq(Vec3::new(0.0, 1.0, 0.0), 1e-6),
        "{}",
        quarter[2]
    );
    assert!((w - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-7);
    for theta in [std::f32::consts::FRAC_PI_2, 1.0, 2.0] {
        let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
        let mut l = Lattice::new(f, UVec3::new(2, 1, 1)).unwrap();
        let (arc, middle_weight) = arc(theta);
        for i in 0..3 {
            for j in 0..2 {
                for k in 0..2 {
                    let ijk = UVec3::new(i, j, k);
                    l.set_point(ijk, arc[i as usize] + Vec3::new(0.0, 0.0, k as f32));
                    let w = if i == 1 { middle_weight } else { 1.0 };
                    l.set_weight(ijk, w).unwrap();
                }
            }
        }
        for n in 0..=20 {
            let p = l.deform_point(Vec3::new(n as f32 / 20.0, 0.5, 0.5));
            let r = (p.x * p.x + p.y * p.y).sqrt();
            assert!(
                (r - 1.0).abs() < 1e-6,
                "θ = {theta}: radius {r} at s = {}",
                n as f32 / 20.0
            );
        }
    }
}

/// §10: one handle's least-norm solution is ΔP_a = ρ_a Δ / Σ ρ², and the grabbed point
/// lands on its target.
#[test]
fn one_handle_moves_points_by_their_weight_over_the_sum_of_squares() {
    let rest = scenes::slice_lattice(scenes::BERNSTEIN, None, false);
    let dragged = scenes::dragged(false);
    let mut r = vec![0.0f64; rest.point_count()];
    rest.influence(scenes::GRAB, &mut r).unwrap();
    let sum_r2: f64 = r.iter().map(|v| v * v).sum();
    // The guide: the points of largest weight are P31 and P32 (both k), the nearest ones
    // P21 and P22, so the points that move most are not the nearest.
    let i_j = |a: usize| {
        let ijk = rest.ijk_of(a);
        (ijk.x, ijk.y)
    };
    let top = r.iter().cloned().fold(0.0, f64::max);
    let mut heaviest: Vec<(u32, u32)> = (0..r.len())
        .filter(|a| r[*a] > top - 1e-12)
        .map(i_j)
        .collect();
    heaviest.sort();
    heaviest.dedup();
    assert_eq!(heaviest, [(3, 1), (3, 2)]);
    let near = rest
        .rest_points()
        .iter()
        .map(|p| p.distance(scenes::GRAB))
        .fold(f32::MAX, f32::min);
    let mut nearest: Vec<(u32, u32)> = (0..r.len())
        .filter(|a| rest.rest_points()[*a].distance(scenes::GRAB) < near + 1e-6)
        .map(i_j)
        .collect();
    nearest.sort();
    nearest.dedup();
    assert_eq!(nearest, [(2, 1), (2, 2)]);
    let delta = (scenes::GRAB_TARGET - scenes::GRAB).as_dvec3();
    for (a, ra) in r.iter().enumerate() {
        let want = delta * (ra / sum_r2);
        let got = (dragged.points()[a] - rest.points()[a]).as_dvec3();
        assert!((got - want).length() < 1e-5, "point {a}: {got} vs {want}");
    }
    assert!(
        dragged
            .deform_point(scenes::GRAB)
            .distance(scenes::GRAB_TARGET)
            < 1e-5
    );
    let pinned = scenes::dragged(true);
    assert!(
        pinned
            .deform_point(scenes::GRAB)
            .distance(scenes::GRAB_TARGET)
            < 1e-5
    );
    for ijk in scenes::pinned_near() {
        assert_eq!(pinned.point(ijk), rest.point(ijk));
    }
}

/// The conics figure's three curves are the conics their middle weights say: the implicit
/// conic ax² + bxy + cy² + dx + ey + f = 0 through five points of each (its coefficients
/// the signed 5 × 5 minors of the points' monomials, in f64) has a discriminant b² − 4ac
/// below 0 for w < 1 (ellipse), 0 for w = 1 (parabola), above 0 for w > 1 (hyperbola); a
/// sixth point lies on it.
#[test]
fn the_conic_figures_weights_give_an_ellipse_a_parabola_and_a_hyperbola() {
    fn det(mut m: Vec<Vec<f64>>) -> f64 {
        let n = m.len();
        let mut d = 1.0;
        for c in 0..n {
            let p = (c..n)
                .max_by(|a, b| m[*a][c].abs().total_cmp(&m[*b][c].abs()))
                .unwrap();
            if m[p][c] == 0.0 {
                return 0.0;
            }
            if p != c {
                m.swap(p, c);
                d = -d;
            }
            d *= m[c][c];
            for r in c + 1..n {
                let f = m[r][c] / m[c][c];
                for k in c..n {
                    m[r][k] -= f * m[c][k];
                }
            }
        }
        d
    }
    let monomials = |x: f64, y: f64| [x * x, x * y, y * y, x, y, 1.0];
    for w in scenes::CONIC_WEIGHTS {
        let pts: Vec<[f64; 6]> = [0.1, 0.3, 0.5, 0.7, 0.9]
            .iter()
            .map(|t| {
                let q = scenes::conic_point(scenes::CONIC_POLYGON, w, *t).as_dvec2();
                monomials(q.x, q.y)
            })
            .collect();
        // Coefficient j: (−1)^j times the minor without column j.
        let coef: Vec<f64> = (0..6)
            .map(|j| {
                let minor: Vec<Vec<f64>> = pts
                    .iter()
                    .map(|r| (0..6).filter(|k| *k != j).map(|k| r[k]).collect())
                    .collect();
                if j % 2 == 0 { det(minor) } else { -det(minor) }
            })
            .collect();
        let scale = coef.iter().fold(0.0f64, |a, c| a.max(c.abs()));
        let [a, b, c] = [coef[0], coef[1], coef[2]].map(|v| v / scale);
        let disc = b * b - 4.0 * a * c;
        let on = scenes::conic_point(scenes::CONIC_POLYGON, w, 0.42).as_dvec2();
        let residual: f64 = monomials(on.x, on.y)
            .iter()
            .zip(&coef)
            .map(|(m, k)| m * k / scale)
            .sum();
        assert!(
            residual.abs() < 1e-5,
            "w = {w}: a sixth point is off by {residual}"
        );
        match w {
            w if w < 1.0 => assert!(disc < -1e-3, "w = {w}: {disc}"),
            w if w == 1.0 => assert!(disc.abs() < 1e-5, "w = {w}: {disc}"),
            _ => assert!(disc > 1e-3, "w = {w}: {disc}"),
        }
    }
}

/// §7's side views draw the bend the figures crate writes out: it is the demo's own
/// preset, point for point, and the demo's NURBS weight on the same layer.
#[test]
fn the_figures_bend_is_the_demos() {
    for (divisions, basis, weight) in [
        (startup::BERNSTEIN_DIVISIONS, AxisBasis::Bernstein, None),
        (startup::BSPLINE_DIVISIONS, AxisBasis::CUBIC_BSPLINE, None),
        (
            startup::BERNSTEIN_DIVISIONS,
            AxisBasis::Bernstein,
            Some(startup::NURBS_TOP_WEIGHT),
        ),
    ] {
        let figure = scenes::bend_lattice(divisions, basis, weight);
        let demo = demo_bend(divisions, basis, weight);
        for a in 0..demo.point_count() {
            assert!(
                figure.points()[a].distance(demo.points()[a]) < 1e-6,
                "point {a}: figure {} vs demo {}",
                figure.points()[a],
                demo.points()[a]
            );
            assert_eq!(
                figure.weights().map(|w| w[a]),
                demo.weights().map(|w| w[a]),
                "weight of {a}"
            );
        }
        let (_, gap) = scenes::largest_gap(&figure);
        assert!((gap - bend_gap(divisions, basis, weight)).abs() < 1e-6);
    }
}

/// §3: knot insertion cuts the clamped cubic into Bézier pieces: each span, evaluated by
/// de Casteljau on its piece's net, is the B-spline curve (evaluated with `ffd_core`'s
/// basis) on that span; and each insertion leaves the curve unchanged.
#[test]
fn each_span_of_a_bspline_is_a_bezier_curve() {
    use bevy::math::DVec2;
    let points = curves::SPLINE_POLYGON;
    let p = curves::SPLINE_DEGREE;
    let pieces = curves::bezier_pieces(&points, p);
    let mut knots = curves::spline_knots(points.len(), p);
    knots.dedup();
    assert_eq!(pieces.len(), knots.len() - 1, "one piece per span");
    for (net, w) in pieces.iter().zip(knots.windows(2)) {
        assert_eq!(net.len(), p as usize + 1);
        for n in 0..=20 {
            let u = n as f32 / 20.0;
            let levels = curves::casteljau(net, u);
            let bezier = levels[levels.len() - 1][0];
            let spline = curves::spline_point(&points, p, w[0] + (w[1] - w[0]) * u);
            assert!(bezier.distance(spline) < 1e-5, "{bezier} vs {spline}");
        }
    }
    // One insertion at t = 0.3: one point more, the same curve.
    let mut k: Vec<f64> = curves::spline_knots(points.len(), p)
        .into_iter()
        .map(f64::from)
        .collect();
    let mut q: Vec<DVec2> = points.iter().map(|v| v.as_dvec2()).collect();
    curves::insert_knot(&mut k, &mut q, p as usize, 0.3);
    assert_eq!(q.len(), points.len() + 1);
    for n in 0..=40 {
        let t = n as f64 / 40.0;
        let inserted: DVec2 = (0..q.len())
            .map(|i| q[i] * ffd_core::reference::literal::cox_de_boor(&k, i, p as usize, t))
            .sum();
        let before = curves::spline_point(&points, p, t as f32);
        assert!(
            inserted.as_vec2().distance(before) < 1e-5,
            "t = {t}: {inserted} vs {before}"
        );
    }
}

/// §3: the uniform cubic's matrix form gives the four basis functions of one span of
/// Cox–de Boor on unit-spaced knots, exactly.
#[test]
fn the_uniform_cubic_in_matrix_form_is_cox_de_boor() {
    let knots: Vec<f64> = (0..=7).map(f64::from).collect();
    for n in 0..=10 {
        let u = n as f64 / 10.0 * 0.999;
        let w = curves::uniform_cubic_weights(u);
        for (i, wi) in w.iter().enumerate() {
            // On [t₃, t₄) = [3, 4) the non-zero functions are N₀ … N₃.
            let n = ffd_core::reference::literal::cox_de_boor(&knots, i, 3, 3.0 + u);
            assert!((n - wi).abs() < 1e-12, "u = {u}, i = {i}: {n} vs {wi}");
        }
    }
    assert_eq!(
        curves::uniform_cubic_weights(0.0),
        [1.0 / 6.0, 4.0 / 6.0, 1.0 / 6.0, 0.0]
    );
}
