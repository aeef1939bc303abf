//! Soft lattices in avian3d: jelly props dropped onto steps land, squash, wobble and
//! settle, then sleep; a tin can on the floor dents when a ball hits it hard and only
//! wobbles when it hits softly. Left click throws a hard ball where you point, right click
//! a soft one; `R` drops the jellies again and stands the can up, mended. The panel shows
//! the frame time, the FFD plugin's CPU time and how many bodies are awake.
//!
//! ```text
//! cargo run --release --example jelly
//! cargo run --release --example jelly -- --screenshot jelly.png --frames 240
//! ```
//!
//! Unattended (`--screenshot`), a hard ball is thrown at the can 8 frames before the shot.

use bevy::diagnostic::{DiagnosticsStore, FrameTimeDiagnosticsPlugin};
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};
use bevy_ffd::avian3d::prelude::*;
use bevy_ffd::ffd_core::soft::Plasticity;
use bevy_ffd::prelude::*;
use bevy_ffd::{FfdCpuTime, FfdPhysicsPlugin, FfdSoftBody};
use bevy_ffd_examples::demo::cli::{or_usage, positive, shared_flag, window};
use bevy_ffd_examples::demo::startup::shoot_and_exit;

const USAGE: &str = "usage: jelly [--screenshot PATH] [--frames N]

  --screenshot PATH  render, save a PNG screenshot to PATH and exit (a hard ball is
                     thrown at the can 8 frames before)
  --frames N         frames to render before the screenshot (default 240)";

/// Where the can stands, and how fast the two throws are (m/s).
const CAN_AT: Vec3 = Vec3::new(1.6, 0.5, 1.6);
const HARD: f32 = 16.0;
const SOFT: f32 = 4.0;

#[derive(Resource, Clone, Debug)]
struct Args {
    screenshot: Option<std::path::PathBuf>,
    frames: u32,
}

fn parse(args: impl IntoIterator<Item = String>) -> Result<Args, String> {
    let mut out = Args {
        screenshot: None,
        frames: 240,
    };
    let mut it = args.into_iter();
    while let Some(flag) = it.next() {
        match flag.as_str() {
            "--frames" => out.frames = positive("--frames", it.next())? as u32,
            other => shared_flag(other, &mut it, &mut out.screenshot)?,
        }
    }
    Ok(out)
}

fn main() -> AppExit {
    let args = match or_usage("jelly", USAGE, parse(std::env::args().skip(1))) {
        Ok(a) => a,
        Err(exit) => return exit,
    };
    let mut app = App::new();
    app.add_plugins(DefaultPlugins.set(window("bevy_ffd: soft lattices")))
        .add_plugins((
            EguiPlugin::default(),
            FrameTimeDiagnosticsPlugin::default(),
            PhysicsPlugins::default(),
            FfdPlugin::default(),
            FfdPhysicsPlugin,
        ))
        .insert_resource(ClearColor(Color::srgb(0.11, 0.12, 0.14)))
        .insert_resource(args.clone())
        .add_systems(Startup, (setup, drop_jellies).chain())
        .add_systems(Update, (throw_on_click, reset_on_r, forget_fallen))
        .add_systems(EguiPrimaryContextPass, panel);
    if args.screenshot.is_some() {
        app.insert_resource(Frame(0))
            .add_systems(Update, unattended);
    }
    app.run()
}

/// A jelly, with where it is dropped from.
#[derive(Component)]
struct Jelly(Vec3);

/// The tin can.
#[derive(Component)]
struct Can;

/// A thrown ball.
#[derive(Component)]
struct Ball;

/// Shared looks.
#[derive(Resource)]
struct Looks {
    cube: Handle<Mesh>,
    ball: Handle<Mesh>,
    jelly: Vec<Handle<StandardMaterial>>,
    ball_look: Handle<StandardMaterial>,
}

/// A unit cube with `n` × `n` quads a face (so that it bends smoothly), centred on the
/// origin, with normals for flat faces.
fn subdivided_cube(n: u32) -> Mesh {
    let face = Plane3d::default()
        .mesh()
        .size(1.0, 1.0)
        .subdivisions(n - 1)
        .build()
        .translated_by(Vec3::Y * 0.5);
    let turns = [
        Quat::IDENTITY,
        Quat::from_rotation_x(std::f32::consts::PI),
        Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
        Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2),
        Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        Quat::from_rotation_z(-std::f32::consts::FRAC_PI_2),
    ];
    let mut cube = face.clone();
    for turn in &turns[1..] {
        cube.merge(&face.clone().rotated_by(*turn))
            .expect("faces share their attributes");
    }
    cube
}

fn setup(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let mut grey = |v: f32| {
        materials.add(StandardMaterial {
            base_color: Color::srgb(v, v, v * 1.08),
            perceptual_roughness: 0.9,
            ..default()
        })
    };
    let (floor_look, step_look) = (grey(0.22), grey(0.36));
    commands.spawn((
        RigidBody::Static,
        Collider::half_space(Vec3::Y),
        Mesh3d(meshes.add(Plane3d::default().mesh().size(40.0, 40.0))),
        MeshMaterial3d(floor_look),
    ));
    // Three steps, 0.4 m each, rising away from the camera.
    for i in 0..3 {
        let h = 0.4 * (i + 1) as f32;
        commands.spawn((
            RigidBody::Static,
            Collider::cuboid(6.0, h, 1.2),
            Mesh3d(meshes.add(Cuboid::new(6.0, h, 1.2))),
            MeshMaterial3d(step_look.clone()),
            Transform::from_xyz(-1.5, h / 2.0, -1.2 * i as f32 - 0.6),
        ));
    }
    let jelly = [
        Color::srgb(0.85, 0.2, 0.3),
        Color::srgb(0.25, 0.75, 0.35),
        Color::srgb(0.95, 0.7, 0.15),
        Color::srgb(0.35, 0.5, 0.95),
    ]
    .iter()
    .map(|c| {
        materials.add(StandardMaterial {
            base_color: c.with_alpha(0.9),
            perceptual_roughness: 0.2,
            reflectance: 0.6,
            ..default()
        })
    })
    .collect();
    let looks = Looks {
        cube: meshes.add(subdivided_cube(9)),
        ball: meshes.add(Sphere::new(0.15).mesh().uv(24, 12)),
        jelly,
        ball_look: materials.add(Color::srgb(0.9, 0.9, 0.92)),
    };
    // The tin can: stiff, heavy-walled, dents past a tenth of its point spacing.
    let can = commands
        .spawn((
            Can,
            FfdLattice::new(UVec3::new(3, 4, 3)).with_frame(FfdFrame::Fit { padding: 0.0 }),
            FfdSoftBody::new(0.7, 8.0)
                .with_mass(0.4)
                .with_plasticity(Plasticity {
                    yield_strain: 0.1,
                    creep: 40.0,
                    max: 0.6,
                }),
            Transform::from_translation(CAN_AT),
            Visibility::default(),
        ))
        .id();
    commands.spawn((
        Mesh3d(meshes.add(Cylinder::new(0.35, 1.0).mesh().resolution(40).segments(12))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: Color::srgb(0.75, 0.77, 0.8),
            metallic: 0.9,
            perceptual_roughness: 0.3,
            ..default()
        })),
        FfdTarget(can),
        ChildOf(can),
    ));
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(1.5, 3.2, 7.5).looking_at(Vec3::new(-0.3, 0.6, -1.0), Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadows_enabled: true,
            ..default()
        },
        Transform::from_xyz(3.0, 8.0, 5.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.insert_resource(looks);
}

/// Where the jellies start: above the steps, staggered in height so that they land one
/// after the other.
fn drop_points() -> Vec<Vec3> {
    (0..8)
        .map(|i| {
            let (x, step) = ((i % 4) as f32 * 1.3 - 3.4, i / 4);
            Vec3::new(x, 2.2 + 0.6 * i as f32, -0.6 - 1.2 * step as f32)
        })
        .collect()
}

fn drop_jellies(mut commands: Commands, looks: Res<Looks>) {
    for (i, at) in drop_points().into_iter().enumerate() {
        let look = &looks.jelly[i % looks.jelly.len()];
        spawn_jelly(&mut commands, &looks.cube, look, at, i);
    }
}

fn spawn_jelly(
    commands: &mut Commands,
    cube: &Handle<Mesh>,
    look: &Handle<StandardMaterial>,
    at: Vec3,
    i: usize,
) {
    let lattice = commands
        .spawn((
            Jelly(at),
            FfdLattice::new(UVec3::splat(3)).with_frame(FfdFrame::Fit { padding: 0.0 }),
            FfdSoftBody::new(0.12, 1.2).with_mass(0.6),
            Transform::from_translation(at).with_rotation(Quat::from_rotation_y(0.4 * i as f32)),
            AngularVelocity(Vec3::new(0.3, 0.0, -0.2 * (i % 3) as f32)),
            Visibility::default(),
        ))
        .id();
    commands.spawn((
        Mesh3d(cube.clone()),
        MeshMaterial3d(look.clone()),
        Transform::from_scale(Vec3::splat(0.7)),
        FfdTarget(lattice),
        ChildOf(lattice),
    ));
}

/// Throws a ball from the camera to the point under the cursor: left click hard, right
/// click soft.
fn throw_on_click(
    buttons: Res<ButtonInput<MouseButton>>,
    windows: Query<&Window>,
    cameras: Query<(&Camera, &GlobalTransform)>,
    mut commands: Commands,
    looks: Res<Looks>,
    mut egui: EguiContexts,
) {
    let speed = if buttons.just_pressed(MouseButton::Left) {
        HARD
    } else if buttons.just_pressed(MouseButton::Right) {
        SOFT
    } else {
        return;
    };
    if egui.ctx_mut().is_ok_and(|c| c.wants_pointer_input()) {
        return;
    }
    let (Ok(window), Ok((camera, eye))) = (windows.single(), cameras.single()) else {
        return;
    };
    let Some(ray) = window
        .cursor_position()
        .and_then(|c| camera.viewport_to_world(eye, c).ok())
    else {
        return;
    };
    throw(&mut commands, &looks, ray.origin, *ray.direction, speed);
}

fn throw(commands: &mut Commands, looks: &Looks, from: Vec3, direction: Vec3, speed: f32) {
    commands.spawn((
        Ball,
        RigidBody::Dynamic,
        Collider::sphere(0.15),
        Mass(0.5),
        LinearVelocity(direction.normalize() * speed),
        Mesh3d(looks.ball.clone()),
        MeshMaterial3d(looks.ball_look.clone()),
        Transform::from_translation(from),
    ));
}

/// `R`: the jellies start again from above the steps, the can stands mended where it
/// stood, the balls go.
fn reset_on_r(
    keys: Res<ButtonInput<KeyCode>>,
    mut jellies: Query<(Entity, &Jelly, &mut Transform, &mut LinearVelocity), Without<Can>>,
    mut cans: Query<
        (
            Entity,
            &mut Transform,
            &mut LinearVelocity,
            &mut AngularVelocity,
        ),
        (With<Can>, Without<Jelly>),
    >,
    balls: Query<Entity, With<Ball>>,
    mut commands: Commands,
) {
    if !keys.just_pressed(KeyCode::KeyR) {
        return;
    }
    for (entity, jelly, mut transform, mut velocity) in &mut jellies {
        transform.translation = jelly.0;
        velocity.0 = Vec3::ZERO;
        commands.trigger(FfdReset { entity });
    }
    for (entity, mut transform, mut velocity, mut spin) in &mut cans {
        *transform = Transform::from_translation(CAN_AT);
        (velocity.0, spin.0) = (Vec3::ZERO, Vec3::ZERO);
        commands.trigger(FfdReset { entity });
    }
    for ball in &balls {
        commands.entity(ball).despawn();
    }
}

/// Balls that rolled far away go.
fn forget_fallen(balls: Query<(Entity, &Transform), With<Ball>>, mut commands: Commands) {
    for (ball, t) in &balls {
        if t.translation.length() > 40.0 {
            commands.entity(ball).despawn();
        }
    }
}

fn panel(
    mut contexts: EguiContexts,
    diagnostics: Res<DiagnosticsStore>,
    cpu: Res<FfdCpuTime>,
    bodies: Query<&FfdSoftBody>,
    can: Query<&FfdSoftBody, With<Can>>,
) -> Result {
    let ctx = contexts.ctx_mut()?;
    let frame_ms = diagnostics
        .get(&FrameTimeDiagnosticsPlugin::FRAME_TIME)
        .and_then(|d| d.smoothed())
        .unwrap_or(0.0);
    let awake = bodies.iter().filter(|b| !b.is_asleep()).count();
    egui::Window::new("Soft lattices")
        .default_pos([10.0, 10.0])
        .show(ctx, |ui| {
            ui.label(format!("frame {frame_ms:.1} ms"));
            ui.label(format!(
                "FFD plugin {:.2} ms",
                cpu.last_frame.as_secs_f64() * 1e3
            ));
            ui.label(format!("{awake} of {} bodies awake", bodies.iter().count()));
            if let Ok(can) = can.single() {
                ui.label(format!("the can's deepest dent: {:.3}", can.dent()));
            }
            ui.separator();
            ui.label(format!("left click: a hard throw ({HARD} m/s)"));
            ui.label(format!("right click: a soft throw ({SOFT} m/s)"));
            ui.label("R: drop the jellies again, stand the can up mended");
        });
    Ok(())
}

/// The frame count of an unattended run.
#[derive(Resource)]
struct Frame(u32);

/// `--screenshot`: a hard ball at the can 8 frames before the shot.
fn unattended(
    args: Res<Args>,
    mut frame: ResMut<Frame>,
    looks: Res<Looks>,
    mut commands: Commands,
    mut exit: MessageWriter<AppExit>,
) {
    let Some(path) = args.screenshot.as_ref() else {
        return;
    };
    // Late, so that the dent is seen before the can has slid far (a software renderer's
    // frames are a quarter second of simulation each).
    if frame.0 == args.frames.saturating_sub(8) {
        let from = CAN_AT + Vec3::new(-0.8, 0.3, 3.0);
        throw(&mut commands, &looks, from, CAN_AT - from, HARD);
    }
    shoot_and_exit(path, args.frames, &mut frame.0, &mut commands, &mut exit);
}
