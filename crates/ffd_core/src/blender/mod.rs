//! Blender's lattices, reproduced: the four interpolation types per axis
//! ([`Interpolation`], [`AxisBasis::Blender`](crate::AxisBasis::Blender)) and the Lattice
//! modifier's stack ([`LatticeModifier`], [`apply_modifiers`]).

pub(crate) mod interp;
mod json;
mod scene;

pub use interp::Interpolation;
pub use scene::{
    BlenderLattice, BlenderObject, BlenderScene, LatticeAnimation, LatticeModifier, outside_points,
};
