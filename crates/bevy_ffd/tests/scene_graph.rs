//! Lattices as scene objects: lattice-local control points, carried meshes, meshes the
//! lattice moves through, poses, scenes, clips and springs.

use bevy::mesh::Mesh3d;
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{FfdMeshState, FfdPose};

/// A parent carrying a lattice and a sphere side by side, a point pulled.
fn carried(app: &mut App) -> (Entity, Entity, Entity, Handle<Mesh>) {
    let source = add_mesh(app, sphere());
    let parent = app
        .world_mut()
        .spawn(Transform::from_xyz(2.0, 0.0, -1.0))
        .id();
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)),
            Transform::from_xyz(0.5, 0.0, 0.0)
                .with_rotation(Quat::from_rotation_y(0.4))
                .with_scale(Vec3::new(1.0, 2.0, 0.5)),
            ChildOf(parent),
        ))
        .id();
    let mesh = app
        .world_mut()
        .spawn((
            Mesh3d(source.clone()),
            Transform::from_xyz(0.5, 0.1, 0.0),
            FfdTarget(lattice),
            ChildOf(parent),
        ))
        .id();
    app.update();
    move_point(app, lattice, UVec3::new(2, 2, 1), Vec3::new(0.3, 0.2, 0.0));
    app.update();
    (parent, lattice, mesh, source)
}

#[test]
fn a_mesh_carried_with_its_lattice_costs_nothing_and_stays_deformed() {
    let mut app = headless_app();
    let (parent, lattice, mesh, source) = carried(&mut app);
    let handle = mesh_handle(&app, mesh);
    let before = positions(&app, &handle);
    let rest = positions(&app, &source);
    let d = max_distance(&before, &predicted(&app, lattice, mesh, &rest));
    assert!(d < 1e-4, "off by {d}");
    app.world_mut().resource_mut::<ModifiedMeshes>().0 = 0;
    for step in 0..10 {
        let mut t = app.world_mut().get_mut::<Transform>(parent).unwrap();
        t.translation += Vec3::new(0.37, -0.1, 0.21);
        t.rotate_z(0.3);
        t.scale *= 1.1;
        app.update();
        assert_eq!(
            positions(&app, &handle),
            before,
            "step {step}: mesh space shape changed"
        );
    }
    assert_eq!(
        app.world().resource::<ModifiedMeshes>().0,
        0,
        "a carried mesh was rewritten"
    );
}

#[test]
fn a_lattice_moving_through_a_still_mesh_deforms_it_by_where_it_sits() {
    let mut app = headless_app();
    let source = add_mesh(&mut app, sphere());
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2))
                .with_frame(FfdFrame::EntityTransform)
                .with_outside(FfdOutside::Unaffected),
            Transform::from_scale(Vec3::splat(1.0)),
        ))
        .id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), FfdTarget(lattice)))
        .id();
    app.update();
    // Squeeze the middle layer of the cube towards its axis.
    for i in 0..3 {
        for k in 0..3 {
            let ijk = UVec3::new(i, 1, k);
            let e = control_point(&mut app, lattice, ijk);
            let mut t = app.world_mut().get_mut::<Transform>(e).unwrap();
            t.translation.x *= 0.3;
            t.translation.z *= 0.3;
        }
    }
    app.update();
    let rest = positions(&app, &source);
    let handle = mesh_handle(&app, mesh);
    for x in [-2.0f32, -0.7, 0.0, 0.6, 3.0] {
        app.world_mut()
            .get_mut::<Transform>(lattice)
            .unwrap()
            .translation = Vec3::new(x, 0.2, 0.0);
        app.update();
        let got = positions(&app, &handle);
        let expected = predicted(&app, lattice, mesh, &rest);
        let d = max_distance(&got, &expected);
        assert!(d < 1e-4, "lattice at x = {x}: off by {d}");
    }
    // Out of the lattice with `Unaffected`: the mesh is exactly at rest again.
    assert_eq!(positions(&app, &handle), rest);
}

#[test]
fn a_point_offset_from_rest_does_not_depend_on_where_the_lattice_is() {
    let mut app = headless_app();
    let make = |app: &mut App, t: Transform| {
        app.world_mut()
            .spawn((
                FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::EntityTransform),
                t,
            ))
            .id()
    };
    let a = make(&mut app, Transform::default());
    let b = make(
        &mut app,
        Transform::from_xyz(5.0, -3.0, 2.0).with_rotation(Quat::from_rotation_x(1.0)),
    );
    app.update();
    for l in [a, b] {
        move_point(&mut app, l, UVec3::new(1, 1, 1), Vec3::new(0.1, 0.2, -0.1));
    }
    app.update();
    let pa = FfdPose::capture(lattice_state(&app, a).control_lattice().unwrap());
    let pb = FfdPose::capture(lattice_state(&app, b).control_lattice().unwrap());
    assert_eq!(pa, pb);
    assert_eq!(pa.offsets[13], [0.1, 0.2, -0.1]);
}

#[test]
fn poses_round_trip_through_ron_and_survive_rescaling() {
    let mut app = headless_app();
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::new(1, 2, 1)).with_frame(FfdFrame::Explicit {
                origin: Vec3::ZERO,
                s: Vec3::X * 2.0,
                t: Vec3::Y * 4.0,
                u: Vec3::Z,
            }),
            Transform::default(),
        ))
        .id();
    app.update();
    move_point(
        &mut app,
        lattice,
        UVec3::new(1, 2, 1),
        Vec3::new(1.0, -2.0, 0.5),
    );
    app.update();
    let pose = FfdPose::capture(lattice_state(&app, lattice).control_lattice().unwrap());
    assert_eq!(pose.offsets[pose.offsets.len() - 1], [0.5, -0.5, 0.5]);
    let text = pose.to_ron();
    assert_eq!(FfdPose::from_ron(&text).unwrap(), pose);
    // Halfway to rest.
    let half = pose.lerp(&FfdPose::rest(UVec3::new(1, 2, 1)), 0.5).unwrap();
    assert_eq!(half.offsets[half.offsets.len() - 1], [0.25, -0.25, 0.25]);
    // The same pose on a lattice twice the size moves the point twice as far.
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .frame = FfdFrame::Explicit {
        origin: Vec3::ZERO,
        s: Vec3::X * 4.0,
        t: Vec3::Y * 8.0,
        u: Vec3::Z * 2.0,
    };
    app.update();
    app.world_mut().trigger(FfdApplyPose {
        entity: lattice,
        pose: pose.clone(),
    });
    app.update();
    let e = control_point(&mut app, lattice, UVec3::new(1, 2, 1));
    let at = app.world().get::<Transform>(e).unwrap().translation;
    assert_eq!(at, Vec3::new(4.0, 8.0, 2.0) + Vec3::new(2.0, -4.0, 1.0));
    // A pose for other divisions is refused and changes nothing.
    app.world_mut().trigger(FfdApplyPose {
        entity: lattice,
        pose: FfdPose::rest(UVec3::splat(3)),
    });
    app.update();
    assert_eq!(app.world().get::<Transform>(e).unwrap().translation, at);
}

#[test]
fn a_spring_lattice_wobbles_when_its_entity_jumps_and_settles_exactly() {
    let mut app = headless_app();
    app.insert_resource(bevy::time::TimeUpdateStrategy::ManualDuration(
        std::time::Duration::from_secs_f32(1.0 / 60.0),
    ));
    let source = add_mesh(&mut app, sphere());
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)),
            FfdSpring::new(200.0, 8.0).standing(),
            Transform::default(),
        ))
        .id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), FfdTarget(lattice), ChildOf(lattice)))
        .id();
    app.update();
    app.update();
    let rest = positions(&app, &source);
    let handle = mesh_handle(&app, mesh);
    assert_eq!(positions(&app, &handle), rest);
    // The lattice (carrying its mesh) jumps up: its points lag behind in world space.
    app.world_mut()
        .get_mut::<Transform>(lattice)
        .unwrap()
        .translation
        .y += 1.0;
    let mut max_stretch = 0.0f32;
    for _ in 0..600 {
        app.update();
        max_stretch = max_stretch.max(max_distance(&positions(&app, &handle), &rest));
        // It stands on its bottom layer: those points follow exactly.
        let state = lattice_state(&app, lattice);
        let (eff, control) = (state.lattice().unwrap(), state.control_lattice().unwrap());
        for i in (0..eff.point_count()).filter(|i| eff.ijk_of(*i).y == 0) {
            assert_eq!(eff.points()[i], control.points()[i]);
        }
    }
    assert!(max_stretch > 0.2, "no wobble: {max_stretch}");
    assert!(!app.world().get::<FfdSpring>(lattice).unwrap().is_moving());
    assert_eq!(positions(&app, &handle), rest, "settled exactly at rest");
}

#[test]
fn a_clip_moves_control_points_and_the_mesh_shows_it_in_the_same_frame() {
    use bevy::animation::{AnimatedBy, AnimationTargetId, animated_field};
    let mut app = headless_app_with(bevy::animation::AnimationPlugin);
    app.insert_resource(bevy::time::TimeUpdateStrategy::ManualDuration(
        std::time::Duration::from_secs_f32(0.25),
    ));
    let source = add_mesh(&mut app, sphere());
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(1)).with_frame(FfdFrame::EntityTransform),
            Transform::from_scale(Vec3::splat(3.0)),
        ))
        .id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), FfdTarget(lattice)))
        .id();
    app.update();
    // The top-right corner rises from rest by 0.5 over one second (lattice space).
    let corner = UVec3::new(1, 1, 1);
    let name = FfdControlPoint::name(corner);
    let mut clip = AnimationClip::default();
    clip.add_curve_to_target(
        AnimationTargetId::from_name(&name),
        AnimatableCurve::new(
            animated_field!(Transform::translation),
            AnimatableKeyframeCurve::new([
                (0.0, Vec3::splat(0.5)),
                (1.0, Vec3::new(0.5, 1.0, 0.5)),
            ])
            .unwrap(),
        ),
    );
    let clip = app
        .world_mut()
        .resource_mut::<Assets<AnimationClip>>()
        .add(clip);
    let (graph, node) = AnimationGraph::from_clip(clip);
    let graph = app
        .world_mut()
        .resource_mut::<Assets<AnimationGraph>>()
        .add(graph);
    let mut player = AnimationPlayer::default();
    player.play(node);
    app.world_mut()
        .entity_mut(lattice)
        .insert((player, AnimationGraphHandle(graph)));
    let point = control_point(&mut app, lattice, corner);
    app.world_mut()
        .entity_mut(point)
        .insert((AnimationTargetId::from_name(&name), AnimatedBy(lattice)));
    let rest = positions(&app, &source);
    for _ in 0..3 {
        app.update();
        let at = app.world().get::<Transform>(point).unwrap().translation;
        let state = lattice_state(&app, lattice).control_lattice().unwrap();
        assert_eq!(state.point(corner), at, "the lattice saw this frame's pose");
        let got = positions(&app, &mesh_handle(&app, mesh));
        let d = max_distance(&got, &predicted(&app, lattice, mesh, &rest));
        assert!(d < 1e-4, "off by {d}");
    }
    let at = app.world().get::<Transform>(point).unwrap().translation;
    assert!(at.y > 0.55, "the clip did not play: {at}");
    let _ = app.world().get::<FfdMeshState>(mesh).unwrap();
}

#[test]
fn a_pose_file_loads_through_the_asset_server() {
    let dir = std::env::temp_dir().join(format!("bevy_ffd_poses_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut pose = FfdPose::rest(UVec3::splat(1));
    pose.offsets[7] = [0.25, -0.5, 0.125];
    std::fs::write(dir.join("corner.pose.ron"), pose.to_ron()).unwrap();
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin {
            file_path: dir.to_string_lossy().into_owned(),
            ..default()
        },
        bevy::mesh::MeshPlugin,
        TransformPlugin,
        FfdPlugin::default(),
    ));
    app.finish();
    let handle: Handle<FfdPose> = app
        .world()
        .resource::<AssetServer>()
        .load("corner.pose.ron");
    for _ in 0..200 {
        app.update();
        if app.world().resource::<Assets<FfdPose>>().contains(&handle) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let loaded = app
        .world()
        .resource::<Assets<FfdPose>>()
        .get(&handle)
        .cloned();
    assert_eq!(loaded, Some(pose));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn drawing_a_lattice_never_touches_its_meshes() {
    let mut app = headless_app_with((bevy::gizmos::GizmoPlugin, FfdGizmoPlugin));
    let source = add_mesh(&mut app, sphere());
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
    app.world_mut().spawn((Mesh3d(source), FfdTarget(lattice)));
    app.update();
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.3));
    app.update();
    app.world_mut().resource_mut::<ModifiedMeshes>().0 = 0;
    let version = lattice_state(&app, lattice).version();
    for on in [true, false, true] {
        if on {
            app.world_mut()
                .entity_mut(lattice)
                .insert(ShowFfdLattice::default());
        } else {
            app.world_mut()
                .entity_mut(lattice)
                .remove::<ShowFfdLattice>();
        }
        app.update();
    }
    assert_eq!(app.world().resource::<ModifiedMeshes>().0, 0);
    assert_eq!(lattice_state(&app, lattice).version(), version);
}

/// A lattice inside its own target's hierarchy: the markers a game puts on its control
/// points (a `Mesh3d` each) are never bound, though they sit below the target.
#[test]
fn control_point_markers_below_a_target_are_not_deformed() {
    let mut app = headless_app();
    let ball = add_mesh(&mut app, sphere());
    let marker = add_mesh(&mut app, sphere());
    let root = app.world_mut().spawn(Mesh3d(ball)).id();
    let lattice = app
        .world_mut()
        .spawn((FfdLattice::new(UVec3::splat(2)), ChildOf(root)))
        .id();
    app.world_mut().entity_mut(root).insert(FfdTarget(lattice));
    app.update();
    let points: Vec<Entity> = app.world().get::<Children>(lattice).unwrap().to_vec();
    assert_eq!(points.len(), 27);
    for p in &points {
        app.world_mut()
            .entity_mut(*p)
            .insert(Mesh3d(marker.clone()));
    }
    app.update();
    app.update();
    assert!(
        app.world().get::<FfdMeshState>(root).is_some(),
        "the target is bound"
    );
    for p in &points {
        assert!(
            app.world().get::<FfdMeshState>(*p).is_none(),
            "a control point was bound"
        );
    }
}
