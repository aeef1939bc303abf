//! The demo's shortcuts as [`DemoCommand`]s: `R` resets, Ctrl+Z undoes, Ctrl+Shift+Z
//! redoes (so that buttons and keys go the same way).

use bevy::prelude::*;

use super::DemoState;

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

/// Turns the shortcuts pressed this frame into commands.
pub(super) fn keyboard(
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
