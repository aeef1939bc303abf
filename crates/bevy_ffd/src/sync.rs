//! `FfdSystems::Sync`: control-point entities into their lattice.
//!
//! Reads: the `Transform` (translation, lattice space) and `FfdWeight` of control points
//! that changed this frame, and of their siblings.
//! Writes: `LatticeShape::control` and a new version with its `ShapeChange`.
//!
//! Also here: the [`FfdReset`](crate::FfdReset) observer, which puts points back at
//! rest and respawns despawned ones.

use bevy::platform::collections::HashSet;
use bevy::prelude::*;

use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, Hold, LatticeShape, ShapeChange};
use crate::{FfdControlPoint, FfdKeepVolume, FfdLattice, FfdWeight};

/// Set when control points were spawned since the last `Sync` (by an observer, so that
/// idle frames scan no points): their lattices count them again.
#[derive(Resource, Default)]
pub(crate) struct PointsAdded(bool);

/// Records that control points were spawned.
pub(crate) fn record_point_added(_: On<Add, FfdControlPoint>, mut added: ResMut<PointsAdded>) {
    if !added.0 {
        added.0 = true;
    }
}

/// Reads moved control points (and weights) into their lattice.
pub(crate) fn sync_control_points(
    mut lattices: Query<(
        Entity,
        &FfdLattice,
        &mut FfdLatticeState,
        Option<&Children>,
        Has<FfdKeepVolume>,
    )>,
    changed: Query<
        &ChildOf,
        (
            With<FfdControlPoint>,
            Or<(Changed<Transform>, Changed<FfdWeight>)>,
        ),
    >,
    points: Query<(Entity, &FfdControlPoint, &Transform, &FfdWeight)>,
    mut removed: RemovedComponents<FfdControlPoint>,
    mut added: ResMut<PointsAdded>,
    mut problems: ResMut<FfdProblems>,
    mut clock: ResMut<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let dirty: HashSet<Entity> = changed.iter().map(ChildOf::parent).collect();
    // Points despawned or (re)spawned: count them again (to raise or clear
    // `MissingControlPoints`).
    let spawned = added.0 && std::mem::take(&mut added.0);
    let any_removed = removed.read().count() > 0 || spawned;
    if dirty.is_empty() && !any_removed {
        return;
    }
    for (entity, settings, mut state, children, keep_volume) in &mut lattices {
        let Some(shape) = state.shape.as_ref() else {
            continue;
        };
        let control = &shape.control;
        if any_removed {
            let count = children
                .into_iter()
                .flatten()
                .filter(|c| points.contains(**c))
                .count();
            if count < control.point_count() {
                problems.raise(
                    entity,
                    Problem::MissingControlPoints {
                        missing: control.point_count() - count,
                        of: control.point_count(),
                    },
                );
            } else {
                problems.clear(entity, ProblemKind::MissingControlPoints);
            }
        }
        if !dirty.contains(&entity) {
            continue;
        }
        let mut next = control.clone();
        let mut weights = next
            .weights()
            .map_or_else(|| vec![1.0; next.point_count()], <[f32]>::to_vec);
        let mut bad = None;
        for (cp, point, t, w) in children
            .into_iter()
            .flatten()
            .filter_map(|c| points.get(*c).ok())
        {
            let Some(i) = next.index_of(point.index) else {
                continue;
            };
            if !(t.translation.is_finite() && w.0.is_finite() && w.0 > 0.0) {
                bad = Some(cp);
                continue;
            }
            next.points_mut()[i] = t.translation;
            weights[i] = w.0;
        }
        if let Some(cp) = bad {
            problems.raise(entity, Problem::BadControlPoint { point: cp });
            continue;
        }
        problems.clear(entity, ProblemKind::BadControlPoint);
        // A Blender lattice takes no weights: its points' `FfdWeight`s are ignored.
        let rational = weights.iter().any(|&w| w != 1.0) && next.takes_weights();
        if next.set_weights(rational.then_some(weights)).is_err() || &next == control {
            continue;
        }
        let Some(strength) = settings.clamped_strength() else {
            // Layout reports it; keep the points, publish nothing.
            state.shape.as_mut().expect("checked").control = next;
            continue;
        };
        let change = one_point_change(control, &next, strength);
        let eff = LatticeShape::effective(&next, next.points(), strength);
        // The volume step must not undo what the user just did (a surface drag leaves
        // its own hold).
        let moved: Option<Vec<UVec3>> = (keep_volume && state.hold.is_none()).then(|| {
            (0..next.point_count())
                .filter(|&i| next.points()[i] != control.points()[i])
                .map(|i| next.ijk_of(i))
                .collect()
        });
        if let Some(pinned) = moved {
            state.hold = Some(Hold {
                pinned,
                held: Vec::new(),
            });
        }
        let shape = state.shape.as_mut().expect("checked above");
        shape.control = next;
        shape.publish(eff, change);
    }
}

/// `OnePoint` when exactly one point moved and both lattices are polynomial (eq. 3 is
/// then linear in that point). A return to rest is `Other`: the full sum is exact to the
/// bit there (X + 0), so a reset never goes the incremental way.
fn one_point_change(
    prev: &ffd_core::Lattice,
    next: &ffd_core::Lattice,
    strength: f32,
) -> ShapeChange {
    let mut moved = (0..next.point_count()).filter(|&i| next.points()[i] != prev.points()[i]);
    let (Some(i), None) = (moved.next(), moved.next()) else {
        return ShapeChange::Other;
    };
    let linear = prev.weights().is_none() && next.weights().is_none();
    if !linear || next.points() == next.rest_points() {
        return ShapeChange::Other;
    }
    ShapeChange::OnePoint {
        index: next.ijk_of(i),
        delta: (next.points()[i] - prev.points()[i]) * strength,
    }
}

/// Puts every control point of the lattice back at its rest position, respawning the
/// ones that were despawned; its meshes return exactly to their rest shape.
pub(crate) fn reset_lattice(
    event: On<crate::FfdReset>,
    lattices: Query<(&FfdLatticeState, Option<&Children>)>,
    mut points: Query<(&FfdControlPoint, &mut Transform)>,
    mut commands: Commands,
) {
    let lattice = event.event_target();
    let Ok((state, children)) = lattices.get(lattice) else {
        return;
    };
    let Some(control) = state.control_lattice() else {
        return;
    };
    let mut present = vec![false; control.point_count()];
    for &c in children.into_iter().flatten() {
        if let Ok((point, mut t)) = points.get_mut(c)
            && let Some(i) = control.index_of(point.index)
        {
            present[i] = true;
            let rest = control.rest_points()[i];
            if t.translation != rest {
                t.translation = rest;
            }
        }
    }
    let mut rest = control.clone();
    rest.reset();
    let missing = (0..control.point_count()).filter(|i| !present[*i]);
    crate::control_point::spawn_points(&mut commands, lattice, &rest, missing);
}
