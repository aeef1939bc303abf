//! Problems with user data, visible to the game: a typed [`Problem`], logged once per
//! entity while it lasts, announced by the entity events [`FfdProblem`] (raised) and
//! [`FfdProblemCleared`] (gone), and listed by the resource [`FfdProblems`].
//!
//! ```
//! use bevy::prelude::*;
//! use bevy_ffd::problem::{FfdProblem, FfdProblemCleared};
//!
//! // An editor could badge the entity; a game could fall back to an undeformed mesh.
//! fn watch(app: &mut App) {
//!     app.add_observer(|raised: On<FfdProblem>| {
//!         info!("{}: {}", raised.entity, raised.problem);
//!     })
//!     .add_observer(|cleared: On<FfdProblemCleared>| {
//!         info!("{}: {:?} is fixed", cleared.entity, cleared.kind);
//!     });
//! }
//! ```
//!
//! Writes: nothing but the log and the events; every system that can refuse user data
//! raises and clears problems here. The events are triggered in `Last`, once per change.

use bevy::ecs::entity::Entities;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use ffd_core::FfdError;

mod errors;
mod message;
pub use errors::{DragError, MaskError, PoseError, SkinError};

/// Why the plugin skipped something, on the entity it concerns (a mesh, a target root or
/// a lattice). Each is logged once while it lasts; [`Problem::kind`] says which one it is.
#[derive(Clone, Debug, PartialEq)]
pub enum Problem {
    /// `FfdTarget` (on the target) or `FfdLayer` (on the layer) names an entity without
    /// `FfdLattice`. The mesh binds, or the stack deforms, when the entity gets one.
    NotALattice {
        /// The entity named.
        lattice: Entity,
    },
    /// The mesh's positions are not Float32x3 (`found`), or unreadable (`None`).
    BadPositions {
        /// The format found.
        found: Option<&'static str>,
    },
    /// A rest vertex is NaN or infinite.
    NonFiniteVertex {
        /// Its index.
        index: usize,
    },
    /// Normals or tangents in a format the plugin does not deform (they are left alone;
    /// positions deform).
    SkippedAttributes {
        /// The normals' format, if they are skipped.
        normals: Option<&'static str>,
        /// The tangents' format, if they are skipped.
        tangents: Option<&'static str>,
    },
    /// Divisions, bases or frame that `ffd_core` refuses (on the lattice).
    BadLattice(FfdError),
    /// `FfdLattice::strength` is NaN (on the lattice: its meshes keep their last shape),
    /// or `FfdLayer::strength` (on the layer: it counts as 0).
    NanStrength,
    /// `FfdOutside::Falloff`'s distance is not positive (on the lattice); the lattice
    /// keeps its last settings.
    BadFalloff {
        /// The distance given.
        distance: f32,
    },
    /// An [`FfdMask`](crate::FfdMask) that cannot be evaluated (on the mesh); the mesh
    /// keeps its last shape until the mask changes.
    BadMask(MaskError),
    /// A control point with a NaN/infinite position or a weight ≤ 0 (on the lattice).
    BadControlPoint {
        /// The control-point entity.
        point: Entity,
    },
    /// Control points were despawned (on the lattice); they keep their last positions
    /// until [`FfdReset`](crate::FfdReset).
    MissingControlPoints {
        /// How many are missing.
        missing: usize,
        /// Of how many.
        of: usize,
    },
    /// The control points that came with a lattice (a loaded scene) were incomplete:
    /// the valid ones were kept, missing ones spawned at rest, duplicates and points out
    /// of range despawned (on the lattice).
    RepairedControlPoints {
        /// Points spawned at rest.
        respawned: usize,
        /// Second points with the same index, despawned.
        duplicates: usize,
        /// Points with an index outside the lattice, despawned.
        strays: usize,
    },
    /// The mesh's place in its lattice cannot be inverted (zero scale, NaN).
    BadPlacement(FfdError),
    /// The mesh cannot be bound to its lattice.
    Unbindable(FfdError),
    /// The deformed copy's vertex data cannot be written (its data was extracted to the
    /// render world, or its positions were removed); the mesh keeps its last shape.
    CopyUnwritable,
    /// `ffd_core` refused to deform the mesh; it keeps its last shape.
    DeformFailed(FfdError),
    /// The deformed copy and the source mesh were both removed from `Assets<Mesh>`.
    CopyLost,
    /// A surface drag on a lattice with strength 0 (on the lattice).
    DragWithoutStrength,
    /// A surface drag could not be solved (on the lattice).
    DragFailed(FfdError),
    /// A surface drag on a mesh's surface found no move of the lattice that shows there
    /// (on the lattice); control points left as they are.
    DragOnMesh {
        /// The mesh named by the drag.
        mesh: Entity,
        /// Why.
        error: DragError,
    },
    /// [`FfdKeepVolume`](crate::FfdKeepVolume) on a mesh that is not closed.
    OpenMesh,
    /// Keep volume failed: nothing free can change the volume (on the lattice).
    VolumeUnreachable(FfdError),
    /// [`FfdKeepVolume`](crate::FfdKeepVolume) on a lattice that is a layer of this mesh's
    /// sequential stack with layers after it (on the mesh): they bend its output, so the
    /// mesh is left out of that lattice's volume step (put the lattice last, or compose
    /// additively).
    VolumeNotLastLayer,
    /// A mesh of the lattice folded through itself, det J ≤ 0 (on the lattice).
    Folded,
    /// `FfdDeformOn::Gpu` on a mesh that stays on the CPU.
    NotOnGpu(GpuRefusal),
    /// A pose that does not fit the lattice or has bad values was refused (on the
    /// lattice); its control points are left as they were.
    BadPose(PoseError),
    /// A mesh to deform after skinning on the CPU cannot be skinned there (on the mesh):
    /// it is drawn as before skinning, or keeps its last pose for a missing joint.
    BadSkin(SkinError),
    /// An [`FfdVertexSocket`](crate::FfdVertexSocket) names a vertex its mesh does not have
    /// (on the socket): it stays where it is until fixed.
    SocketVertexMissing {
        /// The vertex named.
        vertex: u32,
        /// The mesh's vertex count.
        count: usize,
    },
    /// An [`FfdSocket`](crate::FfdSocket) that is not a child of the lattice it names,
    /// or names no lattice (on the socket): it stays where it is.
    SocketNotOnLattice {
        /// The lattice named.
        lattice: Entity,
    },
    /// An [`FfdSocket`](crate::FfdSocket)'s `rest` is NaN or infinite (on the socket): it
    /// stays where it is until fixed.
    SocketRestNotFinite {
        /// The rest point given.
        rest: Vec3,
    },
    /// [`FfdSpring`](crate::FfdSpring) stiffness or damping is NaN, infinite or negative
    /// (on the lattice): the points follow their control points without springs.
    BadSpring {
        /// The stiffness given.
        stiffness: f32,
        /// The damping given.
        damping: f32,
    },
    /// [`FfdSpring`](crate::FfdSpring) beyond the integrator's stable range: simulated
    /// with the largest stable values instead (on the lattice).
    SpringClamped {
        /// The stiffness used.
        stiffness: f32,
        /// The damping used.
        damping: f32,
    },
    /// An [`FfdSoftBody`](crate::FfdSoftBody)'s settings or mass are refused (on the
    /// lattice): it stops and shows its control points as they are, until fixed.
    BadSoftBody(ffd_core::soft::SoftError),
}

/// Why a mesh that asks for the GPU path stays on the CPU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GpuRefusal {
    /// The app has no `FfdGpuPlugin` (or bevy_ffd was built without feature `gpu`).
    NoGpuPlugin,
    /// The mesh has no `MeshMaterial3d<StandardMaterial>`.
    NoStandardMaterial,
    /// More than 8 layers (an `FfdTarget` counts as one): deformed on the CPU.
    TooManyLayers,
    /// The mesh has a `MeshTag` of the game's own: the GPU path finds a mesh's lattices
    /// through the `MeshTag` it puts on the mesh, and overwrites none.
    MeshTagTaken,
}

/// Which problem, without its details: the key under which a problem is logged once and
/// cleared.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[allow(missing_docs)] // one per `Problem` variant, documented there
pub enum ProblemKind {
    NotALattice,
    BadPositions,
    NonFiniteVertex,
    SkippedAttributes,
    BadLattice,
    NanStrength,
    BadFalloff,
    BadMask,
    BadControlPoint,
    MissingControlPoints,
    RepairedControlPoints,
    BadPlacement,
    Unbindable,
    CopyUnwritable,
    DeformFailed,
    CopyLost,
    DragWithoutStrength,
    DragFailed,
    DragOnMesh,
    OpenMesh,
    VolumeUnreachable,
    VolumeNotLastLayer,
    Folded,
    NotOnGpu,
    BadPose,
    BadSpring,
    SpringClamped,
    BadSoftBody,
    BadSkin,
    SocketVertexMissing,
    SocketNotOnLattice,
    SocketRestNotFinite,
}

impl Problem {
    /// Which problem this is.
    pub fn kind(&self) -> ProblemKind {
        use ProblemKind as K;
        match self {
            Self::NotALattice { .. } => K::NotALattice,
            Self::BadPositions { .. } => K::BadPositions,
            Self::NonFiniteVertex { .. } => K::NonFiniteVertex,
            Self::SkippedAttributes { .. } => K::SkippedAttributes,
            Self::BadLattice(_) => K::BadLattice,
            Self::NanStrength => K::NanStrength,
            Self::BadFalloff { .. } => K::BadFalloff,
            Self::BadMask(_) => K::BadMask,
            Self::BadControlPoint { .. } => K::BadControlPoint,
            Self::MissingControlPoints { .. } => K::MissingControlPoints,
            Self::RepairedControlPoints { .. } => K::RepairedControlPoints,
            Self::BadPlacement(_) => K::BadPlacement,
            Self::Unbindable(_) => K::Unbindable,
            Self::CopyUnwritable => K::CopyUnwritable,
            Self::DeformFailed(_) => K::DeformFailed,
            Self::CopyLost => K::CopyLost,
            Self::DragWithoutStrength => K::DragWithoutStrength,
            Self::DragFailed(_) => K::DragFailed,
            Self::DragOnMesh { .. } => K::DragOnMesh,
            Self::OpenMesh => K::OpenMesh,
            Self::VolumeUnreachable(_) => K::VolumeUnreachable,
            Self::VolumeNotLastLayer => K::VolumeNotLastLayer,
            Self::Folded => K::Folded,
            Self::NotOnGpu(_) => K::NotOnGpu,
            Self::BadPose(_) => K::BadPose,
            Self::BadSpring { .. } => K::BadSpring,
            Self::SpringClamped { .. } => K::SpringClamped,
            Self::BadSoftBody(_) => K::BadSoftBody,
            Self::BadSkin(_) => K::BadSkin,
            Self::SocketVertexMissing { .. } => K::SocketVertexMissing,
            Self::SocketNotOnLattice { .. } => K::SocketNotOnLattice,
            Self::SocketRestNotFinite { .. } => K::SocketRestNotFinite,
        }
    }
}

/// Triggered on an entity when a problem starts (once, however many frames it lasts).
#[derive(EntityEvent, Clone, Debug, PartialEq)]
pub struct FfdProblem {
    /// The mesh, target root or lattice concerned.
    pub entity: Entity,
    /// What is wrong.
    pub problem: Problem,
}

/// Triggered on an entity when a problem it had is gone (fixed by the user, or no longer
/// relevant). Not triggered for despawned entities.
#[derive(EntityEvent, Clone, Copy, Debug, PartialEq, Eq)]
pub struct FfdProblemCleared {
    /// The entity that had the problem.
    pub entity: Entity,
    /// Which problem is gone.
    pub kind: ProblemKind,
}

/// The problems present now, by entity. Read it to show them (an editor's badge); the
/// plugin raises and clears them.
#[derive(Resource, Default, Debug)]
pub struct FfdProblems {
    current: HashMap<(Entity, ProblemKind), Problem>,
    /// Raised (`Some`) and cleared (`None`) since the last announcement.
    news: Vec<(Entity, ProblemKind, Option<Problem>)>,
}

impl FfdProblems {
    /// The problem of this kind on `entity`, if it has one now.
    pub fn get(&self, entity: Entity, kind: ProblemKind) -> Option<&Problem> {
        self.current.get(&(entity, kind))
    }

    /// Every problem `entity` has now.
    pub fn of(&self, entity: Entity) -> impl Iterator<Item = &Problem> {
        self.current
            .iter()
            .filter(move |((e, _), _)| *e == entity)
            .map(|(_, p)| p)
    }

    /// Every problem present now, with its entity.
    pub fn iter(&self) -> impl Iterator<Item = (Entity, &Problem)> {
        self.current.iter().map(|((e, _), p)| (*e, p))
    }

    /// True when nothing is wrong.
    pub fn is_empty(&self) -> bool {
        self.current.is_empty()
    }

    /// Logs `problem` and announces it, unless its kind is already present on `entity`.
    pub(crate) fn raise(&mut self, entity: Entity, problem: Problem) {
        let kind = problem.kind();
        if self.current.contains_key(&(entity, kind)) {
            return;
        }
        warn!("bevy_ffd: {entity}: {problem}");
        self.news.push((entity, kind, Some(problem.clone())));
        self.current.insert((entity, kind), problem);
    }

    /// The problem is gone; announce it, and report it again if it comes back. Cheap
    /// when nothing is wrong (it is called for every healthy entity).
    pub(crate) fn clear(&mut self, entity: Entity, kind: ProblemKind) {
        if !self.current.is_empty() && self.current.remove(&(entity, kind)).is_some() {
            self.news.push((entity, kind, None));
        }
    }
}

/// Forgets the problems of despawned entities (only while there are any).
pub(crate) fn forget_despawned(mut problems: ResMut<FfdProblems>, entities: &Entities) {
    if problems.current.is_empty() {
        return;
    }
    if problems.current.keys().any(|(e, _)| !entities.contains(*e)) {
        problems.current.retain(|(e, _), _| entities.contains(*e));
    }
}

/// Triggers [`FfdProblem`] and [`FfdProblemCleared`] for what changed since the last
/// frame (in `Last`, so that problems raised anywhere in the frame, observers included,
/// are announced in that frame).
pub(crate) fn announce(
    mut problems: ResMut<FfdProblems>,
    entities: &Entities,
    mut commands: Commands,
) {
    if problems.news.is_empty() {
        return;
    }
    for (entity, kind, raised) in problems.news.drain(..) {
        if !entities.contains(entity) {
            continue;
        }
        match raised {
            Some(problem) => commands.trigger(FfdProblem { entity, problem }),
            None => commands.trigger(FfdProblemCleared { entity, kind }),
        }
    }
}
