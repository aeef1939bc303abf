//! Masks: how much of its lattice's deformation each vertex takes. The component
//! [`FfdMask`], what a mesh's evaluated mask holds (`MaskState`), and the evaluation
//! itself (`evaluate`: painted, colour, sphere, box; seams averaged), a pure function of
//! the mask, its place and the source mesh (`eval.rs`, with the one cache rule). The system
//! that keeps meshes' masks up to date is `masks.rs`; a stack's layers evaluate theirs in
//! `stack/`.
//!
//! A vertex shows X + m·(F(X) − X), with J' = I + m·(J − I) + (F(X) − X) ⊗ ∇m, so normals
//! stay exact across a sphere's or box's fade. A painted weight (attribute or vertex
//! colour) is constant per vertex to the plugin: ∇m = 0 there, as every other tool takes it.

pub use crate::problem::MaskError;
use bevy::mesh::{MeshVertexAttribute, VertexFormat};
use bevy::prelude::*;

/// The per-vertex mask weight (Float32, 0..1) read by [`FfdMaskSource::Attribute`]. A
/// glTF file carries it as the custom attribute `_FFD_WEIGHT`; register it with
/// `GltfPlugin::default().add_custom_vertex_attribute("FFD_WEIGHT", ATTRIBUTE_FFD_WEIGHT)`
/// (the glTF crate strips the leading underscore). Consumed: the deformed copy drops it.
pub const ATTRIBUTE_FFD_WEIGHT: MeshVertexAttribute =
    MeshVertexAttribute::new("FFD_WEIGHT", 0x0ffd_0002, VertexFormat::Float32);

/// The per-vertex weights a mesh can carry for masks, slot by slot
/// ([`FfdMaskSource::WeightSlot`]): slot 0 is [`ATTRIBUTE_FFD_WEIGHT`], slots 1 to 3
/// `FFD_WEIGHT_1` … `FFD_WEIGHT_3` (glTF `_FFD_WEIGHT_1` …), so that each layer of a stack
/// can have its own painted weights (as each Lattice modifier in Blender has its own
/// vertex group). Register them all with Bevy's glTF loader:
///
/// ```ignore
/// let gltf = ATTRIBUTE_FFD_WEIGHTS
///     .iter()
///     .fold(GltfPlugin::default(), |p, a| p.add_custom_vertex_attribute(a.name, *a));
/// ```
pub const ATTRIBUTE_FFD_WEIGHTS: [MeshVertexAttribute; 4] = [
    ATTRIBUTE_FFD_WEIGHT,
    MeshVertexAttribute::new("FFD_WEIGHT_1", 0x0ffd_0011, VertexFormat::Float32),
    MeshVertexAttribute::new("FFD_WEIGHT_2", 0x0ffd_0012, VertexFormat::Float32),
    MeshVertexAttribute::new("FFD_WEIGHT_3", 0x0ffd_0013, VertexFormat::Float32),
];

/// How much of its lattice's deformation each vertex of a mesh takes: m = the source's
/// weight (1 − it with `invert`). On a bound mesh, or on the entity carrying its
/// [`FfdTarget`](crate::FfdTarget) (for every mesh of a glTF scene).
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ffd::prelude::*;
/// # fn spawn(mut commands: Commands, lattice: Entity, mesh: Handle<Mesh>) {
/// // Only the top of the mesh bulges: full inside a ball of radius 0.3, fading to
/// // nothing 0.2 further out.
/// commands.spawn((
///     Mesh3d(mesh),
///     FfdTarget(lattice),
///     FfdMask {
///         source: FfdMaskSource::Sphere { center: Vec3::Y, radius: 0.3, falloff: 0.2 },
///         invert: false,
///     },
/// ));
/// # }
/// ```
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Component, Debug, Clone, PartialEq)]
pub struct FfdMask {
    /// Where the weights come from.
    pub source: FfdMaskSource,
    /// Take 1 − weight instead (Blender's "Invert" of a modifier's vertex group).
    pub invert: bool,
}

impl FfdMask {
    /// A mask of `source`, not inverted.
    pub fn new(source: FfdMaskSource) -> Self {
        Self {
            source,
            invert: false,
        }
    }

    /// The weight m a sphere or box mask gives at `q`, a point in its entity's local
    /// space (inverted if it is); `None` for a painted mask (its weights are the mesh's).
    /// What the plugin computes per vertex, for games that show or use it.
    pub fn weight_at(&self, q: Vec3) -> Option<f32> {
        let (w, _) = self.source.shape_weight(q)?;
        Some(if self.invert { 1.0 - w } else { w })
    }
}

impl FfdMaskSource {
    /// A sphere's or box's weight at `q` (its entity's local space) and its gradient
    /// there, before any invert: 1 inside, 1 − smoothstep of the distance beyond, over
    /// `falloff` ([`ffd_core::falloff()`]). `None` for painted sources.
    pub fn shape_weight(&self, q: Vec3) -> Option<(f32, Vec3)> {
        match *self {
            Self::Sphere {
                center,
                radius,
                falloff,
            } => {
                let r = q - center;
                let len = r.length();
                let (w, dw) = ffd_core::falloff((len - radius).max(0.0), falloff);
                let grad = if len > radius {
                    r / len * dw
                } else {
                    Vec3::ZERO
                };
                Some((w, grad))
            }
            Self::Box {
                half_extents,
                falloff,
            } => {
                // The offset from the nearest point of the box.
                let o = q.signum() * (q.abs() - half_extents).max(Vec3::ZERO);
                let d = o.length();
                let (w, dw) = ffd_core::falloff(d, falloff);
                let grad = if d > 0.0 { o / d * dw } else { Vec3::ZERO };
                Some((w, grad))
            }
            Self::Attribute | Self::WeightSlot(_) | Self::VertexColor(_) => None,
        }
    }

    /// The weight attribute a painted-weight source reads: [`ATTRIBUTE_FFD_WEIGHTS`]'s
    /// slot (`None` for other sources, or a slot past the last).
    pub fn weight_attribute(&self) -> Option<MeshVertexAttribute> {
        match *self {
            Self::Attribute => Some(ATTRIBUTE_FFD_WEIGHT),
            Self::WeightSlot(slot) => ATTRIBUTE_FFD_WEIGHTS.get(slot as usize).copied(),
            _ => None,
        }
    }
}

/// Where a mask's weights come from.
#[derive(Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Debug, Clone, PartialEq)]
pub enum FfdMaskSource {
    /// The source mesh's [`ATTRIBUTE_FFD_WEIGHT`] (clamped to 0..1).
    Attribute,
    /// The source mesh's [`ATTRIBUTE_FFD_WEIGHTS`]`[slot]` (clamped to 0..1); slot 0 is
    /// [`FfdMaskSource::Attribute`]. A slot past 3 is reported as a missing attribute.
    WeightSlot(u8),
    /// One channel of the source mesh's `Mesh::ATTRIBUTE_COLOR` (Float32x4).
    VertexColor(FfdColorChannel),
    /// 1 inside the ball, fading to 0 over `falloff` beyond it (smoothstep, as
    /// `ffd_core::falloff`), in the local space of the entity carrying the mask.
    Sphere {
        /// The centre.
        center: Vec3,
        /// Where the fade starts.
        radius: f32,
        /// Its width (0: a hard edge).
        falloff: f32,
    },
    /// 1 inside the box `−half_extents..half_extents`, fading to 0 over `falloff` with the
    /// distance from it, in the local space of the entity carrying the mask.
    Box {
        /// Half the box's size per axis.
        half_extents: Vec3,
        /// The fade's width (0: a hard edge).
        falloff: f32,
    },
}

/// A channel of a vertex colour.
#[derive(Reflect, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[reflect(Debug, Clone, PartialEq, Default)]
pub enum FfdColorChannel {
    /// Red.
    #[default]
    Red,
    /// Green.
    Green,
    /// Blue.
    Blue,
    /// Alpha.
    Alpha,
}

mod eval;
pub(crate) use eval::{MaskKey, MaskState, Refreshed, consumed_by, refresh};
