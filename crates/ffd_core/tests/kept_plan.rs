//! A binding keeps the plan of its last deformation (the lattice flattened, its cells in
//! power form) and updates it in place when one control point moved. Checked against a
//! clone of the binding, which keeps nothing and so flattens the lattice anew: after
//! every move of one point, of several, of a weight, the results agree within the power
//! form's rounding; a point moved back to rest, and a lattice put back at rest, give
//! exactly the fresh result (the rest shape bit for bit); and 40 moves in a row (beyond
//! the in-place limit) stay within rounding.

use ffd_core::blender::Interpolation;
use ffd_core::{AxisBasis, Binding, Lattice};
use glam::{Mat3, UVec3, Vec3};

mod support;
use support::{Rng, binding_cases, cloud, outputs, skewed};

fn lattices() -> Vec<(&'static str, Lattice)> {
    let with = |bases: [AxisBasis; 3], d: UVec3| Lattice::with_bases(skewed(), d, bases).unwrap();
    let mut rational = with([AxisBasis::Bernstein; 3], UVec3::splat(2));
    let w = (0..rational.point_count())
        .map(|i| 1.0 + (i % 3) as f32 * 0.5)
        .collect();
    rational.set_weights(Some(w)).unwrap();
    let mut cases: Vec<_> = binding_cases()
        .into_iter()
        .map(|(name, bases, d)| (name, with(bases, d)))
        .collect();
    cases.extend([
        // Cubic along every axis: the power form at its busiest.
        (
            "Bézier 3x3x3",
            with([AxisBasis::Bernstein; 3], UVec3::splat(3)),
        ),
        // Degree 7: no power form, the basis functions on the net.
        (
            "Bézier 7x2x3",
            with([AxisBasis::Bernstein; 3], UVec3::new(7, 2, 3)),
        ),
        // Made anew on every move (rational; Blender's net, one point in several entries).
        ("rational", rational),
        (
            "Blender",
            with(
                [AxisBasis::Blender(Interpolation::BSpline); 3],
                UVec3::new(3, 2, 4),
            ),
        ),
    ]);
    cases
}

/// The kept binding's result and a fresh clone's, within `tol` (0: bit for bit).
fn agree(kept: &Binding, l: &Lattice, tol: f32, what: &str) {
    let (p, j) = outputs(kept, l);
    let (q, k) = outputs(&kept.clone(), l);
    let bits = |m: &Mat3| m.to_cols_array().map(f32::to_bits);
    for i in 0..p.len() {
        if tol == 0.0 {
            assert!(
                p[i].to_array().map(f32::to_bits) == q[i].to_array().map(f32::to_bits),
                "{what}: point {i} {} vs {}",
                p[i],
                q[i]
            );
            assert!(bits(&j[i]) == bits(&k[i]), "{what}: Jacobian {i}");
        } else {
            let dp = (p[i] - q[i]).abs().max_element();
            let scale = q[i].abs().max_element().max(1.0);
            assert!(dp <= tol * scale, "{what}: point {i} off by {dp}");
            let largest = |m: Mat3| m.to_cols_array().iter().fold(0f32, |a, x| a.max(x.abs()));
            let (dj, jscale) = (largest(j[i] - k[i]), largest(k[i]).max(1.0));
            assert!(
                dj <= 10.0 * tol * jscale,
                "{what}: Jacobian {i} off by {dj}"
            );
        }
    }
}

#[test]
fn a_kept_plan_gives_what_a_plan_made_anew_gives() {
    let tol = 4e-6;
    for (name, mut l) in lattices() {
        let points: Vec<Vec3> = cloud(500).iter().map(|u| l.frame().world(*u)).collect();
        let b = Binding::new(&l, &points).unwrap();
        let mut rng = Rng(5);
        agree(&b, &l, 0.0, &format!("{name}: at rest"));
        // One point at a time, 40 moves (beyond the in-place limit), the same point
        // several times in a row and others between.
        for step in 0..40 {
            let i = [3, 3, 3, 7, 0, 11][step % 6] % l.point_count();
            l.points_mut()[i] += rng.vec(-0.05, 0.05);
            agree(&b, &l, tol, &format!("{name}: step {step}, point {i}"));
        }
        // Unchanged: the kept plan as it is.
        agree(&b, &l, tol, &format!("{name}: unchanged"));
        // A point moved back to its rest place: made anew, exact.
        let back = 3 % l.point_count();
        let r = l.rest_points()[back];
        l.points_mut()[back] = r;
        agree(&b, &l, 0.0, &format!("{name}: one point back at rest"));
        // Two points at once: made anew.
        l.points_mut()[0] += Vec3::splat(0.02);
        l.points_mut()[1] -= Vec3::splat(0.03);
        agree(&b, &l, 0.0, &format!("{name}: two points"));
        // One point moved, then its influence added (the drag's update reads the kept
        // plan too), then a full deformation.
        let before = outputs(&b, &l).0;
        let delta = Vec3::new(0.01, -0.02, 0.015);
        let ijk = l.ijk_of(2);
        l.points_mut()[2] += delta;
        if l.weights().is_none() {
            let mut moved = before.clone();
            b.add_point_influence(&l, ijk, delta, &mut moved).unwrap();
            let full = outputs(&b.clone(), &l).0;
            for (m, f) in moved.iter().zip(&full) {
                assert!(
                    (*m - *f).abs().max_element() <= tol,
                    "{name}: influence {m} vs {f}"
                );
            }
        }
        agree(&b, &l, tol, &format!("{name}: after the influence"));
        // Every point back at rest, one at a time: what a fresh plan gives, and (but for
        // a rational lattice, whose quotient rounds) the rest shape, bit for bit.
        for i in 0..l.point_count() {
            let r = l.rest_points()[i];
            l.points_mut()[i] = r;
            outputs(&b, &l);
        }
        agree(&b, &l, 0.0, &format!("{name}: back at rest"));
        if l.weights().is_some() {
            continue;
        }
        let (p, _) = outputs(&b, &l);
        for (i, (p, x)) in p.iter().zip(&points).enumerate() {
            assert!(
                p.to_array().map(f32::to_bits) == x.to_array().map(f32::to_bits),
                "{name}: rest point {i} moved: {p} vs {x}"
            );
        }
    }
}

#[test]
fn a_kept_plan_follows_weights_and_policy() {
    let mut l = Lattice::with_bases(skewed(), UVec3::splat(3), [AxisBasis::Bernstein; 3]).unwrap();
    let points: Vec<Vec3> = cloud(200)
        .iter()
        .map(|u| l.frame().world(*u * 1.4 - 0.2))
        .collect();
    let b = Binding::new(&l, &points).unwrap();
    l.points_mut()[5] += Vec3::splat(0.1);
    agree(&b, &l, 0.0, "moved");
    l.set_weight(l.ijk_of(5), 3.0).unwrap();
    agree(&b, &l, 0.0, "weighted");
    l.set_weights(None).unwrap();
    agree(&b, &l, 0.0, "unweighted");
    l.set_outside_policy(ffd_core::OutsidePolicy::Unaffected);
    agree(&b, &l, 0.0, "clamped");
}
