//! A mask's evaluation: the cache key and when it is stale, the one rule for the vertices a
//! masked layer binds, and m and ∇m per vertex (painted, colour, sphere, box; seams
//! averaged), pure functions of the mask, its place and the source mesh.

use bevy::math::Affine3A;
use bevy::mesh::{MeshVertexAttribute, VertexAttributeValues};
use bevy::platform::collections::HashMap;
use bevy::prelude::*;

use super::{ATTRIBUTE_FFD_WEIGHTS, FfdMask, FfdMaskSource, MaskError};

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
fn stale_key(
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
fn evaluate(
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
        FfdMaskSource::Sphere { .. } | FfdMaskSource::Box { .. } => {
            let shape_ok = match mask.source {
                // A NaN centre made every weight 1, an infinite one every weight 0.
                FfdMaskSource::Sphere {
                    center,
                    radius,
                    falloff,
                } => {
                    center.is_finite()
                        && radius >= 0.0
                        && radius.is_finite()
                        && falloff >= 0.0
                        && falloff.is_finite()
                }
                FfdMaskSource::Box {
                    half_extents,
                    falloff,
                } => {
                    half_extents.cmpge(Vec3::ZERO).all()
                        && half_extents.is_finite()
                        && falloff >= 0.0
                        && falloff.is_finite()
                }
                _ => unreachable!("matched above"),
            };
            if !shape_ok {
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
