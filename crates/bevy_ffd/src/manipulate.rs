//! Direct manipulation: "put this point of the surface there", solved in lattice space
//! (Hsu, Hughes & Kaufman 1992, [`ffd_core::Lattice::drag_points`]).
//!
//! Reads: the lattice's `GlobalTransform` (as of the last propagation), its control-point
//! entities, [`FfdPinned`]. Writes: the control points' `Transform`s only, so the result
//! goes through `Sync` like any other move: animation, undo and scenes see ordinary
//! control points. When the lattice has [`FfdKeepVolume`](crate::FfdKeepVolume), it also
//! leaves the handles for the volume step to hold (see `volume.rs`).

use bevy::prelude::*;

use crate::control_point::{PointQuery, current_control, write_points};
use crate::options::FfdPinned;
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, Hold};
use crate::{FfdKeepVolume, FfdLattice};

/// [`FfdDragSurface`]. Needs [`FfdCorePlugin`](crate::FfdCorePlugin).
pub struct FfdSurfaceDragPlugin;

impl Plugin for FfdSurfaceDragPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<FfdPinned>().add_observer(drag_surface);
    }
}

/// A point of a bound mesh and where it should go, both in **world space**.
///
/// `rest` is where the point is on the *rest* mesh: the mesh's `GlobalTransform` applied
/// to a rest position, for example from [`FfdMeshState::rest_point`](crate::FfdMeshState::rest_point)
/// and a ray hit on the deformed mesh.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub struct FfdHandle {
    /// The point on the rest mesh (world space).
    pub rest: Vec3,
    /// Where its deformed image should be (world space).
    pub target: Vec3,
}

/// Trigger on a lattice entity to move its control points by the smallest change that
/// takes each handle's rest point to its target (pinned points and [`FfdPinned`] points
/// stay). The solution is written into the control points' `Transform`s and shows in the
/// same frame when triggered before `PostUpdate`.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ffd::{FfdDragSurface, FfdHandle};
/// # fn drag(mut commands: Commands, lattice: Entity, grabbed_rest_world: Vec3, cursor_world: Vec3) {
/// commands.trigger(FfdDragSurface {
///     entity: lattice,
///     handles: vec![FfdHandle { rest: grabbed_rest_world, target: cursor_world }],
///     pinned: vec![],
/// });
/// # }
/// ```
///
/// Drags compose: dragging again from the result with the same handles equals one drag
/// to the final targets. A drag that cannot be solved (more handles than free points,
/// non-finite input, strength 0) is logged once and changes nothing.
#[derive(EntityEvent, Clone, Debug, PartialEq)]
pub struct FfdDragSurface {
    /// The lattice.
    pub entity: Entity,
    /// Points to move (at most one per free control point).
    pub handles: Vec<FfdHandle>,
    /// Control points (i, j, k) that must not move, besides those marked [`FfdPinned`].
    pub pinned: Vec<UVec3>,
}

/// Solves an [`FfdDragSurface`].
fn drag_surface(
    event: On<FfdDragSurface>,
    mut lattices: Query<(
        &FfdLattice,
        &mut FfdLatticeState,
        &GlobalTransform,
        Option<&Children>,
        Has<FfdKeepVolume>,
    )>,
    mut points: PointQuery,
    mut problems: ResMut<FfdProblems>,
) {
    let entity = event.event_target();
    let Ok((settings, mut state, global, children, keep_volume)) = lattices.get_mut(entity) else {
        return;
    };
    let Some((mut lattice, mut pinned)) = current_control(&state, children, &points) else {
        return; // not laid out yet
    };
    pinned.extend_from_slice(&event.pinned);
    let strength = settings.clamped_strength().unwrap_or(0.0);
    if strength == 0.0 {
        problems.raise(entity, Problem::DragWithoutStrength);
        return;
    }
    // World → lattice space. With strength s the mesh shows X_rest + s·(X − X_rest), so the
    // control lattice must put p at X_rest(p) + (q − X_rest(p)) / s.
    let to_lattice = global.affine().inverse();
    let mut at_rest = lattice.clone();
    at_rest.reset();
    let handles: Vec<(Vec3, Vec3)> = event
        .handles
        .iter()
        .map(|h| {
            let p = to_lattice.transform_point3(h.rest);
            let q = to_lattice.transform_point3(h.target);
            let r = at_rest.deform_point(p);
            (p, r + (q - r) / strength)
        })
        .collect();
    if let Err(e) = lattice.drag_points(&handles, &pinned) {
        problems.raise(entity, Problem::DragFailed(e));
        return;
    }
    problems.clear(entity, ProblemKind::DragWithoutStrength);
    problems.clear(entity, ProblemKind::DragFailed);
    write_points(&lattice, children, &mut points);
    if keep_volume {
        state.hold = Some(Hold {
            pinned,
            held: handles.iter().map(|h| h.0).collect(),
        });
    }
}
