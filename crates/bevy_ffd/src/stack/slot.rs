//! One layer of a stack (a `Slot`): placing it in its lattice, bringing its layer
//! entity's mask up to date, and evaluating it on its input, weighted by its strength and
//! mask through `ffd_core::weighting`.

use bevy::prelude::*;
use ffd_core::DeformTargets;
use rayon::prelude::*;

use super::eval::StackInputs;
use super::{Share, Slot};
use crate::mask::{self, MaskState, Refreshed};
use crate::mesh_io::{Upstream, write_last_layer};
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdMeshState, LatticeShape};
use crate::space::Placement;

/// Places one layer of mesh `entity` in its lattice: (placed anew, the lattice's shape).
pub(super) fn place<'a>(
    slot: &mut Slot,
    entity: Entity,
    carried: bool,
    inputs: &'a StackInputs,
    problems: &mut FfdProblems,
) -> Result<(bool, &'a LatticeShape), ()> {
    let Ok((ls, lattice_transform)) = inputs.lattices.get(slot.lattice) else {
        // Said on the layer (an FfdTarget's lattice is checked when it binds).
        if let Some(layer) = slot.layer {
            problems.raise(
                layer,
                Problem::NotALattice {
                    lattice: slot.lattice,
                },
            );
        }
        return Err(());
    };
    if let Some(layer) = slot.layer {
        problems.clear(layer, ProblemKind::NotALattice);
    }
    let shape = ls.shape.as_ref().ok_or(())?;
    let carried = carried || lattice_transform.is_changed();
    let anew = Placement::place(
        &mut slot.placement,
        shape,
        carried,
        &inputs.spaces,
        entity,
        slot.lattice,
        problems,
    )
    .ok_or(())?;
    Ok((anew, shape))
}

/// Evaluates layer `slot` on its input: the rest shape (first or additive layer) or the
/// previous layer's output and Jacobian.
///
/// `feeds_last`: `Some(ratios)` where a sequential stack's last layer follows (see
/// [`write_last`]; `ratios`: the copy writes det J); a first layer that shows its lattice
/// whole then has the kernel fill what it shows of the rest attributes in the same pass
/// instead of its Jacobians (`mesh_io::Upstream::deform_rest`: `slot.jacobians` is left
/// empty).
pub(super) fn evaluate(
    slot: &mut Slot,
    shape: &LatticeShape,
    state: &FfdMeshState,
    input: Option<(&[Vec3], &[Mat3])>,
    own_mask: Option<&MaskState>,
    additive: bool,
    feeds_last: Option<bool>,
) -> Result<(), Problem> {
    let rest = &state.rest.positions[..];
    let n = rest.len();
    let reuse = slot.upstream.take().map(|(_, u)| u);
    let placement = slot.placement.as_mut().expect("placed");
    placement.refresh(shape);
    let share = Share::of(slot.strength * placement.blend(), &slot.mask, own_mask);
    let points = input.map_or(rest, |(p, _)| p);
    // Vertices the layer leaves alone (m = 0, ∇m = 0) are not evaluated: only those its
    // mask reaches are bound, by the one rule (`mask::reached`; a change of that set binds
    // anew).
    let mask = slot.mask.as_ref().or(own_mask);
    let active = mask.and_then(|m| m.active.clone());
    if slot.bound_subset != active {
        placement.unbind();
        slot.bound_subset = active.clone();
    }
    // The slot's own buffers, reused from frame to frame.
    let (mut f, mut jac) = (
        std::mem::take(&mut slot.positions),
        std::mem::take(&mut slot.jacobians),
    );
    f.resize(n, Vec3::ZERO);
    // (Every element of both is written below: resizing fills only what is new.)
    let whole = whole_of(&share, additive);
    let feeds_last_whole = whole && active.is_none() && feeds_last.is_some() && input.is_none();
    if feeds_last_whole {
        jac.clear();
    } else {
        jac.resize(n, Mat3::ZERO);
    }
    match &active {
        None if feeds_last_whole => {
            let (binding, lattice) = placement.bound(points).map_err(Problem::Unbindable)?;
            let ratios = feeds_last == Some(true);
            let upstream =
                Upstream::deform_rest(reuse, binding, lattice, &state.rest, &mut f, ratios)
                    .map_err(Problem::DeformFailed)?;
            // (Its Jacobians are left out, `jac` empty: `Upstream::deform_rest`.)
            slot.upstream = Some((state.rest_version, upstream));
        }
        None => {
            let (binding, lattice) = placement.bound(points).map_err(Problem::Unbindable)?;
            let mut targets = DeformTargets::positions(&mut f);
            targets.jacobians = Some(&mut jac);
            binding
                .deform(lattice, targets)
                .map_err(Problem::DeformFailed)?;
        }
        Some(a) => {
            // On the rest shape, the mask holds the points it reaches; on an earlier
            // layer's output they are gathered from it.
            let gathered: Vec<Vec3>;
            let some = match input {
                None => &mask.expect("a subset comes from a mask").active_positions,
                Some(_) => {
                    gathered = a.iter().map(|i| points[*i as usize]).collect();
                    &gathered
                }
            };
            let (binding, lattice) = placement.bound(some).map_err(Problem::Unbindable)?;
            let (mut fs, mut js) = (vec![Vec3::ZERO; a.len()], vec![Mat3::ZERO; a.len()]);
            let mut targets = DeformTargets::positions(&mut fs);
            targets.jacobians = Some(&mut js);
            binding
                .deform(lattice, targets)
                .map_err(Problem::DeformFailed)?;
            // The others as if unmoved: d = 0 and J = I make them pass through below.
            f.copy_from_slice(points);
            jac.fill(Mat3::IDENTITY);
            for (k, i) in a.iter().enumerate() {
                (f[*i as usize], jac[*i as usize]) = (fs[k], js[k]);
            }
        }
    }
    // The whole of an unmasked layer (w = 1, ∇w = 0): X + 1·(F − X) is F and I + 1·(J −
    // I) is J, so a sequential layer's output is (F, J·dY/dX) without the weighting's
    // arithmetic (and its rounding); an additive one still takes its share below.
    if whole {
        if let Some((_, upstream)) = input {
            jac.par_iter_mut()
                .zip(upstream)
                .with_min_len(4096)
                .for_each(|(j, up)| *j *= *up);
        }
        slot.positions = f;
        slot.jacobians = jac;
        return Ok(());
    }
    // Per vertex, on all cores.
    f.par_iter_mut()
        .zip(jac.par_iter_mut())
        .enumerate()
        .with_min_len(4096)
        .for_each(|(i, (f, jac))| {
            let (w, grad) = share.at(i).unwrap_or((0.0, Vec3::ZERO));
            let y = points[i];
            (*f, *jac) = match (additive, input) {
                // Additive: the layer's share of displacement and of J − I.
                (true, _) => ffd_core::weighted_displacement(y, *f, *jac, w, grad),
                // Sequential after another layer: chained onto dY_(k−1)/dX.
                (false, Some((_, upstream))) => {
                    ffd_core::weighted_after(y, *f, *jac, upstream[i], w, grad)
                }
                // The first layer of a sequential stack.
                (false, None) => ffd_core::weighted(y, *f, *jac, w, grad),
            };
        });
    slot.positions = f;
    slot.jacobians = jac;
    Ok(())
}

/// Whether a layer with `share` shows its lattice whole: a sequential one, unmasked, at
/// full strength and blend (X + 1·(F − X) = F).
fn whole_of(share: &Share, additive: bool) -> bool {
    !share.is_masked() && share.scale == 1.0 && !additive
}

/// [`evaluate`] and the copy's write in one, for the last layer of a sequential stack
/// that shows its lattice whole (no mask, strength · blend = 1): the kernel writes its
/// positions, normals, tangents and det(J) straight into the copy, onto what the layer
/// before shows (`mesh_io::write_last_layer`), with no per-vertex Jacobian product.
/// `Ok(None)`: not such a layer (nothing done; evaluate it as any other).
pub(super) fn write_last(
    prev: &mut Slot,
    slot: &mut Slot,
    shape: &LatticeShape,
    state: &FfdMeshState,
    own_mask: Option<&MaskState>,
    mesh: &mut Mesh,
) -> Result<Option<Option<bool>>, Problem> {
    let rest = &state.rest;
    let n = rest.positions.len();
    let placement = slot.placement.as_mut().expect("placed");
    placement.refresh(shape);
    let share = Share::of(slot.strength * placement.blend(), &slot.mask, own_mask);
    let ratios = state.writes_ratio;
    let upstream_kept = prev
        .upstream
        .as_ref()
        .is_some_and(|(v, u)| *v == state.rest_version && u.serves(ratios));
    if !whole_of(&share, false)
        || prev.positions.len() != n
        || !(upstream_kept || prev.jacobians.len() == n)
    {
        return Ok(None);
    }
    if slot.bound_subset.take().is_some() {
        placement.unbind();
    }
    slot.upstream = None;
    if !upstream_kept {
        prev.upstream = Some((state.rest_version, Upstream::of(rest, &prev.jacobians)));
    }
    let (_, upstream) = prev.upstream.as_ref().expect("made above");
    let (binding, lattice) = placement
        .bound(&prev.positions)
        .map_err(Problem::Unbindable)?;
    let folded = write_last_layer(
        binding,
        lattice,
        &prev.positions,
        upstream,
        rest,
        &mut slot.positions,
        mesh,
    )?;
    // (Its Jacobians are not formed: nothing after the last layer reads them.)
    slot.jacobians.clear();
    Ok(Some(folded))
}

/// Brings a layer entity's mask up to date (`mask::refresh`, the cache a mesh's own mask
/// has too); true when its weights changed.
pub(super) fn layer_mask(
    layer: Entity,
    mesh: Entity,
    slot: &mut Slot,
    inputs: &StackInputs,
    state: &FfdMeshState,
    meshes: &Assets<Mesh>,
) -> Result<bool, mask::MaskError> {
    let (masks, moved, spaces) = (&inputs.masks, &inputs.moved, &inputs.spaces);
    let Ok(mask) = masks.get(layer) else {
        slot.mask_failed = None;
        return Ok(slot.mask.take().is_some());
    };
    let current = match &slot.mask_failed {
        Some((key, _)) => Some(key),
        None => slot.mask.as_ref().map(|m| &m.key),
    };
    let refreshed = mask::refresh(
        current,
        mask,
        layer,
        state.rest_version,
        moved.contains(layer) || moved.contains(mesh),
        || spaces.mesh_to_lattice(mesh, layer),
        meshes.get(&state.source),
        &state.rest.positions,
    );
    match refreshed {
        Refreshed::Kept => match &slot.mask_failed {
            Some((_, e)) => Err(e.clone()),
            None => Ok(false),
        },
        Refreshed::New(new) => {
            slot.mask_failed = None;
            slot.mask = Some(new);
            Ok(true)
        }
        Refreshed::Refused(key, e) => {
            slot.mask_failed = Some((key, e.clone()));
            Err(e)
        }
    }
}
