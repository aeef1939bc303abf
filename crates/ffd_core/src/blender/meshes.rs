//! Meshes' vertices by name, as JSON: what `blender_apply` writes
//! (`{"objects": {"<mesh name>": [[x, y, z], ...]}}`) and what the reference data holds of
//! Blender's evaluated meshes (the same, and `{"frames": {"<frame>": {...}}}` for
//! animations), and the error measure they are compared by. Reading and writing them
//! (feature `json`) is in `meshes_json.rs`.

use glam::Vec3;

/// Each mesh's vertices, by mesh name, in file order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MeshVertices(pub Vec<(String, Vec<Vec3>)>);

impl MeshVertices {
    /// The vertices of mesh `name`.
    pub fn get(&self, name: &str) -> Option<&[Vec3]> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| &v[..])
    }
}

/// The measure Blender's output is matched by: the largest |got − want| over the vertices,
/// divided by the diagonal of `want`'s bounding box (1 where it is a point). `None` for
/// vertex lists of different lengths.
pub fn diagonal_error(got: &[Vec3], want: &[Vec3]) -> Option<f32> {
    if got.len() != want.len() {
        return None;
    }
    let (lo, hi) = want
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let diagonal = (hi - lo).length();
    let worst = got
        .iter()
        .zip(want)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f32::max);
    Some(if diagonal > 0.0 {
        worst / diagonal
    } else {
        worst
    })
}

#[cfg(all(test, feature = "json"))]
mod tests {
    use super::*;

    #[test]
    fn round_trips_names_and_numbers() {
        let m = MeshVertices(vec![
            (
                "Cube \"1\"\\é".into(),
                vec![Vec3::new(0.1, -2.5e-8, 3.0), Vec3::splat(1.0 / 3.0)],
            ),
            ("Empty".into(), vec![]),
        ]);
        let back = MeshVertices::from_json(&m.to_json()).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.get("Empty"), Some(&[][..]));
        assert_eq!(
            diagonal_error(
                &[Vec3::ZERO, Vec3::X],
                &[Vec3::ZERO, Vec3::new(1.0, 0.0, 0.1)]
            ),
            Some(0.1 / 1.0f32.hypot(0.1))
        );
        assert_eq!(diagonal_error(&[Vec3::ZERO], &[]), None);
    }
}
