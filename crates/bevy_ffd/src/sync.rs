//! `FfdSystems::Sync`: control-point entities into their lattice.
//!
//! Reads: the `Transform` (translation, lattice space) and `FfdWeight` of control points
//! that changed this frame, and of their siblings; which lattices Bevy's transform pass
//! marked (`TransformTreeChanged`) and whether it marked this frame; the points whose
//! weight was replaced ([`WeightsSet`], from an observer).
//! Writes: `LatticeShape::control` and a new version with its `ShapeChange`.
//!
//! Also here: the [`FfdReset`](crate::FfdReset) observer, which puts points back at
//! rest and respawns despawned ones.

use bevy::ecs::change_detection::Tick;
use bevy::ecs::system::SystemChangeTick;
use bevy::prelude::*;
use bevy::reflect::Struct;
use bevy::transform::StaticTransformOptimizations;
use bevy::transform::components::TransformTreeChanged;

use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, Hold, LatticeShape, ShapeChange};
use crate::schedule::any_changed;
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

/// Control points whose `FfdWeight` was replaced since the last `Sync` (by an observer:
/// the weight is immutable, so every change is an insert that Bevy reports, and an idle
/// frame looks at no point's weight). Despawned points are listed too, and passed over.
#[derive(Resource, Default)]
pub(crate) struct WeightsSet(Vec<Entity>);

/// Records a control point whose weight is being replaced (or removed).
pub(crate) fn record_weight_set(set: On<Replace, FfdWeight>, mut weights: ResMut<WeightsSet>) {
    weights.0.push(set.entity);
}

/// A control point that changed this frame (`Transform` or `FfdWeight`).
#[derive(Clone, Copy)]
pub(crate) struct PointChange {
    lattice: Entity,
    index: UVec3,
    translation: Vec3,
    weight: f32,
}

/// Lattices with what reading their points needs.
type Lattices<'w, 's> = Query<
    'w,
    's,
    (
        Entity,
        &'static FfdLattice,
        &'static mut FfdLatticeState,
        Option<&'static Children>,
        Has<FfdKeepVolume>,
        Has<crate::FfdSpring>,
    ),
>;

/// Control points (their lattice, index, place and weight) that pass `F`.
type PointsWhere<'w, 's, F> = Query<
    'w,
    's,
    (
        &'static ChildOf,
        &'static FfdControlPoint,
        &'static Transform,
        &'static FfdWeight,
    ),
    F,
>;
/// Every control point with its `Transform`'s and `FfdWeight`'s change ticks.
type TickedPoints<'w, 's> = Query<
    'w,
    's,
    (
        &'static ChildOf,
        &'static FfdControlPoint,
        Ref<'static, Transform>,
        Ref<'static, FfdWeight>,
    ),
>;
/// The control points whose `Transform` or `FfdWeight` changed (the scan of every point).
type ChangedPoints<'w, 's> = PointsWhere<'w, 's, Or<(Changed<Transform>, Changed<FfdWeight>)>>;

/// With at least one lattice in this many marked, the changed points are scanned
/// instead of the marked lattices' children compared.
const SCAN_SHARE: usize = 8;

/// Reads moved control points (and weights) into their lattice.
///
/// Which points moved: where Bevy's transform pass marked the trees that changed this
/// frame (`mark_dirty_trees`, which runs before `FfdSystems::Sync`, marks every ancestor of
/// a changed `Transform` with `TransformTreeChanged`), only the children of the marked
/// lattices are compared with the points they hold, and weights come from the points an
/// observer saw given a new `FfdWeight` ([`WeightsSet`]; the component is immutable, so
/// no weight changes unseen): an idle frame looks at each lattice's mark once and at no
/// point. Where Bevy did not mark (its
/// `StaticTransformOptimizations` off, as it turns itself off when most of a world
/// moves), or marked at least one lattice in [`SCAN_SHARE`], one scan of every changed
/// point. Either way the points are grouped by
/// lattice, and a lattice takes them in place (the few points that moved, not all of
/// its children), unless it needs its points read again as a whole (see
/// [`sync_all_points`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn sync_control_points(
    mut lattices: Lattices,
    marked: Query<(Entity, Ref<TransformTreeChanged>), With<FfdLattice>>,
    marking: Option<Res<StaticTransformOptimizations>>,
    (changed, weighted, ticked): (ChangedPoints, PointsWhere<()>, TickedPoints),
    (ticks, mut before_last): (SystemChangeTick, Local<Option<Tick>>),
    points: Query<(Entity, &FfdControlPoint, &Transform, &FfdWeight)>,
    mut removed: RemovedComponents<FfdControlPoint>,
    (mut added, mut weights_set): (ResMut<PointsAdded>, ResMut<WeightsSet>),
    mut problems: ResMut<FfdProblems>,
    (mut moves, mut taken, mut marked_before): (
        Local<Vec<PointChange>>,
        Local<Vec<(usize, Vec3)>>,
        Local<bool>,
    ),
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    moves.clear();
    let change =
        |(parent, cp, t, w): (&ChildOf, &FfdControlPoint, &Transform, &FfdWeight)| PointChange {
            lattice: parent.parent(),
            index: cp.index,
            translation: t.translation,
            weight: w.0,
        };
    let marks = marking.is_some_and(|m| trees_marked(&m));
    // The first frame without marks after frames with: a point moved after Bevy's pass in
    // the last frame is neither marked (that pass did not run its marks this frame) nor
    // newer than this system's last run; compare every lattice once.
    let compare_all = !marks && *marked_before;
    *marked_before = marks;
    if compare_all {
        for (entity, _) in &marked {
            if let Ok((_, _, state, children, _, _)) = lattices.get(entity) {
                moved_children(entity, state, children, &points, false, &mut moves);
            }
        }
    }
    // Many lattices marked (a crowd whose points all swing): one pass over the points'
    // change ticks, in storage order, costs less than comparing each marked lattice's
    // children, a scattered read each (measured: 1,000 marked lattices of 27 points, 11 %
    // of the frame in that comparison). The pass takes the points changed since this
    // system's run before last: a move after Bevy's pass and before this system in the
    // last frame (marked only in this frame's pass) is among them. What it reads again
    // that the lattice already holds, `take_points` passes over (it compares values).
    let since = before_last
        .replace(ticks.last_run())
        .unwrap_or(ticks.last_run());
    let any_marked = marks && any_changed(marked.iter().map(|(_, tree)| tree.is_changed()));
    let many = any_marked && {
        let marked_now = marked.iter().filter(|(_, tree)| tree.is_changed()).count();
        marked_now * SCAN_SHARE >= marked.iter().len()
    };
    if many {
        let this_run = ticks.this_run();
        let newer = |t: Tick| t.is_newer_than(since, this_run);
        moves.extend(
            ticked
                .iter()
                .filter(|(_, _, t, w)| newer(t.last_changed()) || newer(w.last_changed()))
                .map(|(parent, cp, t, w)| change((parent, cp, t.into_inner(), w.into_inner()))),
        );
        // A refused point is read again when anything of its tree changes.
        for (entity, tree) in &marked {
            if tree.is_changed()
                && problems.get(entity, ProblemKind::BadControlPoint).is_some()
                && let Ok((_, _, state, children, _, _)) = lattices.get(entity)
            {
                moved_children(entity, state, children, &points, true, &mut moves);
            }
        }
    } else if marks {
        if any_marked {
            for (entity, tree) in &marked {
                if tree.is_changed()
                    && let Ok((_, _, state, children, _, _)) = lattices.get(entity)
                {
                    // A refused point is read again when anything of its tree changes
                    // (its lattice holds the last good value, which a fix may give back).
                    let all = problems.get(entity, ProblemKind::BadControlPoint).is_some();
                    moved_children(entity, state, children, &points, all, &mut moves);
                }
            }
        }
        // The points given a new weight (a marked lattice's weights were compared with
        // its points above), each once, in entity order.
        if !weights_set.0.is_empty() {
            let set = &mut weights_set.0;
            set.sort_unstable();
            set.dedup();
            for m in set.iter().filter_map(|p| weighted.get(*p).ok()).map(change) {
                if !marked.get(m.lattice).is_ok_and(|(_, t)| t.is_changed()) {
                    moves.push(m);
                }
            }
        }
    } else {
        // (This scan sees the new weights too.)
        moves.extend(changed.iter().map(change));
    }
    if !weights_set.0.is_empty() {
        weights_set.0.clear();
    }
    // Points despawned or (re)spawned: count them again (to raise or clear
    // `MissingControlPoints`).
    let spawned = added.0 && std::mem::take(&mut added.0);
    let any_removed = removed.read().count() > 0 || spawned;
    if moves.is_empty() && !any_removed {
        return;
    }
    if any_removed {
        count_points(&lattices, &points, &mut problems);
    }
    // Stable: a lattice takes its points in the order the scan met them.
    moves.sort_by_key(|m| m.lattice);
    for group in moves.chunk_by(|a, b| a.lattice == b.lattice) {
        let entity = group[0].lattice;
        let Ok((_, settings, mut state, children, keep_volume, spring)) = lattices.get_mut(entity)
        else {
            continue;
        };
        if state.shape.is_none() {
            continue;
        }
        let fast = !spring && problems.get(entity, ProblemKind::BadControlPoint).is_none();
        let strength = settings.clamped_strength();
        let taken = match strength {
            Some(s) if fast => take_points(&mut state, group, s, keep_volume, &mut taken),
            _ => false,
        };
        if !taken {
            sync_all_points(
                entity,
                settings,
                &mut state,
                children,
                keep_volume,
                &points,
                &mut problems,
            );
        }
    }
}

/// Whether Bevy's transform pass marked this frame's changed trees
/// (`StaticTransformOptimizations`'s private `enabled`, read by reflection; unknown, as
/// if it had not).
fn trees_marked(marking: &StaticTransformOptimizations) -> bool {
    marking
        .field("enabled")
        .and_then(|f| f.try_downcast_ref::<bool>())
        .copied()
        .unwrap_or(false)
}

/// The children of a marked lattice whose translation or weight is not what the lattice
/// holds (compared by value: a point moved after Bevy's pass of one frame is marked in
/// the next, and found then); with `all`, every child.
fn moved_children(
    lattice: Entity,
    state: &FfdLatticeState,
    children: Option<&Children>,
    points: &Query<(Entity, &FfdControlPoint, &Transform, &FfdWeight)>,
    all: bool,
    moves: &mut Vec<PointChange>,
) {
    let Some(control) = state.control_lattice() else {
        return;
    };
    // A Blender lattice takes no weights: its points' `FfdWeight`s are not compared.
    let weights = control.takes_weights();
    for (_, point, t, w) in children
        .into_iter()
        .flatten()
        .filter_map(|c| points.get(*c).ok())
    {
        let Some(i) = control.index_of(point.index) else {
            continue;
        };
        let held = control.weights().map_or(1.0, |ws| ws[i]);
        if all || control.points()[i] != t.translation || (weights && held != w.0) {
            moves.push(PointChange {
                lattice,
                index: point.index,
                translation: t.translation,
                weight: w.0,
            });
        }
    }
}

/// Raises or clears `MissingControlPoints` on every lattice.
fn count_points(
    lattices: &Lattices,
    points: &Query<(Entity, &FfdControlPoint, &Transform, &FfdWeight)>,
    problems: &mut FfdProblems,
) {
    for (entity, _, state, children, _, _) in lattices {
        let Some(control) = state.control_lattice() else {
            continue;
        };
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
}

/// The common case, in place: the points of `group` (finite, weights unchanged) move in
/// a polynomial lattice. Writes the moved points into `control` and `effective` and
/// publishes, without copying the lattice. False (nothing written) when the group needs
/// [`sync_all_points`]: a bad point, a weight that changes, a weighted lattice.
fn take_points(
    state: &mut FfdLatticeState,
    group: &[PointChange],
    strength: f32,
    keep_volume: bool,
    moved: &mut Vec<(usize, Vec3)>,
) -> bool {
    let shape = state.shape.as_mut().expect("checked by the caller");
    let control = &shape.control;
    if control.weights().is_some() {
        return false;
    }
    moved.clear();
    for m in group {
        let Some(i) = control.index_of(m.index) else {
            continue;
        };
        if !(m.translation.is_finite() && m.weight == 1.0) {
            return false;
        }
        if control.points()[i] != m.translation {
            match moved.iter_mut().find(|(j, _)| *j == i) {
                Some(entry) => entry.1 = m.translation, // a duplicate point: the last wins
                None => moved.push((i, m.translation)),
            }
        }
    }
    if moved.is_empty() {
        return true;
    }
    let change = match moved[..] {
        [(i, to)] => {
            let delta = (to - control.points()[i]) * strength;
            // (The others are looked at only when this one comes back to its rest place.)
            let at_rest = to == control.rest_points()[i]
                && control
                    .points()
                    .iter()
                    .zip(control.rest_points())
                    .enumerate()
                    .all(|(k, (p, r))| k == i || p == r);
            if at_rest {
                ShapeChange::Other
            } else {
                ShapeChange::OnePoint {
                    index: control.ijk_of(i),
                    delta,
                }
            }
        }
        _ => ShapeChange::Other,
    };
    if keep_volume && state.hold.is_none() {
        let control = &shape.control;
        state.hold = Some(Hold {
            pinned: moved.iter().map(|(i, _)| control.ijk_of(*i)).collect(),
            held: Vec::new(),
        });
    }
    shape.publish_points(moved, strength, change);
    true
}

/// Reads every control-point child of the lattice into it (after a refused point, for
/// springs and weights): the general case of [`sync_control_points`].
fn sync_all_points(
    entity: Entity,
    settings: &FfdLattice,
    state: &mut FfdLatticeState,
    children: Option<&Children>,
    keep_volume: bool,
    points: &Query<(Entity, &FfdControlPoint, &Transform, &FfdWeight)>,
    problems: &mut FfdProblems,
) {
    let Some(shape) = state.shape.as_ref() else {
        return;
    };
    let control = &shape.control;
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
        return;
    }
    problems.clear(entity, ProblemKind::BadControlPoint);
    // A Blender lattice takes no weights: its points' `FfdWeight`s are ignored.
    let rational = weights.iter().any(|&w| w != 1.0) && next.takes_weights();
    if next.set_weights(rational.then_some(weights)).is_err() || &next == control {
        return;
    }
    let Some(strength) = settings.clamped_strength() else {
        // Layout reports it; keep the points, publish nothing.
        state.shape.as_mut().expect("checked").control = next;
        return;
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
