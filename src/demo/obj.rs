//! Loading and exporting OBJ meshes, with messages a person can act on.

use std::path::{Path, PathBuf};

use bevy::mesh::{Indices, Mesh, VertexAttributeValues};

pub use super::obj_topology::ObjSource;

/// Reads an OBJ file into a mesh, with the file's indexing for [`export_like_source`].
/// Missing files, parse errors and files without faces are errors.
pub fn load(path: &Path) -> Result<(Mesh, ObjSource), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    parse(&bytes).map_err(|e| format!("{}: {e}", path.display()))
}

/// Parses OBJ bytes into a mesh (normals computed if the file has none) and the file's
/// indexing.
pub fn parse(bytes: &[u8]) -> Result<(Mesh, ObjSource), String> {
    let text = std::str::from_utf8(bytes).map_err(|_| "not a valid OBJ file (not text)")?;
    super::obj_topology::parse(text).map_err(|e| format!("not a valid OBJ file ({e})"))
}

/// Writes a deformed mesh with the indexing of the file it was read from (see
/// [`ObjSource`]): same `v` count, same faces, so it re-imports without seams.
pub fn export_like_source(mesh: &Mesh, source: &ObjSource, path: &Path) -> Result<PathBuf, String> {
    super::obj_topology::export(mesh, source, path)
}

/// Writes `mesh` (positions, normals, UVs, triangles) as an OBJ file at `path`, one `v`
/// per render vertex (for meshes that did not come from an OBJ file), and returns its
/// absolute path.
pub fn export(mesh: &Mesh, path: &Path) -> Result<PathBuf, String> {
    use std::fmt::Write;
    let f3 = |id| match mesh.attribute(id) {
        Some(VertexAttributeValues::Float32x3(v)) => Some(v.clone()),
        _ => None,
    };
    let positions = f3(Mesh::ATTRIBUTE_POSITION).ok_or("the mesh has no Float32x3 positions")?;
    let normals = f3(Mesh::ATTRIBUTE_NORMAL);
    let uvs = match mesh.attribute(Mesh::ATTRIBUTE_UV_0) {
        Some(VertexAttributeValues::Float32x2(v)) => Some(v.clone()),
        _ => None,
    };
    let mut s = String::from("# exported by the bevy_ffd ball demo\n");
    for p in &positions {
        let _ = writeln!(s, "v {} {} {}", p[0], p[1], p[2]);
    }
    for n in normals.iter().flatten() {
        let _ = writeln!(s, "vn {} {} {}", n[0], n[1], n[2]);
    }
    // OBJ's v runs the other way: flip back so a round trip is the identity.
    for t in uvs.iter().flatten() {
        let _ = writeln!(s, "vt {} {}", t[0], 1.0 - t[1]);
    }
    let indices: Vec<usize> = match mesh.indices() {
        Some(Indices::U32(i)) => i.iter().map(|&i| i as usize).collect(),
        Some(Indices::U16(i)) => i.iter().map(|&i| i as usize).collect(),
        None => (0..positions.len()).collect(),
    };
    for tri in indices.chunks_exact(3) {
        let v = |i: usize| match (uvs.is_some(), normals.is_some()) {
            (true, true) => format!("{0}/{0}/{0}", i + 1),
            (false, true) => format!("{0}//{0}", i + 1),
            (true, false) => format!("{0}/{0}", i + 1),
            (false, false) => format!("{}", i + 1),
        };
        let _ = writeln!(s, "f {} {} {}", v(tri[0]), v(tri[1]), v(tri[2]));
    }
    std::fs::write(path, s).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf()))
}
