//! `FfdSystems::Track`: binding and unbinding meshes.
//!
//! Reads: `FfdTarget`s, the hierarchy below them, `Mesh3d` handles, mesh asset events,
//! lattices that appeared (a target may have named them first).
//! Writes: `FfdMeshState` and `Mesh3d` on bound entities (through commands that check,
//! when applied, that the binding is still wanted), `FfdLatticeState::refit`.
//!
//! It looks only at what changed: new or changed targets, new or replaced `Mesh3d`s,
//! re-parented entities (recorded by observers), and meshes it is waiting for. A frame
//! where none of these happened costs a few empty queries.

use bevy::asset::AssetEvent;
use bevy::mesh::Mesh3d;
use bevy::platform::collections::{HashMap, HashSet};
use bevy::prelude::*;

use crate::mesh_io::{make_copy, read_rest};
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, FfdMeshState, FullCost, RestMesh, Shown};
use crate::schedule::any_changed;
use crate::{FfdLattice, FfdLayer, FfdLayerOf, FfdStack, FfdTarget};

/// Entities whose mesh asset is not loaded yet (or cannot be deformed yet), by asset.
#[derive(Resource, Default)]
pub(crate) struct Pending(HashMap<AssetId<Mesh>, HashSet<Entity>>);

impl Pending {
    /// Looks at `entity` again when `handle`'s asset is added or modified.
    fn wait(&mut self, handle: &Handle<Mesh>, entity: Entity) {
        self.0.entry(handle.id()).or_default().insert(entity);
    }
}

/// Entities that got, changed or lost a parent since the last frame (recorded by
/// observers, so that idle frames scan nothing).
#[derive(Resource, Default)]
pub(crate) struct Reparented(Vec<Entity>);

/// Lattices that appeared since the last frame (recorded by an observer, so that idle
/// frames look at no lattice): targets may have named them before.
#[derive(Resource, Default)]
pub(crate) struct NewLattices(Vec<Entity>);

/// Records a new lattice.
pub(crate) fn record_new_lattice(event: On<Add, FfdLattice>, mut new: ResMut<NewLattices>) {
    new.0.push(event.entity);
}

/// Records hierarchy changes, except of control points (their lattice is no target).
pub(crate) fn record_reparenting(
    event: On<Insert, ChildOf>,
    points: Query<(), With<crate::FfdControlPoint>>,
    mut reparented: ResMut<Reparented>,
) {
    if !points.contains(event.entity) {
        reparented.0.push(event.entity);
    }
}

/// Records an entity losing its parent.
pub(crate) fn record_orphaning(
    event: On<Replace, ChildOf>,
    points: Query<(), With<crate::FfdControlPoint>>,
    mut reparented: ResMut<Reparented>,
) {
    if !points.contains(event.entity) {
        reparented.0.push(event.entity);
    }
}

/// Mesh entities to consider, found from what changed this frame.
pub(crate) fn track_targets(
    mut commands: Commands,
    (changed_targets, (target_ticks, stack_ticks)): (
        Query<Entity, Or<(Changed<FfdTarget>, Changed<FfdStack>)>>,
        (Query<Ref<FfdTarget>>, Query<Ref<FfdStack>>),
    ),
    mut new_lattices: ResMut<NewLattices>,
    new_meshes: Query<Entity, (Changed<Mesh3d>, Without<FfdMeshState>)>,
    mut reparented: ResMut<Reparented>,
    (targets, layers, layers_back): (
        Query<(Entity, Option<&FfdTarget>, Option<&FfdStack>), Roots>,
        Query<&FfdLayer>,
        // An `FfdLayer` put back on an entity that stayed a layer (its root's `FfdStack`
        // does not change).
        Query<&FfdLayerOf, Added<FfdLayer>>,
    ),
    lattices: Query<(), With<FfdLattice>>,
    parents: Query<&ChildOf>,
    children: Query<&Children>,
    // Control points (and the markers games draw them with) are never deformed, even
    // where a lattice sits inside a target's hierarchy.
    unbound: Query<&Mesh3d, (Without<FfdMeshState>, Without<crate::FfdControlPoint>)>,
    (mut bound, handles): (
        Query<(Entity, &mut FfdMeshState, Ref<Mesh3d>)>,
        Query<Ref<Mesh3d>, With<FfdMeshState>>,
    ),
    meshes: Option<ResMut<Assets<Mesh>>>,
    mut events: MessageReader<AssetEvent<Mesh>>,
    mut pending: ResMut<Pending>,
    mut problems: ResMut<FfdProblems>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    // Taken every frame, so the lists never grow, even without mesh assets.
    let moved = if reparented.0.is_empty() {
        Vec::new()
    } else {
        std::mem::take(&mut reparented.0)
    };
    let appeared = if new_lattices.0.is_empty() {
        Vec::new()
    } else {
        std::mem::take(&mut new_lattices.0)
    };
    let Some(mut meshes) = meshes else {
        return; // reported once by the plugin's `finish`
    };
    let mut loaded = HashSet::new();
    let mut modified = HashSet::new();
    for e in events.read() {
        match e {
            AssetEvent::Added { id } | AssetEvent::LoadedWithDependencies { id } => {
                loaded.insert(*id);
            }
            AssetEvent::Modified { id } => {
                loaded.insert(*id);
                modified.insert(*id);
            }
            _ => {}
        }
    }
    // The lattice that binds a root's meshes: its target's, or its first layer's.
    let primary = |root: Entity| -> Option<Entity> {
        let (_, target, stack) = targets.get(root).ok()?;
        primary_lattice(target, stack, |l| layers.get(l).ok().map(|l| l.lattice))
    };
    // The target root above (or at) an entity.
    let root_of = |e: Entity| -> Option<Entity> {
        std::iter::once(e)
            .chain(parents.iter_ancestors(e))
            .find(|a| targets.contains(*a))
    };

    // 1. Bound meshes whose handle was replaced or whose source asset was edited (all
    //    looked at only in frames with an edited mesh asset).
    // (Asked with folds, `any_changed`, here and in 3.: an idle frame's filters would test
    // mesh by mesh.)
    let look = !modified.is_empty() || any_changed(handles.iter().map(|h| h.is_changed()));
    for (entity, mut state, mesh3d) in look.then(|| bound.iter_mut()).into_iter().flatten() {
        // (The GPU path draws the source itself: not a new mesh.)
        let replaced = mesh3d.is_changed() && mesh3d.0 != state.copy && mesh3d.0 != state.source;
        if replaced {
            // The user's new handle is the source from now on, whatever becomes of it.
            state.source = mesh3d.0.clone();
        }
        if !(replaced || modified.contains(&state.source.id())) {
            continue;
        }
        match snapshot(entity, &state.source, &mut meshes, &mut problems) {
            Some((rest, copy)) => {
                commands.entity(entity).try_insert(Mesh3d(copy.clone()));
                state.copy = copy;
                state.rest = rest;
                state.rest_version = state.rest_version.wrapping_add(1);
                state.placement = None;
                state.shown = Shown::Stale;
                state.full_cost = FullCost::Unknown;
                refit(&mut commands, state.lattice);
            }
            None => {
                // Loading or refused: unbind now (the user's handle stays), bind when it
                // arrives or is fixed.
                pending.wait(&state.source, entity);
                unbind(&mut commands, entity, false);
            }
        }
    }

    // 2. Bound entities moved away from their target root.
    for &top in &moved {
        for e in std::iter::once(top).chain(children.iter_descendants(top)) {
            if let Ok((_, state, _)) = bound.get(e)
                && state.root != e
                && !parents.iter_ancestors(e).any(|a| a == state.root)
            {
                unbind(&mut commands, e, true);
            }
        }
    }

    // 3. Roots to scan for meshes to bind.
    let mut roots: HashSet<Entity> = HashSet::new();
    if any_changed(target_ticks.iter().map(|t| t.is_changed()))
        || any_changed(stack_ticks.iter().map(|s| s.is_changed()))
    {
        roots.extend(changed_targets.iter());
    }
    roots.extend(layers_back.iter().map(|of| of.0));
    // Targets that named an entity before it became a lattice (or again one). Scanning
    // every target is rare: only in frames where a lattice appears.
    if !appeared.is_empty() {
        let new: HashSet<Entity> = appeared.into_iter().collect();
        roots.extend(
            targets
                .iter()
                .map(|(e, _, _)| e)
                .filter(|e| primary(*e).is_some_and(|l| new.contains(&l))),
        );
    }
    roots.extend(moved.iter().copied().filter_map(root_of));
    roots.extend(new_meshes.iter().filter_map(root_of));
    let mut retry = Vec::new();
    for id in &loaded {
        if let Some(waiting) = pending.0.remove(id) {
            retry.extend(waiting);
        }
    }
    roots.extend(retry.into_iter().filter_map(root_of));

    for root in roots {
        let Some(lattice) = primary(root) else {
            continue;
        };
        if !lattices.contains(lattice) {
            problems.raise(root, Problem::NotALattice { lattice });
            continue;
        }
        problems.clear(root, ProblemKind::NotALattice);
        for entity in std::iter::once(root).chain(children.iter_descendants(root)) {
            // A nested target binds its own hierarchy.
            if entity != root && targets.contains(entity) {
                continue;
            }
            let Ok(mesh3d) = unbound.get(entity) else {
                continue;
            };
            match snapshot(entity, &mesh3d.0, &mut meshes, &mut problems) {
                Some((rest, copy)) => bind(
                    &mut commands,
                    Binding {
                        entity,
                        root,
                        lattice,
                        source: mesh3d.0.clone(),
                        copy,
                        rest,
                    },
                ),
                // Loading, or refused: try again when it arrives or the user fixes it.
                None => pending.wait(&mesh3d.0, entity),
            }
        }
    }
}

/// The rest data of `handle`'s mesh and a deformed copy of it, added to the assets;
/// `None` while it is loading or when it cannot be deformed (reported once).
fn snapshot(
    entity: Entity,
    handle: &Handle<Mesh>,
    meshes: &mut Assets<Mesh>,
    problems: &mut FfdProblems,
) -> Option<(RestMesh, Handle<Mesh>)> {
    let source = meshes.get(handle)?;
    match read_rest(source).map(|read| (read, make_copy(source))) {
        Ok((read, copy)) => {
            problems.clear(entity, ProblemKind::BadPositions);
            problems.clear(entity, ProblemKind::NonFiniteVertex);
            match read.skipped {
                Some(skipped) => problems.raise(entity, skipped),
                None => problems.clear(entity, ProblemKind::SkippedAttributes),
            }
            Some((read.rest, meshes.add(copy)))
        }
        Err(problem) => {
            problems.raise(entity, problem);
            None
        }
    }
}

/// A binding about to be made.
struct Binding {
    entity: Entity,
    root: Entity,
    lattice: Entity,
    source: Handle<Mesh>,
    copy: Handle<Mesh>,
    rest: RestMesh,
}

/// Binds when the command is applied, if it is still wanted then: the entity still shows
/// the source, its root still targets the lattice, and the lattice still exists (a user
/// system may have changed any of these in the same frame).
fn bind(commands: &mut Commands, b: Binding) {
    commands.queue(move |world: &mut World| {
        let first_layer = |l: Entity| world.get::<FfdLayer>(l).map(|l| l.lattice);
        let wanted = primary_lattice(
            world.get::<FfdTarget>(b.root),
            world.get::<FfdStack>(b.root),
            first_layer,
        ) == Some(b.lattice)
            && world.get::<FfdLattice>(b.lattice).is_some()
            && world.get::<FfdMeshState>(b.entity).is_none()
            && world
                .get::<Mesh3d>(b.entity)
                .is_some_and(|m| m.0 == b.source);
        if !wanted {
            return; // the copy's handle drops here, and the asset with it
        }
        world.entity_mut(b.entity).insert((
            FfdMeshState {
                lattice: b.lattice,
                root: b.root,
                source: b.source,
                copy: b.copy.clone(),
                rest: b.rest,
                placement: None,
                shown: Shown::Stale,
                full_cost: FullCost::Unknown,
                folded: false,
                writes_ratio: false,
                mask: None,
                mask_failed: None,
                rest_version: 0,
            },
            Mesh3d(b.copy),
        ));
        if let Some(mut ls) = world.get_mut::<FfdLatticeState>(b.lattice) {
            ls.refit = true;
        }
    });
}

/// Ends a binding when the command is applied: the state goes, and if the entity still
/// shows the deformed copy (and `restore`), the user's handle goes back.
pub(crate) fn unbind(commands: &mut Commands, entity: Entity, restore: bool) {
    commands.queue(move |world: &mut World| {
        let Ok(mut e) = world.get_entity_mut(entity) else {
            return;
        };
        let Some(state) = e.take::<FfdMeshState>() else {
            return;
        };
        if restore && e.get::<Mesh3d>().is_some_and(|m| m.0 == state.copy) {
            e.insert(Mesh3d(state.source.clone()));
        }
        if let Some(mut ls) = world.get_mut::<FfdLatticeState>(state.lattice) {
            ls.refit = true;
        }
    });
}

/// Asks a lattice to fit its frame again (its meshes changed).
fn refit(commands: &mut Commands, lattice: Entity) {
    commands.queue(move |world: &mut World| {
        if let Some(mut ls) = world.get_mut::<FfdLatticeState>(lattice) {
            ls.refit = true;
        }
    });
}

/// A lattice that loses its `FfdLattice` (removed, or despawned) unbinds its meshes:
/// each gets its own handle back, instead of freezing on a copy nothing updates. Its
/// targets keep naming it, and bind again if it becomes a lattice again.
pub(crate) fn unbind_on_lattice_removal(
    event: On<Remove, FfdLattice>,
    mut commands: Commands,
    states: Query<(Entity, &FfdMeshState)>,
) {
    for (entity, state) in &states {
        if state.lattice == event.entity {
            unbind(&mut commands, entity, true);
        }
    }
}

/// Entities whose meshes are bound: with a target, layers, or both.
type Roots = Or<(With<FfdTarget>, With<FfdStack>)>;

/// The lattice that binds a root's meshes (`FfdMeshState::lattice`): its target's, else
/// its first layer's.
pub(crate) fn primary_lattice(
    target: Option<&FfdTarget>,
    stack: Option<&FfdStack>,
    layer_lattice: impl Fn(Entity) -> Option<Entity>,
) -> Option<Entity> {
    target
        .map(|t| t.0)
        .or_else(|| stack.and_then(|s| s.layers().iter().find_map(|l| layer_lattice(*l))))
}

/// Ends the bindings below a root whose last layer went (its `FfdStack` is removed),
/// unless it still has an `FfdTarget`.
pub(crate) fn unbind_on_stack_removal(
    event: On<Replace, FfdStack>,
    mut commands: Commands,
    targets: Query<(), With<FfdTarget>>,
    children: Query<&Children>,
    states: Query<&FfdMeshState>,
) {
    if !targets.contains(event.entity) {
        unbind_below(&mut commands, event.entity, &children, &states);
    }
}

/// Ends the bindings below a root whose last `FfdLayer` is removed from an entity that
/// stays its layer (it keeps `FfdLayerOf`, so the root keeps its `FfdStack` and
/// [`unbind_on_stack_removal`] does not run), unless the root has an `FfdTarget`.
pub(crate) fn unbind_on_last_layer_removal(
    event: On<Remove, FfdLayer>,
    mut commands: Commands,
    of: Query<&FfdLayerOf>,
    roots: Query<&FfdStack, Without<FfdTarget>>,
    layers: Query<(), With<FfdLayer>>,
    children: Query<&Children>,
    states: Query<&FfdMeshState>,
) {
    let Ok(root) = of.get(event.entity).map(|o| o.0) else {
        return;
    };
    let Ok(stack) = roots.get(root) else {
        return;
    };
    // (The layer losing it still has it while this observer runs.)
    let others = stack.layers().iter().filter(|l| **l != event.entity);
    if !others.into_iter().any(|l| layers.contains(*l)) {
        unbind_below(&mut commands, root, &children, &states);
    }
}

/// Ends the bindings of `root`'s meshes (it and its descendants bound through it).
fn unbind_below(
    commands: &mut Commands,
    root: Entity,
    children: &Query<&Children>,
    states: &Query<&FfdMeshState>,
) {
    for entity in std::iter::once(root).chain(children.iter_descendants(root)) {
        if states.get(entity).is_ok_and(|s| s.root == root) {
            unbind(commands, entity, true);
        }
    }
}

/// Ends the bindings below a target whose `FfdTarget` is removed or replaced (this also
/// runs when the target or its lattice is despawned), unless layers still bind them
/// (then the first layer's lattice takes over).
pub(crate) fn unbind_on_replace(
    event: On<Replace, FfdTarget>,
    mut commands: Commands,
    stacks: Query<(), With<FfdStack>>,
    children: Query<&Children>,
    states: Query<&FfdMeshState>,
) {
    if !stacks.contains(event.entity) {
        unbind_below(&mut commands, event.entity, &children, &states);
    }
}
