//! A skinned mesh with exact expectations: a bar of two joints with known weights, and
//! Bevy's linear blend skinning written out literally.

use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::mesh::{Mesh3d, PrimitiveTopology, VertexAttributeValues};
use bevy::prelude::*;

use super::add_mesh;

/// A bar along y from 0 to 2 (a 3 × 9 × 3 grid of points with normals and tangents):
/// below y = 0.75 fully on joint 0, above 1.25 fully on joint 1, between a known blend.
pub fn bar() -> (Mesh, Vec<[f32; 4]>) {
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

/// The bar spawned as a skinned mesh ([`rig`]).
pub struct Rig {
    /// The skinned mesh entity.
    pub mesh: Entity,
    /// Joint 0 (at the skeleton root) and joint 1 (one unit up, its child).
    pub joints: [Entity; 2],
    /// The bar's mesh asset.
    pub source: Handle<Mesh>,
    /// Per vertex, the weights of joints 0 and 1 (and two zeros).
    pub weights: Vec<[f32; 4]>,
}

/// The bar as a skinned mesh at `at` (which skinning ignores), its skeleton under a root
/// at `skeleton_at`: joint 0 at the root, joint 1 one unit up.
pub fn rig(app: &mut App, at: Transform, skeleton_at: Transform) -> Rig {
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
pub fn joint_matrices(app: &App, rig: &Rig) -> [Mat4; 2] {
    let g = |e: Entity| app.world().get::<GlobalTransform>(e).unwrap().to_matrix();
    [
        g(rig.joints[0]),
        g(rig.joints[1]) * Mat4::from_translation(Vec3::new(0.0, -1.0, 0.0)),
    ]
}

/// Bevy's linear blend skinning of point `x` with `w`: (Σ wₖ Jₖ)·x.
pub fn skin(m: &[Mat4; 2], w: [f32; 4], x: Vec3) -> Vec3 {
    let blend = m[0] * w[0] + m[1] * w[1];
    blend.transform_point3(x)
}

/// The rig's bind pose as Bevy draws it now: Σ wₖJₖ·X per vertex ([`skin`]).
pub fn posed(app: &App, rig: &Rig) -> Vec<Vec3> {
    let m = joint_matrices(app, rig);
    let rest = super::positions(app, &rig.source);
    rest.iter()
        .zip(&rig.weights)
        .map(|(x, w)| skin(&m, *w, *x))
        .collect()
}

/// World point `x` deformed by `lattice`'s F where the lattice is now (its
/// `GlobalTransform`, independently of the plugin's composition of transforms).
pub fn deform_world(app: &App, lattice: Entity, x: Vec3) -> Vec3 {
    let f = super::lattice_state(app, lattice).lattice().unwrap();
    let to_world = app
        .world()
        .get::<GlobalTransform>(lattice)
        .unwrap()
        .affine();
    to_world.transform_point3(f.deform_point(to_world.inverse().transform_point3(x)))
}

/// A Bernstein 3×3×3 lattice in the rig's bind space: a child of the mesh entity, its
/// box around the bar (for before skinning).
pub fn bind_space_lattice(app: &mut App, rig: &Rig) -> Entity {
    app.world_mut()
        .spawn((
            crate::FfdLattice::new(UVec3::splat(2)).with_frame(crate::FfdFrame::EntityTransform),
            Transform::from_xyz(0.0, 1.0, 0.0).with_scale(Vec3::new(1.0, 2.5, 1.0)),
            ChildOf(rig.mesh),
        ))
        .id()
}

/// A Bernstein 3×3×3 lattice in the world, turned and stretched, over the upper bar
/// (for after skinning).
pub fn world_lattice(app: &mut App) -> Entity {
    app.world_mut()
        .spawn((
            crate::FfdLattice::new(UVec3::splat(2)).with_frame(crate::FfdFrame::EntityTransform),
            Transform::from_xyz(0.7, 1.4, 0.1)
                .with_rotation(Quat::from_rotation_x(0.3))
                .with_scale(Vec3::new(1.6, 1.4, 1.2)),
        ))
        .id()
}
