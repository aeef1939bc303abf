//! OBJ files with their own indexing kept: positions, UVs and normals are indexed
//! separately in OBJ, while a render mesh splits a vertex at every UV or normal seam. So
//! a mesh read here remembers which `v` each render vertex came from and the file's
//! polygons, and [`export`] writes the deformed mesh back with the file's `v`, `vt` and
//! faces: a modelling tool re-imports it with its vertex count and open edges intact.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Indices, Mesh, PrimitiveTopology, VertexAttributeValues};
use bevy::prelude::*;

/// One polygon corner: indices (0-based) into the file's `v` and `vt`, and the render
/// vertex that carries it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Corner {
    v: u32,
    vt: Option<u32>,
    vertex: u32,
}

/// How a render mesh maps back to the OBJ file it was read from.
#[derive(Component, Clone, Debug, Default)]
pub struct ObjSource {
    /// The file's `v` positions.
    positions: Vec<Vec3>,
    /// The file's `vt`, as written (not flipped).
    uvs: Vec<[f32; 2]>,
    /// The file's polygons.
    faces: Vec<Vec<Corner>>,
    /// For each `v`, a render vertex that carries it (`None` if no face uses it).
    vertex_of: Vec<Option<u32>>,
}

impl ObjSource {
    /// Number of `v` lines of the file.
    pub fn position_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces (polygons) of the file.
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }
}

/// An OBJ index (1-based, or negative for "from the end") as a 0-based index.
fn index(token: &str, count: usize, line: usize) -> Result<u32, String> {
    let i: i64 = token
        .parse()
        .map_err(|_| format!("line {line}: bad index {token:?}"))?;
    let i = if i < 0 { count as i64 + i } else { i - 1 };
    if i < 0 || i >= count as i64 {
        return Err(format!("line {line}: index {token} out of range"));
    }
    Ok(i as u32)
}

fn floats<const N: usize>(parts: &[&str], line: usize) -> Result<[f32; N], String> {
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p
            .parse()
            .map_err(|_| format!("line {line}: bad number {p:?}"))?;
    }
    if parts.len() < N {
        return Err(format!("line {line}: expected {N} numbers"));
    }
    Ok(out)
}

/// Reads OBJ text: the render mesh (positions, normals from `vn` or computed, UVs with v
/// flipped as Bevy expects) and the file's indexing.
pub fn parse(text: &str) -> Result<(Mesh, ObjSource), String> {
    let mut src = ObjSource::default();
    let mut file_normals: Vec<Vec3> = Vec::new();
    // Render vertices: one per distinct (v, vt, vn).
    let mut vertices: HashMap<(u32, Option<u32>, Option<u32>), u32> = HashMap::new();
    let mut keys: Vec<(u32, Option<u32>, Option<u32>)> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let mut parts = raw.split_whitespace();
        let Some(tag) = parts.next() else { continue };
        let rest: Vec<&str> = parts.collect();
        match tag {
            "v" => src
                .positions
                .push(Vec3::from_array(floats::<3>(&rest, line)?)),
            "vt" => src.uvs.push(floats::<2>(&rest, line)?),
            "vn" => file_normals.push(Vec3::from_array(floats::<3>(&rest, line)?)),
            "f" => {
                if rest.len() < 3 {
                    return Err(format!("line {line}: a face needs three corners"));
                }
                let mut face = Vec::with_capacity(rest.len());
                for corner in rest {
                    let mut it = corner.split('/');
                    let v = index(it.next().unwrap_or(""), src.positions.len(), line)?;
                    let vt = match it.next() {
                        Some(t) if !t.is_empty() => Some(index(t, src.uvs.len(), line)?),
                        _ => None,
                    };
                    let vn = match it.next() {
                        Some(t) if !t.is_empty() => Some(index(t, file_normals.len(), line)?),
                        _ => None,
                    };
                    let key = (v, vt, vn);
                    let vertex = *vertices.entry(key).or_insert_with(|| {
                        keys.push(key);
                        keys.len() as u32 - 1
                    });
                    face.push(Corner { v, vt, vertex });
                }
                src.faces.push(face);
            }
            _ => {} // o, g, s, usemtl, mtllib, comments: not geometry
        }
    }
    if src.faces.is_empty() {
        return Err("the OBJ file has no faces to show".into());
    }
    src.vertex_of = vec![None; src.positions.len()];
    for (i, (v, _, _)) in keys.iter().enumerate() {
        src.vertex_of[*v as usize].get_or_insert(i as u32);
    }
    let positions: Vec<[f32; 3]> = keys
        .iter()
        .map(|(v, _, _)| src.positions[*v as usize].to_array())
        .collect();
    // Fans: the file's polygons as triangles.
    let mut indices = Vec::new();
    for face in &src.faces {
        for k in 1..face.len() - 1 {
            indices.extend([face[0].vertex, face[k].vertex, face[k + 1].vertex]);
        }
    }
    let mut mesh = Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    );
    mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, positions);
    if keys.iter().all(|(_, vt, _)| vt.is_some()) {
        let uvs: Vec<[f32; 2]> = keys
            .iter()
            .map(|(_, vt, _)| {
                let [u, v] = src.uvs[vt.expect("checked") as usize];
                [u, 1.0 - v]
            })
            .collect();
        mesh.insert_attribute(Mesh::ATTRIBUTE_UV_0, uvs);
    }
    mesh.insert_indices(Indices::U32(indices));
    if keys.iter().all(|(_, _, vn)| vn.is_some()) {
        let normals: Vec<[f32; 3]> = keys
            .iter()
            .map(|(_, _, vn)| file_normals[vn.expect("checked") as usize].to_array())
            .collect();
        mesh.insert_attribute(Mesh::ATTRIBUTE_NORMAL, normals);
    } else {
        mesh.compute_smooth_normals();
    }
    Ok((mesh, src))
}

/// Writes `mesh` (a deformed copy of the mesh `source` was read with) with the file's
/// own indexing: its `v` (deformed), its `vt`, one `vn` per render vertex (the deformed
/// normals), and its polygons. Returns the absolute path.
pub fn export(mesh: &Mesh, source: &ObjSource, path: &Path) -> Result<PathBuf, String> {
    use std::fmt::Write;
    let f3 = |id| match mesh.attribute(id) {
        Some(VertexAttributeValues::Float32x3(v)) => Some(v),
        _ => None,
    };
    let positions = f3(Mesh::ATTRIBUTE_POSITION).ok_or("the mesh has no Float32x3 positions")?;
    let normals = f3(Mesh::ATTRIBUTE_NORMAL);
    let render_count = source
        .faces
        .iter()
        .flatten()
        .map(|c| c.vertex + 1)
        .max()
        .unwrap_or(0);
    if positions.len() != render_count as usize {
        return Err("the mesh no longer matches the OBJ file it was read from".into());
    }
    let mut s = String::from("# exported by the bevy_ffd ball demo (the source file's indexing)\n");
    for (v, vertex) in source.positions.iter().zip(&source.vertex_of) {
        // A `v` no face uses was not deformed: it stays where the file had it.
        let p = vertex.map_or(*v, |i| Vec3::from(positions[i as usize]));
        let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
    }
    for [u, v] in &source.uvs {
        let _ = writeln!(s, "vt {u} {v}");
    }
    for n in normals.iter().flat_map(|n| n.iter()) {
        let _ = writeln!(s, "vn {} {} {}", n[0], n[1], n[2]);
    }
    for face in &source.faces {
        s.push('f');
        for c in face {
            let _ = match (c.vt, normals.is_some()) {
                (Some(t), true) => write!(s, " {}/{}/{}", c.v + 1, t + 1, c.vertex + 1),
                (None, true) => write!(s, " {}//{}", c.v + 1, c.vertex + 1),
                (Some(t), false) => write!(s, " {}/{}", c.v + 1, t + 1),
                (None, false) => write!(s, " {}", c.v + 1),
            };
        }
        s.push('\n');
    }
    std::fs::write(path, s).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf()))
}
