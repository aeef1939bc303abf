//! What a bound mesh shows at one vertex, and its Jacobian there, evaluated for that
//! vertex alone through the mesh's one lattice or its layers (their placements, strengths
//! and masks as the last deformation left them), with `ffd_core::weighting`: for things
//! that ride a vertex ([`FfdVertexSocket`](crate::FfdVertexSocket)).

use bevy::math::Affine3A;
use bevy::prelude::*;

use super::{Share, StackState};
use crate::FfdCompose;
use crate::problem::DragError;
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
        let (w, g) = Share::of(p.blend(), &None, own).at(v)?;
        return Some(ffd_core::weighted(x, f, j, w, g));
    };
    let (mut y, mut jac) = (x, Mat3::IDENTITY);
    for slot in &stack.slots {
        let p = slot.placement.as_ref()?;
        let own = slot.layer.is_none().then_some(own).flatten();
        let (w, g) = Share::of(slot.strength * p.blend(), &slot.mask, own).at(v)?;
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

/// For a handle at world-space rest point `rest` and target `target`, on the weights of
/// the rest vertex nearest it: the point `p` that `lattice`'s layer evaluates for it, and
/// the place `r` its deformation F must take `p` to so that the mesh shows the target
/// there, both in the lattice entity's space (`lattice_to_world`: its `GlobalTransform`).
/// Derived from what the mesh shows ([`shown_at`]'s formulas, in mesh space):
/// - one lattice, or an additive stack: X + w·(F(X) − X) + c = q, with c the other
///   layers' displacements, so r = X + (q − X − c)/w (exact: linear in F's points);
/// - a sequential stack: Y_k = Y + w·(F(Y) − Y) from the layer's input Y, then the later
///   layers G must take Y_k to q: Y_k = G⁻¹(q) by Newton's method on the chain of their
///   weighted Jacobians, and r = Y + (Y_k − Y)/w.
///
/// Each later layer's w is its weight at vertex `v`, which does not depend on Y. A
/// lattice that appears in two layers is solved for its first one.
pub(crate) fn reach(
    state: &FfdMeshState,
    stack: Option<&StackState>,
    lattice: Entity,
    lattice_to_world: Affine3A,
    rest: Vec3,
    target: Vec3,
) -> Result<(Vec3, Vec3), DragError> {
    let own = state.mask.as_ref();
    // The dragged layer (its index in the stack) and its placement: mesh space → the
    // lattice's space.
    let k = stack.map(|s| s.slots.iter().position(|s| s.lattice == lattice));
    let placed = match (stack, k) {
        (None, _) => state
            .placement
            .as_ref()
            .filter(|_| state.lattice == lattice),
        (Some(stack), Some(Some(k))) => stack.slots[k].placement.as_ref(),
        (Some(_), _) => None,
    };
    let placed = placed.ok_or(DragError::NotALayer)?;
    let to_lattice = placed.mesh_to_lattice();
    // World → mesh space through the lattice (also where "mesh space" is the world).
    let to_mesh = to_lattice.inverse() * lattice_to_world.inverse();
    let (x, q) = (
        to_mesh.transform_point3(rest),
        to_mesh.transform_point3(target),
    );
    let v = nearest(&state.rest.positions, x).ok_or(DragError::NotALayer)?;
    let back = |(p, r): (Vec3, Vec3)| {
        (
            to_lattice.transform_point3(p),
            to_lattice.transform_point3(r),
        )
    };
    let (Some(stack), Some(Some(k))) = (stack, k) else {
        // One lattice (a stack's lattice without a layer was refused above).
        let (w, _) = Share::of(placed.blend(), &None, own)
            .at(v)
            .unwrap_or_default();
        return along(x, q - x, w).map(|r| back((x, r)));
    };
    // Each layer's F and its weight at v.
    let layer = |j: usize| {
        let slot = &stack.slots[j];
        let p = slot.placement.as_ref()?;
        let own = slot.layer.is_none().then_some(own).flatten();
        let (w, _) = Share::of(slot.strength * p.blend(), &slot.mask, own).at(v)?;
        Some((p.lattice(), w))
    };
    let (_, w) = layer(k).ok_or(DragError::NotALayer)?;
    match stack.compose {
        FfdCompose::Additive => {
            let mut others = Vec3::ZERO;
            for j in (0..stack.slots.len()).filter(|j| *j != k) {
                let (f, wj) = layer(j).ok_or(DragError::NotALayer)?;
                others += (f.deform_point(x) - x) * wj;
            }
            along(x, q - x - others, w).map(|r| back((x, r)))
        }
        FfdCompose::Sequential => {
            let mut y = x;
            for j in 0..k {
                let (f, wj) = layer(j).ok_or(DragError::NotALayer)?;
                y += (f.deform_point(y) - y) * wj;
            }
            let later: Vec<_> = (k + 1..stack.slots.len())
                .map(layer)
                .collect::<Option<_>>()
                .ok_or(DragError::NotALayer)?;
            let yk = invert(&later, q)?;
            along(y, yk - y, w).map(|r| back((y, r)))
        }
    }
}

/// The index of the point of `points` nearest `x`.
fn nearest(points: &[Vec3], x: Vec3) -> Option<usize> {
    (0..points.len()).min_by(|a, b| {
        points[*a]
            .distance_squared(x)
            .total_cmp(&points[*b].distance_squared(x))
    })
}

/// r = p + d/w: where F must take p so that p + w·(F(p) − p) = p + d.
fn along(p: Vec3, d: Vec3, w: f32) -> Result<Vec3, DragError> {
    let r = p + d / w;
    if w.abs() < 1e-6 || !r.is_finite() {
        return Err(DragError::Untouched);
    }
    Ok(r)
}

/// The point that `layers` (each Y ↦ Y + w·(F(Y) − Y), in order) take to `q`, by Newton's
/// method from `q` on the chain's Jacobian I + w·(J − I) ⋯.
fn invert(layers: &[(&ffd_core::Lattice, f32)], q: Vec3) -> Result<Vec3, DragError> {
    let apply = |y: Vec3| {
        let (mut out, mut jac) = (y, Mat3::IDENTITY);
        for (f, w) in layers {
            let (fy, j) = f.deform_point_with_jacobian(out);
            (out, jac) = ffd_core::weighted_after(out, fy, j, jac, *w, Vec3::ZERO);
        }
        (out, jac)
    };
    let scale = q.abs().max_element().max(1.0);
    let (mut y, mut best) = (q, (f32::INFINITY, q));
    for _ in 0..32 {
        let (g, jac) = apply(y);
        let miss = (q - g).length();
        if miss < best.0 {
            best = (miss, y);
        }
        if miss <= 1e-7 * scale {
            break;
        }
        let det = jac.determinant();
        if det.abs() < 1e-12 || !det.is_finite() {
            break;
        }
        y += jac.inverse() * (q - g);
    }
    // f32 stalls a few ulps away: take the best iterate if it is that close.
    if best.0 <= 1e-5 * scale {
        Ok(best.1)
    } else {
        Err(DragError::Folded)
    }
}
