//! The material GPU-deformed meshes are drawn with: `StandardMaterial` and an extension
//! whose vertex and prepass shaders apply the lattice (`vertex.wgsl`, `prepass.wgsl`).

use bevy::asset::uuid_handle;
use bevy::mesh::MeshVertexBufferLayoutRef;
use bevy::pbr::{
    ExtendedMaterial, MaterialExtension, MaterialExtensionKey, MaterialExtensionPipeline,
};
use bevy::prelude::*;
use bevy::render::render_resource::{
    AsBindGroup, RenderPipelineDescriptor, SpecializedMeshPipelineError,
};
use bevy::render::storage::ShaderStorageBuffer;
use bevy::shader::{ShaderDefVal, ShaderRef};

/// A `StandardMaterial` drawn on a mesh deformed by its lattice in the vertex shader.
/// [`FfdGpuPlugin`](super::FfdGpuPlugin) makes one per GPU-deformed mesh from the
/// mesh's own `StandardMaterial`, and keeps its `base` in step with it.
pub type FfdMaterial = ExtendedMaterial<StandardMaterial, FfdExtension>;

/// The lattices of one mesh, as the vertex shader reads them: the two buffers of
/// [`GpuStack`](super::GpuStack), in the mesh's own space, and the length of the
/// shader's per-axis arrays.
#[derive(Asset, AsBindGroup, Reflect, Debug, Clone)]
#[bind_group_data(FfdExtensionKey)]
pub struct FfdExtension {
    /// The `FfdStack` struct of `ffd.wgsl` ([`GpuStack::uniform`](super::GpuStack::uniform)).
    #[storage(100, read_only, visibility(vertex))]
    pub lattice: Handle<ShaderStorageBuffer>,
    /// One vec4 per control point.
    #[storage(101, read_only, visibility(vertex))]
    pub control: Handle<ShaderStorageBuffer>,
    /// `FFD_MAX_TERMS` ([`GpuLattice::terms`](super::GpuLattice::terms)): each value is
    /// its own pipeline.
    pub terms: u32,
    /// The mesh is skinned and its lattices act after skinning (`FFD_AFTER_SKINNING`):
    /// the buffers hold them in world space.
    pub after_skinning: bool,
}

impl Default for FfdExtension {
    fn default() -> Self {
        Self {
            lattice: Handle::default(),
            control: Handle::default(),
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
        layout: &MeshVertexBufferLayoutRef,
        key: MaterialExtensionKey<Self>,
    ) -> Result<(), SpecializedMeshPipelineError> {
        // A mesh with painted masks carries their weights (`ATTRIBUTE_FFD_PAINTED`): read
        // at `PAINTED_LOCATION` from the mesh's one vertex buffer, beside what Bevy's own
        // pipeline reads. (Pipelines are specialised per vertex layout, so no key is
        // needed for it.)
        for (attribute, location, def) in super::PAINTED_ATTRIBUTES {
            if let Ok(extra) = layout
                .0
                .get_layout(&[attribute.at_shader_location(location)])
                && let Some(buffer) = descriptor.vertex.buffers.first_mut()
            {
                buffer.attributes.extend(extra.attributes);
                descriptor.vertex.shader_defs.push(def.into());
            }
        }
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
