//! `FfdGpuSystems::Switch`, after the switch: skinned GPU meshes before or after
//! skinning.
//!
//! Reads: [`FfdSkinning`](crate::FfdSkinning) (on the mesh, its root, layers or
//! lattices) of GPU meshes with a `SkinnedMesh`.
//! Writes: on a change, the mesh's `DeformsInWorld` marker (its lattices are placed from
//! the world: the shaders deform the posed vertex; `skin_bounds.rs` then bounds it from
//! its joints), its material's `after_skinning` (the shaders' defs); the placements
//! follow the marker (`space::Placement::update`).

use bevy::mesh::skinning::SkinnedMesh;
use bevy::prelude::*;

use super::material::FfdMaterial;
use super::plugin::GpuTarget;
use crate::FfdSkinning;
use crate::options::{DeformsInWorld, MeshSetting};
use crate::protocol::FfdMeshState;

/// Puts skinned GPU meshes in world space (after skinning) or their own (before), as
/// their setting says.
pub(super) fn follow_skinning(
    mut commands: Commands,
    mut meshes: Query<
        (
            Entity,
            &FfdMeshState,
            &mut GpuTarget,
            Has<DeformsInWorld>,
            Ref<MeshMaterial3d<FfdMaterial>>,
        ),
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
    mut materials: ResMut<Assets<FfdMaterial>>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    for entity in &left {
        commands.entity(entity).remove::<DeformsInWorld>();
    }
    for (entity, state, mut gpu, in_world, material) in &mut meshes {
        let mode = modes.of(entity, state.root, state.lattice);
        let after = mode == FfdSkinning::AfterSkinning;
        // A material made anew by the switch starts before skinning (looked at only when
        // the entity got one, or the setting changed).
        if (material.is_changed() || after != in_world)
            && materials
                .get(&gpu.material)
                .is_some_and(|m| m.extension.after_skinning != after)
            && let Some(m) = materials.get_mut(&gpu.material)
        {
            m.extension.after_skinning = after;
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
