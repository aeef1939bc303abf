//! Evaluating a stack: placing its layers and bringing their masks up to date
//! ([`StackState::prepare`], in order), then evaluating the changed layers (and,
//! sequentially, the ones after them) and writing the result ([`StackState::run`], on
//! all cores across meshes). Shared by the CPU path (into the copy, `deform/`) and the
//! GPU path's picking image.

use bevy::ecs::system::SystemParam;
use bevy::math::Affine3A;
use bevy::mesh::MeshVertexAttribute;
use bevy::prelude::*;
use ffd_core::DeformTargets;
use rayon::prelude::*;

use super::{LayerMask, Slot, StackState, Written, drag, weights_of};
use crate::mask::{self, MaskState};
use crate::mesh_io::{write_deformed, write_positions};
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, FfdMeshState, LatticeShape, ShapeChange, ShapeVersion};
use crate::space::{Placement, Spaces};
use crate::{FfdCompose, FfdMask};

/// What evaluating a stack reads.
#[derive(SystemParam)]
pub(crate) struct StackInputs<'w, 's> {
    pub(crate) lattices: Query<'w, 's, (&'static FfdLatticeState, Ref<'static, GlobalTransform>)>,
    pub(crate) masks: Query<'w, 's, &'static FfdMask>,
    pub(crate) moved: Query<'w, 's, (), Changed<GlobalTransform>>,
    pub(crate) spaces: Spaces<'w, 's>,
}

/// What [`StackState::prepare`] found to do: which layers to evaluate, with their
/// lattices' shapes (read in the ordered pass, so that [`StackState::run`] reads no query).
pub(crate) struct Plan<'a> {
    shapes: Vec<&'a LatticeShape>,
    dirty: Vec<bool>,
    first: usize,
    /// One layer moved by one point with nothing downstream depending on it (the last of
    /// a sequential stack, any of an additive one): its influence may be added alone.
    pub(crate) drag: bool,
}

impl Plan<'_> {
    /// The version of the mesh's primary lattice (its first layer's) the plan is for.
    pub(crate) fn version(&self) -> ShapeVersion {
        self.shapes[0].version
    }
}

impl StackState {
    /// Places every layer of mesh `entity` (`carried`: its `GlobalTransform` changed) and
    /// brings the layers' masks up to date: what [`StackState::run`] must evaluate (all
    /// layers with `force`), or `None` when nothing changed. Err when it cannot be
    /// evaluated now (said in `problems`, or a lattice not laid out yet).
    pub(crate) fn prepare<'a>(
        &mut self,
        entity: Entity,
        state: &FfdMeshState,
        carried: bool,
        force: bool,
        inputs: &'a StackInputs,
        meshes: &Assets<Mesh>,
        problems: &mut FfdProblems,
    ) -> Result<Option<Plan<'a>>, ()> {
        let n = state.rest.positions.len();
        let slots = &mut self.slots;
        // Which layers changed: anew (placement, mask) or by their lattice alone.
        let mut anew = vec![force; slots.len()];
        let mut moved = vec![false; slots.len()];
        let mut shapes = Vec::with_capacity(slots.len());
        for (k, slot) in slots.iter_mut().enumerate() {
            let (placed, shape) = place(slot, entity, carried, inputs, problems)?;
            anew[k] |= placed || slot.positions.len() != n;
            if let Some(layer) = slot.layer {
                match layer_mask(layer, entity, slot, inputs, state, meshes) {
                    Ok(changed) => anew[k] |= changed,
                    Err(e) => {
                        problems.raise(entity, Problem::BadMask(e));
                        return Err(());
                    }
                }
            }
            moved[k] = slot.done != Some(shape.version);
            shapes.push(shape);
        }
        // Every mask evaluates (the mesh's own is checked before a stack is prepared).
        problems.clear(entity, ProblemKind::BadMask);
        let dirty: Vec<bool> = (0..slots.len())
            .map(|k| anew[k] || moved[k] || slots[k].lagging)
            .collect();
        let Some(first) = dirty.iter().position(|d| *d) else {
            return Ok(None);
        };
        let only = dirty.iter().filter(|d| **d).count() == 1;
        let last = first + 1 == slots.len();
        let sequential = self.compose == FfdCompose::Sequential;
        let drag = only
            && moved[first]
            && !anew[first]
            && (last || !sequential)
            && matches!(shapes[first].change, ShapeChange::OnePoint { .. });
        Ok(Some(Plan {
            shapes,
            dirty,
            first,
            drag,
        }))
    }

    /// The attributes the layer entities' masks read, which the deformed copy goes
    /// without (the `FfdTarget`'s layer reads the mesh's own mask).
    pub(crate) fn consumed(&self) -> impl Iterator<Item = MeshVertexAttribute> + '_ {
        self.slots
            .iter()
            .filter_map(|s| s.mask.as_ref().and_then(|m| mask::consumed_by(&m.key.0)))
    }

    /// Evaluates what `plan` says into `mesh` (positions, and normals, tangents and det(J)
    /// where it has them): whether it wrote exactly or positions alone, and whether det J
    /// ≤ 0 somewhere (when the copy has det(J)). With `over_budget`, a `plan.drag` only
    /// adds the dragged point's influence to the positions (see `drag.rs`). No query, no
    /// shared state: meshes run on all cores.
    pub(crate) fn run(
        &mut self,
        plan: &Plan,
        state: &FfdMeshState,
        over_budget: bool,
        mesh: &mut Mesh,
    ) -> Result<(Written, Option<bool>), Problem> {
        let n = state.rest.positions.len();
        let StackState {
            compose,
            slots,
            sum,
            scratch,
        } = self;
        let own = state.mask.as_ref();
        let sequential = *compose == FfdCompose::Sequential;
        let first = plan.first;
        if over_budget && plan.drag {
            let (before, after) = slots.split_at_mut(first);
            let input = match (sequential, before.last()) {
                (true, Some(prev)) => &prev.positions[..],
                _ => &state.rest.positions[..],
            };
            let slot = &mut after[0];
            let own_mask = slot.layer.is_none().then_some(own).flatten();
            if drag::add_point(slot, plan.shapes[first], input, own_mask, scratch) {
                let positions = match compose {
                    FfdCompose::Sequential => &slot.positions[..],
                    FfdCompose::Additive => {
                        additive_positions(&state.rest.positions, slots, &mut sum.0);
                        &sum.0[..]
                    }
                };
                write_positions(positions, mesh)?;
                return Ok((Written::Positions, None));
            }
        }
        // The changed layers (sequentially, with every layer after the first of them).
        for k in first..slots.len() {
            if !(plan.dirty[k] || sequential) {
                continue;
            }
            let (before, after) = slots.split_at_mut(k);
            let slot = &mut after[0];
            let input = match (sequential, before.last()) {
                (true, Some(prev)) => Some((&prev.positions[..], &prev.jacobians[..])),
                _ => None,
            };
            if sequential && k > first {
                // Its input moved: bound anew to it.
                if let Some(p) = slot.placement.as_mut() {
                    p.unbind();
                }
            }
            let own_mask = slot.layer.is_none().then_some(own).flatten();
            let shape = plan.shapes[k];
            evaluate(
                slot,
                shape,
                &state.rest.positions,
                input,
                own_mask,
                !sequential,
            )?;
            slot.done = Some(shape.version);
            slot.lagging = false;
        }
        // The mesh: the last output, or the sum of them.
        let folded = match compose {
            FfdCompose::Sequential => {
                let last = slots.last().expect("a stack has layers");
                write_deformed(&state.rest, &last.positions, &last.jacobians, mesh)?
            }
            FfdCompose::Additive => {
                let (p, j) = sum;
                additive_positions(&state.rest.positions, slots, p);
                j.clear();
                j.resize(n, Mat3::IDENTITY);
                for slot in slots.iter() {
                    j.par_iter_mut()
                        .zip(&slot.jacobians)
                        .with_min_len(4096)
                        .for_each(|(j, dj)| *j += *dj);
                }
                write_deformed(&state.rest, p, j, mesh)?
            }
        };
        Ok((Written::Exact, folded))
    }

    /// Every layer of mesh `entity` placed in its lattice (`carried`: the mesh moved), its
    /// placement refreshed to the lattice's shape, in order: (layer entity, placement,
    /// strength), for a backend that evaluates the layers itself (the GPU path). Err as
    /// for [`StackState::prepare`].
    #[cfg(feature = "gpu")]
    pub(crate) fn placed(
        &mut self,
        entity: Entity,
        carried: bool,
        inputs: &StackInputs,
        problems: &mut FfdProblems,
    ) -> Result<Vec<(Option<Entity>, &Placement, f32)>, ()> {
        for slot in &mut self.slots {
            let (_, shape) = place(slot, entity, carried, inputs, problems)?;
            slot.placement
                .as_mut()
                .expect("placed above")
                .refresh(shape);
        }
        Ok(self
            .slots
            .iter()
            .map(|s| {
                (
                    s.layer,
                    s.placement.as_ref().expect("placed above"),
                    s.strength,
                )
            })
            .collect())
    }

    /// [`StackState::prepare`] and [`StackState::run`] (in full) into `into`: the
    /// GPU path's picking image, evaluated as the CPU path evaluates the copy.
    #[cfg(feature = "gpu")]
    pub(crate) fn update(
        &mut self,
        entity: Entity,
        state: &FfdMeshState,
        inputs: &StackInputs,
        meshes: &mut Assets<Mesh>,
        into: &Handle<Mesh>,
        problems: &mut FfdProblems,
    ) -> Result<(), ()> {
        let Some(plan) = self.prepare(entity, state, false, true, inputs, meshes, problems)? else {
            return Ok(());
        };
        let mesh = meshes.get_mut(into).ok_or(())?;
        self.run(&plan, state, false, mesh)
            .map(|_| ())
            .map_err(|p| problems.raise(entity, p))
    }
}

/// X + Σ_k w_k·(F_k − X), the positions of an additive stack, into `out`.
fn additive_positions(rest: &[Vec3], slots: &[Slot], out: &mut Vec<Vec3>) {
    out.clear();
    out.extend_from_slice(rest);
    for slot in slots {
        out.par_iter_mut()
            .zip(&slot.positions)
            .with_min_len(4096)
            .for_each(|(p, dp)| *p += *dp);
    }
}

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
fn evaluate(
    slot: &mut Slot,
    shape: &LatticeShape,
    rest: &[Vec3],
    input: Option<(&[Vec3], &[Mat3])>,
    own_mask: Option<&MaskState>,
    additive: bool,
) -> Result<(), Problem> {
    let n = rest.len();
    let placement = slot.placement.as_mut().expect("placed");
    placement.refresh(shape);
    let share = slot.strength * placement.blend();
    let points = input.map_or(rest, |(p, _)| p);
    let (weights, gradients) = weights_of(&slot.mask, own_mask);
    // Vertices the layer leaves alone (m = 0, ∇m = 0) are not evaluated: where they are
    // most of the mesh, only the others are bound (a change of that set binds anew).
    let idle = |i: usize| {
        weights.is_some_and(|m| m[i] == 0.0) && gradients.is_none_or(|g| g[i] == Vec3::ZERO)
    };
    let active: Option<Vec<u32>> = weights.and_then(|_| {
        let a: Vec<u32> = (0..n).filter(|i| !idle(*i)).map(|i| i as u32).collect();
        (a.len() * 2 < n).then_some(a)
    });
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
    jac.resize(n, Mat3::ZERO);
    match &active {
        None => {
            let (binding, lattice) = placement.bound(points).map_err(Problem::Unbindable)?;
            let mut targets = DeformTargets::positions(&mut f);
            targets.jacobians = Some(&mut jac);
            binding
                .deform(lattice, targets)
                .map_err(Problem::DeformFailed)?;
        }
        Some(a) => {
            let some: Vec<Vec3> = a.iter().map(|i| points[*i as usize]).collect();
            let (binding, lattice) = placement.bound(&some).map_err(Problem::Unbindable)?;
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
    if weights.is_none() && share == 1.0 && !additive {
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
            let w = share * weights.map_or(1.0, |m| m[i]);
            let grad = gradients.map_or(Vec3::ZERO, |g| g[i] * share);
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

/// Brings a layer entity's mask up to date; true when its weights changed.
fn layer_mask(
    layer: Entity,
    mesh: Entity,
    slot: &mut Slot,
    inputs: &StackInputs,
    state: &FfdMeshState,
    meshes: &Assets<Mesh>,
) -> Result<bool, mask::MaskError> {
    let (masks, moved, spaces) = (&inputs.masks, &inputs.moved, &inputs.spaces);
    let Ok(mask) = masks.get(layer) else {
        return Ok(slot.mask.take().is_some());
    };
    let spatial = MaskState::is_spatial(mask);
    let same = slot.mask.as_ref().is_some_and(|m| m.key.0 == *mask);
    if same && !(spatial && (moved.contains(layer) || moved.contains(mesh))) {
        return Ok(false);
    }
    let mesh_to_mask = if spatial {
        spaces.mesh_to_lattice(mesh, layer)
    } else {
        Affine3A::IDENTITY
    };
    if same && slot.mask.as_ref().is_some_and(|m| m.key.1 == mesh_to_mask) {
        return Ok(false);
    }
    let Some(source) = meshes.get(&state.source) else {
        return Ok(false);
    };
    let (weights, gradients) = mask::evaluate(mask, mesh_to_mask, &state.rest.positions, source)?;
    slot.mask = Some(LayerMask {
        key: (*mask, mesh_to_mask),
        weights,
        gradients,
    });
    Ok(true)
}
