//! The position offsets of a mesh's morph targets, read from Bevy's morph target image
//! in the main world: what the after-skinning bounds (`skin_bounds.rs`) and picking image
//! (`pick_posed.rs`) add to a vertex before it is skinned, as `mesh_vertex.wgsl`'s
//! `ffd_morph` does.

use bevy::prelude::*;

/// The position offsets of a mesh's morph targets, as `MorphTargetImage` lays them out:
/// per target one layer of the image, in it per vertex 9 floats (position, normal and
/// tangent offsets), the position's first.
pub(super) struct MorphOffsets<'a> {
    /// How many targets the image holds.
    pub(super) targets: usize,
    /// Floats per layer (the image's width × height).
    layer: usize,
    data: &'a [u8],
}

impl<'a> MorphOffsets<'a> {
    /// No morph targets.
    pub(super) const NONE: MorphOffsets<'static> = MorphOffsets {
        targets: 0,
        layer: 0,
        data: &[],
    };

    /// The offsets of `vertices` vertices in `image`, if it holds them (its data kept in
    /// the main world, `R32Float`, a layer big enough for every vertex).
    pub(super) fn of(image: &'a Image, vertices: usize) -> Option<Self> {
        let size = image.texture_descriptor.size;
        let out = Self {
            targets: size.depth_or_array_layers as usize,
            layer: (size.width * size.height) as usize,
            data: image.data.as_deref()?,
        };
        let fits = image.texture_descriptor.format
            == bevy::render::render_resource::TextureFormat::R32Float
            && out.layer >= vertices * 9
            && out.data.len() >= out.targets * out.layer * 4;
        fits.then_some(out)
    }

    /// Target `t`'s position offset of vertex `v`.
    pub(super) fn at(&self, t: usize, v: usize) -> Vec3 {
        let float = |i: usize| {
            let at = (t * self.layer + v * 9 + i) * 4;
            f32::from_ne_bytes([
                self.data[at],
                self.data[at + 1],
                self.data[at + 2],
                self.data[at + 3],
            ])
        };
        Vec3::new(float(0), float(1), float(2))
    }
}
