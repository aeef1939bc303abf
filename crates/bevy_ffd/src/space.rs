//! How a mesh's space and its lattice's space relate: [`Placement`], "this mesh in that
//! lattice", the one thing the CPU path, the GPU path and picking deform with.
//!
//! Deformation happens in mesh space with the lattice mapped into it (FFD commutes with
//! affine maps), so what matters is the map from mesh space to lattice space. It is
//! composed from the local `Transform`s up to the nearest common ancestor, not from the
//! two `GlobalTransform`s: moving an ancestor of both then gives *bit for bit* the same
//! map, and a carried mesh is neither re-bound nor re-deformed.

use std::sync::Arc;

use bevy::ecs::system::SystemParam;
use bevy::math::Affine3A;
use bevy::prelude::*;
use ffd_core::{Binding, FfdError, Frame, Lattice, Layout};

use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::shape::{LatticeShape, ShapeChange, ShapeVersion};

/// A mesh placed in its lattice: the lattice's layout seen from mesh space, and, made
/// when first asked for, the binding of the mesh's rest vertices to it.
pub(crate) struct Placement {
    /// The lattice-space layout this was made for (held, so the pointer stays unique).
    layout: Arc<Layout>,
    /// Mesh space → lattice space.
    mesh_to_lattice: Affine3A,
    /// "Mesh space" was the world (a mesh deformed after skinning in the vertex shaders).
    in_world: bool,
    /// The lattice mapped into mesh space; its control points are brought up to date by
    /// [`Placement::refresh`].
    lattice: Lattice,
    /// How much of `lattice`'s deformation the mesh shows ([`Effective::blend`](crate::shape::Effective::blend)).
    blend: f32,
    /// The version `lattice`'s control points show (none before the first refresh).
    refreshed: Option<ShapeVersion>,
    /// The rest vertices bound to `lattice`'s layout, or why they cannot be: made once
    /// per placement (a mesh that cannot be bound is not tried again every frame).
    binding: Option<Result<Binding, FfdError>>,
    /// The points bound are the same vertices, moved: bound again on next use
    /// (`Binding::rebind`).
    moved: bool,
}

impl Placement {
    /// Brings `placement` up to date with `shape`'s layout and the place of `mesh` in
    /// `lattice`: true when it was made anew (everything computed with the old one is
    /// stale), false when it still holds, as for a mesh moved together with its lattice.
    /// `moved`: a `GlobalTransform` of either changed since the last call.
    ///
    /// On an error the placement is dropped, so the next call tries again.
    /// [`Placement::update`] that says what happened on the mesh: `BadPlacement` raised
    /// when it cannot be placed (`None`), cleared when it is placed anew (`Some(true)`).
    /// The one place a mesh or a layer is placed, for the CPU path, stacks and the GPU
    /// path alike.
    pub(crate) fn place(
        placement: &mut Option<Self>,
        shape: &LatticeShape,
        moved: bool,
        spaces: &Spaces,
        mesh: Entity,
        lattice: Entity,
        problems: &mut FfdProblems,
    ) -> Option<bool> {
        match Self::update(placement, shape, moved, spaces, mesh, lattice) {
            Ok(anew) => {
                if anew {
                    problems.clear(mesh, ProblemKind::BadPlacement);
                }
                Some(anew)
            }
            Err(e) => {
                problems.raise(mesh, Problem::BadPlacement(e));
                None
            }
        }
    }

    pub(crate) fn update(
        placement: &mut Option<Self>,
        shape: &LatticeShape,
        moved: bool,
        spaces: &Spaces,
        mesh: Entity,
        lattice: Entity,
    ) -> Result<bool, FfdError> {
        let layout = shape.control.layout();
        let in_world = spaces.in_world.contains(mesh);
        let same_layout = placement
            .as_ref()
            .is_some_and(|p| Arc::ptr_eq(&p.layout, layout) && p.in_world == in_world);
        if same_layout && !moved {
            return Ok(false);
        }
        let mesh_to_lattice = spaces.mesh_to_lattice(mesh, lattice);
        if same_layout && placement.as_ref().map(|p| p.mesh_to_lattice) == Some(mesh_to_lattice) {
            return Ok(false);
        }
        // Dropped first, so that an error below (`?`) leaves none: the next call retries.
        *placement = None;
        *placement = Some(Self {
            lattice: mesh_space_lattice(&shape.effective.lattice, mesh_to_lattice)?,
            blend: shape.effective.blend,
            refreshed: None,
            layout: layout.clone(),
            mesh_to_lattice,
            in_world,
            binding: None,
            moved: false,
        });
        Ok(true)
    }

    /// True if this placement was made for `layout` (the same one, not an equal one).
    pub(crate) fn is_for(&self, layout: &Arc<Layout>) -> bool {
        Arc::ptr_eq(&self.layout, layout)
    }

    /// Mesh space → lattice space.
    pub(crate) fn mesh_to_lattice(&self) -> Affine3A {
        self.mesh_to_lattice
    }

    /// Copies the control points, weights and policy of `shape`'s effective lattice
    /// (what meshes are deformed with, in lattice space) into the mesh-space lattice,
    /// and its blend. Only what changed: nothing when it shows this version already,
    /// the one point when the version is one point away from the one it shows.
    pub(crate) fn refresh(&mut self, shape: &LatticeShape) {
        if self.refreshed == Some(shape.version) {
            return;
        }
        let follows = self.refreshed == Some(shape.previous_version());
        self.refreshed = Some(shape.version);
        let effective = &shape.effective;
        self.blend = effective.blend;
        let effective = &effective.lattice;
        let to_mesh = self.mesh_to_lattice.inverse();
        // Map displacements, not points: a control point at rest stays exactly at rest,
        // so a reset lattice gives back the original vertices bit for bit.
        let map = |r: Vec3, q: Vec3, qr: Vec3| r + to_mesh.transform_vector3(q - qr);
        if let (true, ShapeChange::OnePoint { index, .. }) = (follows, shape.change)
            && let Some(i) = effective.index_of(index)
        {
            // (A one-point change moves nothing else: not the weights, not the policy.)
            let r = self.lattice.rest_points()[i];
            let mapped = map(r, effective.points()[i], effective.rest_points()[i]);
            self.lattice.points_mut()[i] = mapped;
            return;
        }
        let local = &mut self.lattice;
        let rest = local.layout().clone();
        for ((p, r), (q, qr)) in local
            .points_mut()
            .iter_mut()
            .zip(rest.rest_points())
            .zip(effective.points().iter().zip(effective.rest_points()))
        {
            *p = map(*r, *q, *qr);
        }
        // Weights were validated when they entered the lattice.
        let _ = local.set_weights(effective.weights().map(<[f32]>::to_vec));
        local.set_outside_policy(effective.outside_policy());
        // Falloff distances are measured in the lattice entity's space, not the mesh's.
        local.set_distance_axes(Some(effective.distance_axes()));
    }

    /// How much of the lattice's deformation the mesh shows, as of the last
    /// [`Placement::refresh`]: X + blend·(F(X) − X).
    pub(crate) fn blend(&self) -> f32 {
        self.blend
    }

    /// The lattice in mesh space, as of the last [`Placement::refresh`] (what the GPU
    /// path uploads, and what vertex sockets evaluate).
    pub(crate) fn lattice(&self) -> &Lattice {
        &self.lattice
    }

    /// Forgets the binding (the set of vertices to bind changed).
    pub(crate) fn unbind(&mut self) {
        self.binding = None;
        self.moved = false;
    }

    /// The vertices bound moved (a layer's input, the output of the layer before): the
    /// next [`Placement::bound`] binds them again, in place where it can.
    pub(crate) fn points_moved(&mut self) {
        self.moved = true;
    }

    /// The binding of `rest` (the mesh's rest positions, or a layer's input) and the
    /// mesh-space lattice; the binding is made on the first call after the placement, and
    /// again after [`Placement::points_moved`].
    pub(crate) fn bound(&mut self, rest: &[Vec3]) -> Result<(&Binding, &Lattice), FfdError> {
        let lattice = &self.lattice;
        if std::mem::take(&mut self.moved) {
            self.binding = match self.binding.take() {
                Some(Ok(mut b)) => Some(b.rebind(lattice, rest).map(|()| b)),
                _ => None,
            };
        }
        let binding = &*self
            .binding
            .get_or_insert_with(|| Binding::new(lattice, rest));
        match binding {
            Ok(b) if b.len() == rest.len() => Ok((b, &self.lattice)),
            Ok(b) => Err(FfdError::LengthMismatch {
                what: "rest positions",
                expected: b.len(),
                actual: rest.len(),
            }),
            Err(e) => Err(e.clone()),
        }
    }
}

/// The lattice's layout mapped into mesh space, at rest: its frame is the lattice's frame
/// under lattice→mesh.
///
/// FFD commutes with affine maps (partition of unity), so deforming in mesh space with
/// the lattice mapped by lattice→mesh equals deforming in lattice space and mapping back,
/// and normals and tangents come out in mesh space directly.
fn mesh_space_lattice(lattice: &Lattice, mesh_to_lattice: Affine3A) -> Result<Lattice, FfdError> {
    let inv = mesh_to_lattice.inverse();
    if !inv.is_finite() {
        return Err(FfdError::NonFiniteFrame);
    }
    let f = lattice.frame();
    let axes = f.axes();
    let frame = Frame::new(
        inv.transform_point3(f.origin()),
        inv.transform_vector3(axes.x_axis),
        inv.transform_vector3(axes.y_axis),
        inv.transform_vector3(axes.z_axis),
    )?;
    // It depends on the layout only; the control points are copied in by
    // `Placement::refresh` before every use.
    Lattice::with_bases(frame, lattice.divisions(), lattice.bases())
}

/// Reads the hierarchy and local transforms.
#[derive(SystemParam)]
pub(crate) struct Spaces<'w, 's> {
    parents: Query<'w, 's, &'static ChildOf>,
    transforms: Query<'w, 's, &'static Transform>,
    in_world: Query<'w, 's, (), With<crate::options::DeformsInWorld>>,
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

    /// The map from `mesh`'s space to `lattice`'s space (from the world, for a mesh
    /// deformed after skinning in the vertex shaders: its vertices arrive posed, in the
    /// world).
    pub(crate) fn mesh_to_lattice(&self, mesh: Entity, lattice: Entity) -> Affine3A {
        if self.in_world.contains(mesh) {
            let l = self.chain(lattice);
            return self.relative(&l, l.len()).inverse();
        }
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
