//! Deformation on the GPU.
//!
//! Always here (plain data, no renderer): [`FfdDeformOn`], the per-lattice or per-mesh
//! choice of CPU or GPU; [`FFD_WGSL`], eq. (1)–(3) with the exact Jacobian in WGSL; and
//! [`GpuLattice`] and [`GpuStack`], the buffers it reads, packed from
//! [`ffd_core::Lattice`]s.
//!
//! With the feature `gpu`: [`FfdGpuPlugin`], which deforms [`FfdDeformOn::Gpu`] meshes
//! in the vertex shader of [`FfdMaterial`] (an extension of `StandardMaterial`), bounds
//! them from the control points and gives mesh picking a CPU image of them when a ray
//! reaches them. See the README's "CPU or GPU?" for the trade-offs.

use bevy::prelude::*;

/// (Defined with the other per-mesh options; here too, where it always was.)
pub use crate::options::FfdDeformOn;
use ffd_core::{Lattice, OutsidePolicy};

#[cfg(feature = "gpu")]
mod arena;
#[cfg(feature = "gpu")]
mod material;
#[cfg(feature = "gpu")]
mod morph;
mod pack;
#[cfg(feature = "gpu")]
mod painted;
#[cfg(feature = "gpu")]
mod pick;
#[cfg(feature = "gpu")]
mod pick_posed;
#[cfg(feature = "gpu")]
mod plugin;
#[cfg(feature = "gpu")]
mod render;
#[cfg(feature = "gpu")]
mod skin_bounds;
#[cfg(feature = "gpu")]
mod skinned;
#[cfg(feature = "gpu")]
mod stack;
#[cfg(feature = "gpu")]
mod switch;
#[cfg(feature = "gpu")]
mod upload;

#[cfg(all(feature = "gpu", feature = "testing"))]
pub(crate) use arena::GpuArena;
#[cfg(feature = "gpu")]
pub use material::{FfdExtension, FfdMaterial};
pub use pack::{GPU_LAYER_ROW_BYTES, GPU_STACK_ROW_BYTES, GpuLayer, GpuMask, GpuStack};
#[cfg(feature = "gpu")]
pub use pick::FfdCpuImage;
#[cfg(feature = "gpu")]
pub use plugin::{FfdGpuPlugin, FfdGpuSystems};

/// Without [`FfdGpuPlugin`] (or without the feature `gpu`), says once per mesh that
/// asks for [`FfdDeformOn::Gpu`] that it stays on the CPU. Looks only in frames where a
/// mesh was bound or a setting changed. Added by `FfdCorePlugin` where no GPU plugin is.
pub(crate) fn report_no_gpu_path(
    changed: Query<(), Or<(Changed<FfdDeformOn>, Added<crate::FfdMeshState>)>>,
    meshes: Query<(Entity, &crate::FfdMeshState)>,
    modes: crate::options::MeshSetting<FfdDeformOn>,
    mut problems: ResMut<crate::problem::FfdProblems>,
) {
    if changed.is_empty() {
        return;
    }
    for (entity, state) in &meshes {
        use crate::problem::{GpuRefusal, Problem, ProblemKind};
        if modes.of(entity, state.root(), state.lattice()) == FfdDeformOn::Gpu {
            problems.raise(entity, Problem::NotOnGpu(GpuRefusal::NoGpuPlugin));
        } else {
            problems.clear(entity, ProblemKind::NotOnGpu);
        }
    }
}

/// The WGSL functions `ffd_deform(lattice, x) -> FfdPoint` (position and Jacobian),
/// `ffd_deform_stack(stack, x, painted)` (the layers of the mesh in row `stack`, with
/// their strengths and masks, composed as the CPU path composes them) and
/// `ffd_normal(jacobian, n)` (the cofactor transform), with the `FfdLattice`, `FfdLayer`
/// and `FfdStack` structs. The including shader declares `ffd_stacks: array<FfdStack>`,
/// `ffd_layers: array<FfdLayer>` and `ffd_control: array<vec4<f32>>` as storage buffers
/// (filled from [`GpuStack::rows`] and [`GpuStack::control`]).
pub const FFD_WGSL: &str = include_str!("ffd.wgsl");

/// The bindings [`FfdMaterial`](self) declares for [`FFD_WGSL`] (`ffd_stacks` at 100,
/// `ffd_control` at 101, `ffd_layers` at 102, `ffd_painted` at 103, storage buffers in
/// the material's bind group `#{MATERIAL_BIND_GROUP}`) and its `FFD_MAX_TERMS` (the
/// shader def `#{FFD_MAX_TERMS}`, [`GpuLattice::terms`]), with the module's
/// `#define_import_path bevy_ffd::deform`.
/// Prepended to `FFD_WGSL`, they make the module the vertex shaders import.
pub const MATERIAL_BINDINGS_WGSL: &str = include_str!("bindings.wgsl");

/// The size of [`FFD_WGSL`]'s `FfdLattice` struct, [`GpuLattice::uniform`].
pub const GPU_LATTICE_BYTES: usize = 224;

/// A lattice packed for [`FFD_WGSL`].
#[derive(Clone, Debug, PartialEq)]
pub struct GpuLattice {
    /// The `FfdLattice` struct, in WGSL's uniform layout ([`GPU_LATTICE_BYTES`]; the
    /// storage layout is the same for this struct).
    pub uniform: Vec<u8>,
    /// One vec4 per control point: (P − P_rest, 0), or (w·P, w) with the weights divided by
    /// the largest for a rational lattice (as the CPU kernel does).
    pub control: Vec<[f32; 4]>,
    /// The `FFD_MAX_TERMS` this lattice needs: the largest degree + 1 over the axes,
    /// rounded up to 4, 8, 16 or 65 (few shader variants, none too short).
    pub terms: u32,
}

/// `FfdLattice::tolerance.w`: the Blender interpolation per axis, in base 5 (s + 5·t +
/// 25·u; 0: not a Blender axis, 1 Linear, 2 Cardinal, 3 Catmull-Rom, 4 B-Spline).
fn blender_kinds(bases: [ffd_core::AxisBasis; 3]) -> f32 {
    use ffd_core::blender::Interpolation as I;
    let kind = |b: ffd_core::AxisBasis| match b {
        ffd_core::AxisBasis::Blender(I::Linear) => 1,
        ffd_core::AxisBasis::Blender(I::Cardinal) => 2,
        ffd_core::AxisBasis::Blender(I::CatmullRom) => 3,
        ffd_core::AxisBasis::Blender(I::BSpline) => 4,
        _ => 0,
    };
    (kind(bases[0]) + 5 * kind(bases[1]) + 25 * kind(bases[2])) as f32
}

/// The weights of a rational lattice: none where they are all equal, which cancel to
/// the non-rational map exactly (as on the CPU).
fn rational_weights(lattice: &Lattice) -> Option<&[f32]> {
    lattice.weights().filter(|w| w.iter().any(|&x| x != w[0]))
}

impl GpuLattice {
    /// Packs `lattice` (control points as they are: apply strength first).
    pub fn new(lattice: &Lattice) -> Self {
        Self::with_blend(lattice, 1.0)
    }

    /// The control net as [`GpuLattice::control`] holds it: what changes when points
    /// move (the uniform changes with the frame, divisions, bases, policy and blend).
    pub fn control_of(lattice: &Lattice) -> Vec<[f32; 4]> {
        let weights = rational_weights(lattice);
        match weights {
            None => {
                let displacement = |p: usize| {
                    (lattice.points()[p] - lattice.rest_points()[p])
                        .extend(0.0)
                        .to_array()
                };
                match lattice.layout().net_points() {
                    None => (0..lattice.point_count()).map(displacement).collect(),
                    Some(net) => net.iter().map(|&p| displacement(p)).collect(),
                }
            }
            Some(w) => {
                let max = w.iter().fold(0.0f32, |m, w| m.max(*w));
                lattice
                    .points()
                    .iter()
                    .zip(w)
                    .map(|(p, w)| {
                        let w = w / max;
                        (*p * w).extend(w).to_array()
                    })
                    .collect()
            }
        }
    }

    /// Packs `lattice` for vertices that show `blend` of its deformation, X + blend·(F(X)
    /// − X) ([`FfdLatticeState::output_blend`](crate::FfdLatticeState::output_blend):
    /// strength on a weighted lattice).
    pub fn with_blend(lattice: &Lattice, blend: f32) -> Self {
        let frame = lattice.frame();
        let (axes, inverse) = (frame.axes(), frame.inverse_axes());
        let d = lattice.divisions();
        let bases = lattice.bases();
        let weights = rational_weights(lattice);
        let mut u = Vec::with_capacity(GPU_LATTICE_BYTES);
        let f = |u: &mut Vec<u8>, v: [f32; 4]| {
            v.iter().for_each(|x| u.extend_from_slice(&x.to_le_bytes()))
        };
        let n = |u: &mut Vec<u8>, v: [u32; 4]| {
            v.iter().for_each(|x| u.extend_from_slice(&x.to_le_bytes()))
        };
        f(&mut u, frame.origin().extend(1.0).to_array());
        // mat3x3<f32> in a uniform: three columns, each padded to 16 bytes.
        for m in [axes, inverse] {
            for c in [m.x_axis, m.y_axis, m.z_axis] {
                f(&mut u, c.extend(0.0).to_array());
            }
        }
        // The net the shader indexes: the control points, except along a Blender axis,
        // whose end points repeat as Blender's clamped indices read them.
        let net = UVec3::from_array([0, 1, 2].map(|a| bases[a].net_count(d[a])));
        n(
            &mut u,
            [
                net.x - 1,
                net.y - 1,
                net.z - 1,
                u32::from(weights.is_some()),
            ],
        );
        let (policy, distance) = match lattice.outside_policy() {
            OutsidePolicy::FollowBoundary => (0, 0.0),
            OutsidePolicy::Unaffected => (1, 0.0),
            OutsidePolicy::Falloff { distance } => (2, distance),
        };
        n(
            &mut u,
            [
                bases[0].degree(d.x),
                bases[1].degree(d.y),
                bases[2].degree(d.z),
                policy,
            ],
        );
        n(
            &mut u,
            [
                bases[0].span_count(d.x),
                bases[1].span_count(d.y),
                bases[2].span_count(d.z),
                0,
            ],
        );
        f(
            &mut u,
            [
                frame.inside_tolerance(),
                blend,
                distance,
                blender_kinds(bases),
            ],
        );
        let m = lattice.distance_axes();
        for c in [m.x_axis, m.y_axis, m.z_axis] {
            f(&mut u, c.extend(0.0).to_array());
        }
        debug_assert_eq!(u.len(), GPU_LATTICE_BYTES);
        let control = Self::control_of(lattice);
        let most = (0..3).map(|a| bases[a].degree(d[a]) + 1).max().unwrap_or(1);
        let terms = [4, 8, 16, 65]
            .into_iter()
            .find(|t| *t >= most)
            .unwrap_or(65);
        Self {
            uniform: u,
            control,
            terms,
        }
    }
}
