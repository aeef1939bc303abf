//! Faults in layers, masks and sockets under bad input (issue "Faults in the new
//! surfaces"): each test failed before its fix (the spring's is in `faults.rs`). A bad value is a typed problem, raised
//! once; the mesh (or socket) keeps its last good state; fixing the input recovers it.

use bevy::mesh::Mesh3d;
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{ATTRIBUTE_FFD_WEIGHT, FfdMeshState, ProblemKind};

fn listed(app: &App, entity: Entity, kind: ProblemKind) -> bool {
    app.world()
        .resource::<FfdProblems>()
        .get(entity, kind)
        .is_some()
}

fn frames(app: &mut App, n: usize) {
    for _ in 0..n {
        app.update();
    }
}

/// Points on the unit sphere with normals (`testing::point_cloud`), and their positions.
fn point_mesh() -> (Mesh, Vec<Vec3>) {
    let mesh = point_cloud(40);
    let points = read_vec3(&mesh, Mesh::ATTRIBUTE_POSITION);
    (mesh, points)
}

/// A mesh with one layer on a 2×2×2 lattice whose centre point moved; returns (app,
/// lattice, mesh, layer entity, rest points).
fn layered(strength: f32) -> (App, Entity, Entity, Entity, Vec<Vec3>) {
    layered_moved(strength, Vec3::new(0.2, 0.3, -0.1))
}

/// [`layered`] with the centre point moved by `by`.
fn layered_moved(strength: f32, by: Vec3) -> (App, Entity, Entity, Entity, Vec<Vec3>) {
    let mut app = headless_app();
    let (mesh, rest) = point_mesh();
    let source = add_mesh(&mut app, mesh);
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
    let mesh = app.world_mut().spawn(Mesh3d(source)).id();
    let layer = app
        .world_mut()
        .spawn((FfdLayer { lattice, strength }, FfdLayerOf(mesh)))
        .id();
    frames(&mut app, 2);
    move_point(&mut app, lattice, UVec3::ONE, by);
    app.update();
    (app, lattice, mesh, layer, rest)
}

/// X + s·(F(X) − X), F from ffd_core.
fn shown(app: &App, lattice: Entity, mesh: Entity, rest: &[Vec3], s: f32) -> Vec<Vec3> {
    rest.iter()
        .zip(predicted(app, lattice, mesh, rest))
        .map(|(x, f)| *x + (f - *x) * s)
        .collect()
}

/// Item 5: a layer strength that overflows the result (f32::MAX with displacements
/// above 1, ±∞) wrote infinite positions; now `DeformFailed`, the mesh kept at its last
/// good shape, recovered when the strength is fixed.
#[test]
fn a_strength_that_overflows_the_result_is_refused_and_recovers() {
    for bad in [f32::MAX, f32::INFINITY, f32::NEG_INFINITY, -f32::MAX] {
        // The centre point moved 100: displacements above 1 (so ·f32::MAX overflows).
        let (mut app, lattice, mesh, layer, rest) = layered_moved(0.5, Vec3::X * 100.0);
        let good = positions(&app, &mesh_handle(&app, mesh));
        assert!(max_distance(&good, &shown(&app, lattice, mesh, &rest, 0.5)) < 1e-5);
        app.world_mut().get_mut::<FfdLayer>(layer).unwrap().strength = bad;
        frames(&mut app, 2);
        let now = positions(&app, &mesh_handle(&app, mesh));
        assert!(
            now.iter().all(|p| p.is_finite()),
            "{bad}: a position overflowed"
        );
        assert_eq!(now, good, "{bad}: not kept at its last good shape");
        assert!(listed(&app, mesh, ProblemKind::DeformFailed), "{bad}");
        // Moving a point meanwhile keeps it refused (the one-point path too).
        move_point(&mut app, lattice, UVec3::ZERO, Vec3::splat(0.05));
        app.update();
        assert_eq!(positions(&app, &mesh_handle(&app, mesh)), good, "{bad}");
        app.world_mut().get_mut::<FfdLayer>(layer).unwrap().strength = 2.0;
        frames(&mut app, 2);
        assert!(!listed(&app, mesh, ProblemKind::DeformFailed), "{bad}");
        let now = positions(&app, &mesh_handle(&app, mesh));
        assert!(max_distance(&now, &shown(&app, lattice, mesh, &rest, 2.0)) < 1e-5);
    }
}

/// Item 6: an `FfdSocket` whose rest is NaN or infinite wrote NaN into its Transform.
#[test]
fn a_socket_with_a_non_finite_rest_stays_and_is_reported() {
    for bad in [Vec3::NAN, Vec3::new(0.0, f32::INFINITY, 0.0)] {
        let mut app = headless_app();
        let (lattice, _, _) = bound_sphere(&mut app, FfdLattice::new(UVec3::splat(2)));
        let at = Transform::from_xyz(0.1, 0.2, 0.3);
        let socket = app
            .world_mut()
            .spawn((FfdSocket { lattice, rest: bad }, at, ChildOf(lattice)))
            .id();
        frames(&mut app, 2);
        move_point(&mut app, lattice, UVec3::ONE, Vec3::splat(0.2));
        frames(&mut app, 2);
        assert_eq!(*app.world().get::<Transform>(socket).unwrap(), at, "{bad}");
        assert!(listed(&app, socket, ProblemKind::SocketRestNotFinite));
        // Fixed: it rides the lattice.
        let rest = Vec3::new(0.1, 0.2, 0.3);
        app.world_mut().get_mut::<FfdSocket>(socket).unwrap().rest = rest;
        app.update();
        assert!(!listed(&app, socket, ProblemKind::SocketRestNotFinite));
        let f = lattice_state(&app, lattice)
            .lattice()
            .unwrap()
            .deform_point(rest);
        let t = app.world().get::<Transform>(socket).unwrap().translation;
        assert!(t.distance(f) < 1e-5 && t.distance(rest) > 1e-3, "{t} {f}");
    }
}

/// Item 8: removing `FfdLayer` from the last layer entity while it keeps `FfdLayerOf`
/// left the mesh bound, following the removed layer's lattice.
#[test]
fn removing_the_last_ffd_layer_unbinds_and_adding_it_back_binds_again() {
    let (mut app, lattice, mesh, layer, rest) = layered(1.0);
    let source = app
        .world()
        .get::<FfdMeshState>(mesh)
        .unwrap()
        .source()
        .clone();
    app.world_mut().entity_mut(layer).remove::<FfdLayer>();
    frames(&mut app, 2);
    assert!(
        app.world().get::<FfdMeshState>(mesh).is_none(),
        "still bound"
    );
    assert_eq!(
        mesh_handle(&app, mesh),
        source,
        "not given its own mesh back"
    );
    move_point(&mut app, lattice, UVec3::ZERO, Vec3::splat(0.1));
    app.update();
    assert_eq!(positions(&app, &mesh_handle(&app, mesh)), rest);
    app.world_mut()
        .entity_mut(layer)
        .insert(FfdLayer::new(lattice));
    frames(&mut app, 3);
    let got = positions(&app, &mesh_handle(&app, mesh));
    assert!(max_distance(&got, &shown(&app, lattice, mesh, &rest, 1.0)) < 1e-5);
    assert!(max_distance(&got, &rest) > 1e-2);
}

/// Items 9 and 14: a painted mask was keyed by (`FfdMask`, owner) alone: weights repainted
/// in the source asset were not seen, and a mask refused for NaN weights never recovered.
#[test]
fn a_repainted_source_is_a_new_mask_and_fixes_a_refused_one() {
    for layer_mask in [false, true] {
        let mut app = headless_app();
        let (mesh, rest) = point_mesh();
        let n = rest.len();
        let mut weights = vec![0.5f32; n];
        weights[3] = f32::NAN;
        let source = add_mesh(
            &mut app,
            mesh.with_inserted_attribute(ATTRIBUTE_FFD_WEIGHT, weights),
        );
        let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
        let mask = FfdMask::new(FfdMaskSource::Attribute);
        let entity = app.world_mut().spawn(Mesh3d(source.clone())).id();
        let owner = if layer_mask {
            app.world_mut()
                .spawn((FfdLayer::new(lattice), FfdLayerOf(entity), mask))
                .id()
        } else {
            app.world_mut()
                .entity_mut(entity)
                .insert((FfdTarget(lattice), mask));
            entity
        };
        frames(&mut app, 2);
        move_point(&mut app, lattice, UVec3::ONE, Vec3::new(0.2, 0.3, -0.1));
        frames(&mut app, 2);
        let bad_on = |app: &App| {
            listed(app, entity, ProblemKind::BadMask) || listed(app, owner, ProblemKind::BadMask)
        };
        assert!(
            bad_on(&app),
            "layer mask {layer_mask}: NaN weight not reported"
        );
        // Repaint the source: every weight 0.25.
        app.world_mut()
            .resource_mut::<Assets<Mesh>>()
            .get_mut(&source)
            .unwrap()
            .insert_attribute(ATTRIBUTE_FFD_WEIGHT, vec![0.25f32; n]);
        frames(&mut app, 3);
        assert!(!bad_on(&app), "layer mask {layer_mask}: not recovered");
        let got = positions(&app, &mesh_handle(&app, entity));
        let want = shown(&app, lattice, entity, &rest, 0.25);
        assert!(
            max_distance(&got, &want) < 1e-5,
            "layer mask {layer_mask}: {}",
            max_distance(&got, &want)
        );
        // And again: 0.75 everywhere, seen too.
        app.world_mut()
            .resource_mut::<Assets<Mesh>>()
            .get_mut(&source)
            .unwrap()
            .insert_attribute(ATTRIBUTE_FFD_WEIGHT, vec![0.75f32; n]);
        frames(&mut app, 3);
        let got = positions(&app, &mesh_handle(&app, entity));
        let want = shown(&app, lattice, entity, &rest, 0.75);
        assert!(max_distance(&got, &want) < 1e-5, "layer mask {layer_mask}");
    }
}

/// Items 12 and 13: a sphere mask with a NaN or infinite centre, and a mask on an entity
/// with scale 0 or a NaN translation, changed the mesh and reported nothing.
#[test]
fn a_spatial_mask_with_a_bad_centre_or_place_is_a_bad_mask() {
    let sphere = |center: Vec3| {
        FfdMask::new(FfdMaskSource::Sphere {
            center,
            radius: 0.3,
            falloff: 0.2,
        })
    };
    let cases = [
        (sphere(Vec3::NAN), Transform::IDENTITY),
        (sphere(Vec3::splat(f32::INFINITY)), Transform::IDENTITY),
        (sphere(Vec3::ZERO), Transform::from_scale(Vec3::ZERO)),
        (sphere(Vec3::ZERO), Transform::from_xyz(f32::NAN, 0.0, 0.0)),
    ];
    for (k, (mask, at)) in cases.into_iter().enumerate() {
        let (mut app, lattice, mesh, layer, rest) = layered(1.0);
        let good = positions(&app, &mesh_handle(&app, mesh));
        app.world_mut().entity_mut(layer).insert((mask, at));
        frames(&mut app, 2);
        let got = positions(&app, &mesh_handle(&app, mesh));
        assert_eq!(got, good, "case {k}: the mesh changed");
        assert!(
            listed(&app, layer, ProblemKind::BadMask) || listed(&app, mesh, ProblemKind::BadMask),
            "case {k}: nothing reported"
        );
        // Fixed: a sphere at the origin of an unscaled layer entity.
        app.world_mut()
            .entity_mut(layer)
            .insert((sphere(Vec3::ZERO), Transform::IDENTITY));
        frames(&mut app, 2);
        assert!(!listed(&app, layer, ProblemKind::BadMask), "case {k}");
        assert!(!listed(&app, mesh, ProblemKind::BadMask), "case {k}");
        let got = positions(&app, &mesh_handle(&app, mesh));
        assert!(
            max_distance(&got, &good) > 1e-4,
            "case {k}: the fixed mask shows nothing"
        );
        let _ = (lattice, rest);
    }
}
