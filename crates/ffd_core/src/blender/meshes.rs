//! Meshes' vertices by name, as JSON: what `blender_apply` writes
//! (`{"objects": {"<mesh name>": [[x, y, z], ...]}}`) and what the reference data holds of
//! Blender's evaluated meshes (the same, and `{"frames": {"<frame>": {...}}}` for
//! animations), and the error measure they are compared by.

use glam::Vec3;

use super::json::Json;
use crate::FfdError;

/// Each mesh's vertices, by mesh name, in file order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MeshVertices(pub Vec<(String, Vec<Vec3>)>);

fn bad(problem: impl Into<String>) -> FfdError {
    FfdError::BlenderScene {
        problem: problem.into(),
    }
}

fn meshes(v: &Json, context: &str) -> Result<MeshVertices, FfdError> {
    let Json::Object(members) = v else {
        return Err(bad(format!("{context}: expected an object of meshes")));
    };
    let mut out = Vec::with_capacity(members.len());
    for (name, points) in members {
        let ctx = format!("{context}, mesh '{name}'");
        let p = points
            .array(&ctx)?
            .iter()
            .map(|p| {
                p.numbers::<3>(&ctx)
                    .map(|[x, y, z]| Vec3::new(x as f32, y as f32, z as f32))
            })
            .collect::<Result<_, _>>()?;
        out.push((name.clone(), p));
    }
    Ok(MeshVertices(out))
}

impl MeshVertices {
    /// Reads `{"objects": {...}}` (other members are ignored).
    ///
    /// # Errors
    /// [`FfdError::BlenderScene`] naming what is malformed.
    pub fn from_json(text: &str) -> Result<Self, FfdError> {
        let doc = Json::parse(text)?;
        meshes(doc.field("objects", "document")?, "objects")
    }

    /// Reads `{"frames": {"<frame>": {...}}}`: the meshes at each frame, in file order.
    ///
    /// # Errors
    /// [`FfdError::BlenderScene`] naming what is malformed (a frame that is no whole
    /// number included).
    pub fn frames_from_json(text: &str) -> Result<Vec<(i32, Self)>, FfdError> {
        let doc = Json::parse(text)?;
        let Json::Object(frames) = doc.field("frames", "document")? else {
            return Err(bad("frames: expected an object"));
        };
        frames
            .iter()
            .map(|(f, v)| {
                let frame = f
                    .parse()
                    .map_err(|_| bad(format!("frame \"{f}\" is no whole number")))?;
                Ok((frame, meshes(v, &format!("frame {f}"))?))
            })
            .collect()
    }

    /// The vertices of mesh `name`.
    pub fn get(&self, name: &str) -> Option<&[Vec3]> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| &v[..])
    }

    /// `{"objects": {...}}`, numbers as Rust writes f32 (the shortest text that reads back
    /// as the same number).
    pub fn to_json(&self) -> String {
        let mut out = String::from("{\"objects\":{");
        for (i, (name, points)) in self.0.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            push_string(&mut out, name);
            out.push_str(":[");
            for (j, p) in points.iter().enumerate() {
                if j > 0 {
                    out.push(',');
                }
                let [x, y, z] = p.to_array().map(number);
                out.push_str(&format!("[{x},{y},{z}]"));
            }
            out.push(']');
        }
        out.push_str("}}\n");
        out
    }
}

/// A finite f32 as JSON; `null` for NaN and infinities, which JSON has no numbers for.
fn number(x: f32) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        "null".to_owned()
    }
}

fn push_string(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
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

#[cfg(test)]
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
