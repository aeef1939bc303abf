//! `FfdSystems::Deform`, first step: the masks of meshes.
//!
//! Reads: [`FfdMask`] on a bound mesh (or on the entity with its `FfdTarget`), the source
//! mesh's weight or colour attribute, and for a sphere or box mask the place of the mask's
//! entity in mesh space.
//! Writes: `FfdMeshState::mask` (a weight m and, for spatial masks, ∇m per vertex, by
//! `mask::refresh`), and marks the mesh stale when they change; a static mask's change
//! also drops the binding when the vertices it reaches changed (only they are bound:
//! `mask::reached`).

use bevy::prelude::*;

use crate::mask::{FfdMask, Refreshed, refresh};
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdMeshState, Shown};
use crate::space::Spaces;

/// Evaluates the masks of bound meshes whose mask, or its place, changed.
pub(crate) fn update_masks(
    mut states: Query<(Entity, &mut FfdMeshState)>,
    masks: Query<&FfdMask>,
    mut removed: RemovedComponents<FfdMask>,
    moved: Query<(), Changed<GlobalTransform>>,
    meshes: Res<Assets<Mesh>>,
    spaces: Spaces,
    mut problems: ResMut<FfdProblems>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    // A world without masks (a crowd of plain lattices) looks at no mesh.
    let removals = removed.read().count();
    if masks.is_empty() && removals == 0 {
        return;
    }
    for (entity, mut state) in &mut states {
        let owner = [entity, state.root]
            .into_iter()
            .find(|e| masks.contains(*e));
        let Some(owner) = owner else {
            if state.mask.is_some() || state.mask_failed.is_some() {
                state.mask = None;
                state.mask_failed = None;
                drop_binding(&mut state);
                problems.clear(entity, ProblemKind::BadMask);
            }
            continue;
        };
        let mask = *masks.get(owner).expect("found above");
        // (A refused mask is not tried again until its key changes: weights repainted or
        // positions moved in the source fix it too.)
        let current = state
            .mask_failed
            .as_ref()
            .or(state.mask.as_ref().map(|m| &m.key));
        let moved_now = moved.contains(owner) || moved.contains(entity);
        let refreshed = refresh(
            current,
            &mask,
            owner,
            state.rest_version,
            moved_now,
            || spaces.mesh_to_lattice(entity, owner),
            meshes.get(&state.source),
            &state.rest.positions,
        );
        match refreshed {
            Refreshed::Kept => {}
            Refreshed::New(new) => {
                // The bound set changes unless both old and new bind every vertex alike.
                if state.mask.as_ref().map(|m| &m.active) != Some(&new.active) {
                    drop_binding(&mut state);
                }
                state.mask = Some(new);
                state.mask_failed = None;
                state.shown = Shown::Stale;
                problems.clear(entity, ProblemKind::BadMask);
            }
            Refreshed::Refused(key, e) => {
                // Kept (and the mesh left as it is) until the mask changes.
                state.mask_failed = Some(key);
                problems.raise(entity, Problem::BadMask(e));
            }
        }
    }
}

/// The binding covers another set of vertices now: make it anew on next use.
fn drop_binding(state: &mut FfdMeshState) {
    if let Some(p) = state.placement.as_mut() {
        p.unbind();
    }
    state.shown = Shown::Stale;
}
