//! Writing a stack's result into the deformed copy: positions alone (a drag's step), every
//! vertex from its position and composed Jacobian, or a sequential stack's last layer
//! straight from the kernel onto the attributes the layers before it produced
//! ([`Upstream`], [`write_last_layer`]).

use bevy::prelude::*;
use ffd_core::{Binding, DeformTargets, FfdError, Lattice};

use super::{attribute_targets, buffers};
use crate::problem::Problem;
use crate::protocol::RestMesh;

/// Refuses positions of which one is NaN or infinite (a layer strength so large that the
/// result overflows f32), before anything is written: the mesh keeps its last shape.
fn all_finite(positions: &[Vec3]) -> Result<(), Problem> {
    ffd_core::all_finite(positions, "deformed position").map_err(Problem::DeformFailed)
}

/// Writes positions alone (a drag's incremental step; normals wait for the re-sum).
pub(crate) fn write_positions(positions: &[Vec3], mesh: &mut Mesh) -> Result<(), Problem> {
    all_finite(positions)?;
    match buffers(mesh, positions.len()).positions {
        Some(out) => {
            out.copy_from_slice(bytemuck::cast_slice(positions));
            Ok(())
        }
        None => Err(Problem::CopyUnwritable),
    }
}

/// Writes every vertex from its deformed position and Jacobian (normals by the cofactor,
/// tangents by J, det(J)), as a stack of layers computed them: [`Buffers::put`] for
/// every vertex, one attribute at a time on all cores.
pub(crate) fn write_deformed(
    rest: &RestMesh,
    positions: &[Vec3],
    jacobians: &[Mat3],
    mesh: &mut Mesh,
) -> Result<Option<bool>, Problem> {
    use rayon::prelude::*;
    const MIN: usize = 4096;
    all_finite(positions)?;
    let b = buffers(mesh, rest.positions.len());
    let Some(out) = b
        .positions
        .filter(|_| positions.len() == rest.positions.len())
    else {
        return Err(Problem::CopyUnwritable);
    };
    out.par_iter_mut()
        .with_min_len(MIN)
        .zip(positions)
        .for_each(|(o, p)| *o = p.to_array());
    if let (Some(r), Some(out)) = (&rest.normals, b.normals) {
        out.par_iter_mut()
            .with_min_len(MIN)
            .zip(r.par_iter().zip(jacobians))
            .for_each(|(o, (n, j))| *o = ffd_core::transform_normal(*j, *n).to_array());
    }
    if let (Some(r), Some(out)) = (&rest.tangents, b.tangents) {
        out.par_iter_mut()
            .with_min_len(MIN)
            .zip(r.par_iter().zip(jacobians))
            .for_each(|(o, (t, j))| {
                let v = t.truncate();
                *o = (*j * v).try_normalize().unwrap_or(v).extend(t.w).to_array();
            });
    }
    Ok(b.ratios.map(|out| {
        out.par_iter_mut()
            .with_min_len(MIN)
            .zip(jacobians)
            .map(|(o, j)| {
                *o = j.determinant();
                *o <= 0.0
            })
            .reduce(|| false, |a, b| a || b)
    }))
}

/// What a sequential stack's layers up to one show, as attributes: the normals
/// normalize(cof(J)·n), tangents normalize(J·t) (w kept) and det J of their composed
/// Jacobian J. A last layer with Jacobian J_L then shows cof(J_L·J)·n ∝ cof(J_L)·(cof(J)·n),
/// J_L·J·t and det J_L · det J: the kernel transforms these as it transforms a rest
/// mesh's, with no per-vertex Jacobian product (made once per change of those layers).
pub(crate) struct Upstream {
    normals: Option<Vec<Vec3>>,
    tangents: Option<Vec<Vec4>>,
    /// `None`: left out, for a copy without the det(J) attribute.
    dets: Option<Vec<f32>>,
}

impl Upstream {
    /// A first layer's, filled by the kernel in the pass that deforms the rest shape
    /// (`binding` bound to it): F's positions into `positions`, and what F shows of the
    /// rest attributes into `self`, whose buffers are reused (det J only where `ratios`:
    /// the copy writes them, `FfdMeshState::writes_ratio`). F's Jacobians are not
    /// stored: a last layer written onto this reads only what it shows (the stack forms
    /// them again only if it comes to need them, `StackState::run`).
    pub(crate) fn deform_rest(
        reuse: Option<Self>,
        binding: &Binding,
        lattice: &Lattice,
        rest: &RestMesh,
        positions: &mut [Vec3],
        ratios: bool,
    ) -> Result<Self, FfdError> {
        let n = rest.positions.len();
        let (normals, tangents, dets) =
            reuse.map_or((None, None, None), |u| (u.normals, u.tangents, u.dets));
        let mut normals = sized(normals, rest.normals.is_some(), n, Vec3::ZERO);
        let mut tangents = sized(tangents, rest.tangents.is_some(), n, Vec4::ZERO);
        let mut dets = sized(dets, ratios, n, 0.0);
        binding.deform(
            lattice,
            DeformTargets {
                positions,
                normals: rest.normals.as_deref().zip(normals.as_deref_mut()),
                tangents: rest.tangents.as_deref().zip(tangents.as_deref_mut()),
                volume_ratios: dets.as_deref_mut(),
                jacobians: None,
            },
        )?;
        Ok(Self {
            normals,
            tangents,
            dets,
        })
    }

    /// Whether it can be written onto a copy that does (`ratios`) or does not write det
    /// J.
    pub(crate) fn serves(&self, ratios: bool) -> bool {
        !ratios || self.dets.is_some()
    }

    /// From the composed Jacobians of the layers so far, and the rest attributes.
    pub(crate) fn of(rest: &RestMesh, jacobians: &[Mat3]) -> Self {
        use rayon::prelude::*;
        const MIN: usize = 4096;
        let normals = rest.normals.as_ref().map(|r| {
            r.par_iter()
                .zip(jacobians)
                .with_min_len(MIN)
                .map(|(n, j)| ffd_core::transform_normal(*j, *n))
                .collect()
        });
        let tangents = rest.tangents.as_ref().map(|r| {
            r.par_iter()
                .zip(jacobians)
                .with_min_len(MIN)
                .map(|(t, j)| {
                    let v = t.truncate();
                    (*j * v).try_normalize().unwrap_or(v).extend(t.w)
                })
                .collect()
        });
        let dets = Some(
            jacobians
                .par_iter()
                .with_min_len(MIN)
                .map(Mat3::determinant)
                .collect(),
        );
        Self {
            normals,
            tangents,
            dets,
        }
    }
}

/// `v` (or a new vector) holding `n` elements, where `wanted`.
fn sized<T: Copy>(v: Option<Vec<T>>, wanted: bool, n: usize, zero: T) -> Option<Vec<T>> {
    wanted.then(|| {
        let mut v = v.unwrap_or_default();
        v.resize(n, zero);
        v
    })
}

/// A sequential stack's last layer, unmasked and at full share (its output is F(Y)), bound
/// to its input Y (`input`): its positions into `positions` (the slot's, for drags and
/// the next exact write) and the copy, its normals, tangents and det(J) straight into the
/// copy from `upstream` (what the layers before show), in one pass of the kernel. Returns
/// whether det(J) ≤ 0 somewhere, when the copy has it. Nothing is written for an input
/// that is not finite (F of finite points with finite control points is finite).
pub(crate) fn write_last_layer(
    binding: &Binding,
    lattice: &Lattice,
    input: &[Vec3],
    upstream: &Upstream,
    rest: &RestMesh,
    positions: &mut Vec<Vec3>,
    mesh: &mut Mesh,
) -> Result<Option<bool>, Problem> {
    let n = rest.positions.len();
    all_finite(input)?;
    let b = buffers(mesh, n);
    let Some(out) = b.positions else {
        return Err(Problem::CopyUnwritable);
    };
    positions.resize(n, Vec3::ZERO);
    let (normals, tangents) = attribute_targets(
        upstream.normals.as_deref(),
        upstream.tangents.as_deref(),
        b.normals,
        b.tangents,
    );
    let mut ratios = b.ratios;
    binding
        .deform(
            lattice,
            DeformTargets {
                positions,
                normals,
                tangents,
                volume_ratios: ratios.as_deref_mut().map(Vec::as_mut_slice),
                jacobians: None,
            },
        )
        .map_err(Problem::DeformFailed)?;
    out.copy_from_slice(bytemuck::cast_slice(positions));
    let dets = upstream.dets.as_deref().unwrap_or_default();
    Ok(ratios.map(|r| {
        let mut folded = false;
        for (r, d) in r.iter_mut().zip(dets) {
            *r *= *d;
            folded |= *r <= 0.0;
        }
        folded
    }))
}
