// The step both vertex shaders of bevy_ffd's StandardMaterial extension share (the
// forward one, vertex.wgsl, and the prepass one, prepass.wgsl): the rest vertex deformed
// in mesh space by the mesh's lattices (its stack of layers), before the model matrix, exactly as the CPU path
// writes it into its copy (X' by eq. 3, n' ∝ cof(J)·n, t' ∝ J·t), then taken to world
// space. The two shaders differ only in which of Bevy's outputs they fill.
#define_import_path bevy_ffd::mesh_vertex

#import bevy_pbr::mesh_functions
#import bevy_ffd::deform::{ffd_deform_stack, ffd_normal, ffd_tangent}

struct FfdWorldVertex {
    world_from_local: mat4x4<f32>,
    // The deformed position in mesh space (motion vectors take it through the previous
    // frame's model matrix).
    local_position: vec3<f32>,
    world_position: vec4<f32>,
    jacobian: mat3x3<f32>,
}

fn ffd_world_vertex(position: vec3<f32>, instance_index: u32) -> FfdWorldVertex {
    let world_from_local = mesh_functions::get_world_from_local(instance_index);
    let deformed = ffd_deform_stack(position);
    var v: FfdWorldVertex;
    v.world_from_local = world_from_local;
    v.local_position = deformed.position;
    v.world_position = mesh_functions::mesh_position_local_to_world(
        world_from_local,
        vec4<f32>(deformed.position, 1.0)
    );
    v.jacobian = deformed.jacobian;
    return v;
}

fn ffd_world_normal(v: FfdWorldVertex, normal: vec3<f32>, instance_index: u32) -> vec3<f32> {
    return mesh_functions::mesh_normal_local_to_world(
        ffd_normal(v.jacobian, normal),
        instance_index
    );
}

fn ffd_world_tangent(v: FfdWorldVertex, tangent: vec4<f32>, instance_index: u32) -> vec4<f32> {
    return mesh_functions::mesh_tangent_local_to_world(
        v.world_from_local,
        ffd_tangent(v.jacobian, tangent),
        instance_index
    );
}
