//! The material GPU-deformed meshes are drawn with: `StandardMaterial` and an extension
//! whose vertex and prepass shaders apply the lattice (`vertex.wgsl`, `prepass.wgsl`).

use bevy::asset::uuid_handle;
use bevy::mesh::MeshVertexBufferLayoutRef;
use bevy::pbr::{
    ExtendedMaterial, MaterialExtension, MaterialExtensionKey, MaterialExtensionPipeline,
};
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_resource::{
    AsBindGroup, RenderPipelineDescriptor, SpecializedMeshPipelineError,
};
use bevy::render::storage::ShaderStorageBuffer;
use bevy::shader::{ShaderDefVal, ShaderRef};

use bevy::ecs::system::SystemParam;

use super::arena::{ArenaBuffers, GpuArena};

/// A `StandardMaterial` drawn on meshes deformed by their lattices in the vertex shader.
/// [`FfdGpuPlugin`](super::FfdGpuPlugin) makes one per `StandardMaterial` and shader
/// variant (`terms`, `after_skinning`) and shares it between every GPU mesh drawn with
/// them (so that Bevy batches their draws), and keeps its `base` in step with the
/// `StandardMaterial`.
pub type FfdMaterial = ExtendedMaterial<StandardMaterial, FfdExtension>;

/// The lattices of every GPU mesh, as the vertex shader reads them: the arena's four
/// buffers (each mesh's row found by its `MeshTag`; see the README's "CPU or GPU?"), and
/// the length of the shader's per-axis arrays.
#[derive(Asset, AsBindGroup, Reflect, Debug, Clone)]
#[bind_group_data(FfdExtensionKey)]
pub struct FfdExtension {
    /// `ffd.wgsl`'s `ffd_stacks`: one `FfdStack` row per mesh
    /// ([`GpuStack::rows`](super::GpuStack::rows), [`GPU_STACK_ROW_BYTES`](super::GPU_STACK_ROW_BYTES)).
    #[storage(100, read_only, visibility(vertex))]
    pub stacks: Handle<ShaderStorageBuffer>,
    /// `ffd_control`: one vec4 per control point.
    #[storage(101, read_only, visibility(vertex))]
    pub control: Handle<ShaderStorageBuffer>,
    /// `ffd_layers`: one `FfdLayer` row per layer
    /// ([`GPU_LAYER_ROW_BYTES`](super::GPU_LAYER_ROW_BYTES)).
    #[storage(102, read_only, visibility(vertex))]
    pub layers: Handle<ShaderStorageBuffer>,
    /// `ffd_painted`: the painted mask weights of meshes with painted masks, two vec4 a
    /// vertex (layer k's in channel k % 4 of the (k / 4)-th), where their stack row says.
    #[storage(103, read_only, visibility(vertex))]
    pub painted: Handle<ShaderStorageBuffer>,
    /// `FFD_MAX_TERMS` ([`GpuLattice::terms`](super::GpuLattice::terms)): each value is
    /// its own pipeline.
    pub terms: u32,
    /// The meshes are skinned and their lattices act after skinning
    /// (`FFD_AFTER_SKINNING`): their rows hold them in world space.
    pub after_skinning: bool,
}

impl Default for FfdExtension {
    fn default() -> Self {
        Self {
            stacks: Handle::default(),
            control: Handle::default(),
            layers: Handle::default(),
            painted: Handle::default(),
            terms: 65, // every lattice fits
            after_skinning: false,
        }
    }
}

/// What an [`FfdExtension`]'s pipelines are specialised on.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FfdExtensionKey {
    /// `FFD_MAX_TERMS`.
    pub terms: u32,
    /// `FFD_AFTER_SKINNING`.
    pub after_skinning: bool,
}

impl From<&FfdExtension> for FfdExtensionKey {
    fn from(extension: &FfdExtension) -> Self {
        Self {
            terms: extension.terms,
            after_skinning: extension.after_skinning,
        }
    }
}

/// What a shared [`FfdMaterial`] is made for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct MaterialKey {
    /// The `StandardMaterial` it draws.
    pub(crate) base: AssetId<StandardMaterial>,
    /// [`FfdExtension::terms`].
    pub(crate) terms: u32,
    /// [`FfdExtension::after_skinning`].
    pub(crate) after_skinning: bool,
}

/// The shared materials, with how many GPU meshes draw each (dropped at none).
#[derive(Resource, Default)]
pub(crate) struct SharedMaterials(HashMap<MaterialKey, (Handle<FfdMaterial>, u32)>);

impl SharedMaterials {
    /// The material for `key` (made from `base`, bound to the arena's `buffers`, where it
    /// is new), counted as drawn by one more mesh.
    pub(crate) fn acquire(
        &mut self,
        key: MaterialKey,
        base: &StandardMaterial,
        buffers: &ArenaBuffers,
        materials: &mut Assets<FfdMaterial>,
    ) -> Handle<FfdMaterial> {
        let (handle, users) = self.0.entry(key).or_insert_with(|| {
            let material = materials.add(FfdMaterial {
                base: base.clone(),
                extension: FfdExtension {
                    stacks: buffers.stacks.clone(),
                    control: buffers.control.clone(),
                    layers: buffers.layers.clone(),
                    painted: buffers.painted.clone(),
                    terms: key.terms,
                    after_skinning: key.after_skinning,
                },
            });
            (material, 0)
        });
        *users += 1;
        handle.clone()
    }

    /// One mesh fewer draws the material for `key`.
    pub(crate) fn release(&mut self, key: MaterialKey) {
        if let Some((_, users)) = self.0.get_mut(&key) {
            *users -= 1;
            if *users == 0 {
                self.0.remove(&key);
            }
        }
    }

    /// A mesh drawn with `held` is to be drawn with the material for `key`: the new
    /// handle, where it changed (`base` is the `StandardMaterial`, for a new material).
    pub(crate) fn retarget(
        &mut self,
        held: &mut (MaterialKey, Handle<FfdMaterial>),
        key: MaterialKey,
        base: &StandardMaterial,
        buffers: &ArenaBuffers,
        materials: &mut Assets<FfdMaterial>,
    ) -> Option<Handle<FfdMaterial>> {
        if held.0 == key {
            return None;
        }
        let handle = self.acquire(key, base, buffers, materials);
        self.release(held.0);
        *held = (key, handle.clone());
        Some(handle)
    }

    /// The `StandardMaterial` `id` changed to `base`: so do the materials made from it.
    pub(crate) fn follow(
        &self,
        id: AssetId<StandardMaterial>,
        base: &StandardMaterial,
        materials: &mut Assets<FfdMaterial>,
    ) {
        for (key, (handle, _)) in &self.0 {
            if key.base == id
                && let Some(material) = materials.get_mut(handle)
            {
                material.base = base.clone();
            }
        }
    }

    /// Marks every shared material changed, so that the renderer prepares it again (its
    /// bind group then binds the arena's buffers as they are now): `Assets::get_mut`
    /// alone queues `AssetEvent::Modified`, which is what prepares a material again.
    pub(crate) fn rebind_all(&self, materials: &mut Assets<FfdMaterial>) {
        for (handle, _) in self.0.values() {
            let _ = materials.get_mut(handle);
        }
    }
}

/// What changing a GPU mesh's shared material needs (and uploads, which write the arena).
#[derive(SystemParam)]
pub(crate) struct MaterialAssets<'w> {
    std_materials: Res<'w, Assets<StandardMaterial>>,
    pub(crate) materials: ResMut<'w, Assets<FfdMaterial>>,
    pub(crate) shared: ResMut<'w, SharedMaterials>,
    pub(crate) arena: ResMut<'w, GpuArena>,
    pub(crate) buffers: ResMut<'w, Assets<ShaderStorageBuffer>>,
}

impl MaterialAssets<'_> {
    /// Whether the `StandardMaterial` `base` is loaded.
    pub(crate) fn has_base(&self, base: &Handle<StandardMaterial>) -> bool {
        self.std_materials.contains(base)
    }

    /// The shared material for `key` made from `base` (see [`SharedMaterials::acquire`]),
    /// counted as drawn by one more mesh; `None` while `base` is loading.
    pub(crate) fn acquire(
        &mut self,
        key: MaterialKey,
        base: &Handle<StandardMaterial>,
    ) -> Option<Handle<FfdMaterial>> {
        let buffers = self.arena.buffers(&mut self.buffers);
        let base = self.std_materials.get(base)?;
        Some(
            self.shared
                .acquire(key, base, &buffers, &mut self.materials),
        )
    }

    /// Draws `entity` (drawn with `held`, made from `base`) with the shared material for
    /// `key` from now on.
    pub(crate) fn retarget(
        &mut self,
        commands: &mut Commands,
        entity: Entity,
        held: &mut (MaterialKey, Handle<FfdMaterial>),
        base: &Handle<StandardMaterial>,
        key: MaterialKey,
    ) {
        let buffers = self.arena.buffers(&mut self.buffers);
        let fallback;
        let base = match self.std_materials.get(base) {
            Some(base) => base,
            None => {
                // (Removed meanwhile: drawn with the default until it comes back.)
                fallback = StandardMaterial::default();
                &fallback
            }
        };
        if let Some(material) = self
            .shared
            .retarget(held, key, base, &buffers, &mut self.materials)
        {
            commands.entity(entity).try_insert(MeshMaterial3d(material));
        }
    }
}

/// `bevy_ffd::deform`: the material's lattice bindings and `ffd.wgsl`.
pub(crate) const DEFORM_SHADER: Handle<Shader> =
    uuid_handle!("5d1c0a3e-8f7b-4c52-9a61-3f0e2b7d9c14");
/// `bevy_ffd::mesh_vertex`: the deformed vertex in world space, for both vertex shaders.
const MESH_VERTEX_SHADER: Handle<Shader> = uuid_handle!("3b8e6f21-7a4d-4c9e-b2f5-61d0c8a7e954");
const VERTEX_SHADER: Handle<Shader> = uuid_handle!("a4e9d2b7-1c38-4f6a-8e05-7b2c9d1f3a60");
const PREPASS_SHADER: Handle<Shader> = uuid_handle!("c7f13b58-2d94-4e0a-b6c1-9e8a5f2d4b37");

impl MaterialExtension for FfdExtension {
    fn vertex_shader() -> ShaderRef {
        VERTEX_SHADER.into()
    }

    fn prepass_vertex_shader() -> ShaderRef {
        PREPASS_SHADER.into()
    }

    fn deferred_vertex_shader() -> ShaderRef {
        PREPASS_SHADER.into()
    }

    fn specialize(
        _pipeline: &MaterialExtensionPipeline,
        descriptor: &mut RenderPipelineDescriptor,
        _layout: &MeshVertexBufferLayoutRef,
        key: MaterialExtensionKey<Self>,
    ) -> Result<(), SpecializedMeshPipelineError> {
        // The forward, prepass and shadow pipelines all import bevy_ffd::deform.
        descriptor.vertex.shader_defs.push(ShaderDefVal::UInt(
            "FFD_MAX_TERMS".into(),
            key.bind_group_data.terms,
        ));
        if key.bind_group_data.after_skinning {
            descriptor
                .vertex
                .shader_defs
                .push("FFD_AFTER_SKINNING".into());
        }
        Ok(())
    }
}

/// Puts the four shaders into `Assets<Shader>` (the renderer resolves
/// `#import bevy_ffd::deform` from there).
pub(crate) fn add_shaders(shaders: &mut Assets<Shader>) {
    let sources = [
        (
            &DEFORM_SHADER,
            Shader::from_wgsl(
                concat!(include_str!("bindings.wgsl"), include_str!("ffd.wgsl")), // = MATERIAL_BINDINGS_WGSL + FFD_WGSL
                "bevy_ffd/gpu/deform.wgsl",
            ),
        ),
        (
            &MESH_VERTEX_SHADER,
            Shader::from_wgsl(
                include_str!("mesh_vertex.wgsl"),
                "bevy_ffd/gpu/mesh_vertex.wgsl",
            ),
        ),
        (
            &VERTEX_SHADER,
            Shader::from_wgsl(include_str!("vertex.wgsl"), "bevy_ffd/gpu/vertex.wgsl"),
        ),
        (
            &PREPASS_SHADER,
            Shader::from_wgsl(include_str!("prepass.wgsl"), "bevy_ffd/gpu/prepass.wgsl"),
        ),
    ];
    for (handle, shader) in sources {
        // Uuid handles have no generation to mismatch.
        let _ = shaders.insert(handle, shader);
    }
}
