//! Reading `.ffd.json` documents (format version 1, as `tools/blender/bevy_ffd_export.py`
//! writes them) into [`BlenderScene`]s with serde, naming the path of the value that is
//! missing or malformed (`objects[2].modifiers[0].strength`).
//!
//! The policy is strict where a lenient reading could mean two things, lenient where it
//! cannot:
//! - JSON itself as RFC 8259 has it (serde_json): no `NaN` or `Infinity`, no invalid
//!   escapes or lone surrogates, nothing after the document.
//! - A member given twice is refused (Python's `json`, which writes these files, would take
//!   the last, a first-wins reader the first: one file, two meanings).
//! - Counts and frames are whole numbers in the file (`2.5` or `2.0` points is refused);
//!   every number read as f32 must be finite as f32 (`1e39` is refused).
//! - The fps is finite and positive.
//! - Members this reader does not know are ignored (a later exporter may add some), and
//!   an optional member written as `null` is absent.

use glam::{Mat4, UVec3, Vec3};
use serde::Deserialize;

use super::{
    BlenderLattice, BlenderObject, BlenderScene, Interpolation, LatticeAnimation, LatticeModifier,
};
use crate::FfdError;

fn bad(problem: impl Into<String>) -> FfdError {
    FfdError::BlenderScene {
        problem: problem.into(),
    }
}

/// Deserialises `T` from `text`, naming the path of a value of the wrong shape.
pub(super) fn parse<'a, T: Deserialize<'a>>(text: &'a str) -> Result<T, FfdError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        if path == "." {
            bad(format!("JSON: {inner}"))
        } else {
            bad(format!("JSON at {path}: {inner}"))
        }
    })?;
    de.end().map_err(|e| bad(format!("JSON: {e}")))?;
    Ok(value)
}

/// The first two members, read alone where the scene cannot be.
#[derive(Deserialize)]
struct Header {
    format: Option<String>,
    version: Option<f64>,
}

#[derive(Deserialize)]
struct Scene {
    format: Option<String>,
    version: Option<f64>,
    blender: Option<String>,
    frame_current: i32,
    frame_start: i32,
    frame_end: i32,
    fps: Option<f64>,
    objects: Vec<Object>,
}

#[derive(Deserialize)]
struct Object {
    name: String,
    matrix_world: [[f64; 4]; 4],
    vertices: Vec<[f64; 3]>,
    modifiers: Vec<Modifier>,
}

#[derive(Deserialize)]
struct Modifier {
    name: String,
    strength: f64,
    vertex_group: Option<String>,
    weights: Option<Vec<f64>>,
    invert: Option<bool>,
    weight_attribute: Option<String>,
    lattice: Lattice,
}

#[derive(Deserialize)]
struct Lattice {
    name: String,
    matrix_world: [[f64; 4]; 4],
    points: [u32; 3],
    interpolation: [String; 3],
    outside: Option<bool>,
    point_weights: Option<Vec<f64>>,
    rest: Vec<[f64; 3]>,
    deformed: Vec<[f64; 3]>,
    animation: Option<Animation>,
}

#[derive(Deserialize)]
struct Animation {
    frame_start: i32,
    frame_end: i32,
    deformed: Vec<Vec<[f64; 3]>>,
}

impl BlenderScene {
    /// Reads a `.ffd.json` document (format version 1). The reading policy (strict JSON,
    /// no duplicate members, whole counts, finite numbers) is in the `read` module's docs
    /// and [`blender`](super)'s.
    ///
    /// # Errors
    /// [`FfdError::BlenderScene`] naming the path of what is missing or malformed.
    pub fn from_json(text: &str) -> Result<Self, FfdError> {
        // The scene first, for the path of a bad value; where it fails, the header alone
        // may say that this is another kind of file, named as such (not as a scene
        // missing its members).
        let scene = match parse::<Scene>(text) {
            Ok(scene) => scene,
            Err(e) => {
                if let Ok(h) = parse::<Header>(text) {
                    header(h.format.as_deref(), h.version)?;
                }
                return Err(e);
            }
        };
        header(scene.format.as_deref(), scene.version)?;
        let fps = scene.fps.map_or(Ok(24.0), |f| float(f, "fps"))?;
        if fps <= 0.0 {
            return Err(bad(format!("fps: {fps} frames per second")));
        }
        Ok(Self {
            blender: scene.blender.unwrap_or_default(),
            frame_current: scene.frame_current,
            frame_start: scene.frame_start,
            frame_end: scene.frame_end,
            fps,
            objects: scene
                .objects
                .into_iter()
                .enumerate()
                .map(|(i, o)| object(o, &format!("objects[{i}]")))
                .collect::<Result<_, _>>()?,
        })
    }
}

fn header(format: Option<&str>, version: Option<f64>) -> Result<(), FfdError> {
    let format = format.ok_or_else(|| bad("format: missing"))?;
    if format != "bevy_ffd lattices" {
        return Err(bad(format!(
            "not a bevy_ffd lattices file (format \"{format}\")"
        )));
    }
    match version {
        Some(1.0) => Ok(()),
        Some(v) => Err(bad(format!("format version {v}; this reader takes 1"))),
        None => Err(bad("version: missing")),
    }
}

/// `x` as f32, refused where it is not finite there (`1e39` overflows f32).
pub(super) fn float(x: f64, path: &str) -> Result<f32, FfdError> {
    let f = x as f32;
    if f.is_finite() {
        Ok(f)
    } else {
        Err(bad(format!("{path}: {x:?} is not a finite f32")))
    }
}

fn floats(v: &[f64], path: &str) -> Result<Vec<f32>, FfdError> {
    v.iter()
        .enumerate()
        .map(|(i, x)| float(*x, &format!("{path}[{i}]")))
        .collect()
}

pub(super) fn point(p: [f64; 3], path: &str) -> Result<Vec3, FfdError> {
    let [x, y, z] = p;
    Ok(Vec3::new(
        float(x, &format!("{path}[0]"))?,
        float(y, &format!("{path}[1]"))?,
        float(z, &format!("{path}[2]"))?,
    ))
}

pub(super) fn points(v: &[[f64; 3]], path: &str) -> Result<Vec<Vec3>, FfdError> {
    v.iter()
        .enumerate()
        .map(|(i, p)| point(*p, &format!("{path}[{i}]")))
        .collect()
}

fn matrix(rows: [[f64; 4]; 4], path: &str) -> Result<Mat4, FfdError> {
    let mut cols = [[0.0f32; 4]; 4];
    for (r, row) in rows.iter().enumerate() {
        for (c, x) in row.iter().enumerate() {
            // Rows in the file, columns in glam.
            cols[c][r] = float(*x, &format!("{path}[{r}][{c}]"))?;
        }
    }
    Ok(Mat4::from_cols_array_2d(&cols))
}

fn object(o: Object, path: &str) -> Result<BlenderObject, FfdError> {
    Ok(BlenderObject {
        matrix_world: matrix(o.matrix_world, &format!("{path}.matrix_world"))?,
        vertices: points(&o.vertices, &format!("{path}.vertices"))?,
        modifiers: o
            .modifiers
            .into_iter()
            .enumerate()
            .map(|(i, m)| modifier(m, &format!("{path}.modifiers[{i}]")))
            .collect::<Result<_, _>>()?,
        name: o.name,
    })
}

fn modifier(m: Modifier, path: &str) -> Result<LatticeModifier, FfdError> {
    Ok(LatticeModifier {
        strength: float(m.strength, &format!("{path}.strength"))?,
        vertex_group: m.vertex_group,
        weights: m
            .weights
            .map(|w| floats(&w, &format!("{path}.weights")))
            .transpose()?,
        invert: m.invert.unwrap_or(false),
        weight_attribute: m.weight_attribute,
        lattice: lattice(m.lattice, &format!("{path}.lattice"))?,
        name: m.name,
    })
}

fn lattice(l: Lattice, path: &str) -> Result<BlenderLattice, FfdError> {
    let mut interpolation = [Interpolation::BSpline; 3];
    for (a, (o, k)) in interpolation.iter_mut().zip(&l.interpolation).enumerate() {
        *o = Interpolation::from_blender_name(k)
            .ok_or_else(|| bad(format!("{path}.interpolation[{a}]: interpolation \"{k}\"")))?;
    }
    let mut points_per_axis = UVec3::ZERO;
    for (a, n) in l.points.iter().enumerate() {
        if !(1..=crate::MAX_DIVISIONS + 1).contains(n) {
            return Err(bad(format!("{path}.points[{a}]: {n} points on an axis")));
        }
        points_per_axis[a] = *n;
    }
    let animation = match l.animation {
        None => None,
        Some(a) => Some(LatticeAnimation {
            frame_start: a.frame_start,
            frame_end: a.frame_end,
            frames: a
                .deformed
                .iter()
                .enumerate()
                .map(|(i, f)| points(f, &format!("{path}.animation.deformed[{i}]")))
                .collect::<Result<_, _>>()?,
        }),
    };
    Ok(BlenderLattice {
        matrix_world: matrix(l.matrix_world, &format!("{path}.matrix_world"))?,
        points: points_per_axis,
        interpolation,
        outside: l.outside.unwrap_or(false),
        point_weights: l
            .point_weights
            .map(|w| floats(&w, &format!("{path}.point_weights")))
            .transpose()?,
        rest: points(&l.rest, &format!("{path}.rest"))?,
        deformed: points(&l.deformed, &format!("{path}.deformed"))?,
        animation,
        name: l.name,
    })
}
