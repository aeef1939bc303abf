//! Direct manipulation: "put this point of the surface there", solved in lattice space
//! (Hsu, Hughes & Kaufman 1992, [`ffd_core::Lattice::drag_points`]).
//!
//! Reads: the lattice's `GlobalTransform` (as of the last propagation), its control-point
//! entities, [`FfdPinned`]. Writes: the control points' `Transform`s only, so the result
//! goes through `Sync` like any other move: animation, undo and scenes see ordinary
//! control points. When the lattice has [`FfdKeepVolume`](crate::FfdKeepVolume), it also
//! leaves the handles for the volume step to hold (see `volume.rs`). With a mesh named,
//! it also reads that mesh's `FfdMeshState` and stack, and solves for what the mesh shows
//! (`stack::reach`).

use bevy::prelude::*;

use crate::control_point::{PointQuery, current_control, write_points};
use crate::options::FfdPinned;
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, FfdMeshState, Hold};
use crate::stack::{StackState, reach};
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
///     mesh: None,
/// });
/// # }
/// ```
///
/// With `mesh: Some(mesh)` the handles are on what that bound mesh *shows*: each grabbed
/// point lands on its target through the mesh's mask (the weight of the rest vertex
/// nearest the handle's rest point), the layer's strength and the mesh's other layers
/// (an additive stack's other displacements; a sequential stack's later layers, inverted
/// by Newton's method on their chained Jacobians). Without a mesh, the lattice's own
/// deformation is meant (as a mesh with one unmasked layer shows it).
///
/// Drags compose: dragging again from the result with the same handles equals one drag
/// to the final targets. A drag that cannot be solved (more handles than free points,
/// non-finite input, strength 0, a mesh the lattice does not deform or whose mask leaves
/// the point alone: [`Problem::DragOnMesh`](crate::Problem)) is logged once and changes
/// nothing.
#[derive(EntityEvent, Clone, Debug, PartialEq)]
pub struct FfdDragSurface {
    /// The lattice.
    pub entity: Entity,
    /// Points to move (at most one per free control point).
    pub handles: Vec<FfdHandle>,
    /// Control points (i, j, k) that must not move, besides those marked [`FfdPinned`].
    pub pinned: Vec<UVec3>,
    /// The bound mesh whose shown surface the handles are on (see above); `None`: the
    /// lattice's own deformation.
    pub mesh: Option<Entity>,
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
    meshes: Query<(&FfdMeshState, Option<&StackState>)>,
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
    let handles: Vec<(Vec3, Vec3)> = match event.mesh {
        None => {
            // World → lattice space. With strength s the mesh shows X_rest + s·(X − X_rest),
            // so the control lattice must put p at X_rest(p) + (q − X_rest(p)) / s.
            let to_lattice = global.affine().inverse();
            let mut at_rest = lattice.clone();
            at_rest.reset();
            event
                .handles
                .iter()
                .map(|h| {
                    let p = to_lattice.transform_point3(h.rest);
                    let q = to_lattice.transform_point3(h.target);
                    let r = at_rest.deform_point(p);
                    (p, r + (q - r) / strength)
                })
                .collect()
        }
        Some(mesh) => {
            let solved = meshes
                .get(mesh)
                .map_err(|_| crate::problem::DragError::NotALayer)
                .and_then(|(state, stack)| {
                    event
                        .handles
                        .iter()
                        .map(|h| reach(state, stack, entity, global.affine(), h.rest, h.target))
                        .collect::<Result<Vec<_>, _>>()
                });
            match solved {
                Ok(h) => h,
                Err(error) => {
                    problems.raise(entity, Problem::DragOnMesh { mesh, error });
                    return;
                }
            }
        }
    };
    problems.clear(entity, ProblemKind::DragOnMesh);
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
