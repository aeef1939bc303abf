//! Picking control points: a click selects one (Shift adds), Shift+click in surface mode
//! pins it; a click elsewhere clears the selection.

use bevy::picking::events::{Click, Pointer};
use bevy::picking::pointer::PointerButton;
use bevy::prelude::*;
use bevy_ffd::prelude::*;

use super::{DemoState, proxy, surface};

/// A selected control point (the example puts the transform gizmo on these).
#[derive(Component)]
pub struct Selected;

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
