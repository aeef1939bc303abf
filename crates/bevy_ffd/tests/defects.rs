//! Defects found by trying the plugin as a new user would and under injected faults, and
//! settings each checked against `ffd_core`'s own prediction.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Mesh3d, MeshVertexAttribute, VertexAttributeValues, VertexFormat};
use bevy::prelude::*;
use bevy_ffd::FfdMeshState;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;

/// A lattice at the origin and a sphere bound to it (two frames run).
fn bound(app: &mut App, lattice: FfdLattice, mesh: Mesh) -> (Entity, Entity, Handle<Mesh>) {
    let source = add_mesh(app, mesh);
    let lattice = app.world_mut().spawn(lattice).id();
    let mesh = app
        .world_mut()
        .spawn((
            Mesh3d(source.clone()),
            Transform::from_xyz(0.1, 0.2, 0.0).with_scale(Vec3::new(1.0, 0.8, 1.2)),
            FfdTarget(lattice),
        ))
        .id();
    app.update();
    app.update();
    (lattice, mesh, source)
}

fn assert_predicted(app: &App, lattice: Entity, mesh: Entity, source: &Handle<Mesh>) {
    let rest = positions(app, source);
    let got = positions(app, &mesh_handle(app, mesh));
    let d = max_distance(&got, &predicted(app, lattice, mesh, &rest));
    assert!(d < 1e-4, "off by {d}");
    assert!(max_distance(&got, &rest) > 1e-2, "nothing moved");
}

#[test]
fn reset_respawns_despawned_points_and_returns_exactly_to_rest() {
    let mut app = headless_app();
    let (lattice, mesh, source) = bound(&mut app, FfdLattice::new(UVec3::splat(2)), sphere());
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    app.update();
    let cp = control_point(&mut app, lattice, UVec3::splat(2));
    app.world_mut().entity_mut(cp).despawn();
    app.update();
    app.world_mut().trigger(FfdReset { entity: lattice });
    app.update();
    assert_eq!(
        positions(&app, &mesh_handle(&app, mesh)),
        positions(&app, &source)
    );
    let respawned = control_point(&mut app, lattice, UVec3::splat(2));
    assert_ne!(respawned, cp);
    assert_eq!(
        app.world().get::<Name>(respawned).unwrap().as_str(),
        "P[2,2,2]"
    );
}

#[test]
fn the_copy_stays_editable_whatever_the_source_usage() {
    let mut app = headless_app();
    let mut mesh = sphere();
    mesh.asset_usage = RenderAssetUsages::RENDER_WORLD;
    let (lattice, e, source) = bound(&mut app, FfdLattice::new(UVec3::splat(2)), mesh);
    let copy = mesh_handle(&app, e);
    let usage = app
        .world()
        .resource::<Assets<Mesh>>()
        .get(&copy)
        .unwrap()
        .asset_usage;
    assert_eq!(
        usage,
        RenderAssetUsages::MAIN_WORLD | RenderAssetUsages::RENDER_WORLD
    );
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    app.update();
    assert_predicted(&app, lattice, e, &source);
}

#[test]
fn a_nan_strength_keeps_the_last_shape_until_it_is_fixed() {
    let mut app = headless_app();
    let (lattice, e, source) = bound(&mut app, FfdLattice::new(UVec3::splat(2)), sphere());
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    app.update();
    let good = positions(&app, &mesh_handle(&app, e));
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .strength = f32::NAN;
    app.update();
    move_point(&mut app, lattice, UVec3::ZERO, Vec3::splat(-0.2));
    app.update();
    assert_eq!(positions(&app, &mesh_handle(&app, e)), good);
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .strength = 1.0;
    app.update();
    assert_predicted(&app, lattice, e, &source);
}

#[test]
fn a_mesh_with_a_nan_vertex_binds_once_fixed() {
    let mut app = headless_app();
    let mut mesh = sphere();
    if let Some(VertexAttributeValues::Float32x3(p)) = mesh.attribute_mut(Mesh::ATTRIBUTE_POSITION)
    {
        p[3] = [f32::NAN, 0.0, 0.0];
    }
    let (lattice, e, source) = bound(&mut app, FfdLattice::new(UVec3::splat(2)), mesh);
    assert_eq!(mesh_handle(&app, e), source);
    assert!(app.world().get::<FfdMeshState>(e).is_none());
    // The user repairs the asset: the mesh binds.
    let fixed = sphere();
    *app.world_mut()
        .resource_mut::<Assets<Mesh>>()
        .get_mut(&source)
        .unwrap() = fixed;
    app.update(); // the asset event is sent at the end of this frame
    app.update();
    assert!(app.world().get::<FfdMeshState>(e).is_some());
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    app.update();
    assert_predicted(&app, lattice, e, &source);
}

#[test]
fn normals_in_another_format_are_left_alone_and_positions_deform() {
    let mut app = headless_app();
    let mut mesh = sphere();
    let n = mesh.count_vertices();
    mesh.remove_attribute(Mesh::ATTRIBUTE_NORMAL);
    mesh.remove_attribute(Mesh::ATTRIBUTE_TANGENT);
    let odd_normals = MeshVertexAttribute::new("Vertex_Normal", 1, VertexFormat::Float32x2);
    mesh.insert_attribute(odd_normals, vec![[0.5f32, 0.25]; n]);
    let odd_tangents = MeshVertexAttribute::new("Vertex_Tangent", 3, VertexFormat::Float32x3);
    mesh.insert_attribute(odd_tangents, vec![[1.0f32, 0.0, 0.0]; n]);
    let (lattice, e, source) = bound(&mut app, FfdLattice::new(UVec3::splat(2)), mesh);
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    app.update();
    assert_predicted(&app, lattice, e, &source);
    let copy = mesh_handle(&app, e);
    let m = app.world().resource::<Assets<Mesh>>().get(&copy).unwrap();
    assert_eq!(
        m.attribute(Mesh::ATTRIBUTE_NORMAL),
        Some(&VertexAttributeValues::Float32x2(vec![[0.5, 0.25]; n]))
    );
}

/// A user system that unbinds, in every way, in the frame the target is first bound.
#[test]
fn unbinding_in_the_frame_of_binding_leaves_nothing_behind() {
    #[derive(Resource)]
    struct Victims(Entity, Entity, Entity);
    let mut app = headless_app();
    let source = add_mesh(&mut app, sphere());
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
    let doomed_lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
    let target = |app: &mut App, l| {
        app.world_mut()
            .spawn((Mesh3d(source.clone()), FfdTarget(l)))
            .id()
    };
    let despawned = target(&mut app, lattice);
    let removed = target(&mut app, lattice);
    let orphan = target(&mut app, doomed_lattice);
    app.insert_resource(Victims(despawned, removed, doomed_lattice));
    app.add_systems(
        PostUpdate,
        (|v: Res<Victims>, mut commands: Commands, mut done: Local<bool>| {
            if !*done {
                *done = true;
                commands.entity(v.0).despawn();
                commands.entity(v.1).remove::<FfdTarget>();
                commands.entity(v.2).despawn();
            }
        })
        .after(FfdSystems::Track)
        .before(FfdSystems::Deform),
    );
    for _ in 0..3 {
        app.update();
    }
    assert!(app.world().get_entity(despawned).is_err());
    assert!(app.world().get_entity(doomed_lattice).is_err());
    for e in [removed, orphan] {
        assert!(app.world().get::<FfdMeshState>(e).is_none());
        assert_eq!(mesh_handle(&app, e), source);
    }
}

#[test]
fn a_removed_copy_is_made_again() {
    let mut app = headless_app();
    let (lattice, e, source) = bound(&mut app, FfdLattice::new(UVec3::splat(2)), sphere());
    let copy = mesh_handle(&app, e);
    app.world_mut().resource_mut::<Assets<Mesh>>().remove(&copy);
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    app.update();
    app.update();
    assert_ne!(mesh_handle(&app, e), copy);
    assert_predicted(&app, lattice, e, &source);
}

#[test]
fn a_child_re_parented_away_gets_its_mesh_back() {
    let mut app = headless_app();
    let source = add_mesh(&mut app, sphere());
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
    let root = app
        .world_mut()
        .spawn((Transform::default(), FfdTarget(lattice)))
        .id();
    let child = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), ChildOf(root)))
        .id();
    app.update();
    app.update();
    assert!(app.world().get::<FfdMeshState>(child).is_some());
    let elsewhere = app.world_mut().spawn(Transform::default()).id();
    app.world_mut().entity_mut(child).insert(ChildOf(elsewhere));
    app.update();
    assert!(app.world().get::<FfdMeshState>(child).is_none());
    assert_eq!(mesh_handle(&app, child), source);
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    app.update();
    assert_eq!(
        positions(&app, &mesh_handle(&app, child)),
        positions(&app, &source)
    );
}

#[test]
fn swapping_the_mesh_deforms_the_new_one_and_unbinding_keeps_the_users_handle() {
    let mut app = headless_app();
    let (lattice, e, old) = bound(&mut app, FfdLattice::new(UVec3::splat(2)), sphere());
    let old_rest = positions(&app, &old);
    // A new, smaller mesh: it deforms; the old source is untouched.
    let new = add_mesh(&mut app, Sphere::new(0.5).mesh().uv(16, 8));
    app.world_mut().entity_mut(e).insert(Mesh3d(new.clone()));
    app.update();
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    app.update();
    assert_predicted(&app, lattice, e, &new);
    assert_eq!(positions(&app, &old), old_rest);
    // A mesh still loading, then unbinding: the user's current handle stays.
    let loading = app.world().resource::<Assets<Mesh>>().reserve_handle();
    app.world_mut()
        .entity_mut(e)
        .insert(Mesh3d(loading.clone()));
    app.update();
    app.world_mut().entity_mut(e).remove::<FfdTarget>();
    app.update();
    assert_eq!(mesh_handle(&app, e), loading);
}

#[test]
fn entity_transform_frames_weights_outside_policies_and_bsplines_match_ffd_core() {
    let cases = [
        FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::EntityTransform),
        FfdLattice::new(UVec3::new(3, 2, 4)).with_basis(FfdBasis::BSpline { degree: 2 }),
        FfdLattice::new(UVec3::splat(2))
            .with_frame(FfdFrame::Explicit {
                origin: Vec3::splat(-1.0),
                s: Vec3::X * 2.0,
                t: Vec3::Y * 2.0,
                u: Vec3::Z * 2.0,
            })
            .with_outside(FfdOutside::Unaffected),
    ];
    for (n, settings) in cases.into_iter().enumerate() {
        let mut app = headless_app();
        let (lattice, e, source) = bound(&mut app, settings, sphere());
        if n == 0 {
            *app.world_mut().get_mut::<Transform>(lattice).unwrap() =
                Transform::from_scale(Vec3::new(2.5, 2.0, 3.0))
                    .with_rotation(Quat::from_rotation_y(0.3));
            app.update();
        }
        move_point(
            &mut app,
            lattice,
            UVec3::new(2, 2, 1),
            Vec3::new(0.3, 0.2, -0.1),
        );
        app.update();
        assert_predicted(&app, lattice, e, &source);
        // A NURBS weight: the rational map.
        let cp = control_point(&mut app, lattice, UVec3::new(1, 1, 1));
        app.world_mut().entity_mut(cp).insert(FfdWeight(4.0));
        app.update();
        assert_predicted(&app, lattice, e, &source);
        assert!(
            lattice_state(&app, lattice)
                .lattice()
                .unwrap()
                .weights()
                .is_some()
        );
    }
}

#[test]
fn positions_in_another_format_are_refused_and_the_mesh_is_left_alone() {
    let mut app = headless_app();
    let mut mesh = Mesh::new(
        bevy::mesh::PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    );
    let flat_positions = MeshVertexAttribute::new("Vertex_Position", 0, VertexFormat::Float32x2);
    mesh.insert_attribute(flat_positions, vec![[0.0f32, 0.0], [1.0, 0.0], [0.0, 1.0]]);
    let (lattice, e, source) = bound(&mut app, FfdLattice::new(UVec3::splat(1)), mesh);
    move_point(&mut app, lattice, UVec3::splat(1), Vec3::splat(0.4));
    app.update();
    assert!(app.world().get::<FfdMeshState>(e).is_none());
    assert_eq!(mesh_handle(&app, e), source);
    let m = app.world().resource::<Assets<Mesh>>().get(&source).unwrap();
    assert_eq!(
        m.attribute(Mesh::ATTRIBUTE_POSITION),
        Some(&VertexAttributeValues::Float32x2(vec![
            [0.0, 0.0],
            [1.0, 0.0],
            [0.0, 1.0]
        ]))
    );
}
