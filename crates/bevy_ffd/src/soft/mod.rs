//! [`FfdSoftSystems`] and [`FfdSystems::Simulate`]: soft lattices. A lattice with
//! [`FfdSoftBody`] is a soft body: its control points are the particles of an
//! [`ffd_core::soft::SoftLattice`] (lattice shape matching, with plasticity), stepped in
//! the lattice's own space at the fixed rate of `FixedPostUpdate`. A hit squashes the side
//! it lands on, the body wobbles back, and past its yield it keeps a dent; the bound meshes
//! follow through the ordinary FFD.
//!
//! The lattice's motion as a whole is its `Transform`'s: the game's, or avian's with
//! `FfdPhysicsPlugin` (feature `physics`). The body holds only the deformation: before
//! each step its particles' rigid motion is taken out, so that the momentum of a hit moves
//! the body once (through the physics engine, or not at all) and squashes it once.
//!
//! Reads: `LatticeShape::control`, [`FfdSoftBody`]'s settings and hits, the lattice's
//! `GlobalTransform` (for hits given in world space), `Time` (fixed).
//! Writes: the bodies' particles (`FfdSoftSystems::Step`), then in `Simulate`
//! `LatticeShape::effective` and a new version in frames after a step moved them.

mod step;

use std::sync::Arc;

use bevy::math::Affine3A;
use bevy::prelude::*;
use ffd_core::Layout;
use ffd_core::soft::{Plasticity, SoftLattice, SoftSettings};

use crate::protocol::{FfdLatticeState, LatticeShape, ShapeChange};
use crate::schedule::FfdSoftSystems;
use crate::{FfdLattice, FfdSystems};

/// Steps [`FfdSoftBody`]s in `FixedPostUpdate` ([`FfdSoftSystems::Step`]) and shows them
/// in [`FfdSystems::Simulate`]. Needs [`FfdCorePlugin`](crate::FfdCorePlugin).
pub struct FfdSoftPlugin;

impl Plugin for FfdSoftPlugin {
    fn build(&self, app: &mut App) {
        FfdSystems::configure(app);
        FfdSoftSystems::configure(app);
        app.add_systems(
            FixedPostUpdate,
            step::step_soft_bodies.in_set(FfdSoftSystems::Step),
        )
        .add_systems(PostUpdate, show_soft_bodies.in_set(FfdSystems::Simulate))
        .add_observer(reset_soft_body)
        .add_observer(unshow_soft_body);
    }
}

/// Put on a lattice entity: its control points become a soft body that squashes where it
/// is hit, wobbles back to its shape and, with [`plasticity`](Self::plasticity), keeps
/// dents.
///
/// Hits come from [`FfdSoftBody::hit`] (a game's bullets, its own physics) and, with
/// `FfdPhysicsPlugin` (feature `physics`), from avian's contacts on the lattice, which
/// is then an avian rigid body. Each fixed step moves every point toward a rigid copy of
/// its rest shape, fitted over each 3×3×3 block of points ([`region`](Self::region) 1):
/// unconditionally stable, so any stiffness works at any frame rate. A body whose points
/// have all moved slower than 2 % of the point spacing per second for half a second
/// sleeps: it costs nothing until it is hit again (or reset, or its settings change).
///
/// Without physics the lattice's `Transform` stays the game's: a hit only deforms.
/// Replaces [`FfdSpring`](crate::FfdSpring) on the same lattice (use one or the other).
/// Refused settings or mass raise
/// [`Problem::BadSoftBody`](crate::Problem::BadSoftBody); the lattice then shows its
/// control points as they are.
///
/// ```
/// use bevy_ffd::FfdSoftBody;
/// use bevy_ffd::ffd_core::soft::Plasticity;
///
/// // A tin can: stiff, little wobble, dents past a tenth of its point spacing.
/// let can = FfdSoftBody::new(0.8, 8.0).with_mass(0.4).with_plasticity(Plasticity {
///     yield_strain: 0.1,
///     creep: 30.0,
///     max: 0.6,
/// });
/// assert!(can.is_asleep());
/// ```
#[derive(Component, Clone, Debug)]
pub struct FfdSoftBody {
    /// In (0, 1]: the fraction of the way back to its shape a point's velocity takes it
    /// per fixed step (1: rigid within a step; 0.05: jelly).
    pub stiffness: f32,
    /// ≥ 0, per second: how fast the wobble dies out (the body's motion as a whole is
    /// never damped).
    pub damping: f32,
    /// ≥ 1: the half-width of the blocks of points that keep their shape, in points
    /// (larger: stiffer to bending, slower; a block holds up to (2w + 1)³ points).
    pub region: u32,
    /// Dents that stay (`None`: perfectly elastic). In units of the rest spacing of the
    /// control points.
    pub plasticity: Option<Plasticity>,
    /// The body's mass in kg, shared equally by its control points (with physics, the
    /// rigid body's `Mass` too).
    pub mass: f32,
    pub(crate) hits: Vec<Hit>,
    pub(crate) sim: Option<Sim>,
    /// With `FfdPhysicsPlugin`, whether avian has the body asleep (it is then not
    /// stepped): avian decides when a body in it sleeps, not the body's own calm.
    pub(crate) physics_asleep: Option<bool>,
    /// The settings and mass last refused (not tried again until they change).
    pub(crate) refused: Option<(SoftSettings, f32)>,
}

/// A hit not yet taken: a world-space point and impulse (momentum).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Hit {
    pub(crate) point: Vec3,
    pub(crate) impulse: Vec3,
}

impl Hit {
    /// The hit in the lattice's space, given the map from world to lattice space: the
    /// point mapped, the impulse by the linear part (a velocity change is a vector).
    pub(crate) fn to_lattice(self, to_lattice: &Affine3A) -> Hit {
        Hit {
            point: to_lattice.transform_point3(self.point),
            impulse: to_lattice.matrix3 * self.impulse,
        }
    }
}

/// The simulation behind a body.
#[derive(Clone, Debug)]
pub(crate) struct Sim {
    pub(crate) body: SoftLattice,
    /// The layout it was made for (another one starts a new body).
    pub(crate) layout: Arc<Layout>,
    /// The mass it was made with.
    pub(crate) mass: f32,
    /// Fixed steps taken, and how many of them were shown.
    pub(crate) steps: u64,
    pub(crate) shown: u64,
    /// Consecutive calm steps (every point slower than [`CALM_SPEED`] spacings/s).
    pub(crate) calm: u32,
    pub(crate) asleep: bool,
}

/// On a soft body that sleeps: the systems that step and show bodies pass it over without
/// looking at it (they filter it out by archetype), so a thousand sleeping bodies cost
/// nothing; a hit, new settings or a moved control point still reach it (they change the
/// body or its lattice, which the filters let through).
#[derive(Component)]
pub(crate) struct Dormant;

/// Below this speed, in rest spacings per second, a point is calm. Calm for
/// [`CALM_STEPS`] steps, a body sleeps (in avian: may sleep).
pub(crate) const CALM_SPEED: f32 = 0.02;
/// Calm steps before a body sleeps (half a second at Bevy's default 64 Hz).
pub(crate) const CALM_STEPS: u32 = 32;

impl Default for FfdSoftBody {
    /// Jelly: stiffness 0.5, damping 2/s, blocks of 3×3×3 points, elastic, 1 kg.
    fn default() -> Self {
        let s = SoftSettings::default();
        Self {
            stiffness: s.stiffness,
            damping: s.damping,
            region: s.region,
            plasticity: None,
            mass: 1.0,
            hits: Vec::new(),
            sim: None,
            physics_asleep: None,
            refused: None,
        }
    }
}

impl FfdSoftBody {
    /// An elastic body of 1 kg with this stiffness (in (0, 1]) and damping (1/s).
    pub fn new(stiffness: f32, damping: f32) -> Self {
        Self {
            stiffness,
            damping,
            ..default()
        }
    }

    /// The same body with this mass (kg).
    pub fn with_mass(mut self, mass: f32) -> Self {
        self.mass = mass;
        self
    }

    /// The same body keeping dents (see [`Plasticity`]).
    pub fn with_plasticity(mut self, plasticity: Plasticity) -> Self {
        self.plasticity = Some(plasticity);
        self
    }

    /// The same body with blocks of this half-width (see [`FfdSoftBody::region`]).
    pub fn with_region(mut self, region: u32) -> Self {
        self.region = region;
        self
    }

    /// Hits the body at a world-space point with an impulse (momentum, kg·m/s, world
    /// space), taken in the next fixed step: each control point gets its share by its
    /// basis weight at that point (the weights that move the surface there), so the side
    /// hit gives most. Wakes the body.
    pub fn hit(&mut self, point: Vec3, impulse: Vec3) {
        self.hits.push(Hit { point, impulse });
    }

    /// True while the body sleeps (and before its first step). With `FfdPhysicsPlugin`,
    /// while avian has it asleep.
    pub fn is_asleep(&self) -> bool {
        self.physics_asleep
            .unwrap_or_else(|| self.sim.as_ref().is_none_or(|s| s.asleep))
    }

    /// The simulation (points in lattice space), once the lattice is laid out: for reading
    /// its particles, momentum or energy.
    pub fn simulation(&self) -> Option<&SoftLattice> {
        self.sim.as_ref().map(|s| &s.body)
    }

    /// The deepest dent: the largest distance any point's rest place has moved (lattice
    /// space; 0 for an elastic body).
    pub fn dent(&self) -> f32 {
        self.simulation().map_or(0.0, |b| {
            b.rest()
                .iter()
                .zip(b.original_rest())
                .map(|(r, o)| r.distance(*o))
                .fold(0.0, f32::max)
        })
    }

    /// The settings as `ffd_core` takes them.
    pub(crate) fn settings(&self) -> SoftSettings {
        SoftSettings {
            stiffness: self.stiffness,
            damping: self.damping,
            region: self.region,
            plasticity: self.plasticity,
        }
    }
}

impl Sim {
    /// Settled: exactly its rest shape (with its dents), still, and shown so. What is
    /// snapped away is below what a calm body moves in a few steps.
    pub(crate) fn settle(&mut self) {
        let rest = self.body.rest().to_vec();
        self.body.positions_mut().copy_from_slice(&rest);
        self.body.velocities_mut().fill(Vec3::ZERO);
        self.steps += 1;
    }

    /// Where the meshes see point i: its control point, moved by the simulation's
    /// displacement of it (xᵢ − x̄ᵢ⁰, x̄⁰ the rest shape the body was made with), so that
    /// a control point moved while the body is simulated still moves the mesh.
    pub(crate) fn shown_points(&self, control: &[Vec3]) -> Vec<Vec3> {
        control
            .iter()
            .zip(self.body.positions())
            .zip(self.body.original_rest())
            .map(|((c, x), o)| *c + (*x - *o))
            .collect()
    }
}

/// Publishes the points of every body that a fixed step moved since it was last shown.
fn show_soft_bodies(
    mut bodies: Query<
        (&FfdLattice, &mut FfdLatticeState, &mut FfdSoftBody),
        Or<(
            Without<Dormant>,
            Changed<FfdSoftBody>,
            Changed<FfdLatticeState>,
        )>,
    >,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    for (lattice, mut state, mut body) in &mut bodies {
        let Some(sim) = body.bypass_change_detection().sim.as_mut() else {
            continue;
        };
        // A frame whose Sync republished the control points is shown again too.
        if sim.shown == sim.steps && !state.is_changed() {
            continue;
        }
        let (Some(shape), Some(strength)) = (state.shape.as_ref(), lattice.clamped_strength())
        else {
            continue;
        };
        if !Layout::same(shape.control.layout(), &sim.layout) {
            continue;
        }
        sim.shown = sim.steps;
        let points = sim.shown_points(shape.control.points());
        let eff = LatticeShape::effective(&shape.control, &points, strength);
        state
            .shape
            .as_mut()
            .expect("checked above")
            .publish(eff, ShapeChange::Other);
    }
}

/// [`FfdReset`](crate::FfdReset) also takes a soft body back to its original rest shape,
/// still: the dents go.
fn reset_soft_body(event: On<crate::FfdReset>, mut bodies: Query<&mut FfdSoftBody>) {
    if let Ok(mut body) = bodies.get_mut(event.event_target())
        && let Some(sim) = body.sim.as_mut()
    {
        sim.body.reset();
        sim.steps += 1;
        sim.calm = 0;
        sim.asleep = false;
    }
}

/// A body replaced or taken off leaves its lattice showing its control points (the next
/// body starts from them, at rest).
fn unshow_soft_body(
    event: On<Replace, FfdSoftBody>,
    mut lattices: Query<(&FfdLattice, &mut FfdLatticeState)>,
) {
    let Ok((lattice, mut state)) = lattices.get_mut(event.entity) else {
        return;
    };
    if let (Some(shape), Some(strength)) = (state.shape.as_mut(), lattice.clamped_strength()) {
        let eff = LatticeShape::effective(&shape.control, shape.control.points(), strength);
        shape.publish(eff, ShapeChange::Other);
    }
}
