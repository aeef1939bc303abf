//! Binding meshes to lattices.

use bevy::prelude::*;

/// Put on an entity with a `Mesh3d` (or on the root of a hierarchy of them, such as a
/// loaded glTF scene) to deform it with the lattice entity it names.
///
/// The entity gets its own deformed copy of the mesh asset; the source asset is never
/// modified, so other entities sharing it stay as they were. Removing this component,
/// or despawning the lattice, puts the original handle back.
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Eq)]
#[reflect(Component, Debug, Clone)]
#[relationship(relationship_target = FfdTargets)]
pub struct FfdTarget(pub Entity);

/// The entities bound to a lattice (on the lattice entity).
#[derive(Component, Reflect, Debug, Default)]
#[reflect(Component, Debug)]
#[relationship_target(relationship = FfdTarget)]
pub struct FfdTargets(Vec<Entity>);

impl FfdTargets {
    /// The bound entities.
    pub fn entities(&self) -> &[Entity] {
        &self.0
    }
}
