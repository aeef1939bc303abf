//! [`FfdPhysicsPlugin`] (feature `physics`): soft lattices in avian3d. A lattice with
//! [`FfdSoftBody`] becomes an avian rigid body (`RigidBody::Dynamic`, `Mass` from the
//! body) whose collider is the convex hull of its control points as the body shows them:
//! avian moves, turns and bounces it as a whole; the body takes avian's contact impulses
//! as hits, so a landing squashes the side it lands on.
//!
//! Why the hull of the control points: Bernstein and B-spline bases are non-negative and
//! sum to 1, so a deformed mesh always lies inside the convex hull of its deformed
//! control points; the hull holds the mesh, and it is a handful of points however large
//! the mesh. Why at rest (with its dents, not its wobble): the wobble is the body's
//! answer to its contacts; a collider that wobbled too would meet the floor again with
//! the energy of the first landing (measured: a 9 J landing grew to 39 J of wobble within
//! a second). The wobble is kept out of the floor by `KeepOut` instead.
//!
//! Each fixed step, after avian's ([`FfdSoftSystems`]):
//! - `Hits` reads: avian's touching contacts on the lattice's collider and their impulses,
//!   the colliders touched, `Position`, `Rotation`, `LinearVelocity` and `AngularVelocity`
//!   (what friction did to it in the step), `ComputedCenterOfMass`, `Sleeping`; writes:
//!   the velocities of the points within [`CONTACT_SKIN`] spacings of what the body
//!   touches (they take the body's change of velocity, along the contact and across it:
//!   see `meet_contacts`), whether avian has the body asleep, its `SleepTimer` (held at 0
//!   while the body wobbles, so avian does not put a wobbling body to sleep), `Mass` (kept
//!   equal to [`FfdSoftBody::mass`]).
//! - `KeepOut` reads: the colliders touched; writes: the body's points that sank into
//!   one, moved out onto its surface, with the velocity into it taken away.
//! - `Collider` reads: the body's rest shape (its dents); writes: the lattice's
//!   `Collider`, made again once a point of it moved by more than [`HULL_TOLERANCE`]
//!   spacings since it was made, at most every [`HULL_EVERY`] steps (never while asleep).
//!   A collider the lattice had before it was made soft is the game's and is left alone.

use avian3d::dynamics::solver::islands::WakeBody;
use avian3d::prelude::*;
use bevy::math::Affine3A;
use bevy::prelude::*;

use crate::protocol::FfdLatticeState;
use crate::schedule::FfdSoftSystems;
use crate::soft::{CALM_STEPS, FfdSoftBody, Sim};

/// Soft lattices as avian3d rigid bodies (see the module docs). Add it beside
/// [`FfdPlugin`](crate::FfdPlugin) (or [`FfdPlugins`](crate::FfdPlugins)) and avian's
/// `PhysicsPlugins` (it is in neither group: a game with the feature but without avian
/// keeps soft bodies that only its own hits deform); without avian's plugins it logs an
/// error and does nothing.
///
/// ```no_run
/// use bevy::prelude::*;
/// use bevy_ffd::avian3d::prelude::*;
/// use bevy_ffd::prelude::*;
/// use bevy_ffd::{FfdPhysicsPlugin, FfdSoftBody};
///
/// App::new()
///     .add_plugins((DefaultPlugins, PhysicsPlugins::default(), FfdPlugin::default()))
///     .add_plugins(FfdPhysicsPlugin)
///     .add_systems(Startup, |mut commands: Commands| {
///         // Dropped from 3 m: it lands, squashes, wobbles and sleeps.
///         commands.spawn((
///             FfdLattice::new(UVec3::splat(3)),
///             FfdSoftBody::default(),
///             Transform::from_xyz(0.0, 3.0, 0.0),
///         ));
///         commands.spawn((RigidBody::Static, Collider::half_space(Vec3::Y)));
///     })
///     .run();
/// ```
pub struct FfdPhysicsPlugin;

/// Make a new collider once the body's points moved by this many rest spacings since the
/// last one was made.
pub const HULL_TOLERANCE: f32 = 0.05;
/// At most one new collider per this many fixed steps per body.
pub const HULL_EVERY: u32 = 4;
/// A point closer than this many rest spacings to what its body touches meets the contact
/// (fully at 0, fading to nothing at this distance).
pub const CONTACT_SKIN: f32 = 0.25;

impl Plugin for FfdPhysicsPlugin {
    fn build(&self, app: &mut App) {
        crate::FfdSystems::configure(app);
        FfdSoftSystems::configure(app);
        app.add_observer(make_rigid_body)
            .add_observer(fall_asleep)
            .add_observer(wake_up);
    }

    fn finish(&self, app: &mut App) {
        // avian's plugins may be added after this one: look for them once all are built.
        if !app.world().contains_resource::<ContactGraph>() {
            error!(
                "bevy_ffd: FfdPhysicsPlugin needs avian3d's PhysicsPlugins; soft bodies stay unphysical"
            );
            return;
        }
        app.configure_sets(
            FixedPostUpdate,
            FfdSoftSystems::Hits.after(PhysicsSystems::Last),
        )
        .add_systems(
            FixedPostUpdate,
            (
                (wake_hit_bodies, meet_contacts).in_set(FfdSoftSystems::Hits),
                keep_points_out.in_set(FfdSoftSystems::KeepOut),
                follow_shapes.in_set(FfdSoftSystems::Collider),
            ),
        );
    }
}

/// What the plugin keeps for a soft lattice in avian.
#[derive(Component, Default)]
pub(crate) struct FfdSoftPhysics {
    /// The collider is the plugin's (the lattice had none when it was made soft).
    manages_collider: bool,
    /// `RigidBody::Dynamic` comes with the first collider.
    add_rigid_body: bool,
    /// The colliders touching it in the last step.
    touching: Vec<Entity>,
    /// The points (lattice space) its collider was last made from, and steps since.
    hull: Vec<Vec3>,
    age: u32,
    /// The rigid body's linear and angular velocity after the last step it met its
    /// contacts in.
    velocity: Option<Vec3>,
    spin: Option<Vec3>,
}

/// A lattice made soft becomes a dynamic rigid body with the body's mass (what the game
/// gave it already stays); the body then sleeps when avian says. Without a collider of the
/// game's, the rigid body comes with the plugin's first collider (avian warns of a dynamic
/// body without one).
fn make_rigid_body(
    event: On<Insert, FfdSoftBody>,
    mut bodies: Query<(
        &mut FfdSoftBody,
        Has<RigidBody>,
        Has<Collider>,
        Has<Mass>,
        Has<Sleeping>,
        Has<FfdSoftPhysics>,
    )>,
    mut commands: Commands,
) {
    let Ok((mut body, rigid, collider, mass, sleeping, known)) = bodies.get_mut(event.entity)
    else {
        return;
    };
    body.physics_asleep = Some(sleeping);
    let mut entity = commands.entity(event.entity);
    if !rigid && collider {
        entity.insert(RigidBody::Dynamic);
    }
    if !mass && body.mass.is_finite() && body.mass > 0.0 {
        entity.insert(Mass(body.mass));
    }
    if !known {
        entity.insert(FfdSoftPhysics {
            manages_collider: !collider,
            add_rigid_body: !rigid && !collider,
            ..default()
        });
    }
}

/// avian put a soft body to sleep: it settles into its rest shape (calm, or avian would
/// have been kept from it) and is not stepped.
fn fall_asleep(
    event: On<Add, Sleeping>,
    mut bodies: Query<(&mut FfdSoftBody, &mut FfdSoftPhysics)>,
) {
    if let Ok((mut body, mut physics)) = bodies.get_mut(event.entity) {
        body.physics_asleep = Some(true);
        if let Some(sim) = body.sim.as_mut() {
            sim.settle();
        }
        physics.touching.clear();
    }
}

/// avian woke a soft body: it is stepped again.
fn wake_up(event: On<Remove, Sleeping>, mut bodies: Query<&mut FfdSoftBody>) {
    if let Ok(mut body) = bodies.get_mut(event.entity) {
        body.physics_asleep = Some(false);
    }
}

/// A game's hit on a body avian has asleep wakes it (the hit waits until then).
fn wake_hit_bodies(
    bodies: Query<(Entity, &FfdSoftBody), (With<Sleeping>, Changed<FfdSoftBody>)>,
    mut commands: Commands,
) {
    for (entity, body) in &bodies {
        if !body.hits.is_empty() {
            commands.queue(WakeBody(entity));
        }
    }
}

/// The lattice's frame as avian has it now (its `Transform`'s scale, avian's pose).
fn frame(position: &Position, rotation: &Rotation, transform: &Transform) -> Affine3A {
    Affine3A::from_scale_rotation_translation(transform.scale, rotation.0, position.0)
}

/// Each awake body meets its contacts: the points that touch what it touches take the
/// change of velocity avian's contact impulses gave the body as a whole (less what only
/// held it up against gravity), and what friction took of its slide and of its spin about
/// the contact's normal; the others keep moving (in the body's frame: against it), so the
/// body squashes against what stopped it, a sliding body's top runs ahead of its bottom,
/// and a spinning one's top turns ahead of its bottom.
///
/// Why not each impulse at its contact point by the basis weights, as
/// [`FfdSoftBody::hit`] shares a game's hits: avian's impulse is the one that stops the
/// whole mass M, and its contact points are the corners of the touching face; met by one
/// corner point of mass M/N it would throw that point at N times the landing speed, and
/// leave the face's other points untouched.
fn meet_contacts(
    collisions: Collisions,
    mut bodies: Query<
        (
            Entity,
            &mut FfdSoftBody,
            &mut FfdSoftPhysics,
            &FfdLatticeState,
            (&Position, &Rotation, &Transform, Option<&LinearVelocity>),
            (Option<&AngularVelocity>, Option<&ComputedCenterOfMass>),
            Option<&mut SleepTimer>,
            Option<&mut Mass>,
            Option<&GravityScale>,
        ),
        Without<Sleeping>,
    >,
    colliders: Query<(&Collider, &Position, &Rotation)>,
    gravity: Res<Gravity>,
    time: Res<Time>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let h = time.delta_secs();
    for (entity, mut body, mut physics, state, pose, (spin, centre), timer, mass, scale) in
        &mut bodies
    {
        if let Some(mut mass) = mass
            && mass.0 != body.mass
            && body.mass.is_finite()
            && body.mass > 0.0
        {
            mass.0 = body.mass;
        }
        // avian would put a body to sleep that rests as a whole but still wobbles.
        if let Some(mut timer) = timer
            && wobbling(&body)
        {
            timer.0 = 0.0;
        }
        let physics = &mut *physics;
        physics.touching.clear();
        let velocity = pose.3.map(|v| v.0);
        let before = std::mem::replace(&mut physics.velocity, velocity);
        let spin = spin.map(|w| w.0);
        let spun = std::mem::replace(&mut physics.spin, spin);
        let (mut impulse, mut closing) = (Vec3::ZERO, 0.0f32);
        for pair in collisions.collisions_with(entity) {
            // The impulse on the first collider is along −normal, on the second along it.
            let (other, sign) = if pair.collider1 == entity {
                (pair.collider2, -1.0)
            } else {
                (pair.collider1, 1.0)
            };
            physics.touching.push(other);
            for manifold in &pair.manifolds {
                for point in &manifold.points {
                    impulse += manifold.normal * (sign * point.normal_impulse);
                    // Negative while they close in.
                    closing = closing.max(-point.normal_speed);
                }
            }
        }
        let (Some(control), Some(sim)) = (
            state.shape.as_ref().map(|s| s.control.points()),
            body.sim.as_mut(),
        ) else {
            continue;
        };
        // The impact: what the contacts changed of the body's velocity beyond holding it
        // up against gravity, and never more than the speed at which it closed in (a body
        // resting on the floor closes in at nearly 0, whatever the solver's impulse holding
        // it up: measured, two steps of gravity, 0.31 m/s at 64 Hz).
        let along = impulse.normalize_or_zero();
        let g = gravity.0 * scale.map_or(1.0, |s| s.0);
        let impact = (impulse.length() / sim.mass + g.dot(along) * h).min(closing);
        let impact = if impact > 0.0 && impact.is_finite() {
            impact
        } else {
            0.0
        };
        let slide = friction(before, velocity, along, g * h);
        let twist = friction_twist(spun, spin, along);
        if impact == 0.0 && slide == Vec3::ZERO && twist == Vec3::ZERO {
            continue;
        }
        let to_world = frame(pose.0, pose.1, pose.2);
        let to_lattice = to_world.inverse();
        let change = to_lattice.matrix3 * (along * impact + slide);
        // The twist turns about the body's centre of mass (avian's: its offset from
        // `Position`, turned by `Rotation`), in the world.
        let pivot = pose.0.0 + pose.1.0 * centre.map_or(Vec3::ZERO, |c| c.0);
        let scale = to_world.matrix3.determinant().abs().cbrt();
        let skin = CONTACT_SKIN * sim.body.spacing() * scale;
        let shown = sim.shown_points(control);
        for (i, local) in shown.iter().enumerate() {
            let world = to_world.transform_point3(*local);
            let gap = physics
                .touching
                .iter()
                .filter_map(|e| colliders.get(*e).ok())
                .map(|(c, p, r)| match c.project_point(*p, *r, world, true) {
                    (_, true) => 0.0,
                    (surface, false) => surface.distance(world),
                })
                .fold(f32::INFINITY, f32::min);
            if gap < skin {
                let turn = to_lattice.matrix3 * twist.cross(world - pivot);
                sim.body.velocities_mut()[i] += (change + turn) * (1.0 - gap / skin);
                sim.asleep = false;
            }
        }
    }
}

/// What friction did to a body sliding on what it touches, from its linear velocity before
/// and after the step (`gravity_step`: g·h): the change of velocity along the surface
/// (across `normal`), gravity's share taken out, and never more than the slide it had
/// (friction slows a slide; it never reverses one, and a game's throw of a resting body
/// is no friction). Zero without both velocities or a normal.
///
/// Why from the velocities and not from avian's friction impulses: avian gives those in a
/// tangent basis of its own solver's; the change of velocity is what they did in all, in
/// world space, whatever the basis.
fn friction(before: Option<Vec3>, after: Option<Vec3>, normal: Vec3, gravity_step: Vec3) -> Vec3 {
    let (Some(before), Some(after)) = (before, after) else {
        return Vec3::ZERO;
    };
    if normal == Vec3::ZERO {
        return Vec3::ZERO;
    }
    let across = |v: Vec3| v - normal * v.dot(normal);
    let change = across(after - before - gravity_step);
    let slide = across(before);
    // Only what opposes the slide.
    let opposing = change
        .dot(-slide.normalize_or_zero())
        .clamp(0.0, slide.length());
    let result = -slide.normalize_or_zero() * opposing;
    if result.is_finite() {
        result
    } else {
        Vec3::ZERO
    }
}

/// What friction did to a body spinning on what it touches, about the contact `normal`,
/// from its angular velocity before and after the step: the change of its spin about the
/// normal, only where it slows that spin and never more than the spin (turns about other
/// axes, a landing's tipping, are avian's alone). Zero without both or a normal.
fn friction_twist(before: Option<Vec3>, after: Option<Vec3>, normal: Vec3) -> Vec3 {
    let (Some(before), Some(after)) = (before, after) else {
        return Vec3::ZERO;
    };
    let spin = before.dot(normal);
    if normal == Vec3::ZERO || spin == 0.0 {
        return Vec3::ZERO;
    }
    let slowed = (-(after - before).dot(normal) * spin.signum()).clamp(0.0, spin.abs());
    let result = normal * (-spin.signum() * slowed);
    if result.is_finite() {
        result
    } else {
        Vec3::ZERO
    }
}

/// Points that sank into a collider the body touches go back out onto its surface.
fn keep_points_out(
    mut bodies: Query<
        (
            &mut FfdSoftBody,
            &FfdSoftPhysics,
            &FfdLatticeState,
            (&Position, &Rotation, &Transform),
        ),
        Without<Sleeping>,
    >,
    colliders: Query<(&Collider, &Position, &Rotation)>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    for (mut body, physics, state, pose) in &mut bodies {
        if physics.touching.is_empty() || body.is_asleep() {
            continue;
        }
        let Some(control) = state.shape.as_ref().map(|s| s.control.points()) else {
            continue;
        };
        let Some(sim) = body.sim.as_mut() else {
            continue;
        };
        let to_world = frame(pose.0, pose.1, pose.2);
        let to_lattice = to_world.inverse();
        let shown = sim.shown_points(control);
        for (i, local) in shown.iter().enumerate() {
            let world = to_world.transform_point3(*local);
            let mut out = world;
            // Not solid: a solid projection of a point inside is the point itself.
            for (collider, position, rotation) in physics
                .touching
                .iter()
                .filter_map(|e| colliders.get(*e).ok())
            {
                let (projected, inside) = collider.project_point(*position, *rotation, out, false);
                if inside {
                    out = projected;
                }
            }
            if out == world {
                continue;
            }
            let push = to_lattice.transform_point3(out) - *local;
            sim.body.positions_mut()[i] += push;
            let n = push.normalize_or_zero();
            let v = &mut sim.body.velocities_mut()[i];
            *v -= n * v.dot(n).min(0.0);
        }
    }
}

/// The plugin's colliders follow their bodies' rest shapes (the dents).
fn follow_shapes(
    mut bodies: Query<
        (
            Entity,
            &FfdSoftBody,
            &mut FfdSoftPhysics,
            &FfdLatticeState,
            Option<&mut Collider>,
        ),
        Without<Sleeping>,
    >,
    mut commands: Commands,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    for (entity, body, mut physics, state, collider) in &mut bodies {
        if !physics.manages_collider || (collider.is_some() && body.is_asleep()) {
            continue;
        }
        let Some(control) = state.shape.as_ref().map(|s| &s.control) else {
            continue;
        };
        let points = match body.sim.as_ref() {
            Some(sim) => rest_points(sim, control.points()),
            None => control.points().to_vec(),
        };
        let physics = &mut *physics;
        physics.age = physics.age.saturating_add(1);
        let spacing = body.simulation().map_or(0.0, |b| b.spacing());
        let moved = physics.hull.len() != points.len()
            || collider.is_none()
            || points
                .iter()
                .zip(&physics.hull)
                .any(|(p, q)| p.distance(*q) > HULL_TOLERANCE * spacing);
        let due = collider.is_none() || physics.age >= HULL_EVERY;
        if !(moved && due) {
            continue;
        }
        let Some(hull) = Collider::convex_hull(points.clone()) else {
            continue;
        };
        match collider {
            Some(mut c) => *c = hull,
            None => {
                commands.entity(entity).insert(hull);
            }
        }
        if std::mem::take(&mut physics.add_rigid_body) {
            commands.entity(entity).insert(RigidBody::Dynamic);
        }
        (physics.hull, physics.age) = (points, 0);
    }
}

/// True until the body's points have been calm for [`CALM_STEPS`] steps.
fn wobbling(body: &FfdSoftBody) -> bool {
    body.sim.as_ref().is_some_and(|s| s.calm < CALM_STEPS)
}

/// The body's rest shape as meshes would see it at rest: the control points, moved by the
/// dents (x̄ᵢ − x̄ᵢ⁰). Its elastic wobble left out.
fn rest_points(sim: &Sim, control: &[Vec3]) -> Vec<Vec3> {
    control
        .iter()
        .zip(sim.body.rest())
        .zip(sim.body.original_rest())
        .map(|((c, r), o)| *c + (*r - *o))
        .collect()
}
