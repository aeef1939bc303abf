//! Skinned meshes: whether their lattices act before or after skinning
//! ([`FfdSkinning`]), the CPU's skinning for after-skinning meshes (`cpu.rs`), and
//! [`FfdSkinningPlugin`], which schedules it and the sockets (`socket/`).
//!
//! Before skinning (the default), a lattice deforms the mesh's bind pose: positions,
//! normals and tangents of the copy are rewritten in mesh space, and Bevy's skinning
//! poses the deformed mesh (linear blend skinning is linear, so Σ wᵢMᵢ·F(X) is the
//! deformed bind pose posed, and cof(M·J) = cof(M)·cof(J) keeps the normals exact).
//! The lattice lives in bind space: its place relative to the mesh entity is where the
//! bind pose sits in it, so a lattice that is a child of the mesh entity, or of an
//! ancestor of it (the character's root), fitted to the bind pose, never moves in it:
//! moving the character or playing its animation (which moves joints only) writes no
//! vertex. Morph targets: Bevy adds their deltas in the vertex shader, after the copy
//! is read, so a lattice before skinning adds them unbent (F(X) + Δ, not F(X + Δ)).
//!
//! After skinning, the lattice deforms the posed mesh where it is in the world now:
//! a lattice parented to a joint follows that joint. On the CPU path (`cpu.rs`) the
//! plugin skins the bind pose itself each frame a joint moved (Bevy's blend: joint
//! `GlobalTransform` × inverse bind pose, weighted by the joint weights), deforms the
//! result, and draws it as an unskinned copy (the copy goes without the joint
//! attributes). On the GPU path the vertex shaders skin first, then deform.

mod cpu;

pub use crate::problem::SkinError;
use bevy::prelude::*;

use crate::options::FfdSkinning;
use crate::schedule::{FfdSteps, FfdSystems};

use crate::socket::{self, FfdSocket, FfdSocketScale};
#[cfg(feature = "gpu")]
pub(crate) use cpu::JointWeights;
pub(crate) use cpu::skin_on_cpu;

/// Skinned meshes and sockets: the CPU's skinning of after-skinning meshes (in
/// [`FfdSystems::Deform`], before the deformation), and [`FfdSocket`]s following their
/// lattices ([`FfdSystems::Attach`]). Part of [`FfdPlugins`](crate::FfdPlugins) and
/// [`FfdPlugin`](crate::FfdPlugin).
pub struct FfdSkinningPlugin;

impl Plugin for FfdSkinningPlugin {
    fn build(&self, app: &mut App) {
        FfdSystems::configure(app);
        app.register_type::<FfdSkinning>()
            .register_type::<FfdSocket>()
            .register_type::<crate::FfdVertexSocket>()
            .register_type::<FfdSocketScale>()
            .add_systems(
                PostUpdate,
                (
                    skin_on_cpu.in_set(FfdSteps::Skin),
                    (socket::follow_lattices, socket::follow_vertices).in_set(FfdSystems::Attach),
                ),
            )
            .add_observer(cpu::give_back_on_unbind)
            .add_observer(socket::record_rest::<FfdSocket>)
            .add_observer(socket::record_rest::<crate::FfdVertexSocket>);
    }
}
