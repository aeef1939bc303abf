//! Undo and redo of the demo lattice's control points ([`History`]), and the commands
//! that reset, undo and redo ([`DemoCommand`], from `keys.rs` or the panel).

use bevy::prelude::*;
use bevy_ffd::prelude::*;

use super::player::PresetPlayer;
use super::{DemoCommand, DemoLattice, DemoState, surface};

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

/// The demo lattice's control points by flat index, with their positions.
pub(super) fn positions_by_index(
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

pub(super) fn set_positions(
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

pub(super) type LatticeQuery<'w, 's> =
    Query<'w, 's, (Entity, &'static FfdLatticeState, &'static Children), With<DemoLattice>>;

/// Applies reset, undo and redo.
pub(super) fn run_commands(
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
                player.stop();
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
pub(super) fn record_history(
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
