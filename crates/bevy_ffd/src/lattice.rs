//! The lattice component and its settings.

use bevy::prelude::*;

/// A free-form deformation lattice. Put it on an entity; the plugin spawns its
/// (l+1)(m+1)(n+1) control points ([`FfdControlPoint`](crate::FfdControlPoint)) as
/// children of that entity and deforms every mesh bound to it with
/// [`FfdTarget`](crate::FfdTarget).
///
/// Everything about a lattice lives in its entity's local space: its frame and its
/// control points. Move, rotate or scale the entity (or a parent) and the deformation
/// moves with it; a mesh carried along with it stays deformed the same way at no cost,
/// and a mesh the lattice moves through deforms by where it now sits in the lattice.
///
/// Every field may be changed at runtime. Changing `divisions` or `bases` rebuilds the
/// control points without losing the current shape: exactly where the new basis
/// contains the old one (more Bernstein divisions: degree elevation), else as a
/// least-squares fit.
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component, Default, Debug, Clone)]
// `Visibility`: its children (control-point markers, meshes it carries) are visible
// things, and Bevy warns (B0004) about a visible child of a parent without visibility.
// (`FfdLatticeState` is required too, registered by the plugin: the state is a layer
// above the components.)
#[require(Transform, Visibility)]
pub struct FfdLattice {
    /// Divisions (l, m, n) along s, t, u: l+1 control points along s, and so on.
    /// Each must be 1..=64 ([`ffd_core::MAX_DIVISIONS`]).
    pub divisions: UVec3,
    /// The basis along s, t and u.
    pub bases: [FfdBasis; 3],
    /// What happens to vertices outside the lattice box.
    pub outside: FfdOutside,
    /// Blend between the rest shape (0) and the full deformation (1), like Blender's
    /// modifier strength: every vertex goes to X + strength·(F(X) − X), with exact
    /// normals (J' = (1 − strength)·I + strength·J). A polynomial lattice gets it by
    /// blending its control points (eq. 3 is linear in them); a weighted one, which is
    /// not, blends its output, on the CPU and in the shader
    /// ([`FfdLatticeState::output_blend`](crate::FfdLatticeState::output_blend)).
    pub strength: f32,
    /// Where the lattice sits, in the lattice entity's local space.
    pub frame: FfdFrame,
}

impl Default for FfdLattice {
    fn default() -> Self {
        Self::new(UVec3::splat(3))
    }
}

impl FfdLattice {
    /// A Bernstein lattice with `divisions` (l, m, n), fitted to its meshes.
    pub fn new(divisions: UVec3) -> Self {
        Self {
            divisions,
            bases: [FfdBasis::Bernstein; 3],
            outside: FfdOutside::default(),
            strength: 1.0,
            frame: FfdFrame::default(),
        }
    }

    /// The same basis on all three axes (builder form).
    pub fn with_basis(mut self, basis: FfdBasis) -> Self {
        self.bases = [basis; 3];
        self
    }

    /// An outside policy (builder form).
    pub fn with_outside(mut self, outside: FfdOutside) -> Self {
        self.outside = outside;
        self
    }

    /// `strength` clamped to [0, 1]; `None` when it is NaN.
    pub(crate) fn clamped_strength(&self) -> Option<f32> {
        (!self.strength.is_nan()).then(|| self.strength.clamp(0.0, 1.0))
    }

    /// An explicit frame (builder form).
    pub fn with_frame(mut self, frame: FfdFrame) -> Self {
        self.frame = frame;
        self
    }
}

/// The basis along one lattice axis (see [`ffd_core::AxisBasis`]). NURBS weights live on
/// the control points ([`FfdWeight`](crate::FfdWeight)) and apply with either basis.
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[reflect(Default, Debug, Clone, PartialEq)]
pub enum FfdBasis {
    /// Bernstein polynomials of degree l: the paper's FFD, global control.
    #[default]
    Bernstein,
    /// A clamped uniform B-spline: local control.
    BSpline {
        /// 1..=5, and at most that axis' divisions.
        degree: u32,
    },
    /// Blender's lattice interpolation (see [`ffd_core::blender`]): divisions + 1 points
    /// on a regular grid with one cell of margin each side of the frame, applied as
    /// displacements, exactly as Blender's Lattice modifier computes it. The one basis
    /// that takes 0 divisions. On the CPU and GPU paths alike. Such a lattice takes no
    /// NURBS weights: its control points' [`FfdWeight`](crate::FfdWeight)s are ignored.
    Blender(FfdInterpolation),
}

/// Blender's interpolation types (see [`ffd_core::blender::Interpolation`]).
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[reflect(Default, Debug, Clone, PartialEq)]
pub enum FfdInterpolation {
    /// Piecewise linear.
    Linear,
    /// Cardinal spline, tension 0.71.
    Cardinal,
    /// Catmull-Rom spline.
    CatmullRom,
    /// Uniform cubic B-spline (Blender's default).
    #[default]
    BSpline,
}

impl From<FfdInterpolation> for ffd_core::blender::Interpolation {
    fn from(i: FfdInterpolation) -> Self {
        match i {
            FfdInterpolation::Linear => Self::Linear,
            FfdInterpolation::Cardinal => Self::Cardinal,
            FfdInterpolation::CatmullRom => Self::CatmullRom,
            FfdInterpolation::BSpline => Self::BSpline,
        }
    }
}

impl From<ffd_core::blender::Interpolation> for FfdInterpolation {
    fn from(i: ffd_core::blender::Interpolation) -> Self {
        use ffd_core::blender::Interpolation as I;
        match i {
            I::Linear => Self::Linear,
            I::Cardinal => Self::Cardinal,
            I::CatmullRom => Self::CatmullRom,
            I::BSpline => Self::BSpline,
        }
    }
}

impl From<FfdBasis> for ffd_core::AxisBasis {
    fn from(b: FfdBasis) -> Self {
        match b {
            FfdBasis::Bernstein => Self::Bernstein,
            FfdBasis::BSpline { degree } => Self::BSpline { degree },
            FfdBasis::Blender(i) => Self::Blender(i.into()),
        }
    }
}

/// What happens to vertices outside the lattice box (see [`ffd_core::OutsidePolicy`]).
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Default)]
#[reflect(Default, Debug, Clone, PartialEq)]
pub enum FfdOutside {
    /// They stay where they are; a mesh sticking out tears at the boundary.
    Unaffected,
    /// They move with the nearest point of the boundary: no tearing.
    #[default]
    FollowBoundary,
    /// They move with the nearest point of the boundary, less and less with the distance
    /// d from it: times w(d) = 1 − smoothstep(min(d / distance, 1)), so at the box they
    /// move as with `FollowBoundary` (same value and slope) and from `distance` on not at
    /// all. d is measured in the lattice entity's local space, from the vertex to the
    /// boundary point at its clamped (s, t, u). Maya's lattice "outside falloff" and 3ds
    /// Max's FFD "All Vertices" with a falloff do the same job (README, "Falloff").
    Falloff {
        /// How far outside the box the deformation fades out, in the lattice entity's
        /// local units. Not positive or NaN: reported ([`crate::Problem::BadFalloff`]),
        /// and the lattice keeps its last settings.
        distance: f32,
    },
}

impl From<FfdOutside> for ffd_core::OutsidePolicy {
    fn from(o: FfdOutside) -> Self {
        match o {
            FfdOutside::Unaffected => Self::Unaffected,
            FfdOutside::FollowBoundary => Self::FollowBoundary,
            FfdOutside::Falloff { distance } => Self::Falloff { distance },
        }
    }
}

/// Where the lattice's parallelepiped sits, in the lattice entity's local space.
#[derive(Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Default, Debug, Clone, PartialEq)]
pub enum FfdFrame {
    /// The bounding box of the bound meshes' rest shapes, seen from the lattice entity,
    /// grown on every side by `padding` times its largest extent (so flat meshes work).
    /// Refitted when the set of bound meshes or their assets change, not when they or the
    /// lattice move. With nothing bound yet it is the `EntityTransform` cube.
    Fit {
        /// Fraction of the largest extent added on each side.
        padding: f32,
    },
    /// The cube [−½, ½]³ of the lattice entity's local space: move, rotate or scale the
    /// entity (non-uniformly too) to place the lattice.
    EntityTransform,
    /// An explicit parallelepiped X0 + sS + tT + uU (eq. 1), in the lattice entity's
    /// local space.
    Explicit {
        /// X0.
        origin: Vec3,
        /// S.
        s: Vec3,
        /// T.
        t: Vec3,
        /// U.
        u: Vec3,
    },
}

impl Default for FfdFrame {
    fn default() -> Self {
        Self::Fit { padding: 0.05 }
    }
}
