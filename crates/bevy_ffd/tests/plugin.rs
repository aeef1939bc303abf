//! Headless tests of the plugin's deformation: MinimalPlugins + assets + meshes +
//! transforms, no window, no GPU. Every expectation comes from `ffd_core` evaluated on
//! its own (see `bevy_ffd::testing::predicted`).

use bevy::camera::primitives::Aabb;
use bevy::mesh::{Mesh3d, VertexAttributeValues};
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{FfdMeshState, FfdStats};

fn app() -> App {
    headless_app()
}

/// A lattice with a bound sphere at a moved, rotated, non-uniformly scaled transform.
fn scene(app: &mut App, divisions: UVec3) -> (Entity, Entity, Handle<Mesh>) {
    let source = add_mesh(app, sphere());
    let lattice = app
        .world_mut()
        .spawn((FfdLattice::new(divisions), Transform::default()))
        .id();
    let transform = Transform::from_xyz(1.0, 2.0, -0.5)
        .with_rotation(Quat::from_euler(EulerRot::XYZ, 0.3, -0.7, 0.2))
        .with_scale(Vec3::new(1.5, 0.75, 1.0));
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), transform, FfdTarget(lattice)))
        .id();
    app.update();
    app.update();
    (lattice, mesh, source)
}

#[test]
fn spawning_a_lattice_spawns_its_control_points_at_the_rest_grid() {
    let mut app = app();
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::new(1, 2, 3)).with_frame(FfdFrame::Explicit {
                origin: Vec3::new(-1.0, 0.0, 2.0),
                s: Vec3::X * 2.0,
                t: Vec3::Y * 3.0,
                u: Vec3::Z * 6.0,
            }),
            Transform::default(),
        ))
        .id();
    app.update();
    let mut q = app
        .world_mut()
        .query::<(&FfdControlPoint, &Transform, &ChildOf, &Name)>();
    let points: Vec<_> = q
        .iter(app.world())
        .map(|(p, t, c, n)| (*p, t.translation, c.parent(), n.as_str().to_owned()))
        .collect();
    assert_eq!(points.len(), 2 * 3 * 4);
    for (p, at, parent, name) in points {
        assert_eq!(parent, lattice);
        let ijk = p.index;
        assert_eq!(name, format!("P[{},{},{}]", ijk.x, ijk.y, ijk.z));
        // Eq. (2): X0 + (i/l)S + (j/m)T + (k/n)U.
        let i = p.index.as_vec3() / Vec3::new(1.0, 2.0, 3.0);
        let expect = Vec3::new(-1.0, 0.0, 2.0) + Vec3::new(2.0 * i.x, 3.0 * i.y, 6.0 * i.z);
        assert!(
            (at - expect).length() < 1e-5,
            "{p:?} at {at}, expected {expect}"
        );
    }
}

#[test]
fn moving_a_control_point_deforms_the_mesh_as_ffd_core_predicts() {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, UVec3::new(1, 2, 3));
    let rest = positions(&app, &source);
    move_point(
        &mut app,
        lattice,
        UVec3::new(1, 2, 3),
        Vec3::new(0.5, 1.0, -0.3),
    );
    app.update();
    let handle = mesh_handle(&app, mesh);
    assert_ne!(handle, source, "the entity gets its own copy");
    let got = positions(&app, &handle);
    let expected = predicted(&app, lattice, mesh, &rest);
    let mut moved = 0;
    for ((r, g), expect) in rest.iter().zip(&got).zip(expected) {
        assert!((expect - *g).length() < 1e-4, "{g} vs {expect}");
        moved += usize::from((*g - *r).length() > 1e-3);
    }
    assert!(moved > rest.len() / 2, "only {moved} vertices moved");
}

#[test]
fn normals_stay_unit_length_and_follow_the_surface() {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, UVec3::splat(2));
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 2, 2),
        Vec3::new(1.0, 1.0, 0.0),
    );
    move_point(
        &mut app,
        lattice,
        UVec3::new(0, 1, 0),
        Vec3::new(0.0, -0.8, 0.4),
    );
    app.update();
    let handle = mesh_handle(&app, mesh);
    let n = normals(&app, &handle);
    assert!(n.iter().all(|n| (n.length() - 1.0).abs() < 1e-4));
    // Each normal is the cofactor transform of its rest normal by the literal f64
    // Jacobian (finite differences of eq. 3 as a full sum), seen from mesh space:
    // n' ∝ sign(det J)·J⁻ᵀ·n, signed, within 1e-4 rad.
    let l = lattice_state(&app, lattice).lattice().unwrap();
    let a = Mat3::from(mesh_to_lattice(&app, lattice, mesh).matrix3).as_dmat3();
    let to_lattice = mesh_to_lattice(&app, lattice, mesh);
    let rest = positions(&app, &source);
    let rest_normals = normals(&app, &source);
    let mut worst = 0.0f64;
    for ((x, n0), n1) in rest.iter().zip(&rest_normals).zip(&n) {
        let j = ffd_core::reference::literal::literal_jacobian(l, to_lattice.transform_point3(*x));
        let jm = a.inverse() * j * a;
        let want = jm.inverse().transpose() * n0.as_dvec3() * jm.determinant().signum();
        worst = worst.max(want.angle_between(n1.as_dvec3()));
    }
    assert!(worst < 1e-4, "normals off by {worst} rad");
}

#[test]
fn nothing_is_recomputed_when_nothing_moved() {
    let mut app = app();
    let (lattice, _, _) = scene(&mut app, UVec3::splat(3));
    move_point(&mut app, lattice, UVec3::ZERO, Vec3::ONE * 0.2);
    app.update();
    let version = lattice_state(&app, lattice).version();
    app.world_mut().resource_mut::<ModifiedMeshes>().0 = 0;
    let stats_tick = app.world().resource_ref::<FfdStats>().last_changed();
    for _ in 0..5 {
        app.update();
    }
    assert_eq!(
        app.world().resource::<ModifiedMeshes>().0,
        0,
        "a mesh asset was touched"
    );
    assert_eq!(
        app.world().resource_ref::<FfdStats>().last_changed(),
        stats_tick,
        "FfdStats was rewritten in idle frames"
    );
    assert_eq!(lattice_state(&app, lattice).version(), version);
    // One move is exactly one rewrite (exact normals fit the budget: no re-sum later).
    move_point(&mut app, lattice, UVec3::ZERO, Vec3::ONE * 0.1);
    app.update();
    assert_eq!(app.world().resource::<ModifiedMeshes>().0, 1);
    app.update();
    app.update();
    assert_eq!(app.world().resource::<ModifiedMeshes>().0, 1);
}

/// Idle frames after a settled one look at no mesh; each thing a mesh reads still
/// reaches it after them: the mesh moving through its lattice, the lattice moving, a
/// point moving, the mesh being unbound (`FfdStats::meshes_bound`).
#[test]
fn after_idle_frames_every_change_still_reaches_the_mesh() {
    let mut app = app();
    let (lattice, mesh, _) = scene(&mut app, UVec3::splat(3));
    move_point(&mut app, lattice, UVec3::ZERO, Vec3::ONE * 0.2);
    let settle = |app: &mut App| {
        for _ in 0..4 {
            app.update();
        }
    };
    let exact = |app: &App| {
        let state = app.world().get::<FfdMeshState>(mesh).unwrap();
        let want = predicted(app, lattice, mesh, state.rest_positions());
        let got = positions(app, state.deformed());
        max_distance(&got, &want)
    };
    settle(&mut app);
    assert!(exact(&app) < 1e-5);
    // The mesh moves through the lattice.
    app.world_mut()
        .get_mut::<Transform>(mesh)
        .unwrap()
        .translation
        .x += 0.3;
    app.update();
    assert!(exact(&app) < 1e-5, "mesh moved: {}", exact(&app));
    settle(&mut app);
    // The lattice moves (the mesh is not its child).
    app.world_mut()
        .get_mut::<Transform>(lattice)
        .unwrap()
        .rotate_y(0.4);
    app.update();
    assert!(exact(&app) < 1e-5, "lattice moved: {}", exact(&app));
    settle(&mut app);
    move_point(&mut app, lattice, UVec3::new(1, 2, 3), Vec3::Y * 0.3);
    app.update();
    assert!(exact(&app) < 1e-5, "point moved: {}", exact(&app));
    settle(&mut app);
    assert_eq!(app.world().resource::<FfdStats>().meshes_bound, 1);
    app.world_mut().entity_mut(mesh).remove::<FfdTarget>();
    app.update();
    app.update();
    assert_eq!(app.world().resource::<FfdStats>().meshes_bound, 0);
}

/// Drags one point for 20 frames and checks positions and normals every frame.
fn drag(app: &mut App, lattice: Entity, mesh: Entity, source: &Handle<Mesh>, exact: bool) {
    let rest = positions(app, source);
    let rest_normals = normals(app, source);
    for step in 0..20 {
        move_point(
            app,
            lattice,
            UVec3::new(3, 1, 2),
            Vec3::new(0.03, -0.02, 0.05),
        );
        app.update();
        let handle = mesh_handle(app, mesh);
        let got = positions(app, &handle);
        let d = max_distance(&got, &predicted(app, lattice, mesh, &rest));
        assert!(d < 1e-4, "step {step}: positions off by {d}");
        let expected_normals = predicted_normals(app, lattice, mesh, &rest, &rest_normals);
        let dn = max_distance(&normals(app, &handle), &expected_normals);
        let state = app.world().get::<FfdMeshState>(mesh).unwrap();
        if exact {
            assert!(state.is_exact(), "step {step}: normals lag");
            assert!(dn < 1e-4, "step {step}: normals off by {dn}");
        } else if step > 0 {
            assert!(!state.is_exact(), "step {step}: a full update over budget");
        }
    }
    // The drag stops: the next frame re-sums; normals are exact.
    app.update();
    let handle = mesh_handle(app, mesh);
    let d = max_distance(
        &positions(app, &handle),
        &predicted(app, lattice, mesh, &rest),
    );
    assert!(d < 1e-5, "positions off by {d} after the drag");
    let expected_normals = predicted_normals(app, lattice, mesh, &rest, &rest_normals);
    let dn = max_distance(&normals(app, &handle), &expected_normals);
    assert!(dn < 1e-4, "normals off by {dn} after the drag");
    assert!(app.world().get::<FfdMeshState>(mesh).unwrap().is_exact());
    // Reset after a drag is still bit for bit.
    app.world_mut().trigger(FfdReset { entity: lattice });
    app.update();
    assert_eq!(positions(app, &handle), rest);
}

#[test]
fn a_drag_within_the_budget_keeps_normals_exact_every_frame() {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, UVec3::splat(3));
    drag(&mut app, lattice, mesh, &source, true);
}

#[test]
fn a_drag_over_the_budget_updates_incrementally_and_ends_exact() {
    let mut app = app();
    app.world_mut()
        .resource_mut::<bevy_ffd::FfdSettings>()
        .exact_budget = std::time::Duration::ZERO;
    let (lattice, mesh, source) = scene(&mut app, UVec3::splat(3));
    drag(&mut app, lattice, mesh, &source, false);
}

#[test]
fn reset_restores_the_original_positions() {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, UVec3::splat(3));
    move_point(
        &mut app,
        lattice,
        UVec3::new(3, 1, 2),
        Vec3::new(0.7, -0.2, 0.4),
    );
    move_point(
        &mut app,
        lattice,
        UVec3::new(0, 0, 0),
        Vec3::new(-0.3, 0.5, 0.0),
    );
    app.update();
    let handle = mesh_handle(&app, mesh);
    assert_ne!(positions(&app, &handle), positions(&app, &source));
    app.world_mut().trigger(FfdReset { entity: lattice });
    app.update();
    assert_eq!(
        positions(&app, &handle),
        positions(&app, &source),
        "bit for bit"
    );
    // Normals are renormalized, so they come back to within rounding.
    for (a, b) in normals(&app, &handle).iter().zip(normals(&app, &source)) {
        assert!((*a - b).length() < 1e-6);
    }
}

#[test]
fn a_shared_source_asset_is_untouched() {
    let mut app = app();
    let (lattice, _, source) = scene(&mut app, UVec3::splat(2));
    let other = app.world_mut().spawn(Mesh3d(source.clone())).id();
    let before = positions(&app, &source);
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.5));
    app.update();
    assert_eq!(positions(&app, &source), before);
    assert_eq!(mesh_handle(&app, other), source);
}

#[test]
fn despawning_the_lattice_restores_the_original_mesh() {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, UVec3::splat(2));
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.5));
    app.update();
    app.world_mut().entity_mut(lattice).despawn();
    app.update();
    assert_eq!(mesh_handle(&app, mesh), source);
    assert!(app.world().get::<FfdMeshState>(mesh).is_none());
    let mut cps = app.world_mut().query::<&FfdControlPoint>();
    assert_eq!(
        cps.iter(app.world()).count(),
        0,
        "control points go with their lattice"
    );
    // Removing the binding does the same.
    let (lattice, mesh, source) = scene(&mut app, UVec3::splat(2));
    move_point(&mut app, lattice, UVec3::ONE, Vec3::splat(0.5));
    app.update();
    app.world_mut().entity_mut(mesh).remove::<FfdTarget>();
    app.update();
    assert_eq!(mesh_handle(&app, mesh), source);
}

#[test]
fn the_aabb_covers_the_deformed_positions_in_the_same_frame() {
    let mut app = app();
    let (lattice, mesh, _) = scene(&mut app, UVec3::splat(2));
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 2, 2),
        Vec3::new(3.0, 2.0, 1.0),
    );
    app.update();
    let handle = mesh_handle(&app, mesh);
    let aabb = *app.world().get::<Aabb>(mesh).unwrap();
    // Exactly the box of the deformed copy's vertices (not a stale or padded one).
    let (lo, hi) = positions(&app, &handle)
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    assert!(
        Vec3::from(aabb.min()).abs_diff_eq(lo, 1e-6),
        "{:?} vs {lo}",
        aabb.min()
    );
    assert!(
        Vec3::from(aabb.max()).abs_diff_eq(hi, 1e-6),
        "{:?} vs {hi}",
        aabb.max()
    );
}

/// Moves a control point from an `Update` system: the mesh must show it after that same
/// frame, not the next.
#[test]
fn a_move_in_update_reaches_the_mesh_in_the_same_frame() {
    #[derive(Resource)]
    struct Target(Entity);
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, UVec3::splat(2));
    let cp = control_point(&mut app, lattice, UVec3::splat(2));
    app.insert_resource(Target(cp));
    app.add_systems(
        Update,
        |t: Res<Target>, mut q: Query<&mut Transform>, mut once: Local<bool>| {
            if !*once {
                *once = true;
                q.get_mut(t.0).unwrap().translation += Vec3::splat(1.0);
            }
        },
    );
    let rest = positions(&app, &source);
    app.update();
    let handle = mesh_handle(&app, mesh);
    let d = max_distance(
        &positions(&app, &handle),
        &predicted(&app, lattice, mesh, &rest),
    );
    assert!(d < 1e-4, "off by {d}");
    assert!(positions(&app, &handle)[0].distance(rest[0]) > 0.01);
}

#[test]
fn changing_divisions_keeps_the_shape() {
    let mut app = app();
    let (lattice, mesh, _) = scene(&mut app, UVec3::new(1, 2, 2));
    move_point(
        &mut app,
        lattice,
        UVec3::new(1, 2, 2),
        Vec3::new(0.6, 0.3, -0.4),
    );
    move_point(
        &mut app,
        lattice,
        UVec3::new(0, 1, 0),
        Vec3::new(-0.2, 0.5, 0.1),
    );
    app.update();
    let handle = mesh_handle(&app, mesh);
    let before = positions(&app, &handle);
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .divisions = UVec3::new(3, 4, 5);
    app.update();
    app.update();
    let mut q = app.world_mut().query::<&FfdControlPoint>();
    assert_eq!(q.iter(app.world()).count(), 4 * 5 * 6);
    // And back down: no control point of the bigger grid is left over.
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .divisions = UVec3::new(2, 2, 2);
    app.update();
    app.update();
    let mut q = app.world_mut().query::<(&FfdControlPoint, &ChildOf)>();
    let left: Vec<UVec3> = q.iter(app.world()).map(|(p, _)| p.index).collect();
    assert_eq!(left.len(), 27, "{left:?}");
    assert!(left.iter().all(|i| i.cmple(UVec3::splat(2)).all()));
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .divisions = UVec3::new(3, 4, 5);
    app.update();
    app.update();
    let after = positions(&app, &handle);
    let worst = before
        .iter()
        .zip(&after)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f32::max);
    assert!(worst < 1e-5, "shape moved by {worst}");
}

#[test]
fn strength_blends_towards_the_rest_shape() {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, UVec3::splat(2));
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.8));
    app.update();
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .strength = 0.0;
    app.update();
    let handle = mesh_handle(&app, mesh);
    assert_eq!(positions(&app, &handle), positions(&app, &source));
}

#[test]
fn meshes_in_children_are_deformed() {
    let mut app = app();
    let source = add_mesh(&mut app, sphere());
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
    let root = app
        .world_mut()
        .spawn((Transform::from_xyz(0.0, 1.0, 0.0), FfdTarget(lattice)))
        .id();
    let child = app
        .world_mut()
        .spawn((
            Mesh3d(source.clone()),
            Transform::from_xyz(1.0, 0.0, 0.0),
            ChildOf(root),
        ))
        .id();
    app.update();
    app.update();
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.5));
    app.update();
    let handle = mesh_handle(&app, child);
    assert_ne!(handle, source);
    let rest = positions(&app, &source);
    let d = max_distance(
        &positions(&app, &handle),
        &predicted(&app, lattice, child, &rest),
    );
    assert!(d < 1e-4, "off by {d}");
    assert!(max_distance(&positions(&app, &handle), &rest) > 0.1);
}

#[test]
fn a_mesh_without_normals_gets_positions() {
    let mut app = app();
    let mut mesh = sphere();
    mesh.remove_attribute(Mesh::ATTRIBUTE_NORMAL);
    mesh.remove_attribute(Mesh::ATTRIBUTE_TANGENT);
    let source = add_mesh(&mut app, mesh);
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
    let e = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), FfdTarget(lattice)))
        .id();
    app.update();
    app.update();
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.5));
    app.update();
    let handle = mesh_handle(&app, e);
    let rest = positions(&app, &source);
    let d = max_distance(
        &positions(&app, &handle),
        &predicted(&app, lattice, e, &rest),
    );
    assert!(d < 1e-4, "off by {d}");
    assert!(max_distance(&positions(&app, &handle), &rest) > 0.1);
    let m = app.world().resource::<Assets<Mesh>>().get(&handle).unwrap();
    assert!(m.attribute(Mesh::ATTRIBUTE_NORMAL).is_none());
}

#[test]
fn bad_input_never_panics_and_leaves_the_mesh() {
    let mut app = app();
    let (lattice, mesh, _) = scene(&mut app, UVec3::splat(2));
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.5));
    app.update();
    app.update(); // the exact re-sum after the move
    let handle = mesh_handle(&app, mesh);
    let good = positions(&app, &handle);

    // NaN control point: the last good shape stays.
    let cp = control_point(&mut app, lattice, UVec3::ZERO);
    app.world_mut()
        .get_mut::<Transform>(cp)
        .unwrap()
        .translation = Vec3::NAN;
    app.update();
    app.update();
    assert_eq!(positions(&app, &handle), good);
    // A despawned control point: the lattice uses its last good position.
    app.world_mut().entity_mut(cp).despawn();
    app.update();
    assert_eq!(positions(&app, &handle), good);

    // A mesh bound to an entity that is not a lattice.
    let src = add_mesh(&mut app, sphere());
    let not_lattice = app.world_mut().spawn_empty().id();
    let e = app
        .world_mut()
        .spawn((Mesh3d(src.clone()), FfdTarget(not_lattice)))
        .id();
    // Positions that are not Float32x3, and no positions at all.
    let mut m2 = Mesh::new(
        bevy::mesh::PrimitiveTopology::TriangleList,
        bevy::asset::RenderAssetUsages::default(),
    );
    m2.insert_attribute(Mesh::ATTRIBUTE_UV_0, vec![[0.0f32, 0.0]; 3]);
    let no_pos = add_mesh(&mut app, m2);
    let e2 = app
        .world_mut()
        .spawn((Mesh3d(no_pos.clone()), FfdTarget(lattice)))
        .id();
    // A mesh with a NaN vertex.
    let mut m3 = sphere();
    if let Some(VertexAttributeValues::Float32x3(p)) = m3.attribute_mut(Mesh::ATTRIBUTE_POSITION) {
        p[3] = [f32::NAN, 0.0, 0.0];
    }
    let nan = add_mesh(&mut app, m3);
    let e3 = app
        .world_mut()
        .spawn((Mesh3d(nan.clone()), FfdTarget(lattice)))
        .id();
    // A handle whose asset never arrives.
    let pending = app
        .world_mut()
        .resource_mut::<Assets<Mesh>>()
        .reserve_handle();
    let e4 = app
        .world_mut()
        .spawn((Mesh3d(pending.clone()), FfdTarget(lattice)))
        .id();
    for _ in 0..3 {
        app.update();
    }
    assert_eq!(mesh_handle(&app, e), src);
    assert_eq!(mesh_handle(&app, e2), no_pos);
    assert_eq!(mesh_handle(&app, e3), nan);
    assert_eq!(mesh_handle(&app, e4), pending);
    // Absurd divisions are refused: the meshes keep their shape.
    let before = positions(&app, &handle);
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .divisions = UVec3::new(1000, 1, 1);
    app.update();
    assert_eq!(positions(&app, &handle), before);
    // So is a degree above the divisions.
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .divisions = UVec3::splat(2);
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .bases = [FfdBasis::BSpline { degree: 5 }; 3];
    app.update();
    assert_eq!(positions(&app, &handle), before);
    // Valid settings again: the lattice deforms exactly as predicted.
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .bases = [FfdBasis::BSpline { degree: 2 }; 3];
    app.update();
    move_point(&mut app, lattice, UVec3::splat(1), Vec3::new(0.0, 0.3, 0.0));
    app.update();
    let rest = positions(
        &app,
        &app.world()
            .get::<FfdMeshState>(mesh)
            .unwrap()
            .source()
            .clone(),
    );
    let d = max_distance(
        &positions(&app, &handle),
        &predicted(&app, lattice, mesh, &rest),
    );
    assert!(d < 1e-4, "off by {d}");
}

/// A flat-shaded cube has three vertices at each corner, one per face, each with its
/// face's normal: after deformation each keeps its own cofactor normal, so the edges stay
/// hard (the three normals at a corner stay far apart) instead of being averaged.
#[test]
fn split_vertices_keep_their_own_normals() {
    let mut app = app();
    let source = add_mesh(&mut app, Cuboid::new(1.0, 1.0, 1.0).mesh().build());
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), FfdTarget(lattice)))
        .id();
    app.update();
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 2, 2),
        Vec3::new(0.3, 0.4, -0.2),
    );
    move_point(
        &mut app,
        lattice,
        UVec3::new(1, 1, 2),
        Vec3::new(0.0, 0.0, 0.3),
    );
    app.update();
    let src = app.world().resource::<Assets<Mesh>>().get(&source).unwrap();
    let (rest, rest_n) = (
        read_vec3(src, Mesh::ATTRIBUTE_POSITION),
        read_vec3(src, Mesh::ATTRIBUTE_NORMAL),
    );
    let got = normals(&app, &mesh_handle(&app, mesh));
    let want = predicted_normals(&app, lattice, mesh, &rest, &rest_n);
    assert_eq!(rest.len(), 24, "the cuboid splits its corners");
    for (g, w) in got.iter().zip(&want) {
        assert!(g.distance(*w) < 1e-5, "{g} vs {w}");
    }
    // At every corner, the three face normals are still at least 60° apart.
    let mut corners = 0;
    for a in 0..rest.len() {
        for b in a + 1..rest.len() {
            if rest[a] == rest[b] {
                corners += 1;
                assert!(got[a].dot(got[b]) < 0.5, "{} · {}", got[a], got[b]);
            }
        }
    }
    assert_eq!(corners, 24, "3 pairs at each of 8 corners");
}
