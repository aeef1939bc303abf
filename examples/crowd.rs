//! A crowd of wobbling jelly props, or one hero mesh of millions of vertices, each in its
//! own lattice whose control points swing every frame: the case the GPU path is for. The
//! panel switches between CPU and GPU deformation and shows the frame time and the CPU
//! time of the FFD plugin's systems.
//!
//! ```text
//! cargo run --release --example crowd                     # 1,000 props, on the GPU
//! cargo run --release --example crowd -- --cpu            # the same on the CPU
//! cargo run --release --example crowd -- --count 10000    # 10,000 props
//! cargo run --release --example crowd -- --hero 4000000   # one 4M-vertex mesh
//! cargo run --release --example crowd -- --screenshot crowd.png --frames 60
//! cargo run --release --example crowd -- --draws --screenshot c.png --frames 40
//! ```
//!
//! `--draws` prints, from the render world, how many draws each pass makes (Bevy's
//! binned phases: a multidraw batch set, an instanced batch or an unbatched mesh each
//! count one): on the GPU path every prop with the same mesh and `StandardMaterial`
//! shares one `FfdMaterial`, so they batch.
//!
//! Frame rates under a software renderer (Xvfb + lavapipe) say nothing about a GPU.

use bevy::diagnostic::{DiagnosticsStore, FrameTimeDiagnosticsPlugin};
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};
use bevy_ffd::prelude::*;
use bevy_ffd::{FfdCpuTime, FfdMeshState, FfdStats};
use bevy_ffd_examples::demo::cli::{or_usage, positive, shared_flag, window};
use bevy_ffd_examples::demo::startup::shoot_and_exit;

const USAGE: &str =
    "usage: crowd [--count N | --hero VERTICES] [--cpu] [--screenshot PATH] [--frames N]

  --count N          N wobbling props of 561 vertices each (default 1000; --props N
                     is the same)
  --hero VERTICES    one sphere of about VERTICES vertices instead
  --cpu              start with CPU deformation (the panel switches)
  --screenshot PATH  render, save a PNG screenshot to PATH and exit
  --frames N         frames to render before the screenshot (default 60)
  --draws            print the draws per pass (render world) at frame 30";

/// What to show.
#[derive(Resource, Clone, Debug)]
struct Args {
    props: usize,
    hero: Option<usize>,
    gpu: bool,
    screenshot: Option<std::path::PathBuf>,
    frames: u32,
    draws: bool,
}

fn parse(args: impl IntoIterator<Item = String>) -> Result<Args, String> {
    let mut out = Args {
        props: 1000,
        hero: None,
        gpu: true,
        screenshot: None,
        frames: 60,
        draws: false,
    };
    let mut it = args.into_iter();
    while let Some(flag) = it.next() {
        let mut number = |name: &str| positive(name, it.next());
        match flag.as_str() {
            "--count" => out.props = number("--count")?,
            "--props" => out.props = number("--props")?,
            "--hero" => out.hero = Some(number("--hero")?),
            "--frames" => out.frames = number("--frames")? as u32,
            "--cpu" => out.gpu = false,
            "--draws" => out.draws = true,
            other => shared_flag(other, &mut it, &mut out.screenshot)?,
        }
    }
    Ok(out)
}

fn main() -> AppExit {
    let args = match or_usage("crowd", USAGE, parse(std::env::args().skip(1))) {
        Ok(a) => a,
        Err(exit) => return exit,
    };
    let mut app = App::new();
    app.add_plugins(DefaultPlugins.set(window("bevy_ffd: a crowd of lattices")))
        .add_plugins((
            EguiPlugin::default(),
            FrameTimeDiagnosticsPlugin::default(),
            FfdPlugin::default(),
            FfdGpuPlugin,
        ))
        .insert_resource(ClearColor(Color::srgb(0.11, 0.12, 0.14)))
        .insert_resource(args.clone())
        .init_resource::<PluginTime>()
        .add_systems(Startup, setup)
        .add_systems(Update, wobble)
        .add_systems(EguiPrimaryContextPass, panel)
        .add_systems(Update, smooth_cpu_time);
    if args.screenshot.is_some() {
        app.add_systems(Update, unattended);
    }
    if args.draws {
        use bevy::render::{Render, RenderApp, RenderSystems};
        app.add_systems(Update, count_materials);
        app.sub_app_mut(RenderApp)
            .add_systems(Render, count_draws.in_set(RenderSystems::Prepare));
    }
    app.run()
}

/// Draws in one binned phase: a multidraw batch set, a batch of instances of one mesh,
/// an unbatched entity, each one.
fn draws<P: bevy::render::render_phase::BinnedPhaseItem>(
    phase: &bevy::render::render_phase::BinnedRenderPhase<P>,
) -> usize {
    phase.multidrawable_meshes.len()
        + phase.batchable_meshes.len()
        + phase
            .unbatchable_meshes
            .values()
            .map(|u| u.entities.len())
            .sum::<usize>()
        + phase.non_mesh_items.len()
}

/// `--draws`: the camera's opaque pass and the shadow passes, at render frame 30.
fn count_draws(
    opaque: Res<
        bevy::render::render_phase::ViewBinnedRenderPhases<bevy::core_pipeline::core_3d::Opaque3d>,
    >,
    shadow: Res<bevy::render::render_phase::ViewBinnedRenderPhases<bevy::pbr::Shadow>>,
    mut frame: Local<u32>,
) {
    *frame += 1;
    if *frame != 30 {
        return;
    }
    let per_view = |v: Vec<usize>| format!("{v:?}");
    println!(
        "crowd: draws per pass: opaque {}, shadow {} (per view)",
        per_view(opaque.values().map(draws).collect()),
        per_view(shadow.values().map(draws).collect()),
    );
}

/// `--draws`: the materials the props are drawn with, at frame 30.
fn count_materials(
    gpu: Option<Res<Assets<FfdMaterial>>>,
    standard: Res<Assets<StandardMaterial>>,
    props: Query<(), With<FfdTarget>>,
    mut frame: Local<u32>,
) {
    *frame += 1;
    if *frame == 30 {
        println!(
            "crowd: {} props, {} FfdMaterials, {} StandardMaterials",
            props.iter().count(),
            gpu.map_or(0, |m| m.len()),
            standard.len()
        );
    }
}

/// A wobbling lattice and the phase of its swing.
#[derive(Component)]
struct Prop {
    phase: f32,
    /// How far its top swings, in lattice units.
    amplitude: f32,
}

/// The FFD plugin's CPU time per frame ([`FfdCpuTime`]), smoothed for reading.
#[derive(Resource, Default)]
struct PluginTime {
    smoothed_ms: f64,
}

fn smooth_cpu_time(cpu: Res<FfdCpuTime>, mut t: ResMut<PluginTime>) {
    let ms = cpu.last_frame.as_secs_f64() * 1e3;
    t.smoothed_ms = if t.smoothed_ms == 0.0 {
        ms
    } else {
        0.95 * t.smoothed_ms + 0.05 * ms
    };
}

fn setup(
    args: Res<Args>,
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let on = if args.gpu {
        FfdDeformOn::Gpu
    } else {
        FfdDeformOn::Cpu
    };
    let (count, side, mesh, spacing) = match args.hero {
        Some(v) => {
            // (sectors + 1)(stacks + 1) vertices with sectors = 2·stacks.
            let stacks = ((v as f64 / 2.0).sqrt() as u32).max(4);
            let mesh = Sphere::new(2.0).mesh().uv(2 * stacks, stacks);
            (1, 1, mesh, 0.0)
        }
        None => {
            let side = (args.props as f64).sqrt().ceil() as usize;
            (args.props, side, Sphere::new(0.5).mesh().uv(32, 16), 1.6)
        }
    };
    let mesh = meshes.add(mesh);
    let colors = [
        Color::srgb(0.85, 0.25, 0.3),
        Color::srgb(0.25, 0.6, 0.9),
        Color::srgb(0.35, 0.8, 0.4),
        Color::srgb(0.95, 0.75, 0.2),
    ];
    let looks: Vec<Handle<StandardMaterial>> = colors
        .iter()
        .map(|c| {
            materials.add(StandardMaterial {
                base_color: *c,
                perceptual_roughness: 0.35,
                ..default()
            })
        })
        .collect();
    let half = (side as f32 - 1.0) * spacing / 2.0;
    for i in 0..count {
        let at = Vec3::new(
            (i % side) as f32 * spacing - half,
            0.0,
            (i / side) as f32 * spacing - half,
        );
        let lattice = commands
            .spawn((
                FfdLattice::new(UVec3::splat(2)),
                on,
                Prop {
                    phase: i as f32 * 0.7,
                    amplitude: if args.hero.is_some() { 0.6 } else { 0.18 },
                },
                Transform::from_translation(at),
                Visibility::default(),
            ))
            .id();
        commands.spawn((
            Mesh3d(mesh.clone()),
            MeshMaterial3d(looks[i % looks.len()].clone()),
            FfdTarget(lattice),
            ChildOf(lattice),
        ));
    }
    let reach = (half + 3.0).max(6.0);
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(reach * 0.6, reach * 0.55, reach * 0.9).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadows_enabled: true,
            ..default()
        },
        Transform::from_xyz(3.0, 6.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(reach * 4.0, reach * 4.0))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: Color::srgb(0.22, 0.23, 0.26),
            perceptual_roughness: 0.95,
            ..default()
        })),
        Transform::from_xyz(0.0, -0.6 * if args.hero.is_some() { 4.0 } else { 1.0 }, 0.0),
    ));
}

/// Swings the top layer of every lattice (and the middle one by half), a jelly's wobble.
fn wobble(
    time: Res<Time>,
    props: Query<(&Prop, &FfdLatticeState)>,
    mut points: Query<(&FfdControlPoint, &ChildOf, &mut Transform)>,
) {
    let t = time.elapsed_secs();
    for (point, parent, mut transform) in &mut points {
        let Ok((prop, state)) = props.get(parent.parent()) else {
            continue;
        };
        let Some(control) = state.control_lattice() else {
            continue;
        };
        let Some(i) = control.index_of(point.index) else {
            continue;
        };
        let height = point.index.y as f32 / control.divisions().y as f32;
        let swing = Vec3::new(
            (3.1 * t + prop.phase).sin(),
            0.4 * (4.3 * t + prop.phase).sin(),
            (2.3 * t + 1.3 * prop.phase).cos(),
        );
        transform.translation = control.rest_points()[i] + swing * prop.amplitude * height * height;
    }
}

fn panel(
    mut contexts: EguiContexts,
    args: Res<Args>,
    time: Res<PluginTime>,
    diagnostics: Res<DiagnosticsStore>,
    stats: Res<FfdStats>,
    mut lattices: Query<&mut FfdDeformOn, With<Prop>>,
    meshes: Query<&FfdMeshState>,
) -> Result {
    let ctx = contexts.ctx_mut()?;
    let vertices: usize = meshes.iter().map(FfdMeshState::vertex_count).sum();
    let frame_ms = diagnostics
        .get(&FrameTimeDiagnosticsPlugin::FRAME_TIME)
        .and_then(|d| d.smoothed())
        .unwrap_or(0.0);
    let mut on_gpu = lattices
        .iter()
        .next()
        .is_some_and(|d| *d == FfdDeformOn::Gpu);
    egui::Window::new("Crowd")
        .default_pos([10.0, 10.0])
        .show(ctx, |ui| {
            ui.label(format!(
                "{} lattice{}, {} deformed vertices",
                meshes.iter().count(),
                if args.hero.is_some() { "" } else { "s" },
                vertices
            ));
            ui.horizontal(|ui| {
                ui.label("deform on");
                ui.radio_value(&mut on_gpu, true, "GPU");
                ui.radio_value(&mut on_gpu, false, "CPU");
            });
            ui.label(format!("frame {frame_ms:.1} ms"));
            ui.label(format!(
                "FFD plugin, CPU: {:.2} ms per frame",
                time.smoothed_ms
            ));
            if !on_gpu {
                ui.label(format!(
                    "CPU path: {} meshes, {} vertices rewritten last frame",
                    stats.meshes_deformed, stats.vertices_deformed
                ));
            }
        });
    let wanted = if on_gpu {
        FfdDeformOn::Gpu
    } else {
        FfdDeformOn::Cpu
    };
    for mut d in &mut lattices {
        if *d != wanted {
            *d = wanted;
        }
    }
    Ok(())
}

/// `--screenshot`: render, save, exit.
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
