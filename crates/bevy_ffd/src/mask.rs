//! Masks: how much of its lattice's deformation each vertex takes. The component
//! [`FfdMask`], what a mesh's evaluated mask holds (`MaskState`), and the evaluation
//! itself (`evaluate`: painted, colour, sphere, box; seams averaged), a pure function of
//! the mask, its place and the source mesh. The system that keeps meshes' masks up to
//! date is `masks.rs`; a stack's layers evaluate theirs in `stack/`.
//!
//! A vertex shows X + m·(F(X) − X), with J' = I + m·(J − I) + (F(X) − X) ⊗ ∇m, so normals
//! stay exact across a sphere's or box's fade. A painted weight (attribute or vertex
//! colour) is constant per vertex to the plugin: ∇m = 0 there, as every other tool takes it.

pub use crate::problem::MaskError;
use bevy::math::Affine3A;
use bevy::mesh::{MeshVertexAttribute, VertexAttributeValues, VertexFormat};
use bevy::platform::collections::HashMap;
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

/// What a mask was evaluated for (or refused for): the one cache key of every evaluated
/// mask, a mesh's own and a stack layer's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct MaskKey {
    /// The mask.
    pub(crate) mask: FfdMask,
    /// The entity carrying it.
    pub(crate) owner: Entity,
    /// Mesh space → the owner's space (identity for painted masks).
    pub(crate) mesh_to_mask: Affine3A,
    /// The `FfdMeshState::rest_version` (painted weights and rest positions) it read.
    pub(crate) rest_version: u32,
}

/// The key to evaluate `mask` (on `owner`) for now, or `None` while `current` (the key
/// last evaluated or refused) still holds: the one rule for when a mask is evaluated
/// again. Another mask, owner or source version always; for a sphere or box, also a new
/// place once a `GlobalTransform` of the owner or the mesh changed (`moved`), measured by
/// `mesh_to_mask` (called only then).
pub(crate) fn stale_key(
    current: Option<&MaskKey>,
    mask: &FfdMask,
    owner: Entity,
    rest_version: u32,
    moved: bool,
    mesh_to_mask: impl FnOnce() -> Affine3A,
) -> Option<MaskKey> {
    let spatial = MaskState::is_spatial(mask);
    let same = current
        .is_some_and(|k| k.mask == *mask && k.owner == owner && k.rest_version == rest_version);
    if same && !(spatial && moved) {
        return None;
    }
    let mesh_to_mask = if spatial {
        mesh_to_mask()
    } else {
        Affine3A::IDENTITY
    };
    if same && current.is_some_and(|k| k.mesh_to_mask == mesh_to_mask) {
        return None;
    }
    Some(MaskKey {
        mask: *mask,
        owner,
        mesh_to_mask,
        rest_version,
    })
}

/// The one rule for which vertices a masked layer binds (and deforms): those the mask
/// reaches (m ≠ 0 or ∇m ≠ 0; the others show X exactly, with J = I), as a list, or `None`
/// for all of them. A painted mask binds only those whenever it leaves any out: its set
/// changes only when it is repainted. A sphere or box only when it reaches fewer than half
/// the mesh: its set changes whenever it moves, and each change binds anew (about the cost
/// of one deformation), which pays only where most of the mesh is left out.
pub(crate) fn reached(
    mask: &FfdMask,
    weights: &[f32],
    gradients: Option<&[Vec3]>,
) -> Option<Vec<u32>> {
    let idle = |i: usize| weights[i] == 0.0 && gradients.is_none_or(|g| g[i] == Vec3::ZERO);
    let reached: Vec<u32> = (0..weights.len())
        .filter(|i| !idle(*i))
        .map(|i| i as u32)
        .collect();
    let worth = if MaskState::is_spatial(mask) {
        reached.len() * 2 < weights.len()
    } else {
        reached.len() < weights.len()
    };
    worth.then_some(reached)
}

/// What [`refresh`] found.
pub(crate) enum Refreshed {
    /// The last evaluation (or refusal) still holds.
    Kept,
    /// Evaluated anew.
    New(MaskState),
    /// Refused now, for this key (kept refused until the key changes).
    Refused(MaskKey, MaskError),
}

/// The one cache of evaluated masks, a mesh's own and a stack layer's: `mask` (on
/// `owner`) evaluated again on `rest` only when [`stale_key`] says so against `current`
/// (the key last evaluated or refused), from `source` (not loaded: kept for now).
#[allow(clippy::too_many_arguments)]
pub(crate) fn refresh(
    current: Option<&MaskKey>,
    mask: &FfdMask,
    owner: Entity,
    rest_version: u32,
    moved: bool,
    mesh_to_mask: impl FnOnce() -> Affine3A,
    source: Option<&Mesh>,
    rest: &[Vec3],
) -> Refreshed {
    let Some(key) = stale_key(current, mask, owner, rest_version, moved, mesh_to_mask) else {
        return Refreshed::Kept;
    };
    let Some(source) = source else {
        return Refreshed::Kept;
    };
    match evaluate(mask, key.mesh_to_mask, rest, source) {
        Ok((weights, gradients)) => Refreshed::New(MaskState::new(key, weights, gradients, rest)),
        Err(e) => Refreshed::Refused(key, e),
    }
}

/// An evaluated mask: a mesh's own (`FfdMeshState::mask`) or a stack layer's.
pub(crate) struct MaskState {
    /// What it was evaluated for.
    pub(crate) key: MaskKey,
    /// m per vertex.
    pub(crate) weights: Vec<f32>,
    /// ∇m per vertex, in mesh space (sphere and box masks).
    pub(crate) gradients: Option<Vec<Vec3>>,
    /// The vertices it reaches, when only they are bound ([`reached`]).
    pub(crate) active: Option<Vec<u32>>,
    /// Their rest positions.
    pub(crate) active_positions: Vec<Vec3>,
    /// The left-out vertices still need putting back at rest in the copy.
    pub(crate) reset_inactive: bool,
}

impl MaskState {
    /// The mask evaluated for `key` on the rest shape `rest`: its weights and gradients,
    /// and the vertices it binds by the one rule, [`reached`].
    pub(crate) fn new(
        key: MaskKey,
        weights: Vec<f32>,
        gradients: Option<Vec<Vec3>>,
        rest: &[Vec3],
    ) -> Self {
        let active = reached(&key.mask, &weights, gradients.as_deref());
        let active_positions = active
            .as_ref()
            .map(|a| a.iter().map(|i| rest[*i as usize]).collect())
            .unwrap_or_default();
        Self {
            key,
            weights,
            gradients,
            reset_inactive: active.is_some(),
            active,
            active_positions,
        }
    }

    pub(crate) fn is_spatial(mask: &FfdMask) -> bool {
        matches!(
            mask.source,
            FfdMaskSource::Sphere { .. } | FfdMaskSource::Box { .. }
        )
    }

    /// The attribute the mask reads, which the deformed copy then goes without.
    pub(crate) fn consumed(&self) -> Option<MeshVertexAttribute> {
        consumed_by(&self.key.mask)
    }
}

/// The attribute `mask` reads from the source (a painted weight or the vertex colour),
/// which the deformed copy goes without; `None` for a sphere or box.
pub(crate) fn consumed_by(mask: &FfdMask) -> Option<MeshVertexAttribute> {
    match mask.source {
        FfdMaskSource::VertexColor(_) => Some(Mesh::ATTRIBUTE_COLOR),
        source => source.weight_attribute(),
    }
}

/// m (and ∇m for spatial masks) for every rest vertex.
pub(crate) fn evaluate(
    mask: &FfdMask,
    mesh_to_mask: Affine3A,
    rest: &[Vec3],
    source: &Mesh,
) -> Result<(Vec<f32>, Option<Vec<Vec3>>), MaskError> {
    let sign = if mask.invert { -1.0 } else { 1.0 };
    let flip = |w: f32| if mask.invert { 1.0 - w } else { w };
    match mask.source {
        FfdMaskSource::Attribute | FfdMaskSource::WeightSlot(_) | FfdMaskSource::VertexColor(_) => {
            let painted = painted(mask.source, source, rest.len())?;
            if let Some(index) = painted.iter().position(|w| !w.is_finite()) {
                return Err(MaskError::NonFiniteWeight { index });
            }
            let averaged = average_at_seams(rest, &painted);
            Ok((
                averaged
                    .into_iter()
                    .map(|w| flip(w.clamp(0.0, 1.0)))
                    .collect(),
                None,
            ))
        }
        FfdMaskSource::Sphere {
            center,
            radius,
            falloff,
        } => {
            // A NaN centre made every weight 1, an infinite one every weight 0.
            let ok = center.is_finite() && radius >= 0.0 && radius.is_finite();
            if !(ok && falloff >= 0.0 && falloff.is_finite()) {
                return Err(MaskError::BadShape);
            }
            if !mesh_to_mask.is_finite() {
                return Err(MaskError::BadTransform);
            }
            Ok(spatial(rest, mesh_to_mask, sign, flip, |q| {
                mask.source.shape_weight(q)
            }))
        }
        FfdMaskSource::Box {
            half_extents,
            falloff,
        } => {
            let ok = half_extents.cmpge(Vec3::ZERO).all() && half_extents.is_finite();
            if !(ok && falloff >= 0.0 && falloff.is_finite()) {
                return Err(MaskError::BadShape);
            }
            if !mesh_to_mask.is_finite() {
                return Err(MaskError::BadTransform);
            }
            Ok(spatial(rest, mesh_to_mask, sign, flip, |q| {
                mask.source.shape_weight(q)
            }))
        }
    }
}

/// A spatial mask at every vertex: w and ∇w in mask space, ∇ taken back to mesh space
/// (∇_X m = Aᵀ ∇_q m for q = A X + b).
fn spatial(
    rest: &[Vec3],
    mesh_to_mask: Affine3A,
    sign: f32,
    flip: impl Fn(f32) -> f32,
    shape: impl Fn(Vec3) -> Option<(f32, Vec3)>,
) -> (Vec<f32>, Option<Vec<Vec3>>) {
    let at = Mat3::from(mesh_to_mask.matrix3).transpose();
    let (weights, gradients) = rest
        .iter()
        .map(|x| {
            let (w, g) = shape(mesh_to_mask.transform_point3(*x)).unwrap_or((1.0, Vec3::ZERO));
            (flip(w), at * g * sign)
        })
        .unzip();
    (weights, Some(gradients))
}

/// The painted weights as the mesh holds them.
fn painted(source: FfdMaskSource, mesh: &Mesh, n: usize) -> Result<Vec<f32>, MaskError> {
    const SLOT_NAMES: [&str; 4] = ["FFD_WEIGHT", "FFD_WEIGHT_1", "FFD_WEIGHT_2", "FFD_WEIGHT_3"];
    if let FfdMaskSource::WeightSlot(slot) = source
        && slot as usize >= ATTRIBUTE_FFD_WEIGHTS.len()
    {
        return Err(MaskError::MissingAttribute {
            name: "FFD_WEIGHT_(slot past 3)",
            found: None,
        });
    }
    let (id, name) = match source.weight_attribute() {
        Some(a) => (
            a.id,
            SLOT_NAMES[ATTRIBUTE_FFD_WEIGHTS
                .iter()
                .position(|w| w.id == a.id)
                .unwrap_or(0)],
        ),
        None => (Mesh::ATTRIBUTE_COLOR.id, "COLOR"),
    };
    let missing = |found| MaskError::MissingAttribute { name, found };
    match (source, mesh.try_attribute(id)) {
        (
            FfdMaskSource::Attribute | FfdMaskSource::WeightSlot(_),
            Ok(VertexAttributeValues::Float32(v)),
        ) if v.len() == n => Ok(v.clone()),
        (FfdMaskSource::VertexColor(c), Ok(VertexAttributeValues::Float32x4(v)))
            if v.len() == n =>
        {
            let k = c as usize;
            Ok(v.iter().map(|rgba| rgba[k]).collect())
        }
        (_, Ok(other)) => Err(missing(Some(other.enum_variant_name()))),
        (_, Err(_)) => Err(missing(None)),
    }
}

/// Vertices split at UV or normal seams share a position but are separate vertices: give
/// each the mean weight of its position, or the surface tears along the seam.
fn average_at_seams(rest: &[Vec3], weights: &[f32]) -> Vec<f32> {
    let key = |p: &Vec3| p.to_array().map(f32::to_bits);
    let mut sums: HashMap<[u32; 3], (f32, u32)> = HashMap::default();
    for (p, w) in rest.iter().zip(weights) {
        let e = sums.entry(key(p)).or_insert((0.0, 0));
        *e = (e.0 + w, e.1 + 1);
    }
    rest.iter()
        .map(|p| {
            let (sum, count) = sums[&key(p)];
            sum / count as f32
        })
        .collect()
}
