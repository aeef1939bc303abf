//! [`FfdVertexSocket`]: riding what a mesh shows at one of its vertices, through its mask,
//! its layers and their strengths, as the copy shows it.
//!
//! Reads: the socket's parent's `FfdMeshState` (and `StackState`), [`FfdSocketScale`].
//! Writes: the socket's `Transform` (in the mesh entity's space, its parent) and the
//! `GlobalTransform`s of the socket and everything below it. Only in frames where the
//! mesh's state or the socket changed.

use bevy::prelude::*;

use super::{FfdSocketScale, SocketRest, propagate, ride};
use crate::FfdMeshState;
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::stack::{StackState, shown_at};

/// Makes an entity ride vertex `vertex` of a bound mesh as the mesh shows it: put it on a
/// child of the mesh entity. Whenever the mesh is deformed, the plugin sets the entity's
/// `Transform` to translation X'(vertex), where the deformed copy has that vertex (through
/// the mesh's masks, layers and strengths), and rotation R·(its rotation when the socket
/// was added), R the rotation of the polar decomposition of the composed Jacobian there
/// ([`ffd_core::polar_rotation`]); with [`FfdSocketScale`], scale by (det J)^(1/3).
/// Unlike [`FfdSocket`](crate::FfdSocket), which rides one lattice at a point of its
/// space, this follows what the mesh shows.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ffd::prelude::*;
/// # use bevy_ffd::FfdVertexSocket;
/// # fn spawn(mut commands: Commands, mesh: Entity, badge: Handle<Scene>) {
/// // A badge on vertex 40 of a masked, layered mesh.
/// commands.spawn((FfdVertexSocket { vertex: 40 }, ChildOf(mesh), SceneRoot(badge)));
/// # }
/// ```
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Eq)]
#[reflect(Component, Debug, Clone, PartialEq)]
pub struct FfdVertexSocket {
    /// The vertex (an index into the mesh's vertex attributes).
    pub vertex: u32,
}

/// Moves the vertex sockets whose mesh was deformed (or whose settings changed).
pub(crate) fn follow_vertices(
    mut sockets: Query<(
        Entity,
        Ref<FfdVertexSocket>,
        &SocketRest,
        &mut Transform,
        &mut GlobalTransform,
        &ChildOf,
        Option<&Children>,
        Has<FfdSocketScale>,
    )>,
    meshes: Query<(Ref<FfdMeshState>, Option<&StackState>)>,
    mut below: Query<
        (&Transform, &mut GlobalTransform, Option<&Children>),
        Without<FfdVertexSocket>,
    >,
    mut problems: ResMut<FfdProblems>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    for (entity, socket, rest, mut transform, mut global, parent, children, scales) in &mut sockets
    {
        let mesh = parent.parent();
        let Ok((state, stack)) = meshes.get(mesh) else {
            continue; // not bound (yet): it stays where it is
        };
        if !(state.is_changed() || socket.is_changed()) {
            continue;
        }
        let vertex = socket.vertex;
        if vertex as usize >= state.vertex_count() {
            problems.raise(
                entity,
                Problem::SocketVertexMissing {
                    vertex,
                    count: state.vertex_count(),
                },
            );
            continue;
        }
        problems.clear(entity, ProblemKind::SocketVertexMissing);
        let Some((p, j)) = shown_at(&state, stack, vertex as usize) else {
            continue; // not placed yet
        };
        let next = ride(p, j, rest.rotation, rest.scale, scales, &transform);
        if *transform != next {
            *transform = next;
        }
        let Ok(mesh_global) = below.get(mesh).map(|(_, g, _)| *g) else {
            continue;
        };
        *global = mesh_global.mul_transform(next);
        if let Some(children) = children {
            propagate(*global, children, &mut below);
        }
    }
}
