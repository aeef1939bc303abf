//! `FfdSystems::Deform`: rewriting the deformed copies of every mesh the CPU deforms,
//! with one lattice or a stack of layers (`stack/` evaluates those), in one pass.
//!
//! Reads: each lattice's `LatticeShape`, the mesh's place in its lattice (only when a
//! `GlobalTransform` of the two changed), its evaluated mask (`FfdMeshState::mask`, from
//! `mask.rs`), a stacked mesh's layers and their masks, [`FfdSettings`].
//! Writes: the copies in `Assets<Mesh>` (only those behind; the attributes masks consume
//! dropped from them), `FfdMeshState::{placement, shown, full_cost, folded}`,
//! `StackState`, [`FfdStats`], problems (`Folded` on the lattices).
//!
//! A mesh is placed and bound anew when its lattice was laid out anew or the map from
//! mesh space to lattice space changed (the lattice moved through the mesh); it is rewritten when the
//! version it shows is older than its lattice's. Normals are exact every frame while the
//! frame's full updates fit [`FfdSettings::exact_budget`]; beyond it, a mesh whose lattice
//! moved one control point gets that point's influence added to its positions, and is
//! re-summed exactly in the first frame the lattice holds still (a mesh masked on its one
//! lattice is always re-summed; a stack adds the influence through the layer's weights).
//! The budget is one per frame for every mesh, spent by each mesh's last measured full
//! update, decided before the writes.
//!
//! Every feature of the copy (det(J) for `FfdVolumeRatio`, folds, a deleted copy made
//! anew, consumed mask attributes, [`FfdStats`], problems raised and cleared) is decided
//! here once for both kinds of mesh; only the evaluation differs (`job.rs`).
//!
//! A frame runs in three passes: in order, which meshes are behind and how each is
//! brought up to date; the writes, on all cores (`job.rs`); in order, the copies put
//! back and the outcomes booked. A frame after one that left every mesh exact, in which
//! nothing a mesh reads changed (`job::News`), looks at no mesh.

mod job;

use std::time::{Duration, Instant};

use bevy::diagnostic::Diagnostics;
use bevy::mesh::Mesh3d;
use bevy::prelude::*;
use rayon::prelude::*;

use job::{Job, MeshTicks, News, Outcome, PARALLEL_VERTICES, Work, bound_positions};

use crate::mask::MaskState;
use crate::mesh_io::{make_copy, sync_mask_attributes};
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdMeshState, FullCost, LatticeShape, ShapeChange, Shown, laid_out};
use crate::settings::{FfdSettings, FfdStats};
use crate::space::{Placement, Spaces};
use crate::stack::{StackInputs, StackState};
use crate::{FfdMask, FfdVolumeRatio};

/// What one frame of deformation did.
#[derive(Default)]
struct Tally {
    meshes: usize,
    incremental: usize,
    vertices: usize,
    /// Time spent on full updates while a point was being dragged.
    budget_used: Duration,
}

/// Meshes the CPU deforms: those not handed to the GPU path.
type OnCpu = Without<crate::options::OnGpu>;

/// Brings every bound mesh the CPU deforms up to date with its lattice or its layers.
pub(crate) fn deform_meshes(
    mut commands: Commands,
    mut targets: ParamSet<(
        Query<
            (
                Entity,
                &'static mut FfdMeshState,
                Ref<'static, GlobalTransform>,
                Has<FfdVolumeRatio>,
                Option<&'static mut StackState>,
            ),
            OnCpu,
        >,
        MeshTicks<'static, 'static>,
    )>,
    inputs: StackInputs,
    ratio_roots: Query<(), With<FfdVolumeRatio>>,
    masked: Query<(), With<FfdMask>>,
    mut news: News,
    mut asset_events: MessageReader<AssetEvent<Mesh>>,
    mut settled: Local<bool>,
    meshes: Option<ResMut<Assets<Mesh>>>,
    settings: Res<FfdSettings>,
    mut problems: ResMut<FfdProblems>,
    mut stats: ResMut<FfdStats>,
    mut diagnostics: Diagnostics,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let Some(mut meshes) = meshes else {
        return;
    };
    // A frame after one that left every mesh exact, where nothing they read changed,
    // looks at none of them.
    // (A removed mesh asset may be a copy: each mesh looks whether its copy is there.)
    let removed = asset_events
        .read()
        .any(|e| matches!(e, AssetEvent::Removed { .. }));
    if *settled && !removed && !news.any(&targets.p1()) {
        return;
    }
    let start = Instant::now();
    let mut tally = Tally::default();
    let mut bound_count = 0;
    // A mesh left behind (a problem, a mask not evaluated): look again next frame.
    let mut left_behind = false;
    // 1. Which meshes are behind and how each is brought up to date, in order (one at
    //    a time: placing, binding and problems touch shared state). Each job's copy is
    //    taken out of `Assets<Mesh>` for the while, so that 2. can write them all at once.
    let mut jobs: Vec<Job> = Vec::new();
    let mut targets = targets.p0();
    for (entity, mut state, transform, wants_ratio, mut stack) in &mut targets {
        bound_count += 1;
        let carried = transform.is_changed();
        // One lattice: placed here. (A stack places each of its layers when prepared.)
        let single = match stack {
            Some(_) => None,
            None => {
                let Some((shape, moved)) = laid_out(&inputs.lattices, state.lattice, carried)
                else {
                    left_behind = true;
                    continue;
                };
                if !place(
                    entity,
                    &mut state,
                    shape,
                    moved,
                    &inputs.spaces,
                    &mut problems,
                ) {
                    left_behind = true;
                    continue;
                }
                Some(shape)
            }
        };
        if removed && !meshes.contains(&state.copy) {
            state.shown = Shown::Stale;
        }
        let wants_ratio = wants_ratio || ratio_roots.contains(state.root);
        if wants_ratio != state.writes_ratio {
            state.writes_ratio = wants_ratio;
            state.shown = Shown::Stale;
        }
        if single.is_some_and(|shape| state.shown == Shown::Exact(shape.version)) {
            continue;
        }
        // A mask not evaluated (yet, or at all): the mesh keeps its shape.
        let mask_pending =
            state.mask.is_none() && (masked.contains(entity) || masked.contains(state.root));
        if state.mask_failed.is_some() || mask_pending {
            left_behind = true;
            continue;
        }
        if meshes.get(&state.copy).is_none()
            && !recreate_copy(
                entity,
                &mut state,
                &mut meshes,
                &mut commands,
                &mut problems,
            )
        {
            left_behind = true;
            continue;
        }
        // A stack: its layers placed and masked, and which of them to evaluate.
        let plan = match stack.as_deref_mut() {
            Some(stack) => {
                let force = state.shown == Shown::Stale;
                match stack.prepare(
                    entity,
                    &state,
                    carried,
                    force,
                    &inputs,
                    &meshes,
                    &mut problems,
                ) {
                    Ok(Some(plan)) => Some(plan),
                    Ok(None) => continue,
                    Err(()) => {
                        left_behind = true;
                        continue;
                    }
                }
            }
            None => None,
        };
        let consumed: Vec<_> = state
            .mask
            .as_ref()
            .and_then(MaskState::consumed)
            .into_iter()
            .chain(stack.iter().flat_map(|s| s.consumed()))
            .collect();
        if let Err(problem) =
            sync_mask_attributes(&mut meshes, &state.source, &state.copy, &consumed)
        {
            problems.raise(entity, problem);
            left_behind = true;
            continue;
        }
        let cost = match state.full_cost {
            FullCost::Measured(c) => Some(c),
            _ => None,
        };
        // While one point is dragged, add its influence if a full update would not fit
        // the frame's budget (one budget for every mesh, spent by each one's last
        // measured full update).
        let mut budget = |dragging: bool| {
            let over =
                dragging && cost.is_some_and(|c| tally.budget_used + c > settings.exact_budget);
            if dragging
                && !over
                && let Some(c) = cost
            {
                tally.budget_used += c;
            }
            over
        };
        let (version, work) = match (single, plan) {
            (_, Some(plan)) => {
                let over_budget = budget(plan.drag);
                (plan.version(), Work::Stack { plan, over_budget })
            }
            (Some(shape), None) => {
                let st = &mut *state;
                let placement = st.placement.as_mut().expect("placed above");
                placement.refresh(shape);
                if let Err(e) = placement.bound(bound_positions(&st.mask, &st.rest)) {
                    problems.raise(entity, Problem::Unbindable(e));
                    left_behind = true;
                    continue;
                }
                problems.clear(entity, ProblemKind::Unbindable);
                let previous = shape.previous_version();
                let follows =
                    st.shown == Shown::Exact(previous) || st.shown == Shown::Positions(previous);
                // (A masked mesh is always re-summed: its weights scale each point's
                // influence.)
                let dragging = matches!(shape.change, ShapeChange::OnePoint { .. })
                    && follows
                    && st.mask.is_none();
                let work = match shape.change {
                    ShapeChange::OnePoint { index, delta } if budget(dragging) => {
                        // Lattice-space displacement seen from mesh space.
                        let to_mesh = placement.mesh_to_lattice().inverse();
                        Work::Influence(index, to_mesh.transform_vector3(delta))
                    }
                    _ => Work::Full,
                };
                (shape.version, work)
            }
            (None, None) => unreachable!("a mesh has one lattice or a stack"),
        };
        let copy = meshes
            .get_mut_untracked(&state.copy)
            .expect("present or re-created above");
        let mesh = std::mem::replace(copy, Mesh::new(copy.primitive_topology(), copy.asset_usage));
        jobs.push(Job {
            entity,
            version,
            state,
            stack,
            mesh,
            work,
            outcome: Outcome::Pending,
        });
    }

    // 2. The writes, on all cores when there are several meshes worth it.
    let vertices: usize = jobs.iter().map(|j| j.state.rest.positions.len()).sum();
    if jobs.len() > 1 && vertices >= PARALLEL_VERTICES {
        jobs.par_iter_mut().for_each(Job::run);
    } else {
        jobs.iter_mut().for_each(Job::run);
    }

    // 3. The copies back (each announced once, `AssetEvent::Modified`), and what each
    //    job did.
    let pending = jobs.len();
    let mut exact = 0;
    // Lattices whose ratio-writing meshes were updated, and whether one of them folded.
    let mut folds: Vec<(Entity, bool)> = Vec::new();
    for job in jobs {
        let Job {
            entity,
            version,
            mut state,
            stack,
            mesh,
            outcome,
            ..
        } = job;
        if let Some(copy) = meshes.get_mut(&state.copy) {
            *copy = mesh;
        }
        match outcome {
            Outcome::Pending => {}
            Outcome::Influence => {
                state.shown = Shown::Positions(version);
                tally.meshes += 1;
                tally.incremental += 1;
                tally.vertices += state.rest.positions.len();
            }
            Outcome::Full(Ok(folded), cost, bound) => {
                if let Some(folded) = folded {
                    state.folded = folded;
                    // A stack's fold is reported on each of its lattices.
                    match &stack {
                        Some(stack) => folds.extend(stack.lattices().map(|l| (l, folded))),
                        None => folds.push((state.lattice, folded)),
                    }
                }
                state.full_cost = state.full_cost.after(cost);
                state.shown = Shown::Exact(version);
                exact += 1;
                tally.meshes += 1;
                tally.vertices += bound;
                problems.clear(entity, ProblemKind::CopyUnwritable);
                problems.clear(entity, ProblemKind::DeformFailed);
            }
            Outcome::Full(Err(problem), ..) => problems.raise(entity, problem),
        }
    }
    *settled = !left_behind && exact == pending;
    report_folds(&mut folds, &mut problems);
    if stats.meshes_bound != bound_count {
        stats.meshes_bound = bound_count;
    }
    if tally.meshes > 0 {
        let elapsed = start.elapsed();
        stats.deform_time = elapsed;
        stats.meshes_deformed = tally.meshes;
        stats.meshes_incremental = tally.incremental;
        stats.vertices_deformed = tally.vertices;
        diagnostics.add_measurement(&crate::settings::DEFORM_TIME, || {
            elapsed.as_secs_f64() * 1000.0
        });
    }
}

/// Warns once per lattice while one of its meshes is folded (det J ≤ 0).
fn report_folds(folds: &mut Vec<(Entity, bool)>, problems: &mut FfdProblems) {
    folds.sort_unstable_by_key(|(lattice, folded)| (*lattice, !*folded));
    folds.dedup_by_key(|(lattice, _)| *lattice); // keeps a fold where there is one
    for &(lattice, folded) in folds.iter() {
        if folded {
            problems.raise(lattice, Problem::Folded);
        } else {
            problems.clear(lattice, ProblemKind::Folded);
        }
    }
}

/// Places the mesh anew when the layout changed or the mesh moved in its lattice. False
/// when it cannot be placed (warned once).
fn place(
    entity: Entity,
    state: &mut FfdMeshState,
    shape: &LatticeShape,
    moved: bool,
    spaces: &Spaces,
    problems: &mut FfdProblems,
) -> bool {
    let lattice = state.lattice;
    match Placement::place(
        &mut state.placement,
        shape,
        moved,
        spaces,
        entity,
        lattice,
        problems,
    ) {
        Some(anew) => {
            if anew {
                state.shown = Shown::Stale;
            }
            true
        }
        None => false,
    }
}

/// The copy was removed from `Assets<Mesh>`: make a new one from the source.
fn recreate_copy(
    entity: Entity,
    state: &mut FfdMeshState,
    meshes: &mut Assets<Mesh>,
    commands: &mut Commands,
    problems: &mut FfdProblems,
) -> bool {
    let Some(source) = meshes.get(&state.source) else {
        problems.raise(entity, Problem::CopyLost);
        return false;
    };
    let copy = meshes.add(make_copy(source));
    commands.entity(entity).try_insert(Mesh3d(copy.clone()));
    state.copy = copy;
    state.shown = Shown::Stale;
    problems.clear(entity, ProblemKind::CopyLost);
    true
}
