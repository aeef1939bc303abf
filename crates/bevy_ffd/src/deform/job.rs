//! The pieces of [`deform_meshes`](super::deform_meshes): what can put a settled mesh
//! behind ([`News`]), and one mesh's write ([`Job`]), run on all cores: one lattice
//! straight into the copy (`Binding::deform`, no per-vertex Jacobians kept), a stack
//! through `StackState::run`.

use std::time::{Duration, Instant};

use bevy::ecs::system::SystemParam;
use bevy::prelude::*;

use crate::mask::MaskState;
use crate::mesh_io::{add_influence, set_volume_ratio_attribute, write_full};
use crate::problem::Problem;
use crate::protocol::{FfdLatticeState, FfdMeshState, RestMesh, ShapeVersion};
use crate::schedule::any_changed;
use crate::stack::{Plan, StackState, Written};
use crate::{FfdLayer, FfdMask, FfdStack, FfdVolumeRatio};

/// A bound mesh's change ticks: whether it moved or its state changed (bound, masked,
/// switched path, copy replaced, layers changed) since the last frame is part of
/// [`News::any`] (a fold over every mesh's).
pub(super) type MeshTicks<'w, 's> = (
    Query<'w, 's, (Ref<'static, FfdMeshState>, Ref<'static, GlobalTransform>)>,
    Query<'w, 's, Ref<'static, StackState>>,
);

/// With [`MeshTicks`], what can put a mesh that shows its lattice exactly behind it: a lattice published a
/// version or moved, a mask or a volume-ratio request came or went, a layer's strength,
/// mask or place changed, a mesh was unbound.
#[derive(SystemParam)]
pub(crate) struct News<'w, 's> {
    /// (Every lattice's change ticks, folded: `any_changed`.)
    lattices: Query<'w, 's, (Ref<'static, FfdLatticeState>, Ref<'static, GlobalTransform>)>,
    masks: Query<'w, 's, (), Added<FfdMask>>,
    /// (A layer entity's strength, mask, or place for a sphere or box mask.)
    layers: (
        Query<'w, 's, Ref<'static, FfdLayer>>,
        Query<'w, 's, Ref<'static, FfdMask>, With<FfdLayer>>,
        Query<'w, 's, Ref<'static, GlobalTransform>, With<FfdLayer>>,
    ),
    masks_gone: RemovedComponents<'w, 's, FfdMask>,
    stacks: Query<'w, 's, (), Changed<FfdStack>>,
    ratios: Query<'w, 's, (), Added<FfdVolumeRatio>>,
    ratios_gone: RemovedComponents<'w, 's, FfdVolumeRatio>,
    /// (Unbound meshes: `FfdStats::meshes_bound` is counted again.)
    unbound: RemovedComponents<'w, 's, FfdMeshState>,
}

impl News<'_, '_> {
    /// Anything since the last frame, `meshes` included (folds over the lattices' and
    /// meshes' change ticks, `any_changed`).
    pub(super) fn any(&mut self, (meshes, stacks): &MeshTicks) -> bool {
        let gone = self.ratios_gone.read().count() > 0;
        let gone = self.unbound.read().count() > 0 || gone;
        let gone = self.masks_gone.read().count() > 0 || gone;
        let (layers, layer_masks, layer_places) = &self.layers;
        gone || any_changed(
            meshes
                .iter()
                .map(|(s, at)| s.is_changed() | at.is_changed()),
        ) || any_changed(stacks.iter().map(|s| s.is_changed()))
            || any_changed(
                self.lattices
                    .iter()
                    .map(|(s, at)| s.is_changed() | at.is_changed()),
            )
            || !self.masks.is_empty()
            || !self.ratios.is_empty()
            || any_changed(layers.iter().map(|l| l.is_changed()))
            || any_changed(layer_masks.iter().map(|m| m.is_changed()))
            || any_changed(layer_places.iter().map(|at| at.is_changed()))
            || !self.stacks.is_empty()
    }
}

/// Below this many vertices in all, a frame's meshes are written on one thread (the
/// pool's start would cost more than it saves).
pub(super) const PARALLEL_VERTICES: usize = 8192;

/// How a mesh is brought up to date.
pub(super) enum Work<'a> {
    /// One lattice: positions, normals, tangents (and det J) summed anew.
    Full,
    /// One lattice: one control point's influence (`index`, mesh-space displacement)
    /// added to the positions.
    Influence(UVec3, Vec3),
    /// A stack: its plan, and whether a dragged point's influence is to be added alone.
    Stack { plan: Plan<'a>, over_budget: bool },
}

/// What a [`Job`] did.
pub(super) enum Outcome {
    Pending,
    /// The influence was added.
    Influence,
    /// A full update: whether det J ≤ 0 somewhere (when written), or why it failed; the
    /// time it took, the vertices bound.
    Full(Result<Option<bool>, Problem>, Duration, usize),
}

/// One mesh to write this frame, with its copy taken out of `Assets<Mesh>`.
pub(super) struct Job<'w> {
    pub(super) entity: Entity,
    pub(super) version: ShapeVersion,
    pub(super) state: Mut<'w, FfdMeshState>,
    pub(super) stack: Option<Mut<'w, StackState>>,
    pub(super) mesh: Mesh,
    pub(super) work: Work<'w>,
    pub(super) outcome: Outcome,
}

impl Job<'_> {
    /// Writes the copy: the influence, or (asked for, or when the influence cannot be
    /// added) a full update.
    pub(super) fn run(&mut self) {
        if let (Work::Stack { plan, over_budget }, Some(stack)) = (&self.work, &mut self.stack) {
            let t0 = Instant::now();
            let state = &*self.state;
            let n = state.rest.positions.len();
            let mesh = &mut self.mesh;
            let written = set_volume_ratio_attribute(mesh, n, state.writes_ratio)
                .and_then(|()| stack.run(plan, state, *over_budget, mesh));
            self.outcome = match written {
                Ok((Written::Positions, _)) => Outcome::Influence,
                Ok((_, folded)) => Outcome::Full(Ok(folded), t0.elapsed(), n),
                Err(problem) => Outcome::Full(Err(problem), t0.elapsed(), n),
            };
            return;
        }
        let state = &mut *self.state;
        let Some(placement) = state.placement.as_mut() else {
            return;
        };
        let blend = placement.blend();
        let bind = bound_positions(&state.mask, &state.rest);
        let Ok((binding, lattice)) = placement.bound(bind) else {
            return; // bound in the first pass
        };
        if let Work::Influence(index, delta) = self.work
            && add_influence(binding, lattice, index, delta, &mut self.mesh).is_ok()
        {
            self.outcome = Outcome::Influence;
            return;
        }
        let t0 = Instant::now();
        let mesh = &mut self.mesh;
        let written =
            set_volume_ratio_attribute(mesh, state.rest.positions.len(), state.writes_ratio)
                .and_then(|()| {
                    write_full(
                        binding,
                        lattice,
                        blend,
                        &state.rest,
                        state.mask.as_mut(),
                        mesh,
                    )
                });
        self.outcome = Outcome::Full(written, t0.elapsed(), binding.len());
    }
}

/// The vertices a mesh binds: a painted mask binds only those it moves.
pub(super) fn bound_positions<'a>(mask: &'a Option<MaskState>, rest: &'a RestMesh) -> &'a [Vec3] {
    match mask {
        Some(MaskState {
            active: Some(_),
            active_positions,
            ..
        }) => active_positions,
        _ => &rest.positions,
    }
}
