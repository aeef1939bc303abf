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
