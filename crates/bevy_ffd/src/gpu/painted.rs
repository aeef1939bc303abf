//! Painted masks on the GPU path. The shaders evaluate sphere and box masks themselves;
//! a painted mask's weights (a vertex group, a weight slot, a colour channel) are
//! evaluated on the CPU by the one cache the CPU path uses (`mask::refresh`: inverted,
//! clamped, averaged at seams) and reach the shaders with the vertex: written into the
//! GPU mesh's copy as [`ATTRIBUTE_FFD_PAINTED`] (and `_HIGH` for layers 4-7), one channel
//! per layer, only when they
//! change. The attributes those masks consume leave the copy, as on the CPU path (a
//! colour mask does not tint the mesh).
//!
//! Only such a mesh draws a copy of its own: every other GPU mesh draws the shared
//! source (no per-mesh vertices, and meshes that share a source and a material batch),
//! its copy's vertices dropped from `Assets<Mesh>` while it is on the GPU path.
//!
//! Reads: the mesh's own evaluated mask and its layers' (`StackState::painted_masks`).
//! Writes: the copy's `FFD_PAINTED` and consumed attributes (the copy made again, or
//! dropped, as painted masks come and go), `GpuTarget::painted`.

use bevy::prelude::*;

use bevy::mesh::MeshVertexAttribute;

use super::{ATTRIBUTE_FFD_PAINTED, ATTRIBUTE_FFD_PAINTED_HIGH};
use crate::mask::{MaskKey, MaskState};
use crate::mesh_io::sync_mask_attributes;
use crate::protocol::FfdMeshState;

/// Per layer: `None` without a painted mask (m = 1 in its channel), `Some(None)` for a
/// painted mask not evaluated (yet, or refused: m = 0, the layer shows nothing, as the
/// CPU path leaves the mesh), `Some(Some(mask))` its weights.
pub(crate) type PaintedLayers<'a> = Vec<Option<Option<&'a MaskState>>>;

/// What a copy's `FFD_PAINTED` was written from: per layer, as [`PaintedLayers`], the
/// keys of the masks.
pub(super) type Written = Vec<Option<Option<MaskKey>>>;

/// Brings the copy of `state`'s mesh in step with `layers`, if `written` says it is not:
/// the mesh to draw from now on where that changes (the copy where a layer has a painted
/// mask, else the source).
pub(super) fn sync(
    layers: &PaintedLayers,
    state: &FfdMeshState,
    written: &mut Option<Written>,
    meshes: &mut Assets<Mesh>,
) -> Option<Handle<Mesh>> {
    let key: Written = layers.iter().map(|l| l.map(|m| m.map(|m| m.key))).collect();
    if written.as_ref() == Some(&key) {
        return None;
    }
    let painted = |k: &Written| k.iter().any(Option::is_some);
    // (Not written: what is drawn is not known, and chosen again.)
    let (drew_copy, copy) = (written.as_ref().is_none_or(painted), painted(&key));
    if !copy {
        *written = Some(key);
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
    let n = state.rest.positions.len();
    // Layers 0-3 and, where one of them is painted, 4-7.
    for (half, attribute) in [ATTRIBUTE_FFD_PAINTED, ATTRIBUTE_FFD_PAINTED_HIGH]
        .into_iter()
        .enumerate()
    {
        let layers = layers.iter().skip(4 * half).take(4);
        if layers.clone().all(Option::is_none) {
            forget(meshes, &state.copy, attribute);
            continue;
        }
        let weights: Vec<[f32; 4]> = (0..n)
            .map(|i| {
                let mut w = [1.0; 4];
                for (k, layer) in layers.clone().enumerate() {
                    if let Some(mask) = layer {
                        w[k] = mask.and_then(|m| m.weights.get(i).copied()).unwrap_or(0.0);
                    }
                }
                w
            })
            .collect();
        if let Some(mesh) = meshes.get_mut(&state.copy) {
            let _ = mesh.try_insert_attribute(attribute, weights);
        }
    }
    *written = Some(key);
    (!drew_copy).then(|| state.copy.clone())
}

/// Takes the painted weights out of `copy` (a mesh back on the CPU path, or without
/// painted masks any more): `attribute`, or both with `None`; touches the copy only when
/// it has them.
pub(super) fn forget(
    meshes: &mut Assets<Mesh>,
    copy: &Handle<Mesh>,
    attribute: impl Into<Option<MeshVertexAttribute>>,
) {
    let which: Vec<MeshVertexAttribute> = match attribute.into() {
        Some(a) => vec![a],
        None => vec![ATTRIBUTE_FFD_PAINTED, ATTRIBUTE_FFD_PAINTED_HIGH],
    };
    for a in which {
        let has = meshes
            .get(copy)
            .is_some_and(|m| m.try_contains_attribute(a.id).unwrap_or(false));
        if has && let Some(mesh) = meshes.get_mut(copy) {
            let _ = mesh.try_remove_attribute(a.id);
        }
    }
}
