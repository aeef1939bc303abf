//! [`GpuStack`]: a mesh's layers packed for `ffd.wgsl`'s `FfdStack` (binding 100) and
//! `ffd_control` (binding 101), from [`GpuLattice`]s with their strengths and masks.

use bevy::math::Affine3A;
use bevy::prelude::*;

use super::GpuLattice;
use crate::FfdMaskSource;

/// Bytes of one `FfdLayer`: the lattice, the mask, the strength.
const LAYER_BYTES: usize = super::GPU_LATTICE_BYTES + 112 + 16;
/// Where `FfdLattice::spans.w` (the first control point's index) sits in a lattice.
const CONTROL_OFFSET_AT: usize = 156;

/// Bytes of one row of the arena's stack table (`ffd.wgsl`'s `FfdStack`): the header
/// and the rows of up to 8 layers.
pub const GPU_STACK_ROW_BYTES: usize = 48;

/// Bytes of one row of the arena's layer table (`ffd.wgsl`'s `FfdLayer`: the lattice,
/// the mask, the strength).
pub const GPU_LAYER_ROW_BYTES: usize = LAYER_BYTES;

/// A mask as the shader evaluates it: a sphere or a box in the space that
/// `mesh_to_mask` takes mesh space to, or a painted mask, whose weights the shader reads
/// from the arena's weights slab, `ffd_painted`, by the vertex's index).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GpuMask {
    /// [`FfdMaskSource::Sphere`] or [`FfdMaskSource::Box`]; any painted source packs as
    /// "painted" (its weights, already inverted, come with the vertex).
    pub source: FfdMaskSource,
    /// 1 − m instead of m.
    pub invert: bool,
    /// Mesh space → the mask's space.
    pub mesh_to_mask: Affine3A,
}

/// One layer for [`GpuStack::new`].
#[derive(Clone, Debug)]
pub struct GpuLayer {
    /// The lattice in mesh space (its blend packed in, [`GpuLattice::with_blend`]).
    pub lattice: GpuLattice,
    /// The layer's strength, 0..1.
    pub strength: f32,
    /// Its mask, if any.
    pub mask: Option<GpuMask>,
}

/// A mesh's layers packed for the vertex shader.
#[derive(Clone, Debug, PartialEq)]
pub struct GpuStack {
    /// The `FfdStack` struct: a header and one `FfdLayer` per layer.
    pub uniform: Vec<u8>,
    /// Every layer's control points, one after the other.
    pub control: Vec<[f32; 4]>,
    /// The largest `FFD_MAX_TERMS` of the layers.
    pub terms: u32,
}

impl GpuStack {
    /// The size of [`GpuStack::uniform`] for `layers` layers.
    pub const fn bytes(layers: usize) -> usize {
        16 + layers * LAYER_BYTES
    }

    /// How many layers it has.
    pub fn layer_count(&self) -> usize {
        (self.uniform.len() - 16) / LAYER_BYTES
    }

    /// The stack as the arena holds it, whose control points start at vec4 `control_at`
    /// of the control slab: its stack row (the header with `previous`, how far after
    /// this frame's control points the previous frame's start, and `layer_rows`, where
    /// its layers' rows are), and its layers' rows, one after the other. Panics unless
    /// `layer_rows` names one row per layer, at most 8.
    pub fn rows(&self, layer_rows: &[u32], control_at: u32, previous: u32) -> (Vec<u8>, Vec<u8>) {
        let count = self.layer_count();
        assert!(
            layer_rows.len() == count && count <= 8,
            "one row per layer, at most 8"
        );
        let mut head = Vec::with_capacity(GPU_STACK_ROW_BYTES);
        head.extend_from_slice(&self.uniform[..8]);
        head.extend_from_slice(&previous.to_le_bytes());
        head.extend_from_slice(&0u32.to_le_bytes());
        for k in 0..8 {
            let row = layer_rows.get(k).copied().unwrap_or(0);
            head.extend_from_slice(&row.to_le_bytes());
        }
        let mut layers = self.uniform[16..].to_vec();
        for layer in layers.chunks_exact_mut(LAYER_BYTES) {
            let at = CONTROL_OFFSET_AT..CONTROL_OFFSET_AT + 4;
            let first = u32::from_le_bytes(layer[at.clone()].try_into().unwrap_or_default());
            layer[at].copy_from_slice(&(first + control_at).to_le_bytes());
        }
        (head, layers)
    }

    /// One lattice at full strength, unmasked: what a mesh with one `FfdTarget` uploads
    /// (its control points moved in, not copied).
    pub fn single(lattice: GpuLattice) -> Self {
        let GpuLattice {
            uniform,
            control,
            terms,
        } = lattice;
        let mut out = Self::new(
            &[GpuLayer {
                lattice: GpuLattice {
                    uniform,
                    control: Vec::new(),
                    terms,
                },
                strength: 1.0,
                mask: None,
            }],
            false,
        );
        if !control.is_empty() {
            out.control = control;
        }
        out
    }

    /// `layers` in evaluation order, composed one after the other or (`additive`) added.
    pub fn new(layers: &[GpuLayer], additive: bool) -> Self {
        let mut u = Vec::with_capacity(16 + layers.len() * LAYER_BYTES);
        let words = |u: &mut Vec<u8>, v: [u32; 4]| {
            v.iter().for_each(|x| u.extend_from_slice(&x.to_le_bytes()))
        };
        let floats = |u: &mut Vec<u8>, v: [f32; 4]| {
            v.iter().for_each(|x| u.extend_from_slice(&x.to_le_bytes()))
        };
        words(&mut u, [layers.len() as u32, u32::from(additive), 0, 0]);
        let mut control = Vec::new();
        for layer in layers {
            let at = u.len();
            u.extend(&layer.lattice.uniform);
            let offset = (control.len() as u32).to_le_bytes();
            u[at + CONTROL_OFFSET_AT..at + CONTROL_OFFSET_AT + 4].copy_from_slice(&offset);
            control.extend(&layer.lattice.control);
            let (kind, shape, falloff) = match layer.mask.map(|m| m.source) {
                Some(FfdMaskSource::Sphere {
                    center,
                    radius,
                    falloff,
                }) => (1, center.extend(radius), falloff),
                Some(FfdMaskSource::Box {
                    half_extents,
                    falloff,
                }) => (2, half_extents.extend(0.0), falloff),
                Some(_) => (3, Vec4::ZERO, 0.0),
                None => (0, Vec4::ZERO, 0.0),
            };
            // (A painted mask's weights are inverted where they are evaluated.)
            let invert = layer.mask.is_some_and(|m| m.invert) && kind != 3;
            words(&mut u, [kind, u32::from(invert), 0, 0]);
            let to_mask = layer.mask.map_or(Affine3A::IDENTITY, |m| m.mesh_to_mask);
            let axes = Mat3::from(to_mask.matrix3);
            for c in [axes.x_axis, axes.y_axis, axes.z_axis] {
                floats(&mut u, c.extend(0.0).to_array());
            }
            floats(
                &mut u,
                Vec3::from(to_mask.translation).extend(1.0).to_array(),
            );
            floats(&mut u, shape.to_array());
            floats(&mut u, [falloff, 0.0, 0.0, 0.0]);
            floats(&mut u, [layer.strength, 0.0, 0.0, 0.0]);
            debug_assert_eq!(u.len() - at, LAYER_BYTES);
        }
        if control.is_empty() {
            control.push([0.0; 4]); // never bound empty
        }
        let terms = layers.iter().map(|l| l.lattice.terms).max().unwrap_or(4);
        Self {
            uniform: u,
            control,
            terms,
        }
    }
}
