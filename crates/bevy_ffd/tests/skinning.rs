//! Skinned meshes before and after skinning, and sockets, with exact predictions: a bar
//! of two joints with known weights (`testing::rig`), skinned by a literal blend
//! (`testing::skin`), against the plugin's copies.

use bevy::math::Affine3A;
use bevy::mesh::VertexAttributeValues;
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{FfdSocketScale, Problem, ProblemKind};

/// Joint 1's turn in the tests.
fn turn() -> Quat {
    Quat::from_axis_angle(Vec3::new(0.3, 0.2, 1.0).normalize(), 0.8)
}

fn rotate_joint(app: &mut App, joint: Entity, q: Quat) {
    app.world_mut()
        .get_mut::<Transform>(joint)
        .unwrap()
        .rotation = q;
}

/// How Bevy draws the rig's copy: skinned by its own skeleton (the source's joint data
/// and `SkinnedMesh`), or rigidly where the mesh entity is (every vertex fully on one
/// joint, the entity itself, with the identity as inverse bind pose).
fn skinned_by_its_skeleton(app: &App, rig: &Rig) -> bool {
    let meshes = app.world().resource::<Assets<Mesh>>();
    let copy = meshes.get(&mesh_handle(app, rig.mesh)).unwrap();
    let source = meshes.get(&rig.source).unwrap();
    let skin = app.world().get::<SkinnedMesh>(rig.mesh).unwrap();
    let attributes = [Mesh::ATTRIBUTE_JOINT_INDEX, Mesh::ATTRIBUTE_JOINT_WEIGHT];
    let own = attributes
        .iter()
        .all(|a| copy.attribute(a.id) == source.attribute(a.id));
    if skin.joints == rig.joints && own {
        return true;
    }
    let inverse = app
        .world()
        .resource::<Assets<SkinnedMeshInverseBindposes>>();
    assert_eq!(skin.joints, [rig.mesh], "neither its skeleton nor rigid");
    assert_eq!(
        &inverse.get(&skin.inverse_bindposes).unwrap()[..],
        [Mat4::IDENTITY]
    );
    let Some(VertexAttributeValues::Float32x4(w)) = copy.attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT)
    else {
        panic!("no weights")
    };
    let Some(VertexAttributeValues::Uint16x4(j)) = copy.attribute(Mesh::ATTRIBUTE_JOINT_INDEX)
    else {
        panic!("no joints")
    };
    assert!(w.iter().all(|w| *w == [1.0, 0.0, 0.0, 0.0]) && j.iter().all(|j| j[0] == 0));
    false
}

#[test]
fn before_skinning_the_drawn_vertex_is_r_times_f_of_x_and_joints_write_nothing() {
    let mut app = headless_app();
    let rig = rig(
        &mut app,
        Transform::from_xyz(4.0, 0.0, 0.0),
        Transform::from_xyz(4.0, 0.0, 0.0),
    );
    // The lattice in bind space: a child of the mesh entity, around the bar.
    let lattice = bind_space_lattice(&mut app, &rig);
    app.world_mut()
        .entity_mut(rig.mesh)
        .insert(FfdTarget(lattice));
    app.update();
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 2, 1),
        Vec3::new(0.3, 0.1, -0.2),
    );
    app.update();
    let copy = mesh_handle(&app, rig.mesh);
    let rest = positions(&app, &rig.source);
    let deformed = positions(&app, &copy);
    // The copy is F(X) in bind space, and keeps its joints for Bevy's skinning.
    let f_of_x = predicted(&app, lattice, rig.mesh, &rest);
    assert!(max_distance(&deformed, &f_of_x) < 1e-5);
    assert!(skinned_by_its_skeleton(&app, &rig));

    app.world_mut().resource_mut::<ModifiedMeshes>().0 = 0;
    for step in 1..=10 {
        rotate_joint(
            &mut app,
            rig.joints[1],
            Quat::from_rotation_z(0.05 * step as f32),
        );
        app.update();
    }
    rotate_joint(&mut app, rig.joints[1], turn());
    app.update();
    assert_eq!(
        app.world().resource::<ModifiedMeshes>().0,
        0,
        "joints moved a vertex"
    );
    assert_eq!(positions(&app, &copy), deformed, "the copy changed");

    // Drawn: Bevy's blend of the copy. A vertex fully on joint 1 is R·F(X) (R about the
    // joint, after the skeleton root's offset).
    let m = joint_matrices(&app, &rig);
    let r = Affine3A::from_translation(Vec3::new(4.0, 1.0, 0.0))
        * Affine3A::from_quat(turn())
        * Affine3A::from_translation(Vec3::new(0.0, -1.0, 0.0));
    let mut checked = 0;
    for (i, w) in rig.weights.iter().enumerate() {
        if w[1] == 1.0 {
            let drawn = skin(&m, *w, deformed[i]);
            assert!(drawn.distance(r.transform_point3(f_of_x[i])) < 1e-5);
            checked += 1;
        }
    }
    assert_eq!(checked, 4 * 3 * 3); // y = 1.25 … 2
}

/// The bar on the CPU path after skinning, with a world-space lattice, one point moved
/// and joint 1 turned.
fn after_skinning(app: &mut App) -> (Rig, Entity) {
    after_skinning_with(app, |_, _| {})
}

/// [`after_skinning`] with the rig changed by `edit` before it is bound.
fn after_skinning_with(app: &mut App, edit: impl FnOnce(&mut App, &mut Rig)) -> (Rig, Entity) {
    // The mesh entity's own transform is ignored by skinning, not by the copy's drawing.
    let mut rig = rig(
        app,
        Transform::from_xyz(-1.0, 0.5, 2.0).with_rotation(Quat::from_rotation_y(0.6)),
        Transform::from_xyz(0.5, 0.0, 0.0),
    );
    edit(app, &mut rig);
    let lattice = world_lattice(app);
    app.world_mut().entity_mut(rig.mesh).insert((
        FfdTarget(lattice),
        FfdSkinning::AfterSkinning,
        FfdDeformOn::Cpu,
    ));
    app.update();
    move_point(app, lattice, UVec3::new(2, 2, 2), Vec3::new(0.2, 0.3, -0.1));
    move_point(app, lattice, UVec3::new(0, 1, 1), Vec3::new(-0.1, 0.0, 0.2));
    rotate_joint(app, rig.joints[1], turn());
    app.update();
    (rig, lattice)
}

/// The copy of `rig` drawn where F(Σ wₖJₖ·X) is, F the lattice where it is now.
fn assert_drawn_after_skinning(app: &App, rig: &Rig, lattice: Entity) {
    let expected: Vec<Vec3> = posed(app, rig)
        .iter()
        .map(|p| deform_world(app, lattice, *p))
        .collect();
    let d = max_distance(&drawn(app, rig), &expected);
    assert!(d < 2e-5, "off by {d}");
}

/// Where the copy of `rig` draws its vertices (mesh entity's `GlobalTransform`).
fn drawn(app: &App, rig: &Rig) -> Vec<Vec3> {
    let to_world = app
        .world()
        .get::<GlobalTransform>(rig.mesh)
        .unwrap()
        .affine();
    let copy = mesh_handle(app, rig.mesh);
    positions(app, &copy)
        .iter()
        .map(|p| to_world.transform_point3(*p))
        .collect()
}

/// Weights that do not sum to 1 are used as they are, as Bevy's blend uses them (all 0:
/// the world origin; summing to ½: halfway from it), not as if they did (the mesh
/// entity's origin, off by half the mesh's offset).
#[test]
fn after_skinning_on_the_cpu_unnormalised_weights_are_blended_as_bevy_blends_them() {
    let mut app = headless_app();
    let (rig, lattice) = after_skinning_with(&mut app, |app, rig| {
        for (i, w) in rig.weights.iter_mut().enumerate() {
            match i % 3 {
                0 => *w = [0.0; 4],
                1 => *w = [w[0] * 0.5, w[1] * 0.5, 0.0, 0.0],
                _ => {}
            }
        }
        let weights = rig.weights.clone();
        app.world_mut()
            .resource_mut::<Assets<Mesh>>()
            .get_mut(&rig.source)
            .unwrap()
            .insert_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT, weights);
    });
    assert!(!skinned_by_its_skeleton(&app, &rig));
    assert_drawn_after_skinning(&app, &rig, lattice);
    // A vertex with no weight is where Bevy draws it: F(world origin).
    let origin = deform_world(&app, lattice, Vec3::ZERO);
    assert!(drawn(&app, &rig)[0].distance(origin) < 2e-5);
}

#[test]
fn after_skinning_on_the_cpu_the_drawn_vertex_is_f_of_r_times_x() {
    let mut app = headless_app();
    let (rig, lattice) = after_skinning(&mut app);
    let copy = mesh_handle(&app, rig.mesh);
    assert!(
        !skinned_by_its_skeleton(&app, &rig),
        "the copy must be drawn rigidly"
    );
    assert_drawn_after_skinning(&app, &rig, lattice);
    // The lattice really bends the posed bar (not the identity).
    assert!(max_distance(&drawn(&app, &rig), &posed(&app, &rig)) > 0.05);
    let rest = positions(&app, &rig.source);
    let m = joint_matrices(&app, &rig);

    // Normals: Bevy's skinned normal (inverse transpose of the blend), then cof(J) in
    // the world, then seen from the mesh entity (its inverse transpose).
    let state = lattice_state(&app, lattice);
    let f = state.lattice().unwrap();
    let lattice_world = app
        .world()
        .get::<GlobalTransform>(lattice)
        .unwrap()
        .affine();
    let mesh_world = app
        .world()
        .get::<GlobalTransform>(rig.mesh)
        .unwrap()
        .affine();
    let meshes = app.world().resource::<Assets<Mesh>>();
    let rest_normals = read_vec3(meshes.get(&rig.source).unwrap(), Mesh::ATTRIBUTE_NORMAL);
    let normals = normals(&app, &copy);
    let a = Mat3::from(lattice_world.matrix3);
    for i in [0, 40, 41, 42, 80] {
        let w = rig.weights[i];
        let blend = m[0] * w[0] + m[1] * w[1];
        let m3 = Mat3::from_mat4(blend);
        let skinned = (m3.inverse().transpose() * rest_normals[i]).normalize();
        let x = skin(&m, w, rest[i]);
        let j_world = a * f.jacobian(lattice_world.inverse().transform_point3(x)) * a.inverse();
        let world = ffd_core::transform_normal(j_world, skinned);
        let mesh3 = Mat3::from(mesh_world.matrix3);
        let drawn_normal = (mesh3.inverse().transpose() * normals[i]).normalize();
        assert!(drawn_normal.distance(world) < 1e-4, "normal {i}");
    }
}

#[test]
fn after_skinning_frames_where_no_joint_moves_write_nothing_and_before_gives_the_bind_back() {
    let mut app = headless_app();
    let (rig, lattice) = after_skinning(&mut app);
    let copy = mesh_handle(&app, rig.mesh);
    let before = positions(&app, &copy);
    app.world_mut().resource_mut::<ModifiedMeshes>().0 = 0;
    for _ in 0..5 {
        app.update();
    }
    assert_eq!(app.world().resource::<ModifiedMeshes>().0, 0);
    assert_eq!(positions(&app, &copy), before);
    // A joint moves: one write per frame.
    for step in 1..=3 {
        rotate_joint(
            &mut app,
            rig.joints[1],
            turn() * Quat::from_rotation_x(0.1 * step as f32),
        );
        app.update();
    }
    assert_eq!(app.world().resource::<ModifiedMeshes>().0, 3);

    // Back to before skinning: the copy is F(X) of the bind pose, with its joints.
    app.world_mut()
        .entity_mut(rig.mesh)
        .insert(FfdSkinning::BeforeSkinning);
    app.update();
    let rest = positions(&app, &rig.source);
    let f_of_x = predicted(&app, lattice, rig.mesh, &rest);
    assert_eq!(mesh_handle(&app, rig.mesh), copy);
    assert!(max_distance(&positions(&app, &copy), &f_of_x) < 1e-5);
    assert!(skinned_by_its_skeleton(&app, &rig));
}

#[test]
fn a_lattice_on_a_joint_moves_with_it_after_skinning() {
    let mut app = headless_app();
    let rig = rig(&mut app, Transform::IDENTITY, Transform::IDENTITY);
    // A "big head" on joint 1: its box around the top of the bar, in the joint's space.
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::EntityTransform),
            Transform::from_xyz(0.0, 0.5, 0.0).with_scale(Vec3::new(0.8, 1.2, 0.8)),
            ChildOf(rig.joints[1]),
        ))
        .id();
    app.world_mut()
        .entity_mut(rig.mesh)
        .insert((FfdTarget(lattice), FfdSkinning::AfterSkinning));
    app.update();
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 2, 2),
        Vec3::new(0.3, 0.2, 0.1),
    );
    app.update();
    let at_rest = drawn(&app, &rig);
    let g0 = app
        .world()
        .get::<GlobalTransform>(rig.joints[1])
        .unwrap()
        .affine();
    rotate_joint(&mut app, rig.joints[1], turn());
    app.update();
    let g1 = app
        .world()
        .get::<GlobalTransform>(rig.joints[1])
        .unwrap()
        .affine();
    // What rides joint 1 alone (its vertices and the lattice) turns rigidly with it.
    let carried = g1 * g0.inverse();
    let now = drawn(&app, &rig);
    let mut checked = 0;
    for (i, w) in rig.weights.iter().enumerate() {
        if w[1] == 1.0 {
            assert!(now[i].distance(carried.transform_point3(at_rest[i])) < 1e-5);
            checked += 1;
        }
    }
    assert_eq!(checked, 36);
    // And the head is deformed: not the posed bar.
    let m = joint_matrices(&app, &rig);
    let rest = positions(&app, &rig.source);
    let i = rest
        .iter()
        .position(|p| *p == Vec3::new(0.2, 2.0, 0.2))
        .unwrap();
    assert!(now[i].distance(skin(&m, rig.weights[i], rest[i])) > 0.05);
    assert!(
        now[i].distance(deform_world(
            &app,
            lattice,
            skin(&m, rig.weights[i], rest[i])
        )) < 1e-5
    );
}

/// A lattice with a point moved and a socket (with a child) at `rest`, turned by `q0`.
fn socket_scene(app: &mut App, scales: bool) -> (Entity, Entity, Entity, Vec3, Quat) {
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::EntityTransform),
            Transform::from_xyz(1.0, 2.0, 3.0).with_rotation(Quat::from_rotation_y(0.5)),
        ))
        .id();
    let (rest, q0) = (Vec3::new(0.2, 0.3, -0.1), Quat::from_rotation_x(0.4));
    let socket = app
        .world_mut()
        .spawn((
            FfdSocket { lattice, rest },
            Transform::from_translation(rest)
                .with_rotation(q0)
                .with_scale(Vec3::splat(0.5)),
            ChildOf(lattice),
        ))
        .id();
    if scales {
        app.world_mut().entity_mut(socket).insert(FfdSocketScale);
    }
    let hat = app
        .world_mut()
        .spawn((Transform::from_xyz(0.0, 0.1, 0.0), ChildOf(socket)))
        .id();
    app.update();
    move_point(app, lattice, UVec3::new(2, 2, 1), Vec3::new(0.4, -0.3, 0.2));
    move_point(app, lattice, UVec3::new(1, 2, 0), Vec3::new(-0.2, 0.3, 0.1));
    app.update();
    (lattice, socket, hat, rest, q0)
}

#[test]
fn a_socket_follows_the_deformed_point_and_turns_by_the_polar_rotation_of_j() {
    let mut app = headless_app();
    let (lattice, socket, hat, rest, q0) = socket_scene(&mut app, false);
    let f = lattice_state(&app, lattice).lattice().unwrap().clone();
    let t = *app.world().get::<Transform>(socket).unwrap();
    assert!(t.translation.distance(f.deform_point(rest)) < 1e-6);
    assert!(t.translation.distance(rest) > 0.01, "the point moved");
    assert_eq!(t.scale, Vec3::splat(0.5));
    // R = rotation·q0⁻¹ must make Rᵀ·J symmetric positive definite (J = R·S), checked
    // on ffd_core's Jacobian without the plugin's solver.
    let j = f.jacobian(rest);
    let r = Mat3::from_quat(t.rotation * q0.inverse());
    let s = r.transpose() * j;
    assert!(
        (s - s.transpose())
            .to_cols_array()
            .iter()
            .all(|d| d.abs() < 1e-5),
        "{s:?}"
    );
    assert!(s.determinant() > 0.0 && s.x_axis.x > 0.0 && s.y_axis.y > 0.0);
    assert!(t.rotation.angle_between(q0) > 0.01, "J turns here");
    // What the socket carries is drawn there in the same frame.
    let lattice_world = *app.world().get::<GlobalTransform>(lattice).unwrap();
    let hat_world = app.world().get::<GlobalTransform>(hat).unwrap();
    let expected = lattice_world
        .mul_transform(t)
        .mul_transform(Transform::from_xyz(0.0, 0.1, 0.0));
    assert!(hat_world.translation().distance(expected.translation()) < 1e-5);

    // Nothing moves: the socket's Transform is not touched.
    let tick = app
        .world()
        .entity(socket)
        .get_ref::<Transform>()
        .unwrap()
        .last_changed();
    for _ in 0..3 {
        app.update();
    }
    let now = app
        .world()
        .entity(socket)
        .get_ref::<Transform>()
        .unwrap()
        .last_changed();
    assert_eq!(now, tick);
}

#[test]
fn a_socket_with_scale_grows_by_the_cube_root_of_det_j() {
    let mut app = headless_app();
    let (lattice, socket, _, rest, _) = socket_scene(&mut app, true);
    let f = lattice_state(&app, lattice).lattice().unwrap();
    let det = f.jacobian(rest).determinant();
    let t = app.world().get::<Transform>(socket).unwrap();
    assert!(
        (t.scale - Vec3::splat(0.5 * det.cbrt()))
            .abs()
            .max_element()
            < 1e-6
    );
    assert!((det - 1.0).abs() > 0.01);
}

#[test]
fn a_socket_that_is_not_a_child_of_its_lattice_is_a_problem_and_stays() {
    let mut app = headless_app();
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
    let at = Transform::from_xyz(5.0, 0.0, 0.0);
    let socket = app
        .world_mut()
        .spawn((
            FfdSocket {
                lattice,
                rest: Vec3::ZERO,
            },
            at,
        ))
        .id();
    app.update();
    app.update();
    let problems = app.world().resource::<FfdProblems>();
    assert_eq!(
        problems.get(socket, ProblemKind::SocketNotOnLattice),
        Some(&Problem::SocketNotOnLattice { lattice })
    );
    assert_eq!(*app.world().get::<Transform>(socket).unwrap(), at);
}

#[test]
fn a_layer_that_asks_for_after_skinning_takes_the_whole_stack_after_skinning() {
    let mut app = headless_app();
    let rig = rig(
        &mut app,
        Transform::IDENTITY,
        Transform::from_xyz(0.0, 0.2, 0.0),
    );
    let lattice = |app: &mut App, at: Vec3| {
        app.world_mut()
            .spawn((
                FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::EntityTransform),
                Transform::from_translation(at).with_scale(Vec3::new(1.2, 1.6, 1.2)),
            ))
            .id()
    };
    let (first, second) = (
        lattice(&mut app, Vec3::new(0.0, 0.6, 0.0)),
        lattice(&mut app, Vec3::new(0.1, 1.5, 0.0)),
    );
    app.world_mut()
        .spawn((FfdLayer::new(first), FfdLayerOf(rig.mesh)));
    app.world_mut().spawn((
        FfdLayer::new(second),
        FfdLayerOf(rig.mesh),
        FfdSkinning::AfterSkinning,
    ));
    app.update();
    move_point(
        &mut app,
        first,
        UVec3::new(2, 1, 1),
        Vec3::new(0.2, 0.0, 0.1),
    );
    move_point(
        &mut app,
        second,
        UVec3::new(1, 2, 2),
        Vec3::new(-0.1, 0.3, 0.2),
    );
    rotate_joint(&mut app, rig.joints[1], turn());
    app.update();
    assert!(!skinned_by_its_skeleton(&app, &rig));
    // Sequential, in the world: Y = F₂(F₁(Σ wₖJₖ·X)).
    let rest = positions(&app, &rig.source);
    let m = joint_matrices(&app, &rig);
    let want: Vec<Vec3> = rest
        .iter()
        .zip(&rig.weights)
        .map(|(x, w)| {
            let posed = skin(&m, *w, *x);
            deform_world(&app, second, deform_world(&app, first, posed))
        })
        .collect();
    let got = drawn(&app, &rig);
    assert!(
        max_distance(&got, &want) < 2e-5,
        "{}",
        max_distance(&got, &want)
    );
}

#[test]
fn an_edited_source_is_skinned_from_its_new_bind_pose() {
    // (glTF scenes edit their meshes after spawning them: the copy is made anew.)
    let mut app = headless_app();
    let (rig, lattice) = after_skinning(&mut app);
    let copy = mesh_handle(&app, rig.mesh);
    let lift = Vec3::new(0.0, 0.05, 0.0);
    {
        let mut meshes = app.world_mut().resource_mut::<Assets<Mesh>>();
        let source = meshes.get_mut(&rig.source).unwrap();
        let Some(VertexAttributeValues::Float32x3(p)) =
            source.attribute_mut(Mesh::ATTRIBUTE_POSITION)
        else {
            unreachable!()
        };
        for q in p.iter_mut() {
            q[1] += lift.y;
        }
    }
    app.update();
    app.update();
    assert_ne!(mesh_handle(&app, rig.mesh), copy, "a new copy");
    assert!(!skinned_by_its_skeleton(&app, &rig));
    assert_drawn_after_skinning(&app, &rig, lattice);
    // And back before skinning, the skeleton skins the new copy with its own joints.
    app.world_mut()
        .entity_mut(rig.mesh)
        .insert(FfdSkinning::BeforeSkinning);
    app.update();
    assert!(skinned_by_its_skeleton(&app, &rig));
}

#[test]
fn unbinding_an_after_skinning_mesh_gives_its_skeleton_back() {
    let mut app = headless_app();
    let (rig, _) = after_skinning(&mut app);
    assert!(!skinned_by_its_skeleton(&app, &rig));
    app.world_mut().entity_mut(rig.mesh).remove::<FfdTarget>();
    app.update();
    assert_eq!(mesh_handle(&app, rig.mesh), rig.source);
    assert_eq!(
        app.world().get::<SkinnedMesh>(rig.mesh).unwrap().joints,
        rig.joints
    );
}

#[test]
fn joints_the_skeleton_lacks_are_a_problem_and_the_mesh_deforms_before_skinning() {
    let mut app = headless_app();
    let rig = rig(&mut app, Transform::IDENTITY, Transform::IDENTITY);
    {
        // Vertex 7 names joint 5 of a two-joint skeleton, with a weight.
        let mut meshes = app.world_mut().resource_mut::<Assets<Mesh>>();
        let source = meshes.get_mut(&rig.source).unwrap();
        let Some(VertexAttributeValues::Uint16x4(j)) =
            source.attribute_mut(Mesh::ATTRIBUTE_JOINT_INDEX)
        else {
            unreachable!()
        };
        j[7] = [5, 1, 0, 0];
    }
    let lattice = bind_space_lattice(&mut app, &rig);
    app.world_mut()
        .entity_mut(rig.mesh)
        .insert((FfdTarget(lattice), FfdSkinning::AfterSkinning));
    app.update();
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 2, 1),
        Vec3::new(0.3, 0.1, -0.2),
    );
    app.update();
    app.update();
    let problems = app.world().resource::<FfdProblems>();
    assert_eq!(
        problems.get(rig.mesh, ProblemKind::BadSkin),
        Some(&Problem::BadSkin(bevy_ffd::SkinError::BadJointIndex {
            vertex: 7
        }))
    );
    // Drawn by its own skeleton, deformed before skinning: nothing lost.
    assert!(skinned_by_its_skeleton(&app, &rig));
    let rest = positions(&app, &rig.source);
    let f_of_x = predicted(&app, lattice, rig.mesh, &rest);
    assert!(max_distance(&positions(&app, &mesh_handle(&app, rig.mesh)), &f_of_x) < 1e-5);
    // Fixed (a new source): skinned after skinning from then on.
    {
        let mut meshes = app.world_mut().resource_mut::<Assets<Mesh>>();
        let source = meshes.get_mut(&rig.source).unwrap();
        let Some(VertexAttributeValues::Uint16x4(j)) =
            source.attribute_mut(Mesh::ATTRIBUTE_JOINT_INDEX)
        else {
            unreachable!()
        };
        j[7] = [0, 1, 0, 0];
    }
    app.update();
    app.update();
    let problems = app.world().resource::<FfdProblems>();
    assert_eq!(problems.get(rig.mesh, ProblemKind::BadSkin), None);
    assert!(!skinned_by_its_skeleton(&app, &rig));
    assert_drawn_after_skinning(&app, &rig, lattice);
}
