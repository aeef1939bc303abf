//! What each [`Problem`] says in the log: the cause, and what the plugin did about it.

use super::{GpuRefusal, Problem};

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        const LEFT: &str = "mesh left as it is";
        match self {
            Self::NotALattice { lattice } => write!(
                f,
                "FfdTarget or FfdLayer names {lattice}, which has no FfdLattice; {LEFT} (it \
                 deforms when {lattice} gets one)"
            ),
            Self::BadPositions {
                found: Some(format),
            } => {
                write!(f, "mesh positions are {format}, not Float32x3; {LEFT}")
            }
            Self::BadPositions { found: None } => {
                write!(f, "mesh has no readable positions; {LEFT}")
            }
            Self::NonFiniteVertex { index } => {
                write!(f, "mesh vertex {index} is NaN or infinite; {LEFT}")
            }
            Self::SkippedAttributes { normals, tangents } => {
                let list: Vec<String> = [("normals", normals), ("tangents", tangents)]
                    .into_iter()
                    .filter_map(|(what, format)| format.map(|x| format!("{what} ({x})")))
                    .collect();
                write!(
                    f,
                    "{} are not in the format the plugin deforms (normals Float32x3, \
                     tangents Float32x4, one per vertex); they are left as they are, \
                     positions deform",
                    list.join(" and ")
                )
            }
            Self::BadLattice(e) => write!(f, "{e}; lattice not updated"),
            Self::NanStrength => {
                write!(
                    f,
                    "a strength is NaN: FfdLattice's keeps the meshes' last shape, \
                     FfdLayer's counts as 0"
                )
            }
            Self::BadFalloff { distance } => write!(
                f,
                "FfdOutside::Falloff's distance is {distance}, not a positive length; the \
                 lattice keeps its last settings"
            ),
            Self::BadMask(e) => write!(f, "FfdMask: {e}; the mesh keeps its last shape"),
            Self::BadControlPoint { point } => write!(
                f,
                "control point {point} has a NaN/infinite position or a weight ≤ 0; the \
                 meshes keep their last good shape"
            ),
            Self::MissingControlPoints { missing, of } => write!(
                f,
                "{missing} of {of} control points were despawned; they keep their last \
                 positions (trigger FfdReset to respawn them at rest)"
            ),
            Self::RepairedControlPoints {
                respawned,
                duplicates,
                strays,
            } => write!(
                f,
                "the lattice came with incomplete control points: kept the valid ones, \
                 spawned {respawned} missing at rest, despawned {duplicates} duplicate(s) \
                 and {strays} out of range"
            ),
            Self::BadPlacement(e) => write!(f, "cannot place the mesh in its lattice: {e}; {LEFT}"),
            Self::Unbindable(e) => write!(f, "cannot bind the mesh to its lattice: {e}; {LEFT}"),
            Self::CopyUnwritable => write!(
                f,
                "the deformed copy's vertex data cannot be written (extracted to the render \
                 world, or positions removed); the mesh keeps its last shape"
            ),
            Self::DeformFailed(e) => write!(f, "{e}; the mesh keeps its last shape"),
            Self::CopyLost => write!(
                f,
                "the deformed copy and the source mesh were both removed from Assets<Mesh>; \
                 nothing to deform"
            ),
            Self::DragWithoutStrength => write!(
                f,
                "surface drag on a lattice with strength 0 (or NaN): it cannot move the mesh"
            ),
            Self::DragFailed(e) => {
                write!(
                    f,
                    "surface drag refused: {e}; control points left as they are"
                )
            }
            Self::DragOnMesh { mesh, error } => write!(
                f,
                "surface drag on the mesh {mesh}: {error}; control points left as they are"
            ),
            Self::OpenMesh => write!(
                f,
                "keep volume: the mesh is not closed (some edge does not have exactly one \
                 opposite edge), so it encloses no volume; it is skipped"
            ),
            Self::VolumeUnreachable(e) => write!(
                f,
                "cannot keep the volume: {e}; the lattice is left as the user put it"
            ),
            Self::VolumeNotLastLayer => write!(
                f,
                "keep volume: the lattice is a layer of this mesh's sequential stack with \
                 layers after it, which bend its output; the mesh is left out of its volume \
                 step (put the lattice last, or compose the stack additively)"
            ),
            Self::Folded => write!(
                f,
                "a mesh folded through itself (det J ≤ 0 at some vertices): the lattice \
                 crosses over itself"
            ),
            Self::NotOnGpu(GpuRefusal::NoGpuPlugin) => write!(
                f,
                "FfdDeformOn::Gpu needs FfdGpuPlugin (feature `gpu`), which this app does not \
                 have; the mesh is deformed on the CPU"
            ),
            Self::NotOnGpu(GpuRefusal::NoStandardMaterial) => write!(
                f,
                "FfdDeformOn::Gpu needs a MeshMaterial3d<StandardMaterial> on the mesh; it \
                 stays on the CPU"
            ),
            Self::NotOnGpu(GpuRefusal::TooManyLayers) => write!(
                f,
                "the vertex shaders take up to 8 layers; this mesh has more and stays on the CPU"
            ),
            Self::NotOnGpu(GpuRefusal::MeshTagTaken) => write!(
                f,
                "the mesh has a MeshTag of its own, and the GPU path finds a mesh's lattices \
                 through the MeshTag it gives it; it stays on the CPU (remove the MeshTag to \
                 deform it on the GPU)"
            ),
            Self::BadPose(e) => write!(f, "{e}; pose not applied"),
            Self::BadSkin(e) => write!(
                f,
                "cannot skin the mesh on the CPU: {e}; it is deformed as before skinning"
            ),
            Self::SocketVertexMissing { vertex, count } => write!(
                f,
                "vertex socket: the mesh has {count} vertices, no vertex {vertex}; the socket \
                 stays where it is"
            ),
            Self::SocketNotOnLattice { lattice } => write!(
                f,
                "FfdSocket names {lattice}, which is not its parent lattice; the socket \
                 stays where it is"
            ),
            Self::SocketRestNotFinite { rest } => write!(
                f,
                "FfdSocket's rest point {rest} is not finite; the socket stays where it is"
            ),
            Self::BadSpring { stiffness, damping } => write!(
                f,
                "FfdSpring stiffness {stiffness} / damping {damping}: both must be finite \
                 and ≥ 0; the points follow without springs"
            ),
            Self::SpringClamped { stiffness, damping } => write!(
                f,
                "FfdSpring beyond the stable range of its 1/240 s steps; simulated with \
                 stiffness {stiffness} and damping {damping}"
            ),
            Self::BadSoftBody(e) => write!(
                f,
                "FfdSoftBody: {e}; the lattice shows its control points unsimulated"
            ),
        }
    }
}
