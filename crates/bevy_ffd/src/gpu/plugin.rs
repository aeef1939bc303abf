//! `FfdGpuPlugin`, and `FfdGpuSystems::Upload`: uploading lattices. (Switching is in
//! `switch.rs`, picking in `pick.rs`, the render world's writes in `render.rs`.)
//!
//! Reads: each GPU mesh's lattice shape and its place in it (as `FfdSystems::Deform`
//! does); the `StandardMaterial` it was made from.
//! Writes: per GPU mesh, its rows in the arena (`arena.rs`: only when the lattice's
//! version or the mesh's place changed, written into the renderer's buffers, see
//! `render.rs`), the shared [`FfdMaterial`] it is drawn with, and its `Aabb` (from the
//! control points).

use bevy::asset::AssetEvent;
use bevy::picking::PickingSystems;
use bevy::prelude::*;
use bevy::render::RenderApp;
use bevy::render::renderer::RenderDevice;
use bevy::render::storage::ShaderStorageBuffer;

use super::GpuStack;
use super::arena::{GpuArena, Slot};
use super::material::{FfdMaterial, MaterialKey, SharedMaterials, add_shaders};
use super::pick::{PickMesh, refresh_pick_meshes};
use super::render::GpuUploads;
use super::switch::{
    NewMeshStates, Retagged, record_new_state, record_retag, return_on_unbind, switch_devices,
};
use crate::FfdDeformOn;
use crate::protocol::ShapeVersion;
use crate::schedule::FfdSteps;

/// Deforms [`FfdDeformOn::Gpu`] meshes in the vertex shader. Add it beside
/// [`FfdPlugin`](crate::FfdPlugin).
///
/// A GPU mesh is drawn with an [`FfdMaterial`] made from its `StandardMaterial` (which
/// comes back when it returns to the CPU or is unbound), one shared by every GPU mesh
/// with that `StandardMaterial` and shader variant; the mesh asset it draws stays at
/// rest. Every GPU mesh's lattices live in one arena of three storage buffers, where its
/// row is its `MeshTag` (which the plugin puts on it: a mesh that has a `MeshTag` of
/// the game's own stays on the CPU, `GpuRefusal::MeshTagTaken`); a change of the lattice
/// writes its control points (16 bytes each) there and nothing else. Its `Aabb` is a box around the control points' reach
/// ([`Lattice::deformed_bounds`](ffd_core::Lattice::deformed_bounds)), and ray casts (`MeshRayCast`, `MeshPickingPlugin`)
/// hit the deformed surface through a `SimplifiedMesh` the plugin deforms on the CPU
/// only when a picking ray reaches the mesh's box.
///
/// Without a renderer (headless apps, tests) the plugin still does all of that except
/// drawing.
pub struct FfdGpuPlugin;

/// The GPU plugin's system sets.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FfdGpuSystems {
    /// In `FfdSteps::Route`, before the CPU skins and deforms: hands meshes to the GPU and
    /// back.
    Switch,
    /// In `FfdSteps::Write`: uploads changed lattices and bounds GPU meshes.
    Upload,
    /// In `PreUpdate`, between `PickingSystems::ProcessInput` and
    /// `PickingSystems::Backend`: deforms the CPU image of GPU meshes a ray reaches.
    Pick,
}

/// Registers the asset type `A` unless an earlier plugin did (`init_asset` replaces the
/// collection, which would drop what that plugin put in it, such as Bevy's default
/// material and image). A plugin added later (`PbrPlugin`, `ImagePlugin`) replaces this
/// empty one.
fn init_asset_once<A: Asset>(app: &mut App) {
    if !app.world().contains_resource::<Assets<A>>() {
        app.init_asset::<A>();
    }
}

impl Plugin for FfdGpuPlugin {
    fn build(&self, app: &mut App) {
        // What the GPU path reads and writes, also in apps without Bevy's renderer
        // (headless tests): storage buffers, the base materials, morph images.
        init_asset_once::<ShaderStorageBuffer>(app);
        init_asset_once::<StandardMaterial>(app);
        init_asset_once::<Image>(app);
        app.init_resource::<GpuUploads>()
            .init_resource::<GpuArena>()
            .init_resource::<SharedMaterials>()
            .init_resource::<NewMeshStates>()
            .init_resource::<Retagged>()
            .register_type::<FfdDeformOn>()
            .register_type::<super::FfdCpuImage>()
            .configure_sets(PostUpdate, FfdGpuSystems::Switch.in_set(FfdSteps::Route))
            .configure_sets(PostUpdate, FfdGpuSystems::Upload.in_set(FfdSteps::Write))
            .configure_sets(
                PreUpdate,
                FfdGpuSystems::Pick
                    .after(PickingSystems::ProcessInput)
                    .before(PickingSystems::Backend),
            )
            .add_systems(
                PostUpdate,
                (
                    (switch_devices, super::skinned::follow_skinning)
                        .chain()
                        // (Before `FfdSteps::Skin`: a mesh handed to the GPU is not
                        // skinned on the CPU first.)
                        .in_set(FfdGpuSystems::Switch),
                    (
                        follow_base_materials,
                        (
                            super::upload::upload_lattices,
                            super::skin_bounds::bound_after_skinning,
                        )
                            .chain(),
                    )
                        .in_set(FfdGpuSystems::Upload),
                ),
            )
            .add_systems(
                PreUpdate,
                (
                    refresh_pick_meshes,
                    super::pick_posed::refresh_posed_pick_meshes,
                )
                    .in_set(FfdGpuSystems::Pick),
            )
            .add_observer(return_on_unbind)
            .add_observer(free_rows)
            .add_observer(record_new_state)
            .add_observer(record_retag);
        if app.get_sub_app(RenderApp).is_some() {
            app.add_plugins(MaterialPlugin::<FfdMaterial>::default());
            super::render::build(app);
            if let Some(mut shaders) = app.world_mut().get_resource_mut::<Assets<Shader>>() {
                add_shaders(&mut shaders);
            }
        } else {
            app.init_asset::<FfdMaterial>();
        }
    }

    fn finish(&self, app: &mut App) {
        let Some(render_app) = app.get_sub_app(RenderApp) else {
            return;
        };
        let Some(device) = render_app.world().get_resource::<RenderDevice>() else {
            return;
        };
        // The material binds three storage buffers to the vertex stage.
        if device.limits().max_storage_buffers_per_shader_stage < 3 {
            warn!(
                "bevy_ffd: this renderer has no storage buffers in vertex shaders (WebGL2?): \
                 FfdDeformOn::Gpu meshes are deformed on the CPU"
            );
            app.insert_resource(NoStorageInVertex);
        }
    }
}

/// The renderer cannot read storage buffers in vertex shaders (WebGL2): every mesh stays
/// on the CPU.
#[derive(Resource)]
pub(super) struct NoStorageInVertex;

/// A mesh drawn by the GPU path.
#[derive(Component)]
pub(crate) struct GpuTarget {
    /// The user's material, put back when the mesh returns to the CPU.
    pub(super) base: Handle<StandardMaterial>,
    /// The shared material it is drawn with, and what it was made for.
    pub(super) material: (MaterialKey, Handle<FfdMaterial>),
    /// Its rows in the arena (given back when the component goes: `free_rows`).
    pub(super) slot: Slot,
    /// The lattice version last uploaded (from the mesh's `FfdMeshState::placement`).
    pub(super) uploaded: Option<ShapeVersion>,
    /// For a mesh with layers or a mask: the stack last uploaded (uploaded again only
    /// when it differs).
    pub(super) packed: Option<GpuStack>,
    /// Uploads so far: what the picking image is compared with.
    pub(super) serial: u64,
    pub(super) pick: PickMesh,
    /// What the copy's painted weights were written from (`painted.rs`); `None` where
    /// the mesh to draw is to be chosen again.
    pub(super) painted: Option<super::painted::Written>,
    /// The mesh's `FfdMeshState::rest_version` when that was chosen (an edited source
    /// comes with a new copy, drawn by the CPU-side bind: chosen again).
    pub(super) rest: u32,
    /// The arena holds another net as the previous frame's than as this one's: a frame
    /// without an upload writes this one's there (the lattice has stopped).
    pub(super) moving: bool,
    /// Uploaded in this frame (so not settled by [`upload::settle`](super::upload)).
    pub(super) fresh: bool,
}

/// A mesh that leaves the GPU path (or is despawned) gives back its arena rows and its
/// share of its material.
pub(super) fn free_rows(
    event: On<Remove, GpuTarget>,
    targets: Query<&GpuTarget>,
    mut arena: ResMut<GpuArena>,
    mut shared: ResMut<SharedMaterials>,
) {
    if let Ok(target) = targets.get(event.entity) {
        arena.free(&target.slot);
        shared.release(target.material.0);
    }
}

/// Keeps the shared materials in step with the `StandardMaterial`s they were made from.
fn follow_base_materials(
    mut events: MessageReader<AssetEvent<StandardMaterial>>,
    shared: Res<SharedMaterials>,
    std_materials: Res<Assets<StandardMaterial>>,
    mut materials: ResMut<Assets<FfdMaterial>>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    for event in events.read() {
        if let AssetEvent::Modified { id } = event
            && let Some(base) = std_materials.get(*id)
        {
            shared.follow(*id, base, &mut materials);
        }
    }
}
