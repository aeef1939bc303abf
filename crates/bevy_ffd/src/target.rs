//! Binding meshes to lattices.

use bevy::prelude::*;

/// Put on an entity with a `Mesh3d` (or on the root of a hierarchy of them, such as a
/// loaded glTF scene) to deform it with the lattice entity it names.
///
/// The entity gets its own deformed copy of the mesh asset (kept editable in the main
/// and the render world, whatever the source's `asset_usage`); the source asset is never
/// modified, so other entities sharing it stay as they were. Removing this component,
/// despawning the lattice, or re-parenting a bound child away from this entity puts the
/// user's handle back.
///
/// The entity is mapped when a scene is loaded, so a saved lattice and its targets
/// round-trip through a `DynamicScene`.
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Eq)]
#[reflect(Component, Debug, Clone, PartialEq)]
#[relationship(relationship_target = FfdTargets)]
pub struct FfdTarget(pub Entity);

/// The entities bound to a lattice (on the lattice entity), kept by Bevy's relationships.
/// Save it in scenes with the [`FfdTarget`]s: scenes write both sides of a relationship.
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
