//! [`MeshVertices`] as JSON (feature `json`): `{"objects": {"<mesh name>": [[x, y, z],
//! ...]}}` and `{"frames": {"<frame>": {...}}}`, read with serde in file order (a JSON
//! object's members are a list here, not a map: the reference data is compared mesh by
//! mesh in the order Blender wrote them) and with the reading policy of `read.rs`
//! (strict JSON, a name given twice refused, numbers finite as f32).

use std::fmt;
use std::marker::PhantomData;

use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::ser::{SerializeMap, Serializer};
use serde::{Deserialize, Serialize};

use super::MeshVertices;
use super::read::{parse, points};
use crate::FfdError;

/// A JSON object's members in file order; a key given twice is an error.
struct Members<V>(Vec<(String, V)>);

impl<'de, V: Deserialize<'de>> Deserialize<'de> for Members<V> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Ordered<V>(PhantomData<V>);
        impl<'de, V: Deserialize<'de>> Visitor<'de> for Ordered<V> {
            type Value = Members<V>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Members<V>, A::Error> {
                let mut out: Vec<(String, V)> = Vec::new();
                while let Some(key) = map.next_key::<String>()? {
                    if out.iter().any(|(k, _)| *k == key) {
                        return Err(de::Error::custom(format_args!("duplicate member `{key}`")));
                    }
                    let value = map.next_value()?;
                    out.push((key, value));
                }
                Ok(Members(out))
            }
        }
        d.deserialize_map(Ordered(PhantomData))
    }
}

type Meshes = Members<Vec<[f64; 3]>>;

#[derive(Deserialize)]
struct ObjectsDoc {
    objects: Meshes,
}

#[derive(Deserialize)]
struct FramesDoc {
    frames: Members<Meshes>,
}

fn meshes(m: Meshes, path: &str) -> Result<MeshVertices, FfdError> {
    m.0.into_iter()
        .map(|(name, p)| {
            let v = points(&p, &format!("{path}.{name}"))?;
            Ok((name, v))
        })
        .collect::<Result<_, _>>()
        .map(MeshVertices)
}

impl Serialize for MeshVertices {
    /// `{"<mesh name>": [[x, y, z], ...], ...}` in order.
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (name, points) in &self.0 {
            let points: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
            map.serialize_entry(name, &points)?;
        }
        map.end()
    }
}

impl MeshVertices {
    /// Reads `{"objects": {...}}` (other members are ignored).
    ///
    /// # Errors
    /// [`FfdError::BlenderScene`] naming the path of what is malformed.
    pub fn from_json(text: &str) -> Result<Self, FfdError> {
        let doc: ObjectsDoc = parse(text)?;
        meshes(doc.objects, "objects")
    }

    /// Reads `{"frames": {"<frame>": {...}}}`: the meshes at each frame, in file order.
    ///
    /// # Errors
    /// [`FfdError::BlenderScene`] naming what is malformed (a frame that is no whole
    /// number included).
    pub fn frames_from_json(text: &str) -> Result<Vec<(i32, Self)>, FfdError> {
        let doc: FramesDoc = parse(text)?;
        doc.frames
            .0
            .into_iter()
            .map(|(f, m)| {
                let frame = f.parse().map_err(|_| FfdError::BlenderScene {
                    problem: format!("frames.{f}: frame \"{f}\" is no whole number"),
                })?;
                Ok((frame, meshes(m, &format!("frames.{f}"))?))
            })
            .collect()
    }

    /// `{"objects": {...}}`, numbers as Rust writes f32 (the shortest text that reads back
    /// as the same number); `null` for NaN and infinities, which JSON has no numbers for
    /// (and which [`MeshVertices::from_json`] refuses).
    pub fn to_json(&self) -> String {
        #[derive(Serialize)]
        struct Doc<'a> {
            objects: &'a MeshVertices,
        }
        let mut out = serde_json::to_string(&Doc { objects: self })
            .expect("serialising names and numbers cannot fail");
        out.push('\n');
        out
    }
}
