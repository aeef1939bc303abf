// The lattices of the mesh being drawn (its stack), in the mesh's own space (the material's bindings
// 100 and 101; see bevy_ffd::gpu::FfdExtension), and the length of the per-axis arrays. This text is prepended to ffd.wgsl to
// make the module bevy_ffd::deform.
#define_import_path bevy_ffd::deform

// The material's `FfdExtension::terms`, a shader def of its pipeline.
const FFD_MAX_TERMS: u32 = #{FFD_MAX_TERMS};

@group(#{MATERIAL_BIND_GROUP}) @binding(100) var<storage, read> ffd_stack: FfdStack;
@group(#{MATERIAL_BIND_GROUP}) @binding(101) var<storage, read> ffd_control: array<vec4<f32>>;

