//! Reading rest attributes from a `Mesh` and writing deformed ones into its copy.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{MeshVertexAttribute, VertexAttributeValues};
use bevy::prelude::*;
use ffd_core::{Binding, DeformTargets, FfdError, Lattice};

use crate::mask::MaskState;
use crate::problem::Problem;
use crate::protocol::RestMesh;
use crate::{ATTRIBUTE_FFD_VOLUME_RATIO, ATTRIBUTE_FFD_WEIGHTS};

mod stacked;
pub(crate) use stacked::{Upstream, write_deformed, write_last_layer, write_positions};

/// What [`read_rest`] found: the rest data, and the attributes it will leave alone
/// ([`Problem::SkippedAttributes`]).
pub(crate) struct ReadRest {
    pub(crate) rest: RestMesh,
    pub(crate) skipped: Option<Problem>,
}

/// Reads the rest data of a mesh: Float32x3 positions (required, finite), and Float32x3
/// normals and Float32x4 tangents where present in those formats.
pub(crate) fn read_rest(mesh: &Mesh) -> Result<ReadRest, Problem> {
    let positions: Vec<Vec3> = match mesh.try_attribute(Mesh::ATTRIBUTE_POSITION) {
        Ok(VertexAttributeValues::Float32x3(p)) => p.iter().map(|p| Vec3::from(*p)).collect(),
        Ok(other) => {
            return Err(Problem::BadPositions {
                found: Some(other.enum_variant_name()),
            });
        }
        Err(_) => return Err(Problem::BadPositions { found: None }),
    };
    if let Some(index) = positions.iter().position(|p| !p.is_finite()) {
        return Err(Problem::NonFiniteVertex { index });
    }
    let n = positions.len();
    let (mut skipped_normals, mut skipped_tangents) = (None, None);
    let normals = match mesh.try_attribute(Mesh::ATTRIBUTE_NORMAL) {
        Ok(VertexAttributeValues::Float32x3(v)) if v.len() == n => {
            Some(v.iter().map(|v| Vec3::from(*v)).collect())
        }
        Ok(other) => {
            skipped_normals = Some(other.enum_variant_name());
            None
        }
        Err(_) => None,
    };
    let tangents = match mesh.try_attribute(Mesh::ATTRIBUTE_TANGENT) {
        Ok(VertexAttributeValues::Float32x4(v)) if v.len() == n => {
            Some(v.iter().map(|v| Vec4::from(*v)).collect())
        }
        Ok(other) => {
            skipped_tangents = Some(other.enum_variant_name());
            None
        }
        Err(_) => None,
    };
    let (min, max) = positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let skipped = (skipped_normals.is_some() || skipped_tangents.is_some()).then_some(
        Problem::SkippedAttributes {
            normals: skipped_normals,
            tangents: skipped_tangents,
        },
    );
    Ok(ReadRest {
        rest: RestMesh {
            positions,
            normals,
            tangents,
            min,
            max,
        },
        skipped,
    })
}

/// The deformed copy of a source mesh: editable in the main and the render world
/// whatever the source says, since the plugin rewrites it after the renderer took it.
pub(crate) fn make_copy(source: &Mesh) -> Mesh {
    let mut copy = source.clone();
    copy.asset_usage = RenderAssetUsages::MAIN_WORLD | RenderAssetUsages::RENDER_WORLD;
    copy
}

/// The copy's vertex buffers the plugin writes, borrowed together.
struct Buffers<'a> {
    positions: Option<&'a mut Vec<[f32; 3]>>,
    ratios: Option<&'a mut Vec<f32>>,
    normals: Option<&'a mut Vec<[f32; 3]>>,
    tangents: Option<&'a mut Vec<[f32; 4]>>,
}

impl Buffers<'_> {
    /// Writes vertex `i` at `position`, with the normal, tangent and det(J) that its
    /// Jacobian `j` gives; true where det(J) ≤ 0 (written only if the copy has ratios).
    fn put(&mut self, rest: &RestMesh, i: usize, position: Vec3, j: &Mat3) -> bool {
        if let Some(out) = self.positions.as_deref_mut() {
            out[i] = position.to_array();
        }
        if let (Some(r), Some(out)) = (&rest.normals, self.normals.as_deref_mut()) {
            out[i] = ffd_core::transform_normal(*j, r[i]).to_array();
        }
        if let (Some(r), Some(out)) = (&rest.tangents, self.tangents.as_deref_mut()) {
            let t = r[i].truncate();
            out[i] = (*j * t)
                .try_normalize()
                .unwrap_or(t)
                .extend(r[i].w)
                .to_array();
        }
        match self.ratios.as_deref_mut() {
            Some(out) => {
                out[i] = j.determinant();
                out[i] <= 0.0
            }
            None => false,
        }
    }

    /// Puts vertex `i` back at rest, bit for bit.
    fn put_rest(&mut self, rest: &RestMesh, i: usize) {
        if let Some(out) = self.positions.as_deref_mut() {
            out[i] = rest.positions[i].to_array();
        }
        if let (Some(r), Some(out)) = (&rest.normals, self.normals.as_deref_mut()) {
            out[i] = r[i].to_array();
        }
        if let (Some(r), Some(out)) = (&rest.tangents, self.tangents.as_deref_mut()) {
            out[i] = r[i].to_array();
        }
        if let Some(out) = self.ratios.as_deref_mut() {
            out[i] = 1.0;
        }
    }
}

/// The copy's normal and tangent buffers as the kernel's targets, each with the attribute
/// it is transformed from (the rest mesh's, or what earlier layers show); `None` where
/// either side is missing.
fn attribute_targets<'a>(
    normals_in: Option<&'a [Vec3]>,
    tangents_in: Option<&'a [Vec4]>,
    normals_out: Option<&'a mut Vec<[f32; 3]>>,
    tangents_out: Option<&'a mut Vec<[f32; 4]>>,
) -> (
    Option<(&'a [Vec3], &'a mut [Vec3])>,
    Option<(&'a [Vec4], &'a mut [Vec4])>,
) {
    (
        normals_in.zip(normals_out.map(|v| bytemuck::cast_slice_mut(v.as_mut_slice()))),
        tangents_in.zip(tangents_out.map(|v| bytemuck::cast_slice_mut(v.as_mut_slice()))),
    )
}

fn buffers(mesh: &mut Mesh, n: usize) -> Buffers<'_> {
    let mut out = Buffers {
        positions: None,
        ratios: None,
        normals: None,
        tangents: None,
    };
    let Ok(attributes) = mesh.try_attributes_mut() else {
        return out;
    };
    for (attribute, values) in attributes {
        let id = attribute.id;
        match values {
            VertexAttributeValues::Float32x3(v) if v.len() == n => {
                if id == Mesh::ATTRIBUTE_POSITION.id {
                    out.positions = Some(v);
                } else if id == Mesh::ATTRIBUTE_NORMAL.id {
                    out.normals = Some(v);
                }
            }
            VertexAttributeValues::Float32x4(v)
                if v.len() == n && id == Mesh::ATTRIBUTE_TANGENT.id =>
            {
                out.tangents = Some(v);
            }
            VertexAttributeValues::Float32(v)
                if v.len() == n && id == ATTRIBUTE_FFD_VOLUME_RATIO.id =>
            {
                out.ratios = Some(v);
            }
            _ => {}
        }
    }
    out
}

/// Adds or removes the det(J) attribute so that the copy has it exactly when `wanted`
/// (filled with 1, the rest value, until the next full write). Fallible accessors only:
/// a copy whose data the renderer has taken is refused, not a panic.
pub(crate) fn set_volume_ratio_attribute(
    mesh: &mut Mesh,
    n: usize,
    wanted: bool,
) -> Result<(), Problem> {
    let has = mesh
        .try_contains_attribute(ATTRIBUTE_FFD_VOLUME_RATIO)
        .map_err(|_| Problem::CopyUnwritable)?;
    if wanted && !has {
        mesh.try_insert_attribute(ATTRIBUTE_FFD_VOLUME_RATIO, vec![1.0f32; n])
            .map_err(|_| Problem::CopyUnwritable)?;
    } else if !wanted && has {
        mesh.try_remove_attribute(ATTRIBUTE_FFD_VOLUME_RATIO)
            .map_err(|_| Problem::CopyUnwritable)?;
    }
    Ok(())
}

/// Deforms positions, and normals, tangents and det(J) where the copy has them, straight
/// into the copy's vertex buffers (in place: no attribute is removed or re-inserted):
/// X + `blend`·m·(F(X) − X) (see [`Effective`](crate::protocol::Effective)), m from the
/// mesh's mask (1 without). Returns whether det(J) ≤ 0 somewhere (a fold), when it was
/// written.
pub(crate) fn write_full(
    binding: &Binding,
    lattice: &Lattice,
    blend: f32,
    rest: &RestMesh,
    mask: Option<&mut MaskState>,
    mesh: &mut Mesh,
) -> Result<Option<bool>, Problem> {
    if blend != 1.0 || mask.is_some() {
        return write_weighted(binding, lattice, blend, rest, mask, mesh);
    }
    let b = buffers(mesh, rest.positions.len());
    let mut ratios = b.ratios;
    let Some(positions) = b.positions else {
        return Err(Problem::CopyUnwritable);
    };
    let (normals, tangents) = attribute_targets(
        rest.normals.as_deref(),
        rest.tangents.as_deref(),
        b.normals,
        b.tangents,
    );
    binding
        .deform(
            lattice,
            DeformTargets {
                positions: bytemuck::cast_slice_mut(positions.as_mut_slice()),
                normals,
                tangents,
                volume_ratios: ratios.as_deref_mut().map(Vec::as_mut_slice),
                jacobians: None,
            },
        )
        .map_err(Problem::DeformFailed)?;
    Ok(ratios.map(|r| r.iter().any(|d| *d <= 0.0)))
}

/// [`write_full`] for a share of the deformation: m_i = blend·mask_i, weighted by
/// [`ffd_core::weighted`] (X' = X + m·(F − X), J' = I + m·(J − I) + (F − X) ⊗ blend·∇mask),
/// whose J' transforms the normals (cofactor), tangents and det as J does on the full path. The binding may hold
/// only the mask's active vertices ([`MaskState::active`]); the others stay at rest.
fn write_weighted(
    binding: &Binding,
    lattice: &Lattice,
    blend: f32,
    rest: &RestMesh,
    mask: Option<&mut MaskState>,
    mesh: &mut Mesh,
) -> Result<Option<bool>, Problem> {
    let n = rest.positions.len();
    let bound = binding.len();
    let (mut full, mut jacobians) = (vec![Vec3::ZERO; bound], vec![Mat3::ZERO; bound]);
    let mut targets = DeformTargets::positions(&mut full);
    targets.jacobians = Some(&mut jacobians);
    binding
        .deform(lattice, targets)
        .map_err(Problem::DeformFailed)?;
    let mut b = buffers(mesh, n);
    if b.positions.is_none() {
        return Err(Problem::CopyUnwritable);
    }
    let m = mask.as_deref();
    let active = m.and_then(|m| m.active.as_deref());
    let vertex = |k: usize| active.map_or(k, |a| a[k] as usize);
    let mut folded = false;
    for (k, (f, j)) in full.iter().zip(&jacobians).enumerate() {
        let i = vertex(k);
        let x = rest.positions[i];
        let share = blend * m.map_or(1.0, |m| m.weights[i]);
        let grad = m
            .and_then(|m| m.gradients.as_ref())
            .map_or(Vec3::ZERO, |g| g[i] * blend);
        let (position, j) = ffd_core::weighted(x, *f, *j, share, grad);
        folded |= b.put(rest, i, position, &j);
    }
    if m.is_some_and(|m| m.reset_inactive) {
        // Vertices the mask leaves out are not bound: put them back at rest once.
        let mut bound_here = vec![false; n];
        for k in 0..bound {
            bound_here[vertex(k)] = true;
        }
        for i in (0..n).filter(|i| !bound_here[*i]) {
            b.put_rest(rest, i);
        }
    }
    if let Some(mask) = mask {
        mask.reset_inactive = false;
    }
    Ok(b.ratios.is_some().then_some(folded))
}

/// Drops from the copy the attributes the mesh's masks consume (of [`ATTRIBUTE_FFD_WEIGHTS`]
/// and the vertex colour: neither uploaded nor tinting the mesh), and puts back from the source
/// one that no mask consumes (any more). Other attributes, and those a game adds to the
/// copy itself, are left alone; the copy is only touched when one of these changes.
pub(crate) fn sync_mask_attributes(
    meshes: &mut Assets<Mesh>,
    source: &Handle<Mesh>,
    copy: &Handle<Mesh>,
    consumed: &[MeshVertexAttribute],
) -> Result<(), Problem> {
    for attribute in ATTRIBUTE_FFD_WEIGHTS
        .into_iter()
        .chain([Mesh::ATTRIBUTE_COLOR])
    {
        let consuming = consumed.iter().any(|c| c.id == attribute.id);
        let Some(has) = meshes
            .get(copy)
            .map(|m| m.try_contains_attribute(attribute.id))
        else {
            return Ok(());
        };
        let has = has.map_err(|_| Problem::CopyUnwritable)?;
        if consuming && has {
            meshes
                .get_mut(copy)
                .map(|m| m.try_remove_attribute(attribute.id))
                .transpose()
                .map_err(|_| Problem::CopyUnwritable)?;
        } else if !consuming && !has {
            // Copied back only when the source has it (a mask stopped consuming it).
            let values = meshes
                .get(source)
                .and_then(|m| m.try_attribute(attribute.id).ok().cloned());
            // (`get_mut` alone would mark the copy modified.)
            if let Some(values) = values
                && let Some(mesh) = meshes.get_mut(copy)
            {
                mesh.try_insert_attribute(attribute, values)
                    .map_err(|_| Problem::CopyUnwritable)?;
            }
        }
    }
    Ok(())
}

/// Adds one control point's displacement to the copy's positions (normals wait for the
/// exact re-sum).
pub(crate) fn add_influence(
    binding: &Binding,
    lattice: &Lattice,
    index: UVec3,
    delta: Vec3,
    mesh: &mut Mesh,
) -> Result<(), FfdError> {
    match buffers(mesh, binding.len()).positions {
        Some(p) => binding.add_point_influence(lattice, index, delta, bytemuck::cast_slice_mut(p)),
        None => Err(FfdError::LatticeMismatch),
    }
}
