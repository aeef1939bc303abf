//! `FfdGpuPlugin`, and `FfdGpuSystems::Upload`: uploading lattices. (Switching is in
//! `switch.rs`, picking in `pick.rs`, the render world's writes in `render.rs`.)
//!
//! Reads: each GPU mesh's lattice shape and its place in it (as `FfdSystems::Deform`
//! does); the `StandardMaterial` it was made from.
//! Writes: per GPU mesh, its [`FfdMaterial`] and two storage buffers (only when the
//! lattice's version or the mesh's place changed: written into the renderer's buffers,
//! see `render.rs`), and its `Aabb` (from the control points).

use bevy::asset::AssetEvent;
use bevy::picking::PickingSystems;
use bevy::prelude::*;
use bevy::render::RenderApp;
use bevy::render::renderer::RenderDevice;
use bevy::render::storage::ShaderStorageBuffer;

use super::GpuStack;
use super::material::{FfdMaterial, add_shaders};
use super::pick::{PickMesh, refresh_pick_meshes};
use super::render::GpuUploads;
use super::switch::{NewMeshStates, record_new_state, return_on_unbind, switch_devices};
use crate::FfdDeformOn;
use crate::protocol::ShapeVersion;
use crate::schedule::FfdSteps;

/// Deforms [`FfdDeformOn::Gpu`] meshes in the vertex shader. Add it beside
/// [`FfdPlugin`](crate::FfdPlugin).
///
/// A GPU mesh is drawn with an [`FfdMaterial`] made from its `StandardMaterial` (which
/// comes back when it returns to the CPU or is unbound); the mesh asset it draws stays
/// at rest, and a change of the lattice uploads its control points (16 bytes each) and
/// nothing else. Its `Aabb` is a box around the control points' reach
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
            .init_resource::<NewMeshStates>()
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
            .add_systems(PreUpdate, refresh_pick_meshes.in_set(FfdGpuSystems::Pick))
            .add_observer(return_on_unbind)
            .add_observer(record_new_state);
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
        // The material binds two storage buffers to the vertex stage.
        if device.limits().max_storage_buffers_per_shader_stage < 2 {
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
    pub(super) material: Handle<FfdMaterial>,
    pub(super) lattice_buffer: Handle<ShaderStorageBuffer>,
    pub(super) control_buffer: Handle<ShaderStorageBuffer>,
    /// The lattice version last uploaded (from the mesh's `FfdMeshState::placement`).
    pub(super) uploaded: Option<ShapeVersion>,
    /// For a mesh with layers or a mask: the stack last uploaded (uploaded again only
    /// when it differs).
    pub(super) packed: Option<GpuStack>,
    /// Uploads so far: what the picking image is compared with.
    pub(super) serial: u64,
    /// The sizes of the two buffers as the renderer last made them: writes of the same
    /// sizes go into those buffers, others make new ones.
    pub(super) buffer_sizes: (usize, usize),
    /// The buffers were made anew last frame: prepare the material again now. (The
    /// renderer prepares materials and buffers in no set order, so a material prepared
    /// in the frame of a new buffer may still bind the old one.)
    pub(super) rebind: bool,
    pub(super) pick: PickMesh,
    /// What the copy's painted weights were written from (`painted.rs`).
    pub(super) painted: Option<super::painted::Written>,
    /// The buffer holds another net as the previous frame's than as this one's: a frame
    /// without an upload writes this one's there (the lattice has stopped).
    pub(super) moving: bool,
    /// Uploaded in this frame (so not settled by [`upload::settle`](super::upload)).
    pub(super) fresh: bool,
}

/// Keeps each GPU mesh's material in step with the `StandardMaterial` it was made from.
fn follow_base_materials(
    mut events: MessageReader<AssetEvent<StandardMaterial>>,
    targets: Query<&GpuTarget>,
    std_materials: Res<Assets<StandardMaterial>>,
    mut materials: ResMut<Assets<FfdMaterial>>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let modified: Vec<AssetId<StandardMaterial>> = events
        .read()
        .filter_map(|e| match e {
            AssetEvent::Modified { id } => Some(*id),
            _ => None,
        })
        .collect();
    if modified.is_empty() {
        return;
    }
    for target in &targets {
        if modified.contains(&target.base.id())
            && let Some(base) = std_materials.get(&target.base)
            && let Some(material) = materials.get_mut(&target.material)
        {
            material.base = base.clone();
        }
    }
}
