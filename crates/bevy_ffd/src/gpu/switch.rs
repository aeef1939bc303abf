//! `FfdGpuSystems::Switch`: handing meshes to the GPU and back.
//!
//! Reads: [`FfdDeformOn`] on meshes, targets and lattices (a mesh's own setting wins, then
//! its target's, then its lattice's), newly bound meshes, new `StandardMaterial`s.
//! Writes: the GPU path's components on the mesh ([`GpuTarget`] with its arena rows, its
//! shared [`FfdMaterial`], its `MeshTag`, `NoAutoAabb`) or, back on the CPU, its own
//! material and its copy (made again where the GPU path dropped its vertices).

use bevy::camera::visibility::NoAutoAabb;
use bevy::ecs::system::SystemParam;
use bevy::mesh::MeshTag;
use bevy::picking::mesh_picking::ray_cast::SimplifiedMesh;
use bevy::prelude::*;

use super::material::{FfdMaterial, MaterialAssets, MaterialKey};
use super::pick::PickMesh;
use super::plugin::{GpuTarget, NoStorageInVertex};
use super::stack::MAX_GPU_LAYERS;
use crate::mesh_io::make_copy;
use crate::options::OnGpu;
use crate::options::{FfdDeformOn, MeshSetting};
use crate::problem::{FfdProblems, GpuRefusal, Problem, ProblemKind};
use crate::protocol::{FfdMeshState, Shown};
use crate::{FfdLayerOf, FfdMask, FfdStack, FfdTarget};

/// Meshes bound since the last switch (recorded by an observer, so that frames without
/// news look at nothing).
#[derive(Resource, Default)]
pub(super) struct NewMeshStates(Vec<Entity>);

/// Records a newly bound mesh.
pub(super) fn record_new_state(event: On<Add, FfdMeshState>, mut new: ResMut<NewMeshStates>) {
    new.0.push(event.entity);
}

/// GPU meshes that a game gave a `MeshTag` of its own (not their arena row): recorded by
/// [`record_retag`], sent back to the CPU by the next switch.
#[derive(Resource, Default)]
pub(super) struct Retagged(Vec<Entity>);

/// Records a GPU mesh whose `MeshTag` was replaced by another than its row (the shaders
/// would read another mesh's lattices). An observer, so that no frame looks at every
/// GPU mesh's tag; the plugin's own tag, inserted with the mesh's `GpuTarget`, is its row.
pub(super) fn record_retag(
    event: On<Insert, MeshTag>,
    targets: Query<(&MeshTag, &GpuTarget)>,
    mut retagged: ResMut<Retagged>,
) {
    if let Ok((tag, gpu)) = targets.get(event.entity)
        && tag.0 != gpu.slot.stack
    {
        retagged.0.push(event.entity);
    }
}

/// The asset stores a switch writes to.
#[derive(SystemParam)]
pub(super) struct SwitchAssets<'w, 's> {
    meshes: ResMut<'w, Assets<Mesh>>,
    /// The arena (a new mesh's row) and the shared materials.
    materials: MaterialAssets<'w>,
    /// Meshes' `MeshTag`s (the game's, on a mesh not yet on the GPU path or given to one
    /// on it; the plugin's, its arena row).
    tags: Query<'w, 's, &'static MeshTag>,
}

/// Hands meshes whose wanted device changed to the GPU or back to the CPU, and gives a
/// GPU mesh that got a new `StandardMaterial` that material.
pub(super) fn switch_devices(
    mut commands: Commands,
    mut states: Query<(Entity, &mut FfdMeshState, Option<&mut GpuTarget>)>,
    changed: Query<Entity, Changed<FfdDeformOn>>,
    mut removed: RemovedComponents<FfdDeformOn>,
    (layered, new_masks, mut removed_masks, new_stacks, layer_of): (
        Layered,
        Query<Entity, Changed<FfdMask>>,
        RemovedComponents<FfdMask>,
        Query<Entity, Changed<FfdStack>>,
        Query<&FfdLayerOf>,
    ),
    new_materials: Query<
        Entity,
        (
            Changed<MeshMaterial3d<StandardMaterial>>,
            With<FfdMeshState>,
        ),
    >,
    mut new_states: ResMut<NewMeshStates>,
    mut retagged: ResMut<Retagged>,
    // A game's own tag taken off (`GpuRefusal::MeshTagTaken`), or the plugin's.
    mut untagged: RemovedComponents<MeshTag>,
    // Meshes whose material is still loading: looked at again every frame.
    mut waiting: Local<Vec<Entity>>,
    modes: MeshSetting<FfdDeformOn>,
    standard: Query<&MeshMaterial3d<StandardMaterial>>,
    mut assets: SwitchAssets,
    no_storage: Option<Res<NoStorageInVertex>>,
    mut problems: ResMut<FfdProblems>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    // A layer's mask concerns the mesh the layer deforms.
    let masks_of: Vec<Entity> = new_masks.iter().chain(removed_masks.read()).collect();
    let mut touched: Vec<Entity> = changed
        .iter()
        .chain(removed.read())
        .chain(masks_of.iter().copied())
        .chain(
            masks_of
                .iter()
                .filter_map(|e| layer_of.get(*e).ok().map(|l| l.0)),
        )
        .chain(new_stacks.iter())
        .chain(new_materials.iter())
        .chain(untagged.read())
        .chain(new_states.0.drain(..))
        .chain(waiting.drain(..))
        .chain(retagged.0.iter().copied())
        .collect();
    if touched.is_empty() || no_storage.is_some() {
        return; // (no storage: said once, in `finish`)
    }
    touched.sort_unstable();
    retagged.0.sort_unstable();
    for (entity, mut state, gpu) in &mut states {
        let relevant = [entity, state.root, state.lattice]
            .iter()
            .any(|e| touched.binary_search(e).is_ok());
        if !relevant {
            continue;
        }
        if let Some(gpu) = gpu.as_ref()
            && retagged.0.binary_search(&entity).is_ok()
            && assets.tags.get(entity).is_ok_and(|t| t.0 != gpu.slot.stack)
        {
            // The game's tag now: kept, and the mesh drawn by the CPU until it goes.
            state.shown = Shown::Stale;
            return_to_cpu(&mut commands, entity, gpu.base.clone(), false);
            problems.raise(entity, Problem::NotOnGpu(GpuRefusal::MeshTagTaken));
            continue;
        }
        let base = standard.get(entity).ok().map(|m| m.0.clone());
        let mut device = modes.of(entity, state.root, state.lattice);
        let cpu_only = layered.refusal(entity, state.root);
        if let (FfdDeformOn::Gpu, Some(why)) = (device, cpu_only) {
            device = FfdDeformOn::Cpu;
            problems.raise(entity, Problem::NotOnGpu(why));
        }
        let outcome = match (device, gpu, base) {
            (FfdDeformOn::Gpu, None, base) => {
                hand_to_gpu(entity, &mut state, base, &mut assets, &mut commands)
            }
            (FfdDeformOn::Gpu, Some(mut gpu), Some(base)) => {
                adopt_material(entity, &mut gpu, base, &mut assets, &mut commands)
            }
            (FfdDeformOn::Cpu, Some(gpu), _) => {
                // The CPU rewrites the copy in this frame, and Bevy bounds it again.
                state.shown = Shown::Stale;
                return_to_cpu(&mut commands, entity, gpu.base.clone(), true);
                Ok(())
            }
            _ => Ok(()),
        };
        match outcome {
            Ok(()) if cpu_only.is_some() => {}
            Ok(()) => problems.clear(entity, ProblemKind::NotOnGpu),
            Err(Refused::Loading) => waiting.push(entity),
            Err(Refused::Because(why)) => problems.raise(entity, Problem::NotOnGpu(why)),
        }
    }
    retagged.0.clear();
}

/// What says whether a mesh's layers and masks fit the vertex shaders.
#[derive(SystemParam)]
pub(super) struct Layered<'w, 's> {
    stacks: Query<'w, 's, &'static FfdStack>,
    targets: Query<'w, 's, (), With<FfdTarget>>,
}

impl Layered<'_, '_> {
    /// Why mesh `entity` (bound through `root`) stays on the CPU, if it must: more
    /// layers than the shaders take. (Every mask runs there: sphere and box in the
    /// shaders, painted weights with the vertex.)
    fn refusal(&self, _entity: Entity, root: Entity) -> Option<GpuRefusal> {
        let layers = self.stacks.get(root).map_or(&[][..], |s| s.layers());
        (usize::from(self.targets.contains(root)) + layers.len() > MAX_GPU_LAYERS)
            .then_some(GpuRefusal::TooManyLayers)
    }
}

/// Why a mesh is not on the GPU (yet).
enum Refused {
    /// Its material is loading: try again next frame.
    Loading,
    /// It stays on the CPU, for this reason.
    Because(GpuRefusal),
}

/// Gives `entity` an [`FfdMaterial`] made from its `StandardMaterial` `base`.
fn hand_to_gpu(
    entity: Entity,
    state: &mut FfdMeshState,
    base: Option<Handle<StandardMaterial>>,
    assets: &mut SwitchAssets,
    commands: &mut Commands,
) -> Result<(), Refused> {
    let Some(base) = base else {
        return Err(Refused::Because(GpuRefusal::NoStandardMaterial));
    };
    if assets.tags.contains(entity) {
        return Err(Refused::Because(GpuRefusal::MeshTagTaken));
    }
    if !assets.materials.has_base(&base) {
        return Err(Refused::Loading);
    }
    // The GPU deforms the rest shape: the mesh draws the shared source (meshes that share
    // it batch), and its copy's vertices go (made again for painted weights, see
    // `painted.rs`, or when it returns to the CPU).
    let _ = assets.meshes.remove(&state.copy);
    state.shown = Shown::Stale;
    // Its stack row (filled by `upload_lattices` in this frame) is its tag for good.
    let key = MaterialKey {
        base: base.id(),
        terms: 65,             // set by the first upload
        after_skinning: false, // set by `skinned::follow_skinning`
    };
    let Some(material) = assets.materials.acquire(key, &base) else {
        return Err(Refused::Loading);
    };
    let slot = assets.materials.arena.new_slot();
    commands
        .entity(entity)
        .remove::<MeshMaterial3d<StandardMaterial>>()
        .insert((
            MeshMaterial3d(material.clone()),
            Mesh3d(state.source.clone()),
            MeshTag(slot.stack),
            NoAutoAabb,
            OnGpu,
            GpuTarget {
                base,
                material: (key, material),
                slot,
                uploaded: None,
                packed: None,
                serial: 0,
                pick: PickMesh::default(),
                painted: None,
                rest: state.rest_version,
                moving: false,
                fresh: false,
            },
        ));
    Ok(())
}

/// A GPU mesh was given a `StandardMaterial`: draw with it from now on.
fn adopt_material(
    entity: Entity,
    gpu: &mut GpuTarget,
    base: Handle<StandardMaterial>,
    assets: &mut SwitchAssets,
    commands: &mut Commands,
) -> Result<(), Refused> {
    if !assets.materials.has_base(&base) {
        return Err(Refused::Loading);
    }
    let key = MaterialKey {
        base: base.id(),
        ..gpu.material.0
    };
    commands
        .entity(entity)
        .remove::<MeshMaterial3d<StandardMaterial>>();
    assets
        .materials
        .retarget(commands, entity, &mut gpu.material, &base, key);
    gpu.base = base;
    Ok(())
}

/// Takes the GPU path's components off `entity` (its `MeshTag` with them where `untag`:
/// not where it is the game's now) and gives it back its material.
fn return_to_cpu(
    commands: &mut Commands,
    entity: Entity,
    base: Handle<StandardMaterial>,
    untag: bool,
) {
    commands.queue(move |world: &mut World| {
        let Ok(mut e) = world.get_entity_mut(entity) else {
            return;
        };
        if untag {
            e.remove::<MeshTag>();
        }
        e.remove::<(
            GpuTarget,
            OnGpu,
            NoAutoAabb,
            SimplifiedMesh,
            MeshMaterial3d<FfdMaterial>,
        )>()
        .insert(MeshMaterial3d(base));
        // Still bound: drawn with its copy again (made anew where the GPU path dropped
        // it), which the CPU path rewrites.
        let Some((source, copy)) = e
            .get::<FfdMeshState>()
            .map(|s| (s.source.clone(), s.copy.clone()))
        else {
            return;
        };
        e.insert(Mesh3d(copy.clone()));
        let mut meshes = world.resource_mut::<Assets<Mesh>>();
        if !meshes.contains(&copy)
            && let Some(made) = meshes.get(&source).map(make_copy)
        {
            let _ = meshes.insert(&copy, made);
        }
    });
}

/// A GPU mesh that is unbound gets its own material back.
pub(super) fn return_on_unbind(
    event: On<Remove, FfdMeshState>,
    gpu: Query<&GpuTarget>,
    mut commands: Commands,
) {
    if let Ok(target) = gpu.get(event.entity) {
        return_to_cpu(&mut commands, event.entity, target.base.clone(), true);
    }
}
