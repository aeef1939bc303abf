//! `FfdSystems::Layout`: placing lattices and their control points.
//!
//! Reads: `FfdLattice` settings, `FfdLatticeState::refit`, bound meshes' rest bounds
//! (for fitted frames), the lattice's control-point children.
//! Writes: `FfdLatticeState::shape` (a new `ffd_core::Layout`, or a new version when only
//! strength or the outside policy changed); spawns, moves or despawns control points.
//!
//! Runs for a lattice only when its settings changed, when it has never been laid out, or
//! when its bound meshes changed and its frame is fitted to them.

use bevy::prelude::*;
use ffd_core::{AxisBasis, Frame, Lattice};

use crate::control_point::spawn_points;
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, FfdMeshState, LatticeShape, ShapeChange};
use crate::schedule::any_changed;
use crate::stack::StackState;
use crate::{FfdControlPoint, FfdFrame, FfdLattice, FfdOutside, FfdWeight};

/// The cube [−½, ½]³ of the lattice entity's space.
fn unit_cube() -> Result<Frame, ffd_core::FfdError> {
    Frame::new(Vec3::splat(-0.5), Vec3::X, Vec3::Y, Vec3::Z)
}

/// The frame a lattice asks for, in its entity's space.
fn desired_frame(
    lattice: Entity,
    settings: &FfdLattice,
    current: Option<&LatticeShape>,
    meshes: &Query<(&FfdMeshState, &GlobalTransform, Option<&StackState>)>,
    lattice_to_world: &GlobalTransform,
) -> Result<Frame, ffd_core::FfdError> {
    match settings.frame {
        FfdFrame::EntityTransform => unit_cube(),
        FfdFrame::Explicit { origin, s, t, u } => Frame::new(origin, s, t, u),
        FfdFrame::Fit { padding } => {
            let mut lo = Vec3::INFINITY;
            let mut hi = Vec3::NEG_INFINITY;
            // Fitting is rare (when bound meshes change): the global transforms will do.
            let to_lattice_space = lattice_to_world.affine().inverse();
            // The box of the rest vertices themselves in lattice space (for a mesh turned
            // in its lattice, the box of its own box's corners would be looser).
            // Every mesh it deforms, as the first layer or a later one: a later layer fits
            // the rest shape too, not what the layers before it made of it.
            let deforms = |m: &FfdMeshState, stack: Option<&StackState>| {
                m.lattice == lattice || stack.is_some_and(|s| s.lattices().any(|l| l == lattice))
            };
            for (m, mesh_to_world, _) in meshes.iter().filter(|(m, _, s)| deforms(m, *s)) {
                let to_lattice = to_lattice_space * mesh_to_world.affine();
                for p in &m.rest.positions {
                    let p = to_lattice.transform_point3(*p);
                    lo = lo.min(p);
                    hi = hi.max(p);
                }
            }
            if lo.x > hi.x {
                // Nothing bound yet: keep the current frame, or use the entity's cube.
                return match current {
                    Some(shape) => Ok(*shape.control.frame()),
                    None => unit_cube(),
                };
            }
            Frame::from_aabb_padded(lo, hi, padding)
        }
    }
}

/// What `layout_lattices` reads and writes of a lattice entity.
type LatticeEntity<'a> = (
    Entity,
    Ref<'a, FfdLattice>,
    &'a mut FfdLatticeState,
    Option<&'a Children>,
    &'a GlobalTransform,
);

/// Lattices worth a look: settings changed, or state (a refit request, a first layout).
type NeedsLook = Or<(Changed<FfdLattice>, Changed<FfdLatticeState>)>;

/// Places lattices: computes each frame, and spawns, moves or rebuilds control points
/// when the frame, divisions or bases change (keeping the current shape).
pub(crate) fn layout_lattices(
    mut commands: Commands,
    mut lattices: ParamSet<(
        Query<LatticeEntity, NeedsLook>,
        Query<(Ref<FfdLattice>, Ref<FfdLatticeState>)>,
    )>,
    meshes: Query<(&FfdMeshState, &GlobalTransform, Option<&StackState>)>,
    mut points: Query<(&FfdControlPoint, &mut Transform, &FfdWeight)>,
    mut problems: ResMut<FfdProblems>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    // (An idle frame asks with a fold, `any_changed`: the filter tests lattice by lattice.)
    let needs_look =
        |(l, s): (Ref<FfdLattice>, Ref<FfdLatticeState>)| l.is_changed() | s.is_changed();
    if !any_changed(lattices.p1().iter().map(needs_look)) {
        return;
    }
    for (entity, settings, mut state, children, lattice_to_world) in &mut lattices.p0() {
        let first = state.shape.is_none();
        let fitting = matches!(settings.frame, FfdFrame::Fit { .. });
        let refit = state.refit && fitting;
        if state.refit {
            state.refit = false;
        }
        if !(first || settings.is_changed() || refit) {
            continue;
        }
        let Some(strength) = settings.clamped_strength() else {
            problems.raise(entity, Problem::NanStrength);
            continue;
        };
        problems.clear(entity, ProblemKind::NanStrength);
        if let FfdOutside::Falloff { distance } = settings.outside
            && (distance.is_nan() || distance <= 0.0)
        {
            problems.raise(entity, Problem::BadFalloff { distance });
            continue;
        }
        problems.clear(entity, ProblemKind::BadFalloff);
        let frame = match desired_frame(
            entity,
            &settings,
            state.shape.as_ref(),
            &meshes,
            lattice_to_world,
        ) {
            Ok(f) => f,
            Err(e) => {
                problems.raise(entity, Problem::BadLattice(e));
                continue;
            }
        };
        let bases = settings.bases.map(AxisBasis::from);
        let outside = settings.outside.into();

        if let Some(shape) = state.shape.as_mut()
            && *shape.control.frame() == frame
            && shape.control.divisions() == settings.divisions
            && shape.control.bases() == bases
        {
            // Same layout: only strength or the outside policy changed.
            shape.control.set_outside_policy(outside);
            let eff = LatticeShape::effective(&shape.control, shape.control.points(), strength);
            shape.publish(eff, ShapeChange::Other);
            problems.clear(entity, ProblemKind::BadLattice);
            continue;
        }
        let old = state.shape.as_ref().map(|s| &s.control);
        let mut new = match relayout(old, frame, settings.divisions, bases) {
            Ok(l) => l,
            Err(e) => {
                problems.raise(entity, Problem::BadLattice(e));
                continue;
            }
        };
        new.set_outside_policy(outside);
        problems.clear(entity, ProblemKind::BadLattice);

        // The lattice's control-point children, and their flat indices in the new grid.
        let all: Vec<(Entity, Option<usize>)> = children
            .into_iter()
            .flatten()
            .filter_map(|&c| {
                let (p, _, _) = points.get(c).ok()?;
                Some((c, new.index_of(p.index)))
            })
            .collect();
        let existing: Vec<(Entity, usize)> =
            all.iter().filter_map(|(c, i)| Some((*c, (*i)?))).collect();
        let mut covered = vec![false; new.point_count()];
        for (_, i) in &existing {
            covered[*i] = true;
        }
        let complete = all.len() == new.point_count() && covered.iter().all(|c| *c);
        if first && !all.is_empty() {
            // Points that came with the lattice (a loaded scene, or spawned by the user)
            // say where the control points are. Keep every valid one; spawn the missing
            // at rest, despawn duplicates and points out of range.
            let mut weights = vec![1.0; new.point_count()];
            let mut seen = vec![false; new.point_count()];
            let (mut duplicates, mut strays) = (0, 0);
            for &(c, i) in &all {
                match i {
                    Some(i) if !seen[i] => {
                        seen[i] = true;
                        let (_, t, w) = points.get(c).expect("found above");
                        new.points_mut()[i] = t.translation;
                        weights[i] = w.0;
                        continue;
                    }
                    Some(_) => duplicates += 1,
                    None => strays += 1,
                }
                commands.entity(c).try_despawn();
            }
            let missing: Vec<usize> = (0..new.point_count()).filter(|i| !seen[*i]).collect();
            if duplicates + strays + missing.len() > 0 {
                problems.raise(
                    entity,
                    Problem::RepairedControlPoints {
                        respawned: missing.len(),
                        duplicates,
                        strays,
                    },
                );
            }
            // `new` is still at rest where no point came.
            spawn_points(&mut commands, entity, &new, missing);
            let rational = weights.iter().any(|w| *w != 1.0) && new.takes_weights();
            if new.set_weights(rational.then_some(weights)).is_err() || new.validate().is_err() {
                // Sync reports bad points; start from rest.
                new.reset();
                let _ = new.set_weights(None);
            }
        } else if complete && old.is_some_and(|o| o.divisions() == new.divisions()) {
            for &(c, i) in &existing {
                if let Ok((_, mut t, w)) = points.get_mut(c) {
                    t.translation = new.points()[i];
                    // (Immutable: a new weight is inserted, applied before `Deform`.)
                    let weight = new.weights().map_or(1.0, |ws| ws[i]);
                    if w.0 != weight {
                        commands.entity(c).insert(FfdWeight(weight));
                    }
                }
            }
        } else {
            for &(c, _) in &all {
                commands.entity(c).try_despawn();
            }
            spawn_points(&mut commands, entity, &new, 0..new.point_count());
        }
        state.layouts += 1;
        let version = state.shape.as_ref().map(|s| s.version).unwrap_or_default();
        let eff = LatticeShape::effective(&new, new.points(), strength);
        let mut shape = LatticeShape {
            control: new,
            effective: eff.clone(),
            version,
            change: ShapeChange::Other,
        };
        shape.publish(eff, ShapeChange::Other);
        state.shape = Some(shape);
    }
}

/// The lattice for a new frame, divisions and bases, carrying the old shape over: the
/// old lattice is resampled (exact for degree elevation), then moved with its frame.
/// Between a Blender basis and another, which no resampling takes, the displacements
/// carry over point by point where the divisions stay; other divisions are refused
/// (`FfdError::BlenderAxis`).
fn relayout(
    old: Option<&Lattice>,
    frame: Frame,
    divisions: UVec3,
    bases: [AxisBasis; 3],
) -> Result<Lattice, ffd_core::FfdError> {
    let Some(old) = old else {
        return Lattice::with_bases(frame, divisions, bases);
    };
    let resampled = if old.divisions() == divisions && old.bases() == bases {
        old.clone()
    } else {
        match old.resampled(divisions, bases) {
            Ok(l) => l,
            // To or from a Blender axis (no least-squares fit there): with the same
            // divisions each control point keeps its displacement.
            Err(ffd_core::FfdError::BlenderAxis { .. }) if old.divisions() == divisions => {
                old.clone()
            }
            Err(e) => return Err(e),
        }
    };
    // The affine map taking the old frame onto the new one carries the displacements
    // along (a point at rest stays exactly at rest).
    let to_new = frame.axes() * old.frame().inverse_axes();
    let mut out = Lattice::with_bases(frame, divisions, bases)?;
    let displaced = resampled.points().iter().zip(resampled.rest_points());
    for (dst, (p, r)) in out.points_mut().iter_mut().zip(displaced) {
        *dst += to_new * (*p - *r);
    }
    if out.takes_weights() {
        out.set_weights(resampled.weights().map(<[f32]>::to_vec))?;
    }
    Ok(out)
}
