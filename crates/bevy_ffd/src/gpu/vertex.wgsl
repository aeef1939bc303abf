// The forward vertex shader of bevy_ffd's StandardMaterial extension: Bevy's mesh vertex
// shader (bevy_pbr/render/mesh.wgsl) with the rest vertex deformed by the lattice
// (bevy_ffd::mesh_vertex, shared with prepass.wgsl), skinned as Bevy's shader skins it
// (before or after the lattice, see mesh_vertex.wgsl), with its morph targets added as
// mesh_vertex.wgsl says.
#import bevy_pbr::{
    mesh_functions,
    skinning,
    forward_io::{Vertex, VertexOutput},
    view_transformations::position_world_to_clip,
}
#import bevy_ffd::mesh_vertex::{
    ffd_morph, ffd_painted_of, ffd_stack_of, ffd_world_vertex, ffd_world_vertex_with, ffd_world_normal, ffd_world_tangent
}

@vertex
fn vertex(
    vertex: Vertex,
    // (Bevy's `Vertex` has the vertex index only with morph targets.)
#ifndef MORPH_TARGETS
    @builtin(vertex_index) ffd_vertex_index: u32,
#endif
) -> VertexOutput {
    var out: VertexOutput;
#ifdef MORPH_TARGETS
    let index = vertex.index;
#else
    let index = ffd_vertex_index;
#endif
    // The vertex's painted mask weights (all 1 for a mesh without painted masks).
    let painted = ffd_painted_of(index, vertex.instance_index);
    let offsets = ffd_morph(index, vertex.instance_index, false);
#ifdef SKINNED
    let v = ffd_world_vertex_with(
        skinning::skin_model(vertex.joint_indices, vertex.joint_weights, vertex.instance_index),
        vertex.position,
        offsets,
        ffd_stack_of(vertex.instance_index),
        painted
    );
#else
    let v = ffd_world_vertex(vertex.position, offsets, painted, vertex.instance_index);
#endif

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
