//! The classic FFD teaching demo: a ball inside a lattice. Left-click a red control point
//! to select it (Shift+click adds), drag the gizmo to deform, `R` resets, Ctrl+Z / Ctrl+Shift+Z
//! undo and redo. Right mouse orbits, middle pans, the wheel zooms. The panel on the left
//! changes the lattice.
//!
//! `cargo run --release --example ball [-- --screenshot out.png --frames 90 --preset twist]`

use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::picking::Pickable;
use bevy::picking::mesh_picking::MeshPickingPlugin;
use bevy::prelude::*;
use bevy::window::WindowResolution;
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};
use bevy_ffd::prelude::*;
use bevy_ffd::{FfdMeshState, FfdStats};
use bevy_ffd_examples::demo::presets::Preset;
use bevy_ffd_examples::demo::proxy::{GizmoProxy, point_world_position};
use bevy_ffd_examples::demo::startup::{StartBasis, Unattended, start_basis, unattended};
use bevy_ffd_examples::demo::{
    DemoCommand, DemoLattice, DemoModel, DemoPlugin, DemoState, History, PresetPlayer, Selected,
    cli, obj,
};
use transform_gizmo_bevy::{
    GizmoCamera, GizmoMode, GizmoOptions, GizmoTarget, TransformGizmoPlugin,
};

fn main() -> AppExit {
    let args = match cli::parse(std::env::args().skip(1)) {
        Ok(a) => a,
        Err(msg) => {
            if msg.is_empty() {
                println!("{}", cli::USAGE);
                return AppExit::Success;
            }
            eprintln!("ball: {msg}\n{}", cli::USAGE);
            return AppExit::from_code(2);
        }
    };
    let mut app = App::new();
    app.add_plugins(DefaultPlugins.set(WindowPlugin {
        primary_window: Some(Window {
            title: "bevy_ffd: free-form deformation".into(),
            resolution: WindowResolution::new(1280, 720),
            ..default()
        }),
        ..default()
    }))
    .add_plugins((
        MeshPickingPlugin,
        TransformGizmoPlugin,
        EguiPlugin::default(),
        bevy_obj::ObjPlugin,
        bevy::diagnostic::FrameTimeDiagnosticsPlugin::default(),
        FfdPlugin::default(),
        FfdGizmoPlugin,
        DemoPlugin,
    ))
    .insert_resource(GizmoOptions {
        gizmo_modes: GizmoMode::all_translate(),
        // The gizmo's default hotkeys bind R to rotate; R resets here.
        hotkeys: None,
        ..default()
    })
    .insert_resource(ClearColor(Color::srgb(0.11, 0.12, 0.14)))
    .insert_resource(Panel::default())
    .insert_resource(PanelInputs::default())
    .add_systems(Startup, setup)
    .add_systems(
        Update,
        (interaction_state, orbit_camera, show_points, draw_wireframe),
    )
    .add_systems(EguiPrimaryContextPass, panel)
    .add_observer(decorate_point)
    .add_observer(on_select)
    .add_observer(on_deselect);
    if let Some(path) = args.screenshot.clone() {
        app.insert_resource(Unattended::new(path, args.frames))
            .add_systems(Update, unattended);
    }
    if let Some(preset) = args.preset {
        app.world_mut().resource_mut::<PresetPlayer>().play(preset);
    }
    if let Some(basis) = args.basis {
        app.insert_resource(StartBasis::new(basis))
            .add_systems(Update, start_basis);
    }
    app.run()
}

/// Materials and meshes shared by the control points.
#[derive(Resource)]
struct PointLook {
    mesh: Handle<Mesh>,
    red: Handle<StandardMaterial>,
    selected: Handle<StandardMaterial>,
}

/// Panel state that other systems react to (they watch it for changes).
#[derive(Resource)]
struct Panel {
    show_points: bool,
    wireframe: bool,
}

impl Default for Panel {
    fn default() -> Self {
        Self {
            show_points: true,
            wireframe: false,
        }
    }
}

/// Panel inputs that only the panel reads. Kept apart from [`Panel`] because egui edits
/// them through `&mut` every frame, which would mark `Panel` changed every frame.
#[derive(Resource)]
struct PanelInputs {
    obj_path: String,
    plot_axis: usize,
    /// The lattice's rotation, degrees about Y and X.
    yaw: f32,
    pitch: f32,
}

impl Default for PanelInputs {
    fn default() -> Self {
        Self {
            obj_path: "assets/ball.obj".into(),
            plot_axis: 0,
            yaw: 0.0,
            pitch: 0.0,
        }
    }
}

/// Right-drag orbits, middle-drag pans, the wheel zooms.
#[derive(Component)]
struct Orbit {
    focus: Vec3,
    yaw: f32,
    pitch: f32,
    distance: f32,
}

fn setup(
    mut commands: Commands,
    mut state: ResMut<DemoState>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut images: ResMut<Assets<Image>>,
) {
    let orbit = Orbit {
        focus: Vec3::ZERO,
        yaw: 0.6,
        pitch: 0.35,
        distance: 5.5,
    };
    commands.spawn((
        Camera3d::default(),
        orbit_transform(&orbit),
        orbit,
        GizmoCamera,
    ));
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadows_enabled: true,
            ..default()
        },
        Transform::from_xyz(3.0, 6.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.insert_resource(GlobalAmbientLight {
        brightness: 250.0,
        ..default()
    });
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(12.0, 12.0))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: Color::srgb(0.22, 0.23, 0.26),
            perceptual_roughness: 0.95,
            ..default()
        })),
        Transform::from_xyz(0.0, -1.45, 0.0),
        Pickable::IGNORE,
    ));
    commands.insert_resource(PointLook {
        mesh: meshes.add(Sphere::new(0.055).mesh().ico(2).unwrap()),
        red: materials.add(StandardMaterial {
            base_color: Color::srgb(0.9, 0.1, 0.1),
            unlit: true,
            ..default()
        }),
        selected: materials.add(StandardMaterial {
            base_color: Color::srgb(1.0, 0.85, 0.1),
            unlit: true,
            ..default()
        }),
    });
    let lattice = commands
        .spawn((
            FfdLattice::new(UVec3::splat(3)).with_frame(FfdFrame::Fit { padding: 0.08 }),
            ShowFfdLattice::default(),
            DemoLattice,
        ))
        .id();
    // The ball is built into the binary, so the demo works wherever it is started.
    let ball = match obj::parse(include_bytes!("../assets/ball.obj")) {
        Ok(m) => meshes.add(m),
        Err(e) => {
            state.message = Some(format!("The built-in ball: {e}"));
            meshes.add(Sphere::new(1.0).mesh().uv(48, 24))
        }
    };
    commands.spawn((
        Mesh3d(ball),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color_texture: Some(images.add(checker())),
            perceptual_roughness: 0.4,
            ..default()
        })),
        Transform::default(),
        // Clicks go through the ball to the control points inside and behind it.
        Pickable::IGNORE,
        FfdTarget(lattice),
        DemoModel,
    ));
}

/// A checker texture (16 × 8 squares over the UVs), so twisting and stretching show.
fn checker() -> Image {
    use bevy::asset::RenderAssetUsages;
    use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
    let (w, h) = (512u32, 256u32);
    let mut data = Vec::with_capacity((w * h * 4) as usize);
    for y in 0..h {
        for x in 0..w {
            let dark = ((x / 32) + (y / 32)) % 2 == 0;
            data.extend_from_slice(if dark {
                &[35, 90, 200, 255]
            } else {
                &[235, 235, 240, 255]
            });
        }
    }
    Image::new(
        Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        data,
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::default(),
    )
}

fn orbit_transform(o: &Orbit) -> Transform {
    let rot = Quat::from_euler(EulerRot::YXZ, o.yaw, -o.pitch, 0.0);
    Transform::from_translation(o.focus + rot * Vec3::Z * o.distance).looking_at(o.focus, Vec3::Y)
}

/// Red, pickable dots for every control point the plugin spawns.
fn decorate_point(add: On<Add, FfdControlPoint>, look: Res<PointLook>, mut commands: Commands) {
    commands
        .entity(add.entity)
        .insert((Mesh3d(look.mesh.clone()), MeshMaterial3d(look.red.clone())));
}

/// A selected point gets a root-level proxy for the gizmo to move (see
/// `demo::proxy`): the gizmo treats its target's local transform as world space.
fn on_select(
    add: On<Add, Selected>,
    look: Res<PointLook>,
    points: Query<(&ChildOf, &mut Transform), (With<FfdControlPoint>, Without<GizmoProxy>)>,
    lattices: Query<&GlobalTransform, With<FfdLattice>>,
    mut commands: Commands,
) {
    let point = add.entity;
    commands
        .entity(point)
        .insert(MeshMaterial3d(look.selected.clone()));
    let world = point_world_position(point, &points, &lattices).unwrap_or_default();
    commands.spawn((GizmoProxy::new(point, world), GizmoTarget::default()));
}

fn on_deselect(
    remove: On<Remove, Selected>,
    look: Res<PointLook>,
    proxies: Query<(Entity, &GizmoProxy)>,
    mut commands: Commands,
) {
    if let Ok(mut e) = commands.get_entity(remove.entity) {
        e.try_insert(MeshMaterial3d(look.red.clone()));
    }
    for (proxy, p) in &proxies {
        if p.point == remove.entity {
            commands.entity(proxy).try_despawn();
        }
    }
}

/// Tells the demo logic whether the pointer is on the panel or dragging the gizmo.
fn interaction_state(
    mut state: ResMut<DemoState>,
    gizmos: Query<&GizmoTarget>,
    egui: Option<Res<bevy_egui::input::EguiWantsInput>>,
) {
    state.dragging = gizmos.iter().any(|g| g.is_active());
    state.pointer_over_ui = egui.as_ref().is_some_and(|e| e.wants_any_pointer_input());
    state.keyboard_over_ui = egui.as_ref().is_some_and(|e| e.wants_any_keyboard_input());
}

fn orbit_camera(
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    state: Res<DemoState>,
    gizmos: Query<&GizmoTarget>,
    mut cams: Query<(&mut Orbit, &mut Transform)>,
) {
    if state.pointer_over_ui || gizmos.iter().any(|g| g.is_focused() || g.is_active()) {
        return;
    }
    let Ok((mut o, mut t)) = cams.single_mut() else {
        return;
    };
    let d = motion.delta;
    if buttons.pressed(MouseButton::Right) {
        o.yaw -= d.x * 0.006;
        o.pitch = (o.pitch + d.y * 0.006).clamp(-1.4, 1.4);
    }
    if buttons.pressed(MouseButton::Middle) {
        let right = t.right().as_vec3();
        let up = t.up().as_vec3();
        let k = o.distance * 0.0015;
        o.focus += (-right * d.x + up * d.y) * k;
    }
    if scroll.delta.y != 0.0 {
        o.distance = (o.distance * (1.0 - scroll.delta.y * 0.1)).clamp(1.0, 40.0);
    }
    *t = orbit_transform(&o);
}

/// The deformed mesh's triangle edges, drawn with gizmos (works on every GPU, unlike a
/// polygon-mode wireframe).
fn draw_wireframe(
    panel: Res<Panel>,
    models: Query<(&Mesh3d, &GlobalTransform), With<DemoModel>>,
    meshes: Res<Assets<Mesh>>,
    mut gizmos: Gizmos,
) {
    if !panel.wireframe {
        return;
    }
    let color = Color::srgba(0.05, 0.05, 0.08, 0.8);
    for (mesh3d, transform) in &models {
        let Some(mesh) = meshes.get(&mesh3d.0) else {
            continue;
        };
        let Some(bevy::mesh::VertexAttributeValues::Float32x3(p)) =
            mesh.attribute(Mesh::ATTRIBUTE_POSITION)
        else {
            continue;
        };
        let Some(indices) = mesh.indices() else {
            continue;
        };
        let at = |i: usize| transform.transform_point(Vec3::from(p[i]) * 1.002);
        let idx: Vec<usize> = indices.iter().collect();
        for tri in idx.chunks_exact(3) {
            let (a, b, c) = (at(tri[0]), at(tri[1]), at(tri[2]));
            gizmos.line(a, b, color);
            gizmos.line(b, c, color);
            gizmos.line(c, a, color);
        }
    }
}

fn show_points(panel: Res<Panel>, mut points: Query<&mut Visibility, With<FfdControlPoint>>) {
    if !panel.is_changed() {
        return;
    }
    for mut v in &mut points {
        *v = if panel.show_points {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        };
    }
}

#[allow(clippy::too_many_arguments)]
fn panel(
    mut contexts: EguiContexts,
    mut panel: ResMut<Panel>,
    mut inputs: ResMut<PanelInputs>,
    mut lattices: Query<
        (
            Entity,
            &mut FfdLattice,
            &FfdLatticeState,
            &mut Transform,
            Has<ShowFfdLattice>,
        ),
        With<DemoLattice>,
    >,
    mut weights: Query<&mut FfdWeight, With<Selected>>,
    mut models: Query<(&Mesh3d, Option<&FfdMeshState>), With<DemoModel>>,
    model_entity: Query<Entity, With<DemoModel>>,
    mut player: ResMut<PresetPlayer>,
    mut commands_out: MessageWriter<DemoCommand>,
    mut state: ResMut<DemoState>,
    history: Res<History>,
    stats: Res<FfdStats>,
    diagnostics: Res<bevy::diagnostic::DiagnosticsStore>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut commands: Commands,
) -> Result {
    let ctx = contexts.ctx_mut()?;
    let Ok((lattice_entity, mut lattice, lstate, mut lattice_transform, drawn)) =
        lattices.single_mut()
    else {
        return Ok(());
    };
    egui::SidePanel::left("ffd")
        .default_width(290.0)
        .show(ctx, |ui| {
            ui.heading("Free-form deformation");
            ui.label("Click a red point, drag the arrows. R resets, Ctrl+Z undoes.");
            ui.separator();

            ui.strong("Lattice");
            let mut d = lattice.divisions;
            for (axis, name) in ["l (s)", "m (t)", "n (u)"].iter().enumerate() {
                ui.add(egui::Slider::new(&mut d[axis], 1..=8).text(*name));
            }
            if d != lattice.divisions {
                lattice.divisions = d;
                for a in 0..3 {
                    if let FfdBasis::BSpline { degree } = &mut lattice.bases[a] {
                        *degree = (*degree).min(d[a]);
                    }
                }
            }
            if ui.button("Paper's figure: l = 1, m = 2, n = 3").clicked() {
                lattice.divisions = UVec3::new(1, 2, 3);
                lattice.bases = [FfdBasis::Bernstein; 3];
            }

            ui.horizontal(|ui| {
                ui.label("Rotate lattice");
                let (yaw, pitch) = (inputs.yaw, inputs.pitch);
                ui.add(
                    egui::DragValue::new(&mut inputs.yaw)
                        .suffix("° yaw")
                        .speed(1.0),
                );
                ui.add(
                    egui::DragValue::new(&mut inputs.pitch)
                        .suffix("° pitch")
                        .speed(1.0),
                );
                if (yaw, pitch) != (inputs.yaw, inputs.pitch) {
                    lattice_transform.rotation = Quat::from_euler(
                        EulerRot::YXZ,
                        inputs.yaw.to_radians(),
                        inputs.pitch.to_radians(),
                        0.0,
                    );
                }
            });

            ui.strong("Basis per axis");
            for (a, name) in ["s", "t", "u"].iter().enumerate() {
                ui.horizontal(|ui| {
                    ui.label(*name);
                    let mut b = lattice.bases[a];
                    let mut spline = matches!(b, FfdBasis::BSpline { .. });
                    ui.radio_value(&mut spline, false, "Bernstein");
                    ui.radio_value(&mut spline, true, "B-spline");
                    b = match (spline, b) {
                        (false, _) => FfdBasis::Bernstein,
                        (true, FfdBasis::BSpline { degree }) => FfdBasis::BSpline { degree },
                        (true, FfdBasis::Bernstein) => FfdBasis::BSpline {
                            degree: lattice.divisions[a].min(3),
                        },
                    };
                    if let FfdBasis::BSpline { degree } = &mut b {
                        ui.add(
                            egui::Slider::new(degree, 1..=lattice.divisions[a].min(5))
                                .text("degree"),
                        );
                    }
                    if b != lattice.bases[a] {
                        lattice.bases[a] = b;
                    }
                });
            }
            let mut w: Vec<_> = weights.iter_mut().collect();
            if let Some(first) = w.first() {
                let mut v = first.0;
                ui.add(
                    egui::Slider::new(&mut v, 0.1..=5.0)
                        .logarithmic(true)
                        .text("NURBS weight (selected)"),
                );
                if v != first.0 {
                    for wi in &mut w {
                        wi.0 = v;
                    }
                }
            } else {
                ui.weak("Select a point to set its NURBS weight.");
            }
            ui.horizontal(|ui| {
                ui.label("Outside");
                let mut o = lattice.outside;
                ui.radio_value(&mut o, FfdOutside::FollowBoundary, "follow boundary");
                ui.radio_value(&mut o, FfdOutside::Unaffected, "unaffected");
                if o != lattice.outside {
                    lattice.outside = o;
                }
            });
            let mut strength = lattice.strength;
            ui.add(egui::Slider::new(&mut strength, 0.0..=1.0).text("strength"));
            if strength != lattice.strength {
                lattice.strength = strength;
            }

            ui.separator();
            ui.strong("Presets");
            ui.horizontal_wrapped(|ui| {
                for p in Preset::ALL {
                    if ui.button(p.name()).clicked() {
                        player.play(p);
                    }
                }
            });

            ui.separator();
            ui.horizontal(|ui| {
                let mut draw = drawn;
                ui.checkbox(&mut draw, "lattice");
                if draw != drawn {
                    if draw {
                        commands
                            .entity(lattice_entity)
                            .insert(ShowFfdLattice::default());
                    } else {
                        commands.entity(lattice_entity).remove::<ShowFfdLattice>();
                    }
                }
                let mut show = panel.show_points;
                ui.checkbox(&mut show, "control points");
                if show != panel.show_points {
                    panel.show_points = show;
                }
                let mut wire = panel.wireframe;
                ui.checkbox(&mut wire, "wireframe");
                if wire != panel.wireframe {
                    panel.wireframe = wire;
                }
            });
            ui.horizontal(|ui| {
                if ui.button("Reset (R)").clicked() {
                    commands_out.write(DemoCommand::Reset);
                }
                if ui
                    .add_enabled(history.undo_steps() > 0, egui::Button::new("Undo"))
                    .clicked()
                {
                    commands_out.write(DemoCommand::Undo);
                }
                if ui
                    .add_enabled(history.redo_steps() > 0, egui::Button::new("Redo"))
                    .clicked()
                {
                    commands_out.write(DemoCommand::Redo);
                }
                if ui.button("Export OBJ").clicked()
                    && let Ok((mesh3d, _)) = models.single_mut()
                {
                    state.message = Some(match meshes.get(&mesh3d.0) {
                        Some(m) => match obj::export(m, std::path::Path::new("ffd_export.obj")) {
                            Ok(p) => format!("Exported to {}", p.display()),
                            Err(e) => e,
                        },
                        None => "The model is not loaded yet.".into(),
                    });
                }
            });
            ui.horizontal(|ui| {
                ui.add(egui::TextEdit::singleline(&mut inputs.obj_path).desired_width(180.0));
                if ui.button("Open OBJ").clicked() {
                    match obj::load(std::path::Path::new(&inputs.obj_path)) {
                        Ok(m) => {
                            let h = meshes.add(m);
                            if let Ok(e) = model_entity.single() {
                                commands.entity(e).insert(Mesh3d(h));
                            }
                            state.message = Some(format!("Opened {}", inputs.obj_path));
                        }
                        Err(e) => state.message = Some(e),
                    }
                }
            });
            if let Some(m) = &state.message {
                ui.colored_label(egui::Color32::LIGHT_YELLOW, m);
            }

            ui.separator();
            ui.strong("Basis functions");
            ui.horizontal(|ui| {
                for (a, n) in ["s", "t", "u"].iter().enumerate() {
                    ui.radio_value(&mut inputs.plot_axis, a, *n);
                }
            });
            let a = inputs.plot_axis;
            let basis: ffd_core::AxisBasis = lattice.bases[a].into();
            let div = lattice.divisions[a];
            let samples: Vec<(f64, Vec<f32>)> = (0..=120)
                .map(|k| {
                    let s = k as f32 / 120.0;
                    let mut v = vec![0.0; div as usize + 1];
                    basis.evaluate(div, s, &mut v, None);
                    (s as f64, v)
                })
                .collect();
            egui_plot::Plot::new("basis")
                .height(120.0)
                .allow_drag(false)
                .allow_zoom(false)
                .show(ui, |plot| {
                    for i in 0..=div as usize {
                        let pts: Vec<[f64; 2]> =
                            samples.iter().map(|(s, v)| [*s, v[i] as f64]).collect();
                        plot.line(egui_plot::Line::new(format!("B{i}"), pts));
                    }
                });

            ui.separator();
            let fps = diagnostics
                .get(&bevy::diagnostic::FrameTimeDiagnosticsPlugin::FPS)
                .and_then(|d| d.smoothed())
                .unwrap_or(0.0);
            let verts = models
                .iter()
                .filter_map(|(_, s)| s.map(|s| s.vertex_count()))
                .sum::<usize>();
            ui.label(format!(
                "{verts} vertices, {} control points",
                lstate.control_lattice().map_or(0, |l| l.point_count())
            ));
            ui.label(format!(
                "deform: {:.2} ms (last change), {fps:.0} fps",
                stats.deform_time.as_secs_f64() * 1e3
            ));
        });
    Ok(())
}
