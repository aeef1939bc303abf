//! Blender's lattices, reproduced: the four interpolation types per axis
//! ([`Interpolation`], [`AxisBasis::Blender`](crate::AxisBasis::Blender)) and the Lattice
//! modifier's stack ([`BlenderScene`], [`BlenderObject::evaluate`],
//! [`LatticeModifier::apply`]), read from the `.ffd.json` files that
//! `tools/blender/bevy_ffd_export.py` writes (feature `json`: strict JSON, a member given
//! twice refused, whole counts, numbers finite as f32, unknown members ignored; errors
//! name the path of the bad value). `tests/blender_scenes.rs` checks them against
//! Blender 5.0.1's own output on 61 scenes (worst 2.5e-7 of the mesh's diagonal).
//!
//! A Blender lattice as an `ffd_core` lattice: two points along u (Linear), one along v
//! and w; moving the second point by (0, 0, 1) lifts a vertex halfway between the two by
//! ½, and one a whole cell beyond the second point by 1 (indices clamp to the end point):
//!
//! ```
//! use ffd_core::blender::{BlenderLattice, Interpolation};
//! use glam::{Mat4, UVec3, Vec3};
//!
//! let lattice = BlenderLattice {
//!     name: "Lattice".into(),
//!     matrix_world: Mat4::IDENTITY,
//!     points: UVec3::new(2, 1, 1),
//!     interpolation: [Interpolation::Linear; 3],
//!     outside: false,
//!     point_weights: None,
//!     rest: vec![Vec3::new(-0.5, 0.0, 0.0), Vec3::new(0.5, 0.0, 0.0)],
//!     deformed: vec![Vec3::new(-0.5, 0.0, 0.0), Vec3::new(0.5, 0.0, 1.0)],
//!     animation: None,
//! };
//! let l = lattice.lattice_in(Mat4::IDENTITY, None)?;
//! assert!((l.deform_point(Vec3::ZERO) - Vec3::new(0.0, 0.0, 0.5)).length() < 1e-6);
//! assert!((l.deform_point(Vec3::new(1.5, 0.2, 0.0)) - Vec3::new(1.5, 0.2, 1.0)).length() < 1e-6);
//! # Ok::<(), ffd_core::FfdError>(())
//! ```

pub(crate) mod interp;
mod meshes;
#[cfg(feature = "json")]
mod meshes_json;
#[cfg(feature = "json")]
mod read;
mod scene;

pub use interp::Interpolation;
pub use meshes::{MeshVertices, diagonal_error};
pub use scene::{
    BlenderLattice, BlenderObject, BlenderScene, LatticeAnimation, LatticeModifier, outside_points,
};
