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
//
// Morph targets (MORPH_TARGETS): their offsets Δ = Σ wₖ·Δₖ (Bevy's morph_vertex) are read
// once per vertex into `FfdWorldVertex::offsets`. Before skinning they are added to the
// deformed vertex, unbent: F(X) + Δ, cof(J)·n + Δn, J·t + Δt, exactly what Bevy's own
// shader adds to the CPU path's copy (which holds F(X)). After skinning they are added
// to the bind pose first, as Bevy's shader does, and the lattice deforms what that
// poses: F(skin(X + Δ)). (The CPU path cannot skin morphs: there, after skinning is
// refused for a morphed mesh, `SkinError::Morphed`.)
#define_import_path bevy_ffd::mesh_vertex

#import bevy_pbr::mesh_functions
#ifdef SKINNED
#import bevy_pbr::skinning
#endif
#import bevy_pbr::mesh_bindings::mesh
#ifdef MORPH_TARGETS
#import bevy_pbr::morph
#endif
#import bevy_ffd::deform::{
    FfdPoint, ffd_deform_stack, ffd_deform_stack_previous, ffd_normal, ffd_tangent, ffd_painted,
    ffd_stacks
}

// What a vertex's morph targets add to it: Σ wₖ·Δₖ for its position, normal and tangent
// (zero without morph targets).
struct FfdMorph {
    position: vec3<f32>,
    normal: vec3<f32>,
    tangent: vec3<f32>,
}

// The morph offsets of vertex `index` (the builtin vertex index) of the mesh drawn by
// `instance_index`, with this frame's weights, or the previous frame's where `previous`
// (and Bevy keeps them: HAS_PREVIOUS_MORPH). Bevy's morph_vertex, one owner for both
// shaders.
fn ffd_morph(index: u32, instance_index: u32, previous: bool) -> FfdMorph {
    var m = FfdMorph(vec3(0.0), vec3(0.0), vec3(0.0));
#ifdef MORPH_TARGETS
    // The index within this mesh (its vertices sit in a slab shared with other meshes).
    let i = index - mesh[instance_index].first_vertex_index;
    for (var k = 0u; k < morph::layer_count(); k++) {
        var w = morph::weight_at(k);
#ifdef HAS_PREVIOUS_MORPH
        if previous {
            w = morph::prev_weight_at(k);
        }
#endif
        if w == 0.0 {
            continue;
        }
        m.position += w * morph::morph(i, morph::position_offset, k);
        m.normal += w * morph::morph(i, morph::normal_offset, k);
        m.tangent += w * morph::morph(i, morph::tangent_offset, k);
    }
#endif
    return m;
}

// The mesh's row in the arena: its `MeshTag`, which bevy_ffd gives every GPU mesh (so a
// game must not tag one itself).
fn ffd_stack_of(instance_index: u32) -> u32 {
    return mesh_functions::get_tag(instance_index);
}

// The painted mask weights of vertex `index` (the builtin vertex index) of the mesh drawn
// by `instance_index`: layer k's in channel k % 4 of entry k / 4, from the arena's
// `ffd_painted` where the mesh's stack row says its range starts (its fourth word, plus
// one), or 1 for a mesh without painted masks (bevy_ffd::gpu, arena.rs).
fn ffd_painted_of(index: u32, instance_index: u32) -> array<vec4<f32>, 2> {
    let at = ffd_stacks[ffd_stack_of(instance_index)].header.w;
    if at == 0u {
        return array<vec4<f32>, 2>(vec4(1.0), vec4(1.0));
    }
    // The index within this mesh (its vertices sit in a slab shared with other meshes).
    let i = at - 1u + 2u * (index - mesh[instance_index].first_vertex_index);
    return array<vec4<f32>, 2>(ffd_painted[i], ffd_painted[i + 1u]);
}

struct FfdWorldVertex {
    world_from_local: mat4x4<f32>,
    world_position: vec4<f32>,
    jacobian: mat3x3<f32>,
    offsets: FfdMorph,
}

// The stack at x, with this frame's lattices or the previous frame's.
fn ffd_stack_at(
    stack: u32,
    x: vec3<f32>,
    painted: array<vec4<f32>, 2>,
    previous: bool
) -> FfdPoint {
    if previous {
        return ffd_deform_stack_previous(stack, x, painted);
    }
    return ffd_deform_stack(stack, x, painted);
}

// The rest vertex `position` with its morph offset `offset`, deformed by the stack and
// drawn with `world_from_local` (see above); `stack` and `painted`: the mesh's stack and
// the vertex's painted mask weights (`ffd_deform_stack`). `previous`: by the previous frame's lattices (motion vectors).
fn ffd_world_position(
    world_from_local: mat4x4<f32>,
    position: vec3<f32>,
    offset: vec3<f32>,
    stack: u32,
    painted: array<vec4<f32>, 2>,
    previous: bool
) -> FfdPoint {
#ifdef FFD_AFTER_SKINNING
    let posed = mesh_functions::mesh_position_local_to_world(
        world_from_local,
        vec4<f32>(position + offset, 1.0)
    );
    var deformed = ffd_stack_at(stack, posed.xyz, painted, previous);
#else
    var deformed = ffd_stack_at(stack, position, painted, previous);
    deformed.position = mesh_functions::mesh_position_local_to_world(
        world_from_local,
        vec4<f32>(deformed.position + offset, 1.0)
    ).xyz;
#endif
    return deformed;
}

// The deformed vertex drawn with `world_from_local` (see above); `stack` and `painted`:
// the mesh's stack and the vertex's painted mask weights (`ffd_deform_stack`); `offsets`: its morph offsets (`ffd_morph`).
fn ffd_world_vertex_with(
    world_from_local: mat4x4<f32>,
    position: vec3<f32>,
    offsets: FfdMorph,
    stack: u32,
    painted: array<vec4<f32>, 2>
) -> FfdWorldVertex {
    var v: FfdWorldVertex;
    v.world_from_local = world_from_local;
    v.offsets = offsets;
    let deformed =
        ffd_world_position(world_from_local, position, offsets.position, stack, painted, false);
    v.world_position = vec4<f32>(deformed.position, 1.0);
    v.jacobian = deformed.jacobian;
    return v;
}

// The deformed vertex of an unskinned mesh, drawn with its model matrix.
fn ffd_world_vertex(
    position: vec3<f32>,
    offsets: FfdMorph,
    painted: array<vec4<f32>, 2>,
    instance_index: u32
) -> FfdWorldVertex {
    return ffd_world_vertex_with(
        mesh_functions::get_world_from_local(instance_index),
        position,
        offsets,
        ffd_stack_of(instance_index),
        painted
    );
}

fn ffd_world_normal(v: FfdWorldVertex, normal: vec3<f32>, instance_index: u32) -> vec3<f32> {
#ifdef SKINNED
#ifdef FFD_AFTER_SKINNING
    return ffd_normal(
        v.jacobian,
        skinning::skin_normals(v.world_from_local, normal + v.offsets.normal)
    );
#else
    return skinning::skin_normals(
        v.world_from_local,
        ffd_normal(v.jacobian, normal) + v.offsets.normal
    );
#endif
#else
    return mesh_functions::mesh_normal_local_to_world(
        ffd_normal(v.jacobian, normal) + v.offsets.normal,
        instance_index
    );
#endif
}

fn ffd_world_tangent(v: FfdWorldVertex, tangent: vec4<f32>, instance_index: u32) -> vec4<f32> {
    let dt = vec4<f32>(v.offsets.tangent, 0.0);
#ifdef FFD_AFTER_SKINNING
    return ffd_tangent(
        v.jacobian,
        mesh_functions::mesh_tangent_local_to_world(
            v.world_from_local,
            tangent + dt,
            instance_index
        )
    );
#else
    return mesh_functions::mesh_tangent_local_to_world(
        v.world_from_local,
        ffd_tangent(v.jacobian, tangent) + dt,
        instance_index
    );
#endif
}
