//! A stack as the GPU path uploads it: each layer placed (the same slots the CPU path
//! evaluates, through `StackState::placed`), packed with its strength and sphere or box
//! mask; and its bounds.

use bevy::prelude::*;

use super::{GpuLattice, GpuLayer, GpuMask};
use crate::FfdCompose;
use crate::mask::MaskState;
use crate::problem::FfdProblems;
use crate::space::Placement;
use crate::stack::{StackInputs, StackState};

/// The most layers the vertex shaders take; a mesh with more stays on the CPU.
pub(crate) const MAX_GPU_LAYERS: usize = 8;

/// Every layer of mesh `entity` (whose `FfdTarget`/`FfdStack` root is `root`) placed and
/// packed for the shaders, and whether they add up. Err as for `StackState::prepare`.
pub(crate) fn gpu_layers(
    stack: &mut StackState,
    entity: Entity,
    root: Entity,
    carried: bool,
    inputs: &StackInputs,
    problems: &mut FfdProblems,
) -> Result<(Vec<GpuLayer>, bool), ()> {
    let additive = stack.compose() == FfdCompose::Additive;
    let layers = stack
        .placed(entity, carried, inputs, problems)?
        .into_iter()
        .map(|(layer, placement, strength)| {
            // The target's layer is masked by a mask on the mesh or its root.
            let owners = match layer {
                Some(layer) => vec![layer],
                None => vec![entity, root],
            };
            GpuLayer {
                lattice: GpuLattice::with_blend(placement.lattice(), placement.blend()),
                strength,
                mask: gpu_mask(entity, &owners, inputs),
            }
        })
        .collect();
    Ok((layers, additive))
}

/// A box around the mesh's deformed shape from its rest box, layer by layer from the
/// control points (as of the last [`gpu_layers`]): each layer moves a point between where
/// its input was (w = 0) and where its lattice takes it (w = 1).
pub(crate) fn gpu_bounds(stack: &StackState, rest_min: Vec3, rest_max: Vec3) -> (Vec3, Vec3) {
    // A layer's vertices take any share between 0 and strength·blend of it (its mask, or
    // none: taken as masked, which only widens the box).
    let reach = |p: &Placement, s: f32, lo: Vec3, hi: Vec3| placed_bounds(p, s, lo, hi, true);
    let placed = stack.placements();
    match stack.compose() {
        FfdCompose::Sequential => {
            placed.fold((rest_min, rest_max), |(lo, hi), (p, s)| reach(p, s, lo, hi))
        }
        FfdCompose::Additive => placed.fold((rest_min, rest_max), |(lo, hi), (p, s)| {
            // This layer's displacements of the rest box, added on.
            let (dlo, dhi) = reach(p, s, rest_min, rest_max);
            (lo + (dlo - rest_min), hi + (dhi - rest_max))
        }),
    }
}

/// The box of what one placed lattice `p` shows of the box (`lo`, `hi`) at `strength`
/// (times the placement's falloff blend): F's reach over the box (`deformed_bounds`), then
/// [`shown_bounds`]; `masked` as there.
pub(crate) fn placed_bounds(
    p: &Placement,
    strength: f32,
    lo: Vec3,
    hi: Vec3,
    masked: bool,
) -> (Vec3, Vec3) {
    let (flo, fhi) = p.lattice().deformed_bounds(lo, hi);
    shown_bounds(lo, hi, flo, fhi, strength * p.blend(), masked)
}

/// The box of X + w·(F(X) − X) for X in (`lo`, `hi`) and F(X) in (`flo`, `fhi`): for the
/// share `w` ≥ 0 (past 1, 1 − w < 0 takes the other end of X's box), and with `masked`
/// for every share between 0 and `w` (the map is affine in the share, so the union of the
/// boxes at 0, X's own, and at `w`). The one bound of a layer, for one lattice and stacks.
pub(crate) fn shown_bounds(
    lo: Vec3,
    hi: Vec3,
    flo: Vec3,
    fhi: Vec3,
    w: f32,
    masked: bool,
) -> (Vec3, Vec3) {
    let (from_lo, from_hi) = if w <= 1.0 { (lo, hi) } else { (hi, lo) };
    let (min, max) = (from_lo * (1.0 - w) + flo * w, from_hi * (1.0 - w) + fhi * w);
    if masked {
        (min.min(lo), max.max(hi))
    } else {
        (min, max)
    }
}

/// The mask on the first of `owners` that has one, in mesh `entity`'s space; `None`
/// without one. A painted mask's weights reach the shader with the vertex
/// (`painted.rs`).
pub(crate) fn gpu_mask(entity: Entity, owners: &[Entity], inputs: &StackInputs) -> Option<GpuMask> {
    let (owner, mask) = owners
        .iter()
        .find_map(|o| inputs.masks.get(*o).ok().map(|m| (*o, *m)))?;
    let mesh_to_mask = if MaskState::is_spatial(&mask) {
        inputs.spaces.mesh_to_lattice(entity, owner)
    } else {
        bevy::math::Affine3A::IDENTITY
    };
    Some(GpuMask {
        source: mask.source,
        invert: mask.invert,
        mesh_to_mask,
    })
}
