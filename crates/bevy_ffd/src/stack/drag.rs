//! One control point dragged on a big stacked mesh: the layer's output moved by that
//! point's influence alone, as a single lattice's mesh is (eq. 3 is linear in the control
//! points), for the last layer of a sequential stack (nothing is downstream of it) or any
//! layer of an additive one (each deforms the rest shape). Positions only: the layer's
//! Jacobians, and so the normals, are re-summed in the first frame the lattice holds
//! still (`Slot::lagging`).

use bevy::prelude::*;
use rayon::prelude::*;

use super::{Slot, weights_of};
use crate::mask::MaskState;
use crate::protocol::{LatticeShape, ShapeChange};

/// Moves `slot`'s output by the influence of the one point `shape.change` moved, on
/// `input` (the points the slot is bound to), weighted by the layer's strength and mask:
/// Δ = s·m·Σ B·ΔP. False, changing nothing, where that is not possible (the slot is not
/// one version behind, or the change is not one point).
pub(super) fn add_point(
    slot: &mut Slot,
    shape: &LatticeShape,
    input: &[Vec3],
    own_mask: Option<&MaskState>,
    scratch: &mut Vec<Vec3>,
) -> bool {
    let ShapeChange::OnePoint { index, delta } = shape.change else {
        return false;
    };
    if slot.done != Some(shape.previous_version()) || slot.positions.len() != input.len() {
        return false;
    }
    let Some(placement) = slot.placement.as_mut() else {
        return false;
    };
    placement.refresh(shape);
    let to_mesh = placement.mesh_to_lattice().inverse();
    let Ok((binding, lattice)) = placement.bound(input) else {
        return false;
    };
    scratch.clear();
    scratch.resize(input.len(), Vec3::ZERO);
    let moved = to_mesh.transform_vector3(delta);
    if binding
        .add_point_influence(lattice, index, moved, scratch)
        .is_err()
    {
        return false;
    }
    let s = slot.strength;
    let (weights, _) = weights_of(&slot.mask, own_mask);
    slot.positions
        .par_iter_mut()
        .zip(scratch.par_iter())
        .enumerate()
        .with_min_len(4096)
        .for_each(|(i, (p, d))| *p += *d * (s * weights.map_or(1.0, |w| w[i])));
    slot.done = Some(shape.version);
    slot.lagging = true;
    true
}
