// The prepass vertex shader of bevy_ffd's StandardMaterial extension (depth, normal and
// motion-vector prepasses, and shadow maps): Bevy's prepass vertex shader
// (bevy_pbr/prepass/prepass.wgsl) with the same deformed vertex as vertex.wgsl
// (bevy_ffd::mesh_vertex), so shadows
// and depth match the lit surface exactly. Motion vectors see the mesh's motion, not the
// lattice's (the previous frame's lattice is not kept).
#import bevy_pbr::{
    mesh_functions,
    prepass_io::{Vertex, VertexOutput},
    view_transformations::position_world_to_clip,
}
#import bevy_ffd::mesh_vertex::{ffd_world_vertex, ffd_world_normal, ffd_world_tangent}

@vertex
fn vertex(vertex: Vertex) -> VertexOutput {
    var out: VertexOutput;
    let v = ffd_world_vertex(vertex.position, vertex.instance_index);

    out.world_position = v.world_position;
    out.position = position_world_to_clip(out.world_position.xyz);
#ifdef UNCLIPPED_DEPTH_ORTHO_EMULATION
    out.unclipped_depth = out.position.z;
    out.position.z = min(out.position.z, 1.0);
#endif

#ifdef VERTEX_UVS_A
    out.uv = vertex.uv;
#endif
#ifdef VERTEX_UVS_B
    out.uv_b = vertex.uv_b;
#endif

#ifdef NORMAL_PREPASS_OR_DEFERRED_PREPASS
#ifdef VERTEX_NORMALS
    out.world_normal = ffd_world_normal(v, vertex.normal, vertex.instance_index);
#endif
#ifdef VERTEX_TANGENTS
    out.world_tangent = ffd_world_tangent(v, vertex.tangent, vertex.instance_index);
#endif
#endif

#ifdef VERTEX_COLORS
    out.color = vertex.color;
#endif

#ifdef MOTION_VECTOR_PREPASS
    let previous_world_from_local =
        mesh_functions::get_previous_world_from_local(vertex.instance_index);
    out.previous_world_position = mesh_functions::mesh_position_local_to_world(
        previous_world_from_local,
        vec4<f32>(v.local_position, 1.0)
    );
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
