//! How a mesh's space and its lattice's space relate.
//!
//! Deformation happens in mesh space with the lattice mapped into it (FFD commutes with
//! affine maps), so what matters is the map from mesh space to lattice space. It is
//! composed from the local `Transform`s up to the nearest common ancestor, not from the
//! two `GlobalTransform`s: moving an ancestor of both then gives *bit for bit* the same
//! map, and a carried mesh is neither re-bound nor re-deformed.

use bevy::ecs::system::SystemParam;
use bevy::math::Affine3A;
use bevy::prelude::*;

use crate::protocol::LayoutId;

/// Reads the hierarchy and local transforms.
#[derive(SystemParam)]
pub(crate) struct Spaces<'w, 's> {
    parents: Query<'w, 's, &'static ChildOf>,
    transforms: Query<'w, 's, &'static Transform>,
}

impl Spaces<'_, '_> {
    /// The ancestors of `e`, starting with `e` itself.
    fn chain(&self, e: Entity) -> Vec<Entity> {
        let mut out = vec![e];
        let mut at = e;
        while let Ok(p) = self.parents.get(at) {
            at = p.parent();
            if out.contains(&at) {
                break; // a cycle: Bevy refuses these, but never loop on user data
            }
            out.push(at);
        }
        out
    }

    /// `e`'s transform relative to its ancestor `chain[upto]` (the whole chain if
    /// `upto` is the length): the product of the local transforms in between.
    fn relative(&self, chain: &[Entity], upto: usize) -> Affine3A {
        chain[..upto]
            .iter()
            .rev()
            .fold(Affine3A::IDENTITY, |acc, e| {
                let local = self
                    .transforms
                    .get(*e)
                    .map_or(Affine3A::IDENTITY, |t| t.compute_affine());
                acc * local
            })
    }

    /// The new map from `mesh`'s space to `lattice`'s space when what was built for
    /// `built` (a layout and such a map) no longer holds: the layout is now `layout`, or
    /// the mesh moved in its lattice (`moved`: a `GlobalTransform` of either changed and
    /// the map is not the same). `None` while it holds, as for a mesh moved together with
    /// its lattice.
    pub(crate) fn new_placement(
        &self,
        built: Option<(LayoutId, Affine3A)>,
        layout: LayoutId,
        moved: bool,
        mesh: Entity,
        lattice: Entity,
    ) -> Option<Affine3A> {
        let layout_same = built.is_some_and(|(l, _)| l == layout);
        if layout_same && !moved {
            return None;
        }
        let mesh_to_lattice = self.mesh_to_lattice(mesh, lattice);
        if layout_same && built.is_some_and(|(_, m)| m == mesh_to_lattice) {
            return None;
        }
        Some(mesh_to_lattice)
    }

    /// The map from `mesh`'s space to `lattice`'s space.
    pub(crate) fn mesh_to_lattice(&self, mesh: Entity, lattice: Entity) -> Affine3A {
        let m = self.chain(mesh);
        let l = self.chain(lattice);
        // Nearest common ancestor, if any (else both are relative to the world).
        let (mi, li) = m
            .iter()
            .enumerate()
            .find_map(|(mi, e)| l.iter().position(|x| x == e).map(|li| (mi, li)))
            .unwrap_or((m.len(), l.len()));
        let mesh_in_common = self.relative(&m, mi);
        let lattice_in_common = self.relative(&l, li);
        lattice_in_common.inverse() * mesh_in_common
    }
}
