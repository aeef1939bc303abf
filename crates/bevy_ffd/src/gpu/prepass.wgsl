// The prepass vertex shader of bevy_ffd's StandardMaterial extension (depth, normal and
// motion-vector prepasses, and shadow maps): Bevy's prepass vertex shader
// (bevy_pbr/prepass/prepass.wgsl) with the same deformed vertex as vertex.wgsl
// (bevy_ffd::mesh_vertex), so shadows and depth match the lit surface exactly. Motion
// vectors see the mesh's, the skeleton's (the previous joints), the morphs' (the
// previous weights) and the lattice's own motion: the previous position is the rest
// vertex deformed by the previous frame's lattices (kept after this frame's in the
// control buffer, `ffd_deform_stack_previous`), with the previous morph offsets, posed
// by the previous matrices.
#import bevy_pbr::{
    mesh_functions,
    skinning,
    prepass_io::{Vertex, VertexOutput},
    view_transformations::position_world_to_clip,
}
#import bevy_ffd::mesh_vertex::{
    ffd_morph, ffd_painted_of, ffd_stack_of, ffd_world_position, ffd_world_vertex, ffd_world_vertex_with, ffd_world_normal,
    ffd_world_tangent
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
#ifdef SKINNED
#ifdef HAS_PREVIOUS_SKIN
    let previous_world_from_local = skinning::skin_prev_model(
        vertex.joint_indices,
        vertex.joint_weights,
        vertex.instance_index
    );
#else
    let previous_world_from_local = v.world_from_local;
#endif
#else
    let previous_world_from_local =
        mesh_functions::get_previous_world_from_local(vertex.instance_index);
#endif
    // The previous frame's morph offsets, posed or placed by the previous matrices and
    // deformed by the previous lattices, in the order this frame's are (mesh_vertex.wgsl).
    let previous_offsets = ffd_morph(index, vertex.instance_index, true);
    out.previous_world_position = vec4<f32>(
        ffd_world_position(
            previous_world_from_local,
            vertex.position,
            previous_offsets.position,
            ffd_stack_of(vertex.instance_index),
            painted,
            true
        ).position,
        1.0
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
