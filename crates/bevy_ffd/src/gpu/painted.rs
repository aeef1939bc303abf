//! Painted masks on the GPU path. The shaders evaluate sphere and box masks themselves;
//! a painted mask's weights (a vertex group, a weight slot, a colour channel) are
//! evaluated on the CPU by the one cache the CPU path uses (`mask::refresh`: inverted,
//! clamped, averaged at seams) and reach the shaders through the arena's weights slab
//! (`ffd_painted`, `arena.rs`): two vec4 a vertex, one channel per layer, written only
//! when they change, found by the vertex's index within its mesh. So a masked mesh draws
//! the shared source, as every other GPU mesh does (no per-mesh vertices, and masked
//! meshes that share a source and a material batch).
//!
//! The one exception: a vertex-colour mask consumes the colour, which the material would
//! otherwise show (on the CPU path the copy goes without it, so the mesh is not tinted);
//! such a mesh draws a copy of its own without that attribute. (Weight attributes are not
//! read by the material's pipelines: the source can be drawn with them.)
//!
//! Reads: the mesh's own evaluated mask and its layers' (`StackState::painted_masks`).
//! Writes: the mesh's range of the weights slab, the copy where one is needed (made
//! again or dropped as colour masks come and go), `GpuTarget::painted`.

use bevy::prelude::*;

use super::arena::{GpuArena, Slot};
use crate::mask::{MaskKey, MaskState, consumed_by};
use crate::mesh_io::sync_mask_attributes;
use crate::protocol::FfdMeshState;

/// Per layer: `None` without a painted mask (m = 1 in its channel), `Some(None)` for a
/// painted mask not evaluated (yet, or refused: m = 0, the layer shows nothing, as the
/// CPU path leaves the mesh), `Some(Some(mask))` its weights.
pub(crate) type PaintedLayers<'a> = Vec<Option<Option<&'a MaskState>>>;

/// What a mesh's painted weights were written from: per layer, as [`PaintedLayers`], the
/// keys of the masks.
pub(super) type Written = Vec<Option<Option<MaskKey>>>;

/// Whether a mesh whose masks are `written` draws a copy: one of them consumes the vertex
/// colour.
fn needs_copy(written: &Written) -> bool {
    written
        .iter()
        .flatten()
        .flatten()
        .any(|key| consumed_by(&key.mask).is_some_and(|a| a.id == Mesh::ATTRIBUTE_COLOR.id))
}

/// Brings the weights slab's range of the mesh in `slot` (whose state is `state`) in step
/// with `layers`, if `written` says it is not; returns the mesh to draw from now on where
/// that changes (a copy without the vertex colour where a colour mask consumes it, else
/// the source).
pub(super) fn sync(
    layers: &PaintedLayers,
    state: &FfdMeshState,
    slot: &mut Slot,
    arena: &mut GpuArena,
    written: &mut Option<Written>,
    meshes: &mut Assets<Mesh>,
) -> Option<Handle<Mesh>> {
    let key: Written = layers.iter().map(|l| l.map(|m| m.map(|m| m.key))).collect();
    if written.as_ref() == Some(&key) {
        return None;
    }
    // The weights: layer k's in channel k % 4 of vec4 2i + k / 4 (1 for a layer without a
    // painted mask, 0 for one not evaluated).
    if key.iter().any(Option::is_some) {
        let n = state.rest.positions.len();
        let mut weights = vec![[1.0; 4]; 2 * n];
        for (k, layer) in layers.iter().enumerate().take(8) {
            let Some(mask) = layer else { continue };
            for (i, w) in weights.chunks_exact_mut(2).enumerate() {
                w[k / 4][k % 4] = mask.and_then(|m| m.weights.get(i).copied()).unwrap_or(0.0);
            }
        }
        arena.put_painted(slot, Some(&weights));
    } else {
        arena.put_painted(slot, None);
    }
    // (Not written: what is drawn is not known, and chosen again.)
    let drew_copy = written.as_ref().is_none_or(needs_copy);
    let copy = needs_copy(&key);
    *written = Some(key);
    if !copy {
        if drew_copy {
            let _ = meshes.remove(&state.copy);
            return Some(state.source.clone());
        }
        return None;
    }
    if !meshes.contains(&state.copy)
        && let Some(made) = meshes.get(&state.source).map(crate::mesh_io::make_copy)
    {
        let _ = meshes.insert(&state.copy, made);
    }
    let consumed: Vec<_> = layers
        .iter()
        .flatten()
        .flatten()
        .filter_map(|m| m.consumed())
        .collect();
    // (A copy the renderer took cannot be written: it keeps its attributes.)
    let _ = sync_mask_attributes(meshes, &state.source, &state.copy, &consumed);
    (!drew_copy).then(|| state.copy.clone())
}
