//! What the plugin remembers between frames, per lattice and per deformed mesh.

use bevy::math::Affine3A;
use bevy::platform::collections::HashSet;
use bevy::prelude::*;
use ffd_core::{Binding, Lattice};

/// The plugin's view of a lattice (added with [`FfdLattice`](crate::FfdLattice)).
/// Read it to get the evaluated [`ffd_core::Lattice`], for example to predict where a
/// vertex goes.
#[derive(Component, Default)]
pub struct FfdLatticeState {
    /// Control points where their entities are (world space), without `strength`.
    pub(crate) raw: Option<Lattice>,
    /// `raw` with `strength` applied: what meshes are deformed with.
    pub(crate) effective: Option<Lattice>,
    /// The settings `raw` was laid out for.
    pub(crate) applied: Option<crate::FfdLattice>,
    /// Bumped when the frame, divisions or bases change (bindings must be rebuilt).
    pub(crate) layout_version: u64,
    /// Bumped whenever the deformation changes.
    pub(crate) version: u64,
    /// Set when bound meshes appear, disappear or change, so a fitted frame refits.
    pub(crate) targets_changed: bool,
    /// When exactly one control point moved to make `version`: (version, its index, its
    /// effective world-space displacement). Lets meshes update incrementally.
    pub(crate) single_move: Option<(u64, UVec3, Vec3)>,
}

impl FfdLatticeState {
    /// The lattice meshes are deformed with (world space, strength applied), once laid out.
    pub fn lattice(&self) -> Option<&Lattice> {
        self.effective.as_ref()
    }

    /// The lattice with control points exactly where their entities are.
    pub fn control_lattice(&self) -> Option<&Lattice> {
        self.raw.as_ref()
    }

    /// Increases whenever the deformation changes.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// Increases whenever the frame, divisions or bases change (the control points were
    /// laid out anew).
    pub fn layout_version(&self) -> u64 {
        self.layout_version
    }
}

/// A mesh entity being deformed: its original asset, its own deformed copy, and the
/// precomputed binding of its rest vertices.
#[derive(Component)]
pub struct FfdMeshState {
    pub(crate) lattice: Entity,
    /// The entity with the [`FfdTarget`](crate::FfdTarget) (this one or an ancestor).
    pub(crate) root: Entity,
    pub(crate) source: Handle<Mesh>,
    pub(crate) copy: Handle<Mesh>,
    pub(crate) rest_positions: Vec<Vec3>,
    pub(crate) rest_normals: Option<Vec<Vec3>>,
    pub(crate) rest_tangents: Option<Vec<Vec4>>,
    /// Bounds of the rest positions, mesh space.
    pub(crate) rest_bounds: (Vec3, Vec3),
    pub(crate) binding: Option<(Binding, Lattice)>,
    pub(crate) bound_layout: u64,
    pub(crate) bound_transform: Affine3A,
    /// Lattice version last written to the mesh copy.
    pub(crate) applied_version: Option<u64>,
    /// The copy was last updated incrementally (positions only, rounding accumulates):
    /// re-sum exactly once the lattice stops changing.
    pub(crate) needs_exact: bool,
}

impl FfdMeshState {
    /// The original mesh asset (restored when the binding ends).
    pub fn source(&self) -> &Handle<Mesh> {
        &self.source
    }

    /// This entity's deformed copy.
    pub fn deformed(&self) -> &Handle<Mesh> {
        &self.copy
    }

    /// The lattice deforming this mesh.
    pub fn lattice(&self) -> Entity {
        self.lattice
    }

    /// Number of vertices deformed.
    pub fn vertex_count(&self) -> usize {
        self.rest_positions.len()
    }
}

/// Why something was skipped; each is logged once per entity until it is resolved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Problem {
    NotALattice,
    BadMesh,
    BadLattice,
    NonFiniteControlPoint,
    MissingControlPoint,
    BadTransform,
}

/// Problems already logged, so that a broken input warns once, not every frame.
#[derive(Resource, Default)]
pub(crate) struct Warnings(HashSet<(Entity, Problem)>);

impl Warnings {
    /// Logs `message` unless this problem was already reported for this entity.
    pub(crate) fn warn(
        &mut self,
        entity: Entity,
        problem: Problem,
        message: impl FnOnce() -> String,
    ) {
        if self.0.insert((entity, problem)) {
            warn!("bevy_ffd: {entity}: {}", message());
        }
    }

    /// The problem is gone; report it again if it comes back.
    pub(crate) fn resolve(&mut self, entity: Entity, problem: Problem) {
        self.0.remove(&(entity, problem));
    }
}

/// Per-frame numbers from the deformation system, also published as diagnostics
/// ([`FfdPlugin::DEFORM_TIME`](crate::FfdPlugin::DEFORM_TIME)).
#[derive(Resource, Reflect, Default, Debug, Clone)]
#[reflect(Resource, Default, Debug)]
pub struct FfdStats {
    /// Wall time of the deformation system in the last frame that deformed anything.
    pub deform_time: std::time::Duration,
    /// Meshes rewritten in that frame.
    pub meshes_deformed: usize,
    /// Vertices rewritten in that frame.
    pub vertices_deformed: usize,
    /// Meshes currently bound, over all lattices.
    pub meshes_bound: usize,
}
