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

use bevy::prelude::*;
use ffd_core::Lattice;

use crate::space::Placement;

/// Identifies a deformation of a lattice: it grows whenever the deformation changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct ShapeVersion(pub(crate) u64);

impl ShapeVersion {
    pub(crate) fn next(self) -> Self {
        Self(self.0 + 1)
    }
}

/// How a lattice's newest [`ShapeVersion`] differs from the one before it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum ShapeChange {
    /// Exactly one control point moved, by `delta` (lattice space, strength applied), and
    /// the lattice is polynomial: meshes may add that point's influence instead of
    /// re-summing (eq. 3 is linear in the control points).
    OnePoint { index: UVec3, delta: Vec3 },
    /// Anything else: meshes re-sum.
    Other,
}

/// The lattice meshes are deformed with, F, and how much of it they show: X +
/// `blend`·(F(X) − X).
#[derive(Clone, Debug)]
pub(crate) struct Effective {
    pub(crate) lattice: Lattice,
    /// 1 except for a rational lattice at a strength between 0 and 1 (see
    /// [`LatticeShape::effective`]).
    pub(crate) blend: f32,
}

/// A laid-out lattice: what meshes are deformed with.
#[derive(Clone, Debug)]
pub(crate) struct LatticeShape {
    /// The control points where their entities put them (lattice space), their weights,
    /// the outside policy. Strength and springs not applied.
    pub(crate) control: Lattice,
    /// What meshes are deformed with: `control`, or the spring simulation's points, with
    /// strength applied.
    pub(crate) effective: Effective,
    pub(crate) version: ShapeVersion,
    pub(crate) change: ShapeChange,
}

impl LatticeShape {
    /// The version `change` is relative to.
    pub(crate) fn previous_version(&self) -> ShapeVersion {
        ShapeVersion(self.version.0.saturating_sub(1))
    }

    /// What meshes show for control points `points` of `control` at `strength`: X +
    /// strength·(F(X) − X), Blender's modifier strength. A polynomial lattice is blended
    /// in its points, P_rest + strength·(P − P_rest), which is exactly that (eq. 3 is
    /// linear in the points and the identity at rest). A rational one is not linear in
    /// them: it keeps its points and weights and blends the output ([`Effective::blend`]),
    /// except at strength 0, the identity (rest points, no weights).
    pub(crate) fn effective(control: &Lattice, points: &[Vec3], strength: f32) -> Effective {
        let mut out = control.clone();
        let rational = control.weights().is_some();
        if rational && strength > 0.0 {
            out.points_mut().copy_from_slice(points);
            let blend = strength;
            return Effective {
                lattice: out,
                blend,
            };
        }
        if rational {
            let _ = out.set_weights(None);
        }
        for ((p, r), q) in out
            .points_mut()
            .iter_mut()
            .zip(control.rest_points())
            .zip(points)
        {
            *p = if strength == 1.0 {
                *q
            } else {
                *r + (*q - *r) * strength
            };
        }
        Effective {
            lattice: out,
            blend: 1.0,
        }
    }

    /// Moves control points `moved` (flat index, new position) of a polynomial lattice
    /// in `control` and in `effective` (at `strength`, as [`LatticeShape::effective`]
    /// computes it from scratch) and publishes the next version: the in-place form of
    /// [`LatticeShape::publish`] for the few points a frame moves.
    pub(crate) fn publish_points(
        &mut self,
        moved: &[(usize, Vec3)],
        strength: f32,
        change: ShapeChange,
    ) {
        debug_assert!(self.control.weights().is_none());
        let points = self.control.points_mut();
        for &(i, p) in moved {
            points[i] = p;
        }
        let (eff, rest) = (&mut self.effective, self.control.rest_points());
        let out = eff.lattice.points_mut();
        for &(i, q) in moved {
            let r = rest[i];
            out[i] = if strength == 1.0 {
                q
            } else {
                r + (q - r) * strength
            };
        }
        self.version = self.version.next();
        self.change = change;
    }

    /// Publishes `effective` as the next version.
    pub(crate) fn publish(&mut self, effective: Effective, change: ShapeChange) {
        self.effective = effective;
        self.version = self.version.next();
        self.change = change;
    }
}

/// The plugin's view of a lattice (added with [`FfdLattice`](crate::FfdLattice)).
/// Read it to get the evaluated [`ffd_core::Lattice`], for example to predict where a
/// vertex goes.
#[derive(Component, Default)]
pub struct FfdLatticeState {
    pub(crate) shape: Option<LatticeShape>,
    /// The bound meshes changed: a fitted frame must be fitted again.
    pub(crate) refit: bool,
    /// How many times the lattice was laid out (what [`Self::layout_version`] reports).
    pub(crate) layouts: u64,
    /// With [`FfdKeepVolume`](crate::FfdKeepVolume): what the volume step must hold still
    /// after this frame's change (left by `Sync` or a surface drag, taken by the step).
    pub(crate) hold: Option<Hold>,
}

/// The laid-out shape of lattice `lattice` (none before its first layout, or if it is no
/// lattice), and whether a mesh moved in it: `mesh_moved` (the mesh's `GlobalTransform`
/// changed) or the lattice's `GlobalTransform` changed, since the reading system last ran.
pub(crate) fn laid_out<'a>(
    lattices: &'a Query<(&FfdLatticeState, Ref<GlobalTransform>)>,
    lattice: Entity,
    mesh_moved: bool,
) -> Option<(&'a LatticeShape, bool)> {
    let (state, transform) = lattices.get(lattice).ok()?;
    Some((state.shape.as_ref()?, mesh_moved || transform.is_changed()))
}

/// What a volume correction must not move: control points, and rest-space points whose
/// deformed positions stay (a surface drag's handles). Lattice space.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Hold {
    pub(crate) pinned: Vec<UVec3>,
    pub(crate) held: Vec<Vec3>,
}

impl FfdLatticeState {
    /// The lattice meshes are deformed with, F, in the lattice entity's local space
    /// (springs applied, and strength: see [`FfdLatticeState::output_blend`]), once laid
    /// out.
    pub fn lattice(&self) -> Option<&Lattice> {
        self.shape.as_ref().map(|s| &s.effective.lattice)
    }

    /// How much of [`FfdLatticeState::lattice`]'s deformation F meshes show: a vertex X
    /// goes to X + blend·(F(X) − X). 1, except for a weighted lattice at a strength
    /// between 0 and 1, which is the strength (a polynomial lattice has strength applied
    /// to its points instead, which is the same).
    pub fn output_blend(&self) -> f32 {
        self.shape.as_ref().map_or(1.0, |s| s.effective.blend)
    }

    /// The lattice with control points exactly where their entities are (lattice space).
    pub fn control_lattice(&self) -> Option<&Lattice> {
        self.shape.as_ref().map(|s| &s.control)
    }

    /// Grows whenever the deformation changes.
    pub fn version(&self) -> u64 {
        self.shape.as_ref().map_or(0, |s| s.version.0)
    }

    /// Grows whenever the frame, divisions or bases change (the control points were laid
    /// out anew).
    pub fn layout_version(&self) -> u64 {
        self.layouts
    }
}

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
    pub(crate) mask_failed: Option<(crate::FfdMask, Entity)>,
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
