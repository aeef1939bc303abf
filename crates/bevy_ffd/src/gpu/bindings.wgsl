// The arena of every GPU mesh's lattices (the material's bindings 100 to 103; see
// bevy_ffd::gpu::FfdExtension) and the length of the per-axis arrays. This text is
// prepended to ffd.wgsl to make the module bevy_ffd::deform.
#define_import_path bevy_ffd::deform

// The material's `FfdExtension::terms`, a shader def of its pipeline.
const FFD_MAX_TERMS: u32 = #{FFD_MAX_TERMS};

@group(#{MATERIAL_BIND_GROUP}) @binding(100) var<storage, read> ffd_stacks: array<FfdStack>;
@group(#{MATERIAL_BIND_GROUP}) @binding(101) var<storage, read> ffd_control: array<vec4<f32>>;
@group(#{MATERIAL_BIND_GROUP}) @binding(102) var<storage, read> ffd_layers: array<FfdLayer>;
@group(#{MATERIAL_BIND_GROUP}) @binding(103) var<storage, read> ffd_painted: array<vec4<f32>>;
