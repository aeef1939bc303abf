//! `FfdGpuSystems::Switch`, after the switch: skinned GPU meshes before or after
//! skinning.
//!
//! Reads: [`FfdSkinning`](crate::FfdSkinning) (on the mesh, its root, layers or
//! lattices) of GPU meshes with a `SkinnedMesh`.
//! Writes: on a change, the mesh's `DeformsInWorld` marker (its lattices are placed from
//! the world: the shaders deform the posed vertex; `skin_bounds.rs` then bounds it from
//! its joints), the shared material it is drawn with (`after_skinning`, the shaders'
//! defs); the placements
//! follow the marker (`space::Placement::update`).

use bevy::mesh::skinning::SkinnedMesh;
use bevy::prelude::*;

use super::material::{MaterialAssets, MaterialKey};
use super::plugin::GpuTarget;
use crate::FfdSkinning;
use crate::options::{DeformsInWorld, MeshSetting};
use crate::protocol::FfdMeshState;

/// Puts skinned GPU meshes in world space (after skinning) or their own (before), as
/// their setting says.
pub(super) fn follow_skinning(
    mut commands: Commands,
    mut meshes: Query<
        (Entity, &FfdMeshState, &mut GpuTarget, Has<DeformsInWorld>),
        With<SkinnedMesh>,
    >,
    // Meshes that left the GPU or lost their skin.
    left: Query<
        Entity,
        (
            With<DeformsInWorld>,
            Or<(Without<GpuTarget>, Without<SkinnedMesh>)>,
        ),
    >,
    modes: MeshSetting<FfdSkinning>,
    mut assets: MaterialAssets,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    for entity in &left {
        commands.entity(entity).remove::<DeformsInWorld>();
    }
    for (entity, state, mut gpu, in_world) in &mut meshes {
        let mode = modes.of(entity, state.root, state.lattice);
        let after = mode == FfdSkinning::AfterSkinning;
        // (A mesh handed to the GPU starts with the material before skinning.)
        if gpu.material.0.after_skinning != after {
            let key = MaterialKey {
                after_skinning: after,
                ..gpu.material.0
            };
            let gpu = &mut *gpu;
            assets.retarget(&mut commands, entity, &mut gpu.material, &gpu.base, key);
        }
        if after == in_world {
            continue;
        }
        if after {
            commands.entity(entity).insert(DeformsInWorld);
        } else {
            commands.entity(entity).remove::<DeformsInWorld>();
        }
        // Placed anew from the other space (`Placement::update` sees the marker change)
        // and uploaded.
        gpu.uploaded = None;
        gpu.packed = None;
    }
}
