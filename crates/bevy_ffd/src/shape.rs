//! A lattice's state: the shape meshes are deformed with ([`LatticeShape`]: the control
//! lattice, the effective one with strength and springs applied), its [`ShapeVersion`]
//! and how it differs from the one before ([`ShapeChange`]), and [`FfdLatticeState`], the
//! component holding them. Written by the lattice systems (sync, layout, springs, volume,
//! poses, surface drags), read by everything that deforms. See [`protocol`](crate::protocol)
//! for the order in which they are written and read.

use bevy::prelude::*;
use ffd_core::Lattice;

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
