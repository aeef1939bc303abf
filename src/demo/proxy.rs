//! The transform gizmo and lattice-local control points.
//!
//! transform-gizmo-bevy edits its target's *local* `Transform` as if it were world space,
//! while control points live in their lattice's space. So the gizmo never targets a
//! point: each selected point gets a root-level proxy entity that the gizmo moves, and
//! [`sync_proxies`] maps the proxy's world position into the lattice's space. The model
//! stays as it is; the tool adapts.

use bevy::prelude::*;
use bevy_ffd::prelude::*;

/// A root-level stand-in for control point `point`, moved by the gizmo.
#[derive(Component, Debug)]
pub struct GizmoProxy {
    /// The control point it stands for.
    pub point: Entity,
    /// Where the proxy was last put by [`sync_proxies`] (world space): a different
    /// position means the gizmo moved it.
    placed: Vec3,
}

impl GizmoProxy {
    /// A proxy for `point`, placed at `world` (its world position).
    pub fn new(point: Entity, world: Vec3) -> (Self, Transform) {
        (
            Self {
                point,
                placed: world,
            },
            Transform::from_translation(world),
        )
    }
}

/// Control points as the proxies see them: their lattice and their lattice-space place.
pub type ProxiedPoints<'w, 's> = Query<
    'w,
    's,
    (&'static ChildOf, &'static mut Transform),
    (With<FfdControlPoint>, Without<GizmoProxy>),
>;

/// Where a control point is in the world: its lattice's transform applied to its
/// lattice-space translation (current this frame, unlike its `GlobalTransform` in
/// `Update`).
pub fn point_world_position(
    point: Entity,
    points: &ProxiedPoints,
    lattices: &Query<&GlobalTransform, With<FfdLattice>>,
) -> Option<Vec3> {
    let (parent, t) = points.get(point).ok()?;
    let lattice = lattices.get(parent.parent()).ok()?;
    Some(lattice.transform_point(t.translation))
}

/// A proxy the gizmo moved moves its point (world → lattice space); otherwise the proxy
/// follows its point (undo, presets, a rotated lattice).
pub fn sync_proxies(
    mut proxies: Query<(&mut GizmoProxy, &mut Transform), Without<FfdControlPoint>>,
    mut points: ProxiedPoints,
    lattices: Query<&GlobalTransform, With<FfdLattice>>,
) {
    for (mut proxy, mut t) in &mut proxies {
        let Ok((parent, _)) = points.get(proxy.point) else {
            continue;
        };
        let Ok(lattice) = lattices.get(parent.parent()) else {
            continue;
        };
        let to_lattice = lattice.affine().inverse();
        if t.translation != proxy.placed {
            // Moved by the gizmo.
            let local = to_lattice.transform_point3(t.translation);
            if let Ok((_, mut pt)) = points.get_mut(proxy.point)
                && local.is_finite()
            {
                pt.translation = local;
            }
            proxy.placed = t.translation;
        } else if let Some(world) = point_world_position(proxy.point, &points, &lattices)
            && world != t.translation
        {
            t.translation = world;
            proxy.placed = world;
        }
    }
}
