//! `FfdSystems::Simulate`: secondary motion. A lattice with [`FfdSpring`] deforms its
//! meshes with points that follow the control points through damped springs in world
//! space, so a lattice that moves, lands or is dragged wobbles like jelly and settles.
//!
//! Reads: `LatticeShape::control`, the lattice's `GlobalTransform`, `Time`.
//! Writes: `LatticeShape::effective` and a new version per frame while not at rest.

use std::sync::Arc;

use bevy::math::Affine3A;
use bevy::prelude::*;
use ffd_core::Layout;

use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, LatticeShape, ShapeChange};
use crate::{FfdLattice, FfdSystems};

/// Steps [`FfdSpring`]s in [`FfdSystems::Simulate`]. Needs
/// [`FfdCorePlugin`](crate::FfdCorePlugin).
pub struct FfdSpringPlugin;

impl Plugin for FfdSpringPlugin {
    fn build(&self, app: &mut App) {
        FfdSystems::configure(app);
        app.register_type::<FfdSpring>()
            .add_systems(PostUpdate, simulate_springs.in_set(FfdSystems::Simulate));
    }
}

/// Put on a lattice entity: each control point's effect follows the point through a
/// damped spring (per unit mass: acceleration = stiffness·(target − x) − damping·v).
///
/// Integrated in fixed substeps of 1/240 s (semi-implicit Euler), so the motion is the
/// same at any frame rate; stiffer springs split each substep (up to 64 times, so that
/// stiffness·h² ≤ 1 and damping·h ≤ 1 for the step h used: stable, with at most 16 %
/// overshoot from the integrator). Beyond that (stiffness above 2.4·10⁸/s², damping above
/// 15 360/s) they run with those bounds and say so once
/// ([`Problem::SpringClamped`](crate::Problem::SpringClamped)). NaN, infinite or
/// negative values are refused ([`Problem::BadSpring`](crate::Problem::BadSpring)): the
/// points then follow their control points without springs. At rest (every
/// point within 10⁻⁴ of the lattice size of its target and slower than 10⁻³ sizes/s) the
/// springs snap to their targets and cost nothing until the lattice or a point moves.
#[derive(Component, Reflect, Clone, Debug)]
#[reflect(Component, Default, Debug, Clone)]
pub struct FfdSpring {
    /// Stiffness in 1/s² (higher: faster, tighter).
    pub stiffness: f32,
    /// Damping in 1/s (critical damping is 2·√stiffness).
    pub damping: f32,
    /// The bottom layer of points (j = 0, the lowest t) follows exactly: the lattice
    /// stands on it, so a hop stretches it and a landing squashes it. Without this, all
    /// points lag alike and the shape only trails its lattice.
    pub pinned_bottom: bool,
    #[reflect(ignore)]
    sim: Sim,
}

impl Default for FfdSpring {
    /// Jelly: stiffness 150/s², damping 6/s (a third of critical).
    fn default() -> Self {
        Self::new(150.0, 6.0)
    }
}

impl FfdSpring {
    /// Springs with this stiffness (1/s²) and damping (1/s).
    pub fn new(stiffness: f32, damping: f32) -> Self {
        Self {
            stiffness,
            damping,
            pinned_bottom: false,
            sim: Sim::default(),
        }
    }

    /// The same springs standing on their bottom layer (see [`FfdSpring::pinned_bottom`]).
    pub fn standing(mut self) -> Self {
        self.pinned_bottom = true;
        self
    }

    /// True while the springs are moving.
    pub fn is_moving(&self) -> bool {
        !self.sim.at_rest
    }
}

/// The simulated points, in world space.
#[derive(Clone, Debug, Default)]
struct Sim {
    /// The layout the points were simulated on (a new one starts them afresh).
    layout: Option<Arc<Layout>>,
    x: Vec<Vec3>,
    v: Vec<Vec3>,
    /// Unsimulated time, below one substep.
    carry: f32,
    at_rest: bool,
}

/// One substep, in seconds.
const STEP: f32 = 1.0 / 240.0;
/// At most this many substeps per frame (a quarter second); a longer stall is dropped.
const MAX_STEPS: u32 = 60;

/// How a spring is integrated: `substeps` per [`STEP`], with the stiffness and damping
/// used (the user's, unless `clamped`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Gains {
    k: f32,
    c: f32,
    substeps: u32,
    clamped: bool,
}

/// Most substeps per [`STEP`] for stiff springs (then stiffness and damping are clamped).
const MAX_SUBSTEPS: u32 = 64;

/// How to integrate `stiffness` and `damping`: `Err` for values that are not finite or
/// negative.
///
/// One step of semi-implicit Euler of length h is v' = (1 − c·h)·v − k·h·x, x' = x + h·v':
/// its matrix has determinant 1 − c·h and trace 2 − c·h − k·h², so both eigenvalues lie
/// in the unit disc (Jury) iff c·h < 2 and k·h² + 2·c·h < 4. Near that edge the step is
/// stable but overshoots (undamped, |x| reaches 1/√(1 − k·h²/4) of the start), so steps
/// are split until k·h² ≤ 1 and c·h ≤ 1 (overshoot at most 1.16); beyond
/// [`MAX_SUBSTEPS`], stiffness and damping are clamped to those bounds.
fn gains(stiffness: f32, damping: f32) -> Result<Gains, Problem> {
    let valid = |x: f32| x.is_finite() && x >= 0.0;
    if !(valid(stiffness) && valid(damping)) {
        return Err(Problem::BadSpring { stiffness, damping });
    }
    // Substeps n so that (√k·h/n)² ≤ 1 and c·h/n ≤ 1.
    let need = (stiffness.sqrt() * STEP).max(damping * STEP).ceil();
    let substeps = (need as u32).clamp(1, MAX_SUBSTEPS);
    let h = STEP / substeps as f32;
    let (k, c) = (stiffness.min(1.0 / (h * h)), damping.min(1.0 / h));
    Ok(Gains {
        k,
        c,
        substeps,
        clamped: k != stiffness || c != damping,
    })
}

/// Advances every spring-driven lattice that is not at rest.
fn simulate_springs(
    time: Res<Time>,
    mut problems: ResMut<FfdProblems>,
    mut lattices: Query<(
        Entity,
        &FfdLattice,
        &mut FfdLatticeState,
        &mut FfdSpring,
        Ref<GlobalTransform>,
    )>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    for (entity, settings, mut state, mut spring, transform) in &mut lattices {
        let (Some(shape), Some(strength)) = (state.shape.as_ref(), settings.clamped_strength())
        else {
            continue;
        };
        let gains = gains(spring.stiffness, spring.damping);
        if spring.is_changed() {
            match &gains {
                Err(problem) => problems.raise(entity, problem.clone()),
                Ok(_) => problems.clear(entity, ProblemKind::BadSpring),
            }
            match gains {
                Ok(g) if g.clamped => problems.raise(
                    entity,
                    Problem::SpringClamped {
                        stiffness: g.k,
                        damping: g.c,
                    },
                ),
                _ => problems.clear(entity, ProblemKind::SpringClamped),
            }
        }
        let Ok(Gains { k, c, substeps, .. }) = gains else {
            // Refused: the points follow their control points, as without springs (the
            // spring is written only once, so it is not marked changed every frame).
            if !spring.sim.at_rest {
                spring.sim = Sim::default();
                spring.sim.at_rest = true;
                let eff = LatticeShape::effective(&shape.control, shape.control.points(), strength);
                state
                    .shape
                    .as_mut()
                    .expect("checked above")
                    .publish(eff, ShapeChange::Other);
            }
            continue;
        };
        let to_world: Affine3A = transform.affine();
        let targets: Vec<Vec3> = shape
            .control
            .points()
            .iter()
            .map(|p| to_world.transform_point3(*p))
            .collect();
        let spring = &mut *spring;
        let layout = shape.control.layout();
        let same_layout = spring
            .sim
            .layout
            .as_ref()
            .is_some_and(|l| Arc::ptr_eq(l, layout));
        if !same_layout || spring.sim.x.len() != targets.len() {
            spring.sim = Sim {
                layout: Some(layout.clone()),
                x: targets.clone(),
                v: vec![Vec3::ZERO; targets.len()],
                carry: 0.0,
                at_rest: true,
            };
            continue;
        }
        let woken = transform.is_changed() || state.is_changed();
        if spring.sim.at_rest && !woken {
            continue;
        }
        let sim = &mut spring.sim;
        sim.carry += time.delta_secs();
        let steps = ((sim.carry / STEP) as u32).min(MAX_STEPS);
        sim.carry = (sim.carry - steps as f32 * STEP).clamp(0.0, STEP);
        let pinned: Vec<bool> = (0..targets.len())
            .map(|i| spring.pinned_bottom && shape.control.ijk_of(i).y == 0)
            .collect();
        let h = STEP / substeps as f32;
        for _ in 0..steps * substeps {
            for (i, ((x, v), y)) in sim.x.iter_mut().zip(&mut sim.v).zip(&targets).enumerate() {
                if pinned[i] {
                    (*x, *v) = (*y, Vec3::ZERO);
                    continue;
                }
                *v += (k * (*y - *x) - c * *v) * h;
                *x += *v * h;
            }
        }
        let size = shape.control.frame().size() * to_world.matrix3.determinant().abs().cbrt();
        // Settled: each point's motion is below 1e-4 of the lattice, its offset and its
        // velocity's share of it (|v|/ω, ω = √k; ω taken as at least 10, so that soft
        // springs also come to a stop). A stiff spring's velocity never gets below ω
        // times f32's resolution of the position (k = 2.4e8: |v| ≈ 1e-3 forever),
        // so an absolute bound on |v| kept it from ever settling.
        let fast = k.sqrt().max(10.0);
        let settled = sim
            .x
            .iter()
            .zip(&sim.v)
            .zip(&targets)
            .all(|((x, v), y)| x.distance(*y) < 1e-4 * size && v.length() < 1e-4 * size * fast);
        let finite = sim.x.iter().all(|x| x.is_finite());
        let shape = state.shape.as_mut().expect("checked above");
        if settled || !finite {
            sim.x.clone_from(&targets);
            sim.v.iter_mut().for_each(|v| *v = Vec3::ZERO);
            let was_at_rest = std::mem::replace(&mut sim.at_rest, true);
            let eff = LatticeShape::effective(&shape.control, shape.control.points(), strength);
            if !was_at_rest || shape.effective.lattice.points() != eff.lattice.points() {
                shape.publish(eff, ShapeChange::Other);
            }
            continue;
        }
        sim.at_rest = false;
        let to_lattice = to_world.inverse();
        // Pinned points are exactly their control points (no round trip through the world).
        let local: Vec<Vec3> = sim
            .x
            .iter()
            .zip(shape.control.points())
            .zip(&pinned)
            .map(|((x, p), pin)| {
                if *pin {
                    *p
                } else {
                    to_lattice.transform_point3(*x)
                }
            })
            .collect();
        let eff = LatticeShape::effective(&shape.control, &local, strength);
        shape.publish(eff, ShapeChange::Other);
    }
}
