//! Lattices driven by animation: one `AnimationClip` over control-point translations,
//! two poses (squash and bend) blended by a weight, the same clip playing on two lattices
//! in different places, and a jelly cube that hops and wobbles with [`FfdSpring`].
//!
//! `cargo run --example animated`

use bevy::animation::{AnimatedBy, AnimationTargetId, animated_field};
use bevy::prelude::*;
use bevy_ffd::prelude::*;

/// Divisions of every lattice here: 2×2×2 (27 points), fitted to a unit cube.
const DIVISIONS: UVec3 = UVec3::splat(2);

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, FfdPlugin::default(), FfdGizmoPlugin))
        .add_systems(Startup, setup)
        .add_systems(Update, (blend_weight, hop))
        .add_observer(target_points)
        .run();
}

/// The clip's animation graph and the blend node whose weight `blend_weight` swings.
#[derive(Resource)]
struct Blend {
    graph: Handle<AnimationGraph>,
    bend: AnimationNodeIndex,
}

/// The jelly cube's lattice.
#[derive(Component)]
struct Jelly;

/// Rest position of point `ijk` in the lattice's space (the box fitted to a unit cube,
/// padded by 5 % of its size on each side).
fn rest(ijk: UVec3) -> Vec3 {
    Vec3::splat(-0.55) + ijk.as_vec3() * 0.55
}

/// One clip per pose: each point of the top layer moves to `pose(ijk)` and back, over two
/// seconds, looping.
fn clip(pose: impl Fn(UVec3) -> Vec3) -> AnimationClip {
    let mut clip = AnimationClip::default();
    for i in 0..=2 {
        for j in 0..=2 {
            for k in 0..=2 {
                let ijk = UVec3::new(i, j, k);
                let curve = AnimatableKeyframeCurve::new([
                    (0.0, rest(ijk)),
                    (1.0, pose(ijk)),
                    (2.0, rest(ijk)),
                ])
                .expect("three keyframes");
                clip.add_curve_to_target(
                    AnimationTargetId::from_name(&FfdControlPoint::name(ijk)),
                    AnimatableCurve::new(animated_field!(Transform::translation), curve),
                );
            }
        }
    }
    clip
}

fn setup(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut clips: ResMut<Assets<AnimationClip>>,
    mut graphs: ResMut<Assets<AnimationGraph>>,
) {
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(0.0, 3.0, 7.0).looking_at(Vec3::new(0.0, 0.5, 0.0), Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight {
            shadows_enabled: true,
            ..default()
        },
        Transform::from_xyz(3.0, 6.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(12.0, 12.0))),
        MeshMaterial3d(materials.add(Color::srgb(0.25, 0.25, 0.28))),
        Transform::from_xyz(0.0, -0.6, 0.0),
    ));
    let cube = meshes.add(Cuboid::new(1.0, 1.0, 1.0).mesh().build());
    let blue = materials.add(Color::srgb(0.3, 0.55, 0.95));
    let green = materials.add(Color::srgb(0.35, 0.85, 0.45));

    // Squash: the top layer comes down and spreads. Bend: it slides along +x.
    let squash = clips.add(clip(|ijk| {
        let r = rest(ijk);
        if ijk.y == 2 {
            Vec3::new(r.x * 1.4, 0.1, r.z * 1.4)
        } else {
            r
        }
    }));
    let bend = clips.add(clip(|ijk| rest(ijk) + Vec3::X * 0.3 * ijk.y as f32));
    let mut graph = AnimationGraph::new();
    let blend = graph.add_blend(1.0, graph.root);
    let squash = graph.add_clip(squash, 1.0, blend);
    let bend = graph.add_clip(bend, 0.0, blend);
    let graph = graphs.add(graph);
    commands.insert_resource(Blend {
        graph: graph.clone(),
        bend,
    });

    // The same clip on two lattices in different places, each with its own player.
    for x in [-2.0, 0.0] {
        let mut player = AnimationPlayer::default();
        player.play(squash).repeat();
        player.play(bend).repeat();
        let lattice = commands
            .spawn((
                FfdLattice::new(DIVISIONS),
                ShowFfdLattice::default(),
                Transform::from_xyz(x, 0.0, 0.0),
                player,
                AnimationGraphHandle(graph.clone()),
            ))
            .id();
        commands.spawn((
            Mesh3d(cube.clone()),
            MeshMaterial3d(blue.clone()),
            FfdTarget(lattice),
            ChildOf(lattice),
        ));
    }

    // The jelly cube: no clip; its lattice hops and its springs make it wobble.
    let jelly = commands
        .spawn((
            FfdLattice::new(DIVISIONS),
            FfdSpring::new(120.0, 4.0).standing(),
            Transform::from_xyz(2.2, 0.0, 0.0),
            Jelly,
        ))
        .id();
    commands.spawn((
        Mesh3d(cube),
        MeshMaterial3d(green),
        FfdTarget(jelly),
        ChildOf(jelly),
    ));
}

/// Clips find control points by name: give every point of an animated lattice the
/// target id of its `P[i,j,k]` name, driven by its lattice's player.
fn target_points(
    add: On<Add, FfdControlPoint>,
    points: Query<(&Name, &ChildOf)>,
    players: Query<(), With<AnimationPlayer>>,
    mut commands: Commands,
) {
    let Ok((name, parent)) = points.get(add.entity) else {
        return;
    };
    if players.contains(parent.parent()) {
        commands.entity(add.entity).insert((
            AnimationTargetId::from_name(name),
            AnimatedBy(parent.parent()),
        ));
    }
}

/// Swings the blend between the squash and the bend pose.
fn blend_weight(time: Res<Time>, blend: Res<Blend>, mut graphs: ResMut<Assets<AnimationGraph>>) {
    if let Some(graph) = graphs.get_mut(&blend.graph)
        && let Some(node) = graph.get_mut(blend.bend)
    {
        node.weight = 0.5 + 0.5 * (time.elapsed_secs() * 0.7).sin();
    }
}

/// The jelly lattice hops: up in a quick arc, then a hard landing; the springs do the rest.
fn hop(time: Res<Time>, mut jelly: Query<&mut Transform, With<Jelly>>) {
    let phase = time.elapsed_secs() % 2.0;
    let height = if phase < 0.6 {
        4.0 * phase * (0.6 - phase) * 2.0
    } else {
        0.0
    };
    for mut t in &mut jelly {
        t.translation.y = height;
    }
}
