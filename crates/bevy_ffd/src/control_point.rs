//! Control points: ordinary entities with a `Transform`.

use bevy::prelude::*;

/// One control point P_ijk of a lattice. The plugin spawns these; move them through
/// their `Transform` (any system, an animation, a gizmo) to deform.
///
/// **Space:** control points are root entities and their `Transform` is in world space
/// (translation only is used). They are not parented under the lattice on purpose:
/// transform gizmos edit a target's local `Transform` as if it were world space.
/// Despawning the lattice despawns its control points.
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Component, Debug, Clone)]
#[relationship(relationship_target = FfdControlPoints)]
#[require(Transform, FfdWeight)]
pub struct FfdControlPoint {
    /// The lattice this point belongs to.
    #[relationship]
    pub lattice: Entity,
    /// (i, j, k), 0..=l, 0..=m, 0..=n.
    pub index: UVec3,
}

/// The control points of a lattice (on the lattice entity), kept in sync by Bevy's
/// relationships.
#[derive(Component, Reflect, Debug, Default)]
#[reflect(Component, Debug)]
#[relationship_target(relationship = FfdControlPoint, linked_spawn)]
pub struct FfdControlPoints(Vec<Entity>);

impl FfdControlPoints {
    /// The control-point entities.
    pub fn entities(&self) -> &[Entity] {
        &self.0
    }
}

/// The NURBS weight of a control point (default 1). A lattice with unequal weights is
/// rational: X = Σ w·B·P / Σ w·B, and a heavier point pulls the volume towards itself.
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Component, Default, Debug, Clone)]
pub struct FfdWeight(pub f32);

impl Default for FfdWeight {
    fn default() -> Self {
        Self(1.0)
    }
}
