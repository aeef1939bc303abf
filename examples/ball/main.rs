//! The classic FFD teaching demo: a ball inside a lattice. Left-click a red control point
//! to select it (Shift+click adds), drag the gizmo to deform, `R` resets, Ctrl+Z /
//! Ctrl+Shift+Z undo and redo. Alt+left-drag on the ball (or a plain drag in surface mode)
//! grabs the surface itself and keeps the grabbed point under the cursor; in surface mode
//! (or with Alt), Shift+click pins points for it (blue). Right mouse orbits, middle pans,
//! the wheel zooms. The panel on the left changes the lattice, keeps the volume and colours
//! the ball by det(J); "deform on the GPU" (or `--gpu`) moves the deformation into the
//! vertex shader.
//!
//! `cargo run --release --example ball [-- --screenshot out.png --frames 90 --preset twist]`

use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::picking::Pickable;
use bevy::picking::mesh_picking::MeshPickingPlugin;
use bevy::picking::mesh_picking::ray_cast::SimplifiedMesh;
use bevy::prelude::*;
use bevy_egui::{EguiPlugin, EguiPrimaryContextPass};
use bevy_ffd::prelude::*;
use bevy_ffd_examples::demo::files::FileCommand;
use bevy_ffd_examples::demo::proxy::{GizmoProxy, ProxiedPoints, point_world_position};
use bevy_ffd_examples::demo::startup::{
    BERNSTEIN_DIVISIONS, StartBasis, Unattended, start_basis, unattended, with_morph,
};
use bevy_ffd_examples::demo::surface::{SurfacePointer, surface_drag};
use bevy_ffd_examples::demo::view::{FrameRequest, distance_to_show};
use bevy_ffd_examples::demo::{
    DemoLattice, DemoModel, DemoPlugin, DemoState, PresetPlayer, Selected, cli, obj, shown_mesh,
};
mod layers_panel;
mod panel;
use panel::{Panel, PanelInputs, panel};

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
    app.add_plugins(DefaultPlugins.set(cli::window("bevy_ffd: free-form deformation")))
        .add_plugins((
            MeshPickingPlugin,
            TransformGizmoPlugin,
            EguiPlugin::default(),
            bevy::diagnostic::FrameTimeDiagnosticsPlugin::default(),
            FfdPlugin::default(),
            FfdGpuPlugin,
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
        .insert_resource(Panel {
            gpu: args.gpu,
            ..default()
        })
        .insert_resource(PanelInputs::default())
        .add_systems(Startup, setup)
        .add_systems(
            Update,
            (
                (interaction_state, pointer_input)
                    .chain()
                    .before(surface_drag),
                (frame_opened_model, orbit_camera).chain(),
                show_points,
                show_weights,
                draw_wireframe,
                (deform_device, volume_view).chain(),
            ),
        )
        .add_observer(decorate_point)
        .add_observer(on_select)
        .add_observer(on_deselect)
        .add_observer(on_pin)
        .add_observer(on_unpin);
    if let Some(path) = args.screenshot.clone() {
        app.insert_resource(Unattended::new(path, args.frames))
            .add_systems(Update, unattended);
    }
    if let Some(preset) = args.preset {
        app.world_mut().resource_mut::<PresetPlayer>().play(preset);
    }
    if !args.no_panel {
        app.add_systems(EguiPrimaryContextPass, panel);
    }
    if let Some(path) = args.open.clone() {
        // Once the ball is bound (its first frame), as a click on "Open OBJ" would.
        app.add_systems(
            Update,
            move |mut files: MessageWriter<FileCommand>, mut sent: Local<bool>| {
                if !std::mem::replace(&mut *sent, true) {
                    files.write(FileCommand::Open(path.clone()));
                }
            },
        );
    }
    if let Some(basis) = args.basis {
        app.insert_resource(StartBasis::new(basis))
            .add_systems(Update, start_basis);
    }
    if args.prepass {
        app.add_systems(PostStartup, with_prepasses);
    }
    if args.morph {
        app.add_systems(PostStartup, with_morph);
    }
    app.run()
}

/// `--prepass`: the depth and motion-vector prepasses TAA and motion blur read, so that
/// the GPU path's prepass shader (the lattice's own motion included) runs.
fn with_prepasses(mut commands: Commands, cameras: Query<Entity, With<Camera3d>>) {
    use bevy::core_pipeline::prepass::{DepthPrepass, MotionVectorPrepass};
    for camera in &cameras {
        commands
            .entity(camera)
            .insert((DepthPrepass, MotionVectorPrepass));
    }
}

/// Materials and meshes shared by the control points.
#[derive(Resource)]
struct PointLook {
    mesh: Handle<Mesh>,
    red: Handle<StandardMaterial>,
    selected: Handle<StandardMaterial>,
    pinned: Handle<StandardMaterial>,
    /// A point whose NURBS weight is not 1 (so that a weighted layer shows: the
    /// `--basis nurbs` shot of docs/theory.md).
    weighted: Handle<StandardMaterial>,
}

impl PointLook {
    /// The colour of a point that is not selected: blue if pinned, purple if weighted,
    /// red otherwise.
    fn at_rest(&self, pinned: bool, weight: Option<&FfdWeight>) -> Handle<StandardMaterial> {
        if pinned {
            self.pinned.clone()
        } else if weight.is_some_and(|w| w.0 != 1.0) {
            self.weighted.clone()
        } else {
            self.red.clone()
        }
    }
}

/// The ball's materials: checkered, and plain white for the volume view's vertex colours.
#[derive(Resource)]
struct ModelLook {
    checker: Handle<StandardMaterial>,
    plain: Handle<StandardMaterial>,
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
        pinned: materials.add(StandardMaterial {
            base_color: Color::srgb(0.15, 0.45, 1.0),
            unlit: true,
            ..default()
        }),
        weighted: materials.add(StandardMaterial {
            base_color: Color::srgb(0.72, 0.35, 0.95),
            unlit: true,
            ..default()
        }),
    });
    let look = ModelLook {
        checker: materials.add(StandardMaterial {
            base_color_texture: Some(images.add(checker())),
            perceptual_roughness: 0.4,
            ..default()
        }),
        plain: materials.add(StandardMaterial {
            perceptual_roughness: 0.6,
            ..default()
        }),
    };
    let lattice = commands
        .spawn((
            FfdLattice::new(UVec3::splat(BERNSTEIN_DIVISIONS))
                .with_frame(FfdFrame::Fit { padding: 0.08 }),
            ShowFfdLattice::default(),
            DemoLattice,
        ))
        .id();
    // The ball is built into the binary, so the demo works wherever it is started.
    let (ball, source) = match obj::parse(include_bytes!("../../assets/ball.obj")) {
        Ok((m, src)) => (meshes.add(m), Some(src)),
        Err(e) => {
            state.message = Some(format!("The built-in ball: {e}"));
            (meshes.add(Sphere::new(1.0).mesh().uv(48, 24)), None)
        }
    };
    let mut model = commands.spawn((
        Mesh3d(ball),
        MeshMaterial3d(look.checker.clone()),
        Transform::default(),
        // Clicks go through the ball to the control points inside and behind it.
        Pickable::IGNORE,
        FfdTarget(lattice),
        DemoModel,
    ));
    if let Some(src) = source {
        model.insert(src);
    }
    commands.insert_resource(look);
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
    points: ProxiedPoints,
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
    pinned: Query<(), With<FfdPinned>>,
    weights: Query<&FfdWeight>,
    mut commands: Commands,
) {
    let color = look.at_rest(
        pinned.contains(remove.entity),
        weights.get(remove.entity).ok(),
    );
    if let Ok(mut e) = commands.get_entity(remove.entity) {
        e.try_insert(MeshMaterial3d(color));
    }
    for (proxy, p) in &proxies {
        if p.point == remove.entity {
            commands.entity(proxy).try_despawn();
        }
    }
}

/// Pinned points are blue (unless selected, which shows yellow; weighted ones purple).
fn on_pin(
    add: On<Add, FfdPinned>,
    look: Res<PointLook>,
    selected: Query<(), With<Selected>>,
    mut commands: Commands,
) {
    if !selected.contains(add.entity) {
        commands
            .entity(add.entity)
            .try_insert(MeshMaterial3d(look.pinned.clone()));
    }
}

fn on_unpin(
    remove: On<Remove, FfdPinned>,
    look: Res<PointLook>,
    selected: Query<(), With<Selected>>,
    weights: Query<&FfdWeight>,
    mut commands: Commands,
) {
    if !selected.contains(remove.entity)
        && let Ok(mut e) = commands.get_entity(remove.entity)
    {
        e.try_insert(MeshMaterial3d(
            look.at_rest(false, weights.get(remove.entity).ok()),
        ));
    }
}

/// Points whose NURBS weight changed (the panel, `--basis nurbs`, a loaded pose) take the
/// colour that says so, unless selected (yellow wins).
fn show_weights(
    look: Res<PointLook>,
    points: Query<(Entity, &FfdWeight, Has<FfdPinned>), (Changed<FfdWeight>, Without<Selected>)>,
    mut commands: Commands,
) {
    for (point, weight, pinned) in &points {
        commands
            .entity(point)
            .try_insert(MeshMaterial3d(look.at_rest(pinned, Some(weight))));
    }
}

/// The window's cursor and the camera, in the world terms the surface drag works in.
fn pointer_input(
    windows: Query<&Window>,
    cams: Query<(&Camera, &GlobalTransform)>,
    buttons: Res<ButtonInput<MouseButton>>,
    keys: Res<ButtonInput<KeyCode>>,
    mut pointer: ResMut<SurfacePointer>,
) {
    let (Ok(window), Ok((camera, transform))) = (windows.single(), cams.single()) else {
        return;
    };
    let cursor = window.cursor_position();
    let view = transform.affine().inverse();
    *pointer = SurfacePointer {
        ray: cursor.and_then(|c| camera.viewport_to_world(transform, c).ok()),
        cursor: cursor.unwrap_or(pointer.cursor),
        pressed: buttons.pressed(MouseButton::Left),
        just_pressed: buttons.just_pressed(MouseButton::Left),
        alt: keys.any_pressed([KeyCode::AltLeft, KeyCode::AltRight]),
        forward: transform.forward().as_vec3(),
        view_projection: camera.clip_from_view() * Mat4::from(view),
        viewport: camera.logical_viewport_size().unwrap_or(window.size()),
    };
}

/// `--gpu` and the panel's GPU switch: where the lattice deforms the ball. On the GPU the
/// ball keeps a CPU image for the demo's tools (surface grabs, wireframe, volume, export).
fn deform_device(
    panel: Res<Panel>,
    look: Res<ModelLook>,
    lattices: Query<(Entity, Option<&FfdDeformOn>), With<DemoLattice>>,
    models: Query<(Entity, Has<FfdVolumeRatio>), With<DemoModel>>,
    mut commands: Commands,
) {
    if !panel.is_changed() {
        return;
    }
    let wanted = if panel.gpu {
        FfdDeformOn::Gpu
    } else {
        FfdDeformOn::Cpu
    };
    for (lattice, now) in &lattices {
        if now.copied().unwrap_or_default() != wanted {
            commands.entity(lattice).insert(wanted);
        }
    }
    for (model, ratio) in &models {
        let mut e = commands.entity(model);
        if panel.gpu {
            // The volume view is the CPU path's: leave it with its material.
            if ratio {
                e.remove::<FfdVolumeRatio>()
                    .insert(MeshMaterial3d(look.checker.clone()));
            }
            e.insert(FfdCpuImage);
        } else {
            e.remove::<FfdCpuImage>();
        }
    }
}

/// The panel's volume view: det(J) written by the plugin, vertex colours on a plain
/// material (see `demo::volume`). The CPU path's only.
fn volume_view(
    panel: Res<Panel>,
    look: Res<ModelLook>,
    models: Query<Entity, With<DemoModel>>,
    mut commands: Commands,
) {
    // On the GPU the ball's material is the plugin's (made from the checker).
    if !panel.is_changed() || panel.gpu {
        return;
    }
    for model in &models {
        let mut e = commands.entity(model);
        if panel.volume_view {
            e.insert((FfdVolumeRatio, MeshMaterial3d(look.plain.clone())));
        } else {
            e.remove::<FfdVolumeRatio>()
                .insert(MeshMaterial3d(look.checker.clone()));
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

/// After "Open OBJ", looks at the new model and its lattice from far enough to show them
/// whole (the zoom range widens for a model larger than the ball's scene).
fn frame_opened_model(
    mut request: ResMut<FrameRequest>,
    mut cams: Query<(&mut Orbit, &mut Transform, &Projection, &Camera)>,
) {
    let Some(sphere) = request.0 else {
        return;
    };
    let Ok((mut o, mut t, projection, camera)) = cams.single_mut() else {
        return;
    };
    request.0 = None;
    let (fov, aspect) = match projection {
        Projection::Perspective(p) => (
            p.fov,
            camera
                .logical_viewport_size()
                .map_or(p.aspect_ratio, |s| s.x / s.y),
        ),
        _ => return,
    };
    o.focus = sphere.center;
    o.distance = distance_to_show(sphere, fov, aspect, 0.1);
    *t = orbit_transform(&o); // now, even while the pointer is still over the panel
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
        o.distance =
            (o.distance * (1.0 - scroll.delta.y * 0.1)).clamp(1.0, 40.0_f32.max(o.distance));
    }
    *t = orbit_transform(&o);
}

/// The deformed mesh's triangle edges, drawn with gizmos (works on every GPU, unlike a
/// polygon-mode wireframe).
fn draw_wireframe(
    panel: Res<Panel>,
    models: Query<(&Mesh3d, Option<&SimplifiedMesh>, &GlobalTransform), With<DemoModel>>,
    meshes: Res<Assets<Mesh>>,
    mut gizmos: Gizmos,
) {
    if !panel.wireframe {
        return;
    }
    let color = Color::srgba(0.05, 0.05, 0.08, 0.8);
    for (mesh3d, image, transform) in &models {
        let Some(mesh) = meshes.get(shown_mesh(mesh3d, image)) else {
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
