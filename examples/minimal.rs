//! The smallest game with a lattice: a cube inside a lattice, one control point moved by
//! a system. `cargo run --example minimal`

use bevy::prelude::*;
use bevy_ffd::prelude::*;

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, FfdPlugin::default(), FfdGizmoPlugin))
        .add_systems(Startup, setup)
        .add_systems(Update, pull_corner)
        .run();
}

fn setup(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(3.0, 2.5, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight::default(),
        Transform::from_xyz(2.0, 4.0, 3.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    // A 3×3×3-point lattice, fitted to the cube it deforms, drawn with gizmos.
    let lattice = commands
        .spawn((FfdLattice::new(UVec3::splat(2)), ShowFfdLattice::default()))
        .id();
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(1.0, 1.0, 1.0).mesh().build())),
        MeshMaterial3d(materials.add(Color::srgb(0.3, 0.6, 0.9))),
        FfdTarget(lattice),
    ));
}

/// Swings the top corner P[2,2,2] back and forth, in the lattice's space.
fn pull_corner(time: Res<Time>, mut points: Query<(&FfdControlPoint, &mut Transform)>) {
    for (point, mut transform) in &mut points {
        if point.index == UVec3::splat(2) {
            let rest = Vec3::splat(0.55); // the fitted box: the cube grown by 5 % a side
            transform.translation = rest + Vec3::new(0.4, 0.3, 0.0) * time.elapsed_secs().sin();
        }
    }
}
