//! A Blender scene's Lattice modifiers as `tools/blender/bevy_ffd_export.py` writes them
//! (`.ffd.json`), and their evaluation: what Blender's Lattice modifier computes.
//!
//! For a mesh object with matrix O and a Lattice modifier whose lattice object has
//! matrix L, a vertex x (object space) is seen in lattice space as y = L⁻¹·O·x, moved there
//! by d = Σ w·(P − P_rest), and brought back by the inverse map:
//! x' = x + s·g·W·(O⁻¹·L)₃ₓ₃·d, with s the strength, g the vertex's group weight (1 − g
//! inverted, 1 without a group) and W = Σ w·h the lattice's own vertex group h
//! interpolated like the displacements (1 without one; observed: Blender scales the
//! blended displacement, not each point's). `ffd_core` does the same
//! by building the lattice directly in the object's space ([`BlenderLattice::lattice_in`]):
//! an affine map carries a lattice's frame and displacements with it. Several modifiers
//! run in stack order, each on the previous one's output.

use glam::{Mat4, UVec3, Vec3};

use super::Interpolation;
use crate::{AxisBasis, Binding, FfdError, Frame, Lattice};

/// A Blender lattice object: its grid at rest and deformed, in the lattice object's
/// space, points in Blender's order (u fastest, then v, then w).
#[derive(Debug, Clone, PartialEq)]
pub struct BlenderLattice {
    /// The lattice object's name.
    pub name: String,
    /// The lattice object's `matrix_world`.
    pub matrix_world: Mat4,
    /// `points_u`, `points_v`, `points_w` (1 ..= 65 each).
    pub points: UVec3,
    /// The interpolation type along u, v, w.
    pub interpolation: [Interpolation; 3],
    /// The "Outside" option. Blender applies it when points are edited (the inner points
    /// follow the outer ones, see [`outside_points`](super::outside_points)); the
    /// exported deformed points already have it applied, so evaluation ignores it.
    pub outside: bool,
    /// The lattice's own vertex group, a weight per point: interpolated over the lattice
    /// like the displacements, it scales the blended displacement (see the module docs).
    pub point_weights: Option<Vec<f32>>,
    /// The points at rest: a regular grid.
    pub rest: Vec<Vec3>,
    /// The points as Blender evaluates them at the exported frame (shape keys mixed in).
    pub deformed: Vec<Vec3>,
    /// The deformed points at every frame of the scene's range, where they are animated.
    pub animation: Option<LatticeAnimation>,
}

/// A lattice's deformed points frame by frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LatticeAnimation {
    /// The first frame (`frames[0]`).
    pub frame_start: i32,
    /// The last frame.
    pub frame_end: i32,
    /// The deformed points at each frame, in Blender's order.
    pub frames: Vec<Vec<Vec3>>,
}

/// One Lattice modifier.
#[derive(Debug, Clone, PartialEq)]
pub struct LatticeModifier {
    /// The modifier's name.
    pub name: String,
    /// Strength (linear; above 1 extrapolates).
    pub strength: f32,
    /// The vertex group's name, if any.
    pub vertex_group: Option<String>,
    /// The vertex group's weight per vertex (0 outside the group); `None`: no group.
    pub weights: Option<Vec<f32>>,
    /// "Invert" of the vertex group: the weight becomes 1 − g.
    pub invert: bool,
    /// The glTF vertex attribute the group travels in when the exporter stores it
    /// (`_FFD_WEIGHT`, `_FFD_WEIGHT_1`, …; one per distinct group, four at most).
    pub weight_attribute: Option<String>,
    /// The lattice it deforms with.
    pub lattice: BlenderLattice,
}

/// A mesh object and its stack of Lattice modifiers.
#[derive(Debug, Clone, PartialEq)]
pub struct BlenderObject {
    /// The mesh object's name.
    pub name: String,
    /// Its `matrix_world`.
    pub matrix_world: Mat4,
    /// Its vertices in object space before the modifiers, in Blender's order.
    pub vertices: Vec<Vec3>,
    /// The Lattice modifiers in stack order.
    pub modifiers: Vec<LatticeModifier>,
}

/// A `.ffd.json` document.
#[derive(Debug, Clone, PartialEq)]
pub struct BlenderScene {
    /// The Blender version that wrote it.
    pub blender: String,
    /// The frame the deformed points were taken at.
    pub frame_current: i32,
    /// The scene's frame range and rate.
    pub frame_start: i32,
    /// The last frame of the scene.
    pub frame_end: i32,
    /// Frames per second.
    pub fps: f32,
    /// Every mesh object with Lattice modifiers.
    pub objects: Vec<BlenderObject>,
}

fn bad(problem: impl Into<String>) -> FfdError {
    FfdError::BlenderScene {
        problem: problem.into(),
    }
}

impl BlenderLattice {
    /// Control point (u, v, w)'s index in Blender's order.
    #[inline]
    pub fn blender_index(&self, uvw: UVec3) -> usize {
        ((uvw.z * self.points.y + uvw.y) * self.points.x + uvw.x) as usize
    }

    /// The rest grid's first point and spacing per axis (spacing 1 along an axis of one
    /// point, where it does not matter), checked to be regular.
    ///
    /// # Errors
    /// [`FfdError::BlenderScene`] for point lists of the wrong length or a rest grid that is
    /// not regular.
    pub fn grid(&self) -> Result<(Vec3, Vec3), FfdError> {
        let n = self.points;
        // Checked before the product: [70000, 70000, 1] overflows u32.
        if n.min_element() == 0 || n.max_element() > crate::MAX_DIVISIONS + 1 {
            return Err(bad(format!("lattice '{}': {n} points per axis", self.name)));
        }
        let count = (n.x * n.y * n.z) as usize;
        for (what, len) in [("rest", self.rest.len()), ("deformed", self.deformed.len())] {
            if len != count {
                return Err(bad(format!(
                    "lattice '{}': {len} {what} points for {n}",
                    self.name
                )));
            }
        }
        if let Some(w) = &self.point_weights
            && w.len() != count
        {
            return Err(bad(format!(
                "lattice '{}': {} point weights for {count} points",
                self.name,
                w.len()
            )));
        }
        let first = self.rest[0];
        let mut spacing = Vec3::ONE;
        for a in 0..3 {
            if n[a] > 1 {
                let mut last = UVec3::ZERO;
                last[a] = n[a] - 1;
                spacing[a] =
                    (self.rest[self.blender_index(last)][a] - first[a]) / (n[a] - 1) as f32;
            }
        }
        let size = spacing.abs().max_element() * n.max_element() as f32;
        for (b, p) in self.rest.iter().enumerate() {
            let uvw = UVec3::new(
                b as u32 % n.x,
                (b as u32 / n.x) % n.y,
                b as u32 / (n.x * n.y),
            );
            let want = first + uvw.as_vec3() * spacing;
            if !p.is_finite() || (*p - want).abs().max_element() > 1e-4 * size.max(1e-30) {
                return Err(bad(format!(
                    "lattice '{}': rest point {b} is off the regular grid",
                    self.name
                )));
            }
        }
        if spacing.cmpeq(Vec3::ZERO).any() || !spacing.is_finite() {
            return Err(bad(format!(
                "lattice '{}': rest grid spacing {spacing}",
                self.name
            )));
        }
        Ok((first, spacing))
    }

    /// The lattice as an `ffd_core` [`Lattice`] in another space: `space` maps the lattice
    /// object's space there (for a mesh object with matrix O: O⁻¹·L). Its points are
    /// `deformed` (Blender's order; [`BlenderLattice::deformed`] if `None`).
    ///
    /// # Errors
    /// As [`BlenderLattice::grid`]; [`FfdError::BlenderScene`] for another number of
    /// deformed points; [`FfdError::DegenerateFrame`] for a singular `space`.
    pub fn lattice_in(&self, space: Mat4, deformed: Option<&[Vec3]>) -> Result<Lattice, FfdError> {
        let deformed = deformed.unwrap_or(&self.deformed);
        if deformed.len() != self.rest.len() {
            return Err(bad(format!(
                "lattice '{}': {} deformed points for {}",
                self.name,
                deformed.len(),
                self.rest.len()
            )));
        }
        self.grid_lattice(space, |b| {
            space.transform_vector3(deformed[b] - self.rest[b])
        })
    }

    /// The lattice's own vertex group as a lattice on the same grid whose displacement's
    /// x component is W = Σ w·h (the weights are the same in every space); `None` without
    /// a group.
    ///
    /// # Errors
    /// As [`BlenderLattice::lattice_in`].
    pub fn point_weight_lattice(&self, space: Mat4) -> Result<Option<Lattice>, FfdError> {
        let Some(h) = &self.point_weights else {
            return Ok(None);
        };
        self.grid_lattice(space, |b| Vec3::X * h[b]).map(Some)
    }

    /// The lattice's frame and bases in `space`, each point displaced by `displacement`
    /// of its Blender index.
    fn grid_lattice(
        &self,
        space: Mat4,
        displacement: impl Fn(usize) -> Vec3,
    ) -> Result<Lattice, FfdError> {
        let (first, spacing) = self.grid()?;
        let n = self.points;
        // One cell of margin each side along every axis (see `AxisBasis::Blender`).
        let origin = first - spacing;
        let extent = (n + 1).as_vec3() * spacing;
        let frame = Frame::new(
            space.transform_point3(origin),
            space.transform_vector3(Vec3::X * extent.x),
            space.transform_vector3(Vec3::Y * extent.y),
            space.transform_vector3(Vec3::Z * extent.z),
        )?;
        let mut lattice =
            Lattice::with_bases(frame, n - 1, self.interpolation.map(AxisBasis::Blender))?;
        for w in 0..n.z {
            for v in 0..n.y {
                for u in 0..n.x {
                    let uvw = UVec3::new(u, v, w);
                    let d = displacement(self.blender_index(uvw));
                    lattice.set_point(uvw, lattice.rest_point(uvw) + d);
                }
            }
        }
        Ok(lattice)
    }
}

/// Blender's "Outside" option: each inner point of a `points`-sized grid (Blender's
/// order) becomes the mean of the three linear interpolations, along its u, v and w grid
/// lines, between the two outer points of that line at its index fraction; the outer
/// points stay. Blender does this when the option is switched on and while points are
/// edited with it on: a tool that moves outer points of such a lattice calls it after.
///
/// # Panics
/// If `deformed` does not hold `points.x · points.y · points.z` points.
pub fn outside_points(points: UVec3, deformed: &mut [Vec3]) {
    let n = points;
    assert_eq!(
        deformed.len() as u64,
        u64::from(n.x) * u64::from(n.y) * u64::from(n.z),
        "outside_points: point count"
    );
    let index = |p: UVec3| ((p.z * n.y + p.y) * n.x + p.x) as usize;
    let inner = |i: u32, count: u32| i > 0 && i + 1 < count;
    let shell = deformed.to_vec();
    for w in 0..n.z {
        for v in 0..n.y {
            for u in 0..n.x {
                let p = UVec3::new(u, v, w);
                if !(inner(u, n.x) && inner(v, n.y) && inner(w, n.z)) {
                    continue;
                }
                let mut sum = Vec3::ZERO;
                for a in 0..3 {
                    let (mut lo, mut hi) = (p, p);
                    lo[a] = 0;
                    hi[a] = n[a] - 1;
                    let f = p[a] as f32 / (n[a] - 1) as f32;
                    sum += shell[index(lo)].lerp(shell[index(hi)], f);
                }
                deformed[index(p)] = sum / 3.0;
            }
        }
    }
}

impl LatticeModifier {
    /// The vertex's factor s·g: strength times its group weight (inverted if asked).
    #[inline]
    pub fn factor(&self, vertex: usize) -> f32 {
        let g = self.weights.as_ref().map_or(1.0, |w| w[vertex]);
        let g = if self.invert && self.weights.is_some() {
            1.0 - g
        } else {
            g
        };
        self.strength * g
    }

    /// Deforms `vertices` (object space of an object with matrix `object_matrix`) in
    /// place, as Blender's modifier does: x + s·g·(F(x) − x). `deformed` replaces the
    /// lattice's deformed points (an animation frame).
    ///
    /// # Errors
    /// [`FfdError::BlenderScene`] for a weight count other than the vertex count or a
    /// singular object matrix; [`FfdError::NonFinite`] for a strength or group weight
    /// that is NaN or infinite (a scene made in code: the reader refuses them); as
    /// [`BlenderLattice::lattice_in`] and [`Binding::new`].
    pub fn apply(
        &self,
        object_matrix: Mat4,
        vertices: &mut [Vec3],
        deformed: Option<&[Vec3]>,
    ) -> Result<(), FfdError> {
        if !self.strength.is_finite() {
            return Err(FfdError::NonFinite {
                what: "modifier strength",
                index: 0,
            });
        }
        if let Some(index) = self
            .weights
            .as_ref()
            .and_then(|w| w.iter().position(|g| !g.is_finite()))
        {
            return Err(FfdError::NonFinite {
                what: "vertex-group weight",
                index,
            });
        }
        if let Some(w) = &self.weights
            && w.len() != vertices.len()
        {
            return Err(bad(format!(
                "modifier '{}': {} weights for {} vertices",
                self.name,
                w.len(),
                vertices.len()
            )));
        }
        let det = object_matrix.determinant();
        if det == 0.0 || !det.is_finite() {
            return Err(bad(format!(
                "modifier '{}': the object matrix is singular",
                self.name
            )));
        }
        let space = object_matrix.inverse() * self.lattice.matrix_world;
        let lattice = self.lattice.lattice_in(space, deformed)?;
        let binding = Binding::new(&lattice, vertices)?;
        let mut moved = vec![Vec3::ZERO; vertices.len()];
        binding.deform_positions(&lattice, &mut moved)?;
        // The lattice's own group, interpolated at each vertex (same binding: same grid).
        let mut scale = vec![1.0; vertices.len()];
        if let Some(w) = self.lattice.point_weight_lattice(space)? {
            let mut out = vec![Vec3::ZERO; vertices.len()];
            binding.deform_positions(&w, &mut out)?;
            for ((s, o), x) in scale.iter_mut().zip(&out).zip(vertices.iter()) {
                *s = o.x - x.x;
            }
        }
        for (i, (x, f)) in vertices.iter_mut().zip(moved).enumerate() {
            *x = crate::weighted_point(*x, f, self.factor(i) * scale[i]);
        }
        Ok(())
    }
}

impl BlenderObject {
    /// The vertices after every modifier, in object space: Blender's evaluated mesh.
    ///
    /// # Errors
    /// As [`LatticeModifier::apply`].
    pub fn evaluate(&self) -> Result<Vec<Vec3>, FfdError> {
        let mut v = self.vertices.clone();
        for m in &self.modifiers {
            m.apply(self.matrix_world, &mut v, None)?;
        }
        Ok(v)
    }
}

impl BlenderObject {
    /// [`BlenderObject::evaluate`] with each animated lattice at `frame` (clamped into its
    /// range); lattices without animation keep their deformed points.
    ///
    /// # Errors
    /// As [`LatticeModifier::apply`].
    pub fn evaluate_at(&self, frame: i32) -> Result<Vec<Vec3>, FfdError> {
        let mut v = self.vertices.clone();
        for m in &self.modifiers {
            m.apply(
                self.matrix_world,
                &mut v,
                m.lattice.animation.as_ref().and_then(|a| a.at(frame)),
            )?;
        }
        Ok(v)
    }
}

impl LatticeAnimation {
    /// The deformed points at `frame`, clamped into the range (`None` if it has no frames).
    pub fn at(&self, frame: i32) -> Option<&[Vec3]> {
        let last = self.frames.len().checked_sub(1)?;
        // In i64: frames at both ends of i32 differ by more than i32 holds.
        let i = (i64::from(frame) - i64::from(self.frame_start)).clamp(0, last as i64) as usize;
        Some(&self.frames[i])
    }
}
