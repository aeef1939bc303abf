//! Control points: ordinary child entities of their lattice, with a `Transform`.

use bevy::prelude::*;

/// One control point P_ijk of a lattice. The plugin spawns these as **children of the
/// lattice entity** (`ChildOf`); move them through their `Transform` (any system, an
/// animation clip, a gizmo) to deform.
///
/// **Space:** `Transform::translation` is the point's position in the lattice entity's
/// local space (rotation and scale are ignored). So moving the lattice entity moves the
/// whole deformation with it, and a point's offset from rest does not depend on where
/// the lattice is: poses and clips are reusable on any lattice of the same divisions.
///
/// Each point is named `P[i,j,k]` so that clips can target it with
/// `AnimationTargetId::from_name`. Despawning the lattice despawns its points; a despawned
/// point keeps its last position until an [`FfdReset`](crate::FfdReset) respawns it.
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Eq)]
#[reflect(Component, Debug, Clone, PartialEq)]
#[require(Transform, FfdWeight)]
pub struct FfdControlPoint {
    /// (i, j, k), 0..=l, 0..=m, 0..=n.
    pub index: UVec3,
}

impl FfdControlPoint {
    /// The `Name` the plugin gives the point with index `ijk`: `P[i,j,k]`.
    pub fn name(ijk: UVec3) -> Name {
        Name::new(format!("P[{},{},{}]", ijk.x, ijk.y, ijk.z))
    }
}

/// The NURBS weight of a control point (default 1). A lattice with unequal weights is
/// rational: X = Σ w·B·P / Σ w·B, and a heavier point pulls the volume towards itself
/// (even before any point moves).
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Component, Default, Debug, Clone, PartialEq)]
pub struct FfdWeight(pub f32);

impl Default for FfdWeight {
    fn default() -> Self {
        Self(1.0)
    }
}
