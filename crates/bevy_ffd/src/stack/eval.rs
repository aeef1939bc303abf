//! Evaluating a stack: placing its layers and bringing their masks up to date
//! ([`StackState::prepare`], in order), then evaluating the changed layers (and,
//! sequentially, the ones after them) and writing the result ([`StackState::run`], on
//! all cores across meshes). Shared by the CPU path (into the copy, `deform/`) and the
//! GPU path's picking image.

use bevy::ecs::system::SystemParam;
use bevy::mesh::MeshVertexAttribute;
use bevy::prelude::*;
use rayon::prelude::*;

use super::slot::{evaluate, layer_mask, place, write_last};
use super::{Slot, StackState, Written, drag};
use crate::mask;
use crate::mesh_io::{write_deformed, write_positions};
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, FfdMeshState, LatticeShape, ShapeChange, ShapeVersion};
use crate::space::Spaces;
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
        // Every layer's mask evaluates (and the mesh's own, if it has one, did).
        if state.mask_failed.is_none() {
            problems.clear(entity, ProblemKind::BadMask);
        }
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
            .filter_map(|s| s.mask.as_ref().and_then(|m| mask::consumed_by(&m.key.mask)))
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
        let n_slots = slots.len();
        // Whether the last layer may be written straight onto what the one before shows
        // (`write_last` also checks the lattice's blend): only then does that one fill
        // those attributes (no kernel work for a masked last layer).
        let last_whole = slots.last().is_some_and(|s| {
            s.mask.is_none() && (s.layer.is_some() || own.is_none()) && s.strength == 1.0
        });
        for k in first..n_slots {
            if !(plan.dirty[k] || sequential) {
                continue;
            }
            let (before, after) = slots.split_at_mut(k);
            let slot = &mut after[0];
            if sequential && k > first {
                // Its input moved: bound to it again (in place where the points keep
                // their cells, `Binding::rebind`).
                if let Some(p) = slot.placement.as_mut() {
                    p.points_moved();
                }
            }
            let own_mask = slot.layer.is_none().then_some(own).flatten();
            let shape = plan.shapes[k];
            if sequential
                && k + 1 == n_slots
                && let Some(prev) = before.last_mut()
                && let Some(folded) = write_last(prev, slot, shape, state, own_mask, mesh)?
            {
                slot.done = Some(shape.version);
                slot.lagging = false;
                return Ok((Written::Exact, folded));
            }
            if sequential
                && let Some((prev, earlier)) = before.split_last_mut()
                && prev.jacobians.len() != n
            {
                // The layer before left its Jacobians out for a last layer written onto
                // what it shows (`slot::write_last`), which this one no longer is: formed
                // now, on its unchanged input.
                let input = earlier.last().map(|e| (&e.positions[..], &e.jacobians[..]));
                let own_prev = prev.layer.is_none().then_some(own).flatten();
                evaluate(
                    prev,
                    plan.shapes[k - 1],
                    state,
                    input,
                    own_prev,
                    false,
                    None,
                )?;
            }
            let input = match (sequential, before.last()) {
                (true, Some(prev)) => Some((&prev.positions[..], &prev.jacobians[..])),
                _ => None,
            };
            evaluate(
                slot,
                shape,
                state,
                input,
                own_mask,
                !sequential,
                (sequential && k + 2 == n_slots && last_whole).then_some(state.writes_ratio),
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
    ) -> Result<Vec<(Option<Entity>, &crate::space::Placement, f32)>, ()> {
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

    /// Each layer's painted mask, for the GPU path (`gpu/painted.rs`; sphere and box
    /// masks, which the shaders evaluate, are `None`), brought up to date by the one
    /// cache: a layer entity's own, and for the `FfdTarget`'s layer the mesh's
    /// (`state.mask`, painted when `own_painted`). A refused mask keeps its last weights
    /// and is reported on the mesh, as [`StackState::prepare`] reports it.
    #[cfg(feature = "gpu")]
    pub(crate) fn painted_masks<'a>(
        &'a mut self,
        entity: Entity,
        state: &'a FfdMeshState,
        own_painted: bool,
        inputs: &StackInputs,
        meshes: &Assets<Mesh>,
        problems: &mut FfdProblems,
    ) -> Vec<Option<Option<&'a mask::MaskState>>> {
        let painted = |e: Entity| {
            inputs
                .masks
                .get(e)
                .is_ok_and(|m| !mask::MaskState::is_spatial(m))
        };
        let mut refused = false;
        for slot in &mut self.slots {
            if let Some(layer) = slot.layer.filter(|l| painted(*l))
                && let Err(e) = layer_mask(layer, entity, slot, inputs, state, meshes)
            {
                problems.raise(entity, Problem::BadMask(e));
                refused = true;
            }
        }
        if !refused && state.mask_failed.is_none() {
            problems.clear(entity, ProblemKind::BadMask);
        }
        self.slots
            .iter()
            .map(|slot| match slot.layer {
                Some(layer) => painted(layer).then_some(slot.mask.as_ref()),
                None => own_painted.then_some(state.mask.as_ref()),
            })
            .collect()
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
        match self.run(&plan, state, false, mesh) {
            Ok(_) => {
                problems.clear(entity, ProblemKind::DeformFailed);
                Ok(())
            }
            Err(p) => {
                problems.raise(entity, p);
                Err(())
            }
        }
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
