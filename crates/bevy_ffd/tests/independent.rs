//! The plugin checked against predictions made in the test, not by the plugin's own
//! lattice: the fitted frame from the two `GlobalTransform`s, a lattice built by hand
//! (frame, basis, weight on an asymmetric index, strength), and the textbook formulas of
//! `ffd_core::reference::literal` in f64 (eq. 3 as a full sum, Cox–de Boor, the
//! Jacobian by finite differences).

use bevy::mesh::{Mesh3d, VertexAttributeValues};
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use ffd_core::reference::literal::{literal_jacobian, literal_map};
use ffd_core::{AxisBasis, Frame, Lattice};

fn tangents(app: &App, handle: &Handle<Mesh>) -> Vec<Vec4> {
    let mesh = app.world().resource::<Assets<Mesh>>().get(handle).unwrap();
    match mesh.attribute(Mesh::ATTRIBUTE_TANGENT) {
        Some(VertexAttributeValues::Float32x4(t)) => t.iter().map(|t| Vec4::from(*t)).collect(),
        _ => panic!("no tangents"),
    }
}

#[test]
fn the_fitted_frame_is_the_padded_box_of_the_rest_vertices_in_lattice_space() {
    let mut app = headless_app();
    let source = add_mesh(&mut app, sphere());
    let lattice_transform = Transform::from_xyz(0.5, -1.0, 2.0)
        .with_rotation(Quat::from_rotation_z(0.4))
        .with_scale(Vec3::new(1.5, 1.0, 0.5));
    let lattice = app
        .world_mut()
        .spawn((FfdLattice::new(UVec3::new(2, 3, 1)), lattice_transform))
        .id();
    let mesh = app
        .world_mut()
        .spawn((
            Mesh3d(source.clone()),
            Transform::from_xyz(-0.3, 0.2, 0.1)
                .with_rotation(Quat::from_euler(EulerRot::XYZ, 0.7, -0.2, 1.1))
                .with_scale(Vec3::new(2.0, 0.6, 1.3)),
            FfdTarget(lattice),
        ))
        .id();
    app.update();
    app.update();
    // In the test: mesh → world → lattice from the two GlobalTransforms, every vertex.
    let to_lattice = mesh_to_lattice(&app, lattice, mesh);
    let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    for p in positions(&app, &source) {
        let q = to_lattice.transform_point3(p);
        (lo, hi) = (lo.min(q), hi.max(q));
    }
    let pad = 0.05 * (hi - lo).max_element(); // FfdFrame::Fit's default padding
    let (lo, hi) = (lo - pad, hi + pad);
    let frame = *lattice_state(&app, lattice)
        .control_lattice()
        .unwrap()
        .frame();
    assert!(
        frame.origin().distance(lo) < 1e-5,
        "{} vs {lo}",
        frame.origin()
    );
    let axes = frame.axes();
    let want = Mat3::from_diagonal(hi - lo);
    assert!(
        axes.abs_diff_eq(want, 1e-5),
        "{axes} vs {want}: the box of the box's corners?"
    );
}

/// The sheared frame, basis and point moves of the hand-built lattice below.
fn hand_built(weight: Option<f32>) -> Lattice {
    let frame = Frame::new(
        Vec3::new(-1.2, -1.1, -1.3),
        Vec3::new(2.4, 0.0, 0.3),
        Vec3::new(0.2, 2.3, 0.0),
        Vec3::new(0.0, -0.1, 2.6),
    )
    .unwrap();
    let mut l = Lattice::with_bases(
        frame,
        UVec3::new(3, 3, 4),
        [AxisBasis::BSpline { degree: 2 }; 3],
    )
    .unwrap();
    let p = l.point(UVec3::new(1, 2, 0));
    l.set_point(UVec3::new(1, 2, 0), p + Vec3::new(0.4, -0.3, 0.2));
    if let Some(w) = weight {
        l.set_weight(UVec3::new(2, 0, 1), w).unwrap();
    }
    l
}

/// The plugin's lattice set up like [`hand_built`] through its components: an explicit
/// frame, a B-spline basis, the move and the weight on the control-point entities.
fn plugin_lattice(weight: Option<f32>, strength: f32) -> (App, Entity, Handle<Mesh>, Vec<Vec3>) {
    let mut app = headless_app();
    let source = add_mesh(&mut app, sphere());
    let reference = hand_built(None);
    let f = reference.frame();
    let settings = FfdLattice {
        strength,
        ..FfdLattice::new(UVec3::new(3, 3, 4))
            .with_basis(FfdBasis::BSpline { degree: 2 })
            .with_frame(FfdFrame::Explicit {
                origin: f.origin(),
                s: f.axes().x_axis,
                t: f.axes().y_axis,
                u: f.axes().z_axis,
            })
    };
    let lattice = app.world_mut().spawn(settings).id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), FfdTarget(lattice)))
        .id();
    app.update();
    app.update();
    move_point(
        &mut app,
        lattice,
        UVec3::new(1, 2, 0),
        Vec3::new(0.4, -0.3, 0.2),
    );
    if let Some(w) = weight {
        let cp = control_point(&mut app, lattice, UVec3::new(2, 0, 1));
        app.world_mut().entity_mut(cp).insert(FfdWeight(w));
    }
    app.update();
    let rest = positions(&app, &source);
    (app, mesh, source, rest)
}

#[test]
fn weights_on_an_asymmetric_index_and_strength_match_a_lattice_built_by_hand() {
    // Full strength, weight 4 on (2,0,1): eq. (3) rational, in f64 over every point.
    let (app, mesh, _, rest) = plugin_lattice(Some(4.0), 1.0);
    let got = positions(&app, &mesh_handle(&app, mesh));
    let hand = hand_built(Some(4.0));
    let worst = rest
        .iter()
        .zip(&got)
        .map(|(x, g)| literal_map(&hand, *x).distance(g.as_dvec3()))
        .fold(0.0, f64::max);
    assert!(worst < 2e-5, "off by {worst}");
    // The weight matters: without it the mesh is elsewhere (so the index is checked).
    let unweighted = hand_built(None);
    let apart = rest
        .iter()
        .map(|x| literal_map(&hand, *x).distance(literal_map(&unweighted, *x)))
        .fold(0.0, f64::max);
    assert!(apart > 0.05, "{apart}");

    // Strength ½, with and without the weight: rest + ½ (full − rest), vertex by vertex
    // (a weighted lattice is not linear in its points: the plugin blends its output).
    for (weight, full) in [(None, &unweighted), (Some(4.0), &hand)] {
        let (app, mesh, _, rest) = plugin_lattice(weight, 0.5);
        let got = positions(&app, &mesh_handle(&app, mesh));
        let worst = rest
            .iter()
            .zip(&got)
            .map(|(x, g)| {
                let x64 = x.as_dvec3();
                (x64 + 0.5 * (literal_map(full, *x) - x64)).distance(g.as_dvec3())
            })
            .fold(0.0, f64::max);
        assert!(worst < 2e-5, "weight {weight:?}: off by {worst}");
        assert!(max_distance(&got, &rest) > 0.02);
    }

    // Strength 0 with a weight: the rest shape (the weight's pull is blended too).
    let (app, mesh, _, rest) = plugin_lattice(Some(4.0), 0.0);
    let got = positions(&app, &mesh_handle(&app, mesh));
    assert!(max_distance(&got, &rest) < 1e-5);
}

#[test]
fn cpu_tangents_are_the_normalized_literal_jacobian_times_the_rest_tangent() {
    // Weighted at strength ½ too: J' = ½ I + ½ J, the Jacobian of X + ½ (F(X) − X).
    for (weight, strength) in [(None, 1.0), (Some(4.0), 1.0), (Some(4.0), 0.5)] {
        let (app, mesh, source, rest) = plugin_lattice(weight, strength);
        let hand = hand_built(weight);
        let before = tangents(&app, &source);
        let after = tangents(&app, &mesh_handle(&app, mesh));
        let s = strength as f64;
        let mut worst = 0.0f64;
        for ((x, t0), t1) in rest.iter().zip(&before).zip(&after) {
            let j = bevy::math::DMat3::IDENTITY * (1.0 - s) + literal_jacobian(&hand, *x) * s;
            let want = (j * t0.truncate().as_dvec3()).normalize();
            // Signed: t' ∝ +J·t, within 1e-4 rad.
            worst = worst.max(want.angle_between(t1.truncate().as_dvec3()));
            assert_eq!(t1.w, t0.w, "w (handedness) kept");
        }
        assert!(worst < 1e-4, "weight {weight:?}: {worst} rad");
    }
}

#[test]
fn a_tangent_the_jacobian_sends_to_zero_keeps_its_rest_direction() {
    let mut app = headless_app();
    // A quad in the xy plane with tangents along x, in an l = 1 lattice collapsed along s
    // (P[1,j,k] = P[0,j,k], so ∂X/∂s = 0 and J·x̂ = 0).
    let mut quad = Plane3d::new(Vec3::Z, Vec2::splat(0.5)).mesh().build();
    let n = quad.count_vertices();
    quad.insert_attribute(Mesh::ATTRIBUTE_TANGENT, vec![[1.0f32, 0.0, 0.0, -1.0]; n]);
    let source = add_mesh(&mut app, quad);
    let lattice = app
        .world_mut()
        .spawn(FfdLattice::new(UVec3::ONE).with_frame(FfdFrame::Explicit {
            origin: Vec3::splat(-1.0),
            s: Vec3::X * 2.0,
            t: Vec3::Y * 2.0,
            u: Vec3::Z * 2.0,
        }))
        .id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source), FfdTarget(lattice)))
        .id();
    app.update();
    app.update();
    for j in 0..2 {
        for k in 0..2 {
            move_point(
                &mut app,
                lattice,
                UVec3::new(1, j, k),
                Vec3::new(-2.0, 0.0, 0.0),
            );
        }
    }
    app.update();
    let got = tangents(&app, &mesh_handle(&app, mesh));
    assert!(
        got.iter().all(|t| *t == Vec4::new(1.0, 0.0, 0.0, -1.0)),
        "{got:?}"
    );
}
