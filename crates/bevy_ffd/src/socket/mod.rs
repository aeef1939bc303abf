//! `FfdSystems::Attach`: sockets, things that ride a lattice's deformation (a hat on a
//! squashed head, a sword on a bent arm, a light on a bulging wall), or what a mesh
//! shows at one of its vertices ([`FfdVertexSocket`], `vertex.rs`: through its masks and
//! layers).
//!
//! Reads: [`FfdSocket`] (on a child of the lattice), the lattice's shape and
//! `GlobalTransform`, [`FfdSocketScale`].
//! Writes: the socket's `Transform` (in the lattice entity's space, its parent), and the
//! `GlobalTransform`s of the socket and everything below it, so that what it carries is
//! drawn where it went in this frame (transform propagation ran before the lattice was
//! deformed). Only in frames where the lattice's deformation or the socket changed.
//!
//! A socket at rest point X in a lattice with deformation X ↦ X + b·(F(X) − X) (b the
//! lattice's output blend, 1 but for a rational lattice at partial strength) goes to
//! that point, and turns by R, the rotation of the polar decomposition J = R·S of the
//! Jacobian J = I + b·(∂F/∂X − I) there: the rotation nearest to how the deformation
//! turns the space around X, undistorted. With [`FfdSocketScale`] it also scales by
//! (det J)^(1/3), the local change of volume.

use bevy::ecs::query::QueryFilter;
use bevy::prelude::*;

use crate::FfdLatticeState;

mod vertex;
use crate::problem::{FfdProblems, Problem, ProblemKind};
pub use vertex::FfdVertexSocket;
pub(crate) use vertex::follow_vertices;

/// Makes an entity ride a lattice's deformation: put it on a child of the lattice entity
/// `lattice`, with `rest` its place in the undeformed lattice (the lattice entity's local
/// space). Every frame the lattice's deformation changes, the plugin sets the entity's
/// `Transform` to translation F(rest) and rotation R·(its rotation when the socket was
/// added), R the rotation part of the polar decomposition of J(rest) (see
/// [`ffd_core::polar_rotation`]). Its scale stays, unless [`FfdSocketScale`] is there.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ffd::prelude::*;
/// # fn spawn(mut commands: Commands, head: Entity, helmet: Handle<Scene>) {
/// // A helmet on top of the head lattice's box (its local space: [−½, ½]³ by default).
/// let rest = Vec3::new(0.0, 0.5, 0.0);
/// commands.spawn((
///     FfdSocket { lattice: head, rest },
///     Transform::from_translation(rest),
///     ChildOf(head),
///     SceneRoot(helmet),
/// ));
/// # }
/// ```
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Component, Debug, Clone, PartialEq)]
pub struct FfdSocket {
    /// The lattice entity (the socket's parent).
    #[entities]
    pub lattice: Entity,
    /// Where the socket sits in the undeformed lattice, in the lattice entity's space.
    pub rest: Vec3,
}

/// With an [`FfdSocket`]: the socket's scale also follows the lattice, by (det J)^(1/3)
/// at its rest point (a hat grows with a head that is blown up, and keeps its shape).
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component, Default, Debug, Clone, PartialEq)]
pub struct FfdSocketScale;

/// The rotation and scale a socket had when it was added, and (a lattice socket) what it
/// shows.
#[derive(Component)]
pub(crate) struct SocketRest {
    rotation: Quat,
    scale: Vec3,
    /// The lattice version last followed (none: follow in the next frame).
    shown: Option<u64>,
}

/// Records a new socket's rest rotation and scale (`S`: [`FfdSocket`] or
/// [`FfdVertexSocket`]).
pub(crate) fn record_rest<S: Component>(
    event: On<Add, S>,
    transforms: Query<&Transform>,
    mut commands: Commands,
) {
    let t = transforms.get(event.entity).copied().unwrap_or_default();
    commands.entity(event.entity).try_insert(SocketRest {
        rotation: t.rotation,
        scale: t.scale,
        shown: None,
    });
}

/// Moves the sockets whose lattice's deformation (or whose own settings) changed.
pub(crate) fn follow_lattices(
    mut sockets: Query<(
        Entity,
        Ref<FfdSocket>,
        &mut SocketRest,
        &mut Transform,
        &mut GlobalTransform,
        Option<&ChildOf>,
        Option<&Children>,
        Has<FfdSocketScale>,
    )>,
    scale_added: Query<(), Added<FfdSocketScale>>,
    mut scale_removed: RemovedComponents<FfdSocketScale>,
    lattices: Query<&FfdLatticeState>,
    // Everything but sockets: the lattices (read) and what the sockets carry (written).
    mut below: Query<(&Transform, &mut GlobalTransform, Option<&Children>), Without<FfdSocket>>,
    mut problems: ResMut<FfdProblems>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let mut scale_changed: Vec<Entity> = scale_removed.read().collect();
    scale_changed.sort_unstable();
    for (entity, socket, mut rest, mut transform, mut global, parent, children, scales) in
        &mut sockets
    {
        let lattice = socket.lattice;
        let found = lattices
            .get(lattice)
            .ok()
            .zip(below.get(lattice).ok().map(|b| *b.1));
        let Some((state, lattice_global)) =
            found.filter(|_| parent.is_some_and(|p| p.parent() == lattice))
        else {
            problems.raise(entity, Problem::SocketNotOnLattice { lattice });
            continue;
        };
        problems.clear(entity, ProblemKind::SocketNotOnLattice);
        let Some(f) = state.lattice() else {
            continue; // not laid out yet
        };
        let settings_changed = socket.is_changed()
            || scale_added.contains(entity)
            || scale_changed.binary_search(&entity).is_ok();
        if rest.shown == Some(state.version()) && !settings_changed {
            continue;
        }
        rest.shown = Some(state.version());
        if !socket.rest.is_finite() {
            // Wrote NaN into the socket's Transform; waits for the socket to change.
            problems.raise(entity, Problem::SocketRestNotFinite { rest: socket.rest });
            continue;
        }
        problems.clear(entity, ProblemKind::SocketRestNotFinite);
        let next = follow(
            socket.rest,
            f,
            state.output_blend(),
            &rest,
            scales,
            &transform,
        );
        if *transform != next {
            *transform = next;
        }
        // Propagation ran before the lattice deformed: carry the move down now.
        *global = lattice_global.mul_transform(next);
        if let Some(children) = children {
            propagate(*global, children, &mut below);
        }
    }
}

/// Where a socket at `rest` goes in lattice `f` shown at `blend` (see the module's
/// docs); the rotation is kept where J has no rotation part (det J ≤ 0: folded).
fn follow(
    rest: Vec3,
    f: &ffd_core::Lattice,
    blend: f32,
    at_rest: &SocketRest,
    scales: bool,
    now: &Transform,
) -> Transform {
    let (p, j) = f.deform_point_with_jacobian(rest);
    let (p, j) = ffd_core::weighted(rest, p, j, blend, Vec3::ZERO);
    ride(p, j, at_rest.rotation, at_rest.scale, scales, now)
}

/// The transform of something riding a deformation at a point it takes to `p` with
/// Jacobian `j`: there, turned by the rotation of J = R·S (kept where det J ≤ 0), and
/// with `scales` scaled by (det J)^(1/3), from its rotation and scale at rest.
fn ride(p: Vec3, j: Mat3, rotation: Quat, scale: Vec3, scales: bool, now: &Transform) -> Transform {
    let rotation = ffd_core::polar_rotation(j).map_or(now.rotation, |r| r * rotation);
    let scale = if scales {
        let det = j.determinant();
        if det > 0.0 {
            scale * det.cbrt()
        } else {
            now.scale
        }
    } else {
        scale
    };
    Transform {
        translation: p,
        rotation,
        scale,
    }
}

/// `GlobalTransform`s below a moved entity, from their `Transform`s (what Bevy's
/// propagation does, for this subtree).
fn propagate<F: QueryFilter>(
    parent: GlobalTransform,
    children: &[Entity],
    below: &mut Query<(&Transform, &mut GlobalTransform, Option<&Children>), F>,
) {
    for child in children {
        let Ok((transform, mut global, grandchildren)) = below.get_mut(*child) else {
            continue;
        };
        *global = parent.mul_transform(*transform);
        let (now, next) = (*global, grandchildren.map(|c| c.to_vec()));
        if let Some(next) = next {
            propagate(now, &next, below);
        }
    }
}
