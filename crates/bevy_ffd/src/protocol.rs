//! The state the system sets hand to each other, and the protocol between them.
//!
//! Each frame, in `PostUpdate` after transform propagation:
//!
//! 1. **Track** (`track.rs`) binds new targets: a mesh entity under an
//!    [`FfdTarget`](crate::FfdTarget) gets an [`FfdMeshState`] holding its rest data and
//!    its own copy of the mesh. It sets `FfdLatticeState::refit` when the set of bound
//!    meshes changes. It does nothing in a frame where no target, hierarchy, mesh handle
//!    or mesh asset changed.
//! 2. **Sync** (`sync.rs`) reads moved control points into `LatticeShape::control` and
//!    publishes a new [`ShapeVersion`], with a `ShapeChange` saying how it differs from
//!    the one before (one point moved by a known delta, or anything else).
//! 3. **Layout** (`layout.rs`) computes the lattice frame and spawns or moves the
//!    control points when the frame, divisions or bases change (a new
//!    [`ffd_core::Layout`], told apart from the old by pointer), keeping the current
//!    shape; strength and outside policy also publish a new version.
//! 4. **Simulate** (`spring.rs`) moves spring-driven lattices towards their control
//!    points and publishes a version per step.
//! 5. **Deform** (`deform.rs`) brings every [`FfdMeshState`] up to date: it places the
//!    mesh anew (`space::Placement`) when the layout or the mesh's place in the lattice
//!    changed, and rewrites the copy when the version it shows (`Shown`) is older than
//!    the lattice's. The GPU path (`gpu/`) uploads from the same placement, and picking
//!    binds with it.
//!
//! Versions only grow, and a mesh is rewritten only when its version is behind: a frame
//! where nothing moved costs no per-vertex work. Moving a lattice and its meshes together
//! changes neither a version nor the mesh's place in the lattice, so it costs nothing.

use std::time::Duration;

pub use crate::shape::{FfdLatticeState, ShapeVersion};
pub(crate) use crate::shape::{Hold, LatticeShape, ShapeChange, laid_out};
use crate::space::Placement;
use bevy::prelude::*;

/// What a mesh had before deformation, in mesh space.
#[derive(Clone, Debug, Default)]
pub(crate) struct RestMesh {
    pub(crate) positions: Vec<Vec3>,
    /// Float32x3 normals, if the mesh has them.
    pub(crate) normals: Option<Vec<Vec3>>,
    /// Float32x4 tangents, if the mesh has them.
    pub(crate) tangents: Option<Vec<Vec4>>,
    /// Bounds of `positions`, for the GPU path's `Aabb` (kept once here, not summed
    /// again at every upload; a fitted frame fits the vertices themselves).
    #[cfg_attr(not(feature = "gpu"), allow(dead_code))]
    pub(crate) min: Vec3,
    #[cfg_attr(not(feature = "gpu"), allow(dead_code))]
    pub(crate) max: Vec3,
}

/// What a mesh's deformed copy shows now.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Shown {
    /// Not written for the current binding: needs a full update.
    Stale,
    /// Positions, normals and tangents exactly for this version.
    Exact(ShapeVersion),
    /// Positions for this version, updated incrementally (normals and tangents lag, and
    /// rounding accumulates): re-summed exactly once the lattice stops changing.
    Positions(ShapeVersion),
}

/// How long a full update (positions, normals, tangents) of a mesh takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub(crate) enum FullCost {
    /// Never updated in full.
    #[default]
    Unknown,
    /// Updated once: that update paid for warm-up (the thread pool's start, the first
    /// touch of the copy) and says nothing about the next.
    WarmingUp,
    /// The last full update took this long.
    Measured(Duration),
}

impl FullCost {
    /// The cost after a full update that took `elapsed`.
    pub(crate) fn after(self, elapsed: Duration) -> Self {
        match self {
            Self::Unknown => Self::WarmingUp,
            Self::WarmingUp | Self::Measured(_) => Self::Measured(elapsed),
        }
    }
}

/// A mesh entity being deformed: the user's mesh, its own deformed copy, and the
/// binding of its rest vertices.
#[derive(Component)]
pub struct FfdMeshState {
    pub(crate) lattice: Entity,
    /// The entity with the [`FfdTarget`](crate::FfdTarget) (this one or an ancestor).
    pub(crate) root: Entity,
    /// The user's handle, put back when the binding ends.
    pub(crate) source: Handle<Mesh>,
    pub(crate) copy: Handle<Mesh>,
    pub(crate) rest: RestMesh,
    /// Counts the times `rest` was read from the source (an edited source is read anew):
    /// part of every mask's key, since painted weights and rest positions come from it.
    pub(crate) rest_version: u32,
    /// This mesh in its lattice (CPU path, GPU path and picking alike).
    pub(crate) placement: Option<Placement>,
    pub(crate) shown: Shown,
    /// How long a full update of this mesh takes.
    pub(crate) full_cost: FullCost,
    /// det(J) ≤ 0 at some vertex in the last update that computed it (see
    /// [`FfdVolumeRatio`](crate::FfdVolumeRatio)).
    pub(crate) folded: bool,
    /// The copy carries the det(J) attribute.
    pub(crate) writes_ratio: bool,
    /// The evaluated [`FfdMask`](crate::FfdMask), if the mesh has one.
    pub(crate) mask: Option<crate::mask::MaskState>,
    /// The mask (and the entity carrying it) that could not be evaluated: the mesh keeps
    /// its shape until it changes.
    pub(crate) mask_failed: Option<crate::mask::MaskKey>,
}

impl FfdMeshState {
    /// The user's mesh asset (put back when the binding ends).
    pub fn source(&self) -> &Handle<Mesh> {
        &self.source
    }

    /// This entity's deformed copy.
    pub fn deformed(&self) -> &Handle<Mesh> {
        &self.copy
    }

    /// The lattice deforming this mesh.
    pub fn lattice(&self) -> Entity {
        self.lattice
    }

    /// The entity carrying the [`FfdTarget`](crate::FfdTarget).
    pub fn root(&self) -> Entity {
        self.root
    }

    /// Number of vertices deformed.
    pub fn vertex_count(&self) -> usize {
        self.rest.positions.len()
    }

    /// Rest positions (mesh space), as read from the source mesh.
    pub fn rest_positions(&self) -> &[Vec3] {
        &self.rest.positions
    }

    /// True when the copy shows the lattice's current shape with exact normals.
    pub fn is_exact(&self) -> bool {
        matches!(self.shown, Shown::Exact(_))
    }

    /// True when the last update that wrote [`FfdVolumeRatio`](crate::FfdVolumeRatio)
    /// found det(J) ≤ 0 somewhere: the mesh folded through itself there.
    pub fn is_folded(&self) -> bool {
        self.folded
    }

    /// The rest position (mesh space) of the point with barycentric coordinates
    /// `barycentric` in triangle `triangle` of `deformed` (this entity's deformed copy,
    /// whose triangles are the source's): `b.x·A + b.y·B + b.z·C` over the triangle's
    /// vertices in index order, the convention of bevy_picking's `RayMeshHit`. So a ray
    /// hit on the deformed surface gives the point to grab:
    ///
    /// ```
    /// # use bevy::prelude::*;
    /// # use bevy_ffd::{FfdHandle, FfdMeshState};
    /// # struct RayMeshHit { triangle_index: Option<usize>, barycentric_coords: Vec3 }
    /// # fn grab(state: &FfdMeshState, meshes: &Assets<Mesh>, hit: &RayMeshHit,
    /// #     mesh_global: &GlobalTransform, target: Vec3) -> Option<FfdHandle> {
    /// let rest = state.rest_point(meshes.get(state.deformed())?, hit.triangle_index?,
    ///     hit.barycentric_coords)?;
    /// let handle = FfdHandle { rest: mesh_global.transform_point(rest), target };
    /// # Some(handle)
    /// # }
    /// ```
    ///
    /// `None` for a triangle or vertex index out of range or coordinates that are not
    /// finite.
    pub fn rest_point(&self, deformed: &Mesh, triangle: usize, barycentric: Vec3) -> Option<Vec3> {
        if !barycentric.is_finite() {
            return None;
        }
        let corner = |k: usize| -> Option<Vec3> {
            let n = triangle.checked_mul(3)? + k;
            // (Fallible: a copy whose data the renderer took has no triangles here.)
            let i = match deformed.try_indices_option().ok()? {
                Some(bevy::mesh::Indices::U16(v)) => *v.get(n)? as usize,
                Some(bevy::mesh::Indices::U32(v)) => *v.get(n)? as usize,
                None => n,
            };
            self.rest.positions.get(i).copied()
        };
        let [a, b, c] = [corner(0)?, corner(1)?, corner(2)?];
        Some(a * barycentric.x + b * barycentric.y + c * barycentric.z)
    }
}
