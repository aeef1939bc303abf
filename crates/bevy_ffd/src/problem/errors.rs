//! The error enums [`Problem`](super::Problem) names, one per kind of user data: masks,
//! poses, skinned meshes. (Kept here, below every module that raises them, so that the
//! problem list depends on nothing above it.)

use bevy::prelude::*;

/// Why a mask cannot be applied (the mesh then keeps its last shape).
#[derive(Clone, Debug, PartialEq)]
pub enum MaskError {
    /// The source mesh has no such attribute, or not in the format the mask reads.
    MissingAttribute {
        /// The attribute's name.
        name: &'static str,
        /// The format found, if the attribute is there.
        found: Option<&'static str>,
    },
    /// A weight is NaN or infinite.
    NonFiniteWeight {
        /// The vertex.
        index: usize,
    },
    /// A centre is not finite, or a radius, half extent or falloff is negative or not
    /// finite.
    BadShape,
    /// The map from the mesh into the mask's entity is not finite: that entity (a sphere
    /// or box mask's) has a zero scale or a NaN or infinite transform.
    BadTransform,
}

impl std::fmt::Display for MaskError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::MissingAttribute { name, found: None } => {
                write!(f, "the mesh has no {name} attribute")
            }
            Self::MissingAttribute {
                name,
                found: Some(format),
            } => write!(
                f,
                "the mesh's {name} is {format}, not the format the mask reads"
            ),
            Self::NonFiniteWeight { index } => {
                write!(f, "the weight of vertex {index} is not finite")
            }
            Self::BadShape => write!(
                f,
                "a centre is not finite, or a radius, half extent or falloff is negative or \
                 not finite"
            ),
            Self::BadTransform => write!(
                f,
                "the mask's entity has a zero scale or a NaN or infinite transform"
            ),
        }
    }
}

/// Why a pose was refused: it does not fit the lattice, or it has values no lattice
/// takes. A refused pose changes nothing.
#[derive(Debug, Clone, PartialEq)]
pub enum PoseError {
    /// The pose was made for other divisions.
    Divisions {
        /// The pose's divisions.
        pose: UVec3,
        /// The lattice's divisions.
        lattice: UVec3,
    },
    /// The divisions match but the number of offsets does not.
    OffsetCount {
        /// Offsets in the pose.
        found: usize,
        /// Control points of the lattice.
        expected: usize,
    },
    /// The pose has weights, but not one per control point.
    WeightCount {
        /// Weights in the pose.
        found: usize,
        /// Control points of the lattice.
        expected: usize,
    },
    /// An offset is NaN or infinite.
    NonFiniteOffset {
        /// Its flat index.
        index: usize,
    },
    /// A weight is NaN, infinite, zero or negative.
    BadWeight {
        /// Its flat index.
        index: usize,
        /// The weight.
        weight: f32,
    },
}

impl std::fmt::Display for PoseError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Divisions { pose, lattice } => write!(
                f,
                "a pose for divisions {pose} does not fit a lattice with divisions {lattice}"
            ),
            Self::OffsetCount { found, expected } => write!(
                f,
                "the pose has {found} offsets, the lattice {expected} control points"
            ),
            Self::WeightCount { found, expected } => write!(
                f,
                "the pose has {found} weights, the lattice {expected} control points"
            ),
            Self::NonFiniteOffset { index } => {
                write!(f, "the pose's offset {index} is NaN or infinite")
            }
            Self::BadWeight { index, weight } => write!(
                f,
                "the pose's weight {index} is {weight}; weights must be finite and > 0"
            ),
        }
    }
}

impl std::error::Error for PoseError {}

/// Why a skinned mesh cannot be skinned on the CPU (after skinning); it is drawn as
/// before skinning until fixed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SkinError {
    /// The source mesh has no Uint16x4 joint indices and Float32x4 joint weights, one per
    /// vertex.
    NoJointAttributes,
    /// A vertex names a joint (with a weight other than 0) beyond the skeleton, or has a
    /// weight that is not finite.
    BadJointIndex {
        /// The vertex.
        vertex: usize,
    },
    /// Joint `index` of the `SkinnedMesh` is despawned or has no inverse bind pose: the
    /// mesh keeps its last pose.
    MissingJoint {
        /// Its place in `SkinnedMesh::joints`.
        index: usize,
    },
    /// The mesh has morph targets, which the CPU does not add: it is deformed before
    /// skinning (Bevy adds the morphs on the GPU, unbent).
    Morphed,
}

impl std::fmt::Display for SkinError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoJointAttributes => write!(
                f,
                "the mesh has no Uint16x4 joint indices and Float32x4 joint weights, one per vertex"
            ),
            Self::BadJointIndex { vertex } => write!(
                f,
                "vertex {vertex} names a joint the skeleton lacks, or a weight that is not finite"
            ),
            Self::MissingJoint { index } => write!(
                f,
                "joint {index} of the SkinnedMesh is despawned or has no inverse bind pose"
            ),
            Self::Morphed => write!(
                f,
                "the mesh has morph targets, which only Bevy's shaders add: after skinning is \
                 not available for it"
            ),
        }
    }
}

/// Why a surface drag through a mesh ([`FfdDragSurface::mesh`](crate::FfdDragSurface))
/// found no move of the lattice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DragError {
    /// The lattice deforms none of the mesh's layers (or the mesh is not placed in it
    /// yet).
    NotALayer,
    /// The mesh's mask, the layer's strength or the lattice's strength leave the grabbed
    /// point alone (weight 0): no move of this lattice shows there.
    Untouched,
    /// The layers after this one (a sequential stack) fold at the point, or take no point
    /// to the target.
    Folded,
}

impl std::fmt::Display for DragError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::NotALayer => "the lattice does not deform it",
            Self::Untouched => "its mask or strength leaves the grabbed point alone",
            Self::Folded => "the layers after this lattice fold there or cannot reach the target",
        })
    }
}
