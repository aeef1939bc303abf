//! A scene made in Blender, deformed in Bevy as Blender deforms it: Suzanne in two
//! lattices (a keyframed B-spline lattice that squashes and twists her, then a Catmull-Rom
//! lattice that bulges her top half through the vertex group "top"), from
//! `assets/blender/lattice_scene.glb` (Blender's glTF export, modifiers not applied) and
//! `lattice_scene.ffd.json` (`tools/blender/bevy_ffd_export.py`), both written by
//! `tools/blender/make_example.py`. The lattice animation plays at the scene's 24 fps.
//!
//! `cargo run --release --example blender [-- --frame 12] [--screenshot out.png --frames 30]`
//!
//! `--frame F` holds Blender's frame F (compare with `assets/blender/lattice_scene_f12.png`,
//! Blender's own render of frame 12); unattended runs advance time by 1/24 s a frame, so
//! two runs with the same flags give the same picture.

use std::time::Duration;

use bevy::gltf::GltfPlugin;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_ffd::blender::FfdBlenderLattice;
use bevy_ffd::prelude::*;
use bevy_ffd::{ATTRIBUTE_FFD_WEIGHTS, FfdFromBlender};
use bevy_ffd_examples::demo::startup::shoot_and_exit;

#[derive(Resource, Default)]
struct Args {
    frame: Option<f32>,
    screenshot: Option<std::path::PathBuf>,
    frames: u32,
}

fn args() -> Result<Args, String> {
    let mut out = Args {
        frames: 30,
        ..default()
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = || it.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--frame" => out.frame = Some(value()?.parse().map_err(|_| "--frame: a number")?),
            "--screenshot" => out.screenshot = Some(value()?.into()),
            "--frames" => out.frames = value()?.parse().map_err(|_| "--frames: a number")?,
            _ => {
                return Err(format!(
                    "unknown argument {a}\nusage: blender [--frame F] [--screenshot PATH --frames N]"
                ));
            }
        }
    }
    Ok(out)
}

fn main() -> AppExit {
    let args = match args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            return AppExit::from_code(2);
        }
    };
    let mut app = App::new();
    app.add_plugins((
        DefaultPlugins
            .set(WindowPlugin {
                primary_window: Some(Window {
                    title: "bevy_ffd: a Blender scene".into(),
                    resolution: (640, 360).into(),
                    ..default()
                }),
                ..default()
            })
            // The exporter stores vertex groups as `_FFD_WEIGHT`, `_FFD_WEIGHT_1`, …
            .set(
                ATTRIBUTE_FFD_WEIGHTS
                    .iter()
                    .fold(GltfPlugin::default(), |p, a| {
                        p.add_custom_vertex_attribute(a.name, *a)
                    }),
            ),
        FfdPlugin::default(),
    ))
    .insert_resource(ClearColor(Color::srgb(0.2, 0.2, 0.21)))
    .insert_resource(GlobalAmbientLight {
        brightness: 300.0,
        ..default()
    })
    .add_systems(Startup, setup)
    .add_systems(Update, hold_frame);
    if args.screenshot.is_some() {
        // A fixed step: the animation reaches the same frame in every run.
        app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / 24.0,
        )))
        .add_systems(Update, unattended);
    }
    app.insert_resource(args);
    app.run()
}

fn setup(mut commands: Commands, assets: Res<AssetServer>) {
    // The glTF scene brings Blender's camera and sun; the lattices come from the .ffd.json.
    commands.spawn((
        SceneRoot(assets.load(GltfAssetLabel::Scene(0).from_asset("blender/lattice_scene.glb"))),
        FfdFromBlender {
            scene: assets.load("blender/lattice_scene.ffd.json"),
        },
    ));
}

/// `--frame F`: every animated lattice stops at Blender's frame F.
fn hold_frame(
    args: Res<Args>,
    mut lattices: Query<&mut FfdBlenderLattice, Added<FfdBlenderLattice>>,
) {
    let Some(frame) = args.frame else { return };
    for mut l in &mut lattices {
        if l.frames.len() > 1 {
            l.playing = false;
            l.seconds = (frame - l.frame_start) / l.fps;
        }
    }
}

fn unattended(
    args: Res<Args>,
    mut frame: Local<u32>,
    mut commands: Commands,
    mut exit: MessageWriter<AppExit>,
) {
    if let Some(path) = &args.screenshot {
        shoot_and_exit(path, args.frames, &mut frame, &mut commands, &mut exit);
    }
}
