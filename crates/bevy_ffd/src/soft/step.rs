//! [`FfdSoftSystems::Step`](crate::FfdSoftSystems::Step): one fixed step of every awake
//! soft body.
//!
//! Reads: the lattice's `LatticeShape::control` (the rest shape a body is made with, and
//! the basis weights a hit is shared by) and `GlobalTransform` (hits in world space), the
//! body's settings, mass and hits, `Time` (the fixed step).
//! Writes: the body's simulation (made, made again for a new layout or mass, stepped, put
//! to sleep), [`Dormant`] on sleeping bodies, [`Problem::BadSoftBody`] raised and cleared.

use bevy::prelude::*;
use bevy::utils::Parallel;
use ffd_core::soft::{SoftError, SoftLattice};
use ffd_core::{Lattice, Layout};

use super::{CALM_SPEED, CALM_STEPS, Dormant, FfdSoftBody, Sim};
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::FfdLatticeState;

/// Advances every soft body that is awake (or was hit) by one fixed step, the bodies side
/// by side on all cores (each is its own).
pub(crate) fn step_soft_bodies(
    time: Res<Time>,
    mut problems: ResMut<FfdProblems>,
    mut bodies: Query<
        (
            Entity,
            &FfdLatticeState,
            &mut FfdSoftBody,
            &GlobalTransform,
            Has<Dormant>,
        ),
        Or<(Without<Dormant>, Changed<FfdSoftBody>)>,
    >,
    mut news: Local<Parallel<Vec<(Entity, News)>>>,
    mut commands: Commands,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let h = time.delta_secs();
    if !(h > 0.0 && h.is_finite()) {
        return;
    }
    bodies.par_iter_mut().for_each_init(
        || (Vec::new(), Vec::new()),
        |(influence, weights), (entity, state, mut body, transform, dormant)| {
            let Some(control) = state.shape.as_ref().map(|s| &s.control) else {
                return;
            };
            let tell = |news: &Parallel<Vec<_>>, asleep: bool| {
                if asleep != dormant {
                    news.scope(|n| n.push((entity, News::Asleep(asleep))));
                }
            };
            // Asleep with nothing new: the common case, read without marking the body
            // changed.
            let quiet = |b: &FfdSoftBody| {
                b.hits.is_empty()
                    && b.sim
                        .as_ref()
                        .is_some_and(|s| b.is_asleep() && up_to_date(s, b, control))
            };
            if quiet(&body) || body.refused == Some((body.settings(), body.mass)) {
                tell(&news, body.is_asleep());
                return;
            }
            let body = &mut *body;
            let made = prepare(body, control);
            if let Err(e) = made {
                news.scope(|n| n.push((entity, News::Refused(e))));
                body.refused = Some((body.settings(), body.mass));
                body.hits.clear();
                // Shown as its control points until fixed.
                if let Some(sim) = body.sim.as_mut() {
                    sim.body.reset();
                    sim.steps += 1;
                    sim.asleep = true;
                }
                return;
            }
            // Cleared when the refused settings were fixed, or the body replaced by a good
            // one.
            if body.refused.take().is_some() || made == Ok(true) {
                news.scope(|n| n.push((entity, News::Fixed)));
            }
            let FfdSoftBody {
                hits,
                sim,
                physics_asleep,
                ..
            } = body;
            let held = *physics_asleep == Some(true);
            let sim = sim.as_mut().expect("made by prepare");
            let to_lattice = transform.affine().inverse();
            // Held asleep by avian, the hits wait (the physics plugin wakes the body).
            let taken = if held { 0 } else { hits.len() };
            for hit in hits.drain(..taken) {
                let hit = hit.to_lattice(&to_lattice);
                if !(hit.point.is_finite() && hit.impulse.is_finite()) {
                    continue;
                }
                share(control, hit.point, influence, weights);
                sim.body.apply_impulse(weights, hit.impulse);
                // Awake; calm again once the hit's motion died down.
                sim.asleep = false;
            }
            if !(held || (sim.asleep && physics_asleep.is_none())) {
                step(sim, h, physics_asleep.is_none());
            }
            tell(&news, held || (sim.asleep && physics_asleep.is_none()));
        },
    );
    // In entity order, whichever thread found them.
    let mut found: Vec<_> = news.drain().collect();
    found.sort_by_key(|(e, _)| *e);
    for (entity, news) in found {
        match news {
            News::Refused(e) => problems.raise(entity, Problem::BadSoftBody(e)),
            News::Fixed => problems.clear(entity, ProblemKind::BadSoftBody),
            News::Asleep(true) => {
                commands.entity(entity).try_insert(Dormant);
            }
            News::Asleep(false) => {
                commands.entity(entity).try_remove::<Dormant>();
            }
        }
    }
}

/// What a body's step found that the world must hear of (after the parallel pass).
pub(crate) enum News {
    Refused(SoftError),
    Fixed,
    /// It fell asleep (true) or woke (false): [`Dormant`] goes on or comes off.
    Asleep(bool),
}

/// True if the simulation was made for this lattice's layout and the body's mass, and
/// steps with its settings.
fn up_to_date(sim: &Sim, body: &FfdSoftBody, control: &Lattice) -> bool {
    Layout::same(&sim.layout, control.layout())
        && sim.mass == body.mass
        && *sim.body.settings() == body.settings()
}

/// Makes the simulation, at rest (again for a new layout or mass: the rest shape is the
/// control points now, the dents go), or gives it the body's settings (which wakes it):
/// `Ok(true)` when it was made.
fn prepare(body: &mut FfdSoftBody, control: &Lattice) -> Result<bool, SoftError> {
    let settings = body.settings();
    if let Some(sim) = body.sim.as_mut()
        && Layout::same(&sim.layout, control.layout())
        && sim.mass == body.mass
    {
        if *sim.body.settings() != settings {
            sim.body.set_settings(settings)?;
            (sim.asleep, sim.calm) = (false, 0);
        }
        return Ok(false);
    }
    let n = control.point_count();
    let made = SoftLattice::new(
        control.point_dims(),
        control.points().to_vec(),
        vec![body.mass / n as f32; n],
        settings,
    )?;
    let steps = body.sim.as_ref().map_or(0, |s| s.steps + 1);
    body.sim = Some(Sim {
        body: made,
        layout: control.layout().clone(),
        mass: body.mass,
        steps,
        shown: steps.saturating_sub(1),
        calm: 0,
        // At rest: nothing moves until a hit.
        asleep: true,
    });
    Ok(true)
}

/// The control points' shares of a hit at lattice-space `point`: their basis weights
/// there (`Lattice::influence`, the coefficients of eq. 3), the negligible ones left out.
fn share(control: &Lattice, point: Vec3, influence: &mut Vec<f64>, out: &mut Vec<(usize, f32)>) {
    influence.resize(control.point_count(), 0.0);
    out.clear();
    if control.influence(point, influence).is_ok() {
        out.extend(
            influence
                .iter()
                .enumerate()
                .filter(|(_, w)| **w > 1e-7)
                .map(|(i, w)| (i, *w as f32)),
        );
    }
}

/// One step of an awake body in the lattice's frame: its rigid motion out first (what
/// moves it as a whole is the lattice's `Transform`), then shape matching; asleep, at its
/// rest shape, after [`CALM_STEPS`] calm steps if it `may_sleep` (in avian, avian puts it
/// to sleep). A body that blew up (non-finite points) goes back to rest.
fn step(sim: &mut Sim, h: f32, may_sleep: bool) {
    sim.body.remove_rigid_motion();
    if sim.body.step(h, Vec3::ZERO, |_, _, _| {}).is_err() {
        return;
    }
    sim.steps += 1;
    if !sim.body.positions().iter().all(|p| p.is_finite()) {
        sim.body.reset();
        sim.asleep = true;
        return;
    }
    let calm = (CALM_SPEED * sim.body.spacing()).powi(2);
    if sim
        .body
        .velocities()
        .iter()
        .all(|v| v.length_squared() < calm)
    {
        sim.calm = sim.calm.saturating_add(1);
        sim.asleep = may_sleep && sim.calm >= CALM_STEPS;
        if sim.asleep {
            sim.settle();
        }
    } else {
        sim.calm = 0;
    }
}
