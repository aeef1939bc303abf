//! Skinned meshes before and after skinning, and sockets, with exact predictions: a bar
//! of two joints built here (known weights), skinned by this file's own literal blend.

use bevy::math::Affine3A;
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::mesh::{Mesh3d, PrimitiveTopology, VertexAttributeValues};
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{FfdSocketScale, Problem, ProblemKind};

/// Joint 1's turn in the tests.
fn turn() -> Quat {
    Quat::from_axis_angle(Vec3::new(0.3, 0.2, 1.0).normalize(), 0.8)
}

/// A bar along y from 0 to 2 (a 3 × 9 × 3 grid of points with normals and tangents):
/// below y = 0.75 fully on joint 0, above 1.25 fully on joint 1, between a known blend.
fn bar() -> (Mesh, Vec<[f32; 4]>) {
    let mut positions = Vec::new();
    let mut weights = Vec::new();
    for i in 0..3 {
        for j in 0..9 {
            for k in 0..3 {
                let p = Vec3::new(i as f32 * 0.2 - 0.2, j as f32 * 0.25, k as f32 * 0.2 - 0.2);
                let w1 = ((p.y - 0.75) / 0.5).clamp(0.0, 1.0);
                positions.push(p.to_array());
                weights.push([1.0 - w1, w1, 0.0, 0.0]);
            }
        }
    }
    let n = positions.len();
    let normals: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            Vec3::new(1.0, 0.5 * (i % 3) as f32, -0.3)
                .normalize()
                .to_array()
        })
        .collect();
    let tangents: Vec<[f32; 4]> = (0..n)
        .map(|i| {
            Vec3::new(-0.2, 1.0, 0.1 * (i % 5) as f32)
                .normalize()
                .extend(1.0)
                .to_array()
        })
        .collect();
    let mut mesh = Mesh::new(PrimitiveTopology::PointList, default());
    mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, positions);
    mesh.insert_attribute(Mesh::ATTRIBUTE_NORMAL, normals);
    mesh.insert_attribute(Mesh::ATTRIBUTE_TANGENT, tangents);
    // Joint 2 never weighs: its index may be anything Bevy accepts.
    mesh.insert_attribute(
        Mesh::ATTRIBUTE_JOINT_INDEX,
        VertexAttributeValues::Uint16x4(vec![[0, 1, 0, 0]; n]),
    );
    mesh.insert_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT, weights.clone());
    (mesh, weights)
}

struct Rig {
    mesh: Entity,
    joints: [Entity; 2],
    source: Handle<Mesh>,
    weights: Vec<[f32; 4]>,
}

/// The bar as a skinned mesh at `at` (which skinning ignores), its skeleton under a root
/// at `skeleton_at`: joint 0 at the root, joint 1 one unit up.
fn rig(app: &mut App, at: Transform, skeleton_at: Transform) -> Rig {
    let (mesh, weights) = bar();
    let source = add_mesh(app, mesh);
    let root = app.world_mut().spawn(skeleton_at).id();
    let j0 = app
        .world_mut()
        .spawn((Transform::IDENTITY, ChildOf(root)))
        .id();
    let j1 = app
        .world_mut()
        .spawn((Transform::from_xyz(0.0, 1.0, 0.0), ChildOf(j0)))
        .id();
    // Inverse bind poses relative to the skeleton root (the bind pose is the bar as built).
    let inverse = vec![
        Mat4::IDENTITY,
        Mat4::from_translation(Vec3::new(0.0, -1.0, 0.0)),
    ];
    let inverse_bindposes = app
        .world_mut()
        .resource_mut::<Assets<SkinnedMeshInverseBindposes>>()
        .add(SkinnedMeshInverseBindposes::from(inverse));
    let mesh = app
        .world_mut()
        .spawn((
            Mesh3d(source.clone()),
            at,
            SkinnedMesh {
                inverse_bindposes,
                joints: vec![j0, j1],
            },
        ))
        .id();
    Rig {
        mesh,
        joints: [j0, j1],
        source,
        weights,
    }
}

/// The joint matrices Jₖ = joint global × inverse bind pose (Bevy's `skin.rs`), literally.
fn joint_matrices(app: &App, rig: &Rig) -> [Mat4; 2] {
    let g = |e: Entity| app.world().get::<GlobalTransform>(e).unwrap().to_matrix();
    [
        g(rig.joints[0]),
        g(rig.joints[1]) * Mat4::from_translation(Vec3::new(0.0, -1.0, 0.0)),
    ]
}

/// Bevy's linear blend skinning of point `x` with `w`: (Σ wₖ Jₖ)·x.
fn skin(m: &[Mat4; 2], w: [f32; 4], x: Vec3) -> Vec3 {
    let blend = m[0] * w[0] + m[1] * w[1];
    blend.transform_point3(x)
}

/// World position of `x` (world) deformed by `lattice`'s F where the lattice is now.
fn deform_world(app: &App, lattice: Entity, x: Vec3) -> Vec3 {
    let state = lattice_state(app, lattice);
    let f = state.lattice().unwrap();
    let to_world = app
        .world()
        .get::<GlobalTransform>(lattice)
        .unwrap()
        .affine();
    to_world.transform_point3(f.deform_point(to_world.inverse().transform_point3(x)))
}

fn rotate_joint(app: &mut App, joint: Entity, q: Quat) {
    app.world_mut()
        .get_mut::<Transform>(joint)
        .unwrap()
        .rotation = q;
}

fn has_joints(app: &App, handle: &Handle<Mesh>) -> bool {
    let meshes = app.world().resource::<Assets<Mesh>>();
    let mesh = meshes.get(handle).unwrap();
    mesh.contains_attribute(Mesh::ATTRIBUTE_JOINT_INDEX)
        && mesh.contains_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT)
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
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::EntityTransform),
            Transform::from_xyz(0.0, 1.0, 0.0).with_scale(Vec3::new(1.0, 2.5, 1.0)),
            ChildOf(rig.mesh),
        ))
        .id();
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
    assert!(has_joints(&app, &copy));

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
    // The mesh entity's own transform is ignored by skinning, not by the copy's drawing.
    let rig = rig(
        app,
        Transform::from_xyz(-1.0, 0.5, 2.0).with_rotation(Quat::from_rotation_y(0.6)),
        Transform::from_xyz(0.5, 0.0, 0.0),
    );
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::EntityTransform),
            Transform::from_xyz(0.7, 1.4, 0.1)
                .with_rotation(Quat::from_rotation_x(0.3))
                .with_scale(Vec3::new(1.6, 1.4, 1.2)),
        ))
        .id();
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

#[test]
fn after_skinning_on_the_cpu_the_drawn_vertex_is_f_of_r_times_x() {
    let mut app = headless_app();
    let (rig, lattice) = after_skinning(&mut app);
    let copy = mesh_handle(&app, rig.mesh);
    assert!(!has_joints(&app, &copy), "the copy must be drawn unskinned");
    // (Its SkinnedMesh is kept aside meanwhile: Bevy would draw it with a skin.)
    assert!(app.world().get::<SkinnedMesh>(rig.mesh).is_none());
    let rest = positions(&app, &rig.source);
    let m = joint_matrices(&app, &rig);
    let expected: Vec<Vec3> = rest
        .iter()
        .zip(&rig.weights)
        .map(|(x, w)| deform_world(&app, lattice, skin(&m, *w, *x)))
        .collect();
    let got = drawn(&app, &rig);
    assert!(
        max_distance(&got, &expected) < 2e-5,
        "{}",
        max_distance(&got, &expected)
    );
    // The lattice really bends the posed bar (not the identity).
    let posed: Vec<Vec3> = rest
        .iter()
        .zip(&rig.weights)
        .map(|(x, w)| skin(&m, *w, *x))
        .collect();
    assert!(max_distance(&got, &posed) > 0.05);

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
    // (A new copy: Bevy specializes the entity's pipelines again for its joints.)
    let skinned_copy = mesh_handle(&app, rig.mesh);
    assert_ne!(skinned_copy, copy);
    assert!(max_distance(&positions(&app, &skinned_copy), &f_of_x) < 1e-5);
    assert!(has_joints(&app, &skinned_copy));
    assert!(app.world().get::<SkinnedMesh>(rig.mesh).is_some());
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
