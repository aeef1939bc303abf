//! Bevy's animated fox, running, with two lattices after skinning: a big head that rides
//! the head joint through the run cycle, and a squash-and-stretch lattice on the whole
//! body (space: jump and land). A helmet sits on the deformed head with an `FfdSocket`.
//!
//! ```text
//! cargo run --release --example character             # after skinning on the CPU path
//! cargo run --release --example character -- --gpu   # the same in the vertex shaders
//! cargo run --release --example character -- --screenshot fox.png --frames 40
//! ```
//!
//! Unattended (`--screenshot`), time advances by a fixed 1/30 s per frame and the frames
//! are counted from the moment the fox is spawned, with a jump at a fixed frame: two runs
//! with the same flags draw the same picture.

use std::time::Duration;

use bevy::mesh::morph::MeshMorphWeights;
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::prelude::*;
use bevy::scene::SceneInstanceReady;
use bevy::time::TimeUpdateStrategy;
use bevy_ffd::prelude::*;
use bevy_ffd::{FfdSkinning, FfdSocketScale};
use bevy_ffd_examples::demo::cli::{or_usage, positive, shared_flag, window};
use bevy_ffd_examples::demo::startup::{MORPH_WEIGHT, shoot_and_exit, squash_morph};

mod head;

use head::{HeadGrowth, grow_head, head_fit};

const FOX: &str = "fox/Fox.glb";
/// The head joint's node and its place in the skin's joint list.
const HEAD_JOINT: &str = "b_Head_05";
/// How long a jump takes, and the unattended run's jump start (frames after the fox
/// appears).
const JUMP_SECONDS: f32 = 0.8;
const UNATTENDED_JUMP_AT: u32 = 20;

const USAGE: &str = "usage: character [--gpu] [--masked] [--morph] [--screenshot PATH] [--frames N]

  --gpu              deform after skinning in the vertex shaders (default: the CPU path)
  --masked           the big head masked by a painted vertex group, as a character from
                     Blender carries one: it fades across the head, left to right
  --morph            a morph target on the fox (a squash, weight 0.8): on the GPU path
                     added in the bind pose, then skinned and deformed; on the CPU path
                     refused after skinning (deformed before skinning, with a warning)
  --screenshot PATH  render, save a PNG screenshot to PATH and exit (fixed time step)
  --frames N         frames after the fox appears before the screenshot (default 40)";

#[derive(Resource, Clone, Debug)]
struct Args {
    gpu: bool,
    masked: bool,
    morph: bool,
    screenshot: Option<std::path::PathBuf>,
    frames: u32,
}

fn parse(args: impl IntoIterator<Item = String>) -> Result<Args, String> {
    let mut out = Args {
        gpu: false,
        masked: false,
        morph: false,
        screenshot: None,
        frames: 40,
    };
    let mut it = args.into_iter();
    while let Some(flag) = it.next() {
        match flag.as_str() {
            "--gpu" => out.gpu = true,
            "--masked" => out.masked = true,
            "--morph" => out.morph = true,
            "--frames" => out.frames = positive("--frames", it.next())? as u32,
            other => shared_flag(other, &mut it, &mut out.screenshot)?,
        }
    }
    Ok(out)
}

fn main() -> AppExit {
    let args = match or_usage("character", USAGE, parse(std::env::args().skip(1))) {
        Ok(a) => a,
        Err(exit) => return exit,
    };
    let mut app = App::new();
    app.add_plugins(DefaultPlugins.set(window("bevy_ffd: a fox with a big head")))
        .add_plugins((FfdPlugin::default(), FfdGpuPlugin))
        .insert_resource(ClearColor(Color::srgb(0.55, 0.7, 0.85)))
        .insert_resource(args.clone())
        .init_resource::<Jump>()
        .add_systems(Startup, setup)
        .add_systems(
            Update,
            (
                rig_fox,
                grow_head,
                (start_running, count_frames, jump, squash).chain(),
            ),
        );
    if args.screenshot.is_some() {
        app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / 30.0,
        )))
        .add_systems(Update, unattended.after(count_frames));
    }
    app.run()
}

/// The fox's root, and the animation to play on it.
#[derive(Component)]
struct Fox {
    graph: Handle<AnimationGraph>,
    run: AnimationNodeIndex,
}

/// The body's squash-and-stretch lattice.
#[derive(Component)]
struct Body;

/// Frames since the run started (none before: see `start_running`), and how far the jump
/// in progress is, in seconds (a sum of frame times: unattended, of identical fixed
/// steps, so two runs agree to the bit).
#[derive(Resource, Default)]
struct Jump {
    frame: Option<u32>,
    age: Option<f32>,
}

impl Jump {
    /// 0 → 1 through the jump in progress, if any.
    fn phase(&self) -> Option<f32> {
        self.age.map(|a| a / JUMP_SECONDS).filter(|p| *p < 1.0)
    }
}

fn setup(
    mut commands: Commands,
    assets: Res<AssetServer>,
    mut graphs: ResMut<Assets<AnimationGraph>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let (graph, run) =
        AnimationGraph::from_clip(assets.load(GltfAssetLabel::Animation(2).from_asset(FOX)));
    commands
        .spawn((
            Fox {
                graph: graphs.add(graph),
                run,
            },
            SceneRoot(assets.load(GltfAssetLabel::Scene(0).from_asset(FOX))),
            // The fox is about 155 units long: a metre and a half.
            Transform::from_scale(Vec3::splat(0.01)).with_rotation(Quat::from_rotation_y(0.9)),
        ))
        .observe(play_when_ready);
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(1.6, 1.1, 2.2).looking_at(Vec3::new(0.0, 0.55, 0.0), Vec3::Y),
        // The prepasses TAA and motion blur read: on the GPU path, the plugin's prepass
        // shader deforms them (after skinning, by the previous pose and lattice).
        bevy::core_pipeline::prepass::DepthPrepass,
        bevy::core_pipeline::prepass::MotionVectorPrepass,
    ));
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(20.0, 20.0))),
        MeshMaterial3d(materials.add(Color::srgb(0.3, 0.5, 0.3))),
    ));
    commands.spawn((
        DirectionalLight {
            shadows_enabled: true,
            illuminance: 6000.0,
            ..default()
        },
        Transform::from_xyz(2.0, 4.0, 1.5).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.insert_resource(GlobalAmbientLight {
        brightness: 400.0,
        ..default()
    });
}

/// The scene is spawned (or spawned again: Bevy may respawn a fresh instance once, and
/// what was put on its entities goes with it): its animation graph, and the run starts
/// over once the new instance is rigged (`start_running`).
fn play_when_ready(
    ready: On<SceneInstanceReady>,
    mut commands: Commands,
    foxes: Query<&Fox>,
    children: Query<&Children>,
    players: Query<(), With<AnimationPlayer>>,
    mut jump: ResMut<Jump>,
) {
    let Ok(fox) = foxes.get(ready.entity) else {
        return;
    };
    for child in children.iter_descendants(ready.entity) {
        if players.contains(child) {
            commands
                .entity(child)
                .insert(AnimationGraphHandle(fox.graph.clone()));
        }
    }
    *jump = Jump::default();
}

/// Starts the run, and the frame count the unattended screenshot waits for, in the
/// first frame where the fox's file is loaded whole, its mesh is bound to its lattices
/// and its head has grown: from then on every frame is the same in every run.
fn start_running(
    mut jump: ResMut<Jump>,
    foxes: Query<(Entity, &Fox, &SceneRoot)>,
    children: Query<&Children>,
    mut players: Query<&mut AnimationPlayer>,
    bound: Query<(), With<bevy_ffd::FfdMeshState>>,
    growth: Option<Res<HeadGrowth>>,
    assets: Res<AssetServer>,
) {
    if jump.frame.is_some() || !growth.is_some_and(|g| g.done) {
        return;
    }
    for (root, fox, scene) in &foxes {
        let descendants: Vec<Entity> = children.iter_descendants(root).collect();
        if !assets.is_loaded_with_dependencies(&scene.0)
            || !descendants.iter().any(|e| bound.contains(*e))
        {
            return;
        }
        for e in descendants {
            if let Ok(mut player) = players.get_mut(e) {
                player.start(fox.run).repeat();
            }
        }
    }
    jump.frame = Some(0);
}

/// Once the fox's skinned mesh is there: the head lattice on the head joint, fitted to
/// the head's bind pose in the joint's space; the body lattice on the fox's root; both
/// as layers after skinning; the helmet on a socket at the top of the head.
fn rig_fox(
    mut commands: Commands,
    new_meshes: Query<(Entity, &SkinnedMesh, &Mesh3d), Added<SkinnedMesh>>,
    names: Query<(Entity, &Name)>,
    parents: Query<&ChildOf>,
    foxes: Query<Entity, With<Fox>>,
    bodies: Query<(Entity, &ChildOf), With<Body>>,
    bindposes: Res<Assets<SkinnedMeshInverseBindposes>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut images: ResMut<Assets<Image>>,
    args: Res<Args>,
) {
    for (mesh_entity, skin, mesh) in &new_meshes {
        let Some(fox) = parents
            .iter_ancestors(mesh_entity)
            .find(|e| foxes.contains(*e))
        else {
            continue;
        };
        let head = names
            .iter()
            .find(|(e, n)| n.as_str() == HEAD_JOINT && skin.joints.contains(e))
            .map(|(e, _)| e);
        let (Some(head), Some(inverse), Some(source)) = (
            head,
            bindposes.get(&skin.inverse_bindposes),
            meshes.get(&mesh.0),
        ) else {
            warn!("character: the fox has no {HEAD_JOINT} joint, bind poses or mesh");
            continue;
        };
        let k = skin.joints.iter().position(|e| *e == head).unwrap();
        let Some(fit) = head_fit(source, inverse[k], k) else {
            continue;
        };
        // Big head: every point but the neck's face moves away from the neck.
        let head_lattice = commands
            .spawn((
                FfdLattice::new(UVec3::splat(2))
                    .with_frame(fit.frame)
                    .with_outside(FfdOutside::Unaffected),
                Transform::IDENTITY,
                ChildOf(head),
            ))
            .id();
        // (A respawned instance: the previous body lattice goes.)
        for (old, parent) in &bodies {
            if parent.parent() == fox {
                commands.entity(old).despawn();
            }
        }
        let body = commands
            .spawn((
                Body,
                FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::EntityTransform),
                // Around the running fox, in its root's units, feet at the bottom face.
                Transform::from_xyz(0.0, 45.0, -10.0).with_scale(Vec3::new(70.0, 92.0, 200.0)),
                ChildOf(fox),
            ))
            .id();
        let head_layer = commands
            .spawn((FfdLayer::new(head_lattice), FfdLayerOf(mesh_entity)))
            .id();
        if args.masked
            && let Some(group) = meshes.get(&mesh.0).and_then(|m| joint_group(m, k))
            && let Some(m) = meshes.get_mut(&mesh.0)
        {
            // A vertex group as Blender exports it (`_FFD_WEIGHT`), painted by hand.
            m.insert_attribute(bevy_ffd::ATTRIBUTE_FFD_WEIGHT, group);
            commands
                .entity(head_layer)
                .insert(FfdMask::new(FfdMaskSource::Attribute));
        }
        commands.spawn((FfdLayer::new(body), FfdLayerOf(mesh_entity)));
        if args.morph
            && let Some(target) = meshes.get(&mesh.0).and_then(squash_morph)
            && let Some(m) = meshes.get_mut(&mesh.0)
            && let Ok(weights) = MeshMorphWeights::new(vec![MORPH_WEIGHT])
        {
            m.set_morph_targets(images.add(target.0));
            commands.entity(mesh_entity).insert(weights);
        }
        let device = if args.gpu {
            FfdDeformOn::Gpu
        } else {
            FfdDeformOn::Cpu
        };
        commands
            .entity(mesh_entity)
            .insert((FfdSkinning::AfterSkinning, device));
        commands.insert_resource(HeadGrowth {
            lattice: head_lattice,
            fit: fit.clone(),
            done: false,
        });
        // The helmet: a cone whose base sits on top of the head, grown with it.
        let socket = commands
            .spawn((
                FfdSocket {
                    lattice: head_lattice,
                    rest: fit.top,
                },
                FfdSocketScale,
                Transform::from_translation(fit.top).with_rotation(fit.up_rotation),
                ChildOf(head_lattice),
                Visibility::default(),
            ))
            .id();
        let height = fit.size * 0.45;
        commands.spawn((
            Mesh3d(meshes.add(Cone::new(fit.size * 0.3, height).mesh().resolution(32))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: Color::srgb(0.85, 0.65, 0.15),
                metallic: 0.6,
                perceptual_roughness: 0.35,
                ..default()
            })),
            Transform::from_xyz(0.0, height * 0.4, 0.0),
            ChildOf(socket),
        ));
    }
}

/// A vertex group as an artist paints one: full on the head's left side, fading to none
/// across it (the fox's x, in its bind pose, runs across it), times each vertex's skin
/// weight on the head joint `joint` (0 off the head).
fn joint_group(mesh: &Mesh, joint: usize) -> Option<Vec<f32>> {
    use bevy::mesh::VertexAttributeValues as V;
    let weights = match mesh.attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT)? {
        V::Float32x4(w) => w,
        _ => return None,
    };
    let indices: Vec<[u32; 4]> = match mesh.attribute(Mesh::ATTRIBUTE_JOINT_INDEX)? {
        V::Uint16x4(i) => i.iter().map(|i| i.map(u32::from)).collect(),
        _ => return None,
    };
    let positions = match mesh.attribute(Mesh::ATTRIBUTE_POSITION)? {
        V::Float32x3(p) => p,
        _ => return None,
    };
    Some(
        weights
            .iter()
            .zip(&indices)
            .zip(positions)
            .map(|((w, i), p)| {
                let on_head: f32 = (0..4)
                    .filter(|c| i[*c] as usize == joint)
                    .map(|c| w[c])
                    .sum();
                on_head * (0.5 + p[0] / 16.0).clamp(0.0, 1.0)
            })
            .collect(),
    )
}

fn count_frames(
    mut jump: ResMut<Jump>,
    keys: Res<ButtonInput<KeyCode>>,
    time: Res<Time>,
    args: Res<Args>,
) {
    let Some(frame) = jump.frame.as_mut() else {
        return;
    };
    *frame += 1;
    let now = *frame;
    if let Some(age) = jump.age.as_mut() {
        *age += time.delta_secs();
    }
    let wants = if args.screenshot.is_some() {
        now == UNATTENDED_JUMP_AT
    } else {
        keys.just_pressed(KeyCode::Space)
    };
    if wants && jump.phase().is_none() {
        jump.age = Some(0.0);
    }
}

/// Squash before take-off, stretch in the air, squash on landing; the fox rises on a
/// parabola in between.
fn jump_shape(phase: f32) -> (f32, f32) {
    // (height in metres, squash: > 0 squashes, < 0 stretches)
    let air = ((phase - 0.2) / 0.6).clamp(0.0, 1.0);
    let height = 4.0 * air * (1.0 - air) * 0.6;
    let squash = if phase < 0.2 {
        0.35 * (phase / 0.2 * std::f32::consts::PI).sin()
    } else if phase < 0.8 {
        -0.25 * (air * std::f32::consts::PI).sin()
    } else {
        0.4 * ((phase - 0.8) / 0.2 * std::f32::consts::PI).sin()
    };
    (height, squash)
}

fn jump(jump: Res<Jump>, mut foxes: Query<&mut Transform, With<Fox>>) {
    if jump.age.is_none() {
        return;
    }
    let height = jump.phase().map_or(0.0, |p| jump_shape(p).0);
    for mut t in &mut foxes {
        if t.translation.y != height {
            t.translation.y = height;
        }
    }
}

/// The body lattice's points from the jump: squashed towards its bottom face (the feet),
/// widened to keep the volume, the middle layer bulging more.
fn squash(
    jump: Res<Jump>,
    bodies: Query<Entity, With<Body>>,
    mut points: Query<(&FfdControlPoint, &ChildOf, &mut Transform)>,
) {
    if jump.age.is_none() {
        return;
    }
    let k = jump.phase().map_or(0.0, |p| jump_shape(p).1);
    for (point, parent, mut transform) in &mut points {
        if !bodies.contains(parent.parent()) {
            continue;
        }
        // Rest place in the EntityTransform cube [−½, ½]³.
        let rest = point.index.as_vec3() / 2.0 - 0.5;
        let bulge = if point.index.y == 1 { 1.6 } else { 1.0 };
        let wide = 1.0 + 0.5 * k * bulge;
        let next = Vec3::new(
            rest.x * wide,
            -0.5 + (rest.y + 0.5) * (1.0 - k),
            rest.z * wide,
        );
        if transform.translation != next {
            transform.translation = next;
        }
    }
}

/// `--screenshot`: render, save, exit, counting frames from the fox's arrival (exit 1 if
/// it never comes: `assets/fox/Fox.glb` is loaded from the asset folder, which a binary
/// run outside cargo finds through `BEVY_ASSET_ROOT`).
fn unattended(
    args: Res<Args>,
    jump: Res<Jump>,
    mut waited: Local<u32>,
    mut commands: Commands,
    mut exit: MessageWriter<AppExit>,
) {
    let Some(path) = &args.screenshot else {
        return;
    };
    if let Some(frame) = jump.frame {
        // (The count restarts if the scene is spawned again.)
        let mut counted = frame.saturating_sub(1);
        shoot_and_exit(path, args.frames, &mut counted, &mut commands, &mut exit);
        return;
    }
    *waited += 1;
    if *waited == 600 {
        error!(
            "character: {FOX} did not load in 600 frames (set BEVY_ASSET_ROOT to the repository)"
        );
        exit.write(AppExit::from_code(1));
    }
}
