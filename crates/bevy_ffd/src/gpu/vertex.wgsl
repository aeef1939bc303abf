// The forward vertex shader of bevy_ffd's StandardMaterial extension: Bevy's mesh vertex
// shader (bevy_pbr/render/mesh.wgsl) with the free-form deformation applied to the rest
// vertex in mesh space, before the model matrix, exactly as the CPU path writes it into
// its copy: X' by eq. (3), n' ∝ cof(J)·n, t' ∝ J·t. Skinned and morphed meshes stay on
// the CPU path (FfdGpuPlugin does not hand them over), so neither is handled here.
#import bevy_pbr::{
    mesh_functions,
    forward_io::{Vertex, VertexOutput},
    view_transformations::position_world_to_clip,
}
#import bevy_ffd::deform::{ffd_deform, ffd_normal, ffd_tangent, ffd_lattice}

@vertex
fn vertex(vertex: Vertex) -> VertexOutput {
    var out: VertexOutput;
    let world_from_local = mesh_functions::get_world_from_local(vertex.instance_index);
    let deformed = ffd_deform(ffd_lattice, vertex.position);

#ifdef VERTEX_NORMALS
    out.world_normal = mesh_functions::mesh_normal_local_to_world(
        ffd_normal(deformed.jacobian, vertex.normal),
        vertex.instance_index
    );
#endif

    out.world_position = mesh_functions::mesh_position_local_to_world(
        world_from_local,
        vec4<f32>(deformed.position, 1.0)
    );
    out.position = position_world_to_clip(out.world_position.xyz);

#ifdef VERTEX_UVS_A
    out.uv = vertex.uv;
#endif
#ifdef VERTEX_UVS_B
    out.uv_b = vertex.uv_b;
#endif

#ifdef VERTEX_TANGENTS
    out.world_tangent = mesh_functions::mesh_tangent_local_to_world(
        world_from_local,
        ffd_tangent(deformed.jacobian, vertex.tangent),
        vertex.instance_index
    );
#endif

#ifdef VERTEX_COLORS
    out.color = vertex.color;
#endif

#ifdef VERTEX_OUTPUT_INSTANCE_INDEX
    out.instance_index = vertex.instance_index;
#endif

#ifdef VISIBILITY_RANGE_DITHER
    out.visibility_range_dither = mesh_functions::get_visibility_range_dither_level(
        vertex.instance_index, world_from_local[3]);
#endif

    return out;
}
