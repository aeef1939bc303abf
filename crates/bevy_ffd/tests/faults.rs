//! Defects found by a fault-injection run (issue "Problems a game can see"): each test
//! failed before its fix. They check behaviour only; `problems.rs` checks what is
//! reported.

use bevy::mesh::Mesh3d;
use bevy::prelude::*;
use bevy_ffd::FfdMeshState;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;

/// A 2×2×2 lattice at the origin and a sphere bound to it (two frames run).
fn bound(app: &mut App) -> (Entity, Entity, Handle<Mesh>) {
    bound_sphere(app, FfdLattice::new(UVec3::splat(2)))
}

/// Control-point positions by index, read from the entities.
fn point_positions(app: &mut App, lattice: Entity) -> Vec<(UVec3, Vec3)> {
    let mut q = app
        .world_mut()
        .query::<(&FfdControlPoint, &ChildOf, &Transform)>();
    let mut out: Vec<(UVec3, Vec3)> = q
        .iter(app.world())
        .filter(|(_, c, _)| c.parent() == lattice)
        .map(|(p, _, t)| (p.index, t.translation))
        .collect();
    out.sort_by_key(|(i, _)| (i.x, i.y, i.z)); // the flat order: k fastest
    out
}

#[test]
fn removing_ffd_lattice_gives_the_meshes_their_own_mesh_back_and_re_adding_binds_again() {
    let mut app = headless_app();
    let (lattice, mesh, source) = bound(&mut app);
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    app.update();
    assert_ne!(mesh_handle(&app, mesh), source);
    app.world_mut().entity_mut(lattice).remove::<FfdLattice>();
    app.update();
    assert_eq!(
        mesh_handle(&app, mesh),
        source,
        "frozen on the deformed copy"
    );
    assert!(app.world().get::<FfdMeshState>(mesh).is_none());
    // The target still names it: it binds again when it is a lattice again, and its
    // control points (still its children) deform the mesh.
    app.world_mut()
        .entity_mut(lattice)
        .insert(FfdLattice::new(UVec3::splat(2)));
    app.update();
    app.update();
    assert!(app.world().get::<FfdMeshState>(mesh).is_some());
    assert_ne!(mesh_handle(&app, mesh), source);
    move_point(&mut app, lattice, UVec3::ZERO, Vec3::splat(-0.3));
    app.update();
    let got = positions(&app, &mesh_handle(&app, mesh));
    let rest = positions(&app, &source);
    assert!(max_distance(&got, &predicted(&app, lattice, mesh, &rest)) < 1e-4);
    assert!(max_distance(&got, &rest) > 0.05);
}

#[test]
fn a_copy_whose_data_the_renderer_took_is_refused_without_a_panic() {
    let mut app = headless_app();
    let (lattice, mesh, _) = bound(&mut app);
    let copy = mesh_handle(&app, mesh);
    let taken = app
        .world_mut()
        .resource_mut::<Assets<Mesh>>()
        .get_mut(&copy)
        .unwrap()
        .take_gpu_data();
    assert!(taken.is_ok());
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    app.update(); // panicked in `contains_attribute`
    app.update();
    assert_eq!(mesh_handle(&app, mesh), copy, "left as it was");
}

#[test]
fn a_target_that_names_an_entity_before_it_is_a_lattice_binds_when_it_becomes_one() {
    let mut app = headless_app();
    let source = add_mesh(&mut app, sphere());
    let later = app.world_mut().spawn(Transform::default()).id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), FfdTarget(later)))
        .id();
    app.update();
    app.update();
    assert!(app.world().get::<FfdMeshState>(mesh).is_none());
    app.world_mut()
        .entity_mut(later)
        .insert(FfdLattice::new(UVec3::splat(2)));
    app.update();
    app.update();
    let state = app.world().get::<FfdMeshState>(mesh).expect("never bound");
    assert_eq!(state.lattice(), later);
    move_point(&mut app, later, UVec3::splat(2), Vec3::splat(0.4));
    app.update();
    let got = positions(&app, &mesh_handle(&app, mesh));
    let rest = positions(&app, &source);
    assert!(max_distance(&got, &predicted(&app, later, mesh, &rest)) < 1e-4);
    assert!(max_distance(&got, &rest) > 0.05);
}

/// Despawns every new lattice from a user system in `FfdSystems::Layout`: the frame the
/// plugin spawns their points.
fn despawn_new_lattices(mut commands: Commands, lattices: Query<Entity, Added<FfdLattice>>) {
    for e in &lattices {
        commands.entity(e).despawn();
    }
}

#[test]
fn a_lattice_despawned_in_the_frame_its_points_are_spawned_leaves_no_orphans() {
    // Before and after the plugin's own system (the order within a set is free).
    for user_first in [true, false] {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, AssetPlugin::default()))
            .add_plugins((bevy::mesh::MeshPlugin, TransformPlugin));
        let user = despawn_new_lattices.in_set(FfdSystems::Layout);
        if user_first {
            app.add_systems(PostUpdate, user);
            app.add_plugins(FfdPlugin::default());
        } else {
            app.add_plugins(FfdPlugin::default());
            app.add_systems(PostUpdate, user);
        }
        let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
        app.update();
        app.update();
        assert!(app.world().get_entity(lattice).is_err());
        let mut q = app
            .world_mut()
            .query_filtered::<Entity, With<FfdControlPoint>>();
        let points = q.iter(app.world()).count();
        assert_eq!(
            points, 0,
            "{points} orphan points (user system first: {user_first})"
        );
    }
}

#[test]
fn a_pose_with_bad_values_is_refused_whole_and_the_current_pose_kept() {
    let mut app = headless_app();
    let (lattice, _, _) = bound(&mut app);
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    app.update();
    let before = point_positions(&mut app, lattice);
    let good = FfdPose::rest(UVec3::splat(2));
    let mut nan = good.clone();
    nan.offsets[5] = [f32::NAN, 0.0, 0.0];
    let mut infinite = good.clone();
    infinite.offsets[0] = [0.0, f32::INFINITY, 0.0];
    let with_weights = |w: Vec<f32>| FfdPose {
        weights: Some(w),
        ..good.clone()
    };
    let mut zero = vec![1.0; 27];
    zero[3] = 0.0;
    let mut negative = vec![1.0; 27];
    negative[26] = -1.0;
    let mut nan_weight = vec![1.0; 27];
    nan_weight[13] = f32::NAN;
    let bad = [
        nan,
        infinite,
        with_weights(zero),
        with_weights(negative),
        with_weights(nan_weight),
        with_weights(vec![2.0, 2.0]), // 2 weights for 27 points
    ];
    for pose in bad {
        app.world_mut().trigger(FfdApplyPose {
            entity: lattice,
            pose: pose.clone(),
        });
        app.update();
        assert_eq!(point_positions(&mut app, lattice), before, "{pose:?}");
        let mut w = app.world_mut().query::<&FfdWeight>();
        assert!(w.iter(app.world()).all(|w| w.0 == 1.0), "{pose:?}");
    }
    // A good pose still applies.
    app.world_mut().trigger(FfdApplyPose {
        entity: lattice,
        pose: good,
    });
    app.update();
    let rest = lattice_state(&app, lattice)
        .control_lattice()
        .unwrap()
        .rest_points()
        .to_vec();
    let after: Vec<Vec3> = point_positions(&mut app, lattice)
        .iter()
        .map(|p| p.1)
        .collect();
    assert_eq!(after, rest);
}

#[test]
fn the_pose_error_names_the_real_mismatch() {
    let lattice = ffd_core::Lattice::new(
        ffd_core::Frame::new(Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z).unwrap(),
        UVec3::splat(2),
    )
    .unwrap();
    let mut short = FfdPose::rest(UVec3::splat(2));
    short.offsets.truncate(20);
    assert_eq!(
        short.positions(&lattice).unwrap_err().to_string(),
        "the pose has 20 offsets, the lattice 27 control points"
    );
    assert_eq!(
        FfdPose::rest(UVec3::splat(3))
            .positions(&lattice)
            .unwrap_err()
            .to_string(),
        "a pose for divisions [3, 3, 3] does not fit a lattice with divisions [2, 2, 2]"
    );
}

/// A spring lattice carrying a sphere, settled, then its entity jumps by 1 along y.
fn jumping_spring(spring: FfdSpring) -> (App, Entity, Handle<Mesh>, Vec<Vec3>) {
    let mut app = headless_app();
    app.insert_resource(bevy::time::TimeUpdateStrategy::ManualDuration(
        std::time::Duration::from_secs_f32(1.0 / 60.0),
    ));
    let source = add_mesh(&mut app, sphere());
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)),
            spring,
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
    app.world_mut()
        .get_mut::<Transform>(lattice)
        .unwrap()
        .translation
        .y += 1.0;
    (app, lattice, handle, rest)
}

#[test]
fn a_spring_with_nan_or_negative_values_is_refused_and_the_mesh_follows_its_lattice() {
    for (k, c) in [
        (f32::NAN, 6.0),
        (150.0, f32::NAN),
        (-150.0, 6.0),
        (150.0, -1.0),
    ] {
        let (mut app, lattice, handle, rest) = jumping_spring(FfdSpring::new(k, c));
        app.update();
        // Refused springs are no springs: the mesh, a child of the lattice, moved with
        // it and shows its rest shape (it lagged behind forever, or oscillated, before).
        assert_eq!(positions(&app, &handle), rest, "k {k}, c {c}");
        let state = lattice_state(&app, lattice);
        assert_eq!(
            state.lattice().unwrap().points(),
            state.control_lattice().unwrap().points()
        );
    }
}

#[test]
fn a_spring_beyond_the_stable_limit_stays_bounded_and_settles() {
    for (k, c) in [
        (1.0e6, 0.0),
        (1.0e6, 20.0),
        (100.0, 1000.0),
        (f32::MAX, f32::MAX),
    ] {
        let (mut app, lattice, handle, rest) = jumping_spring(FfdSpring::new(k, c));
        let mut worst = 0.0f32;
        for _ in 0..600 {
            app.update();
            worst = worst.max(max_distance(&positions(&app, &handle), &rest));
        }
        // The jump is 1: a spring lags by at most that, plus the integrator's overshoot
        // (at most 16 %); it went to 1e32.
        assert!(worst <= 1.16, "k {k}, c {c}: lagged by {worst}");
        if c > 0.0 && c <= 100.0 {
            let spring = app.world().get::<FfdSpring>(lattice).unwrap();
            assert!(!spring.is_moving(), "k {k}, c {c}: never settled");
            assert_eq!(positions(&app, &handle), rest);
        }
    }
}

/// A spring of stiffness 1e30, clamped (to 2.36e8, damping 6), had not come to rest
/// after 8 s although damping 6 shrinks its motion by e⁻²⁴ in that time: its velocity
/// stayed at ω times f32's resolution of the position, above the fixed bound (issue
/// "Faults in the new surfaces", item 11).
#[test]
fn a_clamped_stiff_spring_comes_to_rest_as_its_damping_says() {
    for (k, c) in [(1.0e30, 6.0), (1.0e12, 6.0), (150.0, 6.0)] {
        let (mut app, lattice, handle, rest) = jumping_spring(FfdSpring::new(k, c));
        for _ in 0..480 {
            app.update();
        }
        let spring = app.world().get::<FfdSpring>(lattice).unwrap();
        assert!(!spring.is_moving(), "k {k}, c {c}: still moving after 8 s");
        assert_eq!(positions(&app, &handle), rest, "k {k}");
    }
}

#[test]
fn a_scene_lattice_with_a_missing_a_duplicated_and_a_stray_point_keeps_the_valid_offsets() {
    let mut app = headless_app();
    let frame = FfdFrame::Explicit {
        origin: Vec3::ZERO,
        s: Vec3::X,
        t: Vec3::Y,
        u: Vec3::Z,
    };
    let lattice = app
        .world_mut()
        .spawn(FfdLattice::new(UVec3::splat(2)).with_frame(frame))
        .id();
    // As a scene would bring it: every point with an offset, but (1,1,1) missing, (0,0,0)
    // twice, and a point (3,0,0) beyond the 2×2×2 lattice.
    let offset = |i: UVec3| Vec3::new(0.01 * i.x as f32, 0.02 * i.y as f32, -0.03 * i.z as f32);
    let rest = |i: UVec3| i.as_vec3() * 0.5;
    let mut spawn = |i: UVec3| {
        app.world_mut()
            .spawn((
                FfdControlPoint { index: i },
                Transform::from_translation(rest(i) + offset(i) + 0.1),
                ChildOf(lattice),
            ))
            .id()
    };
    let mut kept = Vec::new();
    for k in 0..3 {
        for j in 0..3 {
            for i in 0..3 {
                let ijk = UVec3::new(i, j, k);
                if ijk != UVec3::ONE {
                    kept.push(ijk);
                    spawn(ijk);
                }
            }
        }
    }
    let duplicate = spawn(UVec3::ZERO);
    let stray = spawn(UVec3::new(3, 0, 0));
    app.update();
    app.update();
    // The second (0,0,0) is the duplicate.
    assert!(
        app.world().get_entity(duplicate).is_err(),
        "the duplicate stays"
    );
    assert!(app.world().get_entity(stray).is_err(), "the stray stays");
    let points = point_positions(&mut app, lattice);
    assert_eq!(points.len(), 27);
    for (ijk, at) in points {
        let want = if ijk == UVec3::ONE {
            rest(ijk) // respawned at rest
        } else {
            rest(ijk) + offset(ijk) + 0.1
        };
        assert_eq!(at, want, "{ijk}");
    }
    // The lattice deforms with those offsets.
    let control = lattice_state(&app, lattice).control_lattice().unwrap();
    assert_eq!(control.points()[0], rest(UVec3::ZERO) + 0.1);
}

#[test]
fn a_lattice_with_a_visible_child_gives_it_what_b0004_checks() {
    let mut app = headless_app();
    let source = add_mesh(&mut app, sphere());
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(1))).id();
    app.world_mut().spawn((
        Mesh3d(source),
        Visibility::default(),
        FfdTarget(lattice),
        ChildOf(lattice),
    ));
    app.update();
    // Bevy's B0004 warns when a child with InheritedVisibility has a parent without it.
    assert!(app.world().get::<InheritedVisibility>(lattice).is_some());
    assert!(app.world().get::<Visibility>(lattice).is_some());
}

#[test]
fn the_pose_asset_is_registered_whatever_the_plugin_order() {
    for ffd_first in [true, false] {
        let mut app = App::new();
        if ffd_first {
            app.add_plugins(FfdPlugin::default());
            app.add_plugins((
                MinimalPlugins,
                AssetPlugin::default(),
                bevy::mesh::MeshPlugin,
            ));
        } else {
            app.add_plugins((
                MinimalPlugins,
                AssetPlugin::default(),
                bevy::mesh::MeshPlugin,
            ));
            app.add_plugins(FfdPlugin::default());
        }
        app.add_plugins(TransformPlugin);
        app.finish();
        app.cleanup();
        // Panicked ("the asset type has not been initialized") with the plugin first.
        let handle: Handle<FfdPose> = app
            .world()
            .resource::<AssetServer>()
            .load("no_such_file.pose.ron");
        assert!(
            app.world().contains_resource::<Assets<FfdPose>>(),
            "{ffd_first}"
        );
        drop(handle);
        app.update();
    }
}
