//! Loading and exporting OBJ meshes, with messages a person can act on.

use std::path::{Path, PathBuf};

use bevy::mesh::{Indices, Mesh, VertexAttributeValues};
use bevy_obj::ObjSettings;

/// Reads an OBJ file into a mesh (through `bevy_obj`, the same loader the asset server
/// uses). Missing files, parse errors and files without vertices are errors.
pub fn load(path: &Path) -> Result<Mesh, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    parse(&bytes).map_err(|e| format!("{}: {e}", path.display()))
}

/// Parses OBJ bytes into a mesh; normals are computed if the file has none.
pub fn parse(bytes: &[u8]) -> Result<Mesh, String> {
    let mesh = bevy_obj::mesh::load_obj_as_mesh(bytes, &ObjSettings::default())
        .map_err(|e| format!("not a valid OBJ file ({e})"))?;
    if mesh.count_vertices() == 0 {
        return Err("the OBJ file has no faces to show".into());
    }
    Ok(mesh)
}

/// Writes `mesh` (positions, normals, UVs, triangles) as an OBJ file at `path` and returns
/// its absolute path.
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
    // bevy_obj flips v on load; flip back so a round trip is the identity.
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
