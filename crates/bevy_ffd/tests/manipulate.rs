//! Grabbing the surface (`FfdDragSurface`), keeping the volume (`FfdKeepVolume`) and
//! det(J) for shaders (`FfdVolumeRatio`), headless.

use bevy::mesh::{Mesh3d, VertexAttributeValues};
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{ATTRIBUTE_FFD_VOLUME_RATIO, FfdMeshState};

/// A sphere in a rotated, scaled, moved 3×3×3 lattice; the mesh is a child of the lattice.
fn scene(app: &mut App, keep_volume: bool) -> (Entity, Entity) {
    let source = add_mesh(app, sphere());
    let mut lattice = app.world_mut().spawn((
        FfdLattice::new(UVec3::splat(3)),
        Transform::from_xyz(1.0, -2.0, 0.5)
            .with_rotation(Quat::from_rotation_y(0.6))
            .with_scale(Vec3::new(1.5, 1.0, 0.8)),
    ));
    if keep_volume {
        lattice.insert(FfdKeepVolume);
    }
    let lattice = lattice.id();
    let mesh = app
        .world_mut()
        .spawn((
            Mesh3d(source),
            Transform::from_xyz(0.1, 0.0, 0.0),
            FfdTarget(lattice),
            ChildOf(lattice),
        ))
        .id();
    app.update();
    app.update();
    (lattice, mesh)
}

/// World positions of the mesh's deformed copy.
fn world_positions(app: &App, mesh: Entity) -> Vec<Vec3> {
    let g = app.world().get::<GlobalTransform>(mesh).unwrap();
    positions(app, &mesh_handle(app, mesh))
        .iter()
        .map(|p| g.transform_point(*p))
        .collect()
}

fn rest_world(app: &App, mesh: Entity, vertex: usize) -> Vec3 {
    let state = app.world().get::<FfdMeshState>(mesh).unwrap();
    let g = app.world().get::<GlobalTransform>(mesh).unwrap();
    g.transform_point(state.rest_positions()[vertex])
}

fn volume(app: &App, mesh: Entity) -> f32 {
    let m = app
        .world()
        .resource::<Assets<Mesh>>()
        .get(&mesh_handle(app, mesh))
        .unwrap();
    let tris: Vec<u32> = m.indices().unwrap().iter().map(|i| i as u32).collect();
    ffd_core::mesh_volume(&read_vec3(m, Mesh::ATTRIBUTE_POSITION), &tris)
}

#[test]
fn a_surface_drag_puts_the_grabbed_points_on_their_targets() {
    let mut app = headless_app();
    let (lattice, mesh) = scene(&mut app, false);
    let pinned = control_point(&mut app, lattice, UVec3::new(0, 0, 0));
    app.world_mut().entity_mut(pinned).insert(FfdPinned);
    let before = lattice_state(&app, lattice)
        .control_lattice()
        .unwrap()
        .clone();
    let handles = [
        FfdHandle {
            rest: rest_world(&app, mesh, 40),
            target: rest_world(&app, mesh, 40) + Vec3::new(0.3, 0.4, -0.1),
        },
        FfdHandle {
            rest: rest_world(&app, mesh, 200),
            target: rest_world(&app, mesh, 200) + Vec3::new(0.0, -0.2, 0.0),
        },
    ];
    app.world_mut().trigger(FfdDragSurface {
        entity: lattice,
        handles: handles.to_vec(),
        pinned: vec![UVec3::new(3, 3, 3)],
        mesh: None,
    });
    app.update();
    // The rendered vertices are on their targets (world space).
    let world = world_positions(&app, mesh);
    for (v, h) in [(40, handles[0]), (200, handles[1])] {
        assert!(
            world[v].distance(h.target) < 2e-4,
            "vertex {v}: {} from its target",
            world[v].distance(h.target)
        );
    }
    // The control points are exactly ffd_core's least-norm solution in lattice space.
    let to_lattice = app
        .world()
        .get::<GlobalTransform>(lattice)
        .unwrap()
        .affine()
        .inverse();
    let mut expected = before.clone();
    let lattice_handles: Vec<(Vec3, Vec3)> = handles
        .iter()
        .map(|h| {
            (
                to_lattice.transform_point3(h.rest),
                to_lattice.transform_point3(h.target),
            )
        })
        .collect();
    expected
        .drag_points(&lattice_handles, &[UVec3::ZERO, UVec3::new(3, 3, 3)])
        .unwrap();
    let now = lattice_state(&app, lattice).control_lattice().unwrap();
    assert_eq!(now.points(), expected.points());
    assert_eq!(now.point(UVec3::ZERO), before.point(UVec3::ZERO));
    assert_eq!(now.point(UVec3::splat(3)), before.point(UVec3::splat(3)));
    // And written into the control points' transforms.
    let e = control_point(&mut app, lattice, UVec3::new(1, 2, 1));
    assert_eq!(
        app.world().get::<Transform>(e).unwrap().translation,
        expected.point(UVec3::new(1, 2, 1))
    );
    // A refused drag (a pin outside the lattice) changes nothing.
    app.world_mut().trigger(FfdDragSurface {
        entity: lattice,
        handles: handles.to_vec(),
        pinned: vec![UVec3::new(9, 0, 0)],
        mesh: None,
    });
    app.update();
    assert_eq!(
        lattice_state(&app, lattice)
            .control_lattice()
            .unwrap()
            .points(),
        expected.points()
    );
}

#[test]
fn rest_point_follows_a_triangle_and_barycentric_coordinates() {
    let mut app = headless_app();
    let (_, mesh) = scene(&mut app, false);
    let state = app.world().get::<FfdMeshState>(mesh).unwrap();
    let meshes = app.world().resource::<Assets<Mesh>>();
    let copy = meshes.get(state.deformed()).unwrap();
    let idx: Vec<usize> = copy.indices().unwrap().iter().collect();
    let rest = state.rest_positions();
    let b = Vec3::new(0.2, 0.5, 0.3);
    let t = 17;
    let expected = rest[idx[3 * t]] * 0.2 + rest[idx[3 * t + 1]] * 0.5 + rest[idx[3 * t + 2]] * 0.3;
    assert_eq!(state.rest_point(copy, t, b), Some(expected));
    assert_eq!(state.rest_point(copy, idx.len() / 3, b), None);
    assert_eq!(state.rest_point(copy, 0, Vec3::NAN), None);
}

#[test]
fn keep_volume_restores_the_rest_volume_and_keeps_the_moved_point() {
    let mut app = headless_app();
    let (lattice, mesh) = scene(&mut app, true);
    let rest = volume(&app, mesh);
    let corner = UVec3::new(3, 3, 0);
    let moved_to = lattice_state(&app, lattice)
        .control_lattice()
        .unwrap()
        .point(corner)
        + Vec3::new(0.6, 0.5, -0.3);
    let e = control_point(&mut app, lattice, corner);
    app.world_mut().get_mut::<Transform>(e).unwrap().translation = moved_to;
    app.update();
    let v = volume(&app, mesh);
    assert!((v - rest).abs() / rest < 1e-4, "volume {v}, rest {rest}");
    let control = lattice_state(&app, lattice)
        .control_lattice()
        .unwrap()
        .clone();
    assert_eq!(control.point(corner), moved_to);
    // The correction is in the control points' transforms, spread over many points.
    let mut moved = 0;
    for i in 0..control.point_count() {
        let ijk = control.ijk_of(i);
        let e = control_point(&mut app, lattice, ijk);
        let t = app.world().get::<Transform>(e).unwrap().translation;
        assert_eq!(t, control.points()[i]);
        moved += usize::from(t != control.rest_points()[i]);
    }
    assert!(moved > 20, "only {moved} points moved");
    // Without it, the same move changes the volume by more than 1 %.
    let mut free = lattice_state(&app, lattice)
        .control_lattice()
        .unwrap()
        .clone();
    free.reset();
    free.set_point(corner, moved_to);
    let state = app.world().get::<FfdMeshState>(mesh).unwrap();
    let to_lattice = mesh_to_lattice(&app, lattice, mesh);
    let rest_l: Vec<Vec3> = state
        .rest_positions()
        .iter()
        .map(|p| to_lattice.transform_point3(*p))
        .collect();
    let deformed: Vec<Vec3> = rest_l.iter().map(|p| free.deform_point(*p)).collect();
    let m = app
        .world()
        .resource::<Assets<Mesh>>()
        .get(state.deformed())
        .unwrap();
    let tris: Vec<u32> = m.indices().unwrap().iter().map(|i| i as u32).collect();
    let uncorrected = ffd_core::mesh_volume(&deformed, &tris) / to_lattice.matrix3.determinant();
    assert!(
        (uncorrected - rest).abs() / rest > 0.01,
        "{uncorrected} vs {rest}"
    );
    // Still frames republish nothing: the written transforms are not read as new moves,
    // and the lattice's state is not even touched (Layout would look at it again).
    let version = lattice_state(&app, lattice).version();
    app.update();
    let touched = app
        .world()
        .entity(lattice)
        .get_ref::<FfdLatticeState>()
        .unwrap()
        .last_changed();
    app.update();
    app.update();
    assert_eq!(lattice_state(&app, lattice).version(), version);
    let now = app
        .world()
        .entity(lattice)
        .get_ref::<FfdLatticeState>()
        .unwrap()
        .last_changed();
    assert_eq!(
        now, touched,
        "idle frames leave the lattice state untouched"
    );
}

#[test]
fn keep_volume_with_a_surface_drag_keeps_both() {
    let mut app = headless_app();
    let (lattice, mesh) = scene(&mut app, true);
    let rest = volume(&app, mesh);
    let pinned = control_point(&mut app, lattice, UVec3::new(0, 3, 0));
    app.world_mut().entity_mut(pinned).insert(FfdPinned);
    let pin_at = app.world().get::<Transform>(pinned).unwrap().translation;
    let grab = rest_world(&app, mesh, 100);
    let target = grab + Vec3::new(0.5, 0.3, 0.2);
    app.world_mut().trigger(FfdDragSurface {
        entity: lattice,
        handles: vec![FfdHandle { rest: grab, target }],
        pinned: vec![],
        mesh: None,
    });
    app.update();
    let v = volume(&app, mesh);
    assert!((v - rest).abs() / rest < 1e-4, "volume {v}, rest {rest}");
    let d = world_positions(&app, mesh)[100].distance(target);
    assert!(d < 2e-4, "grabbed vertex {d} from its target");
    assert_eq!(
        app.world().get::<Transform>(pinned).unwrap().translation,
        pin_at
    );
}

#[test]
fn keep_volume_skips_open_meshes() {
    let mut app = headless_app();
    let plane = add_mesh(&mut app, Plane3d::default().mesh().subdivisions(4).build());
    let lattice = app
        .world_mut()
        .spawn((FfdLattice::new(UVec3::splat(2)), FfdKeepVolume))
        .id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(plane), FfdTarget(lattice), ChildOf(lattice)))
        .id();
    app.update();
    app.update();
    move_point(&mut app, lattice, UVec3::new(1, 1, 1), Vec3::Y * 0.3);
    app.update();
    // The lattice is exactly as the user put it, and the mesh follows it.
    let control = lattice_state(&app, lattice).control_lattice().unwrap();
    let moved = (0..control.point_count())
        .filter(|&i| control.points()[i] != control.rest_points()[i])
        .count();
    assert_eq!(moved, 1);
    let state = app.world().get::<FfdMeshState>(mesh).unwrap();
    let rest = state.rest_positions().to_vec();
    let p = positions(&app, &mesh_handle(&app, mesh));
    assert!(max_distance(&p, &predicted(&app, lattice, mesh, &rest)) < 1e-5);
}

/// The det(J) attribute against ffd_core's Jacobian at each rest vertex, and the fold flag.
#[test]
fn volume_ratio_attribute_is_det_j_and_reports_folds() {
    let mut app = headless_app();
    let (lattice, mesh) = scene(&mut app, false);
    app.world_mut().entity_mut(mesh).insert(FfdVolumeRatio);
    move_point(
        &mut app,
        lattice,
        UVec3::new(3, 3, 3),
        Vec3::new(0.4, 0.4, 0.4),
    );
    app.update();
    let ratios = |app: &App| -> Vec<f32> {
        let m = app
            .world()
            .resource::<Assets<Mesh>>()
            .get(&mesh_handle(app, mesh))
            .unwrap();
        match m.attribute(ATTRIBUTE_FFD_VOLUME_RATIO) {
            Some(VertexAttributeValues::Float32(v)) => v.clone(),
            None => Vec::new(),
            other => panic!("{other:?}"),
        }
    };
    let l = lattice_state(&app, lattice).lattice().unwrap().clone();
    let state = app.world().get::<FfdMeshState>(mesh).unwrap();
    let to_lattice = mesh_to_lattice(&app, lattice, mesh);
    let got = ratios(&app);
    assert_eq!(got.len(), state.vertex_count());
    let mut biggest = 0.0f32;
    for (p, r) in state.rest_positions().iter().zip(&got) {
        let det = l.jacobian(to_lattice.transform_point3(*p)).determinant();
        assert!((det - r).abs() < 1e-4 * det.abs().max(1.0), "{det} vs {r}");
        biggest = biggest.max(*r);
    }
    assert!(biggest > 1.05, "the pulled corner stretches: {biggest}");
    assert!(!state.is_folded());
    // Push a corner through the lattice: the mesh folds.
    move_point(&mut app, lattice, UVec3::new(3, 3, 3), Vec3::splat(-4.0));
    app.update();
    assert!(ratios(&app).iter().any(|r| *r <= 0.0));
    assert!(app.world().get::<FfdMeshState>(mesh).unwrap().is_folded());
    // Taking the component off removes the attribute.
    app.world_mut().entity_mut(mesh).remove::<FfdVolumeRatio>();
    app.update();
    assert!(ratios(&app).is_empty());
}
