//! `FfdOutside::Falloff` through the plugin: vertices outside the box move with their
//! boundary point times w(d), d measured in the lattice entity's local space (here
//! non-uniformly scaled, so a distance measured in mesh or world space would differ),
//! predicted in the test from `ffd_core` (`FollowBoundary`'s displacement at each vertex,
//! times the w the distance gives: 1 at the box, ½ at half the distance, 0 beyond).

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Mesh3d, PrimitiveTopology};
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{FfdProblems, ProblemKind};
use ffd_core::OutsidePolicy;

const DISTANCE: f32 = 0.4;

/// Points in the lattice entity's local space (the cube [−½, ½]³) and the w each must
/// get: inside, on the face x = ½, 0.2 beyond it (½), on the edge of the fade and beyond,
/// and off an edge diagonally by (0.12, 0.16): 0.2 again.
fn cases() -> Vec<(Vec3, f32)> {
    vec![
        (Vec3::new(0.2, 0.1, -0.1), 1.0),
        (Vec3::new(0.5, 0.1, 0.2), 1.0),
        (Vec3::new(0.7, 0.1, 0.2), 0.5),
        (Vec3::new(0.9, -0.2, 0.1), 0.0),
        (Vec3::new(1.1, 0.3, 0.0), 0.0),
        (Vec3::new(0.62, 0.66, 0.0), 0.5),
    ]
}

fn lattice_transform() -> Transform {
    Transform::from_xyz(0.3, -0.2, 0.1)
        .with_rotation(Quat::from_rotation_z(0.5))
        .with_scale(Vec3::new(2.0, 1.0, 0.5))
}

fn mesh_transform() -> Transform {
    Transform::from_xyz(-0.4, 0.1, 0.3)
        .with_rotation(Quat::from_rotation_x(0.3))
        .with_scale(Vec3::new(1.2, 0.8, 1.0))
}

/// The app, lattice, mesh and its handle; the cases' points as a point-list mesh.
fn setup(outside: FfdOutside) -> (App, Entity, Entity, Handle<Mesh>, Vec<Vec3>) {
    let mut app = headless_app();
    let local_to_mesh =
        mesh_transform().compute_affine().inverse() * lattice_transform().compute_affine();
    let rest: Vec<Vec3> = cases()
        .iter()
        .map(|(p, _)| local_to_mesh.transform_point3(*p))
        .collect();
    let normals = vec![[0.0, 1.0, 0.0]; rest.len()];
    let mesh = Mesh::new(PrimitiveTopology::PointList, RenderAssetUsages::default())
        .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, rest.clone())
        .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, normals);
    let handle = add_mesh(&mut app, mesh);
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2))
                .with_frame(FfdFrame::EntityTransform)
                .with_outside(outside),
            lattice_transform(),
        ))
        .id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(handle.clone()), mesh_transform(), FfdTarget(lattice)))
        .id();
    app.update();
    app.update();
    (app, lattice, mesh, handle, rest)
}

#[test]
fn vertices_outside_fade_with_the_distance_in_the_lattice_entitys_space() {
    let (mut app, lattice, mesh, _, rest) = setup(FfdOutside::Falloff { distance: DISTANCE });
    // The control points at the middle of the face x = ½ and of its edge y = ½, moved
    // in lattice space.
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 1, 1),
        Vec3::new(0.1, 0.2, -0.05),
    );
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 2, 1),
        Vec3::new(-0.1, 0.1, 0.15),
    );
    app.update();
    let copy = mesh_handle(&app, mesh);
    let got = positions(&app, &copy);
    // In the test: FollowBoundary's displacement in lattice space (ffd_core), times w.
    let control = lattice_state(&app, lattice).lattice().unwrap().clone();
    assert_eq!(
        control.outside_policy(),
        OutsidePolicy::Falloff { distance: DISTANCE }
    );
    let follow = control.with_outside_policy(OutsidePolicy::FollowBoundary);
    let to_lattice = mesh_to_lattice(&app, lattice, mesh);
    let to_mesh = to_lattice.inverse();
    let mut moved = 0;
    for (i, (local, w)) in cases().into_iter().enumerate() {
        let x = to_lattice.transform_point3(rest[i]);
        assert!(x.distance(local) < 1e-5, "{x} vs {local}");
        let want = to_mesh.transform_point3(x + (follow.deform_point(x) - x) * w);
        assert!(
            got[i].distance(want) < 2e-5,
            "vertex {i} (w = {w}): {} vs {want}",
            got[i]
        );
        moved += usize::from(w > 0.0 && got[i].distance(rest[i]) > 0.01);
    }
    assert_eq!(moved, 4, "the vertices with w > 0 all moved visibly");
    // And ffd_core's own Falloff (in lattice space) gives the same vertices.
    let predicted = predicted(&app, lattice, mesh, &rest);
    assert!(max_distance(&got, &predicted) < 2e-5);
}

#[test]
fn normals_outside_follow_the_faded_jacobian() {
    let (mut app, lattice, mesh, source, rest) = setup(FfdOutside::Falloff { distance: DISTANCE });
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 2, 1),
        Vec3::new(0.0, 0.3, 0.2),
    );
    app.update();
    let got = normals(&app, &mesh_handle(&app, mesh));
    let want = predicted_normals(&app, lattice, mesh, &rest, &normals(&app, &source));
    // At half the distance the ∇w term tilts the normal: without it they would differ.
    assert!(max_distance(&got, &want) < 1e-4, "{got:?} vs {want:?}");
    let at_rest = normals(&app, &source);
    assert!(
        got[2].distance(at_rest[2]) > 0.05,
        "the faded vertex's normal turned"
    );
}

#[test]
fn a_distance_that_is_not_positive_is_reported_and_changes_nothing() {
    let (mut app, lattice, mesh, _, _) = setup(FfdOutside::Falloff { distance: DISTANCE });
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 1, 1),
        Vec3::new(0.1, 0.2, -0.05),
    );
    app.update();
    let before = positions(&app, &mesh_handle(&app, mesh));
    for bad in [0.0, -1.0, f32::NAN] {
        app.world_mut()
            .get_mut::<FfdLattice>(lattice)
            .unwrap()
            .outside = FfdOutside::Falloff { distance: bad };
        app.update();
        let problems = app.world().resource::<FfdProblems>();
        assert!(
            problems.get(lattice, ProblemKind::BadFalloff).is_some(),
            "{bad}"
        );
        assert_eq!(positions(&app, &mesh_handle(&app, mesh)), before, "{bad}");
    }
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .outside = FfdOutside::FollowBoundary;
    app.update();
    let problems = app.world().resource::<FfdProblems>();
    assert!(problems.get(lattice, ProblemKind::BadFalloff).is_none());
    // FollowBoundary now: the vertex 0.2 outside moves fully with its boundary point.
    let after = positions(&app, &mesh_handle(&app, mesh));
    assert!(after[2].distance(before[2]) > 0.01);
}
