// The step both vertex shaders of bevy_ffd's StandardMaterial extension share (the
// forward one, vertex.wgsl, and the prepass one, prepass.wgsl): the rest vertex deformed
// by the mesh's lattices (its stack of layers) exactly as the CPU path writes it into its
// copy (X' by eq. 3, n' ∝ cof(J)·n, t' ∝ J·t), then taken to world space. The two
// shaders differ only in which of Bevy's outputs they fill.
//
// `world_from_local` is what Bevy's own mesh shader would draw the vertex with: the
// mesh's model matrix, or for a skinned mesh the blend of its joint matrices
// (skinning::skin_model). Before skinning (the default) the lattice is in mesh space and
// deforms the bind pose, which the blend then poses; after skinning (FFD_AFTER_SKINNING,
// skinned meshes only) the lattice is uploaded in world space and deforms the posed
// vertex, with the normal skinned first (Bevy's skin_normals) and then taken through
// cof(J), the tangent likewise through J.
#define_import_path bevy_ffd::mesh_vertex

#import bevy_pbr::mesh_functions
#ifdef SKINNED
#import bevy_pbr::skinning
#endif
#import bevy_ffd::deform::{ffd_deform_stack, ffd_normal, ffd_tangent}

struct FfdWorldVertex {
    world_from_local: mat4x4<f32>,
    world_position: vec4<f32>,
    jacobian: mat3x3<f32>,
}

// The deformed vertex drawn with `world_from_local` (see above); `painted`: its painted
// mask weights (`ffd_deform_stack`).
fn ffd_world_vertex_with(
    world_from_local: mat4x4<f32>,
    position: vec3<f32>,
    painted: array<vec4<f32>, 2>
) -> FfdWorldVertex {
    var v: FfdWorldVertex;
    v.world_from_local = world_from_local;
#ifdef FFD_AFTER_SKINNING
    let posed = mesh_functions::mesh_position_local_to_world(
        world_from_local,
        vec4<f32>(position, 1.0)
    );
    let deformed = ffd_deform_stack(posed.xyz, painted);
    v.world_position = vec4<f32>(deformed.position, 1.0);
#else
    let deformed = ffd_deform_stack(position, painted);
    v.world_position = mesh_functions::mesh_position_local_to_world(
        world_from_local,
        vec4<f32>(deformed.position, 1.0)
    );
#endif
    v.jacobian = deformed.jacobian;
    return v;
}

// The deformed vertex of an unskinned mesh, drawn with its model matrix.
fn ffd_world_vertex(
    position: vec3<f32>,
    painted: array<vec4<f32>, 2>,
    instance_index: u32
) -> FfdWorldVertex {
    return ffd_world_vertex_with(
        mesh_functions::get_world_from_local(instance_index),
        position,
        painted
    );
}

fn ffd_world_normal(v: FfdWorldVertex, normal: vec3<f32>, instance_index: u32) -> vec3<f32> {
#ifdef SKINNED
#ifdef FFD_AFTER_SKINNING
    return ffd_normal(v.jacobian, skinning::skin_normals(v.world_from_local, normal));
#else
    return skinning::skin_normals(v.world_from_local, ffd_normal(v.jacobian, normal));
#endif
#else
    return mesh_functions::mesh_normal_local_to_world(
        ffd_normal(v.jacobian, normal),
        instance_index
    );
#endif
}

fn ffd_world_tangent(v: FfdWorldVertex, tangent: vec4<f32>, instance_index: u32) -> vec4<f32> {
#ifdef FFD_AFTER_SKINNING
    return ffd_tangent(
        v.jacobian,
        mesh_functions::mesh_tangent_local_to_world(v.world_from_local, tangent, instance_index)
    );
#else
    return mesh_functions::mesh_tangent_local_to_world(
        v.world_from_local,
        ffd_tangent(v.jacobian, tangent),
        instance_index
    );
#endif
}
