//! Problems with user data: each is logged once per entity while it lasts.

use bevy::ecs::entity::Entities;
use bevy::platform::collections::HashSet;
use bevy::prelude::*;

/// Why something was skipped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Problem {
    /// `FfdTarget` names an entity without `FfdLattice`.
    NotALattice,
    /// The mesh cannot be deformed (no Float32x3 positions, extracted data, …).
    BadMesh,
    /// A rest vertex is NaN or infinite.
    NonFiniteVertex,
    /// Normals or tangents in a format the plugin does not deform.
    BadAttribute,
    /// Divisions, bases or frame the core refuses.
    BadLattice,
    /// `strength` is NaN.
    BadStrength,
    /// A control point with a NaN/infinite position or a weight ≤ 0.
    NonFiniteControlPoint,
    /// Control points were despawned.
    MissingControlPoint,
    /// The mesh's place in the lattice cannot be inverted (zero scale, NaN).
    BadTransform,
    /// The deformed copy was removed from `Assets<Mesh>` and the source is gone too.
    CopyLost,
    /// A surface drag could not be solved.
    BadDrag,
    /// Keep volume on a mesh that is not closed.
    OpenMesh,
    /// Keep volume failed (nothing free can change the volume).
    VolumeUnreachable,
    /// A mesh of the lattice folded through itself (det J ≤ 0).
    Folded,
    /// `FfdDeformOn::Gpu` on a mesh without a usable `StandardMaterial`, or skinned or
    /// morphed.
    GpuMaterial,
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
        if !self.0.is_empty() {
            self.0.remove(&(entity, problem));
        }
    }
}

/// Forgets the problems of despawned entities (only while there are any).
pub(crate) fn forget_despawned(mut warnings: ResMut<Warnings>, entities: &Entities) {
    if warnings.0.is_empty() {
        return;
    }
    if warnings.0.iter().any(|(e, _)| !entities.contains(*e)) {
        warnings.0.retain(|(e, _)| entities.contains(*e));
    }
}
