//! Two lattices on one prop: a squash over the whole of it, then a bulge on its middle,
//! masked by a painted vertex attribute (`ATTRIBUTE_FFD_WEIGHT`), both animated.
//!
//! `cargo run --example layers`

use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::{ATTRIBUTE_FFD_WEIGHT, FfdControlPoint};

/// The two lattices.
#[derive(Component)]
enum Role {
    Squash,
    Bulge,
}

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, FfdPlugin::default(), FfdGizmoPlugin))
        .add_systems(Startup, setup)
        .add_systems(Update, animate)
        .run();
}

fn setup(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(0.0, 1.2, 5.0).looking_at(Vec3::new(0.0, 0.8, 0.0), Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight::default(),
        Transform::from_xyz(2.0, 4.0, 3.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    // The prop: a capsule standing on the ground, its middle painted with weight 1 and
    // fading to 0 towards the ends (as a vertex group painted in Blender would be).
    let mut mesh = Capsule3d::new(0.5, 1.0).mesh().rings(16).build();
    let weights: Vec<f32> = match mesh.attribute(Mesh::ATTRIBUTE_POSITION) {
        Some(bevy::mesh::VertexAttributeValues::Float32x3(p)) => p
            .iter()
            .map(|p| {
                // 1 − smoothstep(|y| / 0.75): smooth, so the bulge has no crease.
                let x = (p[1].abs() / 0.75).min(1.0);
                1.0 - x * x * (3.0 - 2.0 * x)
            })
            .collect(),
        _ => Vec::new(),
    };
    mesh.insert_attribute(ATTRIBUTE_FFD_WEIGHT, weights);
    let prop = commands
        .spawn((
            Mesh3d(meshes.add(mesh)),
            MeshMaterial3d(materials.add(Color::srgb(0.9, 0.5, 0.2))),
            Transform::from_xyz(0.0, 1.0, 0.0),
        ))
        .id();
    let squash = commands
        .spawn((
            FfdLattice::new(UVec3::splat(2)),
            ShowFfdLattice::default(),
            Role::Squash,
        ))
        .id();
    let bulge = commands
        .spawn((FfdLattice::new(UVec3::splat(2)), Role::Bulge))
        .id();
    // In order: the squash first, then the bulge on the squashed shape, where painted.
    commands.spawn((FfdLayer::new(squash), FfdLayerOf(prop)));
    commands.spawn((
        FfdLayer::new(bulge),
        FfdLayerOf(prop),
        FfdMask::new(FfdMaskSource::Attribute),
    ));
}

/// Squashes the top down and out, and swells the middle ring, in the lattices' spaces.
fn animate(
    time: Res<Time>,
    lattices: Query<(&Role, &FfdLatticeState)>,
    mut points: Query<(&FfdControlPoint, &ChildOf, &mut Transform)>,
) {
    let t = time.elapsed_secs();
    for (point, parent, mut transform) in &mut points {
        let Ok((role, state)) = lattices.get(parent.parent()) else {
            continue;
        };
        let Some(rest) = state.control_lattice().map(|l| l.rest_point(point.index)) else {
            continue;
        };
        let offset = match role {
            // The top layer sinks and spreads: a squash, as on landing.
            Role::Squash if point.index.y == 2 => {
                let s = 0.5 * (1.0 - (t * 2.0).cos());
                Vec3::new(rest.x * 0.4, -0.5, rest.z * 0.4) * s
            }
            // The middle ring (off the axis) swells outwards.
            Role::Bulge if point.index.y == 1 && point.index != UVec3::ONE => {
                let s = 0.5 * (1.0 - (t * 3.0).cos());
                Vec3::new(rest.x, 0.0, rest.z).normalize_or_zero() * 0.6 * s
            }
            _ => Vec3::ZERO,
        };
        transform.translation = rest + offset;
    }
}
