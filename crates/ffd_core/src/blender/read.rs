//! Reading `.ffd.json` documents (format version 1, as `tools/blender/bevy_ffd_export.py`
//! writes them) into [`BlenderScene`]s, naming the field that is missing or malformed.

use glam::{Mat4, UVec3, Vec3};

use super::json::Json;
use super::{
    BlenderLattice, BlenderObject, BlenderScene, Interpolation, LatticeAnimation, LatticeModifier,
};
use crate::FfdError;

fn bad(problem: impl Into<String>) -> FfdError {
    FfdError::BlenderScene {
        problem: problem.into(),
    }
}

impl BlenderScene {
    /// Reads a `.ffd.json` document (format version 1).
    ///
    /// # Errors
    /// [`FfdError::BlenderScene`] naming what is missing or malformed.
    pub fn from_json(text: &str) -> Result<Self, FfdError> {
        let doc = Json::parse(text)?;
        let format = doc.field("format", "document")?.string("format")?;
        if format != "bevy_ffd lattices" {
            return Err(bad(format!(
                "not a bevy_ffd lattices file (format \"{format}\")"
            )));
        }
        let version = doc.field("version", "document")?.number("version")?;
        if version != 1.0 {
            return Err(bad(format!(
                "format version {version}; this reader takes 1"
            )));
        }
        let int = |key: &str| -> Result<i32, FfdError> {
            Ok(doc.field(key, "document")?.number(key)? as i32)
        };
        Ok(Self {
            blender: doc
                .get("blender")
                .map_or(Ok(""), |b| b.string("blender"))?
                .to_owned(),
            frame_current: int("frame_current")?,
            frame_start: int("frame_start")?,
            frame_end: int("frame_end")?,
            fps: doc.get("fps").map_or(Ok(24.0), |f| f.number("fps"))? as f32,
            objects: doc
                .field("objects", "document")?
                .array("objects")?
                .iter()
                .map(object)
                .collect::<Result<_, _>>()?,
        })
    }
}

fn matrix(v: &Json, context: &str) -> Result<Mat4, FfdError> {
    let rows = v.array(context)?;
    if rows.len() != 4 {
        return Err(bad(format!("{context}: expected 4 rows")));
    }
    let r: Vec<[f64; 4]> = rows
        .iter()
        .map(|r| r.numbers::<4>(context))
        .collect::<Result<_, _>>()?;
    // Rows in the file, columns in glam.
    let m = Mat4::from_cols_array_2d(&std::array::from_fn(|c| {
        std::array::from_fn(|row| r[row][c] as f32)
    }));
    if !m.is_finite() {
        return Err(bad(format!("{context}: not finite")));
    }
    Ok(m)
}

fn points(v: &Json, context: &str) -> Result<Vec<Vec3>, FfdError> {
    v.array(context)?
        .iter()
        .map(|p| {
            let [x, y, z] = p.numbers::<3>(context)?;
            let p = Vec3::new(x as f32, y as f32, z as f32);
            if p.is_finite() {
                Ok(p)
            } else {
                Err(bad(format!("{context}: a point is not finite")))
            }
        })
        .collect()
}

fn floats(v: &Json, context: &str) -> Result<Vec<f32>, FfdError> {
    v.array(context)?
        .iter()
        .map(|x| Ok(x.number(context)? as f32))
        .collect()
}

fn object(v: &Json) -> Result<BlenderObject, FfdError> {
    let name = v.field("name", "object")?.string("object name")?.to_owned();
    let ctx = format!("object '{name}'");
    Ok(BlenderObject {
        matrix_world: matrix(v.field("matrix_world", &ctx)?, &ctx)?,
        vertices: points(v.field("vertices", &ctx)?, &ctx)?,
        modifiers: v
            .field("modifiers", &ctx)?
            .array(&ctx)?
            .iter()
            .map(|m| modifier(m, &ctx))
            .collect::<Result<_, _>>()?,
        name,
    })
}

fn modifier(v: &Json, object: &str) -> Result<LatticeModifier, FfdError> {
    let name = v.field("name", object)?.string(object)?.to_owned();
    let ctx = format!("{object}, modifier '{name}'");
    Ok(LatticeModifier {
        strength: v.field("strength", &ctx)?.number(&ctx)? as f32,
        vertex_group: v
            .get("vertex_group")
            .map(|g| g.string(&ctx).map(str::to_owned))
            .transpose()?,
        weights: v.get("weights").map(|w| floats(w, &ctx)).transpose()?,
        invert: v.get("invert").map_or(Ok(false), |b| b.boolean(&ctx))?,
        weight_attribute: v
            .get("weight_attribute")
            .map(|a| a.string(&ctx).map(str::to_owned))
            .transpose()?,
        lattice: lattice(v.field("lattice", &ctx)?, &ctx)?,
        name,
    })
}

fn lattice(v: &Json, context: &str) -> Result<BlenderLattice, FfdError> {
    let name = v.field("name", context)?.string(context)?.to_owned();
    let ctx = format!("{context}, lattice '{name}'");
    let [u, vv, w] = v.field("points", &ctx)?.numbers::<3>(&ctx)?;
    let kinds = v.field("interpolation", &ctx)?.array(&ctx)?;
    if kinds.len() != 3 {
        return Err(bad(format!("{ctx}: expected 3 interpolation types")));
    }
    let mut interpolation = [Interpolation::BSpline; 3];
    for (o, k) in interpolation.iter_mut().zip(kinds) {
        let k = k.string(&ctx)?;
        *o = Interpolation::from_blender_name(k)
            .ok_or_else(|| bad(format!("{ctx}: interpolation \"{k}\"")))?;
    }
    let animation = match v.get("animation") {
        None => None,
        Some(a) => Some(LatticeAnimation {
            frame_start: a.field("frame_start", &ctx)?.number(&ctx)? as i32,
            frame_end: a.field("frame_end", &ctx)?.number(&ctx)? as i32,
            frames: a
                .field("deformed", &ctx)?
                .array(&ctx)?
                .iter()
                .map(|f| points(f, &ctx))
                .collect::<Result<_, _>>()?,
        }),
    };
    let count = |x: f64| {
        if (1.0..=65.0).contains(&x) {
            Ok(x as u32)
        } else {
            Err(bad(format!("{ctx}: {x} points on an axis")))
        }
    };
    Ok(BlenderLattice {
        matrix_world: matrix(v.field("matrix_world", &ctx)?, &ctx)?,
        points: UVec3::new(count(u)?, count(vv)?, count(w)?),
        interpolation,
        outside: v.get("outside").map_or(Ok(false), |b| b.boolean(&ctx))?,
        point_weights: v
            .get("point_weights")
            .map(|w| floats(w, &ctx))
            .transpose()?,
        rest: points(v.field("rest", &ctx)?, &ctx)?,
        deformed: points(v.field("deformed", &ctx)?, &ctx)?,
        animation,
        name,
    })
}
