//! The ball demo's logic, free of rendering so that headless tests can drive it:
//! selecting control points by picking events, undo/redo, `R` to reset, animated presets,
//! and OBJ loading and export. `examples/ball/main.rs` adds the window, the gizmo and the panel.

pub mod cli;
pub mod files;
pub mod layers;
pub mod obj;
mod obj_topology;
pub mod presets;
pub mod proxy;
pub mod startup;
pub mod surface;
pub mod view;
pub mod volume;

use bevy::picking::events::{Click, Pointer};
use bevy::picking::mesh_picking::ray_cast::SimplifiedMesh;
use bevy::picking::pointer::PointerButton;
use bevy::prelude::*;
use bevy_ffd::prelude::*;

use presets::Preset;

/// The demo's lattice.
#[derive(Component)]
pub struct DemoLattice;

/// The mesh being deformed.
#[derive(Component)]
pub struct DemoModel;

/// The mesh that holds the model's deformed shape on the CPU: the plugin's copy, or, for
/// a GPU-deformed model, the image ray casts read (kept current by `FfdCpuImage`).
pub fn shown_mesh<'a>(mesh3d: &'a Mesh3d, image: Option<&'a SimplifiedMesh>) -> &'a Handle<Mesh> {
    image.map_or(&mesh3d.0, |i| &i.0)
}

/// A selected control point (the example puts the transform gizmo on these).
#[derive(Component)]
pub struct Selected;

/// What the interface tells the logic, and what the logic tells the interface.
#[derive(Resource, Default)]
pub struct DemoState {
    /// The pointer is over the panel: clicks there do not pick.
    pub pointer_over_ui: bool,
    /// A gizmo drag is under way: undo steps are recorded when it ends.
    pub dragging: bool,
    /// The panel has keyboard focus: keys do not reach the shortcuts.
    pub keyboard_over_ui: bool,
    /// The last message for the panel (export path, load error, …).
    pub message: Option<String>,
}

/// Undo/redo of control-point positions: one step per finished drag, reset or preset.
#[derive(Resource, Default)]
pub struct History {
    states: Vec<Vec<Vec3>>,
    cursor: usize,
    /// Set by undo/redo so that the positions they restore are not recorded again.
    restoring: Option<Vec<Vec3>>,
    /// The lattice layout the states belong to.
    layout: Option<u64>,
}

impl History {
    /// Steps that can be undone.
    pub fn undo_steps(&self) -> usize {
        self.cursor
    }

    /// Steps that can be redone.
    pub fn redo_steps(&self) -> usize {
        self.states.len().saturating_sub(self.cursor + 1)
    }
}

/// A preset being animated from the current shape.
#[derive(Resource, Default)]
pub struct PresetPlayer {
    active: Option<(Preset, Vec<Vec3>, Vec<Vec3>, f32)>,
    pending: Option<Preset>,
    /// Seconds an animation takes.
    pub duration: f32,
}

impl PresetPlayer {
    /// Starts animating `preset` (after changing divisions if it needs particular ones).
    pub fn play(&mut self, preset: Preset) {
        self.pending = Some(preset);
        self.active = None;
    }

    /// True while a preset is animating or waiting for its lattice.
    pub fn is_playing(&self) -> bool {
        self.active.is_some() || self.pending.is_some()
    }
}

/// Undo (Ctrl+Z), redo (Ctrl+Shift+Z), reset (R) as messages, so that buttons and keys go
/// the same way.
#[derive(Message, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DemoCommand {
    /// Every control point back to rest.
    Reset,
    /// One step back.
    Undo,
    /// One step forward.
    Redo,
}

/// The demo's logic. Needs [`FfdPlugin`] and bevy's picking events.
pub struct DemoPlugin;

impl Plugin for DemoPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<DemoState>()
            .init_resource::<History>()
            .init_resource::<view::FrameRequest>()
            .insert_resource(PresetPlayer {
                duration: 1.2,
                ..default()
            })
            .add_message::<DemoCommand>()
            .add_message::<files::FileCommand>()
            .add_message::<layers::AddTopLayer>()
            .init_resource::<layers::MaskView>()
            .init_resource::<surface::SurfacePointer>()
            .init_resource::<surface::SurfaceDrag>()
            .init_resource::<volume::VolumeReadout>()
            .add_observer(select_on_click)
            .add_systems(
                PostUpdate,
                (
                    volume::color_by_volume,
                    volume::measure_volume,
                    layers::color_by_mask,
                )
                    .after(FfdSystems::Deform)
                    .before(bevy::asset::AssetEventSystems),
            )
            .add_systems(
                Update,
                (
                    proxy::sync_proxies,
                    surface::surface_drag,
                    keyboard,
                    run_commands,
                    play_presets,
                    record_history,
                    files::run_file_commands,
                    layers::add_top_layer,
                    layers::shape_top_layer,
                )
                    .chain(),
            );
    }
}

/// Left click on a control point selects it (Shift adds to the selection; in surface
/// mode, or with Alt, Shift+click pins or unpins it instead); a click on anything else
/// (the window, the ground) clears the selection.
pub fn select_on_click(
    click: On<Pointer<Click>>,
    keys: Option<Res<ButtonInput<KeyCode>>>,
    state: Res<DemoState>,
    surface: Res<surface::SurfaceDrag>,
    pinned: Query<(), With<FfdPinned>>,
    points: Query<(), With<FfdControlPoint>>,
    proxies: Query<(), With<proxy::GizmoProxy>>,
    selected: Query<Entity, With<Selected>>,
    mut commands: Commands,
) {
    // A click on a gizmo handle is a click on its proxy: the selection stays.
    if click.button != PointerButton::Primary
        || state.pointer_over_ui
        || proxies.contains(click.entity)
    {
        return;
    }
    let target = click.entity;
    let held = |a, b| keys.as_ref().is_some_and(|k| k.any_pressed([a, b]));
    let shift = held(KeyCode::ShiftLeft, KeyCode::ShiftRight);
    let alt = held(KeyCode::AltLeft, KeyCode::AltRight);
    if points.contains(target) && shift && (surface.mode || alt) {
        if pinned.contains(target) {
            commands.entity(target).remove::<FfdPinned>();
        } else {
            commands.entity(target).insert(FfdPinned);
        }
    } else if points.contains(target) {
        if shift {
            if selected.contains(target) {
                commands.entity(target).remove::<Selected>();
            } else {
                commands.entity(target).insert(Selected);
            }
        } else if !selected.contains(target) {
            // Clicking a gizmo handle clicks its point too: keep the selection as it is.
            for e in &selected {
                commands.entity(e).remove::<Selected>();
            }
            commands.entity(target).insert(Selected);
        }
    } else if !state.dragging && !surface.is_grabbing() {
        for e in &selected {
            commands.entity(e).remove::<Selected>();
        }
    }
}

fn keyboard(
    keys: Option<Res<ButtonInput<KeyCode>>>,
    state: Res<DemoState>,
    mut out: MessageWriter<DemoCommand>,
) {
    let Some(keys) = keys else { return };
    if state.keyboard_over_ui {
        return; // typing a path into the panel
    }
    // A modifier released in the same frame as the key still counts (fast typing, or a
    // slow frame).
    let held = |a, b| keys.any_pressed([a, b]) || keys.any_just_released([a, b]);
    let ctrl = held(KeyCode::ControlLeft, KeyCode::ControlRight);
    let shift = held(KeyCode::ShiftLeft, KeyCode::ShiftRight);
    if keys.just_pressed(KeyCode::KeyR) && !ctrl {
        out.write(DemoCommand::Reset);
    }
    if keys.just_pressed(KeyCode::KeyZ) && ctrl {
        out.write(if shift {
            DemoCommand::Redo
        } else {
            DemoCommand::Undo
        });
    }
}

/// The demo lattice's control points by flat index, with their positions.
fn positions_by_index(
    lattice: &FfdLatticeState,
    points: &Query<(&FfdControlPoint, &mut Transform)>,
    entities: &[Entity],
) -> Option<Vec<Vec3>> {
    let l = lattice.control_lattice()?;
    let mut out = l.points().to_vec();
    for &e in entities {
        // Other children of the lattice (none in the demo) are not control points.
        if let Ok((p, t)) = points.get(e) {
            out[l.index_of(p.index)?] = t.translation;
        }
    }
    Some(out)
}

fn set_positions(
    lattice: &FfdLatticeState,
    points: &mut Query<(&FfdControlPoint, &mut Transform)>,
    entities: &[Entity],
    positions: &[Vec3],
) {
    let Some(l) = lattice.control_lattice() else {
        return;
    };
    for &e in entities {
        if let Ok((p, mut t)) = points.get_mut(e)
            && let Some(i) = l.index_of(p.index)
            && let Some(&to) = positions.get(i)
        {
            t.translation = to;
        }
    }
}

type LatticeQuery<'w, 's> =
    Query<'w, 's, (Entity, &'static FfdLatticeState, &'static Children), With<DemoLattice>>;

fn run_commands(
    mut commands_in: MessageReader<DemoCommand>,
    mut commands: Commands,
    lattices: LatticeQuery,
    mut points: Query<(&FfdControlPoint, &mut Transform)>,
    mut history: ResMut<History>,
    mut player: ResMut<PresetPlayer>,
) {
    let Ok((entity, state, cps)) = lattices.single() else {
        commands_in.clear();
        return;
    };
    for c in commands_in.read() {
        match c {
            DemoCommand::Reset => {
                player.active = None;
                player.pending = None;
                commands.trigger(FfdReset { entity });
            }
            DemoCommand::Undo | DemoCommand::Redo => {
                let to = if *c == DemoCommand::Undo {
                    history.cursor.checked_sub(1)
                } else {
                    Some(history.cursor + 1).filter(|i| *i < history.states.len())
                };
                if let Some(i) = to {
                    history.cursor = i;
                    let target = history.states[i].clone();
                    set_positions(state, &mut points, cps, &target);
                    history.restoring = Some(target);
                }
            }
        }
    }
}

/// Records an undo step whenever the control points have settled somewhere new: after a
/// drag ends, a reset, or a preset finishes.
fn record_history(
    lattices: LatticeQuery,
    points: Query<(&FfdControlPoint, &mut Transform)>,
    state: Res<DemoState>,
    surface: Res<surface::SurfaceDrag>,
    player: Res<PresetPlayer>,
    mut history: ResMut<History>,
) {
    if state.dragging || surface.is_grabbing() || player.is_playing() {
        return;
    }
    let Ok((_, lattice, cps)) = lattices.single() else {
        return;
    };
    let Some(now) = positions_by_index(lattice, &points, cps) else {
        return;
    };
    if history.restoring.take().is_some_and(|r| r == now) {
        return;
    }
    // A lattice laid out anew (fitted to a newly loaded mesh, other divisions): its
    // points are not comparable with the old ones, so history starts again.
    if history.layout != Some(lattice.layout_version()) {
        history.layout = Some(lattice.layout_version());
        history.states = vec![now];
        history.cursor = 0;
        return;
    }
    let cursor = history.cursor;
    match history.states.get(cursor) {
        Some(cur) if *cur == now => {}
        None => {
            history.states = vec![now];
            history.cursor = 0;
        }
        Some(_) => {
            history.states.truncate(cursor + 1);
            history.states.push(now);
            history.cursor += 1;
        }
    }
}

/// Animates presets: a smooth blend from the current positions to the preset's.
fn play_presets(
    time: Res<Time>,
    mut player: ResMut<PresetPlayer>,
    mut layers: MessageWriter<layers::AddTopLayer>,
    mut lattices: Query<(&mut FfdLattice, &FfdLatticeState, &Children), With<DemoLattice>>,
    mut points: Query<(&FfdControlPoint, &mut Transform)>,
) {
    let Ok((mut settings, state, cps)) = lattices.single_mut() else {
        return;
    };
    let Some(lattice) = state.control_lattice() else {
        return;
    };
    if let Some(preset) = player.pending {
        if let Some(d) = preset.divisions()
            && (settings.divisions != d || lattice.divisions() != d)
        {
            // Wait for the lattice (and its control-point entities) to be rebuilt.
            if settings.divisions != d {
                settings.divisions = d;
                settings.bases = [FfdBasis::Bernstein; 3];
            }
            return;
        }
        if cps.iter().filter(|e| points.contains(*e)).count() != lattice.point_count() {
            return;
        }
        if preset == Preset::Layers {
            layers.write(layers::AddTopLayer);
        }
        let from = lattice.points().to_vec();
        let to = preset.targets(lattice);
        player.active = Some((preset, from, to, 0.0));
        player.pending = None;
    }
    let duration = player.duration.max(1e-3);
    let Some((_, from, to, t)) = player.active.as_mut() else {
        return;
    };
    *t = (*t + time.delta_secs() / duration).min(1.0);
    let k = *t * *t * (3.0 - 2.0 * *t); // smoothstep
    let blend: Vec<Vec3> = from
        .iter()
        .zip(to.iter())
        .map(|(a, b)| a.lerp(*b, k))
        .collect();
    let done = *t >= 1.0;
    set_positions(state, &mut points, cps, &blend);
    if done {
        player.active = None;
    }
}
