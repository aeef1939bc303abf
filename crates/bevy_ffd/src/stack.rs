//! `FfdSystems::Track` (`sync_stacks`) and `FfdSystems::Deform` (`deform_stacks`) for
//! meshes with layers ([`FfdStack`], maybe after an
//! `FfdTarget`): composing several lattices.
//!
//! Reads: the mesh's `FfdTarget`, `FfdStack` and `FfdCompose` (on it or its scene root),
//! each layer's `FfdLayer` and `FfdMask`, each lattice's `LatticeShape`, the places of
//! the mesh, its lattices and its masks.
//! Writes: `StackState` on the mesh (a slot per layer, with its placement, its binding
//! and its output), the copy in `Assets<Mesh>`, `FfdMeshState::{lattice, shown}` (the
//! first layer's lattice is the mesh's primary lattice, for picking and drags).
//!
//! Masks are evaluated on the rest shape X, so ∇m is taken in X:
//! - sequential: Y_k = Y_(k−1) + w_k·D_k with w_k = s_k·m_k(X) and D_k = F_k(Y_(k−1)) −
//!   Y_(k−1), whose Jacobian is dY_k/dX = (I + w_k·(J_k − I))·dY_(k−1)/dX + D_k ⊗ s_k∇m_k;
//! - additive: X' = X + Σ w_k·(F_k(X) − X), J = I + Σ (w_k·(J_k − I) + (F_k − X) ⊗ s_k∇m_k).
//!
//! Cost follows what changed: a layer is evaluated again when its lattice, place,
//! strength or mask changed; sequentially, the layers after it are then bound anew to
//! their new input (one `Binding::new` each, about the cost of one deformation) and
//! evaluated; additively, only that layer is.

use bevy::math::Affine3A;
use bevy::prelude::*;
use ffd_core::DeformTargets;
use rayon::prelude::*;

use crate::mask::{self, MaskState};
use crate::mesh_io::write_deformed;
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, FfdMeshState, ShapeVersion, Shown};
use crate::space::{Placement, Spaces};
use crate::{FfdCompose, FfdLayer, FfdMask, FfdStack, FfdTarget};

/// A mesh deformed by a stack of layers: what each layer last computed.
#[derive(Component)]
pub(crate) struct StackState {
    compose: FfdCompose,
    slots: Vec<Slot>,
    /// Additive: the sum of the slots' outputs (kept, not allocated per frame).
    sum: (Vec<Vec3>, Vec<Mat3>),
}

impl StackState {
    /// The lattices of the layers, in order.
    pub(crate) fn lattices(&self) -> impl Iterator<Item = Entity> + '_ {
        self.slots.iter().map(|s| s.lattice)
    }
}

/// One layer as the mesh sees it.
struct Slot {
    /// The layer entity (`None`: the mesh's `FfdTarget`, whose mask is the mesh's own).
    layer: Option<Entity>,
    lattice: Entity,
    strength: f32,
    placement: Option<Placement>,
    /// The layer entity's mask, evaluated on the rest shape.
    mask: Option<LayerMask>,
    /// The lattice version this slot's output is for (`None`: to compute).
    done: Option<ShapeVersion>,
    /// Sequential: Y_k and dY_k/dX. Additive: w_k·(F_k − X) and its Jacobian term.
    positions: Vec<Vec3>,
    jacobians: Vec<Mat3>,
}

/// A layer entity's mask: what it was evaluated for, m and ∇m.
struct LayerMask {
    key: (FfdMask, Affine3A),
    weights: Vec<f32>,
    gradients: Option<Vec<Vec3>>,
}

/// The layers a mesh whose root is `root` has now: (layer entity, lattice, strength). A
/// NaN strength counts as 0 and is reported on the layer.
fn wanted_layers(
    target: Option<&FfdTarget>,
    stack: Option<&FfdStack>,
    layers: &Query<&FfdLayer>,
    problems: &mut FfdProblems,
) -> Vec<(Option<Entity>, Entity, f32)> {
    let first = target.map(|t| (None, t.0, 1.0));
    let rest = stack.into_iter().flat_map(|s| s.layers()).filter_map(|e| {
        let l = layers.get(*e).ok()?;
        let s = if l.strength.is_nan() {
            problems.raise(*e, Problem::NanStrength);
            0.0
        } else {
            problems.clear(*e, ProblemKind::NanStrength);
            l.strength.clamp(0.0, 1.0)
        };
        Some((Some(*e), l.lattice, s))
    });
    first.into_iter().chain(rest).collect()
}

/// Keeps each bound mesh's `StackState` in step with its layers: added when it has more
/// than its `FfdTarget`, removed when that is all it has; the primary lattice follows the
/// first layer.
pub(crate) fn sync_stacks(
    mut commands: Commands,
    mut states: Query<(Entity, &mut FfdMeshState, Option<&mut StackState>)>,
    roots: Query<(Option<&FfdTarget>, Option<&FfdStack>, Option<&FfdCompose>)>,
    layers: Query<&FfdLayer>,
    mut lattices: Query<&mut FfdLatticeState>,
    mut problems: ResMut<FfdProblems>,
) {
    for (entity, mut state, stack) in &mut states {
        let Ok((target, stack_of, compose)) = roots.get(state.root) else {
            continue;
        };
        if stack_of.is_none() && stack.is_none() {
            continue; // the common case: one FfdTarget
        }
        let wanted = wanted_layers(target, stack_of, &layers, &mut problems);
        let Some(&(_, primary, _)) = wanted.first() else {
            continue; // nothing left: the binding ends (observers)
        };
        if state.lattice != primary {
            state.lattice = primary;
            state.placement = None;
            state.shown = Shown::Stale;
        }
        let compose = compose.copied().unwrap_or_default();
        if wanted.len() == 1 && wanted[0].0.is_none() {
            if stack.is_some() {
                commands.entity(entity).remove::<StackState>();
                state.shown = Shown::Stale;
            }
            continue;
        }
        let same = |s: &StackState| {
            s.compose == compose
                && s.slots.len() == wanted.len()
                && s.slots
                    .iter()
                    .zip(&wanted)
                    .all(|(s, w)| (s.layer, s.lattice) == (w.0, w.1))
        };
        match stack {
            Some(mut s) if same(&s) => {
                for (slot, w) in s.slots.iter_mut().zip(&wanted) {
                    if slot.strength != w.2 {
                        slot.strength = w.2;
                        slot.done = None;
                    }
                }
            }
            _ => {
                for (_, lattice, _) in &wanted {
                    if let Ok(mut ls) = lattices.get_mut(*lattice) {
                        ls.refit = true; // a Fit frame covers this mesh now
                    }
                }
                let slots = wanted
                    .iter()
                    .map(|&(layer, lattice, strength)| Slot {
                        layer,
                        lattice,
                        strength,
                        placement: None,
                        mask: None,
                        done: None,
                        positions: Vec::new(),
                        jacobians: Vec::new(),
                    })
                    .collect();
                commands.entity(entity).try_insert(StackState {
                    compose,
                    slots,
                    sum: Default::default(),
                });
            }
        }
    }
}

/// Brings every stacked mesh up to date with its layers.
pub(crate) fn deform_stacks(
    mut states: Query<(
        Entity,
        &mut FfdMeshState,
        &mut StackState,
        Ref<GlobalTransform>,
    )>,
    lattices: Query<(&FfdLatticeState, Ref<GlobalTransform>)>,
    masks: Query<&FfdMask>,
    moved: Query<(), Changed<GlobalTransform>>,
    spaces: Spaces,
    meshes: Option<ResMut<Assets<Mesh>>>,
    mut problems: ResMut<FfdProblems>,
) {
    let Some(mut meshes) = meshes else {
        return;
    };
    'mesh: for (entity, mut state, mut stack, transform) in &mut states {
        let state = &mut *state;
        if state.mask_failed.is_some() {
            continue;
        }
        let stale = state.shown == Shown::Stale;
        let n = state.rest.positions.len();
        let StackState {
            compose,
            slots,
            sum,
        } = &mut *stack;
        // 1. Which layers changed.
        let mut dirty = vec![stale; slots.len()];
        for (k, slot) in slots.iter_mut().enumerate() {
            let Ok((ls, lattice_transform)) = lattices.get(slot.lattice) else {
                // Said on the layer (an FfdTarget's lattice is checked when it binds).
                if let Some(layer) = slot.layer {
                    problems.raise(
                        layer,
                        Problem::NotALattice {
                            lattice: slot.lattice,
                        },
                    );
                }
                continue 'mesh;
            };
            if let Some(layer) = slot.layer {
                problems.clear(layer, ProblemKind::NotALattice);
            }
            let Some(shape) = ls.shape.as_ref() else {
                continue 'mesh;
            };
            let carried = transform.is_changed() || lattice_transform.is_changed();
            match Placement::update(
                &mut slot.placement,
                shape,
                carried,
                &spaces,
                entity,
                slot.lattice,
            ) {
                Ok(anew) => dirty[k] |= anew,
                Err(e) => {
                    problems.raise(entity, Problem::BadPlacement(e));
                    continue 'mesh;
                }
            }
            if let Some(layer) = slot.layer {
                match layer_mask(layer, entity, slot, &masks, &moved, &spaces, state, &meshes) {
                    Ok(changed) => dirty[k] |= changed,
                    Err(e) => {
                        problems.raise(entity, Problem::BadMask(e));
                        continue 'mesh;
                    }
                }
            }
            dirty[k] |= slot.done != Some(shape.version) || slot.positions.len() != n;
        }
        let Some(first) = dirty.iter().position(|d| *d) else {
            continue;
        };
        problems.clear(entity, ProblemKind::BadPlacement);
        // 2. The changed layers (sequentially, with every layer after the first of them).
        for k in first..slots.len() {
            let sequential = *compose == FfdCompose::Sequential;
            if !(dirty[k] || sequential) {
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
            let (shape, _) = lattices.get(slot.lattice).expect("checked above");
            let shape = shape.shape.as_ref().expect("checked above");
            let own_mask = slot
                .layer
                .is_none()
                .then_some(state.mask.as_ref())
                .flatten();
            let additive = !sequential;
            if let Err(e) = evaluate(
                slot,
                shape,
                &state.rest.positions,
                input,
                own_mask,
                additive,
            ) {
                problems.raise(entity, e);
                continue 'mesh;
            }
            slot.done = Some(shape.version);
        }
        // 3. The mesh: the last output, or the sum of them.
        let Some(mesh) = meshes.get_mut(&state.copy) else {
            continue;
        };
        let written = match compose {
            FfdCompose::Sequential => {
                let last = slots.last().expect("a stack has layers");
                write_deformed(&state.rest, &last.positions, &last.jacobians, mesh)
            }
            FfdCompose::Additive => {
                let (p, j) = sum;
                p.clone_from(&state.rest.positions);
                j.clear();
                j.resize(n, Mat3::IDENTITY);
                for slot in slots.iter() {
                    p.par_iter_mut()
                        .zip(j.par_iter_mut())
                        .zip(slot.positions.par_iter().zip(&slot.jacobians))
                        .with_min_len(4096)
                        .for_each(|((p, j), (dp, dj))| {
                            *p += *dp;
                            *j += *dj;
                        });
                }
                write_deformed(&state.rest, p, j, mesh)
            }
        };
        match written {
            Ok(_) => {
                state.shown = Shown::Exact(
                    lattices
                        .get(state.lattice)
                        .ok()
                        .and_then(|(l, _)| l.shape.as_ref().map(|s| s.version))
                        .unwrap_or_default(),
                );
                problems.clear(entity, ProblemKind::DeformFailed);
            }
            Err(problem) => problems.raise(entity, problem),
        }
    }
}

/// Evaluates layer `slot` on its input: the rest shape (first or additive layer) or the
/// previous layer's output and Jacobian.
fn evaluate(
    slot: &mut Slot,
    shape: &crate::protocol::LatticeShape,
    rest: &[Vec3],
    input: Option<(&[Vec3], &[Mat3])>,
    own_mask: Option<&MaskState>,
    additive: bool,
) -> Result<(), Problem> {
    let n = rest.len();
    let placement = slot.placement.as_mut().expect("placed");
    placement.refresh(&shape.effective);
    let share = slot.strength * placement.blend();
    let points = input.map_or(rest, |(p, _)| p);
    let (binding, lattice) = placement.bound(points).map_err(Problem::Unbindable)?;
    // The slot's own buffers, reused from frame to frame.
    let (mut f, mut jac) = (
        std::mem::take(&mut slot.positions),
        std::mem::take(&mut slot.jacobians),
    );
    f.resize(n, Vec3::ZERO);
    jac.resize(n, Mat3::ZERO);
    let mut targets = DeformTargets::positions(&mut f);
    targets.jacobians = Some(&mut jac);
    binding
        .deform(lattice, targets)
        .map_err(Problem::DeformFailed)?;
    let (weights, gradients) = match (&slot.mask, own_mask) {
        (Some(m), _) => (Some(&m.weights), m.gradients.as_ref()),
        (None, Some(m)) => (Some(&m.weights), m.gradients.as_ref()),
        _ => (None, None),
    };
    // Per vertex, on all cores.
    f.par_iter_mut()
        .zip(jac.par_iter_mut())
        .enumerate()
        .with_min_len(4096)
        .for_each(|(i, (f, jac))| {
            let w = share * weights.map_or(1.0, |m| m[i]);
            let grad = gradients.map_or(Vec3::ZERO, |g| g[i] * share);
            let y = points[i];
            let d = *f - y;
            let outer = Mat3::from_cols(d * grad.x, d * grad.y, d * grad.z);
            let local = (*jac - Mat3::IDENTITY) * w;
            (*f, *jac) = match (additive, input) {
                // Additive: the layer's share of displacement and of J − I.
                (true, _) => (d * w, local + outer),
                // Sequential after another layer: chained onto dY_(k−1)/dX.
                (false, Some((_, upstream))) => {
                    (y + d * w, (Mat3::IDENTITY + local) * upstream[i] + outer)
                }
                // The first layer of a sequential stack.
                (false, None) => (y + d * w, Mat3::IDENTITY + local + outer),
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
    masks: &Query<&FfdMask>,
    moved: &Query<(), Changed<GlobalTransform>>,
    spaces: &Spaces,
    state: &FfdMeshState,
    meshes: &Assets<Mesh>,
) -> Result<bool, mask::MaskError> {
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
