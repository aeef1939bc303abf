//! Control points: ordinary child entities of their lattice, with a `Transform`.

use bevy::prelude::*;

use crate::FfdPinned;
use crate::protocol::FfdLatticeState;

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
///
/// **Immutable:** set a weight by inserting a new one,
/// `commands.entity(point).insert(FfdWeight(2.0))` (a scene, a pose and Bevy's
/// inspectors do the same). Bevy 0.18 tells nobody when a mutable component is written
/// in place, so finding a changed weight would mean looking at every point's change tick
/// every frame; an inserted one is reported by an observer, so an idle frame looks at no
/// point at all.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ffd::FfdWeight;
/// fn heavier(mut commands: Commands, point: Entity) {
///     commands.entity(point).insert(FfdWeight(2.0));
/// }
/// ```
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq)]
#[component(immutable)]
#[reflect(Component, Default, Debug, Clone, PartialEq)]
pub struct FfdWeight(pub f32);

impl Default for FfdWeight {
    fn default() -> Self {
        Self(1.0)
    }
}

/// The control points' index, `Transform` and pin, for systems that read and write
/// them (surface drags, volume keeping).
pub(crate) type PointQuery<'w, 's> = Query<
    'w,
    's,
    (
        &'static FfdControlPoint,
        &'static mut Transform,
        Has<FfdPinned>,
    ),
>;

/// The lattice with its control points where their entities are now (this frame's moves
/// included, before `Sync` reads them), and the indices of the [`FfdPinned`] ones.
pub(crate) fn current_control(
    state: &FfdLatticeState,
    children: Option<&Children>,
    points: &PointQuery,
) -> Option<(ffd_core::Lattice, Vec<UVec3>)> {
    let mut lattice = state.control_lattice()?.clone();
    let mut pinned = Vec::new();
    for &c in children.into_iter().flatten() {
        let Ok((point, t, is_pinned)) = points.get(c) else {
            continue;
        };
        let Some(i) = lattice.index_of(point.index) else {
            continue;
        };
        if t.translation.is_finite() {
            lattice.points_mut()[i] = t.translation;
        }
        if is_pinned {
            pinned.push(point.index);
        }
    }
    Some((lattice, pinned))
}

/// Writes a solved lattice into the control points whose position changed.
pub(crate) fn write_points(
    solved: &ffd_core::Lattice,
    children: Option<&Children>,
    points: &mut PointQuery,
) {
    for &c in children.into_iter().flatten() {
        if let Ok((point, mut t, _)) = points.get_mut(c)
            && let Some(i) = solved.index_of(point.index)
            && t.translation != solved.points()[i]
        {
            t.translation = solved.points()[i];
        }
    }
}

/// Spawns the points `indices` of `lattice` at their positions in `shape` (rest, or as
/// laid out), as children of `lattice` — when the command is applied, and only if the
/// lattice is still a lattice then: a user system may despawn it in the same frame, and
/// points spawned under a despawned parent would be orphans forever.
pub(crate) fn spawn_points(
    commands: &mut Commands,
    lattice: Entity,
    shape: &ffd_core::Lattice,
    indices: impl IntoIterator<Item = usize>,
) {
    let points: Vec<(UVec3, Vec3, f32)> = indices
        .into_iter()
        .map(|i| {
            let w = shape.weights().map_or(1.0, |w| w[i]);
            (shape.ijk_of(i), shape.points()[i], w)
        })
        .collect();
    if points.is_empty() {
        return;
    }
    commands.queue(move |world: &mut World| {
        if world.get::<crate::FfdLattice>(lattice).is_none() {
            return;
        }
        for (index, position, weight) in points {
            world.spawn((
                FfdControlPoint::name(index),
                FfdControlPoint { index },
                Transform::from_translation(position),
                FfdWeight(weight),
                ChildOf(lattice),
            ));
        }
    });
}
