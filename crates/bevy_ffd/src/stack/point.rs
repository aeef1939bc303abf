//! What a bound mesh shows at one vertex, and its Jacobian there, evaluated for that
//! vertex alone through the mesh's one lattice or its layers (their placements, strengths
//! and masks as the last deformation left them), with `ffd_core::weighting`: for things
//! that ride a vertex ([`FfdVertexSocket`](crate::FfdVertexSocket)).

use bevy::prelude::*;

use super::{StackState, weights_of};
use crate::FfdCompose;
use crate::protocol::FfdMeshState;

/// Vertex `v` of the mesh (mesh space) as it shows now, and dX'/dX there; `None` for a
/// vertex it does not have, or before its lattices are placed.
pub(crate) fn shown_at(
    state: &FfdMeshState,
    stack: Option<&StackState>,
    v: usize,
) -> Option<(Vec3, Mat3)> {
    let x = *state.rest.positions.get(v)?;
    let own = state.mask.as_ref();
    let Some(stack) = stack else {
        // One lattice: X + b·m·(F(X) − X).
        let p = state.placement.as_ref()?;
        let (f, j) = p.lattice().deform_point_with_jacobian(x);
        let b = p.blend();
        let m = own.map_or(1.0, |m| m.weights[v]);
        let g = own
            .and_then(|m| m.gradients.as_ref())
            .map_or(Vec3::ZERO, |g| g[v]);
        return Some(ffd_core::weighted(x, f, j, b * m, g * b));
    };
    let (mut y, mut jac) = (x, Mat3::IDENTITY);
    for slot in &stack.slots {
        let p = slot.placement.as_ref()?;
        let (weights, gradients) =
            weights_of(&slot.mask, slot.layer.is_none().then_some(own).flatten());
        let share = slot.strength * p.blend();
        let w = share * weights.map_or(1.0, |m| m[v]);
        let g = gradients.map_or(Vec3::ZERO, |g| g[v]) * share;
        match stack.compose {
            FfdCompose::Sequential => {
                let (f, j) = p.lattice().deform_point_with_jacobian(y);
                (y, jac) = ffd_core::weighted_after(y, f, j, jac, w, g);
            }
            FfdCompose::Additive => {
                let (f, j) = p.lattice().deform_point_with_jacobian(x);
                let (d, dj) = ffd_core::weighted_displacement(x, f, j, w, g);
                (y, jac) = (y + d, jac + dj);
            }
        }
    }
    Some((y, jac))
}
