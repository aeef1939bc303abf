//! Reading rest attributes from a `Mesh` and writing deformed ones into its copy.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::VertexAttributeValues;
use bevy::prelude::*;
use ffd_core::{Binding, DeformTargets, FfdError, Lattice};

use crate::ATTRIBUTE_FFD_VOLUME_RATIO;
use crate::protocol::RestMesh;
use crate::warnings::Problem;

/// A mesh that cannot be deformed: why, as a problem kind and a message.
pub(crate) type Refusal = (Problem, String);

/// What [`read_rest`] found: the rest data, and a note about attributes it will leave
/// alone.
pub(crate) struct ReadRest {
    pub(crate) rest: RestMesh,
    pub(crate) skipped: Option<String>,
}

/// Reads the rest data of a mesh: Float32x3 positions (required, finite), and Float32x3
/// normals and Float32x4 tangents where present in those formats.
pub(crate) fn read_rest(mesh: &Mesh) -> Result<ReadRest, Refusal> {
    let positions: Vec<Vec3> = match mesh.try_attribute(Mesh::ATTRIBUTE_POSITION) {
        Ok(VertexAttributeValues::Float32x3(p)) => p.iter().map(|p| Vec3::from(*p)).collect(),
        Ok(other) => {
            return Err((
                Problem::BadMesh,
                format!(
                    "mesh positions are {}, not Float32x3; mesh left as it is",
                    other.enum_variant_name()
                ),
            ));
        }
        Err(e) => {
            return Err((
                Problem::BadMesh,
                format!("mesh has no readable positions ({e}); mesh left as it is"),
            ));
        }
    };
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err((
            Problem::NonFiniteVertex,
            format!("mesh vertex {i} is NaN or infinite; mesh left as it is"),
        ));
    }
    let n = positions.len();
    let mut skipped = Vec::new();
    let normals = match mesh.try_attribute(Mesh::ATTRIBUTE_NORMAL) {
        Ok(VertexAttributeValues::Float32x3(v)) if v.len() == n => {
            Some(v.iter().map(|v| Vec3::from(*v)).collect())
        }
        Ok(other) => {
            skipped.push(format!(
                "normals ({} × {})",
                other.enum_variant_name(),
                other.len()
            ));
            None
        }
        Err(_) => None,
    };
    let tangents = match mesh.try_attribute(Mesh::ATTRIBUTE_TANGENT) {
        Ok(VertexAttributeValues::Float32x4(v)) if v.len() == n => {
            Some(v.iter().map(|v| Vec4::from(*v)).collect())
        }
        Ok(other) => {
            skipped.push(format!(
                "tangents ({} × {})",
                other.enum_variant_name(),
                other.len()
            ));
            None
        }
        Err(_) => None,
    };
    let (min, max) = positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let skipped = (!skipped.is_empty()).then(|| {
        format!(
            "{} are not in the format the plugin deforms (normals Float32x3, tangents \
             Float32x4, one per vertex); they are left as they are, positions deform",
            skipped.join(" and ")
        )
    });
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
/// (filled with 1, the rest value, until the next full write).
pub(crate) fn set_volume_ratio_attribute(mesh: &mut Mesh, n: usize, wanted: bool) {
    let has = mesh.contains_attribute(ATTRIBUTE_FFD_VOLUME_RATIO);
    if wanted && !has {
        mesh.insert_attribute(ATTRIBUTE_FFD_VOLUME_RATIO, vec![1.0f32; n]);
    } else if !wanted && has {
        mesh.remove_attribute(ATTRIBUTE_FFD_VOLUME_RATIO);
    }
}

/// Deforms positions, and normals, tangents and det(J) where the copy has them, straight
/// into the copy's vertex buffers (in place: no attribute is removed or re-inserted).
/// Returns whether det(J) ≤ 0 somewhere (a fold), when it was written.
pub(crate) fn write_full(
    binding: &Binding,
    lattice: &Lattice,
    rest: &RestMesh,
    mesh: &mut Mesh,
) -> Result<Option<bool>, String> {
    let b = buffers(mesh, rest.positions.len());
    let mut ratios = b.ratios;
    let Some(positions) = b.positions else {
        return Err("the deformed copy lost its positions; mesh left as it is".into());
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
        .map_err(|e| format!("{e}; mesh keeps its last shape"))?;
    Ok(ratios.map(|r| r.iter().any(|d| *d <= 0.0)))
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
