//! Reading rest attributes from a `Mesh` and writing deformed ones into its copy.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::VertexAttributeValues;
use bevy::prelude::*;
use ffd_core::{Binding, DeformTargets, FfdError, Lattice};

use crate::ATTRIBUTE_FFD_VOLUME_RATIO;
use crate::problem::Problem;
use crate::protocol::RestMesh;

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
/// X + `blend`·(F(X) − X) (see [`Effective`](crate::protocol::Effective)). Returns
/// whether det(J) ≤ 0 somewhere (a fold), when it was written.
pub(crate) fn write_full(
    binding: &Binding,
    lattice: &Lattice,
    blend: f32,
    rest: &RestMesh,
    mesh: &mut Mesh,
) -> Result<Option<bool>, Problem> {
    if blend != 1.0 {
        return write_blended(binding, lattice, blend, rest, mesh);
    }
    let b = buffers(mesh, rest.positions.len());
    let mut ratios = b.ratios;
    let Some(positions) = b.positions else {
        return Err(Problem::CopyUnwritable);
    };
    let normals = rest.normals.as_deref().zip(
        b.normals
            .map(|v| bytemuck::cast_slice_mut::<_, Vec3>(v.as_mut_slice())),
    );
    let tangents = rest.tangents.as_deref().zip(
        b.tangents
            .map(|v| bytemuck::cast_slice_mut::<_, Vec4>(v.as_mut_slice())),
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

/// [`write_full`] for a blend below 1 (a rational lattice at a strength between 0 and 1):
/// X' = X + b·(F(X) − X) has the Jacobian J' = (1 − b)·I + b·J, which transforms the
/// normals (cofactor), tangents and det as J does on the full path.
fn write_blended(
    binding: &Binding,
    lattice: &Lattice,
    blend: f32,
    rest: &RestMesh,
    mesh: &mut Mesh,
) -> Result<Option<bool>, Problem> {
    let n = rest.positions.len();
    let (mut full, mut jacobians) = (vec![Vec3::ZERO; n], vec![Mat3::ZERO; n]);
    let mut targets = DeformTargets::positions(&mut full);
    targets.jacobians = Some(&mut jacobians);
    binding
        .deform(lattice, targets)
        .map_err(Problem::DeformFailed)?;
    let b = buffers(mesh, n);
    let Some(positions) = b.positions else {
        return Err(Problem::CopyUnwritable);
    };
    let blended = |i: usize| Mat3::IDENTITY * (1.0 - blend) + jacobians[i] * blend;
    for (i, out) in positions.iter_mut().enumerate() {
        let x = rest.positions[i];
        *out = (x + (full[i] - x) * blend).to_array();
    }
    if let (Some(rest_n), Some(out)) = (&rest.normals, b.normals) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = ffd_core::transform_normal(blended(i), rest_n[i]).to_array();
        }
    }
    if let (Some(rest_t), Some(out)) = (&rest.tangents, b.tangents) {
        for (i, o) in out.iter_mut().enumerate() {
            let t = rest_t[i].truncate();
            let moved = (blended(i) * t).try_normalize().unwrap_or(t);
            *o = moved.extend(rest_t[i].w).to_array();
        }
    }
    Ok(b.ratios.map(|r| {
        let mut folded = false;
        for (i, d) in r.iter_mut().enumerate() {
            *d = blended(i).determinant();
            folded |= *d <= 0.0;
        }
        folded
    }))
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
