//! The material GPU-deformed meshes are drawn with: `StandardMaterial` and an extension
//! whose vertex and prepass shaders apply the lattice (`vertex.wgsl`, `prepass.wgsl`).

use bevy::asset::uuid_handle;
use bevy::pbr::{ExtendedMaterial, MaterialExtension};
use bevy::prelude::*;
use bevy::render::render_resource::AsBindGroup;
use bevy::render::storage::ShaderStorageBuffer;
use bevy::shader::ShaderRef;

/// A `StandardMaterial` drawn on a mesh deformed by its lattice in the vertex shader.
/// [`FfdGpuPlugin`](super::FfdGpuPlugin) makes one per GPU-deformed mesh from the
/// mesh's own `StandardMaterial`, and keeps its `base` in step with it.
pub type FfdMaterial = ExtendedMaterial<StandardMaterial, FfdExtension>;

/// The lattice of one mesh, as the vertex shader reads it: the two buffers of
/// [`GpuLattice`](super::GpuLattice), in the mesh's own space.
#[derive(Asset, AsBindGroup, Reflect, Debug, Clone, Default)]
pub struct FfdExtension {
    /// The `FfdLattice` struct of `ffd.wgsl` (176 bytes).
    #[storage(100, read_only, visibility(vertex))]
    pub lattice: Handle<ShaderStorageBuffer>,
    /// One vec4 per control point.
    #[storage(101, read_only, visibility(vertex))]
    pub control: Handle<ShaderStorageBuffer>,
}

/// `bevy_ffd::deform`: the material's lattice bindings and `ffd.wgsl`.
pub(crate) const DEFORM_SHADER: Handle<Shader> =
    uuid_handle!("5d1c0a3e-8f7b-4c52-9a61-3f0e2b7d9c14");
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
}

/// Puts the three shaders into `Assets<Shader>` (the renderer resolves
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
