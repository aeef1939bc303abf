//! `FfdSystems::Track` (`sync_stacks`) for meshes with layers ([`FfdStack`], maybe after
//! an `FfdTarget`), and the evaluation of such a stack (`eval.rs`), which
//! `FfdSystems::Deform` (`deform/`) runs for them beside the meshes with one lattice.
//!
//! Reads: the mesh's `FfdTarget`, `FfdStack` and `FfdCompose` (on it or its scene root),
//! each layer's `FfdLayer` and `FfdMask`, each lattice's `LatticeShape`, the places of
//! the mesh, its lattices and its masks.
//! Writes: `StackState` on the mesh (a slot per layer, with its placement, its binding
//! and its output), `FfdMeshState::{lattice, shown}` (the first layer's lattice is the
//! mesh's primary lattice, for picking and drags).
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

use bevy::ecs::system::SystemParam;
use bevy::prelude::*;

use crate::mask::MaskState;
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, FfdMeshState, ShapeVersion, Shown};
use crate::schedule::any_changed;
use crate::space::Placement;
use crate::{FfdCompose, FfdLayer, FfdStack, FfdTarget};

mod drag;
mod eval;
mod point;
mod slot;
mod view;
pub(crate) use eval::{Plan, StackInputs};
pub(crate) use point::{reach, shown_at};

/// A mesh deformed by a stack of layers: what each layer last computed.
#[derive(Component)]
pub(crate) struct StackState {
    compose: FfdCompose,
    slots: Vec<Slot>,
    /// Additive: the sum of the slots' outputs (kept, not allocated per frame).
    sum: (Vec<Vec3>, Vec<Mat3>),
    /// One point's influence, for a drag (`drag.rs`).
    scratch: Vec<Vec3>,
}

impl StackState {
    /// The mesh's rest shape moved (skinned after skinning on the CPU): every layer is
    /// bound, masked and evaluated anew.
    pub(crate) fn rest_moved(&mut self) {
        for slot in &mut self.slots {
            if let Some(p) = slot.placement.as_mut() {
                p.unbind();
            }
            slot.mask = None;
            slot.done = None;
            slot.upstream = None;
        }
    }

    /// The lattices of the layers, in order.
    pub(crate) fn lattices(&self) -> impl Iterator<Item = Entity> + '_ {
        self.slots.iter().map(|s| s.lattice)
    }

    /// The lattices of the layers that have layers after them bending their output: all
    /// but the last of a sequential stack, none of an additive one.
    pub(crate) fn inner_lattices(&self) -> impl Iterator<Item = Entity> + '_ {
        let inner = match self.compose {
            FfdCompose::Sequential => self.slots.len().saturating_sub(1),
            FfdCompose::Additive => 0,
        };
        self.slots[..inner].iter().map(|s| s.lattice)
    }

    /// How the layers compose.
    #[cfg_attr(not(feature = "gpu"), allow(dead_code))]
    pub(crate) fn compose(&self) -> FfdCompose {
        self.compose
    }

    /// The layers that are placed, in order: (placement, strength), as of the last
    /// [`StackState::prepare`] or [`StackState::placed`].
    #[cfg_attr(not(feature = "gpu"), allow(dead_code))]
    pub(crate) fn placements(&self) -> impl Iterator<Item = (&Placement, f32)> + '_ {
        self.slots
            .iter()
            .filter_map(|s| Some((s.placement.as_ref()?, s.strength)))
    }

    /// The layers in order, for a backend that evaluates them itself (the GPU path's
    /// picking image after skinning): (the layer entity, `None` for the `FfdTarget`'s;
    /// its placement, as of the last [`StackState::placed`]; its strength; its layer
    /// entity's mask as evaluated on the rest shape).
    #[cfg_attr(not(feature = "gpu"), allow(dead_code))]
    pub(crate) fn layers(
        &self,
    ) -> impl Iterator<Item = (Option<Entity>, Option<&Placement>, f32, Option<&MaskState>)> + '_
    {
        self.slots
            .iter()
            .map(|s| (s.layer, s.placement.as_ref(), s.strength, s.mask.as_ref()))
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
    mask: Option<MaskState>,
    /// The layer's mask as last refused (and why): not evaluated again until it changes.
    mask_failed: Option<(crate::mask::MaskKey, crate::mask::MaskError)>,
    /// The lattice version this slot's output is for (`None`: to compute).
    done: Option<ShapeVersion>,
    /// Sequential: Y_k and dY_k/dX. Additive: w_k·(F_k − X) and its Jacobian term.
    positions: Vec<Vec3>,
    jacobians: Vec<Mat3>,
    /// `positions` were moved by single points' influences since `jacobians` were
    /// summed: re-summed in the first frame the lattice holds still.
    lagging: bool,
    /// What this layer's output shows as attributes (for the last layer of a sequential
    /// stack to write onto, `mesh_io::write_last_layer`), with the rest version it was
    /// made on; dropped whenever the layer is evaluated again.
    upstream: Option<(u32, crate::mesh_io::Upstream)>,
    /// The vertices the binding holds, when a mask leaves most of the mesh alone.
    bound_subset: Option<Vec<u32>>,
}

/// What [`StackState::update`] wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Written {
    /// Positions, normals, tangents and det(J), exactly.
    Exact,
    /// Positions only, by one control point's influence (normals lag).
    Positions,
}

/// A layer's m and ∇m per vertex: its layer entity's mask (`mask`, the slot's), or for
/// the `FfdTarget`'s layer the mesh's own (`own`); none without a mask. (Of the field, not
/// the slot, so the slot's buffers stay writable.)
fn weights_of<'a>(
    mask: &'a Option<MaskState>,
    own: Option<&'a MaskState>,
) -> (Option<&'a [f32]>, Option<&'a [Vec3]>) {
    match (mask, own) {
        (Some(m), _) => (Some(&m.weights), m.gradients.as_deref()),
        (None, Some(m)) => (Some(&m.weights), m.gradients.as_deref()),
        _ => (None, None),
    }
}

/// The share of a layer's deformation each vertex takes, w = strength · blend · m, and
/// ∇w = strength · blend · ∇m: the one place a layer's weight is formed (evaluation,
/// one vertex, drags), handed to `ffd_core::weighting`.
#[derive(Clone, Copy)]
struct Share<'a> {
    /// strength · blend.
    scale: f32,
    weights: Option<&'a [f32]>,
    gradients: Option<&'a [Vec3]>,
}

impl<'a> Share<'a> {
    /// A layer's share: its strength and lattice blend, and its mask (`mask`, the slot's,
    /// or the mesh's own `own` for the `FfdTarget`'s layer, as [`weights_of`]).
    fn of(scale: f32, mask: &'a Option<MaskState>, own: Option<&'a MaskState>) -> Self {
        let (weights, gradients) = weights_of(mask, own);
        Self {
            scale,
            weights,
            gradients,
        }
    }

    /// Whether a mask weighs the vertices (else every vertex takes `scale`).
    fn is_masked(&self) -> bool {
        self.weights.is_some()
    }

    /// (w, ∇w) at vertex `i` (`None`: the mask has no such vertex).
    #[inline]
    fn at(&self, i: usize) -> Option<(f32, Vec3)> {
        let m = match self.weights {
            Some(m) => *m.get(i)?,
            None => 1.0,
        };
        let g = self
            .gradients
            .and_then(|g| g.get(i))
            .copied()
            .unwrap_or(Vec3::ZERO);
        Some((self.scale * m, g * self.scale))
    }
}

/// The layers a mesh whose root is `root` has now: (layer entity, lattice, strength). A
/// NaN strength counts as 0 and is reported on the layer; a negative one is carried
/// (X − |s|·(F − X), as Blender applies a negative modifier strength); one so large that
/// the result overflows is refused when the result is written (`DeformFailed`).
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
            // Above 1 extrapolates and below 0 pushes the other way, as Blender's
            // modifier strength does.
            l.strength
        };
        Some((Some(*e), l.lattice, s))
    });
    first.into_iter().chain(rest).collect()
}

/// What can change a mesh's layers: a stack, layer, target or composition changed, came
/// or went (a mesh bound anew is `Added<FfdMeshState>`, beside).
#[derive(SystemParam)]
pub(crate) struct StackNews<'w, 's> {
    /// (Their change ticks, one query each, folded: `any_changed`.)
    changed: (
        Query<'w, 's, Ref<'static, FfdStack>>,
        Query<'w, 's, Ref<'static, FfdLayer>>,
        Query<'w, 's, Ref<'static, FfdTarget>>,
        Query<'w, 's, Ref<'static, FfdCompose>>,
    ),
    layers_gone: RemovedComponents<'w, 's, FfdLayer>,
    compose_gone: RemovedComponents<'w, 's, FfdCompose>,
    targets_gone: RemovedComponents<'w, 's, FfdTarget>,
}

impl StackNews<'_, '_> {
    fn any(&mut self) -> bool {
        let gone = self.layers_gone.read().count() > 0;
        let gone = self.compose_gone.read().count() > 0 || gone;
        let gone = self.targets_gone.read().count() > 0 || gone;
        let (stacks, layers, targets, compose) = &self.changed;
        gone || any_changed(stacks.iter().map(|c| c.is_changed()))
            || any_changed(layers.iter().map(|c| c.is_changed()))
            || any_changed(targets.iter().map(|c| c.is_changed()))
            || any_changed(compose.iter().map(|c| c.is_changed()))
    }
}

/// Keeps each bound mesh's `StackState` in step with its layers: added when it has more
/// than its `FfdTarget`, removed when that is all it has; the primary lattice follows the
/// first layer.
pub(crate) fn sync_stacks(
    mut commands: Commands,
    mut states: ParamSet<(
        Query<(Entity, &mut FfdMeshState, Option<&mut StackState>)>,
        Query<Ref<FfdMeshState>>,
    )>,
    roots: Query<(Option<&FfdTarget>, Option<&FfdStack>, Option<&FfdCompose>)>,
    layers: Query<&FfdLayer>,
    mut lattices: Query<&mut FfdLatticeState>,
    (any_stack, any_state): (Query<(), With<FfdStack>>, Query<(), With<StackState>>),
    mut news: StackNews,
    mut problems: ResMut<FfdProblems>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    // Without layers anywhere (the common case), or without a change to any of them (a
    // crowd of layered props at rest), no mesh is looked at.
    // (Checked in this order: a world without layers looks at no change tick either.)
    if any_stack.is_empty() && any_state.is_empty() {
        return;
    }
    if !news.any() && !any_changed(states.p1().iter().map(|s| s.is_added())) {
        return;
    }
    for (entity, mut state, stack) in &mut states.p0() {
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
                // (Written only where a strength changed: a write puts the mesh behind.)
                for (k, w) in wanted.iter().enumerate() {
                    if s.slots[k].strength != w.2 {
                        let slot = &mut s.slots[k];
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
                        mask_failed: None,
                        upstream: None,
                        done: None,
                        positions: Vec::new(),
                        jacobians: Vec::new(),
                        lagging: false,
                        bound_subset: None,
                    })
                    .collect();
                commands.entity(entity).try_insert(StackState {
                    compose,
                    slots,
                    sum: Default::default(),
                    scratch: Vec::new(),
                });
            }
        }
    }
}
