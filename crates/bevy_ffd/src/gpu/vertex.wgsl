// The forward vertex shader of bevy_ffd's StandardMaterial extension: Bevy's mesh vertex
// shader (bevy_pbr/render/mesh.wgsl) with the rest vertex deformed by the lattice
// (bevy_ffd::mesh_vertex, shared with prepass.wgsl). Skinned and morphed meshes stay on
// the CPU path (FfdGpuPlugin does not hand them over), so neither is handled here.
#import bevy_pbr::{
    mesh_functions,
    forward_io::{Vertex, VertexOutput},
    view_transformations::position_world_to_clip,
}
#import bevy_ffd::mesh_vertex::{ffd_world_vertex, ffd_world_normal, ffd_world_tangent}

@vertex
fn vertex(vertex: Vertex) -> VertexOutput {
    var out: VertexOutput;
    let v = ffd_world_vertex(vertex.position, vertex.instance_index);

#ifdef VERTEX_NORMALS
    out.world_normal = ffd_world_normal(v, vertex.normal, vertex.instance_index);
#endif

    out.world_position = v.world_position;
    out.position = position_world_to_clip(out.world_position.xyz);

#ifdef VERTEX_UVS_A
    out.uv = vertex.uv;
#endif
#ifdef VERTEX_UVS_B
    out.uv_b = vertex.uv_b;
#endif

#ifdef VERTEX_TANGENTS
    out.world_tangent = ffd_world_tangent(v, vertex.tangent, vertex.instance_index);
#endif

#ifdef VERTEX_COLORS
    out.color = vertex.color;
#endif

#ifdef VERTEX_OUTPUT_INSTANCE_INDEX
    out.instance_index = vertex.instance_index;
#endif

#ifdef VISIBILITY_RANGE_DITHER
    out.visibility_range_dither = mesh_functions::get_visibility_range_dither_level(
        vertex.instance_index, v.world_from_local[3]);
#endif

    return out;
}
